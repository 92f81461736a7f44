//! Operations on whole pose graphs: the variables of a factor, an initial
//! guess by chaining relative measurements, connected components and the
//! summary printed by `diptych info`.

use crate::graph::{FactorKind, PoseGraph, Value, VarId};
use diptych_geometry::{LieGroup, Se2, Se3};
use nalgebra::Vector2;
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet, HashMap, VecDeque};

/// The variables a factor connects: the first, and the second if it has one.
pub fn factor_variables(kind: &FactorKind) -> (VarId, Option<VarId>) {
    match *kind {
        FactorKind::Between2 { from, to, .. } | FactorKind::Between3 { from, to, .. } => {
            (from, Some(to))
        }
        FactorKind::Prior2 { var, .. } | FactorKind::Prior3 { var, .. } => (var, None),
        FactorKind::Position2 { pose, landmark, .. }
        | FactorKind::Position3 { pose, landmark, .. }
        | FactorKind::RangeBearing2 { pose, landmark, .. } => (pose, Some(landmark)),
    }
}

/// A short stable name of a factor's type, used as a key of
/// [`GraphSummary::factors_by_type`].
pub fn factor_type_name(kind: &FactorKind) -> &'static str {
    match kind {
        FactorKind::Between2 { .. } => "between2",
        FactorKind::Between3 { .. } => "between3",
        FactorKind::Prior2 { .. } => "prior2",
        FactorKind::Prior3 { .. } => "prior3",
        FactorKind::Position2 { .. } => "position2",
        FactorKind::Position3 { .. } => "position3",
        FactorKind::RangeBearing2 { .. } => "range_bearing2",
    }
}

/// Every variable of the graph: those with a value and those named by a factor.
pub fn variables(graph: &PoseGraph) -> BTreeSet<VarId> {
    let mut vars: BTreeSet<VarId> = graph.values.keys().copied().collect();
    for factor in &graph.factors {
        let (a, b) = factor_variables(&factor.kind);
        vars.insert(a);
        vars.extend(b);
    }
    vars
}

/// What [`initialise_by_chaining`] did.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Initialisation {
    /// Connected components (over the between factors) that held at least
    /// one pose without a value; each was anchored separately.
    pub components: usize,
    /// Poses given a value.
    pub poses_initialised: usize,
    /// Landmarks given a value.
    pub landmarks_initialised: usize,
    /// Variables named by a factor that are still without a value (a
    /// landmark seen only from poses that have none, or a type mismatch).
    pub uninitialised: Vec<VarId>,
}

/// Gives every pose and landmark that has no value an initial guess from
/// the measurements, keeping the values that exist.
///
/// Poses: the between factors (`Between2`, `Between3`) form a graph; in each
/// connected component that has a pose without a value, the root is the
/// lowest pose id that has a value, or else the lowest pose id, placed at
/// the origin. Values then propagate along a spanning tree grown from the
/// root that prefers odometry: an edge between poses adjacent in the sorted
/// list of pose ids is taken before any other (a 0-1 breadth-first search),
/// so a sequential trajectory is chained exactly as dead reckoning would,
/// and loop closures only bridge what odometry does not reach. Along an
/// edge `from -> to` with measurement `z`, `T_to = T_from z` and
/// `T_from = T_to z^-1`.
///
/// Landmarks: each takes the value implied by its first observation (in
/// factor order) from a pose that has a value: `l = T act z` for a position
/// measurement, `l = T act (r cos b, r sin b)` for range and bearing.
pub fn initialise_by_chaining(graph: &mut PoseGraph) -> Initialisation {
    let mut report = initialise_poses(graph);
    report.landmarks_initialised = initialise_landmarks(graph);
    report.uninitialised = variables(graph)
        .into_iter()
        .filter(|v| !graph.values.contains_key(v))
        .collect();
    report
}

/// True for a factor kind whose variables are 3D.
fn is_spatial(kind: &FactorKind) -> bool {
    matches!(
        kind,
        FactorKind::Between3 { .. } | FactorKind::Prior3 { .. } | FactorKind::Position3 { .. }
    )
}

/// The value of the pose at the far end of between factor `kind` seen from
/// `near`, or `None` when the types do not match.
fn propagate(kind: &FactorKind, near: VarId, near_value: &Value) -> Option<Value> {
    match (kind, near_value) {
        (FactorKind::Between2 { from, z, .. }, Value::Pose2(t)) => {
            Some(Value::Pose2(if *from == near {
                t.compose(z)
            } else {
                t.compose(&z.inverse())
            }))
        }
        (FactorKind::Between3 { from, z, .. }, Value::Pose3(t)) => {
            Some(Value::Pose3(if *from == near {
                t.compose(z)
            } else {
                t.compose(&z.inverse())
            }))
        }
        _ => None,
    }
}

fn initialise_poses(graph: &mut PoseGraph) -> Initialisation {
    let poses: Vec<VarId> = variables(graph)
        .into_iter()
        .filter(|v| matches!(v, VarId::Pose(_)))
        .collect();
    let index: HashMap<VarId, usize> = poses.iter().enumerate().map(|(i, v)| (*v, i)).collect();
    let mut spatial = vec![false; poses.len()];
    let mut adjacency: Vec<Vec<(usize, usize)>> = vec![Vec::new(); poses.len()];
    for (f, factor) in graph.factors.iter().enumerate() {
        let (a, b) = factor_variables(&factor.kind);
        if let Some(&i) = index.get(&a) {
            spatial[i] |= is_spatial(&factor.kind);
        }
        if let (FactorKind::Between2 { .. } | FactorKind::Between3 { .. }, Some(b)) =
            (&factor.kind, b)
            && let (Some(&i), Some(&j)) = (index.get(&a), index.get(&b))
        {
            spatial[j] |= is_spatial(&factor.kind);
            adjacency[i].push((j, f));
            adjacency[j].push((i, f));
        }
    }
    let mut report = Initialisation::default();
    let mut component_of = vec![usize::MAX; poses.len()];
    for start in 0..poses.len() {
        if component_of[start] != usize::MAX {
            continue;
        }
        let members = collect_component(start, &adjacency, &mut component_of);
        let has_value = |i: usize| graph.values.contains_key(&poses[i]);
        if members.iter().all(|&i| has_value(i)) {
            continue;
        }
        report.components += 1;
        let root = members
            .iter()
            .copied()
            .filter(|&i| has_value(i))
            .min()
            .unwrap_or(start);
        if !has_value(root) {
            let origin = if spatial[root] {
                Value::Pose3(Se3::identity())
            } else {
                Value::Pose2(Se2::identity())
            };
            graph.values.insert(poses[root], origin);
            report.poses_initialised += 1;
        }
        report.poses_initialised += chain_from(root, &poses, &adjacency, graph);
    }
    report
}

/// Marks the component of `start` and returns its members (sorted).
fn collect_component(
    start: usize,
    adjacency: &[Vec<(usize, usize)>],
    component_of: &mut [usize],
) -> Vec<usize> {
    let mut members = vec![start];
    component_of[start] = start;
    let mut next = 0;
    while next < members.len() {
        let node = members[next];
        next += 1;
        for &(other, _) in &adjacency[node] {
            if component_of[other] == usize::MAX {
                component_of[other] = start;
                members.push(other);
            }
        }
    }
    members.sort_unstable();
    members
}

/// 0-1 breadth-first search from `root` (odometry edges cost 0, others 1),
/// giving each reached pose without a value the value chained from its
/// parent. Returns how many poses it initialised.
fn chain_from(
    root: usize,
    poses: &[VarId],
    adjacency: &[Vec<(usize, usize)>],
    graph: &mut PoseGraph,
) -> usize {
    let mut settled = vec![false; poses.len()];
    let mut queue: VecDeque<(usize, Option<(usize, usize)>)> = VecDeque::from([(root, None)]);
    let mut initialised = 0;
    while let Some((node, parent)) = queue.pop_front() {
        if settled[node] {
            continue;
        }
        settled[node] = true;
        if let Some((parent, factor)) = parent
            && !graph.values.contains_key(&poses[node])
        {
            let chained = graph
                .values
                .get(&poses[parent])
                .and_then(|v| propagate(&graph.factors[factor].kind, poses[parent], v));
            match chained {
                Some(value) => {
                    graph.values.insert(poses[node], value);
                    initialised += 1;
                }
                None => continue,
            }
        }
        for &(other, factor) in &adjacency[node] {
            if settled[other] {
                continue;
            }
            if other.abs_diff(node) == 1 {
                queue.push_front((other, Some((node, factor))));
            } else {
                queue.push_back((other, Some((node, factor))));
            }
        }
    }
    initialised
}

/// Landmark position implied by one observation from a pose with a value.
fn landmark_from(kind: &FactorKind, pose_value: &Value) -> Option<Value> {
    match (kind, pose_value) {
        (FactorKind::Position2 { z, .. }, Value::Pose2(t)) => Some(Value::Point2(t.act(z))),
        (FactorKind::Position3 { z, .. }, Value::Pose3(t)) => Some(Value::Point3(t.act(z))),
        (FactorKind::RangeBearing2 { range, bearing, .. }, Value::Pose2(t)) => Some(Value::Point2(
            t.act(&Vector2::new(range * bearing.cos(), range * bearing.sin())),
        )),
        _ => None,
    }
}

fn initialise_landmarks(graph: &mut PoseGraph) -> usize {
    let mut initialised = 0;
    for factor in &graph.factors {
        let (pose, landmark) = match factor.kind {
            FactorKind::Position2 { pose, landmark, .. }
            | FactorKind::Position3 { pose, landmark, .. }
            | FactorKind::RangeBearing2 { pose, landmark, .. } => (pose, landmark),
            _ => continue,
        };
        if graph.values.contains_key(&landmark) {
            continue;
        }
        if let Some(value) = graph
            .values
            .get(&pose)
            .and_then(|p| landmark_from(&factor.kind, p))
        {
            graph.values.insert(landmark, value);
            initialised += 1;
        }
    }
    initialised
}

/// Number of connected components of the factor graph: every variable is a
/// node (including variables no factor touches), every factor an edge among
/// its variables.
pub fn connected_components(graph: &PoseGraph) -> usize {
    let vars: Vec<VarId> = variables(graph).into_iter().collect();
    let index: HashMap<VarId, usize> = vars.iter().enumerate().map(|(i, v)| (*v, i)).collect();
    let mut parent: Vec<usize> = (0..vars.len()).collect();
    fn find(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    let mut components = vars.len();
    for factor in &graph.factors {
        if let (a, Some(b)) = factor_variables(&factor.kind) {
            let (ra, rb) = (find(&mut parent, index[&a]), find(&mut parent, index[&b]));
            if ra != rb {
                parent[ra] = rb;
                components -= 1;
            }
        }
    }
    components
}

/// Smallest and largest id of one kind of variable.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct IdRange {
    /// Smallest id.
    pub min: u64,
    /// Largest id.
    pub max: u64,
}

/// Counts describing a pose graph (what `diptych info` prints).
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct GraphSummary {
    /// Name of the format the graph was read from, if known.
    pub format: Option<String>,
    /// Pose variables.
    pub poses: usize,
    /// Landmark variables.
    pub landmarks: usize,
    /// All factors (measurements and priors).
    pub factors: usize,
    /// Factors per [`factor_type_name`].
    pub factors_by_type: BTreeMap<String, usize>,
    /// Pose-pose factors whose poses are not neighbours in the sorted list
    /// of pose ids. With contiguous ids that is `|i - j| != 1`; where
    /// odometry skips ids (landmark ids interleaved with pose ids, as in
    /// the iSAM Victoria Park file) skipped ids do not count as gaps.
    pub loop_closures: usize,
    /// Connected components of the factor graph (see [`connected_components`]).
    pub components: usize,
    /// Range of pose ids.
    pub pose_ids: Option<IdRange>,
    /// Range of landmark ids.
    pub landmark_ids: Option<IdRange>,
    /// Variables held fixed.
    pub fixed: usize,
    /// True if the graph carries ground truth.
    pub ground_truth: bool,
}

fn id_range(ids: impl Iterator<Item = u64> + Clone) -> Option<IdRange> {
    Some(IdRange {
        min: ids.clone().min()?,
        max: ids.max()?,
    })
}

/// Summarises `graph`, read from a file of the format named `format` if known.
pub fn summarise(graph: &PoseGraph, format: Option<&str>) -> GraphSummary {
    let vars = variables(graph);
    let pose_ids: Vec<u64> = vars
        .iter()
        .filter_map(|v| {
            if let VarId::Pose(i) = v {
                Some(*i)
            } else {
                None
            }
        })
        .collect();
    let landmark_ids = vars
        .iter()
        .filter_map(|v| {
            if let VarId::Landmark(i) = v {
                Some(*i)
            } else {
                None
            }
        })
        .collect::<Vec<_>>();
    let rank: HashMap<u64, usize> = pose_ids.iter().enumerate().map(|(r, i)| (*i, r)).collect();
    let mut factors_by_type = BTreeMap::new();
    let mut loop_closures = 0;
    for factor in &graph.factors {
        *factors_by_type
            .entry(factor_type_name(&factor.kind).to_string())
            .or_insert(0) += 1;
        if let (VarId::Pose(a), Some(VarId::Pose(b))) = factor_variables(&factor.kind)
            && rank[&a].abs_diff(rank[&b]) != 1
        {
            loop_closures += 1;
        }
    }
    GraphSummary {
        format: format.map(str::to_string),
        poses: pose_ids.len(),
        landmarks: landmark_ids.len(),
        factors: graph.factors.len(),
        factors_by_type,
        loop_closures,
        components: connected_components(graph),
        pose_ids: id_range(pose_ids.iter().copied()),
        landmark_ids: id_range(landmark_ids.iter().copied()),
        fixed: graph.fixed.len(),
        ground_truth: graph.ground_truth.is_some(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::Factor;
    use nalgebra::{Matrix2, Matrix3};

    fn between(a: u64, b: u64) -> Factor {
        Factor {
            kind: FactorKind::Between2 {
                from: VarId::Pose(a),
                to: VarId::Pose(b),
                z: Se2::new(1.0, 0.0, 0.0),
                information: Matrix3::identity(),
            },
            line: None,
        }
    }

    #[test]
    fn loop_closures_use_ranks_of_pose_ids() {
        // Ids 0, 2, 5 (gaps), chained, plus one closure 0-5.
        let graph = PoseGraph {
            factors: vec![between(0, 2), between(2, 5), between(5, 0)],
            ..Default::default()
        };
        let s = summarise(&graph, Some("isam"));
        assert_eq!(
            (s.poses, s.factors, s.loop_closures, s.components),
            (3, 3, 1, 1)
        );
        assert_eq!(s.pose_ids, Some(IdRange { min: 0, max: 5 }));
        assert_eq!(s.format.as_deref(), Some("isam"));
    }

    #[test]
    fn components_count_isolated_variables() {
        let mut graph = PoseGraph {
            factors: vec![between(0, 1)],
            ..Default::default()
        };
        graph
            .values
            .insert(VarId::Landmark(9), Value::Point2(Vector2::zeros()));
        graph.factors.push(Factor {
            kind: FactorKind::Position2 {
                pose: VarId::Pose(1),
                landmark: VarId::Landmark(3),
                z: Vector2::new(1.0, 2.0),
                information: Matrix2::identity(),
            },
            line: None,
        });
        assert_eq!(connected_components(&graph), 2);
        let report = initialise_by_chaining(&mut graph);
        assert_eq!(
            (
                report.components,
                report.poses_initialised,
                report.landmarks_initialised
            ),
            (1, 2, 1)
        );
        assert_eq!(
            graph.values[&VarId::Landmark(3)],
            Value::Point2(Vector2::new(2.0, 2.0))
        );
    }
}
