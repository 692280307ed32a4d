//! Quick verification cases (`gastrosim verify`): each case runs a small problem with a
//! known answer and reports checks `(quantity, expected, obtained, error, tolerance, pass)`.
//! The same cases run in the test suite (`tests/verify.rs`); the deeper refinement studies
//! are the tests of each area's module (`verify/tests/`), documented in
//! `docs/verification.md`. No case writes a file.
//!
//! | area | cases |
//! |---|---|
//! | `mechanics.rs` | discrete volume, force = −∇ energy, closed-end tubes (paper law, neo-Hookean) |
//! | `electro.rs` | Nagumo front speed, HH-1952 cable, the §5.2 cable setting, the nonlocal term by FFT |
//! | `coupling.rs` | energy balance, uniform contraction, time refinement, serial = parallel |
//!
//! The problems they are built on (`fixtures.rs`) are internal: the public surface is the
//! list of cases and [`run_cases`].

mod coupling;
mod electro;
pub(crate) mod fixtures;
mod mechanics;
#[cfg(test)]
mod tests;

use serde::Serialize;

/// One check of a case.
#[derive(Debug, Clone, Serialize)]
pub struct Check {
    /// Case name (`group/name`).
    pub case: String,
    /// What is compared, with its unit.
    pub quantity: String,
    /// Expected value.
    pub expected: f64,
    /// Obtained value.
    pub obtained: f64,
    /// |obtained − expected| (relative when `relative`).
    pub error: f64,
    /// Allowed error.
    pub tolerance: f64,
    /// Is the error relative to |expected|?
    pub relative: bool,
    /// `error ≤ tolerance` (and finite).
    pub pass: bool,
}

impl Check {
    pub(crate) fn new(
        case: &str,
        quantity: &str,
        expected: f64,
        obtained: f64,
        tol: f64,
        rel: bool,
    ) -> Self {
        let mut error = (obtained - expected).abs();
        if rel {
            error /= expected.abs();
        }
        Self {
            case: case.into(),
            quantity: quantity.into(),
            expected,
            obtained,
            error,
            tolerance: tol,
            relative: rel,
            pass: error.is_finite() && error <= tol,
        }
    }
    pub(crate) fn abs(case: &str, quantity: &str, expected: f64, obtained: f64, tol: f64) -> Self {
        Self::new(case, quantity, expected, obtained, tol, false)
    }
    /// `obtained ≥ bound`: the error is the shortfall.
    pub(crate) fn at_least(case: &str, quantity: &str, bound: f64, obtained: f64) -> Self {
        let error = (bound - obtained).max(0.0);
        Self {
            case: case.into(),
            quantity: quantity.into(),
            expected: bound,
            obtained,
            error,
            tolerance: 0.0,
            relative: false,
            pass: obtained.is_finite() && error == 0.0,
        }
    }
    pub(crate) fn rel(case: &str, quantity: &str, expected: f64, obtained: f64, tol: f64) -> Self {
        Self::new(case, quantity, expected, obtained, tol, true)
    }
    /// `lo ≤ obtained ≤ hi` (e.g. an observed order): expected is the midpoint, the tolerance
    /// the half-width.
    pub(crate) fn within(case: &str, quantity: &str, lo: f64, hi: f64, obtained: f64) -> Self {
        Self::new(
            case,
            quantity,
            0.5 * (lo + hi),
            obtained,
            0.5 * (hi - lo),
            false,
        )
    }
}

/// A verification case.
pub struct Case {
    /// `group/name`.
    pub name: &'static str,
    /// One line on what it checks.
    pub what: &'static str,
    /// Runs it.
    pub(crate) run: fn(&str) -> Result<Vec<Check>, String>,
}

/// Every quick case, in order: mechanics, electrophysiology, coupling.
pub const CASES: &[Case] = &[
    Case {
        name: "mechanics/cylinder-volume",
        what: "discrete enclosed volume of a cylinder converges at second order",
        run: mechanics::cylinder_volume,
    },
    Case {
        name: "mechanics/force-gradient",
        what: "nodal forces = −∇(elastic + pressure potential) by central differences",
        run: mechanics::force_gradient,
    },
    Case {
        name: "mechanics/closed-tube",
        what: "closed-end tube, paper law: mid-length stretches against the membrane solution",
        run: mechanics::closed_tube,
    },
    Case {
        name: "mechanics/neo-hookean-tube",
        what: "closed-end neo-Hookean tube at P/(μH/R) = 0.323626: λθ = 1.1 (docs/paper-notes.md §6)",
        run: mechanics::neo_hookean_tube,
    },
    Case {
        name: "electro/nagumo-front",
        what: "Nagumo front on a cylinder: exact speed √(2Dk)(1/2 − a); Crank–Nicolson + Strang second order in dt and dz",
        run: electro::nagumo_front,
    },
    Case {
        name: "electro/hh1952-cable",
        what: "Hodgkin–Huxley 1952 axon as a tube: the converged model CV 18.734 m/s (NEURON) within 0.1 %",
        run: electro::hh1952_cable,
    },
    Case {
        name: "electro/section-5.2-cable",
        what: "the §5.2 tissue setting (time_scale 8, D = 120 cm²/s): exact time rescaling, resolved at 5 mm and 0.4 ms (second order in dt)",
        run: electro::section_5_2_cable,
    },
    Case {
        name: "electro/slow-wave-cell",
        what: "the aliev2000 ICC cell: 2.83 cycles/min, its span as scipy's, the period second order in dt",
        run: electro::slow_wave_cell,
    },
    Case {
        name: "electro/slow-wave-tissue",
        what: "ICC network and muscle: the rate factor rescales a period exactly, a pacemaker entrains the network, the muscle follows, the coupling keeps the charge",
        run: electro::slow_wave_tissue,
    },
    Case {
        name: "electro/extracellular-cylinder",
        what: "extracellular potential of a uniform membrane current on a cylinder: exact on its axis, second order",
        run: electro::extracellular_cylinder,
    },
    Case {
        name: "electro/nonlocal-fft",
        what: "the nonlocal term of eq 11 by FFT/DCT equals the direct O(N²) sum",
        run: electro::nonlocal_fft,
    },
    Case {
        name: "coupling/energy-balance",
        what: "viscous mechanics: ΔE = W_active − D with an adiabatic lumen",
        run: coupling::energy_balance_case,
    },
    Case {
        name: "coupling/uniform-contraction",
        what: "uniform [Ca²⁺] in a closed tube: viscous stepper at rest = relaxation = analytic",
        run: coupling::uniform_contraction,
    },
    Case {
        name: "coupling/time-refinement",
        what: "coupled tube under halving of the time steps: first order",
        run: coupling::time_refinement,
    },
    Case {
        name: "coupling/serial-parallel",
        what: "coupled tube: 1 and 2 threads bitwise identical",
        run: coupling::serial_parallel,
    },
];

/// Run the cases whose name contains `filter` (all for `None`); a case that cannot run
/// gives one failed check saying why.
pub fn run_cases(filter: Option<&str>) -> Vec<Check> {
    let mut out = Vec::new();
    for c in CASES {
        if filter.is_some_and(|f| !c.name.contains(f)) {
            continue;
        }
        match (c.run)(c.name) {
            Ok(v) => out.extend(v),
            Err(e) => out.push(Check {
                case: c.name.into(),
                quantity: format!("case ran ({e})"),
                expected: 1.0,
                obtained: 0.0,
                error: f64::NAN,
                tolerance: 0.0,
                relative: false,
                pass: false,
            }),
        }
    }
    out
}
