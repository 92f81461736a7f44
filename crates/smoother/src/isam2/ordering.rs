//! A constrained minimum-degree ordering of the variables to re-eliminate.
//!
//! Greedy minimum degree on the explicit elimination graph of the variables
//! (small: only the removed top of the Bayes tree is ordered), in two
//! groups: every unconstrained variable is eliminated before any variable
//! constrained to come last (the variables of the newest factors), so that
//! they end up in the root clique and the next update's top stays small.
//! Ties go to the lower index (older variable).

use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// The elimination order of variables `0..n` (`n < 2^31`) linked by
/// `cliques` (each the variables of one factor), with the variables whose
/// `last` flag is set eliminated after all others.
pub(crate) fn constrained_min_degree(n: usize, cliques: &[&[usize]], last: &[bool]) -> Vec<usize> {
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
    // Heap keys ordered as (group, degree, variable), packed into one
    // integer: group in bit 63, degree in bits 32..63, variable below.
    let key = |v: usize, degree: usize| -> u64 {
        (u64::from(last[v]) << 63) | ((degree as u64) << 32) | v as u64
    };
    let mut heap: BinaryHeap<Reverse<u64>> = (0..n)
        .map(|v| Reverse(key(v, adjacency[v].len())))
        .collect();
    let mut eliminated = vec![false; n];
    let mut order = Vec::with_capacity(n);
    let mut merged = Vec::new();
    while let Some(Reverse(k)) = heap.pop() {
        let v = (k & 0xffff_ffff) as usize;
        let degree = ((k >> 32) & 0x7fff_ffff) as usize;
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
                heap.push(Reverse(key(a, adjacency[a].len())));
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
    fn isolated_variables_are_ordered_too() {
        let order = constrained_min_degree(3, &[], &[false, true, false]);
        assert_eq!(order, vec![0, 2, 1]);
    }
}
