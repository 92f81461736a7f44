//! The estimators a comparison can run, and how the runner drives them.
//!
//! An online estimator takes part through [`TrackedEstimator`]: the shared
//! [`OnlineEstimator`] interface plus what the runner records at every step
//! ([`Snapshot`]) and the associations it chose. To add an estimator, add an
//! [`EstimatorKind`], implement [`TrackedEstimator`] for it (the default
//! [`TrackedEstimator::snapshot`] reads [`OnlineEstimator::estimate`]) and
//! build it in [`online_estimator`].

use crate::EvalError;
use diptych_core::{Association, OnlineEstimator, ParticleState, Stream};
use diptych_ekf::{EkfConfig, EkfSlam};
use diptych_fastslam::{FastSlam, FastSlamConfig, FastSlamVersion};
use diptych_geometry::{LieGroup, Se2};
use diptych_smoother::isam2::{Isam2Estimator, Isam2EstimatorConfig};
use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// An estimator of the comparison.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EstimatorKind {
    /// The batch smoother (Levenberg-Marquardt) on the whole stream's pose
    /// graph, run once at the end, started from the cheapest of dead
    /// reckoning and the online estimates (see [`crate::runner`]). It uses
    /// the stream's landmark ids, so it is the known-association optimum
    /// whatever the association mode; a stream without ids (Victoria Park)
    /// gives it odometry only, and its answer is dead reckoning.
    Batch,
    /// iSAM2 ([`Isam2Estimator`]): the incremental smoother, with its pose
    /// marginal from the Bayes tree. Under maximum-likelihood association
    /// it matches nearest neighbours with the setting's gates
    /// ([`diptych_core::Gates`]); each match needs the joint marginal of the pose and every landmark
    /// in range, so on a large map (Victoria Park, release build) it is far
    /// slower than FastSLAM: about 1450 of 7249 steps in two minutes.
    Isam2,
    /// FastSLAM 1.0.
    FastSlam1,
    /// FastSLAM 2.0.
    FastSlam2,
    /// EKF-SLAM. Its update is O(K^2) in the number K of landmarks: on
    /// Victoria Park (about 500 landmarks, release build) some 40 s for the
    /// whole drive, against a few seconds for FastSLAM 2.0.
    Ekf,
}

impl EstimatorKind {
    /// Every estimator that exists, in report order.
    pub const ALL: [EstimatorKind; 5] = [
        EstimatorKind::Batch,
        EstimatorKind::Isam2,
        EstimatorKind::FastSlam1,
        EstimatorKind::FastSlam2,
        EstimatorKind::Ekf,
    ];

    /// The name used on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Self::Batch => "batch",
            Self::Isam2 => "isam2",
            Self::FastSlam1 => "fastslam1",
            Self::FastSlam2 => "fastslam2",
            Self::Ekf => "ekf",
        }
    }

    /// Whether it runs step by step (every kind but [`EstimatorKind::Batch`]).
    pub fn is_online(self) -> bool {
        self != Self::Batch
    }

    /// Whether its estimate is a particle set.
    pub fn is_particle_filter(self) -> bool {
        matches!(self, Self::FastSlam1 | Self::FastSlam2)
    }
}

impl fmt::Display for EstimatorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for EstimatorKind {
    type Err = EvalError;

    /// Parses a name of [`EstimatorKind::name`] (case-insensitive).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let wanted = s.trim().to_ascii_lowercase();
        Self::ALL
            .into_iter()
            .find(|k| k.name() == wanted)
            .ok_or_else(|| {
                let known: Vec<&str> = Self::ALL.iter().map(|k| k.name()).collect();
                EvalError::Config(format!(
                    "unknown or unavailable estimator `{s}`; available: {}",
                    known.join(", ")
                ))
            })
    }
}

/// What the runner records of an online estimator after a step.
#[derive(Clone, Debug, PartialEq)]
pub struct Snapshot {
    /// The current pose estimate (a particle filter's best particle).
    pub pose: Se2,
    /// The pose about which [`Snapshot::covariance`] is expressed (the
    /// weighted particle mean for a particle filter, `pose` otherwise).
    pub mean: Se2,
    /// Covariance of the current pose over the right tangent `[x, y,
    /// theta]` at `mean`.
    pub covariance: Option<Matrix3<f64>>,
    /// For a covariance estimated from weighted samples (a particle
    /// filter): the effective sample size `1 / sum w_i^2` of the normalised
    /// weights it was taken from; `None` otherwise.
    pub effective_samples: Option<f64>,
    /// The particles, when asked for and the estimator has them.
    pub particles: Option<Vec<ParticleState>>,
}

/// An online estimator as the runner drives it.
pub trait TrackedEstimator: OnlineEstimator + Send {
    /// The current pose, its covariance and (when `with_particles`) the
    /// particles. The default reads [`OnlineEstimator::estimate`].
    fn snapshot(&self, with_particles: bool) -> Snapshot {
        let estimate = self.estimate();
        let pose = estimate
            .trajectory
            .last()
            .copied()
            .unwrap_or_else(Se2::identity);
        Snapshot {
            pose,
            mean: pose,
            covariance: estimate.pose_covariance,
            effective_samples: None,
            particles: estimate.particles.filter(|_| with_particles),
        }
    }

    /// The landmark id given to each observation of each step so far
    /// (`None`: rejected), where the estimator records it.
    fn chosen_associations(&self) -> Option<Vec<Vec<Option<u64>>>>;
}

impl TrackedEstimator for EkfSlam {
    fn chosen_associations(&self) -> Option<Vec<Vec<Option<u64>>>> {
        Some(self.associations().to_vec())
    }
}

impl TrackedEstimator for FastSlam {
    /// The best particle's pose; the weighted mean and weighted sample
    /// covariance of the particles ([`FastSlam::mean_pose_and_covariance`]:
    /// after the step's update, before its resampling, heading differences
    /// taken by the SE2 logarithm and so wrapped) and the effective sample
    /// size of those weights (none before the first step, when every
    /// particle sits at the anchored initial pose).
    fn snapshot(&self, with_particles: bool) -> Snapshot {
        let (mean, covariance) = self.mean_pose_and_covariance();
        let particles = with_particles.then(|| {
            self.particles()
                .iter()
                .zip(self.weights())
                .map(|(p, weight)| ParticleState {
                    weight,
                    pose: *p.pose(),
                })
                .collect()
        });
        Snapshot {
            pose: *self.best().pose(),
            mean,
            covariance: Some(covariance),
            effective_samples: self.neff_history().last().copied(),
            particles,
        }
    }

    /// The associations along the best particle's ancestry.
    fn chosen_associations(&self) -> Option<Vec<Vec<Option<u64>>>> {
        Some(self.best().path().associations())
    }
}

impl TrackedEstimator for Isam2Estimator {
    /// The newest pose `theta (+) delta` and its marginal covariance at
    /// that estimate (from the Bayes tree), without computing the whole
    /// estimate.
    fn snapshot(&self, _with_particles: bool) -> Snapshot {
        let key = self.latest_pose_key();
        let pose = self
            .isam()
            .estimate_of::<Se2, 3>(key)
            .unwrap_or_else(Se2::identity);
        let covariance = self.latest_pose_covariance();
        Snapshot {
            pose,
            mean: pose,
            covariance,
            effective_samples: None,
            particles: None,
        }
    }

    fn chosen_associations(&self) -> Option<Vec<Vec<Option<u64>>>> {
        Some(self.associations().to_vec())
    }
}

/// Settings an online estimator is built from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EstimatorSettings {
    /// Number of particles of a particle filter.
    pub particles: usize,
    /// Data association, the same for every estimator (an estimator that
    /// does not support it fails to set up).
    pub association: Association,
    /// Seed of the estimator's own randomness.
    pub seed: u64,
}

/// A fresh online estimator of `kind` for `stream`, reset to it; `None` for
/// [`EstimatorKind::Batch`].
pub fn online_estimator(
    kind: EstimatorKind,
    settings: &EstimatorSettings,
    stream: &Stream,
) -> Result<Option<Box<dyn TrackedEstimator>>, EvalError> {
    let setup = |message: String| EvalError::EstimatorSetup {
        estimator: kind.name().to_string(),
        message,
    };
    let fastslam = |version| {
        let config = FastSlamConfig {
            version,
            particles: settings.particles,
            association: settings.association,
            seed: settings.seed,
            ..FastSlamConfig::default()
        };
        FastSlam::from_stream(config, stream).map_err(|e| setup(e.to_string()))
    };
    let mut estimator: Box<dyn TrackedEstimator> = match kind {
        EstimatorKind::Batch => return Ok(None),
        EstimatorKind::Isam2 => Box::new(Isam2Estimator::new(Isam2EstimatorConfig {
            association: settings.association,
            landmark_covariances: false,
            ..Isam2EstimatorConfig::default()
        })),
        EstimatorKind::FastSlam1 => Box::new(fastslam(FastSlamVersion::V1)?),
        EstimatorKind::FastSlam2 => Box::new(fastslam(FastSlamVersion::V2)?),
        EstimatorKind::Ekf => Box::new(
            EkfSlam::new(EkfConfig::with(settings.association))
                .map_err(|e| setup(e.to_string()))?,
        ),
    };
    estimator.reset(stream).map_err(|e| setup(e.to_string()))?;
    Ok(Some(estimator))
}
