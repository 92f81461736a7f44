//! One module per subcommand.

mod certify;
mod compare;
mod convert;
mod datasets;
mod fastslam;
mod gridslam;
mod incremental;
mod info;
mod laserslam;
mod map;
mod optimize;
mod relations;
mod simulate;
mod sweep;

use crate::CliError;
use crate::args::{Cli, Command, DemoArgs};

/// Runs the parsed command line.
pub fn run(cli: Cli) -> Result<(), CliError> {
    match cli
        .command
        .unwrap_or_else(|| Command::Demo(DemoArgs::default()))
    {
        Command::Info { dataset, json } => info::run(&dataset, json),
        Command::Convert {
            dataset,
            output,
            to,
        } => convert::run(&dataset, &output, to.as_deref()),
        Command::Simulate {
            world,
            steps,
            seed,
            noise_scale,
            output,
            json,
        } => simulate::run(&world, steps, seed, noise_scale, &output, json),
        Command::Datasets { json } => datasets::run(json),
        Command::Optimize(args) => optimize::run(&args),
        Command::Certify(args) => certify::run(&args),
        Command::Fastslam(args) => fastslam::run(&args),
        Command::Incremental(args) => incremental::run(&args),
        Command::Gridslam(args) => gridslam::run(&args),
        Command::Laserslam(args) => laserslam::run(&args),
        Command::Map(args) => map::run(&args),
        Command::Compare(args) => compare::run(&args),
        Command::Sweep(args) => sweep::run(&args),
        Command::Relations {
            trajectory,
            relations,
            json,
        } => relations::run(&trajectory, &relations, json),
        Command::Demo(args) => compare::demo(&args),
    }
}
