//! EKF-SLAM with known association on the dataset crate's simulator
//! (velocity controls, a +-70 degree field of view, missed detections and
//! clutter, which known association rejects as it carries no id).

use diptych_core::{OnlineEstimator, Stream};
use diptych_datasets::simulator::{SimConfig, simulate};
use diptych_ekf::{EkfConfig, EkfSlam};

/// Position errors of the filtered trajectory against the truth.
fn position_errors(config: EkfConfig, stream: &Stream) -> Vec<f64> {
    let mut ekf = EkfSlam::new(config).expect("valid config");
    ekf.reset(stream).expect("reset");
    for step in &stream.steps {
        ekf.step(step).expect("step");
    }
    let truth = &stream.truth.as_ref().expect("simulated").poses;
    ekf.estimate()
        .trajectory
        .iter()
        .zip(truth)
        .filter_map(|(e, t)| t.map(|t| (e.translation - t.translation).norm()))
        .collect()
}

fn rms(errors: &[f64]) -> f64 {
    (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt()
}

/// The filtered path keeps its pre-closure drift (a filter never revises
/// past poses), so the trajectory RMSE is compared with dead reckoning,
/// while the final pose, after the loop closes, must be close to the truth.
#[test]
fn default_simulated_loop_is_closed() {
    for seed in [1, 2] {
        let config = SimConfig {
            seed,
            ..SimConfig::default()
        };
        let stream = simulate(&config).expect("default world simulates");
        let mut blind = stream.clone();
        blind.steps.iter_mut().for_each(|s| s.observations.clear());
        let dead_reckoning = rms(&position_errors(EkfConfig::known(), &blind));
        let errors = position_errors(EkfConfig::known(), &stream);
        let last = *errors.last().expect("poses");
        let rmse = rms(&errors);
        assert!(last < 0.5, "seed {seed}: final position error {last} m");
        assert!(
            rmse < 0.6 * dead_reckoning,
            "seed {seed}: RMSE {rmse} m against dead reckoning {dead_reckoning} m"
        );
    }
}
