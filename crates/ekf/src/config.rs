//! Configuration of [`crate::EkfSlam`].

use diptych_core::association::{Association, AssociationError, Exclusion, Rule};
use serde::{Deserialize, Serialize};

/// Settings of the filter.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EkfConfig {
    /// The data association. Known: each observation's `landmark` id
    /// (Probabilistic Robotics table 10.1); an observation without an id is
    /// rejected, an unseen id becomes a new landmark. Maximum likelihood
    /// (table 10.2): the landmark of smallest `d^2 = nu^T S^-1 nu`, decided
    /// by the setting's gates; without exclusion each observation is matched
    /// in turn against the state updated by the ones before it (as table
    /// 10.2); with exclusion (greedy or optimal) the observations of one
    /// step are matched jointly against the predicted state, each landmark
    /// to at most one observation. Monte Carlo is not supported.
    pub association: Association,
    /// Under known association, an outlier gate: an observation of a known
    /// landmark whose `d^2` exceeds it is rejected (`None`: no gate).
    pub known_gate: Option<f64>,
}

/// A configuration that cannot work.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// The known-association outlier gate is not positive and finite.
    #[error("the known-association gate must be positive and finite")]
    KnownGate,
    /// The association setting is invalid or not supported by the EKF.
    #[error(transparent)]
    Association(#[from] AssociationError),
}

impl EkfConfig {
    /// Known association without a gate (Probabilistic Robotics table
    /// 10.1): every observation with an id updates the filter. This is the
    /// comparison's known-association setting: once an EKF is overconfident
    /// (as on real data whose noise exceeds the declared models), an
    /// outlier gate rejects the correct observations that would pull it
    /// back, and the rejection feeds on itself (on MRCLAM dataset 7 robot 1
    /// the gate of [`EkfConfig::known_gated`] rejected 1484 of 2578
    /// sightings from step 598 on).
    pub fn known() -> Self {
        Self {
            association: Association::known(),
            known_gate: None,
        }
    }

    /// Known association with an outlier gate at the `1 - 1e-9` quantile of
    /// `chi^2(2)` (about 41.4, i.e. a 6.4-sigma innovation), for data whose
    /// ids may be wrong.
    pub fn known_gated() -> Self {
        Self {
            association: Association::known(),
            known_gate: diptych_models::chi2_quantile(1.0 - 1e-9, 2.0).ok(),
        }
    }

    /// Maximum-likelihood association with the default gates
    /// ([`diptych_core::Gates::default`]) and greedy mutual exclusion.
    pub fn maximum_likelihood() -> Self {
        Self::with(Association::maximum_likelihood().with_exclusion(Exclusion::Greedy))
    }

    /// `association`, without a known-association gate.
    pub fn with(association: Association) -> Self {
        Self {
            association,
            known_gate: None,
        }
    }

    /// Checks the gates; Monte Carlo association is an
    /// [`AssociationError::Unsupported`] error.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.known_gate.is_some_and(|g| !(g > 0.0 && g.is_finite())) {
            return Err(ConfigError::KnownGate);
        }
        if self.association.rule == Rule::MonteCarlo {
            return Err(AssociationError::Unsupported {
                estimator: "ekf",
                what: "Monte Carlo association",
            }
            .into());
        }
        Ok(self.association.validate()?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use diptych_core::Gates;

    #[test]
    fn validation_rejects_inconsistent_thresholds() {
        assert_eq!(EkfConfig::known().validate(), Ok(()));
        assert_eq!(EkfConfig::known_gated().validate(), Ok(()));
        assert_eq!(EkfConfig::maximum_likelihood().validate(), Ok(()));
        let gated = EkfConfig::known_gated().known_gate.expect("a gate");
        assert!((gated - 41.45).abs() < 0.01, "{gated}");
        let mut swapped = EkfConfig::maximum_likelihood();
        swapped.association.gates = Gates {
            matched: 10.0,
            new_landmark: 5.0,
        };
        assert!(matches!(
            swapped.validate(),
            Err(ConfigError::Association(AssociationError::Gates { .. }))
        ));
        let bad = EkfConfig {
            known_gate: Some(f64::NAN),
            ..EkfConfig::known()
        };
        assert_eq!(bad.validate(), Err(ConfigError::KnownGate));
        let sampled = EkfConfig::with(Association::monte_carlo());
        assert!(matches!(
            sampled.validate(),
            Err(ConfigError::Association(
                AssociationError::Unsupported { .. }
            ))
        ));
    }
}
