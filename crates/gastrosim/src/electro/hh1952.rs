//! The Hodgkin–Huxley (1952) squid giant axon, in the modern sign convention
//! (absolute potential, rest ≈ −65 mV, outward current positive). A reference excitable
//! model with published behaviour, used to verify the propagation operators
//! (NOTES §6: conduction velocity 18.8 m/s at 18.5 °C).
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
//! **Step scheme** ([`CellModel::step`]): m, h, n by Rush–Larsen, φ by the exact solution
//! with the conductances frozen ([`super::cell::phi_exponential`]); all rates at the
//! step's start φ. First order, unconditionally stable.

use super::cell::{phi_exponential, rush_larsen, vtrap, CellModel, MAX_CURRENTS, MAX_STATE};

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
    /// of the published 18.8 m/s conduction velocity, NOTES §6).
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
    /// Check every field; the message names the key, its value and the allowed range.
    pub fn validate(&self) -> Result<(), String> {
        let mut errs = Vec::new();
        let mut check = |key: &str, v: f64, ok: bool, allowed: &str| {
            if !v.is_finite() || !ok {
                errs.push(format!("{key} = {v}: {allowed}"));
            }
        };
        check("c_m", self.c_m, self.c_m > 0.0, "must be > 0 (µF/cm²)");
        check("g_na", self.g_na, self.g_na >= 0.0, "must be ≥ 0 (mS/cm²)");
        check("g_k", self.g_k, self.g_k >= 0.0, "must be ≥ 0 (mS/cm²)");
        check("g_l", self.g_l, self.g_l > 0.0, "must be > 0 (mS/cm²)");
        check(
            "e_na",
            self.e_na,
            self.e_na.abs() <= 200.0,
            "must be in [−200, 200] mV",
        );
        check(
            "e_k",
            self.e_k,
            self.e_k.abs() <= 200.0,
            "must be in [−200, 200] mV",
        );
        check(
            "e_l",
            self.e_l,
            self.e_l.abs() <= 200.0,
            "must be in [−200, 200] mV",
        );
        check(
            "temperature_c",
            self.temperature_c,
            (-10.0..=50.0).contains(&self.temperature_c),
            "must be in [−10, 50] °C",
        );
        if errs.is_empty() {
            Ok(())
        } else {
            Err(errs.join("; "))
        }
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
}

/// The six HH rates (1/ms, temperature factor included) at one potential.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HhRates {
    pub alpha_m: f64,
    pub beta_m: f64,
    pub alpha_h: f64,
    pub beta_h: f64,
    pub alpha_n: f64,
    pub beta_n: f64,
}

impl Hh1952 {
    /// Validate the parameters and compute the resting state.
    pub fn new(p: Hh1952Params) -> Result<Self, String> {
        p.validate()?;
        let phi_t = 3f64.powf((p.temperature_c - 6.3) / 10.0);
        let mut m = Self {
            p,
            phi_t,
            rest: [0.0; MAX_STATE],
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
    pub fn rates(&self, phi: f64) -> HhRates {
        let q = self.phi_t;
        HhRates {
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
    fn compute_rest(&self) -> Result<[f64; MAX_STATE], String> {
        let i_ss = |phi: f64| {
            let (m, h, n) = self.gates_inf(phi);
            let mut y = [0.0; MAX_STATE];
            y[..4].copy_from_slice(&[phi, m, h, n]);
            self.i_ion(&y)
        };
        let phi = super::cell::find_rest(i_ss, -120.0, 0.0, 0.25)
            .ok_or_else(|| "hh1952: no resting potential in [−120, 0] mV".to_string())?;
        let (m, h, n) = self.gates_inf(phi);
        let mut y = [0.0; MAX_STATE];
        y[..4].copy_from_slice(&[phi, m, h, n]);
        Ok(y)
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
        let p = &self.p;
        let phi = y[0];
        let r = self.rates(phi);
        let (g_na, g_k) = self.conductances(y);
        let g = g_na + g_k + p.g_l;
        let g_e = g_na * p.e_na + g_k * p.e_k + p.g_l * p.e_l;
        y[0] = phi_exponential(phi, g, g_e, i_stim, p.c_m, dt);
        y[1] = rush_larsen(y[1], r.alpha_m, r.beta_m, dt);
        y[2] = rush_larsen(y[2], r.alpha_h, r.beta_h, dt);
        y[3] = rush_larsen(y[3], r.alpha_n, r.beta_n, dt);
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

    /// 0.01 ms: the AP's max |φ error| is ≈ 1 mV at 6.3 °C (tests); at 18.5 °C the rates
    /// are 3.8× faster, so use ≈ 0.0025 ms for the same accuracy.
    fn dt_max_hint(&self) -> f64 {
        0.01 / self.phi_t.max(1.0)
    }

    fn current_names(&self) -> &'static [&'static str] {
        &["i_na", "i_k", "i_l", "i_ion"]
    }
    fn current_units(&self) -> &'static [&'static str] {
        &["uA/cm2", "uA/cm2", "uA/cm2", "uA/cm2"]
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
