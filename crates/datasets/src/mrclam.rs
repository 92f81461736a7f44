//! Reader of the UTIAS Multi-Robot Cooperative Localization and Mapping
//! dataset (MRCLAM; Leung, Halpern, Barfoot and Liu, IJRR 2011), one robot
//! at a time: wheeled robots in a 15 x 8 m room with 15 barcode landmarks,
//! Vicon ground truth for robots and landmarks.
//!
//! Files (whitespace separated, `#` comments, Unix-epoch seconds):
//! `Barcodes.dat` (`subject barcode`), `Landmark_Groundtruth.dat`
//! (`subject x y x_std y_std`), `RobotN_Odometry.dat` (`t v omega`, about
//! 100 Hz commanded velocities), `RobotN_Measurement.dat` (`t barcode range
//! bearing`) and `RobotN_Groundtruth.dat` (`t x y theta`, about 60 Hz).
//!
//! The stream:
//! - times are seconds since the first ground-truth sample;
//! - pose 0 is the Vicon pose at the first odometry time (interpolated),
//!   with covariance `diag(1 cm, 1 cm, 0.01 rad)^2`;
//! - one [`Step`] per distinct measurement time after it; the step's controls
//!   are the odometry rows in between, each a [`Control::Velocity`] held from
//!   its time to the next row's (the last row for ever), cut at step times;
//! - observations are sightings of landmarks (subjects 6 to 20) with their
//!   known association (`landmark: Some(subject)`); sightings of robots
//!   (subjects 1 to 5) and of barcodes missing from `Barcodes.dat` are
//!   dropped and counted in [`MrclamCounts`]; a measurement time whose
//!   sightings were all dropped still makes a step, with no observation;
//! - ground truth: Vicon poses linearly interpolated at every step time
//!   (heading along the shorter arc; `None` outside the Vicon record), the
//!   landmark positions, and the associations.

use crate::error::{DatasetError, ParseError};
use crate::stream_parse::{PiecewiseCursor, Record, check_time_order, file_in, whitespace_records};
use diptych_core::stream::{GroundTruth, Observation, Sensor, SensorKind, Step, Stream};
use diptych_geometry::Se2;
use diptych_models::{AnyMotionModel, Control, VelocityControl, VelocityModel, wrap_angle};
use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};
use std::collections::BTreeMap;
use std::path::Path;

/// Subjects that are robots.
pub const ROBOT_SUBJECTS: std::ops::RangeInclusive<u64> = 1..=5;
/// Subjects that are landmarks.
pub const LANDMARK_SUBJECTS: std::ops::RangeInclusive<u64> = 6..=20;
/// Velocity-model noise `alpha1..alpha6` (Probabilistic Robotics table
/// 5.3). Integrating robot 1's commands drifts about 10 % of the distance
/// travelled; these values give a per-second spread of that order for the
/// 100 Hz commands, with a floor on the heading terms because the robots
/// turn on the spot.
pub const ALPHAS: [f64; 6] = [0.1, 0.01, 0.01, 0.1, 0.01, 0.01];
/// Range noise standard deviation, m. Robot 1's 2578 landmark sightings
/// against Vicon poses and landmarks: RMS residual 0.125 m (median bias
/// 0.044 m); rounded up to cover the bias.
pub const SIGMA_RANGE: f64 = 0.15;
/// Bearing noise standard deviation, rad. Robot 1 against Vicon: RMS
/// residual 0.028 rad, no bias.
pub const SIGMA_BEARING: f64 = 0.03;
/// Largest range in the data (8.4 m) with a margin, m.
pub const MAX_RANGE: f64 = 8.5;
/// Half field of view of the camera (bearings reach about 0.59 rad), rad.
pub const HALF_FOV: f64 = 0.6;
/// Range (m) within which the camera's per-frame detection probability of
/// a landmark barcode in view stays at or above [`DETECTION_PROBABILITY`].
/// Measured on dataset 7 (robots 1 and 2) against Vicon: of the landmarks
/// in the field of view at a frame's time, a frame recorded 47-55% of
/// those at 1-2 m, 40-41% at 2-3 m, 32% at 3-4 m, 26-27% at 4-5 m and
/// 11-18% at 5-6 m (`papers/negative-evidence/detection_probability.py`).
pub const RELIABLE_RANGE: f64 = 5.0;
/// The camera's per-frame detection probability within [`RELIABLE_RANGE`]
/// (the lowest measured over 1-5 m, rounded down).
pub const DETECTION_PROBABILITY: f64 = 0.25;

/// The five texts read for one robot.
#[derive(Clone, Copy, Debug)]
pub struct MrclamText<'a> {
    /// `Barcodes.dat`.
    pub barcodes: &'a str,
    /// `Landmark_Groundtruth.dat`.
    pub landmarks: &'a str,
    /// `RobotN_Odometry.dat`.
    pub odometry: &'a str,
    /// `RobotN_Measurement.dat`.
    pub measurements: &'a str,
    /// `RobotN_Groundtruth.dat`.
    pub groundtruth: &'a str,
}

/// What the reader kept and dropped from the measurement file.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MrclamCounts {
    /// Data rows of the measurement file.
    pub measurement_rows: usize,
    /// Sightings of landmarks (those before the first odometry time included).
    pub landmark_sightings: usize,
    /// Sightings of other robots, dropped.
    pub robot_sightings: usize,
    /// Sightings of barcodes not in `Barcodes.dat`, dropped.
    pub unknown_barcodes: usize,
    /// Landmark sightings before the first odometry time, dropped.
    pub before_start: usize,
}

/// A robot's stream with the reader's counts.
#[derive(Clone, Debug, PartialEq)]
pub struct MrclamRead {
    /// The stream.
    pub stream: Stream,
    /// What was kept and dropped.
    pub counts: MrclamCounts,
}

/// The velocity motion of the MRCLAM robots with [`ALPHAS`].
pub fn mrclam_motion() -> AnyMotionModel {
    AnyMotionModel::Velocity(VelocityModel::new(ALPHAS).expect("the MRCLAM alphas are valid"))
}

/// The barcode camera: range-bearing, up to [`MAX_RANGE`], [`HALF_FOV`].
pub fn mrclam_sensor() -> Sensor {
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
        half_fov: HALF_FOV,
        reliable_range: Some(RELIABLE_RANGE),
        detection_probability: Some(DETECTION_PROBABILITY),
    }
}

/// File names of robot `robot`'s three files.
fn robot_files(robot: u32) -> [String; 3] {
    [
        format!("Robot{robot}_Odometry.dat"),
        format!("Robot{robot}_Measurement.dat"),
        format!("Robot{robot}_Groundtruth.dat"),
    ]
}

/// Reads robot `robot` of a dataset directory.
pub fn read_mrclam_dir(dir: &Path, robot: u32) -> Result<MrclamRead, DatasetError> {
    let read = |name: &str| {
        let file = file_in(dir, name);
        std::fs::read_to_string(&file).map_err(|source| DatasetError::Io { file, source })
    };
    let [odometry, measurements, groundtruth] = robot_files(robot);
    let barcodes = read("Barcodes.dat")?;
    let landmarks = read("Landmark_Groundtruth.dat")?;
    let odometry = read(&odometry)?;
    let measurements = read(&measurements)?;
    let groundtruth = read(&groundtruth)?;
    let text = MrclamText {
        barcodes: &barcodes,
        landmarks: &landmarks,
        odometry: &odometry,
        measurements: &measurements,
        groundtruth: &groundtruth,
    };
    parse_mrclam(&text, dir, robot)
}

/// Reads robot `robot` from the five texts; errors name `label/<file>`.
pub fn parse_mrclam(
    text: &MrclamText<'_>,
    label: &Path,
    robot: u32,
) -> Result<MrclamRead, DatasetError> {
    let [odometry_name, measurement_name, groundtruth_name] = robot_files(robot);
    let barcodes = parse_barcodes(&file_in(label, "Barcodes.dat"), text.barcodes)?;
    let landmarks = parse_landmarks(&file_in(label, "Landmark_Groundtruth.dat"), text.landmarks)?;
    let odometry_file = file_in(label, &odometry_name);
    let groundtruth_file = file_in(label, &groundtruth_name);
    let odometry = parse_odometry(&odometry_file, text.odometry)?;
    let groundtruth = parse_groundtruth(&groundtruth_file, text.groundtruth)?;
    let (Some(first_truth), Some(first_odometry)) = (groundtruth.first(), odometry.first()) else {
        let file = if groundtruth.is_empty() {
            groundtruth_file
        } else {
            odometry_file
        };
        return Err(DatasetError::Empty { file });
    };
    let epoch = first_truth.0;
    let start = first_odometry.0;
    let initial_pose =
        interpolate_pose(&groundtruth, start).ok_or_else(|| DatasetError::Invalid {
            file: groundtruth_file.clone(),
            message: format!("no ground truth at the first odometry time {start}"),
        })?;
    let mut counts = MrclamCounts::default();
    let sightings = parse_measurements(
        &file_in(label, &measurement_name),
        text.measurements,
        &barcodes,
        start,
        &mut counts,
    )?;
    let steps = build_steps(&odometry, &sightings, start, epoch);
    let truth = GroundTruth {
        poses: std::iter::once(Some(initial_pose))
            .chain(
                steps
                    .iter()
                    .map(|s| interpolate_pose(&groundtruth, s.time + epoch)),
            )
            .collect(),
        landmarks,
        positions: Vec::new(),
        associations: steps
            .iter()
            .map(|s| s.observations.iter().map(|o| o.landmark).collect())
            .collect(),
    };
    let stream = Stream {
        name: format!("mrclam7-r{robot}"),
        initial_pose,
        initial_covariance: Matrix3::from_diagonal(&Vector3::new(1e-4, 1e-4, 1e-4)),
        initial_time: start - epoch,
        motion: mrclam_motion(),
        sensor: Some(mrclam_sensor()),
        steps,
        truth: Some(truth),
    };
    Ok(MrclamRead { stream, counts })
}

/// `barcode -> subject`.
fn parse_barcodes(file: &Path, text: &str) -> Result<BTreeMap<u64, u64>, ParseError> {
    let mut map = BTreeMap::new();
    for r in whitespace_records(file, text) {
        r.expect_fields(2, "2 columns: subject barcode")?;
        let subject = r.u64(0, "a subject number")?;
        let barcode = r.u64(1, "a barcode number")?;
        if map.insert(barcode, subject).is_some() {
            return Err(r.error_at(1, "a barcode not listed before", &barcode.to_string()));
        }
    }
    Ok(map)
}

fn parse_landmarks(file: &Path, text: &str) -> Result<BTreeMap<u64, Vector2<f64>>, ParseError> {
    let mut map = BTreeMap::new();
    for r in whitespace_records(file, text) {
        r.expect_fields(5, "5 columns: subject x y x_std y_std")?;
        let subject = r.u64(0, "a landmark subject number")?;
        let position = Vector2::new(r.f64(1, "x in m")?, r.f64(2, "y in m")?);
        r.f64(3, "a standard deviation in m")?;
        r.f64(4, "a standard deviation in m")?;
        if map.insert(subject, position).is_some() {
            return Err(r.error_at(0, "a subject not listed before", &subject.to_string()));
        }
    }
    Ok(map)
}

/// Rows `(t, a, b)` of three numbers with non-decreasing (or increasing) time.
fn parse_timed_triples(
    file: &Path,
    text: &str,
    columns: &str,
    strict: bool,
) -> Result<Vec<(f64, f64, f64)>, ParseError> {
    let mut out: Vec<(f64, f64, f64)> = Vec::new();
    for r in whitespace_records(file, text) {
        r.expect_fields(3, columns)?;
        let time = r.f64(0, "a time in seconds")?;
        check_time_order(&r, 0, out.last().map(|row| row.0), time, strict)?;
        out.push((time, r.f64(1, "a number")?, r.f64(2, "a number")?));
    }
    Ok(out)
}

/// `(t, v, omega)`; repeated times are allowed (the later row wins).
fn parse_odometry(file: &Path, text: &str) -> Result<Vec<(f64, f64, f64)>, ParseError> {
    parse_timed_triples(file, text, "3 columns: time v omega", false)
}

/// `(t, pose)` with strictly increasing times.
fn parse_groundtruth(file: &Path, text: &str) -> Result<Vec<(f64, Se2)>, ParseError> {
    let mut out: Vec<(f64, Se2)> = Vec::new();
    for r in whitespace_records(file, text) {
        r.expect_fields(4, "4 columns: time x y theta")?;
        let time = r.f64(0, "a time in seconds")?;
        check_time_order(&r, 0, out.last().map(|row| row.0), time, true)?;
        let pose = Se2::new(
            r.f64(1, "x in m")?,
            r.f64(2, "y in m")?,
            r.f64(3, "theta in rad")?,
        );
        out.push((time, pose));
    }
    Ok(out)
}

/// A measurement row at an absolute time; `subject` is `None` for a dropped
/// sighting (robot or unknown barcode), which still makes a step.
struct Sighting {
    time: f64,
    subject: Option<u64>,
    z: Vector2<f64>,
}

fn classify_sighting(
    r: &Record<'_>,
    barcodes: &BTreeMap<u64, u64>,
    counts: &mut MrclamCounts,
) -> Result<Option<u64>, ParseError> {
    let barcode = r.u64(1, "a barcode number")?;
    Ok(match barcodes.get(&barcode) {
        None => {
            counts.unknown_barcodes += 1;
            None
        }
        Some(s) if ROBOT_SUBJECTS.contains(s) => {
            counts.robot_sightings += 1;
            None
        }
        Some(s) if LANDMARK_SUBJECTS.contains(s) => {
            counts.landmark_sightings += 1;
            Some(*s)
        }
        Some(s) => {
            return Err(r.error_at(
                1,
                "a barcode of a robot (1-5) or landmark (6-20)",
                &format!("subject {s}"),
            ));
        }
    })
}

fn parse_measurements(
    file: &Path,
    text: &str,
    barcodes: &BTreeMap<u64, u64>,
    start: f64,
    counts: &mut MrclamCounts,
) -> Result<Vec<Sighting>, ParseError> {
    let mut out = Vec::new();
    let mut previous = None;
    for r in whitespace_records(file, text) {
        r.expect_fields(4, "4 columns: time barcode range bearing")?;
        counts.measurement_rows += 1;
        let time = r.f64(0, "a time in seconds")?;
        check_time_order(&r, 0, previous, time, false)?;
        previous = Some(time);
        let range = r.f64(2, "a range in m")?;
        if range <= 0.0 {
            return Err(r.error_at(2, "a positive range", &range.to_string()));
        }
        let bearing = r.f64(3, "a bearing in rad")?;
        let subject = classify_sighting(&r, barcodes, counts)?;
        if time <= start {
            counts.before_start += usize::from(subject.is_some());
            continue;
        }
        out.push(Sighting {
            time,
            subject,
            z: Vector2::new(range, wrap_angle(bearing)),
        });
    }
    Ok(out)
}

/// Linear interpolation of the Vicon poses at `time` (heading along the
/// shorter arc); `None` outside the record.
pub fn interpolate_pose(samples: &[(f64, Se2)], time: f64) -> Option<Se2> {
    let after = samples.partition_point(|s| s.0 < time);
    let (t1, p1) = samples.get(after)?;
    if *t1 == time {
        return Some(*p1);
    }
    let (t0, p0) = samples.get(after.checked_sub(1)?)?;
    let s = (time - t0) / (t1 - t0);
    let x = p0.x() + s * (p1.x() - p0.x());
    let y = p0.y() + s * (p1.y() - p0.y());
    let theta = p0.theta() + s * wrap_angle(p1.theta() - p0.theta());
    Some(Se2::new(x, y, wrap_angle(theta)))
}

/// Steps at the distinct sighting times; times relative to `epoch`.
fn build_steps(
    odometry: &[(f64, f64, f64)],
    sightings: &[Sighting],
    start: f64,
    epoch: f64,
) -> Vec<Step> {
    let times: Vec<f64> = odometry.iter().map(|o| o.0).collect();
    let mut cursor = PiecewiseCursor::new(&times);
    let mut previous = start;
    let mut steps = Vec::new();
    for group in sightings.chunk_by(|a, b| a.time == b.time) {
        let time = group[0].time;
        let controls = cursor
            .pieces(previous, time)
            .into_iter()
            .map(|(k, dt)| {
                Control::Velocity(VelocityControl {
                    v: odometry[k].1,
                    omega: odometry[k].2,
                    dt,
                })
            })
            .collect();
        previous = time;
        // Each step is a frame with a measurement record: a look.
        steps.push(Step {
            time: time - epoch,
            looked: true,
            scan: None,
            controls,
            observations: group
                .iter()
                .filter_map(|s| {
                    s.subject.map(|id| Observation {
                        z: s.z,
                        landmark: Some(id),
                    })
                })
                .collect(),
        });
    }
    steps
}
