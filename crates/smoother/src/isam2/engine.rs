//! The iSAM2 estimator: variables, factors, linearisation point, `delta`
//! and the Bayes tree, and the update that keeps them consistent.

use super::linear_factor::{LinearFactor, linearize, linearize_into};
use super::tree::{BayesTree, TopProblem};
use super::{Isam2Error, Isam2Params, UpdateResult};
use crate::error::{FactorRef, SmootherError};
use crate::factor::{GraphFactor, ResidualError};
use crate::values::{Key, Stored, Values, Variable};
use nalgebra::SVector;
use std::borrow::Cow;

/// A factor of the estimator with its variables and its linearisation at
/// the current linearisation point (`None` if all its variables are fixed).
#[derive(Debug)]
pub(super) struct FactorEntry {
    pub factor: Box<dyn GraphFactor>,
    pub vars: Vec<usize>,
    pub linear: Option<LinearFactor>,
}

/// Incremental smoothing and mapping on a Bayes tree (see the module docs).
///
/// Variables are indexed by their slot in [`Isam2::linearization_point`];
/// factors by the index [`UpdateResult::new_factor_indices`] reports.
#[derive(Debug)]
pub struct Isam2 {
    pub(super) params: Isam2Params,
    pub(super) theta: Values,
    pub(super) dims: Vec<usize>,
    /// First entry of each variable in `delta`, and the total at the end.
    pub(super) offsets: Vec<usize>,
    pub(super) delta: Vec<f64>,
    pub(super) fixed: Vec<bool>,
    pub(super) factors: Vec<Option<FactorEntry>>,
    pub(super) var_factors: Vec<Vec<usize>>,
    pub(super) tree: BayesTree,
    /// Whether each variable's `delta` changed since the last
    /// relinearisation check (its factors' models need checking).
    moved: Vec<bool>,
    updates: usize,
    generation: u64,
    /// The last generation whose cliques `delta` accounts for (`delta` is
    /// up to date when it equals `generation`).
    solved: u64,
    /// Working space for the numbers of the factors an update relinearises.
    numbers: Vec<f64>,
    live_factors: usize,
}

/// What an update will do, computed before anything changes.
struct Plan {
    new_vars: usize,
    relinearized: Vec<usize>,
    /// The linearisation point with the relinearised variables moved
    /// (`None` if none is).
    theta: Option<Values>,
    new_vars_of_factors: Vec<Vec<usize>>,
    new_linear: Vec<Option<LinearFactor>>,
    /// The factors relinearised: index, first entry of its numbers (see
    /// [`linearize_into`]) in the numbers buffer, and cost.
    relinearized_factors: Vec<(usize, usize, f64)>,
}

impl Isam2 {
    /// An empty estimator.
    pub fn new(params: Isam2Params) -> Self {
        Self {
            params,
            theta: Values::new(),
            dims: Vec::new(),
            offsets: vec![0],
            delta: Vec::new(),
            fixed: Vec::new(),
            factors: Vec::new(),
            var_factors: Vec::new(),
            tree: BayesTree::default(),
            moved: Vec::new(),
            updates: 0,
            generation: 0,
            solved: 0,
            numbers: Vec::new(),
            live_factors: 0,
        }
    }

    /// The parameters.
    pub fn params(&self) -> &Isam2Params {
        &self.params
    }

    /// Adds a variable held constant at `value` (a gauge anchor or a known
    /// quantity), of any [`Variable`] type: it is not estimated and adds no
    /// term of its own.
    pub fn add_fixed<V: Variable<D>, const D: usize>(
        &mut self,
        key: impl Into<Key>,
        value: V,
    ) -> Result<(), Isam2Error> {
        let key = key.into();
        if !value.all_finite() {
            return Err(SmootherError::NonFiniteValue { var: key }.into());
        }
        self.add_fixed_stored(key, Stored::of::<V, D>(value))
    }

    /// [`Isam2::add_fixed`] of a stored value.
    pub(super) fn add_fixed_stored(&mut self, key: Key, value: Stored) -> Result<(), Isam2Error> {
        if self.theta.contains(key) {
            return Err(SmootherError::VariableExists { var: key }.into());
        }
        if !value.all_finite() {
            return Err(SmootherError::NonFiniteValue { var: key }.into());
        }
        self.push_variable(key, value, true);
        Ok(())
    }

    /// Whether `key` is held constant.
    pub fn is_fixed(&self, key: impl Into<Key>) -> bool {
        self.theta.slot(key).is_some_and(|s| self.fixed[s])
    }

    /// Adds `new_factors` over existing variables and those of `new_values`,
    /// removes the factors `remove_factor_indices`, and updates the Bayes
    /// tree and the estimate (GTSAM's `ISAM2::update` followed by a
    /// back-substitution). On error nothing changes.
    ///
    /// New variables may be of any [`Variable`] type; `new_values` holds
    /// their initial values.
    ///
    /// ```
    /// use diptych_smoother::prelude::*;
    /// use diptych_geometry::{LieGroup, Se2};
    /// use diptych_models::Gaussian;
    ///
    /// let noise = Gaussian::from_sigmas([0.1, 0.1, 0.05]).unwrap();
    /// let mut isam = Isam2::new(Isam2Params::default());
    /// // Step 0: the first pose and its prior.
    /// let mut first = Values::new();
    /// first.insert(X(0), Se2::new(0.1, -0.1, 0.0))?;
    /// let prior = UnaryFactor::new(X(0), PosePrior::new(Se2::identity()), noise);
    /// isam.update(vec![Box::new(prior)], &first, &[])?;
    /// // Step 1: a new pose, guessed, and the odometry that reaches it.
    /// let mut next = Values::new();
    /// next.insert(X(1), Se2::new(1.2, 0.1, 0.0))?;
    /// let odometry = BinaryFactor::new(X(0), X(1), Between::new(Se2::new(1.0, 0.0, 0.0)), noise);
    /// let result = isam.update(vec![Box::new(odometry)], &next, &[])?;
    /// assert_eq!(result.new_factor_indices, vec![1]);
    /// // Headings zero: the residuals are linear and one step is exact.
    /// let x1 = isam.estimate_of::<Se2, 3>(X(1)).unwrap();
    /// assert!((x1.x() - 1.0).abs() < 1e-9 && x1.y().abs() < 1e-9);
    /// # Ok::<(), Isam2Error>(())
    /// ```
    pub fn update(
        &mut self,
        new_factors: Vec<Box<dyn GraphFactor>>,
        new_values: &Values,
        remove_factor_indices: &[usize],
    ) -> Result<UpdateResult, Isam2Error> {
        let mut result = self.update_deferred(new_factors, new_values, remove_factor_indices)?;
        result.variables_recomputed += self.update_delta();
        Ok(result)
    }

    /// [`Isam2::update`] without the final back-substitution, as GTSAM's
    /// `ISAM2::update` does it: `delta` is brought up to date only at the
    /// next relinearisation check (before the check) or by
    /// [`Isam2::update_delta`]. Until then [`Isam2::delta_of`] gives the
    /// step as of the last back-substitution, while
    /// [`Isam2::calculate_estimate`] and [`Isam2::estimate_of`]
    /// back-substitute on a copy. On error nothing changes.
    pub fn update_deferred(
        &mut self,
        new_factors: Vec<Box<dyn GraphFactor>>,
        new_values: &Values,
        remove_factor_indices: &[usize],
    ) -> Result<UpdateResult, Isam2Error> {
        self.update_with(new_factors, new_values, remove_factor_indices, false)
    }

    /// Brings `delta` up to date with the Bayes tree: the wildfire
    /// back-substitution from the roots through every clique built since
    /// the last one (nothing if `delta` is up to date). Returns the number
    /// of variables solved.
    pub fn update_delta(&mut self) -> usize {
        if self.solved == self.generation {
            return 0;
        }
        let mut moved = Vec::new();
        let solved = self.tree.back_substitute(
            &mut self.delta,
            &self.offsets,
            self.solved,
            self.params.wildfire_threshold,
            false,
            &mut moved,
        );
        for v in moved {
            self.moved[v] = true;
        }
        self.solved = self.generation;
        solved
    }

    /// Relinearises every variable at the current estimate, re-eliminates
    /// the whole tree and back-substitutes: one Gauss-Newton iteration on
    /// the whole graph.
    pub fn relinearize_all(&mut self) -> Result<UpdateResult, Isam2Error> {
        let mut result = self.update_with(Vec::new(), &Values::new(), &[], true)?;
        result.variables_recomputed += self.update_delta();
        Ok(result)
    }

    fn update_with(
        &mut self,
        new_factors: Vec<Box<dyn GraphFactor>>,
        new_values: &Values,
        remove: &[usize],
        force_relinearization: bool,
    ) -> Result<UpdateResult, Isam2Error> {
        self.check_new_values(new_values)?;
        self.check_removals(remove)?;
        let check = force_relinearization
            || (self.params.relinearize_skip > 0
                && (self.updates + 1).is_multiple_of(self.params.relinearize_skip));
        let stale = check && self.solved != self.generation;
        let saved = stale.then(|| (self.delta.clone(), self.moved.clone(), self.solved));
        let recomputed = if stale { self.update_delta() } else { 0 };
        let mut numbers = std::mem::take(&mut self.numbers);
        numbers.clear();
        let plan = self.plan(
            &new_factors,
            new_values,
            remove,
            check,
            force_relinearization,
            &mut numbers,
        );
        let plan = match plan {
            Ok(plan) => plan,
            Err(e) => {
                self.numbers = numbers;
                if let Some((delta, moved, solved)) = saved {
                    self.delta = delta;
                    self.moved = moved;
                    self.solved = solved;
                }
                return Err(e.into());
            }
        };
        self.updates += 1;
        self.generation += 1;
        let mut result = self.commit(new_factors, new_values, remove, plan, &numbers, check);
        self.numbers = numbers;
        result.variables_recomputed = recomputed;
        Ok(result)
    }

    fn check_new_values(&self, new_values: &Values) -> Result<(), Isam2Error> {
        for (slot, var) in new_values.keys().enumerate() {
            if self.theta.contains(var) {
                return Err(SmootherError::VariableExists { var }.into());
            }
            if !new_values.stored(slot).all_finite() {
                return Err(SmootherError::NonFiniteValue { var }.into());
            }
        }
        Ok(())
    }

    fn check_removals(&self, remove: &[usize]) -> Result<(), Isam2Error> {
        for (i, &index) in remove.iter().enumerate() {
            if !matches!(self.factors.get(index), Some(Some(_))) || remove[..i].contains(&index) {
                return Err(Isam2Error::UnknownFactor(index));
            }
        }
        Ok(())
    }

    /// Variable indices of a new factor's keys (new variables are numbered
    /// after the existing ones, in `new_values` order).
    fn resolve(
        &self,
        factor: &dyn GraphFactor,
        origin: FactorRef,
        new_values: &Values,
    ) -> Result<Vec<usize>, SmootherError> {
        let keys = factor.keys();
        let mut vars = Vec::with_capacity(keys.len());
        for (i, &var) in keys.iter().enumerate() {
            if keys[..i].contains(&var) {
                return Err(SmootherError::RepeatedVariable {
                    factor: origin,
                    var,
                });
            }
            let (index, value) = match (self.theta.slot(var), new_values.slot(var)) {
                (Some(s), _) => (s, self.theta.stored(s)),
                (None, Some(s)) => (self.theta.len() + s, new_values.stored(s)),
                (None, None) => {
                    return Err(SmootherError::MissingVariable {
                        factor: origin,
                        var,
                    });
                }
            };
            if factor.key_dims().get(i) != Some(&value.dim()) {
                return Err(SmootherError::TypeMismatch {
                    factor: origin,
                    var,
                });
            }
            vars.push(index);
        }
        Ok(vars)
    }

    /// The variables whose `delta` reached the relinearisation threshold,
    /// and those of the factors whose linearisation no longer models their
    /// cost (see [`Isam2Params::model_error_threshold`]).
    fn marked_for_relinearization(&self, force: bool) -> Result<Vec<usize>, SmootherError> {
        let free = (0..self.theta.len()).filter(|&v| !self.fixed[v]);
        if force {
            return Ok(free.collect());
        }
        let mut marked: Vec<bool> = (0..self.theta.len())
            .map(|v| {
                !self.fixed[v]
                    && self
                        .params
                        .relinearize_threshold
                        .exceeded(self.theta.stored(v).builtin(), self.delta_of_var(v))
            })
            .collect();
        for f in self.badly_modelled_factors(&marked)? {
            if let Some(linear) = self.factors[f].as_ref().and_then(|e| e.linear.as_ref()) {
                for &v in &linear.vars {
                    marked[v] = true;
                }
            }
        }
        Ok(free.filter(|&v| marked[v]).collect())
    }

    /// The factors on a variable whose `delta` moved since the last check
    /// whose cost at the estimate differs from their model by more than
    /// the model error threshold. Factors whose free variables are all
    /// `marked` already are not evaluated: they could mark nothing more.
    fn badly_modelled_factors(&self, marked: &[bool]) -> Result<Vec<usize>, SmootherError> {
        let threshold = self.params.model_error_threshold;
        if threshold <= 0.0 || !self.moved.iter().any(|&m| m) {
            return Ok(Vec::new());
        }
        let mut candidates: Vec<usize> = (0..self.theta.len())
            .filter(|&v| self.moved[v])
            .flat_map(|v| self.var_factors[v].iter().copied())
            .filter(|&f| {
                self.factors[f]
                    .as_ref()
                    .and_then(|e| e.linear.as_ref())
                    .is_some_and(|l| l.vars.iter().any(|&v| !marked[v]))
            })
            .collect();
        if candidates.is_empty() {
            return Ok(Vec::new());
        }
        candidates.sort_unstable();
        candidates.dedup();
        let estimate = self.calculate_estimate();
        let mut residual = Vec::new();
        let mut dx = Vec::new();
        let mut bad = Vec::new();
        for f in candidates {
            let Some(entry) = &self.factors[f] else {
                continue;
            };
            let Some(linear) = &entry.linear else {
                continue;
            };
            residual.resize(entry.factor.residual_dim(), 0.0);
            let origin = FactorRef {
                index: f,
                line: None,
            };
            entry
                .factor
                .whitened_residual(&estimate, &entry.vars, &mut residual)
                .map_err(|ResidualError::WrongType(k)| SmootherError::TypeMismatch {
                    factor: origin,
                    var: entry.factor.keys()[k],
                })?;
            let actual = entry.factor.cost_from_whitened(&residual);
            let model = linear.model_cost(&self.delta, &self.offsets, &mut dx);
            if !actual.is_finite() || (actual - model).abs() > threshold {
                bad.push(f);
            }
        }
        Ok(bad)
    }

    fn delta_of_var(&self, v: usize) -> &[f64] {
        &self.delta[self.offsets[v]..self.offsets[v + 1]]
    }

    fn plan(
        &self,
        new_factors: &[Box<dyn GraphFactor>],
        new_values: &Values,
        remove: &[usize],
        check: bool,
        force: bool,
        numbers: &mut Vec<f64>,
    ) -> Result<Plan, SmootherError> {
        let n = self.theta.len();
        let relinearized = if check {
            self.marked_for_relinearization(force)?
        } else {
            Vec::new()
        };
        let mut moved = vec![false; n];
        for &v in &relinearized {
            moved[v] = true;
        }
        let point_of = |v: usize| -> Stored {
            if v >= n {
                new_values.stored(v - n).clone()
            } else if moved[v] {
                self.theta.stored(v).retracted(self.delta_of_var(v))
            } else {
                self.theta.stored(v).clone()
            }
        };
        let is_free = |v: usize| v >= n || !self.fixed[v];
        let mut scratch = Vec::new();
        let mut free = Vec::new();
        let mut new_vars_of_factors = Vec::with_capacity(new_factors.len());
        let mut new_linear = Vec::with_capacity(new_factors.len());
        for (i, factor) in new_factors.iter().enumerate() {
            let index = self.factors.len() + i;
            let vars =
                self.resolve(factor.as_ref(), FactorRef { index, line: None }, new_values)?;
            let mut point = Values::new();
            for (&k, &v) in factor.keys().iter().zip(&vars) {
                point.put(k, point_of(v));
            }
            let slots: Vec<usize> = (0..vars.len()).collect();
            let mut residual = vec![0.0; factor.residual_dim()];
            if let Err(ResidualError::WrongType(k)) =
                factor.whitened_residual(&point, &slots, &mut residual)
            {
                return Err(SmootherError::TypeMismatch {
                    factor: FactorRef { index, line: None },
                    var: factor.keys()[k],
                });
            }
            free.clear();
            free.extend(vars.iter().map(|&v| is_free(v)));
            new_linear.push(linearize(
                factor.as_ref(),
                &point,
                &slots,
                &vars,
                &free,
                self.params.factorization,
                FactorRef { index, line: None },
                &mut scratch,
            )?);
            new_vars_of_factors.push(vars);
        }
        let mut relinearized_factors = Vec::new();
        let theta = if relinearized.is_empty() {
            None
        } else {
            let mut theta = self.theta.clone();
            for &v in &relinearized {
                theta.set_stored(v, point_of(v));
            }
            Some(theta)
        };
        if let Some(theta) = &theta {
            let mut seen = vec![false; self.factors.len()];
            for &v in &relinearized {
                for &f in &self.var_factors[v] {
                    if seen[f] || remove.contains(&f) {
                        continue;
                    }
                    seen[f] = true;
                    if let Some(entry) = &self.factors[f] {
                        free.clear();
                        free.extend(entry.vars.iter().map(|&v| is_free(v)));
                        let start = numbers.len();
                        let cost = linearize_into(
                            entry.factor.as_ref(),
                            theta,
                            &entry.vars,
                            &free,
                            self.params.factorization,
                            FactorRef {
                                index: f,
                                line: None,
                            },
                            &mut scratch,
                            numbers,
                        )?;
                        if let Some(cost) = cost {
                            relinearized_factors.push((f, start, cost));
                        }
                    }
                }
            }
        }
        Ok(Plan {
            new_vars: new_values.len(),
            relinearized,
            theta,
            new_vars_of_factors,
            new_linear,
            relinearized_factors,
        })
    }

    fn push_variable(&mut self, key: Key, value: Stored, fixed: bool) {
        let dim = value.dim();
        self.theta.put(key, value);
        self.dims.push(dim);
        let end = self.delta.len() + dim;
        self.delta.resize(end, 0.0);
        self.offsets.push(end);
        self.fixed.push(fixed);
        self.moved.push(false);
        self.var_factors.push(Vec::new());
        self.tree.grow(self.theta.len());
    }

    fn commit(
        &mut self,
        new_factors: Vec<Box<dyn GraphFactor>>,
        new_values: &Values,
        remove: &[usize],
        plan: Plan,
        numbers: &[f64],
        checked: bool,
    ) -> UpdateResult {
        let first_new = self.theta.len();
        if let Some(theta) = plan.theta {
            self.theta = theta;
        }
        for (slot, key) in new_values.keys().enumerate() {
            self.push_variable(key, new_values.stored(slot).clone(), false);
        }
        let n = self.theta.len();
        let mut affected = vec![false; n];
        let mut last = vec![false; n];
        for &v in &plan.relinearized {
            self.delta[self.offsets[v]..self.offsets[v + 1]].fill(0.0);
            affected[v] = true;
        }
        affected[first_new..].fill(true);
        last[first_new..].fill(true);
        for &index in remove {
            if let Some(entry) = self.factors[index].take() {
                self.live_factors -= 1;
                for &v in &entry.vars {
                    affected[v] = true;
                    self.var_factors[v].retain(|&f| f != index);
                }
            }
        }
        let factors_linearized = plan.relinearized_factors.len() + new_factors.len();
        for (index, start, cost) in plan.relinearized_factors {
            if let Some(entry) = self.factors[index].as_mut() {
                if let Some(linear) = entry.linear.as_mut() {
                    linear.assign(&numbers[start..], cost);
                }
                for &v in &entry.vars {
                    affected[v] = true;
                }
            }
        }
        let mut new_factor_indices = Vec::with_capacity(new_factors.len());
        for ((factor, vars), linear) in new_factors
            .into_iter()
            .zip(plan.new_vars_of_factors)
            .zip(plan.new_linear)
        {
            let index = self.factors.len();
            for &v in &vars {
                affected[v] = true;
                last[v] = true;
                self.var_factors[v].push(index);
            }
            self.factors.push(Some(FactorEntry {
                factor,
                vars,
                linear,
            }));
            self.live_factors += 1;
            new_factor_indices.push(index);
        }
        for (a, f) in affected.iter_mut().zip(&self.fixed) {
            *a &= !f;
        }
        if checked {
            self.moved.fill(false);
        }
        let mut result = self.rebuild_top(&affected, &last);
        result.new_factor_indices = new_factor_indices;
        result.relinearization_checked = checked;
        result.variables_relinearized = plan.relinearized.len();
        result.factors_linearized = factors_linearized;
        debug_assert_eq!(plan.new_vars, n - first_new);
        result
    }

    /// Removes the top of the tree above the `affected` variables and
    /// re-eliminates it.
    fn rebuild_top(&mut self, affected: &[bool], last: &[bool]) -> UpdateResult {
        let affected_vars: Vec<usize> = (0..affected.len()).filter(|&v| affected[v]).collect();
        let (mut top_vars, orphans) = self.tree.remove_top(&affected_vars);
        top_vars.extend(
            affected_vars
                .iter()
                .copied()
                .filter(|&v| self.tree.clique_of(v).is_none()),
        );
        top_vars.sort_unstable();
        top_vars.dedup();
        let mut in_top = vec![false; affected.len()];
        for &v in &top_vars {
            in_top[v] = true;
        }
        // Each factor once: from the first of its (free) variables.
        let mut factors: Vec<&LinearFactor> = Vec::new();
        for &v in &top_vars {
            for &f in &self.var_factors[v] {
                if let Some(linear) = self.factors[f].as_ref().and_then(|e| e.linear.as_ref())
                    && linear.vars[0] == v
                    && linear.vars.iter().all(|&u| in_top[u])
                {
                    factors.push(linear);
                }
            }
        }
        let top = TopProblem {
            vars: top_vars,
            factors,
            orphans,
        };
        let eliminated = self.tree.eliminate_top(
            &top,
            &self.dims,
            last,
            self.params.factorization,
            self.generation,
        );
        UpdateResult {
            variables_reeliminated: top.vars.len(),
            cliques_reeliminated: eliminated.cliques,
            orphans: top.orphans.len(),
            cliques: self.tree.len(),
            regularized: eliminated
                .regularized
                .iter()
                .filter_map(|&v| self.theta.key_at(v))
                .collect(),
            ..UpdateResult::default()
        }
    }

    /// The current estimate `theta (+) delta` of every variable, with
    /// `delta` brought up to date (on a copy if it is not, see
    /// [`Isam2::update_deferred`]).
    pub fn calculate_estimate(&self) -> Values {
        if self.solved == self.generation {
            return self.estimate_with(&self.delta);
        }
        let mut delta = self.delta.clone();
        self.tree.back_substitute(
            &mut delta,
            &self.offsets,
            self.solved,
            self.params.wildfire_threshold,
            false,
            &mut Vec::new(),
        );
        self.estimate_with(&delta)
    }

    /// The estimate after a full back-substitution (no wildfire cut-off),
    /// leaving the estimator unchanged.
    pub fn calculate_best_estimate(&self) -> Values {
        let mut delta = self.delta.clone();
        self.tree.back_substitute(
            &mut delta,
            &self.offsets,
            self.solved,
            0.0,
            true,
            &mut Vec::new(),
        );
        self.estimate_with(&delta)
    }

    fn estimate_with(&self, delta: &[f64]) -> Values {
        let mut values = self.theta.clone();
        for v in 0..values.len() {
            if !self.fixed[v] {
                values.retract_at(v, &delta[self.offsets[v]..self.offsets[v + 1]]);
            }
        }
        values
    }

    /// The current estimate of `key`. When `delta` is not up to date (see
    /// [`Isam2::update_deferred`]), the cliques on the path from its root to
    /// the clique of `key` are back-substituted for it (on a copy, without
    /// the wildfire cut-off).
    ///
    /// `None` if `key` is unknown or its variable is not a `V`.
    pub fn estimate_of<V: Variable<D>, const D: usize>(&self, key: impl Into<Key>) -> Option<V> {
        let v = self.theta.slot(key)?;
        let theta = *self.theta.stored(v).typed::<D, V>()?;
        if self.fixed[v] {
            return Some(theta);
        }
        Some(theta.oplus(&SVector::<f64, D>::from_column_slice(
            &self.current_delta(v),
        )))
    }

    /// [`Isam2::estimate_of`] of a stored value, whatever its type.
    pub(super) fn estimate_stored(&self, key: Key) -> Option<Stored> {
        let v = self.theta.slot(key)?;
        let theta = self.theta.stored(v);
        if self.fixed[v] {
            return Some(theta.clone());
        }
        Some(theta.retracted(&self.current_delta(v)))
    }

    /// The `delta` of free variable `v` that [`Isam2::estimate_of`] uses:
    /// as of the last back-substitution, or, when that is not up to date,
    /// from the cliques on the path from its root to its clique.
    pub(super) fn current_delta(&self, v: usize) -> Cow<'_, [f64]> {
        if self.solved != self.generation
            && let Some(delta) = self.tree.path_delta(v, &self.dims)
        {
            return Cow::Owned(delta);
        }
        Cow::Borrowed(self.delta_of_var(v))
    }

    /// The linearisation point `theta` of every variable.
    pub fn linearization_point(&self) -> &Values {
        &self.theta
    }

    /// The tangent step `delta` of `key` from its linearisation point, as
    /// of the last back-substitution.
    pub fn delta_of(&self, key: impl Into<Key>) -> Option<&[f64]> {
        self.theta.slot(key).map(|v| self.delta_of_var(v))
    }

    /// Number of variables (fixed ones included).
    pub fn num_variables(&self) -> usize {
        self.theta.len()
    }

    /// Number of current factors.
    pub fn num_factors(&self) -> usize {
        self.live_factors
    }

    /// Number of cliques of the Bayes tree.
    pub fn num_cliques(&self) -> usize {
        self.tree.len()
    }

    /// The factor of index `index`, unless it was removed.
    pub fn factor(&self, index: usize) -> Option<&dyn GraphFactor> {
        self.factors.get(index)?.as_ref().map(|e| e.factor.as_ref())
    }

    /// The cost `0.5 sum r^T Omega r` (robust losses where a factor has a
    /// kernel) of the current factors at `values`, which must be
    /// [`Isam2::calculate_estimate`] or another store with the same slots.
    pub fn cost_at(&self, values: &Values) -> Result<f64, SmootherError> {
        let mut total = 0.0;
        let mut residual = Vec::new();
        for (index, entry) in self.factors.iter().enumerate() {
            let Some(entry) = entry else { continue };
            residual.resize(entry.factor.residual_dim(), 0.0);
            let origin = FactorRef { index, line: None };
            entry
                .factor
                .whitened_residual(values, &entry.vars, &mut residual)
                .map_err(|ResidualError::WrongType(k)| SmootherError::TypeMismatch {
                    factor: origin,
                    var: entry.factor.keys()[k],
                })?;
            let cost = entry.factor.cost_from_whitened(&residual);
            if !cost.is_finite() {
                return Err(SmootherError::NonFiniteFactor {
                    factor: origin,
                    what: "residual",
                });
            }
            total += cost;
        }
        Ok(total)
    }

    /// The cost of the current factors at the current estimate.
    pub fn cost(&self) -> Result<f64, SmootherError> {
        self.cost_at(&self.calculate_estimate())
    }
}
