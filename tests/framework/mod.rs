//! Integration tests of the `rdrl` framework (owned by the framework work).

mod common;
mod components;
mod learning;
mod update_state;
