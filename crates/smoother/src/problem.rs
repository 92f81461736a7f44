//! A nonlinear least-squares problem: values and factors, built by hand or
//! from a [`PoseGraph`].

use crate::error::{FactorRef, SmootherError};
use crate::factor::{GraphFactor, ResidualError};
use crate::kernel::RobustKernel;
use crate::values::{Key, Stored, Values, Variable};
use diptych_core::{FactorKind, PoseGraph};
use diptych_models::NoiseError;

/// Values, factors and the set of variables held fixed.
///
/// The cost is `0.5 * sum_i r_i^T Omega_i r_i` over the factors (or the
/// robust losses of factors with a kernel); variables held fixed, including
/// any gauge anchor a solver adds, contribute no term. `chi2 = 2 * cost` is
/// g2o's convention.
///
/// ```
/// use diptych_smoother::prelude::*;
/// use diptych_geometry::{LieGroup, Se2};
/// use diptych_models::Gaussian;
///
/// let mut values = Values::new();
/// values.insert(X(0), Se2::new(0.5, 0.0, 0.0))?;
/// let mut problem = Problem::new(values);
/// let noise = Gaussian::from_sigmas([0.5, 0.5, 0.5]).unwrap();
/// problem.add_factor(Box::new(UnaryFactor::new(X(0), PosePrior::new(Se2::identity()), noise)))?;
/// // 0.5 * (0.5 / 0.5)^2
/// assert!((problem.cost()? - 0.5).abs() < 1e-12);
/// // A factor on a variable the problem does not have is refused.
/// let odometry = BinaryFactor::new(X(0), X(1), Between::new(Se2::identity()), noise);
/// assert!(problem.add_factor(Box::new(odometry)).is_err());
/// # Ok::<(), SmootherError>(())
/// ```
#[derive(Debug, Default)]
pub struct Problem {
    pub(crate) values: Values,
    pub(crate) factors: Vec<Box<dyn GraphFactor>>,
    pub(crate) slots: Vec<Vec<usize>>,
    pub(crate) lines: Vec<Option<usize>>,
    pub(crate) fixed: Vec<bool>,
    /// The gauge anchors of the last solve, until the structure changes
    /// (see [`crate::marginals`]).
    pub(crate) anchored: Option<Vec<Key>>,
}

/// The error of an evaluation of `factor` that found the variable at
/// `position` of the wrong type.
pub(crate) fn wrong_type(
    factor: &dyn GraphFactor,
    origin: FactorRef,
    position: usize,
) -> SmootherError {
    match factor.keys().get(position) {
        Some(&var) => SmootherError::TypeMismatch {
            factor: origin,
            var,
        },
        None => SmootherError::Linear(format!(
            "{origin} reports a wrong type at key position {position}, which it does not have"
        )),
    }
}

fn matrix_finite<const R: usize, const C: usize>(m: &nalgebra::SMatrix<f64, R, C>) -> bool {
    m.iter().all(|v| v.is_finite())
}

/// Whether every number of a measurement (not its information) is finite.
fn measurement_finite(kind: &FactorKind) -> bool {
    match kind {
        FactorKind::Between2 { z, .. } | FactorKind::Prior2 { z, .. } => z.all_finite(),
        FactorKind::Between3 { z, .. } | FactorKind::Prior3 { z, .. } => z.all_finite(),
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
            if !Stored::Builtin(*value).all_finite() {
                return Err(SmootherError::NonFiniteValue { var: var.into() });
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
            problem.push_factor(factor, f.line)?;
        }
        for &var in &graph.fixed {
            problem.fix(var)?;
        }
        Ok(problem)
    }

    /// Adds a factor; returns its index. Fails if a key has no value, has
    /// a value of another type, or appears twice.
    pub fn add_factor(&mut self, factor: Box<dyn GraphFactor>) -> Result<usize, SmootherError> {
        self.push_factor(factor, None)
    }

    /// Adds the variables of `values` (of any types) after the problem
    /// was created, in their slot order; factors on them may then be
    /// added. Fails, leaving the problem unchanged, if a key already has a
    /// value or a value is not finite.
    ///
    /// ```
    /// use diptych_smoother::{Problem, Values, X};
    /// use diptych_geometry::{LieGroup, Se2};
    ///
    /// let mut problem = Problem::new(Values::new());
    /// let mut more = Values::new();
    /// more.insert(X(0), Se2::identity())?;
    /// problem.add_variables(&more)?;
    /// assert_eq!(problem.num_variables(), 1);
    /// assert!(problem.add_variables(&more).is_err()); // x0 exists
    /// # Ok::<(), diptych_smoother::SmootherError>(())
    /// ```
    pub fn add_variables(&mut self, values: &Values) -> Result<(), SmootherError> {
        for (slot, var) in values.keys().enumerate() {
            if self.values.contains(var) {
                return Err(SmootherError::VariableExists { var });
            }
            if !values.stored(slot).all_finite() {
                return Err(SmootherError::NonFiniteValue { var });
            }
        }
        for (slot, var) in values.keys().enumerate() {
            self.values.put(var, values.stored(slot).clone());
            self.fixed.push(false);
        }
        self.anchored = None;
        Ok(())
    }

    fn push_factor(
        &mut self,
        factor: Box<dyn GraphFactor>,
        line: Option<usize>,
    ) -> Result<usize, SmootherError> {
        let origin = FactorRef {
            index: self.factors.len(),
            line,
        };
        let keys = factor.keys();
        if keys.len() != factor.key_dims().len() {
            return Err(SmootherError::Linear(format!(
                "{origin} has {} keys but {} key dimensions",
                keys.len(),
                factor.key_dims().len()
            )));
        }
        let mut slots = Vec::with_capacity(keys.len());
        for (i, &var) in keys.iter().enumerate() {
            let slot = self
                .values
                .slot(var)
                .ok_or(SmootherError::MissingVariable {
                    factor: origin,
                    var,
                })?;
            if slots.contains(&slot) {
                return Err(SmootherError::RepeatedVariable {
                    factor: origin,
                    var,
                });
            }
            if self.values.dim_at(slot) != factor.key_dims().get(i).copied() {
                return Err(SmootherError::TypeMismatch {
                    factor: origin,
                    var,
                });
            }
            slots.push(slot);
        }
        let mut residual = vec![0.0; factor.residual_dim()];
        if let Err(ResidualError::WrongType(i)) =
            factor.whitened_residual(&self.values, &slots, &mut residual)
        {
            return Err(wrong_type(factor.as_ref(), origin, i));
        }
        self.factors.push(factor);
        self.anchored = None;
        self.slots.push(slots);
        self.lines.push(line);
        Ok(origin.index)
    }

    /// Holds `key` at its current value.
    pub fn fix(&mut self, key: impl Into<Key>) -> Result<(), SmootherError> {
        let key = key.into();
        let slot = self
            .values
            .slot(key)
            .ok_or(SmootherError::UnknownVariable(key))?;
        self.fixed[slot] = true;
        self.anchored = None;
        Ok(())
    }

    /// Whether `key` is held fixed.
    pub fn is_fixed(&self, key: impl Into<Key>) -> bool {
        self.values.slot(key).is_some_and(|s| self.fixed[s])
    }

    /// The current values.
    pub fn values(&self) -> &Values {
        &self.values
    }

    /// Replaces the values of the variables present in `values` (others
    /// keep theirs). On error nothing changes.
    pub fn set_values(&mut self, values: &Values) -> Result<(), SmootherError> {
        let mut moves = Vec::with_capacity(values.len());
        for (from, key) in values.keys().enumerate() {
            let slot = self
                .values
                .slot(key)
                .ok_or(SmootherError::UnknownVariable(key))?;
            let (new, old) = (values.stored(from), self.values.stored(slot));
            if !new.same_type(old) {
                return Err(SmootherError::Initialisation(format!("{key} changes type")));
            }
            if !new.all_finite() {
                return Err(SmootherError::NonFiniteValue { var: key });
            }
            moves.push((slot, from));
        }
        for (slot, from) in moves {
            self.values.set_stored(slot, values.stored(from).clone());
        }
        Ok(())
    }

    /// The factors, in insertion order.
    pub fn factors(&self) -> &[Box<dyn GraphFactor>] {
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
                .map_err(|ResidualError::WrongType(k)| {
                    wrong_type(factor.as_ref(), self.factor_ref(i), k)
                })?;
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
