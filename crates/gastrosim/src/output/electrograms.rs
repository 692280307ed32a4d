//! What an electrode array recorded, measured as high-resolution serosal mapping measures
//! it (`docs/slow-waves.md`, "Synthetic recordings"): the activation time of each cycle at
//! each electrode (the steepest downstroke of the electrogram), its amplitude (peak to peak
//! around that time), and the speed and direction of each wave over the array (a plane
//! fitted to the activation times of one cycle).

use serde::{Deserialize, Serialize};

/// Half-width of the window around a downstroke (s): the steepest slope within it is the
/// activation, the extremes within it give the amplitude. A slow-wave deflection lasts
/// about 1–2 s, the cycle about 20 s.
pub const WINDOW_S: f64 = 2.0;
/// A downstroke counts when its slope is at least this fraction of the trace's steepest.
pub const SLOPE_FRACTION: f64 = 0.5;

/// The summary of one array (`summary.json → electro.electrodes.<name>`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArraySummary {
    /// Rows × columns.
    pub electrodes: [usize; 2],
    /// Centre-to-centre spacing (mm).
    pub spacing_mm: f64,
    /// The time from which cycles are measured (s): the second half of the recording.
    pub from_s: f64,
    /// Cycles fitted (waves that crossed the array in the measured half).
    pub cycles: usize,
    /// Peak-to-peak amplitude (mV): 10/50/90 % quantiles over the electrodes of each
    /// electrode's median over its cycles.
    pub amplitude_mv: Option<[f64; 3]>,
    /// Median interval between activations (s).
    pub period_s: Option<f64>,
    /// Median speed of the fitted planes (mm/s).
    pub speed_mm_per_s: Option<f64>,
    /// Median direction of propagation (deg): 0 = along the stomach towards the pylorus (down
    /// the rows), 90 = around it towards larger angles (along the columns).
    pub direction_deg: Option<f64>,
    /// The latest cycle's activation time at each electrode (s, row-major; NaN: none).
    pub latest_activation_s: Vec<f64>,
}

/// The dominant period of a trace (s): the lag of the largest autocorrelation after its
/// first zero crossing, over lags up to [`MAX_PERIOD_S`] (the trace sampled uniformly);
/// `None` when it has none.
pub fn dominant_period(t: &[f64], v: &[f64]) -> Option<f64> {
    let n = t.len();
    if n < 8 {
        return None;
    }
    let dt = (t[n - 1] - t[0]) / (n - 1) as f64;
    let mean = v.iter().sum::<f64>() / n as f64;
    let x: Vec<f64> = v.iter().map(|a| a - mean).collect();
    let r0: f64 = x.iter().map(|a| a * a).sum();
    if r0 == 0.0 || dt <= 0.0 {
        return None;
    }
    let max_lag = ((MAX_PERIOD_S / dt) as usize).min(n / 2);
    let r = |l: usize| {
        x[..n - l]
            .iter()
            .zip(&x[l..])
            .map(|(a, b)| a * b)
            .sum::<f64>()
            / r0
    };
    // The highest correlation after the first zero crossing (the sum over the overlap,
    // which shrinks with the lag, prefers the period to its multiples).
    let first = (1..=max_lag).find(|&l| r(l) < 0.0)?;
    let (l, c) = (first..=max_lag)
        .map(|l| (l, r(l)))
        .max_by(|a, b| a.1.total_cmp(&b.1))?;
    (c > 0.0).then_some(l as f64 * dt)
}

/// The longest period [`dominant_period`] looks for (s).
pub const MAX_PERIOD_S: f64 = 120.0;

/// The activation times (s) of one trace: the steepest downstrokes, at least
/// [`SLOPE_FRACTION`] of the steepest one, each the steepest within ± 0.35 of the trace's
/// dominant period (at least ± [`WINDOW_S`]), so that a cycle has one.
pub fn activations(t: &[f64], v: &[f64]) -> Vec<f64> {
    if t.len() < 3 {
        return Vec::new();
    }
    let window = dominant_period(t, v).map_or(WINDOW_S, |p| (0.35 * p).max(WINDOW_S));
    let slope: Vec<f64> = (1..t.len() - 1)
        .map(|k| (v[k + 1] - v[k - 1]) / (t[k + 1] - t[k - 1]))
        .collect();
    let steepest = slope.iter().copied().fold(0.0, f64::min);
    if steepest >= 0.0 {
        return Vec::new();
    }
    let mut out: Vec<f64> = Vec::new();
    for k in 0..slope.len() {
        let tk = t[k + 1];
        if slope[k] > SLOPE_FRACTION * steepest {
            continue;
        }
        let lo = t.partition_point(|&s| s < tk - window).max(1) - 1;
        let hi = t.partition_point(|&s| s <= tk + window).min(slope.len());
        let is_min =
            (lo..hi).all(|m| m == k || slope[m] > slope[k] || (slope[m] == slope[k] && m > k));
        if is_min {
            // The sub-sample time of the minimum slope: a parabola through three slopes.
            let tm = if k > 0 && k + 1 < slope.len() {
                let (a, b, c) = (slope[k - 1], slope[k], slope[k + 1]);
                let den = a - 2.0 * b + c;
                let off = if den > 0.0 { 0.5 * (a - c) / den } else { 0.0 };
                tk + off.clamp(-0.5, 0.5) * (t[k + 2] - t[k]) * 0.5
            } else {
                tk
            };
            out.push(tm);
        }
    }
    out
}

/// Peak-to-peak amplitude of `v` within ± [`WINDOW_S`] of `at`.
pub fn amplitude(t: &[f64], v: &[f64], at: f64) -> f64 {
    let lo = t.partition_point(|&s| s < at - WINDOW_S);
    let hi = t.partition_point(|&s| s <= at + WINDOW_S);
    let w = &v[lo..hi];
    let max = w.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let min = w.iter().copied().fold(f64::INFINITY, f64::min);
    max - min
}

/// The median of `v` (NaN-free), if any.
pub fn median(v: &mut [f64]) -> Option<f64> {
    quantile(v, 0.5)
}

/// The `q` quantile of `v` (NaN-free; linear between order statistics), if any.
pub fn quantile(v: &mut [f64], q: f64) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let x = q * (v.len() - 1) as f64;
    let (i, f) = (x.floor() as usize, x - x.floor());
    Some(if i + 1 < v.len() {
        v[i] * (1.0 - f) + v[i + 1] * f
    } else {
        v[i]
    })
}

/// The plane `t = t0 + g_r·y_r + g_c·y_c` through activation times at positions `(y_r, y_c)`
/// (cm along the rows and columns), by least squares: the slowness `(g_r, g_c)` (s/cm), if
/// at least three points span both directions.
pub fn fit_plane(points: &[(f64, f64, f64)]) -> Option<(f64, f64)> {
    if points.len() < 3 {
        return None;
    }
    let n = points.len() as f64;
    let (mr, mc, mt) = points.iter().fold((0.0, 0.0, 0.0), |a, p| {
        (a.0 + p.0 / n, a.1 + p.1 / n, a.2 + p.2 / n)
    });
    let (mut srr, mut scc, mut src, mut srt, mut sct) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for &(r, c, t) in points {
        let (r, c, t) = (r - mr, c - mc, t - mt);
        srr += r * r;
        scc += c * c;
        src += r * c;
        srt += r * t;
        sct += c * t;
    }
    let det = srr * scc - src * src;
    if det <= 1e-12 * (srr * scc).max(f64::MIN_POSITIVE) {
        return None;
    }
    Some(((scc * srt - src * sct) / det, (srr * sct - src * srt) / det))
}

/// Measure an array's recording: `t` (s), `traces[e]` the electrogram of electrode `e`
/// (mV, row-major over `rows × columns`), `spacing` (cm).
pub fn summarize(
    t: &[f64],
    traces: &[Vec<f64>],
    rows: usize,
    columns: usize,
    spacing: f64,
) -> ArraySummary {
    let from = t.last().map_or(0.0, |&e| 0.5 * (t[0] + e));
    let acts: Vec<Vec<f64>> = traces.iter().map(|v| activations(t, v)).collect();
    let mut amps: Vec<f64> = traces
        .iter()
        .zip(&acts)
        .filter_map(|(v, a)| {
            let mut per: Vec<f64> = a
                .iter()
                .filter(|&&x| x >= from)
                .map(|&x| amplitude(t, v, x))
                .collect();
            median(&mut per)
        })
        .collect();
    let amplitude_mv = match (
        quantile(&mut amps.clone(), 0.1),
        quantile(&mut amps.clone(), 0.5),
        quantile(&mut amps, 0.9),
    ) {
        (Some(a), Some(b), Some(c)) => Some([a, b, c]),
        _ => None,
    };
    let mut intervals: Vec<f64> = acts
        .iter()
        .flat_map(|a| {
            a.windows(2)
                .filter(|w| w[0] >= from)
                .map(|w| w[1] - w[0])
                .collect::<Vec<_>>()
        })
        .collect();
    let period_s = median(&mut intervals);
    // Cycles: the activations of the electrode nearest the centre; each electrode's
    // activation nearest to one, within half a period, belongs to its wave.
    let centre = (rows / 2) * columns + columns / 2;
    let half = 0.5 * period_s.unwrap_or(f64::INFINITY);
    let (mut speeds, mut dirs) = (Vec::new(), Vec::new());
    let mut latest = vec![f64::NAN; traces.len()];
    for &tc in acts[centre].iter().filter(|&&x| x >= from) {
        let mut pts = Vec::new();
        let mut wave = vec![f64::NAN; traces.len()];
        for (e, a) in acts.iter().enumerate() {
            if let Some(&x) = a
                .iter()
                .filter(|&&x| (x - tc).abs() < half)
                .min_by(|p, q| (*p - tc).abs().total_cmp(&(*q - tc).abs()))
            {
                pts.push((
                    (e / columns) as f64 * spacing,
                    (e % columns) as f64 * spacing,
                    x,
                ));
                wave[e] = x;
            }
        }
        if pts.len() * 2 < traces.len() {
            continue;
        }
        if let Some((gr, gc)) = fit_plane(&pts) {
            let g = gr.hypot(gc);
            if g > 0.0 {
                speeds.push(10.0 / g);
                dirs.push(gc.atan2(gr).to_degrees());
            }
        }
        latest = wave;
    }
    let cycles = speeds.len();
    ArraySummary {
        electrodes: [rows, columns],
        spacing_mm: 10.0 * spacing,
        from_s: from,
        cycles,
        amplitude_mv,
        period_s,
        speed_mm_per_s: median(&mut speeds),
        direction_deg: circular_median(&dirs),
        latest_activation_s: latest,
    }
}

/// The median of angles (deg) about their circular mean, in (−180, 180].
fn circular_median(a: &[f64]) -> Option<f64> {
    if a.is_empty() {
        return None;
    }
    let (s, c) = a.iter().fold((0.0, 0.0), |(s, c), x| {
        (s + x.to_radians().sin(), c + x.to_radians().cos())
    });
    let mean = s.atan2(c).to_degrees();
    let mut d: Vec<f64> = a
        .iter()
        .map(|x| (x - mean + 540.0).rem_euclid(360.0) - 180.0)
        .collect();
    median(&mut d).map(|m| (mean + m + 540.0).rem_euclid(360.0) - 180.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A synthetic plane wave over a 4 × 6 array: each electrode sees the same biphasic
    /// deflection (a derivative of a Gaussian, amplitude known) every 20 s, delayed by the
    /// plane's slowness; the summary gives the amplitude, the period, the speed and the
    /// direction back.
    #[test]
    fn a_plane_wave_over_an_array_is_measured_back() {
        let (rows, columns, spacing) = (4usize, 6usize, 0.4);
        let (speed, dir) = (0.5_f64, 30.0_f64); // cm/s, deg
        let (gr, gc) = (
            dir.to_radians().cos() / speed,
            dir.to_radians().sin() / speed,
        );
        let dt = 0.05;
        let t: Vec<f64> = (0..(200.0 / dt) as usize).map(|k| k as f64 * dt).collect();
        let w = 0.5;
        // v = −A·(s/w)·exp(½ − s²/(2w²)): peak-to-peak 2A, steepest downstroke at s = 0.
        let a = 0.3;
        // A second, slower downstroke 9 s later (a repolarisation's tail): not an activation.
        let pulse = |s: f64| {
            -a * (s / w) * (0.5 - s * s / (2.0 * w * w)).exp()
                - 0.2 * a * (1.0 + ((s - 9.0) / 1.5).tanh())
                + 0.2 * a * (1.0 + ((s - 15.0) / 3.0).tanh())
        };
        let traces: Vec<Vec<f64>> = (0..rows * columns)
            .map(|e| {
                let delay =
                    (e / columns) as f64 * spacing * gr + (e % columns) as f64 * spacing * gc;
                t.iter()
                    .map(|&x| {
                        (0..10)
                            .map(|c| pulse(x - 10.0 - 20.0 * c as f64 - delay))
                            .sum()
                    })
                    .collect()
            })
            .collect();
        let p = dominant_period(&t, &traces[0]);
        assert!(p.is_some_and(|p| (p - 20.0).abs() < 0.1), "{p:?}");
        let s = summarize(&t, &traces, rows, columns, spacing);
        let amp = s.amplitude_mv.unwrap();
        // (sampled every 0.05 s, and with the slow steps beside it: within 1 %)
        assert!((amp[1] - 2.0 * a).abs() < 0.01 * 2.0 * a, "{amp:?}");
        assert!(
            (s.period_s.unwrap() - 20.0).abs() < 1e-3,
            "{:?}",
            s.period_s
        );
        assert!(
            (s.speed_mm_per_s.unwrap() - 5.0).abs() < 0.05,
            "{:?}",
            s.speed_mm_per_s
        );
        assert!(
            (s.direction_deg.unwrap() - dir).abs() < 0.5,
            "{:?}",
            s.direction_deg
        );
        assert!(s.cycles >= 4, "{}", s.cycles);
        assert!(s.latest_activation_s.iter().all(|x| x.is_finite()));
        // A flat recording has no activations and says so.
        let flat = vec![vec![0.0; t.len()]; rows * columns];
        let s = summarize(&t, &flat, rows, columns, spacing);
        assert_eq!(
            (s.cycles, s.amplitude_mv, s.speed_mm_per_s),
            (0, None, None)
        );
    }
}
