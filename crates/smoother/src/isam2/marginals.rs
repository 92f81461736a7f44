//! Marginal covariances from the Bayes tree (Kaess and Dellaert 2009).
//!
//! A clique's conditional `R x_F + S x_S = d` gives `x_F = R^-1 d - K x_S
//! + e` with `K = R^-1 S` and `e ~ N(0, (R^T R)^-1)` independent of every
//! variable outside the clique's subtree. Hence, for any set `V` of such
//! variables with a known joint covariance that includes `S`:
//!
//! - `Cov(x_F, x_V) = -K Cov(x_S, x_V)`,
//! - `Cov(x_F) = (R^T R)^-1 + K Cov(x_S) K^T`.
//!
//! Starting from the roots (`Cov(x_F) = (R^T R)^-1`), the joint covariance
//! is grown clique by clique down the root paths of the cliques holding the
//! requested variables, in depth-first order, and pruned after each clique
//! to the variables still needed (by a later clique's separator or as a
//! target), so that only a few cliques' variables are ever carried. The
//! covariances are those of the current linearisation (the Bayes tree), in
//! each variable's right tangent at its linearisation point `theta`;
//! [`Isam2::marginal_covariance_at_estimate`] moves one to the right tangent
//! at the estimate `theta (+) delta`.

use super::Isam2Error;
use super::engine::Isam2;
use super::tree::CliqueId;
use crate::error::SmootherError;
use crate::values::Key;
use diptych_core::Value;
use diptych_geometry::{LieGroup, Se2, Se3};
use nalgebra::{DMatrix, SVector};
use std::collections::HashMap;

/// A joint covariance over a list of variables, stacked in list order.
struct Joint {
    vars: Vec<usize>,
    offsets: Vec<usize>,
    cov: DMatrix<f64>,
}

impl Joint {
    fn rows_of(&self, vars: &[usize], dims: &[usize]) -> Vec<usize> {
        vars.iter()
            .flat_map(|v| {
                let k = self
                    .vars
                    .iter()
                    .position(|u| u == v)
                    .unwrap_or_else(|| unreachable!("tracked variable"));
                self.offsets[k]..self.offsets[k] + dims[*v]
            })
            .collect()
    }

    fn select(&self, vars: Vec<usize>, dims: &[usize]) -> Joint {
        let rows = self.rows_of(&vars, dims);
        let cov = DMatrix::from_fn(rows.len(), rows.len(), |i, j| self.cov[(rows[i], rows[j])]);
        let offsets = offsets_of(&vars, dims);
        Joint { vars, offsets, cov }
    }
}

fn offsets_of(vars: &[usize], dims: &[usize]) -> Vec<usize> {
    let mut o = 0;
    vars.iter()
        .map(|&v| {
            let start = o;
            o += dims[v];
            start
        })
        .collect()
}

impl Isam2 {
    /// The marginal covariance of `key` (tangent dimension square), in the
    /// right tangent at its linearisation point.
    pub fn marginal_covariance(&self, key: impl Into<Key>) -> Result<DMatrix<f64>, Isam2Error> {
        self.joint_covariance(&[key.into()])
    }

    /// The marginal covariance of `key` in the right tangent at its current
    /// estimate `theta (+) delta` (for a pose, `[x, y, theta]` or `[omega,
    /// v]`; for a point, its coordinates), which is where users read it.
    /// The tree gives the covariance `P` at the linearisation point:
    /// `theta * Exp(delta + eta) ~ (theta * Exp(delta)) * Exp(Jr(delta) eta)`
    /// for small `eta ~ N(0, P)`, so at the estimate it is
    /// `Jr(delta) P Jr(delta)^T` (first order; a point's is `P`). `delta` is
    /// the one [`Isam2::estimate_of`] uses.
    pub fn marginal_covariance_at_estimate(
        &self,
        key: impl Into<Key>,
    ) -> Result<DMatrix<f64>, Isam2Error> {
        let key = key.into();
        let cov = self.marginal_covariance(key)?;
        Ok(self.covariance_at_estimate(key, cov))
    }

    /// `cov`, a covariance of `key` in the right tangent at its
    /// linearisation point (as [`Isam2::marginal_covariance`] gives it),
    /// moved to the right tangent at its estimate (see
    /// [`Isam2::marginal_covariance_at_estimate`]). Unchanged for a point,
    /// a fixed or an unknown variable, and for a variable of a user type,
    /// whose retraction's Jacobian the estimator does not know (its
    /// covariance stays in the tangent at the linearisation point).
    pub fn covariance_at_estimate(&self, key: impl Into<Key>, cov: DMatrix<f64>) -> DMatrix<f64> {
        let Some(v) = self.theta.slot(key).filter(|&v| !self.fixed[v]) else {
            return cov;
        };
        let delta = self.current_delta(v);
        let jacobian = match self.theta.stored(v).builtin() {
            Some(Value::Pose2(_)) => DMatrix::from_column_slice(
                3,
                3,
                Se2::right_jacobian(&SVector::<f64, 3>::from_column_slice(&delta)).as_slice(),
            ),
            Some(Value::Pose3(_)) => DMatrix::from_column_slice(
                6,
                6,
                Se3::right_jacobian(&SVector::<f64, 6>::from_column_slice(&delta)).as_slice(),
            ),
            Some(Value::Point2(_) | Value::Point3(_)) | None => return cov,
        };
        &jacobian * cov * jacobian.transpose()
    }

    /// The joint marginal covariance of `k1` and `k2`, stacked `[k1, k2]`.
    pub fn joint_marginal_covariance(
        &self,
        k1: impl Into<Key>,
        k2: impl Into<Key>,
    ) -> Result<DMatrix<f64>, Isam2Error> {
        self.joint_covariance(&[k1.into(), k2.into()])
    }

    /// The joint marginal covariance of `keys`, stacked in `keys` order.
    pub fn joint_covariance<K: Copy + Into<Key>>(
        &self,
        keys: &[K],
    ) -> Result<DMatrix<f64>, Isam2Error> {
        let mut targets = Vec::with_capacity(keys.len());
        let mut own = Vec::with_capacity(keys.len());
        for &key in keys {
            let key = key.into();
            let found = self
                .theta
                .slot(key)
                .filter(|&v| !self.fixed[v])
                .and_then(|v| Some((v, self.tree.clique_of(v)?)));
            let Some((v, c)) = found else {
                return Err(SmootherError::UnknownVariable(key).into());
            };
            targets.push(v);
            own.push(c);
        }
        let order = self.path_cliques(&own);
        let mut uses: HashMap<usize, usize> = HashMap::new();
        for &c in &order {
            for &v in &self.tree.clique(c).separator {
                *uses.entry(v).or_default() += 1;
            }
        }
        let mut joint = Joint {
            vars: Vec::new(),
            offsets: Vec::new(),
            cov: DMatrix::zeros(0, 0),
        };
        for &c in &order {
            let needed: Vec<usize> = self
                .tree
                .clique(c)
                .frontals
                .iter()
                .copied()
                .filter(|v| targets.contains(v) || uses.get(v).is_some_and(|&u| u > 0))
                .collect();
            if !needed.is_empty() {
                joint = self.extend(joint, c, &needed);
            }
            for &v in &self.tree.clique(c).separator {
                if let Some(u) = uses.get_mut(&v) {
                    *u -= 1;
                }
            }
            let keep: Vec<usize> = joint
                .vars
                .iter()
                .copied()
                .filter(|v| targets.contains(v) || uses.get(v).is_some_and(|&u| u > 0))
                .collect();
            joint = joint.select(keep, &self.dims);
        }
        Ok(joint.select(targets, &self.dims).cov)
    }

    /// The cliques on the root paths of the cliques `own`, parents before
    /// children, one branch at a time.
    fn path_cliques(&self, own: &[CliqueId]) -> Vec<CliqueId> {
        let mut on_path = std::collections::HashSet::new();
        let mut roots = Vec::new();
        for &start in own {
            let mut c = start;
            while on_path.insert(c) {
                match self.tree.clique(c).parent {
                    Some(p) => c = p,
                    None => {
                        roots.push(c);
                        break;
                    }
                }
            }
        }
        let mut order = Vec::with_capacity(on_path.len());
        let mut stack = roots;
        while let Some(c) = stack.pop() {
            order.push(c);
            stack.extend(
                self.tree
                    .clique(c)
                    .children
                    .iter()
                    .copied()
                    .filter(|ch| on_path.contains(ch)),
            );
        }
        order
    }

    /// Adds the frontal variables `needed` of clique `c` (in frontal order)
    /// to `joint`, which holds the clique's separator.
    ///
    /// Only the columns `N` of `L_FF^-1` that belong to `needed` are formed,
    /// by forward substitution (`X = L_FF^-1 E_N`, `O(|F|^2 |N|)` instead of
    /// the `O(|F|^3)` of the whole inverse): `(R^T R)^-1` restricted to `N`
    /// is `X^T X` and the rows `N` of the gain `K = L_FF^-T L_SF^T` are
    /// `X^T L_SF^T`. A large clique (the root, where recent poses and the
    /// landmarks they see meet) is thus cheap to pass when only a few of its
    /// variables are asked for.
    fn extend(&self, joint: Joint, c: CliqueId, needed: &[usize]) -> Joint {
        let clique = self.tree.clique(c);
        let fd = clique.frontal_dim;
        let rows_l = clique.matrix.nrows();
        let sd = rows_l - fd;
        let mut columns = Vec::new();
        let mut offset = 0;
        for &v in &clique.frontals {
            if needed.contains(&v) {
                columns.extend(offset..offset + self.dims[v]);
            }
            offset += self.dims[v];
        }
        let n = columns.len();
        let l = clique.matrix.as_slice();
        let mut x = DMatrix::<f64>::zeros(fd, n);
        for (j, &col) in columns.iter().enumerate() {
            let b = &mut x.as_mut_slice()[j * fd..(j + 1) * fd];
            b[col] = 1.0;
            for k in col..fd {
                let l_col = &l[k * rows_l..k * rows_l + fd];
                let xk = b[k] / l_col[k];
                b[k] = xk;
                if xk != 0.0 {
                    for (bi, li) in b[k + 1..].iter_mut().zip(&l_col[k + 1..]) {
                        *bi -= li * xk;
                    }
                }
            }
        }
        let conditional = x.tr_mul(&x);
        let t = joint.cov.nrows();
        let mut cov = DMatrix::zeros(n + t, n + t);
        if sd == 0 {
            cov.view_mut((0, 0), (n, n)).copy_from(&conditional);
        } else {
            let l_sf = clique.matrix.view((fd, 0), (sd, fd));
            let gain = (l_sf * &x).transpose();
            let rows = joint.rows_of(&clique.separator, &self.dims);
            let sep_with_all = DMatrix::from_fn(sd, t, |i, j| joint.cov[(rows[i], j)]);
            let cross = -(&gain * sep_with_all);
            let sep_cov = DMatrix::from_fn(sd, sd, |i, j| joint.cov[(rows[i], rows[j])]);
            let frontal = conditional + &gain * sep_cov * gain.transpose();
            cov.view_mut((0, 0), (n, n)).copy_from(&frontal);
            cov.view_mut((0, n), (n, t)).copy_from(&cross);
            cov.view_mut((n, 0), (t, n)).copy_from(&cross.transpose());
        }
        cov.view_mut((n, n), (t, t)).copy_from(&joint.cov);
        let vars: Vec<usize> = needed.iter().chain(&joint.vars).copied().collect();
        let offsets = offsets_of(&vars, &self.dims);
        Joint { vars, offsets, cov }
    }
}
