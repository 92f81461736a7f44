//! Chi-square and normal distribution functions: consistency bounds and
//! association gates.
//!
//! `chi2_cdf(x, k) = P(k/2, x/2)`, the regularized lower incomplete gamma
//! function, evaluated by its power series for `x < a + 1` and by the
//! continued fraction of the upper function otherwise (modified Lentz);
//! `ln Gamma` by the Lanczos approximation (g = 7, 9 terms). Quantiles invert
//! the CDF by safeguarded Newton iteration (bisection whenever a step leaves
//! the bracket), started from the Wilson-Hilferty approximation
//! `k (1 - 2/(9k) + z_p sqrt(2/(9k)))^3`. The result matches the CDF to a
//! relative `1e-12` in `p`; against printed tables (which give 3 to 5
//! significant digits) it agrees to every printed digit. Wilson-Hilferty
//! alone is within about 1% for `k >= 3` in the central 95%, which is why it
//! serves only as the start.

/// An argument outside the domain of a distribution function.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum QuantileError {
    /// A probability not in the open interval (0, 1).
    #[error("probability must lie in (0, 1)")]
    Probability,
    /// Degrees of freedom not positive and finite.
    #[error("degrees of freedom must be positive and finite")]
    DegreesOfFreedom,
    /// A NaN argument.
    #[error("non-finite chi-square argument")]
    NotANumber,
}

const LANCZOS_G: f64 = 7.0;
const LANCZOS: [f64; 9] = [
    0.999_999_999_999_809_9,
    676.520_368_121_885_1,
    -1_259.139_216_722_402_8,
    771.323_428_777_653_1,
    -176.615_029_162_140_6,
    12.507_343_278_686_905,
    -0.138_571_095_265_720_12,
    9.984_369_578_019_572e-6,
    1.505_632_735_149_311_6e-7,
];

/// `ln Gamma(x)` for `x > 0` (Lanczos; relative error about 1e-15).
fn ln_gamma(x: f64) -> f64 {
    if x < 0.5 {
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let t = x + LANCZOS_G + 0.5;
    let series = LANCZOS[1..]
        .iter()
        .enumerate()
        .fold(LANCZOS[0], |acc, (k, c)| acc + c / (x + k as f64 + 1.0));
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + series.ln()
}

/// Regularized lower incomplete gamma `P(a, x)` for `a > 0`, `x >= 0`.
fn regularized_lower_gamma(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    let log_prefactor = a * x.ln() - x - ln_gamma(a);
    if x < a + 1.0 {
        let mut term = 1.0 / a;
        let mut sum = term;
        let mut n = a;
        for _ in 0..10_000 {
            n += 1.0;
            term *= x / n;
            sum += term;
            if term.abs() < sum.abs() * 1e-17 {
                break;
            }
        }
        (sum * log_prefactor.exp()).clamp(0.0, 1.0)
    } else {
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..10_000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            d = if d.abs() < tiny { tiny } else { d };
            c = b + an / c;
            c = if c.abs() < tiny { tiny } else { c };
            d = 1.0 / d;
            let delta = d * c;
            h *= delta;
            if (delta - 1.0).abs() < 1e-16 {
                break;
            }
        }
        (1.0 - h * log_prefactor.exp()).clamp(0.0, 1.0)
    }
}

fn check_probability(p: f64) -> Result<(), QuantileError> {
    if p > 0.0 && p < 1.0 {
        Ok(())
    } else {
        Err(QuantileError::Probability)
    }
}

fn check_dof(dof: f64) -> Result<(), QuantileError> {
    if dof > 0.0 && dof.is_finite() {
        Ok(())
    } else {
        Err(QuantileError::DegreesOfFreedom)
    }
}

/// `Pr(X <= x)` for `X ~ chi^2(dof)`: `P(dof/2, x/2)`; 0 for `x <= 0`.
pub fn chi2_cdf(x: f64, dof: f64) -> Result<f64, QuantileError> {
    check_dof(dof)?;
    if x.is_nan() {
        return Err(QuantileError::NotANumber);
    }
    Ok(regularized_lower_gamma(0.5 * dof, 0.5 * x))
}

/// Density of `chi^2(dof)` at `x > 0`.
fn chi2_pdf(x: f64, dof: f64) -> f64 {
    let a = 0.5 * dof;
    ((a - 1.0) * x.ln() - 0.5 * x - a * std::f64::consts::LN_2 - ln_gamma(a)).exp()
}

/// The `p`-quantile of `chi^2(dof)`: `x` with `chi2_cdf(x, dof) = p`.
///
/// Errors: `p` outside (0, 1) or `dof` not positive and finite.
pub fn chi2_quantile(p: f64, dof: f64) -> Result<f64, QuantileError> {
    check_probability(p)?;
    check_dof(dof)?;
    let z = normal_quantile(p)?;
    let h = 2.0 / (9.0 * dof);
    let wilson_hilferty = dof * (1.0 - h + z * h.sqrt()).powi(3);
    let (mut lo, mut hi) = (0.0, f64::INFINITY);
    let mut x = if wilson_hilferty > 0.0 {
        wilson_hilferty
    } else {
        0.5 * dof.min(1.0)
    };
    for _ in 0..200 {
        let f = regularized_lower_gamma(0.5 * dof, 0.5 * x) - p;
        if f.abs() <= 1e-12 * p.min(1.0 - p) {
            break;
        }
        if f < 0.0 {
            lo = x;
        } else {
            hi = x;
        }
        let newton = x - f / chi2_pdf(x, dof);
        x = if newton > lo && newton < hi && newton.is_finite() {
            newton
        } else if hi.is_finite() {
            0.5 * (lo + hi)
        } else {
            2.0 * x
        };
    }
    Ok(x)
}

/// Standard normal CDF `Phi(x) = (1 + sign(x) P(1/2, x^2/2)) / 2`.
fn normal_cdf(x: f64) -> f64 {
    let half = 0.5 * regularized_lower_gamma(0.5, 0.5 * x * x);
    if x >= 0.0 { 0.5 + half } else { 0.5 - half }
}

/// The `p`-quantile of the standard normal distribution.
///
/// Acklam's rational approximation (relative error below 1.2e-9), polished
/// by two Newton steps on the normal CDF to near machine precision in the
/// central range. Errors: `p` outside (0, 1).
pub fn normal_quantile(p: f64) -> Result<f64, QuantileError> {
    check_probability(p)?;
    const A: [f64; 6] = [
        -3.969_683_028_665_376e1,
        2.209_460_984_245_205e2,
        -2.759_285_104_469_687e2,
        1.383_577_518_672_69e2,
        -3.066_479_806_614_716e1,
        2.506_628_277_459_239,
    ];
    const B: [f64; 5] = [
        -5.447_609_879_822_406e1,
        1.615_858_368_580_409e2,
        -1.556_989_798_598_866e2,
        6.680_131_188_771_972e1,
        -1.328_068_155_288_572e1,
    ];
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const D: [f64; 4] = [
        7.784_695_709_041_462e-3,
        3.224_671_290_700_398e-1,
        2.445_134_137_142_996,
        3.754_408_661_907_416,
    ];
    let poly = |c: &[f64], x: f64| c.iter().fold(0.0, |acc, k| acc * x + k);
    let tail = |q: f64| {
        let r = (-2.0 * q.ln()).sqrt();
        poly(&C, r) / (poly(&D, r) * r + 1.0)
    };
    let low = 0.024_25;
    let mut x = if p < low {
        tail(p)
    } else if p > 1.0 - low {
        -tail(1.0 - p)
    } else {
        let q = p - 0.5;
        let r = q * q;
        poly(&A, r) * q / (poly(&B, r) * r + 1.0)
    };
    for _ in 0..2 {
        let density = (-0.5 * x * x).exp() / (2.0 * std::f64::consts::PI).sqrt();
        if density > 1e-300 {
            x -= (normal_cdf(x) - p) / density;
        }
    }
    Ok(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ln_gamma_of_integers_and_halves() {
        assert!((ln_gamma(5.0) - 24f64.ln()).abs() < 1e-13);
        assert!((ln_gamma(0.5) - std::f64::consts::PI.sqrt().ln()).abs() < 1e-13);
        assert!((ln_gamma(10.5) - 1_133_278.388_948_785_4f64.ln()).abs() < 1e-12);
    }

    #[test]
    fn cdf_of_two_dof_is_exponential() {
        for x in [0.1f64, 1.0, 3.0, 9.0, 40.0] {
            let exact = 1.0 - (-0.5 * x).exp();
            assert!(
                (chi2_cdf(x, 2.0).expect("valid") - exact).abs() < 1e-14,
                "{x}"
            );
        }
    }

    #[test]
    fn normal_quantiles_match_tables() {
        let cases = [
            (0.975, 1.959_963_985),
            (0.5, 0.0),
            (0.05, -1.644_853_627),
            (1e-6, -4.753_424_309),
        ];
        for (p, z) in cases {
            assert!((normal_quantile(p).expect("valid") - z).abs() < 1e-8, "{p}");
        }
        assert!(normal_quantile(1.0).is_err());
    }

    #[test]
    fn chi2_quantiles_match_tables() {
        let table = [
            (0.95, 1.0, 3.841),
            (0.99, 2.0, 9.210),
            (0.025, 3.0, 0.2158),
            (0.975, 3.0, 9.348),
            (0.05, 10.0, 3.940),
            (0.95, 10.0, 18.307),
            (0.025, 30.0, 16.791),
            (0.975, 30.0, 46.979),
            (0.025, 60.0, 40.482),
            (0.975, 60.0, 83.298),
            (0.025, 100.0, 74.222),
            (0.975, 100.0, 129.561),
        ];
        for (p, dof, x) in table {
            let q = chi2_quantile(p, dof).expect("valid");
            assert!(
                (q - x).abs() < 6e-4 * x.max(1.0),
                "p {p} dof {dof}: {q} vs {x}"
            );
            let back = chi2_cdf(q, dof).expect("valid");
            assert!((back - p).abs() < 1e-11, "round trip {p} {dof}");
        }
        for p in [0.9f64, 0.99, 0.999, 1.0 - 1e-9] {
            let exact = -2.0 * (-p).ln_1p();
            let q = chi2_quantile(p, 2.0).expect("valid");
            assert!((q - exact).abs() < 1e-7 * exact, "p {p}: {q} vs {exact}");
        }
        assert!(chi2_quantile(0.5, 0.0).is_err());
        assert!(chi2_quantile(0.0, 3.0).is_err());
    }
}
