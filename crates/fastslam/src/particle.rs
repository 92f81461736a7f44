//! One particle and its update for one step (FastSLAM 1.0 and 2.0).
//!
//! Conventions: poses are `world_from_body` [`Se2`]; pose covariances live
//! in the right tangent `[x, y, theta]`. FastSLAM 2.0's proposal is built in
//! the right tangent of the predicted pose `x_pred`: the proposal is a
//! Gaussian `N(mu, Sigma)` over `xi` with `pose = x_pred * Exp(xi)`. Each
//! associated observation updates it as an EKF step, linearised at the
//! current mean `x_pred * Exp(mu)`, with the measurement Jacobian with
//! respect to `xi` being `H_right * Jr(mu)`.

use crate::config::{FastSlamConfig, FastSlamVersion};
use crate::map::{Landmark, LandmarkMap};
use crate::path::ParticlePath;
use crate::view::Sector;
use diptych_core::association::{self, Candidate, Choice, Exclusion, Rule};
use diptych_core::{Observation, Step};
use diptych_geometry::{LieGroup, Se2};
use diptych_models::noise::sample_semidefinite;
use diptych_models::{Control, MeasurementModel, MotionModel, compound};
use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};
use rand::Rng;
use std::cell::RefCell;

/// One hypothesis: a pose, a path and a map.
#[derive(Clone, Debug)]
pub struct Particle {
    pose: Se2,
    map: LandmarkMap,
    path: ParticlePath,
    log_weight: f64,
    log_likelihood: f64,
}

/// Everything a particle update reads besides the particle.
pub(crate) struct StepContext<'a, M, S> {
    pub motion: &'a M,
    pub measurement: &'a S,
    pub config: &'a FastSlamConfig,
    /// The sector within which negative evidence lowers unseen landmarks
    /// (the sensor's, cut at the evidence range).
    pub evidence_sector: Sector,
    /// The log-odds decrement of a miss (see [`crate::FastSlam::miss`]).
    pub miss: f64,
    /// The step's controls compounded from the identity (the increment and
    /// its covariance) when the motion model is pose independent, so that
    /// FastSLAM 2.0 predicts every particle with one composition.
    pub increment: Option<(Se2, Matrix3<f64>)>,
}

impl Particle {
    /// A particle at `pose` with an empty map.
    pub fn new(pose: Se2, cell_size: f64) -> Self {
        Self {
            pose,
            map: LandmarkMap::new(cell_size),
            path: ParticlePath::start(pose),
            log_weight: 0.0,
            log_likelihood: 0.0,
        }
    }

    /// A particle at `pose` with the given map (benchmarks, tests).
    pub fn with_map(pose: Se2, map: LandmarkMap) -> Self {
        Self {
            map,
            ..Self::new(pose, 1.0)
        }
    }

    /// Current pose.
    pub fn pose(&self) -> &Se2 {
        &self.pose
    }
    /// The particle's map.
    pub fn map(&self) -> &LandmarkMap {
        &self.map
    }
    /// The particle's path (shared with its relatives).
    pub fn path(&self) -> &ParticlePath {
        &self.path
    }
    /// Unnormalised log weight since the last resampling.
    pub fn log_weight(&self) -> f64 {
        self.log_weight
    }
    /// Sum of the log importance factors along this particle's ancestry.
    pub fn log_likelihood(&self) -> f64 {
        self.log_likelihood
    }

    pub(crate) fn set_log_weight(&mut self, log_weight: f64) {
        self.log_weight = log_weight;
    }

    /// Runs one step and returns the log importance factor as computed (a
    /// NaN factor enters the weight as minus infinity).
    pub(crate) fn advance<M, S, R>(
        &mut self,
        step: &Step,
        ctx: &StepContext<'_, M, S>,
        rng: &mut R,
    ) -> f64
    where
        M: MotionModel<Control = Control>,
        S: MeasurementModel<3, 2, 2, Pose = Se2>,
        R: Rng + ?Sized,
    {
        let (linearisation, prior) = match ctx.config.version {
            FastSlamVersion::V1 => {
                let pose = step
                    .controls
                    .iter()
                    .fold(self.pose, |x, u| ctx.motion.sample(&x, u, rng));
                (pose, Matrix3::zeros())
            }
            FastSlamVersion::V2 => match ctx.increment {
                Some((increment, covariance)) => (self.pose.compose(&increment), covariance),
                None => {
                    let (pose, _, covariance) = compound(ctx.motion, &self.pose, &step.controls);
                    (pose, covariance)
                }
            },
        };
        SCRATCH.with_borrow_mut(|scratch| {
            self.update_from(step, ctx, (linearisation, prior), scratch, rng)
        })
    }

    /// The rest of [`Particle::advance`] after the prediction, with this
    /// thread's reusable buffers.
    fn update_from<M, S, R>(
        &mut self,
        step: &Step,
        ctx: &StepContext<'_, M, S>,
        (linearisation, prior): (Se2, Matrix3<f64>),
        scratch: &mut Scratch,
        rng: &mut R,
    ) -> f64
    where
        M: MotionModel<Control = Control>,
        S: MeasurementModel<3, 2, 2, Pose = Se2>,
        R: Rng + ?Sized,
    {
        let Scratch {
            nearby,
            candidates,
            missed,
        } = scratch;
        nearby.0.clear();
        let (choices, log_draw) = self.associate(
            &linearisation,
            &prior,
            &step.observations,
            ctx,
            (nearby, candidates),
            rng,
        );
        // A sampled association is part of the proposal: divide by its
        // probability (zero for the deterministic rules).
        let mut log_factor = -log_draw;
        let pose = match ctx.config.version {
            FastSlamVersion::V1 => linearisation,
            FastSlamVersion::V2 => {
                let (pose, log_proposal) = self.sample_proposal(
                    (&linearisation, &prior),
                    &choices,
                    nearby,
                    &step.observations,
                    ctx,
                    rng,
                );
                log_factor += log_proposal;
                pose
            }
        };
        let (chosen, log_update) =
            self.update_landmarks(&pose, &choices, &step.observations, ctx, nearby);
        log_factor += log_update;
        if ctx.config.negative_evidence && step.looked {
            self.apply_negative_evidence(&pose, &chosen, ctx, missed);
        }
        self.path = self.path.extended(pose, chosen);
        self.pose = pose;
        let weight_factor = if log_factor.is_nan() {
            f64::NEG_INFINITY
        } else {
            log_factor
        };
        self.log_weight += weight_factor;
        self.log_likelihood += weight_factor;
        log_factor
    }

    /// The choice for every observation, by the configured rule, and the log
    /// probability with which the choices were drawn (0 unless Monte Carlo).
    ///
    /// Under Monte Carlo association the importance factor is the target
    /// `p(z, n | ...)` over the proposal `q(n) q(x | n, z)`. FastSLAM 1.0's
    /// target is `prod_k p(z_k | n_k, x)` (`p0` for a new landmark) and
    /// `q(n_k) = p(z_k | n_k) / (p0 + sum_j p(z_k | j))` with the same
    /// likelihoods, so the factor is `prod_k (p0 + sum_j p(z_k | j))`,
    /// whichever `n` was drawn. FastSLAM 2.0's proposal for the pose,
    /// conditioned on the drawn `n`, has normaliser `prod_k p(z_k | n_k,
    /// z_<k)` (the sequential innovation likelihoods, pose marginalised);
    /// `q(n_k)` uses the unconditioned `p(z_k | n_k)` with `S = H_x Sigma
    /// H_x^T + H_m P H_m^T + Q` at the predicted pose, so the factor is that
    /// normaliser over `prod_k q(n_k)`, which for a single observation is
    /// again `p0 + sum_j p(z | j)`.
    fn associate<M, S, R>(
        &self,
        pose: &Se2,
        pose_covariance: &Matrix3<f64>,
        observations: &[Observation],
        ctx: &StepContext<'_, M, S>,
        (nearby, candidates): (&mut Nearby, &mut Vec<Vec<Candidate>>),
        rng: &mut R,
    ) -> (Vec<Choice>, f64)
    where
        S: MeasurementModel<3, 2, 2, Pose = Se2>,
        R: Rng + ?Sized,
    {
        let config = ctx.config;
        if config.association.rule == Rule::Known {
            let choices = observations
                .iter()
                .map(|o| match o.landmark {
                    Some(id) if self.map.get(id).is_some() => Choice::Existing(id),
                    Some(id) => Choice::New(Some(id)),
                    None => Choice::Reject,
                })
                .collect();
            return (choices, 0.0);
        }
        if candidates.len() < observations.len() {
            candidates.resize_with(observations.len(), Vec::new);
        }
        let candidates = &mut candidates[..observations.len()];
        // FastSLAM 2.0 decides a maximum-likelihood association at a pose
        // drawn from each candidate's own proposal (Probabilistic Robotics
        // table 13.3); Monte Carlo keeps the pose-marginal likelihoods, which
        // its exact importance weights need (see above).
        let per_candidate =
            config.version == FastSlamVersion::V2 && config.association.rule != Rule::MonteCarlo;
        for (found, o) in candidates.iter_mut().zip(observations) {
            found.clear();
            let sampler = per_candidate.then_some(&mut *rng);
            self.candidates(pose, pose_covariance, &o.z, ctx, nearby, found, sampler);
        }
        let candidates = &*candidates;
        let log_p0 = config.new_landmark_log_likelihood;
        let exclusion = if observations.len() > 1 {
            config.association.exclusion
        } else {
            Exclusion::Off
        };
        let (mut choices, log_draw) = match (config.association.rule, exclusion) {
            (Rule::MonteCarlo, Exclusion::Off) => association::monte_carlo(candidates, log_p0, rng),
            (Rule::MonteCarlo, Exclusion::Greedy | Exclusion::Optimal) => {
                association::monte_carlo_exclusive(candidates, log_p0, rng)
            }
            (_, Exclusion::Off) => (association::maximum_likelihood(candidates, log_p0), 0.0),
            (_, Exclusion::Greedy) => (association::greedy_exclusive(candidates, log_p0), 0.0),
            (_, Exclusion::Optimal) => (association::optimal_exclusive(candidates, log_p0), 0.0),
        };
        // An observation the inverse model refuses had no candidates, so it
        // was drawn as a new landmark with probability one.
        for (choice, o) in choices.iter_mut().zip(observations) {
            if ctx.measurement.inverse(pose, &o.z).is_none() {
                *choice = Choice::Reject;
            }
        }
        (choices, log_draw)
    }

    /// Appends to `found` the landmarks near the observation's inverse-model
    /// position, each with its likelihood. Without `sampler` that is the
    /// pose-marginal `log N(nu; 0, H_x Sigma H_x^T + H_m P H_m^T + Q)` at
    /// `pose` (FastSLAM 1.0, whose `Sigma` is zero, and Monte Carlo
    /// association). With it, Probabilistic Robotics table 13.3 (lines
    /// 6-10): the proposal updated by this observation of this landmark
    /// alone, a pose `x_j` drawn from it, and `log N(z; h(m_j, x_j), H_m P
    /// H_m^T + Q)` at `x_j`, so that vague odometry does not make every
    /// landmark look unlikely.
    #[allow(clippy::too_many_arguments)]
    fn candidates<M, S, R>(
        &self,
        pose: &Se2,
        pose_covariance: &Matrix3<f64>,
        z: &Vector2<f64>,
        ctx: &StepContext<'_, M, S>,
        nearby: &mut Nearby,
        found: &mut Vec<Candidate>,
        mut sampler: Option<&mut R>,
    ) where
        S: MeasurementModel<3, 2, 2, Pose = Se2>,
        R: Rng + ?Sized,
    {
        let Some(guess) = ctx.measurement.inverse(pose, z) else {
            return;
        };
        let q = ctx.measurement.noise().covariance();
        self.map
            .for_each_within(&guess, ctx.config.candidate_radius, |id, landmark| {
                let (predicted, h_pose, h_landmark) =
                    ctx.measurement.predict_with_jacobians(pose, &landmark.mean);
                let innovation = ctx.measurement.residual(z, &predicted);
                let measurement_cov = h_landmark * landmark.covariance * h_landmark.transpose() + q;
                let s = h_pose * pose_covariance * h_pose.transpose() + measurement_cov;
                let Some((marginal, s_inv)) = log_gaussian(&innovation, &s) else {
                    return;
                };
                let log_likelihood = match sampler.as_deref_mut() {
                    None => Some(marginal),
                    Some(rng) => {
                        let gain = pose_covariance * h_pose.transpose() * s_inv;
                        let i_kh = Matrix3::identity() - gain * h_pose;
                        let covariance = i_kh * pose_covariance * i_kh.transpose()
                            + gain * measurement_cov * gain.transpose();
                        let xi = gain * innovation + sample_semidefinite(&covariance, rng);
                        let drawn = pose.retract(&xi);
                        let (z_hat, _, h_m) = ctx
                            .measurement
                            .predict_with_jacobians(&drawn, &landmark.mean);
                        let nu = ctx.measurement.residual(z, &z_hat);
                        let q_j = h_m * landmark.covariance * h_m.transpose() + q;
                        log_gaussian(&nu, &q_j).map(|(l, _)| l)
                    }
                };
                if let Some(log_likelihood) = log_likelihood {
                    found.push(Candidate { id, log_likelihood });
                    nearby.remember(id, landmark);
                }
            });
    }

    /// FastSLAM 2.0: the proposal from the predicted pose and its
    /// covariance, updated by each observation of an existing landmark in
    /// turn; returns a pose drawn from it and the log importance factor
    /// (the product of the sequential innovation likelihoods with
    /// `S = H Sigma H^T + H_m P H_m^T + Q`).
    fn sample_proposal<M, S, R>(
        &self,
        (predicted, prior): (&Se2, &Matrix3<f64>),
        choices: &[Choice],
        nearby: &Nearby,
        observations: &[Observation],
        ctx: &StepContext<'_, M, S>,
        rng: &mut R,
    ) -> (Se2, f64)
    where
        S: MeasurementModel<3, 2, 2, Pose = Se2>,
        R: Rng + ?Sized,
    {
        let q = ctx.measurement.noise().covariance();
        let mut mean = Vector3::zeros();
        let mut covariance = *prior;
        let mut log_factor = 0.0;
        for (choice, o) in choices.iter().zip(observations) {
            let Choice::Existing(id) = *choice else {
                continue;
            };
            let Some(landmark) = nearby.get(&self.map, id) else {
                continue;
            };
            let linearisation = predicted.retract(&mean);
            let (z_hat, h_right, h_landmark) = ctx
                .measurement
                .predict_with_jacobians(&linearisation, &landmark.mean);
            let h = h_right * Se2::right_jacobian(&mean);
            let innovation = ctx.measurement.residual(&o.z, &z_hat);
            let measurement_cov = h_landmark * landmark.covariance * h_landmark.transpose() + q;
            let s = h * covariance * h.transpose() + measurement_cov;
            let Some((log_likelihood, s_inv)) = log_gaussian(&innovation, &s) else {
                continue;
            };
            log_factor += log_likelihood;
            let gain = covariance * h.transpose() * s_inv;
            mean += gain * innovation;
            let i_kh = Matrix3::identity() - gain * h;
            covariance =
                i_kh * covariance * i_kh.transpose() + gain * measurement_cov * gain.transpose();
        }
        let xi = mean + sample_semidefinite(&covariance, rng);
        (predicted.retract(&xi), log_factor)
    }

    /// EKF updates of the associated landmarks and initialisation of new
    /// ones from the final pose; returns the landmark id per observation and
    /// the log factor (the innovation likelihoods for FastSLAM 1.0, `ln p0`
    /// per new landmark for both versions).
    fn update_landmarks<M, S>(
        &mut self,
        pose: &Se2,
        choices: &[Choice],
        observations: &[Observation],
        ctx: &StepContext<'_, M, S>,
        nearby: &mut Nearby,
    ) -> (Vec<Option<u64>>, f64)
    where
        S: MeasurementModel<3, 2, 2, Pose = Se2>,
    {
        let q = *ctx.measurement.noise().covariance();
        let log_odds = &ctx.config.log_odds;
        let weigh_updates = ctx.config.version == FastSlamVersion::V1;
        let mut log_factor = 0.0;
        let chosen = choices
            .iter()
            .zip(observations)
            .map(|(choice, o)| match *choice {
                Choice::Existing(id) => {
                    let landmark = nearby.get(&self.map, id)?;
                    let (updated, log_likelihood) =
                        ekf_update(ctx.measurement, pose, &landmark, &o.z, &q)?;
                    if weigh_updates {
                        log_factor += log_likelihood;
                    }
                    let updated = Landmark {
                        log_odds: (updated.log_odds + log_odds.hit).min(log_odds.max),
                        ..updated
                    };
                    self.map.replace(id, &landmark, updated);
                    nearby.remember(id, &updated);
                    Some(id)
                }
                Choice::New(known_id) => {
                    let landmark = initialise(ctx.measurement, pose, &o.z, &q, log_odds.initial)?;
                    log_factor += ctx.config.new_landmark_log_likelihood;
                    Some(match known_id {
                        Some(id) => {
                            self.map.insert(id, landmark);
                            id
                        }
                        None => self.map.insert_new(landmark),
                    })
                }
                Choice::Reject => None,
            })
            .collect();
        (chosen, log_factor)
    }

    /// After a look, lowers the log odds of every landmark inside the
    /// sensor's field of view and evidence range that was not observed, removing those that
    /// fall below the threshold. Only the landmarks in the cells under the
    /// view's bounding box are visited.
    fn apply_negative_evidence<M, S>(
        &mut self,
        pose: &Se2,
        observed: &[Option<u64>],
        ctx: &StepContext<'_, M, S>,
        missed: &mut Vec<(u64, Vector2<f64>, f64)>,
    ) {
        let log_odds = &ctx.config.log_odds;
        let view = ctx.evidence_sector.seen_from(pose);
        let (low, high) = view.bounds();
        missed.clear();
        self.map.for_each_in_box(&low, &high, |id, landmark| {
            if view.contains(&landmark.mean) && !observed.contains(&Some(id)) {
                missed.push((id, landmark.mean, landmark.log_odds + ctx.miss));
            }
        });
        for &(id, mean, lowered) in missed.iter() {
            if lowered < log_odds.remove_below {
                self.map.remove(id);
            } else {
                self.map.set_log_odds_at(id, &mean, lowered);
            }
        }
    }
}

/// Buffers a particle update reuses from one call to the next on the same
/// thread (their contents never outlive one update).
#[derive(Default)]
struct Scratch {
    nearby: Nearby,
    candidates: Vec<Vec<Candidate>>,
    missed: Vec<(u64, Vector2<f64>, f64)>,
}

thread_local! {
    static SCRATCH: RefCell<Scratch> = RefCell::default();
}

/// Copies of the landmarks a step has read (by its candidate queries) or
/// written (by its updates), so the proposal and the updates do not search
/// the map again; a few entries, searched linearly.
#[derive(Default)]
struct Nearby(Vec<(u64, Landmark)>);

impl Nearby {
    /// Records the current value of landmark `id`.
    fn remember(&mut self, id: u64, landmark: &Landmark) {
        match self.0.iter_mut().find(|(known, _)| *known == id) {
            Some(entry) => entry.1 = *landmark,
            None => self.0.push((id, *landmark)),
        }
    }

    /// The current value of landmark `id`, from the copies or else the map.
    fn get(&self, map: &LandmarkMap, id: u64) -> Option<Landmark> {
        self.0
            .iter()
            .find(|(known, _)| *known == id)
            .map(|(_, l)| *l)
            .or_else(|| map.get(id).copied())
    }
}

/// The landmark after an EKF update with `z` seen from `pose`, and
/// `log N(nu; 0, H_m P H_m^T + Q)`; `None` if the innovation covariance is
/// not positive definite.
fn ekf_update<S>(
    measurement: &S,
    pose: &Se2,
    landmark: &Landmark,
    z: &Vector2<f64>,
    q: &Matrix2<f64>,
) -> Option<(Landmark, f64)>
where
    S: MeasurementModel<3, 2, 2, Pose = Se2>,
{
    let (z_hat, _, h) = measurement.predict_with_jacobians(pose, &landmark.mean);
    let innovation = measurement.residual(z, &z_hat);
    let s = h * landmark.covariance * h.transpose() + q;
    let (log_likelihood, s_inv) = log_gaussian(&innovation, &s)?;
    let gain = landmark.covariance * h.transpose() * s_inv;
    let i_kh = Matrix2::identity() - gain * h;
    let covariance = i_kh * landmark.covariance * i_kh.transpose() + gain * q * gain.transpose();
    let updated = Landmark {
        mean: landmark.mean + gain * innovation,
        covariance: symmetrise2(&covariance),
        observations: landmark.observations.saturating_add(1),
        ..*landmark
    };
    Some((updated, log_likelihood))
}

/// A landmark from one observation through the inverse model: mean
/// `g(pose, z)`, covariance `G_z Q G_z^T`.
fn initialise<S>(
    measurement: &S,
    pose: &Se2,
    z: &Vector2<f64>,
    q: &Matrix2<f64>,
    log_odds: f64,
) -> Option<Landmark>
where
    S: MeasurementModel<3, 2, 2, Pose = Se2>,
{
    let (mean, _, g_z) = measurement.inverse_with_jacobians(pose, z)?;
    let covariance = symmetrise2(&(g_z * q * g_z.transpose()));
    let usable = mean.iter().chain(covariance.iter()).all(|v| v.is_finite())
        && covariance.determinant() > 0.0;
    usable.then_some(Landmark {
        mean,
        covariance,
        log_odds,
        observations: 1,
    })
}

/// `(log N(nu; 0, S), S^-1)`, or `None` when `S` is not positive definite.
pub(crate) fn log_gaussian(
    innovation: &Vector2<f64>,
    s: &Matrix2<f64>,
) -> Option<(f64, Matrix2<f64>)> {
    let s = symmetrise2(s);
    let det = s.determinant();
    if !(det > 0.0 && det.is_finite() && s[(0, 0)] > 0.0) {
        return None;
    }
    let s_inv = Matrix2::new(s[(1, 1)], -s[(0, 1)], -s[(1, 0)], s[(0, 0)]) / det;
    let mahalanobis = (innovation.transpose() * s_inv * innovation)[(0, 0)];
    let log_likelihood = -0.5 * mahalanobis - 0.5 * det.ln() - std::f64::consts::TAU.ln();
    log_likelihood
        .is_finite()
        .then_some((log_likelihood, s_inv))
}

fn symmetrise2(m: &Matrix2<f64>) -> Matrix2<f64> {
    (m + m.transpose()) * 0.5
}
