//! The precision of a laser pose graph's accepted loop closures, each
//! checked against a reference relation where the two overlap (issue 16:
//! no accepted closure whose relation error exceeds 1 m).
//!
//! A closure measures `anchor_from_node = x_a^-1 x_n` between the poses of
//! two nodes, at the times `t_a`, `t_n` of their scans: the node's scan
//! matched to a submap, expressed in the frame of the submap's anchor (its
//! first node). A relation ([`diptych_datasets::relations`]) gives
//! `x(t1)^-1 x(t2)` between two scan times. They overlap when one endpoint
//! of the relation lies within [`ClosurePrecisionSettings::tolerance_s`]
//! of the scans the closure was matched against (the times of the
//! submap's nodes, first to last; the anchor node alone for a closure
//! added by hand) and the other within it of `t_n`, in either order.
//!
//! The closure is carried to the relation's endpoints by the final
//! trajectory's motions between each node time and its endpoint (`x̂` the
//! trajectory, interpolated as the relations metric does,
//! [`crate::interpolate_se2`], clamped to its span):
//!
//! ```text
//! t1 ~ t_a, t2 ~ t_n:  predicted = (x̂(t1)^-1 x̂(t_a)) z (x̂(t_n)^-1 x̂(t2))
//! t1 ~ t_n, t2 ~ t_a:  predicted = (x̂(t1)^-1 x̂(t_n)) z^-1 (x̂(t_a)^-1 x̂(t2))
//! ```
//!
//! with `z` the measured `anchor_from_node`, and its error is the
//! relations metric's ([`crate::relations::relation_error`]):
//! `E = predicted expected^-1`, translation `||translation(E)||` (m),
//! rotation `|theta(E)|` (deg). A checked error is the closure's and the
//! trajectory's over those two gaps together (`anchor_gap_s`,
//! `node_gap_s`, reported; none with both zero): of the relations that
//! overlap a closure, the one with the smallest sum of the two gaps is used
//! (the first in the file on a tie). On the anchor side the gap runs
//! within the submap (its nodes chained by local scan matching); between
//! nodes the trajectory is a node's pose composed with raw odometry.
//!
//! The default tolerance, 0.5 s, is two or three scans of the Intel and
//! MIT CSAIL logs (a scan every 0.2 s or so; nodes at the scans that pass
//! the motion filter), over which the robot moves a few tens of
//! centimetres. A closure is counted correct when both its errors are
//! within [`ClosurePrecisionSettings::correct_translation_m`] and
//! [`ClosurePrecisionSettings::correct_rotation_deg`] (0.2 m and 2 deg by
//! default, a few times the relations error of a whole trajectory), and
//! listed as exceeding the goal when its translation error is above
//! [`ClosurePrecisionSettings::limit_m`] (1 m).
//!
//! Every accepted closure is checked, labelled by what the back end made
//! of it ([`ClosureStatus`]): the retracted and down-weighted ones too, as
//! the goal is about what the search accepts.

use crate::{MetricError, interpolate_se2, relations::relation_error};
use diptych_datasets::relations::Relation;
use diptych_geometry::{LieGroup, Se2};
use diptych_laser_graph::{Closure, ClosureOrigin, LaserPoseGraph};
use serde::{Deserialize, Serialize};
use std::ops::Range;

/// How closures are matched to relations and judged (see the module
/// documentation).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClosurePrecisionSettings {
    /// The largest gap between a relation's endpoint time and the node
    /// times (or the submap's span) it is matched to, s.
    pub tolerance_s: f64,
    /// A closure is correct with a translation error at most this, m.
    pub correct_translation_m: f64,
    /// ... and a rotation error at most this, deg.
    pub correct_rotation_deg: f64,
    /// A closure whose translation error is above this exceeds the goal,
    /// m.
    pub limit_m: f64,
}

impl Default for ClosurePrecisionSettings {
    /// 0.5 s of tolerance, correct within 0.2 m and 2 deg, the goal's 1 m.
    fn default() -> Self {
        Self {
            tolerance_s: 0.5,
            correct_translation_m: 0.2,
            correct_rotation_deg: 2.0,
            limit_m: 1.0,
        }
    }
}

/// What the back end made of a closure.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClosureStatus {
    /// In the graph at the end with a kernel weight of at least the
    /// graph's `min_weight`.
    Kept,
    /// In the graph at the end with a weight below `min_weight`.
    Downweighted,
    /// Retracted: no longer a factor.
    Retracted,
}

impl ClosureStatus {
    /// The status of `closure` in a graph whose `min_weight` is
    /// `min_weight`.
    pub fn of(closure: &Closure, min_weight: f64) -> Self {
        if closure.retracted {
            Self::Retracted
        } else if closure.weight < min_weight {
            Self::Downweighted
        } else {
            Self::Kept
        }
    }

    /// The name in reports.
    pub fn name(self) -> &'static str {
        match self {
            Self::Kept => "kept",
            Self::Downweighted => "down-weighted",
            Self::Retracted => "retracted",
        }
    }
}

/// One closure checked against the relation it overlaps.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClosureCheck {
    /// Its index in the graph's closures.
    pub closure: usize,
    /// The node whose scan was matched.
    pub node: usize,
    /// The anchor node.
    pub anchor: usize,
    /// The node's scan time, s.
    pub node_time: f64,
    /// The anchor's scan time, s.
    pub anchor_time: f64,
    /// What the back end made of it.
    pub status: ClosureStatus,
    /// Added by hand (`LaserPoseGraph::add_closure`), not by the search.
    pub manual: bool,
    /// Its kernel weight at the end (the weight it was retracted at, if
    /// retracted).
    pub weight: f64,
    /// The relation's 1-based line in its file (0: not from a file).
    pub relation_line: usize,
    /// The relation's `t1` lies near the anchor's submap (not the node).
    pub anchor_first: bool,
    /// `|t - t_a|` of the relation endpoint on the anchor's side, s.
    pub anchor_gap_s: f64,
    /// `|t - t_n|` of the relation endpoint on the node's side, s.
    pub node_gap_s: f64,
    /// `||translation(E)||`, m.
    pub translation_m: f64,
    /// `|theta(E)|`, deg.
    pub rotation_deg: f64,
}

/// The closures of a run checked against the relations.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClosurePrecision {
    /// The settings used.
    pub settings: ClosurePrecisionSettings,
    /// Closures accepted (all of the graph's, retracted ones included).
    pub closures: usize,
    /// Closures that overlap a relation (the checked ones).
    pub evaluated: usize,
    /// Closures that overlap no relation.
    pub not_overlapping: usize,
    /// Checked closures within the correctness thresholds.
    pub correct: usize,
    /// `correct / evaluated` (`None` with nothing evaluated).
    pub precision: Option<f64>,
    /// The largest translation error of a checked closure, m.
    pub max_translation_m: Option<f64>,
    /// The largest rotation error of a checked closure, deg.
    pub max_rotation_deg: Option<f64>,
    /// The checked closures whose translation error exceeds
    /// `settings.limit_m`, in closure order.
    pub exceeding: Vec<ClosureCheck>,
    /// Every checked closure, in closure order.
    pub checks: Vec<ClosureCheck>,
}

/// Checks every closure of `closures` against `relations` (see the module
/// documentation).
///
/// `times[k]` is the time of `trajectory[k]`, the run's final trajectory
/// (pose 0 the initial pose, pose `k + 1` that of step `k`);
/// `node_steps[i]` is the step node `i` was made at
/// (`LaserPoseGraph::node_steps`), so its pose is
/// `trajectory[node_steps[i] + 1]`; `submap_nodes[k]` the nodes of submap
/// `k` (`Submap::nodes` of the graph's `local_slam()`), for the closures
/// the search found; `min_weight` is the graph's
/// (`LaserPoseGraphConfig::min_weight`), for the labels.
///
/// Errors: `times` and `trajectory` of different lengths, pose times that
/// decrease, a closure node without a step or a step without a pose, a
/// closure's submap missing or without nodes, non-finite inputs, settings
/// that are negative or not finite.
#[allow(clippy::too_many_arguments)]
pub fn closure_precision(
    times: &[f64],
    trajectory: &[Se2],
    closures: &[Closure],
    node_steps: &[usize],
    submap_nodes: &[Range<usize>],
    min_weight: f64,
    relations: &[Relation],
    settings: &ClosurePrecisionSettings,
) -> Result<ClosurePrecision, MetricError> {
    if times.len() != trajectory.len() {
        return Err(MetricError::LengthMismatch {
            left: trajectory.len(),
            right: times.len(),
        });
    }
    let s = settings;
    if ![
        s.tolerance_s,
        s.correct_translation_m,
        s.correct_rotation_deg,
        s.limit_m,
    ]
    .iter()
    .all(|v| v.is_finite() && *v >= 0.0)
    {
        return Err(MetricError::InvalidArgument(
            "closure precision settings must be finite and non-negative",
        ));
    }
    crate::relations::check_inputs(times, trajectory, relations)?;
    let pose_index = |node: usize| {
        node_steps
            .get(node)
            .map(|step| step + 1)
            .filter(|&k| k < trajectory.len())
            .ok_or(MetricError::InvalidArgument(
                "a closure node without a step or a pose",
            ))
    };
    let pose_at = |t: f64| {
        let t = t.clamp(times[0], times[times.len() - 1]);
        // In the span after clamping, so the interpolation has a pose.
        interpolate_se2(times, trajectory, t).unwrap_or(trajectory[0])
    };
    let mut checks = Vec::new();
    for (index, closure) in closures.iter().enumerate() {
        let (a, n) = (pose_index(closure.anchor)?, pose_index(closure.node)?);
        let (anchor_time, node_time) = (times[a], times[n]);
        let span = match closure.origin {
            ClosureOrigin::Search { submap, .. } => {
                let nodes = submap_nodes.get(submap).filter(|r| !r.is_empty()).ok_or(
                    MetricError::InvalidArgument("a closure's submap missing or without nodes"),
                )?;
                (
                    times[pose_index(nodes.start)?],
                    times[pose_index(nodes.end - 1)?],
                )
            }
            ClosureOrigin::Manual => (anchor_time, anchor_time),
        };
        let Some(overlap) = nearest_overlap(relations, span, anchor_time, node_time, s.tolerance_s)
        else {
            continue;
        };
        let Overlap {
            relation,
            anchor_first,
            anchor_gap_s,
            node_gap_s,
        } = overlap;
        let z = closure.constraint.measured;
        let (first, second, between) = if anchor_first {
            ((a, relation.t1), (n, relation.t2), z)
        } else {
            ((n, relation.t1), (a, relation.t2), z.inverse())
        };
        let predicted = pose_at(first.1)
            .between(&trajectory[first.0])
            .compose(&between)
            .compose(&trajectory[second.0].between(&pose_at(second.1)));
        let (translation_m, rotation) =
            relation_error(&Se2::identity(), &predicted, &relation.delta);
        checks.push(ClosureCheck {
            closure: index,
            node: closure.node,
            anchor: closure.anchor,
            node_time,
            anchor_time,
            status: ClosureStatus::of(closure, min_weight),
            manual: closure.origin == ClosureOrigin::Manual,
            weight: closure.weight,
            relation_line: relation.line,
            anchor_first,
            anchor_gap_s,
            node_gap_s,
            translation_m,
            rotation_deg: rotation.to_degrees(),
        });
    }
    let correct = checks
        .iter()
        .filter(|c| {
            c.translation_m <= s.correct_translation_m && c.rotation_deg <= s.correct_rotation_deg
        })
        .count();
    let max = |f: fn(&ClosureCheck) -> f64| checks.iter().map(f).reduce(f64::max);
    Ok(ClosurePrecision {
        settings: *settings,
        closures: closures.len(),
        evaluated: checks.len(),
        not_overlapping: closures.len() - checks.len(),
        correct,
        precision: (!checks.is_empty()).then(|| correct as f64 / checks.len() as f64),
        max_translation_m: max(|c| c.translation_m),
        max_rotation_deg: max(|c| c.rotation_deg),
        exceeding: checks
            .iter()
            .filter(|c| c.translation_m > s.limit_m)
            .copied()
            .collect(),
        checks,
    })
}

/// [`closure_precision`] of the closures of `graph`, a finished run whose
/// final trajectory is `trajectory` at `times` (its nodes' steps, its
/// submaps' nodes and its `min_weight` taken from it).
///
/// Errors: those of [`closure_precision`].
pub fn graph_closure_precision(
    graph: &LaserPoseGraph,
    times: &[f64],
    trajectory: &[Se2],
    relations: &[Relation],
    settings: &ClosurePrecisionSettings,
) -> Result<ClosurePrecision, MetricError> {
    let submap_nodes: Vec<Range<usize>> = graph
        .local_slam()
        .map(|l| l.submaps().iter().map(|s| s.nodes.clone()).collect())
        .unwrap_or_default();
    closure_precision(
        times,
        trajectory,
        graph.closures(),
        &graph.node_steps(),
        &submap_nodes,
        graph.config().min_weight,
        relations,
        settings,
    )
}

/// A relation overlapping a closure.
struct Overlap<'a> {
    relation: &'a Relation,
    anchor_first: bool,
    anchor_gap_s: f64,
    node_gap_s: f64,
}

/// Of the relations with one endpoint within `tolerance_s` of `span` (the
/// times of the anchor's submap, first to last) and the other within it
/// of `node_time`, the one whose endpoints are nearest `anchor_time` and
/// `node_time` (the smallest sum of the two gaps; the first on a tie).
fn nearest_overlap(
    relations: &[Relation],
    span: (f64, f64),
    anchor_time: f64,
    node_time: f64,
    tolerance_s: f64,
) -> Option<Overlap<'_>> {
    let near_span = |t: f64| t >= span.0 - tolerance_s && t <= span.1 + tolerance_s;
    let mut best: Option<Overlap> = None;
    for relation in relations {
        for anchor_first in [true, false] {
            let (at_anchor, at_node) = if anchor_first {
                (relation.t1, relation.t2)
            } else {
                (relation.t2, relation.t1)
            };
            let (anchor_gap_s, node_gap_s) =
                ((at_anchor - anchor_time).abs(), (at_node - node_time).abs());
            if near_span(at_anchor)
                && node_gap_s <= tolerance_s
                && best
                    .as_ref()
                    .is_none_or(|b| anchor_gap_s + node_gap_s < b.anchor_gap_s + b.node_gap_s)
            {
                best = Some(Overlap {
                    relation,
                    anchor_first,
                    anchor_gap_s,
                    node_gap_s,
                });
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use diptych_laser::RelativeConstraint;
    use diptych_laser_graph::NodeBelief;
    use nalgebra::Matrix3;

    fn relation(line: usize, t1: f64, t2: f64, delta: Se2) -> Relation {
        Relation {
            line,
            t1,
            t2,
            delta,
        }
    }

    fn closure(anchor: usize, node: usize, measured: Se2) -> Closure {
        Closure {
            node,
            anchor,
            constraint: RelativeConstraint {
                measured,
                covariance: Matrix3::identity() * 1e-4,
            },
            origin: ClosureOrigin::Manual,
            weight: 1.0,
            absorbed: true,
            retracted: false,
            prior: NodeBelief {
                pose: Se2::identity(),
                covariance: None,
            },
        }
    }

    /// A drive along x at 1 m/s turning at 0.1 rad/s, a pose every 0.1 s
    /// from t = 0 to 20 s (pose 0 the initial one, at t = 0).
    fn drive() -> (Vec<f64>, Vec<Se2>) {
        let times: Vec<f64> = (0..=200).map(|k| k as f64 * 0.1).collect();
        let poses = times
            .iter()
            .map(|&t| Se2::exp(&nalgebra::Vector3::new(t, 0.0, 0.1 * t)))
            .collect();
        (times, poses)
    }

    #[test]
    fn a_closure_is_carried_to_the_relations_endpoints_in_either_order() {
        let (times, poses) = drive();
        // Nodes 0, 1, 2 (submap 0) at t = 2, 3, 4 s, node 3 at 15 s, node 4
        // at 10 s, node 5 at 18 s (steps 19, 29, 39, 149, 99, 179: poses
        // one after).
        let node_steps = [19, 29, 39, 149, 99, 179];
        let submap_nodes = [0..3, 3..6];
        let truth = |t: f64| poses[(t * 10.0).round() as usize];
        let exact = |t1: f64, t2: f64| truth(t1).between(&truth(t2));
        let searched = |c: Closure| Closure {
            origin: ClosureOrigin::Search {
                submap: 0,
                mean_log_likelihood: 0.0,
            },
            ..c
        };
        let closures = [
            // 0: anchor 0 (2 s), node 3 (15 s), measured exactly.
            closure(0, 3, exact(2.0, 15.0)),
            // 1: anchor 0, node 4 (10 s), measured 1.5 m off along x.
            closure(0, 4, exact(2.0, 10.0).compose(&Se2::new(1.5, 0.0, 0.0))),
            // 2: node 5 (18 s) matched to submap 0, measured exactly.
            searched(closure(0, 5, exact(2.0, 18.0))),
            // 3: the same by hand: only the anchor's time counts.
            closure(0, 5, exact(2.0, 18.0)),
        ];
        let relations = [
            // Closure 0, swapped, 0.3 s from each node: gaps 0.6 s in all.
            relation(1, 15.3, 1.7, exact(15.3, 1.7)),
            // Closure 0 in order, 0.4 + 0.3 s: not the nearest.
            relation(2, 2.4, 15.3, exact(2.4, 15.3)),
            // Closure 1 in order, 0.2 s from each.
            relation(3, 2.2, 9.8, exact(2.2, 9.8)),
            // Near no closure's node.
            relation(4, 2.0, 12.0, exact(2.0, 12.0)),
            // In submap 0's span (1.8 s from its anchor), 0.1 s from node 5.
            relation(5, 3.8, 18.1, exact(3.8, 18.1)),
        ];
        let settings = ClosurePrecisionSettings::default();
        let check = |settings: &ClosurePrecisionSettings| {
            closure_precision(
                &times,
                &poses,
                &closures,
                &node_steps,
                &submap_nodes,
                0.1,
                &relations,
                settings,
            )
            .expect("checks")
        };
        let p = check(&settings);
        assert_eq!((p.closures, p.evaluated, p.not_overlapping), (4, 3, 1));
        let [first, second, third] = [p.checks[0], p.checks[1], p.checks[2]];
        assert_eq!(
            (first.closure, first.relation_line, first.anchor_first),
            (0, 1, false),
            "{first:?}"
        );
        assert!((first.anchor_gap_s - 0.3).abs() < 1e-9);
        assert!((first.node_gap_s - 0.3).abs() < 1e-9);
        assert!(first.translation_m < 1e-9 && first.rotation_deg < 1e-6);
        assert_eq!((second.relation_line, second.anchor_first), (3, true));
        // The 1.5 m error at the node, seen from the relation's endpoint
        // 0.2 s later along the trajectory: still 1.5 m (a translation
        // error in the node frame, carried by a rigid motion).
        assert!((second.translation_m - 1.5).abs() < 1e-6, "{second:?}");
        assert_eq!((third.closure, third.relation_line), (2, 5), "{third:?}");
        assert!((third.anchor_gap_s - 1.8).abs() < 1e-9);
        assert!(third.translation_m < 1e-9 && third.rotation_deg < 1e-6);
        assert_eq!((p.correct, p.precision), (2, Some(2.0 / 3.0)));
        assert_eq!(p.exceeding.len(), 1);
        assert_eq!(p.exceeding[0].closure, 1);
        assert!((p.max_translation_m.expect("checked") - 1.5).abs() < 1e-6);
        // A tighter tolerance keeps closures 1 (0.2 s) and 2 (0.1 s from
        // the node, inside the submap's span) and drops closure 0 (0.3 s).
        let p = check(&ClosurePrecisionSettings {
            tolerance_s: 0.25,
            ..settings
        });
        assert_eq!((p.evaluated, p.not_overlapping), (2, 2));
        assert_eq!((p.checks[0].closure, p.checks[1].closure), (1, 2));
    }

    #[test]
    fn closures_are_labelled_by_what_the_back_end_made_of_them() {
        let mut c = closure(0, 1, Se2::identity());
        assert_eq!(ClosureStatus::of(&c, 0.1), ClosureStatus::Kept);
        c.weight = 0.05;
        assert_eq!(ClosureStatus::of(&c, 0.1), ClosureStatus::Downweighted);
        c.retracted = true;
        assert_eq!(ClosureStatus::of(&c, 0.1), ClosureStatus::Retracted);
    }

    #[test]
    fn bad_inputs_are_errors() {
        let (times, poses) = drive();
        let closures = [closure(0, 1, Se2::identity())];
        let settings = ClosurePrecisionSettings::default();
        let run = |times: &[f64], steps: &[usize], settings: &ClosurePrecisionSettings| {
            closure_precision(times, &poses, &closures, steps, &[], 0.1, &[], settings)
        };
        assert!(matches!(
            run(&times[1..], &[0, 1], &settings),
            Err(MetricError::LengthMismatch { .. })
        ));
        // Node 1 has no step; a step past the trajectory has no pose.
        assert!(matches!(
            run(&times, &[0], &settings),
            Err(MetricError::InvalidArgument(_))
        ));
        assert!(matches!(
            run(&times, &[0, 200], &settings),
            Err(MetricError::InvalidArgument(_))
        ));
        let negative = ClosurePrecisionSettings {
            tolerance_s: -1.0,
            ..settings
        };
        assert!(matches!(
            run(&times, &[0, 1], &negative),
            Err(MetricError::InvalidArgument(_))
        ));
        // No relation: nothing evaluated, no precision.
        let p = run(&times, &[0, 1], &settings).expect("checks");
        assert_eq!((p.evaluated, p.not_overlapping, p.precision), (0, 1, None));
        // A searched closure whose submap is unknown.
        let searched = [Closure {
            origin: ClosureOrigin::Search {
                submap: 0,
                mean_log_likelihood: 0.0,
            },
            ..closures[0]
        }];
        assert!(matches!(
            closure_precision(&times, &poses, &searched, &[0, 1], &[], 0.1, &[], &settings),
            Err(MetricError::InvalidArgument(_))
        ));
    }
}
