//! The paper's Hodgkin–Huxley-type smooth-muscle cell (eqs 12–13), with the slow
//! calcium-channel gate z (eq 9) and free cytosolic calcium (eq 8).
//!
//! # Equations (as implemented; modern sign convention, docs/paper-notes.md §1.5–1.7)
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
//! Corrections of the printed eq 13 (docs/paper-notes.md §1.5): the modern convention (α_m, α_n increase
//! with depolarisation), β_m with the minus sign and the `/38` bracket, β_n with `/80`
//! instead of a slope of 1/mV, and separate offsets for α_h and β_h (and, for symmetry,
//! for every rate). The rate coefficients (0.005, 0.2, 0.014, …) are the printed ones, in
//! 1/ms. The removable singularities of α_m, α_n go through [`super::cell::vtrap`].
//!
//! **Units of eq 8** (docs/paper-notes.md §1.7): the paper's calcium equation reads in 1/s — influx
//! coefficient 0.2 µM/(s·mV), loss rate 0.3 s⁻¹ (= Plant's ρ = 0.0003 ms⁻¹). Internally
//! time is ms, so the printed values are `k_ca_in = 0.2e-3 µM/(ms·mV)` and
//! `k_ca_out = 0.3e-3 ms⁻¹`; τ_z is stored in ms. Calcium does not feed back on φ in the
//! paper's model (no Ca current in eq 12): it is driven by φ through z and read by the
//! active force (eq 7).
//!
//! # Calibration (details and numbers: `docs/cell-calibration.md`)
//!
//! The defaults make an excitable, monostable cell: rest −84.0 mV with [Ca²⁺] = 0.076 µM
//! (below the 0.1 µM force threshold), a sharp threshold of 18.9 µA/cm² for 5 ms pulses,
//! spikes of 65–70 mV above rest for 1.03–1.6 × threshold (68.0 mV for the calibrated
//! impulse [`calibrated_impulse`]), and [Ca²⁺] ≈ 0.99 µM, 0.4 s after the last of the five
//! impulses of [`calibrated_train`]; Ca stays above 0.1 µM for ≈ 13 s.
//! Printed values kept: all rate coefficients of eq 13, eq 9 (s_z, φ_z), eq 8's loss rate.
//! Changed, with the reasons in the doc: the influx coefficient (0.060 instead of
//! 0.2 µM/(s·mV)) and ζ (0.5 µM⁻¹); with the printed 0.2 no ζ, φ_Ca, τ_z meets both calcium
//! targets unless the rest is below ≈ −89 mV.
//!
//! # Step scheme ([`CellModel::step`])
//!
//! A Lie splitting of two sub-flows, in this order:
//! 1. φ frozen at φ_n: m, h, n by Rush–Larsen (exact), z by its exact relaxation toward
//!    z∞(φ_n), and Ca by one linearly implicit (Rosenbrock–Euler) step
//!    `Ca_{n+1} = Ca_n + dt f / (1 + dt J)`,
//!    `J = k_out + k_in z ζ (φ_Ca − φ)⁺/(1 + ζ Ca)² ≥ −∂f/∂Ca` (z, Ca at the step's start):
//!    first order, unconditionally stable and positivity preserving — the Ca equation is
//!    stiff only through ζ (for ζ = 100 µM⁻¹ forward Euler would need dt < 0.5 ms);
//! 2. gates frozen at their new values: φ by the exact solution of the then linear
//!    membrane equation ([`super::cell::phi_exponential`]).
//!
//! Unconditionally stable. Since sub-flow 1 leaves φ unchanged and sub-flow 2 is exact,
//! the splitting is conjugate to a Strang splitting and φ is second-order accurate
//! (measured order 2.0, see the tests and [`super::cell`]); gates, z and Ca are first
//! order. Ca does not feed back on φ, so its first-order update does not spoil φ.

use super::cell::{
    find_rest, phi_exponential, relax_exact, rush_larsen, vtrap, CellError, CellModel, GateRates,
    MAX_CURRENTS, MAX_STATE,
};
use super::lut::{self, StepTable, StepTables, MAX_COLUMNS};
use super::single_cell::StimulusTrain;
use crate::params::{Checks, ParamErrors};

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
    /// Time scale s of the membrane kinetics (1): every rate of eq 13 and every ionic
    /// conductance of eq 12 is divided by s, so without stimulus and diffusion the cell's
    /// trajectory is exactly φ(t) = φ₁(t/s) (same rest, same spike, s times slower). In a
    /// tissue, CV ∝ √(D/s) and the front width ∝ √(D s). Eqs 8–9 (z, Ca) are not scaled.
    pub time_scale: f64,
}

impl Default for SmoothMuscleParams {
    /// The calibrated default set. How each value was chosen, and what it gives, is in
    /// `docs/cell-calibration.md`; in short: the rate offsets and conductances make an
    /// excitable, monostable cell whose spike rises 65–70 mV above a −84 mV rest, and the
    /// calcium constants keep the resting [Ca²⁺] at 0.076 µM while five spikes at 5 Hz
    /// raise it to ≈ 1.0 µM. Values printed in the paper are kept where they exist
    /// (rate coefficients, eq 9's s_z and φ_z, eq 8's loss rate).
    fn default() -> Self {
        Self {
            c_m: 1.0,           // µF/cm², docs/paper-notes.md §4
            g_na: 31.0,         // mS/cm², calibrated: spike 65–70 mV above rest
            g_k: 23.0,          // mS/cm², calibrated with g_na (repolarisation, monostability)
            g_cl: 0.32,         // mS/cm², calibrated: membrane time constant ≈ 3 ms at rest
            phi_na: 60.0,       // mV, docs/paper-notes.md §4
            phi_k: -90.0,       // mV, Nernst at 37 °C for [K]o 4.5 mM, [K]i 140 mM
            phi_cl: -84.0,      // mV, calibrated: sets the rest at −84.0 mV (Ca constraint)
            phi_alpha_m: -40.0, // mV, docs/paper-notes.md §4 (HH value)
            phi_beta_m: -65.0,  // mV, docs/paper-notes.md §4 (HH value)
            phi_alpha_h: -73.0, // mV, calibrated
            phi_beta_h: -31.0,  // mV, calibrated
            phi_alpha_n: -66.0, // mV, calibrated
            phi_beta_n: -76.0,  // mV, calibrated
            phi_z: -42.0,       // mV, printed in eq 9
            s_z: 0.15,          // 1/mV, printed in eq 9
            tau_z: 200.0, // ms, calibrated (paper-notes §4 range 0.2–5 s; shortest → sharpest train response)
            phi_ca: 130.0, // mV, Nernst at 37 °C for 2 mM / 0.1 µM (paper-notes §4: 100–140)
            zeta: 0.5,    // 1/µM, calibrated (half-inhibition at 2 µM)
            k_ca_in: 6.0e-5, // µM/(ms·mV) = 0.060 µM/(s·mV), calibrated (paper 0.2, see docs)
            k_ca_out: 3.0e-4, // 1/ms = 0.3 s⁻¹, printed in eq 8
            time_scale: 1.0, // the printed rates in 1/ms
        }
    }
}

/// The calibrated pacemaker impulse: 22 µA/cm² for 5 ms (≈ 1.18 × the 5 ms threshold)
/// at t = 10 ms.
pub fn calibrated_impulse() -> StimulusTrain {
    StimulusTrain::single(22.0, 5.0, 10.0)
}

/// The calibrated pacemaker train of the paper's §5.2: n = 5 calibrated impulses at
/// 5 Hz (period 200 ms) from t = 10 ms, i.e. five spikes within 0.8 s.
pub fn calibrated_train() -> StimulusTrain {
    StimulusTrain {
        amplitude: 22.0,
        duration: 5.0,
        count: 5,
        period: 200.0,
        start: 10.0,
    }
}

impl SmoothMuscleParams {
    /// Check every field: each failure names the field, its value and the allowed range.
    pub fn validate(&self) -> Result<(), ParamErrors> {
        let mut c = Checks::new();
        super::cell::check_membrane(&mut c, self.c_m, self.g_na, self.g_k);
        c.require("g_cl", self.g_cl, self.g_cl > 0.0, "must be > 0 (mS/cm²)");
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
            c.within(k, v, -200.0, 200.0, " mV");
        }
        c.require(
            "s_z",
            self.s_z,
            self.s_z > 0.0 && self.s_z <= 10.0,
            "must be in (0, 10] 1/mV",
        )
        .require("tau_z", self.tau_z, self.tau_z > 0.0, "must be > 0 (ms)")
        .require("zeta", self.zeta, self.zeta >= 0.0, "must be ≥ 0 (1/µM)")
        .require(
            "k_ca_in",
            self.k_ca_in,
            self.k_ca_in >= 0.0,
            "must be ≥ 0 (µM/(ms·mV))",
        )
        .require(
            "k_ca_out",
            self.k_ca_out,
            self.k_ca_out > 0.0,
            "must be > 0 (1/ms)",
        )
        .require(
            "time_scale",
            self.time_scale,
            self.time_scale > 0.0 && self.time_scale <= 1000.0,
            "must be in (0, 1000]",
        );
        c.finish()
    }
}

/// The smooth-muscle cell with its parameters and its resting state. Build with
/// [`SmoothMuscle::new`]. State: `[phi (mV), m, h, n, z, ca (µM)]`.
#[derive(Debug, Clone, PartialEq)]
pub struct SmoothMuscle {
    p: SmoothMuscleParams,
    /// 1/s, the rate and conductance factor of [`SmoothMuscleParams::time_scale`].
    inv_s: f64,
    rest: [f64; MAX_STATE],
    /// Lookup tables of the gate and z updates, per step length (none unless prepared).
    tables: StepTables,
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
    /// The φ-frozen sub-flow of a step: gates (Rush–Larsen), z (exact) and Ca²⁺ (linearly
    /// implicit Euler with J ≥ −∂f/∂Ca, see module docs) with φ held at its current value.
    #[inline]
    fn phi_frozen_flow(&self, y: &mut [f64; MAX_STATE], dt: f64) {
        let p = &self.p;
        let phi = y[idx::PHI];
        let z = y[idx::Z];
        let ca = y[idx::CA];
        let mut c = [0.0; MAX_COLUMNS];
        if self.tables.get(dt).is_some_and(|t| t.lookup(phi, &mut c)) {
            y[idx::M] = c[0] + c[1] * y[idx::M];
            y[idx::H] = c[2] + c[3] * y[idx::H];
            y[idx::N] = c[4] + c[5] * y[idx::N];
            y[idx::Z] = c[6] + c[7] * z;
        } else {
            let r = self.rates(phi);
            y[idx::M] = rush_larsen(y[idx::M], r.alpha_m, r.beta_m, dt);
            y[idx::H] = rush_larsen(y[idx::H], r.alpha_h, r.beta_h, dt);
            y[idx::N] = rush_larsen(y[idx::N], r.alpha_n, r.beta_n, dt);
            y[idx::Z] = relax_exact(z, self.z_inf(phi), p.tau_z, dt);
        }
        let drive = p.phi_ca - phi;
        let inv = 1.0 / (1.0 + p.zeta * ca);
        let f = p.k_ca_in * z * drive * inv - p.k_ca_out * ca;
        let jac = p.k_ca_out + p.k_ca_in * z * drive.max(0.0) * p.zeta * inv * inv;
        y[idx::CA] = (ca + dt * f / (1.0 + dt * jac)).max(0.0);
    }

    /// The gates-frozen sub-flow: φ, exactly, with the current conductances.
    #[inline]
    fn phi_flow(&self, y: &mut [f64; MAX_STATE], dt: f64, i_stim: f64) {
        let p = &self.p;
        let (g_na, g_k) = self.conductances(y);
        let g_cl = self.g_leak();
        let g = g_na + g_k + g_cl;
        let g_e = g_na * p.phi_na + g_k * p.phi_k + g_cl * p.phi_cl;
        y[idx::PHI] = phi_exponential(y[idx::PHI], g, g_e, i_stim, p.c_m, dt);
    }

    /// Validate the parameters and compute the resting state.
    pub fn new(p: SmoothMuscleParams) -> Result<Self, CellError> {
        p.validate()?;
        let mut m = Self {
            p,
            inv_s: 1.0 / p.time_scale,
            rest: [0.0; MAX_STATE],
            tables: StepTables::default(),
        };
        m.rest = m.compute_rest()?;
        Ok(m)
    }

    /// The parameters.
    pub fn params(&self) -> &SmoothMuscleParams {
        &self.p
    }

    /// All six rates (1/ms) at potential `phi` (mV), eq 13 corrected, divided by the
    /// time scale s.
    #[inline]
    pub fn rates(&self, phi: f64) -> GateRates {
        let p = &self.p;
        let k = self.inv_s;
        GateRates {
            // 0.005 (φ−φ_αm)/[1−e^{−0.1(φ−φ_αm)}] = 0.05 vtrap(0.1(φ−φ_αm))
            alpha_m: k * 0.05 * vtrap(0.1 * (phi - p.phi_alpha_m)),
            beta_m: k * 0.2 * (-(phi - p.phi_beta_m) * (1.0 / 38.0)).exp(),
            alpha_h: k * 0.014 * (-(phi - p.phi_alpha_h) * 0.05).exp(),
            beta_h: k * 0.2 / (1.0 + (-0.2 * (phi - p.phi_beta_h)).exp()),
            // 0.006 (φ−φ_αn)/[1−e^{−0.1(φ−φ_αn)}] = 0.06 vtrap(0.1(φ−φ_αn))
            alpha_n: k * 0.06 * vtrap(0.1 * (phi - p.phi_alpha_n)),
            beta_n: k * 0.75 * (-(phi - p.phi_beta_n) * 0.0125).exp(),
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
    fn compute_rest(&self) -> Result<[f64; MAX_STATE], CellError> {
        let i_ss = |phi: f64| self.i_ion(&self.steady_state_at(phi));
        let phi = find_rest(i_ss, -120.0, 0.0, 0.25).ok_or(CellError::NoRest {
            model: "smooth-muscle",
            lo: -120.0,
            hi: 0.0,
        })?;
        Ok(self.steady_state_at(phi))
    }

    /// The sodium and potassium conductances (mS/cm²), divided by the time scale s.
    #[inline]
    fn conductances(&self, y: &[f64; MAX_STATE]) -> (f64, f64) {
        let (m, h, n) = (y[idx::M], y[idx::H], y[idx::N]);
        let n2 = n * n;
        let k = self.inv_s;
        (k * self.p.g_na * m * m * m * h, k * self.p.g_k * n2 * n2)
    }

    /// The leak conductance (mS/cm²), divided by the time scale s.
    #[inline]
    fn g_leak(&self) -> f64 {
        self.inv_s * self.p.g_cl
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
        "smooth-muscle"
    }
    fn n_state(&self) -> usize {
        6
    }
    fn state_names(&self) -> &'static [&'static str] {
        &["phi", "m", "h", "n", "z", "ca"]
    }
    fn state_units(&self) -> &'static [&'static str] {
        &["mV", "1", "1", "1", "1", "µM"]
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
        // 1. The φ-frozen sub-flow with φ = φ_n, 2. φ with the updated conductances.
        self.phi_frozen_flow(y, dt);
        self.phi_flow(y, dt, i_stim);
    }

    #[inline]
    fn step_adjoint(&self, y: &mut [f64; MAX_STATE], dt: f64, i_stim: f64) {
        self.phi_flow(y, dt, i_stim);
        self.phi_frozen_flow(y, dt);
    }

    /// Tables over −150 … 150 mV at 0.05 mV (6000 rows of the (a, b) pairs of m, h, n, z).
    fn prepare_step_tables(&mut self, dts: &[f64]) {
        for &dt in dts {
            let ez = (-dt / self.p.tau_z).exp();
            let t = StepTable::build(dt, lut::V_MIN, lut::V_MAX, lut::DV, 8, |v| {
                let mut c = lut::hh_gate_columns(&self.rates(v), dt);
                (c[6], c[7]) = (self.z_inf(v) * (1.0 - ez), ez);
                c
            });
            self.tables.insert(t);
        }
    }

    #[inline]
    fn i_ion(&self, y: &[f64; MAX_STATE]) -> f64 {
        let p = &self.p;
        let phi = y[idx::PHI];
        let (g_na, g_k) = self.conductances(y);
        g_na * (phi - p.phi_na) + g_k * (phi - p.phi_k) + self.g_leak() * (phi - p.phi_cl)
    }

    fn c_m(&self) -> f64 {
        self.p.c_m
    }

    /// 0.25 ms: over the calibrated spike the max |φ error| is 0.03 mV and the max |Ca
    /// error| 3e-4 µM (errors 0.43 mV / 1.2e-3 µM at 1 ms, 0.09 mV at 0.5 ms). The spike
    /// is slow (upstroke ≈ 10 ms), so the cell itself allows far larger steps than HH.
    /// With a time scale s the same accuracy holds at s × 0.25 ms.
    fn dt_max_hint(&self) -> f64 {
        0.25 * self.p.time_scale
    }

    fn current_names(&self) -> &'static [&'static str] {
        &["i_na", "i_k", "i_cl", "i_ion", "j_ca"]
    }
    fn current_units(&self) -> &'static [&'static str] {
        &["µA/cm²", "µA/cm²", "µA/cm²", "µA/cm²", "µM/ms"]
    }
    /// `i_na, i_k, i_cl, i_ion` (µA/cm²) and `j_ca`, the calcium influx term of eq 8
    /// (µM/ms).
    fn eval_currents(&self, y: &[f64; MAX_STATE], out: &mut [f64; MAX_CURRENTS]) {
        let p = &self.p;
        let phi = y[idx::PHI];
        let (g_na, g_k) = self.conductances(y);
        out[0] = g_na * (phi - p.phi_na);
        out[1] = g_k * (phi - p.phi_k);
        out[2] = self.g_leak() * (phi - p.phi_cl);
        out[3] = out[0] + out[1] + out[2];
        out[4] = self.ca_influx(phi, y[idx::Z], y[idx::CA]);
    }
}

#[cfg(test)]
mod tests {
    use super::super::single_cell::{reference, simulate, simulate_from, StimulusTrain, Trace};
    use super::*;

    fn model() -> SmoothMuscle {
        SmoothMuscle::default()
    }

    fn depol(tr: &Trace) -> f64 {
        let phi = tr.column("phi").unwrap();
        phi.iter().cloned().fold(f64::MIN, f64::max) - phi[0]
    }

    /// Peak depolarisation above rest for one 5 ms pulse (production stepper, dt 0.01 ms).
    fn depol_5ms(m: &SmoothMuscle, amp: f64) -> f64 {
        depol(&simulate(
            m,
            &StimulusTrain::single(amp, 5.0, 10.0),
            0.01,
            120.0,
            1,
        ))
    }

    /// Threshold amplitude of a 5 ms pulse (criterion: depolarisation > 55 mV).
    fn threshold_5ms(m: &SmoothMuscle) -> f64 {
        let (mut lo, mut hi) = (5.0, 40.0);
        for _ in 0..30 {
            let mid = 0.5 * (lo + hi);
            if depol_5ms(m, mid) > 55.0 {
                hi = mid
            } else {
                lo = mid
            }
        }
        hi
    }

    #[test]
    fn rates_are_finite_positive_and_continuous_at_the_singular_points() {
        let m = model();
        let p = *m.params();
        for i in -3000..=2000 {
            let phi = i as f64 * 0.05;
            let r = m.rates(phi);
            for v in [
                r.alpha_m, r.beta_m, r.alpha_h, r.beta_h, r.alpha_n, r.beta_n,
            ] {
                assert!(v.is_finite() && v > 0.0, "φ = {phi}: {r:?}");
            }
            let z = m.z_inf(phi);
            assert!(
                z > 0.0 && z < 1.0 || (phi > 50.0 && z == 1.0),
                "z∞({phi}) = {z}"
            );
        }
        let d = 1e-9;
        let am = |x: f64| m.rates(x).alpha_m;
        let an = |x: f64| m.rates(x).alpha_n;
        let (x, y) = (p.phi_alpha_m, p.phi_alpha_n);
        assert!(
            (am(x) - 0.05).abs() < 1e-16,
            "α_m at its singular point: {}",
            am(x)
        );
        assert!(
            (an(y) - 0.06).abs() < 1e-16,
            "α_n at its singular point: {}",
            an(y)
        );
        // slope at the singular point is 0.05·0.1/2 (α_m), 0.06·0.1/2 (α_n)
        assert!((am(x + d) - am(x - d) - 2.0 * d * 0.0025).abs() < 1e-16);
        assert!((an(y + d) - an(y - d) - 2.0 * d * 0.003).abs() < 1e-16);
        // closed form away from the singular point
        let phi = -20.0;
        let closed = 0.005 * (phi - x) / (1.0 - (-0.1 * (phi - x)).exp());
        assert!((am(phi) - closed).abs() < 1e-15);
    }

    #[test]
    fn calcium_steady_state_solves_eq_8() {
        let m = model();
        for (phi, z) in [(-84.0, 0.0018), (-20.0, 0.5), (0.0, 1.0)] {
            let ca = m.ca_steady(phi, z);
            let f = m.ca_influx(phi, z, ca) - m.params().k_ca_out * ca;
            assert!(f.abs() < 1e-15, "residual {f} at φ = {phi}");
        }
        let lin = SmoothMuscle::new(SmoothMuscleParams {
            zeta: 0.0,
            ..Default::default()
        })
        .unwrap();
        let p = lin.params();
        let ca = lin.ca_steady(-50.0, 0.3);
        assert!((ca - p.k_ca_in * 0.3 * (p.phi_ca + 50.0) / p.k_ca_out).abs() < 1e-12);
    }

    #[test]
    fn rest_is_a_stable_fixed_point_and_the_only_equilibrium() {
        let m = model();
        let y = m.resting_state();
        assert!((y[idx::PHI] + 84.0).abs() < 0.05, "rest {}", y[0]);
        let mut dy = [0.0; MAX_STATE];
        m.rhs(&y, 0.0, &mut dy);
        assert!(dy.iter().all(|v| v.abs() < 1e-12), "rhs at rest {dy:?}");
        // Monostable: the steady-state current has a single zero in [−120, 60] mV, and it
        // is outward (positive) everywhere above rest, so no depolarised state exists.
        let mut zeros = 0;
        let mut prev = m.i_ion(&m.steady_state_at(-120.0));
        for i in 1..=1800 {
            let phi = -120.0 + i as f64 * 0.1;
            let cur = m.i_ion(&m.steady_state_at(phi));
            if cur.signum() != prev.signum() {
                zeros += 1;
            }
            if phi > y[0] + 0.5 {
                assert!(cur > 0.0, "I_ss({phi}) = {cur}: not outward");
            }
            if phi > y[0] + 5.0 {
                assert!(cur > 1.0, "I_ss({phi}) = {cur}: not clearly outward");
            }
            prev = cur;
        }
        assert_eq!(zeros, 1);
        // A subthreshold perturbation of every variable decays.
        let mut z = y;
        z[idx::PHI] += 5.0;
        z[idx::H] -= 0.05;
        z[idx::Z] += 0.01;
        z[idx::CA] += 0.05;
        let tr = simulate_from(&m, z, &StimulusTrain::default(), 0.05, 40_000.0, 800_000);
        let end: Vec<f64> = tr
            .columns
            .iter()
            .take(6)
            .map(|c| *c.last().unwrap())
            .collect();
        for k in 0..6 {
            assert!(
                (end[k] - y[k]).abs() < 1e-5 * (1.0 + y[k].abs()),
                "state {k}: {} vs {}",
                end[k],
                y[k]
            );
        }
        // ... and the perturbed φ stays subthreshold.
        let phi_max = simulate_from(&m, z, &StimulusTrain::default(), 0.05, 100.0, 1)
            .column("phi")
            .unwrap()
            .iter()
            .cloned()
            .fold(f64::MIN, f64::max);
        assert!(phi_max < y[0] + 5.01);
    }

    /// The calibration claims, on the high-accuracy reference solution of the ODEs.
    #[test]
    fn calibration_rest_impulse_and_train() {
        let m = model();
        let rest = m.resting_state();
        assert!(
            rest[idx::CA] < 0.1,
            "resting Ca {} must be below the 0.1 µM force threshold",
            rest[idx::CA]
        );
        assert!(
            (rest[idx::CA] - 0.076).abs() < 0.004,
            "resting Ca {}",
            rest[idx::CA]
        );

        let (tr, _) = reference(&m, &calibrated_impulse(), 150.0, 0.01, 1e-10, 1e-12);
        let d = depol(&tr);
        assert!((65.0..=70.0).contains(&d), "impulse depolarisation {d}");
        let phi = tr.column("phi").unwrap();
        assert!(
            (phi.last().unwrap() - rest[0]).abs() < 0.05,
            "back at rest after the spike"
        );

        let train = calibrated_train();
        let (tr, _) = reference(&m, &train, 3000.0, 0.1, 1e-10, 1e-12);
        let ca = tr.column("ca").unwrap();
        let (i_pk, ca_pk) = ca
            .iter()
            .enumerate()
            .fold((0, 0.0), |b, (i, &c)| if c > b.1 { (i, c) } else { b });
        assert!(
            (0.9..=1.1).contains(&ca_pk),
            "Ca peak after the n = 5 train: {ca_pk}"
        );
        let t_pk = tr.t[i_pk];
        assert!(
            t_pk > 810.0 && t_pk < 1500.0,
            "Ca peaks after the last impulse: t = {t_pk}"
        );
        // each of the five impulses fires a full spike
        let phi = tr.column("phi").unwrap();
        for k in 0..5 {
            let t0 = train.start + k as f64 * train.period;
            let pk =
                tr.t.iter()
                    .zip(phi)
                    .filter(|(t, _)| **t >= t0 && **t < t0 + train.period)
                    .map(|(_, p)| *p)
                    .fold(f64::MIN, f64::max);
            assert!(
                pk - rest[0] > 60.0,
                "impulse {k}: depolarisation {}",
                pk - rest[0]
            );
        }
        // the production stepper at dt = 0.02 ms reproduces the peak within 1 %
        let tr2 = simulate(&m, &train, 0.02, 3000.0, 5);
        let ca2 = tr2
            .column("ca")
            .unwrap()
            .iter()
            .cloned()
            .fold(0.0, f64::max);
        assert!(
            (ca2 / ca_pk - 1.0).abs() < 0.01,
            "stepper {ca2} vs reference {ca_pk}"
        );
        // calcium relaxes back below the force threshold (loss rate 0.3 s⁻¹: ≈ 13 s)
        let tr3 = simulate(&m, &train, 0.05, 20_000.0, 100);
        let ca3 = tr3.column("ca").unwrap();
        assert!(
            *ca3.last().unwrap() < 0.1,
            "Ca after 20 s: {}",
            ca3.last().unwrap()
        );
        let t_above = tr3
            .t
            .iter()
            .zip(ca3)
            .filter(|(_, c)| **c >= 0.1)
            .map(|(t, _)| *t)
            .fold(0.0, f64::max);
        assert!(
            t_above > 8_000.0,
            "active force lasts seconds (paper §5.2): Ca ≥ 0.1 until {t_above} ms"
        );
    }

    #[test]
    fn threshold_and_graded_table() {
        let m = model();
        let th = threshold_5ms(&m);
        assert!((17.5..20.0).contains(&th), "5 ms threshold {th}");
        // Sharp threshold: 3 % below fails, 3 % above fires a full spike.
        let below = depol_5ms(&m, 0.97 * th);
        let above = depol_5ms(&m, 1.03 * th);
        assert!(below < 50.0 && above > 65.0, "{below} / {above}");
        // Suprathreshold pulses up to 1.6 × threshold give 65–70 mV.
        for f in [1.03, 1.1, 1.2, 1.3, 1.4, 1.5, 1.6] {
            let d = depol_5ms(&m, f * th);
            assert!((65.0..=70.0).contains(&d), "{f} × threshold: {d}");
        }
        // Subthreshold responses are graded and well below the spike.
        assert!(depol_5ms(&m, 10.0) < 30.0);
    }

    /// Max |φ error| of the production stepper against the DP5(4) reference over the
    /// calibrated action potential, compared every `sample` ms (a multiple of every dt).
    fn sm_errors(dts: &[f64], sample: f64) -> Vec<f64> {
        let m = model();
        let stim = calibrated_impulse();
        crate::electro::single_cell::phi_errors(&m, &stim, 80.0, sample, dts)
    }

    #[test]
    fn rush_larsen_converges_over_the_calibrated_spike() {
        let dts = [0.04, 0.02, 0.01, 0.005];
        let e = sm_errors(&dts, 0.04);
        let orders: Vec<f64> = e.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
        eprintln!(
            "smooth muscle: dt {dts:?} → max|φ err| {:?} mV, orders {orders:.3?}",
            e.iter().map(|v| format!("{v:.3e}")).collect::<Vec<_>>()
        );
        for (i, p) in orders.iter().enumerate() {
            assert!(
                *p >= 0.9,
                "order {p} between dt = {} and {}",
                dts[i],
                dts[i + 1]
            );
        }
        assert!(
            orders.iter().all(|p| *p > 1.8),
            "φ is second order: {orders:?}"
        );
        // Large steps: dt_max_hint's claim (≤ 0.05 mV at 0.25 ms) and dt = 1 ms.
        let e_big = sm_errors(&[1.0, 0.5, model().dt_max_hint()], 1.0);
        eprintln!(
            "smooth muscle: dt [1.0, 0.5, 0.25] → max|φ err| {:?} mV",
            e_big.iter().map(|v| format!("{v:.3e}")).collect::<Vec<_>>()
        );
        assert!(e_big[2] < 0.05 && e_big[0] < 1.0, "{e_big:?}");
    }

    #[test]
    fn large_steps_stay_bounded_and_physical() {
        for zeta in [0.5, 100.0] {
            let m = SmoothMuscle::new(SmoothMuscleParams {
                zeta,
                ..Default::default()
            })
            .unwrap();
            for dt in [0.5, 2.0, 10.0] {
                let mut y = m.resting_state();
                let n = (3000.0 / dt) as usize;
                for k in 0..n {
                    let t = k as f64 * dt;
                    m.step(&mut y, dt, calibrated_train().mean_current(t, t + dt));
                    assert!(
                        y[0].is_finite() && (-95.0..61.0).contains(&y[0]),
                        "dt {dt}: {y:?}"
                    );
                    assert!(
                        y[1..5].iter().all(|g| (0.0..=1.0).contains(g)),
                        "dt {dt}: {y:?}"
                    );
                    assert!(y[idx::CA] >= 0.0 && y[idx::CA] < 50.0, "dt {dt}: {y:?}");
                }
            }
        }
    }

    #[test]
    fn currents_sum_to_i_ion_and_drive_phi() {
        let m = model();
        let mut y = m.resting_state();
        y[idx::PHI] = -30.0;
        y[idx::M] = 0.5;
        y[idx::N] = 0.3;
        y[idx::Z] = 0.2;
        let cur = m.currents(&y);
        let names: Vec<_> = cur.iter().map(|c| c.0).collect();
        assert_eq!(names, ["i_na", "i_k", "i_cl", "i_ion", "j_ca"]);
        assert_eq!(cur[4].1, "µM/ms");
        let sum = cur[0].2 + cur[1].2 + cur[2].2;
        assert!((sum - m.i_ion(&y)).abs() < 1e-12 && (cur[3].2 - sum).abs() < 1e-12);
        let mut dy = [0.0; MAX_STATE];
        m.rhs(&y, 3.0, &mut dy);
        assert!((dy[0] - (3.0 - sum) / m.c_m()).abs() < 1e-12);
        assert!((dy[idx::CA] - (cur[4].2 - m.params().k_ca_out * y[idx::CA])).abs() < 1e-15);
    }

    /// `time_scale = s` is an exact rescaling of time for φ and the gates: with the
    /// stimulus scaled to amplitude/s over s × its duration and the step s × dt, the
    /// discrete φ trajectory is the s = 1 one (Rush–Larsen and the exact φ update are
    /// invariant). z and Ca (eqs 8–9) are not scaled, so they differ: with the same
    /// impulse stretched 4×, Ca takes in more (longer time above φ_z).
    #[test]
    fn time_scale_is_an_exact_rescaling_of_the_membrane_kinetics() {
        let one = model();
        let s = 4.0;
        let slow = SmoothMuscle::new(SmoothMuscleParams {
            time_scale: s,
            ..Default::default()
        })
        .unwrap();
        assert_eq!(slow.resting_state(), one.resting_state());
        let a = simulate(
            &one,
            &StimulusTrain::single(22.0, 5.0, 10.0),
            0.05,
            120.0,
            1,
        );
        let b = simulate(
            &slow,
            &StimulusTrain::single(22.0 / s, 5.0 * s, 10.0 * s),
            0.05 * s,
            120.0 * s,
            1,
        );
        let (pa, pb) = (a.column("phi").unwrap(), b.column("phi").unwrap());
        assert_eq!(pa.len(), pb.len());
        let err = pa
            .iter()
            .zip(pb)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-9, "max |φ_s(s t) − φ_1(t)| = {err:e} mV");
        assert!(depol(&a) > 65.0, "the impulse fires: {}", depol(&a));
        for g in ["m", "h", "n"] {
            let (ga, gb) = (a.column(g).unwrap(), b.column(g).unwrap());
            let e = ga
                .iter()
                .zip(gb)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max);
            assert!(e < 1e-12, "gate {g}: {e:e}");
        }
        // The ionic current is divided by s.
        let (ia, ib) = (a.column("i_ion").unwrap(), b.column("i_ion").unwrap());
        let k = ia.iter().map(|x| x.abs()).fold(0.0, f64::max);
        let e = ia
            .iter()
            .zip(ib)
            .map(|(x, y)| (x - s * y).abs())
            .fold(0.0, f64::max);
        assert!(e < 1e-9 * k.max(1.0), "i_ion: {e:e}");
        // Calcium is not rescaled: the stretched spike lets in more.
        let ca_max = |t: &Trace| t.column("ca").unwrap().iter().cloned().fold(0.0, f64::max);
        assert!(
            ca_max(&b) > 1.5 * ca_max(&a),
            "{} vs {}",
            ca_max(&b),
            ca_max(&a)
        );
        let bad = SmoothMuscleParams {
            time_scale: 0.0,
            ..Default::default()
        };
        let e = bad.validate().unwrap_err().to_string();
        assert!(e.contains("time_scale = 0: must be in (0, 1000]"), "{e}");
        assert!((slow.dt_max_hint() - s * one.dt_max_hint()).abs() < 1e-15);
    }

    #[test]
    fn params_serde_and_validation() {
        let p: SmoothMuscleParams = serde_json::from_str(r#"{"zeta": 2.0, "tau_z": 500}"#).unwrap();
        assert_eq!(
            p,
            SmoothMuscleParams {
                zeta: 2.0,
                tau_z: 500.0,
                ..Default::default()
            }
        );
        assert!(serde_json::from_str::<SmoothMuscleParams>(r#"{"zeta_typo": 1}"#).is_err());
        let back: SmoothMuscleParams =
            serde_json::from_str(&serde_json::to_string(&p).unwrap()).unwrap();
        assert_eq!(back, p);
        SmoothMuscleParams::default().validate().unwrap();
        let bad = SmoothMuscleParams {
            g_cl: 0.0,
            tau_z: -1.0,
            phi_z: 300.0,
            ..Default::default()
        };
        let e = bad.validate().unwrap_err().to_string();
        assert!(e.contains("g_cl = 0: must be > 0 (mS/cm²)"), "{e}");
        assert!(e.contains("tau_z = -1: must be > 0 (ms)"), "{e}");
        assert!(e.contains("phi_z = 300: must be in [−200, 200] mV"), "{e}");
        assert!(SmoothMuscle::new(bad).is_err());
    }

    /// Prints the calibration tables of `docs/cell-calibration.md` (run with
    /// `cargo test --release -- --ignored --nocapture calibration_report`).
    #[test]
    #[ignore]
    fn calibration_report() {
        let m = model();
        let r = m.resting_state();
        println!(
            "rest: φ = {:.3} mV, m = {:.5}, h = {:.5}, n = {:.5}, z = {:.6}, Ca = {:.4} µM",
            r[0], r[1], r[2], r[3], r[4], r[5]
        );
        let th = threshold_5ms(&m);
        println!("threshold (5 ms pulse, dt 0.01): {th:.3} µA/cm²");
        println!("| amplitude (µA/cm², 5 ms) | peak φ (mV) | depolarisation (mV) | ∫(z∞ − z∞,rest) dt (ms) |");
        println!("|---|---|---|---|");
        let zr = m.z_inf(r[0]);
        let mut amps = vec![10.0, 0.97 * th, 1.03 * th, 20.0, 22.0, 25.0, 30.0, 50.0];
        amps.sort_by(f64::total_cmp);
        for a in amps {
            let (tr, _) = reference(
                &m,
                &StimulusTrain::single(a, 5.0, 10.0),
                150.0,
                0.01,
                1e-10,
                1e-12,
            );
            let phi = tr.column("phi").unwrap();
            let pk = phi.iter().cloned().fold(f64::MIN, f64::max);
            let zint: f64 = phi.iter().map(|&v| (m.z_inf(v) - zr) * 0.01).sum();
            println!("| {a:.2} | {pk:.2} | {:.2} | {zint:.1} |", pk - r[0]);
        }
        for period in [100.0, 150.0, 200.0, 250.0] {
            let train = StimulusTrain {
                period,
                ..calibrated_train()
            };
            let (tr, _) = reference(&m, &train, 4000.0, 0.1, 1e-10, 1e-12);
            let ca = tr.column("ca").unwrap();
            let (i, pk) = ca
                .iter()
                .enumerate()
                .fold((0, 0.0), |b, (i, &c)| if c > b.1 { (i, c) } else { b });
            let phi = tr.column("phi").unwrap();
            let spikes: Vec<String> = (0..5)
                .map(|k| {
                    let t0 = train.start + k as f64 * period;
                    let p =
                        tr.t.iter()
                            .zip(phi)
                            .filter(|(t, _)| **t >= t0 && **t < t0 + period)
                            .map(|(_, p)| *p)
                            .fold(f64::MIN, f64::max);
                    format!("{:.1}", p - r[0])
                })
                .collect();
            let t_below =
                tr.t.iter()
                    .zip(ca)
                    .filter(|(t, c)| **t > tr.t[i] && **c >= 0.1)
                    .map(|(t, _)| *t)
                    .fold(0.0, f64::max);
            println!("train period {period} ms: Ca peak {pk:.4} µM at t = {:.0} ms; spikes {}; Ca ≥ 0.1 until t = {:.0} ms (of 4000)", tr.t[i], spikes.join(" "), t_below);
        }
    }
}
