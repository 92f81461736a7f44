//! Memory of 100 FastSLAM 2.0 particles sharing one map of 10^6 landmarks,
//! before and after one step that updates 5 landmarks in every particle:
//! `cargo run --release -p diptych-fastslam --example shared_map_memory`.
//! Reads the resident set size (`VmRSS`) and its peak (`VmHWM`) from
//! `/proc/self/status` (Linux).

use diptych_core::{Observation, Sensor, SensorKind, Step};
use diptych_fastslam::{FastSlam, FastSlamConfig, Landmark, LandmarkMap};
use diptych_geometry::Se2;
use diptych_models::{
    AnyMotionModel, AnySensorModel, Control, Gaussian, MeasurementModel, MotionModel,
    RangeBearing2, VelocityControl, VelocityModel,
};
use nalgebra::{Matrix2, Vector2};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// `(VmRSS, VmHWM)` in MiB, if the kernel reports them.
fn memory_mib() -> Option<(f64, f64)> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let field = |name: &str| -> Option<f64> {
        let line = status.lines().find(|l| l.starts_with(name))?;
        let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
        Some(kib / 1024.0)
    };
    Some((field("VmRSS:")?, field("VmHWM:")?))
}

fn report(label: &str) -> f64 {
    match memory_mib() {
        Some((rss, hwm)) => {
            println!("{label}: VmRSS {rss:.1} MiB, VmHWM {hwm:.1} MiB");
            rss
        }
        None => {
            println!("{label}: /proc/self/status unavailable");
            0.0
        }
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let count = 1_000_000;
    let config = FastSlamConfig {
        particles: 100,
        ..FastSlamConfig::default()
    };
    let base = report("start");
    // One landmark per 16 m^2, uniform in a square centred on the origin.
    let side = (count as f64).sqrt() * 4.0;
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut map = LandmarkMap::new(config.cell_size());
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
    let one_map = report("one map of 10^6 landmarks") - base;
    let sensor = Sensor {
        kind: SensorKind::RangeBearing,
        covariance: Matrix2::new(0.01, 0.0, 0.0, 3e-4),
        min_range: 0.5,
        max_range: 12.0,
        half_fov: std::f64::consts::PI,
        reliable_range: None,
        detection_probability: None,
    };
    let measurement = AnySensorModel::RangeBearing(RangeBearing2::new(Gaussian::from_covariance(
        sensor.covariance,
    )?));
    let motion = AnyMotionModel::Velocity(VelocityModel::new([
        0.01, 0.001, 0.001, 0.01, 0.0005, 0.0005,
    ])?);
    let start = Se2::new(0.0, 0.0, 0.0);
    let mut filter = FastSlam::with_models(config, motion, measurement, sensor, start)?;
    filter.set_shared_map(&map);
    let shared = report("100 particles sharing it") - base;
    let control = Control::Velocity(VelocityControl {
        v: 1.0,
        omega: 0.1,
        dt: 0.5,
    });
    let pose = motion.predict(&start, &control);
    let mut seen = map.within(&pose.translation, 8.0);
    seen.truncate(5);
    let observations = seen
        .iter()
        .filter_map(|&id| {
            Some(Observation {
                z: measurement.predict(&pose, &map.get(id)?.mean),
                landmark: None,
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
    filter.process(&step)?;
    let stepped = report("after one step (5 observations per particle)") - base;
    println!(
        "one map {one_map:.1} MiB; shared by 100 particles {shared:.1} MiB ({:.2}x); \
         after the step {stepped:.1} MiB ({:.2}x)",
        shared / one_map,
        stepped / one_map
    );
    Ok(())
}
