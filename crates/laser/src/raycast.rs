//! Exact grid traversal of a segment (Amanatides and Woo 1987, "A fast voxel
//! traversal algorithm for ray tracing"): every cell the segment passes
//! through, in order, 4-connected.

use crate::grid::Cell;
use nalgebra::Vector2;

/// Visits, in order, every cell that the segment `start -> end` (world
/// coordinates, m) passes through before the cell holding `end`, and
/// returns that end cell. Cells are `resolution` wide (see the crate's cell
/// convention). When the segment passes exactly through a cell corner the
/// walk steps along x first. `start` and `end` must be finite.
pub fn traverse(
    start: &Vector2<f64>,
    end: &Vector2<f64>,
    resolution: f64,
    mut visit: impl FnMut(Cell),
) -> Cell {
    let p0 = start / resolution;
    let p1 = end / resolution;
    let mut cell = (p0.x.floor() as i32, p0.y.floor() as i32);
    let last = (p1.x.floor() as i32, p1.y.floor() as i32);
    let d = p1 - p0;
    let step = (
        if d.x >= 0.0 { 1 } else { -1 },
        if d.y >= 0.0 { 1 } else { -1 },
    );
    // Parameter t in [0, 1] along the segment at the next x / y boundary.
    let next_boundary = |p: f64, c: i32, s: i32, dp: f64| {
        if dp == 0.0 {
            f64::INFINITY
        } else {
            let boundary = if s > 0 { c as f64 + 1.0 } else { c as f64 };
            (boundary - p) / dp
        }
    };
    let mut t_max = (
        next_boundary(p0.x, cell.0, step.0, d.x),
        next_boundary(p0.y, cell.1, step.1, d.y),
    );
    let t_delta = (1.0 / d.x.abs(), 1.0 / d.y.abs());
    let steps = (last.0 - cell.0).unsigned_abs() + (last.1 - cell.1).unsigned_abs();
    for _ in 0..steps {
        visit(cell);
        // Branch-free step choice: the axis alternates unpredictably.
        let x_first = cell.1 == last.1 || (cell.0 != last.0 && t_max.0 <= t_max.1);
        let (sx, sy) = if x_first { (step.0, 0) } else { (0, step.1) };
        cell = (cell.0 + sx, cell.1 + sy);
        t_max = if x_first {
            (t_max.0 + t_delta.0, t_max.1)
        } else {
            (t_max.0, t_max.1 + t_delta.1)
        };
    }
    cell
}
