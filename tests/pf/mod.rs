//! Power-flow and parser tests.
