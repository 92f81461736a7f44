//! Typed errors of the smoother.

use crate::values::Key;

/// Where a factor came from, for error messages: its index in the problem
/// and, when it was read from a file, the 1-based line.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FactorRef {
    /// Index of the factor in the problem (and in the source graph).
    pub index: usize,
    /// 1-based line of the source file, if known.
    pub line: Option<usize>,
}

impl std::fmt::Display for FactorRef {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.line {
            Some(line) => write!(f, "factor #{} (line {line})", self.index),
            None => write!(f, "factor #{}", self.index),
        }
    }
}

/// Formats a list of keys as `x3, l7`.
fn names(vars: &[Key]) -> String {
    vars.iter()
        .map(|k| k.to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

/// Why a problem could not be built or solved. Variables are named by
/// their [`Key`], whatever their type.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SmootherError {
    /// A factor refers to a variable that has no value.
    #[error("{factor} refers to {var}, which has no value")]
    MissingVariable {
        /// The factor.
        factor: FactorRef,
        /// The missing variable.
        var: Key,
    },
    /// A factor's variable has a different type (or tangent dimension)
    /// than the factor expects.
    #[error("{factor} expects a different type for {var}")]
    TypeMismatch {
        /// The factor.
        factor: FactorRef,
        /// The variable.
        var: Key,
    },
    /// A factor names the same variable twice.
    #[error("{factor} names {var} twice")]
    RepeatedVariable {
        /// The factor.
        factor: FactorRef,
        /// The variable.
        var: Key,
    },
    /// A measurement, an information matrix or a residual is NaN or infinite.
    #[error("{factor} has a NaN or infinite {what}")]
    NonFiniteFactor {
        /// The factor.
        factor: FactorRef,
        /// What is not finite (measurement, information, residual, Jacobian).
        what: &'static str,
    },
    /// An information matrix is not symmetric positive definite.
    #[error("{factor} has an information matrix that is not symmetric positive definite")]
    BadInformation {
        /// The factor.
        factor: FactorRef,
    },
    /// A variable's value is NaN or infinite.
    #[error("the value of {var} is NaN or infinite")]
    NonFiniteValue {
        /// The variable.
        var: Key,
    },
    /// A variable is added that the problem already has.
    #[error("{var} is already a variable of the problem")]
    VariableExists {
        /// The variable.
        var: Key,
    },
    /// Variables that no factor constrains.
    #[error("no factor constrains {}", names(.vars))]
    Unconstrained {
        /// The free variables.
        vars: Vec<Key>,
    },
    /// Connected parts of the graph without any absolute factor (a gauge
    /// freedom), when anchoring is disabled.
    #[error("gauge freedom: nothing fixes the part of the graph containing {}; add a prior or enable anchoring", names(.vars))]
    GaugeFreedom {
        /// One variable of each free part.
        vars: Vec<Key>,
    },
    /// The linear system is singular; the variables named are where the
    /// factorisation broke down.
    #[error("the linear system is rank deficient at {}", names(.vars))]
    RankDeficient {
        /// The variables involved.
        vars: Vec<Key>,
    },
    /// The graph has no variable to optimise.
    #[error("the problem has no variable to optimise")]
    Empty,
    /// A linear-algebra failure other than rank deficiency.
    #[error("linear algebra: {0}")]
    Linear(String),
    /// A variable asked for (e.g. for a marginal) is not in the problem.
    #[error("{0} is not a variable of the problem, or it is held fixed")]
    UnknownVariable(Key),
    /// The chosen initialisation does not apply to this graph.
    #[error("initialisation: {0}")]
    Initialisation(String),
}

impl SmootherError {
    /// The variables the error names, in its order.
    pub fn keys(&self) -> Vec<Key> {
        match self {
            Self::MissingVariable { var, .. }
            | Self::TypeMismatch { var, .. }
            | Self::RepeatedVariable { var, .. }
            | Self::NonFiniteValue { var }
            | Self::VariableExists { var }
            | Self::UnknownVariable(var) => vec![*var],
            Self::Unconstrained { vars }
            | Self::GaugeFreedom { vars }
            | Self::RankDeficient { vars } => vars.clone(),
            Self::NonFiniteFactor { .. }
            | Self::BadInformation { .. }
            | Self::Empty
            | Self::Linear(_)
            | Self::Initialisation(_) => Vec::new(),
        }
    }
}
