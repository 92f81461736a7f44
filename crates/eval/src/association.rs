//! Data-association accuracy where the true correspondences are known.

use crate::MetricError;
use diptych_core::association::hungarian;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};

/// How well an estimator's landmark ids follow the true ones.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AssociationAccuracy {
    /// Observations whose association counts as correct.
    pub correct: usize,
    /// All observations scored.
    pub total: usize,
    /// `correct / total`; `None` when nothing was observed.
    pub accuracy: Option<f64>,
    /// One-to-one mapping estimated id -> true id (see
    /// [`association_accuracy`]); estimated ids left out of it are
    /// duplicates or spurious.
    pub mapping: BTreeMap<u64, u64>,
    /// Observations of a true landmark that the estimator rejected.
    pub rejected_true: usize,
    /// Clutter (no true landmark) that the estimator associated.
    pub accepted_clutter: usize,
    /// Observations of a true landmark given an estimated id that the
    /// one-to-one mapping leaves out (a duplicate of a landmark already
    /// mapped, or a landmark that mixes several true ones and lost them all).
    pub unmapped: usize,
}

/// Scores per-step, per-observation associations `estimated[k][i]` (the
/// estimator's landmark id, `None` when it rejected the observation) against
/// `truth[k][i]` (`None` for clutter).
///
/// Ids of the two sides need not agree. With `n(e, t)` the number of
/// observations of true landmark `t` given estimated id `e`, the mapping `m`
/// is the one-to-one assignment of estimated ids to true ids maximising
/// `sum_e n(e, m(e))` (Hungarian method; each true id receives at most one
/// estimated id, and pairs with `n(e, t) = 0` are not mapped). An
/// observation counts as correct when
/// - it is of true landmark `t`, given estimated id `e`, and `m(e) = t`; or
/// - it is clutter (`truth = None`) and the estimator rejected it
///   (`estimated = None`).
///
/// Everything else is wrong: a rejected observation of a true landmark
/// (`rejected_true`), associated clutter (`accepted_clutter`, whatever id
/// it was given), an id mapped to another true landmark, and an id outside
/// the mapping (`unmapped`). So a landmark mapped twice costs the
/// observations of its smaller copy: an estimator that starts a new
/// landmark for every detection scores one correct observation per true
/// landmark. `accuracy = correct / total` over every observation, clutter
/// included.
///
/// Errors: the two sides differ in number of steps or of observations in a step.
pub fn association_accuracy(
    estimated: &[Vec<Option<u64>>],
    truth: &[Vec<Option<u64>>],
) -> Result<AssociationAccuracy, MetricError> {
    if estimated.len() != truth.len() {
        return Err(MetricError::LengthMismatch {
            left: estimated.len(),
            right: truth.len(),
        });
    }
    if let Some((e, t)) = estimated
        .iter()
        .zip(truth)
        .find(|(e, t)| e.len() != t.len())
    {
        return Err(MetricError::LengthMismatch {
            left: e.len(),
            right: t.len(),
        });
    }
    let pairs = || {
        estimated
            .iter()
            .zip(truth)
            .flat_map(|(e, t)| e.iter().copied().zip(t.iter().copied()))
    };
    let mapping = one_to_one_mapping(pairs())?;
    let mut result = AssociationAccuracy {
        correct: 0,
        total: 0,
        accuracy: None,
        mapping,
        rejected_true: 0,
        accepted_clutter: 0,
        unmapped: 0,
    };
    for (e, t) in pairs() {
        result.total += 1;
        match (e, t) {
            (None, None) => result.correct += 1,
            (None, Some(_)) => result.rejected_true += 1,
            (Some(_), None) => result.accepted_clutter += 1,
            (Some(e), Some(t)) => match result.mapping.get(&e) {
                Some(&m) if m == t => result.correct += 1,
                Some(_) => {}
                None => result.unmapped += 1,
            },
        }
    }
    result.accuracy = (result.total > 0).then(|| result.correct as f64 / result.total as f64);
    Ok(result)
}

/// The one-to-one mapping of [`association_accuracy`]: the assignment of
/// estimated to true ids maximising the co-occurrence count, found as the
/// minimum of `-n(e, t)` by [`hungarian`]; zero-count pairs dropped.
fn one_to_one_mapping(
    pairs: impl Iterator<Item = (Option<u64>, Option<u64>)>,
) -> Result<BTreeMap<u64, u64>, MetricError> {
    let mut counts: BTreeMap<(u64, u64), usize> = BTreeMap::new();
    for (e, t) in pairs {
        if let (Some(e), Some(t)) = (e, t) {
            *counts.entry((e, t)).or_default() += 1;
        }
    }
    let index = |ids: BTreeSet<u64>| -> BTreeMap<u64, usize> {
        ids.into_iter().enumerate().map(|(i, id)| (id, i)).collect()
    };
    let rows = index(counts.keys().map(|(e, _)| *e).collect());
    let columns = index(counts.keys().map(|(_, t)| *t).collect());
    let mut cost = DMatrix::zeros(rows.len(), columns.len());
    for (&(e, t), &n) in &counts {
        cost[(rows[&e], columns[&t])] = -(n as f64);
    }
    let assignment = hungarian(&cost)?;
    let true_ids: Vec<u64> = columns.keys().copied().collect();
    Ok(rows
        .iter()
        .filter_map(|(&e, &r)| {
            let t = true_ids[assignment.row_to_column[r]?];
            counts.contains_key(&(e, t)).then_some((e, t))
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_to_one_mapping_scores_relabelled_ids() {
        let truth = vec![
            vec![Some(1), Some(2), None],
            vec![Some(1), Some(2)],
            vec![Some(2), Some(1)],
        ];
        let estimated = vec![
            vec![Some(10), Some(20), None],
            vec![Some(10), Some(20)],
            vec![Some(20), Some(20)],
        ];
        let a = association_accuracy(&estimated, &truth).expect("same shape");
        assert_eq!(a.mapping, BTreeMap::from([(10, 1), (20, 2)]));
        assert_eq!((a.correct, a.total), (6, 7));
        assert!((a.accuracy.expect("observed") - 6.0 / 7.0).abs() < 1e-15);
    }

    #[test]
    fn rejections_and_clutter_are_errors() {
        let truth = vec![vec![Some(1), None, Some(1)]];
        let estimated = vec![vec![None, Some(5), Some(7)]];
        let a = association_accuracy(&estimated, &truth).expect("same shape");
        assert_eq!((a.correct, a.rejected_true, a.accepted_clutter), (1, 1, 1));
        assert!(association_accuracy(&estimated, &[vec![None]]).is_err());
        assert!(association_accuracy(&estimated, &[]).is_err());
    }

    #[test]
    fn a_new_landmark_per_detection_is_not_accurate() {
        // True landmark 1 seen four times, each time as a new estimated
        // landmark; true 2 seen twice as the same one, plus rejected clutter.
        let truth = vec![
            vec![Some(1), None],
            vec![Some(1), Some(2)],
            vec![Some(1), Some(2)],
            vec![Some(1)],
        ];
        let estimated = vec![
            vec![Some(10), None],
            vec![Some(11), Some(20)],
            vec![Some(12), Some(20)],
            vec![Some(13)],
        ];
        let a = association_accuracy(&estimated, &truth).expect("same shape");
        assert_eq!(a.mapping.len(), 2);
        assert_eq!(a.mapping.get(&20), Some(&2));
        assert_eq!((a.correct, a.total), (4, 7));
    }

    #[test]
    fn a_merged_landmark_keeps_only_its_larger_share() {
        // Estimated 10 takes three observations of true 1 and two of true 2;
        // estimated 11 one of true 2. One-to-one: 10 -> 1, 11 -> 2.
        let truth = vec![vec![Some(1), Some(1), Some(1), Some(2), Some(2), Some(2)]];
        let estimated = vec![vec![
            Some(10),
            Some(10),
            Some(10),
            Some(10),
            Some(10),
            Some(11),
        ]];
        let a = association_accuracy(&estimated, &truth).expect("same shape");
        assert_eq!(a.mapping, BTreeMap::from([(10, 1), (11, 2)]));
        assert_eq!((a.correct, a.total), (4, 6));
    }
}
