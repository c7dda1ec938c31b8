//! The one error type of the Python package's core: what was wrong, and with which argument.

/// A bad argument, named: the Python bindings raise `appl.ConfigError` (a `ValueError`) with
/// `field` set.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct FieldError {
    /// The keyword argument or field at fault (`world`, `action[2] (vx_samples)`, `hyper.lr`, …).
    pub field: String,
    pub message: String,
}

impl FieldError {
    pub fn new(field: &str, message: impl Into<String>) -> FieldError {
        FieldError { field: field.to_string(), message: message.into() }
    }

    /// The same error inside `outer` (e.g. one environment of a vector).
    pub fn within(self, outer: &str) -> FieldError {
        FieldError { field: format!("{outer}.{}", self.field), message: self.message }
    }
}
