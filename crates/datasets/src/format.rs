//! Pose-graph file formats: recognising them, one entry point to read any
//! of them, one to write, and the options and warnings they share.
//!
//! | [`Format`] | tags | noise numbers |
//! |---|---|---|
//! | `g2o` | `VERTEX_SE2 EDGE_SE2 VERTEX_XY EDGE_SE2_XY VERTEX_SE3:QUAT EDGE_SE3:QUAT VERTEX_TRACKXYZ EDGE_SE3_TRACKXYZ FIX` | information, upper triangle row by row |
//! | `toro` | `VERTEX2 EDGE2 EQUIV VERTEX3 EDGE3 BR` | information; `EDGE2` in TORO order; `BR` standard deviations |
//! | `isam` | `ODOMETRY EDGE2 Constraint2 LANDMARK EDGE3 POINT3` | upper-triangular square root `R` of the information, `Omega = R^T R` |
//! | `isam-cov` | as `isam` (GTSAM's Victoria Park file) | covariance, upper triangle row by row |
//! | `tum` | `t x y z qx qy qz qw` | none (a trajectory) |
//!
//! Writers exist for g2o, TORO and TUM. Every writer writes the whole file
//! or nothing: it writes a temporary file next to the target and renames it.

use crate::error::DatasetError;
pub use crate::lines::INFORMATION_REPAIR_FLOOR;
use crate::lines::{decode, records};
use crate::{g2o, isam, toro, tum};
use diptych_core::graph::PoseGraph;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::io::Write;
use std::path::{Path, PathBuf};

/// A pose-graph file format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Format {
    /// g2o text format, 2D and 3D.
    G2o,
    /// TORO / HOG-Man `.graph` format (plus GTSAM's `BR` lines).
    Toro,
    /// iSAM format: square-root information noise.
    Isam,
    /// iSAM lines with covariance noise, as GTSAM's `victoria_park.txt`.
    IsamCovariance,
    /// TUM trajectory `t x y z qx qy qz qw` (poses only, no factors).
    Tum,
}

impl Format {
    /// Every format.
    pub const ALL: [Format; 5] = [
        Format::G2o,
        Format::Toro,
        Format::Isam,
        Format::IsamCovariance,
        Format::Tum,
    ];

    /// The canonical name (what [`Format::from_name`] accepts first).
    pub fn name(self) -> &'static str {
        match self {
            Format::G2o => "g2o",
            Format::Toro => "toro",
            Format::Isam => "isam",
            Format::IsamCovariance => "isam-cov",
            Format::Tum => "tum",
        }
    }

    /// Parses a format name (case-insensitive): `g2o`; `toro`, `graph`,
    /// `hogman`; `isam`; `isam-cov`, `gtsam-victoria`; `tum`.
    pub fn from_name(name: &str) -> Result<Format, DatasetError> {
        match name.to_ascii_lowercase().as_str() {
            "g2o" => Ok(Format::G2o),
            "toro" | "graph" | "hogman" => Ok(Format::Toro),
            "isam" => Ok(Format::Isam),
            "isam-cov" | "gtsam-victoria" => Ok(Format::IsamCovariance),
            "tum" => Ok(Format::Tum),
            _ => Err(DatasetError::Unrecognised(format!(
                "unknown format `{name}`; expected one of g2o, toro, isam, isam-cov, tum"
            ))),
        }
    }

    /// The format suggested by a file extension (`.g2o`, `.graph`, `.tum`),
    /// if any. Extensions are a fallback: [`Format::detect`] reads content.
    pub fn from_extension(path: &Path) -> Option<Format> {
        match path.extension()?.to_str()?.to_ascii_lowercase().as_str() {
            "g2o" => Some(Format::G2o),
            "graph" => Some(Format::Toro),
            "tum" => Some(Format::Tum),
            _ => None,
        }
    }

    /// Recognises the format from the tags of the meaningful lines.
    ///
    /// `VERTEX_*`, `EDGE_*` or `FIX` mean g2o; `VERTEX2`, `VERTEX3`,
    /// `EQUIV` or `BR` mean TORO; `ODOMETRY`, `LANDMARK`, `Constraint2` or
    /// `POINT3` mean iSAM; a line of 8 numbers means TUM. A file with only
    /// `EDGE2`/`EDGE3` lines (no vertices) is read as iSAM. iSAM and its
    /// covariance variant are told apart by the first 2D noise block: if
    /// every diagonal entry is below 0.01 it is a covariance (standard
    /// deviations under 0.1), since as a square-root information it would
    /// mean standard deviations over 100 m or rad.
    pub fn detect(text: &str) -> Option<Format> {
        let mut edges_only = false;
        for line in records(Path::new(""), text) {
            let tag = line.tag();
            match tag {
                "VERTEX2" | "VERTEX3" | "EQUIV" | "BR" => return Some(Format::Toro),
                "ODOMETRY" | "LANDMARK" | "Constraint2" | "POINT3" => {
                    return Some(isam_flavour(text));
                }
                "EDGE2" | "EDGE3" => edges_only = true,
                "FIX" => return Some(Format::G2o),
                _ if tag.starts_with("VERTEX_") || tag.starts_with("EDGE_") => {
                    return Some(Format::G2o);
                }
                _ if tag.parse::<f64>().is_ok() && line.remaining() == 7 => {
                    return Some(Format::Tum);
                }
                _ => {}
            }
        }
        edges_only.then(|| isam_flavour(text))
    }
}

impl fmt::Display for Format {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// [`Format::Isam`] or [`Format::IsamCovariance`], from the first 2D noise block.
fn isam_flavour(text: &str) -> Format {
    for mut line in records(Path::new(""), text) {
        let (skip, diagonal): (usize, &[usize]) = match line.tag() {
            "ODOMETRY" | "EDGE2" | "Constraint2" => (5, &[0, 3, 5]),
            "LANDMARK" => (4, &[0, 2]),
            _ => continue,
        };
        let mut noise = [f64::NAN; 6];
        for _ in 0..skip {
            if line.token("").is_err() {
                return Format::Isam;
            }
        }
        for v in noise.iter_mut() {
            match line.number("") {
                Ok(x) => *v = x,
                Err(_) => break,
            }
        }
        let covariance = diagonal.iter().all(|&k| noise[k].abs() < 0.01);
        return if covariance {
            Format::IsamCovariance
        } else {
            Format::Isam
        };
    }
    Format::Isam
}

/// How to read the rotation block of g2o `EDGE_SE3:QUAT` information.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Se3InfoConvention {
    /// GTSAM's `readG2o`: swap the `[t, q]` blocks into `[omega, v]`, no
    /// rescaling. Costs compare with GTSAM's.
    #[default]
    Gtsam,
    /// g2o's own meaning. g2o's `EdgeSE3` error is `[t_err, q_err.xyz]`,
    /// where the vector part of the error quaternion is
    /// `sin(|omega|/2) omega/|omega| ~ omega/2`. So `e_g2o = M e` with
    /// `M = blockdiag(I3, I3/2)` over `[t, omega]`, and
    /// `e_g2o^T Omega_g2o e_g2o = e^T (M Omega_g2o M) e`: the rotation
    /// block is scaled by 1/4, the translation-rotation cross terms by 1/2,
    /// the translation block is unchanged; then the blocks are swapped into
    /// `[omega, v]`. Costs then compare with g2o's chi2 (to first order).
    G2oFaithful,
}

/// Options of the readers.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ReadOptions {
    /// Reading of g2o SE3 information (default: GTSAM's).
    pub se3_information: Se3InfoConvention,
    /// Skip lines with unknown tags (collecting a [`Warning`]) instead of
    /// failing.
    pub lenient: bool,
    /// g2o and TORO information matrices that are not positive definite
    /// (some published files have one with a negative eigenvalue) are
    /// repaired instead of refused: their eigenvalues are raised to at least
    /// [`INFORMATION_REPAIR_FLOOR`]
    /// times the largest one, eigenvectors kept, with a [`Warning`] per
    /// repaired edge and one with their count. A matrix without a positive
    /// eigenvalue is still refused.
    pub repair_information: bool,
}

/// Something a reader accepted but the user should know.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Warning {
    /// The file.
    pub file: PathBuf,
    /// 1-based line, if the warning is about one line.
    pub line: Option<usize>,
    /// What happened.
    pub message: String,
}

impl fmt::Display for Warning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.line {
            Some(line) => write!(f, "{}:{line}: {}", self.file.display(), self.message),
            None => write!(f, "{}: {}", self.file.display(), self.message),
        }
    }
}

/// Reads a pose graph from `path` in `format`, or in the format
/// [`Format::detect`] finds (falling back to the file extension).
pub fn read_graph(
    path: &Path,
    format: Option<Format>,
    options: &ReadOptions,
) -> Result<(PoseGraph, Vec<Warning>), DatasetError> {
    let bytes = std::fs::read(path).map_err(|source| DatasetError::Io {
        file: path.to_path_buf(),
        source,
    })?;
    let format = match format {
        Some(f) => Some(f),
        None => std::str::from_utf8(&bytes)
            .ok()
            .and_then(Format::detect)
            .or_else(|| Format::from_extension(path)),
    };
    read_graph_bytes(&bytes, path, format, options)
}

/// Reads a pose graph from text; `name` is the file name used in errors.
pub fn read_graph_str(
    text: &str,
    name: impl AsRef<Path>,
    format: Option<Format>,
    options: &ReadOptions,
) -> Result<(PoseGraph, Vec<Warning>), DatasetError> {
    let file = name.as_ref();
    let format = match format.or_else(|| Format::detect(text)) {
        Some(f) => f,
        None if records(file, text).next().is_none() => {
            return Err(DatasetError::Empty {
                file: file.to_path_buf(),
            });
        }
        None => {
            return Err(DatasetError::Unrecognised(format!(
                "{}: the pose-graph format could not be recognised; name it explicitly",
                file.display()
            )));
        }
    };
    match format {
        Format::G2o => g2o::read(text, file, options),
        Format::Toro => toro::read(text, file, options),
        Format::Isam => isam::read(text, file, isam::Noise::SqrtInformation, options),
        Format::IsamCovariance => isam::read(text, file, isam::Noise::Covariance, options),
        Format::Tum => tum::read_graph(text, file),
    }
}

/// Reads a pose graph from raw bytes (checked to be UTF-8 first); `name`
/// is the file name used in errors.
pub fn read_graph_bytes(
    bytes: &[u8],
    name: impl AsRef<Path>,
    format: Option<Format>,
    options: &ReadOptions,
) -> Result<(PoseGraph, Vec<Warning>), DatasetError> {
    let file = name.as_ref();
    let text = decode(file, bytes)?;
    read_graph_str(text, file, format, options)
}

/// Writes `graph` to `path` in `format` (g2o, TORO or TUM), whole or not
/// at all. g2o SE3 information is written in GTSAM's convention; use
/// [`g2o::write`] for the other.
pub fn write_graph(path: &Path, graph: &PoseGraph, format: Format) -> Result<(), DatasetError> {
    let text = render(graph, format).map_err(|e| match e {
        DatasetError::Invalid { message, .. } => DatasetError::Invalid {
            file: path.to_path_buf(),
            message,
        },
        other => other,
    })?;
    write_atomically(path, text.as_bytes())
}

/// The text [`write_graph`] writes.
pub fn render(graph: &PoseGraph, format: Format) -> Result<String, DatasetError> {
    Ok(match format {
        Format::G2o => g2o::write(graph, Se3InfoConvention::Gtsam)?,
        Format::Toro => toro::write(graph)?,
        Format::Tum => tum::write_trajectory(&tum::trajectory_from_graph(graph)?),
        Format::Isam | Format::IsamCovariance => {
            return Err(DatasetError::Unrecognised(format!(
                "writing the {} format is not supported; use g2o or toro",
                format.name()
            )));
        }
    })
}

/// Writes `bytes` to a temporary file in the directory of `path`, then
/// renames it over `path`: readers see the old file or the whole new one.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), DatasetError> {
    let io = |source| DatasetError::Io {
        file: path.to_path_buf(),
        source,
    };
    let name = path.file_name().ok_or_else(|| DatasetError::Invalid {
        file: path.to_path_buf(),
        message: "not a file name".to_string(),
    })?;
    let mut temp_name = std::ffi::OsString::from(".");
    temp_name.push(name);
    temp_name.push(format!(".{}.tmp", std::process::id()));
    let temp = path.with_file_name(temp_name);
    let result = std::fs::File::create(&temp).and_then(|mut f| {
        f.write_all(bytes)?;
        f.sync_all()
    });
    if let Err(e) = result.and_then(|()| std::fs::rename(&temp, path)) {
        // Best effort: the temporary file may not exist.
        let _ = std::fs::remove_file(&temp);
        return Err(io(e));
    }
    Ok(())
}

/// Appends ` v` for each number, formatted so that it reads back to the
/// same `f64`: the shortest such decimal (at most 17 significant digits),
/// in exponent form when very large or small.
pub(crate) fn push_numbers(out: &mut String, values: &[f64]) {
    use std::fmt::Write as _;
    for &v in values {
        let a = v.abs();
        // Writing to a String cannot fail.
        let _ = if a == 0.0 || (1e-5..1e16).contains(&a) {
            write!(out, " {v}")
        } else {
            write!(out, " {v:e}")
        };
    }
}
