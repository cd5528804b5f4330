//! Integration tests of the `rdrl` framework (owned by the framework work).
