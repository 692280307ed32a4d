//! The contract between a membrane (cell) model and everything that drives it: the
//! single-cell driver ([`super::single_cell`]), the tissue stepper (operator splitting:
//! diffusion, then reaction) and the output writers.
//!
//! Units (the project's internal system): time ms, potential mV, current density µA/cm²,
//! capacitance µF/cm², conductance mS/cm², calcium µM, rates 1/ms.
//!
//! # Design
//!
//! - A state is a fixed-size array `[f64; MAX_STATE]` of which the first
//!   [`CellModel::n_state`] entries are used; entry 0 is always the membrane potential φ (mV).
//!   Fixed size keeps the hot loop free of allocation and lets the tissue store the state
//!   as a struct of arrays (one `Vec<f64>` per state variable) and gather/scatter a cell at a
//!   time.
//! - The trait is used with static dispatch (`fn f<M: CellModel>(m: &M)`), so every call in
//!   a hot loop inlines.
//! - [`CellModel::step`] is the *reaction* sub-step of an operator splitting: it advances
//!   the cell by `dt` with the applied current `i_stim` held constant over the step. The
//!   tissue passes its (diffusive + stimulus) current density as `i_stim`, or, with a
//!   Godunov/Strang splitting, 0 and handles diffusion separately.
//! - Currents for output are described by static name/unit tables and evaluated into a
//!   fixed array ([`CellModel::eval_currents`]); [`CellModel::currents`] is an allocating
//!   convenience for drivers that print a few values.
//!
//! # Why the gates are stepped before φ
//!
//! Both models split a step into two sub-flows that are each solved exactly: `A`, the
//! gates (and other slow variables) with φ frozen (Rush–Larsen), and `B`, φ with the gates
//! frozen (exponential update, [`phi_exponential`]). Taking `A` first, n steps give
//! `(B A)^n = A(−dt/2) · [A(dt/2) B(dt) A(dt/2)]^n · A(dt/2)`: the Lie splitting is conjugate
//! to the second-order Strang splitting by a half step of `A`, and `A` does not change φ.
//! Hence the recorded φ is the Strang φ — second order — and only the recorded gates are
//! off by half a gate step (first order). The other order (φ first) is conjugate by half
//! a step of the fast φ flow and is only first order: for HH-1952 at 6.3 °C and
//! dt = 0.01 ms it gives a max |φ error| of 9.6 mV over an action potential, against
//! 0.08 mV for gates-first (same cost). In a tissue stepper that adds a diffusion
//! sub-step the overall order is that of the outer splitting.
//!
//! # Sign convention
//!
//! Modern convention: φ is the absolute transmembrane potential (inside minus outside),
//! ionic currents are outward positive, and the membrane equation is
//! `C_m dφ/dt = −I_ion + i_stim`, so a positive `i_stim` depolarises (docs/paper-notes.md §1.6: only
//! `−I_ion` is physical).

/// Why a cell model could not be built from its parameters.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CellError {
    /// A parameter is out of range.
    #[error(transparent)]
    Params(#[from] crate::params::ParamErrors),
    /// The parameters give no stable resting potential.
    #[error("{model}: no resting potential in [{lo}, {hi}] mV")]
    NoRest {
        /// Model name.
        model: &'static str,
        /// Lower end of the search (mV).
        lo: f64,
        /// Upper end of the search (mV).
        hi: f64,
    },
}

/// The six opening and closing rates (1/ms) of the m, h and n gates of a
/// Hodgkin–Huxley-type cell at one potential.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GateRates {
    /// α_m.
    pub alpha_m: f64,
    /// β_m.
    pub beta_m: f64,
    /// α_h.
    pub alpha_h: f64,
    /// β_h.
    pub beta_h: f64,
    /// α_n.
    pub alpha_n: f64,
    /// β_n.
    pub beta_n: f64,
}

/// The checks every Hodgkin–Huxley-type cell shares: a positive capacitance and
/// non-negative sodium and potassium conductances.
pub(crate) fn check_membrane(c: &mut crate::params::Checks, c_m: f64, g_na: f64, g_k: f64) {
    c.require("c_m", c_m, c_m > 0.0, "must be > 0 (µF/cm²)")
        .require("g_na", g_na, g_na >= 0.0, "must be ≥ 0 (mS/cm²)")
        .require("g_k", g_k, g_k >= 0.0, "must be ≥ 0 (mS/cm²)");
}

/// Largest number of state variables of any cell model (state 0 is φ).
pub const MAX_STATE: usize = 8;
/// Largest number of named output currents of any cell model.
pub const MAX_CURRENTS: usize = 8;

/// A membrane (cell) model: ionic currents, gating and (optionally) calcium.
///
/// Implementors are plain parameter holders (`Clone + Send + Sync`), shared by all threads
/// of a tissue stepper. All methods are pure functions of their arguments.
pub trait CellModel: Sync + Send + Clone {
    /// A short identifier (e.g. `"smooth-muscle"`, `"hh1952"`: the value of `model`).
    fn name(&self) -> &'static str;

    /// Number of state variables (≤ [`MAX_STATE`]); state 0 is the membrane potential φ (mV).
    fn n_state(&self) -> usize;

    /// Names of the state variables, e.g. `["phi", "m", "h", "n", "z", "ca"]`
    /// (length [`CellModel::n_state`]).
    fn state_names(&self) -> &'static [&'static str];

    /// Units of the state variables, e.g. `["mV", "1", "1", "1", "1", "µM"]`.
    fn state_units(&self) -> &'static [&'static str];

    /// The stable resting state (each model documents how it is found). Entries beyond
    /// `n_state` are 0.
    fn resting_state(&self) -> [f64; MAX_STATE];

    /// Right-hand side `dy/dt` of the cell's ODEs (1/ms × unit of the state), with an
    /// applied current density `i_stim` (µA/cm², positive depolarises). Used by reference
    /// integrators and tests; the production path is [`CellModel::step`].
    fn rhs(&self, y: &[f64; MAX_STATE], i_stim: f64, dy: &mut [f64; MAX_STATE]);

    /// Advance the cell by `dt` (ms) with the applied current density `i_stim` (µA/cm²)
    /// held constant over the step.
    ///
    /// Contract: pure, allocation-free, at least first-order accurate in `dt` (φ is second
    /// order for the models here), and stable (no blow-up, gates stay in [0, 1]) for every
    /// `dt > 0`; accuracy, not stability, limits `dt` (see [`CellModel::dt_max_hint`]).
    /// Each model documents its scheme (Rush–Larsen for gates, rates frozen at the step's
    /// start φ, then φ with the updated gates).
    fn step(&self, y: &mut [f64; MAX_STATE], dt: f64, i_stim: f64);

    /// The adjoint of [`CellModel::step`]: its sub-flows in the reverse order (φ with the
    /// gates frozen first, then the φ-frozen flow), so that `step(dt/2)` followed by
    /// `step_adjoint(dt/2)` is the symmetric (second-order) composition that the Strang
    /// splitting of the tissue needs around a propagation step. The default is `step`
    /// (right for a model with one sub-flow).
    fn step_adjoint(&self, y: &mut [f64; MAX_STATE], dt: f64, i_stim: f64) {
        self.step(y, dt, i_stim)
    }

    /// Build lookup tables ([`super::lut`]) of the step's potential-dependent coefficients
    /// for steps of exactly the lengths `dts` (ms); steps of other lengths keep the exact
    /// formulas. The default builds none.
    fn prepare_step_tables(&mut self, _dts: &[f64]) {}

    /// The total ionic current density I_ion (µA/cm², outward positive) at state `y`.
    /// The membrane equation is `C_m dφ/dt = −I_ion + i_stim`.
    fn i_ion(&self, y: &[f64; MAX_STATE]) -> f64;

    /// Membrane capacitance C_m (µF/cm²).
    fn c_m(&self) -> f64;

    /// The largest time step (ms) at which [`CellModel::step`] reproduces the model's
    /// action potential to about 1 mV (from the convergence study in the tests). The
    /// step is stable beyond it; this is an accuracy hint for drivers.
    fn dt_max_hint(&self) -> f64;

    /// Names of the output currents/fluxes (length ≤ [`MAX_CURRENTS`]).
    fn current_names(&self) -> &'static [&'static str];

    /// Units of the output currents/fluxes (same length as [`CellModel::current_names`]).
    fn current_units(&self) -> &'static [&'static str];

    /// Evaluate the output currents at state `y` into `out[..current_names().len()]`.
    /// Allocation-free (for writers that fill one array per current).
    fn eval_currents(&self, y: &[f64; MAX_STATE], out: &mut [f64; MAX_CURRENTS]);

    /// Named currents `(name, unit, value)` at state `y`: an allocating convenience over
    /// [`CellModel::eval_currents`] for drivers and printing.
    fn currents(&self, y: &[f64; MAX_STATE]) -> Vec<(&'static str, &'static str, f64)> {
        let mut out = [0.0; MAX_CURRENTS];
        self.eval_currents(y, &mut out);
        self.current_names()
            .iter()
            .zip(self.current_units())
            .zip(out)
            .map(|((n, u), v)| (*n, *u, v))
            .collect()
    }
}

/// `x / (1 − e^{−x})`, the HH "vtrap" function, exact across its removable singularity
/// at `x = 0` (value 1).
///
/// For `|x| < 1e-6` the series `1 + x/2 + x²/12` is used (next term `−x⁴/720`, i.e. a
/// relative error below 1e-27); elsewhere `−x / expm1(−x)`, which keeps full relative
/// accuracy near 0 (no cancellation in `1 − e^{−x}`). Positive for all finite `x`; for
/// `x → −∞` it underflows to `+0`, for `x → +∞` it tends to `x`.
#[inline]
pub fn vtrap(x: f64) -> f64 {
    if x.abs() < 1e-6 {
        1.0 + x * (0.5 + x * (1.0 / 12.0))
    } else {
        -x / (-x).exp_m1()
    }
}

/// Rush–Larsen update of a gate `dη/dt = α(1 − η) − βη` with α, β frozen over `dt`:
/// the exact solution `η∞ + (η − η∞) e^{−(α+β) dt}`, `η∞ = α/(α+β)`. Requires α + β > 0.
/// Keeps η in [0, 1] for any `dt ≥ 0` when η starts there.
#[inline]
pub fn rush_larsen(eta: f64, alpha: f64, beta: f64, dt: f64) -> f64 {
    let s = alpha + beta;
    let inf = alpha / s;
    inf + (eta - inf) * (-dt * s).exp()
}

/// Rush–Larsen update of a relaxation `dη/dt = (η∞ − η)/τ` with η∞, τ frozen over `dt`.
#[inline]
pub fn relax_exact(eta: f64, eta_inf: f64, tau: f64, dt: f64) -> f64 {
    eta_inf + (eta - eta_inf) * (-dt / tau).exp()
}

/// Exponential (frozen-conductance exact) update of the membrane potential.
///
/// With the gates frozen at the step's start, the ionic current is linear in φ,
/// `I_ion = Σ g_k (φ − E_k) = g (φ − φ∞)` with `g = Σ g_k` and
/// `φ∞ = (Σ g_k E_k + i_stim)/g`, so `C_m dφ/dt = −g(φ − φ∞)` has the exact solution
/// `φ∞ + (φ − φ∞) e^{−g dt / C_m}`. It agrees with forward Euler to O(dt²) per step but is
/// exact for the frozen-gate sub-flow and unconditionally stable: forward Euler needs
/// `dt < 2 C_m / g`, i.e. dt < 0.017 ms at the HH-1952 spike peak.
///
/// `g_e` is `Σ g_k E_k` (µA/cm²), `g` is `Σ g_k` (mS/cm², > 0).
#[inline]
pub fn phi_exponential(phi: f64, g: f64, g_e: f64, i_stim: f64, c_m: f64, dt: f64) -> f64 {
    let phi_inf = (g_e + i_stim) / g;
    phi_inf + (phi - phi_inf) * (-g * dt / c_m).exp()
}

/// Find the resting potential of a model whose steady-state current–voltage relation is
/// `i_ss(φ)` (gates at their steady state): the lowest φ in `[lo, hi]` at which `i_ss`
/// crosses zero from inward (negative) to outward (positive) — a crossing with positive
/// slope, the necessary condition for a stable rest. Scans in `scan` mV steps, then
/// bisects to 1e-12 mV. Returns `None` when there is no such crossing.
pub fn find_rest(i_ss: impl Fn(f64) -> f64, lo: f64, hi: f64, scan: f64) -> Option<f64> {
    let mut a = lo;
    let mut fa = i_ss(a);
    while a < hi {
        let b = (a + scan).min(hi);
        let fb = i_ss(b);
        if fa < 0.0 && fb >= 0.0 {
            let (mut l, mut r) = (a, b);
            for _ in 0..200 {
                let m = 0.5 * (l + r);
                if i_ss(m) < 0.0 {
                    l = m;
                } else {
                    r = m;
                }
                if r - l < 1e-12 {
                    break;
                }
            }
            return Some(0.5 * (l + r));
        }
        a = b;
        fa = fb;
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vtrap_is_continuous_across_its_singularity() {
        // Values on both sides of the singular point and of the branch switch (1e-6):
        // the jump over ±1e-9 must be what the slope (1/2 at 0) predicts, to rounding.
        let d = 1e-9;
        for &x0 in &[0.0, 1e-6, -1e-6] {
            let lo = vtrap(x0 - d);
            let hi = vtrap(x0 + d);
            let mid = vtrap(x0);
            let slope = 0.5 + x0 / 6.0;
            assert!(
                (hi - lo - 2.0 * d * slope).abs() < 1e-15,
                "jump at {x0}: {lo} vs {hi}"
            );
            assert!((mid - lo - d * slope).abs() < 1e-15, "left jump at {x0}");
        }
        // The two branches agree at the switch.
        let x: f64 = 1e-6;
        let closed = -x / (-x).exp_m1();
        let series = 1.0 + x / 2.0 + x * x / 12.0;
        assert!((closed - series).abs() < 2e-16, "{closed} vs {series}");
        assert_eq!(vtrap(0.0), 1.0);
        // Against the closed form away from 0 and the series near 0.
        for &x in &[1e-5f64, -1e-5, 0.1, -0.1, 3.0, -3.0, 40.0, -40.0] {
            let exact = x / (1.0 - (-x).exp());
            assert!((vtrap(x) - exact).abs() <= 1e-9 * exact.abs(), "x = {x}");
        }
        let x: f64 = 3e-7;
        let series = 1.0 + x / 2.0 + x * x / 12.0;
        assert!((vtrap(x) - series).abs() < 1e-15);
        // Positive and finite over a huge range.
        for i in -2000..=2000 {
            let v = vtrap(i as f64 * 0.5);
            assert!(v.is_finite() && v >= 0.0, "x = {}", i as f64 * 0.5);
        }
    }

    #[test]
    fn rush_larsen_is_exact_for_frozen_rates() {
        let (a, b, eta0, dt) = (0.3, 0.7, 0.9, 2.5f64);
        let exact = 0.3 + (0.9 - 0.3) * (-dt).exp();
        assert!((rush_larsen(eta0, a, b, dt) - exact).abs() < 1e-15);
        // Stays in [0, 1] for huge steps.
        let e = rush_larsen(0.0, 1e3, 1e-3, 1e6);
        assert!((0.0..=1.0).contains(&e));
    }

    #[test]
    fn phi_exponential_matches_linear_ode() {
        // C dφ/dt = -g(φ - E) + I  →  φ(t) = φ∞ + (φ0 - φ∞) e^{-g t / C}
        let (g, e, i, c, phi0, dt): (f64, f64, f64, f64, f64, f64) =
            (2.0, -70.0, 10.0, 1.5, 0.0, 0.3);
        let phi_inf = (g * e + i) / g;
        let exact = phi_inf + (phi0 - phi_inf) * (-g * dt / c).exp();
        assert!((phi_exponential(phi0, g, g * e, i, c, dt) - exact).abs() < 1e-12);
    }

    #[test]
    fn find_rest_finds_positive_slope_crossing() {
        // i(φ) = (φ + 60)(φ + 20)(φ - 10): crossings at -60 (slope +), -20 (slope -), 10 (+).
        let f = |p: f64| (p + 60.0) * (p + 20.0) * (p - 10.0);
        let r = find_rest(f, -100.0, 50.0, 0.7).unwrap();
        assert!((r + 60.0).abs() < 1e-9, "{r}");
        assert!(find_rest(|_| 1.0, -100.0, 0.0, 1.0).is_none());
    }
}
