//! The stream of each run as the estimators receive it.

use super::config::CompareConfig;
use crate::EvalError;
use crate::source::StreamSource;
use diptych_core::Rule;
use diptych_core::Stream;

/// Drops observations without a landmark id (and their truth entries).
fn keep_identified(stream: &mut Stream) {
    let keep: Vec<Vec<bool>> = stream
        .steps
        .iter()
        .map(|s| {
            s.observations
                .iter()
                .map(|o| o.landmark.is_some())
                .collect()
        })
        .collect();
    for (step, keep) in stream.steps.iter_mut().zip(&keep) {
        let mut flags = keep.iter();
        step.observations
            .retain(|_| flags.next().copied().unwrap_or(false));
    }
    if let Some(truth) = &mut stream.truth
        && truth.associations.len() == keep.len()
    {
        for (associations, keep) in truth.associations.iter_mut().zip(&keep) {
            let mut flags = keep.iter();
            associations.retain(|_| flags.next().copied().unwrap_or(false));
        }
    }
}

pub(super) fn has_ids(stream: &Stream) -> bool {
    stream
        .steps
        .iter()
        .flat_map(|s| &s.observations)
        .any(|o| o.landmark.is_some())
}

fn has_observations(stream: &Stream) -> bool {
    stream.steps.iter().any(|s| !s.observations.is_empty())
}

/// The stream of run `run`, ready for the estimators.
pub(super) fn prepare_stream(
    source: &StreamSource,
    config: &CompareConfig,
    run: usize,
) -> Result<Stream, EvalError> {
    let mut stream = source.stream_for_run(config.seed, run, config.noise_scale)?;
    stream.validate()?;
    if config.association.rule == Rule::Known {
        if has_observations(&stream) && !has_ids(&stream) {
            return Err(EvalError::Config(format!(
                "`{}` has no landmark ids: use maximum-likelihood association",
                stream.name
            )));
        }
        keep_identified(&mut stream);
    }
    Ok(stream)
}

#[cfg(test)]
mod tests {
    use super::*;
    use diptych_core::Association;
    use diptych_datasets::simulator::{SimConfig, simulate};

    #[test]
    fn known_association_drops_the_unidentified_observations_and_their_truth() {
        let source = StreamSource::Simulated(SimConfig {
            clutter_rate: 2.0,
            ..SimConfig::default()
        });
        let all = simulate(&SimConfig {
            seed: 1,
            clutter_rate: 2.0,
            ..SimConfig::default()
        })
        .expect("valid simulation");
        let clutter = all
            .steps
            .iter()
            .flat_map(|s| &s.observations)
            .filter(|o| o.landmark.is_none())
            .count();
        assert!(clutter > 0, "the world should have clutter");
        let config = CompareConfig {
            seed: 1,
            ..CompareConfig::default()
        };
        let known = prepare_stream(&source, &config, 0).expect("stream");
        assert!(
            known
                .steps
                .iter()
                .flat_map(|s| &s.observations)
                .all(|o| o.landmark.is_some())
        );
        let truth = known.truth.as_ref().expect("truth");
        for (step, ids) in known.steps.iter().zip(&truth.associations) {
            let kept: Vec<Option<u64>> = step.observations.iter().map(|o| o.landmark).collect();
            assert_eq!(&kept, ids);
        }
        let ml = CompareConfig {
            association: Association::maximum_likelihood(),
            ..config
        };
        assert_eq!(prepare_stream(&source, &ml, 0).expect("stream"), all);
    }
}
