//! Information matrices that are not positive definite: refused by default
//! with the line, the column and the option that repairs them; repaired
//! (eigenvalues raised to a floor relative to the largest) with that option.

use diptych_core::{FactorKind, PoseGraph};
use diptych_datasets::{
    DatasetError, Format, INFORMATION_REPAIR_FLOOR, ReadOptions, Warning, read_graph_str,
};
use nalgebra::{DMatrix, Matrix3, Matrix6};

/// The upper triangle of `m`, row by row, as g2o writes it.
fn upper<const N: usize>(m: &[[f64; N]; N]) -> String {
    let mut out = Vec::new();
    for (i, row) in m.iter().enumerate() {
        out.extend(row[i..].iter().map(f64::to_string));
    }
    out.join(" ")
}

fn diagonal<const N: usize>(d: [f64; N]) -> [[f64; N]; N] {
    let mut m = [[0.0; N]; N];
    for i in 0..N {
        m[i][i] = d[i];
    }
    m
}

/// A triangle of SE3 poses (no vertex lines, as SE-Sync's files); the second
/// edge's information couples x and y so that it has eigenvalues 250 and -50.
fn se3_file() -> String {
    let good = upper(&diagonal([100.0, 100.0, 100.0, 400.0, 400.0, 400.0]));
    let mut bad = diagonal([100.0, 100.0, 100.0, 400.0, 400.0, 400.0]);
    bad[0][1] = 150.0;
    bad[1][0] = 150.0;
    let bad = upper(&bad);
    format!(
        "EDGE_SE3:QUAT 0 1 1 0 0 0 0 0 1 {good}\n\
         EDGE_SE3:QUAT 1 2 0 1 0 0 0 0 1 {bad}\n\
         EDGE_SE3:QUAT 2 0 -1 -1 0 0 0 0 1 {good}\n"
    )
}

/// Two SE2 poses; the edge's information has eigenvalues 3, -1 and 1.
const SE2_FILE: &str = "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nEDGE_SE2 0 1 1 0 0 1 2 0 1 0 1\n";

fn read(text: &str, repair: bool) -> Result<(PoseGraph, Vec<Warning>), DatasetError> {
    let options = ReadOptions {
        repair_information: repair,
        ..ReadOptions::default()
    };
    read_graph_str(text, "indefinite.g2o", Some(Format::G2o), &options)
}

fn eigenvalues(m: DMatrix<f64>) -> Vec<f64> {
    let mut v: Vec<f64> = m.symmetric_eigenvalues().iter().copied().collect();
    v.sort_by(f64::total_cmp);
    v
}

#[test]
fn indefinite_information_is_refused_naming_the_repair_option() {
    for (text, line, column, smallest) in [
        (se3_file(), 2, 33, "-5e1"),
        (SE2_FILE.to_string(), 3, 20, "-1e0"),
    ] {
        match read(&text, false) {
            Err(DatasetError::Parse(e)) => {
                assert_eq!((e.line, e.column), (line, column), "{e}");
                assert!(e.found.contains("not positive definite"), "{e}");
                assert!(e.found.contains(smallest), "{e}");
                assert!(e.found.contains("--repair-information"), "{e}");
            }
            other => panic!("expected a parse error, got {other:?}"),
        }
    }
}

#[test]
fn a_repaired_se3_information_keeps_its_eigenvectors_above_the_floor() {
    let (graph, warnings) = read(&se3_file(), true).expect("repaired");
    assert_eq!(graph.factors.len(), 3);
    assert_eq!(warnings.len(), 2, "{warnings:?}");
    assert_eq!(warnings[0].line, Some(2));
    assert!(warnings[0].message.contains("column 33"), "{}", warnings[0]);
    assert!(warnings[0].message.contains("-5e1"), "{}", warnings[0]);
    assert_eq!(warnings[1].line, None);
    assert!(warnings[1].message.starts_with("1 information matrices"));
    let information: Vec<Matrix6<f64>> = graph
        .factors
        .iter()
        .map(|f| match f.kind {
            FactorKind::Between3 { information, .. } => information,
            _ => panic!("an SE3 edge"),
        })
        .collect();
    // Untouched edges keep their matrix (blocks swapped into [omega, v]).
    let good = Matrix6::from_diagonal(&[400.0, 400.0, 400.0, 100.0, 100.0, 100.0].into());
    assert_eq!(information[0], good);
    assert_eq!(information[2], good);
    // The repaired one: the x-y block [[100, 150], [150, 100]] has
    // eigenvectors (1, 1)/sqrt 2 (250) and (1, -1)/sqrt 2 (-50); -50 is
    // raised to the floor, 400 (the largest eigenvalue) times
    // INFORMATION_REPAIR_FLOOR, so the block becomes
    // [[a + b, a - b], [a - b, a + b]] with a = 125, b = floor / 2.
    let floor = 400.0 * INFORMATION_REPAIR_FLOOR;
    let (a, b) = (125.0, 0.5 * floor);
    let repaired = information[1];
    let tol = 1e-9;
    assert!((repaired[(3, 3)] - (a + b)).abs() < tol, "{repaired}");
    assert!((repaired[(4, 4)] - (a + b)).abs() < tol, "{repaired}");
    assert!((repaired[(3, 4)] - (a - b)).abs() < tol, "{repaired}");
    assert!((repaired[(5, 5)] - 100.0).abs() < tol, "{repaired}");
    assert!(
        (repaired.fixed_view::<3, 3>(0, 0) - Matrix3::from_diagonal_element(400.0)).norm() < tol
    );
    let values = eigenvalues(DMatrix::from_iterator(6, 6, repaired.iter().copied()));
    assert!((values[0] - floor).abs() < 1e-9, "{values:?}");
    assert!(repaired.cholesky().is_some());
}

#[test]
fn a_repaired_se2_information_is_positive_definite() {
    let (graph, warnings) = read(SE2_FILE, true).expect("repaired");
    assert_eq!(warnings.len(), 2, "{warnings:?}");
    assert_eq!(warnings[0].line, Some(3));
    let FactorKind::Between2 { information, .. } = graph.factors[0].kind else {
        panic!("an SE2 edge");
    };
    let values = eigenvalues(DMatrix::from_iterator(3, 3, information.iter().copied()));
    let expected = [3.0 * INFORMATION_REPAIR_FLOOR, 1.0, 3.0];
    for (v, e) in values.iter().zip(expected) {
        assert!((v - e).abs() < 1e-12, "{values:?}");
    }
}

#[test]
fn a_matrix_without_a_positive_eigenvalue_is_refused_even_when_repairing() {
    let text = "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nEDGE_SE2 0 1 1 0 0 -1 0 0 -1 0 -1\n";
    match read(text, true) {
        Err(DatasetError::Parse(e)) => assert_eq!((e.line, e.column), (3, 20), "{e}"),
        other => panic!("expected a parse error, got {other:?}"),
    }
    let positive = "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nEDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\n";
    let (_, warnings) = read(positive, true).expect("valid");
    assert!(warnings.is_empty(), "{warnings:?}");
}
