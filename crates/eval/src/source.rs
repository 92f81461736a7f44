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
use diptych_core::Stream;
use diptych_datasets::simulator::{SIM_WORLDS, SimConfig, SimWorld, simulate};
use diptych_datasets::stream_embedded::{EMBEDDED_STREAMS, embedded_stream};
use diptych_geometry::LieGroup;
use diptych_models::noise::{sample_semidefinite, standard_normal};
use diptych_models::{
    AckermannControl, AnyMotionModel, Control, IncrementControl, OdometryControl, RotTransRotModel,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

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

/// One control with `extra` times its declared standard deviations of
/// zero-mean Gaussian noise added: in the increment's right tangent for
/// odometry (its covariance sampled with every correlation,
/// [`sample_semidefinite`]), to `(v, omega)` for the velocity model
/// ([`VelocityModel::perturbed_control`]: the model's `v`, `omega` and
/// final-rotation noise), to speed and steering for the Ackermann model.
fn perturb_control(
    control: &Control,
    motion: &AnyMotionModel,
    extra: f64,
    rng: &mut ChaCha8Rng,
) -> Control {
    match (control, motion) {
        (Control::Odometry(u), _) => Control::Odometry(OdometryControl {
            delta: u
                .delta
                .retract(&(sample_semidefinite(&u.covariance, rng) * extra)),
            covariance: u.covariance,
        }),
        (Control::Velocity(u), AnyMotionModel::Velocity(model)) => {
            Control::Velocity(model.perturbed_control(u, extra, rng))
        }
        (Control::Ackermann(u), AnyMotionModel::Ackermann(model)) => {
            let (sigma_speed, sigma_steering) = model.sigmas();
            Control::Ackermann(AckermannControl {
                speed: u.speed + extra * sigma_speed * standard_normal(rng),
                steering: u.steering + extra * sigma_steering * standard_normal(rng),
                dt: u.dt,
            })
        }
        (Control::Increment(u), AnyMotionModel::RotTransRot(model)) => {
            let parts = RotTransRotModel::decompose(&u.delta);
            let variances = model.part_variances(u);
            let noisy = std::array::from_fn(|k| {
                parts[k] + extra * variances[k].sqrt() * standard_normal(rng)
            });
            Control::Increment(IncrementControl {
                delta: RotTransRotModel::compose_parts(noisy),
            })
        }
        (other, _) => *other,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use diptych_geometry::Se2;
    use diptych_models::{OdometryModel, VelocityControl, VelocityModel};
    use nalgebra::Matrix3;

    /// The simulated loop with every control replaced by `control` under `motion`.
    fn stream_of(control: Control, motion: AnyMotionModel) -> Stream {
        let mut stream = simulate(&SimConfig::default()).expect("simulates");
        stream.motion = motion;
        for step in &mut stream.steps {
            step.controls = vec![control];
        }
        stream
    }

    fn controls(stream: &Stream) -> impl Iterator<Item = &Control> {
        stream.steps.iter().flat_map(|s| &s.controls)
    }

    #[test]
    fn a_singular_correlated_odometry_covariance_keeps_its_correlation() {
        // x and y perfectly correlated and no heading noise: not positive
        // definite; every perturbation is a translation along x = y.
        let covariance = Matrix3::new(0.04, 0.04, 0.0, 0.04, 0.04, 0.0, 0.0, 0.0, 0.0);
        let control = Control::Odometry(OdometryControl {
            delta: Se2::identity(),
            covariance,
        });
        let noisy = perturbed(
            &stream_of(control, AnyMotionModel::Odometry(OdometryModel)),
            2.0,
            5,
        );
        let mut moved = 0;
        for c in controls(&noisy) {
            let Control::Odometry(OdometryControl { delta, .. }) = c else {
                panic!("an odometry control");
            };
            let (x, y) = (delta.x(), delta.y());
            assert!((x - y).abs() < 1e-6, "correlation lost: {x} against {y}");
            moved += usize::from(x.abs() > 1e-3);
        }
        assert!(moved > 100, "{moved} controls perturbed");
    }

    #[test]
    fn velocity_controls_carry_the_final_rotation_noise() {
        // Only the final-rotation term: var(gamma) = a5 v^2 = 0.01.
        let alphas = [0.0, 0.0, 0.0, 0.0, 0.01, 0.0];
        let control = Control::Velocity(VelocityControl {
            v: 1.0,
            omega: 0.0,
            dt: 1.0,
        });
        let stream = stream_of(
            control,
            AnyMotionModel::Velocity(VelocityModel::new(alphas).expect("valid alphas")),
        );
        let noisy = perturbed(&stream, 2.0, 9);
        let omegas: Vec<f64> = controls(&noisy)
            .map(|c| match c {
                Control::Velocity(VelocityControl { omega, .. }) => *omega,
                _ => f64::NAN,
            })
            .collect();
        let n = omegas.len() as f64;
        let variance = omegas.iter().map(|w| w * w).sum::<f64>() / n;
        // (s^2 - 1) var(gamma) = 0.03; standard error about 0.03 sqrt(2 / n).
        let expected = 3.0 * 0.01;
        let tolerance = 5.0 * expected * (2.0 / n).sqrt();
        assert!(
            (variance - expected).abs() < tolerance,
            "omega variance {variance} against {expected} over {n} controls"
        );
    }
}
