//! Adding your own factor to the smoother: a compass that measures the
//! heading of a planar pose, on top of a small odometry chain.
//!
//! Run with `cargo run --example custom_factor`.

use diptych::geometry::Se2;
use diptych::models::{Gaussian, wrap_angle};
use diptych::smoother::factors::{Between, PosePrior};
use diptych::smoother::{
    BinaryFactor, Problem, SolverOptions, UnaryFactor, UnaryResidual, Values, X, optimize,
};
use nalgebra::{Matrix1x3, Vector1};

/// A compass reading `heading` (radians): residual `wrap(theta - heading)`.
/// With the right perturbation `x * Exp([dx, dy, dtheta])` the heading moves
/// by `dtheta`, so the Jacobian is `[0, 0, 1]`.
#[derive(Debug, Clone, Copy)]
struct Compass {
    heading: f64,
}

impl UnaryResidual<3, 1> for Compass {
    type Var = Se2;
    fn evaluate(&self, x: &Se2) -> (Vector1<f64>, Matrix1x3<f64>) {
        (
            Vector1::new(wrap_angle(x.theta() - self.heading)),
            Matrix1x3::new(0.0, 0.0, 1.0),
        )
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // Five poses one metre apart along x, with a drifting initial guess.
    let mut values = Values::new();
    for i in 0..5u64 {
        values.insert(
            X(i),
            Se2::new(i as f64 * 1.1, 0.2 * i as f64, 0.1 * i as f64),
        )?;
    }
    let mut problem = Problem::new(values);
    let odometry_noise = Gaussian::from_sigmas([0.05, 0.05, 0.02])?;
    problem.add_factor(Box::new(UnaryFactor::new(
        X(0),
        PosePrior::new(Se2::new(0.0, 0.0, 0.0)),
        Gaussian::from_sigmas([1e-3; 3])?,
    )))?;
    for i in 0..4u64 {
        let step = Between::new(Se2::new(1.0, 0.0, 0.0));
        problem.add_factor(Box::new(BinaryFactor::new(
            X(i),
            X(i + 1),
            step,
            odometry_noise,
        )))?;
    }
    // The user's factor goes into the same graph.
    let compass_noise = Gaussian::from_sigmas([0.01])?;
    problem.add_factor(Box::new(UnaryFactor::new(
        X(4),
        Compass { heading: 0.0 },
        compass_noise,
    )))?;

    let report = optimize(&mut problem, &SolverOptions::default())?;
    println!(
        "cost {:.3e} -> {:.3e} in {} iterations",
        report.initial_cost, report.final_cost, report.iterations
    );
    for i in 0..5u64 {
        if let Some(p) = problem.values().get::<Se2, 3>(X(i)) {
            println!("x{i}: ({:.4}, {:.4}, {:.4})", p.x(), p.y(), p.theta());
        }
    }
    Ok(())
}
