//! A nonlinear least-squares problem: values and factors, built by hand or
//! from a [`PoseGraph`].

use crate::error::{FactorRef, SmootherError};
use crate::factor::{EvalError, GraphFactor};
use crate::kernel::RobustKernel;
use crate::values::{Entry, Key, Values, is_finite};
use diptych_core::{FactorKind, PoseGraph, Value};
use diptych_models::NoiseError;

/// Values, factors and the set of variables held fixed.
///
/// The cost is `0.5 * sum_i r_i^T Omega_i r_i` over the factors (or the
/// robust losses of factors with a kernel); variables held fixed, including
/// any gauge anchor a solver adds, contribute no term. `chi2 = 2 * cost` is
/// g2o's convention.
#[derive(Debug, Default)]
pub struct Problem {
    pub(crate) values: Values,
    pub(crate) factors: Vec<ProblemFactor>,
    pub(crate) slots: Vec<Vec<usize>>,
    pub(crate) lines: Vec<Option<usize>>,
    pub(crate) fixed: Vec<bool>,
}

/// A factor as a [`Problem`] holds it: over built-in variables only (added
/// by [`Problem::add_factor`], or read from a pose graph), or over any
/// [`Key`]s (added by [`Problem::add_keyed_factor`]).
#[derive(Debug)]
pub enum ProblemFactor {
    /// A factor over [`diptych_core::VarId`]s.
    Builtin(Box<dyn GraphFactor>),
    /// A factor over [`Key`]s.
    Keyed(Box<dyn GraphFactor<Key>>),
}

impl ProblemFactor {
    /// Number of variables.
    pub fn num_keys(&self) -> usize {
        match self {
            Self::Builtin(f) => f.keys().len(),
            Self::Keyed(f) => f.keys().len(),
        }
    }
    /// The key at `position` (in [`ProblemFactor::key_dims`] order).
    pub fn key(&self, position: usize) -> Option<Key> {
        match self {
            Self::Builtin(f) => f.keys().get(position).map(|&k| Key::Var(k)),
            Self::Keyed(f) => f.keys().get(position).copied(),
        }
    }
    /// Every key, in order.
    pub fn keys(&self) -> Vec<Key> {
        (0..self.num_keys()).filter_map(|i| self.key(i)).collect()
    }
    /// See [`GraphFactor::key_dims`].
    pub fn key_dims(&self) -> &[usize] {
        match self {
            Self::Builtin(f) => f.key_dims(),
            Self::Keyed(f) => f.key_dims(),
        }
    }
    /// See [`GraphFactor::residual_dim`].
    pub fn residual_dim(&self) -> usize {
        match self {
            Self::Builtin(f) => f.residual_dim(),
            Self::Keyed(f) => f.residual_dim(),
        }
    }
    /// See [`GraphFactor::kernel`].
    pub fn kernel(&self) -> Option<&RobustKernel> {
        match self {
            Self::Builtin(f) => f.kernel(),
            Self::Keyed(f) => f.kernel(),
        }
    }
    /// See [`GraphFactor::is_absolute`].
    pub fn is_absolute(&self) -> bool {
        match self {
            Self::Builtin(f) => f.is_absolute(),
            Self::Keyed(f) => f.is_absolute(),
        }
    }
    /// See [`GraphFactor::whitened_residual`].
    pub fn whitened_residual(
        &self,
        values: &Values,
        slots: &[usize],
        residual: &mut [f64],
    ) -> Result<(), EvalError> {
        match self {
            Self::Builtin(f) => f.whitened_residual(values, slots, residual),
            Self::Keyed(f) => f.whitened_residual(values, slots, residual),
        }
    }
    /// See [`GraphFactor::linearize`].
    pub fn linearize(
        &self,
        values: &Values,
        slots: &[usize],
        residual: &mut [f64],
        jacobian: &mut [f64],
    ) -> Result<(), EvalError> {
        match self {
            Self::Builtin(f) => f.linearize(values, slots, residual, jacobian),
            Self::Keyed(f) => f.linearize(values, slots, residual, jacobian),
        }
    }
    /// See [`GraphFactor::cost_from_whitened`].
    pub fn cost_from_whitened(&self, whitened: &[f64]) -> f64 {
        match self {
            Self::Builtin(f) => f.cost_from_whitened(whitened),
            Self::Keyed(f) => f.cost_from_whitened(whitened),
        }
    }
    /// The error of an evaluation that found the variable at `position` of
    /// the wrong type.
    pub(crate) fn wrong_type(&self, origin: FactorRef, position: usize) -> SmootherError {
        match self.key(position) {
            Some(key) => SmootherError::type_mismatch(origin, key),
            None => SmootherError::Linear(format!(
                "{origin} reports a wrong type at key position {position}, which it does not have"
            )),
        }
    }
}

fn matrix_finite<const R: usize, const C: usize>(m: &nalgebra::SMatrix<f64, R, C>) -> bool {
    m.iter().all(|v| v.is_finite())
}

/// Whether every number of a measurement (not its information) is finite.
fn measurement_finite(kind: &FactorKind) -> bool {
    match kind {
        FactorKind::Between2 { z, .. } | FactorKind::Prior2 { z, .. } => {
            is_finite(&Value::Pose2(*z))
        }
        FactorKind::Between3 { z, .. } | FactorKind::Prior3 { z, .. } => {
            is_finite(&Value::Pose3(*z))
        }
        FactorKind::Position2 { z, .. } => matrix_finite(z),
        FactorKind::Position3 { z, .. } => matrix_finite(z),
        FactorKind::RangeBearing2 { range, bearing, .. } => {
            range.is_finite() && bearing.is_finite()
        }
    }
}

impl Problem {
    /// A problem over `values` without factors.
    pub fn new(values: Values) -> Self {
        let n = values.len();
        Self {
            values,
            fixed: vec![false; n],
            ..Self::default()
        }
    }

    /// The problem of a pose graph: its values and one built-in factor per
    /// measurement, in file order (factor `i` is `graph.factors[i]`).
    pub fn from_graph(graph: &PoseGraph) -> Result<Self, SmootherError> {
        Self::from_graph_with_kernel(graph, None)
    }

    /// As [`Problem::from_graph`], with `kernel` applied to every factor.
    pub fn from_graph_with_kernel(
        graph: &PoseGraph,
        kernel: Option<RobustKernel>,
    ) -> Result<Self, SmootherError> {
        for (&var, value) in &graph.values {
            if !is_finite(value) {
                return Err(SmootherError::NonFiniteValue { var });
            }
        }
        let mut problem = Self::new(graph.values.iter().map(|(k, v)| (*k, *v)).collect());
        for (index, f) in graph.factors.iter().enumerate() {
            let origin = FactorRef {
                index,
                line: f.line,
            };
            if !measurement_finite(&f.kind) {
                return Err(SmootherError::NonFiniteFactor {
                    factor: origin,
                    what: "measurement",
                });
            }
            let factor = crate::factors::from_kind(&f.kind, kernel).map_err(|e| match e {
                NoiseError::NonFinite => SmootherError::NonFiniteFactor {
                    factor: origin,
                    what: "information",
                },
                _ => SmootherError::BadInformation { factor: origin },
            })?;
            problem.push_factor(ProblemFactor::Builtin(factor), f.line)?;
        }
        for &var in &graph.fixed {
            problem.fix(var)?;
        }
        Ok(problem)
    }

    /// Adds a factor on built-in variables; returns its index. Fails if a
    /// key has no value, has a value of another type, or appears twice.
    pub fn add_factor(&mut self, factor: Box<dyn GraphFactor>) -> Result<usize, SmootherError> {
        self.push_factor(ProblemFactor::Builtin(factor), None)
    }

    /// Adds a factor whose keys may name user variables (see
    /// [`crate::values`]); returns its index. Fails as
    /// [`Problem::add_factor`] does.
    pub fn add_keyed_factor(
        &mut self,
        factor: Box<dyn GraphFactor<Key>>,
    ) -> Result<usize, SmootherError> {
        self.push_factor(ProblemFactor::Keyed(factor), None)
    }

    fn push_factor(
        &mut self,
        factor: ProblemFactor,
        line: Option<usize>,
    ) -> Result<usize, SmootherError> {
        let origin = FactorRef {
            index: self.factors.len(),
            line,
        };
        let keys = factor.keys();
        let mut slots = Vec::with_capacity(keys.len());
        for (i, &key) in keys.iter().enumerate() {
            let slot = self
                .values
                .slot_of(key)
                .ok_or(SmootherError::missing(origin, key))?;
            if slots.contains(&slot) {
                return Err(SmootherError::repeated(origin, key));
            }
            if self.values.dim_at(slot) != factor.key_dims().get(i).copied() {
                return Err(SmootherError::type_mismatch(origin, key));
            }
            slots.push(slot);
        }
        let mut residual = vec![0.0; factor.residual_dim()];
        if let Err(EvalError::WrongType(i)) =
            factor.whitened_residual(&self.values, &slots, &mut residual)
        {
            return Err(factor.wrong_type(origin, i));
        }
        self.factors.push(factor);
        self.slots.push(slots);
        self.lines.push(line);
        Ok(origin.index)
    }

    /// Holds `key` (a [`diptych_core::VarId`] or a [`Key`]) at its current value.
    pub fn fix(&mut self, key: impl Into<Key>) -> Result<(), SmootherError> {
        let key = key.into();
        let slot = self
            .values
            .slot_of(key)
            .ok_or(SmootherError::unknown(key))?;
        self.fixed[slot] = true;
        Ok(())
    }

    /// Whether `key` is held fixed.
    pub fn is_fixed(&self, key: impl Into<Key>) -> bool {
        self.values.slot_of(key).is_some_and(|s| self.fixed[s])
    }

    /// The current values.
    pub fn values(&self) -> &Values {
        &self.values
    }

    /// Replaces the values of the variables present in `values`, built-in
    /// and user (others keep theirs). On error nothing changes.
    pub fn set_values(&mut self, values: &Values) -> Result<(), SmootherError> {
        let mut moves = Vec::with_capacity(values.len());
        for (from, key) in values.keys().enumerate() {
            let slot = self
                .values
                .slot_of(key)
                .ok_or(SmootherError::unknown(key))?;
            let (new, old) = (values.entry(from), self.values.entry(slot));
            if !new.same_type(&old) {
                return Err(SmootherError::Initialisation(format!("{key} changes type")));
            }
            if !new.all_finite() {
                return Err(SmootherError::non_finite_value(key));
            }
            moves.push((slot, from));
        }
        for (slot, from) in moves {
            match values.entry(from) {
                Entry::Builtin(v) => self.values.set_at(slot, *v),
                Entry::User(u) => self.values.set_user_at(slot, u),
            }
        }
        Ok(())
    }

    /// The factors, in insertion order.
    pub fn factors(&self) -> &[ProblemFactor] {
        &self.factors
    }

    /// Reference of factor `index` for messages.
    pub fn factor_ref(&self, index: usize) -> FactorRef {
        FactorRef {
            index,
            line: self.lines.get(index).copied().flatten(),
        }
    }

    /// Number of variables.
    pub fn num_variables(&self) -> usize {
        self.values.len()
    }

    /// The cost at the current values.
    pub fn cost(&self) -> Result<f64, SmootherError> {
        self.cost_at(&self.values)
    }

    /// The cost at `values`, which must hold every variable of the problem in
    /// the same slots (e.g. a clone of [`Problem::values`] that was modified).
    pub fn cost_at(&self, values: &Values) -> Result<f64, SmootherError> {
        let mut scratch = [0.0; 64];
        let mut heap = Vec::new();
        let mut total = 0.0;
        for (i, factor) in self.factors.iter().enumerate() {
            let dim = factor.residual_dim();
            let buf: &mut [f64] = if dim <= scratch.len() {
                &mut scratch[..dim]
            } else {
                heap.resize(dim, 0.0);
                &mut heap[..]
            };
            factor
                .whitened_residual(values, &self.slots[i], buf)
                .map_err(|EvalError::WrongType(k)| factor.wrong_type(self.factor_ref(i), k))?;
            let c = factor.cost_from_whitened(buf);
            if !c.is_finite() {
                return Err(SmootherError::NonFiniteFactor {
                    factor: self.factor_ref(i),
                    what: "residual",
                });
            }
            total += c;
        }
        Ok(total)
    }
}
