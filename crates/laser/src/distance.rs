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
/// across calls. `f` and `out` have equal lengths.
pub fn squared_distance_1d(f: &[f64], out: &mut [f64], v: &mut Vec<usize>, z: &mut Vec<f64>) {
    let n = f.len();
    if n == 0 {
        return;
    }
    v.clear();
    z.clear();
    v.push(0);
    z.push(f64::NEG_INFINITY);
    z.push(f64::INFINITY);
    for q in 1..n {
        let fq = f[q] + (q * q) as f64;
        loop {
            let p = *v.last().expect("the envelope is never empty here");
            let s = (fq - (f[p] + (p * p) as f64)) / (2.0 * (q - p) as f64);
            if s <= z[v.len() - 1] && v.len() > 1 {
                v.pop();
                z.pop();
            } else {
                v.push(q);
                let last = z.len() - 1;
                z[last] = s;
                z.push(f64::INFINITY);
                break;
            }
        }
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
/// cell whose log-odds exceed `occupied_above` (a huge value if none).
pub(crate) fn squared_cells(window: &CellWindow<f32>, occupied_above: f32) -> Vec<f64> {
    let (w, h) = (window.bounds.width, window.bounds.height);
    let mut sq: Vec<f64> = window
        .data
        .iter()
        .map(|&l| if l > occupied_above { 0.0 } else { FAR })
        .collect();
    let (mut v, mut z) = (Vec::new(), Vec::new());
    let mut column = vec![0.0; h];
    let mut out = vec![0.0; w.max(h)];
    for i in 0..w {
        let mut any = false;
        for (j, c) in column.iter_mut().enumerate() {
            *c = sq[j * w + i];
            any |= *c == 0.0;
        }
        // A column without an obstacle stays at FAR: skip its pass.
        if !any {
            continue;
        }
        squared_distance_1d(&column, &mut out[..h], &mut v, &mut z);
        for (j, &o) in out[..h].iter().enumerate() {
            sq[j * w + i] = o;
        }
    }
    for j in 0..h {
        let row = &mut sq[j * w..(j + 1) * w];
        squared_distance_1d(row, &mut out[..w], &mut v, &mut z);
        row.copy_from_slice(&out[..w]);
    }
    sq
}

impl DistanceMap {
    /// The distance transform of the cells of `window` whose log-odds
    /// exceed `occupied_above`.
    pub fn from_window(window: &CellWindow<f32>, occupied_above: f32, max_distance: f64) -> Self {
        Self::from_squared(window, &squared_cells(window, occupied_above), max_distance)
    }

    /// The map of squared distances in cells (from [`squared_cells`]).
    pub(crate) fn from_squared(
        window: &CellWindow<f32>,
        squared: &[f64],
        max_distance: f64,
    ) -> Self {
        let res = window.resolution;
        let data = squared
            .iter()
            .map(|&d2| (d2.sqrt() * res).min(max_distance) as f32)
            .collect();
        Self {
            distances: CellWindow {
                bounds: window.bounds,
                resolution: res,
                data,
            },
            max_distance,
        }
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
