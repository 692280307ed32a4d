//! First-order and total Sobol indices from the outputs of a Saltelli design
//! ([`super::design::saltelli`]), with bootstrap confidence intervals.
//!
//! With `f_A`, `f_B` and `f_AB_i` the outputs at the rows A_j, B_j and AB_ij of the `n` base
//! rows, less the mean of all `n (k + 2)` outputs, and `V` the variance of the `2n` outputs of
//! A and B together:
//!
//! - first order (Saltelli et al. 2010, their eq. (b) of table 2):
//!   `S_i = (1/n) Σ_j f_B(j) (f_AB_i(j) − f_A(j)) / V`;
//! - total (Jansen 1999): `S_Ti = (1/2n) Σ_j (f_A(j) − f_AB_i(j))² / V`.
//!
//! These are SALib's `sobol.analyze` estimators. The 95 % intervals are the 2.5 and 97.5 %
//! quantiles of the indices over `resamples` bootstrap resamples of the base rows (with
//! replacement; SplitMix64 from the seed, so they are reproducible). Written by hand: no
//! well-kept Rust crate computes Sobol indices.

use crate::rng::SplitMix64;
use serde::Serialize;

/// The indices of one parameter for one output.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Indices {
    /// First-order index `S_i`.
    pub first: f64,
    /// Its 95 % bootstrap interval.
    pub first_ci: [f64; 2],
    /// Total index `S_Ti`.
    pub total: f64,
    /// Its 95 % bootstrap interval.
    pub total_ci: [f64; 2],
}

/// The estimators on the base rows `rows` (indices into the `n` base rows) of `y`, the
/// outputs in design order (`n (k + 2)` values, base row by base row: A, AB_1 … AB_k, B).
fn estimate(y: &[f64], k: usize, rows: &[usize]) -> Vec<(f64, f64)> {
    let at = |j: usize, c: usize| y[j * (k + 2) + c];
    let m = rows.len() as f64;
    let mean = rows.iter().map(|&j| at(j, 0) + at(j, k + 1)).sum::<f64>() / (2.0 * m);
    let var = rows
        .iter()
        .map(|&j| (at(j, 0) - mean).powi(2) + (at(j, k + 1) - mean).powi(2))
        .sum::<f64>()
        / (2.0 * m);
    (0..k)
        .map(|i| {
            let (mut s1, mut st) = (0.0, 0.0);
            for &j in rows {
                let (a, b, ab) = (at(j, 0), at(j, k + 1), at(j, 1 + i));
                s1 += b * (ab - a);
                st += (a - ab).powi(2);
            }
            (s1 / m / var, st / (2.0 * m) / var)
        })
        .collect()
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    let x = q * (sorted.len() - 1) as f64;
    let (lo, hi) = (x.floor() as usize, x.ceil() as usize);
    sorted[lo] + (x - lo as f64) * (sorted[hi] - sorted[lo])
}

/// Sobol indices of the `k` parameters from the outputs `y` of a Saltelli design (design
/// order). `None` when the outputs do not vary (V = 0) or are not finite.
pub fn sobol_indices(y: &[f64], k: usize, resamples: usize, seed: u64) -> Option<Vec<Indices>> {
    if k == 0 || y.is_empty() || !y.len().is_multiple_of(k + 2) || y.iter().any(|v| !v.is_finite())
    {
        return None;
    }
    let n = y.len() / (k + 2);
    // Centred on the mean of every output (as SALib does): the first-order estimator is not
    // invariant to a shift of f, and without this an output with a large mean (a volume of
    // 1 200 mL varying by 10 %) gets indices that are mostly noise.
    let mean = y.iter().sum::<f64>() / y.len() as f64;
    let centred: Vec<f64> = y.iter().map(|v| v - mean).collect();
    let y = &centred[..];
    let all: Vec<usize> = (0..n).collect();
    let point = estimate(y, k, &all);
    if point.iter().any(|(a, b)| !(a.is_finite() && b.is_finite())) {
        return None;
    }
    let mut rng = SplitMix64(seed);
    let mut boot: Vec<Vec<(f64, f64)>> = Vec::with_capacity(resamples);
    let mut rows = vec![0; n];
    for _ in 0..resamples {
        for r in rows.iter_mut() {
            *r = rng.below(n);
        }
        boot.push(estimate(y, k, &rows));
    }
    let ci = |i: usize, total: bool| {
        let mut v: Vec<f64> = boot
            .iter()
            .map(|b| if total { b[i].1 } else { b[i].0 })
            .filter(|x| x.is_finite())
            .collect();
        if v.is_empty() {
            return [f64::NAN, f64::NAN];
        }
        v.sort_by(f64::total_cmp);
        [quantile(&v, 0.025), quantile(&v, 0.975)]
    };
    Some(
        point
            .iter()
            .enumerate()
            .map(|(i, &(first, total))| Indices {
                first,
                first_ci: ci(i, false),
                total,
                total_ci: ci(i, true),
            })
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::super::design::{saltelli, Range, Scale};
    use super::*;
    use std::f64::consts::PI;

    /// The Ishigami function (Ishigami & Homma 1990), a = 7, b = 0.1, on [−π, π]³, and its
    /// exact first-order and total indices (Saltelli et al. 2008, §4.10).
    fn ishigami(x: &[f64]) -> f64 {
        x[0].sin() + 7.0 * x[1].sin().powi(2) + 0.1 * x[2].powi(4) * x[0].sin()
    }

    fn exact() -> ([f64; 3], [f64; 3]) {
        let (a, b) = (7.0, 0.1);
        let v1 = 0.5 * (1.0 + b * PI.powi(4) / 5.0).powi(2);
        let v2 = a * a / 8.0;
        let v13 = b * b * PI.powi(8) * (1.0 / 18.0 - 1.0 / 50.0);
        let v = v1 + v2 + v13;
        ([v1 / v, v2 / v, 0.0], [(v1 + v13) / v, v2 / v, v13 / v])
    }

    #[test]
    fn the_ishigami_indices_converge_to_the_exact_ones() {
        let r = Range {
            min: -PI,
            max: PI,
            scale: Scale::Linear,
        };
        let (s1, st) = exact();
        let mut errors = Vec::new();
        for m in [8, 10, 12, 14] {
            let n = 1 << m;
            let y: Vec<f64> = saltelli(n, 3)
                .iter()
                .map(|u| ishigami(&u.iter().map(|&u| r.at(u)).collect::<Vec<_>>()))
                .collect();
            let ind = sobol_indices(&y, 3, 100, 1).unwrap();
            let err = (0..3)
                .map(|i| {
                    (ind[i].first - s1[i])
                        .abs()
                        .max((ind[i].total - st[i]).abs())
                })
                .fold(0.0, f64::max);
            println!("n = {n}: largest index error {err:.2e}");
            // The intervals hold the exact values at the largest n.
            if m == 14 {
                for i in 0..3 {
                    let (f, t) = (ind[i].first_ci, ind[i].total_ci);
                    assert!(f[0] <= s1[i] && s1[i] <= f[1], "S{} {f:?} {}", i + 1, s1[i]);
                    assert!(
                        t[0] <= st[i] && st[i] <= t[1],
                        "ST{} {t:?} {}",
                        i + 1,
                        st[i]
                    );
                }
            }
            errors.push(err);
        }
        // Measured: 6.8e-2, 1.2e-2, 2.3e-3, 4.7e-4 at n = 2^8 … 2^14, about n^-1.2 (a
        // quasi-Monte Carlo rate; plain Monte Carlo would give n^-1/2).
        assert!(errors[3] < 1e-3, "{errors:?}");
        for w in errors.windows(2) {
            assert!(w[1] < 0.5 * w[0], "{errors:?}");
        }
    }

    #[test]
    fn constant_or_bad_outputs_have_no_indices() {
        assert!(sobol_indices(&[1.0; 20], 3, 10, 1).is_none());
        assert!(sobol_indices(&[1.0; 21], 3, 10, 1).is_none());
        let mut y: Vec<f64> = (0..20).map(f64::from).collect();
        assert!(sobol_indices(&y, 3, 10, 1).is_some());
        y[3] = f64::NAN;
        assert!(sobol_indices(&y, 3, 10, 1).is_none());
    }
}
