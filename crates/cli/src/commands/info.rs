//! `diptych info`: format, counts, id ranges and connectivity.

use crate::CliError;
use crate::args::DatasetArgs;
use crate::load::{load, source_options};
use crate::output::print_json;
use diptych_core::graph_ops::summarise;
use diptych_datasets::source::Dataset;
use diptych_datasets::stream_summary::summarise_stream;

pub fn run(args: &DatasetArgs, json: bool) -> Result<(), CliError> {
    let loaded = load(args, &source_options(args))?;
    match &loaded.dataset {
        Dataset::Graph { graph, format, .. } => {
            let summary = summarise(graph, Some(format.name()));
            if json {
                return print_json(&summary);
            }
            outln!("{}: pose graph ({})", loaded.name, loaded.format);
            outln!("  poses          {}", summary.poses);
            outln!("  landmarks      {}", summary.landmarks);
            outln!("  factors        {}", summary.factors);
            for (kind, count) in &summary.factors_by_type {
                outln!("    {kind:<20} {count}");
            }
            outln!("  loop closures  {}", summary.loop_closures);
            outln!("  components     {}", summary.components);
            if let Some(ids) = summary.pose_ids {
                outln!("  pose ids       {}..={}", ids.min, ids.max);
            }
            if let Some(ids) = summary.landmark_ids {
                outln!("  landmark ids   {}..={}", ids.min, ids.max);
            }
            outln!("  ground truth   {}", summary.ground_truth);
        }
        Dataset::Stream(stream) => {
            let summary = summarise_stream(stream, &loaded.format);
            if json {
                return print_json(&summary);
            }
            outln!("{}: step stream ({})", loaded.name, loaded.format);
            outln!("  steps          {}", summary.steps);
            outln!("  poses          {}", summary.poses);
            outln!("  landmarks      {}", summary.landmarks);
            outln!(
                "  observations   {} ({} with known landmark)",
                summary.observations,
                summary.known_associations
            );
            outln!("  controls       {}", summary.controls);
            outln!("  duration       {:.1} s", summary.duration_s);
            outln!("  ground truth   {}", summary.ground_truth);
            if summary.position_fixes > 0 {
                outln!("  position fixes {}", summary.position_fixes);
            }
        }
    }
    Ok(())
}
