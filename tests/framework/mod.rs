//! Integration tests of the `rdrl` framework (owned by the framework work).

mod base_view;
mod common;
mod components;
mod episodic;
mod learning;
mod stability;
mod update_state;
