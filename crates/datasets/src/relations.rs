//! Kümmerle et al. (2009) relations files (`.relations`): the reference
//! relative poses between pairs of laser-scan times against which a SLAM
//! trajectory is scored (the metric is `diptych_eval::relations`).
//!
//! One relation a line, `timestamp1 timestamp2 x y z roll pitch yaw`: the
//! pose at `timestamp2` expressed in the frame of the pose at `timestamp1`
//! (`x_1^-1 x_2`), metres and radians; the timestamps are the scans'
//! `ipc_timestamp`s, in seconds. Lines are in no particular order; `#`
//! lines (an optional header) and blank lines are skipped. The files are
//! planar: the reader keeps `(x, y, yaw)` and checks that `z`, `roll` and
//! `pitch` are finite numbers, not that they are zero.

use crate::error::DatasetError;
use crate::lines::{decode, records};
use diptych_geometry::Se2;
use std::path::Path;

/// One relation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Relation {
    /// 1-based line of the file it was read from (0 for a relation not
    /// read from a file).
    pub line: usize,
    /// Time of the first pose, s.
    pub t1: f64,
    /// Time of the second pose, s.
    pub t2: f64,
    /// The second pose in the frame of the first, `x_1^-1 x_2`.
    pub delta: Se2,
}

/// Reads a relations file from text; `file` names it in errors.
pub fn read_relations(text: &str, file: &Path) -> Result<Vec<Relation>, DatasetError> {
    let mut out = Vec::new();
    for line in records(file, text) {
        let mut line = line.restart();
        let [t1, t2] = line.numbers::<2>("a timestamp (s)")?;
        let [x, y, _z] = line.numbers::<3>("a number (x y z)")?;
        let [_roll, _pitch, yaw] = line.numbers::<3>("an angle (roll pitch yaw)")?;
        line.finish()?;
        out.push(Relation {
            line: line.line_number(),
            t1,
            t2,
            delta: Se2::new(x, y, yaw),
        });
    }
    if out.is_empty() {
        return Err(DatasetError::Empty {
            file: file.to_path_buf(),
        });
    }
    Ok(out)
}

/// Reads a relations file.
pub fn read_relations_file(path: &Path) -> Result<Vec<Relation>, DatasetError> {
    let bytes = std::fs::read(path).map_err(|source| DatasetError::Io {
        file: path.to_path_buf(),
        source,
    })?;
    read_relations(decode(path, &bytes)?, path)
}

/// A planar trajectory `(time s, world_from_body)` to score against
/// relations, from a file that is either a TUM trajectory (each pose
/// projected to the plane: `x`, `y` and the yaw of its rotation) or a
/// CARMEN log, gzip-compressed or not, whose scans' pose fields hold the
/// trajectory ([`crate::carmen::CarmenLog::pose_trajectory`], a corrected
/// log). It is a CARMEN log when the first token of its first meaningful
/// line is not a number.
pub fn read_planar_trajectory_file(path: &Path) -> Result<Vec<(f64, Se2)>, DatasetError> {
    let bytes = std::fs::read(path).map_err(|source| DatasetError::Io {
        file: path.to_path_buf(),
        source,
    })?;
    let text = crate::carmen::maybe_gunzip(&bytes, path)?;
    let text = decode(path, &text)?;
    let is_tum = records(path, text)
        .next()
        .is_some_and(|line| line.tag().parse::<f64>().is_ok());
    if is_tum {
        Ok(crate::tum::read_trajectory(text, path)?
            .into_iter()
            .map(|p| {
                let (_, _, yaw) = p.pose.rotation.to_rpy();
                let t = p.pose.translation;
                (p.time, Se2::new(t.x, t.y, yaw))
            })
            .collect())
    } else {
        let log = crate::carmen::read_carmen(
            text.as_bytes(),
            path,
            &crate::carmen::CarmenReadOptions::default(),
        )?;
        log.pose_trajectory()
    }
}
