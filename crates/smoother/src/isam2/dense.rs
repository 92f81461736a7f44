//! Dense kernels of a clique: partial Cholesky elimination with pivot
//! regularisation, the triangular solve of back-substitution, and a dot
//! product.

use nalgebra::{DMatrix, DVector};

/// A pivot below this fraction of the column's original diagonal (or a
/// zero diagonal) means that nothing constrains the direction (for QR:
/// a squared diagonal of `R` below this fraction of the squared norm of
/// the column's stacked rows).
pub(crate) const RELATIVE_PIVOT_TOLERANCE: f64 = 1e-10;

/// Information given to an unconstrained direction: one over the tangent
/// unit squared (metres or radians).
pub(crate) const REGULARIZING_INFORMATION: f64 = 1.0;

/// Eliminates the first `f` scalar variables of the symmetric system
/// `(m, eta)` in place (only the lower triangle of `m` is read).
///
/// Afterwards the first `f` columns of `m` hold the lower-triangular
/// Cholesky factor `L` of the frontal block over its columns and
/// `L_sf = M_sf L^-T` below it, `eta[..f]` holds `d = L^-1 eta_f`, and the
/// trailing block of `m` (lower triangle) and `eta[f..]` hold the marginal
/// information on the remaining variables (the Schur complement).
/// A pivot below the tolerance (or not a number) is regularised: it gets
/// [`REGULARIZING_INFORMATION`] added to its non-negative part, so that the
/// factorised matrix is the input plus a non-negative diagonal. Returns the
/// columns whose pivot was regularised.
///
/// On x86-64 processors with AVX2 the same code runs compiled for AVX2
/// (chosen at run time): the elementwise loops are vectorised four wide
/// instead of two, with the same operations in the same order, hence the
/// same numbers bit for bit.
pub(crate) fn partial_cholesky(
    m: &mut DMatrix<f64>,
    eta: &mut DVector<f64>,
    f: usize,
) -> Vec<usize> {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the processor supports AVX2, checked just above.
        return unsafe { partial_cholesky_avx2(m, eta, f) };
    }
    partial_cholesky_inlined(m, eta, f)
}

/// [`partial_cholesky`] compiled for AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn partial_cholesky_avx2(m: &mut DMatrix<f64>, eta: &mut DVector<f64>, f: usize) -> Vec<usize> {
    partial_cholesky_inlined(m, eta, f)
}

/// The body of [`partial_cholesky`], inlined into each of its compilations.
#[inline(always)]
fn partial_cholesky_inlined(m: &mut DMatrix<f64>, eta: &mut DVector<f64>, f: usize) -> Vec<usize> {
    let original: Vec<f64> = (0..f).map(|k| m[(k, k)]).collect();
    let mut regularized = Vec::new();
    let mut a = 0;
    while a < f {
        let b = (a + PANEL_WIDTH).min(f);
        regularized.extend(eliminate_panel(m, eta, a, b, &original));
        a = b;
    }
    regularized
}

/// Columns eliminated together: a scalar factorisation of the panel, then
/// one pass over the trailing lower triangle for the update.
const PANEL_WIDTH: usize = 32;

/// Eliminates the columns `a..b` of `m`, whose columns before `a` are
/// eliminated already: factors the panel's diagonal block (regularising
/// pivots against the `original` diagonal), solves the rows below it, and
/// subtracts the panel's outer product from the lower triangle of the
/// trailing block.
#[inline(always)]
fn eliminate_panel(
    m: &mut DMatrix<f64>,
    eta: &mut DVector<f64>,
    a: usize,
    b: usize,
    original: &[f64],
) -> Vec<usize> {
    let n = m.nrows();
    let mut regularized = Vec::new();
    let data = m.as_mut_slice();
    let rhs = eta.as_mut_slice();
    for k in a..b {
        let mut pivot = data[k * n + k];
        let reference = original[k].abs();
        if !(pivot > RELATIVE_PIVOT_TOLERANCE * reference && reference > 0.0) {
            pivot = pivot.max(0.0) + REGULARIZING_INFORMATION;
            regularized.push(k);
        }
        let l = pivot.sqrt();
        let (head, tail) = data.split_at_mut((k + 1) * n);
        let col_k = &mut head[k * n..];
        col_k[k] = l;
        for v in &mut col_k[k + 1..b] {
            *v /= l;
        }
        rhs[k] /= l;
        let d = rhs[k];
        for j in k + 1..b {
            let a_jk = col_k[j];
            rhs[j] -= a_jk * d;
            if a_jk == 0.0 {
                continue;
            }
            let col_j = &mut tail[(j - k - 1) * n..(j - k) * n];
            for i in j..b {
                col_j[i] -= col_k[i] * a_jk;
            }
        }
    }
    if b == n {
        return regularized;
    }
    for k in a..b {
        let (head, tail) = data.split_at_mut(k * n);
        let col_k = &mut tail[..n];
        for p in a..k {
            let l_kp = head[p * n + k];
            if l_kp == 0.0 {
                continue;
            }
            for (x, y) in col_k[b..].iter_mut().zip(&head[p * n + b..(p + 1) * n]) {
                *x -= l_kp * y;
            }
        }
        let l_kk = col_k[k];
        for x in &mut col_k[b..] {
            *x /= l_kk;
        }
        let d = rhs[k];
        for (r, l) in rhs[b..].iter_mut().zip(&col_k[b..]) {
            *r -= l * d;
        }
    }
    subtract_panel_outer_product(data, n, a, b);
    regularized
}

/// Subtracts `P P^T` from the lower triangle of the trailing block (rows
/// and columns `b..n`) of the column-major `n x n` matrix `data`, where `P`
/// is the block of rows `b..n` and columns `a..b`. Trailing columns are
/// updated in pairs, by four panel columns at a time (then two, one), so
/// that each panel number loaded serves both columns of the pair.
#[inline(always)]
fn subtract_panel_outer_product(data: &mut [f64], n: usize, a: usize, b: usize) {
    let mut j = b;
    while j < n {
        let (head, tail) = data.split_at_mut(j * n);
        let mut p = a;
        if j + 1 < n {
            let (first, rest) = tail.split_at_mut(n);
            let second = &mut rest[..n];
            while p + 4 <= b {
                subtract_from_pair::<4>(first, second, head, n, j, p);
                p += 4;
            }
            if p + 2 <= b {
                subtract_from_pair::<2>(first, second, head, n, j, p);
                p += 2;
            }
            if p < b {
                subtract_from_pair::<1>(first, second, head, n, j, p);
            }
        } else {
            for p in a..b {
                let c = &head[p * n + j..(p + 1) * n];
                let l = c[0];
                for (t, x) in tail[j..n].iter_mut().zip(c) {
                    *t -= l * x;
                }
            }
        }
        j += 2;
    }
}

/// Subtracts the outer products of the `W` panel columns `p..p + W` (in
/// `head`, the columns before `j` of the column-major `n`-row matrix) from
/// the lower triangles of columns `j` (`first`) and `j + 1` (`second`):
/// `first[i] -= sum_k P[j, k] P[i, k]` for rows `i >= j`, and likewise
/// with row `j + 1` for `second`.
#[inline(always)]
fn subtract_from_pair<const W: usize>(
    first: &mut [f64],
    second: &mut [f64],
    head: &[f64],
    n: usize,
    j: usize,
    p: usize,
) {
    let c: [&[f64]; W] = std::array::from_fn(|k| &head[(p + k) * n + j..(p + k + 1) * n]);
    let l0: [f64; W] = std::array::from_fn(|k| c[k][0]);
    let l1: [f64; W] = std::array::from_fn(|k| c[k][1]);
    first[j] -= (0..W).map(|k| l0[k] * c[k][0]).sum::<f64>();
    let below: [&[f64]; W] = std::array::from_fn(|k| &c[k][1..]);
    let rows = n - j - 1;
    for (i, (t0, t1)) in first[j + 1..]
        .iter_mut()
        .zip(&mut second[j + 1..])
        .enumerate()
        .take(rows)
    {
        let x: [f64; W] = std::array::from_fn(|k| below[k][i]);
        *t0 -= (0..W).map(|k| l0[k] * x[k]).sum::<f64>();
        *t1 -= (0..W).map(|k| l1[k] * x[k]).sum::<f64>();
    }
}

/// Solves `L^T x = b` in place for the lower-triangular `l` (top-left
/// `n x n` block of `l`, `n = b.len()`).
pub(crate) fn solve_upper_transposed(l: &DMatrix<f64>, b: &mut [f64]) {
    let n = b.len();
    let rows = l.nrows();
    let data = l.as_slice();
    for i in (0..n).rev() {
        let col = &data[i * rows..i * rows + n];
        let s = dot(&col[i + 1..], &b[i + 1..]);
        b[i] = (b[i] - s) / col[i];
    }
}

/// `sum a_i b_i` over the common length, with four partial sums (the
/// order of the additions differs from a left-to-right sum).
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut s = [0.0; 4];
    let mut chunks_a = a.chunks_exact(4);
    let mut chunks_b = b.chunks_exact(4);
    for (x, y) in (&mut chunks_a).zip(&mut chunks_b) {
        for k in 0..4 {
            s[k] += x[k] * y[k];
        }
    }
    let tail: f64 = chunks_a
        .remainder()
        .iter()
        .zip(chunks_b.remainder())
        .map(|(x, y)| x * y)
        .sum();
    (s[0] + s[2]) + (s[1] + s[3]) + tail
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The symmetric matrix of the lower triangle of the trailing block of `m`
    /// from row and column `f`.
    fn trailing_symmetric(m: &DMatrix<f64>, f: usize) -> DMatrix<f64> {
        let s = m.nrows() - f;
        DMatrix::from_fn(s, s, |i, j| {
            if i >= j {
                m[(f + i, f + j)]
            } else {
                m[(f + j, f + i)]
            }
        })
    }

    #[test]
    fn dot_sums_every_product() {
        for n in 0..11 {
            let a: Vec<f64> = (0..n).map(|i| i as f64 + 0.5).collect();
            let b: Vec<f64> = (0..n).map(|i| 2.0 - i as f64).collect();
            let expected: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
            assert!((dot(&a, &b) - expected).abs() < 1e-12);
        }
        assert_eq!(dot(&[1.0, 2.0, 3.0], &[1.0]), 1.0);
    }

    fn spd(n: usize) -> DMatrix<f64> {
        let a = DMatrix::from_fn(n + 2, n, |i, j| {
            ((i * 7 + j * 3) % 5) as f64 - 1.7 + if i == j { 3.0 } else { 0.0 }
        });
        a.tr_mul(&a)
    }

    #[test]
    fn partial_cholesky_gives_the_conditional_and_the_schur_complement() {
        let h = spd(6);
        let eta = DVector::from_fn(6, |i, _| i as f64 - 2.5);
        let (mut m, mut e) = (h.clone(), eta.clone());
        let f = 2;
        assert!(partial_cholesky(&mut m, &mut e, f).is_empty());
        let hff = h.view((0, 0), (f, f));
        let hfs = h.view((0, f), (f, 4));
        let hss = h.view((f, f), (4, 4));
        let schur = hss - hfs.transpose() * hff.clone_owned().try_inverse().expect("spd") * hfs;
        assert!((trailing_symmetric(&m, f) - schur).norm() < 1e-9);
        let l = m.view((0, 0), (f, f)).lower_triangle();
        assert!((&l * l.transpose() - hff).norm() < 1e-9);
        let mut x = e.rows(0, f).clone_owned();
        solve_upper_transposed(&m, x.as_mut_slice());
        // With the separator at zero, x_f = H_ff^-1 eta_f.
        let expected = hff.clone_owned().try_inverse().expect("spd") * eta.rows(0, f);
        assert!((x - expected).norm() < 1e-9);
    }

    #[test]
    fn panels_give_the_same_elimination_as_one_dense_inverse() {
        let n = 90;
        let f = 2 * PANEL_WIDTH + 7;
        let h = spd(n);
        let eta = DVector::from_fn(n, |i, _| (i % 7) as f64 - 3.0);
        let (mut m, mut e) = (h.clone(), eta.clone());
        assert!(partial_cholesky(&mut m, &mut e, f).is_empty());
        let s = n - f;
        let hff = h.view((0, 0), (f, f)).clone_owned();
        let hfs = h.view((0, f), (f, s));
        let inverse = hff.clone().try_inverse().expect("spd");
        let schur = h.view((f, f), (s, s)) - hfs.transpose() * &inverse * hfs;
        let scale = h.norm();
        assert!((trailing_symmetric(&m, f) - &schur).norm() < 1e-9 * scale);
        let l = m.view((0, 0), (f, f)).lower_triangle();
        assert!((&l * l.transpose() - &hff).norm() < 1e-9 * scale);
        let reduced = eta.rows(f, s) - hfs.transpose() * &inverse * eta.rows(0, f);
        assert!((e.rows(f, s) - reduced).norm() < 1e-9 * scale);
    }

    #[test]
    fn the_dispatched_elimination_equals_the_portable_one_bit_for_bit() {
        let n = 75;
        let f = PANEL_WIDTH + 11;
        let h = spd(n);
        let eta = DVector::from_fn(n, |i, _| (i % 5) as f64 - 2.0);
        let (mut m, mut e) = (h.clone(), eta.clone());
        let (mut m_portable, mut e_portable) = (h, eta);
        assert_eq!(
            partial_cholesky(&mut m, &mut e, f),
            partial_cholesky_inlined(&mut m_portable, &mut e_portable, f)
        );
        assert_eq!(m, m_portable);
        assert_eq!(e, e_portable);
    }

    #[test]
    fn a_pivot_lost_to_cancellation_gets_information_added_not_replaced() {
        // Nearly rank one: the second pivot is about 1e-3 of a diagonal of 1e12.
        let mut m = DMatrix::from_row_slice(2, 2, &[1e12, 1e12, 1e12, 1e12 + 1e-3]);
        let mut e = DVector::zeros(2);
        assert_eq!(partial_cholesky(&mut m, &mut e, 2), vec![1]);
        assert!(m[(1, 1)] >= REGULARIZING_INFORMATION.sqrt());
        assert!(m[(1, 1)] < 1.01 * REGULARIZING_INFORMATION.sqrt());
    }

    #[test]
    fn zero_pivots_are_regularised_and_reported() {
        let mut m = DMatrix::zeros(3, 3);
        m[(1, 1)] = 4.0;
        let mut e = DVector::zeros(3);
        let reg = partial_cholesky(&mut m, &mut e, 3);
        assert_eq!(reg, vec![0, 2]);
        assert!(m.iter().all(|v| v.is_finite()));
        assert_eq!(m[(1, 1)], 2.0);
    }
}
