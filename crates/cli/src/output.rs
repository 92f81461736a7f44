//! Output helpers: JSON on stdout, progress on stderr, and output files
//! written all or none.

use crate::CliError;
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Prints one JSON object on stdout.
pub fn print_json<T: Serialize>(value: &T) -> Result<(), CliError> {
    let text = serde_json::to_string_pretty(value)
        .map_err(|e| CliError::msg(format!("could not encode JSON: {e}")))?;
    outln!("{text}");
    Ok(())
}

/// A progress bar over `len` items on stderr, hidden when `quiet`.
pub fn progress_bar(len: u64, label: &str, quiet: bool) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(len);
    let style =
        ProgressStyle::with_template("{prefix:>10} [{bar:40}] {pos}/{len} {elapsed_precise} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> ");
    bar.set_style(style);
    bar.set_prefix(label.to_string());
    bar
}

/// A planar trajectory as TUM poses (z = 0, yaw rotation), pairing poses
/// with times in order.
pub fn planar_trajectory(
    times: impl IntoIterator<Item = f64>,
    poses: &[diptych_geometry::Se2],
) -> Vec<diptych_datasets::tum::TimedPose> {
    use diptych_geometry::{Se3, So3};
    times
        .into_iter()
        .zip(poses)
        .map(|(time, pose)| diptych_datasets::tum::TimedPose {
            time,
            pose: Se3::from_parts(
                So3::from_rpy(0.0, 0.0, pose.theta()),
                nalgebra::Vector3::new(pose.x(), pose.y(), 0.0),
            ),
        })
        .collect()
}

/// The files of `<base>.pgm`, `<base>.yaml` (ROS `map_server`, naming the
/// image by file name) and `<base>.png` of the known part of `grid`.
///
/// Errors: an empty grid, a PNG that cannot be encoded.
pub fn map_files(
    grid: &diptych_laser::OccupancyGrid,
    base: &Path,
) -> Result<Vec<(PathBuf, Vec<u8>)>, CliError> {
    let image =
        diptych_laser::MapImage::from_grid(grid).map_err(|e| CliError::msg(e.to_string()))?;
    let png = image
        .png()
        .map_err(|e| CliError::msg(format!("{}: {e}", base.display())))?;
    let mut files = diptych_laser::map_server_files(&image, base).to_vec();
    files.push((base.with_extension("png"), png));
    Ok(files)
}

/// Writes every file of `files` or none: each goes to a temporary sibling
/// first, and only once all are written are they renamed onto their paths;
/// on a failure the temporary files are removed and the error names the
/// path. An existing file at a path is replaced only by the rename.
pub fn write_all_or_none(files: &[(PathBuf, Vec<u8>)]) -> Result<(), CliError> {
    let temp_of = |path: &Path| {
        let mut name = std::ffi::OsString::from(".");
        name.push(path.file_name().unwrap_or_default());
        name.push(format!(".{}.partial", std::process::id()));
        path.with_file_name(name)
    };
    let fail = |path: &Path, e: std::io::Error| CliError::msg(format!("{}: {e}", path.display()));
    let mut written = Vec::new();
    let mut result = Ok(());
    for (path, bytes) in files {
        if path.file_name().is_none() {
            result = Err(CliError::msg(format!(
                "{}: not a file name",
                path.display()
            )));
            break;
        }
        let temp = temp_of(path);
        if let Err(e) = std::fs::write(&temp, bytes) {
            let _ = std::fs::remove_file(&temp);
            result = Err(fail(path, e));
            break;
        }
        written.push((temp, path));
    }
    if result.is_ok() {
        for (temp, path) in &written {
            if let Err(e) = std::fs::rename(temp, path) {
                result = Err(fail(path, e));
                break;
            }
        }
    }
    if result.is_err() {
        for (temp, _) in &written {
            // Best effort: a renamed temporary file no longer exists.
            let _ = std::fs::remove_file(temp);
        }
    }
    result
}
