//! How a comparison shows its progress: a callback per step, or (cargo
//! feature `progress`) one terminal bar per estimator.

use super::config::CompareConfig;
use crate::estimators::EstimatorKind;
#[cfg(feature = "progress")]
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
#[cfg(feature = "progress")]
use std::collections::BTreeMap;
use std::sync::Arc;

/// One step of progress: `estimator` finished step `step` of `steps` of run `run`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ProgressEvent {
    /// The estimator.
    pub estimator: EstimatorKind,
    /// The run.
    pub run: usize,
    /// Steps done in this run (the batch smoother reports one step).
    pub step: usize,
    /// Steps of the run.
    pub steps: usize,
}

/// A progress callback, called from any thread.
pub type ProgressCallback = Arc<dyn Fn(&ProgressEvent) + Send + Sync>;

/// How progress is shown.
#[derive(Clone, Default)]
pub enum Progress {
    /// Not at all.
    #[default]
    Quiet,
    /// One bar per estimator (over all runs) in this set of bars (cargo
    /// feature `progress`).
    #[cfg(feature = "progress")]
    Bars(MultiProgress),
    /// A callback after every step of every estimator (from any thread).
    Callback(ProgressCallback),
}

/// The runner's side of [`Progress`].
pub(super) struct Reporter {
    #[cfg(feature = "progress")]
    bars: BTreeMap<EstimatorKind, ProgressBar>,
    callback: Option<ProgressCallback>,
}

impl Reporter {
    #[cfg_attr(not(feature = "progress"), expect(unused_variables))]
    /// Bars over `runs` runs of `steps` steps each.
    pub(super) fn new(
        progress: &Progress,
        config: &CompareConfig,
        runs: usize,
        steps: usize,
    ) -> Self {
        let mut reporter = Self {
            #[cfg(feature = "progress")]
            bars: BTreeMap::new(),
            callback: None,
        };
        match progress {
            Progress::Quiet => {}
            Progress::Callback(f) => reporter.callback = Some(f.clone()),
            #[cfg(feature = "progress")]
            Progress::Bars(multi) => {
                let style = ProgressStyle::with_template(
                    "{prefix:>10} [{bar:30}] {pos}/{len} steps {elapsed}<{eta}",
                )
                .map(|s| s.progress_chars("=> "))
                .unwrap_or_else(|_| ProgressStyle::default_bar());
                for &kind in &config.estimators {
                    let per_run = if kind.is_online() { steps } else { 1 };
                    let bar = multi.add(ProgressBar::new((per_run * runs) as u64));
                    bar.set_style(style.clone());
                    bar.set_prefix(kind.name());
                    reporter.bars.insert(kind, bar);
                }
            }
        }
        reporter
    }

    pub(super) fn tick(&self, event: ProgressEvent) {
        #[cfg(feature = "progress")]
        if let Some(bar) = self.bars.get(&event.estimator) {
            bar.inc(1);
        }
        if let Some(f) = &self.callback {
            f(&event);
        }
    }

    pub(super) fn finish(&self) {
        #[cfg(feature = "progress")]
        for bar in self.bars.values() {
            bar.finish();
        }
    }
}
