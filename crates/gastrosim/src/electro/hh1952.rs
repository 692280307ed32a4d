//! The Hodgkin–Huxley (1952) squid giant axon, in the modern sign convention
//! (absolute potential, rest ≈ −65 mV, outward current positive). A reference excitable
//! model with published behaviour, used to verify the propagation operators
//! (docs/paper-notes.md §6: conduction velocity 18.8 m/s at 18.5 °C).
//!
//! ```text
//! C_m dφ/dt = −I_ion + i_stim
//! I_ion = g_Na m³h (φ − E_Na) + g_K n⁴ (φ − E_K) + g_L (φ − E_L)
//! α_m = 0.1 (φ+40)/(1 − e^{−(φ+40)/10})   β_m = 4 e^{−(φ+65)/18}
//! α_h = 0.07 e^{−(φ+65)/20}                β_h = 1/(1 + e^{−(φ+35)/10})
//! α_n = 0.01 (φ+55)/(1 − e^{−(φ+55)/10})  β_n = 0.125 e^{−(φ+65)/80}
//! ```
//! All rates (1/ms) are multiplied by the temperature factor `3^((T − 6.3)/10)`. The
//! removable singularities of α_m (φ = −40) and α_n (φ = −55) go through
//! [`super::cell::vtrap`].
//!
//! **Step scheme** ([`CellModel::step`]): a Lie splitting of two exactly solved
//! sub-flows, in this order: (1) m, h, n by Rush–Larsen with the rates at the step's
//! start φ; (2) φ by the exact solution with the conductances of the *updated* gates
//! frozen ([`super::cell::phi_exponential`]). Unconditionally stable. Because the gate
//! sub-flow leaves φ unchanged, this Lie splitting is conjugate to the Strang splitting
//! `A(dt/2) B(dt) A(dt/2)` by a half gate step, so φ is second-order accurate (measured:
//! order 2.0) while the recorded gates lag by half a step (first order). See
//! [`super::cell`] for the argument.

use super::cell::{
    phi_exponential, rush_larsen, vtrap, CellError, CellModel, GateRates, MAX_CURRENTS, MAX_STATE,
};
use super::lut::{self, StepTable, StepTables, MAX_COLUMNS};
use crate::params::{Checks, ParamErrors};

/// Parameters of the Hodgkin–Huxley 1952 model (scenario key names = field names).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Hh1952Params {
    /// Membrane capacitance C_m (µF/cm²). Default 1.
    pub c_m: f64,
    /// Maximal sodium conductance g_Na (mS/cm²). Default 120.
    pub g_na: f64,
    /// Maximal potassium conductance g_K (mS/cm²). Default 36.
    pub g_k: f64,
    /// Leak conductance g_L (mS/cm²). Default 0.3.
    pub g_l: f64,
    /// Sodium reversal potential E_Na (mV). Default 50.
    pub e_na: f64,
    /// Potassium reversal potential E_K (mV). Default −77.
    pub e_k: f64,
    /// Leak reversal potential E_L (mV). Default −54.387 (sets the rest at ≈ −65 mV).
    pub e_l: f64,
    /// Temperature (°C); rates scale by 3^((T − 6.3)/10). Default 18.5 (the temperature
    /// of the published 18.8 m/s conduction velocity, docs/paper-notes.md §6).
    #[serde(rename = "temperature_degC")]
    pub temperature_c: f64,
}

impl Default for Hh1952Params {
    fn default() -> Self {
        Self {
            c_m: 1.0,
            g_na: 120.0,
            g_k: 36.0,
            g_l: 0.3,
            e_na: 50.0,
            e_k: -77.0,
            e_l: -54.387,
            temperature_c: 18.5,
        }
    }
}

impl Hh1952Params {
    /// Check every field: each failure names the field, its value and the allowed range.
    pub fn validate(&self) -> Result<(), ParamErrors> {
        let mut c = Checks::new();
        super::cell::check_membrane(&mut c, self.c_m, self.g_na, self.g_k);
        c.require("g_l", self.g_l, self.g_l > 0.0, "must be > 0 (mS/cm²)")
            .within("e_na", self.e_na, -200.0, 200.0, " mV")
            .within("e_k", self.e_k, -200.0, 200.0, " mV")
            .within("e_l", self.e_l, -200.0, 200.0, " mV")
            .within("temperature_degC", self.temperature_c, -10.0, 50.0, " °C");
        c.finish()
    }
}

/// The HH-1952 model with its parameters and derived constants (temperature factor,
/// resting state). Build with [`Hh1952::new`].
#[derive(Debug, Clone, PartialEq)]
pub struct Hh1952 {
    p: Hh1952Params,
    /// 3^((T − 6.3)/10).
    phi_t: f64,
    rest: [f64; MAX_STATE],
    /// Lookup tables of the gate updates, per step length (none unless prepared).
    tables: StepTables,
}

impl Hh1952 {
    /// Validate the parameters and compute the resting state.
    pub fn new(p: Hh1952Params) -> Result<Self, CellError> {
        p.validate()?;
        let phi_t = 3f64.powf((p.temperature_c - 6.3) / 10.0);
        let mut m = Self {
            p,
            phi_t,
            rest: [0.0; MAX_STATE],
            tables: StepTables::default(),
        };
        m.rest = m.compute_rest()?;
        Ok(m)
    }

    /// The parameters.
    pub fn params(&self) -> &Hh1952Params {
        &self.p
    }

    /// The temperature factor 3^((T − 6.3)/10).
    pub fn temperature_factor(&self) -> f64 {
        self.phi_t
    }

    /// All six rates at potential `phi` (mV).
    #[inline]
    pub fn rates(&self, phi: f64) -> GateRates {
        let q = self.phi_t;
        GateRates {
            // 0.1(φ+40)/(1−e^{−(φ+40)/10}) = vtrap((φ+40)/10)
            alpha_m: q * vtrap((phi + 40.0) * 0.1),
            beta_m: q * 4.0 * (-(phi + 65.0) * (1.0 / 18.0)).exp(),
            alpha_h: q * 0.07 * (-(phi + 65.0) * 0.05).exp(),
            beta_h: q / (1.0 + (-(phi + 35.0) * 0.1).exp()),
            // 0.01(φ+55)/(1−e^{−(φ+55)/10}) = 0.1 vtrap((φ+55)/10)
            alpha_n: q * 0.1 * vtrap((phi + 55.0) * 0.1),
            beta_n: q * 0.125 * (-(phi + 65.0) * 0.0125).exp(),
        }
    }

    /// Steady-state gates (m∞, h∞, n∞) at `phi`.
    pub fn gates_inf(&self, phi: f64) -> (f64, f64, f64) {
        let r = self.rates(phi);
        (
            r.alpha_m / (r.alpha_m + r.beta_m),
            r.alpha_h / (r.alpha_h + r.beta_h),
            r.alpha_n / (r.alpha_n + r.beta_n),
        )
    }

    /// Rest: the lowest positive-slope zero of the steady-state current
    /// `I_ion(φ, m∞, h∞, n∞)` in [−120, 0] mV (≈ −65.0 mV for the defaults; independent of
    /// temperature since the factor cancels in the steady states).
    fn compute_rest(&self) -> Result<[f64; MAX_STATE], CellError> {
        let i_ss = |phi: f64| {
            let (m, h, n) = self.gates_inf(phi);
            let mut y = [0.0; MAX_STATE];
            y[..4].copy_from_slice(&[phi, m, h, n]);
            self.i_ion(&y)
        };
        let phi = super::cell::find_rest(i_ss, -120.0, 0.0, 0.25).ok_or(CellError::NoRest {
            model: "hh1952",
            lo: -120.0,
            hi: 0.0,
        })?;
        let (m, h, n) = self.gates_inf(phi);
        let mut y = [0.0; MAX_STATE];
        y[..4].copy_from_slice(&[phi, m, h, n]);
        Ok(y)
    }

    /// The gate sub-flow over `dt` with φ frozen (Rush–Larsen), from the table when one was
    /// built for `dt` and φ is inside it.
    #[inline(always)]
    fn gates_flow(&self, y: &mut [f64; MAX_STATE], dt: f64) {
        if let Some(t) = self.tables.get(dt) {
            let mut c = [0.0; MAX_COLUMNS];
            if t.lookup(y[0], &mut c) {
                y[1] = c[0] + c[1] * y[1];
                y[2] = c[2] + c[3] * y[2];
                y[3] = c[4] + c[5] * y[3];
                return;
            }
        }
        let r = self.rates(y[0]);
        y[1] = rush_larsen(y[1], r.alpha_m, r.beta_m, dt);
        y[2] = rush_larsen(y[2], r.alpha_h, r.beta_h, dt);
        y[3] = rush_larsen(y[3], r.alpha_n, r.beta_n, dt);
    }

    /// The φ sub-flow over `dt` with the gates frozen (exact).
    #[inline(always)]
    fn phi_flow(&self, y: &mut [f64; MAX_STATE], dt: f64, i_stim: f64) {
        let p = &self.p;
        let (g_na, g_k) = self.conductances(y);
        let g = g_na + g_k + p.g_l;
        let g_e = g_na * p.e_na + g_k * p.e_k + p.g_l * p.e_l;
        y[0] = phi_exponential(y[0], g, g_e, i_stim, p.c_m, dt);
    }

    #[inline]
    fn conductances(&self, y: &[f64; MAX_STATE]) -> (f64, f64) {
        let (m, h, n) = (y[1], y[2], y[3]);
        let g_na = self.p.g_na * m * m * m * h;
        let n2 = n * n;
        let g_k = self.p.g_k * n2 * n2;
        (g_na, g_k)
    }
}

impl Default for Hh1952 {
    fn default() -> Self {
        Self::new(Hh1952Params::default()).expect("default HH-1952 parameters are valid")
    }
}

impl CellModel for Hh1952 {
    fn name(&self) -> &'static str {
        "hh1952"
    }
    fn n_state(&self) -> usize {
        4
    }
    fn state_names(&self) -> &'static [&'static str] {
        &["phi", "m", "h", "n"]
    }
    fn state_units(&self) -> &'static [&'static str] {
        &["mV", "1", "1", "1"]
    }
    fn resting_state(&self) -> [f64; MAX_STATE] {
        self.rest
    }

    fn rhs(&self, y: &[f64; MAX_STATE], i_stim: f64, dy: &mut [f64; MAX_STATE]) {
        let r = self.rates(y[0]);
        dy[0] = (-self.i_ion(y) + i_stim) / self.p.c_m;
        dy[1] = r.alpha_m * (1.0 - y[1]) - r.beta_m * y[1];
        dy[2] = r.alpha_h * (1.0 - y[2]) - r.beta_h * y[2];
        dy[3] = r.alpha_n * (1.0 - y[3]) - r.beta_n * y[3];
    }

    #[inline]
    fn step(&self, y: &mut [f64; MAX_STATE], dt: f64, i_stim: f64) {
        // 1. gates: exact flow with φ frozen at the step's start (Rush–Larsen); 2. φ: exact
        // flow with the (updated) gates frozen.
        self.gates_flow(y, dt);
        self.phi_flow(y, dt, i_stim);
    }

    #[inline]
    fn step_adjoint(&self, y: &mut [f64; MAX_STATE], dt: f64, i_stim: f64) {
        self.phi_flow(y, dt, i_stim);
        self.gates_flow(y, dt);
    }

    /// Tables over −150 … 150 mV at 0.05 mV (6000 rows of the (a, b) pairs of m, h, n).
    fn prepare_step_tables(&mut self, dts: &[f64]) {
        for &dt in dts {
            let t = StepTable::build(dt, lut::V_MIN, lut::V_MAX, lut::DV, 6, |v| {
                lut::hh_gate_columns(&self.rates(v), dt)
            });
            self.tables.insert(t);
        }
    }

    #[inline]
    fn i_ion(&self, y: &[f64; MAX_STATE]) -> f64 {
        let p = &self.p;
        let phi = y[0];
        let (g_na, g_k) = self.conductances(y);
        g_na * (phi - p.e_na) + g_k * (phi - p.e_k) + p.g_l * (phi - p.e_l)
    }

    fn c_m(&self) -> f64 {
        self.p.c_m
    }

    /// `0.04 ms / 3^((T−6.3)/10)`: over an action potential the max |φ error| is 1.25 mV at
    /// 6.3 °C and dt = 0.04 ms; at 18.5 °C (rates 3.8× faster) the hint is 0.0105 ms,
    /// error ≈ 0.4 mV (tests).
    fn dt_max_hint(&self) -> f64 {
        0.04 / self.phi_t
    }

    fn current_names(&self) -> &'static [&'static str] {
        &["i_na", "i_k", "i_l", "i_ion"]
    }
    fn current_units(&self) -> &'static [&'static str] {
        &["µA/cm²", "µA/cm²", "µA/cm²", "µA/cm²"]
    }
    fn eval_currents(&self, y: &[f64; MAX_STATE], out: &mut [f64; MAX_CURRENTS]) {
        let p = &self.p;
        let phi = y[0];
        let (g_na, g_k) = self.conductances(y);
        out[0] = g_na * (phi - p.e_na);
        out[1] = g_k * (phi - p.e_k);
        out[2] = p.g_l * (phi - p.e_l);
        out[3] = out[0] + out[1] + out[2];
    }
}

#[cfg(test)]
mod tests {
    use super::super::single_cell::{reference, simulate, StimulusTrain};
    use super::*;

    fn at(t: f64) -> Hh1952 {
        Hh1952::new(Hh1952Params {
            temperature_c: t,
            ..Default::default()
        })
        .unwrap()
    }

    fn peak_phi(m: &Hh1952, amp: f64, dur: f64) -> f64 {
        let tr = simulate(m, &StimulusTrain::single(amp, dur, 1.0), 0.001, 20.0, 1);
        tr.column("phi")
            .unwrap()
            .iter()
            .cloned()
            .fold(f64::MIN, f64::max)
    }

    #[test]
    fn rates_are_finite_positive_and_continuous_at_the_singular_points() {
        let m = at(6.3);
        for i in -3000..=2000 {
            let r = m.rates(i as f64 * 0.05);
            for v in [
                r.alpha_m, r.beta_m, r.alpha_h, r.beta_h, r.alpha_n, r.beta_n,
            ] {
                assert!(v.is_finite() && v > 0.0, "φ = {}: {r:?}", i as f64 * 0.05);
            }
        }
        // α_m is singular at φ = −40 (value 1), α_n at φ = −55 (value 0.1).
        let d = 1e-9;
        let (l, c, r) = (
            m.rates(-40.0 - d).alpha_m,
            m.rates(-40.0).alpha_m,
            m.rates(-40.0 + d).alpha_m,
        );
        assert!(
            (c - 1.0).abs() < 1e-15 && (r - l).abs() < 1e-9 && (c - l).abs() < 1e-9,
            "{l} {c} {r}"
        );
        let (l, c, r) = (
            m.rates(-55.0 - d).alpha_n,
            m.rates(-55.0).alpha_n,
            m.rates(-55.0 + d).alpha_n,
        );
        assert!(
            (c - 0.1).abs() < 1e-15 && (r - l).abs() < 1e-10 && (c - l).abs() < 1e-10,
            "{l} {c} {r}"
        );
        // Against the textbook closed form away from the singularity.
        let phi = -30.0;
        let am = 0.1 * (phi + 40.0) / (1.0 - (-(phi + 40.0) / 10.0f64).exp());
        assert!((m.rates(phi).alpha_m - am).abs() < 1e-14);
    }

    #[test]
    fn temperature_factor_scales_every_rate() {
        let (a, b) = (at(6.3), at(18.5));
        let q = 3f64.powf(1.22);
        assert!((b.temperature_factor() - q).abs() < 1e-12);
        let (ra, rb) = (a.rates(-20.0), b.rates(-20.0));
        assert!((rb.alpha_m / ra.alpha_m - q).abs() < 1e-12);
        assert!((rb.beta_n / ra.beta_n - q).abs() < 1e-12);
        // Steady states, hence the rest, do not depend on temperature.
        assert!((a.resting_state()[0] - b.resting_state()[0]).abs() < 1e-9);
    }

    #[test]
    fn rest_is_a_stable_fixed_point_near_minus_65() {
        for t in [6.3, 18.5] {
            let m = at(t);
            let y = m.resting_state();
            assert!((y[0] + 65.0).abs() < 0.05, "rest {}", y[0]);
            let mut dy = [0.0; MAX_STATE];
            m.rhs(&y, 0.0, &mut dy);
            assert!(dy.iter().all(|v| v.abs() < 1e-10), "{dy:?}");
            // A subthreshold perturbation of φ and of a gate decays back.
            let mut z = y;
            z[0] += 3.0;
            z[3] += 0.02;
            for _ in 0..100_000 {
                m.step(&mut z, 0.001, 0.0);
            }
            assert!(
                (z[0] - y[0]).abs() < 1e-3,
                "after 100 ms: {} vs {}",
                z[0],
                y[0]
            );
            assert!((z[3] - y[3]).abs() < 1e-4);
        }
    }

    /// Classic HH behaviour at 6.3 °C with 1 ms pulses: the threshold lies between 5 and
    /// 20 µA/cm² (we find ≈ 6.5), the spike peaks near +40 mV (in the modern convention,
    /// an amplitude of ≈ 105 mV above rest).
    #[test]
    fn threshold_and_spike_at_6_3_degrees() {
        let m = at(6.3);
        let sub = peak_phi(&m, 5.0, 1.0);
        let sup = peak_phi(&m, 20.0, 1.0);
        assert!(sub < -55.0, "5 µA/cm² × 1 ms must fail: peak {sub}");
        assert!(
            (30.0..50.0).contains(&sup),
            "20 µA/cm² × 1 ms must fire near +40 mV: {sup}"
        );
        // Threshold by bisection (peak > 0 mV means firing).
        let (mut lo, mut hi) = (5.0, 20.0);
        for _ in 0..30 {
            let mid = 0.5 * (lo + hi);
            if peak_phi(&m, mid, 1.0) > 0.0 {
                hi = mid
            } else {
                lo = mid
            }
        }
        eprintln!(
            "HH 6.3 °C threshold (1 ms pulse): {hi:.3} µA/cm²; peak at 20 µA/cm²: {sup:.2} mV"
        );
        assert!((6.0..7.5).contains(&hi), "threshold {hi}");
        // All-or-none: just above threshold the spike is full-sized.
        assert!(peak_phi(&m, 1.05 * hi, 1.0) > 30.0);
    }

    /// Max |φ error| of the Rush–Larsen stepper against a DP5(4) reference over an action
    /// potential (1 ms × 20 µA/cm² from t = 1 ms, to t = 15 ms, compared every 0.04 ms).
    fn hh_errors(temp: f64, dts: &[f64]) -> Vec<f64> {
        let m = at(temp);
        let stim = StimulusTrain::single(20.0, 1.0, 1.0);
        crate::electro::single_cell::phi_errors(&m, &stim, 15.0, 0.04, dts)
    }

    /// Max |φ error| at one dt that need not divide 0.04 ms (compared at every step; the
    /// stimulus edges at 1 and 2 ms need not fall on the grid: the mean current is exact).
    fn hh_errors_at(temp: f64, dt: f64) -> f64 {
        let m = at(temp);
        let stim = StimulusTrain::single(20.0, 1.0, 1.0);
        let n = (15.0 / dt).round() as usize;
        let (reft, _) = reference(&m, &stim, n as f64 * dt, dt, 1e-11, 1e-12);
        let tr = simulate(&m, &stim, dt, n as f64 * dt, 1);
        let (a, b) = (tr.column("phi").unwrap(), reft.column("phi").unwrap());
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    }

    #[test]
    fn rush_larsen_converges_over_an_action_potential() {
        let dts = [0.04, 0.02, 0.01, 0.005];
        for temp in [6.3, 18.5] {
            let e = hh_errors(temp, &dts);
            let orders: Vec<f64> = e.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
            eprintln!("HH {temp} °C: dt {dts:?} → max|φ err| {e:.4?} mV, orders {orders:.3?}");
            for (i, p) in orders.iter().enumerate() {
                assert!(
                    *p >= 0.9,
                    "order {p} between dt = {} and {}",
                    dts[i],
                    dts[i + 1]
                );
            }
            // gates-first splitting: φ is second order (see the cell module docs)
            assert!(orders.iter().all(|p| *p > 1.8), "{orders:?}");
            // dt_max_hint's claim: max |φ error| below 1.5 mV
            let hint = at(temp).dt_max_hint();
            let eh = if temp == 6.3 {
                e[0]
            } else {
                hh_errors_at(temp, hint)
            };
            eprintln!("HH {temp} °C: dt_max_hint {hint:.4} ms → max|φ err| {eh:.3} mV");
            assert!(eh < 1.5, "{temp} °C, dt {hint}: {eh}");
        }
    }

    #[test]
    fn large_steps_stay_bounded() {
        let m = at(18.5);
        let mut y = m.resting_state();
        for k in 0..2000 {
            m.step(&mut y, 0.5, if k < 4 { 40.0 } else { 0.0 });
            assert!(y[0].is_finite() && (-100.0..60.0).contains(&y[0]), "{y:?}");
            assert!(y[1..4].iter().all(|g| (0.0..=1.0).contains(g)));
        }
    }

    #[test]
    fn currents_sum_to_i_ion_and_drive_phi() {
        let m = at(6.3);
        let mut y = m.resting_state();
        y[0] = -20.0;
        y[1] = 0.4;
        let cur = m.currents(&y);
        assert_eq!(
            cur.iter().map(|c| c.0).collect::<Vec<_>>(),
            ["i_na", "i_k", "i_l", "i_ion"]
        );
        let sum = cur[0].2 + cur[1].2 + cur[2].2;
        assert!((sum - m.i_ion(&y)).abs() < 1e-12 && (cur[3].2 - sum).abs() < 1e-12);
        let mut dy = [0.0; MAX_STATE];
        m.rhs(&y, 7.0, &mut dy);
        assert!((dy[0] - (7.0 - sum) / m.c_m()).abs() < 1e-12);
    }

    #[test]
    fn params_serde_and_validation() {
        let p: Hh1952Params = serde_json::from_str(r#"{"temperature_degC": 6.3}"#).unwrap();
        assert_eq!(
            p,
            Hh1952Params {
                temperature_c: 6.3,
                ..Default::default()
            }
        );
        assert!(serde_json::from_str::<Hh1952Params>(r#"{"g_nat": 1}"#).is_err());
        let back: Hh1952Params = serde_json::from_str(&serde_json::to_string(&p).unwrap()).unwrap();
        assert_eq!(back, p);
        let bad = Hh1952Params {
            g_l: -0.3,
            temperature_c: 80.0,
            ..Default::default()
        };
        let e = bad.validate().unwrap_err().to_string();
        assert!(e.contains("g_l = -0.3: must be > 0"), "{e}");
        assert!(
            e.contains("temperature_degC = 80: must be in [−10, 50] °C"),
            "{e}"
        );
        assert!(Hh1952::new(bad).is_err());
        let nan = Hh1952Params {
            e_na: f64::NAN,
            ..Default::default()
        };
        assert!(nan
            .validate()
            .unwrap_err()
            .to_string()
            .starts_with("e_na = NaN"));
    }
}
