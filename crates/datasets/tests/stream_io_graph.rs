//! The stream file format and the stream-to-pose-graph conversion.

use diptych_core::stream_graph::stream_to_pose_graph;
use diptych_core::{FactorKind, Stream, Value, VarId};
use diptych_datasets::DatasetError;
use diptych_datasets::simulator::{SimConfig, SimWorld, simulate};
use diptych_datasets::stream_embedded::embedded_stream;
use diptych_datasets::stream_io::{read_stream, stream_from_json, stream_to_json, write_stream};
use diptych_geometry::LieGroup;
use std::path::Path;

fn sim(config: SimConfig) -> Stream {
    simulate(&config).expect("valid configuration")
}

#[test]
fn stream_file_round_trip_is_exact() {
    let stream = sim(SimConfig::default());
    let path = std::env::temp_dir().join(format!("diptych-stream-{}.json", std::process::id()));
    write_stream(&path, &stream).expect("written");
    let back = read_stream(&path).expect("read back");
    assert_eq!(back, stream);
    std::fs::remove_file(&path).expect("clean up");
    let text = stream_to_json(&stream).expect("json");
    assert!(text.starts_with(r#"{"format":"diptych-stream","version":1,"#));
}

#[test]
fn stream_file_errors_are_typed() {
    let file = Path::new("s.json");
    let wrong_format = r#"{"format": "g2o", "version": 1, "stream": {}}"#;
    assert!(matches!(
        stream_from_json(wrong_format, file),
        Err(DatasetError::Unrecognised(_))
    ));
    let wrong_version = r#"{"format": "diptych-stream", "version": 2, "stream": {}}"#;
    assert!(matches!(
        stream_from_json(wrong_version, file),
        Err(DatasetError::Unrecognised(_))
    ));
    let broken = "{\"format\": \"diptych-stream\",\n \"version\": 1,\n \"stream\": {\"name\": 3}}";
    match stream_from_json(broken, file) {
        Err(DatasetError::Parse(e)) => {
            assert_eq!(e.file, file);
            assert_eq!(e.line, 3);
        }
        other => panic!("expected a parse error, got {other:?}"),
    }
    let mut stream = sim(SimConfig::default());
    stream.steps[3].time = f64::NAN;
    assert!(matches!(
        stream_to_json(&stream),
        Err(DatasetError::Invalid { .. })
    ));
    let missing = std::env::temp_dir()
        .join("diptych-no-such-dir")
        .join("s.json");
    assert!(matches!(
        write_stream(&missing, &sim(SimConfig::default())),
        Err(DatasetError::Io { .. })
    ));
}

#[test]
fn noise_free_stream_graph_sits_at_the_truth() {
    let stream = sim(SimConfig {
        world: SimWorld::from_name("figure8").expect("preset"),
        noise_scale: 0.0,
        measurement_noise_scale: 0.0,
        clutter_rate: 0.0,
        ..SimConfig::default()
    });
    let graph = stream_to_pose_graph(&stream).expect("graph");
    let truth = graph.ground_truth.as_ref().expect("truth");
    let observations: usize = stream.steps.iter().map(|s| s.observations.len()).sum();
    assert_eq!(graph.factors.len(), 1 + stream.steps.len() + observations);
    for (var, value) in &graph.values {
        match (value, &truth[var]) {
            (Value::Pose2(a), Value::Pose2(b)) => assert!(a.local(b).norm() < 1e-9, "{var:?}"),
            (Value::Point2(a), Value::Point2(b)) => assert!((a - b).norm() < 1e-9, "{var:?}"),
            other => panic!("{other:?}"),
        }
    }
    let pose = |k: &VarId| match truth[k] {
        Value::Pose2(p) => p,
        _ => panic!("not a pose"),
    };
    for f in &graph.factors {
        if let FactorKind::Between2 {
            from,
            to,
            z,
            information,
        } = &f.kind
        {
            assert!(z.local(&pose(from).between(&pose(to))).norm() < 1e-9);
            assert!(information.iter().all(|x| x.is_finite()));
            assert!(
                information.cholesky().is_some(),
                "positive definite information"
            );
        }
    }
}

#[test]
fn real_streams_convert() {
    let mrclam = embedded_stream("mrclam7-r1")
        .expect("listed")
        .expect("reads");
    let graph = stream_to_pose_graph(&mrclam).expect("graph");
    let landmarks = graph
        .values
        .keys()
        .filter(|v| matches!(v, VarId::Landmark(_)))
        .count();
    assert_eq!(landmarks, 15);
    let ranges = graph
        .factors
        .iter()
        .filter(|f| matches!(f.kind, FactorKind::RangeBearing2 { .. }))
        .count();
    assert_eq!(
        ranges,
        mrclam
            .steps
            .iter()
            .map(|s| s.observations.len())
            .sum::<usize>()
    );
    // Landmarks are initialised from one observation made from the dead-reckoned
    // pose, which drifts up to about 5 m over the run.
    let truth = graph.ground_truth.as_ref().expect("truth");
    let worst = graph
        .values
        .iter()
        .filter_map(|(var, value)| match (value, truth.get(var)) {
            (Value::Point2(a), Some(Value::Point2(b))) => Some((a - b).norm()),
            _ => None,
        })
        .fold(0.0, f64::max);
    assert!(
        worst > 0.0 && worst < 8.0,
        "worst initial landmark error {worst}"
    );
    let victoria = embedded_stream("victoria-park-raw")
        .expect("listed")
        .expect("reads");
    let graph = stream_to_pose_graph(&victoria).expect("graph");
    assert_eq!(
        graph.factors.len(),
        1 + victoria.steps.len(),
        "no associated observations"
    );
    assert_eq!(graph.values.len(), victoria.steps.len() + 1);
    assert!(graph.ground_truth.is_none(), "GPS fixes are not pose truth");
}
