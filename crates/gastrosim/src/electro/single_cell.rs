//! Single-cell driver: a pulse-train stimulus, the production stepper run on one cell
//! ([`simulate`]), a high-accuracy reference of the same ODEs ([`reference()`], adaptive
//! Dormand–Prince 5(4)) and the recorded [`Trace`] with a CSV writer.
//!
//! The reference integrator is public (not only test code) so that a `verify` command can
//! compare the production stepper against it; it is not meant for tissue runs.

use super::cell::{CellModel, MAX_CURRENTS, MAX_STATE};
use crate::params::{Checks, ParamErrors};

/// A train of `count` rectangular current pulses (the pacemaker discharge of the paper's
/// §4/§5.2): pulse k (0-based, k < count) is on for
/// `start + k·period ≤ t < start + k·period + duration`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StimulusTrain {
    /// Current density of each pulse (µA/cm², positive depolarises).
    #[serde(rename = "amplitude_uA_per_cm2")]
    pub amplitude: f64,
    /// Duration of each pulse (ms).
    #[serde(rename = "duration_ms")]
    pub duration: f64,
    /// Number of pulses.
    pub count: u32,
    /// Period of the train, onset to onset (ms); must be ≥ `duration` when `count > 1`.
    #[serde(rename = "period_ms")]
    pub period: f64,
    /// Onset of the first pulse (ms).
    #[serde(rename = "start_ms")]
    pub start: f64,
}

impl Default for StimulusTrain {
    /// No stimulus (count 0).
    fn default() -> Self {
        Self {
            amplitude: 0.0,
            duration: 1.0,
            count: 0,
            period: 1.0,
            start: 0.0,
        }
    }
}

impl StimulusTrain {
    /// One pulse of `amplitude` (µA/cm²) for `duration` (ms) at `start` (ms).
    pub fn single(amplitude: f64, duration: f64, start: f64) -> Self {
        Self {
            amplitude,
            duration,
            count: 1,
            period: duration,
            start,
        }
    }

    /// Check the fields: each failure names the field, its value and the allowed range.
    pub fn validate(&self) -> Result<(), ParamErrors> {
        let mut c = Checks::new();
        c.require(
            "amplitude_uA_per_cm2",
            self.amplitude,
            true,
            "must be finite (µA/cm²)",
        )
        .require(
            "duration_ms",
            self.duration,
            self.duration > 0.0,
            "must be > 0 (ms)",
        )
        .require(
            "start_ms",
            self.start,
            self.start >= 0.0,
            "must be ≥ 0 (ms)",
        )
        .require(
            "period_ms",
            self.period,
            self.count <= 1 || self.period >= self.duration,
            &format!("must be ≥ duration_ms = {} (ms)", self.duration),
        );
        c.finish()
    }

    /// The applied current density at time `t` (ms).
    pub fn current(&self, t: f64) -> f64 {
        if self.count == 0 || t < self.start {
            return 0.0;
        }
        let k = if self.count == 1 {
            0.0
        } else {
            ((t - self.start) / self.period).floor()
        };
        if k >= self.count as f64 {
            return 0.0;
        }
        let on = self.start + k * self.period;
        if t >= on && t < on + self.duration {
            self.amplitude
        } else {
            0.0
        }
    }

    /// The mean applied current density over `[t0, t1]` (exact overlap of the interval with
    /// the pulses). The stepper uses it so that the charge delivered per step is exact,
    /// whether or not the pulse edges fall on the time grid.
    pub fn mean_current(&self, t0: f64, t1: f64) -> f64 {
        if t1 <= t0 || self.count == 0 {
            return self.current(t0);
        }
        let period = if self.count == 1 {
            f64::INFINITY
        } else {
            self.period
        };
        let k_lo = if period.is_finite() {
            ((t0 - self.start) / period).floor().max(0.0)
        } else {
            0.0
        };
        let mut overlap = 0.0;
        let mut k = k_lo;
        while k < self.count as f64 {
            let on = self.start + if k == 0.0 { 0.0 } else { k * period };
            if on >= t1 {
                break;
            }
            let off = on + self.duration;
            overlap += (off.min(t1) - on.max(t0)).max(0.0);
            k += 1.0;
        }
        self.amplitude * overlap / (t1 - t0)
    }

    /// The pulse edges (onsets and offsets) in `[0, t_end]`, sorted: the break points of a
    /// reference integration.
    pub fn edges(&self, t_end: f64) -> Vec<f64> {
        let mut e = Vec::new();
        for k in 0..self.count {
            let on = self.start + k as f64 * self.period;
            for t in [on, on + self.duration] {
                if t > 0.0 && t < t_end {
                    e.push(t);
                }
            }
        }
        e.sort_by(f64::total_cmp);
        e.dedup();
        e
    }
}

/// A recorded single-cell run: time and one column per state variable and per current.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Trace {
    /// Sample times (ms).
    pub t: Vec<f64>,
    /// Column names: the state names, then the current names.
    pub names: Vec<String>,
    /// Column units (same order as `names`).
    pub units: Vec<String>,
    /// `columns[j][i]` is column j at time `t[i]`.
    pub columns: Vec<Vec<f64>>,
}

impl Trace {
    /// An empty trace with the state and current columns of `model`.
    pub fn for_model<M: CellModel>(model: &M) -> Self {
        let names: Vec<String> = model
            .state_names()
            .iter()
            .chain(model.current_names())
            .map(|s| s.to_string())
            .collect();
        let units: Vec<String> = model
            .state_units()
            .iter()
            .chain(model.current_units())
            .map(|s| s.to_string())
            .collect();
        let columns = vec![Vec::new(); names.len()];
        Self {
            t: Vec::new(),
            names,
            units,
            columns,
        }
    }

    /// Record the state `y` (and its currents) at time `t` (ms).
    pub fn push<M: CellModel>(&mut self, model: &M, t: f64, y: &[f64; MAX_STATE]) {
        let ns = model.n_state();
        let mut cur = [0.0; MAX_CURRENTS];
        model.eval_currents(y, &mut cur);
        self.t.push(t);
        for (j, col) in self.columns.iter_mut().enumerate() {
            col.push(if j < ns { y[j] } else { cur[j - ns] });
        }
    }

    /// The column called `name`, if any.
    pub fn column(&self, name: &str) -> Option<&[f64]> {
        self.names
            .iter()
            .position(|n| n == name)
            .map(|j| self.columns[j].as_slice())
    }

    /// CSV text: a header `t (ms),phi (mV),…` (`name (unit)`), then one line per sample,
    /// values in Rust's shortest round-trip form.
    pub fn to_csv(&self) -> String {
        let mut s = String::from("t (ms)");
        for (n, u) in self.names.iter().zip(&self.units) {
            s.push_str(&format!(",{n} ({u})"));
        }
        s.push('\n');
        for i in 0..self.t.len() {
            s.push_str(&format!("{}", self.t[i]));
            for col in &self.columns {
                s.push_str(&format!(",{}", col[i]));
            }
            s.push('\n');
        }
        s
    }
}

/// Run `model` from its resting state under `stim` with the production stepper
/// ([`CellModel::step`]) at fixed `dt` (ms) up to `t_end` (ms), recording every
/// `record_every` steps (the first sample is t = 0). Each step uses the stimulus' mean
/// over the step ([`StimulusTrain::mean_current`]).
pub fn simulate<M: CellModel>(
    model: &M,
    stim: &StimulusTrain,
    dt: f64,
    t_end: f64,
    record_every: usize,
) -> Trace {
    simulate_from(model, model.resting_state(), stim, dt, t_end, record_every)
}

/// [`simulate`] from an arbitrary initial state `y0`.
pub fn simulate_from<M: CellModel>(
    model: &M,
    y0: [f64; MAX_STATE],
    stim: &StimulusTrain,
    dt: f64,
    t_end: f64,
    record_every: usize,
) -> Trace {
    assert!(
        dt > 0.0 && t_end >= 0.0,
        "simulate: dt = {dt}, t_end = {t_end}"
    );
    let every = record_every.max(1);
    let n_steps = (t_end / dt).round() as usize;
    let mut trace = Trace::for_model(model);
    let mut y = y0;
    trace.push(model, 0.0, &y);
    for k in 0..n_steps {
        let t = k as f64 * dt;
        model.step(&mut y, dt, stim.mean_current(t, t + dt));
        if (k + 1) % every == 0 {
            trace.push(model, (k + 1) as f64 * dt, &y);
        }
    }
    trace
}

/// The max |φ − φ_ref| (mV) over `[0, t_end]` of the production stepper at each step of
/// `dts` against the reference integration (rtol 1e-11, atol 1e-12), sampled every
/// `sample` ms: the accuracy study of a cell model's step.
pub fn phi_errors<M: CellModel>(
    model: &M,
    stim: &StimulusTrain,
    t_end: f64,
    sample: f64,
    dts: &[f64],
) -> Vec<f64> {
    let (reft, _) = reference(model, stim, t_end, sample, 1e-11, 1e-12);
    let rphi = reft.column("phi").unwrap_or(&[]);
    dts.iter()
        .map(|&dt| {
            let every = (sample / dt).round() as usize;
            let tr = simulate(model, stim, dt, t_end, every);
            let phi = tr.column("phi").unwrap_or(&[]);
            assert_eq!(phi.len(), rphi.len(), "samples of dt = {dt}");
            phi.iter()
                .zip(rphi)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max)
        })
        .collect()
}

/// Statistics of a reference integration.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ReferenceStats {
    pub accepted: usize,
    pub rejected: usize,
    pub rhs_evals: usize,
}

/// A high-accuracy reference solution of the model's ODEs ([`CellModel::rhs`]) under
/// `stim`, from the resting state: adaptive Dormand–Prince 5(4) with error control
/// `‖err_i / (atol + rtol·max(|y_i|, |y_new_i|))‖_rms ≤ 1`, integrating exactly to every
/// pulse edge (the right-hand side is smooth between edges) and to every sample time
/// `k·sample_dt`. Returns the trace (states and currents) and the statistics.
pub fn reference<M: CellModel>(
    model: &M,
    stim: &StimulusTrain,
    t_end: f64,
    sample_dt: f64,
    rtol: f64,
    atol: f64,
) -> (Trace, ReferenceStats) {
    let n = model.n_state();
    let mut trace = Trace::for_model(model);
    let mut stats = ReferenceStats::default();
    let mut y = model.resting_state();
    trace.push(model, 0.0, &y);
    let edges = stim.edges(t_end);
    let n_samples = (t_end / sample_dt).round() as usize;
    let mut t = 0.0;
    let mut h = 1e-3f64.min(sample_dt);
    for s in 1..=n_samples {
        let t_sample = s as f64 * sample_dt;
        // Sub-segments split at pulse edges inside (t, t_sample].
        let mut stops: Vec<f64> = edges
            .iter()
            .copied()
            .filter(|&e| e > t && e < t_sample)
            .collect();
        stops.push(t_sample);
        for &b in &stops {
            let i_stim = stim.current(0.5 * (t + b));
            dopri5_segment(
                model, n, &mut y, t, b, i_stim, &mut h, rtol, atol, &mut stats,
            );
            t = b;
        }
        trace.push(model, t_sample, &y);
    }
    (trace, stats)
}

#[allow(clippy::too_many_arguments)]
fn dopri5_segment<M: CellModel>(
    model: &M,
    n: usize,
    y: &mut [f64; MAX_STATE],
    a: f64,
    b: f64,
    i_stim: f64,
    h: &mut f64,
    rtol: f64,
    atol: f64,
    stats: &mut ReferenceStats,
) {
    const A: [[f64; 6]; 7] = [
        [0.0; 6],
        [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
        [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
        [
            19372.0 / 6561.0,
            -25360.0 / 2187.0,
            64448.0 / 6561.0,
            -212.0 / 729.0,
            0.0,
            0.0,
        ],
        [
            9017.0 / 3168.0,
            -355.0 / 33.0,
            46732.0 / 5247.0,
            49.0 / 176.0,
            -5103.0 / 18656.0,
            0.0,
        ],
        [
            35.0 / 384.0,
            0.0,
            500.0 / 1113.0,
            125.0 / 192.0,
            -2187.0 / 6784.0,
            11.0 / 84.0,
        ],
    ];
    // e = b5 − b4
    const E: [f64; 7] = [
        71.0 / 57600.0,
        0.0,
        -71.0 / 16695.0,
        71.0 / 1920.0,
        -17253.0 / 339200.0,
        22.0 / 525.0,
        -1.0 / 40.0,
    ];
    // The right-hand side is autonomous between pulse edges, so the stage times
    // (c = 0, 1/5, 3/10, 4/5, 8/9, 1, 1) are not needed.
    let mut t = a;
    let mut k = [[0.0; MAX_STATE]; 7];
    model.rhs(y, i_stim, &mut k[0]);
    stats.rhs_evals += 1;
    while t < b {
        let last = t + *h >= b;
        let hh = if last { b - t } else { *h };
        let mut ys = [0.0; MAX_STATE];
        for s in 1..7 {
            ys = *y;
            for i in 0..n {
                let mut acc = 0.0;
                for (j, kj) in k.iter().enumerate().take(s) {
                    acc += A[s][j] * kj[i];
                }
                ys[i] += hh * acc;
            }
            let mut ks = [0.0; MAX_STATE];
            model.rhs(&ys, i_stim, &mut ks);
            k[s] = ks;
        }
        stats.rhs_evals += 6;
        // ys is the 5th-order solution (stage 7 = FSAL point)
        let mut err = 0.0;
        for i in 0..n {
            let mut e = 0.0;
            for (s, ks) in k.iter().enumerate() {
                e += E[s] * ks[i];
            }
            let sc = atol + rtol * y[i].abs().max(ys[i].abs());
            err += (hh * e / sc).powi(2);
        }
        let err = (err / n as f64).sqrt();
        if err <= 1.0 {
            stats.accepted += 1;
            t = if last { b } else { t + hh };
            *y = ys;
            k[0] = k[6];
            let fac = if err == 0.0 {
                5.0
            } else {
                (0.9 * err.powf(-0.2)).clamp(0.2, 5.0)
            };
            if !last || fac < 1.0 {
                *h = hh * fac;
            }
        } else {
            stats.rejected += 1;
            *h = hh * (0.9 * err.powf(-0.2)).clamp(0.1, 0.9);
            assert!(*h > 1e-14, "reference: step size underflow at t = {t}");
        }
    }
}

/// The time (ms) and value of the maximum of column `name`, or `None` if there is no such
/// column or the trace is empty.
pub fn peak(trace: &Trace, name: &str) -> Option<(f64, f64)> {
    let col = trace.column(name)?;
    if col.is_empty() {
        return None;
    }
    let mut best = (trace.t[0], col[0]);
    for (i, &v) in col.iter().enumerate() {
        if v > best.1 {
            best = (trace.t[i], v);
        }
    }
    Some(best)
}

#[cfg(test)]
mod tests {
    use super::super::hh1952::Hh1952;
    use super::*;

    #[test]
    fn stimulus_train_current_and_mean() {
        let s = StimulusTrain {
            amplitude: 10.0,
            duration: 2.0,
            count: 3,
            period: 5.0,
            start: 1.0,
        };
        s.validate().unwrap();
        assert_eq!(s.current(0.99), 0.0);
        assert_eq!(s.current(1.0), 10.0);
        assert_eq!(s.current(2.99), 10.0);
        assert_eq!(s.current(3.0), 0.0);
        assert_eq!(s.current(6.5), 10.0);
        assert_eq!(s.current(11.0), 10.0);
        assert_eq!(s.current(16.0), 0.0); // only 3 pulses
                                          // Mean over intervals straddling an edge: exact overlap.
        assert!((s.mean_current(0.5, 1.5) - 5.0).abs() < 1e-12);
        assert!((s.mean_current(2.5, 3.5) - 5.0).abs() < 1e-12);
        assert!((s.mean_current(0.0, 16.0) - 10.0 * 6.0 / 16.0).abs() < 1e-12);
        // Integral of mean_current over a fine grid equals total charge.
        let dt = 0.37;
        let q: f64 = (0..100)
            .map(|k| s.mean_current(k as f64 * dt, (k + 1) as f64 * dt) * dt)
            .sum();
        assert!((q - 60.0).abs() < 1e-9, "{q}");
        assert_eq!(s.edges(100.0), vec![1.0, 3.0, 6.0, 8.0, 11.0, 13.0]);
        let bad = StimulusTrain { duration: 6.0, ..s };
        assert!(bad
            .validate()
            .unwrap_err()
            .to_string()
            .starts_with("period_ms = 5"));
    }

    #[test]
    fn trace_csv_has_header_with_units_and_all_columns() {
        let m = Hh1952::default();
        let tr = simulate(&m, &StimulusTrain::single(20.0, 1.0, 1.0), 0.01, 2.0, 10);
        assert_eq!(tr.t.len(), 21);
        let csv = tr.to_csv();
        let header = csv.lines().next().unwrap();
        assert_eq!(
            header,
            "t (ms),phi (mV),m (1),h (1),n (1),i_na (µA/cm²),i_k (µA/cm²),i_l (µA/cm²),i_ion (µA/cm²)"
        );
        assert_eq!(csv.lines().count(), 22);
        let second: Vec<f64> = csv
            .lines()
            .nth(2)
            .unwrap()
            .split(',')
            .map(|v| v.parse().unwrap())
            .collect();
        assert_eq!(second.len(), 9);
        assert!((second[0] - 0.1).abs() < 1e-12);
        // peak(): the HH spike (18.5 °C) peaks above +30 mV within a few ms of the pulse.
        let tr = simulate(&m, &StimulusTrain::single(20.0, 1.0, 1.0), 0.005, 10.0, 1);
        let (tp, vp) = peak(&tr, "phi").unwrap();
        assert!(vp > 30.0 && tp > 1.0 && tp < 4.0, "({tp}, {vp})");
        assert!(peak(&tr, "nope").is_none());
        // every state and current column has one value per sample
        assert!(tr.columns.iter().all(|c| c.len() == tr.t.len()));
    }

    /// A passive membrane with an exact solution, to test the drivers' plumbing:
    /// C dφ/dt = −g(φ − E) + i_stim, dw/dt = (φ − w)/τ_w.
    #[derive(Clone)]
    struct Passive;
    const G: f64 = 0.5;
    const E: f64 = -70.0;
    impl CellModel for Passive {
        fn name(&self) -> &'static str {
            "passive"
        }
        fn n_state(&self) -> usize {
            1
        }
        fn state_names(&self) -> &'static [&'static str] {
            &["phi"]
        }
        fn state_units(&self) -> &'static [&'static str] {
            &["mV"]
        }
        fn resting_state(&self) -> [f64; MAX_STATE] {
            let mut y = [0.0; MAX_STATE];
            y[0] = E;
            y
        }
        fn rhs(&self, y: &[f64; MAX_STATE], i: f64, dy: &mut [f64; MAX_STATE]) {
            dy[0] = -G * (y[0] - E) + i;
        }
        fn step(&self, y: &mut [f64; MAX_STATE], dt: f64, i: f64) {
            y[0] = super::super::cell::phi_exponential(y[0], G, G * E, i, 1.0, dt);
        }
        fn i_ion(&self, y: &[f64; MAX_STATE]) -> f64 {
            G * (y[0] - E)
        }
        fn c_m(&self) -> f64 {
            1.0
        }
        fn dt_max_hint(&self) -> f64 {
            1.0
        }
        fn current_names(&self) -> &'static [&'static str] {
            &["i_ion"]
        }
        fn current_units(&self) -> &'static [&'static str] {
            &["µA/cm²"]
        }
        fn eval_currents(&self, y: &[f64; MAX_STATE], out: &mut [f64; MAX_CURRENTS]) {
            out[0] = self.i_ion(y);
        }
    }

    /// Exact φ(t) of the passive membrane under one pulse (amplitude a, on [t0, t1]).
    fn passive_exact(a: f64, t0: f64, t1: f64, t: f64) -> f64 {
        let v_inf = a / G;
        if t <= t0 {
            E
        } else if t <= t1 {
            E + v_inf * (1.0 - (-G * (t - t0)).exp())
        } else {
            let v1 = v_inf * (1.0 - (-G * (t1 - t0)).exp());
            E + v1 * (-G * (t - t1)).exp()
        }
    }

    #[test]
    fn reference_and_stepper_match_the_exact_passive_response() {
        let stim = StimulusTrain::single(10.0, 1.3, 0.77);
        let (tr, st) = reference(&Passive, &stim, 6.0, 0.1, 1e-10, 1e-12);
        let mut max_err: f64 = 0.0;
        for (t, p) in tr.t.iter().zip(tr.column("phi").unwrap()) {
            max_err = max_err.max((p - passive_exact(10.0, 0.77, 2.07, *t)).abs());
        }
        assert!(max_err < 1e-7, "reference error {max_err}");
        assert!(st.accepted > 10 && st.rhs_evals > 6 * st.accepted);
        // The stepper is exact between edges; with the exact mean current the remaining
        // error is O(dt²) per edge step. At dt = 0.1 with edges off the grid:
        let tr = simulate(&Passive, &stim, 0.1, 6.0, 1);
        let mut max_err: f64 = 0.0;
        for (t, p) in tr.t.iter().zip(tr.column("phi").unwrap()) {
            max_err = max_err.max((p - passive_exact(10.0, 0.77, 2.07, *t)).abs());
        }
        assert!(max_err < 0.05, "stepper error {max_err}");
        // With edges on the grid the stepper is exact.
        let stim = StimulusTrain::single(10.0, 1.3, 0.8);
        let tr = simulate(&Passive, &stim, 0.1, 6.0, 1);
        for (t, p) in tr.t.iter().zip(tr.column("phi").unwrap()) {
            assert!((p - passive_exact(10.0, 0.8, 2.1, *t)).abs() < 1e-9);
        }
    }
}
