//! Laser logs by name: simulated, embedded, CARMEN and bag files.

use diptych_datasets::laser_source::{LaserSourceOptions, is_laser_spec, open_laser};

#[test]
fn every_kind_of_laser_source_opens() {
    let options = LaserSourceOptions::default();
    let sim = open_laser("sim:room", &options).expect("simulated");
    assert_eq!(sim.format, "simulated");
    assert!(sim.stream.truth.is_some());
    assert!(!sim.relations.expect("truth relations").is_empty());
    let intel = open_laser("intel", &options).expect("embedded");
    assert_eq!(
        (intel.format, intel.stream.steps.len()),
        ("embedded", 13631)
    );
    assert_eq!(intel.relations.expect("relations").len(), 2984);
    let dir = std::env::temp_dir().join(format!("diptych-laser-source-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join("two.clf");
    let ranges = vec!["1.0"; 181].join(" ");
    std::fs::write(
        &path,
        format!(
            "FLASER 181 {ranges} 0 0 0 0 0 0 1.0 h 0\nFLASER 181 {ranges} 1 0 0 1 0 0 2.0 h 1\n"
        ),
    )
    .expect("write");
    let carmen = open_laser(path.to_str().expect("utf-8"), &options).expect("carmen");
    assert_eq!((carmen.format, carmen.stream.steps.len()), ("carmen", 2));
    assert!(carmen.relations.is_none());
    std::fs::write(&path, b"#ROSBAG V2.0\n").expect("write");
    let e = open_laser(path.to_str().expect("utf-8"), &options).expect_err("an empty bag");
    assert!(e.to_string().contains("no sensor_msgs/LaserScan"), "{e}");
    for bad in ["sim:nowhere", "no-such-log"] {
        let e = open_laser(bad, &options).expect_err("unknown");
        assert!(
            e.to_string().contains("nowhere") || e.to_string().contains("neither"),
            "{e}"
        );
    }
    std::fs::remove_dir_all(&dir).expect("clean up");
}

#[test]
fn laser_specs_are_told_from_landmark_and_graph_inputs() {
    for laser in ["sim:corridor-loop", "sim:room", "intel"] {
        assert!(is_laser_spec(laser), "{laser}");
    }
    for other in [
        "sim:loop",
        "sim:nowhere",
        "victoria-park-raw",
        "no-such-log",
    ] {
        assert!(!is_laser_spec(other), "{other}");
    }
    let dir = std::env::temp_dir().join(format!("diptych-laser-spec-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    for (name, text, laser) in [
        ("a.clf", "# a comment\n\nODOM 0 0 0 0 0 0 1.0 h 0\n", true),
        ("b.bag", "#ROSBAG V2.0\n", true),
        ("c.g2o", "VERTEX_SE2 0 0 0 0\n", false),
    ] {
        let path = dir.join(name);
        std::fs::write(&path, text).expect("write");
        assert_eq!(
            is_laser_spec(path.to_str().expect("utf-8")),
            laser,
            "{name}"
        );
    }
    std::fs::remove_dir_all(&dir).expect("clean up");
}
