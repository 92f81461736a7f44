//! Joint marginals of one pose with each of many landmarks, for data
//! association, recovered from the Bayes tree bottom-up and reused across
//! updates (after Kaess and Dellaert 2009, "Covariance recovery from a
//! square root information matrix for data association": only the entries
//! gating needs, kept until a re-elimination changes them).
//!
//! Gating an observation against landmark `v` needs the joint covariance of
//! the newest pose `p` and `v` only, never the covariance between two
//! landmarks. A clique's conditional `x_F = R^-1 d - K x_S + e`,
//! `e ~ N(0, C)`, `C = (R^T R)^-1`, with `e` independent of every variable
//! outside the clique's subtree, lets `v` be written in terms of the
//! separator `S_c` of any clique `c` on its root path:
//!
//! `x_v = A_c x_{S_c} + e_c`, `e_c ~ N(0, B_c)`, `e_c` independent of
//! `x_{S_c}` and of every variable outside the subtree of `c`.
//!
//! At `v`'s own clique `A` is `-K` restricted to `v`'s rows and `B` the
//! block of `C`. Going up to the parent `q` (whose frontals `F_q` and
//! separator `S_q` hold `S_c`), the part `N = S_c ∩ F_q` is substituted by
//! `q`'s conditional: with `Y = L_q^-1 E_N A_N^T` (one forward substitution
//! with `dim v` right-hand sides, `L_q` the lower-triangular factor of `q`'s
//! frontal information, `E_N` the columns of `N`), `B' = B + Y^T Y` and
//! `A' = A_{S_q} - (L_SF Y)^T`. At the root, which holds `p`, the marginal
//! `C_r` of its frontals gives `Cov(x_v) = B + A C_r A^T` and
//! `Cov(x_v, x_p) = A C_r[., p]`. Each step up costs `O(|F_q|^2 dim v +
//! |S_q| |F_q| dim v)`, with no term in the number of landmarks asked for.
//!
//! Reuse: the cliques that an update removes are the whole paths from its
//! affected variables to the root, and every clique it builds is new. So
//! if the highest clique `h` below the newest update's cliques on `v`'s
//! path is still in the tree (same slot, same generation), every clique
//! from `v`'s clique up to `h` is unchanged and so is `(A_h, B_h)`: each
//! landmark keeps that one checkpoint, and a later recovery starts from it,
//! walking only the cliques built since. The covariances are those of the
//! current linearisation (the Bayes tree), in each variable's right tangent
//! at its linearisation point, as [`Isam2::joint_covariance`] gives them.

use super::Isam2Error;
use super::engine::Isam2;
use super::tree::{Clique, CliqueId};
use crate::error::SmootherError;
use crate::values::Key;
use nalgebra::DMatrix;
use std::collections::HashMap;

/// `x_v = a x_vars + e`, `e ~ N(0, b)`: a variable `v` in terms of the
/// variables `vars` of one clique (stacked in `vars` order).
#[derive(Clone, Debug)]
struct Conditional {
    vars: Vec<usize>,
    a: DMatrix<f64>,
    b: DMatrix<f64>,
}

/// A landmark's checkpoint: its [`Conditional`] on the separator of clique
/// `top`, valid while `top` and the landmark's own clique are in the tree
/// unchanged.
#[derive(Clone, Debug)]
struct Checkpoint {
    own: (CliqueId, u64),
    top: (CliqueId, u64),
    conditional: Conditional,
}

/// The checkpoints of [`Isam2::pose_landmark_marginals`], kept by the
/// caller between updates (one per variable asked for).
#[derive(Clone, Debug, Default)]
pub struct GatingCache {
    checkpoints: HashMap<usize, Checkpoint>,
    /// Cliques walked by the last call (for tests and profiling).
    walked: usize,
}

impl GatingCache {
    /// An empty cache.
    pub fn new() -> Self {
        Self::default()
    }

    /// Forgets every checkpoint (needed when the estimator is rebuilt).
    pub fn clear(&mut self) {
        self.checkpoints.clear();
    }

    /// Cliques the last [`Isam2::pose_landmark_marginals`] call stepped up
    /// through (below the roots).
    pub fn cliques_walked(&self) -> usize {
        self.walked
    }
}

/// The joint marginal of a pose and each of several variables.
#[derive(Clone, Debug, PartialEq)]
pub struct PoseMarginals {
    /// `Cov(x_p)`.
    pub pose: DMatrix<f64>,
    /// For each variable `v` asked for, in order: `Cov(x_v, x_p)` (`dim v x
    /// dim p`) and `Cov(x_v)`.
    pub with: Vec<(DMatrix<f64>, DMatrix<f64>)>,
}

/// The frontal offset and dimension of `v` in `clique`, if frontal there.
fn frontal_offset(clique: &Clique, v: usize, dims: &[usize]) -> Option<usize> {
    let mut offset = 0;
    for &u in &clique.frontals {
        if u == v {
            return Some(offset);
        }
        offset += dims[u];
    }
    None
}

/// Solves `L_FF Y = Y` in place for the `cols` columns of `y` (column-major,
/// `fd` rows), skipping the leading rows before `first`, which are zero.
fn forward_substitute(clique: &Clique, y: &mut [f64], cols: usize, first: usize) {
    let fd = clique.frontal_dim;
    let rows_l = clique.matrix.nrows();
    let l = clique.matrix.as_slice();
    for j in 0..cols {
        let b = &mut y[j * fd..(j + 1) * fd];
        for k in first..fd {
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
}

impl Isam2 {
    /// Substitutes the frontal variables of `clique` in `state` (whose
    /// variables are all in the clique) by its conditional: the result is
    /// over the clique's separator.
    fn lift(&self, state: &Conditional, clique: &Clique) -> Conditional {
        let dims = &self.dims;
        let fd = clique.frontal_dim;
        let rows_l = clique.matrix.nrows();
        let sd = rows_l - fd;
        let dv = state.a.nrows();
        let mut sep_offsets = Vec::with_capacity(clique.separator.len());
        let mut o = 0;
        for &s in &clique.separator {
            sep_offsets.push(o);
            o += dims[s];
        }
        let mut y = vec![0.0; fd * dv];
        let mut a = DMatrix::<f64>::zeros(dv, sd);
        let mut first = fd;
        let mut column = 0;
        for &u in &state.vars {
            let du = dims[u];
            if let Some(f) = frontal_offset(clique, u, dims) {
                first = first.min(f);
                for i in 0..dv {
                    for j in 0..du {
                        y[i * fd + f + j] += state.a[(i, column + j)];
                    }
                }
            } else {
                let k = clique
                    .separator
                    .iter()
                    .position(|&s| s == u)
                    .unwrap_or_else(|| unreachable!("a state variable lies in the clique"));
                let s = sep_offsets[k];
                for j in 0..du {
                    for i in 0..dv {
                        a[(i, s + j)] += state.a[(i, column + j)];
                    }
                }
            }
            column += du;
        }
        let mut b = state.b.clone();
        if first < fd {
            forward_substitute(clique, &mut y, dv, first);
            for i in 0..dv {
                for j in 0..dv {
                    let yi = &y[i * fd + first..(i + 1) * fd];
                    let yj = &y[j * fd + first..(j + 1) * fd];
                    b[(i, j)] += yi.iter().zip(yj).map(|(p, q)| p * q).sum::<f64>();
                }
            }
            let l = clique.matrix.as_slice();
            for i in 0..dv {
                let yi = &y[i * fd..(i + 1) * fd];
                for (k, &yk) in yi.iter().enumerate().skip(first) {
                    if yk == 0.0 {
                        continue;
                    }
                    let l_sf = &l[k * rows_l + fd..(k + 1) * rows_l];
                    for (r, &lr) in l_sf.iter().enumerate() {
                        a[(i, r)] -= lr * yk;
                    }
                }
            }
        }
        Conditional {
            vars: clique.separator.clone(),
            a,
            b,
        }
    }

    /// The joint marginal covariance of `pose` with each of `keys` (see
    /// the module documentation), reusing and refreshing the checkpoints
    /// in `cache`. Each `Cov(x_v, x_p)` and `Cov(x_v)` equals the
    /// corresponding blocks of [`Isam2::joint_covariance`] of `[pose, v]`
    /// up to rounding. Errors: a key without a clique (unknown or fixed).
    pub fn pose_landmark_marginals(
        &self,
        pose: Key,
        keys: &[Key],
        cache: &mut GatingCache,
    ) -> Result<PoseMarginals, Isam2Error> {
        let slot = |key: Key| {
            self.theta
                .slot(key)
                .filter(|&v| !self.fixed[v])
                .and_then(|v| Some((v, self.tree.clique_of(v)?)))
                .ok_or_else(|| Isam2Error::from(SmootherError::UnknownVariable(key)))
        };
        let (p, pose_root) = slot(pose)?;
        let targets = keys
            .iter()
            .map(|&k| slot(k))
            .collect::<Result<Vec<_>, _>>()?;
        if self.tree.clique(pose_root).parent.is_some() {
            return self.pose_marginals_by_joint(pose, keys);
        }
        cache.walked = 0;
        let newest = self.tree.clique(pose_root).generation;
        // Each target's conditional on variables of its root.
        let mut at_roots: Vec<(CliqueId, Conditional)> = Vec::with_capacity(targets.len());
        for &(v, own) in &targets {
            at_roots.push(self.up_to_root(v, own, newest, cache));
        }
        // The marginal of the needed frontals of each root, by forward
        // substitution of their unit columns.
        let mut root_marginals: HashMap<CliqueId, (Vec<usize>, DMatrix<f64>)> = HashMap::new();
        let mut needed: HashMap<CliqueId, Vec<usize>> = HashMap::new();
        needed.entry(pose_root).or_default().push(p);
        for (root, c) in &at_roots {
            needed.entry(*root).or_default().extend(&c.vars);
        }
        for (root, mut vars) in needed {
            let clique = self.tree.clique(root);
            vars.sort_unstable_by_key(|&u| frontal_offset(clique, u, &self.dims));
            vars.dedup();
            root_marginals.insert(root, (vars.clone(), self.root_marginal(clique, &vars)));
        }
        let rows_in = |vars: &[usize], u: usize| {
            let mut o = 0;
            for &w in vars {
                if w == u {
                    return o;
                }
                o += self.dims[w];
            }
            unreachable!("a needed variable of the root")
        };
        let (pose_vars, pose_cov) = &root_marginals[&pose_root];
        let dp = self.dims[p];
        let pr = rows_in(pose_vars, p);
        let pose_marginal = pose_cov.view((pr, pr), (dp, dp)).into_owned();
        let mut with = Vec::with_capacity(targets.len());
        for (root, c) in at_roots {
            let (vars, cov) = &root_marginals[&root];
            let rows: Vec<usize> = c
                .vars
                .iter()
                .flat_map(|&u| {
                    let r = rows_in(vars, u);
                    r..r + self.dims[u]
                })
                .collect();
            let sub = DMatrix::from_fn(rows.len(), rows.len(), |i, j| cov[(rows[i], rows[j])]);
            let own = &c.b + &c.a * sub * c.a.transpose();
            let cross = if root == pose_root {
                let with_pose = DMatrix::from_fn(rows.len(), dp, |i, j| cov[(rows[i], pr + j)]);
                &c.a * with_pose
            } else {
                DMatrix::zeros(c.a.nrows(), dp)
            };
            with.push((cross, own));
        }
        Ok(PoseMarginals {
            pose: pose_marginal,
            with,
        })
    }

    /// `v`'s conditional on frontal variables of its root, and that root:
    /// from `v`'s checkpoint when it is still valid, else from `v`'s clique
    /// `own`.
    /// The checkpoint is moved up to the highest clique on the path built
    /// before generation `newest` (the newest update) whose parent was built
    /// by it.
    fn up_to_root(
        &self,
        v: usize,
        own: CliqueId,
        newest: u64,
        cache: &mut GatingCache,
    ) -> (CliqueId, Conditional) {
        let tree = &self.tree;
        let own_key = (own, tree.clique(own).generation);
        let live = |(id, generation): (CliqueId, u64)| {
            tree.is_live(id) && tree.clique(id).generation == generation
        };
        let resumed = cache.checkpoints.get(&v).and_then(|cp| {
            if cp.own != own_key || !live(cp.top) {
                return None;
            }
            let parent = tree.clique(cp.top.0).parent?;
            Some((cp.conditional.clone(), parent))
        });
        let (mut state, mut at) = resumed.unwrap_or_else(|| {
            let dv = self.dims[v];
            let start = Conditional {
                vars: vec![v],
                a: DMatrix::identity(dv, dv),
                b: DMatrix::zeros(dv, dv),
            };
            (start, own)
        });
        loop {
            let clique = tree.clique(at);
            let Some(parent) = clique.parent else {
                return (at, state);
            };
            state = self.lift(&state, clique);
            cache.walked += 1;
            if clique.generation < newest && tree.clique(parent).generation == newest {
                cache.checkpoints.insert(
                    v,
                    Checkpoint {
                        own: own_key,
                        top: (at, clique.generation),
                        conditional: state.clone(),
                    },
                );
            }
            at = parent;
        }
    }

    /// `Cov` of the frontal variables `vars` (in frontal order) of a root
    /// clique: `X^T X` with `X = L^-1 E_vars`.
    fn root_marginal(&self, clique: &Clique, vars: &[usize]) -> DMatrix<f64> {
        let fd = clique.frontal_dim;
        let mut columns = Vec::new();
        for &u in vars {
            let f = frontal_offset(clique, u, &self.dims)
                .unwrap_or_else(|| unreachable!("a frontal variable of the root"));
            columns.extend(f..f + self.dims[u]);
        }
        let n = columns.len();
        let mut x = vec![0.0; fd * n];
        for (j, &col) in columns.iter().enumerate() {
            x[j * fd + col] = 1.0;
            forward_substitute(clique, &mut x[j * fd..(j + 1) * fd], 1, col);
        }
        DMatrix::from_fn(n, n, |i, j| {
            let start = columns[i].max(columns[j]);
            x[i * fd + start..(i + 1) * fd]
                .iter()
                .zip(&x[j * fd + start..(j + 1) * fd])
                .map(|(a, b)| a * b)
                .sum()
        })
    }

    /// [`Isam2::pose_landmark_marginals`] by one [`Isam2::joint_covariance`]
    /// per key, when the pose is not a frontal variable of a root.
    fn pose_marginals_by_joint(
        &self,
        pose: Key,
        keys: &[Key],
    ) -> Result<PoseMarginals, Isam2Error> {
        let pose_cov = self.marginal_covariance(pose)?;
        let dp = pose_cov.nrows();
        let with = keys
            .iter()
            .map(|&k| {
                let joint = self.joint_covariance(&[pose, k])?;
                let dv = joint.nrows() - dp;
                Ok((
                    joint.view((dp, 0), (dv, dp)).into_owned(),
                    joint.view((dp, dp), (dv, dv)).into_owned(),
                ))
            })
            .collect::<Result<_, Isam2Error>>()?;
        Ok(PoseMarginals {
            pose: pose_cov,
            with,
        })
    }
}
