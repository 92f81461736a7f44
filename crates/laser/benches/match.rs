//! The per-scan work of grid FastSLAM and the laser pose graph on a mapped
//! synthetic office (10 m x 8 m, 5 cm cells, a 360-beam scan): matching a
//! scan against a particle's grid (window snapshot, distance transform,
//! tables, branch-and-bound search, refinement; freshly allocated or in
//! reused buffers), the search alone on a
//! prepared map, and integrating a scan into a grid shared with a clone.

#[path = "../tests/common/mod.rs"]
mod common;

use common::{Room, laser};
use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use diptych_geometry::{LieGroup, Se2};
use diptych_laser::{
    InverseSensorModel, LookupMap, MatchConfig, OccupancyGrid, match_scan_to_lookup,
    match_scan_to_map,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

fn setup() -> (OccupancyGrid, diptych_core::LaserScan, Se2) {
    let room = Room::office();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut grid = OccupancyGrid::new(0.05).unwrap();
    for k in 0..16 {
        let t = k as f64 / 16.0 * std::f64::consts::TAU;
        let pose = Se2::new(-1.0 + 2.5 * t.cos(), 0.3 + 2.2 * t.sin(), 2.0 * t);
        let scan = room.scan(&pose, &laser(), 0.01, &mut rng);
        InverseSensorModel::default()
            .integrate(&mut grid, &scan, &pose)
            .unwrap();
    }
    let truth = Se2::new(-1.2, 0.4, 0.7);
    let scan = room.scan(&truth, &laser(), 0.03, &mut rng);
    let initial = truth.compose(&Se2::new(0.12, -0.08, 0.06));
    (grid, scan, initial)
}

fn bench_match(c: &mut Criterion) {
    let (grid, scan, initial) = setup();
    let config = MatchConfig::default();
    let strided = MatchConfig {
        field: diptych_laser::LikelihoodField {
            beam_stride: 2,
            ..config.field
        },
        ..config
    };
    c.bench_function("match_scan_to_map/360_beams", |b| {
        b.iter(|| match_scan_to_map(black_box(&grid), &scan, &initial, &config).unwrap())
    });
    c.bench_function("match_scan_to_map/180_beams", |b| {
        b.iter(|| match_scan_to_map(black_box(&grid), &scan, &initial, &strided).unwrap())
    });
    let mut reused = diptych_laser::prepare_for_scan(&grid, &scan, &initial, &config).unwrap();
    c.bench_function("match_scan_to_map/360_beams_reused_buffers", |b| {
        b.iter(|| {
            diptych_laser::prepare_for_scan_into(
                &mut reused,
                black_box(&grid),
                &scan,
                &initial,
                &config,
            )
            .unwrap();
            match_scan_to_lookup(&reused, &scan, &initial, &config).unwrap()
        })
    });
    let bounds = grid.known_box().unwrap().grown(24);
    c.bench_function("lookup_build/office", |b| {
        b.iter(|| LookupMap::build(black_box(&grid), bounds, &config.field, 12.0, 5))
    });
    let map = LookupMap::build(&grid, bounds, &config.field, 12.0, 5);
    c.bench_function("match_scan_to_lookup/360_beams", |b| {
        b.iter(|| match_scan_to_lookup(black_box(&map), &scan, &initial, &config).unwrap())
    });
    let model = InverseSensorModel::default();
    c.bench_function("integrate/shared_clone", |b| {
        b.iter_batched(
            || grid.clone(),
            |mut g| {
                model.integrate(&mut g, &scan, &initial).unwrap();
                g
            },
            BatchSize::SmallInput,
        )
    });
}

criterion_group!(benches, bench_match);
criterion_main!(benches);
