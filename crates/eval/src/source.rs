//! Where a comparison's steps come from, and how each Monte Carlo run gets
//! its own copy of them.
//!
//! - A simulated world ([`StreamSource::Simulated`]) is simulated afresh for
//!   every run `r` with seed `seed + r` (landmarks, motion noise and sensing
//!   all change) and with the simulator's [`SimConfig::noise_scale`]
//!   multiplied by the comparison's `noise_scale`: the motion noise actually
//!   applied to the controls has its standard deviations scaled, while the
//!   noise the stream declares to the estimators stays nominal (the
//!   experiment of Montemerlo et al. 2003, figure 6).
//! - A recorded dataset ([`StreamSource::Recorded`]) is the same data in
//!   every run when `noise_scale == 1`. With `noise_scale = s > 1`, run `r`
//!   adds to every control an independent zero-mean Gaussian perturbation
//!   with `s^2 - 1` times the variance its motion model declares (drawn from
//!   a ChaCha8 stream of `seed + r`), so that, if the recorded controls carry
//!   the declared noise, the total noise is `s` times the declared standard
//!   deviation. Ground truth is untouched. `s < 1` cannot remove noise from
//!   recorded data and is rejected.

use crate::EvalError;
use diptych_core::{Stream, StreamMotion};
use diptych_datasets::simulator::{SIM_WORLDS, SimConfig, SimWorld, simulate};
use diptych_datasets::stream_embedded::{EMBEDDED_STREAMS, embedded_stream};
use diptych_geometry::LieGroup;
use diptych_models::Control;
use nalgebra::{Matrix3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// The data a comparison runs on.
#[derive(Clone, Debug, PartialEq)]
pub enum StreamSource {
    /// A simulated world, re-simulated for every run.
    Simulated(SimConfig),
    /// A recorded (or otherwise fixed) stream.
    Recorded(Stream),
}

/// Prefix of the names of simulated worlds in [`StreamSource::from_name`].
pub const SIM_PREFIX: &str = "sim:";

impl StreamSource {
    /// A built-in source by name: `sim:<world>` for a simulator preset
    /// ([`SIM_WORLDS`], default [`SimConfig`] otherwise) or the name of an
    /// embedded stream ([`EMBEDDED_STREAMS`]). `None` for any other name
    /// (e.g. a file path, which the caller reads itself).
    pub fn from_name(name: &str) -> Option<Result<Self, EvalError>> {
        if let Some(world) = name.strip_prefix(SIM_PREFIX) {
            return Some(match SimWorld::from_name(world) {
                Some(world) => Ok(Self::Simulated(SimConfig {
                    world,
                    ..SimConfig::default()
                })),
                None => Err(EvalError::Config(format!(
                    "no simulated world `{world}`; known: {}",
                    SIM_WORLDS.map(|(n, _)| n).join(", ")
                ))),
            });
        }
        embedded_stream(name).map(|stream| stream.map(Self::Recorded).map_err(EvalError::from))
    }

    /// Every built-in name [`StreamSource::from_name`] accepts.
    pub fn builtin_names() -> Vec<String> {
        SIM_WORLDS
            .iter()
            .map(|(n, _)| format!("{SIM_PREFIX}{n}"))
            .chain(EMBEDDED_STREAMS.iter().map(|(n, _)| n.to_string()))
            .collect()
    }

    /// A short name for reports.
    pub fn name(&self) -> String {
        match self {
            Self::Simulated(config) => format!("{SIM_PREFIX}{}", config.world.name),
            Self::Recorded(stream) => stream.name.clone(),
        }
    }

    /// The stream of Monte Carlo run `run` (see the module documentation).
    ///
    /// Errors: a simulator configuration it rejects; a non-finite or
    /// non-positive `noise_scale`, or one below 1 on recorded data.
    pub fn stream_for_run(
        &self,
        seed: u64,
        run: usize,
        noise_scale: f64,
    ) -> Result<Stream, EvalError> {
        if !(noise_scale.is_finite() && noise_scale >= 0.0) {
            return Err(EvalError::Config(format!(
                "noise scale {noise_scale} must be finite and non-negative"
            )));
        }
        let run_seed = seed.wrapping_add(run as u64);
        match self {
            Self::Simulated(config) => Ok(simulate(&SimConfig {
                seed: run_seed,
                noise_scale: config.noise_scale * noise_scale,
                ..config.clone()
            })?),
            Self::Recorded(stream) if noise_scale == 1.0 => Ok(stream.clone()),
            Self::Recorded(_) if noise_scale < 1.0 => Err(EvalError::Config(format!(
                "noise scale {noise_scale} < 1 cannot remove noise from recorded data"
            ))),
            Self::Recorded(stream) => Ok(perturbed(stream, noise_scale, run_seed)),
        }
    }
}

/// `stream` with every control perturbed by `s^2 - 1` times its declared
/// variance (see the module documentation).
pub fn perturbed(stream: &Stream, noise_scale: f64, seed: u64) -> Stream {
    let extra = (noise_scale * noise_scale - 1.0).max(0.0).sqrt();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = stream.clone();
    for control in out.steps.iter_mut().flat_map(|s| s.controls.iter_mut()) {
        *control = perturb_control(control, &stream.motion, extra, &mut rng);
    }
    out
}

fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    StandardNormal.sample(rng)
}

/// One control with `extra` times its declared standard deviations of
/// zero-mean Gaussian noise added: in the increment's right tangent for
/// odometry, to `(v, omega)` for the velocity model (variances
/// `a1 v^2 + a2 omega^2`, `a3 v^2 + a4 omega^2`), to speed and steering for
/// the Ackermann model.
fn perturb_control(
    control: &Control,
    motion: &StreamMotion,
    extra: f64,
    rng: &mut ChaCha8Rng,
) -> Control {
    match (*control, *motion) {
        (Control::Odometry { delta, covariance }, _) => Control::Odometry {
            delta: delta.retract(&(tangent_noise(&covariance, rng) * extra)),
            covariance,
        },
        (Control::Velocity { v, omega, dt }, StreamMotion::Velocity { alphas: a }) => {
            let sigma_v = (a[0] * v * v + a[1] * omega * omega).max(0.0).sqrt();
            let sigma_omega = (a[2] * v * v + a[3] * omega * omega).max(0.0).sqrt();
            Control::Velocity {
                v: v + extra * sigma_v * gaussian(rng),
                omega: omega + extra * sigma_omega * gaussian(rng),
                dt,
            }
        }
        (
            Control::Ackermann {
                speed,
                steering,
                dt,
            },
            StreamMotion::Ackermann {
                sigma_speed,
                sigma_steering,
                ..
            },
        ) => Control::Ackermann {
            speed: speed + extra * sigma_speed * gaussian(rng),
            steering: steering + extra * sigma_steering * gaussian(rng),
            dt,
        },
        (other, _) => other,
    }
}

/// A sample of `N(0, covariance)` over `[x, y, theta]`: by Cholesky, or from
/// the clamped diagonal when the covariance is singular.
fn tangent_noise(covariance: &Matrix3<f64>, rng: &mut ChaCha8Rng) -> Vector3<f64> {
    let white = Vector3::new(gaussian(rng), gaussian(rng), gaussian(rng));
    match covariance.cholesky() {
        Some(c) => c.l() * white,
        None => covariance
            .diagonal()
            .map(|v| v.max(0.0).sqrt())
            .component_mul(&white),
    }
}
