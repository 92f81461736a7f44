//! The g2o text format (2D and 3D).
//!
//! Lines (ids share one id space; information is the upper triangle of the
//! information matrix, row by row, in the file's variable order):
//! - `VERTEX_SE2 id x y theta`, `VERTEX_XY id x y`
//! - `VERTEX_SE3:QUAT id x y z qx qy qz qw` (normalised on read),
//!   `VERTEX_TRACKXYZ id x y z`
//! - `EDGE_SE2 i j dx dy dtheta` + 6 over `[x, y, theta]`
//! - `EDGE_SE2_XY i l dx dy` + 3: landmark `l` in the frame of pose `i`
//! - `EDGE_SE3:QUAT i j x y z qx qy qz qw` + 21 over `[t, q_xyz]`, stored
//!   in our `[omega, v]` order by swapping the blocks; see
//!   [`Se3InfoConvention`] for the rotation block's scale
//! - `EDGE_SE3_TRACKXYZ i l offset x y z` + 6: landmark `l` in the frame of
//!   pose `i`. Sensor offsets (`PARAMS_SE3OFFSET`) are not supported: the
//!   offset id is read, and a warning is given if it is not 0; the offset
//!   is taken to be the identity.
//! - `FIX id...`: the vertices are held fixed ([`PoseGraph::fixed`]).
//!
//! Files without vertex lines (as SE-Sync's) get an initial guess from
//! [`initialise_by_chaining`](diptych_core::graph_ops::initialise_by_chaining).

use crate::builder::{Builder, IdSpace, ValueType};
use crate::error::{DatasetError, ParseError};
use crate::format::{ReadOptions, Se3InfoConvention, Warning, push_numbers};
use crate::lines::{Line, records, rotation_from_xyzw, symmetric_from_upper, upper_entries};
use diptych_core::graph::{FactorKind, PoseGraph, Value, VarId};
use diptych_geometry::{Se2, Se3};
use nalgebra::{Matrix6, Vector2, Vector3};
use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::Path;

const TAGS: &str = "a g2o tag (VERTEX_SE2, EDGE_SE2, VERTEX_XY, EDGE_SE2_XY, VERTEX_SE3:QUAT, \
                    EDGE_SE3:QUAT, VERTEX_TRACKXYZ, EDGE_SE3_TRACKXYZ, FIX)";

/// Reads g2o text; `file` names the source in errors.
pub fn read(
    text: &str,
    file: &Path,
    options: &ReadOptions,
) -> Result<(PoseGraph, Vec<Warning>), DatasetError> {
    let mut b =
        Builder::new(file, IdSpace::Shared).repairing_information(options.repair_information);
    for mut line in records(file, text) {
        match line.tag() {
            "VERTEX_SE2" => vertex_se2(&mut b, &mut line)?,
            "VERTEX_XY" => vertex_xy(&mut b, &mut line)?,
            "VERTEX_SE3:QUAT" => vertex_se3(&mut b, &mut line)?,
            "VERTEX_TRACKXYZ" => vertex_xyz(&mut b, &mut line)?,
            "EDGE_SE2" => edge_se2(&mut b, &mut line)?,
            "EDGE_SE2_XY" => edge_se2_xy(&mut b, &mut line)?,
            "EDGE_SE3:QUAT" => edge_se3(&mut b, &mut line, options.se3_information)?,
            "EDGE_SE3_TRACKXYZ" => edge_se3_xyz(&mut b, &mut line)?,
            "FIX" => fix(&mut b, &mut line)?,
            _ => b.unknown_tag(&line, options.lenient, TAGS)?,
        }
    }
    b.finish()
}

/// The next id with the column it starts at.
fn id_at(line: &mut Line<'_>, what: &str) -> Result<(u64, usize), ParseError> {
    let column = line.next_column();
    Ok((line.id(what)?, column))
}

fn vertex_se2(b: &mut Builder<'_>, line: &mut Line<'_>) -> Result<(), ParseError> {
    let (id, column) = id_at(line, "a vertex id")?;
    let [x, y, theta] = line.numbers::<3>("a number (x y theta)")?;
    line.finish()?;
    b.vertex(
        line,
        column,
        VarId::Pose(id),
        Value::Pose2(Se2::new(x, y, theta)),
    )
}

fn vertex_xy(b: &mut Builder<'_>, line: &mut Line<'_>) -> Result<(), ParseError> {
    let (id, column) = id_at(line, "a vertex id")?;
    let [x, y] = line.numbers::<2>("a number (x y)")?;
    line.finish()?;
    b.vertex(
        line,
        column,
        VarId::Landmark(id),
        Value::Point2(Vector2::new(x, y)),
    )
}

/// `x y z qx qy qz qw` as a pose.
fn pose3(line: &mut Line<'_>) -> Result<Se3, ParseError> {
    let [x, y, z] = line.numbers::<3>("a number (x y z)")?;
    let column = line.next_column();
    let q = line.numbers::<4>("a number (qx qy qz qw)")?;
    Ok(Se3::from_parts(
        rotation_from_xyzw(line, column, q)?,
        Vector3::new(x, y, z),
    ))
}

fn vertex_se3(b: &mut Builder<'_>, line: &mut Line<'_>) -> Result<(), ParseError> {
    let (id, column) = id_at(line, "a vertex id")?;
    let pose = pose3(line)?;
    line.finish()?;
    b.vertex(line, column, VarId::Pose(id), Value::Pose3(pose))
}

fn vertex_xyz(b: &mut Builder<'_>, line: &mut Line<'_>) -> Result<(), ParseError> {
    let (id, column) = id_at(line, "a vertex id")?;
    let [x, y, z] = line.numbers::<3>("a number (x y z)")?;
    line.finish()?;
    b.vertex(
        line,
        column,
        VarId::Landmark(id),
        Value::Point3(Vector3::new(x, y, z)),
    )
}

fn edge_se2(b: &mut Builder<'_>, line: &mut Line<'_>) -> Result<(), ParseError> {
    let (i, ci) = id_at(line, "a pose id")?;
    let (j, cj) = id_at(line, "a pose id")?;
    let [x, y, theta] = line.numbers::<3>("a number (dx dy dtheta)")?;
    let column = line.next_column();
    let upper = line.numbers::<6>("an information entry (I11 I12 I13 I22 I23 I33)")?;
    line.finish()?;
    let information = b.information(line, column, symmetric_from_upper::<3>(&upper))?;
    let (from, to) = (VarId::Pose(i), VarId::Pose(j));
    let kind = FactorKind::Between2 {
        from,
        to,
        z: Se2::new(x, y, theta),
        information,
    };
    b.factor(
        line,
        kind,
        &[(from, ValueType::Pose2, ci), (to, ValueType::Pose2, cj)],
    );
    Ok(())
}

fn edge_se2_xy(b: &mut Builder<'_>, line: &mut Line<'_>) -> Result<(), ParseError> {
    let (i, ci) = id_at(line, "a pose id")?;
    let (l, cl) = id_at(line, "a landmark id")?;
    let [x, y] = line.numbers::<2>("a number (dx dy)")?;
    let column = line.next_column();
    let upper = line.numbers::<3>("an information entry (I11 I12 I22)")?;
    line.finish()?;
    let information = b.information(line, column, symmetric_from_upper::<2>(&upper))?;
    let (pose, landmark) = (VarId::Pose(i), VarId::Landmark(l));
    let kind = FactorKind::Position2 {
        pose,
        landmark,
        z: Vector2::new(x, y),
        information,
    };
    b.factor(
        line,
        kind,
        &[
            (pose, ValueType::Pose2, ci),
            (landmark, ValueType::Point2, cl),
        ],
    );
    Ok(())
}

/// g2o's `[t, q_xyz]` information as information over `[omega, v]`.
pub fn se3_information_from_g2o(
    file_order: &Matrix6<f64>,
    convention: Se3InfoConvention,
) -> Matrix6<f64> {
    let mut m = *file_order;
    if convention == Se3InfoConvention::G2oFaithful {
        for r in 0..6 {
            for c in 0..6 {
                m[(r, c)] *= match (r >= 3, c >= 3) {
                    (true, true) => 0.25,
                    (false, false) => 1.0,
                    _ => 0.5,
                };
            }
        }
    }
    swap_blocks(&m)
}

/// Inverse of [`se3_information_from_g2o`]: information over `[omega, v]`
/// as g2o's `[t, q_xyz]` information.
pub fn se3_information_to_g2o(ours: &Matrix6<f64>, convention: Se3InfoConvention) -> Matrix6<f64> {
    let mut m = swap_blocks(ours);
    if convention == Se3InfoConvention::G2oFaithful {
        for r in 0..6 {
            for c in 0..6 {
                m[(r, c)] *= match (r >= 3, c >= 3) {
                    (true, true) => 4.0,
                    (false, false) => 1.0,
                    _ => 2.0,
                };
            }
        }
    }
    m
}

/// Exchanges the first and second 3-blocks of rows and columns.
pub(crate) fn swap_blocks(m: &Matrix6<f64>) -> Matrix6<f64> {
    Matrix6::from_fn(|r, c| m[((r + 3) % 6, (c + 3) % 6)])
}

fn edge_se3(
    b: &mut Builder<'_>,
    line: &mut Line<'_>,
    convention: Se3InfoConvention,
) -> Result<(), ParseError> {
    let (i, ci) = id_at(line, "a pose id")?;
    let (j, cj) = id_at(line, "a pose id")?;
    let z = pose3(line)?;
    let column = line.next_column();
    let upper = line.numbers::<21>("an information entry (21 numbers)")?;
    line.finish()?;
    let file_order = b.information(line, column, symmetric_from_upper::<6>(&upper))?;
    let (from, to) = (VarId::Pose(i), VarId::Pose(j));
    let information = se3_information_from_g2o(&file_order, convention);
    let kind = FactorKind::Between3 {
        from,
        to,
        z,
        information,
    };
    b.factor(
        line,
        kind,
        &[(from, ValueType::Pose3, ci), (to, ValueType::Pose3, cj)],
    );
    Ok(())
}

fn edge_se3_xyz(b: &mut Builder<'_>, line: &mut Line<'_>) -> Result<(), ParseError> {
    let (i, ci) = id_at(line, "a pose id")?;
    let (l, cl) = id_at(line, "a landmark id")?;
    let offset = line.id("a sensor offset parameter id")?;
    let [x, y, z] = line.numbers::<3>("a number (x y z)")?;
    let column = line.next_column();
    let upper = line.numbers::<6>("an information entry (I11 I12 I13 I22 I23 I33)")?;
    line.finish()?;
    let information = b.information(line, column, symmetric_from_upper::<3>(&upper))?;
    if offset != 0 {
        b.warn(
            Some(line.line_number()),
            format!("sensor offset parameter {offset} is taken to be the identity"),
        );
    }
    let (pose, landmark) = (VarId::Pose(i), VarId::Landmark(l));
    let kind = FactorKind::Position3 {
        pose,
        landmark,
        z: Vector3::new(x, y, z),
        information,
    };
    b.factor(
        line,
        kind,
        &[
            (pose, ValueType::Pose3, ci),
            (landmark, ValueType::Point3, cl),
        ],
    );
    Ok(())
}

fn fix(b: &mut Builder<'_>, line: &mut Line<'_>) -> Result<(), ParseError> {
    let (id, column) = id_at(line, "a vertex id")?;
    b.fix(line, id, column);
    while line.has_more() {
        let (id, column) = id_at(line, "a vertex id")?;
        b.fix(line, id, column);
    }
    Ok(())
}

/// File ids for the graph's variables. Poses keep their ids. Landmarks
/// keep theirs unless one collides with a pose id (the graph uses separate
/// id spaces, as iSAM files do, while g2o has one): then every landmark,
/// in increasing id order, is renumbered from the largest pose id plus 1.
pub fn file_ids(graph: &PoseGraph) -> BTreeMap<VarId, u64> {
    let vars = diptych_core::graph_ops::variables(graph);
    let pose_ids: BTreeSet<u64> = vars
        .iter()
        .filter_map(|v| {
            if let VarId::Pose(i) = v {
                Some(*i)
            } else {
                None
            }
        })
        .collect();
    let collide = vars
        .iter()
        .any(|v| matches!(v, VarId::Landmark(i) if pose_ids.contains(i)));
    let first_landmark = pose_ids.last().map_or(0, |m| m + 1);
    let mut next = first_landmark;
    vars.iter()
        .map(|&v| match v {
            VarId::Pose(i) => (v, i),
            VarId::Landmark(i) if !collide => (v, i),
            VarId::Landmark(_) => {
                next += 1;
                (v, next - 1)
            }
        })
        .collect()
}

/// A graph the writer cannot express; the file is filled in by
/// [`write_graph`](crate::format::write_graph).
pub(crate) fn unsupported(message: String) -> DatasetError {
    DatasetError::Invalid {
        file: std::path::PathBuf::new(),
        message,
    }
}

/// Writes `graph` as g2o text: vertices in id order, then `FIX` lines,
/// then the factors in order; numbers in the shortest form that reads back
/// to the same `f64`; quaternions as the stored `qx qy qz qw`; SE3
/// information converted back to g2o's `[t, q_xyz]` order in `convention`.
/// Landmark ids may be renumbered ([`file_ids`]). Priors and range-bearing
/// factors have no g2o line here and are an error, as is a variable
/// without a value.
pub fn write(graph: &PoseGraph, convention: Se3InfoConvention) -> Result<String, DatasetError> {
    let ids = file_ids(graph);
    let mut out = String::new();
    for (var, &id) in &ids {
        let value = graph
            .values
            .get(var)
            .ok_or_else(|| unsupported(format!("{var:?} has no value")))?;
        match (var, value) {
            (VarId::Pose(_), Value::Pose2(p)) => {
                let _ = write!(out, "VERTEX_SE2 {id}");
                push_numbers(&mut out, &[p.translation.x, p.translation.y, p.theta()]);
            }
            (VarId::Pose(_), Value::Pose3(p)) => {
                let _ = write!(out, "VERTEX_SE3:QUAT {id}");
                push_pose3(&mut out, p);
            }
            (VarId::Landmark(_), Value::Point2(p)) => {
                let _ = write!(out, "VERTEX_XY {id}");
                push_numbers(&mut out, p.as_slice());
            }
            (VarId::Landmark(_), Value::Point3(p)) => {
                let _ = write!(out, "VERTEX_TRACKXYZ {id}");
                push_numbers(&mut out, p.as_slice());
            }
            _ => {
                return Err(unsupported(format!(
                    "{var:?} has a value of the wrong kind"
                )));
            }
        }
        out.push('\n');
    }
    for var in &graph.fixed {
        let id = ids
            .get(var)
            .ok_or_else(|| unsupported(format!("fixed {var:?} is not in the graph")))?;
        let _ = writeln!(out, "FIX {id}");
    }
    for factor in &graph.factors {
        write_factor(&mut out, &factor.kind, &ids, convention)?;
        out.push('\n');
    }
    Ok(out)
}

fn push_pose3(out: &mut String, p: &Se3) {
    let q = p.rotation.0.quaternion();
    push_numbers(
        out,
        &[
            p.translation.x,
            p.translation.y,
            p.translation.z,
            q.i,
            q.j,
            q.k,
            q.w,
        ],
    );
}

fn write_factor(
    out: &mut String,
    kind: &FactorKind,
    ids: &BTreeMap<VarId, u64>,
    convention: Se3InfoConvention,
) -> Result<(), DatasetError> {
    let (a, b) = diptych_core::graph_ops::factor_variables(kind);
    let ia = ids[&a];
    let ib = b.map(|v| ids[&v]).unwrap_or(0);
    match kind {
        FactorKind::Between2 { z, information, .. } => {
            let _ = write!(out, "EDGE_SE2 {ia} {ib}");
            push_numbers(out, &[z.translation.x, z.translation.y, z.theta()]);
            push_numbers(out, &upper_entries(information));
        }
        FactorKind::Between3 { z, information, .. } => {
            let _ = write!(out, "EDGE_SE3:QUAT {ia} {ib}");
            push_pose3(out, z);
            push_numbers(
                out,
                &upper_entries(&se3_information_to_g2o(information, convention)),
            );
        }
        FactorKind::Position2 { z, information, .. } => {
            let _ = write!(out, "EDGE_SE2_XY {ia} {ib}");
            push_numbers(out, z.as_slice());
            push_numbers(out, &upper_entries(information));
        }
        FactorKind::Position3 { z, information, .. } => {
            let _ = write!(out, "EDGE_SE3_TRACKXYZ {ia} {ib} 0");
            push_numbers(out, z.as_slice());
            push_numbers(out, &upper_entries(information));
        }
        FactorKind::Prior2 { .. }
        | FactorKind::Prior3 { .. }
        | FactorKind::RangeBearing2 { .. } => {
            return Err(unsupported(format!(
                "a {} factor has no g2o form here",
                diptych_core::graph_ops::factor_type_name(kind)
            )));
        }
    }
    Ok(())
}
