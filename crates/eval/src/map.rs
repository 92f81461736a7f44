//! Landmark map error after a gated optimal assignment of estimated
//! landmarks to true ones.

use crate::MetricError;
use crate::align::Similarity;
use diptych_core::association::hungarian;
use nalgebra::{DMatrix, SVector};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// One estimated landmark assigned to a true one.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LandmarkMatch {
    /// Position in the estimated list.
    pub estimated_index: usize,
    /// The estimator's id of the landmark.
    pub estimated_id: u64,
    /// The true landmark's id.
    pub true_id: u64,
    /// Distance between the (aligned) estimate and the truth, metres.
    pub error: f64,
}

/// The map error of an estimated landmark set: its matches to the true
/// landmarks, the spurious and the missed ones, and their RMSE.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MapScore {
    /// `sqrt(1/m sum_k error_k^2)` over the `m` matches; `None` without matches.
    pub rmse: Option<f64>,
    /// The assigned pairs, each within the gate.
    pub matches: Vec<LandmarkMatch>,
    /// True landmarks left without an estimate.
    pub missed: usize,
    /// Estimated landmarks left without a true landmark.
    pub spurious: usize,
    /// The gate used, metres.
    pub gate: f64,
}

/// Assigns estimated landmarks to true ones and scores the matches.
///
/// Each estimate is first mapped into the true frame by `alignment` (e.g.
/// the [`crate::Ate::alignment`] of the trajectory; identity when `None`).
/// The assignment minimises `sum c_ij` over one-to-one pairs with
/// `c_ij = min(||a(e_i) - t_j||^2, gate^2)` (Hungarian method); pairs at the
/// cap `gate^2` are not matches. This is the cut-off construction of the OSPA
/// metric: a pair beyond the gate costs as much as leaving both unmatched.
/// Then `missed = #truth - m`, `spurious = #estimated - m`.
///
/// Errors: a gate that is not positive and finite; a non-finite position.
pub fn map_error<const D: usize>(
    estimated: &[(u64, SVector<f64, D>)],
    truth: &BTreeMap<u64, SVector<f64, D>>,
    gate: f64,
    alignment: Option<&Similarity<D>>,
) -> Result<MapScore, MetricError> {
    if !(gate > 0.0 && gate.is_finite()) {
        return Err(MetricError::InvalidArgument(
            "gate must be positive and finite",
        ));
    }
    let finite = |p: &SVector<f64, D>| p.iter().all(|v| v.is_finite());
    if !estimated.iter().all(|(_, p)| finite(p)) || !truth.values().all(finite) {
        return Err(MetricError::NonFinite("landmark position"));
    }
    let identity = Similarity::identity();
    let alignment = alignment.unwrap_or(&identity);
    let aligned: Vec<_> = estimated.iter().map(|(_, p)| alignment.apply(p)).collect();
    let true_list: Vec<(u64, SVector<f64, D>)> = truth.iter().map(|(id, p)| (*id, *p)).collect();
    let cap = gate * gate;
    let cost = DMatrix::from_fn(aligned.len(), true_list.len(), |i, j| {
        (aligned[i] - true_list[j].1).norm_squared().min(cap)
    });
    let assignment = hungarian(&cost)?;
    let matches: Vec<LandmarkMatch> = assignment
        .row_to_column
        .iter()
        .enumerate()
        .filter_map(|(i, j)| j.map(|j| (i, j)))
        .filter(|&(i, j)| cost[(i, j)] < cap)
        .map(|(i, j)| LandmarkMatch {
            estimated_index: i,
            estimated_id: estimated[i].0,
            true_id: true_list[j].0,
            error: cost[(i, j)].sqrt(),
        })
        .collect();
    let rmse = (!matches.is_empty()).then(|| {
        (matches.iter().map(|m| m.error * m.error).sum::<f64>() / matches.len() as f64).sqrt()
    });
    Ok(MapScore {
        rmse,
        missed: true_list.len() - matches.len(),
        spurious: estimated.len() - matches.len(),
        matches,
        gate,
    })
}
