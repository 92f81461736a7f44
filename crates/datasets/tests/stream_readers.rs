//! The raw Victoria Park and MRCLAM readers on the embedded data and on
//! broken inputs.

use diptych_core::Stream;
use diptych_datasets::mrclam::{MrclamText, interpolate_pose, parse_mrclam, read_mrclam_dir};
use diptych_datasets::stream_embedded::{
    EMBEDDED_STREAMS, embedded_stream, mrclam7_robot1_text, victoria_park_text,
};
use diptych_datasets::victoria::{
    ENCODER_OFFSET, VictoriaParkText, WHEELBASE, parse_victoria_park, read_victoria_park_dir,
};
use diptych_datasets::{DatasetError, ParseError};
use diptych_geometry::Se2;
use diptych_models::{AckermannControl, Control, VelocityControl, wrap_angle};
use std::path::Path;

fn victoria() -> Stream {
    match embedded_stream("victoria-park-raw") {
        Some(Ok(s)) => s,
        other => panic!("embedded Victoria Park: {other:?}"),
    }
}

fn mrclam() -> Stream {
    match embedded_stream("mrclam7-r1") {
        Some(Ok(s)) => s,
        other => panic!("embedded MRCLAM: {other:?}"),
    }
}

fn parse_error(result: Result<impl std::fmt::Debug, DatasetError>) -> ParseError {
    match result {
        Err(DatasetError::Parse(e)) => e,
        other => panic!("expected a parse error, got {other:?}"),
    }
}

#[test]
fn victoria_park_counts() {
    let s = victoria();
    s.validate().expect("valid stream");
    assert_eq!(s.steps.len(), 7249);
    let observations: usize = s.steps.iter().map(|st| st.observations.len()).sum();
    assert_eq!(observations, 52974);
    assert_eq!(
        s.steps
            .iter()
            .filter(|st| st.observations.is_empty())
            .count(),
        19
    );
    let truth = s.truth.as_ref().expect("GPS truth");
    assert_eq!(truth.positions.len(), 4466);
    assert_eq!(truth.poses.len(), s.steps.len() + 1);
    assert!(truth.poses.iter().all(Option::is_none));
    assert!(
        s.steps
            .iter()
            .flat_map(|st| &st.observations)
            .all(|o| o.landmark.is_none())
    );
    assert!(
        (s.initial_pose.x() + 67.6493).abs() < 1e-3 && (s.initial_pose.y() + 41.7142).abs() < 1e-3
    );
    assert!((s.initial_pose.theta() - 35.5_f64.to_radians()).abs() < 1e-12);
}

#[test]
fn victoria_park_controls_cover_time_and_distance() {
    let s = victoria();
    let mut distance = 0.0;
    let mut duration = 0.0;
    for u in s.steps.iter().flat_map(|st| &st.controls) {
        let Control::Ackermann(AckermannControl {
            speed,
            steering,
            dt,
        }) = *u
        else {
            panic!("not an Ackermann control: {u:?}");
        };
        assert!(dt > 0.0 && dt <= 0.025 + 1e-9, "piece of {dt} s");
        distance += (speed / (1.0 - steering.tan() * ENCODER_OFFSET / WHEELBASE)).abs() * dt;
        duration += dt;
    }
    // Controls start at 21.940 s (the first scan, at 21.819 s, sees a car at rest).
    let last = s.steps.last().map_or(0.0, |st| st.time);
    assert!(
        (duration - (last - 21.940)).abs() < 1e-6,
        "controls cover {duration} s"
    );
    // The dataset note: odometry distance 4026.9 m up to 1570.54 s; the car is still after the last scan.
    assert!((distance - 4026.9).abs() < 1.0, "distance {distance}");
    for st in &s.steps {
        for o in &st.observations {
            assert!(
                o.z.x > 1.0 && o.z.x < 75.5 && o.z.y.abs() <= std::f64::consts::FRAC_PI_2 + 1e-12
            );
        }
    }
}

#[test]
fn victoria_park_dead_reckoning_matches_the_dataset_note() {
    let s = victoria();
    let end = *s.dead_reckoning().last().expect("a pose");
    // The dataset note integrates the same model (Euler, 25 ms) to (-166.9, -234.8).
    assert!(
        (end.x() + 166.9).abs() < 1.0 && (end.y() + 234.8).abs() < 1.0,
        "end {end:?}"
    );
    let truth = s.truth.as_ref().expect("truth");
    let (_, gps_end) = truth.positions.last().expect("a fix");
    let drift = (end.translation - gps_end).norm();
    assert!((drift - 199.0).abs() < 3.0, "drift {drift}");
}

#[test]
fn mrclam_counts_and_associations() {
    let text = mrclam7_robot1_text();
    let read = parse_mrclam(&text, Path::new("mrclam7"), 1).expect("reads");
    let c = read.counts;
    assert_eq!(c.measurement_rows, 3228);
    assert_eq!(c.landmark_sightings, 2578);
    assert_eq!(c.robot_sightings, 650);
    assert_eq!(c.unknown_barcodes, 0);
    let s = read.stream;
    s.validate().expect("valid stream");
    let observations: Vec<_> = s.steps.iter().flat_map(|st| &st.observations).collect();
    assert_eq!(observations.len(), 2578 - c.before_start);
    assert!(
        observations
            .iter()
            .all(|o| o.landmark.is_some_and(|id| (6..=20).contains(&id)))
    );
    let truth = s.truth.as_ref().expect("truth");
    assert_eq!(truth.landmarks.len(), 15);
    assert_eq!(truth.associations.len(), s.steps.len());
    assert!(truth.poses.iter().all(Option::is_some));
    // First odometry at 1248446188.323, first ground truth at 1248446182.116.
    assert!((s.initial_time - 6.207).abs() < 1e-5);
    let times: Vec<f64> = s.steps.iter().map(|st| st.time).collect();
    assert!(
        times.windows(2).all(|w| w[0] < w[1]),
        "one step per distinct time"
    );
}

#[test]
fn mrclam_measurements_agree_with_vicon() {
    let s = mrclam();
    let truth = s.truth.as_ref().expect("truth");
    let (mut range2, mut bearing2, mut n) = (0.0, 0.0, 0.0);
    for (k, st) in s.steps.iter().enumerate() {
        let pose = truth.poses[k + 1].expect("truth pose");
        for o in &st.observations {
            let l = truth.landmarks[&o.landmark.expect("known")];
            let d = pose.inverse_act(&l);
            range2 += (o.z.x - d.norm()).powi(2);
            bearing2 += wrap_angle(o.z.y - d.y.atan2(d.x)).powi(2);
            n += 1.0;
        }
    }
    let (rms_range, rms_bearing) = ((range2 / n).sqrt(), (bearing2 / n).sqrt());
    assert!(
        rms_range < s.landmark_sensor().expect("landmark sensor").covariance[(0, 0)].sqrt(),
        "range rms {rms_range}"
    );
    assert!(
        rms_bearing < s.landmark_sensor().expect("landmark sensor").covariance[(1, 1)].sqrt(),
        "bearing rms {rms_bearing}"
    );
}

#[test]
fn mrclam_dead_reckoning_drifts_as_documented() {
    let s = mrclam();
    let path = s.dead_reckoning();
    let truth = s.truth.as_ref().expect("truth");
    let end = (path.last().expect("pose").translation
        - truth
            .poses
            .last()
            .and_then(|p| *p)
            .expect("truth")
            .translation)
        .norm();
    // The dataset note: Euler integration ends 5.21 m off after 900 s.
    assert!((end - 5.2).abs() < 0.5, "end error {end}");
}

#[test]
fn interpolation_is_linear_and_takes_the_short_arc() {
    let samples = [
        (0.0, Se2::new(0.0, 0.0, 3.0)),
        (2.0, Se2::new(2.0, -4.0, -3.0)),
    ];
    let mid = interpolate_pose(&samples, 1.0).expect("inside");
    assert!((mid.x() - 1.0).abs() < 1e-12 && (mid.y() + 2.0).abs() < 1e-12);
    // 3 rad to -3 rad the short way crosses pi.
    assert!(
        (mid.theta().abs() - std::f64::consts::PI).abs() < 1e-9,
        "theta {}",
        mid.theta()
    );
    assert_eq!(interpolate_pose(&samples, 2.0), Some(samples[1].1));
    assert!(
        interpolate_pose(&samples, -0.1).is_none() && interpolate_pose(&samples, 2.1).is_none()
    );
}

const CONTROLS: &str = "t_s,speed_mps,steering_rad\n1.000,1.0,0.0\n1.025,1.0,0.1\n1.050,1.0,0.0\n";
const SCANS: &str = "scan,t_s,n_detections\n0,1.010,1\n1,1.040,0\n";
const OBSERVATIONS: &str =
    "scan,t_s,range_m,bearing_rad,diameter_m\n0,1.010,10.0,1.5707963267948966,0.3\n";
const GPS: &str = "t_s,x_m,y_m\n0.9,5.0,6.0\n";

fn tiny_victoria() -> VictoriaParkText<'static> {
    VictoriaParkText {
        controls: CONTROLS,
        scans: SCANS,
        observations: OBSERVATIONS,
        gps: GPS,
    }
}

#[test]
fn victoria_park_splits_controls_at_scan_times() {
    let s = parse_victoria_park(&tiny_victoria(), Path::new("vp")).expect("reads");
    assert_eq!(s.initial_time, 1.0);
    let dts: Vec<Vec<f64>> = s
        .steps
        .iter()
        .map(|st| {
            st.controls
                .iter()
                .map(|u| match u {
                    Control::Ackermann(AckermannControl { dt, .. }) => *dt,
                    _ => f64::NAN,
                })
                .collect()
        })
        .collect();
    assert_eq!(dts.len(), 2);
    assert_eq!(dts[0].len(), 1);
    assert!((dts[0][0] - 0.010).abs() < 1e-12);
    assert_eq!(dts[1].len(), 2);
    assert!((dts[1][0] - 0.015).abs() < 1e-12 && (dts[1][1] - 0.015).abs() < 1e-12);
    assert_eq!(
        s.steps[0].observations[0].z.y, 0.0,
        "straight ahead is bearing 0"
    );
    assert_eq!(s.initial_pose.translation, nalgebra::Vector2::new(5.0, 6.0));
}

#[test]
fn victoria_park_bad_inputs_name_file_and_line() {
    let mut t = tiny_victoria();
    let bad_number = "t_s,speed_mps,steering_rad\n1.000,1.0,0.0\n1.025,fast,0.1\n";
    t.controls = bad_number;
    let e = parse_error(parse_victoria_park(&t, Path::new("vp")));
    assert!(e.file.ends_with("controls.csv"));
    assert_eq!((e.line, e.column, e.found.as_str()), (3, 7, "fast"));

    let mut t = tiny_victoria();
    t.gps = "t_s,x_m,y_m\n0.9,5.0\n";
    let e = parse_error(parse_victoria_park(&t, Path::new("vp")));
    assert!(e.file.ends_with("gps.csv"));
    assert_eq!((e.line, e.column, e.found.as_str()), (2, 8, "end of line"));

    let mut t = tiny_victoria();
    t.scans = "scan,t_s,n_detections\n0,1.010,1\n1,1.005,0\n";
    let e = parse_error(parse_victoria_park(&t, Path::new("vp")));
    assert!(e.file.ends_with("scans.csv"));
    assert_eq!((e.line, e.column), (3, 3));

    let mut t = tiny_victoria();
    t.observations = "scan,t_s,range,bearing_rad,diameter_m\n";
    let e = parse_error(parse_victoria_park(&t, Path::new("vp")));
    assert!(e.file.ends_with("observations.csv"));
    assert_eq!(e.line, 1);

    let mut t = tiny_victoria();
    t.scans = "scan,t_s,n_detections\n0,1.010,2\n1,1.040,0\n";
    let e = parse_error(parse_victoria_park(&t, Path::new("vp")));
    assert!(e.file.ends_with("scans.csv"));
    assert_eq!(e.line, 2);
}

const BARCODES: &str = "# subject barcode\n1 5\n6 61\n7 54\n";
const LANDMARKS: &str = "# landmarks\n6 1.0 0.0 0.001 0.001\n7 0.0 2.0 0.001 0.001\n";
const ODOMETRY: &str = "# odometry\n100.0 0.1 0.0\n100.5 0.1 0.2\n";
const MEASUREMENTS: &str =
    "# measurements\n100.2 61 0.9 0.0\n100.2 5 1.0 0.1\n100.7 99 1.0 0.1\n100.8 54 1.9 1.5\n";
const GROUNDTRUTH: &str = "# truth\n99.0 0.0 0.0 0.0\n101.0 0.2 0.0 0.2\n";

fn tiny_mrclam() -> MrclamText<'static> {
    MrclamText {
        barcodes: BARCODES,
        landmarks: LANDMARKS,
        odometry: ODOMETRY,
        measurements: MEASUREMENTS,
        groundtruth: GROUNDTRUTH,
    }
}

#[test]
fn mrclam_drops_robots_and_unknown_barcodes() {
    let read = parse_mrclam(&tiny_mrclam(), Path::new("m"), 1).expect("reads");
    assert_eq!(read.counts.robot_sightings, 1);
    assert_eq!(read.counts.unknown_barcodes, 1);
    assert_eq!(read.counts.landmark_sightings, 2);
    let s = read.stream;
    assert_eq!(s.steps.len(), 3, "one step per distinct measurement time");
    assert_eq!(s.steps[0].observations.len(), 1);
    assert_eq!(s.steps[0].observations[0].landmark, Some(6));
    assert!(
        s.steps[1].observations.is_empty(),
        "only an unknown barcode was seen"
    );
    assert_eq!(s.steps[2].observations[0].landmark, Some(7));
    assert!((s.initial_time - 1.0).abs() < 1e-12);
    // Controls of step 3 (100.7 .. 100.8 s): the second odometry row for 0.1 s.
    match s.steps[2].controls.as_slice() {
        [Control::Velocity(VelocityControl { v, omega, dt })] => {
            assert_eq!((*v, *omega), (0.1, 0.2));
            assert!((dt - 0.1).abs() < 1e-9);
        }
        other => panic!("controls {other:?}"),
    }
    let truth = s.truth.expect("truth");
    let p = truth.poses[0].expect("initial truth");
    assert!((p.x() - 0.1).abs() < 1e-12 && (p.theta() - 0.1).abs() < 1e-12);
}

#[test]
fn mrclam_bad_inputs_name_file_and_line() {
    let mut t = tiny_mrclam();
    t.odometry = "# odometry\n100.0 0.1 0.0\n100.5 0.1 x0.2\n";
    let e = parse_error(parse_mrclam(&t, Path::new("m"), 1));
    assert!(e.file.ends_with("Robot1_Odometry.dat"));
    assert_eq!((e.line, e.column, e.found.as_str()), (3, 11, "x0.2"));

    let mut t = tiny_mrclam();
    t.groundtruth = "# truth\n99.0 0.0 0.0 0.0\n98.0 0.2 0.0 0.2\n";
    let e = parse_error(parse_mrclam(&t, Path::new("m"), 1));
    assert!(e.file.ends_with("Robot1_Groundtruth.dat"));
    assert_eq!(e.line, 3);

    let mut t = tiny_mrclam();
    t.measurements = "# m\n100.2 61 0.9\n";
    let e = parse_error(parse_mrclam(&t, Path::new("m"), 1));
    assert!(e.file.ends_with("Robot1_Measurement.dat"));
    assert_eq!((e.line, e.found.as_str()), (2, "end of line"));
}

#[test]
fn readers_read_directories() {
    let dir = std::env::temp_dir().join(format!("diptych-readers-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let t = tiny_mrclam();
    for (name, text) in [
        ("Barcodes.dat", t.barcodes),
        ("Landmark_Groundtruth.dat", t.landmarks),
        ("Robot3_Odometry.dat", t.odometry),
        ("Robot3_Measurement.dat", t.measurements),
        ("Robot3_Groundtruth.dat", t.groundtruth),
        ("controls.csv", CONTROLS),
        ("scans.csv", SCANS),
        ("observations.csv", OBSERVATIONS),
        ("gps.csv", GPS),
    ] {
        std::fs::write(dir.join(name), text).expect("write");
    }
    let read = read_mrclam_dir(&dir, 3).expect("robot 3");
    assert_eq!(read.stream.name, "mrclam7-r3");
    assert_eq!(read.stream, parse_mrclam(&t, &dir, 3).expect("text").stream);
    assert!(matches!(
        read_mrclam_dir(&dir, 4),
        Err(DatasetError::Io { .. })
    ));
    let vp = read_victoria_park_dir(&dir).expect("victoria park");
    assert_eq!(vp.steps.len(), 2);
    std::fs::remove_dir_all(&dir).expect("clean up");
}

#[test]
fn embedded_list_matches_loader() {
    for (name, _) in EMBEDDED_STREAMS {
        assert!(embedded_stream(name).is_some(), "{name}");
    }
    assert!(embedded_stream("no-such-stream").is_none());
    assert_eq!(victoria_park_text().controls.lines().count(), 61946);
}
