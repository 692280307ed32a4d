//! The paper's Hodgkin–Huxley-type smooth-muscle cell (eqs 12–13), with the slow
//! calcium-channel gate z (eq 9) and free cytosolic calcium (eq 8).
//!
//! # Equations (as implemented; modern sign convention, NOTES §1.5–1.7)
//!
//! ```text
//! C_m dφ/dt = −I_ion + i_stim                                              (eq 14, −I_ion)
//! I_ion = g_Na m³h (φ − φ_Na) + g_K n⁴ (φ − φ_K) + g_Cl (φ − φ_Cl)         (eq 12)
//! dη/dt = α_η (1 − η) − β_η η,   η = m, h, n
//! α_m = 0.005 (φ − φ_αm) / [1 − e^{−0.1 (φ − φ_αm)}]                        (eq 13, corrected)
//! β_m = 0.2 e^{−(φ − φ_βm)/38}
//! α_h = 0.014 e^{−(φ − φ_αh)/20}
//! β_h = 0.2 / [1 + e^{−0.2 (φ − φ_βh)}]
//! α_n = 0.006 (φ − φ_αn) / [1 − e^{−0.1 (φ − φ_αn)}]
//! β_n = 0.75 e^{−(φ − φ_βn)/80}
//! dz/dt = (z∞(φ) − z)/τ_z,   z∞ = 1/(1 + e^{−s_z (φ − φ_z)})                (eq 9; s_z 0.15, φ_z −42)
//! d[Ca]/dt = k_in z (φ_Ca − φ)/(1 + ζ [Ca]) − k_out [Ca]                    (eq 8)
//! ```
//!
//! Corrections of the printed eq 13 (NOTES §1.5): the modern convention (α_m, α_n increase
//! with depolarisation), β_m with the minus sign and the `/38` bracket, β_n with `/80`
//! instead of a slope of 1/mV, and separate offsets for α_h and β_h (and, for symmetry,
//! for every rate). The rate coefficients (0.005, 0.2, 0.014, …) are the printed ones, in
//! 1/ms. The removable singularities of α_m, α_n go through [`super::cell::vtrap`].
//!
//! **Units of eq 8** (NOTES §1.7): the paper's calcium equation reads in 1/s — influx
//! coefficient 0.2 µM/(s·mV), loss rate 0.3 s⁻¹ (= Plant's ρ = 0.0003 ms⁻¹). Internally
//! time is ms, so the defaults are `k_ca_in = 0.2e-3 µM/(ms·mV)` and
//! `k_ca_out = 0.3e-3 ms⁻¹`; τ_z is stored in ms. Calcium does not feed back on φ in the
//! paper's model (no Ca current in eq 12): it is driven by φ through z and read by the
//! active force (eq 7).
//!
//! **Calibration**: see `docs/cell-calibration.md` and [`SmoothMuscleParams::default`].
//!
//! # Step scheme ([`CellModel::step`])
//!
//! All rates frozen at the step's start state (φ_n, z_n, Ca_n):
//! - m, h, n: Rush–Larsen (exact exponential update);
//! - z: exact relaxation toward z∞(φ_n) with τ_z;
//! - φ: exact solution with the conductances frozen ([`super::cell::phi_exponential`]);
//!   unconditionally stable, first order;
//! - Ca: one linearly implicit (Rosenbrock–Euler) step,
//!   `Ca_{n+1} = Ca_n + dt f / (1 + dt J)`, `J = k_out + k_in z ζ (φ_Ca − φ)⁺/(1 + ζ Ca)² ≥ −∂f/∂Ca`.
//!   First order, unconditionally stable and positivity preserving; the Ca equation is
//!   stiff only through ζ (for ζ = 100 µM⁻¹ forward Euler would need dt < 0.5 ms).

use super::cell::{
    find_rest, phi_exponential, relax_exact, rush_larsen, vtrap, CellModel, MAX_CURRENTS, MAX_STATE,
};

/// Parameters of the smooth-muscle cell (scenario key names = field names). Units are the
/// internal ones (ms, mV, mS/cm², µF/cm², µM).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SmoothMuscleParams {
    /// Membrane capacitance C_m (µF/cm²).
    pub c_m: f64,
    /// Maximal sodium conductance ḡ_Na (mS/cm²).
    pub g_na: f64,
    /// Maximal potassium conductance ḡ_K (mS/cm²).
    pub g_k: f64,
    /// Leak ("Cl⁻", ḡ_θ of eq 12) conductance (mS/cm²).
    pub g_cl: f64,
    /// Sodium reversal potential φ̄_Na (mV).
    pub phi_na: f64,
    /// Potassium reversal potential φ̄_K (mV).
    pub phi_k: f64,
    /// Leak reversal potential φ̄_θ (mV); with the gates nearly closed at rest it sets the
    /// resting potential.
    pub phi_cl: f64,
    /// Offset φ_αm of α_m (mV).
    pub phi_alpha_m: f64,
    /// Offset φ_βm of β_m (mV).
    pub phi_beta_m: f64,
    /// Offset φ_αh of α_h (mV).
    pub phi_alpha_h: f64,
    /// Offset φ_βh of β_h (mV).
    pub phi_beta_h: f64,
    /// Offset φ_αn of α_n (mV).
    pub phi_alpha_n: f64,
    /// Offset φ_βn of β_n (mV).
    pub phi_beta_n: f64,
    /// Half-activation potential φ_z of z∞ (mV); eq 9 prints −42.
    pub phi_z: f64,
    /// Slope s_z of z∞ (1/mV); eq 9 prints 0.15.
    pub s_z: f64,
    /// Time constant τ_z of the Ca²⁺-channel gate z (ms).
    pub tau_z: f64,
    /// Calcium reversal potential φ_Ca (mV).
    pub phi_ca: f64,
    /// Calcium-channel inhibition ζ (1/µM).
    pub zeta: f64,
    /// Calcium influx coefficient k_in (µM/(ms·mV)); the paper's 0.2 µM/(s·mV) = 0.2e-3.
    pub k_ca_in: f64,
    /// Calcium loss rate k_out (1/ms); the paper's 0.3 s⁻¹ = 0.3e-3 ms⁻¹.
    pub k_ca_out: f64,
}

impl Default for SmoothMuscleParams {
    /// The calibrated default set (see `docs/cell-calibration.md` for how each value was
    /// chosen and what it gives).
    fn default() -> Self {
        Self {
            c_m: 1.0,
            g_na: 15.0,
            g_k: 6.0,
            g_cl: 0.5,
            phi_na: 60.0,
            phi_k: -75.0,
            phi_cl: -60.0,
            phi_alpha_m: -40.0,
            phi_beta_m: -65.0,
            phi_alpha_h: -65.0,
            phi_beta_h: -35.0,
            phi_alpha_n: -55.0,
            phi_beta_n: -65.0,
            phi_z: -42.0,
            s_z: 0.15,
            tau_z: 1000.0,
            phi_ca: 140.0,
            zeta: 100.0,
            k_ca_in: 0.2e-3,
            k_ca_out: 0.3e-3,
        }
    }
}

impl SmoothMuscleParams {
    /// Check every field; the message names the key, its value and the allowed range
    /// (`key = value: allowed`), all failures joined by `; `.
    pub fn validate(&self) -> Result<(), String> {
        let mut errs = Vec::new();
        let mut check = |key: &str, v: f64, ok: bool, allowed: &str| {
            if !v.is_finite() || !ok {
                errs.push(format!("{key} = {v}: {allowed}"));
            }
        };
        let pot = |v: f64| (-200.0..=200.0).contains(&v);
        check("c_m", self.c_m, self.c_m > 0.0, "must be > 0 (µF/cm²)");
        check("g_na", self.g_na, self.g_na >= 0.0, "must be ≥ 0 (mS/cm²)");
        check("g_k", self.g_k, self.g_k >= 0.0, "must be ≥ 0 (mS/cm²)");
        check("g_cl", self.g_cl, self.g_cl > 0.0, "must be > 0 (mS/cm²)");
        for (k, v) in [
            ("phi_na", self.phi_na),
            ("phi_k", self.phi_k),
            ("phi_cl", self.phi_cl),
            ("phi_alpha_m", self.phi_alpha_m),
            ("phi_beta_m", self.phi_beta_m),
            ("phi_alpha_h", self.phi_alpha_h),
            ("phi_beta_h", self.phi_beta_h),
            ("phi_alpha_n", self.phi_alpha_n),
            ("phi_beta_n", self.phi_beta_n),
            ("phi_z", self.phi_z),
            ("phi_ca", self.phi_ca),
        ] {
            check(k, v, pot(v), "must be in [−200, 200] mV");
        }
        check(
            "s_z",
            self.s_z,
            self.s_z > 0.0 && self.s_z <= 10.0,
            "must be in (0, 10] 1/mV",
        );
        check("tau_z", self.tau_z, self.tau_z > 0.0, "must be > 0 (ms)");
        check("zeta", self.zeta, self.zeta >= 0.0, "must be ≥ 0 (1/µM)");
        check(
            "k_ca_in",
            self.k_ca_in,
            self.k_ca_in >= 0.0,
            "must be ≥ 0 (µM/(ms·mV))",
        );
        check(
            "k_ca_out",
            self.k_ca_out,
            self.k_ca_out > 0.0,
            "must be > 0 (1/ms)",
        );
        if errs.is_empty() {
            Ok(())
        } else {
            Err(errs.join("; "))
        }
    }
}

/// The six HH-type rates (1/ms) at one potential.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SmRates {
    pub alpha_m: f64,
    pub beta_m: f64,
    pub alpha_h: f64,
    pub beta_h: f64,
    pub alpha_n: f64,
    pub beta_n: f64,
}

/// The smooth-muscle cell with its parameters and its resting state. Build with
/// [`SmoothMuscle::new`]. State: `[phi (mV), m, h, n, z, ca (µM)]`.
#[derive(Debug, Clone, PartialEq)]
pub struct SmoothMuscle {
    p: SmoothMuscleParams,
    rest: [f64; MAX_STATE],
}

/// Index of each state variable.
pub mod idx {
    pub const PHI: usize = 0;
    pub const M: usize = 1;
    pub const H: usize = 2;
    pub const N: usize = 3;
    pub const Z: usize = 4;
    pub const CA: usize = 5;
}

impl SmoothMuscle {
    /// Validate the parameters and compute the resting state.
    pub fn new(p: SmoothMuscleParams) -> Result<Self, String> {
        p.validate()?;
        let mut m = Self {
            p,
            rest: [0.0; MAX_STATE],
        };
        m.rest = m.compute_rest()?;
        Ok(m)
    }

    /// The parameters.
    pub fn params(&self) -> &SmoothMuscleParams {
        &self.p
    }

    /// All six rates (1/ms) at potential `phi` (mV), eq 13 corrected.
    #[inline]
    pub fn rates(&self, phi: f64) -> SmRates {
        let p = &self.p;
        SmRates {
            // 0.005 (φ−φ_αm)/[1−e^{−0.1(φ−φ_αm)}] = 0.05 vtrap(0.1(φ−φ_αm))
            alpha_m: 0.05 * vtrap(0.1 * (phi - p.phi_alpha_m)),
            beta_m: 0.2 * (-(phi - p.phi_beta_m) * (1.0 / 38.0)).exp(),
            alpha_h: 0.014 * (-(phi - p.phi_alpha_h) * 0.05).exp(),
            beta_h: 0.2 / (1.0 + (-0.2 * (phi - p.phi_beta_h)).exp()),
            // 0.006 (φ−φ_αn)/[1−e^{−0.1(φ−φ_αn)}] = 0.06 vtrap(0.1(φ−φ_αn))
            alpha_n: 0.06 * vtrap(0.1 * (phi - p.phi_alpha_n)),
            beta_n: 0.75 * (-(phi - p.phi_beta_n) * 0.0125).exp(),
        }
    }

    /// Steady state of the Ca²⁺-channel gate, z∞(φ) = 1/(1 + e^{−s_z(φ − φ_z)}) (eq 9).
    #[inline]
    pub fn z_inf(&self, phi: f64) -> f64 {
        1.0 / (1.0 + (-self.p.s_z * (phi - self.p.phi_z)).exp())
    }

    /// Calcium influx term of eq 8, `k_in z (φ_Ca − φ)/(1 + ζ Ca)` (µM/ms).
    #[inline]
    pub fn ca_influx(&self, phi: f64, z: f64, ca: f64) -> f64 {
        self.p.k_ca_in * z * (self.p.phi_ca - phi) / (1.0 + self.p.zeta * ca)
    }

    /// The steady [Ca²⁺] (µM) for fixed φ and z: the positive root of
    /// `k_out ζ c² + k_out c − F = 0`, `F = k_in z (φ_Ca − φ)`, written as
    /// `2F/(k_out + sqrt(k_out² + 4 k_out ζ F))` (no cancellation, valid for ζ = 0).
    pub fn ca_steady(&self, phi: f64, z: f64) -> f64 {
        let p = &self.p;
        let f = (p.k_ca_in * z * (p.phi_ca - phi)).max(0.0);
        2.0 * f / (p.k_ca_out + (p.k_ca_out * p.k_ca_out + 4.0 * p.k_ca_out * p.zeta * f).sqrt())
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

    /// The state with every gate, z and Ca at their steady state for potential `phi`.
    pub fn steady_state_at(&self, phi: f64) -> [f64; MAX_STATE] {
        let (m, h, n) = self.gates_inf(phi);
        let z = self.z_inf(phi);
        let ca = self.ca_steady(phi, z);
        let mut y = [0.0; MAX_STATE];
        y[..6].copy_from_slice(&[phi, m, h, n, z, ca]);
        y
    }

    /// Rest: the lowest zero with positive slope of the steady-state current
    /// `I_ion(φ, m∞, h∞, n∞)` in [−120, 0] mV, then z = z∞, Ca = steady Ca. (Stability of
    /// the full system at that point is checked in the tests by perturbation.)
    fn compute_rest(&self) -> Result<[f64; MAX_STATE], String> {
        let i_ss = |phi: f64| self.i_ion(&self.steady_state_at(phi));
        let phi = find_rest(i_ss, -120.0, 0.0, 0.25)
            .ok_or_else(|| "smooth_muscle: no resting potential in [−120, 0] mV".to_string())?;
        Ok(self.steady_state_at(phi))
    }

    #[inline]
    fn conductances(&self, y: &[f64; MAX_STATE]) -> (f64, f64) {
        let (m, h, n) = (y[idx::M], y[idx::H], y[idx::N]);
        let n2 = n * n;
        (self.p.g_na * m * m * m * h, self.p.g_k * n2 * n2)
    }
}

impl Default for SmoothMuscle {
    fn default() -> Self {
        Self::new(SmoothMuscleParams::default())
            .expect("default smooth-muscle parameters are valid")
    }
}

impl CellModel for SmoothMuscle {
    fn name(&self) -> &'static str {
        "smooth_muscle"
    }
    fn n_state(&self) -> usize {
        6
    }
    fn state_names(&self) -> &'static [&'static str] {
        &["phi", "m", "h", "n", "z", "ca"]
    }
    fn state_units(&self) -> &'static [&'static str] {
        &["mV", "1", "1", "1", "1", "uM"]
    }
    fn resting_state(&self) -> [f64; MAX_STATE] {
        self.rest
    }

    fn rhs(&self, y: &[f64; MAX_STATE], i_stim: f64, dy: &mut [f64; MAX_STATE]) {
        let phi = y[idx::PHI];
        let r = self.rates(phi);
        dy[idx::PHI] = (-self.i_ion(y) + i_stim) / self.p.c_m;
        dy[idx::M] = r.alpha_m * (1.0 - y[idx::M]) - r.beta_m * y[idx::M];
        dy[idx::H] = r.alpha_h * (1.0 - y[idx::H]) - r.beta_h * y[idx::H];
        dy[idx::N] = r.alpha_n * (1.0 - y[idx::N]) - r.beta_n * y[idx::N];
        dy[idx::Z] = (self.z_inf(phi) - y[idx::Z]) / self.p.tau_z;
        dy[idx::CA] = self.ca_influx(phi, y[idx::Z], y[idx::CA]) - self.p.k_ca_out * y[idx::CA];
    }

    #[inline]
    fn step(&self, y: &mut [f64; MAX_STATE], dt: f64, i_stim: f64) {
        let p = &self.p;
        let phi = y[idx::PHI];
        let z = y[idx::Z];
        let ca = y[idx::CA];
        let r = self.rates(phi);
        let (g_na, g_k) = self.conductances(y);
        let g = g_na + g_k + p.g_cl;
        let g_e = g_na * p.phi_na + g_k * p.phi_k + p.g_cl * p.phi_cl;

        // Calcium: linearly implicit Euler with J ≥ −∂f/∂Ca (see module docs).
        let drive = p.phi_ca - phi;
        let inv = 1.0 / (1.0 + p.zeta * ca);
        let influx = p.k_ca_in * z * drive * inv;
        let f = influx - p.k_ca_out * ca;
        let jac = p.k_ca_out + p.k_ca_in * z * drive.max(0.0) * p.zeta * inv * inv;
        y[idx::CA] = (ca + dt * f / (1.0 + dt * jac)).max(0.0);

        y[idx::PHI] = phi_exponential(phi, g, g_e, i_stim, p.c_m, dt);
        y[idx::M] = rush_larsen(y[idx::M], r.alpha_m, r.beta_m, dt);
        y[idx::H] = rush_larsen(y[idx::H], r.alpha_h, r.beta_h, dt);
        y[idx::N] = rush_larsen(y[idx::N], r.alpha_n, r.beta_n, dt);
        y[idx::Z] = relax_exact(z, self.z_inf(phi), p.tau_z, dt);
    }

    #[inline]
    fn i_ion(&self, y: &[f64; MAX_STATE]) -> f64 {
        let p = &self.p;
        let phi = y[idx::PHI];
        let (g_na, g_k) = self.conductances(y);
        g_na * (phi - p.phi_na) + g_k * (phi - p.phi_k) + p.g_cl * (phi - p.phi_cl)
    }

    fn c_m(&self) -> f64 {
        self.p.c_m
    }

    fn dt_max_hint(&self) -> f64 {
        0.05
    }

    fn current_names(&self) -> &'static [&'static str] {
        &["i_na", "i_k", "i_cl", "i_ion", "j_ca"]
    }
    fn current_units(&self) -> &'static [&'static str] {
        &["uA/cm2", "uA/cm2", "uA/cm2", "uA/cm2", "uM/ms"]
    }
    /// `i_na, i_k, i_cl, i_ion` (µA/cm²) and `j_ca`, the calcium influx term of eq 8
    /// (µM/ms).
    fn eval_currents(&self, y: &[f64; MAX_STATE], out: &mut [f64; MAX_CURRENTS]) {
        let p = &self.p;
        let phi = y[idx::PHI];
        let (g_na, g_k) = self.conductances(y);
        out[0] = g_na * (phi - p.phi_na);
        out[1] = g_k * (phi - p.phi_k);
        out[2] = p.g_cl * (phi - p.phi_cl);
        out[3] = out[0] + out[1] + out[2];
        out[4] = self.ca_influx(phi, y[idx::Z], y[idx::CA]);
    }
}
