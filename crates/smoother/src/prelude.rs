//! The names most programs need, in one import:
//! `use diptych_smoother::prelude::*;`.

pub use crate::factor::{Jacobians, ResidualError, Vars};
pub use crate::factors::{Between, PosePrior};
pub use crate::isam2::{Isam2, Isam2Error, Isam2Params, UpdateResult};
pub use crate::{
    BinaryFactor, BinaryResidual, GraphFactor, Key, L, Method, NaryFactor, NaryResidual, Problem,
    SmootherError, SolveReport, SolverOptions, UnaryFactor, UnaryResidual, Values, Variable, X,
    marginal_covariances, optimize,
};
