//! TUM trajectories: one pose per line, `t x y z qx qy qz qw` (time in
//! seconds, `world_from_body` translation in metres, unit quaternion
//! scalar-last), as read by the `evo` tool. `#` lines are comments.

use crate::error::{DatasetError, ParseError};
use crate::format::{Warning, push_numbers, write_atomically};
use crate::lines::{Line, decode, records, rotation_from_xyzw};
use diptych_core::graph::{PoseGraph, Value, VarId};
use diptych_geometry::{Se3, So3};
use nalgebra::Vector3;
use std::path::Path;

/// One pose of a trajectory, at a time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TimedPose {
    /// Time, seconds.
    pub time: f64,
    /// `world_from_body`.
    pub pose: Se3,
}

fn timed_pose(line: &mut Line<'_>) -> Result<TimedPose, ParseError> {
    let time = line.number("a time stamp")?;
    let [x, y, z] = line.numbers::<3>("a number (x y z)")?;
    let column = line.next_column();
    let q = line.numbers::<4>("a number (qx qy qz qw)")?;
    line.finish()?;
    let rotation = rotation_from_xyzw(line, column, q)?;
    Ok(TimedPose {
        time,
        pose: Se3::from_parts(rotation, Vector3::new(x, y, z)),
    })
}

/// Reads a TUM trajectory from text; `file` names the source in errors.
pub fn read_trajectory(text: &str, file: &Path) -> Result<Vec<TimedPose>, DatasetError> {
    let mut poses = Vec::new();
    for line in records(file, text) {
        // The first token (the "tag") is the time stamp.
        let mut whole = line.restart();
        poses.push(timed_pose(&mut whole)?);
    }
    if poses.is_empty() {
        return Err(DatasetError::Empty {
            file: file.to_path_buf(),
        });
    }
    Ok(poses)
}

/// Reads a TUM trajectory file.
pub fn read_trajectory_file(path: &Path) -> Result<Vec<TimedPose>, DatasetError> {
    let bytes = std::fs::read(path).map_err(|source| DatasetError::Io {
        file: path.to_path_buf(),
        source,
    })?;
    read_trajectory(decode(path, &bytes)?, path)
}

/// A TUM trajectory as a graph: pose `k` (0-based, in file order) holds
/// the `k`-th pose; there are no factors and the times are dropped (use
/// [`read_trajectory`] to keep them).
pub fn read_graph(text: &str, file: &Path) -> Result<(PoseGraph, Vec<Warning>), DatasetError> {
    let poses = read_trajectory(text, file)?;
    let mut graph = PoseGraph::default();
    for (k, p) in (0u64..).zip(poses) {
        graph.values.insert(VarId::Pose(k), Value::Pose3(p.pose));
    }
    Ok((graph, Vec::new()))
}

/// The poses of `graph` in id order, each with its id as the time stamp.
/// Planar poses are lifted to `z = 0` with a rotation about z.
pub fn trajectory_from_graph(graph: &PoseGraph) -> Result<Vec<TimedPose>, DatasetError> {
    let poses: Vec<TimedPose> = graph
        .values
        .iter()
        .filter_map(|(var, value)| {
            let VarId::Pose(id) = var else { return None };
            let pose = match value {
                Value::Pose3(p) => *p,
                Value::Pose2(p) => Se3::from_parts(
                    So3::from_rpy(0.0, 0.0, p.theta()),
                    Vector3::new(p.translation.x, p.translation.y, 0.0),
                ),
                Value::Point2(_) | Value::Point3(_) => return None,
            };
            Some(TimedPose {
                time: *id as f64,
                pose,
            })
        })
        .collect();
    if poses.is_empty() {
        return Err(DatasetError::Invalid {
            file: Default::default(),
            message: "the graph has no poses".into(),
        });
    }
    Ok(poses)
}

/// A trajectory as TUM text, numbers in the shortest form that reads back
/// to the same `f64`, quaternions as stored.
pub fn write_trajectory(poses: &[TimedPose]) -> String {
    let mut out = String::new();
    let mut line = String::new();
    for p in poses {
        let q = p.pose.rotation.0.quaternion();
        let t = &p.pose.translation;
        line.clear();
        push_numbers(&mut line, &[p.time, t.x, t.y, t.z, q.i, q.j, q.k, q.w]);
        // push_numbers puts a space before every number.
        out.push_str(line.trim_start());
        out.push('\n');
    }
    out
}

/// Writes a TUM trajectory file, whole or not at all.
pub fn write_trajectory_file(path: &Path, poses: &[TimedPose]) -> Result<(), DatasetError> {
    write_atomically(path, write_trajectory(poses).as_bytes())
}
