//! The linearised system of a problem: gauge handling, the block layout,
//! buffers for every factor's whitened residual and Jacobian, assembly of
//! `g` and of either `H` (normal-equation solvers) or the whitened Jacobian
//! (least-squares solvers), and damped solves.

use crate::error::SmootherError;
use crate::factor::ResidualError;
use crate::linear::{
    FactorizationError, JacobianLayout, LeastSquaresSolver, LinearSolver, LinearSolverKind,
    SolverBackend, SystemLayout, block_amd_order,
};
use crate::problem::Problem;
use crate::values::{Key, Values};
use faer::sparse::SparseColMatRef;

/// What to do about parts of the graph that no absolute factor (prior)
/// fixes, i.e. gauge freedoms.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Gauge {
    /// Hold the first pose (smallest key) of each such part fixed at its
    /// current value, or its first landmark if it has no pose. The anchor
    /// adds no term to the cost. A part made of user variables only is
    /// never anchored (the smoother does not know their gauge): a free
    /// direction there is left to the solver, and Gauss-Newton reports it
    /// as [`SmootherError::RankDeficient`].
    #[default]
    AnchorFirstPose,
    /// Report [`SmootherError::GaugeFreedom`] (for parts with a built-in
    /// variable).
    Error,
}

/// Finds the representative of `x` in a union-find forest.
fn find(parent: &mut [usize], mut x: usize) -> usize {
    while parent[x] != x {
        parent[x] = parent[parent[x]];
        x = parent[x];
    }
    x
}

/// The variables a solver holds fixed: those fixed in the problem plus the
/// gauge anchors, which are also returned.
pub(crate) fn resolve_gauge(
    problem: &Problem,
    gauge: Gauge,
) -> Result<(Vec<bool>, Vec<Key>), SmootherError> {
    let n = problem.values.len();
    let mut used = vec![false; n];
    let mut parent: Vec<usize> = (0..n).collect();
    let mut absolute = vec![false; n];
    for (f, slots) in problem.factors.iter().zip(&problem.slots) {
        for &s in slots {
            used[s] = true;
        }
        if f.is_absolute() {
            absolute[slots[0]] = true;
        }
        for w in slots.windows(2) {
            let (a, b) = (find(&mut parent, w[0]), find(&mut parent, w[1]));
            parent[a] = b;
        }
    }
    let free: Vec<Key> = (0..n)
        .filter(|&s| !used[s] && !problem.fixed[s])
        .filter_map(|s| problem.values.key_at(s))
        .collect();
    if !free.is_empty() {
        return Err(SmootherError::Unconstrained { vars: free });
    }
    let mut anchored_root = vec![false; n];
    for (s, (&abs, &fix)) in absolute.iter().zip(&problem.fixed).enumerate() {
        if abs || fix {
            let r = find(&mut parent, s);
            anchored_root[r] = true;
        }
    }
    // The first variable of a built-in type of every unanchored component,
    // in key order (poses first, see `Key`).
    let keys: Vec<Key> = problem.values.keys().collect();
    let mut candidate: Vec<Option<usize>> = vec![None; n];
    for s in 0..n {
        let r = find(&mut parent, s);
        if anchored_root[r] || problem.values.stored(s).builtin().is_none() {
            continue;
        }
        if candidate[r].is_none_or(|c| keys[s] < keys[c]) {
            candidate[r] = Some(s);
        }
    }
    let anchors: Vec<usize> = candidate.into_iter().flatten().collect();
    let mut anchor_keys: Vec<Key> = anchors.iter().map(|&s| keys[s]).collect();
    anchor_keys.sort();
    if !anchors.is_empty() && gauge == Gauge::Error {
        return Err(SmootherError::GaugeFreedom { vars: anchor_keys });
    }
    let mut fixed = problem.fixed.clone();
    for s in anchors {
        fixed[s] = true;
    }
    if fixed.iter().all(|&f| f) {
        return Err(SmootherError::Empty);
    }
    Ok((fixed, anchor_keys))
}

/// The linearisation machinery of one problem structure.
pub(crate) struct System {
    pub layout: SystemLayout,
    pub anchors: Vec<Key>,
    /// Scratch for one factor's whitened residual (the largest factor's size).
    residual: Vec<f64>,
    /// Scratch for one factor's whitened Jacobian (the largest factor's size).
    jacobian: Vec<f64>,
    /// `g = J^T W r` (the cost's gradient).
    pub gradient: Vec<f64>,
    backend: Backend,
    dims: Vec<usize>,
    /// Scalar column to variable slot.
    column_var: Vec<usize>,
}

/// What the linear solver factors, and the values it is given.
enum Backend {
    Normal(NormalEquations),
    LeastSquares(WhitenedJacobian),
}

/// `H = J^T W J` for a [`LinearSolver`].
struct NormalEquations {
    solver: Box<dyn LinearSolver>,
    /// `H` values (lower triangle, pattern of the system layout); undamped
    /// except within a damped solve, which adds the damping to the diagonal
    /// for the factorisation and restores it from `diagonal` afterwards.
    hessian: Vec<f64>,
    /// The undamped diagonal of `H` while a damped solve factorises.
    diagonal: Vec<f64>,
}

/// `W^(1/2) J` and `-W^(1/2) r` for a [`LeastSquaresSolver`]: the rows of a
/// factor with IRLS weight `w` are scaled by `sqrt(w)`, so that
/// `J^T W J = H` and `J^T W r = g`.
struct WhitenedJacobian {
    solver: Box<dyn LeastSquaresSolver>,
    layout: JacobianLayout,
    /// Values of the pattern of `layout` (the rows of `J`).
    values: Vec<f64>,
    /// `-W^(1/2) r`, one entry per row.
    rhs: Vec<f64>,
    /// The damping rows' diagonal, `sqrt` of the damping added to `H`.
    damping: Vec<f64>,
}

impl System {
    pub fn new(
        problem: &Problem,
        gauge: Gauge,
        kind: LinearSolverKind,
    ) -> Result<Self, SmootherError> {
        let (fixed, anchors) = resolve_gauge(problem, gauge)?;
        Self::build(problem, fixed, anchors, kind)
    }

    /// The system the marginals use: the problem's fixed variables plus the
    /// anchors of its last solve, or of the default gauge if it has none.
    pub fn for_marginals(problem: &Problem, kind: LinearSolverKind) -> Result<Self, SmootherError> {
        let Some(anchors) = &problem.anchored else {
            return Self::new(problem, Gauge::default(), kind);
        };
        let mut fixed = problem.fixed.clone();
        for &key in anchors {
            let slot = problem
                .values
                .slot(key)
                .ok_or(SmootherError::UnknownVariable(key))?;
            fixed[slot] = true;
        }
        Self::build(problem, fixed, anchors.clone(), kind)
    }

    fn build(
        problem: &Problem,
        fixed: Vec<bool>,
        anchors: Vec<Key>,
        kind: LinearSolverKind,
    ) -> Result<Self, SmootherError> {
        let dims: Vec<usize> = (0..problem.values.len())
            .map(|s| problem.values.stored(s).dim())
            .collect();
        let slot_refs: Vec<&[usize]> = problem.slots.iter().map(|s| s.as_slice()).collect();
        let order = block_amd_order(dims.len(), &fixed, &slot_refs);
        let layout = SystemLayout::build(&dims, &fixed, &slot_refs, &order);
        let (mut r, mut j) = (0, 0);
        for f in &problem.factors {
            let total: usize = f.key_dims().iter().sum();
            r = r.max(f.residual_dim());
            j = j.max(f.residual_dim() * total);
        }
        let mut column_var = vec![0; layout.dim];
        for (s, col) in layout.var_col.iter().enumerate() {
            if let Some(c) = col {
                column_var[*c..*c + dims[s]].fill(s);
            }
        }
        let analysis_error = |e| SmootherError::Linear(format!("{e:?}"));
        let backend = match kind.build() {
            SolverBackend::Normal(mut solver) => {
                solver
                    .analyze(layout.pattern.as_ref())
                    .map_err(analysis_error)?;
                let nnz = layout.pattern.row_idx().len();
                Backend::Normal(NormalEquations {
                    solver,
                    hessian: vec![0.0; nnz],
                    diagonal: vec![0.0; layout.dim],
                })
            }
            SolverBackend::LeastSquares(mut solver) => {
                let residual_dims: Vec<usize> =
                    problem.factors.iter().map(|f| f.residual_dim()).collect();
                let jacobian = JacobianLayout::build(
                    &dims,
                    &layout.var_col,
                    &slot_refs,
                    &residual_dims,
                    layout.dim,
                );
                solver
                    .analyze(jacobian.pattern.as_ref())
                    .map_err(analysis_error)?;
                Backend::LeastSquares(WhitenedJacobian {
                    solver,
                    values: vec![0.0; jacobian.pattern.row_idx().len()],
                    rhs: vec![0.0; jacobian.rows],
                    damping: vec![0.0; layout.dim],
                    layout: jacobian,
                })
            }
        };
        Ok(Self {
            gradient: vec![0.0; layout.dim],
            layout,
            anchors,
            residual: vec![0.0; r],
            jacobian: vec![0.0; j],
            backend,
            dims,
            column_var,
        })
    }

    /// Scalar dimension of the system.
    pub fn dim(&self) -> usize {
        self.layout.dim
    }

    /// The keys of the variables whose columns include `column` (for reports).
    pub fn variables_at(&self, problem: &Problem, column: usize) -> Vec<Key> {
        self.column_var
            .get(column)
            .and_then(|&s| problem.values.key_at(s))
            .into_iter()
            .collect()
    }

    /// Linearises every factor at `values` and assembles `g` and `H` (or
    /// the whitened Jacobian); returns the cost at `values`.
    pub fn linearize(&mut self, problem: &Problem, values: &Values) -> Result<f64, SmootherError> {
        if let Backend::Normal(normal) = &mut self.backend {
            normal.hessian.fill(0.0);
        }
        self.gradient.fill(0.0);
        let mut cost = 0.0;
        for (i, factor) in problem.factors.iter().enumerate() {
            let slots = &problem.slots[i];
            let rows = factor.residual_dim();
            let total: usize = factor.key_dims().iter().sum();
            let res = &mut self.residual[..rows];
            let jac = &mut self.jacobian[..rows * total];
            factor
                .linearize(values, slots, res, jac)
                .map_err(|ResidualError::WrongType(k)| {
                    crate::problem::wrong_type(factor.as_ref(), problem.factor_ref(i), k)
                })?;
            let e2: f64 = res.iter().map(|v| v * v).sum();
            if !e2.is_finite() || jac.iter().any(|v| !v.is_finite()) {
                let what = if e2.is_finite() {
                    "Jacobian"
                } else {
                    "residual"
                };
                return Err(SmootherError::NonFiniteFactor {
                    factor: problem.factor_ref(i),
                    what,
                });
            }
            let (c, w) = match factor.kernel() {
                Some(k) => (k.loss(e2), k.weight(e2)),
                None => (0.5 * e2, 1.0),
            };
            cost += c;
            let mut normal = match &mut self.backend {
                Backend::Normal(normal) => Some(normal),
                Backend::LeastSquares(ls) => {
                    // Every row is rewritten, zero-weighted ones included.
                    ls.layout
                        .write_factor(i, jac, res, w.sqrt(), &mut ls.values, &mut ls.rhs);
                    None
                }
            };
            if w == 0.0 {
                continue;
            }
            let dims = factor.key_dims();
            let mut pair = self.layout.block_start[i];
            let mut a0 = 0;
            for (a, &sa) in slots.iter().enumerate() {
                if let Some(col) = self.layout.var_col[sa] {
                    for k in 0..dims[a] {
                        let column = &jac[(a0 + k) * rows..(a0 + k + 1) * rows];
                        let dot: f64 = column.iter().zip(res.iter()).map(|(x, y)| x * y).sum();
                        self.gradient[col + k] += w * dot;
                    }
                }
                if let Some(normal) = normal.as_deref_mut() {
                    let mut b0 = a0;
                    for b in a..slots.len() {
                        if let Some(slot) = &self.layout.blocks[pair] {
                            self.layout.add_block(
                                &mut normal.hessian,
                                slot,
                                jac,
                                rows,
                                (a0, dims[a]),
                                (b0, dims[b]),
                                w,
                            );
                        }
                        pair += 1;
                        b0 += dims[b];
                    }
                }
                a0 += dims[a];
            }
        }
        Ok(cost)
    }

    /// Solves `(H + lambda I) dx = -g` into `dx`.
    pub fn solve_damped(&mut self, lambda: f64, dx: &mut [f64]) -> Result<(), FactorizationError> {
        self.damp_and_solve(lambda, None, dx)
    }

    /// Solves `(H + lambda I) dx = -g`, or with `lambda` times
    /// `max(H_ii, min_diagonal)` on the diagonal when `min_diagonal` is
    /// given, into `dx`. The normal-equation path adds the damping to the
    /// diagonal of `H` in place, factorises it and restores the saved
    /// undamped diagonal (exactly, whatever the outcome); the
    /// least-squares path stacks the square roots of the damping under the
    /// whitened Jacobian (no rows when `lambda` is zero) and factorises that.
    fn damp_and_solve(
        &mut self,
        lambda: f64,
        min_diagonal: Option<f64>,
        dx: &mut [f64],
    ) -> Result<(), FactorizationError> {
        match &mut self.backend {
            Backend::Normal(normal) => {
                if lambda != 0.0 {
                    for (saved, &d) in normal.diagonal.iter_mut().zip(&self.layout.diagonal) {
                        *saved = normal.hessian[d];
                        normal.hessian[d] += match min_diagonal {
                            Some(min) => lambda * saved.max(min),
                            None => lambda,
                        };
                    }
                }
                let matrix = SparseColMatRef::new(self.layout.pattern.as_ref(), &normal.hessian);
                let factorized = normal.solver.factorize(matrix);
                if lambda != 0.0 {
                    for (&saved, &d) in normal.diagonal.iter().zip(&self.layout.diagonal) {
                        normal.hessian[d] = saved;
                    }
                }
                factorized?;
                for (x, g) in dx.iter_mut().zip(&self.gradient) {
                    *x = -g;
                }
                normal.solver.solve_in_place(dx, 1);
            }
            Backend::LeastSquares(ls) => {
                let damping = if lambda == 0.0 {
                    None
                } else {
                    match min_diagonal {
                        Some(min) => {
                            ls.layout.squared_column_norms(&ls.values, &mut ls.damping);
                            for d in &mut ls.damping {
                                *d = (lambda * d.max(min)).sqrt();
                            }
                        }
                        None => ls.damping.fill(lambda.sqrt()),
                    }
                    Some(&ls.damping[..])
                };
                let rows = SparseColMatRef::new(ls.layout.pattern.as_ref(), &ls.values);
                ls.solver.solve(rows, damping, &ls.rhs, dx)?;
            }
        }
        if let Some(column) = dx.iter().position(|v| !v.is_finite()) {
            return Err(FactorizationError::NotPositiveDefinite { column });
        }
        Ok(())
    }

    /// Solves `H X = B` for `ncols` columns with the current factorisation
    /// of the normal equations; a least-squares solver keeps none.
    pub fn solve_columns(&mut self, rhs: &mut [f64], ncols: usize) -> Result<(), SmootherError> {
        match &mut self.backend {
            Backend::Normal(normal) => {
                normal.solver.solve_in_place(rhs, ncols);
                Ok(())
            }
            Backend::LeastSquares(_) => Err(SmootherError::Linear(
                "solving with H needs a normal-equation solver".into(),
            )),
        }
    }

    /// `dx^T H dx` with the undamped `H`.
    pub fn quadratic_form(&self, dx: &[f64]) -> f64 {
        let hessian = match &self.backend {
            Backend::Normal(normal) => &normal.hessian,
            Backend::LeastSquares(ls) => {
                return ls.layout.squared_norm_of_product(&ls.values, dx);
            }
        };
        let col_ptr = self.layout.pattern.col_ptr();
        let row_idx = self.layout.pattern.row_idx();
        let mut total = 0.0;
        for c in 0..self.layout.dim {
            let range = col_ptr[c]..col_ptr[c + 1];
            for (&r, &h) in row_idx[range.clone()].iter().zip(&hessian[range]) {
                let v = h * dx[r] * dx[c];
                total += if r == c { v } else { 2.0 * v };
            }
        }
        total
    }

    /// The decrease of the linearised cost for the step `dx`:
    /// `-g.dx - 0.5 dx^T H dx`.
    pub fn model_decrease(&self, dx: &[f64]) -> f64 {
        let gd: f64 = self.gradient.iter().zip(dx).map(|(g, d)| g * d).sum();
        -gd - 0.5 * self.quadratic_form(dx)
    }

    /// `values (+) dx` for the free variables.
    pub fn retract(&self, values: &Values, dx: &[f64]) -> Values {
        let mut out = values.clone();
        for (s, col) in self.layout.var_col.iter().enumerate() {
            if let Some(c) = col {
                out.retract_at(s, &dx[*c..*c + self.dims[s]]);
            }
        }
        out
    }

    /// The tangent dimension and first column of a variable slot.
    pub fn columns_of(&self, slot: usize) -> Option<(usize, usize)> {
        self.layout.var_col[slot].map(|c| (c, self.dims[slot]))
    }

    /// The undamped `H` as a sparse matrix view (lower triangle), when the
    /// normal equations are assembled.
    pub fn hessian_matrix(&self) -> Option<SparseColMatRef<'_, usize, f64>> {
        match &self.backend {
            Backend::Normal(normal) => Some(SparseColMatRef::new(
                self.layout.pattern.as_ref(),
                &normal.hessian,
            )),
            Backend::LeastSquares(_) => None,
        }
    }
}

impl System {
    /// Solves `(H + lambda diag(max(H_ii, min_diagonal))) dx = -g` into `dx`.
    pub fn solve_diagonally_damped(
        &mut self,
        lambda: f64,
        min_diagonal: f64,
        dx: &mut [f64],
    ) -> Result<(), FactorizationError> {
        self.damp_and_solve(lambda, Some(min_diagonal), dx)
    }
}

/// The linearised system of a problem, exposed for benchmarks and tools:
/// the block layout and symbolic factorisation are built once by
/// [`LinearSystem::new`]; each [`LinearSystem::linearize`] refills `H` (or
/// the whitened Jacobian, for [`LinearSolverKind::Qr`]) and `g` in place and
/// each [`LinearSystem::solve_step`] refactorises numerically.
pub struct LinearSystem {
    inner: System,
    step: Vec<f64>,
}

impl LinearSystem {
    /// Resolves the gauge, orders the variables and analyses the pattern.
    pub fn new(
        problem: &Problem,
        gauge: Gauge,
        kind: LinearSolverKind,
    ) -> Result<Self, SmootherError> {
        let inner = System::new(problem, gauge, kind)?;
        let step = vec![0.0; inner.dim()];
        Ok(Self { inner, step })
    }
    /// Scalar dimension (free tangent dimensions).
    pub fn dim(&self) -> usize {
        self.inner.dim()
    }
    /// Variables held fixed to remove gauge freedoms.
    pub fn anchors(&self) -> &[Key] {
        &self.inner.anchors
    }
    /// Linearises at the problem's current values; returns the cost there.
    pub fn linearize(&mut self, problem: &Problem) -> Result<f64, SmootherError> {
        self.inner.linearize(problem, &problem.values)
    }
    /// Solves `(H + lambda I) dx = -g`; the step is in the system's
    /// (permuted) column order.
    pub fn solve_step(&mut self, lambda: f64) -> Result<&[f64], FactorizationError> {
        self.inner.solve_damped(lambda, &mut self.step)?;
        Ok(&self.step)
    }
}

impl System {
    /// Free variables whose own diagonal block of `H` is singular (smallest
    /// eigenvalue at most `1e-10` times the largest): what the factors on
    /// them cannot determine even with every other variable known.
    pub fn deficient_variables(&self, problem: &Problem) -> Vec<Key> {
        let width = self.dims.iter().copied().max().unwrap_or(0);
        // Entry (k, l) of the block of the variable whose first column is c
        // at (c + k) * width + l.
        let mut blocks = vec![0.0; self.layout.dim * width];
        match &self.backend {
            Backend::Normal(normal) => {
                for (slot, col) in self.layout.var_col.iter().enumerate() {
                    let Some(start) = *col else { continue };
                    let d = self.dims[slot];
                    for k in 0..d {
                        for l in 0..d {
                            let (hi, lo) = if l >= k { (l, k) } else { (k, l) };
                            blocks[(start + k) * width + l] =
                                normal.hessian[self.layout.diagonal[start + lo] + (hi - lo)];
                        }
                    }
                }
            }
            Backend::LeastSquares(ls) => {
                ls.layout
                    .add_diagonal_blocks(&ls.values, width, &mut blocks);
            }
        }
        let mut out = Vec::new();
        for (slot, col) in self.layout.var_col.iter().enumerate() {
            let Some(start) = *col else { continue };
            let d = self.dims[slot];
            let block = nalgebra::DMatrix::from_fn(d, d, |r, c| blocks[(start + r) * width + c]);
            let eig = block.symmetric_eigenvalues();
            let max = eig.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let min = eig.iter().fold(f64::INFINITY, |m, &v| m.min(v));
            if max == 0.0 || min <= 1e-10 * max {
                out.extend(problem.values.key_at(slot));
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::factors::{Between, Between2Factor};
    use diptych_core::{Value, VarId};
    use diptych_geometry::Se2;
    use diptych_models::Gaussian;

    /// A loop of four poses, perturbed off its measurements.
    fn square_loop() -> Problem {
        let values: Values = [
            (0.0, 0.0, 0.0),
            (1.1, 0.1, 1.5),
            (0.9, 1.2, 3.0),
            (-0.1, 0.8, -1.6),
        ]
        .iter()
        .enumerate()
        .map(|(i, &(x, y, t))| (VarId::Pose(i as u64), Value::Pose2(Se2::new(x, y, t))))
        .collect();
        let mut problem = Problem::new(values);
        let z = Se2::new(1.0, 0.0, std::f64::consts::FRAC_PI_2);
        for i in 0..4u64 {
            let noise = Gaussian::from_sigmas([0.1, 0.2, 0.05]).expect("noise");
            let factor = Between2Factor::new(
                VarId::Pose(i),
                VarId::Pose((i + 1) % 4),
                Between::new(z),
                noise,
            );
            problem.add_factor(Box::new(factor)).expect("factor");
        }
        problem
    }

    /// `H x` for the lower triangle `hessian` of the system's pattern.
    fn hessian_times(system: &System, x: &[f64]) -> Vec<f64> {
        let h = system.hessian_matrix().expect("normal equations");
        let mut out = vec![0.0; x.len()];
        for c in 0..h.ncols() {
            for (r, &v) in h.row_idx_of_col(c).zip(h.val_of_col(c)) {
                out[r] += v * x[c];
                if r != c {
                    out[c] += v * x[r];
                }
            }
        }
        out
    }

    #[test]
    fn damped_solves_leave_the_undamped_hessian_intact() {
        let problem = square_loop();
        let mut system =
            System::new(&problem, Gauge::AnchorFirstPose, LinearSolverKind::Cholesky).unwrap();
        system.linearize(&problem, problem.values()).unwrap();
        let before = system.hessian_matrix().unwrap().val().to_vec();
        let n = system.dim();
        let diagonal: Vec<f64> = system.layout.diagonal.iter().map(|&d| before[d]).collect();
        let mut dx = vec![0.0; n];
        for lambda in [0.0, 1e-3, 10.0] {
            system.solve_damped(lambda, &mut dx).unwrap();
            assert_eq!(system.hessian_matrix().unwrap().val(), &before[..]);
            let hx = hessian_times(&system, &dx);
            for i in 0..n {
                let lhs = hx[i] + lambda * dx[i];
                assert!((lhs + system.gradient[i]).abs() <= 1e-9 * (1.0 + lhs.abs()));
            }
            system
                .solve_diagonally_damped(lambda, 1e-6, &mut dx)
                .unwrap();
            assert_eq!(system.hessian_matrix().unwrap().val(), &before[..]);
            let hx = hessian_times(&system, &dx);
            for i in 0..n {
                let lhs = hx[i] + lambda * diagonal[i].max(1e-6) * dx[i];
                assert!((lhs + system.gradient[i]).abs() <= 1e-9 * (1.0 + lhs.abs()));
            }
        }
    }
}
