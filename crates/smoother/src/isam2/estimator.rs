//! iSAM2 as an online estimator of planar landmark SLAM on a [`Stream`].
//!
//! The factors are those of the batch graph of the stream
//! ([`diptych_core::stream_graph`], with the same
//! [`Isam2EstimatorConfig::stream_graph`] options), added one step at a
//! time, so iSAM2 and the batch smoother minimise one objective. Pose `X(0)`
//! gets the prior of [`stream_graph::pose_zero_prior`] (it is held fixed if
//! the initial covariance is not positive definite). Step `k` adds pose
//! `X(k)`, initialised by applying the step's controls to the current
//! estimate of `X(k-1)`, the between factor of [`stream_graph::step_factor`]
//! and one factor per associated observation
//! ([`stream_graph::observation_factor`]). New landmarks are initialised by
//! the inverse measurement model from the predicted pose.

use super::{GatingCache, Isam2, Isam2Error, Isam2Params, UpdateResult};
use crate::factor::GraphFactor;
use crate::factors::from_kind;
use crate::values::{Key, L, Values, X};
use diptych_core::association::{Association, AssociationError, Choice, Rule, decide_by_distance};
use diptych_core::stream_graph::{self, StreamGraphOptions};
use diptych_core::{
    Estimate, EstimatorError, Observation, OnlineEstimator, SensorKind, SetupError, Step, Stream,
    Value,
};
use diptych_geometry::{LieGroup, Se2};
use diptych_models::{AnyMotionModel, AnySensorModel, MeasurementModel};
use nalgebra::{Matrix2, Matrix2x5, Matrix3, Matrix5, Vector2};
use std::cell::OnceCell;
use std::collections::{BTreeSet, HashMap};

/// Configuration of [`Isam2Estimator`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Isam2EstimatorConfig {
    /// iSAM2 parameters.
    pub params: Isam2Params,
    /// Data association. Known: the dataset's correspondence
    /// (`Observation::landmark`); an observation without one (clutter) is
    /// ignored. Maximum likelihood: the nearest landmark by Mahalanobis
    /// distance of the innovation (the joint marginal of the previous pose
    /// and the landmark, the step's motion noise and the sensor noise),
    /// decided by the setting's gates and exclusion
    /// ([`diptych_core::association::decide_by_distance`]). Monte Carlo is
    /// not supported (the first step reports it).
    pub association: Association,
    /// How the stream's steps become factors (the variance floor of the
    /// between factors), as for the batch graph.
    pub stream_graph: StreamGraphOptions,
    /// Whether [`OnlineEstimator::estimate`] computes landmark covariances
    /// (one marginal per landmark; default true).
    pub landmark_covariances: bool,
    /// Whether nearest-neighbour association screens the landmarks in range
    /// with a conservative bound before computing exact joint marginals
    /// (default true; `false` computes the joint marginal of every landmark
    /// in range, which is slower and gives the same matches whenever the
    /// cached landmark marginals bound the current ones).
    pub screen_candidates: bool,
}

impl Default for Isam2EstimatorConfig {
    fn default() -> Self {
        Self {
            params: Isam2Params::default(),
            association: Association::known(),
            stream_graph: StreamGraphOptions::default(),
            landmark_covariances: true,
            screen_candidates: true,
        }
    }
}

/// What [`OnlineEstimator::reset`] set up from the stream.
#[derive(Clone, Copy, Debug)]
struct Setup {
    motion: AnyMotionModel,
    sensing: AnySensorModel,
    sensor_kind: SensorKind,
    max_range: f64,
}

/// A landmark that may be observed, with its marginal.
#[derive(Clone, Copy, Debug)]
struct Candidate {
    id: u64,
    position: Vector2<f64>,
    /// Joint covariance of the previous pose and the landmark, `[x, y, theta, l_x, l_y]`.
    joint: Matrix5<f64>,
}

/// The predicted pose of a step, how it was predicted, and the landmarks near it.
struct View<'a> {
    pose: &'a Se2,
    /// `Ad(z^-1)`: moves a right perturbation of the previous pose to the predicted one.
    transport: Matrix3<f64>,
    /// Motion noise of the step (right tangent of the predicted pose).
    motion: Matrix3<f64>,
    candidates: &'a [Candidate],
}

/// iSAM2 on a step stream (see the module docs).
#[derive(Debug)]
pub struct Isam2Estimator {
    config: Isam2EstimatorConfig,
    isam: Isam2,
    setup: Option<Setup>,
    /// Index of the newest pose.
    pose: u64,
    landmarks: BTreeSet<u64>,
    next_landmark: u64,
    last_update: Option<UpdateResult>,
    /// The landmark given to each observation of each step (`None`: ignored).
    associations: Vec<Vec<Option<u64>>>,
    /// Each landmark's marginal covariance when it was last a candidate
    /// (nearest-neighbour association's screening bound).
    landmark_covariances: HashMap<u64, Matrix2<f64>>,
    /// The newest pose's marginal covariance, computed at most once between
    /// updates ([`Isam2Estimator::latest_pose_marginal`]).
    pose_marginal: OnceCell<Option<Matrix3<f64>>>,
    /// The landmarks' checkpoints in the Bayes tree for their joint
    /// marginals with the pose ([`Isam2::pose_landmark_marginals`]).
    gating: GatingCache,
}

impl Isam2Estimator {
    /// An estimator; call [`OnlineEstimator::reset`] before the first step.
    pub fn new(config: Isam2EstimatorConfig) -> Self {
        Self {
            config,
            isam: Isam2::new(config.params),
            setup: None,
            pose: 0,
            landmarks: BTreeSet::new(),
            next_landmark: 0,
            last_update: None,
            associations: Vec::new(),
            landmark_covariances: HashMap::new(),
            pose_marginal: OnceCell::new(),
            gating: GatingCache::new(),
        }
    }

    /// The landmark id given to each observation of each step so far, in
    /// step and observation order (`None`: ignored as clutter, ambiguous,
    /// or without an inverse measurement).
    pub fn associations(&self) -> &[Vec<Option<u64>>] {
        &self.associations
    }

    /// The key of the newest pose, `X(k)` after step `k`.
    pub fn latest_pose_key(&self) -> Key {
        X(self.pose)
    }

    /// The marginal covariance of the newest pose from the Bayes tree, in
    /// the right tangent `[x, y, theta]` at its linearisation point (`None`
    /// if the pose is held fixed). Computed once after each step and kept
    /// until the next, so the runner's per-step snapshot, the estimate and
    /// the next step's association share one walk of the tree.
    pub fn latest_pose_marginal(&self) -> Option<Matrix3<f64>> {
        *self.pose_marginal.get_or_init(|| {
            self.isam
                .marginal_covariance(X(self.pose))
                .ok()
                .filter(|m| m.shape() == (3, 3))
                .map(|m| Matrix3::from_fn(|i, j| m[(i, j)]))
        })
    }

    /// The newest pose's marginal covariance in the right tangent `[x, y,
    /// theta]` at its estimate (the one [`OnlineEstimator::estimate`]
    /// returns): [`Isam2Estimator::latest_pose_marginal`] moved there by
    /// [`Isam2::covariance_at_estimate`].
    pub fn latest_pose_covariance(&self) -> Option<Matrix3<f64>> {
        let marginal = self.latest_pose_marginal()?;
        let moved = self.isam.covariance_at_estimate(
            X(self.pose),
            nalgebra::DMatrix::from_column_slice(3, 3, marginal.as_slice()),
        );
        Some(Matrix3::from_fn(|i, j| moved[(i, j)]))
    }

    /// What the last step's iSAM2 update did.
    pub fn last_update(&self) -> Option<&UpdateResult> {
        self.last_update.as_ref()
    }

    /// The configuration it was built with.
    pub fn config(&self) -> &Isam2EstimatorConfig {
        &self.config
    }

    /// One more update without new factors, as GTSAM's `isam.update()`:
    /// relinearises what the parameters say and re-solves. With
    /// [`Isam2Params::exact`] it is one Gauss-Newton iteration on the whole
    /// problem, so a few of them after the last step converge the estimate.
    pub fn iterate(&mut self) -> Result<(), EstimatorError> {
        let result = self
            .isam
            .update(Vec::new(), &Values::new(), &[])
            .map_err(|e| self.error(e.to_string()))?;
        self.pose_marginal = OnceCell::new();
        self.last_update = Some(result);
        Ok(())
    }

    /// The underlying iSAM2 solver.
    pub fn isam(&self) -> &Isam2 {
        &self.isam
    }

    fn error(&self, message: String) -> EstimatorError {
        EstimatorError {
            estimator: self.name().to_string(),
            step: self.pose as usize + 1,
            message,
        }
    }

    fn start(&mut self, stream: &Stream) -> Result<Setup, SetupError> {
        let association = self.config.association;
        if association.rule == Rule::MonteCarlo {
            return Err(AssociationError::Unsupported {
                estimator: "isam2",
                what: "Monte Carlo association",
            }
            .into());
        }
        association.validate()?;
        let motion = stream.motion;
        let sensor = stream.landmark_sensor()?;
        let sensing = sensor.model()?;
        stream.validate_inputs()?;
        let start = Value::Pose2(stream.initial_pose);
        let initialisation = |e: Isam2Error| SetupError::Initialisation(e.to_string());
        match stream_graph::pose_zero_prior(stream) {
            Some(prior) => {
                let prior = from_kind(&prior, None)?;
                let values: Values = [(X(0), start)].into_iter().collect();
                self.isam
                    .update(vec![prior], &values, &[])
                    .map_err(initialisation)?;
            }
            None => self
                .isam
                .add_fixed(X(0), stream.initial_pose)
                .map_err(initialisation)?,
        }
        Ok(Setup {
            motion,
            sensing,
            sensor_kind: sensor.kind,
            max_range: sensor.max_range,
        })
    }

    fn current_pose(&self) -> Result<Se2, String> {
        self.isam
            .estimate_of::<Se2, 3>(X(self.pose))
            .ok_or_else(|| format!("no estimate of {:?}", X(self.pose)))
    }

    /// The landmarks that may be matched to one of `observations` from the
    /// predicted pose of `view`, with their estimates and their joint
    /// covariances with the previous pose.
    ///
    /// Exact joint marginals are costly when many landmarks are in range, so
    /// the landmarks are first screened with a lower bound of each
    /// observation's squared Mahalanobis distance (after Kaess and Dellaert's
    /// conservative covariances for data association): for any joint
    /// covariance `Sigma`, `[A B] Sigma [A B]^T <= 2 (A Sigma_pp A^T + B
    /// Sigma_ll B^T)`, and a landmark's marginal only shrinks as factors are
    /// added, so the innovation covariance built from that bound, the current
    /// pose marginal and the landmark's last computed marginal is no smaller
    /// than the true one. A landmark whose bound is beyond the new-landmark
    /// gate for every observation can be neither matched nor ambiguous and is
    /// dropped (a landmark without a cached marginal is kept). The joint
    /// marginal of the previous pose with each remaining landmark is then
    /// recovered from the landmark's checkpoint in the Bayes tree
    /// ([`Isam2::pose_landmark_marginals`], walking only the cliques built
    /// since it was taken), and their cached marginals refreshed from it.
    /// Without screening ([`Isam2EstimatorConfig::screen_candidates`]
    /// false) the joint marginal of the pose and every landmark in range is
    /// computed in one walk of the tree instead.
    fn candidates(
        &mut self,
        setup: &Setup,
        view: &View<'_>,
        observations: &[Observation],
    ) -> Vec<Candidate> {
        if self.config.association.rule == Rule::Known || observations.is_empty() {
            return Vec::new();
        }
        let pose = view.pose;
        let near: Vec<(u64, Vector2<f64>)> = self
            .landmarks
            .iter()
            .filter_map(
                |&id| match self.isam.estimate_of::<Vector2<f64>, 2>(L(id)) {
                    Some(l) if pose.inverse_act(&l).norm() <= 1.2 * setup.max_range + 1.0 => {
                        Some((id, l))
                    }
                    _ => None,
                },
            )
            .collect();
        if near.is_empty() {
            return Vec::new();
        }
        let Some(pose_cov) = self.latest_pose_marginal() else {
            return Vec::new();
        };
        let mut screened = Vec::with_capacity(near.len());
        for (id, position) in near {
            if !self.config.screen_candidates {
                screened.push((id, position));
                continue;
            }
            let Some(landmark_cov) = self.landmark_covariances.get(&id) else {
                screened.push((id, position));
                continue;
            };
            let (predicted, h_pose, h_landmark) =
                setup.sensing.predict_with_jacobians(pose, &position);
            let a = h_pose * view.transport;
            let bound = (a * pose_cov * a.transpose()
                + h_landmark * landmark_cov * h_landmark.transpose())
                * 2.0
                + h_pose * view.motion * h_pose.transpose()
                + setup.sensing.noise().covariance();
            let Some(bound_inv) = bound.try_inverse() else {
                screened.push((id, position));
                continue;
            };
            let reachable = observations.iter().any(|obs| {
                let innovation = setup.sensing.residual(&obs.z, &predicted);
                let d2 = (innovation.transpose() * bound_inv * innovation)[(0, 0)];
                self.config.association.gates.holds(d2)
            });
            if reachable {
                screened.push((id, position));
            }
        }
        if screened.is_empty() {
            return Vec::new();
        }
        let joints = if self.config.screen_candidates {
            self.pairwise_joints(&screened)
        } else {
            self.joints_in_one_walk(&screened)
        };
        let Some(joints) = joints else {
            return Vec::new();
        };
        screened
            .iter()
            .zip(joints)
            .map(|(&(id, position), joint)| {
                self.landmark_covariances
                    .insert(id, joint.fixed_view::<2, 2>(3, 3).into_owned());
                Candidate {
                    id,
                    position,
                    joint,
                }
            })
            .collect()
    }

    /// The joint covariance of the previous pose and each landmark of
    /// `landmarks`, `[x, y, theta, l_x, l_y]`, from the landmarks'
    /// checkpoints in the Bayes tree ([`Isam2::pose_landmark_marginals`]).
    fn pairwise_joints(&mut self, landmarks: &[(u64, Vector2<f64>)]) -> Option<Vec<Matrix5<f64>>> {
        let keys: Vec<Key> = landmarks.iter().map(|&(id, _)| L(id)).collect();
        let marginals = self
            .isam
            .pose_landmark_marginals(X(self.pose), &keys, &mut self.gating)
            .ok()?;
        if marginals.pose.shape() != (3, 3) {
            return None;
        }
        marginals
            .with
            .iter()
            .map(|(cross, own)| {
                if cross.shape() != (2, 3) || own.shape() != (2, 2) {
                    return None;
                }
                Some(Matrix5::from_fn(|r, c| match (r < 3, c < 3) {
                    (true, true) => marginals.pose[(r, c)],
                    (false, true) => cross[(r - 3, c)],
                    (true, false) => cross[(c - 3, r)],
                    (false, false) => own[(r - 3, c - 3)],
                }))
            })
            .collect()
    }

    /// As [`Isam2Estimator::pairwise_joints`], from one joint covariance of
    /// the pose and every landmark ([`Isam2::joint_covariance`]), without
    /// checkpoints: the reference the screened path is tested against.
    fn joints_in_one_walk(&self, landmarks: &[(u64, Vector2<f64>)]) -> Option<Vec<Matrix5<f64>>> {
        let keys: Vec<Key> = std::iter::once(X(self.pose))
            .chain(landmarks.iter().map(|&(id, _)| L(id)))
            .collect();
        let joint = self.isam.joint_covariance(&keys).ok()?;
        Some(
            (0..landmarks.len())
                .map(|i| {
                    let at = |r: usize| if r < 3 { r } else { 3 + 2 * i + (r - 3) };
                    Matrix5::from_fn(|r, c| joint[(at(r), at(c))])
                })
                .collect(),
        )
    }

    /// The squared Mahalanobis distance `(id, d^2)` of `z` to each
    /// candidate landmark.
    ///
    /// The innovation covariance is `[A H_l] Sigma [A H_l]^T + H_p Q H_p^T + R`
    /// with `H_p`, `H_l` the measurement Jacobians at the predicted pose,
    /// `A = H_p Ad(z^-1)` and `Sigma` the joint marginal of the previous pose
    /// and the landmark.
    fn distances(setup: &Setup, view: &View<'_>, z: &Vector2<f64>) -> Vec<(u64, f64)> {
        view.candidates
            .iter()
            .filter_map(|c| {
                let (predicted, h_pose, h_landmark) =
                    setup.sensing.predict_with_jacobians(view.pose, &c.position);
                let innovation = setup.sensing.residual(z, &predicted);
                let mut h = Matrix2x5::zeros();
                h.fixed_view_mut::<2, 3>(0, 0)
                    .copy_from(&(h_pose * view.transport));
                h.fixed_view_mut::<2, 2>(0, 3).copy_from(&h_landmark);
                let s = h * c.joint * h.transpose()
                    + h_pose * view.motion * h_pose.transpose()
                    + setup.sensing.noise().covariance();
                let s_inv = s.try_inverse()?;
                Some((c.id, (innovation.transpose() * s_inv * innovation)[(0, 0)]))
            })
            .collect()
    }

    /// The landmark id of each observation of a step, or `None` to ignore
    /// it; a new landmark takes the next free id.
    fn associate(
        &mut self,
        setup: &Setup,
        view: &View<'_>,
        observations: &[Observation],
    ) -> Vec<Option<u64>> {
        let association = self.config.association;
        if association.rule == Rule::Known {
            return observations.iter().map(|o| o.landmark).collect();
        }
        let distances: Vec<Vec<(u64, f64)>> = observations
            .iter()
            .map(|o| Self::distances(setup, view, &o.z))
            .collect();
        decide_by_distance(&distances, &association.gates, association.exclusion)
            .into_iter()
            .map(|choice| match choice {
                Choice::Existing(id) => Some(id),
                Choice::New(_) => {
                    self.next_landmark += 1;
                    Some(self.next_landmark - 1)
                }
                Choice::Reject => None,
            })
            .collect()
    }

    fn try_step(&mut self, step: &Step) -> Result<(), String> {
        let setup = self.setup.ok_or("step before reset")?;
        let previous = self.current_pose()?;
        let k = self.pose + 1;
        let step_factor = stream_graph::step_factor(
            &setup.motion,
            &previous,
            k,
            &step.controls,
            &self.config.stream_graph,
        )?;
        let (predicted, motion_cov) = (step_factor.predicted, step_factor.covariance);
        let z = previous.between(&predicted);
        let mut view = View {
            pose: &predicted,
            transport: z.inverse().adjoint(),
            motion: motion_cov,
            candidates: &[],
        };
        let candidates = self.candidates(&setup, &view, &step.observations);
        view.candidates = &candidates;
        let mut values: Values = [(X(k), Value::Pose2(predicted))].into_iter().collect();
        let mut factors: Vec<Box<dyn GraphFactor>> = vec![
            from_kind(&step_factor.factor, None)
                .map_err(|e| format!("step {k}: motion noise: {e}"))?,
        ];
        let sensor_information = *setup.sensing.noise().information();
        let mut new_landmarks = Vec::new();
        let mut chosen = Vec::with_capacity(step.observations.len());
        let next_landmark = self.next_landmark;
        let associated = self.associate(&setup, &view, &step.observations);
        for (obs, id) in step.observations.iter().zip(associated) {
            let slot = chosen.len();
            chosen.push(None);
            let Some(id) = id else {
                continue;
            };
            if !self.landmarks.contains(&id) && !values.contains(L(id)) {
                let Some(l) = setup.sensing.inverse(&predicted, &obs.z) else {
                    continue;
                };
                values.insert(L(id), l).map_err(|e| e.to_string())?;
                new_landmarks.push(id);
            }
            let kind = stream_graph::observation_factor(
                setup.sensor_kind,
                k,
                id,
                &obs.z,
                sensor_information,
            );
            factors.push(from_kind(&kind, None).map_err(|e| format!("sensor noise: {e}"))?);
            chosen[slot] = Some(id);
        }
        let result = match self.isam.update(factors, &values, &[]) {
            Ok(result) => result,
            Err(e) => {
                self.next_landmark = next_landmark;
                return Err(e.to_string());
            }
        };
        self.last_update = Some(result);
        self.pose_marginal = OnceCell::new();
        self.pose = k;
        self.landmarks.extend(new_landmarks);
        self.associations.push(chosen);
        Ok(())
    }
}

impl OnlineEstimator for Isam2Estimator {
    fn name(&self) -> &str {
        "isam2"
    }

    fn reset(&mut self, stream: &Stream) -> Result<(), SetupError> {
        self.isam = Isam2::new(self.config.params);
        self.pose = 0;
        self.landmarks.clear();
        self.next_landmark = 0;
        self.last_update = None;
        self.associations.clear();
        self.landmark_covariances.clear();
        self.pose_marginal = OnceCell::new();
        self.gating.clear();
        self.setup = None;
        self.setup = Some(self.start(stream)?);
        Ok(())
    }

    fn step(&mut self, step: &Step) -> Result<(), EstimatorError> {
        self.try_step(step).map_err(|m| self.error(m))
    }

    fn estimate(&self) -> Estimate {
        let values = self.isam.calculate_estimate();
        let trajectory = (0..=self.pose)
            .filter_map(|i| values.get::<Se2, 3>(X(i)).copied())
            .collect();
        let landmarks: Vec<(u64, Vector2<f64>)> = self
            .landmarks
            .iter()
            .filter_map(|&id| Some((id, *values.get::<Vector2<f64>, 2>(L(id))?)))
            .collect();
        let pose_covariance = self.latest_pose_covariance();
        let landmark_covariances = self
            .config
            .landmark_covariances
            .then(|| {
                landmarks
                    .iter()
                    .map(|(id, _)| {
                        self.isam
                            .marginal_covariance(L(*id))
                            .ok()
                            .map(|m| Matrix2::from_fn(|i, j| m[(i, j)]))
                    })
                    .collect::<Option<Vec<_>>>()
            })
            .flatten();
        Estimate {
            trajectory,
            landmarks,
            pose_covariance,
            landmark_covariances,
            particles: None,
        }
    }
}
