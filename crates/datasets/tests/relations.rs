//! The relations reader and the planar trajectory reader of the relations
//! metric.

use diptych_datasets::DatasetError;
use diptych_datasets::relations::{read_planar_trajectory_file, read_relations};
use diptych_geometry::Se2;
use std::path::Path;

fn read(text: &str) -> Result<Vec<diptych_datasets::relations::Relation>, DatasetError> {
    read_relations(text, Path::new("x.relations"))
}

#[test]
fn a_header_and_unordered_lines() {
    let text = "# timestamp1 timestamp2 x y z roll pitch yaw\n\
                976052905.167303 976052911.885496 -0.056990 -0.128430 0.000000 0.000000 0.000000 -1.682210\n\
                \n\
                5.0 2.0 1 2 0 0 0 0.5\n";
    let r = read(text).expect("reads");
    assert_eq!(r.len(), 2);
    assert_eq!(
        (r[0].line, r[0].t1, r[0].t2),
        (2, 976052905.167303, 976052911.885496)
    );
    assert!(
        r[0].delta
            .approx_eq(&Se2::new(-0.05699, -0.12843, -1.68221), 1e-15)
    );
    assert_eq!((r[1].line, r[1].t1, r[1].t2), (4, 5.0, 2.0));
}

#[test]
fn bad_lines_name_line_and_column() {
    let e = read("1 2 3 4 5 6 7\n").expect_err("seven columns");
    assert!(
        e.to_string()
            .starts_with("x.relations:1:14: expected an angle"),
        "{e}"
    );
    let e = read("# h\n1 2 3 4 5 6 7 8 9\n").expect_err("nine columns");
    assert!(
        e.to_string()
            .starts_with("x.relations:2:17: expected end of line"),
        "{e}"
    );
    let e = read("1 2 3 nan 5 6 7 8\n").expect_err("NaN");
    assert!(e.to_string().starts_with("x.relations:1:7:"), "{e}");
    assert!(matches!(read("# only\n"), Err(DatasetError::Empty { .. })));
}

#[test]
fn trajectories_from_tum_or_a_corrected_carmen_log() {
    let dir = std::env::temp_dir().join(format!("diptych-relations-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let tum = dir.join("t.tum");
    let (s, c) = (0.25f64.sin(), 0.25f64.cos());
    std::fs::write(
        &tum,
        format!("# t x y z qx qy qz qw\n1.5 2 3 0 0 0 {s} {c}\n"),
    )
    .expect("write");
    let t = read_planar_trajectory_file(&tum).expect("reads TUM");
    assert_eq!(t.len(), 1);
    assert_eq!(t[0].0, 1.5);
    assert!(t[0].1.approx_eq(&Se2::new(2.0, 3.0, 0.5), 1e-12));
    let log = dir.join("c.log");
    let ranges = vec!["1.0"; 181].join(" ");
    std::fs::write(
        &log,
        format!("FLASER 181 {ranges} 4 5 0.1 0 0 0 7.25 h 0\nNEFF 3\n"),
    )
    .expect("write");
    let t = read_planar_trajectory_file(&log).expect("reads CARMEN");
    assert_eq!(t.len(), 1);
    assert_eq!(t[0].0, 7.25);
    assert!(t[0].1.approx_eq(&Se2::new(4.0, 5.0, 0.1), 1e-12));
    std::fs::remove_dir_all(&dir).expect("clean up");
}
