//! CARMEN laser logs (`.clf`, `.log`, optionally gzip-compressed): the
//! scans, their poses and the odometry, as laser estimators meet them
//! through [`CarmenLog::to_stream`], and a writer of "corrected" logs (the
//! scans' poses replaced by an estimate, as GMapping users exchange results).
//!
//! One message per line, whitespace-separated; `#` lines are comments;
//! units are metres, radians and seconds, angles counter-clockwise, x
//! forward. Every data message ends with `ipc_timestamp ipc_hostname
//! logger_timestamp`; [`CarmenScan::ipc_timestamp`] is the scan's time (the
//! one Kümmerle relations files use). Messages read:
//!
//! - `FLASER n r_1 .. r_n x y theta odom_x odom_y odom_theta ipc host logger`
//!   (`RLASER` alike for the rear laser): `n + 11` fields. The line carries
//!   no beam geometry; CARMEN's convention gives it from `n`
//!   ([`carmen_beam_geometry`]). `(x, y, theta)` is the laser's pose,
//!   `(odom_x, odom_y, odom_theta)` the robot's odometry pose.
//! - `ROBOTLASER1 type start_angle fov resolution max_range accuracy
//!   remission_mode n r_1 .. r_n m rem_1 .. rem_m laser_x laser_y laser_theta
//!   robot_x robot_y robot_theta tv rv forward_safety side_safety turn_axis
//!   ipc host logger`: explicit geometry (beam `i` at `start_angle + i
//!   resolution`), the laser's and the robot's pose; the mount is
//!   `robot^-1 laser`.
//! - `RAWLASER1 type start_angle fov resolution max_range accuracy
//!   remission_mode n r_1 .. r_n m rem_1 .. rem_m ipc host logger`: geometry
//!   but no pose (its odometry comes from `ODOM` messages).
//! - `ODOM x y theta tv rv accel ipc host logger`.
//! - `PARAM name value [host ts]`: kept in [`CarmenLog::params`]; the reader
//!   uses `robot_frontlaser_offset` and `robot_rearlaser_offset` (x of the
//!   front / rear laser in the body frame, m; the rear laser faces
//!   backwards) and `robot_front_laser_max` / `robot_rear_laser_max`
//!   (maximum range, m).
//! - Every other message (`NEFF`, `TRUEPOS`, `SYNC`, ...) is skipped and
//!   counted by name in [`CarmenLog::skipped`].
//!
//! Range limits. Readings are kept as they are; the scan's
//! [`LaserGeometry::range_max`] decides which are no return. It is, first
//! found: [`CarmenReadOptions::range_max`]; the message's own `max_range`
//! (`ROBOTLASER1`, `RAWLASER1`); the `PARAM` maximum of that laser; else the
//! **saturation rule**: the largest reading `M` of that laser in the whole
//! log, if at least two beams read exactly `M` (a sensor reports no return
//! as one fixed code: 81.83 or 81.91 for a SICK in 80 m mode, 50.0 in other
//! logs), so that those readings are at `range_max` and no return; if `M`
//! occurs once, `range_max` is just above it and every reading is a return.
//! `range_min` is [`CarmenReadOptions::range_min`] or [`DEFAULT_RANGE_MIN`]
//! (0.0 readings are error codes).
//!
//! Times. The reader accepts any finite times (the "corrected" logs of
//! Radish have zero, wrapped or backward times and are still useful for
//! maps and as pose files). [`CarmenLog::to_stream`] needs the scans
//! strictly increasing in time (a time going backwards or a repeated
//! timestamp is an error naming both lines: relations could not tell the
//! scans apart), and the `ODOM` messages non-decreasing where it
//! interpolates them.

use crate::error::{DatasetError, ParseError};
use crate::format::{push_numbers, write_atomically};
use crate::lines::{Line, decode, records};
use crate::mrclam::interpolate_pose;
use diptych_core::laser::{LaserGeometry, LaserScan};
use diptych_core::stream::{Step, Stream};
use diptych_geometry::{LieGroup, Se2};
use diptych_models::motion::{IncrementControl, RotTransRotModel};
use diptych_models::{AnyMotionModel, Control};
use nalgebra::Matrix3;
use std::collections::BTreeMap;
use std::f64::consts::PI;
use std::io::Read;
use std::path::{Path, PathBuf};

/// Readings below this are no return unless [`CarmenReadOptions::range_min`]
/// says otherwise, m.
pub const DEFAULT_RANGE_MIN: f64 = 1e-3;

/// The odometry noise of [`CarmenStreamOptions::default`]: GMapping's
/// default odometry error coefficients (`srr 0.1, srt 0.2, str 0.1, stt
/// 0.2`, standard deviations per unit of motion) squared into Probabilistic
/// Robotics' variance form `[a1, a2, a3, a4] = [stt^2, str^2, srr^2,
/// srt^2]`. Not fitted to any log.
pub const DEFAULT_ALPHAS: [f64; 4] = [0.04, 0.01, 0.01, 0.04];

/// Which laser message a scan came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ScanMessage {
    /// `FLASER`: front laser, geometry by CARMEN's convention.
    Flaser,
    /// `RLASER`: rear laser, geometry by CARMEN's convention.
    Rlaser,
    /// `ROBOTLASER1`: explicit geometry, laser and robot pose.
    RobotLaser1,
    /// `RAWLASER1`: explicit geometry, no pose.
    RawLaser1,
}

impl ScanMessage {
    /// The message name as written in a log.
    pub fn name(self) -> &'static str {
        match self {
            Self::Flaser => "FLASER",
            Self::Rlaser => "RLASER",
            Self::RobotLaser1 => "ROBOTLASER1",
            Self::RawLaser1 => "RAWLASER1",
        }
    }

    fn is_rear(self) -> bool {
        self == Self::Rlaser
    }
}

/// One laser scan of a log.
#[derive(Clone, Debug, PartialEq)]
pub struct CarmenScan {
    /// The message it came from.
    pub message: ScanMessage,
    /// 1-based line number in the (decompressed) log.
    pub line: usize,
    /// The scan: `time` is the `ipc_timestamp`, ranges as read.
    pub scan: LaserScan,
    /// Pose of the laser in the odometry (or, in a corrected log, the map)
    /// frame, `world_from_laser`; `None` for `RAWLASER1`.
    pub laser_pose: Option<Se2>,
    /// The robot's odometry pose, `odom_from_body`; `None` for `RAWLASER1`.
    pub odometry_pose: Option<Se2>,
    /// `ipc_timestamp`, s.
    pub ipc_timestamp: f64,
    /// `ipc_hostname`.
    pub ipc_hostname: String,
    /// `logger_timestamp`, s.
    pub logger_timestamp: f64,
}

impl CarmenScan {
    /// The robot pose the laser pose field implies: `laser_pose *
    /// mount^-1` (`world_from_body`).
    pub fn robot_pose(&self) -> Option<Se2> {
        self.laser_pose
            .map(|p| p.compose(&self.scan.geometry.mount.inverse()))
    }
}

/// One `ODOM` message.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OdomRecord {
    /// 1-based line number.
    pub line: usize,
    /// Odometry pose of the robot, `odom_from_body`.
    pub pose: Se2,
    /// Translational velocity, m/s.
    pub tv: f64,
    /// Rotational velocity, rad/s.
    pub rv: f64,
    /// Acceleration, m/s^2.
    pub accel: f64,
    /// `ipc_timestamp`, s.
    pub ipc_timestamp: f64,
    /// `logger_timestamp`, s.
    pub logger_timestamp: f64,
}

/// A CARMEN log as read.
#[derive(Clone, Debug, PartialEq)]
pub struct CarmenLog {
    /// The file (or name) it was read from; errors name it.
    pub file: PathBuf,
    /// The decompressed text, kept for [`CarmenLog::write_corrected`].
    pub text: String,
    /// The laser scans in file order.
    pub scans: Vec<CarmenScan>,
    /// The `ODOM` messages in file order.
    pub odometry: Vec<OdomRecord>,
    /// Every `PARAM` by name (the last value given).
    pub params: BTreeMap<String, String>,
    /// Messages skipped, by name, with their count.
    pub skipped: BTreeMap<String, usize>,
}

/// Options of [`read_carmen`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CarmenReadOptions {
    /// Range below which a reading is no return (default
    /// [`DEFAULT_RANGE_MIN`]), m.
    pub range_min: Option<f64>,
    /// Range at or beyond which a reading is no return (default: the rule of
    /// the module documentation), m.
    pub range_max: Option<f64>,
}

/// Where [`CarmenLog::to_stream`] takes the odometry from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OdometrySource {
    /// The scans' odometry pose field (`odom_x odom_y odom_theta` of
    /// `FLASER`, `robot_pose` of `ROBOTLASER1`).
    ScanOdometry,
    /// The scans' laser pose field, less the mount (in a raw log it is the
    /// odometry interpolated at the scan; in a corrected log an estimate).
    ScanPose,
    /// The `ODOM` messages, interpolated at each scan's time (linear in
    /// position, shorter arc in heading; held at the first or last message
    /// outside their span).
    OdomMessages,
}

/// Options of [`CarmenLog::to_stream`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CarmenStreamOptions {
    /// Noise parameters of the odometry motion model ([`RotTransRotModel`]).
    pub alphas: [f64; 4],
    /// Overrides of every scan's range limits, m.
    pub range_min: Option<f64>,
    /// See `range_min`.
    pub range_max: Option<f64>,
    /// Where the odometry comes from; `None`: the scans' odometry field
    /// when every scan has one, else the `ODOM` messages.
    pub odometry: Option<OdometrySource>,
}

impl Default for CarmenStreamOptions {
    fn default() -> Self {
        Self {
            alphas: DEFAULT_ALPHAS,
            range_min: None,
            range_max: None,
            odometry: None,
        }
    }
}

/// CARMEN's beam geometry of an `FLASER`/`RLASER` scan of `n` beams
/// (`carmen_laser_guess_fov` and `carmen_laser_guess_angle_increment`,
/// which assume a SICK): `(angle_min, angle_increment)` in rad with
/// `angle_min = -fov / 2`. `n = 181`: fov 180 deg, 1 deg; `180`: 179 deg,
/// 1 deg; `361`: 180 deg, 0.5 deg; `360`: 179.5 deg, 0.5 deg; `401`: 100 deg,
/// 0.25 deg; `400`: 99.75 deg, 0.25 deg; any other `n`: fov 180 deg,
/// increment `pi / n`.
pub fn carmen_beam_geometry(n: usize) -> (f64, f64) {
    let (fov_deg, increment) = match n {
        181 => (180.0, 1f64.to_radians()),
        180 => (179.0, 1f64.to_radians()),
        361 => (180.0, 0.5f64.to_radians()),
        360 => (179.5, 0.5f64.to_radians()),
        401 => (100.0, 0.25f64.to_radians()),
        400 => (99.75, 0.25f64.to_radians()),
        _ => (180.0, PI / n as f64),
    };
    (-0.5 * f64::to_radians(fov_deg), increment)
}

/// Reads a CARMEN log file, gzip-compressed or not (told by its first two
/// bytes, `1f 8b`).
pub fn read_carmen_file(
    path: &Path,
    options: &CarmenReadOptions,
) -> Result<CarmenLog, DatasetError> {
    let bytes = std::fs::read(path).map_err(|source| DatasetError::Io {
        file: path.to_path_buf(),
        source,
    })?;
    read_carmen(&bytes, path, options)
}

/// The bytes, gunzipped if they start with the gzip magic `1f 8b`.
pub(crate) fn maybe_gunzip<'a>(
    bytes: &'a [u8],
    file: &Path,
) -> Result<std::borrow::Cow<'a, [u8]>, DatasetError> {
    if bytes.starts_with(&[0x1f, 0x8b]) {
        let mut out = Vec::new();
        flate2::read::MultiGzDecoder::new(bytes)
            .read_to_end(&mut out)
            .map_err(|e| DatasetError::Invalid {
                file: file.to_path_buf(),
                message: format!("gzip stream: {e}"),
            })?;
        Ok(std::borrow::Cow::Owned(out))
    } else {
        Ok(std::borrow::Cow::Borrowed(bytes))
    }
}

/// Reads a CARMEN log from its bytes (gzip-compressed or not); `file` names
/// it in errors.
pub fn read_carmen(
    bytes: &[u8],
    file: &Path,
    options: &CarmenReadOptions,
) -> Result<CarmenLog, DatasetError> {
    let bytes = maybe_gunzip(bytes, file)?;
    let text = decode(file, &bytes)?;
    let mut raw = Vec::new();
    let mut odometry = Vec::new();
    let mut params = BTreeMap::new();
    let mut param_lines = BTreeMap::new();
    let mut skipped = BTreeMap::new();
    for mut line in records(file, text) {
        match line.tag() {
            "FLASER" => raw.push(old_laser(&mut line, ScanMessage::Flaser)?),
            "RLASER" => raw.push(old_laser(&mut line, ScanMessage::Rlaser)?),
            "ROBOTLASER1" => raw.push(new_laser(&mut line, ScanMessage::RobotLaser1)?),
            "RAWLASER1" => raw.push(new_laser(&mut line, ScanMessage::RawLaser1)?),
            "ODOM" => odometry.push(odom(&mut line)?),
            "PARAM" => {
                let name = line.token("a parameter name")?;
                let value = line.token("a parameter value")?;
                params.insert(name.to_string(), value.to_string());
                param_lines.insert(
                    name.to_string(),
                    (line.line_number(), line.column_of(value)),
                );
            }
            other => *skipped.entry(other.to_string()).or_insert(0) += 1,
        }
    }
    if raw.is_empty() && odometry.is_empty() {
        return Err(DatasetError::Empty {
            file: file.to_path_buf(),
        });
    }
    let param = |name: &str, what: &str| -> Result<Option<f64>, ParseError> {
        let Some(value) = params.get(name) else {
            return Ok(None);
        };
        let (line, column) = param_lines[name];
        match value.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(Some(v)),
            _ => Err(ParseError {
                file: file.to_path_buf(),
                line,
                column,
                expected: what.to_string(),
                found: value.clone(),
            }),
        }
    };
    let front_offset = param("robot_frontlaser_offset", "a laser offset (m)")?.unwrap_or(0.0);
    let rear_offset = param("robot_rearlaser_offset", "a laser offset (m)")?.unwrap_or(0.0);
    let front_max = param("robot_front_laser_max", "a maximum range (m)")?;
    let rear_max = param("robot_rear_laser_max", "a maximum range (m)")?;
    let range_min = options.range_min.unwrap_or(DEFAULT_RANGE_MIN);
    let saturation = |rear: bool| {
        saturation_max(
            raw.iter()
                .filter(|s| s.explicit.is_none() && s.message.is_rear() == rear)
                .flat_map(|s| s.ranges.iter().copied()),
        )
    };
    let (front_saturation, rear_saturation) = (saturation(false), saturation(true));
    let mut scans = Vec::with_capacity(raw.len());
    for r in raw {
        let rear = r.message.is_rear();
        let (angle_min, angle_increment, message_max) = match r.explicit {
            Some((start, resolution, max)) => (start, resolution, Some(max)),
            None => {
                let (start, increment) = carmen_beam_geometry(r.ranges.len());
                (start, increment, None)
            }
        };
        let range_max = options
            .range_max
            .or(message_max)
            .or(if rear { rear_max } else { front_max })
            .unwrap_or(if rear {
                rear_saturation
            } else {
                front_saturation
            });
        let mount = match (r.laser_pose, r.odometry_pose, r.message) {
            (Some(laser), Some(robot), ScanMessage::RobotLaser1) => robot.inverse().compose(&laser),
            (_, _, ScanMessage::Rlaser) => Se2::new(rear_offset, 0.0, PI),
            _ => Se2::new(front_offset, 0.0, 0.0),
        };
        let geometry = LaserGeometry {
            angle_min,
            angle_increment,
            range_min,
            range_max,
            mount,
        };
        if let Some(problem) = geometry.problem() {
            return Err(ParseError {
                file: file.to_path_buf(),
                line: r.line,
                column: 1,
                expected: "a usable laser geometry".to_string(),
                found: problem.to_string(),
            }
            .into());
        }
        scans.push(CarmenScan {
            message: r.message,
            line: r.line,
            scan: LaserScan {
                time: r.ipc_timestamp,
                geometry,
                ranges: r.ranges,
            },
            laser_pose: r.laser_pose,
            odometry_pose: r.odometry_pose,
            ipc_timestamp: r.ipc_timestamp,
            ipc_hostname: r.ipc_hostname,
            logger_timestamp: r.logger_timestamp,
        });
    }
    Ok(CarmenLog {
        file: file.to_path_buf(),
        text: text.to_string(),
        scans,
        odometry,
        params,
        skipped,
    })
}

/// The saturation rule's `range_max` for these readings (see the module
/// documentation); 1 m beyond nothing when there are none.
fn saturation_max(ranges: impl Iterator<Item = f64>) -> f64 {
    let (mut largest, mut count) = (0.0f64, 0usize);
    for r in ranges {
        if r > largest {
            (largest, count) = (r, 1);
        } else if r == largest {
            count += 1;
        }
    }
    if count >= 2 {
        largest
    } else {
        // Just above the largest reading: every reading is a return.
        f64::from_bits(largest.max(1.0).to_bits() + 1)
    }
}

/// A scan before its range limits and mount are resolved.
struct RawScan {
    message: ScanMessage,
    line: usize,
    ranges: Vec<f64>,
    /// `(start_angle, resolution, max_range)` of the newer messages.
    explicit: Option<(f64, f64, f64)>,
    laser_pose: Option<Se2>,
    odometry_pose: Option<Se2>,
    ipc_timestamp: f64,
    ipc_hostname: String,
    logger_timestamp: f64,
}

fn beam_count(line: &mut Line<'_>) -> Result<usize, ParseError> {
    let t = line.token("a beam count")?;
    match t.parse::<usize>() {
        Ok(n) if n > 0 => Ok(n),
        _ => Err(line.error(line.column_of(t), "a positive beam count", t)),
    }
}

fn ranges(line: &mut Line<'_>, n: usize) -> Result<Vec<f64>, ParseError> {
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let column = line.next_column();
        let r = line.number("a finite range (m)")?;
        if r < 0.0 {
            return Err(line.error(column, "a non-negative range (m)", r.to_string()));
        }
        out.push(r);
    }
    Ok(out)
}

fn pose(line: &mut Line<'_>, what: &str) -> Result<Se2, ParseError> {
    let [x, y, theta] = line.numbers::<3>(what)?;
    Ok(Se2::new(x, y, theta))
}

/// `ipc_timestamp ipc_hostname logger_timestamp`, then the end of the line.
fn trailer(line: &mut Line<'_>) -> Result<(f64, String, f64), ParseError> {
    let ipc = line.number("an ipc_timestamp (s)")?;
    let host = line.token("an ipc_hostname")?.to_string();
    let logger = line.number("a logger_timestamp (s)")?;
    line.finish()?;
    Ok((ipc, host, logger))
}

fn field_count_error(line: &Line<'_>, expected: usize, n: usize, found: usize) -> ParseError {
    line.error(
        1,
        &format!("{expected} fields for {n} beams"),
        format!("{found} fields"),
    )
}

/// `FLASER` / `RLASER`.
fn old_laser(line: &mut Line<'_>, message: ScanMessage) -> Result<RawScan, ParseError> {
    let n = beam_count(line)?;
    let expected = n + 11;
    let found = line.remaining() + 2;
    if found != expected {
        return Err(field_count_error(line, expected, n, found));
    }
    let ranges = ranges(line, n)?;
    let laser = pose(line, "a laser pose (x y theta)")?;
    let odometry = pose(line, "an odometry pose (x y theta)")?;
    let (ipc_timestamp, ipc_hostname, logger_timestamp) = trailer(line)?;
    Ok(RawScan {
        message,
        line: line.line_number(),
        ranges,
        explicit: None,
        laser_pose: Some(laser),
        odometry_pose: Some(odometry),
        ipc_timestamp,
        ipc_hostname,
        logger_timestamp,
    })
}

/// `ROBOTLASER1` / `RAWLASER1`.
fn new_laser(line: &mut Line<'_>, message: ScanMessage) -> Result<RawScan, ParseError> {
    let _laser_type = line.number("a laser type")?;
    let start = line.number("a start angle (rad)")?;
    let _fov = line.number("a field of view (rad)")?;
    let column = line.next_column();
    let resolution = line.number("an angular resolution (rad)")?;
    if resolution == 0.0 {
        return Err(line.error(column, "a non-zero angular resolution", "0"));
    }
    let column = line.next_column();
    let max_range = line.number("a maximum range (m)")?;
    if max_range <= 0.0 {
        return Err(line.error(
            column,
            "a positive maximum range (m)",
            max_range.to_string(),
        ));
    }
    let _accuracy = line.number("an accuracy")?;
    let _remission_mode = line.number("a remission mode")?;
    let n = beam_count(line)?;
    let ranges = ranges(line, n)?;
    let t = line.token("a remission count")?;
    let m = t
        .parse::<usize>()
        .map_err(|_| line.error(line.column_of(t), "a remission count", t))?;
    // After the remissions: the laser and robot poses, tv, rv, the two
    // safety distances and the turn axis (ROBOTLASER1), then the trailer.
    let tail = match message {
        ScanMessage::RobotLaser1 => 11 + 3,
        _ => 3,
    };
    if line.remaining() != m + tail {
        return Err(line.error(
            1,
            &format!("{} fields after {m} remissions", m + tail),
            format!("{} fields", line.remaining()),
        ));
    }
    for _ in 0..m {
        line.number("a remission value")?;
    }
    let (laser_pose, odometry_pose) = if message == ScanMessage::RobotLaser1 {
        let laser = pose(line, "a laser pose (x y theta)")?;
        let robot = pose(line, "a robot pose (x y theta)")?;
        line.numbers::<5>("a number (tv rv forward_safety side_safety turn_axis)")?;
        (Some(laser), Some(robot))
    } else {
        (None, None)
    };
    let (ipc_timestamp, ipc_hostname, logger_timestamp) = trailer(line)?;
    Ok(RawScan {
        message,
        line: line.line_number(),
        ranges,
        explicit: Some((start, resolution, max_range)),
        laser_pose,
        odometry_pose,
        ipc_timestamp,
        ipc_hostname,
        logger_timestamp,
    })
}

fn odom(line: &mut Line<'_>) -> Result<OdomRecord, ParseError> {
    let pose = pose(line, "an odometry pose (x y theta)")?;
    let [tv, rv, accel] = line.numbers::<3>("a number (tv rv accel)")?;
    let (ipc_timestamp, _, logger_timestamp) = trailer(line)?;
    Ok(OdomRecord {
        line: line.line_number(),
        pose,
        tv,
        rv,
        accel,
        ipc_timestamp,
        logger_timestamp,
    })
}

impl CarmenLog {
    fn error_at(&self, line: usize, expected: &str, found: String) -> DatasetError {
        ParseError {
            file: self.file.clone(),
            line,
            column: 1,
            expected: expected.to_string(),
            found,
        }
        .into()
    }

    /// Checks that the scans' times strictly increase; the error names the
    /// two lines.
    pub fn check_scan_times(&self) -> Result<(), DatasetError> {
        for w in self.scans.windows(2) {
            if w[1].ipc_timestamp <= w[0].ipc_timestamp {
                return Err(self.error_at(
                    w[1].line,
                    &format!(
                        "a scan time after {} (the scan of line {})",
                        w[0].ipc_timestamp, w[0].line
                    ),
                    format!("{}", w[1].ipc_timestamp),
                ));
            }
        }
        Ok(())
    }

    /// The robot's odometry pose at each scan, from `source`.
    fn odometry_poses(&self, source: OdometrySource) -> Result<Vec<Se2>, DatasetError> {
        let missing = |s: &CarmenScan| {
            self.error_at(
                s.line,
                "a scan with a pose field (this message has none; use the ODOM messages)",
                s.message.name().to_string(),
            )
        };
        match source {
            OdometrySource::ScanOdometry => self
                .scans
                .iter()
                .map(|s| s.odometry_pose.ok_or_else(|| missing(s)))
                .collect(),
            OdometrySource::ScanPose => self
                .scans
                .iter()
                .map(|s| s.robot_pose().ok_or_else(|| missing(s)))
                .collect(),
            OdometrySource::OdomMessages => {
                if self.odometry.is_empty() {
                    return Err(DatasetError::Invalid {
                        file: self.file.clone(),
                        message: "no ODOM messages to take the odometry from".to_string(),
                    });
                }
                for w in self.odometry.windows(2) {
                    if w[1].ipc_timestamp < w[0].ipc_timestamp {
                        return Err(self.error_at(
                            w[1].line,
                            &format!(
                                "an ODOM time not before {} (the ODOM of line {})",
                                w[0].ipc_timestamp, w[0].line
                            ),
                            format!("{}", w[1].ipc_timestamp),
                        ));
                    }
                }
                let samples: Vec<(f64, Se2)> = self
                    .odometry
                    .iter()
                    .map(|o| (o.ipc_timestamp, o.pose))
                    .collect();
                Ok(self
                    .scans
                    .iter()
                    .map(|s| odometry_at(&samples, s.ipc_timestamp))
                    .collect())
            }
        }
    }

    /// The log as a step stream: step `k` (from 1) carries scan `k - 1`
    /// and the odometry increment `odom_{k-2}^-1 odom_{k-1}` since the
    /// previous scan (the identity for the first scan) as a
    /// [`Control::Increment`] of the [`RotTransRotModel`]; `initial_pose`
    /// is the first scan's odometry pose, `initial_time` and every step's
    /// `time` the scans' `ipc_timestamp`. No landmark sensor, no truth.
    pub fn to_stream(&self, options: &CarmenStreamOptions) -> Result<Stream, DatasetError> {
        if self.scans.is_empty() {
            return Err(DatasetError::Invalid {
                file: self.file.clone(),
                message: "no laser scans".to_string(),
            });
        }
        self.check_scan_times()?;
        let source = options.odometry.unwrap_or_else(|| {
            if self.scans.iter().all(|s| s.odometry_pose.is_some()) {
                OdometrySource::ScanOdometry
            } else {
                OdometrySource::OdomMessages
            }
        });
        let poses = self.odometry_poses(source)?;
        let scans = self.scans.iter().map(|s| s.scan.clone()).collect();
        laser_stream(&self.file, scans, &poses, options)
    }

    /// `(ipc_timestamp, robot pose)` of every scan from its laser pose
    /// field ([`CarmenScan::robot_pose`]): the trajectory a corrected log
    /// holds. An error names a scan without a pose (`RAWLASER1`).
    pub fn pose_trajectory(&self) -> Result<Vec<(f64, Se2)>, DatasetError> {
        let poses = self.odometry_poses(OdometrySource::ScanPose)?;
        Ok(self
            .scans
            .iter()
            .map(|s| s.ipc_timestamp)
            .zip(poses)
            .collect())
    }

    /// The log with each scan's laser pose field replaced by
    /// `poses[k] * mount` (`poses[k]`: the estimated robot pose,
    /// `world_from_body`, at scan `k`): a "corrected" log. The odometry
    /// fields and every other line stay as they were (tokens of a rewritten
    /// line are joined by single spaces), so reading it back gives the same
    /// scans, odometry and stream, with the new poses. A `ROBOTLASER1` line
    /// holds its mount only as the difference of its two poses, so its robot
    /// pose becomes `poses[k]` too (its odometry is then that of the `ODOM`
    /// messages alone). Errors: a pose count other than the scan count, a
    /// scan without a pose field.
    pub fn write_corrected(&self, poses: &[Se2]) -> Result<String, DatasetError> {
        if poses.len() != self.scans.len() {
            return Err(DatasetError::Invalid {
                file: self.file.clone(),
                message: format!(
                    "{} poses for {} scans: a corrected log needs one pose per scan",
                    poses.len(),
                    self.scans.len()
                ),
            });
        }
        let mut replacement: BTreeMap<usize, (&CarmenScan, &Se2)> = BTreeMap::new();
        for (s, p) in self.scans.iter().zip(poses) {
            if s.laser_pose.is_none() {
                return Err(self.error_at(
                    s.line,
                    "a scan with a pose field to replace",
                    s.message.name().to_string(),
                ));
            }
            replacement.insert(s.line, (s, p));
        }
        let mut out = String::with_capacity(self.text.len() + self.text.len() / 8);
        let mut numbers = String::new();
        for (index, raw) in self.text.split_inclusive('\n').enumerate() {
            let Some((scan, pose)) = replacement.get(&(index + 1)) else {
                out.push_str(raw);
                continue;
            };
            let ending = if raw.ends_with("\r\n") {
                "\r\n"
            } else if raw.ends_with('\n') {
                "\n"
            } else {
                ""
            };
            let mut tokens: Vec<&str> = raw.split_ascii_whitespace().collect();
            let at = pose_field_index(scan, tokens.len());
            let laser = pose.compose(&scan.scan.geometry.mount);
            numbers.clear();
            push_numbers(&mut numbers, &[laser.x(), laser.y(), laser.theta()]);
            let width = if scan.message == ScanMessage::RobotLaser1 {
                push_numbers(&mut numbers, &[pose.x(), pose.y(), pose.theta()]);
                6
            } else {
                3
            };
            let new: Vec<&str> = numbers.split_ascii_whitespace().collect();
            tokens.splice(at..at + width, new);
            out.push_str(&tokens.join(" "));
            out.push_str(ending);
        }
        Ok(out)
    }

    /// [`CarmenLog::write_corrected`] to a file, whole or not at all.
    pub fn write_corrected_file(&self, path: &Path, poses: &[Se2]) -> Result<(), DatasetError> {
        write_atomically(path, self.write_corrected(poses)?.as_bytes())
    }
}

/// The odometry `samples` (time-sorted, not empty) interpolated at `time`
/// (linear in position, shorter arc in heading), held at the first or last
/// sample outside their span.
pub(crate) fn odometry_at(samples: &[(f64, Se2)], time: f64) -> Se2 {
    let (first, last) = (samples[0], samples[samples.len() - 1]);
    interpolate_pose(samples, time.clamp(first.0, last.0)).unwrap_or(last.1)
}

/// The laser stream of `scans` (time-ordered) taken at the odometry poses
/// `poses` (see [`CarmenLog::to_stream`]), with `options`' noise and range
/// overrides; named after `file`.
pub(crate) fn laser_stream(
    file: &Path,
    scans: Vec<LaserScan>,
    poses: &[Se2],
    options: &CarmenStreamOptions,
) -> Result<Stream, DatasetError> {
    let model = RotTransRotModel::new(options.alphas).map_err(|e| DatasetError::Invalid {
        file: file.to_path_buf(),
        message: format!("odometry noise: {e}"),
    })?;
    let initial_time = scans.first().map_or(0.0, |s| s.time);
    let mut previous = poses[0];
    let steps = scans
        .into_iter()
        .zip(poses)
        .map(|(mut scan, pose)| {
            let delta = previous.between(pose);
            previous = *pose;
            if let Some(r) = options.range_min {
                scan.geometry.range_min = r;
            }
            if let Some(r) = options.range_max {
                scan.geometry.range_max = r;
            }
            Step {
                time: scan.time,
                controls: vec![Control::Increment(IncrementControl { delta })],
                observations: Vec::new(),
                looked: true,
                scan: Some(scan),
            }
        })
        .collect();
    let name = file.file_name().map_or_else(
        || "laser log".to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    let stream = Stream {
        name,
        initial_pose: poses[0],
        initial_covariance: Matrix3::zeros(),
        initial_time,
        motion: AnyMotionModel::RotTransRot(model),
        sensor: None,
        steps,
        truth: None,
    };
    stream.validate()?;
    Ok(stream)
}

/// Index (among the line's tokens) of the laser pose's x.
fn pose_field_index(scan: &CarmenScan, tokens: usize) -> usize {
    match scan.message {
        // tag, n, ranges, then the laser pose.
        ScanMessage::Flaser | ScanMessage::Rlaser => 2 + scan.scan.ranges.len(),
        // The laser pose is followed by the robot pose, five numbers and
        // the trailer.
        _ => tokens - 3 - 5 - 3 - 3,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn carmen_convention_of_beam_geometry() {
        let (start, inc) = carmen_beam_geometry(180);
        assert!((start - (-89.5f64).to_radians()).abs() < 1e-12);
        assert!((inc - 1f64.to_radians()).abs() < 1e-12);
        let last = start + 179.0 * inc;
        assert!((last - 89.5f64.to_radians()).abs() < 1e-12);
        let (start, inc) = carmen_beam_geometry(361);
        assert!((start + PI / 2.0).abs() < 1e-12);
        assert!((start + 360.0 * inc - PI / 2.0).abs() < 1e-12);
        let (start, inc) = carmen_beam_geometry(90);
        assert!((start + PI / 2.0).abs() < 1e-12 && (inc - PI / 90.0).abs() < 1e-15);
    }

    #[test]
    fn saturation_needs_a_repeated_largest_reading() {
        assert_eq!(saturation_max([1.0, 81.83, 2.0, 81.83].into_iter()), 81.83);
        let once = saturation_max([1.0, 7.5].into_iter());
        assert!(once > 7.5 && once < 7.5 + 1e-12);
    }
}
