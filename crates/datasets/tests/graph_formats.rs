//! Readers, writers and summaries of the pose-graph formats on the
//! embedded datasets and on small hand-written files.

use diptych_core::graph_ops::{connected_components, summarise};
use diptych_core::{Factor, FactorKind, PoseGraph, Value, VarId, initialise_by_chaining};
use diptych_datasets::{
    Format, ReadOptions, Se3InfoConvention, embedded, g2o, read_graph, read_graph_str, tum,
    write_graph,
};
use diptych_geometry::{LieGroup, Se2, Se3, So3};
use nalgebra::{Matrix2, Matrix3, Matrix6, Vector3};

fn read_str(text: &str, format: Option<Format>) -> PoseGraph {
    read_graph_str(text, "test", format, &ReadOptions::default())
        .expect("valid test input")
        .0
}

fn summary_of(name: &str) -> diptych_core::GraphSummary {
    let g = embedded::graph(name).expect("embedded dataset");
    let (graph, _) = embedded::read(name).expect("embedded dataset reads");
    summarise(&graph, Some(g.format.name()))
}

#[test]
fn embedded_pose_graph_counts() {
    // (name, poses, factors, loop closures, components)
    let expected = [
        ("m3500", 3500, 5453, 1954, 1),
        ("intel", 1228, 1483, 256, 1),
        ("garage", 1661, 6275, 4615, 1),
        ("sphere2500", 2500, 4949, 2450, 1),
        ("w100", 100, 300, 201, 1),
        ("pose2example", 11, 12, 2, 1),
        ("pose3example", 5, 6, 2, 1),
        ("smallgrid3d", 125, 297, 173, 1),
        ("tinygrid3d", 9, 11, 3, 1),
    ];
    for (name, poses, factors, loops, components) in expected {
        let s = summary_of(name);
        assert_eq!(
            (s.poses, s.factors, s.loop_closures, s.components),
            (poses, factors, loops, components),
            "{name}"
        );
        assert_eq!(s.landmarks, 0, "{name}");
        assert!(!s.ground_truth);
    }
}

#[test]
fn embedded_landmark_counts() {
    let vp = summary_of("victoria-park");
    assert_eq!((vp.poses, vp.landmarks), (6969, 151));
    assert_eq!(vp.factors_by_type.get("position2"), Some(&3640));
    assert_eq!(vp.factors_by_type.get("between2"), Some(&6968));
    // Odometry skips the landmark ids; that is not a loop closure.
    assert_eq!(vp.loop_closures, 0);
    assert_eq!(vp.components, 1);
    assert_eq!(vp.format.as_deref(), Some("isam"));

    let ex = summary_of("example");
    assert_eq!((ex.poses, ex.landmarks), (95, 24));
    assert_eq!(ex.factors_by_type.get("range_bearing2"), Some(&422));
    assert_eq!(ex.factors_by_type.get("between2"), Some(&94));
}

#[test]
fn every_listed_graph_reads_and_is_detected() {
    for info in embedded::list()
        .iter()
        .filter(|i| i.kind == embedded::EmbeddedKind::Graph)
    {
        let g = embedded::graph(info.name).expect("listed graph exists");
        assert_eq!(Format::detect(g.text), Some(g.format), "{}", info.name);
        let (graph, _) = embedded::read(info.name).expect("reads");
        assert!(!graph.factors.is_empty());
        assert!(crate::all_have_values(&graph), "{}", info.name);
    }
    assert!(embedded::graph("no-such-dataset").is_none());
    assert!(embedded::read("no-such-dataset").is_err());
}

fn all_have_values(graph: &PoseGraph) -> bool {
    diptych_core::graph_ops::variables(graph)
        .iter()
        .all(|v| graph.values.contains_key(v))
}

#[test]
fn toro_m3500_equals_g2o_m3500() {
    let toro_text = include_str!("data/M3500.mrob-toro.txt");
    assert_eq!(Format::detect(toro_text), Some(Format::Toro));
    let toro = read_str(toro_text, None);
    let (g2o, _) = embedded::read("m3500").expect("reads");
    assert_eq!(toro.values, g2o.values);
    assert_eq!(toro.factors.len(), g2o.factors.len());
    for (a, b) in toro.factors.iter().zip(&g2o.factors) {
        assert_eq!(a.kind, b.kind);
    }
}

/// SE2 stores `(cos, sin)` of the heading, and the files store the angle,
/// so a heading passes through `atan2` and `sin`/`cos` and may move by an
/// ulp. Everything else must be bit-for-bit equal.
fn same_se2(a: &Se2, b: &Se2) -> bool {
    a.translation == b.translation && (a.theta() - b.theta()).abs() <= 4.0 * f64::EPSILON
}

fn same_value(a: &Value, b: &Value) -> bool {
    match (a, b) {
        (Value::Pose2(x), Value::Pose2(y)) => same_se2(x, y),
        _ => a == b,
    }
}

fn same_kind(a: &FactorKind, b: &FactorKind) -> bool {
    match (a, b) {
        (
            FactorKind::Between2 {
                from: f1,
                to: t1,
                z: z1,
                information: i1,
            },
            FactorKind::Between2 {
                from: f2,
                to: t2,
                z: z2,
                information: i2,
            },
        ) => (f1, t1, i1) == (f2, t2, i2) && same_se2(z1, z2),
        _ => a == b,
    }
}

/// The values and factor kinds of two graphs agree (lines may differ).
fn assert_same_graph(a: &PoseGraph, b: &PoseGraph) {
    assert_eq!(a.values.len(), b.values.len());
    for ((va, xa), (vb, xb)) in a.values.iter().zip(&b.values) {
        assert_eq!(va, vb);
        assert!(same_value(xa, xb), "{va:?}: {xa:?} != {xb:?}");
    }
    assert_eq!(a.fixed, b.fixed);
    assert_eq!(a.factors.len(), b.factors.len());
    for (fa, fb) in a.factors.iter().zip(&b.factors) {
        assert!(
            same_kind(&fa.kind, &fb.kind),
            "{:?} != {:?}",
            fa.kind,
            fb.kind
        );
    }
}

fn round_trip(graph: &PoseGraph, format: Format) -> PoseGraph {
    let dir = std::env::temp_dir().join(format!("diptych-formats-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join(format!(
        "round-trip-{}-{}.txt",
        format.name(),
        graph.factors.len()
    ));
    write_graph(&path, graph, format).expect("writes");
    let (back, _) = read_graph(&path, Some(format), &ReadOptions::default()).expect("reads back");
    std::fs::remove_file(&path).expect("cleanup");
    back
}

#[test]
fn g2o_round_trips_are_exact() {
    for name in ["m3500", "intel", "garage", "sphere2500", "pose3example"] {
        let (graph, _) = embedded::read(name).expect("reads");
        let once = round_trip(&graph, Format::G2o);
        assert_same_graph(&graph, &once);
    }
}

#[test]
fn g2o_round_trip_with_landmarks_and_fix() {
    let text = "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0.5\nVERTEX_XY 2 3 4\nFIX 0\n\
                EDGE_SE2 0 1 1 0 0.5 10 1 0 10 0 20\nEDGE_SE2_XY 1 2 2.5 3.5 5 1 6\n";
    let graph = read_str(text, None);
    assert!(graph.fixed.contains(&VarId::Pose(0)));
    assert_same_graph(&graph, &round_trip(&graph, Format::G2o));

    let text3 = "VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\nVERTEX_TRACKXYZ 1 1 2 3\n\
                 EDGE_SE3_TRACKXYZ 0 1 0 1 2 3 4 0 0 5 0 6\n";
    let graph3 = read_str(text3, None);
    assert_same_graph(&graph3, &round_trip(&graph3, Format::G2o));
}

#[test]
fn g2o_writer_renumbers_colliding_landmarks() {
    // iSAM ids: pose 0..2 and landmark 0 collide in g2o's single id space.
    let text = "ODOMETRY 0 1 1 0 0 10 0 0 10 0 10\nODOMETRY 1 2 1 0 0 10 0 0 10 0 10\n\
                LANDMARK 1 0 2 1 3 0 3\n";
    let graph = read_str(text, Some(Format::Isam));
    let ids = g2o::file_ids(&graph);
    assert_eq!(ids[&VarId::Landmark(0)], 3);
    let back = read_str(
        &g2o::write(&graph, Se3InfoConvention::Gtsam).expect("writes"),
        None,
    );
    assert_eq!(
        back.values[&VarId::Landmark(3)],
        graph.values[&VarId::Landmark(0)]
    );
    assert_eq!(back.factors.len(), 3);
}

#[test]
fn toro_round_trips_are_exact() {
    let toro = read_str(include_str!("data/M3500.mrob-toro.txt"), None);
    assert_same_graph(&toro, &round_trip(&toro, Format::Toro));
    let (w100, warnings) = embedded::read("w100").expect("reads");
    assert!(warnings.iter().any(|w| w.message.contains("40 EQUIV")));
    assert_same_graph(&w100, &round_trip(&w100, Format::Toro));
}

#[test]
fn toro_3d_and_bearing_range_round_trip_closely() {
    let text = "VERTEX3 0 0 0 0 0 0 0\nVERTEX3 1 1 0.5 0.25 0.1 -0.2 0.3\n\
                EDGE3 0 1 1 0.5 0.25 0.1 -0.2 0.3 1 0 0 0 0 0 2 0 0 0 0 3 0 0 0 40 0 0 50 0 60\n";
    let graph = read_str(text, None);
    if let FactorKind::Between3 { information, .. } = graph.factors[0].kind {
        // [roll pitch yaw] information first, then [x y z].
        assert_eq!(
            information.diagonal().as_slice(),
            &[40.0, 50.0, 60.0, 1.0, 2.0, 3.0]
        );
    } else {
        panic!("EDGE3 is a Between3");
    }
    let back = round_trip(&graph, Format::Toro);
    for (var, value) in &graph.values {
        let (Value::Pose3(a), Value::Pose3(b)) = (value, &back.values[var]) else {
            panic!("3D poses")
        };
        assert!(a.local(b).norm() < 1e-14);
    }
    let (example, _) = embedded::read("example").expect("reads");
    let back = round_trip(&example, Format::Toro);
    for (a, b) in example.factors.iter().zip(&back.factors) {
        match (a.kind, b.kind) {
            (
                FactorKind::RangeBearing2 {
                    range: r1,
                    bearing: b1,
                    information: i1,
                    ..
                },
                FactorKind::RangeBearing2 {
                    range: r2,
                    bearing: b2,
                    information: i2,
                    ..
                },
            ) => {
                assert_eq!((r1, b1), (r2, b2));
                assert!((i1 - i2).norm() <= 1e-12 * i1.norm());
            }
            (x, y) => assert!(same_kind(&x, &y)),
        }
    }
}

#[test]
fn bearing_range_information_is_range_first() {
    let graph = read_str(
        "VERTEX2 0 0 0 0\nBR 0 7 0.5 10 0.1 0.2\n",
        Some(Format::Toro),
    );
    let FactorKind::RangeBearing2 {
        range,
        bearing,
        information,
        landmark,
        ..
    } = graph.factors[0].kind
    else {
        panic!("BR is a range-bearing factor")
    };
    assert_eq!((range, bearing, landmark), (10.0, 0.5, VarId::Landmark(7)));
    assert!((information - Matrix2::new(25.0, 0.0, 0.0, 100.0)).norm() < 1e-9);
    let Value::Point2(l) = graph.values[&VarId::Landmark(7)] else {
        panic!("landmark initialised")
    };
    assert!((l.x - 10.0 * 0.5f64.cos()).abs() < 1e-12 && (l.y - 10.0 * 0.5f64.sin()).abs() < 1e-12);
}

#[test]
fn toro_information_order() {
    let graph = read_str(
        "VERTEX2 0 0 0 0\nVERTEX2 1 1 0 0\nEDGE2 0 1 1 0 0 11 12 22 33 13 23\n",
        None,
    );
    let FactorKind::Between2 { information, .. } = graph.factors[0].kind else {
        panic!("EDGE2")
    };
    assert_eq!(
        information,
        Matrix3::new(11.0, 12.0, 13.0, 12.0, 22.0, 23.0, 13.0, 23.0, 33.0)
    );
}

#[test]
fn tum_round_trip_is_exact() {
    let (garage, _) = embedded::read("garage").expect("reads");
    let trajectory = tum::trajectory_from_graph(&garage).expect("poses");
    let text = tum::write_trajectory(&trajectory);
    assert_eq!(Format::detect(&text), Some(Format::Tum));
    let back = tum::read_trajectory(&text, "garage.tum".as_ref()).expect("reads");
    assert_eq!(back, trajectory);
    let (graph, _) =
        read_graph_str(&text, "garage.tum", None, &ReadOptions::default()).expect("reads");
    assert_eq!(graph.values, garage.values);
    let path = std::env::temp_dir().join(format!("diptych-{}.tum", std::process::id()));
    tum::write_trajectory_file(&path, &trajectory).expect("writes");
    assert_eq!(tum::read_trajectory_file(&path).expect("reads"), trajectory);
    std::fs::remove_file(&path).expect("cleanup");
}

#[test]
fn g2o_se3_information_conventions() {
    let line = "EDGE_SE3:QUAT 0 1 1 0 0 0 0 0 1 1 0 0 0.5 0 0 2 0 0 0 0 3 0 0 0 40 0 0 50 0 60\n";
    let gtsam = read_str(line, Some(Format::G2o));
    let options = ReadOptions {
        se3_information: Se3InfoConvention::G2oFaithful,
        ..ReadOptions::default()
    };
    let faithful = read_graph_str(line, "t", Some(Format::G2o), &options)
        .expect("reads")
        .0;
    let info = |g: &PoseGraph| match g.factors[0].kind {
        FactorKind::Between3 { information, .. } => information,
        _ => panic!("Between3"),
    };
    let (a, b) = (info(&gtsam), info(&faithful));
    assert_eq!(a.diagonal().as_slice(), &[40.0, 50.0, 60.0, 1.0, 2.0, 3.0]);
    assert_eq!(b.diagonal().as_slice(), &[10.0, 12.5, 15.0, 1.0, 2.0, 3.0]);
    // The file's (t_x, q_x) cross term 0.5 sits at (omega_x, v_x), halved when faithful.
    assert_eq!((a[(0, 3)], a[(3, 0)]), (0.5, 0.5));
    assert_eq!((b[(0, 3)], b[(3, 0)]), (0.25, 0.25));
    for convention in [Se3InfoConvention::Gtsam, Se3InfoConvention::G2oFaithful] {
        let back =
            g2o::se3_information_to_g2o(&g2o::se3_information_from_g2o(&a, convention), convention);
        assert_eq!(back, a);
    }
}

#[test]
fn isam_square_root_information() {
    let graph = read_str(
        "ODOMETRY 0 1 1 0 0 50 0 0 50 0 100\nODOMETRY 1 2 1 0 0 1 2 3 4 5 6\n",
        None,
    );
    let FactorKind::Between2 { information, .. } = graph.factors[0].kind else {
        panic!("Between2")
    };
    assert_eq!(
        information,
        Matrix3::from_diagonal(&Vector3::new(2500.0, 2500.0, 10000.0))
    );
    let FactorKind::Between2 { information, .. } = graph.factors[1].kind else {
        panic!("Between2")
    };
    let r = Matrix3::new(1.0, 2.0, 3.0, 0.0, 4.0, 5.0, 0.0, 0.0, 6.0);
    assert_eq!(information, r.transpose() * r);
    // Chained initial guess: pose 2 = 2 m ahead.
    let Value::Pose2(p2) = graph.values[&VarId::Pose(2)] else {
        panic!("Pose2")
    };
    assert!((p2.translation.x - 2.0).abs() < 1e-15);
}

#[test]
fn isam_3d_reverses_rotation_block_and_inverts_backward_edges() {
    let line = "EDGE3 1 0 1 2 3 0.1 0.2 0.3 10 0 0 0 0 0 10 0 0 0 0 10 0 0 0 100 0 0 90 0 25\n";
    let graph = read_str(line, Some(Format::Isam));
    let FactorKind::Between3 {
        from,
        to,
        z,
        information,
    } = graph.factors[0].kind
    else {
        panic!("Between3")
    };
    assert_eq!((from, to), (VarId::Pose(0), VarId::Pose(1)));
    let delta = Se3::from_parts(So3::from_rpy(0.1, 0.2, 0.3), Vector3::new(1.0, 2.0, 3.0));
    assert!(z.local(&delta.inverse()).norm() < 1e-14);
    // File order roll, pitch, yaw -> [omega_x, omega_y, omega_z].
    let expected = Matrix6::from_diagonal(&nalgebra::Vector6::new(
        10000.0, 8100.0, 625.0, 100.0, 100.0, 100.0,
    ));
    assert_eq!(information, expected);
    // No noise numbers: identity.
    let bare = read_str(
        "EDGE3 0 1 1 2 3 0.1 0.2 0.3\nPOINT3 1 0 1 2 3\n",
        Some(Format::Isam),
    );
    assert!(
        matches!(bare.factors[0].kind, FactorKind::Between3 { information, .. } if information == Matrix6::identity())
    );
    assert!(
        matches!(bare.factors[1].kind, FactorKind::Position3 { information, .. } if information == Matrix3::identity())
    );
}

#[test]
fn gtsam_victoria_park_covariances() {
    let cov = "ODOMETRY 0 1 1 0 0 0.0001 0 0 4e-06 0 4e-06\nLANDMARK 1 5 10 1 0.4 0 0.4\n";
    let sqrt = "ODOMETRY 0 1 1 0 0 100 0 0 500 0 500\nLANDMARK 1 5 10 1 1.5811388300841898 0 1.5811388300841898\n";
    assert_eq!(Format::detect(cov), Some(Format::IsamCovariance));
    assert_eq!(Format::detect(sqrt), Some(Format::Isam));
    assert_eq!(
        Format::from_name("gtsam-victoria").expect("known"),
        Format::IsamCovariance
    );
    let (a, b) = (read_str(cov, None), read_str(sqrt, None));
    for (fa, fb) in a.factors.iter().zip(&b.factors) {
        match (fa.kind, fb.kind) {
            (
                FactorKind::Between2 { information: x, .. },
                FactorKind::Between2 { information: y, .. },
            ) => {
                assert!((x - y).norm() < 1e-9 * y.norm());
                assert!((x[(1, 1)] - 250000.0).abs() < 1e-6);
            }
            (
                FactorKind::Position2 { information: x, .. },
                FactorKind::Position2 { information: y, .. },
            ) => {
                assert!((x - y).norm() < 1e-9 * y.norm());
                assert!((x[(0, 0)] - 2.5).abs() < 1e-12);
            }
            other => panic!("unexpected {other:?}"),
        }
    }
    // Separate id spaces: landmark 5 is not pose 5.
    assert!(a.values.contains_key(&VarId::Landmark(5)) && !a.values.contains_key(&VarId::Pose(5)));
}

#[test]
fn chaining_prefers_odometry_and_counts_components() {
    // A square: odometry 0-1-2-3 plus a loop closure 0-3 that disagrees.
    let info = Matrix3::identity();
    let between = |a: u64, b: u64, z: Se2| Factor {
        kind: FactorKind::Between2 {
            from: VarId::Pose(a),
            to: VarId::Pose(b),
            z,
            information: info,
        },
        line: None,
    };
    let step = Se2::new(1.0, 0.0, std::f64::consts::FRAC_PI_2);
    let mut graph = PoseGraph {
        factors: vec![
            between(0, 1, step),
            between(1, 2, step),
            between(2, 3, step),
            between(0, 3, Se2::new(5.0, 5.0, 0.0)),
        ],
        ..PoseGraph::default()
    };
    // A second component: 10 -> 11.
    graph.factors.push(between(10, 11, Se2::new(2.0, 0.0, 0.0)));
    let report = initialise_by_chaining(&mut graph);
    assert_eq!(report.components, 2);
    assert_eq!(report.poses_initialised, 6);
    assert!(report.uninitialised.is_empty());
    let pose = |i| match graph.values[&VarId::Pose(i)] {
        Value::Pose2(p) => p,
        _ => panic!("Pose2"),
    };
    let dead_reckoned = step.compose(&step).compose(&step);
    assert!(pose(3).local(&dead_reckoned).norm() < 1e-12);
    assert_eq!(pose(10), Se2::identity());
    assert!((pose(11).translation.x - 2.0).abs() < 1e-15);
    assert_eq!(connected_components(&graph), 2);
}

#[test]
fn vertex_free_g2o_is_initialised_and_disconnected_parts_warned() {
    let text = "EDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\nEDGE_SE2 5 6 1 0 0 1 0 0 1 0 1\n";
    let (graph, warnings) =
        read_graph_str(text, "t.g2o", None, &ReadOptions::default()).expect("reads");
    assert_eq!(graph.values.len(), 4);
    assert!(
        warnings
            .iter()
            .any(|w| w.message.contains("2 disconnected components"))
    );
    assert_eq!(summarise(&graph, None).components, 2);
}

#[test]
fn format_names_and_detection() {
    for f in Format::ALL {
        assert_eq!(Format::from_name(f.name()).expect("own name"), f);
    }
    assert_eq!(
        Format::from_name("TORO").expect("case-insensitive"),
        Format::Toro
    );
    assert!(Format::from_name("xml").is_err());
    assert_eq!(Format::detect("# only a comment\n\n"), None);
    assert_eq!(
        Format::detect("EDGE2 0 1 1 0 0 50 0 0 50 0 100\n"),
        Some(Format::Isam)
    );
    assert_eq!(Format::detect("FIX 0\n"), Some(Format::G2o));
}

#[test]
fn writers_write_all_or_nothing() {
    let dir = std::env::temp_dir().join(format!("diptych-atomic-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join("graph.g2o");
    std::fs::write(&path, "old contents\n").expect("seed file");
    // Range-bearing factors have no g2o form: the old file must survive.
    let (example, _) = embedded::read("example").expect("reads");
    let err = write_graph(&path, &example, Format::G2o).expect_err("not expressible in g2o");
    assert!(
        matches!(err, diptych_datasets::DatasetError::Invalid { ref file, .. } if file == &path)
    );
    assert_eq!(
        std::fs::read_to_string(&path).expect("still there"),
        "old contents\n"
    );
    assert_eq!(
        std::fs::read_dir(&dir).expect("dir").count(),
        1,
        "no temporary file left behind"
    );
    // Unwritable target directory: an I/O error naming the file.
    let missing = dir.join("no-such-dir").join("graph.g2o");
    let (m3500, _) = embedded::read("pose2example").expect("reads");
    assert!(matches!(
        write_graph(&missing, &m3500, Format::G2o),
        Err(diptych_datasets::DatasetError::Io { .. })
    ));
    write_graph(&path, &m3500, Format::G2o).expect("writes");
    assert!(
        std::fs::read_to_string(&path)
            .expect("new")
            .starts_with("VERTEX_SE2 0")
    );
    std::fs::remove_dir_all(&dir).expect("cleanup");
}
