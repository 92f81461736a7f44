//! The error of data that break an invariant of the vocabulary.

/// A stream or graph that is well formed but inconsistent: a number that is
/// not finite, a control the motion model does not interpret, ground truth
/// of the wrong length.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{name}: {message}")]
pub struct InvalidData {
    /// The dataset's name (a stream's [`crate::Stream::name`]).
    pub name: String,
    /// What is wrong.
    pub message: String,
}
