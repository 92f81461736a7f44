//! Data association, written once for every estimator: the setting
//! ([`Association`]: a [`Rule`], an [`Exclusion`] and the [`Gates`]), the
//! gates on the squared Mahalanobis distance of an innovation, the choice
//! rules (maximum likelihood, Monte Carlo, greedy and optimal mutual
//! exclusion, in [`rules`]) and the optimal assignment they rest on
//! ([`hungarian()`]).
//!
//! Distances are `d^2 = nu^T S^-1 nu` for an innovation `nu` (in the
//! measurement's tangent order, e.g. `[range, bearing]`) with covariance
//! `S`; likelihoods are `log N(nu; 0, S)`.

pub mod hungarian;
pub mod rules;

pub use hungarian::{Assignment, NonFiniteCost, hungarian};
pub use rules::{
    Candidate, Choice, decide_by_distance, greedy_exclusive, maximum_likelihood, monte_carlo,
    monte_carlo_exclusive, optimal_exclusive,
};

use diptych_models::chi2_quantile;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// Why an association setting cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AssociationError {
    /// A gate is not positive and finite, or the new-landmark gate is below
    /// the match gate.
    #[error(
        "invalid gates: match {matched}, new landmark {new_landmark} (both positive and finite, new landmark >= match)"
    )]
    Gates {
        /// The match gate.
        matched: f64,
        /// The new-landmark gate.
        new_landmark: f64,
    },
    /// A probability of [`Gates::chi_square`] outside (0, 1), or degrees of
    /// freedom not positive.
    #[error("gate quantile: {0}")]
    Quantile(#[from] diptych_models::QuantileError),
    /// An estimator does not implement this part of the setting.
    #[error("{estimator} does not support {what}")]
    Unsupported {
        /// The estimator's name.
        estimator: &'static str,
        /// What it does not support (e.g. `Monte Carlo association`).
        what: &'static str,
    },
    /// A name that is not a rule or an exclusion.
    #[error("unknown {what} `{name}`; use {expected}")]
    UnknownName {
        /// `association` or `exclusion`.
        what: &'static str,
        /// The name given.
        name: String,
        /// The names accepted.
        expected: &'static str,
    },
}

/// Gates on the squared Mahalanobis distance `d^2` of an observation to the
/// nearest landmark. The one comparison rule of every estimator: matched
/// when `d^2 <= matched`; a new landmark when `d^2 > new_landmark` (or when
/// there is no landmark to compare with); ambiguous, and discarded, in
/// between.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Gates {
    /// `d^2` at or below which an observation is matched.
    pub matched: f64,
    /// `d^2` beyond which an observation starts a new landmark.
    pub new_landmark: f64,
}

impl Gates {
    /// Probability of the default match gate: its chi-square quantile.
    pub const MATCH_PROBABILITY: f64 = 0.99;
    /// Probability of the default new-landmark gate: its chi-square quantile.
    pub const NEW_LANDMARK_PROBABILITY: f64 = 0.999;

    /// The gates at the `match_probability` and `new_landmark_probability`
    /// quantiles of `chi^2(dof)`, `dof` the measurement's dimension.
    pub fn chi_square(
        match_probability: f64,
        new_landmark_probability: f64,
        dof: f64,
    ) -> Result<Self, AssociationError> {
        let gates = Self {
            matched: chi2_quantile(match_probability, dof)?,
            new_landmark: chi2_quantile(new_landmark_probability, dof)?,
        };
        gates.validate()?;
        Ok(gates)
    }

    /// The default gates for a measurement of `dof` dimensions: the
    /// [`Gates::MATCH_PROBABILITY`] and [`Gates::NEW_LANDMARK_PROBABILITY`]
    /// quantiles of `chi^2(dof)`. Errors when `dof` is not positive.
    pub fn default_for(dof: f64) -> Result<Self, AssociationError> {
        Self::chi_square(Self::MATCH_PROBABILITY, Self::NEW_LANDMARK_PROBABILITY, dof)
    }

    /// Both gates positive and finite, the new-landmark gate not below the
    /// match gate.
    pub fn validate(&self) -> Result<(), AssociationError> {
        let positive = |v: f64| v > 0.0 && v.is_finite();
        if positive(self.matched)
            && positive(self.new_landmark)
            && self.new_landmark >= self.matched
        {
            Ok(())
        } else {
            Err(AssociationError::Gates {
                matched: self.matched,
                new_landmark: self.new_landmark,
            })
        }
    }

    /// Whether a landmark at `d2` may be matched: `d2 <= matched`.
    pub fn admits(&self, d2: f64) -> bool {
        d2 <= self.matched
    }

    /// Whether a landmark at `d2` keeps an observation from starting a new
    /// landmark (it is matched or makes the observation ambiguous):
    /// `d2 <= new_landmark`.
    pub fn holds(&self, d2: f64) -> bool {
        d2 <= self.new_landmark
    }

    /// The verdict on an observation whose nearest landmark is at `nearest`
    /// (`None`: no landmark to compare with).
    pub fn verdict(&self, nearest: Option<f64>) -> Verdict {
        match nearest {
            Some(d2) if self.admits(d2) => Verdict::Match,
            Some(d2) if self.holds(d2) => Verdict::Ambiguous,
            _ => Verdict::NewLandmark,
        }
    }
}

impl Default for Gates {
    /// The default gates of 2-D measurements (range-bearing, planar
    /// position): the 0.99 and 0.999 quantiles of `chi^2(2)`, about 9.21 and
    /// 13.8.
    fn default() -> Self {
        Self::default_for(2.0).expect("the default probabilities lie in (0, 1)")
    }
}

/// What [`Gates::verdict`] decides for one observation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// Matched to the nearest landmark.
    Match,
    /// Neither matched nor new: discarded.
    Ambiguous,
    /// Starts a new landmark.
    NewLandmark,
}

/// How observations are attributed to landmarks.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Rule {
    /// The dataset's landmark ids (`Observation::landmark`).
    #[default]
    #[serde(rename = "known")]
    Known,
    /// The most likely landmark (nearest in `d^2`), decided by the
    /// [`Gates`] (FastSLAM: by its new-landmark likelihood `p0`).
    #[serde(rename = "ml")]
    MaximumLikelihood,
    /// A landmark, or a new one, drawn with probability proportional to its
    /// likelihood (per particle; FastSLAM only).
    #[serde(rename = "mc")]
    MonteCarlo,
}

impl Rule {
    /// The name on the command line and in reports: `known`, `ml`, `mc`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Known => "known",
            Self::MaximumLikelihood => "ml",
            Self::MonteCarlo => "mc",
        }
    }
}

impl fmt::Display for Rule {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Rule {
    type Err = AssociationError;

    /// `known`, `ml` or `mc` (case-insensitive).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "known" => Ok(Self::Known),
            "ml" => Ok(Self::MaximumLikelihood),
            "mc" => Ok(Self::MonteCarlo),
            _ => Err(AssociationError::UnknownName {
                what: "association",
                name: s.to_string(),
                expected: "known, ml or mc",
            }),
        }
    }
}

/// Mutual exclusion among the observations of one step: each landmark is
/// given to at most one of them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Exclusion {
    /// Each observation decided on its own.
    #[default]
    Off,
    /// Pairs taken in decreasing likelihood (increasing `d^2`).
    Greedy,
    /// The assignment of maximum total likelihood ([`hungarian()`]).
    Optimal,
}

impl Exclusion {
    /// The name on the command line and in reports: `off`, `greedy`, `optimal`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Off => "off",
            Self::Greedy => "greedy",
            Self::Optimal => "optimal",
        }
    }
}

impl fmt::Display for Exclusion {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Exclusion {
    type Err = AssociationError;

    /// `off`, `greedy` or `optimal` (case-insensitive).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "off" => Ok(Self::Off),
            "greedy" => Ok(Self::Greedy),
            "optimal" => Ok(Self::Optimal),
            _ => Err(AssociationError::UnknownName {
                what: "exclusion",
                name: s.to_string(),
                expected: "off, greedy or optimal",
            }),
        }
    }
}

/// The association setting every estimator takes: the same value is passed
/// to all of them by the command line and the comparison runner. An
/// estimator rejects a part it does not implement with
/// [`AssociationError::Unsupported`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Association {
    /// Known ids, maximum likelihood or Monte Carlo.
    pub rule: Rule,
    /// Mutual exclusion within a step (ignored under [`Rule::Known`]).
    pub exclusion: Exclusion,
    /// The gates on `d^2` (ignored under [`Rule::Known`]).
    pub gates: Gates,
}

impl Association {
    /// The dataset's ids.
    pub fn known() -> Self {
        Self {
            rule: Rule::Known,
            ..Self::default()
        }
    }

    /// Maximum likelihood with the default [`Gates`], without mutual exclusion.
    pub fn maximum_likelihood() -> Self {
        Self {
            rule: Rule::MaximumLikelihood,
            ..Self::default()
        }
    }

    /// Monte Carlo with the default [`Gates`], without mutual exclusion.
    pub fn monte_carlo() -> Self {
        Self {
            rule: Rule::MonteCarlo,
            ..Self::default()
        }
    }

    /// The same with `exclusion`.
    pub fn with_exclusion(self, exclusion: Exclusion) -> Self {
        Self { exclusion, ..self }
    }

    /// Checks the gates (when the rule uses them).
    pub fn validate(&self) -> Result<(), AssociationError> {
        match self.rule {
            Rule::Known => Ok(()),
            Rule::MaximumLikelihood | Rule::MonteCarlo => self.gates.validate(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_gates_are_the_two_dof_quantiles() {
        let gates = Gates::default();
        assert!((gates.matched - -2.0 * 0.01f64.ln()).abs() < 1e-9);
        assert!((gates.new_landmark - -2.0 * 0.001f64.ln()).abs() < 1e-9);
        assert!((gates.matched - 9.210).abs() < 1e-3);
        assert!((gates.new_landmark - 13.816).abs() < 1e-3);
        assert!(Gates::default_for(0.0).is_err());
        assert!(Gates::chi_square(0.99, 1.0, 2.0).is_err());
        assert!(Gates::chi_square(0.999, 0.99, 2.0).is_err());
    }

    #[test]
    fn the_comparison_rule_is_inclusive_at_each_gate() {
        let gates = Gates {
            matched: 4.0,
            new_landmark: 9.0,
        };
        assert_eq!(gates.verdict(Some(4.0)), Verdict::Match);
        assert_eq!(gates.verdict(Some(4.0 + 1e-12)), Verdict::Ambiguous);
        assert_eq!(gates.verdict(Some(9.0)), Verdict::Ambiguous);
        assert_eq!(gates.verdict(Some(9.0 + 1e-12)), Verdict::NewLandmark);
        assert_eq!(gates.verdict(None), Verdict::NewLandmark);
        assert_eq!(gates.verdict(Some(f64::NAN)), Verdict::NewLandmark);
    }

    #[test]
    fn names_parse_and_bad_settings_are_typed_errors() {
        assert_eq!("ML".parse::<Rule>(), Ok(Rule::MaximumLikelihood));
        assert_eq!("mc".parse::<Rule>(), Ok(Rule::MonteCarlo));
        assert!(matches!(
            "nearest".parse::<Rule>(),
            Err(AssociationError::UnknownName { .. })
        ));
        assert_eq!("optimal".parse::<Exclusion>(), Ok(Exclusion::Optimal));
        for rule in [Rule::Known, Rule::MaximumLikelihood, Rule::MonteCarlo] {
            assert_eq!(rule.name().parse::<Rule>(), Ok(rule));
        }
        let bad = Association {
            gates: Gates {
                matched: 5.0,
                new_landmark: f64::NAN,
            },
            ..Association::maximum_likelihood()
        };
        assert!(matches!(
            bad.validate(),
            Err(AssociationError::Gates { .. })
        ));
        assert_eq!(
            Association {
                rule: Rule::Known,
                ..bad
            }
            .validate(),
            Ok(())
        );
    }
}
