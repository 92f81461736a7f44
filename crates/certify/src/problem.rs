//! The SE-Sync problem of a pose graph and its rotation-only reduction.
//!
//! # Model and weights
//! Every pose-pose measurement `z_ij = (R_ij, t_ij) ~ T_i^-1 T_j` (poses are
//! `world_from_body`) gets two scalar weights, computed from its information
//! matrix exactly as SE-Sync does for g2o input, with the information read as
//! stored in the file (the default, GTSAM-style reading; the diagonal blocks
//! only, cross blocks are ignored):
//! - SE2, information over `[x, y, theta]`: `tau = 2 / tr(Omega_t^-1)` with
//!   `Omega_t` the 2x2 translation block, `kappa = Omega_theta_theta`.
//! - SE3, information over `[omega, v]`: `tau = 3 / tr(Omega_t^-1)` with
//!   `Omega_t` the 3x3 translation block, `kappa = 3 / (2 tr(Omega_R^-1))`
//!   with `Omega_R` the 3x3 rotation block.
//!
//! The objective (SE-Sync's Problem 1, no factor 1/2) is
//! `F(R, t) = sum_ij kappa_ij |R_j - R_i R_ij|_F^2 + tau_ij |t_j - t_i - R_i t_ij|^2`.
//!
//! # Matrices
//! The rotations are stacked transposed, `X = [R_1^T; ...; R_n^T]` (`dn x d`;
//! relaxations use `dn x r` with every `d x r` block having orthonormal
//! rows), and the translations as rows `P = [t_1^T; ...; t_n^T]`. Then
//! `F = tr([P; X]^T M [P; X])` with the sparse data matrix
//! `M = [[L_tau, B], [B^T, A]]`: `L_tau` the `tau`-weighted graph Laplacian,
//! `A = L_rho + Sigma` with `L_rho` the rotational connection Laplacian
//! (`kappa I` on the diagonal blocks, `-kappa R_ij` at block `(i, j)`) and
//! `Sigma` block diagonal (`sum tau t_ij t_ij^T` at block `(i, i)`), and the
//! coupling `B` (`+tau t_ij^T` in row `i`, `-tau t_ij^T` in row `j`, both at
//! block `i`'s columns). Fixing the gauge `t_1 = 0` removes the first
//! translation row: `L_r`, `B_r`. Minimising over the translations in closed
//! form leaves the rotation-only form
//! `Q = A - B_r^T L_r^-1 B_r` (dense in general, never formed: products use a
//! sparse Cholesky of `L_r`), and the optimal translations are
//! `P_r = -L_r^-1 B_r X`. The sparse matrix `K = [[L_r, B_r], [B_r^T, A]]`
//! has `Q` as its Schur complement, which is how the certificate and the
//! preconditioner factor `Q`-based matrices without forming `Q`.

use crate::error::CertifyError;
use diptych_core::graph_ops::{connected_components, factor_type_name};
use diptych_core::{FactorKind, PoseGraph, Value, VarId};
use diptych_geometry::{Se2, Se3, So2, So3};
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::matmul::sparse_dense_matmul;
use faer::sparse::linalg::solvers::Llt;
use faer::sparse::{SparseColMat, Triplet};
use faer::{Accum, Mat, MatRef, Par, Side};
use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};
use std::collections::{BTreeMap, BTreeSet};

/// One pose-pose measurement with SE-Sync's weights.
#[derive(Clone, Debug, PartialEq)]
pub struct Measurement {
    /// Index of the observing pose.
    pub i: usize,
    /// Index of the observed pose.
    pub j: usize,
    /// Measured relative rotation `R_ij` (`d x d`, row-major).
    pub rotation: Vec<f64>,
    /// Measured relative translation `t_ij` (metres).
    pub translation: Vec<f64>,
    /// Rotational weight `kappa`.
    pub kappa: f64,
    /// Translational weight `tau`.
    pub tau: f64,
}

impl Measurement {
    fn r(&self, d: usize, row: usize, col: usize) -> f64 {
        self.rotation[row * d + col]
    }
}

/// A pose estimate of every pose of the problem, in index order.
#[derive(Clone, Debug, PartialEq)]
pub struct Poses {
    /// Dimension (2 or 3).
    pub d: usize,
    /// Rotation `R_i` per pose, `d x d`.
    pub rotations: Vec<Mat<f64>>,
    /// Translation `t_i` per pose (metres).
    pub translations: Vec<Vec<f64>>,
}

/// The SE-Sync problem of a pose graph; see the module documentation.
pub struct Problem {
    d: usize,
    ids: Vec<u64>,
    measurements: Vec<Measurement>,
    a: SparseColMat<usize, f64>,
    b: SparseColMat<usize, f64>,
    bt: SparseColMat<usize, f64>,
    l_r: Llt<usize, f64>,
    k_lower: Vec<Triplet<usize, usize, f64>>,
}

fn location(line: Option<usize>, index: usize) -> String {
    match line {
        Some(l) => format!("line {l}"),
        None => format!("factor {index}"),
    }
}

/// `tr(M^-1)` of a symmetric positive-definite block, or why not.
fn trace_of_inverse<const N: usize>(
    m: &nalgebra::SMatrix<f64, N, N>,
    which: &str,
) -> Result<f64, String> {
    if !m.iter().all(|v| v.is_finite()) {
        return Err(format!("the {which} information block is not finite"));
    }
    let chol = nalgebra::Cholesky::new(*m)
        .ok_or_else(|| format!("the {which} information block is not positive definite"))?;
    Ok(chol.inverse().trace())
}

impl Problem {
    /// Builds the problem of a pose graph of SE2 or SE3 between factors.
    ///
    /// Errors: landmarks, priors or other non pose-pose factors, mixed
    /// dimensions, self loops, information blocks that are not positive
    /// definite, fewer than two poses, a disconnected graph.
    pub fn from_graph(graph: &PoseGraph) -> Result<Self, CertifyError> {
        let mut dim = None;
        let mut raw = Vec::new();
        for (index, factor) in graph.factors.iter().enumerate() {
            let loc = || location(factor.line, index);
            let (this_dim, from, to, rotation, translation, kappa, tau) = match &factor.kind {
                FactorKind::Between2 {
                    from,
                    to,
                    z,
                    information,
                } => {
                    let info_t: Matrix2<f64> = information.fixed_view::<2, 2>(0, 0).into_owned();
                    let tr = trace_of_inverse(&info_t, "translation").map_err(|reason| {
                        CertifyError::BadMeasurement {
                            location: loc(),
                            reason,
                        }
                    })?;
                    let kappa = information[(2, 2)];
                    let m = z.rotation.matrix();
                    (
                        2,
                        *from,
                        *to,
                        vec![m[(0, 0)], m[(0, 1)], m[(1, 0)], m[(1, 1)]],
                        vec![z.translation.x, z.translation.y],
                        kappa,
                        2.0 / tr,
                    )
                }
                FactorKind::Between3 {
                    from,
                    to,
                    z,
                    information,
                } => {
                    let info_r: Matrix3<f64> = information.fixed_view::<3, 3>(0, 0).into_owned();
                    let info_t: Matrix3<f64> = information.fixed_view::<3, 3>(3, 3).into_owned();
                    let bad = |reason| CertifyError::BadMeasurement {
                        location: loc(),
                        reason,
                    };
                    let tr_t = trace_of_inverse(&info_t, "translation").map_err(bad)?;
                    let tr_r = trace_of_inverse(&info_r, "rotation").map_err(bad)?;
                    let m = z.rotation.matrix();
                    (
                        3,
                        *from,
                        *to,
                        (0..9).map(|k| m[(k / 3, k % 3)]).collect(),
                        z.translation.iter().copied().collect(),
                        3.0 / (2.0 * tr_r),
                        3.0 / tr_t,
                    )
                }
                other => {
                    return Err(CertifyError::UnsupportedFactor {
                        location: loc(),
                        what: factor_type_name(other),
                    });
                }
            };
            if !(kappa.is_finite() && kappa > 0.0 && tau.is_finite() && tau > 0.0) {
                return Err(CertifyError::BadMeasurement {
                    location: loc(),
                    reason: format!("weights kappa = {kappa}, tau = {tau} are not positive"),
                });
            }
            if *dim.get_or_insert(this_dim) != this_dim {
                return Err(CertifyError::MixedDimensions { location: loc() });
            }
            let (VarId::Pose(a), VarId::Pose(b)) = (from, to) else {
                return Err(CertifyError::UnsupportedFactor {
                    location: loc(),
                    what: "a factor on a landmark",
                });
            };
            if a == b {
                return Err(CertifyError::BadMeasurement {
                    location: loc(),
                    reason: format!("a self loop on pose {a}"),
                });
            }
            raw.push((a, b, rotation, translation, kappa, tau));
        }
        if let Some(id) = graph.values.keys().find_map(|k| match k {
            VarId::Landmark(l) => Some(*l),
            VarId::Pose(_) => None,
        }) {
            return Err(CertifyError::UnsupportedFactor {
                location: format!("landmark {id}"),
                what: "a landmark variable",
            });
        }
        let mut id_set: BTreeSet<u64> = graph
            .values
            .keys()
            .filter_map(|k| match k {
                VarId::Pose(p) => Some(*p),
                VarId::Landmark(_) => None,
            })
            .collect();
        for (a, b, ..) in &raw {
            id_set.insert(*a);
            id_set.insert(*b);
        }
        if id_set.len() < 2 || raw.is_empty() {
            return Err(CertifyError::TooSmall {
                poses: id_set.len(),
                measurements: raw.len(),
            });
        }
        let components = connected_components(graph);
        if components != 1 {
            return Err(CertifyError::Disconnected { components });
        }
        let ids: Vec<u64> = id_set.into_iter().collect();
        let index: BTreeMap<u64, usize> = ids.iter().enumerate().map(|(k, id)| (*id, k)).collect();
        let measurements = raw
            .into_iter()
            .map(|(a, b, rotation, translation, kappa, tau)| Measurement {
                i: index[&a],
                j: index[&b],
                rotation,
                translation,
                kappa,
                tau,
            })
            .collect();
        Self::from_measurements(dim.unwrap_or(2), ids, measurements)
    }

    /// Builds the problem from measurements over poses `0..ids.len()`
    /// (`ids` are the poses' names in the source). The measurement graph
    /// must be connected.
    pub fn from_measurements(
        d: usize,
        ids: Vec<u64>,
        measurements: Vec<Measurement>,
    ) -> Result<Self, CertifyError> {
        let n = ids.len();
        let dn = d * n;
        let m = n - 1;
        let mut a = Vec::new();
        let mut b = Vec::new();
        let mut l = Vec::new();
        for e in &measurements {
            let (i, j) = (e.i, e.j);
            for r in 0..d {
                a.push(Triplet::new(d * i + r, d * i + r, e.kappa));
                a.push(Triplet::new(d * j + r, d * j + r, e.kappa));
                for c in 0..d {
                    let v = -e.kappa * e.r(d, r, c);
                    a.push(Triplet::new(d * i + r, d * j + c, v));
                    a.push(Triplet::new(d * j + c, d * i + r, v));
                    a.push(Triplet::new(
                        d * i + r,
                        d * i + c,
                        e.tau * e.translation[r] * e.translation[c],
                    ));
                }
            }
            // Translation rows of node 0 are removed (gauge t_0 = 0).
            for (node, sign) in [(i, 1.0), (j, -1.0)] {
                if node > 0 {
                    for c in 0..d {
                        b.push(Triplet::new(
                            node - 1,
                            d * i + c,
                            sign * e.tau * e.translation[c],
                        ));
                    }
                }
            }
            for (p, q, v) in [(i, i, e.tau), (j, j, e.tau), (i, j, -e.tau), (j, i, -e.tau)] {
                if p > 0 && q > 0 {
                    l.push(Triplet::new(p - 1, q - 1, v));
                }
            }
        }
        let build = |rows, cols, t: &[Triplet<usize, usize, f64>]| {
            SparseColMat::<usize, f64>::try_new_from_triplets(rows, cols, t)
                .map_err(|e| CertifyError::Numerical(format!("{e:?}")))
        };
        let a_mat = build(dn, dn, &a)?;
        let b_mat = build(m, dn, &b)?;
        let bt: Vec<_> = b
            .iter()
            .map(|t| Triplet::new(t.col, t.row, t.val))
            .collect();
        let bt_mat = build(dn, m, &bt)?;
        let l_mat = build(m, m, &l)?;
        let l_r = l_mat
            .sp_cholesky(Side::Lower)
            .map_err(|_| CertifyError::Disconnected { components: 2 })?;
        let mut k_lower: Vec<_> = l.iter().filter(|t| t.row >= t.col).copied().collect();
        k_lower.extend(bt.iter().map(|t| Triplet::new(t.row + m, t.col, t.val)));
        k_lower.extend(
            a.iter()
                .filter(|t| t.row >= t.col)
                .map(|t| Triplet::new(t.row + m, t.col + m, t.val)),
        );
        Ok(Self {
            d,
            ids,
            measurements,
            a: a_mat,
            b: b_mat,
            bt: bt_mat,
            l_r,
            k_lower,
        })
    }

    /// Dimension `d` (2 or 3).
    pub fn dim(&self) -> usize {
        self.d
    }

    /// Number of poses `n`.
    pub fn poses(&self) -> usize {
        self.ids.len()
    }

    /// The poses' ids in the source graph, in index order.
    pub fn ids(&self) -> &[u64] {
        &self.ids
    }

    /// The measurements with their weights.
    pub fn measurements(&self) -> &[Measurement] {
        &self.measurements
    }

    /// `Q X` for `X` of `dn` rows (any number of columns).
    pub fn q_product(&self, x: MatRef<'_, f64>) -> Mat<f64> {
        let mut out = Mat::<f64>::zeros(x.nrows(), x.ncols());
        sparse_dense_matmul(
            out.as_mut(),
            Accum::Replace,
            self.a.as_ref(),
            x,
            1.0,
            Par::Seq,
        );
        let mut bx = self.b_times(x);
        self.l_r.solve_in_place(bx.as_mut());
        sparse_dense_matmul(
            out.as_mut(),
            Accum::Add,
            self.bt.as_ref(),
            bx.as_ref(),
            -1.0,
            Par::Seq,
        );
        out
    }

    fn b_times(&self, x: MatRef<'_, f64>) -> Mat<f64> {
        let mut bx = Mat::<f64>::zeros(self.poses() - 1, x.ncols());
        sparse_dense_matmul(
            bx.as_mut(),
            Accum::Replace,
            self.b.as_ref(),
            x,
            1.0,
            Par::Seq,
        );
        bx
    }

    /// `tr(X^T Q X)`: SE-Sync's objective with the translations optimised
    /// out, for rotations (or a relaxation) stacked as `X`.
    pub fn objective(&self, x: MatRef<'_, f64>) -> f64 {
        let qx = self.q_product(x);
        inner(x, qx.as_ref())
    }

    /// Lower triangle of the sparse `K = [[L_r, B_r], [B_r^T, A]]`; see the
    /// module documentation. Its first `n - 1` rows are translations, then
    /// the `dn` rotation rows.
    pub(crate) fn k_lower(&self) -> &[Triplet<usize, usize, f64>] {
        &self.k_lower
    }

    /// Largest absolute row sum of `A`: an upper bound on `lambda_max(Q)`
    /// (Gershgorin, and `Q <= A`).
    pub(crate) fn a_row_sum_bound(&self) -> f64 {
        let mut sums = vec![0.0; self.a.nrows()];
        for c in 0..self.a.ncols() {
            let col = self.a.as_ref().col_range(c);
            let (rows, vals) = (
                &self.a.as_ref().symbolic().row_idx()[col.clone()],
                &self.a.as_ref().val()[col],
            );
            for (r, v) in rows.iter().zip(vals) {
                sums[*r] += v.abs();
            }
        }
        sums.into_iter().fold(0.0, f64::max)
    }

    /// The rotations stacked as `X = [R_1^T; ...; R_n^T]` (`dn x d`).
    pub fn stack(&self, rotations: &[Mat<f64>]) -> Mat<f64> {
        let d = self.d;
        Mat::from_fn(d * rotations.len(), d, |row, c| {
            rotations[row / d][(c, row % d)]
        })
    }

    /// The optimal translations (with `t_1 = 0`) for given rotations, and
    /// the resulting poses.
    pub fn with_optimal_translations(&self, rotations: Vec<Mat<f64>>) -> Poses {
        let d = self.d;
        let x = self.stack(&rotations);
        let mut p = self.b_times(x.as_ref());
        self.l_r.solve_in_place(p.as_mut());
        let mut translations = vec![vec![0.0; d]];
        translations.extend((0..self.poses() - 1).map(|k| (0..d).map(|c| -p[(k, c)]).collect()));
        Poses {
            d,
            rotations,
            translations,
        }
    }

    /// SE-Sync's objective `F(R, t)` evaluated directly, term by term.
    pub fn cost(&self, poses: &Poses) -> f64 {
        let d = self.d;
        let mut total = 0.0;
        for e in &self.measurements {
            let (ri, rj) = (&poses.rotations[e.i], &poses.rotations[e.j]);
            let (ti, tj) = (&poses.translations[e.i], &poses.translations[e.j]);
            let mut rot = 0.0;
            let mut tra = 0.0;
            for r in 0..d {
                for c in 0..d {
                    let ririj: f64 = (0..d).map(|k| ri[(r, k)] * e.r(d, k, c)).sum();
                    rot += (rj[(r, c)] - ririj).powi(2);
                }
                let ritij: f64 = (0..d).map(|k| ri[(r, k)] * e.translation[k]).sum();
                tra += (tj[r] - ti[r] - ritij).powi(2);
            }
            total += e.kappa * rot + e.tau * tra;
        }
        total
    }

    /// The rotations of the graph's values (in index order), or why not.
    pub fn rotations_of(
        &self,
        values: &BTreeMap<VarId, Value>,
    ) -> Result<Vec<Mat<f64>>, CertifyError> {
        self.ids
            .iter()
            .map(|id| match (values.get(&VarId::Pose(*id)), self.d) {
                (Some(Value::Pose2(p)), 2) => Ok(so2_matrix(&p.rotation)),
                (Some(Value::Pose3(p)), 3) => Ok(so3_matrix(&p.rotation)),
                (Some(_), _) => Err(CertifyError::BadInitial {
                    id: *id,
                    reason: format!("not an SE{} pose", self.d),
                }),
                (None, _) => Err(CertifyError::BadInitial {
                    id: *id,
                    reason: "no value".into(),
                }),
            })
            .collect()
    }

    /// Poses as graph values, moved by one rigid motion so that the first
    /// pose equals `anchor` (when given); the objective is invariant to it.
    pub fn to_values(&self, poses: &Poses, anchor: Option<&Value>) -> BTreeMap<VarId, Value> {
        let d = self.d;
        let (g_r, g_t) = gauge(poses, anchor);
        self.ids
            .iter()
            .enumerate()
            .map(|(k, id)| {
                let r = &g_r * &poses.rotations[k];
                let t: Vec<f64> = (0..d)
                    .map(|row| {
                        g_t[row]
                            + (0..d)
                                .map(|c| g_r[(row, c)] * poses.translations[k][c])
                                .sum::<f64>()
                    })
                    .collect();
                let value = if d == 2 {
                    let rot =
                        So2::from_cos_sin(r[(0, 0)], r[(1, 0)]).unwrap_or(So2::from_angle(0.0));
                    Value::Pose2(Se2::from_parts(rot, Vector2::new(t[0], t[1])))
                } else {
                    let m = Matrix3::from_fn(|a, b| r[(a, b)]);
                    let rot = So3::from_matrix(&m).unwrap_or_else(|| So3::from_rpy(0.0, 0.0, 0.0));
                    Value::Pose3(Se3::from_parts(rot, Vector3::new(t[0], t[1], t[2])))
                };
                (VarId::Pose(*id), value)
            })
            .collect()
    }
}

/// The rigid motion `(G_R, g_t)` taking pose 0 of `poses` to `anchor`.
fn gauge(poses: &Poses, anchor: Option<&Value>) -> (Mat<f64>, Vec<f64>) {
    let d = poses.d;
    let (a_r, a_t) = match anchor {
        Some(Value::Pose2(p)) if d == 2 => (
            so2_matrix(&p.rotation),
            vec![p.translation.x, p.translation.y],
        ),
        Some(Value::Pose3(p)) if d == 3 => (
            so3_matrix(&p.rotation),
            p.translation.iter().copied().collect(),
        ),
        _ => (Mat::identity(d, d), vec![0.0; d]),
    };
    let g_r = &a_r * poses.rotations[0].transpose();
    let g_t = (0..d)
        .map(|row| {
            a_t[row]
                - (0..d)
                    .map(|c| g_r[(row, c)] * poses.translations[0][c])
                    .sum::<f64>()
        })
        .collect();
    (g_r, g_t)
}

fn so2_matrix(r: &So2) -> Mat<f64> {
    let m = r.matrix();
    Mat::from_fn(2, 2, |a, b| m[(a, b)])
}

fn so3_matrix(r: &So3) -> Mat<f64> {
    let m = r.matrix();
    Mat::from_fn(3, 3, |a, b| m[(a, b)])
}

/// Frobenius inner product.
pub(crate) fn inner(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> f64 {
    let mut s = 0.0;
    for c in 0..a.ncols() {
        for r in 0..a.nrows() {
            s += a[(r, c)] * b[(r, c)];
        }
    }
    s
}
