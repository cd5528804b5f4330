//! OPF tests.
