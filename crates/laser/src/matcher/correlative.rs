//! Correlative scan matching (Olson 2009, "Real-time correlative scan
//! matching"): exhaustive search over a window of poses, scored on a lookup
//! table of per-point log-likelihoods, accelerated by a coarse table whose
//! value at each cell is the maximum of the fine table over the `k x k`
//! block of cells starting there, so a block's coarse score bounds every
//! fine score inside it and branch and bound returns exactly the
//! exhaustive fine optimum.
//!
//! Candidate poses are `(x0 + nx * res, y0 + ny * res, theta0 + m * dtheta)`
//! for integers `|nx|, |ny| <= N`, `|m| <= M` around the initial pose
//! `(x0, y0, theta0)` (world frame). A point's cell under a candidate is its
//! cell under `(x0, y0, theta0 + m * dtheta)` shifted by `(nx, ny)`, so the
//! translation search is integer index arithmetic.

use crate::distance::DistanceMap;
use crate::grid::OccupancyGrid;
use crate::likelihood::LikelihoodField;
use crate::window::CellBox;
use diptych_geometry::{Se2, So2};
use nalgebra::Vector2;

/// A grid prepared for matching: its distance map, the fine table of
/// per-point log-likelihoods (the likelihood field at cell resolution) and
/// the coarse upper-bound table. Build once per map and reuse it for every
/// scan matched against that map.
#[derive(Clone, Debug)]
pub struct LookupMap {
    /// Distances to the nearest obstacle, for refinement.
    pub distance: DistanceMap,
    fine: Vec<f32>,
    coarse: Vec<f32>,
    coarse_cells: usize,
    outside: f32,
    coarse_outside: f32,
}

impl LookupMap {
    /// Prepares the cells of `bounds` of `grid` (obstacles and values by
    /// `field`, uniform term `z_rand / range_max`), with `coarse_cells`
    /// wide blocks (at least 1). Distances inside `bounds` are exact when
    /// `bounds` includes `field.max_distance` of margin around the cells
    /// scored; points outside score as at `max_distance`.
    pub fn build(
        grid: &OccupancyGrid,
        bounds: CellBox,
        field: &LikelihoodField,
        range_max: f64,
        coarse_cells: usize,
    ) -> Self {
        let distance = field.distance_map(grid, bounds);
        let res = grid.resolution();
        let cap_cells = (field.max_distance / res).ceil() as usize;
        let lut: Vec<f32> = (0..=cap_cells * cap_cells + 1)
            .map(|d2| {
                field.point_log_likelihood(
                    ((d2 as f64).sqrt() * res).min(field.max_distance),
                    range_max,
                ) as f32
            })
            .collect();
        let fine: Vec<f32> = distance
            .distances
            .data
            .iter()
            .map(|&d| {
                let cells = f64::from(d) / res;
                lut[((cells * cells).round() as usize).min(lut.len() - 1)]
            })
            .collect();
        let outside = field.point_log_likelihood(field.max_distance, range_max) as f32;
        let k = coarse_cells.max(1);
        let coarse = block_max(&fine, bounds.width, bounds.height, k, outside);
        let coarse_outside = fine.iter().copied().fold(outside, f32::max);
        Self {
            distance,
            fine,
            coarse,
            coarse_cells: k,
            outside,
            coarse_outside,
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

    /// Side of the coarse blocks, cells.
    pub fn coarse_cells(&self) -> usize {
        self.coarse_cells
    }
}

/// `out[c] = max of values[c + (a, b)]` over `a, b in [0, k)`, cells past
/// the edge counting as `outside`.
fn block_max(values: &[f32], w: usize, h: usize, k: usize, outside: f32) -> Vec<f32> {
    let mut rows = vec![outside; values.len()];
    for j in 0..h {
        for i in 0..w {
            let mut m = if i + k > w {
                outside
            } else {
                f32::NEG_INFINITY
            };
            for a in 0..k.min(w - i) {
                m = m.max(values[j * w + i + a]);
            }
            rows[j * w + i] = m;
        }
    }
    let mut out = vec![outside; values.len()];
    for j in 0..h {
        for i in 0..w {
            let mut m = if j + k > h {
                outside
            } else {
                f32::NEG_INFINITY
            };
            for b in 0..k.min(h - j) {
                m = m.max(rows[(j + b) * w + i]);
            }
            out[j * w + i] = m;
        }
    }
    out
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
    /// Fine candidates scored.
    pub evaluated: usize,
}

/// Points' cells (relative to the table's corner) for every angle of the
/// window: `angles * points` entries, angle-major.
struct RotatedCells {
    cells: Vec<(i32, i32)>,
    points: usize,
}

impl RotatedCells {
    fn new(map: &LookupMap, points: &[Vector2<f64>], initial: &Se2, window: &SearchWindow) -> Self {
        let res = map.resolution();
        let b = map.bounds();
        let mut cells = Vec::with_capacity(points.len() * (2 * window.angles as usize + 1));
        for m in -window.angles..=window.angles {
            let rot = So2::from_angle(initial.theta() + m as f64 * window.angular_step);
            for p in points {
                let q = rot.rotate(p) + initial.translation;
                cells.push((
                    (q.x / res).floor() as i32 - b.i0,
                    (q.y / res).floor() as i32 - b.j0,
                ));
            }
        }
        Self {
            cells,
            points: points.len(),
        }
    }

    fn angle(&self, m: usize) -> &[(i32, i32)] {
        &self.cells[m * self.points..(m + 1) * self.points]
    }
}

/// Sum of `table` over `cells` shifted by `(nx, ny)`, `outside` for a cell
/// past the table (for the coarse table, the largest fine value: a block
/// starting outside may reach inside).
fn score(
    table: &[f32],
    bounds: &CellBox,
    outside: f32,
    cells: &[(i32, i32)],
    nx: i32,
    ny: i32,
) -> f64 {
    let (w, h) = (bounds.width as u32, bounds.height as u32);
    let mut sum = 0.0f64;
    for &(ci, cj) in cells {
        let (i, j) = ((ci + nx) as u32, (cj + ny) as u32);
        sum += f64::from(if i < w && j < h {
            table[j as usize * w as usize + i as usize]
        } else {
            outside
        });
    }
    sum
}

fn candidate_pose(initial: &Se2, res: f64, window: &SearchWindow, m: i32, nx: i32, ny: i32) -> Se2 {
    Se2::new(
        initial.x() + nx as f64 * res,
        initial.y() + ny as f64 * res,
        initial.theta() + m as f64 * window.angular_step,
    )
}

/// The best candidate of the window by scoring every fine candidate (the
/// reference that [`search`] must equal). Ties go to the first in the order
/// angle, then `ny`, then `nx`, each ascending.
pub fn search_exhaustive(
    map: &LookupMap,
    points: &[Vector2<f64>],
    initial: &Se2,
    window: &SearchWindow,
) -> Candidate {
    let rotated = RotatedCells::new(map, points, initial, window);
    let b = map.bounds();
    let mut best = (f64::NEG_INFINITY, 0, 0, 0);
    let mut evaluated = 0;
    for m in -window.angles..=window.angles {
        let cells = rotated.angle((m + window.angles) as usize);
        for ny in -window.cells..=window.cells {
            for nx in -window.cells..=window.cells {
                let s = score(&map.fine, &b, map.outside, cells, nx, ny);
                evaluated += 1;
                if s > best.0 {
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

/// The best candidate of the window by branch and bound over the coarse
/// blocks: blocks are expanded best bound first until no remaining bound
/// exceeds the best fine score, so the result's score equals
/// [`search_exhaustive`]'s.
pub fn search(
    map: &LookupMap,
    points: &[Vector2<f64>],
    initial: &Se2,
    window: &SearchWindow,
) -> Candidate {
    let rotated = RotatedCells::new(map, points, initial, window);
    let b = map.bounds();
    let k = map.coarse_cells as i32;
    let n = window.cells;
    let mut blocks = Vec::new();
    for m in -window.angles..=window.angles {
        let cells = rotated.angle((m + window.angles) as usize);
        let mut ny = -n;
        while ny <= n {
            let mut nx = -n;
            while nx <= n {
                blocks.push((
                    score(&map.coarse, &b, map.coarse_outside, cells, nx, ny),
                    m,
                    nx,
                    ny,
                ));
                nx += k;
            }
            ny += k;
        }
    }
    blocks.sort_by(|a, c| {
        c.0.total_cmp(&a.0)
            .then((a.1, a.3, a.2).cmp(&(c.1, c.3, c.2)))
    });
    let mut best = (f64::NEG_INFINITY, 0, 0, 0);
    let mut evaluated = blocks.len();
    for &(bound, m, bx, by) in &blocks {
        if bound < best.0 {
            break;
        }
        let cells = rotated.angle((m + window.angles) as usize);
        for ny in by..(by + k).min(n + 1) {
            for nx in bx..(bx + k).min(n + 1) {
                let s = score(&map.fine, &b, map.outside, cells, nx, ny);
                evaluated += 1;
                let better = s > best.0 || (s == best.0 && (m, ny, nx) < (best.1, best.3, best.2));
                if better {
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
