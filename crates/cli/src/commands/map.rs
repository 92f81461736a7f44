//! `diptych map`: the occupancy map of a laser log along a trajectory
//! (occupancy grid mapping with known poses).

use crate::CliError;
use crate::args::MapArgs;
use crate::load::load_laser;
use crate::output::{map_files, write_all_or_none};
use diptych_datasets::relations::read_planar_trajectory_file;
use diptych_eval::interpolate_se2;
use diptych_geometry::Se2;
use diptych_laser::{InverseSensorModel, OccupancyGrid};
use diptych_models::MotionModel;

pub fn run(args: &MapArgs) -> Result<(), CliError> {
    let data = load_laser(&args.laser)?;
    let stream = &data.stream;
    let trajectory = match &args.poses {
        Some(path) => {
            let mut poses = read_planar_trajectory_file(path)?;
            poses.sort_by(|a, b| a.0.total_cmp(&b.0));
            Some(poses)
        }
        None => None,
    };
    let (times, poses): (Vec<f64>, Vec<Se2>) = trajectory.unwrap_or_default().into_iter().unzip();
    let model = InverseSensorModel::default();
    let mut grid = OccupancyGrid::new(args.resolution).map_err(|e| CliError::msg(e.to_string()))?;
    let mut odometry = stream.initial_pose;
    let mut mapped = 0;
    for step in &stream.steps {
        odometry = step
            .controls
            .iter()
            .fold(odometry, |x, u| stream.motion.predict(&x, u));
        let Some(scan) = &step.scan else { continue };
        let pose = if times.is_empty() {
            odometry
        } else {
            let (first, last) = (times[0], times[times.len() - 1]);
            interpolate_se2(&times, &poses, scan.time.clamp(first, last))
                .ok_or_else(|| CliError::msg("the trajectory has no pose".to_string()))?
        };
        model
            .integrate(&mut grid, scan, &pose)
            .map_err(|e| CliError::msg(format!("{}: {e}", data.name)))?;
        mapped += 1;
    }
    write_all_or_none(&map_files(&grid, &args.output)?)?;
    outln!(
        "{mapped} scans of {} mapped at {} m into {}.pgm/.yaml/.png",
        data.name,
        args.resolution,
        args.output.display()
    );
    Ok(())
}
