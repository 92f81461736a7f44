//! FastSLAM as a library: a simulated stream with ground truth, FastSLAM 2.0
//! with maximum-likelihood association and negative evidence stepped by hand, the best particle's
//! estimate and the posterior's spread, scored with the evaluator's metrics.
//!
//! `cargo run --release --example fastslam_library`

use diptych::datasets::simulator::{SimConfig, simulate};
use diptych::prelude::*;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let stream = simulate(&SimConfig {
        seed: 7,
        ..SimConfig::default()
    })?;
    let config = FastSlamConfig {
        version: FastSlamVersion::V2,
        particles: 50,
        association: Association::maximum_likelihood(),
        // Landmarks in view that are not seen lose log odds and clutter's
        // one-off landmarks are dropped (Montemerlo's negative evidence).
        negative_evidence: true,
        seed: 7,
        ..FastSlamConfig::default()
    };
    let mut filter = FastSlam::from_stream(config, &stream)?;
    for step in &stream.steps {
        filter.step(step)?;
    }
    let estimate = filter.estimate();
    let (mean, covariance) = filter.mean_pose_and_covariance();
    println!(
        "{} steps, {} landmarks in the best particle's map, {} particles",
        stream.steps.len(),
        estimate.landmarks.len(),
        filter.particles().len()
    );
    println!(
        "final pose mean ({:.2}, {:.2}) m, standard deviations ({:.3}, {:.3}) m",
        mean.translation.x,
        mean.translation.y,
        covariance[(0, 0)].sqrt(),
        covariance[(1, 1)].sqrt()
    );
    let score = score_online(&stream, &filter, &ScoreSettings::default())?;
    if let Some(ate) = score.ate {
        println!("ATE RMSE {:.3} m", ate.rmse);
    }
    if let Some(map) = score.map {
        println!(
            "map: {} matched, {} spurious, {} missed, RMSE {:?} m",
            map.matched, map.spurious, map.missed, map.rmse
        );
    }
    if let Some(accuracy) = score.association_accuracy {
        println!("association accuracy {accuracy:.3}");
    }
    Ok(())
}
