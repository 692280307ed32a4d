//! The Nagumo (bistable) reaction `∂u/∂t = D ∇²u + k u (1 − u)(u − a)`, a reference model
//! whose travelling front has the exact speed `c = √(2Dk) (1/2 − a)`; it verifies the
//! propagation operators and the splitting (docs/paper-notes.md §6). `u` is dimensionless; in the tissue
//! `C_m = 1` so that `D = σ` (cm²/ms for σ in mS).

use super::cell::{CellModel, MAX_CURRENTS, MAX_STATE};
use crate::params::{Checks, ParamErrors};
use serde::{Deserialize, Serialize};

/// Nagumo parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NagumoParams {
    /// Reaction rate k (1/ms).
    pub k: f64,
    /// Threshold a, in (0, 1/2) for a front that invades the rest state.
    pub a: f64,
}

impl Default for NagumoParams {
    fn default() -> Self {
        Self { k: 1.0, a: 0.1 }
    }
}

impl NagumoParams {
    /// Check the fields: each failure names the field, its value and the allowed range.
    pub fn validate(&self) -> Result<(), ParamErrors> {
        let mut c = Checks::new();
        c.require("k", self.k, self.k > 0.0, "must be finite and > 0 (1/ms)")
            .require(
                "a",
                self.a,
                self.a > 0.0 && self.a < 1.0,
                "must be in (0, 1)",
            );
        c.finish()
    }
}

/// The Nagumo model (state `[u]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Nagumo {
    /// Parameters.
    pub p: NagumoParams,
}

impl CellModel for Nagumo {
    fn name(&self) -> &'static str {
        "nagumo"
    }
    fn n_state(&self) -> usize {
        1
    }
    fn state_names(&self) -> &'static [&'static str] {
        &["phi"]
    }
    fn state_units(&self) -> &'static [&'static str] {
        &["1"]
    }
    fn resting_state(&self) -> [f64; MAX_STATE] {
        [0.0; MAX_STATE]
    }
    fn rhs(&self, y: &[f64; MAX_STATE], i_stim: f64, dy: &mut [f64; MAX_STATE]) {
        *dy = [0.0; MAX_STATE];
        dy[0] = -self.i_ion(y) + i_stim;
    }
    /// Explicit midpoint (second order, stable for `k dt ≲ 1`).
    #[inline]
    fn step(&self, y: &mut [f64; MAX_STATE], dt: f64, i_stim: f64) {
        // Explicit midpoint (second order), so that a second-order splitting of the tissue
        // is second order overall.
        let f = |u: f64| self.p.k * u * (1.0 - u) * (u - self.p.a) + i_stim;
        let u = y[0];
        y[0] = u + dt * f(u + 0.5 * dt * f(u));
    }
    #[inline]
    fn i_ion(&self, y: &[f64; MAX_STATE]) -> f64 {
        let u = y[0];
        -self.p.k * u * (1.0 - u) * (u - self.p.a)
    }
    fn c_m(&self) -> f64 {
        1.0
    }
    fn dt_max_hint(&self) -> f64 {
        0.05 / self.p.k
    }
    fn current_names(&self) -> &'static [&'static str] {
        &["i_ion"]
    }
    fn current_units(&self) -> &'static [&'static str] {
        &["1/ms"]
    }
    fn eval_currents(&self, y: &[f64; MAX_STATE], out: &mut [f64; MAX_CURRENTS]) {
        out[0] = self.i_ion(y);
    }
}
