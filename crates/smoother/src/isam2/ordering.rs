//! A constrained minimum-degree ordering of the variables to re-eliminate.
//!
//! Greedy minimum degree on the explicit elimination graph of the variables
//! (small: only the removed top of the Bayes tree is ordered), in two
//! groups: every unconstrained variable is eliminated before any variable
//! constrained to come last (the variables of the newest factors), so that
//! they end up in the root clique and the next update's top stays small.
//! Ties go to the lower index (older variable). Up to [`DENSE_LIMIT`]
//! variables the elimination graph is a bit matrix (a neighbour's merge is
//! a few word-wide ORs); beyond, sorted adjacency lists. Both give the
//! same order.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// The most variables ordered on a bit matrix (512 KiB of bits).
const DENSE_LIMIT: usize = 2048;

/// Heap keys ordered as (group, degree, variable), packed into one
/// integer: group in bit 63, degree in bits 32..63, variable below.
fn heap_key(last: bool, v: usize, degree: usize) -> u64 {
    (u64::from(last) << 63) | ((degree as u64) << 32) | v as u64
}

/// The variable and degree of a heap key.
fn unpack(key: u64) -> (usize, usize) {
    (
        (key & 0xffff_ffff) as usize,
        ((key >> 32) & 0x7fff_ffff) as usize,
    )
}

/// The elimination order of variables `0..n` (`n < 2^31`) linked by
/// `cliques` (each the variables of one factor), with the variables whose
/// `last` flag is set eliminated after all others.
pub(crate) fn constrained_min_degree(n: usize, cliques: &[&[usize]], last: &[bool]) -> Vec<usize> {
    if n <= DENSE_LIMIT {
        dense_min_degree(n, cliques, last)
    } else {
        sparse_min_degree(n, cliques, last)
    }
}

/// [`constrained_min_degree`] on a bit matrix: row `v` holds the
/// uneliminated neighbours of `v`.
fn dense_min_degree(n: usize, cliques: &[&[usize]], last: &[bool]) -> Vec<usize> {
    let words = n.div_ceil(64);
    let mut bits = vec![0u64; n * words];
    for &clique in cliques {
        for &a in clique {
            let row = &mut bits[a * words..(a + 1) * words];
            for &b in clique {
                row[b / 64] |= 1 << (b % 64);
            }
            row[a / 64] &= !(1 << (a % 64));
        }
    }
    let count = |row: &[u64]| row.iter().map(|w| w.count_ones() as usize).sum::<usize>();
    let mut degree: Vec<usize> = (0..n)
        .map(|v| count(&bits[v * words..(v + 1) * words]))
        .collect();
    let mut heap: BinaryHeap<Reverse<u64>> = (0..n)
        .map(|v| Reverse(heap_key(last[v], v, degree[v])))
        .collect();
    let mut eliminated = vec![false; n];
    let mut order = Vec::with_capacity(n);
    let mut neighbours = vec![0u64; words];
    while let Some(Reverse(k)) = heap.pop() {
        let (v, d) = unpack(k);
        if eliminated[v] || d != degree[v] {
            continue;
        }
        eliminated[v] = true;
        order.push(v);
        neighbours.copy_from_slice(&bits[v * words..(v + 1) * words]);
        for (w, &word) in neighbours.iter().enumerate() {
            let mut rest = word;
            while rest != 0 {
                let a = w * 64 + rest.trailing_zeros() as usize;
                rest &= rest - 1;
                let row = &mut bits[a * words..(a + 1) * words];
                for (x, y) in row.iter_mut().zip(&neighbours) {
                    *x |= y;
                }
                row[a / 64] &= !(1 << (a % 64));
                row[v / 64] &= !(1 << (v % 64));
                let updated = count(row);
                // An unchanged degree keeps the entry already in the heap valid.
                if updated != degree[a] {
                    degree[a] = updated;
                    heap.push(Reverse(heap_key(last[a], a, updated)));
                }
            }
        }
    }
    order
}

/// [`constrained_min_degree`] on sorted adjacency lists.
fn sparse_min_degree(n: usize, cliques: &[&[usize]], last: &[bool]) -> Vec<usize> {
    let mut adjacency: Vec<Vec<usize>> = vec![Vec::new(); n];
    for &clique in cliques {
        for &a in clique {
            adjacency[a].extend(clique.iter().copied().filter(|&b| b != a));
        }
    }
    for adj in &mut adjacency {
        adj.sort_unstable();
        adj.dedup();
    }
    let mut heap: BinaryHeap<Reverse<u64>> = (0..n)
        .map(|v| Reverse(heap_key(last[v], v, adjacency[v].len())))
        .collect();
    let mut eliminated = vec![false; n];
    let mut order = Vec::with_capacity(n);
    let mut merged = Vec::new();
    while let Some(Reverse(k)) = heap.pop() {
        let (v, degree) = unpack(k);
        if eliminated[v] || degree != adjacency[v].len() {
            continue;
        }
        eliminated[v] = true;
        order.push(v);
        let neighbours = std::mem::take(&mut adjacency[v]);
        for &a in &neighbours {
            merged.clear();
            merge_without(&adjacency[a], &neighbours, v, a, &mut merged);
            std::mem::swap(&mut adjacency[a], &mut merged);
            // An unchanged degree keeps the entry already in the heap valid.
            if adjacency[a].len() != merged.len() {
                heap.push(Reverse(heap_key(last[a], a, adjacency[a].len())));
            }
        }
    }
    order
}

/// `out = (a | b) - {drop_1, drop_2}` for sorted `a` and `b`.
fn merge_without(a: &[usize], b: &[usize], drop_1: usize, drop_2: usize, out: &mut Vec<usize>) {
    let (mut i, mut j) = (0, 0);
    while i < a.len() || j < b.len() {
        let next = match (a.get(i), b.get(j)) {
            (Some(&x), Some(&y)) if x == y => {
                i += 1;
                j += 1;
                x
            }
            (Some(&x), Some(&y)) if x < y => {
                i += 1;
                x
            }
            (Some(&x), None) => {
                i += 1;
                x
            }
            (_, Some(&y)) => {
                j += 1;
                y
            }
            (None, None) => break,
        };
        if next != drop_1 && next != drop_2 {
            out.push(next);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_chain_is_ordered_from_its_ends_and_constrained_variables_come_last() {
        let pairs: Vec<[usize; 2]> = (0..5).map(|i| [i, i + 1]).collect();
        let chain: Vec<&[usize]> = pairs.iter().map(|p| p.as_slice()).collect();
        let order = constrained_min_degree(6, &chain, &[false; 6]);
        assert_eq!(order.len(), 6);
        assert_eq!(order[0], 0);
        let mut last = [false; 6];
        last[2] = true;
        let order = constrained_min_degree(6, &chain, &last);
        assert_eq!(*order.last().expect("non-empty"), 2);
        let mut sorted = order.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..6).collect::<Vec<_>>());
    }

    #[test]
    fn the_bit_matrix_and_the_adjacency_lists_give_the_same_order() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for trial in 0..40 {
            let n = [1, 5, 63, 64, 65, 130, 300][trial % 7];
            let groups: Vec<Vec<usize>> = (0..n + rng.random_range(0..2 * n))
                .map(|_| {
                    let size = rng.random_range(1..=6.min(n));
                    let mut group: Vec<usize> = (0..size).map(|_| rng.random_range(0..n)).collect();
                    group.sort_unstable();
                    group.dedup();
                    group
                })
                .collect();
            let cliques: Vec<&[usize]> = groups.iter().map(Vec::as_slice).collect();
            let last: Vec<bool> = (0..n).map(|_| rng.random_bool(0.1)).collect();
            let dense = dense_min_degree(n, &cliques, &last);
            assert_eq!(
                dense,
                sparse_min_degree(n, &cliques, &last),
                "trial {trial}"
            );
            let mut sorted = dense.clone();
            sorted.sort_unstable();
            assert_eq!(sorted, (0..n).collect::<Vec<_>>());
            let first_last = dense.iter().position(|&v| last[v]).unwrap_or(n);
            assert!(
                dense[first_last..].iter().all(|&v| last[v]),
                "trial {trial}"
            );
        }
    }

    #[test]
    fn isolated_variables_are_ordered_too() {
        let order = constrained_min_degree(3, &[], &[false, true, false]);
        assert_eq!(order, vec![0, 2, 1]);
    }
}
