//! Minimum-cost assignment (Kuhn 1955, Munkres 1957), in the O(n^2 m)
//! shortest-augmenting-path form with dual potentials.

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// A cost matrix with a NaN or infinite entry.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("non-finite assignment cost")]
pub struct NonFiniteCost;

/// An optimal assignment of rows to columns.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Assignment {
    /// For each row, its column; `None` only when there are more rows than
    /// columns.
    pub row_to_column: Vec<Option<usize>>,
    /// Total cost `sum_i cost[i, row_to_column[i]]` of the assigned pairs.
    pub cost: f64,
}

/// Assigns each row of `cost` to a distinct column (each column to at most
/// one row) minimising the total cost; a rectangular matrix assigns
/// `min(rows, columns)` pairs. O(n^2 m) for `n <= m` (O(n^3) when square).
///
/// Errors: a non-finite entry (forbid a pair with a large finite cost).
pub fn hungarian(cost: &DMatrix<f64>) -> Result<Assignment, NonFiniteCost> {
    if cost.iter().any(|c| !c.is_finite()) {
        return Err(NonFiniteCost);
    }
    let (rows, columns) = cost.shape();
    let row_to_column = if rows <= columns {
        assign_rows(cost)
    } else {
        let column_to_row = assign_rows(&cost.transpose());
        let mut row_to_column = vec![None; rows];
        for (c, r) in column_to_row.iter().enumerate() {
            if let Some(r) = r {
                row_to_column[*r] = Some(c);
            }
        }
        row_to_column
    };
    let total = row_to_column
        .iter()
        .enumerate()
        .filter_map(|(r, c)| c.map(|c| cost[(r, c)]))
        .sum();
    Ok(Assignment {
        row_to_column,
        cost: total,
    })
}

/// The assignment for `rows <= columns`: every row gets a column.
///
/// Rows are added one at a time; each addition grows a Dijkstra-like tree of
/// reduced costs `cost[i][j] - u[i] - v[j]` (kept non-negative by the dual
/// potentials `u`, `v`) until it reaches a free column, then flips the
/// augmenting path. Index 0 of `column_row`/`v` is a virtual column.
fn assign_rows(cost: &DMatrix<f64>) -> Vec<Option<usize>> {
    let (rows, columns) = cost.shape();
    let mut u = vec![0.0; rows + 1];
    let mut v = vec![0.0; columns + 1];
    let mut column_row = vec![0usize; columns + 1];
    let mut way = vec![0usize; columns + 1];
    for row in 1..=rows {
        column_row[0] = row;
        let mut j0 = 0;
        let mut min_reduced = vec![f64::INFINITY; columns + 1];
        let mut used = vec![false; columns + 1];
        loop {
            used[j0] = true;
            let i0 = column_row[j0];
            let mut delta = f64::INFINITY;
            let mut j1 = 0;
            for j in 1..=columns {
                if used[j] {
                    continue;
                }
                let reduced = cost[(i0 - 1, j - 1)] - u[i0] - v[j];
                if reduced < min_reduced[j] {
                    min_reduced[j] = reduced;
                    way[j] = j0;
                }
                if min_reduced[j] < delta {
                    delta = min_reduced[j];
                    j1 = j;
                }
            }
            for j in 0..=columns {
                if used[j] {
                    u[column_row[j]] += delta;
                    v[j] -= delta;
                } else {
                    min_reduced[j] -= delta;
                }
            }
            j0 = j1;
            if column_row[j0] == 0 {
                break;
            }
        }
        while j0 != 0 {
            let j1 = way[j0];
            column_row[j0] = column_row[j1];
            j0 = j1;
        }
    }
    let mut row_to_column = vec![None; rows];
    for j in 1..=columns {
        if column_row[j] != 0 {
            row_to_column[column_row[j] - 1] = Some(j - 1);
        }
    }
    row_to_column
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn known_three_by_three_optimum() {
        let cost = DMatrix::from_row_slice(3, 3, &[4.0, 1.0, 3.0, 2.0, 0.0, 5.0, 3.0, 2.0, 2.0]);
        let a = hungarian(&cost).expect("finite");
        assert_eq!(a.row_to_column, vec![Some(1), Some(0), Some(2)]);
        assert_eq!(a.cost, 5.0);
    }

    fn brute_force(cost: &DMatrix<f64>) -> f64 {
        fn go(cost: &DMatrix<f64>, row: usize, used: &mut Vec<bool>) -> f64 {
            if row == cost.nrows() {
                return 0.0;
            }
            let mut best = f64::INFINITY;
            for c in 0..cost.ncols() {
                if !used[c] {
                    used[c] = true;
                    best = best.min(cost[(row, c)] + go(cost, row + 1, used));
                    used[c] = false;
                }
            }
            best
        }
        go(cost, 0, &mut vec![false; cost.ncols()])
    }

    #[test]
    fn matches_brute_force_on_random_matrices() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for trial in 0..40 {
            let rows = 1 + trial % 5;
            let columns = rows + trial % 3;
            let cost = DMatrix::from_fn(rows, columns, |_, _| rng.random_range(0.0..10.0));
            let a = hungarian(&cost).expect("finite");
            assert!((a.cost - brute_force(&cost)).abs() < 1e-9, "trial {trial}");
            let mut seen: Vec<_> = a
                .row_to_column
                .iter()
                .map(|c| c.expect("assigned"))
                .collect();
            seen.sort_unstable();
            seen.dedup();
            assert_eq!(seen.len(), rows);
            let wide = hungarian(&cost.transpose()).expect("finite");
            assert!((wide.cost - a.cost).abs() < 1e-9);
            assert_eq!(
                wide.row_to_column.iter().filter(|c| c.is_some()).count(),
                rows
            );
        }
    }

    #[test]
    fn rejects_non_finite_costs_and_handles_empty() {
        let cost = DMatrix::from_row_slice(1, 2, &[1.0, f64::NAN]);
        assert!(hungarian(&cost).is_err());
        let empty = hungarian(&DMatrix::zeros(0, 3)).expect("empty is fine");
        assert!(empty.row_to_column.is_empty());
    }
}
