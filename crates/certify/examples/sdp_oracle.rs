//! The exact SDP (clarabel) against the staircase on seeded random graphs:
//! the figures of the "Certification" section of BENCHMARKS.md.
//!
//! `cargo run --release -p diptych-certify --features sdp --example sdp_oracle`

#[path = "../tests/common/mod.rs"]
mod common;

use diptych_certify::{Problem, SdpOptions, StaircaseOptions, random_rotations, solve, solve_sdp};

fn main() {
    println!(
        "| graph | seed | d n | SDP optimum | SDP bound | SDP rank | SDP status | staircase cost | staircase bound | staircase status (rank) | (cost - SDP) / SDP | SDP s | staircase s |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    let mut cases = Vec::new();
    for seed in 1..=5 {
        cases.push(("SE2, 24 poses, moderate noise", 2, 24, 24, 0.1, 0.05, seed));
    }
    for seed in 1..=5 {
        cases.push(("SE3, 14 poses, moderate noise", 3, 14, 14, 0.1, 0.05, seed));
    }
    for seed in 100..=103 {
        cases.push(("SE2, 20 poses, high noise", 2, 20, 20, 1.0, 1.5, seed));
    }
    for (name, d, n, loops, sigma_t, sigma_r, seed) in cases {
        let graph = common::random_graph(d, n, loops, sigma_t, sigma_r, seed);
        let problem = Problem::from_graph(&graph).expect("a valid graph");
        let sdp = solve_sdp(&problem, &SdpOptions::default()).expect("the SDP solves");
        let start = random_rotations(d, n, seed);
        let stair = solve(&problem, &start, &StaircaseOptions::default(), &mut |_| {})
            .expect("the staircase runs");
        let value = sdp.relaxation_value;
        let diff = (stair.cost - value) / value;
        println!(
            "| {name} | {seed} | {} | {value:.9} | {:.9} | {} | {:?} | {:.9} | {:.9} | {:?} ({}) | {diff:.1e} | {:.2} | {:.3} |",
            d * n,
            sdp.lower_bound,
            sdp.rank,
            sdp.status,
            stair.cost,
            stair.lower_bound,
            stair.status,
            stair.rank,
            sdp.optimisation_s + sdp.verification_s,
            stair.optimisation_s + stair.verification_s,
        );
    }
}
