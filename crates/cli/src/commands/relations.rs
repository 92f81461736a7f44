//! `diptych relations`: a trajectory scored against Kümmerle et al.'s
//! relations (`diptych_eval::relations`).

use crate::CliError;
use crate::output::print_json;
use diptych_datasets::embedded;
use diptych_datasets::relations::{
    read_planar_trajectory_file, read_relations, read_relations_file,
};
use diptych_eval::relations::{RelationsScore, relations_score};
use serde::Serialize;
use std::path::Path;

#[derive(Serialize)]
struct Report<'a> {
    trajectory: &'a Path,
    relations: &'a Path,
    poses: usize,
    #[serde(flatten)]
    score: RelationsScore,
}

pub fn run(trajectory: &Path, relations: &Path, json: bool) -> Result<(), CliError> {
    let mut poses = read_planar_trajectory_file(trajectory)?;
    // A trajectory file need not be in time order; the metric needs it.
    poses.sort_by(|a, b| a.0.total_cmp(&b.0));
    let relation_list = match relations.to_str().and_then(embedded::laser_log) {
        Some(log) if !relations.exists() => {
            read_relations(log.relations, Path::new(log.relations_file))?
        }
        _ => read_relations_file(relations)?,
    };
    let (times, trajectory_poses): (Vec<f64>, Vec<_>) = poses.iter().copied().unzip();
    let score = relations_score(&times, &trajectory_poses, &relation_list)
        .map_err(|e| CliError::msg(format!("{}: {e}", trajectory.display())))?;
    if json {
        return print_json(&Report {
            trajectory,
            relations,
            poses: poses.len(),
            score,
        });
    }
    let row = |name: &str, m: &diptych_eval::MeanStd, unit: &str| {
        outln!("{name:<24} {:.5} +/- {:.5} {unit}", m.mean, m.std);
    };
    row("Abs translational error", &score.abs_translation_m, "m");
    row(
        "Sqr translational error",
        &score.squared_translation_m2,
        "m^2",
    );
    row("Abs rotational error", &score.abs_rotation_deg, "deg");
    row(
        "Sqr rotational error",
        &score.squared_rotation_deg2,
        "deg^2",
    );
    outln!(
        "{} relations, {} poses; {} relation times outside the trajectory (clamped to its ends)",
        score.count,
        poses.len(),
        score.clamped_lookups
    );
    outln!("convention: E = (pose1^-1 pose2) expected^-1 (Cartographer's), sample std (n-1)");
    Ok(())
}
