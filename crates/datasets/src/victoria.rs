//! Reader of the raw Victoria Park dataset (ACFR, Guivant and Nebot, 1999):
//! a car driving about 4 km through a park with trees as landmarks, seen by
//! a SICK laser; odometry is a rear-left wheel encoder and the steering
//! angle, sampled at 40 Hz; GPS fixes score the result.
//!
//! Files (one shared clock, seconds): `controls.csv` (`t_s,speed_mps,steering_rad`),
//! `scans.csv` (`scan,t_s,n_detections`), `observations.csv`
//! (`scan,t_s,range_m,bearing_rad,diameter_m`) and `gps.csv` (`t_s,x_m,y_m`).
//!
//! The stream:
//! - one [`Step`] per laser scan, scans without a detection included (their
//!   silence is evidence too);
//! - the controls of a step are the 40 Hz samples between the previous scan
//!   and this one, each [`Control::Ackermann`] held from its own time to the
//!   next sample's, cut at the scan times so the motion integrates exactly to
//!   each scan time;
//! - pose 0 is the laser pose at the first GPS fix with heading 35.5 deg (the
//!   value the published FastSLAM setups use), at the earlier of the first
//!   control time and the first scan time; before the first control the car
//!   is at rest (its first samples have zero speed); its covariance is
//!   `diag(0.1 m, 0.1 m, 1 deg)^2`, a gauge anchor rather than a claim about
//!   the GPS;
//! - observations are `[range, bearing]` of the tree centre with the bearing
//!   turned into the vehicle frame (`bearing_rad - pi/2`, x forward,
//!   counter-clockwise positive), with unknown association (`landmark: None`);
//! - the pose is that of the laser (the state of the Guivant-Nebot model);
//! - ground truth holds the GPS fixes as `positions` only (`poses` all
//!   `None`, `associations` empty because unknown).

use crate::error::{DatasetError, ParseError};
use crate::stream_parse::{PiecewiseCursor, check_time_order, csv_records, file_in};
use diptych_core::stream::{GroundTruth, Observation, Sensor, SensorKind, Step, Stream};
use diptych_geometry::Se2;
use diptych_models::{
    AckermannControl, AckermannGeometry, AckermannModel, AnyMotionModel, Control, wrap_angle,
};
use nalgebra::{Matrix2, Matrix3, Vector2};
use std::f64::consts::FRAC_PI_2;
use std::path::Path;

/// Wheelbase L (rear axle to front axle), m.
pub const WHEELBASE: f64 = 2.83;
/// Lateral offset H of the rear-left encoder wheel from the centre line, m.
pub const ENCODER_OFFSET: f64 = 0.76;
/// Laser offset `a` ahead of the rear axle, m (0.95 m ahead of the front axle).
pub const LASER_FORWARD: f64 = 3.78;
/// Laser offset `b` to the left of the centre line, m.
pub const LASER_LEFT: f64 = 0.50;
/// Initial heading, rad (35.5 deg).
pub const INITIAL_HEADING: f64 = 35.5 * std::f64::consts::PI / 180.0;
/// Speed noise standard deviation, m/s: encoder slip and quantisation on
/// grass and gravel, as in common FastSLAM setups on this dataset.
pub const SIGMA_SPEED: f64 = 0.5;
/// Steering noise standard deviation, rad (3 deg).
pub const SIGMA_STEERING: f64 = 3.0 * std::f64::consts::PI / 180.0;
/// Range noise standard deviation, m. The detector estimates the trunk
/// centre from a 0.5 deg scan of a trunk up to 1.5 m wide; 1 m covers the
/// centre error of wide trunks.
pub const SIGMA_RANGE: f64 = 1.0;
/// Bearing noise standard deviation, rad (3 deg): several beam widths, for
/// trunk extent and scan timing while the car turns.
pub const SIGMA_BEARING: f64 = 3.0 * std::f64::consts::PI / 180.0;
/// Largest detection range of the tree detector, m.
pub const MAX_RANGE: f64 = 75.0;

/// The four CSV texts of the dataset.
#[derive(Clone, Copy, Debug)]
pub struct VictoriaParkText<'a> {
    /// `controls.csv`.
    pub controls: &'a str,
    /// `scans.csv`.
    pub scans: &'a str,
    /// `observations.csv`.
    pub observations: &'a str,
    /// `gps.csv`.
    pub gps: &'a str,
}

/// The Ackermann motion of the Victoria Park car, with the noise defaults
/// documented on [`SIGMA_SPEED`] and [`SIGMA_STEERING`].
pub fn victoria_park_motion() -> AnyMotionModel {
    let geometry = AckermannGeometry {
        wheelbase: WHEELBASE,
        encoder_offset: ENCODER_OFFSET,
        laser_forward: LASER_FORWARD,
        laser_left: LASER_LEFT,
    };
    AnyMotionModel::Ackermann(
        AckermannModel::new(geometry, SIGMA_SPEED, SIGMA_STEERING)
            .expect("the Victoria Park constants are valid"),
    )
}

/// The tree detector: range-bearing, 0 to 75 m, the front half plane.
pub fn victoria_park_sensor() -> Sensor {
    Sensor {
        kind: SensorKind::RangeBearing,
        covariance: Matrix2::new(
            SIGMA_RANGE * SIGMA_RANGE,
            0.0,
            0.0,
            SIGMA_BEARING * SIGMA_BEARING,
        ),
        min_range: 0.0,
        max_range: MAX_RANGE,
        half_fov: FRAC_PI_2,
        reliable_range: None,
        detection_probability: None,
    }
}

/// Reads the dataset from a directory holding the four CSV files.
pub fn read_victoria_park_dir(dir: &Path) -> Result<Stream, DatasetError> {
    let read = |name: &str| {
        let file = file_in(dir, name);
        std::fs::read_to_string(&file).map_err(|source| DatasetError::Io { file, source })
    };
    let controls = read("controls.csv")?;
    let scans = read("scans.csv")?;
    let observations = read("observations.csv")?;
    let gps = read("gps.csv")?;
    let text = VictoriaParkText {
        controls: &controls,
        scans: &scans,
        observations: &observations,
        gps: &gps,
    };
    parse_victoria_park(&text, dir)
}

/// Reads the dataset from its four texts; errors name `label/<file>.csv`.
pub fn parse_victoria_park(
    text: &VictoriaParkText<'_>,
    label: &Path,
) -> Result<Stream, DatasetError> {
    let controls_file = file_in(label, "controls.csv");
    let scans_file = file_in(label, "scans.csv");
    let observations_file = file_in(label, "observations.csv");
    let gps_file = file_in(label, "gps.csv");
    let controls = parse_controls(&controls_file, text.controls)?;
    let scans = parse_scans(&scans_file, text.scans)?;
    let observations = parse_observations(&observations_file, text.observations, &scans)?;
    let gps = parse_gps(&gps_file, text.gps)?;
    let (Some(first_control), Some(first_scan), Some(first_fix)) =
        (controls.first(), scans.first(), gps.first())
    else {
        let file = [
            (&controls_file, controls.is_empty()),
            (&scans_file, scans.is_empty()),
        ]
        .into_iter()
        .find_map(|(f, empty)| empty.then_some(f))
        .unwrap_or(&gps_file);
        return Err(DatasetError::Empty { file: file.clone() });
    };
    let initial_time = first_control.time.min(first_scan.time);
    let steps = build_steps(&controls, &scans, observations, initial_time);
    let truth = GroundTruth {
        poses: vec![None; steps.len() + 1],
        landmarks: Default::default(),
        positions: gps.clone(),
        associations: Vec::new(),
    };
    Ok(Stream {
        name: "victoria-park-raw".to_string(),
        initial_pose: Se2::new(first_fix.1.x, first_fix.1.y, INITIAL_HEADING),
        initial_covariance: Matrix3::from_diagonal(&nalgebra::Vector3::new(
            0.01,
            0.01,
            (1.0_f64.to_radians()).powi(2),
        )),
        initial_time,
        motion: victoria_park_motion(),
        sensor: Some(victoria_park_sensor()),
        steps,
        truth: Some(truth),
    })
}

/// One 40 Hz odometry sample.
struct ControlSample {
    time: f64,
    speed: f64,
    steering: f64,
}

/// One laser scan.
struct Scan {
    id: u64,
    time: f64,
}

fn parse_controls(file: &Path, text: &str) -> Result<Vec<ControlSample>, ParseError> {
    let mut out: Vec<ControlSample> = Vec::new();
    for r in csv_records(file, text, "t_s,speed_mps,steering_rad")? {
        r.expect_fields(3, "3 columns t_s,speed_mps,steering_rad")?;
        let time = r.f64(0, "a time in seconds")?;
        check_time_order(&r, 0, out.last().map(|c| c.time), time, true)?;
        out.push(ControlSample {
            time,
            speed: r.f64(1, "a speed in m/s")?,
            steering: r.f64(2, "a steering angle in rad")?,
        });
    }
    Ok(out)
}

/// Scans with their declared detection counts and the line they were on.
struct ScanTable {
    scans: Vec<Scan>,
    declared: Vec<(u64, usize)>,
}

impl std::ops::Deref for ScanTable {
    type Target = [Scan];
    fn deref(&self) -> &[Scan] {
        &self.scans
    }
}

fn parse_scans(file: &Path, text: &str) -> Result<ScanTable, ParseError> {
    let mut scans: Vec<Scan> = Vec::new();
    let mut declared = Vec::new();
    for r in csv_records(file, text, "scan,t_s,n_detections")? {
        r.expect_fields(3, "3 columns scan,t_s,n_detections")?;
        let id = r.u64(0, "a scan number")?;
        if let Some(prev) = scans.last().filter(|s| id <= s.id) {
            return Err(r.error_at(
                0,
                &format!("a scan number above {}", prev.id),
                &id.to_string(),
            ));
        }
        let time = r.f64(1, "a time in seconds")?;
        check_time_order(&r, 1, scans.last().map(|s| s.time), time, true)?;
        declared.push((r.u64(2, "a detection count")?, r.line()));
        scans.push(Scan { id, time });
    }
    Ok(ScanTable { scans, declared })
}

/// Observations grouped by scan index (position in the scan table).
fn parse_observations(
    file: &Path,
    text: &str,
    scans: &ScanTable,
) -> Result<Vec<Vec<Observation>>, DatasetError> {
    let mut grouped: Vec<Vec<Observation>> = vec![Vec::new(); scans.len()];
    let mut current = 0usize;
    for r in csv_records(file, text, "scan,t_s,range_m,bearing_rad,diameter_m")? {
        r.expect_fields(5, "5 columns scan,t_s,range_m,bearing_rad,diameter_m")?;
        let id = r.u64(0, "a scan number")?;
        while current < scans.len() && scans[current].id < id {
            current += 1;
        }
        if scans.get(current).is_none_or(|s| s.id != id) {
            return Err(r
                .error_at(
                    0,
                    "a scan number of scans.csv, in non-decreasing order",
                    &id.to_string(),
                )
                .into());
        }
        let time = r.f64(1, "a time in seconds")?;
        if time != scans[current].time {
            return Err(r
                .error_at(
                    1,
                    &format!("the scan's time {}", scans[current].time),
                    &time.to_string(),
                )
                .into());
        }
        let range = r.f64(2, "a range in m")?;
        if range <= 0.0 {
            return Err(r.error_at(2, "a positive range", &range.to_string()).into());
        }
        let bearing = r.f64(3, "a bearing in rad")?;
        r.f64(4, "a diameter in m")?;
        grouped[current].push(Observation {
            z: Vector2::new(range, wrap_angle(bearing - FRAC_PI_2)),
            landmark: None,
        });
    }
    check_detection_counts(&scans.declared, &grouped, file.with_file_name("scans.csv"))?;
    Ok(grouped)
}

/// Every scan's `n_detections` must equal its rows in `observations.csv`.
fn check_detection_counts(
    declared: &[(u64, usize)],
    grouped: &[Vec<Observation>],
    scans_file: std::path::PathBuf,
) -> Result<(), ParseError> {
    for (&(count, line), obs) in declared.iter().zip(grouped) {
        if count != obs.len() as u64 {
            return Err(ParseError {
                file: scans_file,
                line,
                column: 1,
                expected: format!("n_detections = {} (rows of observations.csv)", obs.len()),
                found: count.to_string(),
            });
        }
    }
    Ok(())
}

fn parse_gps(file: &Path, text: &str) -> Result<Vec<(f64, Vector2<f64>)>, ParseError> {
    let mut out: Vec<(f64, Vector2<f64>)> = Vec::new();
    for r in csv_records(file, text, "t_s,x_m,y_m")? {
        r.expect_fields(3, "3 columns t_s,x_m,y_m")?;
        let time = r.f64(0, "a time in seconds")?;
        check_time_order(&r, 0, out.last().map(|f| f.0), time, true)?;
        out.push((time, Vector2::new(r.f64(1, "x in m")?, r.f64(2, "y in m")?)));
    }
    Ok(out)
}

fn build_steps(
    controls: &[ControlSample],
    scans: &[Scan],
    observations: Vec<Vec<Observation>>,
    initial_time: f64,
) -> Vec<Step> {
    let times: Vec<f64> = controls.iter().map(|c| c.time).collect();
    let mut cursor = PiecewiseCursor::new(&times);
    let mut previous = initial_time;
    scans
        .iter()
        .zip(observations)
        .map(|(scan, observations)| {
            let controls = cursor
                .pieces(previous, scan.time)
                .into_iter()
                .map(|(k, dt)| {
                    Control::Ackermann(AckermannControl {
                        speed: controls[k].speed,
                        steering: controls[k].steering,
                        dt,
                    })
                })
                .collect();
            previous = scan.time;
            // One step per laser scan, with or without a tree: a look.
            Step {
                time: scan.time,
                controls,
                observations,
                looked: true,
                scan: None,
            }
        })
        .collect()
}
