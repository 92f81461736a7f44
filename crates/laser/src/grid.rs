//! The occupancy grid: log-odds cells in square tiles, each tile an `Arc`
//! in a persistent red-black tree keyed by tile coordinate.
//!
//! Cloning a grid copies one pointer; changing cells copies the tree path
//! to their tiles and each touched tile that another grid still shares
//! (copy on write), so a particle filter's grids share every tile that one
//! particle has not changed since they split. The grid has no fixed extent:
//! a tile exists once a cell of it is written. Cell convention: cell
//! `(i, j)` covers `[i * res, (i + 1) * res) x [j * res, (j + 1) * res)`;
//! values are log-odds of occupancy, 0 (the prior, unknown) where no tile
//! exists.

use crate::error::LaserError;
use crate::tile::{TILE_SIZE, Tile, TileKey, split};
use crate::window::{CellBox, CellWindow};
use nalgebra::Vector2;
use rpds::RedBlackTreeMapSync;
use std::collections::HashSet;
use std::sync::Arc;

/// A cell index `(i, j)`: column along world x, row along world y.
pub type Cell = (i32, i32);

/// Accounted size of one entry of the tile tree, an upper bound: `rpds`
/// holds the key and tile pointer in a shared entry (32 bytes with its
/// reference counts) and a node with the entry pointer, colour and two
/// child pointers (48 bytes with its reference counts).
pub const TREE_ENTRY_BYTES: usize = 96;

/// Accounted size of one tile: its cells and the two reference counts of
/// its `Arc`.
pub const TILE_BYTES: usize = std::mem::size_of::<Tile>() + 2 * std::mem::size_of::<usize>();

/// A log-odds occupancy grid without bounds, stored as shared tiles.
#[derive(Clone, Debug)]
pub struct OccupancyGrid {
    resolution: f64,
    tiles: RedBlackTreeMapSync<TileKey, Arc<Tile>>,
}

impl OccupancyGrid {
    /// An unknown grid of cells `resolution` metres wide.
    ///
    /// Errors: `resolution` not positive and finite.
    pub fn new(resolution: f64) -> Result<Self, LaserError> {
        if !(resolution.is_finite() && resolution > 0.0) {
            return Err(LaserError::InvalidConfig(
                "grid resolution must be positive and finite",
            ));
        }
        Ok(Self {
            resolution,
            tiles: RedBlackTreeMapSync::new_sync(),
        })
    }

    /// Cell side, m.
    pub fn resolution(&self) -> f64 {
        self.resolution
    }

    /// The cell holding world point `p` (`floor(p / res)` per axis).
    pub fn cell_of(&self, p: &Vector2<f64>) -> Cell {
        cell_of(p, self.resolution)
    }

    /// World coordinates of the centre of cell `c`.
    pub fn cell_centre(&self, c: Cell) -> Vector2<f64> {
        Vector2::new(
            (c.0 as f64 + 0.5) * self.resolution,
            (c.1 as f64 + 0.5) * self.resolution,
        )
    }

    /// Log-odds of cell `c` (0 if never written).
    pub fn log_odds(&self, c: Cell) -> f32 {
        let (key, local) = split(c.0, c.1);
        self.tiles.get(&key).map_or(0.0, |t| t.cells[local])
    }

    /// Occupancy probability of cell `c`: `1 - 1 / (1 + exp(l))`.
    pub fn probability(&self, c: Cell) -> f64 {
        probability(self.log_odds(c))
    }

    /// Sets the log-odds of cell `c`, creating its tile if needed.
    pub fn set_log_odds(&mut self, c: Cell, log_odds: f32) {
        let (key, local) = split(c.0, c.1);
        self.tile_mut(key).cells[local] = log_odds;
    }

    /// The tile `key`, if held.
    pub(crate) fn tile(&self, key: TileKey) -> Option<&Tile> {
        self.tiles.get(&key).map(|t| t.as_ref())
    }

    /// The tile `key` for writing: copied first if another grid shares it,
    /// created unknown if absent.
    pub(crate) fn tile_mut(&mut self, key: TileKey) -> &mut Tile {
        if !self.tiles.contains_key(&key) {
            self.tiles.insert_mut(key, Arc::new(Tile::unknown()));
        }
        let tile = self
            .tiles
            .get_mut(&key)
            .expect("the tile was inserted above");
        Arc::make_mut(tile)
    }

    /// Number of tiles held.
    pub fn tile_count(&self) -> usize {
        self.tiles.size()
    }

    /// The cells of all tiles held (the known part of the grid), or `None`
    /// for an empty grid.
    pub fn known_box(&self) -> Option<CellBox> {
        let mut keys = self.tiles.keys();
        let first = *keys.next()?;
        let (mut lo, mut hi) = (first, first);
        for &(u, v) in keys {
            lo = (lo.0.min(u), lo.1.min(v));
            hi = (hi.0.max(u), hi.1.max(v));
        }
        let t = TILE_SIZE as i32;
        Some(CellBox::spanning(
            (lo.0 * t, lo.1 * t),
            (hi.0 * t + t - 1, hi.1 * t + t - 1),
        ))
    }

    /// Bytes held by this grid: [`TILE_BYTES`] per tile plus
    /// [`TREE_ENTRY_BYTES`] per tree entry. See [`OccupancyGrid::shared_memory_bytes`] for a set of
    /// grids sharing tiles.
    pub fn memory_bytes(&self) -> usize {
        Self::shared_memory_bytes([self])
    }

    /// Bytes held by a set of grids together: [`TILE_BYTES`] for every
    /// distinct tile (by pointer) once, plus [`TREE_ENTRY_BYTES`] per tree entry of every
    /// grid (an upper bound: grids share tree nodes too).
    pub fn shared_memory_bytes<'a>(grids: impl IntoIterator<Item = &'a OccupancyGrid>) -> usize {
        let mut seen: HashSet<*const Tile> = HashSet::new();
        let mut entries = 0;
        for grid in grids {
            entries += grid.tiles.size();
            for tile in grid.tiles.values() {
                seen.insert(Arc::as_ptr(tile));
            }
        }
        seen.len() * TILE_BYTES + entries * TREE_ENTRY_BYTES
    }

    /// A dense copy of the log-odds of the cells of `bounds` (0 where no
    /// tile exists), one tree lookup per tile.
    pub fn snapshot(&self, bounds: CellBox) -> CellWindow<f32> {
        let mut window = CellWindow::filled(bounds, self.resolution, 0.0f32);
        self.snapshot_into(bounds, &mut window);
        window
    }

    /// [`OccupancyGrid::snapshot`] into `window`, reusing its allocation.
    pub fn snapshot_into(&self, bounds: CellBox, window: &mut CellWindow<f32>) {
        window.bounds = bounds;
        window.resolution = self.resolution;
        window.data.clear();
        window.data.resize(bounds.len(), 0.0);
        if bounds.is_empty() {
            return;
        }
        let t = TILE_SIZE as i32;
        let i1 = bounds.i0 + bounds.width as i32 - 1;
        let j1 = bounds.j0 + bounds.height as i32 - 1;
        let range = (bounds.i0.div_euclid(t), bounds.j0.div_euclid(t))
            ..=(i1.div_euclid(t), j1.div_euclid(t));
        for (&(u, v), tile) in self.tiles.range(range) {
            if v * t > j1 || v * t + t - 1 < bounds.j0 {
                continue;
            }
            let ci0 = (u * t).max(bounds.i0);
            let ci1 = (u * t + t - 1).min(i1);
            let cj0 = (v * t).max(bounds.j0);
            let cj1 = (v * t + t - 1).min(j1);
            let span = (ci1 - ci0 + 1) as usize;
            for j in cj0..=cj1 {
                let src = (j - v * t) as usize * TILE_SIZE + (ci0 - u * t) as usize;
                let dst = (j - bounds.j0) as usize * bounds.width + (ci0 - bounds.i0) as usize;
                window.data[dst..dst + span].copy_from_slice(&tile.cells[src..src + span]);
            }
        }
    }
}

/// The cell holding world point `p` at `resolution` (`floor(p / res)`).
pub fn cell_of(p: &Vector2<f64>, resolution: f64) -> Cell {
    (
        (p.x / resolution).floor() as i32,
        (p.y / resolution).floor() as i32,
    )
}

/// Occupancy probability of log-odds `l`: `1 - 1 / (1 + exp(l))`.
pub fn probability(l: f32) -> f64 {
    1.0 - 1.0 / (1.0 + f64::from(l).exp())
}

/// Log-odds of probability `p`: `ln(p / (1 - p))`.
pub fn log_odds(p: f64) -> f64 {
    (p / (1.0 - p)).ln()
}
