//! Replays a pose graph through iSAM2, pose by pose, as an online system
//! would have seen it.
//!
//! Poses are fed in id order. Step `k` adds the `k`-th pose and every
//! factor whose other ends are already present; a landmark enters with the
//! first factor that reaches it. Each step is an [`Isam2::update_deferred`],
//! as GTSAM's `ISAM2::update`: the wildfire back-substitution of the tree
//! runs at the relinearisation checks (every `relinearize_skip` steps),
//! before the check as in GTSAM, and, which GTSAM does not do, again right
//! after it; and once after the last step (not timed). A new pose is initialised by composing the current estimate
//! ([`Isam2::estimate_of`], which solves only the cliques on the path from
//! the pose's clique to its root) of the most recent pose a between factor
//! of the step links it to with that factor's measurement (the file's value
//! if none does); a new landmark by inverting its first position or
//! range-bearing measurement from the current estimate of its pose (the
//! file's value for other factors). Variables the graph marks fixed are
//! held at their file values; a graph with neither a fixed variable nor a
//! prior has its first pose held fixed (the batch smoother's gauge anchor),
//! which adds no cost.

use super::{Isam2, Isam2Error, Isam2Params};
use crate::error::{FactorRef, SmootherError};
use crate::factor::GraphFactor;
use crate::factors::from_kind;
use crate::problem::Problem;
use crate::values::{Stored, Values};
use diptych_core::{FactorKind, PoseGraph, Value, VarId};
use diptych_geometry::LieGroup;
use nalgebra::Vector2;
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};
use std::time::Instant;

/// What [`replay_graph_with`] does beyond the replay itself.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ReplayOptions {
    /// Evaluate the cost of the factors so far after every step (outside
    /// the timed part; costs one pass over the factors per step).
    pub step_costs: bool,
    /// After the replay, relinearise everything and re-eliminate (a full
    /// Gauss-Newton iteration) up to this many times, until the cost
    /// changes by less than 1e-10 relative, and report the cost.
    pub final_relinearizations: usize,
}

/// One step of a replay.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ReplayStep {
    /// 1-based step number.
    pub step: usize,
    /// The pose added.
    pub pose: VarId,
    /// Factors added.
    pub factors_added: usize,
    /// Seconds spent on the step (initial values, update, and the
    /// back-substitutions of a relinearisation check; the factors are built
    /// before the replay, as a file reader would).
    pub time_s: f64,
    /// Cost of the factors so far at the estimate, if asked for.
    pub cost: Option<f64>,
    /// Cliques built by the update.
    pub cliques_reeliminated: usize,
    /// Cliques in the tree.
    pub cliques: usize,
    /// Variables relinearised.
    pub variables_relinearized: usize,
    /// Variables regularised because nothing constrained them yet.
    pub regularized: usize,
}

/// The outcome of a replay.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ReplayReport {
    /// Steps (poses) fed.
    pub steps: usize,
    /// Variables added.
    pub variables: usize,
    /// Factors added.
    pub factors: usize,
    /// Variables held fixed as a gauge anchor.
    pub anchored: Vec<VarId>,
    /// Cost of the whole graph at the final estimate, `0.5 sum r^T Omega r`
    /// over the dataset's factors (the batch smoother's convention).
    pub final_cost: f64,
    /// The cost after the final relinearisations, if asked for.
    pub relinearized_cost: Option<f64>,
    /// Total time of the steps, s.
    pub total_s: f64,
    /// Mean step time, ms.
    pub mean_step_ms: f64,
    /// 99th percentile of the step times, ms.
    pub p99_step_ms: f64,
    /// Longest step, ms.
    pub max_step_ms: f64,
    /// Sum over steps of the variables relinearised.
    pub relinearized_total: usize,
    /// Sum over steps of the cliques re-eliminated.
    pub cliques_reeliminated_total: usize,
    /// Sum over steps of the variables re-eliminated (frontal variables of
    /// the rebuilt tops, GTSAM's `ISAM2Result::variablesReeliminated`).
    pub variables_reeliminated_total: usize,
    /// Every variable that was ever regularised.
    pub regularized: Vec<VarId>,
    /// The final estimate (the relinearised one if asked for).
    #[serde(skip)]
    pub values: Values,
}

/// [`replay_graph_with`] with default options.
pub fn replay_graph(
    graph: &PoseGraph,
    params: &Isam2Params,
    observer: &mut dyn FnMut(&ReplayStep),
) -> Result<ReplayReport, Isam2Error> {
    replay_graph_with(graph, params, &ReplayOptions::default(), observer)
}

/// The step at which each factor is added and the poses in feeding order.
fn schedule(graph: &PoseGraph) -> (Vec<VarId>, Vec<Vec<usize>>) {
    let poses: Vec<VarId> = graph
        .values
        .keys()
        .copied()
        .filter(|k| matches!(k, VarId::Pose(_)))
        .collect();
    let rank: BTreeMap<VarId, usize> = poses.iter().enumerate().map(|(i, &p)| (p, i)).collect();
    let pose_step = |keys: &[VarId]| keys.iter().filter_map(|k| rank.get(k)).copied().max();
    let mut landmark_step: BTreeMap<VarId, usize> = BTreeMap::new();
    for f in &graph.factors {
        let keys = endpoints(&f.kind);
        let step = pose_step(&keys).unwrap_or(0);
        for k in keys.iter().filter(|k| !rank.contains_key(k)) {
            let entry = landmark_step.entry(*k).or_insert(step);
            *entry = (*entry).min(step);
        }
    }
    let mut steps = vec![Vec::new(); poses.len()];
    for (i, f) in graph.factors.iter().enumerate() {
        let step = endpoints(&f.kind)
            .iter()
            .filter_map(|k| rank.get(k).or_else(|| landmark_step.get(k)))
            .copied()
            .max()
            .unwrap_or(0);
        if let Some(s) = steps.get_mut(step) {
            s.push(i);
        }
    }
    (poses, steps)
}

fn endpoints(kind: &FactorKind) -> Vec<VarId> {
    match *kind {
        FactorKind::Between2 { from, to, .. } | FactorKind::Between3 { from, to, .. } => {
            vec![from, to]
        }
        FactorKind::Prior2 { var, .. } | FactorKind::Prior3 { var, .. } => vec![var],
        FactorKind::Position2 { pose, landmark, .. }
        | FactorKind::Position3 { pose, landmark, .. }
        | FactorKind::RangeBearing2 { pose, landmark, .. } => vec![pose, landmark],
    }
}

/// The value of `key` known so far: new this step, or estimated.
fn current(isam: &Isam2, fresh: &Values, key: VarId) -> Option<Value> {
    fresh
        .value(key)
        .or_else(|| isam.estimate_stored(key.into())?.builtin().copied())
}

/// The other pose of a between factor on `pose`, and whether `pose` is its
/// `to` end.
fn link(kind: &FactorKind, pose: VarId) -> Option<(VarId, bool)> {
    match *kind {
        FactorKind::Between2 { from, to, .. } | FactorKind::Between3 { from, to, .. }
            if to == pose =>
        {
            Some((from, true))
        }
        FactorKind::Between2 { from, to, .. } | FactorKind::Between3 { from, to, .. }
            if from == pose =>
        {
            Some((to, false))
        }
        _ => None,
    }
}

/// The pose at the far end of between factor `kind` from the current
/// estimate of `other` (`forward` when `other` is the factor's `from`).
fn chained(isam: &Isam2, kind: &FactorKind, other: VarId, forward: bool) -> Option<Value> {
    Some(
        match (*isam.estimate_stored(other.into())?.builtin()?, kind) {
            (Value::Pose2(o), FactorKind::Between2 { z, .. }) => Value::Pose2(if forward {
                o.compose(z)
            } else {
                o.compose(&z.inverse())
            }),
            (Value::Pose3(o), FactorKind::Between3 { z, .. }) => Value::Pose3(if forward {
                o.compose(z)
            } else {
                o.compose(&z.inverse())
            }),
            _ => return None,
        },
    )
}

/// A landmark initialised from a measurement of it.
fn inverted(isam: &Isam2, fresh: &Values, kind: &FactorKind) -> Option<Value> {
    match *kind {
        FactorKind::Position2 { pose, z, .. } => match current(isam, fresh, pose)? {
            Value::Pose2(p) => Some(Value::Point2(p.act(&z))),
            _ => None,
        },
        FactorKind::RangeBearing2 {
            pose,
            range,
            bearing,
            ..
        } => match current(isam, fresh, pose)? {
            Value::Pose2(p) => Some(Value::Point2(
                p.act(&(Vector2::new(bearing.cos(), bearing.sin()) * range)),
            )),
            _ => None,
        },
        FactorKind::Position3 { pose, z, .. } => match current(isam, fresh, pose)? {
            Value::Pose3(p) => Some(Value::Point3(p.act(&z))),
            _ => None,
        },
        _ => None,
    }
}

/// Everything the replay carries from step to step.
struct Replay<'g> {
    graph: &'g PoseGraph,
    isam: Isam2,
    held: BTreeSet<VarId>,
    /// The graph's factors, built before the replay and taken by their step.
    factors: Vec<Option<Box<dyn GraphFactor>>>,
}

impl Replay<'_> {
    /// Adds `key` with `value`: held fixed, or among this step's new values.
    fn introduce(
        &mut self,
        fresh: &mut Values,
        key: VarId,
        value: Value,
    ) -> Result<(), Isam2Error> {
        if self.held.contains(&key) {
            let file = self.graph.values.get(&key).copied().unwrap_or(value);
            self.isam
                .add_fixed_stored(key.into(), Stored::Builtin(file))
        } else {
            fresh.put(key.into(), Stored::Builtin(value));
            Ok(())
        }
    }

    fn present(&self, fresh: &Values, key: VarId) -> bool {
        fresh.contains(key) || self.isam.linearization_point().contains(key)
    }

    fn step(
        &mut self,
        pose: VarId,
        factor_indices: &[usize],
    ) -> Result<super::UpdateResult, Isam2Error> {
        let graph = self.graph;
        let mut fresh = Values::new();
        let mut links: Vec<(VarId, bool, usize)> = factor_indices
            .iter()
            .filter_map(|&i| link(&graph.factors[i].kind, pose).map(|(o, f)| (o, f, i)))
            .collect();
        links.sort_unstable_by(|a, b| b.0.cmp(&a.0).then(b.2.cmp(&a.2)));
        let start = links
            .iter()
            .find_map(|&(other, forward, i)| {
                chained(&self.isam, &graph.factors[i].kind, other, forward)
            })
            .or_else(|| graph.values.get(&pose).copied())
            .ok_or(SmootherError::UnknownVariable(pose.into()))?;
        self.introduce(&mut fresh, pose, start)?;
        let mut factors: Vec<Box<dyn GraphFactor>> = Vec::with_capacity(factor_indices.len());
        for &i in factor_indices {
            let kind = &graph.factors[i].kind;
            for key in endpoints(kind) {
                if !self.present(&fresh, key) {
                    let value = inverted(&self.isam, &fresh, kind)
                        .or_else(|| graph.values.get(&key).copied())
                        .ok_or(SmootherError::UnknownVariable(key.into()))?;
                    self.introduce(&mut fresh, key, value)?;
                }
            }
            factors.push(
                self.factors[i]
                    .take()
                    .unwrap_or_else(|| unreachable!("factor {i} is fed once")),
            );
        }
        let result = self.isam.update_deferred(factors, &fresh, &[])?;
        if result.relinearization_checked {
            let recomputed = self.isam.update_delta();
            return Ok(super::UpdateResult {
                variables_recomputed: result.variables_recomputed + recomputed,
                ..result
            });
        }
        Ok(result)
    }
}

/// Replays `graph` through iSAM2 with `params` (see the module docs),
/// calling `observer` after every step.
pub fn replay_graph_with(
    graph: &PoseGraph,
    params: &Isam2Params,
    options: &ReplayOptions,
    observer: &mut dyn FnMut(&ReplayStep),
) -> Result<ReplayReport, Isam2Error> {
    let mut problem = Problem::from_graph(graph)?;
    let (poses, steps) = schedule(graph);
    let has_prior = graph.factors.iter().any(|f| {
        matches!(
            f.kind,
            FactorKind::Prior2 { .. } | FactorKind::Prior3 { .. }
        )
    });
    let mut held = graph.fixed.clone();
    let anchored: Vec<VarId> = if held.is_empty() && !has_prior {
        poses.first().copied().into_iter().collect()
    } else {
        Vec::new()
    };
    held.extend(anchored.iter().copied());
    let factors = graph
        .factors
        .iter()
        .enumerate()
        .map(|(index, f)| {
            from_kind(&f.kind, None)
                .map(Some)
                .map_err(|_| SmootherError::BadInformation {
                    factor: FactorRef {
                        index,
                        line: f.line,
                    },
                })
        })
        .collect::<Result<_, _>>()?;
    let mut replay = Replay {
        graph,
        isam: Isam2::new(*params),
        held,
        factors,
    };
    let mut report = ReplayReport {
        anchored,
        ..ReplayReport::default()
    };
    let mut times = Vec::with_capacity(poses.len());
    let mut regularized = BTreeSet::new();
    for (s, (&pose, factor_indices)) in poses.iter().zip(&steps).enumerate() {
        let t = Instant::now();
        let result = replay.step(pose, factor_indices)?;
        let time_s = t.elapsed().as_secs_f64();
        times.push(time_s);
        report.relinearized_total += result.variables_relinearized;
        report.cliques_reeliminated_total += result.cliques_reeliminated;
        report.variables_reeliminated_total += result.variables_reeliminated;
        regularized.extend(result.regularized.iter().filter_map(|k| k.var_id()));
        let cost = if options.step_costs {
            Some(replay.isam.cost()?)
        } else {
            None
        };
        observer(&ReplayStep {
            step: s + 1,
            pose,
            factors_added: factor_indices.len(),
            time_s,
            cost,
            cliques_reeliminated: result.cliques_reeliminated,
            cliques: result.cliques,
            variables_relinearized: result.variables_relinearized,
            regularized: result.regularized.len(),
        });
    }
    report.steps = poses.len();
    report.variables = replay.isam.num_variables();
    report.factors = replay.isam.num_factors();
    report.regularized = regularized.into_iter().collect();
    fill_times(&mut report, &mut times);
    replay.isam.update_delta();
    report.values = replay.isam.calculate_estimate();
    report.final_cost = graph_cost(&mut problem, &report.values)?;
    if options.final_relinearizations > 0 {
        let mut previous = report.final_cost;
        for _ in 0..options.final_relinearizations {
            replay.isam.relinearize_all()?;
            report.values = replay.isam.calculate_estimate();
            let cost = graph_cost(&mut problem, &report.values)?;
            let converged = (previous - cost).abs() <= 1e-10 * previous.abs();
            previous = cost;
            if converged {
                break;
            }
        }
        report.relinearized_cost = Some(previous);
    }
    Ok(report)
}

fn graph_cost(problem: &mut Problem, values: &Values) -> Result<f64, SmootherError> {
    problem.set_values(values)?;
    problem.cost()
}

fn fill_times(report: &mut ReplayReport, times: &mut [f64]) {
    report.total_s = times.iter().sum();
    if times.is_empty() {
        return;
    }
    report.mean_step_ms = 1e3 * report.total_s / times.len() as f64;
    times.sort_by(f64::total_cmp);
    let p99 = ((0.99 * times.len() as f64).ceil() as usize).clamp(1, times.len()) - 1;
    report.p99_step_ms = 1e3 * times[p99];
    report.max_step_ms = 1e3 * times[times.len() - 1];
}
