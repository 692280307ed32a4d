//! The Python package `gastrosim` (its native part `gastrosim._native`): scenarios, runs held
//! in memory with their fields as numpy arrays, the CLI's runs with their outputs, the
//! single cell and the verification cases. Everything goes through the library's one time
//! loop; this crate only converts.
//!
//! | file | concern |
//! |---|---|
//! | `scenario.rs` | `Scenario`, `scenarios()` |
//! | `simulation.rs` | `Simulation`, `run()` |
//! | `errors.rs` | `ScenarioError`, `RunError`, deprecation warnings |
//! | `convert.rs` | Python ↔ TOML/JSON values, numpy arrays |
//! | `blocking.rs` | long work without the GIL, interruptible by Ctrl-C |

mod blocking;
mod convert;
mod errors;
mod scenario;
mod simulation;

use convert::{from_toml, to_toml};
use errors::{run_error, scenario_error, warn_deprecations};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// One cell under a stimulus train, as `gastrosim cell` (without files): `model` is
/// `smooth-muscle`, `hh1952`, `nagumo` or `aliev2000`; the keyword arguments are the keys of
/// `cell.toml` (`t_end_ms=…`, `stimulus={"amplitude_uA_per_cm2": 40}`,
/// `smooth_muscle={"g_ca": …}`). Returns `t_ms` and every state variable and current as
/// numpy arrays, and `units` (name → unit). A cell that goes non-finite raises `RunError`.
#[pyfunction]
#[pyo3(signature = (model = "smooth-muscle", **params))]
fn cell<'py>(
    py: Python<'py>,
    model: &str,
    params: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyDict>> {
    use gastrosim::scenario::{CellKind, CellScenario};
    let kind: CellKind = toml::Value::String(model.into()).try_into().map_err(|_| {
        errors::ScenarioError::new_err(format!(
            "model = {model}: unknown cell model (available: {})",
            CellKind::NAMES
        ))
    })?;
    let mut sets = Vec::new();
    if let Some(p) = params {
        flatten(&to_toml(p.as_any(), "")?, "", &mut sets);
    }
    let (spec, notes) = CellScenario::read(kind, &sets).map_err(scenario_error)?;
    warn_deprecations(py, &notes)?;
    let (trace, failure) = py
        .detach(|| gastrosim::run::simulate_cell(&spec))
        .map_err(run_error)?;
    if let Some(f) = failure {
        return Err(errors::RunError::new_err(format!(
            "{f} (reduce dt_ms; the trace ends at t = {} ms)",
            trace.t.last().copied().unwrap_or(0.0)
        )));
    }
    let d = PyDict::new(py);
    let units = PyDict::new(py);
    d.set_item("t_ms", numpy::PyArray1::from_vec(py, trace.t.clone()))?;
    units.set_item("t_ms", "ms")?;
    for ((name, unit), col) in trace.names.iter().zip(&trace.units).zip(trace.columns) {
        d.set_item(name, numpy::PyArray1::from_vec(py, col))?;
        units.set_item(name, unit)?;
    }
    d.set_item("units", units)?;
    d.set_item(
        "spec",
        from_toml(
            py,
            &toml::Value::try_from(&spec).unwrap_or(toml::Value::Table(Default::default())),
        )?,
    )?;
    Ok(d)
}

/// `key=value` overrides from a nested table (`{"stimulus": {"count": 2}}` →
/// `stimulus.count=2`).
fn flatten(v: &toml::Value, prefix: &str, out: &mut Vec<String>) {
    match v {
        toml::Value::Table(t) => {
            for (k, x) in t {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(x, &key, out);
            }
        }
        other => out.push(format!("{prefix}={other}")),
    }
}

/// The verification cases of `gastrosim verify` (all, or those whose name contains
/// `only`): one dict per check (`case`, `quantity`, `expected`, `obtained`, `error`,
/// `tolerance`, `relative`, `pass`).
#[pyfunction]
#[pyo3(signature = (only = None))]
fn verify<'py>(py: Python<'py>, only: Option<&str>) -> PyResult<Bound<'py, PyAny>> {
    use gastrosim::verify::{run_cases, CASES};
    if let Some(f) = only {
        if !CASES.iter().any(|c| c.name.contains(f)) {
            let names: Vec<&str> = CASES.iter().map(|c| c.name).collect();
            return Err(errors::ScenarioError::new_err(format!(
                "only = {f}: matches no case (cases: {})",
                names.join(", ")
            )));
        }
    }
    let checks = py.detach(|| run_cases(only));
    let json =
        serde_json::to_value(&checks).map_err(|e| errors::RunError::new_err(e.to_string()))?;
    convert::from_json(py, &json)
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("ScenarioError", py.get_type::<errors::ScenarioError>())?;
    m.add("RunError", py.get_type::<errors::RunError>())?;
    m.add_class::<scenario::PyScenario>()?;
    m.add_class::<simulation::PySimulation>()?;
    m.add_function(wrap_pyfunction!(scenario::scenarios, m)?)?;
    m.add_function(wrap_pyfunction!(scenario::keys, m)?)?;
    m.add_function(wrap_pyfunction!(simulation::run, m)?)?;
    m.add_function(wrap_pyfunction!(cell, m)?)?;
    m.add_function(wrap_pyfunction!(verify, m)?)?;
    Ok(())
}
