//! The particle filter: parallel particle updates, adaptive resampling and
//! the estimate.

use crate::config::{FastSlamConfig, FastSlamVersion};
use crate::map::LandmarkMap;
use crate::particle::{Particle, StepContext};
use crate::path::{ParticlePath, distinct_ancestors};
use crate::resample::{effective_sample_size, normalize_log_weights, resample};
use crate::view::Sector;
use diptych_core::Rule;
use diptych_core::{
    Estimate, EstimatorError, OnlineEstimator, ParticleState, Sensor, SetupError, Step, Stream,
};
use diptych_geometry::{LieGroup, Se2};
use diptych_models::{AnyMotionModel, AnySensorModel, compound};
use nalgebra::{Matrix3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::cell::OnceCell;

/// FastSLAM 1.0 / 2.0 over the shared models.
///
/// All particles start at the stream's initial pose (the map is anchored to
/// pose 0). Each step, every particle is updated in parallel with its own
/// ChaCha8 stream seeded from `(seed, step, particle)`, so a run is
/// bit-identical for any number of threads; resampling draws from the
/// stream `(seed, step, N)`.
#[derive(Clone, Debug)]
pub struct FastSlam {
    config: FastSlamConfig,
    motion: AnyMotionModel,
    measurement: AnySensorModel,
    sensor: Sensor,
    /// Whether the last reset (or the constructor) succeeded; a step of a
    /// filter whose reset failed is an error.
    ready: bool,
    particles: Vec<Particle>,
    steps_done: usize,
    neff_history: Vec<f64>,
    resamples: usize,
    collapses: Vec<WeightCollapse>,
    posterior: Posterior,
    name: String,
}

/// A step after which every particle's weight was zero (every log weight
/// minus infinity or NaN): the filter then carried on from uniform
/// weights, which is not a posterior, so a run reports each such step.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct WeightCollapse {
    /// The step (1-based, as in [`EstimatorError::step`]).
    pub step: usize,
    /// Particles whose log importance factor of this step was NaN (a
    /// non-finite computation: a pose or landmark that overflowed).
    pub not_a_number: usize,
    /// Particles whose log importance factor of this step was minus
    /// infinity (a likelihood that underflowed to zero, such as a sum of
    /// very negative log likelihoods).
    pub minus_infinity: usize,
    /// Particles that already had weight zero before this step.
    pub earlier: usize,
}

impl std::fmt::Display for WeightCollapse {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "step {}: every particle's weight is zero ({} NaN and {} minus-infinity log \
             likelihoods at this step, {} already zero); the weights were reset to uniform",
            self.step, self.not_a_number, self.minus_infinity, self.earlier
        )
    }
}

/// Fewest particles one parallel task updates: a particle update takes a
/// few microseconds, so smaller tasks cost more in scheduling than they
/// gain in balance.
const PARTICLES_PER_TASK: usize = 8;

/// The weighted mean pose and the covariance in its right tangent.
#[derive(Clone, Copy, Debug)]
struct PoseMoments {
    mean: Se2,
    covariance: Matrix3<f64>,
}

/// The particles' poses and normalised weights of the last step before
/// its resampling, and their moments, computed when first asked for (a
/// run that never reads them does not pay for the fixed-point mean).
#[derive(Clone, Debug)]
struct Posterior {
    poses: Vec<Se2>,
    weights: Vec<f64>,
    moments: OnceCell<PoseMoments>,
}

impl Posterior {
    /// All the weight on `pose` (zero covariance).
    fn at(pose: Se2) -> Self {
        Self::weighted(vec![pose], vec![1.0])
    }

    fn weighted(poses: Vec<Se2>, weights: Vec<f64>) -> Self {
        Self {
            poses,
            weights,
            moments: OnceCell::new(),
        }
    }

    fn moments(&self) -> PoseMoments {
        *self.moments.get_or_init(|| {
            let (mean, covariance) = weighted_pose_moments(&self.poses, &self.weights);
            PoseMoments { mean, covariance }
        })
    }
}

impl FastSlam {
    /// A filter for `stream`: the motion model from [`Stream::motion`], the
    /// measurement model from [`Stream::sensor`], particles at the initial pose.
    pub fn from_stream(config: FastSlamConfig, stream: &Stream) -> Result<Self, SetupError> {
        let sensor = *stream.landmark_sensor()?;
        let measurement = sensor.model()?;
        stream.validate_inputs()?;
        Self::with_models(
            config,
            stream.motion,
            measurement,
            sensor,
            stream.initial_pose,
        )
    }

    /// A filter on given models; `sensor` supplies the range and field of
    /// view used by negative evidence. A later [`OnlineEstimator::reset`]
    /// replaces the models by those of its stream, as for every estimator.
    pub fn with_models(
        config: FastSlamConfig,
        motion: AnyMotionModel,
        measurement: AnySensorModel,
        sensor: Sensor,
        initial_pose: Se2,
    ) -> Result<Self, SetupError> {
        config.validate()?;
        let name = match config.version {
            FastSlamVersion::V1 => "fastslam1",
            FastSlamVersion::V2 => "fastslam2",
        };
        let mut filter = Self {
            config,
            motion,
            measurement,
            sensor,
            ready: true,
            particles: Vec::new(),
            steps_done: 0,
            neff_history: Vec::new(),
            resamples: 0,
            collapses: Vec::new(),
            posterior: Posterior::at(initial_pose),
            name: name.to_string(),
        };
        filter.restart(initial_pose);
        Ok(filter)
    }

    /// Replaces every particle's map by `map` (shared, O(1) per particle):
    /// for benchmarks and experiments that start from a known map.
    pub fn set_shared_map(&mut self, map: &LandmarkMap) {
        for p in &mut self.particles {
            *p = Particle::with_map(*p.pose(), map.clone());
        }
    }

    fn restart(&mut self, initial_pose: Se2) {
        let particle = Particle::new(initial_pose, self.config.cell_size());
        self.particles = vec![particle; self.config.particles];
        self.steps_done = 0;
        self.neff_history.clear();
        self.resamples = 0;
        self.collapses.clear();
        self.posterior = Posterior::at(initial_pose);
    }

    /// The configuration.
    pub fn config(&self) -> &FastSlamConfig {
        &self.config
    }
    /// The particles, in index order.
    pub fn particles(&self) -> &[Particle] {
        &self.particles
    }
    /// Steps processed since the last reset.
    pub fn steps_done(&self) -> usize {
        self.steps_done
    }
    /// Effective sample size after each step (before resampling).
    pub fn neff_history(&self) -> &[f64] {
        &self.neff_history
    }
    /// Number of steps at which the particles were resampled.
    pub fn resamples(&self) -> usize {
        self.resamples
    }
    /// The steps after which every weight was zero, in order.
    pub fn weight_collapses(&self) -> &[WeightCollapse] {
        &self.collapses
    }

    /// Normalised weights of the particles.
    pub fn weights(&self) -> Vec<f64> {
        let logs: Vec<f64> = self.particles.iter().map(Particle::log_weight).collect();
        normalize_log_weights(&logs)
    }

    /// Index of the best particle: highest weight, ties (as after
    /// resampling) broken by the highest accumulated log likelihood of its
    /// ancestry, then by the lowest index.
    pub fn best_index(&self) -> usize {
        let mut best = 0;
        for (i, p) in self.particles.iter().enumerate().skip(1) {
            let b = &self.particles[best];
            let better = p
                .log_weight()
                .total_cmp(&b.log_weight())
                .then(p.log_likelihood().total_cmp(&b.log_likelihood()))
                .is_gt();
            if better {
                best = i;
            }
        }
        best
    }

    /// The best particle (see [`FastSlam::best_index`]).
    pub fn best(&self) -> &Particle {
        &self.particles[self.best_index()]
    }

    /// Every particle's path, index 0 = initial pose.
    pub fn particle_paths(&self) -> Vec<Vec<Se2>> {
        self.particles.iter().map(|p| p.path().poses()).collect()
    }

    /// Distinct ancestors `lag` steps back among the current particles.
    pub fn distinct_ancestors(&self, lag: usize) -> usize {
        let paths: Vec<&ParticlePath> = self.particles.iter().map(Particle::path).collect();
        distinct_ancestors(&paths, lag)
    }

    /// The pose posterior of the last step: the weighted mean of the
    /// particles' poses on SE2 and their weighted sample covariance in the
    /// right tangent at the mean (`pose = mean * Exp(xi)`, `xi = [x, y,
    /// theta]`), both taken from the weighted particle set *before* that
    /// step's resampling (the mean by a fixed-point iteration in its right
    /// tangent, started at the heaviest particle). After resampling
    /// the particles are copies of a few ancestors, whose spread is not the
    /// posterior's (it can be exactly zero). Before the first step: the
    /// initial pose with a zero covariance (the map is anchored to it).
    pub fn mean_pose_and_covariance(&self) -> (Se2, Matrix3<f64>) {
        let moments = self.posterior.moments();
        (moments.mean, moments.covariance)
    }

    /// Processes one step (the body of [`OnlineEstimator::step`]).
    pub fn process(&mut self, step: &Step) -> Result<(), EstimatorError> {
        self.check_step(step)?;
        let step_index = self.steps_done as u64 + 1;
        let seed = self.config.seed;
        // Every stream motion model right-composes a body-frame increment
        // of the control alone (pose Jacobian `Ad(increment^-1)`, a
        // control-only covariance), so FastSLAM 2.0 compounds a step's
        // controls once from the identity for every particle.
        let shared_increment = self.config.version == FastSlamVersion::V2;
        let ctx = StepContext {
            motion: &self.motion,
            measurement: &self.measurement,
            config: &self.config,
            evidence_sector: Sector::new(&self.sensor, self.evidence_range()),
            miss: self.miss(),
            increment: shared_increment.then(|| {
                let (increment, _, covariance) =
                    compound(&self.motion, &Se2::identity(), &step.controls);
                (increment, covariance)
            }),
        };
        let earlier = self
            .particles
            .iter()
            .filter(|p| p.log_weight() == f64::NEG_INFINITY)
            .count();
        let factors: Vec<f64> = self
            .particles
            .par_iter_mut()
            .with_min_len(PARTICLES_PER_TASK)
            .enumerate()
            .map(|(i, particle)| {
                let mut rng = stream_rng(seed, step_index, i as u64);
                particle.advance(step, &ctx, &mut rng)
            })
            .collect();
        self.steps_done += 1;
        if self.particles.iter().all(|p| !p.log_weight().is_finite()) {
            self.collapses.push(WeightCollapse {
                step: self.steps_done,
                not_a_number: factors.iter().filter(|f| f.is_nan()).count(),
                minus_infinity: factors.iter().filter(|&&f| f == f64::NEG_INFINITY).count(),
                earlier,
            });
        }
        self.reweigh_and_resample(step_index);
        Ok(())
    }

    /// The range (m) within which a look that misses a landmark in view
    /// counts against it: [`LogOddsConfig::evidence_range`], else the
    /// sensor's reliable range, else its maximum range (capped at the
    /// maximum range by [`Sector::new`]).
    ///
    /// [`LogOddsConfig::evidence_range`]: crate::LogOddsConfig::evidence_range
    pub fn evidence_range(&self) -> f64 {
        self.config
            .log_odds
            .evidence_range
            .or(self.sensor.reliable_range)
            .unwrap_or(self.sensor.max_range)
    }

    /// The log-odds decrement of one miss: the configured one, no larger in
    /// magnitude than `-ln(1 - p_d)` where the sensor declares `p_d`.
    pub fn miss(&self) -> f64 {
        let configured = self.config.log_odds.miss;
        match self.sensor.detection_probability {
            Some(p) if p < 1.0 => configured.max((1.0 - p).ln()),
            _ => configured,
        }
    }

    fn check_step(&self, step: &Step) -> Result<(), EstimatorError> {
        let error = |message: String| EstimatorError {
            estimator: self.name.clone(),
            step: self.steps_done + 1,
            message,
        };
        if !self.ready {
            return Err(error("step before a successful reset".to_string()));
        }
        self.motion
            .check_controls(&step.controls)
            .map_err(|e| error(e.to_string()))?;
        if let Some(o) = step
            .observations
            .iter()
            .find(|o| !o.z.iter().all(|v| v.is_finite()))
        {
            return Err(error(format!("observation {:?} is not finite", o.z)));
        }
        let known = self.config.association.rule == Rule::Known;
        if known && step.observations.iter().any(|o| o.landmark.is_none()) {
            return Err(error(
                "known association needs a landmark id on every observation".into(),
            ));
        }
        Ok(())
    }

    fn reweigh_and_resample(&mut self, step_index: u64) {
        let weights = self.weights();
        let poses: Vec<Se2> = self.particles.iter().map(|p| *p.pose()).collect();
        let neff = effective_sample_size(&weights);
        self.neff_history.push(neff);
        let n = self.particles.len();
        if neff < self.config.neff_threshold * n as f64 {
            let mut rng = stream_rng(self.config.seed, step_index, n as u64);
            let ancestors = resample(self.config.resampling, &weights, &mut rng);
            self.particles = ancestors
                .iter()
                .map(|&i| self.particles[i].clone())
                .collect();
            for p in &mut self.particles {
                p.set_log_weight(0.0);
            }
            self.resamples += 1;
        } else {
            // Re-centre so accumulated log weights stay near zero.
            let max = self
                .particles
                .iter()
                .map(Particle::log_weight)
                .filter(|l| l.is_finite())
                .fold(f64::NEG_INFINITY, f64::max);
            for p in &mut self.particles {
                let centred = if max.is_finite() {
                    p.log_weight() - max
                } else {
                    0.0
                };
                p.set_log_weight(centred);
            }
        }
        self.posterior = Posterior::weighted(poses, weights);
    }
}

/// Weighted mean of `poses` on SE2 (fixed-point iteration in the right
/// tangent of the mean, started at the heaviest pose) and the weighted
/// sample covariance in the right tangent at the mean. `weights` are
/// normalised and as many as `poses`; the poses must not be empty.
pub(crate) fn weighted_pose_moments(poses: &[Se2], weights: &[f64]) -> (Se2, Matrix3<f64>) {
    let heaviest = weights
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1).then(b.0.cmp(&a.0)))
        .map_or(0, |(i, _)| i);
    let mut mean = poses[heaviest];
    for _ in 0..10 {
        let step: Vector3<f64> = poses
            .iter()
            .zip(weights)
            .map(|(p, w)| mean.local(p) * *w)
            .sum();
        mean = mean.retract(&step);
        if step.norm() < 1e-12 {
            break;
        }
    }
    let covariance = poses
        .iter()
        .zip(weights)
        .map(|(p, w)| {
            let d = mean.local(p);
            d * d.transpose() * *w
        })
        .sum();
    (mean, covariance)
}

/// The random stream of `(seed, step, particle)`: a ChaCha8 generator keyed
/// by the seed, on the 64-bit ChaCha stream numbered by a splitmix64 mix of
/// the step and the particle index.
pub(crate) fn stream_rng(seed: u64, step: u64, particle: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(splitmix64(
        step.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ splitmix64(particle),
    ));
    rng
}

fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl OnlineEstimator for FastSlam {
    fn name(&self) -> &str {
        &self.name
    }

    /// Restarts at the stream's initial pose with the stream's sensor
    /// geometry; the models given at construction are kept (build a new
    /// filter with [`FastSlam::from_stream`] for another kind of stream).
    fn reset(&mut self, stream: &Stream) -> Result<(), SetupError> {
        self.ready = false;
        let sensor = *stream.landmark_sensor()?;
        self.motion = stream.motion;
        self.measurement = sensor.model()?;
        stream.validate_inputs()?;
        self.sensor = sensor;
        self.restart(stream.initial_pose);
        self.ready = true;
        Ok(())
    }

    fn step(&mut self, step: &Step) -> Result<(), EstimatorError> {
        self.process(step)
    }

    /// The best particle's path and map, the pose covariance of
    /// [`FastSlam::mean_pose_and_covariance`] (the weighted particles before
    /// the last step's resampling), and every current particle with its
    /// weight.
    fn estimate(&self) -> Estimate {
        let best = self.best();
        let (landmarks, covariances) = best
            .map()
            .iter()
            .map(|(id, l)| ((id, l.mean), l.covariance))
            .unzip();
        let (_, pose_covariance) = self.mean_pose_and_covariance();
        let particles = self
            .particles
            .iter()
            .zip(self.weights())
            .map(|(p, weight)| ParticleState {
                weight,
                pose: *p.pose(),
            })
            .collect();
        Estimate {
            trajectory: best.path().poses(),
            landmarks,
            pose_covariance: Some(pose_covariance),
            landmark_covariances: Some(covariances),
            particles: Some(particles),
        }
    }
}
