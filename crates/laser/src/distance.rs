//! The exact Euclidean distance transform of a grid's occupied cells
//! (Felzenszwalb and Huttenlocher 2012, "Distance transforms of sampled
//! functions": two passes of the 1D lower envelope of parabolas), over a
//! bounded window and capped at a maximum distance.
//!
//! Distances are in metres between cell centres: the value of cell `c` is
//! the distance from the centre of `c` to the centre of the nearest
//! occupied cell of the window, at most `max_distance` (also the value
//! outside the window).

use crate::error::LaserError;
use crate::grid::OccupancyGrid;
use crate::window::{CellBox, CellWindow};
use nalgebra::Vector2;

/// Distances from each cell of a window to the nearest occupied cell.
#[derive(Clone, Debug, PartialEq)]
pub struct DistanceMap {
    /// Distance per cell, m, capped at `max_distance`.
    pub distances: CellWindow<f32>,
    /// The cap, m.
    pub max_distance: f64,
}

/// Stand-in for an infinite squared distance (larger than any window's).
const FAR: f64 = 1e20;

/// `out[q] = min_p (q - p)^2 + f[p]` for every `q` (the 1D squared distance
/// transform of the sampled function `f`), with scratch `v` and `z` reused
/// across calls. `f` and `out` have equal lengths. Samples at or above
/// `1e20` are absent (infinite); where every sample is absent the output
/// is `1e20`.
pub fn squared_distance_1d(f: &[f64], out: &mut [f64], v: &mut Vec<usize>, z: &mut Vec<f64>) {
    v.clear();
    z.clear();
    z.push(f64::NEG_INFINITY);
    for (q, &fq) in f.iter().enumerate() {
        if fq >= FAR {
            continue;
        }
        let lifted = fq + (q * q) as f64;
        // Drop the parabolas the new one hides, then append it.
        let mut s = f64::NEG_INFINITY;
        while let Some(&p) = v.last() {
            s = (lifted - (f[p] + (p * p) as f64)) / (2.0 * (q - p) as f64);
            if s <= z[v.len() - 1] {
                v.pop();
                z.pop();
            } else {
                break;
            }
        }
        v.push(q);
        let last = z.len() - 1;
        z[last] = s;
        z.push(f64::INFINITY);
    }
    if v.is_empty() {
        out.fill(FAR);
        return;
    }
    let mut k = 0;
    for (q, o) in out.iter_mut().enumerate() {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let p = v[k];
        *o = (q as f64 - p as f64).powi(2) + f[p];
    }
}

/// Squared distances, in cells, from each cell of `window` to the nearest
/// cell whose log-odds exceed `occupied_above`, exact up to `cap_cells^2`
/// (beyond it, at least `cap_cells^2`; `1e20` where no obstacle is near).
///
/// The column pass is the exact 1D distance of a binary image (two sweeps,
/// Meijster et al. 2000); column distances beyond the cap are dropped, as
/// they cannot give a distance within it; the row pass is the lower
/// envelope of [`squared_distance_1d`].
pub(crate) fn squared_cells(
    window: &CellWindow<f32>,
    occupied_above: f32,
    cap_cells: f64,
    sq: &mut Vec<f64>,
) {
    let (w, h) = (window.bounds.width, window.bounds.height);
    let limit = cap_cells.max(0.0).ceil() + 1.0;
    sq.clear();
    sq.resize(w * h, f64::INFINITY);
    if w == 0 || h == 0 {
        return;
    }
    // Column distances, in cells, row by row: down from the nearest
    // obstacle above, then up from the nearest below.
    let obstacle = |c: f32| c > occupied_above;
    for (g, &c) in sq[..w].iter_mut().zip(&window.data[..w]) {
        *g = if obstacle(c) { 0.0 } else { f64::INFINITY };
    }
    for j in 1..h {
        let (above, rest) = sq.split_at_mut(j * w);
        let prev = &above[(j - 1) * w..];
        let cells = &window.data[j * w..(j + 1) * w];
        for ((g, &c), &p) in rest[..w].iter_mut().zip(cells).zip(prev) {
            *g = if obstacle(c) { 0.0 } else { p + 1.0 };
        }
    }
    for j in (0..h.saturating_sub(1)).rev() {
        let (upto, below) = sq.split_at_mut((j + 1) * w);
        let row = &mut upto[j * w..];
        for (g, &n) in row.iter_mut().zip(&below[..w]) {
            *g = g.min(n + 1.0);
        }
    }
    for g in sq.iter_mut() {
        *g = if *g <= limit { *g * *g } else { FAR };
    }
    let (mut v, mut z) = (Vec::new(), Vec::new());
    let mut out = vec![0.0; w];
    for j in 0..h {
        let row = &mut sq[j * w..(j + 1) * w];
        if row.iter().all(|&x| x >= FAR) {
            continue;
        }
        squared_distance_1d(row, &mut out, &mut v, &mut z);
        row.copy_from_slice(&out);
    }
}

impl DistanceMap {
    /// The distance transform of the cells of `window` whose log-odds
    /// exceed `occupied_above`.
    pub fn from_window(window: &CellWindow<f32>, occupied_above: f32, max_distance: f64) -> Self {
        let mut squared = Vec::new();
        squared_cells(
            window,
            occupied_above,
            max_distance / window.resolution,
            &mut squared,
        );
        let mut map = Self {
            distances: CellWindow::filled(window.bounds, window.resolution, 0.0),
            max_distance,
        };
        map.refill(window, &squared, max_distance);
        map
    }

    /// Replaces this map by the one of the squared distances in cells
    /// `squared` (from [`squared_cells`]) over `window`'s cells, reusing
    /// the allocation.
    pub(crate) fn refill(&mut self, window: &CellWindow<f32>, squared: &[f64], max_distance: f64) {
        let res = window.resolution;
        self.max_distance = max_distance;
        self.distances.bounds = window.bounds;
        self.distances.resolution = res;
        self.distances.data.clear();
        self.distances.data.extend(
            squared
                .iter()
                .map(|&d2| (d2.sqrt() * res).min(max_distance) as f32),
        );
    }

    /// The distance transform of `grid` over `bounds`.
    pub fn from_grid(
        grid: &OccupancyGrid,
        bounds: CellBox,
        occupied_above: f32,
        max_distance: f64,
    ) -> Self {
        Self::from_window(&grid.snapshot(bounds), occupied_above, max_distance)
    }

    /// The distance transform over the known part of `grid` grown by
    /// `max_distance`.
    ///
    /// Errors: [`LaserError::EmptyGrid`].
    pub fn covering(
        grid: &OccupancyGrid,
        occupied_above: f32,
        max_distance: f64,
    ) -> Result<Self, LaserError> {
        let known = grid.known_box().ok_or(LaserError::EmptyGrid)?;
        let margin = (max_distance / grid.resolution()).ceil() as usize + 1;
        Ok(Self::from_grid(
            grid,
            known.grown(margin),
            occupied_above,
            max_distance,
        ))
    }

    /// Cell side, m.
    pub fn resolution(&self) -> f64 {
        self.distances.resolution
    }

    /// Distance of cell `(i, j)`, `max_distance` outside the window.
    pub fn at_cell(&self, i: i32, j: i32) -> f64 {
        self.distances
            .get(i, j)
            .map_or(self.max_distance, f64::from)
    }

    /// Distance of the cell holding world point `p`.
    pub fn at(&self, p: &Vector2<f64>) -> f64 {
        let res = self.resolution();
        self.at_cell((p.x / res).floor() as i32, (p.y / res).floor() as i32)
    }

    /// Bilinear interpolation of the distances (sampled at cell centres) at
    /// world point `p`, and its gradient w.r.t. `p` (1/m * m = unitless).
    pub fn interpolate(&self, p: &Vector2<f64>) -> (f64, Vector2<f64>) {
        let res = self.resolution();
        let u = p.x / res - 0.5;
        let v = p.y / res - 0.5;
        let (fi, fj) = (u.floor(), v.floor());
        let (a, b) = (u - fi, v - fj);
        let (i, j) = (fi as i32, fj as i32);
        let d00 = self.at_cell(i, j);
        let d10 = self.at_cell(i + 1, j);
        let d01 = self.at_cell(i, j + 1);
        let d11 = self.at_cell(i + 1, j + 1);
        let value = (1.0 - b) * ((1.0 - a) * d00 + a * d10) + b * ((1.0 - a) * d01 + a * d11);
        let dx = ((1.0 - b) * (d10 - d00) + b * (d11 - d01)) / res;
        let dy = ((1.0 - a) * (d01 - d00) + a * (d11 - d10)) / res;
        (value, Vector2::new(dx, dy))
    }
}
