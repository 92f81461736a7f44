//! Initial values for pose graphs: the file's values, odometry chaining, or
//! chordal (rotation-first) initialisation.
//!
//! Chordal initialisation estimates rotations first, by a linear problem,
//! then translations given the rotations, by linear least squares:
//! - SE2 (LAGO-style): a spanning tree from the anchor gives every pose a
//!   chained heading; each edge's measured angle is unwrapped by the multiple
//!   of `2 pi` that makes it agree with the tree, then the headings are the
//!   weighted least-squares solution of `theta_j - theta_i = z_theta`, each
//!   edge weighted by the marginal information of its angle, `1 / Sigma_thth`
//!   (so non-diagonal information matrices are fine).
//! - SE3: the chordal relaxation `min sum w |R_i Z_ij - R_j|_F^2` over
//!   unconstrained 3x3 matrices, weighted by the mean rotational marginal
//!   information, then each matrix projected onto SO(3) by SVD.
//! - Translations, with the rotations held at their estimates: the
//!   between residual's translational part is `r_t = R_ij^T (R_i^T (t_j -
//!   t_i) - t_ij)` (to first order in the rotational error `r_R`), so with
//!   the edge's full information `Omega = [[O_RR, O_Rt], [O_tR, O_tt]]`
//!   (rotation block first) the cost of the edge is, up to a constant,
//!   `(r_t - m)^T O_tt (r_t - m)` with `m = -O_tt^-1 O_tR r_R`. In the world
//!   frame this is `min sum (t_j - t_i - R_i t_ij - R_i R_ij m)^T W (..)`
//!   with `W = (R_i R_ij) O_tt (R_i R_ij)^T`: the measurement's own
//!   rotation matters when `O_tt` is far from isotropic.
//!
//! The anchor is the pose with the smallest key; it keeps its current value.

use crate::error::SmootherError;
use crate::problem::Problem;
use crate::values::Values;
use diptych_core::{FactorKind, PoseGraph, VarId};
use diptych_geometry::{LieGroup, Se2, Se3, So2, So3};
use diptych_models::wrap_angle;
use faer::sparse::{SparseColMat, Triplet};
use faer::{Mat, Side, linalg::solvers::Solve};
use nalgebra::{DMatrix, Matrix3, Vector2, Vector3};
use std::collections::{HashMap, VecDeque};

/// How to obtain initial values.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum InitStrategy {
    /// The values in the file.
    File,
    /// Chain the between factors along a spanning tree that prefers odometry.
    Odometry,
    /// Chordal (rotation-first) initialisation.
    Chordal,
    /// The estimate of an iSAM2 replay of the graph (poses fed in id order,
    /// default parameters, one final relinearisation). Chordal and odometry
    /// initialisation see only the pose chain; on landmark graphs with poor
    /// odometry (Victoria Park) the incremental solution is far better.
    Incremental,
    /// The lowest-cost start among the file's values, the chordal estimate
    /// and, on graphs with landmarks, the incremental estimate.
    #[default]
    Auto,
}

/// What [`initialise`] chose.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum InitChoice {
    /// The file's values.
    File,
    /// Odometry chaining.
    Odometry,
    /// Chordal initialisation.
    Chordal,
    /// The iSAM2 replay's estimate.
    Incremental,
}

/// A relative-pose edge between two poses.
struct Edge<Z, I> {
    from: VarId,
    to: VarId,
    z: Z,
    information: I,
}

/// Initial values for `graph` by `strategy`; `Auto` returns the lowest-cost
/// candidate (see [`InitStrategy::Auto`]).
pub fn initialise(
    graph: &PoseGraph,
    strategy: InitStrategy,
) -> Result<(Values, InitChoice), SmootherError> {
    let file: Values = graph.values.iter().map(|(k, v)| (*k, *v)).collect();
    match strategy {
        InitStrategy::File => Ok((file, InitChoice::File)),
        InitStrategy::Odometry => Ok((odometry(graph)?, InitChoice::Odometry)),
        InitStrategy::Chordal => Ok((chordal(graph)?, InitChoice::Chordal)),
        InitStrategy::Incremental => Ok((incremental(graph)?, InitChoice::Incremental)),
        InitStrategy::Auto => {
            let problem = Problem::from_graph(graph)?;
            let mut best = (problem.cost_at(problem.values())?, file, InitChoice::File);
            let has_landmarks = graph.values.keys().any(|k| matches!(k, VarId::Landmark(_)));
            let mut candidates = vec![(chordal(graph), InitChoice::Chordal)];
            if has_landmarks {
                candidates.push((incremental(graph), InitChoice::Incremental));
            }
            for (values, choice) in candidates {
                let Ok(values) = values else { continue };
                let mut candidate = Problem::from_graph(graph)?;
                candidate.set_values(&values)?;
                let cost = candidate.cost()?;
                if cost < best.0 {
                    best = (cost, candidate.values().clone(), choice);
                }
            }
            Ok((best.1, best.2))
        }
    }
}

/// The estimate of an iSAM2 replay of `graph` with default parameters and
/// one final relinearisation (see [`InitStrategy::Incremental`]).
pub fn incremental(graph: &PoseGraph) -> Result<Values, SmootherError> {
    let options = crate::isam2::ReplayOptions {
        step_costs: false,
        final_relinearizations: 1,
    };
    crate::isam2::replay_graph_with(
        graph,
        &crate::isam2::Isam2Params::default(),
        &options,
        &mut |_| {},
    )
    .map(|report| report.values)
    .map_err(|e| SmootherError::Initialisation(format!("incremental: {e}")))
}

/// Odometry chaining: every pose value is recomputed from the anchor along a
/// spanning tree of the between factors (landmarks keep their values).
pub fn odometry(graph: &PoseGraph) -> Result<Values, SmootherError> {
    let mut chained = graph.clone();
    let anchor = graph
        .values
        .keys()
        .find(|k| matches!(k, VarId::Pose(_)))
        .copied();
    chained
        .values
        .retain(|k, _| !matches!(k, VarId::Pose(_)) || Some(*k) == anchor);
    let report = diptych_core::initialise_by_chaining(&mut chained);
    if let Some(&var) = report.uninitialised.first() {
        return Err(SmootherError::Initialisation(format!(
            "odometry chaining cannot reach {var:?}"
        )));
    }
    Ok(chained.values.iter().map(|(k, v)| (*k, *v)).collect())
}

/// Chordal initialisation of the poses of an SE2 or SE3 pose graph
/// (landmarks keep their values).
pub fn chordal(graph: &PoseGraph) -> Result<Values, SmootherError> {
    let mut edges2 = Vec::new();
    let mut edges3 = Vec::new();
    for f in &graph.factors {
        match f.kind {
            FactorKind::Between2 {
                from,
                to,
                z,
                information,
            } => edges2.push(Edge {
                from,
                to,
                z,
                information,
            }),
            FactorKind::Between3 {
                from,
                to,
                z,
                information,
            } => edges3.push(Edge {
                from,
                to,
                z,
                information,
            }),
            _ => {}
        }
    }
    let mut values: Values = graph.values.iter().map(|(k, v)| (*k, *v)).collect();
    match (edges2.is_empty(), edges3.is_empty()) {
        (false, true) => chordal2(graph, &edges2, &mut values)?,
        (true, false) => chordal3(graph, &edges3, &mut values)?,
        _ => {
            return Err(SmootherError::Initialisation(
                "chordal needs a pure SE2 or pure SE3 pose graph".into(),
            ));
        }
    }
    Ok(values)
}

/// Indexes the poses of the edges; the anchor (smallest key) gets index 0.
fn pose_index<Z, I>(graph: &PoseGraph, edges: &[Edge<Z, I>]) -> Result<Vec<VarId>, SmootherError> {
    let mut poses: Vec<VarId> = edges.iter().flat_map(|e| [e.from, e.to]).collect();
    poses.sort();
    poses.dedup();
    if let Some(missing) = poses.iter().find(|p| !graph.values.contains_key(p)) {
        return Err(SmootherError::Initialisation(format!(
            "{missing:?} has no value to anchor or type"
        )));
    }
    Ok(poses)
}

/// A symmetric positive definite block system assembled from per-edge
/// contributions, with the anchor (node 0) eliminated.
struct BlockSystem {
    d: usize,
    n: usize,
    triplets: Vec<Triplet<usize, usize, f64>>,
    rhs: DMatrix<f64>,
}

impl BlockSystem {
    fn new(nodes: usize, d: usize, ncols: usize) -> Self {
        let n = (nodes - 1) * d;
        Self {
            d,
            n,
            triplets: Vec::new(),
            rhs: DMatrix::zeros(n, ncols),
        }
    }

    /// Adds the residual `A x_i - x_j - c` (column by column of `c`) with
    /// weight `w` (d x d, symmetric).
    fn add(&mut self, i: usize, j: usize, a: &DMatrix<f64>, c: &DMatrix<f64>, w: &DMatrix<f64>) {
        let d = self.d;
        let minus_i = -DMatrix::<f64>::identity(d, d);
        // Jacobians of the residual with respect to x_i (A) and x_j (-I).
        let blocks = [(i, a.clone()), (j, minus_i)];
        for (p, jp) in &blocks {
            for (q, jq) in &blocks {
                let h = jp.transpose() * w * jq;
                if *p == 0 || *q == 0 {
                    continue;
                }
                for r in 0..d {
                    for s in 0..d {
                        self.triplets.push(Triplet::new(
                            (p - 1) * d + r,
                            (q - 1) * d + s,
                            h[(r, s)],
                        ));
                    }
                }
            }
            if *p != 0 {
                let g = jp.transpose() * w * c;
                let mut rows = self.rhs.rows_mut((p - 1) * d, d);
                rows += g;
            }
        }
    }

    /// Solves the normal equations for the free nodes (1..).
    fn solve(self) -> Result<DMatrix<f64>, SmootherError> {
        let matrix =
            SparseColMat::<usize, f64>::try_new_from_triplets(self.n, self.n, &self.triplets)
                .map_err(|e| SmootherError::Initialisation(format!("{e:?}")))?;
        let llt = matrix.sp_cholesky(Side::Lower).map_err(|_| {
            SmootherError::Initialisation("the pose graph is not connected to the anchor".into())
        })?;
        let mut rhs = Mat::<f64>::from_fn(self.n, self.rhs.ncols(), |r, c| self.rhs[(r, c)]);
        llt.solve_in_place(rhs.as_mut());
        Ok(DMatrix::from_fn(self.n, self.rhs.ncols(), |r, c| {
            rhs[(r, c)]
        }))
    }
}

/// Adds residual `A x_i - x_j - c` where node 0's value is known (`x0`).
#[allow(clippy::too_many_arguments)]
fn add_with_anchor(
    system: &mut BlockSystem,
    i: usize,
    j: usize,
    a: &DMatrix<f64>,
    c: &DMatrix<f64>,
    w: &DMatrix<f64>,
    x0: &DMatrix<f64>,
) {
    // Known terms move to the constant: A x0 (if i is the anchor), -x0 (if j).
    let mut c = c.clone();
    if i == 0 {
        c -= a * x0;
    }
    if j == 0 {
        c += x0;
    }
    system.add(i, j, a, &c, w);
}

fn dm<const R: usize, const C: usize>(m: &nalgebra::SMatrix<f64, R, C>) -> DMatrix<f64> {
    DMatrix::from_column_slice(R, C, m.as_slice())
}

/// Marginal information of the block `range` of an information matrix.
fn marginal_information(
    information: &DMatrix<f64>,
    start: usize,
    len: usize,
) -> Option<DMatrix<f64>> {
    let covariance = information.clone().cholesky()?.inverse();
    covariance
        .view((start, start), (len, len))
        .into_owned()
        .cholesky()
        .map(|c| c.inverse())
}

/// The translational block `O_tt` of an information matrix and the
/// translational residual `m = -O_tt^-1 O_tR r_R` that minimises the edge's
/// cost when its rotational residual is `r_R` (see the module docs).
fn translation_given_rotation(
    information: &DMatrix<f64>,
    (t_start, t_len): (usize, usize),
    (r_start, r_len): (usize, usize),
    rotational_residual: &DMatrix<f64>,
) -> Option<(DMatrix<f64>, DMatrix<f64>)> {
    let o_tt = information
        .view((t_start, t_start), (t_len, t_len))
        .into_owned();
    let o_tr = information.view((t_start, r_start), (t_len, r_len));
    let target = -(o_tt
        .clone()
        .cholesky()?
        .solve(&(o_tr * rotational_residual)));
    Some((o_tt, target))
}

fn chordal2(
    graph: &PoseGraph,
    edges: &[Edge<Se2, Matrix3<f64>>],
    values: &mut Values,
) -> Result<(), SmootherError> {
    let poses = pose_index(graph, edges)?;
    let index: HashMap<VarId, usize> = poses.iter().enumerate().map(|(i, p)| (*p, i)).collect();
    let anchor = match values.get::<Se2, 3>(poses[0]) {
        Some(p) => *p,
        _ => {
            return Err(SmootherError::Initialisation(format!(
                "{:?} is not an SE2 pose",
                poses[0]
            )));
        }
    };
    // Chained headings along a breadth-first spanning tree.
    let mut adjacency: Vec<Vec<(usize, f64)>> = vec![Vec::new(); poses.len()];
    for e in edges {
        let (i, j) = (index[&e.from], index[&e.to]);
        adjacency[i].push((j, e.z.theta()));
        adjacency[j].push((i, -e.z.theta()));
    }
    let mut tree = vec![f64::NAN; poses.len()];
    tree[0] = anchor.theta();
    let mut queue = VecDeque::from([0]);
    while let Some(u) = queue.pop_front() {
        for &(v, dz) in &adjacency[u] {
            if tree[v].is_nan() {
                tree[v] = tree[u] + dz;
                queue.push_back(v);
            }
        }
    }
    if let Some(k) = tree.iter().position(|t| t.is_nan()) {
        return Err(SmootherError::Initialisation(format!(
            "{:?} is not connected to the anchor",
            poses[k]
        )));
    }
    let mut headings = BlockSystem::new(poses.len(), 1, 1);
    let x0 = DMatrix::from_element(1, 1, tree[0]);
    for e in edges {
        let (i, j) = (index[&e.from], index[&e.to]);
        let info = dm(&e.information);
        let w_theta = marginal_information(&info, 2, 1).ok_or_else(|| {
            SmootherError::Initialisation("an information matrix is singular".into())
        })?;
        let z = e.z.theta();
        let unwrapped =
            z + std::f64::consts::TAU * ((tree[j] - tree[i] - z) / std::f64::consts::TAU).round();
        // Residual theta_i - theta_j + z, i.e. A = 1, c = -z.
        add_with_anchor(
            &mut headings,
            i,
            j,
            &DMatrix::identity(1, 1),
            &DMatrix::from_element(1, 1, -unwrapped),
            &w_theta,
            &x0,
        );
    }
    let theta = headings.solve()?;
    let heading = |k: usize| if k == 0 { tree[0] } else { theta[(k - 1, 0)] };
    let mut positions = BlockSystem::new(poses.len(), 2, 1);
    let t0 = dm(&anchor.translation);
    for e in edges {
        let (i, j) = (index[&e.from], index[&e.to]);
        let r_theta = wrap_angle(heading(j) - heading(i) - e.z.theta());
        let (o_tt, target) = translation_given_rotation(
            &dm(&e.information),
            (0, 2),
            (2, 1),
            &DMatrix::from_element(1, 1, r_theta),
        )
        .ok_or_else(|| SmootherError::Initialisation("an information matrix is singular".into()))?;
        let rot_i = dm(&So2::from_angle(heading(i)).matrix());
        // The residual's frame: pose i's, turned by the measured rotation.
        let rot_ij = dm(&So2::from_angle(heading(i) + e.z.theta()).matrix());
        let w_world = &rot_ij * o_tt * rot_ij.transpose();
        // Residual t_i - t_j + R_i t_ij + R_i R_ij m.
        let c = -(rot_i * dm(&e.z.translation) + &rot_ij * target);
        add_with_anchor(
            &mut positions,
            i,
            j,
            &DMatrix::identity(2, 2),
            &c,
            &w_world,
            &t0,
        );
    }
    let t = positions.solve()?;
    for (k, &pose) in poses.iter().enumerate().skip(1) {
        let p = Vector2::new(t[(2 * (k - 1), 0)], t[(2 * (k - 1) + 1, 0)]);
        values.insert(pose, Se2::new(p.x, p.y, wrap_angle(heading(k))))?;
    }
    Ok(())
}

fn chordal3(
    graph: &PoseGraph,
    edges: &[Edge<Se3, nalgebra::Matrix6<f64>>],
    values: &mut Values,
) -> Result<(), SmootherError> {
    let poses = pose_index(graph, edges)?;
    let index: HashMap<VarId, usize> = poses.iter().enumerate().map(|(i, p)| (*p, i)).collect();
    let anchor = match values.get::<Se3, 6>(poses[0]) {
        Some(p) => *p,
        _ => {
            return Err(SmootherError::Initialisation(format!(
                "{:?} is not an SE3 pose",
                poses[0]
            )));
        }
    };
    // Rows of each rotation: r^k_j = Z^T r^k_i, three right-hand sides.
    let mut rotations = BlockSystem::new(poses.len(), 3, 3);
    let r0 = dm(&anchor.rotation.matrix().transpose());
    for e in edges {
        let (i, j) = (index[&e.from], index[&e.to]);
        let info = dm(&e.information);
        let w_rot = marginal_information(&info, 0, 3).ok_or_else(|| {
            SmootherError::Initialisation("an information matrix is singular".into())
        })?;
        let w = w_rot.trace() / 3.0;
        let a = dm(&e.z.rotation.matrix().transpose());
        add_with_anchor(
            &mut rotations,
            i,
            j,
            &a,
            &DMatrix::zeros(3, 3),
            &(DMatrix::identity(3, 3) * w),
            &r0,
        );
    }
    let rows = rotations.solve()?;
    let mut rotation_of = vec![anchor.rotation; poses.len()];
    for (k, rot) in rotation_of.iter_mut().enumerate().skip(1) {
        // Column c of the solution is row c of R, so the 3x3 block is R^T.
        let block = Matrix3::from_fn(|r, c| rows[(3 * (k - 1) + c, r)]);
        *rot = So3::from_matrix(&block).ok_or_else(|| {
            SmootherError::Initialisation(format!("no rotation for {:?}", poses[k]))
        })?;
    }
    let mut positions = BlockSystem::new(poses.len(), 3, 1);
    let t0 = dm(&anchor.translation);
    for e in edges {
        let (i, j) = (index[&e.from], index[&e.to]);
        let rot_i = rotation_of[i].matrix();
        let predicted = rotation_of[i].compose(&e.z.rotation);
        let r_rot = predicted.inverse().compose(&rotation_of[j]).log();
        let rot_ij = predicted.matrix();
        let (o_tt, target) =
            translation_given_rotation(&dm(&e.information), (3, 3), (0, 3), &dm(&r_rot))
                .ok_or_else(|| {
                    SmootherError::Initialisation("an information matrix is singular".into())
                })?;
        let rot_ij = dm(&rot_ij);
        let w_world = &rot_ij * o_tt * rot_ij.transpose();
        let c = -(dm(&(rot_i * e.z.translation)) + &rot_ij * target);
        add_with_anchor(
            &mut positions,
            i,
            j,
            &DMatrix::identity(3, 3),
            &c,
            &w_world,
            &t0,
        );
    }
    let t = positions.solve()?;
    for (k, &pose) in poses.iter().enumerate().skip(1) {
        let p = Vector3::new(
            t[(3 * (k - 1), 0)],
            t[(3 * (k - 1) + 1, 0)],
            t[(3 * (k - 1) + 2, 0)],
        );
        values.insert(pose, Se3::from_parts(rotation_of[k], p))?;
    }
    Ok(())
}
