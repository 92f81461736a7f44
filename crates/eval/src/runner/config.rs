//! What a comparison runs and how: [`CompareConfig`] and its checks.

use crate::estimators::EstimatorKind;
use crate::scoring::ScoreSettings;
use crate::{EvalError, RpeDelta};
use diptych_core::Association;
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;

/// What to compare and how.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CompareConfig {
    /// The estimators, each at most once.
    pub estimators: Vec<EstimatorKind>,
    /// Particles of FastSLAM.
    pub particles: usize,
    /// Monte Carlo runs (>= 1).
    pub runs: usize,
    /// Base seed: run `r` uses `seed + r`.
    pub seed: u64,
    /// Multiplier of the motion noise actually applied (see [`crate::source`]).
    pub noise_scale: f64,
    /// Data association of the online estimators.
    pub association: Association,
    /// Pose pairs of the RPE.
    pub rpe_delta: RpeDelta,
    /// Gate of the landmark assignment of the map error, m.
    pub map_gate: f64,
    /// A loop closes at the first re-observation of a landmark first seen
    /// more than this many steps before.
    pub loop_min_gap: usize,
    /// Particle frames kept for the report's step slider (about).
    pub slider_frames: usize,
    /// Two-sided confidence of the NEES band.
    pub nees_confidence: f64,
    /// Wall-clock limit of one estimator on one run, s (`None`: no limit);
    /// an estimator over it is stopped and reported as timed out
    /// ([`RunStatus::TimedOut`](crate::results::RunStatus::TimedOut)).
    #[serde(default)]
    pub time_limit: Option<f64>,
    /// Runs, and the estimators of each run, one after another rather than
    /// in parallel; needed for
    /// [`RunMetrics::peak_memory_bytes`](crate::results::RunMetrics::peak_memory_bytes).
    #[serde(default)]
    pub sequential: bool,
}

impl Default for CompareConfig {
    /// Every estimator, 100 particles, 20 runs, seed 1, nominal noise, known
    /// association, the default [`ScoreSettings`] (RPE over 10 frames, a 3 m
    /// map gate), loops of at least 100 steps, about 150 slider frames, a
    /// 95% band, no time limit, runs in parallel.
    fn default() -> Self {
        let score = ScoreSettings::default();
        Self {
            estimators: EstimatorKind::ALL.to_vec(),
            particles: 100,
            runs: 20,
            seed: 1,
            noise_scale: 1.0,
            association: Association::known(),
            rpe_delta: score.rpe_delta,
            map_gate: score.map_gate,
            loop_min_gap: 100,
            slider_frames: 150,
            nees_confidence: 0.95,
            time_limit: None,
            sequential: false,
        }
    }
}

impl CompareConfig {
    /// The settings of the final-estimate metrics
    /// ([`score_estimate`](crate::scoring::score_estimate)).
    pub fn score_settings(&self) -> ScoreSettings {
        ScoreSettings {
            rpe_delta: self.rpe_delta,
            map_gate: self.map_gate,
        }
    }

    /// Checks the settings.
    pub fn validate(&self) -> Result<(), EvalError> {
        let bad = |m: &str| Err(EvalError::Config(m.to_string()));
        let distinct: BTreeSet<_> = self.estimators.iter().collect();
        if self.estimators.is_empty() || distinct.len() != self.estimators.len() {
            return bad("name each estimator at least once and at most once");
        }
        if self.runs == 0 || self.particles == 0 {
            return bad("runs and particles must be at least 1");
        }
        if !(self.noise_scale.is_finite() && self.noise_scale >= 0.0) {
            return bad("noise scale must be finite and non-negative");
        }
        if !(self.map_gate > 0.0 && self.map_gate.is_finite()) {
            return bad("map gate must be positive and finite");
        }
        if !(self.nees_confidence > 0.0 && self.nees_confidence < 1.0) {
            return bad("NEES confidence must lie in (0, 1)");
        }
        if self.time_limit.is_some_and(|t| !(t > 0.0 && t.is_finite())) {
            return bad("time limit must be positive and finite");
        }
        Ok(())
    }
}
