//! The product manifold `St(d, r)^n` in the stacked-transpose layout.
//!
//! A point is `X` (`dn x r`) whose `d x r` blocks `X_i` (rows `d i .. d i + d`)
//! have orthonormal rows, `X_i X_i^T = I_d` (`X = Y^T` for SE-Sync's
//! `Y in St(d, r)^n`). Tangent vectors `V` satisfy `sym(V_i X_i^T) = 0`; the
//! metric is the Frobenius inner product.

use faer::{Mat, MatRef};
use nalgebra::{DMatrix, SymmetricEigen};

/// Number of `d`-row blocks of `x`.
fn blocks(x: MatRef<'_, f64>, d: usize) -> usize {
    x.nrows() / d
}

/// The symmetric block-diagonal `Lambda` with `Lambda_i = sym(G_i X_i^T)`,
/// as `n` row-major `d x d` blocks. With `G = Q X` this is SE-Sync's
/// `SymBlockDiag(Q Y^T Y)` (the Lagrange multipliers at a critical point).
pub fn lambda_blocks(x: MatRef<'_, f64>, g: MatRef<'_, f64>, d: usize) -> Vec<f64> {
    let n = blocks(x, d);
    let mut out = vec![0.0; n * d * d];
    for i in 0..n {
        for a in 0..d {
            for b in 0..d {
                let mut s = 0.0;
                for c in 0..x.ncols() {
                    s += g[(d * i + a, c)] * x[(d * i + b, c)]
                        + g[(d * i + b, c)] * x[(d * i + a, c)];
                }
                out[(i * d + a) * d + b] = 0.5 * s;
            }
        }
    }
    out
}

/// `Lambda V` for a block-diagonal `Lambda` from [`lambda_blocks`].
pub fn apply_blocks(lambda: &[f64], v: MatRef<'_, f64>, d: usize) -> Mat<f64> {
    Mat::from_fn(v.nrows(), v.ncols(), |row, c| {
        let (i, a) = (row / d, row % d);
        (0..d)
            .map(|b| lambda[(i * d + a) * d + b] * v[(d * i + b, c)])
            .sum()
    })
}

/// Orthogonal projection onto the tangent space at `x`:
/// `V_i - sym(V_i X_i^T) X_i`.
pub fn project(x: MatRef<'_, f64>, v: MatRef<'_, f64>, d: usize) -> Mat<f64> {
    let sym = lambda_blocks(x, v, d);
    let mut out = v.to_owned();
    let sx = apply_blocks(&sym, x, d);
    out -= &sx;
    out
}

/// QR retraction: the rows of every `X_i + V_i` orthonormalised in order
/// (Gram-Schmidt, i.e. the Q factor with a positive diagonal).
pub fn retract(x: MatRef<'_, f64>, v: MatRef<'_, f64>, d: usize) -> Mat<f64> {
    let mut y = x.to_owned();
    y += v;
    orthonormalise_rows(&mut y, d);
    y
}

/// Orthonormalises the rows of every `d`-row block of `y` in place.
pub fn orthonormalise_rows(y: &mut Mat<f64>, d: usize) {
    let r = y.ncols();
    for i in 0..blocks(y.as_ref(), d) {
        for a in 0..d {
            let ra = d * i + a;
            for _ in 0..2 {
                for b in 0..a {
                    let rb = d * i + b;
                    let dot: f64 = (0..r).map(|c| y[(ra, c)] * y[(rb, c)]).sum();
                    for c in 0..r {
                        let yb = y[(rb, c)];
                        y[(ra, c)] -= dot * yb;
                    }
                }
            }
            let norm = (0..r).map(|c| y[(ra, c)].powi(2)).sum::<f64>().sqrt();
            for c in 0..r {
                y[(ra, c)] /= norm;
            }
        }
    }
}

/// The horizontal part of a tangent vector `v` at `x`: `v - X Omega`, with
/// the skew `Omega` (`r x r`) that makes it orthogonal to every vertical
/// direction `X Omega'` (the directions along which `tr(X^T Q X)` is
/// constant, `X -> X exp(t Omega')`). With `C = X^T X`, `Omega` solves
/// `C Omega + Omega C = 2 skew(X^T v)`; components where `C`'s eigenvalues
/// sum to (numerically) zero are not vertical and are kept.
pub fn horizontal(x: MatRef<'_, f64>, v: MatRef<'_, f64>) -> Mat<f64> {
    let r = x.ncols();
    let c = DMatrix::from_fn(r, r, |a, b| {
        (0..x.nrows()).map(|k| x[(k, a)] * x[(k, b)]).sum::<f64>()
    });
    let xv = DMatrix::from_fn(r, r, |a, b| {
        (0..x.nrows()).map(|k| x[(k, a)] * v[(k, b)]).sum::<f64>()
    });
    let skew = &xv - xv.transpose();
    let eig = SymmetricEigen::new(c);
    let u = &eig.eigenvectors;
    let floor = 1e-12 * eig.eigenvalues.iter().fold(0.0, |m: f64, e| m.max(e.abs()));
    let mut w = u.transpose() * skew * u;
    for a in 0..r {
        for b in 0..r {
            let sum = eig.eigenvalues[a] + eig.eigenvalues[b];
            w[(a, b)] = if sum > floor { w[(a, b)] / sum } else { 0.0 };
        }
    }
    let omega = u * w * u.transpose();
    let mut out = v.to_owned();
    for row in 0..x.nrows() {
        for b in 0..r {
            let s: f64 = (0..r).map(|a| x[(row, a)] * omega[(a, b)]).sum();
            out[(row, b)] -= s;
        }
    }
    out
}
