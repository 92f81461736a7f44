//! Adding your own variable type to the smoother: a compass whose readings
//! carry an unknown constant heading offset, estimated jointly with the
//! poses of a robot driving a square.
//!
//! Run with `cargo run --release --example custom_variable`.

use diptych::geometry::{LieGroup, Se2, So2};
use diptych::models::{Gaussian, wrap_angle};
use diptych::smoother::factors::{Between, PosePrior};
use diptych::smoother::{
    BinaryFactor, Key, Problem, SolverOptions, UnaryFactor, Values, X, marginal_covariances,
    optimize,
};

#[path = "shared/compass.rs"]
mod compass;

use compass::{BiasedCompass, HeadingOffset, error};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let true_offset = 0.15;
    let offset_key = Key::new('c', 0);
    // Four sides of five one-metre steps, turning left at each corner.
    let steps: Vec<Se2> = (0..20)
        .map(|k| {
            let turn = if k % 5 == 4 {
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

    // Odometry with small errors, chained into the initial guess; the
    // offset starts at zero.
    let odometry: Vec<Se2> = steps
        .iter()
        .enumerate()
        .map(|(k, s)| s.retract(&[error(k, 0.02), error(k + 7, 0.02), error(k + 3, 0.01)].into()))
        .collect();
    let mut values = Values::new();
    let mut guess = Se2::identity();
    values.insert(X(0), guess)?;
    for (k, z) in odometry.iter().enumerate() {
        guess = guess.compose(z);
        values.insert(X(k as u64 + 1), guess)?;
    }
    values.insert(offset_key, HeadingOffset(So2::from_angle(0.0)))?;

    let mut problem = Problem::new(values);
    problem.add_factor(Box::new(UnaryFactor::new(
        X(0),
        PosePrior::new(Se2::identity()),
        Gaussian::from_sigmas([1e-3; 3])?,
    )))?;
    let odometry_noise = Gaussian::from_sigmas([0.02, 0.02, 0.01])?;
    for (k, z) in odometry.iter().enumerate() {
        problem.add_factor(Box::new(BinaryFactor::new(
            X(k as u64),
            X(k as u64 + 1),
            Between::new(*z),
            odometry_noise,
        )))?;
    }
    // The compass factors name the offset by its key, as any other variable.
    let compass_noise = Gaussian::from_sigmas([0.02])?;
    for (k, pose) in truth.iter().enumerate() {
        let z = wrap_angle(pose.theta() + true_offset + error(k + 11, 0.02));
        problem.add_factor(Box::new(BinaryFactor::new(
            X(k as u64),
            offset_key,
            BiasedCompass { z },
            compass_noise,
        )))?;
    }

    let report = optimize(&mut problem, &SolverOptions::default())?;
    println!(
        "cost {:.3e} -> {:.3e} in {} iterations",
        report.initial_cost, report.final_cost, report.iterations
    );
    let offset = problem
        .values()
        .get::<HeadingOffset, 1>(offset_key)
        .ok_or("the offset is missing")?;
    let covariance = marginal_covariances(&problem, &[offset_key])?;
    println!(
        "compass offset {offset_key}: {:.4} rad +- {:.4} (true {true_offset:.4})",
        offset.0.angle(),
        covariance[&offset_key][(0, 0)].sqrt()
    );
    for k in [5u64, 10, 15, 20] {
        if let Some(p) = problem.values().get::<Se2, 3>(X(k)) {
            let t = truth[k as usize];
            println!(
                "x{k}: ({:.3}, {:.3}, {:.3}), true ({:.3}, {:.3}, {:.3})",
                p.x(),
                p.y(),
                p.theta(),
                t.x(),
                t.y(),
                t.theta()
            );
        }
    }
    Ok(())
}
