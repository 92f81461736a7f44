//! iSAM2 as an online estimator of planar landmark SLAM on a [`Stream`].
//!
//! Pose `X(0)` gets a prior from the stream's initial pose and covariance
//! (it is held fixed if that covariance is not positive definite). Step `k`
//! adds pose `X(k)`, initialised by applying the step's controls to the
//! current estimate of `X(k-1)` ([`diptych_models::compound`] with the
//! stream's motion model), a between factor `X(k-1) -> X(k)` whose
//! measurement is that compounded increment and whose covariance is the
//! compounded control covariance (right tangent of `X(k)`, plus
//! [`Isam2EstimatorConfig::motion_variance_floor`] on the diagonal so that
//! a step without motion noise stays well posed), and one range-bearing or
//! body-frame position factor per associated observation. New landmarks
//! are initialised by the inverse measurement model from the predicted pose.

use super::{GatingCache, Isam2, Isam2Params, UpdateResult};
use crate::factor::BinaryFactor;
use crate::factor::{GraphFactor, UnaryFactor};
use crate::factors::{
    Between, PosePrior, RangeBearing2 as RangeBearingResidual, RelativePosition2,
};
use crate::values::{Key, L, Values, X};
use diptych_core::{Estimate, EstimatorError, Observation, OnlineEstimator, Step, Stream, Value};
use diptych_geometry::{LieGroup, Se2};
use diptych_models::{AnyMotionModel, AnySensorModel, Gaussian, MeasurementModel, compound};
use nalgebra::{Matrix2, Matrix2x5, Matrix3, Matrix5, Vector2};
use std::cell::OnceCell;
use std::collections::{BTreeSet, HashMap};

/// How observations are matched to landmarks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Association {
    /// Use the dataset's correspondence (`Observation::landmark`); an
    /// observation without one (clutter) is ignored.
    Known,
    /// Nearest landmark by Mahalanobis distance of the innovation (the joint
    /// marginal of the previous pose and the landmark, the step's motion
    /// noise and the sensor noise): matched if the squared distance is below `gate`,
    /// a new landmark if no landmark is within `new_landmark_gate`, and
    /// discarded as ambiguous in between. Gates are chi-square quantiles
    /// with 2 degrees of freedom (9.21: 99%; 13.8: 99.9%).
    NearestNeighbour {
        /// Squared Mahalanobis distance below which an observation is matched.
        gate: f64,
        /// Squared Mahalanobis distance beyond which it starts a new landmark.
        new_landmark_gate: f64,
    },
}

/// Configuration of [`Isam2Estimator`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Isam2EstimatorConfig {
    /// iSAM2 parameters.
    pub params: Isam2Params,
    /// Data association.
    pub association: Association,
    /// Variance added to the diagonal of every between factor's covariance
    /// (m^2, m^2, rad^2; default 1e-10).
    pub motion_variance_floor: f64,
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
            association: Association::Known,
            motion_variance_floor: 1e-10,
            landmark_covariances: true,
            screen_candidates: true,
        }
    }
}

/// The smoother factor of one observation `z` of `landmark` from `pose`,
/// on the same model as the stream's sensor.
fn sensor_factor(
    sensing: &AnySensorModel,
    pose: u64,
    landmark: u64,
    z: &Vector2<f64>,
) -> Box<dyn GraphFactor> {
    let noise = *sensing.noise();
    match sensing {
        AnySensorModel::RangeBearing(_) => Box::new(BinaryFactor::new(
            X(pose),
            L(landmark),
            RangeBearingResidual {
                range: z.x,
                bearing: z.y,
            },
            noise,
        )),
        AnySensorModel::Position(_) => Box::new(BinaryFactor::new(
            X(pose),
            L(landmark),
            RelativePosition2 { z: *z },
            noise,
        )),
    }
}

/// What [`OnlineEstimator::reset`] set up from the stream.
#[derive(Clone, Copy, Debug)]
struct Setup {
    motion: AnyMotionModel,
    sensing: AnySensorModel,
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
    setup: Result<Setup, String>,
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
            setup: Err("not reset with a stream".into()),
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

    fn start(&mut self, stream: &Stream) -> Result<Setup, String> {
        let motion = stream
            .motion
            .model()
            .map_err(|e| format!("motion model: {e}"))?;
        let sensing = stream
            .sensor
            .model()
            .map_err(|e| format!("sensor noise: {e}"))?;
        let start = Value::Pose2(stream.initial_pose);
        match Gaussian::from_covariance(stream.initial_covariance) {
            Ok(prior_noise) => {
                let prior: Box<dyn GraphFactor> = Box::new(UnaryFactor::new(
                    X(0),
                    PosePrior::new(stream.initial_pose),
                    prior_noise,
                ));
                let values: Values = [(X(0), start)].into_iter().collect();
                self.isam
                    .update(vec![prior], &values, &[])
                    .map_err(|e| e.to_string())?;
            }
            Err(_) => self
                .isam
                .add_fixed(X(0), stream.initial_pose)
                .map_err(|e| e.to_string())?,
        }
        Ok(Setup {
            motion,
            sensing,
            max_range: stream.sensor.max_range,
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
        let Association::NearestNeighbour {
            new_landmark_gate, ..
        } = self.config.association
        else {
            return Vec::new();
        };
        if observations.is_empty() {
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
                (innovation.transpose() * bound_inv * innovation)[(0, 0)] < new_landmark_gate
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

    /// The landmark an observation is matched to under nearest-neighbour
    /// association: `Some(Some(id))` matched, `Some(None)` new, `None` discarded.
    ///
    /// The innovation covariance is `[A H_l] Sigma [A H_l]^T + H_p Q H_p^T + R`
    /// with `H_p`, `H_l` the measurement Jacobians at the predicted pose,
    /// `A = H_p Ad(z^-1)` and `Sigma` the joint marginal of the previous pose
    /// and the landmark.
    fn nearest(&self, setup: &Setup, view: &View<'_>, z: &Vector2<f64>) -> Option<Option<u64>> {
        let Association::NearestNeighbour {
            gate,
            new_landmark_gate,
        } = self.config.association
        else {
            return Some(None);
        };
        let mut best: Option<(f64, u64)> = None;
        for c in view.candidates {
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
            let Some(s_inv) = s.try_inverse() else {
                continue;
            };
            let d2 = (innovation.transpose() * s_inv * innovation)[(0, 0)];
            if best.is_none_or(|(b, _)| d2 < b) {
                best = Some((d2, c.id));
            }
        }
        match best {
            Some((d2, id)) if d2 < gate => Some(Some(id)),
            Some((d2, _)) if d2 < new_landmark_gate => None,
            _ => Some(None),
        }
    }

    /// The landmark id of an observation, or `None` to ignore it.
    fn associate(&mut self, setup: &Setup, view: &View<'_>, obs: &Observation) -> Option<u64> {
        if self.config.association == Association::Known {
            return obs.landmark;
        }
        match self.nearest(setup, view, &obs.z)? {
            Some(id) => Some(id),
            None => {
                self.next_landmark += 1;
                Some(self.next_landmark - 1)
            }
        }
    }

    fn try_step(&mut self, step: &Step) -> Result<(), String> {
        let setup = self.setup.clone()?;
        let previous = self.current_pose()?;
        let (predicted, _, motion_cov) = compound(&setup.motion, &previous, &step.controls);
        let motion_cov = motion_cov + Matrix3::identity() * self.config.motion_variance_floor;
        let motion_noise =
            Gaussian::from_covariance(motion_cov).map_err(|e| format!("motion covariance: {e}"))?;
        let z = previous.between(&predicted);
        let mut view = View {
            pose: &predicted,
            transport: z.inverse().adjoint(),
            motion: motion_cov,
            candidates: &[],
        };
        let candidates = self.candidates(&setup, &view, &step.observations);
        view.candidates = &candidates;
        let k = self.pose + 1;
        let mut values: Values = [(X(k), Value::Pose2(predicted))].into_iter().collect();
        let mut factors: Vec<Box<dyn GraphFactor>> = vec![Box::new(BinaryFactor::new(
            X(self.pose),
            X(k),
            Between::new(z),
            motion_noise,
        ))];
        let mut new_landmarks = Vec::new();
        let mut chosen = Vec::with_capacity(step.observations.len());
        let next_landmark = self.next_landmark;
        for obs in &step.observations {
            let slot = chosen.len();
            chosen.push(None);
            let Some(id) = self.associate(&setup, &view, obs) else {
                continue;
            };
            if !self.landmarks.contains(&id) && !values.contains(L(id)) {
                let Some(l) = setup.sensing.inverse(&predicted, &obs.z) else {
                    continue;
                };
                values.insert(L(id), l).map_err(|e| e.to_string())?;
                new_landmarks.push(id);
            }
            factors.push(sensor_factor(&setup.sensing, k, id, &obs.z));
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

    fn reset(&mut self, stream: &Stream) {
        self.isam = Isam2::new(self.config.params);
        self.pose = 0;
        self.landmarks.clear();
        self.next_landmark = 0;
        self.last_update = None;
        self.associations.clear();
        self.landmark_covariances.clear();
        self.pose_marginal = OnceCell::new();
        self.gating.clear();
        self.setup = self.start(stream);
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
