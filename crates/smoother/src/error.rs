//! Typed errors of the smoother.

use crate::values::Key;
use diptych_core::VarId;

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

/// Formats a list of variables as `Pose(3), Landmark(7)`.
fn names(vars: &[VarId]) -> String {
    vars.iter()
        .map(|v| format!("{v:?}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Formats a list of keys as `Pose(3), b0`.
fn key_names(keys: &[Key]) -> String {
    keys.iter()
        .map(|k| k.to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

/// Why a problem could not be built or solved.
///
/// An error about built-in variables only names them by [`VarId`]; the
/// variants whose names end in `Key`/`Keys` are the same errors when a user
/// variable ([`Key::User`]) is involved. [`SmootherError::keys`] lists the
/// variables of either form.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SmootherError {
    /// A factor refers to a variable that has no value.
    #[error("{factor} refers to {var:?}, which has no value")]
    MissingVariable {
        /// The factor.
        factor: FactorRef,
        /// The missing variable.
        var: VarId,
    },
    /// A factor's variable has a different type than the factor expects.
    #[error("{factor} expects a different type for {var:?}")]
    TypeMismatch {
        /// The factor.
        factor: FactorRef,
        /// The variable.
        var: VarId,
    },
    /// A factor names the same variable twice.
    #[error("{factor} names {var:?} twice")]
    RepeatedVariable {
        /// The factor.
        factor: FactorRef,
        /// The variable.
        var: VarId,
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
    #[error("the value of {var:?} is NaN or infinite")]
    NonFiniteValue {
        /// The variable.
        var: VarId,
    },
    /// Variables that no factor constrains.
    #[error("no factor constrains {}", names(.vars))]
    Unconstrained {
        /// The free variables.
        vars: Vec<VarId>,
    },
    /// Connected parts of the graph without any absolute factor (a gauge
    /// freedom), when anchoring is disabled.
    #[error("gauge freedom: nothing fixes the part of the graph containing {}; add a prior or enable anchoring", names(.vars))]
    GaugeFreedom {
        /// One variable of each free part.
        vars: Vec<VarId>,
    },
    /// The linear system is singular; the variables named are where the
    /// factorisation broke down.
    #[error("the linear system is rank deficient at {}", names(.vars))]
    RankDeficient {
        /// The variables involved.
        vars: Vec<VarId>,
    },
    /// The graph has no variable to optimise.
    #[error("the problem has no variable to optimise")]
    Empty,
    /// A linear-algebra failure other than rank deficiency.
    #[error("linear algebra: {0}")]
    Linear(String),
    /// A variable asked for (e.g. for a marginal) is not in the problem.
    #[error("{0:?} is not a variable of the problem, or it is held fixed")]
    UnknownVariable(VarId),
    /// The chosen initialisation does not apply to this graph.
    #[error("initialisation: {0}")]
    Initialisation(String),
    /// [`SmootherError::MissingVariable`] for a user variable.
    #[error("{factor} refers to {key}, which has no value")]
    MissingKey {
        /// The factor.
        factor: FactorRef,
        /// The missing variable.
        key: Key,
    },
    /// [`SmootherError::TypeMismatch`] for a user variable (another type,
    /// or another tangent dimension, than the factor expects).
    #[error("{factor} expects a different type for {key}")]
    KeyTypeMismatch {
        /// The factor.
        factor: FactorRef,
        /// The variable.
        key: Key,
    },
    /// [`SmootherError::RepeatedVariable`] for a user variable.
    #[error("{factor} names {key} twice")]
    RepeatedKey {
        /// The factor.
        factor: FactorRef,
        /// The variable.
        key: Key,
    },
    /// [`SmootherError::NonFiniteValue`] for a user variable.
    #[error("the value of {key} is NaN or infinite")]
    NonFiniteKey {
        /// The variable.
        key: Key,
    },
    /// [`SmootherError::Unconstrained`] when a user variable is among them.
    #[error("no factor constrains {}", key_names(.keys))]
    UnconstrainedKeys {
        /// The free variables.
        keys: Vec<Key>,
    },
    /// [`SmootherError::RankDeficient`] when a user variable is among them.
    #[error("the linear system is rank deficient at {}", key_names(.keys))]
    RankDeficientKeys {
        /// The variables involved.
        keys: Vec<Key>,
    },
    /// [`SmootherError::UnknownVariable`] for a user variable.
    #[error("{0} is not a variable of the problem, or it is held fixed")]
    UnknownKey(Key),
}

/// The built-in keys of `keys`, if every key is built-in.
fn all_builtin(keys: &[Key]) -> Option<Vec<VarId>> {
    keys.iter().map(|k| k.var()).collect()
}

impl SmootherError {
    /// The variables the error names, built-in and user, in its order.
    pub fn keys(&self) -> Vec<Key> {
        match self {
            Self::MissingVariable { var, .. }
            | Self::TypeMismatch { var, .. }
            | Self::RepeatedVariable { var, .. }
            | Self::NonFiniteValue { var }
            | Self::UnknownVariable(var) => vec![Key::Var(*var)],
            Self::Unconstrained { vars }
            | Self::GaugeFreedom { vars }
            | Self::RankDeficient { vars } => vars.iter().map(|&v| Key::Var(v)).collect(),
            Self::MissingKey { key, .. }
            | Self::KeyTypeMismatch { key, .. }
            | Self::RepeatedKey { key, .. }
            | Self::NonFiniteKey { key }
            | Self::UnknownKey(key) => vec![*key],
            Self::UnconstrainedKeys { keys } | Self::RankDeficientKeys { keys } => keys.clone(),
            Self::NonFiniteFactor { .. }
            | Self::BadInformation { .. }
            | Self::Empty
            | Self::Linear(_)
            | Self::Initialisation(_) => Vec::new(),
        }
    }

    /// A factor's variable has no value.
    pub(crate) fn missing(factor: FactorRef, key: Key) -> Self {
        match key {
            Key::Var(var) => Self::MissingVariable { factor, var },
            Key::User(_) => Self::MissingKey { factor, key },
        }
    }

    /// A factor's variable has another type.
    pub(crate) fn type_mismatch(factor: FactorRef, key: Key) -> Self {
        match key {
            Key::Var(var) => Self::TypeMismatch { factor, var },
            Key::User(_) => Self::KeyTypeMismatch { factor, key },
        }
    }

    /// A factor names a variable twice.
    pub(crate) fn repeated(factor: FactorRef, key: Key) -> Self {
        match key {
            Key::Var(var) => Self::RepeatedVariable { factor, var },
            Key::User(_) => Self::RepeatedKey { factor, key },
        }
    }

    /// A variable's value is not finite.
    pub(crate) fn non_finite_value(key: Key) -> Self {
        match key {
            Key::Var(var) => Self::NonFiniteValue { var },
            Key::User(_) => Self::NonFiniteKey { key },
        }
    }

    /// A variable is not in the problem (or is fixed).
    pub(crate) fn unknown(key: Key) -> Self {
        match key {
            Key::Var(var) => Self::UnknownVariable(var),
            Key::User(_) => Self::UnknownKey(key),
        }
    }

    /// Variables no factor constrains.
    pub(crate) fn unconstrained(keys: Vec<Key>) -> Self {
        match all_builtin(&keys) {
            Some(vars) => Self::Unconstrained { vars },
            None => Self::UnconstrainedKeys { keys },
        }
    }

    /// The linear system is singular at these variables.
    pub(crate) fn rank_deficient(keys: Vec<Key>) -> Self {
        match all_builtin(&keys) {
            Some(vars) => Self::RankDeficient { vars },
            None => Self::RankDeficientKeys { keys },
        }
    }
}
