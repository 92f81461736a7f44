//! The objective's quadratic form restricted to the tangent space of
//! `St(d, r)^n`, in coordinates, as one sparse matrix: the trust region's
//! preconditioner.
//!
//! # Coordinates
//! At a point `X` every block `X_i` (`d x r`, orthonormal rows) has the
//! tangent basis
//! - `G_s X_i` for the `d (d - 1) / 2` generators `G_s` of `so(d)` (`d = 2`:
//!   `G = [[0, -1], [1, 0]]`; `d = 3`: `G_s = [e_s]_x`), squared norm 2;
//! - `e_a n_l^T` for `a < d` and the `r - d` rows `n_l` of an orthonormal
//!   basis `N_i` of the complement of `X_i`'s row space, squared norm 1.
//!
//! They are orthogonal and span `{V_i : sym(V_i X_i^T) = 0}`. With
//! coordinates `theta_i` (`k = d (d - 1) / 2 + d (r - d)` per block), column
//! `c` of `V_i` is `E_ic theta_i`, `E_ic` the `d x k` matrix of the basis
//! vectors' column `c`; `E_c` is block diagonal of the `E_ic`.
//!
//! # Matrix
//! The form `sum_c v_c^T (Q + mu I) v_c` with `v_c = E_c theta` is the Schur
//! complement in `theta` of the sparse
//! `H = [[I_r (x) L_r, [B_r E_1; ...; B_r E_r]], [.., sum_c E_c^T (A + mu I) E_c]]`
//! over the unknowns `(p_1, ..., p_r, theta)` (one translation column `p_c`
//! per column of `X`), since `Q = A - B_r^T L_r^-1 B_r`; `H` is positive
//! definite for `mu > 0`. At rank `d` it has the sparsity of the pose graph's
//! Gauss-Newton matrix (`d + d (d - 1) / 2` unknowns per pose).
//!
//! The preconditioner `V -> E_c (H^-1 [0; sum_c E_c^T v_c])_theta` is the
//! exact inverse of the tangent restriction of `Q + mu I`: for tangent `V` it
//! returns the tangent `Z` with `P_X((Q + mu I) Z) = V` (independent of the
//! basis chosen). The pattern of `H` depends on the graph and `r` only: its
//! ordering and symbolic factorisation are computed once per rank, and each
//! point needs one numeric factorisation.

use crate::error::CertifyError;
use crate::problem::Problem;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, LltRef, SymbolicCholesky, SymmetricOrdering,
    factorize_symbolic_cholesky,
};
use faer::sparse::{Argsort, Pair, SparseColMat, SymbolicSparseColMat};
use faer::{Conj, Mat, MatRef, Par, Side};
use std::collections::BTreeMap;

/// The matrix `H` of one rank with its symbolic factorisation; see the
/// module documentation.
pub struct TangentSystem {
    d: usize,
    r: usize,
    k: usize,
    m: usize,
    pattern: SymbolicSparseColMat<usize>,
    argsort: Argsort<usize>,
    entries: usize,
    blocks: Blocks,
    symbolic: SymbolicCholesky<usize>,
}

/// A factor of `H` at one point: applies the preconditioner.
pub struct TangentFactor<'a> {
    symbolic: &'a SymbolicCholesky<usize>,
    values: Vec<f64>,
    basis: Vec<f64>,
    d: usize,
    r: usize,
    k: usize,
    m: usize,
}

/// Tangent coordinates per block at rank `r` in dimension `d`.
fn coordinates(d: usize, r: usize) -> usize {
    d * (d - 1) / 2 + d * (r - d)
}

/// The `d x k` matrices `E_ic` of block `x_i` (`d x r`, orthonormal rows),
/// stored at `((c * d + a) * k + s)`.
fn block_basis(x: MatRef<'_, f64>, row: usize, d: usize, out: &mut [f64]) {
    let r = x.ncols();
    let k = coordinates(d, r);
    let xi = |a: usize, c: usize| x[(row + a, c)];
    let complement = complement_rows(x, row, d);
    for c in 0..r {
        let at = |a: usize, s: usize| (c * d + a) * k + s;
        if d == 2 {
            // G x_c with G = [[0, -1], [1, 0]].
            out[at(0, 0)] = -xi(1, c);
            out[at(1, 0)] = xi(0, c);
        } else {
            // [e_s]_x x_c = e_s x x_c.
            let v = [xi(0, c), xi(1, c), xi(2, c)];
            for s in 0..3 {
                let (p, q) = ((s + 1) % 3, (s + 2) % 3);
                out[at(s, s)] = 0.0;
                out[at(q, s)] = v[p];
                out[at(p, s)] = -v[q];
            }
        }
        let rot = d * (d - 1) / 2;
        for a in 0..d {
            for (l, n) in complement.iter().enumerate() {
                for b in 0..d {
                    out[at(b, rot + a * (r - d) + l)] = if a == b { n[c] } else { 0.0 };
                }
            }
        }
    }
}

/// An orthonormal basis of the complement of the row space of the `d x r`
/// block at `row` (Gram-Schmidt over the unit vectors, largest residual
/// first).
fn complement_rows(x: MatRef<'_, f64>, row: usize, d: usize) -> Vec<Vec<f64>> {
    let r = x.ncols();
    let mut rows: Vec<Vec<f64>> = (0..d)
        .map(|a| (0..r).map(|c| x[(row + a, c)]).collect())
        .collect();
    let mut out = Vec::with_capacity(r - d);
    while out.len() < r - d {
        let mut best: Option<Vec<f64>> = None;
        let mut best_norm = -1.0;
        for e in 0..r {
            let mut v: Vec<f64> = (0..r).map(|c| if c == e { 1.0 } else { 0.0 }).collect();
            for _ in 0..2 {
                for b in &rows {
                    let dot: f64 = v.iter().zip(b).map(|(p, q)| p * q).sum();
                    v.iter_mut().zip(b).for_each(|(p, q)| *p -= dot * q);
                }
            }
            let norm = v.iter().map(|p| p * p).sum::<f64>().sqrt();
            if norm > best_norm {
                best_norm = norm;
                best = Some(v);
            }
        }
        let mut v = best.unwrap_or_else(|| vec![0.0; r]);
        v.iter_mut()
            .for_each(|p| *p /= best_norm.max(f64::MIN_POSITIVE));
        rows.push(v.clone());
        out.push(v);
    }
    out
}

/// The constant data `H` is built from, grouped by blocks.
struct Blocks {
    /// Lower-triangle entries of `L_r`.
    l: Vec<(usize, usize, f64)>,
    /// `(node, i, B_r[node, d i .. d i + d])`.
    b: Vec<(usize, usize, Vec<f64>)>,
    /// `(i, j, A_ij)` for `i > j` (row-major `d x d`).
    a: Vec<(usize, usize, Vec<f64>)>,
    /// `A_ii` per block (row-major `d x d`, both triangles).
    a_diag: Vec<f64>,
}

impl Blocks {
    fn new(problem: &Problem) -> Self {
        let d = problem.dim();
        let n = problem.poses();
        let m = n - 1;
        let mut l = Vec::new();
        let mut b: BTreeMap<(usize, usize), Vec<f64>> = BTreeMap::new();
        let mut a: BTreeMap<(usize, usize), Vec<f64>> = BTreeMap::new();
        let mut a_diag = vec![0.0; n * d * d];
        for t in problem.k_lower() {
            if t.row < m {
                l.push((t.row, t.col, t.val));
            } else if t.col < m {
                let (i, x) = ((t.row - m) / d, (t.row - m) % d);
                b.entry((t.col, i)).or_insert_with(|| vec![0.0; d])[x] += t.val;
            } else {
                let (u, v) = (t.row - m, t.col - m);
                let (i, x, j, y) = (u / d, u % d, v / d, v % d);
                if i == j {
                    a_diag[(i * d + x) * d + y] += t.val;
                    if x != y {
                        a_diag[(i * d + y) * d + x] += t.val;
                    }
                } else {
                    a.entry((i, j)).or_insert_with(|| vec![0.0; d * d])[x * d + y] += t.val;
                }
            }
        }
        Self {
            l,
            b: b.into_iter().map(|((node, i), v)| (node, i, v)).collect(),
            a: a.into_iter().map(|((i, j), v)| (i, j, v)).collect(),
            a_diag,
        }
    }
}

/// Emits `H`'s lower triangle (row, column, value) in an order that depends
/// on the graph and `r` only. `basis` holds every block's `E_ic`
/// ([`block_basis`]) and `w` a block-diagonal term added to `A`'s diagonal
/// blocks (row-major `d x d` per block: `mu I`).
fn emit_entries(
    blocks: &Blocks,
    d: usize,
    r: usize,
    basis: &[f64],
    w: &[f64],
    emit: &mut dyn FnMut(usize, usize, f64),
) {
    let k = coordinates(d, r);
    let n = blocks.a_diag.len() / (d * d);
    let m = n - 1;
    let theta = |i: usize, s: usize| r * m + k * i + s;
    let e = |i: usize, c: usize, a: usize, s: usize| basis[((i * r + c) * d + a) * k + s];
    // E_i^T M E_j summed over the columns of X, for a row-major d x d M.
    let sandwich = |i: usize, j: usize, mat: &dyn Fn(usize, usize) -> f64, s: usize, q: usize| {
        let mut x = 0.0;
        for c in 0..r {
            for a in 0..d {
                let left = e(i, c, a, s);
                if left == 0.0 {
                    continue;
                }
                let mut t = 0.0;
                for b in 0..d {
                    t += mat(a, b) * e(j, c, b, q);
                }
                x += left * t;
            }
        }
        x
    };
    for &(row, col, val) in &blocks.l {
        for c in 0..r {
            emit(c * m + row, c * m + col, val);
        }
    }
    for (node, i, bv) in &blocks.b {
        for c in 0..r {
            for s in 0..k {
                let v: f64 = (0..d).map(|a| bv[a] * e(*i, c, a, s)).sum();
                emit(theta(*i, s), c * m + node, v);
            }
        }
    }
    for (i, j, av) in &blocks.a {
        let mat = |a: usize, b: usize| av[a * d + b];
        for s in 0..k {
            for q in 0..k {
                emit(theta(*i, s), theta(*j, q), sandwich(*i, *j, &mat, s, q));
            }
        }
    }
    for i in 0..n {
        let mat = |a: usize, b: usize| blocks.a_diag[(i * d + a) * d + b] + w[(i * d + a) * d + b];
        for s in 0..k {
            for q in 0..=s {
                emit(theta(i, s), theta(i, q), sandwich(i, i, &mat, s, q));
            }
        }
    }
}

impl TangentSystem {
    /// The pattern of `H` at rank `r >= d` and its symbolic factorisation.
    pub fn new(problem: &Problem, r: usize) -> Result<Self, CertifyError> {
        let d = problem.dim();
        let n = problem.poses();
        let m = n - 1;
        let k = coordinates(d, r);
        let basis = vec![0.0; n * r * d * k];
        let w = vec![0.0; n * d * d];
        let blocks = Blocks::new(problem);
        let mut pairs = Vec::new();
        emit_entries(&blocks, d, r, &basis, &w, &mut |row, col, _| {
            pairs.push(Pair::new(row, col));
        });
        let size = r * m + k * n;
        let numerical = |e: String| CertifyError::Numerical(format!("tangent system: {e}"));
        let (pattern, argsort) = SymbolicSparseColMat::try_new_from_indices(size, size, &pairs)
            .map_err(|e| numerical(format!("{e:?}")))?;
        // Supernodal whatever the fill: the factor is refactored at every
        // outer iteration, and on these graphs the supernodal kernels are
        // several times faster than the simplicial ones.
        let symbolic = factorize_symbolic_cholesky(
            pattern.as_ref(),
            Side::Lower,
            SymmetricOrdering::Amd,
            CholeskySymbolicParams {
                supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SUPERNODAL,
                ..Default::default()
            },
        )
        .map_err(|e| numerical(format!("{e:?}")))?;
        Ok(Self {
            d,
            r,
            k,
            m,
            pattern,
            argsort,
            entries: pairs.len(),
            blocks,
            symbolic,
        })
    }

    /// Rank `r` of the system.
    pub fn rank(&self) -> usize {
        self.r
    }

    /// The factor of `H` at `x` (`dn x r`, a point of `St(d, r)^n`), or
    /// `None` when `H` is not numerically positive definite.
    pub fn factor(
        &self,
        problem: &Problem,
        x: MatRef<'_, f64>,
        mu: f64,
    ) -> Option<TangentFactor<'_>> {
        let (d, r, k) = (self.d, self.r, self.k);
        let n = problem.poses();
        let mut basis = vec![0.0; n * r * d * k];
        for (i, chunk) in basis.chunks_mut(r * d * k).enumerate() {
            block_basis(x, d * i, d, chunk);
        }
        let mut w = vec![0.0; n * d * d];
        for i in 0..n {
            for a in 0..d {
                w[(i * d + a) * d + a] += mu;
            }
        }
        let mut values = Vec::with_capacity(self.entries);
        emit_entries(&self.blocks, d, r, &basis, &w, &mut |_, _, v| {
            values.push(v)
        });
        let h =
            SparseColMat::new_from_argsort(self.pattern.clone(), &self.argsort, &values).ok()?;
        let mut factor = vec![0.0; self.symbolic.len_val()];
        let mut stack = MemBuffer::try_new(
            self.symbolic
                .factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()),
        )
        .ok()?;
        let llt = self
            .symbolic
            .factorize_numeric_llt(
                &mut factor,
                h.as_ref(),
                Side::Lower,
                Default::default(),
                Par::Seq,
                MemStack::new(&mut stack),
                Default::default(),
            )
            .is_ok();
        if !llt {
            return None;
        }
        Some(TangentFactor {
            symbolic: &self.symbolic,
            values: factor,
            basis,
            d,
            r,
            k,
            m: self.m,
        })
    }
}

impl TangentFactor<'_> {
    /// The preconditioned tangent vector `E (H^-1 [0; E^T v])_theta` for
    /// `v` (`dn x r`).
    pub fn apply(&self, v: MatRef<'_, f64>) -> Mat<f64> {
        let (d, r, k, m) = (self.d, self.r, self.k, self.m);
        let n = v.nrows() / d;
        let e = |i: usize, c: usize, a: usize, s: usize| self.basis[((i * r + c) * d + a) * k + s];
        let mut rhs = Mat::<f64>::zeros(r * m + k * n, 1);
        for i in 0..n {
            for s in 0..k {
                let mut g = 0.0;
                for c in 0..r {
                    for a in 0..d {
                        g += e(i, c, a, s) * v[(d * i + a, c)];
                    }
                }
                rhs[(r * m + k * i + s, 0)] = g;
            }
        }
        let mut stack = MemBuffer::new(self.symbolic.solve_in_place_scratch::<f64>(1, Par::Seq));
        LltRef::new(self.symbolic, &self.values).solve_in_place_with_conj(
            Conj::No,
            rhs.as_mut(),
            Par::Seq,
            MemStack::new(&mut stack),
        );
        Mat::from_fn(v.nrows(), r, |row, c| {
            let (i, a) = (row / d, row % d);
            (0..k)
                .map(|s| e(i, c, a, s) * rhs[(r * m + k * i + s, 0)])
                .sum()
        })
    }
}
