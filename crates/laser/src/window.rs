//! Dense rectangular windows of cells: a snapshot of part of a grid, or a
//! table derived from one (distances, lookup scores), indexed without any
//! map lookup.

use crate::grid::Cell;

/// The cells `i in [i0, i0 + width)`, `j in [j0, j0 + height)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CellBox {
    /// Smallest column.
    pub i0: i32,
    /// Smallest row.
    pub j0: i32,
    /// Number of columns.
    pub width: usize,
    /// Number of rows.
    pub height: usize,
}

impl CellBox {
    /// The smallest box holding both corner cells (inclusive).
    pub fn spanning(a: Cell, b: Cell) -> Self {
        let (i0, i1) = (a.0.min(b.0), a.0.max(b.0));
        let (j0, j1) = (a.1.min(b.1), a.1.max(b.1));
        Self {
            i0,
            j0,
            width: (i1 - i0) as usize + 1,
            height: (j1 - j0) as usize + 1,
        }
    }

    /// This box grown by `margin` cells on every side.
    pub fn grown(&self, margin: usize) -> Self {
        Self {
            i0: self.i0 - margin as i32,
            j0: self.j0 - margin as i32,
            width: self.width + 2 * margin,
            height: self.height + 2 * margin,
        }
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.width * self.height
    }

    /// Whether the box has no cell.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Row-major index of cell `(i, j)`, or `None` outside the box.
    pub fn index(&self, i: i32, j: i32) -> Option<usize> {
        let (di, dj) = (i - self.i0, j - self.j0);
        if di < 0 || dj < 0 || di as usize >= self.width || dj as usize >= self.height {
            None
        } else {
            Some(dj as usize * self.width + di as usize)
        }
    }
}

/// A value per cell of a [`CellBox`], row-major (`j` rows of `i` columns).
#[derive(Clone, Debug, PartialEq)]
pub struct CellWindow<T> {
    /// The cells covered.
    pub bounds: CellBox,
    /// Cell side, m.
    pub resolution: f64,
    /// `bounds.len()` values, index `(j - j0) * width + (i - i0)`.
    pub data: Vec<T>,
}

impl<T: Copy> CellWindow<T> {
    /// A window filled with `value`.
    pub fn filled(bounds: CellBox, resolution: f64, value: T) -> Self {
        Self {
            bounds,
            resolution,
            data: vec![value; bounds.len()],
        }
    }

    /// The value of cell `(i, j)`, or `None` outside the window.
    pub fn get(&self, i: i32, j: i32) -> Option<T> {
        self.bounds.index(i, j).map(|k| self.data[k])
    }
}
