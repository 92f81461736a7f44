//! The choice rules: maximum likelihood with a new-landmark threshold,
//! Monte Carlo, and mutual exclusion (greedy or optimal).
//!
//! Inputs are, per observation, the candidate landmarks with a score, larger
//! for a better fit: the log likelihood `log N(nu; 0, S)` of the observation
//! under each (FastSLAM), or `-d^2 / 2` ([`decide_by_distance`], the EKF and
//! iSAM2); and a threshold `log_p0` on that score, the log of the
//! new-landmark likelihood `p0` (Montemerlo and Thrun 2003, eq. 14): an
//! observation whose best candidate scores below `log_p0` starts a new
//! landmark (`>= log_p0` matches, the same inclusive rule as [`Gates`]).

use super::{Exclusion, Gates, Verdict, hungarian};
use nalgebra::DMatrix;
use rand::{Rng, RngExt};

/// A candidate landmark for one observation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Candidate {
    /// Landmark id in the estimator's map.
    pub id: u64,
    /// `log N(nu; 0, S)` of the observation under this landmark (or another
    /// score, larger for a better fit, such as `-d^2 / 2`).
    pub log_likelihood: f64,
}

/// What one observation is attributed to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Choice {
    /// An existing landmark of the estimator's map.
    Existing(u64),
    /// A new landmark, under the given id if the dataset names it.
    New(Option<u64>),
    /// Neither (the observation is not used).
    Reject,
}

/// Each observation independently to its most likely candidate, or to a new
/// landmark when that is below `log_p0`.
pub fn maximum_likelihood(candidates: &[Vec<Candidate>], log_p0: f64) -> Vec<Choice> {
    candidates
        .iter()
        .map(|cands| match best(cands) {
            Some(c) if c.log_likelihood >= log_p0 => Choice::Existing(c.id),
            _ => Choice::New(None),
        })
        .collect()
}

/// Each observation independently drawn among its candidates and a new
/// landmark, with probabilities proportional to the likelihoods (`p0` for
/// the new landmark): `q(n) = p(z|n) / (p0 + sum_j p(z|j))`. Returns the
/// choices and `sum_k ln q(n_k)`, the log probability of the draw, which the
/// importance weight divides by (so that a sampled association is weighted
/// by `p0 + sum_j p(z|j)`, whichever `n` was drawn).
pub fn monte_carlo<R: Rng + ?Sized>(
    candidates: &[Vec<Candidate>],
    log_p0: f64,
    rng: &mut R,
) -> (Vec<Choice>, f64) {
    let mut log_q = 0.0;
    let choices = candidates
        .iter()
        .map(|cands| {
            let (choice, log_q_choice) = sample_choice(cands, log_p0, |_| true, rng);
            log_q += log_q_choice;
            choice
        })
        .collect();
    (choices, log_q)
}

/// Monte Carlo association under mutual exclusion: observations are drawn
/// in order, each among the candidates not yet taken (a sequential
/// proposal). Returns the choices and the log probability of the draw, as
/// [`monte_carlo`].
pub fn monte_carlo_exclusive<R: Rng + ?Sized>(
    candidates: &[Vec<Candidate>],
    log_p0: f64,
    rng: &mut R,
) -> (Vec<Choice>, f64) {
    let mut taken: Vec<u64> = Vec::new();
    let mut log_q = 0.0;
    let choices = candidates
        .iter()
        .map(|cands| {
            let (choice, log_q_choice) =
                sample_choice(cands, log_p0, |id| !taken.contains(&id), rng);
            log_q += log_q_choice;
            if let Choice::Existing(id) = choice {
                taken.push(id);
            }
            choice
        })
        .collect();
    (choices, log_q)
}

/// Greedy mutual exclusion (Montemerlo and Thrun 2003): pairs are taken in
/// decreasing likelihood, each landmark and observation at most once; pairs
/// below `log_p0` are never taken.
pub fn greedy_exclusive(candidates: &[Vec<Candidate>], log_p0: f64) -> Vec<Choice> {
    let mut pairs: Vec<(usize, Candidate)> = candidates
        .iter()
        .enumerate()
        .flat_map(|(i, cands)| cands.iter().map(move |&c| (i, c)))
        .filter(|(_, c)| c.log_likelihood >= log_p0)
        .collect();
    pairs.sort_by(|a, b| {
        b.1.log_likelihood
            .total_cmp(&a.1.log_likelihood)
            .then(a.0.cmp(&b.0))
            .then(a.1.id.cmp(&b.1.id))
    });
    let mut choices = vec![Choice::New(None); candidates.len()];
    let mut taken: Vec<u64> = Vec::new();
    for (i, c) in pairs {
        if choices[i] == Choice::New(None) && !taken.contains(&c.id) {
            choices[i] = Choice::Existing(c.id);
            taken.push(c.id);
        }
    }
    choices
}

/// The mutually exclusive assignment of maximum total log likelihood, where
/// each observation may also start a new landmark at `log_p0` (Hungarian
/// method on the candidate matrix plus one new-landmark column per
/// observation).
pub fn optimal_exclusive(candidates: &[Vec<Candidate>], log_p0: f64) -> Vec<Choice> {
    let rows = candidates.len();
    let mut ids: Vec<u64> = candidates
        .iter()
        .flatten()
        .filter(|c| c.log_likelihood >= log_p0)
        .map(|c| c.id)
        .collect();
    ids.sort_unstable();
    ids.dedup();
    if ids.is_empty() {
        return vec![Choice::New(None); rows];
    }
    let columns = ids.len() + rows;
    let finite_max = candidates
        .iter()
        .flatten()
        .map(|c| c.log_likelihood.abs())
        .fold(log_p0.abs(), f64::max);
    // Larger than any sum of feasible costs, yet small enough for exact sums.
    let forbidden = (finite_max + 1.0) * 4.0 * (rows as f64 + 1.0);
    let mut cost = DMatrix::from_element(rows, columns, forbidden);
    for (i, cands) in candidates.iter().enumerate() {
        for c in cands.iter().filter(|c| c.log_likelihood >= log_p0) {
            if let Ok(j) = ids.binary_search(&c.id) {
                cost[(i, j)] = cost[(i, j)].min(-c.log_likelihood);
            }
        }
        cost[(i, ids.len() + i)] = -log_p0;
    }
    let Ok(assignment) = hungarian(&cost) else {
        // A score of +infinity: no finite assignment to optimise.
        return greedy_exclusive(candidates, log_p0);
    };
    assignment
        .row_to_column
        .into_iter()
        .map(|j| match j {
            Some(j) if j < ids.len() => Choice::Existing(ids[j]),
            _ => Choice::New(None),
        })
        .collect()
}

/// Decides every observation of a step, all against the same state, from
/// the squared Mahalanobis distances `(landmark id, d^2)` of its candidate
/// landmarks. Without exclusion each observation takes its nearest
/// landmark's [`Gates::verdict`]. With exclusion the pairs within the match
/// gate are assigned ([`greedy_exclusive`] in increasing `d^2`, or
/// [`optimal_exclusive`] minimising the total `d^2`, leaving an observation
/// unmatched costing the match gate), and an observation left unmatched
/// starts a new landmark only if its nearest landmark is beyond the
/// new-landmark gate (otherwise it is discarded as ambiguous).
pub fn decide_by_distance(
    distances: &[Vec<(u64, f64)>],
    gates: &Gates,
    exclusion: Exclusion,
) -> Vec<Choice> {
    let nearest = |found: &[(u64, f64)]| {
        found
            .iter()
            .filter(|(_, d2)| !d2.is_nan())
            .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)))
            .copied()
    };
    let unmatched = |found: &[(u64, f64)]| match gates.verdict(nearest(found).map(|(_, d2)| d2)) {
        Verdict::NewLandmark => Choice::New(None),
        Verdict::Match | Verdict::Ambiguous => Choice::Reject,
    };
    if exclusion == Exclusion::Off {
        return distances
            .iter()
            .map(|found| match nearest(found) {
                Some((id, d2)) if gates.admits(d2) => Choice::Existing(id),
                _ => unmatched(found),
            })
            .collect();
    }
    let scores: Vec<Vec<Candidate>> = distances
        .iter()
        .map(|found| {
            found
                .iter()
                .filter(|(_, d2)| gates.admits(*d2))
                .map(|&(id, d2)| Candidate {
                    id,
                    log_likelihood: -0.5 * d2,
                })
                .collect()
        })
        .collect();
    let log_p0 = -0.5 * gates.matched;
    let chosen = match exclusion {
        Exclusion::Optimal => optimal_exclusive(&scores, log_p0),
        Exclusion::Off | Exclusion::Greedy => greedy_exclusive(&scores, log_p0),
    };
    chosen
        .into_iter()
        .zip(distances)
        .map(|(choice, found)| match choice {
            Choice::Existing(id) => Choice::Existing(id),
            Choice::New(_) | Choice::Reject => unmatched(found),
        })
        .collect()
}

fn best(cands: &[Candidate]) -> Option<&Candidate> {
    cands.iter().max_by(|a, b| {
        a.log_likelihood
            .total_cmp(&b.log_likelihood)
            .then(b.id.cmp(&a.id))
    })
}

/// One draw among the allowed candidates and a new landmark, and the log
/// probability of what was drawn.
fn sample_choice<R: Rng + ?Sized>(
    cands: &[Candidate],
    log_p0: f64,
    allowed: impl Fn(u64) -> bool,
    rng: &mut R,
) -> (Choice, f64) {
    let open = || {
        cands
            .iter()
            .filter(|c| allowed(c.id) && c.log_likelihood.is_finite())
    };
    let max = open().map(|c| c.log_likelihood).fold(log_p0, f64::max);
    let new_weight = (log_p0 - max).exp();
    let total = new_weight + open().map(|c| (c.log_likelihood - max).exp()).sum::<f64>();
    let log_total = max + total.ln();
    let mut u = rng.random::<f64>() * total;
    for c in open() {
        let w = (c.log_likelihood - max).exp();
        if u < w {
            return (Choice::Existing(c.id), c.log_likelihood - log_total);
        }
        u -= w;
    }
    (Choice::New(None), log_p0 - log_total)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn c(id: u64, log_likelihood: f64) -> Candidate {
        Candidate { id, log_likelihood }
    }

    #[test]
    fn maximum_likelihood_starts_a_landmark_below_p0() {
        let cands = vec![vec![c(1, -1.0), c(2, 0.5)], vec![c(3, -9.0)], vec![]];
        let chosen = maximum_likelihood(&cands, -5.0);
        assert_eq!(
            chosen,
            vec![Choice::Existing(2), Choice::New(None), Choice::New(None)]
        );
    }

    #[test]
    fn greedy_exclusion_gives_each_landmark_to_one_observation() {
        // Both observations prefer landmark 1; the first fits it better.
        let cands = vec![vec![c(1, 2.0), c(2, 1.0)], vec![c(1, 1.5), c(2, -3.0)]];
        assert_eq!(
            greedy_exclusive(&cands, -5.0),
            vec![Choice::Existing(1), Choice::Existing(2)]
        );
        assert_eq!(
            maximum_likelihood(&cands, -5.0),
            vec![Choice::Existing(1), Choice::Existing(1)]
        );
    }

    #[test]
    fn optimal_exclusion_beats_greedy_when_greedy_is_myopic() {
        // Greedy takes (0,1)=2.0 then (1,2)=-4.0: total -2.0.
        // Optimal takes (0,2)=1.9 and (1,1)=1.8: total 3.7.
        let cands = vec![vec![c(1, 2.0), c(2, 1.9)], vec![c(1, 1.8), c(2, -4.0)]];
        assert_eq!(
            greedy_exclusive(&cands, -5.0),
            vec![Choice::Existing(1), Choice::Existing(2)]
        );
        assert_eq!(
            optimal_exclusive(&cands, -5.0),
            vec![Choice::Existing(2), Choice::Existing(1)]
        );
        // With a high p0 the second observation prefers a new landmark.
        assert_eq!(
            optimal_exclusive(&cands, 1.85),
            vec![Choice::Existing(1), Choice::New(None)]
        );
    }

    #[test]
    fn monte_carlo_draws_in_proportion_to_likelihood() {
        let cands = vec![vec![c(1, 0.0), c(2, (3.0f64).ln())]];
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut counts = [0usize; 3];
        let trials = 20_000;
        for _ in 0..trials {
            match monte_carlo(&cands, 0.0, &mut rng).0[0] {
                Choice::Existing(1) => counts[0] += 1,
                Choice::Existing(2) => counts[1] += 1,
                _ => counts[2] += 1,
            }
        }
        // Probabilities 1/5, 3/5, 1/5.
        let freq: Vec<f64> = counts.iter().map(|&k| k as f64 / trials as f64).collect();
        assert!((freq[0] - 0.2).abs() < 0.015, "{freq:?}");
        assert!((freq[1] - 0.6).abs() < 0.015, "{freq:?}");
        assert!((freq[2] - 0.2).abs() < 0.015, "{freq:?}");
        let (exclusive, log_q) =
            monte_carlo_exclusive(&[vec![c(1, 50.0)], vec![c(1, 50.0)]], 0.0, &mut rng);
        assert_eq!(exclusive[1], Choice::New(None));
        // Only a new landmark is open to the second observation: q = 1.
        let first = 50.0 - (1.0 + 50.0f64.exp()).ln();
        assert!((log_q - first).abs() < 1e-9, "{log_q}");
    }

    #[test]
    fn decisions_by_distance_follow_the_gates_and_the_exclusion() {
        let gates = Gates {
            matched: 4.0,
            new_landmark: 9.0,
        };
        // Both observations are nearest to landmark 1; the second is also
        // within the gate of landmark 2. The third is ambiguous, the fourth
        // is far from everything.
        let distances = vec![
            vec![(1, 0.5), (2, 6.0)],
            vec![(1, 1.0), (2, 3.0)],
            vec![(1, 7.0)],
            vec![(2, 20.0)],
            vec![],
        ];
        let off = decide_by_distance(&distances, &gates, Exclusion::Off);
        assert_eq!(
            off,
            vec![
                Choice::Existing(1),
                Choice::Existing(1),
                Choice::Reject,
                Choice::New(None),
                Choice::New(None)
            ]
        );
        for exclusion in [Exclusion::Greedy, Exclusion::Optimal] {
            let exclusive = decide_by_distance(&distances, &gates, exclusion);
            assert_eq!(exclusive[..2], [Choice::Existing(1), Choice::Existing(2)]);
            assert_eq!(exclusive[2..], off[2..], "{exclusion}");
        }
        // Greedy takes the nearest pair first and gives the other
        // observation its next landmark within the gate.
        let crossed = vec![vec![(1, 1.0), (2, 3.5)], vec![(1, 0.9), (2, 4.5)]];
        assert_eq!(
            decide_by_distance(&crossed, &gates, Exclusion::Greedy),
            vec![Choice::Existing(2), Choice::Existing(1)]
        );
        let tight = vec![vec![(1, 1.0), (2, 1.0)], vec![(1, 0.9)]];
        assert_eq!(
            decide_by_distance(&tight, &gates, Exclusion::Greedy),
            vec![Choice::Existing(2), Choice::Existing(1)]
        );
        // Greedy gives landmark 1 to the first observation and leaves the
        // second one ambiguous; the optimum matches both (total d^2 3.2
        // against 0.1 plus the gate 4.0 for leaving one unmatched).
        let myopic = vec![vec![(1, 0.1), (2, 3.0)], vec![(1, 0.2)]];
        assert_eq!(
            decide_by_distance(&myopic, &gates, Exclusion::Greedy),
            vec![Choice::Existing(1), Choice::Reject]
        );
        assert_eq!(
            decide_by_distance(&myopic, &gates, Exclusion::Optimal),
            vec![Choice::Existing(2), Choice::Existing(1)]
        );
    }
}
