//! Correlative scan matching (Olson 2009, "Real-time correlative scan
//! matching"): exhaustive search over a window of poses, scored on a lookup
//! table of per-point log-likelihoods, accelerated by a hierarchy of coarse
//! tables. The level-`h` table holds at each cell the maximum of the fine
//! table over the `2^h x 2^h` block of cells starting there, so a block of
//! translations scored on it bounds every fine score inside, and best-first
//! branch and bound over the blocks returns exactly the exhaustive fine
//! optimum.
//!
//! Candidate poses are `(x0 + nx * res, y0 + ny * res, theta0 + m * dtheta)`
//! for integers `|nx|, |ny| <= N`, `|m| <= M` around the initial pose
//! `(x0, y0, theta0)` (world frame). A point's cell under a candidate is its
//! cell under `(x0, y0, theta0 + m * dtheta)` shifted by `(nx, ny)`, so the
//! translation search is integer index arithmetic.

use crate::distance::{DistanceMap, squared_cells};
use crate::grid::OccupancyGrid;
use crate::likelihood::LikelihoodField;
use crate::window::{CellBox, CellWindow};
use diptych_geometry::{Se2, So2};
use nalgebra::Vector2;
use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// A grid prepared for matching: its distance map, the fine table of
/// per-point log-likelihoods (the likelihood field at cell resolution) and
/// the coarse upper-bound tables. Build once per map and reuse it for every
/// scan matched against that map; [`LookupMap::rebuild`] prepares another
/// window in the same allocations (the per-particle use).
#[derive(Clone, Debug)]
pub struct LookupMap {
    /// Distances to the nearest obstacle, for refinement.
    pub distance: DistanceMap,
    /// `levels[h]`: the block maximum over `2^h` cells; `levels[0]` fine.
    levels: Vec<Vec<f32>>,
    /// Levels in use (`levels` may hold more allocations).
    used: usize,
    /// Fine value of a cell past the table (the distance cap's).
    outside: f32,
    /// Coarse value past the table: the largest fine value (a block
    /// starting outside may reach inside).
    coarse_outside: f32,
    /// Reused buffers: the grid's log-odds, squared distances, a pass.
    snapshot: CellWindow<f32>,
    squared: Vec<f64>,
    rows: Vec<f32>,
}

impl LookupMap {
    /// Prepares the cells of `bounds` of `grid` (obstacles and values by
    /// `field`, uniform term `z_rand / range_max`) with `coarse_levels`
    /// coarse tables (blocks of 2, 4, ... `2^coarse_levels` cells).
    /// Distances inside `bounds` are exact for cells at least
    /// `field.max_distance` inside it; points outside score as at the cap.
    pub fn build(
        grid: &OccupancyGrid,
        bounds: CellBox,
        field: &LikelihoodField,
        range_max: f64,
        coarse_levels: usize,
    ) -> Self {
        let mut map = Self::empty(grid.resolution());
        map.rebuild(grid, bounds, field, range_max, coarse_levels);
        map
    }

    /// A map of no cells at `resolution`, m: a buffer for
    /// [`LookupMap::rebuild`] (or `prepare_for_scan_into`) to fill.
    pub fn empty(resolution: f64) -> Self {
        let empty = CellBox {
            i0: 0,
            j0: 0,
            width: 0,
            height: 0,
        };
        Self {
            distance: DistanceMap {
                distances: CellWindow::filled(empty, resolution, 0.0),
                max_distance: 0.0,
            },
            levels: Vec::new(),
            used: 0,
            outside: 0.0,
            coarse_outside: 0.0,
            snapshot: CellWindow::filled(empty, resolution, 0.0),
            squared: Vec::new(),
            rows: Vec::new(),
        }
    }

    /// [`LookupMap::build`] into this map's allocations.
    pub fn rebuild(
        &mut self,
        grid: &OccupancyGrid,
        bounds: CellBox,
        field: &LikelihoodField,
        range_max: f64,
        coarse_levels: usize,
    ) {
        let res = grid.resolution();
        grid.snapshot_into(bounds, &mut self.snapshot);
        squared_cells(
            &self.snapshot,
            field.occupied_above,
            field.max_distance / res,
            &mut self.squared,
        );
        self.distance
            .refill(&self.snapshot, &self.squared, field.max_distance);
        let cap_cells = (field.max_distance / res).ceil() as usize;
        let last = cap_cells * cap_cells + 1;
        let lut: Vec<f32> = (0..=last)
            .map(|d2| {
                let d = ((d2 as f64).sqrt() * res).min(field.max_distance);
                field.point_log_likelihood(d, range_max) as f32
            })
            .collect();
        let outside = field.point_log_likelihood(field.max_distance, range_max) as f32;
        if self.levels.len() < coarse_levels + 1 {
            self.levels.resize_with(coarse_levels + 1, Vec::new);
        }
        self.used = coarse_levels + 1;
        let fine = &mut self.levels[0];
        fine.clear();
        fine.extend(
            self.squared
                .iter()
                .map(|&d2| lut[(d2.min(last as f64)) as usize]),
        );
        self.outside = outside;
        self.coarse_outside = fine.iter().copied().fold(outside, f32::max);
        let (w, h) = (bounds.width, bounds.height);
        if w == 0 || h == 0 {
            return;
        }
        for level in 1..=coarse_levels {
            let half = 1usize << (level - 1);
            let (done, rest) = self.levels.split_at_mut(level);
            let prev = &done[level - 1];
            // A block starting past the right or top edge covers only
            // cells past the table.
            let rows = &mut self.rows;
            rows.clear();
            let inside = w.saturating_sub(half);
            for src in prev.chunks_exact(w) {
                rows.extend(
                    src[..inside]
                        .iter()
                        .zip(&src[half..])
                        .map(|(a, b)| a.max(*b)),
                );
                rows.extend(src[inside..].iter().map(|a| a.max(outside)));
            }
            let next = &mut rest[0];
            next.clear();
            for j in 0..h {
                let here = &rows[j * w..(j + 1) * w];
                if j + half < h {
                    let up = &rows[(j + half) * w..(j + half + 1) * w];
                    next.extend(here.iter().zip(up).map(|(a, b)| a.max(*b)));
                } else {
                    next.extend(here.iter().map(|a| a.max(outside)));
                }
            }
        }
    }

    /// The cells covered.
    pub fn bounds(&self) -> CellBox {
        self.distance.distances.bounds
    }

    /// Cell side, m.
    pub fn resolution(&self) -> f64 {
        self.distance.resolution()
    }

    /// Number of coarse levels.
    pub fn coarse_levels(&self) -> usize {
        self.used - 1
    }
}

/// The search window: `|nx|, |ny| <= cells`, `|m| <= angles`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SearchWindow {
    /// Translation half-width, cells.
    pub cells: i32,
    /// Rotation half-width, angular steps.
    pub angles: i32,
    /// Angular step, rad.
    pub angular_step: f64,
}

/// The best candidate of a search.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Candidate {
    /// The candidate pose.
    pub pose: Se2,
    /// Sum of the fine table over the points, the log-likelihood.
    pub score: f64,
    /// Table sums computed (fine candidates and coarse blocks).
    pub evaluated: usize,
}

/// `floor(x)` as an integer without a libm call (the hot loop of the
/// search); saturates like `as` outside the `i32` range.
#[inline]
fn floor_i32(x: f64) -> i32 {
    let t = x as i32;
    t - i32::from(x < f64::from(t))
}

/// The points' cells (relative to the table's corner) under one angle: flat
/// indices and their bounding box.
struct AngleCells {
    cells: Vec<(i32, i32)>,
    flat: Vec<isize>,
    lo: (i32, i32),
    hi: (i32, i32),
}

fn rotated_cells(
    map: &LookupMap,
    points: &[Vector2<f64>],
    initial: &Se2,
    window: &SearchWindow,
) -> Vec<AngleCells> {
    let res = map.resolution();
    let b = map.bounds();
    (-window.angles..=window.angles)
        .map(|m| {
            let rot = So2::from_angle(initial.theta() + m as f64 * window.angular_step);
            let cells: Vec<(i32, i32)> = points
                .iter()
                .map(|p| {
                    let q = rot.rotate(p) + initial.translation;
                    (floor_i32(q.x / res) - b.i0, floor_i32(q.y / res) - b.j0)
                })
                .collect();
            let lo = cells
                .iter()
                .fold((i32::MAX, i32::MAX), |a, c| (a.0.min(c.0), a.1.min(c.1)));
            let hi = cells
                .iter()
                .fold((i32::MIN, i32::MIN), |a, c| (a.0.max(c.0), a.1.max(c.1)));
            let flat = cells
                .iter()
                .map(|&(i, j)| j as isize * b.width as isize + i as isize)
                .collect();
            AngleCells {
                cells,
                flat,
                lo,
                hi,
            }
        })
        .collect()
}

/// Sum of `table` over the cells shifted by `(nx, ny)`, `outside` for a
/// cell past the table.
fn score(
    table: &[f32],
    bounds: &CellBox,
    outside: f32,
    cells: &AngleCells,
    nx: i32,
    ny: i32,
) -> f64 {
    let (w, h) = (bounds.width as i32, bounds.height as i32);
    let inside =
        cells.lo.0 + nx >= 0 && cells.hi.0 + nx < w && cells.lo.1 + ny >= 0 && cells.hi.1 + ny < h;
    let mut acc = [0.0f32; 4];
    if inside {
        let shift = ny as isize * w as isize + nx as isize;
        let chunks = cells.flat.chunks_exact(4);
        let rest = chunks.remainder();
        for c in chunks {
            for (a, &k) in acc.iter_mut().zip(c) {
                *a += table[(k + shift) as usize];
            }
        }
        for &k in rest {
            acc[0] += table[(k + shift) as usize];
        }
    } else {
        for &(ci, cj) in &cells.cells {
            let (i, j) = (ci + nx, cj + ny);
            acc[0] += if i >= 0 && i < w && j >= 0 && j < h {
                table[(j * w + i) as usize]
            } else {
                outside
            };
        }
    }
    f64::from((acc[0] + acc[1]) + (acc[2] + acc[3]))
}

fn candidate_pose(initial: &Se2, res: f64, window: &SearchWindow, m: i32, nx: i32, ny: i32) -> Se2 {
    Se2::new(
        initial.x() + nx as f64 * res,
        initial.y() + ny as f64 * res,
        initial.theta() + m as f64 * window.angular_step,
    )
}

/// The best candidate of the window by scoring every fine candidate (the
/// reference that [`search`] equals). Ties go to the candidate nearest the
/// initial pose: fewer angular steps, then fewer translation steps, then
/// the smaller `(m, ny, nx)`.
pub fn search_exhaustive(
    map: &LookupMap,
    points: &[Vector2<f64>],
    initial: &Se2,
    window: &SearchWindow,
) -> Candidate {
    let rotated = rotated_cells(map, points, initial, window);
    let b = map.bounds();
    let mut best = (f64::NEG_INFINITY, 0, 0, 0);
    let mut evaluated = 0;
    for m in -window.angles..=window.angles {
        let cells = &rotated[(m + window.angles) as usize];
        for ny in -window.cells..=window.cells {
            for nx in -window.cells..=window.cells {
                let s = score(&map.levels[0], &b, map.outside, cells, nx, ny);
                evaluated += 1;
                if s > best.0
                    || (s == best.0 && tie_key(m, nx, ny) < tie_key(best.1, best.2, best.3))
                {
                    best = (s, m, nx, ny);
                }
            }
        }
    }
    Candidate {
        pose: candidate_pose(initial, map.resolution(), window, best.1, best.2, best.3),
        score: best.0,
        evaluated,
    }
}

/// The coarse levels whose blocks span a window of `2 * cells + 1`
/// translations per axis: `ceil(log2(2 * cells + 1))`.
pub fn levels_for(cells: i32) -> usize {
    let span = (2 * cells.max(0) + 1) as usize;
    (usize::BITS - (span - 1).leading_zeros()) as usize
}

/// The order among candidates of equal score: fewer angular steps from the
/// initial pose, then fewer translation steps (`|nx| + |ny|`), then the
/// smaller `(m, ny, nx)`; so a featureless map leaves the initial pose.
fn tie_key(m: i32, nx: i32, ny: i32) -> (i32, i32, i32, i32, i32) {
    (m.abs(), nx.abs() + ny.abs(), m, ny, nx)
}

/// A block of translations `[nx, nx + 2^level) x [ny, ny + 2^level)` at
/// angle `m`, with its bound.
#[derive(Clone, Copy, Debug)]
struct Node {
    bound: f64,
    level: usize,
    m: i32,
    nx: i32,
    ny: i32,
}

impl PartialEq for Node {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl Eq for Node {}
impl PartialOrd for Node {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Node {
    /// Larger bound first, then finer level, then smaller [`tie_key`].
    fn cmp(&self, other: &Self) -> Ordering {
        self.bound
            .total_cmp(&other.bound)
            .then(other.level.cmp(&self.level))
            .then(tie_key(other.m, other.nx, other.ny).cmp(&tie_key(self.m, self.nx, self.ny)))
    }
}

/// The best candidate of the window by best-first branch and bound over
/// the coarse blocks. Blocks are split until no remaining bound reaches
/// the best fine score, so the result equals [`search_exhaustive`]'s (same
/// score and, among ties, the same pose).
pub fn search(
    map: &LookupMap,
    points: &[Vector2<f64>],
    initial: &Se2,
    window: &SearchWindow,
) -> Candidate {
    search_reaching(map, points, initial, window, f64::NEG_INFINITY)
}

/// [`search`] for a candidate scoring at least `min_score`: blocks whose
/// bound is below it are pruned from the start (Hess et al. 2016's
/// minimum score as the initial best), so a window where the scan matches
/// nowhere ends after its top-level blocks. The result is [`search`]'s
/// when that reaches `min_score`; otherwise the initial pose with score
/// `-inf`.
pub fn search_reaching(
    map: &LookupMap,
    points: &[Vector2<f64>],
    initial: &Se2,
    window: &SearchWindow,
    min_score: f64,
) -> Candidate {
    let rotated = rotated_cells(map, points, initial, window);
    let b = map.bounds();
    let n = window.cells;
    let top = levels_for(n).min(map.coarse_levels());
    let table = |level: usize| {
        let outside = if level == 0 {
            map.outside
        } else {
            map.coarse_outside
        };
        (&map.levels[level], outside)
    };
    let bound = |level: usize, m: i32, nx: i32, ny: i32| {
        let (t, outside) = table(level);
        score(
            t,
            &b,
            outside,
            &rotated[(m + window.angles) as usize],
            nx,
            ny,
        )
    };
    let mut heap = BinaryHeap::new();
    let side = 1i32 << top;
    let mut evaluated = 0;
    for m in -window.angles..=window.angles {
        let mut ny = -n;
        while ny <= n {
            let mut nx = -n;
            while nx <= n {
                evaluated += 1;
                let bound = bound(top, m, nx, ny);
                if bound >= min_score {
                    heap.push(Node {
                        bound,
                        level: top,
                        m,
                        nx,
                        ny,
                    });
                }
                nx += side;
            }
            ny += side;
        }
    }
    let mut best = (min_score, 0, 0, 0);
    let mut found = false;
    while let Some(node) = heap.pop() {
        if node.bound < best.0 {
            break;
        }
        if node.level == 0 {
            let better = !found
                || node.bound > best.0
                || tie_key(node.m, node.nx, node.ny) < tie_key(best.1, best.2, best.3);
            if better {
                best = (node.bound, node.m, node.nx, node.ny);
                found = true;
            }
            continue;
        }
        let level = node.level - 1;
        let half = 1i32 << level;
        for (dx, dy) in [(0, 0), (half, 0), (0, half), (half, half)] {
            let (nx, ny) = (node.nx + dx, node.ny + dy);
            if nx > n || ny > n {
                continue;
            }
            evaluated += 1;
            let s = bound(level, node.m, nx, ny);
            if s >= best.0 {
                heap.push(Node {
                    bound: s,
                    level,
                    m: node.m,
                    nx,
                    ny,
                });
            }
        }
    }
    if !found {
        return Candidate {
            pose: *initial,
            score: f64::NEG_INFINITY,
            evaluated,
        };
    }
    Candidate {
        pose: candidate_pose(initial, map.resolution(), window, best.1, best.2, best.3),
        score: best.0,
        evaluated,
    }
}

#[cfg(test)]
mod tests {
    use super::floor_i32;

    #[test]
    fn integer_floor_matches_floor() {
        for x in [
            -2.5,
            -2.0,
            -1e-12,
            0.0,
            1e-12,
            0.999,
            1.0,
            3.7,
            -1e6 - 0.5,
            1e9,
        ] {
            assert_eq!(floor_i32(x), x.floor() as i32, "{x}");
        }
    }
}
