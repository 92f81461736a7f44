//! Small synthetic pose graphs with known ground truth.
#![allow(dead_code)]

use diptych_core::{Factor, FactorKind, PoseGraph, Value, VarId};
use diptych_geometry::{LieGroup, Se2, Se3, So3};
use nalgebra::{Matrix3, Matrix6, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// A graph of `n` poses: a chain plus `loops` random loop closures, with
/// ground-truth poses on a random walk, measurements with Gaussian noise of
/// standard deviations `sigma_t` (metres) and `sigma_r` (radians), the
/// information matrix the matching diagonal one, and the ground truth as
/// the initial values.
pub fn random_graph(
    d: usize,
    n: usize,
    loops: usize,
    sigma_t: f64,
    sigma_r: f64,
    seed: u64,
) -> PoseGraph {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let nt = Normal::new(0.0, sigma_t).unwrap();
    let nr = Normal::new(0.0, sigma_r).unwrap();
    let mut edges: Vec<(usize, usize)> = (1..n).map(|k| (k - 1, k)).collect();
    while edges.len() < n - 1 + loops {
        let i = rng.random_range(0..n);
        let j = rng.random_range(0..n);
        if i != j && !edges.contains(&(i, j)) && !edges.contains(&(j, i)) {
            edges.push((i, j));
        }
    }
    let mut graph = PoseGraph::default();
    if d == 2 {
        let mut poses = vec![Se2::new(0.0, 0.0, 0.0)];
        for _ in 1..n {
            let step = Se2::new(
                1.0,
                rng.random_range(-0.5..0.5),
                rng.random_range(-1.0..1.0),
            );
            poses.push(poses.last().unwrap().compose(&step));
        }
        for (k, p) in poses.iter().enumerate() {
            graph.values.insert(VarId::Pose(k as u64), Value::Pose2(*p));
        }
        let information = Matrix3::from_diagonal(&Vector3::new(
            1.0 / sigma_t.powi(2),
            1.0 / sigma_t.powi(2),
            1.0 / sigma_r.powi(2),
        ));
        for (i, j) in edges {
            let truth = poses[i].inverse().compose(&poses[j]);
            let noise = Se2::new(
                nt.sample(&mut rng),
                nt.sample(&mut rng),
                nr.sample(&mut rng),
            );
            graph.factors.push(Factor {
                kind: FactorKind::Between2 {
                    from: VarId::Pose(i as u64),
                    to: VarId::Pose(j as u64),
                    z: truth.compose(&noise),
                    information,
                },
                line: None,
            });
        }
    } else {
        let mut poses = vec![Se3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)];
        for _ in 1..n {
            let step = Se3::new(
                1.0,
                rng.random_range(-0.5..0.5),
                rng.random_range(-0.5..0.5),
                rng.random_range(-0.5..0.5),
                rng.random_range(-0.5..0.5),
                rng.random_range(-1.0..1.0),
            );
            poses.push(poses.last().unwrap().compose(&step));
        }
        for (k, p) in poses.iter().enumerate() {
            graph.values.insert(VarId::Pose(k as u64), Value::Pose3(*p));
        }
        let mut information = Matrix6::zeros();
        for k in 0..3 {
            information[(k, k)] = 1.0 / sigma_r.powi(2);
            information[(k + 3, k + 3)] = 1.0 / sigma_t.powi(2);
        }
        for (i, j) in edges {
            let truth = poses[i].inverse().compose(&poses[j]);
            let w = Vector3::from_fn(|_, _| nr.sample(&mut rng));
            let t = Vector3::from_fn(|_, _| nt.sample(&mut rng));
            let noise = Se3::from_parts(So3::from_scaled_axis(&w), t);
            graph.factors.push(Factor {
                kind: FactorKind::Between3 {
                    from: VarId::Pose(i as u64),
                    to: VarId::Pose(j as u64),
                    z: truth.compose(&noise),
                    information,
                },
                line: None,
            });
        }
    }
    graph
}

/// `n` planar poses on a circle of radius 5 (heading along the tangent),
/// each linked to the next (and the last to the first) by a measurement with
/// small seeded noise. Initial values: the ground truth with an extra
/// heading of `2 pi winding k / n` on pose `k`, a twisted start.
pub fn twisted_ring(n: usize, winding: f64, seed: u64) -> PoseGraph {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let noise = Normal::new(0.0, 0.01).unwrap();
    let tau = std::f64::consts::TAU;
    let truth: Vec<Se2> = (0..n)
        .map(|k| {
            let a = tau * k as f64 / n as f64;
            Se2::new(5.0 * a.cos(), 5.0 * a.sin(), a + tau / 4.0)
        })
        .collect();
    let mut graph = PoseGraph::default();
    for (k, p) in truth.iter().enumerate() {
        let twisted = Se2::new(
            p.x(),
            p.y(),
            p.theta() + winding * tau * k as f64 / n as f64,
        );
        graph
            .values
            .insert(VarId::Pose(k as u64), Value::Pose2(twisted));
    }
    let information = Matrix3::from_diagonal(&Vector3::new(1e4, 1e4, 1e4));
    for k in 0..n {
        let (i, j) = (k, (k + 1) % n);
        let z = truth[i].inverse().compose(&truth[j]).compose(&Se2::new(
            noise.sample(&mut rng),
            noise.sample(&mut rng),
            noise.sample(&mut rng),
        ));
        graph.factors.push(Factor {
            kind: FactorKind::Between2 {
                from: VarId::Pose(i as u64),
                to: VarId::Pose(j as u64),
                z,
                information,
            },
            line: None,
        });
    }
    graph
}
