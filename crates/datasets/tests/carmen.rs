//! The CARMEN reader against hand-written logs (every message kind and
//! every bad-input class) and the corrected-log writer's round trip.

use diptych_core::laser::LaserScan;
use diptych_datasets::DatasetError;
use diptych_datasets::carmen::{
    CarmenReadOptions, CarmenStreamOptions, DEFAULT_RANGE_MIN, OdometrySource, ScanMessage,
    read_carmen, read_carmen_file,
};
use diptych_geometry::{LieGroup, Se2};
use diptych_models::Control;
use std::f64::consts::FRAC_PI_2;
use std::io::Write;
use std::path::Path;

/// A FLASER line of `n` beams reading `r(i)`, laser pose `pose`, odometry
/// `odom`, at `t`.
fn flaser(n: usize, r: impl Fn(usize) -> f64, pose: [f64; 3], odom: [f64; 3], t: f64) -> String {
    let ranges: Vec<String> = (0..n).map(|i| format!("{:.2}", r(i))).collect();
    format!(
        "FLASER {n} {} {} {} {} {} {} {} {t:.6} host {:.6}",
        ranges.join(" "),
        pose[0],
        pose[1],
        pose[2],
        odom[0],
        odom[1],
        odom[2],
        t - 100.0
    )
}

fn small_log() -> String {
    let mut lines = vec![
        "# a comment".to_string(),
        "PARAM robot_frontlaser_offset 0.25 host 0".to_string(),
        "ODOM 0 0 0 0 0 0 100.0 host 0.0".to_string(),
    ];
    let saturated = |i: usize| {
        if i.is_multiple_of(7) {
            81.83
        } else {
            1.0 + i as f64 * 0.01
        }
    };
    lines.push(flaser(
        180,
        saturated,
        [0.25, 0.0, 0.0],
        [0.0, 0.0, 0.0],
        100.5,
    ));
    lines.push("NEFF 12.5".to_string());
    lines.push("ODOM 1 0 0.1 0.2 0 0 101.0 host 1.0".to_string());
    lines.push(flaser(
        180,
        saturated,
        [1.25, 0.5, 0.2],
        [1.0, 0.5, 0.2],
        101.5,
    ));
    lines.push("TRUEPOS 1 2 3 4 5 6 101.6 host 1.6".to_string());
    lines.push("NEFF 11".to_string());
    lines.push(flaser(
        180,
        saturated,
        [2.0, 1.0, -3.0],
        [1.8, 1.1, -3.0],
        102.5,
    ));
    lines.join("\n") + "\n"
}

fn read(text: &str) -> Result<diptych_datasets::carmen::CarmenLog, DatasetError> {
    read_carmen(
        text.as_bytes(),
        Path::new("t.clf"),
        &CarmenReadOptions::default(),
    )
}

fn parse_error(text: &str) -> diptych_datasets::ParseError {
    match read(text) {
        Err(DatasetError::Parse(e)) => e,
        other => panic!("expected a parse error, got {other:?}"),
    }
}

#[test]
fn flaser_odom_param_and_skipped_messages() {
    let log = read(&small_log()).expect("reads");
    assert_eq!(log.scans.len(), 3);
    assert_eq!(log.odometry.len(), 2);
    assert_eq!(log.skipped.get("NEFF"), Some(&2));
    assert_eq!(log.skipped.get("TRUEPOS"), Some(&1));
    assert_eq!(log.params["robot_frontlaser_offset"], "0.25");
    let s = &log.scans[1];
    assert_eq!(s.message, ScanMessage::Flaser);
    assert_eq!(s.line, 7);
    assert_eq!((s.ipc_timestamp, s.logger_timestamp), (101.5, 1.5));
    assert_eq!(s.scan.time, 101.5);
    assert_eq!(s.ipc_hostname, "host");
    // CARMEN's convention for 180 beams: 179 deg at 1 deg from -89.5 deg.
    let g = &s.scan.geometry;
    assert!((g.angle(0) - (-89.5f64).to_radians()).abs() < 1e-12);
    assert!((g.angle(179) - 89.5f64.to_radians()).abs() < 1e-12);
    // The saturated 81.83 readings are kept and are no return.
    assert_eq!(s.scan.ranges[0], 81.83);
    assert_eq!(g.range_max, 81.83);
    assert_eq!(g.range_min, DEFAULT_RANGE_MIN);
    assert!(!g.is_return(81.83) && g.is_return(2.78));
    assert_eq!(s.scan.returns().count(), 180 - 26);
    // The offset parameter is the mount; the robot pose removes it.
    assert_eq!(g.mount, Se2::new(0.25, 0.0, 0.0));
    assert!(
        s.odometry_pose
            .expect("odometry")
            .approx_eq(&Se2::new(1.0, 0.5, 0.2), 1e-15)
    );
    let robot = s.robot_pose().expect("pose");
    assert!(robot.approx_eq(
        &Se2::new(1.25 - 0.25 * 0.2f64.cos(), 0.5 - 0.25 * 0.2f64.sin(), 0.2),
        1e-12
    ));
}

#[test]
fn range_limits_can_be_given_and_a_single_largest_reading_is_a_return() {
    let options = CarmenReadOptions {
        range_min: Some(0.1),
        range_max: Some(50.0),
    };
    let log = read_carmen(small_log().as_bytes(), Path::new("t"), &options).expect("reads");
    let g = &log.scans[0].scan.geometry;
    assert_eq!((g.range_min, g.range_max), (0.1, 50.0));
    let text = flaser(90, |i| 1.0 + i as f64 * 0.1, [0.0; 3], [0.0; 3], 1.0);
    let log = read(&text).expect("reads");
    let scan: &LaserScan = &log.scans[0].scan;
    assert_eq!(
        scan.returns().count(),
        90,
        "the largest reading occurs once"
    );
    assert!((scan.geometry.angle_increment - std::f64::consts::PI / 90.0).abs() < 1e-15);
}

#[test]
fn robotlaser1_and_rawlaser1_carry_their_geometry() {
    let ranges = ["2.0"; 5].join(" ");
    let text = format!(
        "ROBOTLASER1 0 -1.0 2.0 0.5 30.0 0.01 0 5 {ranges} 2 7 8 1.0877582561890373 2.0479425538604203 0.5 1.0 2.0 0.5 0 0 0 0 0 10.0 h 0.1\n\
         RAWLASER1 0 -0.5 1.0 0.25 8.0 0.01 0 5 {ranges} 0 11.0 h 1.1\n\
         ODOM 1 2 0.5 0 0 0 10.0 h 0\nODOM 2 2 0.5 0 0 0 12.0 h 2\n"
    );
    let log = read(&text).expect("reads");
    let [a, b] = [&log.scans[0], &log.scans[1]];
    assert_eq!(a.message, ScanMessage::RobotLaser1);
    assert_eq!(
        (a.scan.geometry.angle_min, a.scan.geometry.angle_increment),
        (-1.0, 0.5)
    );
    assert_eq!(a.scan.geometry.range_max, 30.0);
    // mount = robot^-1 laser: 0.1 m forward.
    let mount = a.scan.geometry.mount;
    assert!(
        mount.approx_eq(&Se2::new(0.1, 0.0, 0.0), 1e-12),
        "{mount:?}"
    );
    assert_eq!(b.message, ScanMessage::RawLaser1);
    assert_eq!(b.scan.geometry.range_max, 8.0);
    assert!(b.laser_pose.is_none() && b.odometry_pose.is_none());
    // Without a pose on every scan the stream takes the ODOM messages,
    // interpolated at the scan times.
    let stream = log
        .to_stream(&CarmenStreamOptions::default())
        .expect("stream");
    assert!(
        stream
            .initial_pose
            .approx_eq(&Se2::new(1.0, 2.0, 0.5), 1e-12)
    );
    let Control::Increment(u) = &stream.steps[1].controls[0] else {
        panic!("increment control")
    };
    assert!(u.delta.approx_eq(
        &Se2::new(0.5 * 0.5f64.cos(), -0.5 * 0.5f64.sin(), 0.0),
        1e-12
    ));
    // The scan odometry cannot be asked for when a scan has none.
    let options = CarmenStreamOptions {
        odometry: Some(OdometrySource::ScanOdometry),
        ..CarmenStreamOptions::default()
    };
    let e = log.to_stream(&options).expect_err("RAWLASER1 has no pose");
    assert!(e.to_string().contains("t.clf:2:1"), "{e}");
}

#[test]
fn the_stream_carries_odometry_increments_and_every_scan() {
    let log = read(&small_log()).expect("reads");
    let stream = log
        .to_stream(&CarmenStreamOptions::default())
        .expect("stream");
    assert_eq!(stream.steps.len(), 3);
    assert!(stream.sensor.is_none());
    assert_eq!(stream.initial_time, 100.5);
    assert_eq!(stream.initial_pose, Se2::new(0.0, 0.0, 0.0));
    let odom = [
        Se2::new(0.0, 0.0, 0.0),
        Se2::new(1.0, 0.5, 0.2),
        Se2::new(1.8, 1.1, -3.0),
    ];
    let mut pose = stream.initial_pose;
    for (k, step) in stream.steps.iter().enumerate() {
        assert_eq!(step.time, log.scans[k].ipc_timestamp);
        assert_eq!(step.scan.as_ref(), Some(&log.scans[k].scan));
        let Control::Increment(u) = &step.controls[0] else {
            panic!("increment control")
        };
        pose = pose.compose(&u.delta);
        assert!(pose.approx_eq(&odom[k], 1e-12), "step {k}");
    }
    // ODOM messages as the source: held at the last message after its span.
    let options = CarmenStreamOptions {
        odometry: Some(OdometrySource::OdomMessages),
        range_max: Some(20.0),
        ..CarmenStreamOptions::default()
    };
    let stream = log.to_stream(&options).expect("stream");
    let first = stream.steps[0].scan.as_ref().expect("scan");
    assert_eq!(first.geometry.range_max, 20.0);
    assert!(
        stream
            .initial_pose
            .approx_eq(&Se2::new(0.5, 0.0, 0.05), 1e-12)
    );
}

#[test]
fn gzip_is_read_transparently() {
    let dir = std::env::temp_dir().join(format!("diptych-carmen-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join("log.clf.gz");
    let mut encoder = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    encoder.write_all(small_log().as_bytes()).expect("compress");
    std::fs::write(&path, encoder.finish().expect("finish")).expect("write");
    let zipped = read_carmen_file(&path, &CarmenReadOptions::default()).expect("reads gzip");
    let plain = read(&small_log()).expect("reads");
    assert_eq!(zipped.scans, plain.scans);
    assert_eq!(zipped.text, plain.text);
    let mut truncated = std::fs::read(&path).expect("read");
    truncated.truncate(truncated.len() / 2);
    let e = read_carmen(&truncated, &path, &CarmenReadOptions::default()).expect_err("truncated");
    assert!(e.to_string().contains("gzip"), "{e}");
    std::fs::remove_dir_all(&dir).expect("clean up");
}

#[test]
fn every_bad_line_names_file_line_and_what() {
    let good = flaser(180, |_| 1.0, [0.0; 3], [0.0; 3], 1.0);
    // One range too few for the beam count.
    let short = good.replacen(" 1.00", "", 1);
    let e = parse_error(&format!("# c\n{short}\n"));
    assert_eq!(e.line, 2);
    assert_eq!(e.expected, "191 fields for 180 beams");
    assert_eq!(e.found, "190 fields");
    // A range that is not a number, NaN, infinite or negative.
    for (bad, expected) in [
        ("x", "a finite range (m)"),
        ("nan", "a finite range (m)"),
        ("inf", "a finite range (m)"),
        ("-1.5", "a non-negative range (m)"),
    ] {
        let text = good.replacen(" 1.00", &format!(" {bad}"), 1);
        let e = parse_error(&text);
        assert_eq!(
            (e.line, e.column, e.expected.as_str()),
            (1, 12, expected),
            "{bad}"
        );
        assert!(e.to_string().starts_with("t.clf:1:12:"), "{e}");
    }
    // A beam count that is not one.
    let e = parse_error("FLASER many 1 2\n");
    assert_eq!(
        (e.column, e.expected.as_str()),
        (8, "a positive beam count")
    );
    // A non-numeric timestamp and a bad ODOM line.
    let text = good.replace(" 1.000000 host", " noon host");
    assert_eq!(parse_error(&text).expected, "an ipc_timestamp (s)");
    let e = parse_error("ODOM 1 2 x 0 0 0 1 h 1\n");
    assert_eq!((e.line, e.column), (1, 10));
    let e = parse_error("ODOM 1 2 3 0 0 0 1 h 1 extra\n");
    assert_eq!(e.expected, "end of line");
    // A PARAM that the reader uses must be a number.
    let e = parse_error(&format!("PARAM robot_frontlaser_offset wide h 0\n{good}\n"));
    assert_eq!((e.line, e.column, e.found.as_str()), (1, 31, "wide"));
    // ROBOTLASER1 with a remission count that does not fit the line.
    let e = parse_error("ROBOTLASER1 0 -1 2 0.5 30 0.01 0 2 1 1 3 7 0 0 0 0 0 0 0 0 0 0 0 1 h 1\n");
    assert_eq!(e.expected, "17 fields after 3 remissions");
    // Nothing in the file.
    assert!(matches!(
        read("# only a comment\n"),
        Err(DatasetError::Empty { .. })
    ));
    // Not UTF-8.
    let e = read_carmen(
        b"ODOM 1\n\xff",
        Path::new("t"),
        &CarmenReadOptions::default(),
    );
    assert!(matches!(e, Err(DatasetError::Parse(p)) if p.line == 2 && p.expected == "UTF-8 text"));
}

#[test]
fn scan_times_must_increase_for_a_stream() {
    let a = flaser(180, |_| 1.0, [0.0; 3], [0.0; 3], 5.0);
    let b = flaser(180, |_| 1.0, [0.0; 3], [0.0; 3], 4.0);
    let c = flaser(180, |_| 1.0, [0.0; 3], [0.0; 3], 5.0);
    for second in [b, c] {
        let log = read(&format!("{a}\n# gap\n{second}\n")).expect("the reader accepts any time");
        let e = log
            .to_stream(&CarmenStreamOptions::default())
            .expect_err("a time going backwards or repeated");
        let text = e.to_string();
        assert!(text.starts_with("t.clf:3:1:"), "{text}");
        assert!(text.contains("the scan of line 1"), "{text}");
    }
}

#[test]
fn a_corrected_log_round_trips() {
    let log = read(&small_log()).expect("reads");
    // The log's own poses: the same log back.
    let own: Vec<Se2> = log
        .scans
        .iter()
        .map(|s| s.robot_pose().expect("pose"))
        .collect();
    let again = read(&log.write_corrected(&own).expect("writes")).expect("reads back");
    assert_eq!(again.odometry, log.odometry);
    assert_eq!(again.skipped, log.skipped);
    assert_eq!(again.params, log.params);
    for (a, b) in again.scans.iter().zip(&log.scans) {
        assert_eq!(
            (a.line, &a.scan, a.odometry_pose),
            (b.line, &b.scan, b.odometry_pose)
        );
        assert!(
            a.laser_pose
                .expect("pose")
                .approx_eq(&b.laser_pose.expect("pose"), 1e-12)
        );
    }
    assert_eq!(
        again
            .to_stream(&CarmenStreamOptions::default())
            .expect("stream"),
        log.to_stream(&CarmenStreamOptions::default())
            .expect("stream")
    );
    // An estimate: read back as the scans' robot poses, all else unchanged.
    let estimate: Vec<Se2> = (0..3)
        .map(|k| Se2::new(k as f64, -2.0, 0.3 * k as f64 - 3.0))
        .collect();
    let dir = std::env::temp_dir().join(format!("diptych-corrected-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join("corrected.clf");
    log.write_corrected_file(&path, &estimate).expect("writes");
    let corrected = read_carmen_file(&path, &CarmenReadOptions::default()).expect("reads back");
    let trajectory = corrected.pose_trajectory().expect("poses");
    for (k, (t, p)) in trajectory.iter().enumerate() {
        assert_eq!(*t, log.scans[k].ipc_timestamp);
        assert!(p.approx_eq(&estimate[k], 1e-12), "scan {k}: {p:?}");
    }
    let lines = |text: &str| text.lines().map(str::to_string).collect::<Vec<_>>();
    let (before, after) = (lines(&log.text), lines(&corrected.text));
    assert_eq!(before.len(), after.len());
    let changed: Vec<usize> = (0..before.len())
        .filter(|&i| before[i] != after[i])
        .map(|i| i + 1)
        .collect();
    assert_eq!(changed, vec![4, 7, 10], "only the scan lines change");
    // One pose per scan, or nothing is written.
    let e = log
        .write_corrected_file(&path, &estimate[..2])
        .expect_err("too few poses");
    assert!(e.to_string().contains("2 poses for 3 scans"), "{e}");
    let still = read_carmen_file(&path, &CarmenReadOptions::default()).expect("old file intact");
    assert_eq!(still.text, corrected.text);
    std::fs::remove_dir_all(&dir).expect("clean up");
}

#[test]
fn a_scan_pose_source_uses_the_pose_field_less_the_mount() {
    let log = read(&small_log()).expect("reads");
    let options = CarmenStreamOptions {
        odometry: Some(OdometrySource::ScanPose),
        ..CarmenStreamOptions::default()
    };
    let stream = log.to_stream(&options).expect("stream");
    let expected = log.scans[0].robot_pose().expect("pose");
    assert!(stream.initial_pose.approx_eq(&expected, 1e-15));
    let mount = log.scans[0].scan.geometry.mount;
    assert!(
        expected
            .compose(&mount)
            .approx_eq(&log.scans[0].laser_pose.expect("pose"), 1e-12)
    );
    assert!(
        mount
            .inverse()
            .compose(&mount)
            .approx_eq(&Se2::identity(), 1e-15)
    );
}

#[test]
fn robotlaser1_lines_are_corrected_in_their_laser_pose_and_param_limits_apply() {
    let ranges = ["2.0"; 3].join(" ");
    let text = format!(
        "PARAM robot_front_laser_max 7.5 h 0\n\
         ROBOTLASER1 0 -1.0 2.0 1.0 30.0 0.01 0 3 {ranges} 0 0.1 0 0 0 0 0 0 0 0 0 0 5.0 h 0\n\
         FLASER 3 1 2 3 0 0 0 0 0 0 6.0 h 1\n"
    );
    let log = read(&text).expect("reads");
    // The message's own maximum wins over the PARAM; the FLASER gets the PARAM.
    assert_eq!(log.scans[0].scan.geometry.range_max, 30.0);
    assert_eq!(log.scans[1].scan.geometry.range_max, 7.5);
    let mount = log.scans[0].scan.geometry.mount;
    assert!(mount.approx_eq(&Se2::new(0.1, 0.0, 0.0), 1e-12));
    let estimate = [Se2::new(1.0, 2.0, FRAC_PI_2), Se2::new(3.0, 4.0, 0.5)];
    let corrected = read(&log.write_corrected(&estimate).expect("writes")).expect("reads back");
    let a = &corrected.scans[0];
    // The laser pose is the estimate with the mount: 0.1 m along +y; the
    // robot pose is the estimate, so that the mount is kept.
    assert!(
        a.laser_pose
            .expect("pose")
            .approx_eq(&Se2::new(1.0, 2.1, FRAC_PI_2), 1e-12)
    );
    assert!(
        a.odometry_pose
            .expect("robot pose")
            .approx_eq(&estimate[0], 1e-12)
    );
    assert!(a.scan.geometry.mount.approx_eq(&mount, 1e-12));
    let trajectory = corrected.pose_trajectory().expect("poses");
    for (k, (_, p)) in trajectory.iter().enumerate() {
        assert!(p.approx_eq(&estimate[k], 1e-12), "scan {k}");
    }
}
