//! Configuration of the filter, and its errors.

use crate::resample::ResamplingScheme;
use diptych_core::{Association, SetupError};
use serde::{Deserialize, Serialize};

/// Which FastSLAM.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum FastSlamVersion {
    /// FastSLAM 1.0 (Montemerlo et al. 2002; Probabilistic Robotics tables
    /// 13.1, 13.2): the pose is sampled from the motion model alone.
    V1,
    /// FastSLAM 2.0 (Montemerlo et al. 2003; table 13.3): the pose is sampled
    /// from a proposal that includes the step's observations.
    #[default]
    V2,
}

/// The existence estimate of a landmark (negative evidence, Montemerlo and
/// Thrun 2003, section V.D), in log odds.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LogOddsConfig {
    /// Log odds of a landmark when it is created.
    pub initial: f64,
    /// Added when the landmark is observed.
    pub hit: f64,
    /// Added (a negative number) when a look does not observe the landmark
    /// inside the sensor's field of view and evidence range. Where the
    /// sensor declares a detection probability `p_d`, a miss never counts
    /// more than its log likelihood ratio `ln(1 - p_d)` (a sensor that
    /// detects a landmark in view on a third of its looks says little by
    /// one miss): the decrement applied is `max(miss, ln(1 - p_d))`.
    pub miss: f64,
    /// A landmark whose log odds fall below this is removed.
    pub remove_below: f64,
    /// Upper clamp, so a long-seen landmark can still be removed.
    pub max: f64,
    /// Only landmarks closer than this (m, capped at the sensor's maximum
    /// range) are penalised when not observed; `None` uses the sensor's
    /// declared reliable range ([`diptych_core::Sensor::reliable_range`]),
    /// or its maximum range where it declares none. A real detector's
    /// detection probability falls with range long before its nominal
    /// maximum, and a landmark it merely fails to detect must not be
    /// removed.
    pub evidence_range: Option<f64>,
}

impl Default for LogOddsConfig {
    fn default() -> Self {
        Self {
            initial: 1.0,
            hit: 1.0,
            miss: -0.5,
            remove_below: 0.0,
            max: 5.0,
            evidence_range: None,
        }
    }
}

/// Every setting of the filter.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FastSlamConfig {
    /// FastSLAM 1.0 or 2.0.
    pub version: FastSlamVersion,
    /// Number of particles (>= 1).
    pub particles: usize,
    /// Data association, per particle: known ids (every observation must
    /// carry one), maximum likelihood (the most likely landmark, or a new
    /// one when its likelihood is below `p0`, Montemerlo and Thrun 2003,
    /// eq. 14) or Monte Carlo (drawn in proportion to the likelihoods, `p0`
    /// for a new landmark); mutual exclusion greedy (as in the paper) or
    /// optimal (Monte Carlo draws under exclusion sequentially either way).
    /// FastSLAM decides by the likelihood threshold `p0`
    /// ([`FastSlamConfig::new_landmark_log_likelihood`]), which is also the
    /// importance factor of a new landmark, not by the setting's
    /// Mahalanobis gates.
    pub association: Association,
    /// Maintain log-odds existence and remove unlikely landmarks.
    pub negative_evidence: bool,
    /// Log-odds parameters of negative evidence.
    pub log_odds: LogOddsConfig,
    /// Resampling scheme.
    pub resampling: ResamplingScheme,
    /// Resample when `N_eff < neff_threshold * N` (in (0, 1]; 1 resamples
    /// at every step with observations that change the weights).
    pub neff_threshold: f64,
    /// Seed of every random stream.
    pub seed: u64,
    /// `ln p0`: the log likelihood density (of `[range, bearing]` or of a
    /// body-frame position, in the sensor's units) below which an
    /// observation starts a new landmark; also the log importance factor of
    /// an observation that starts one.
    pub new_landmark_log_likelihood: f64,
    /// Landmarks farther than this (m) from an observation's inverse-model
    /// position are not candidates for it. The spatial index has cells of
    /// twice this size ([`FastSlamConfig::cell_size`]), so a candidate
    /// query covers two columns of cells.
    pub candidate_radius: f64,
}

impl Default for FastSlamConfig {
    fn default() -> Self {
        Self {
            version: FastSlamVersion::V2,
            particles: 100,
            association: Association::maximum_likelihood(),
            negative_evidence: false,
            log_odds: LogOddsConfig::default(),
            resampling: ResamplingScheme::Systematic,
            neff_threshold: 0.5,
            seed: 7,
            new_landmark_log_likelihood: -8.0,
            candidate_radius: 5.0,
        }
    }
}

impl FastSlamConfig {
    /// Side (m) of the square cells of each particle map's spatial index:
    /// `2 * candidate_radius`.
    pub fn cell_size(&self) -> f64 {
        2.0 * self.candidate_radius
    }

    /// Checks every setting; the filter refuses a config that fails.
    pub fn validate(&self) -> Result<(), SetupError> {
        let bad = |what: &str| Err(SetupError::Config(what.to_string()));
        if self.particles == 0 {
            return bad("particles must be at least 1");
        }
        if !(self.neff_threshold > 0.0 && self.neff_threshold <= 1.0) {
            return bad("neff_threshold must be in (0, 1]");
        }
        if !self.new_landmark_log_likelihood.is_finite() {
            return bad("new_landmark_log_likelihood must be finite");
        }
        if !(self.candidate_radius.is_finite() && self.candidate_radius > 0.0) {
            return bad("candidate_radius must be positive and finite");
        }
        let l = &self.log_odds;
        let all_finite = [l.initial, l.hit, l.miss, l.remove_below, l.max]
            .iter()
            .all(|v| v.is_finite());
        if !all_finite || l.hit < 0.0 || l.miss > 0.0 || l.initial < l.remove_below {
            return bad(
                "log_odds must be finite with hit >= 0, miss <= 0, initial >= remove_below",
            );
        }
        if l.evidence_range.is_some_and(|r| r.is_nan() || r < 0.0) {
            return bad("log_odds.evidence_range must be non-negative");
        }
        Ok(())
    }
}
