//! The TORO / HOG-Man `.graph` format, 2D and 3D, with GTSAM's `BR` lines.
//!
//! Lines (poses and landmarks share one id space):
//! - `VERTEX2 id x y theta`
//! - `EDGE2 i j dx dy dtheta ff fs ss rr fr sr`: information in **TORO
//!   order** (f = forward/x, s = sideways/y, r = rotation/theta), i.e.
//!   `Omega = [[ff fs fr] [fs ss sr] [fr sr rr]]` over `[x, y, theta]`.
//! - `EQUIV i j`: TORO merges the two vertices. It is ignored here, as
//!   GTSAM ignores it; one warning counts the ignored lines.
//! - `VERTEX3 id x y z roll pitch yaw`, rotation `Rz(yaw) Ry(pitch) Rx(roll)`.
//! - `EDGE3 i j x y z roll pitch yaw` + 21: upper triangle, row by row, of
//!   the information over `[x, y, z, roll, pitch, yaw]`. It is stored over
//!   `[omega, v]` by swapping the blocks, taking the information on small
//!   roll-pitch-yaw errors as information on the rotation vector (equal to
//!   first order at the measurement). An `EDGE3` with only the 6 pose
//!   numbers gets the identity information and a warning.
//! - `BR i l bearing range sigma_bearing sigma_range`: range and bearing of
//!   landmark `l` from pose `i`, information `diag(1/sigma_range^2,
//!   1/sigma_bearing^2)` over `[range, bearing]`.

use crate::builder::{Builder, IdSpace, ValueType};
use crate::error::{DatasetError, ParseError};
use crate::format::{ReadOptions, Warning, push_numbers};
use crate::g2o::{file_ids, swap_blocks, unsupported};
use crate::lines::{Line, records, symmetric_from_upper, upper_entries};
use diptych_core::graph::{FactorKind, PoseGraph, Value, VarId};
use diptych_geometry::{Se2, Se3, So3};
use nalgebra::{Matrix2, Matrix3, Matrix6, Vector3};
use std::fmt::Write as _;
use std::path::Path;

const TAGS: &str = "a TORO tag (VERTEX2, EDGE2, EQUIV, VERTEX3, EDGE3, BR)";

/// Reads TORO text; `file` names the source in errors.
pub fn read(
    text: &str,
    file: &Path,
    options: &ReadOptions,
) -> Result<(PoseGraph, Vec<Warning>), DatasetError> {
    let mut b =
        Builder::new(file, IdSpace::Shared).repairing_information(options.repair_information);
    let mut equivalences = 0usize;
    let mut bare_edges = 0usize;
    for mut line in records(file, text) {
        match line.tag() {
            "VERTEX2" => vertex2(&mut b, &mut line)?,
            "EDGE2" => edge2(&mut b, &mut line)?,
            "VERTEX3" => vertex3(&mut b, &mut line)?,
            "EDGE3" => bare_edges += usize::from(edge3(&mut b, &mut line)?),
            "BR" => bearing_range(&mut b, &mut line)?,
            "EQUIV" => {
                line.id("a vertex id")?;
                line.id("a vertex id")?;
                line.finish()?;
                equivalences += 1;
            }
            _ => b.unknown_tag(&line, options.lenient, TAGS)?,
        }
    }
    if equivalences > 0 {
        b.warn(
            None,
            format!("ignored {equivalences} EQUIV lines (vertices are not merged)"),
        );
    }
    if bare_edges > 0 {
        b.warn(
            None,
            format!("{bare_edges} EDGE3 lines without information got the identity"),
        );
    }
    b.finish()
}

fn id_at(line: &mut Line<'_>, what: &str) -> Result<(u64, usize), ParseError> {
    let column = line.next_column();
    Ok((line.id(what)?, column))
}

fn vertex2(b: &mut Builder<'_>, line: &mut Line<'_>) -> Result<(), ParseError> {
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

/// TORO-order information `ff fs ss rr fr sr` as a matrix over `[x, y, theta]`.
pub fn information_from_toro_order(t: &[f64; 6]) -> Matrix3<f64> {
    let [ff, fs, ss, rr, fr, sr] = *t;
    Matrix3::new(ff, fs, fr, fs, ss, sr, fr, sr, rr)
}

/// Inverse of [`information_from_toro_order`].
pub fn information_to_toro_order(m: &Matrix3<f64>) -> [f64; 6] {
    [
        m[(0, 0)],
        m[(0, 1)],
        m[(1, 1)],
        m[(2, 2)],
        m[(0, 2)],
        m[(1, 2)],
    ]
}

fn edge2(b: &mut Builder<'_>, line: &mut Line<'_>) -> Result<(), ParseError> {
    let (i, ci) = id_at(line, "a pose id")?;
    let (j, cj) = id_at(line, "a pose id")?;
    let [x, y, theta] = line.numbers::<3>("a number (dx dy dtheta)")?;
    let column = line.next_column();
    let toro = line.numbers::<6>("an information entry (ff fs ss rr fr sr)")?;
    line.finish()?;
    let information = b.information(line, column, information_from_toro_order(&toro))?;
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

/// `x y z roll pitch yaw` as a pose.
fn pose_rpy(line: &mut Line<'_>) -> Result<Se3, ParseError> {
    let [x, y, z, roll, pitch, yaw] = line.numbers::<6>("a number (x y z roll pitch yaw)")?;
    Ok(Se3::from_parts(
        So3::from_rpy(roll, pitch, yaw),
        Vector3::new(x, y, z),
    ))
}

fn vertex3(b: &mut Builder<'_>, line: &mut Line<'_>) -> Result<(), ParseError> {
    let (id, column) = id_at(line, "a vertex id")?;
    let pose = pose_rpy(line)?;
    line.finish()?;
    b.vertex(line, column, VarId::Pose(id), Value::Pose3(pose))
}

/// Reads an `EDGE3`; returns true if it had no information.
fn edge3(b: &mut Builder<'_>, line: &mut Line<'_>) -> Result<bool, ParseError> {
    let (i, ci) = id_at(line, "a pose id")?;
    let (j, cj) = id_at(line, "a pose id")?;
    let z = pose_rpy(line)?;
    let bare = !line.has_more();
    let information = if bare {
        Matrix6::identity()
    } else {
        let column = line.next_column();
        let upper = line.numbers::<21>("an information entry (21 numbers)")?;
        line.finish()?;
        let file_order = b.information(line, column, symmetric_from_upper::<6>(&upper))?;
        swap_blocks(&file_order)
    };
    let (from, to) = (VarId::Pose(i), VarId::Pose(j));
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
    Ok(bare)
}

fn bearing_range(b: &mut Builder<'_>, line: &mut Line<'_>) -> Result<(), ParseError> {
    let (i, ci) = id_at(line, "a pose id")?;
    let (l, cl) = id_at(line, "a landmark id")?;
    let [bearing, range] = line.numbers::<2>("a number (bearing range)")?;
    let column = line.next_column();
    let [sigma_bearing, sigma_range] = line.numbers::<2>("a standard deviation (bearing range)")?;
    line.finish()?;
    if !(sigma_bearing > 0.0 && sigma_range > 0.0) {
        return Err(line.error(
            column,
            "positive standard deviations",
            format!("{sigma_bearing} {sigma_range}"),
        ));
    }
    let information = b.information(
        line,
        column,
        Matrix2::new(
            1.0 / (sigma_range * sigma_range),
            0.0,
            0.0,
            1.0 / (sigma_bearing * sigma_bearing),
        ),
    )?;
    let (pose, landmark) = (VarId::Pose(i), VarId::Landmark(l));
    let kind = FactorKind::RangeBearing2 {
        pose,
        landmark,
        range,
        bearing,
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

/// Writes `graph` as TORO text: pose vertices in id order, then factors in
/// order, numbers in the shortest form that reads back to the same `f64`.
/// TORO has no landmark vertices: landmark values are not written (a
/// reader initialises them from their first observation). Landmark ids may
/// be renumbered as for g2o ([`file_ids`]). Range-bearing factors become
/// `BR` lines and need a diagonal information. Priors, position factors
/// and fixed variables have no TORO form and are an error.
pub fn write(graph: &PoseGraph) -> Result<String, DatasetError> {
    if !graph.fixed.is_empty() {
        return Err(unsupported(
            "TORO cannot express fixed variables".to_string(),
        ));
    }
    let ids = file_ids(graph);
    let mut out = String::new();
    for (var, &id) in &ids {
        match (var, graph.values.get(var)) {
            (VarId::Pose(_), Some(Value::Pose2(p))) => {
                let _ = write!(out, "VERTEX2 {id}");
                push_numbers(&mut out, &[p.translation.x, p.translation.y, p.theta()]);
            }
            (VarId::Pose(_), Some(Value::Pose3(p))) => {
                let _ = write!(out, "VERTEX3 {id}");
                push_pose_rpy(&mut out, p);
            }
            (VarId::Landmark(_), Some(Value::Point2(_) | Value::Point3(_))) => continue,
            (_, None) => return Err(unsupported(format!("{var:?} has no value"))),
            _ => {
                return Err(unsupported(format!(
                    "{var:?} has a value of the wrong kind"
                )));
            }
        }
        out.push('\n');
    }
    for factor in &graph.factors {
        let (a, b) = diptych_core::graph_ops::factor_variables(&factor.kind);
        let ia = ids[&a];
        let ib = b.map(|v| ids[&v]).unwrap_or(0);
        match &factor.kind {
            FactorKind::Between2 { z, information, .. } => {
                let _ = write!(out, "EDGE2 {ia} {ib}");
                push_numbers(&mut out, &[z.translation.x, z.translation.y, z.theta()]);
                push_numbers(&mut out, &information_to_toro_order(information));
            }
            FactorKind::Between3 { z, information, .. } => {
                let _ = write!(out, "EDGE3 {ia} {ib}");
                push_pose_rpy(&mut out, z);
                push_numbers(&mut out, &upper_entries(&swap_blocks(information)));
            }
            FactorKind::RangeBearing2 {
                range,
                bearing,
                information,
                ..
            } => {
                if information[(0, 1)] != 0.0 || information[(1, 0)] != 0.0 {
                    return Err(unsupported(
                        "a BR line needs a diagonal information".to_string(),
                    ));
                }
                let _ = write!(out, "BR {ia} {ib}");
                let sigma_range = 1.0 / information[(0, 0)].sqrt();
                let sigma_bearing = 1.0 / information[(1, 1)].sqrt();
                push_numbers(&mut out, &[*bearing, *range, sigma_bearing, sigma_range]);
            }
            other => {
                return Err(unsupported(format!(
                    "a {} factor has no TORO form",
                    diptych_core::graph_ops::factor_type_name(other)
                )));
            }
        }
        out.push('\n');
    }
    Ok(out)
}

fn push_pose_rpy(out: &mut String, p: &Se3) {
    let (roll, pitch, yaw) = p.rotation.to_rpy();
    push_numbers(
        out,
        &[
            p.translation.x,
            p.translation.y,
            p.translation.z,
            roll,
            pitch,
            yaw,
        ],
    );
}
