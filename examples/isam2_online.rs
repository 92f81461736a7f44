//! iSAM2 fed step by step: a robot drives a square loop twice, with
//! odometry, range-bearing readings of four landmarks, and a compass whose
//! readings carry an unknown constant heading offset, a variable of the
//! user's own type estimated online with the poses and landmarks.
//!
//! Each step adds the new pose (guessed from the previous estimate and the
//! odometry), any landmark seen for the first time (placed by its first
//! reading), and the step's factors, in one `Isam2::update`.
//!
//! Run with `cargo run --release --example isam2_online`.

use diptych::geometry::{LieGroup, Se2, So2};
use diptych::models::{Gaussian, wrap_angle};
use diptych::smoother::factors::RangeBearing2Residual;
use diptych::smoother::prelude::*;
use nalgebra::Vector2;

#[path = "shared/compass.rs"]
mod compass;

use compass::{BiasedCompass, HeadingOffset, error};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let true_offset = 0.15;
    let offset = Key::new('c', 0);
    let landmarks = [
        Vector2::new(2.0, -1.5),
        Vector2::new(5.5, 2.0),
        Vector2::new(2.5, 5.5),
        Vector2::new(-1.5, 2.5),
    ];
    // Two laps of a 4 m square, one metre per step, turning at the corners.
    let steps: Vec<Se2> = (0..32)
        .map(|k| {
            let turn = if k % 4 == 3 {
                std::f64::consts::FRAC_PI_2
            } else {
                0.0
            };
            Se2::new(1.0, 0.0, turn)
        })
        .collect();
    let mut truth = vec![Se2::identity()];
    for step in &steps {
        truth.push(truth[truth.len() - 1].compose(step));
    }

    let odometry_noise = Gaussian::from_sigmas([0.02, 0.02, 0.01])?;
    let reading_noise = Gaussian::from_sigmas([0.05, 0.01])?;
    let compass_noise = Gaussian::from_sigmas([0.02])?;
    let mut isam = Isam2::new(Isam2Params::default());
    let mut seen = [false; 4];
    for (k, pose) in truth.iter().enumerate() {
        let key = X(k as u64);
        let mut values = Values::new();
        let mut factors: Vec<Box<dyn GraphFactor>> = Vec::new();
        if k == 0 {
            values.insert(key, Se2::identity())?;
            values.insert(offset, HeadingOffset(So2::from_angle(0.0)))?;
            factors.push(Box::new(UnaryFactor::new(
                key,
                PosePrior::new(Se2::identity()),
                Gaussian::from_sigmas([1e-3; 3])?,
            )));
        } else {
            let e = [error(k, 0.02), error(k + 7, 0.02), error(k + 3, 0.01)];
            let z = steps[k - 1].retract(&e.into());
            let previous = isam
                .estimate_of::<Se2, 3>(X(k as u64 - 1))
                .ok_or("the previous pose is missing")?;
            values.insert(key, previous.compose(&z))?;
            factors.push(Box::new(BinaryFactor::new(
                X(k as u64 - 1),
                key,
                Between::new(z),
                odometry_noise,
            )));
        }
        let heading = wrap_angle(pose.theta() + true_offset + error(k + 11, 0.02));
        factors.push(Box::new(BinaryFactor::new(
            key,
            offset,
            BiasedCompass { z: heading },
            compass_noise,
        )));
        for (j, l) in landmarks.iter().enumerate() {
            let q = pose.inverse_act(l);
            if q.norm() > 4.5 {
                continue;
            }
            let range = q.norm() + error(k + 5 * j, 0.05);
            let bearing = wrap_angle(q.y.atan2(q.x) + error(k + 3 * j + 1, 0.01));
            if !seen[j] {
                seen[j] = true;
                let guess = values.get::<Se2, 3>(key).copied().ok_or("the new pose")?;
                let local = Vector2::new(bearing.cos(), bearing.sin()) * range;
                values.insert(L(j as u64), guess.act(&local))?;
            }
            factors.push(Box::new(BinaryFactor::new(
                key,
                L(j as u64),
                RangeBearing2Residual { range, bearing },
                reading_noise,
            )));
        }
        let result = isam.update(factors, &values, &[])?;
        let estimate = isam.estimate_of::<Se2, 3>(key).ok_or("the new pose")?;
        println!(
            "step {k:2}: {} factors, {} cliques rebuilt of {}, {} relinearised; x{k} = ({:.3}, {:.3}, {:.3}), true ({:.3}, {:.3}, {:.3})",
            result.new_factor_indices.len(),
            result.cliques_reeliminated,
            result.cliques,
            result.variables_relinearized,
            estimate.x(),
            estimate.y(),
            estimate.theta(),
            pose.x(),
            pose.y(),
            pose.theta(),
        );
    }

    let estimate = isam.calculate_estimate();
    let b = estimate
        .get::<HeadingOffset, 1>(offset)
        .ok_or("the offset is missing")?;
    let sigma = isam.marginal_covariance(offset)?[(0, 0)].sqrt();
    println!(
        "compass offset {offset}: {:.4} rad +- {sigma:.4} (true {true_offset:.4})",
        b.0.angle()
    );
    for (j, l) in landmarks.iter().enumerate() {
        if let Some(e) = estimate.get::<Vector2<f64>, 2>(L(j as u64)) {
            println!(
                "l{j}: ({:.3}, {:.3}), true ({:.3}, {:.3})",
                e.x, e.y, l.x, l.y
            );
        }
    }
    Ok(())
}
