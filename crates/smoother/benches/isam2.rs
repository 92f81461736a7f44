//! Full iSAM2 replays of M3500, the parking garage and Victoria Park, pose
//! by pose in id order with default parameters (Cholesky cliques), and of
//! M3500 and the garage with QR cliques. Victoria Park (6969 poses, 151
//! landmarks) takes seconds per replay, so every group keeps criterion's
//! minimum of 10 samples, and Victoria Park's has a short warm-up.

use criterion::{Criterion, criterion_group, criterion_main};
use diptych_smoother::isam2::{Factorization, Isam2Params, replay_graph};
use std::hint::black_box;
use std::time::Duration;

/// Benchmarks the replays of `datasets` with `params` in one group of 10
/// samples, with `warm_up` and `measure` (long enough for 10 replays) times.
fn bench_replay(
    c: &mut Criterion,
    group_name: &str,
    params: &Isam2Params,
    datasets: &[&str],
    warm_up: Duration,
    measure: Duration,
) {
    let mut group = c.benchmark_group(group_name);
    group.sample_size(10);
    group.warm_up_time(warm_up);
    group.measurement_time(measure);
    for &name in datasets {
        let graph = diptych_datasets::embedded::read(name)
            .unwrap_or_else(|e| panic!("embedded {name}: {e}"))
            .0;
        group.bench_function(name, |b| {
            b.iter(|| {
                let report = replay_graph(black_box(&graph), params, &mut |_| {})
                    .unwrap_or_else(|e| panic!("replay of {name}: {e}"));
                black_box(report.final_cost)
            })
        });
    }
    group.finish();
}

fn replay(c: &mut Criterion) {
    let cholesky = Isam2Params::default();
    let qr = Isam2Params {
        factorization: Factorization::Qr,
        ..cholesky
    };
    bench_replay(
        c,
        "isam2_replay",
        &cholesky,
        &["m3500", "garage"],
        Duration::from_secs(3),
        Duration::from_secs(15),
    );
    bench_replay(
        c,
        "isam2_replay_qr",
        &qr,
        &["m3500", "garage"],
        Duration::from_secs(3),
        Duration::from_secs(40),
    );
    bench_replay(
        c,
        "isam2_replay_long",
        &cholesky,
        &["victoria-park"],
        Duration::from_secs(1),
        Duration::from_secs(30),
    );
}

criterion_group!(benches, replay);
criterion_main!(benches);
