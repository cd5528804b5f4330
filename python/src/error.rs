//! Rust errors as Python exceptions carrying the whole message (file, line, field).

use pyo3::exceptions::PyValueError;
use pyo3::PyErr;

pyo3::create_exception!(
    _core,
    GridError,
    PyValueError,
    "An error of the Rust core: a bad case, device, profile or scenario file (the message names the file, line and field), an invalid argument or action, or a power flow or OPF that failed."
);

/// `e` and its causes, each cause once (a message that already quotes its cause is not
/// repeated).
pub fn message(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        let part = c.to_string();
        if !text.contains(&part) {
            text.push_str(": ");
            text.push_str(&part);
        }
        cause = c.source();
    }
    text
}

/// A [`GridError`] with `message`.
pub fn err(message: impl Into<String>) -> PyErr {
    GridError::new_err(message.into())
}

/// A [`GridError`] from a Rust error and its causes.
pub fn from(e: &dyn std::error::Error) -> PyErr {
    err(message(e))
}
