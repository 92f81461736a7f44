//! `diptych datasets`: lists the embedded datasets and simulated worlds.

use crate::CliError;
use crate::output::print_json;
use diptych_datasets::embedded::{self, EmbeddedKind};
use diptych_datasets::laser_simulator::LASER_WORLDS;
use diptych_datasets::simulator::SIM_WORLDS;
use serde::Serialize;

#[derive(Serialize)]
struct Entry {
    name: String,
    kind: &'static str,
    description: String,
}

fn entries() -> Vec<Entry> {
    let mut list: Vec<Entry> = embedded::list()
        .iter()
        .map(|info| Entry {
            name: info.name.to_string(),
            kind: match info.kind {
                EmbeddedKind::Graph => "pose graph",
                EmbeddedKind::Stream => "step stream",
                EmbeddedKind::LaserLog => "laser log",
            },
            description: info.description.to_string(),
        })
        .collect();
    list.extend(
        SIM_WORLDS
            .iter()
            .chain(LASER_WORLDS.iter())
            .map(|(name, description)| Entry {
                name: format!("sim:{name}"),
                kind: "simulated stream",
                description: (*description).to_string(),
            }),
    );
    list
}

pub fn run(json: bool) -> Result<(), CliError> {
    let list = entries();
    if json {
        #[derive(Serialize)]
        struct Listing {
            datasets: Vec<Entry>,
        }
        return print_json(&Listing { datasets: list });
    }
    for entry in &list {
        outln!(
            "{:<20} {:<17} {}",
            entry.name,
            entry.kind,
            entry.description
        );
    }
    Ok(())
}
