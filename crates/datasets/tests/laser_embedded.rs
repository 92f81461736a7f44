//! The embedded Intel laser log and its relations.

use diptych_datasets::carmen::{CarmenStreamOptions, ScanMessage};
use diptych_datasets::embedded::{self, EmbeddedKind};

#[test]
fn intel_reads_as_a_laser_log_with_its_relations() {
    let (log, relations) = embedded::read_laser_log("intel").expect("reads");
    assert_eq!(log.scans.len(), 13631);
    assert_eq!(log.odometry.len(), 26915);
    assert!(log.skipped.is_empty(), "{:?}", log.skipped);
    assert_eq!(relations.len(), 2984);
    let first = &log.scans[0];
    assert_eq!(first.message, ScanMessage::Flaser);
    assert_eq!(first.scan.ranges.len(), 180);
    // CARMEN's convention for 180 beams, and 81.83 (SICK's no return) at
    // range_max by the saturation rule.
    assert!((first.scan.geometry.angle_min - (-89.5f64).to_radians()).abs() < 1e-12);
    assert_eq!(first.scan.geometry.range_max, 81.83);
    let duration = log.scans[log.scans.len() - 1].ipc_timestamp - first.ipc_timestamp;
    assert!((duration - 2691.3).abs() < 0.1, "{duration}");
    // Every relation time is a scan time exactly.
    let times: Vec<f64> = log.scans.iter().map(|s| s.ipc_timestamp).collect();
    for r in &relations {
        for t in [r.t1, r.t2] {
            assert!(
                times.binary_search_by(|s| s.total_cmp(&t)).is_ok(),
                "line {}: {t}",
                r.line
            );
        }
    }
    let stream = log
        .to_stream(&CarmenStreamOptions::default())
        .expect("stream");
    assert_eq!(stream.steps.len(), 13631);
    assert_eq!(stream.initial_time, first.ipc_timestamp);
}

#[test]
fn the_laser_registry_is_separate_from_the_graph_registry() {
    assert!(embedded::laser_log("intel").is_some());
    assert!(embedded::graph("intel").is_some());
    let kinds: Vec<EmbeddedKind> = embedded::list()
        .iter()
        .filter(|i| i.name == "intel")
        .map(|i| i.kind)
        .collect();
    assert_eq!(kinds, vec![EmbeddedKind::Graph, EmbeddedKind::LaserLog]);
    assert!(embedded::laser_log("m3500").is_none());
    let e = embedded::read_laser_log("m3500").expect_err("not a laser log");
    assert!(e.to_string().contains("known: intel"), "{e}");
}
