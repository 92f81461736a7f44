//! One FastSLAM 2.0 step with 100 particles and 5 observations on a map
//! pre-filled with K landmarks (shared by all particles), for known and
//! unknown association: the cost should grow like log K.

use criterion::{BatchSize, BenchmarkId, Criterion, criterion_group, criterion_main};
use diptych_core::{Association, Observation, Rule, Sensor, SensorKind, Step};
use diptych_fastslam::{FastSlam, FastSlamConfig, Landmark, LandmarkMap};
use diptych_geometry::Se2;
use diptych_models::{
    AnyMotionModel, AnySensorModel, Control, Gaussian, MeasurementModel, RangeBearing2,
    VelocityControl, VelocityModel,
};
use nalgebra::{Matrix2, Vector2};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// One landmark per 16 m^2, uniform in a square centred on the origin.
fn landmark_field(count: usize, cell_size: f64) -> LandmarkMap {
    let side = (count as f64).sqrt() * 4.0;
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut map = LandmarkMap::new(cell_size);
    for _ in 0..count {
        let mean = Vector2::new(
            rng.random_range(-side / 2.0..side / 2.0),
            rng.random_range(-side / 2.0..side / 2.0),
        );
        map.insert_new(Landmark {
            mean,
            covariance: Matrix2::identity() * 0.01,
            log_odds: 1.0,
            observations: 3,
        });
    }
    map
}

fn bench_step(c: &mut Criterion) {
    let sensor = Sensor {
        kind: SensorKind::RangeBearing,
        covariance: Matrix2::new(0.01, 0.0, 0.0, 3e-4),
        min_range: 0.5,
        max_range: 12.0,
        half_fov: std::f64::consts::PI,
        reliable_range: None,
        detection_probability: None,
    };
    let noise = Gaussian::from_covariance(sensor.covariance).expect("valid noise");
    let measurement = AnySensorModel::RangeBearing(RangeBearing2::new(noise));
    let motion = AnyMotionModel::Velocity(
        VelocityModel::new([0.01, 0.001, 0.001, 0.01, 0.0005, 0.0005]).expect("valid alphas"),
    );
    let mut group = c.benchmark_group("fastslam2_step_100_particles_5_observations");
    group.sample_size(20);
    for exponent in [3u32, 4, 5, 6] {
        let count = 10usize.pow(exponent);
        let base = FastSlamConfig::default();
        let map = landmark_field(count, base.cell_size());
        let start = Se2::new(0.0, 0.0, 0.0);
        let control = Control::Velocity(VelocityControl {
            v: 1.0,
            omega: 0.1,
            dt: 0.5,
        });
        let pose = diptych_models::MotionModel::predict(&motion, &start, &control);
        let mut seen: Vec<u64> = map.within(&pose.translation, 8.0);
        seen.truncate(5);
        for association in [Association::known(), Association::maximum_likelihood()] {
            let observations = seen
                .iter()
                .filter_map(|&id| {
                    let landmark = map.get(id)?;
                    Some(Observation {
                        z: measurement.predict(&pose, &landmark.mean),
                        landmark: (association.rule == Rule::Known).then_some(id),
                    })
                })
                .collect();
            let step = Step {
                looked: true,
                scan: None,
                time: 0.5,
                controls: vec![control],
                observations,
            };
            let config = FastSlamConfig {
                particles: 100,
                association,
                ..base
            };
            let mut filter = FastSlam::with_models(config, motion, measurement, sensor, start)
                .expect("valid filter");
            filter.set_shared_map(&map);
            let label = format!("{:?}", association.rule);
            group.bench_with_input(BenchmarkId::new(label, count), &step, |b, step| {
                b.iter_batched(
                    || filter.clone(),
                    |mut f| {
                        f.process(step).expect("step runs");
                        f
                    },
                    BatchSize::LargeInput,
                );
            });
        }
    }
    group.finish();
}

criterion_group!(benches, bench_step);
criterion_main!(benches);
