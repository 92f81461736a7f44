//! A step stream as factors: the whole stream as a pose graph for the batch
//! smoother, and the same factors one step at a time for the online
//! smoother, so that both minimise one objective.
//!
//! - Variables: `Pose(k)` for pose `k` of the stream (0 = initial pose,
//!   `k` = after step `k`) and `Landmark(id)` for every landmark with a known
//!   association (`Observation::landmark` is `Some`). Observations without
//!   association are left out: a pose graph has no data association.
//! - `Prior2` on `Pose(0)`: the stream's initial pose with information
//!   `initial_covariance^-1` ([`pose_zero_prior`]); pose 0 is held fixed
//!   instead when that covariance is not positive definite.
//! - `Between2` from `Pose(k-1)` to `Pose(k)` per step ([`step_factor`]): the step's controls
//!   compounded with [`diptych_models::compound`] from the dead-reckoned pose
//!   `k - 1` give the measured increment `z = T_{k-1}^-1 T_k` and the
//!   covariance of the predicted pose in its right tangent, which is the
//!   right tangent of `z` too. The information is the inverse of that
//!   covariance after adding [`StreamGraphOptions::variance_floor`] to its
//!   diagonal: a step without controls (a robot at rest) or with a single
//!   two-input control has a singular covariance.
//! - `RangeBearing2` or `Position2` (after the stream's sensor) per
//!   associated observation, information `sensor.covariance^-1`.
//! - Initial values: poses by dead reckoning, each landmark by the inverse
//!   observation model from the first pose that saw it.
//! - Ground truth: the stream's true poses and landmarks, for the variables
//!   present, where known.

use crate::error::InvalidData;
use crate::graph::{Factor, FactorKind, PoseGraph, Value, VarId};
use crate::stream::{SensorKind, Stream};
use diptych_geometry::{LieGroup, Se2};
use diptych_models::{
    AnyMotionModel, Control, MeasurementModel, Position2, RangeBearing2, compound,
};
use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};
use std::collections::BTreeMap;

/// Options of the conversion, shared by the batch graph and the online
/// smoother so that both minimise one objective.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StreamGraphOptions {
    /// Added to the diagonal of every compounded step covariance over
    /// `[x, y, theta]` (m^2, m^2, rad^2) before inversion.
    pub variance_floor: [f64; 3],
}

impl Default for StreamGraphOptions {
    /// A floor of (1 mm)^2 and (1 mrad)^2. A much smaller floor turns the
    /// direction a two-input control cannot move (sideways, for the
    /// velocity model) into a near-hard constraint of information 1e10:
    /// then a centimetre of lateral error costs as much as the whole
    /// graph, iSAM2's relinearisation thresholds no longer bound its cost,
    /// and the batch solve converges slowly.
    fn default() -> Self {
        Self {
            variance_floor: [1e-6; 3],
        }
    }
}

/// The pose graph of a stream with the default options.
pub fn stream_to_pose_graph(stream: &Stream) -> Result<PoseGraph, InvalidData> {
    stream_to_pose_graph_with(stream, &StreamGraphOptions::default())
}

fn invalid(stream: &Stream, message: String) -> InvalidData {
    InvalidData {
        name: stream.name.clone(),
        message,
    }
}

fn factor(kind: FactorKind) -> Factor {
    Factor { kind, line: None }
}

/// How pose 0 is anchored: the `Prior2` factor of the stream's initial pose
/// with information `initial_covariance^-1`, or `None` when that covariance
/// is not positive definite (an exactly known start), in which case pose 0
/// is held fixed at the initial pose.
pub fn pose_zero_prior(stream: &Stream) -> Option<FactorKind> {
    let covariance = stream.initial_covariance;
    let positive = covariance.cholesky().is_some();
    let information = covariance.try_inverse().filter(|_| positive)?;
    Some(FactorKind::Prior2 {
        var: VarId::Pose(0),
        z: stream.initial_pose,
        information,
    })
}

/// The odometry factor of one step and what it was built from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepFactor {
    /// The pose the controls predict from the estimate of the previous pose.
    pub predicted: Se2,
    /// The `Between2` factor from `Pose(k-1)` to `Pose(k)`.
    pub factor: FactorKind,
    /// The factor's covariance over `[x, y, theta]` (the compounded
    /// covariance plus the floor; the inverse of its information).
    pub covariance: Matrix3<f64>,
}

/// The odometry factor of step `k`: the step's `controls` compounded with
/// [`diptych_models::compound`] from `from` (the estimate of pose `k - 1`)
/// give the predicted pose `T_k` and the `Between2` factor from `Pose(k-1)`
/// to `Pose(k)` with `z = T_{k-1}^-1 T_k` and information the inverse of
/// the compounded covariance (right tangent of `T_k`, which is that of `z`)
/// plus [`StreamGraphOptions::variance_floor`]. Every motion model of a
/// stream right-composes a body-frame increment, so `z` and its information
/// do not depend on `from`. An error names a control the model does not
/// interpret or a covariance that stays singular.
pub fn step_factor(
    model: &AnyMotionModel,
    from: &Se2,
    k: u64,
    controls: &[Control],
    options: &StreamGraphOptions,
) -> Result<StepFactor, String> {
    model
        .check_controls(controls)
        .map_err(|e| format!("step {k}: {e}"))?;
    let floor = Matrix3::from_diagonal(&Vector3::from(options.variance_floor));
    let (next, _, covariance) = compound(model, from, controls);
    let covariance = covariance + floor;
    let information = covariance
        .try_inverse()
        .ok_or_else(|| format!("step {k}: step covariance is singular"))?;
    Ok(StepFactor {
        predicted: next,
        factor: FactorKind::Between2 {
            from: VarId::Pose(k - 1),
            to: VarId::Pose(k),
            z: from.between(&next),
            information,
        },
        covariance,
    })
}

/// The pose graph of a stream (see the module documentation).
pub fn stream_to_pose_graph_with(
    stream: &Stream,
    options: &StreamGraphOptions,
) -> Result<PoseGraph, InvalidData> {
    stream.validate()?;
    let model = stream.motion;
    let sensor = stream
        .sensor
        .as_ref()
        .map(|s| s.noise().map(|noise| (s.kind, noise)))
        .transpose()
        .map_err(|e| invalid(stream, format!("sensor covariance: {e}")))?;
    let mut graph = PoseGraph::default();
    graph
        .values
        .insert(VarId::Pose(0), Value::Pose2(stream.initial_pose));
    match pose_zero_prior(stream) {
        Some(prior) => graph.factors.push(factor(prior)),
        None => {
            graph.fixed.insert(VarId::Pose(0));
        }
    }
    let mut pose = stream.initial_pose;
    for (i, step) in stream.steps.iter().enumerate() {
        let k = i as u64 + 1;
        let step_factor = step_factor(&model, &pose, k, &step.controls, options)
            .map_err(|message| invalid(stream, message))?;
        graph.factors.push(factor(step_factor.factor));
        pose = step_factor.predicted;
        graph.values.insert(VarId::Pose(k), Value::Pose2(pose));
        // A stream without a landmark sensor has no observations (validated).
        let Some((sensor_kind, noise)) = &sensor else {
            continue;
        };
        for o in &step.observations {
            let Some(id) = o.landmark else { continue };
            let kind = observation_factor(*sensor_kind, k, id, &o.z, *noise.information());
            graph.factors.push(factor(kind));
            if let std::collections::btree_map::Entry::Vacant(slot) =
                graph.values.entry(VarId::Landmark(id))
            {
                let l = initial_landmark(*sensor_kind, noise, &pose, &o.z).ok_or_else(|| {
                    invalid(
                        stream,
                        format!("step {k}: observation {:?} has no inverse", o.z),
                    )
                })?;
                slot.insert(Value::Point2(l));
            }
        }
    }
    graph.ground_truth = ground_truth(stream, &graph.values);
    Ok(graph)
}

/// The factor of observation `z` of landmark `id` from pose `pose`, by the
/// sensor's kind, with the sensor's `information`.
pub fn observation_factor(
    kind: SensorKind,
    pose: u64,
    id: u64,
    z: &Vector2<f64>,
    information: Matrix2<f64>,
) -> FactorKind {
    match kind {
        SensorKind::RangeBearing => FactorKind::RangeBearing2 {
            pose: VarId::Pose(pose),
            landmark: VarId::Landmark(id),
            range: z.x,
            bearing: z.y,
            information,
        },
        SensorKind::Position2 => FactorKind::Position2 {
            pose: VarId::Pose(pose),
            landmark: VarId::Landmark(id),
            z: *z,
            information,
        },
    }
}

/// The landmark an observation `z` from `pose` places, by the inverse of
/// the sensor's model; `None` where the model has no inverse.
pub fn initial_landmark(
    kind: SensorKind,
    noise: &diptych_models::Gaussian<2>,
    pose: &Se2,
    z: &Vector2<f64>,
) -> Option<Vector2<f64>> {
    match kind {
        SensorKind::RangeBearing => RangeBearing2::new(*noise).inverse(pose, z),
        SensorKind::Position2 => Position2::new(*noise).inverse(pose, z),
    }
}

fn ground_truth(
    stream: &Stream,
    values: &BTreeMap<VarId, Value>,
) -> Option<BTreeMap<VarId, Value>> {
    let truth = stream.truth.as_ref()?;
    let poses = truth
        .poses
        .iter()
        .enumerate()
        .filter_map(|(k, p)| p.map(|p| (VarId::Pose(k as u64), Value::Pose2(p))));
    let landmarks = truth
        .landmarks
        .iter()
        .map(|(&id, l)| (VarId::Landmark(id), Value::Point2(*l)));
    let known: BTreeMap<VarId, Value> = poses
        .chain(landmarks)
        .filter(|(var, _)| values.contains_key(var))
        .collect();
    (!known.is_empty()).then_some(known)
}
