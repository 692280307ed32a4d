//! The package's exceptions: each carries the CLI's one-line message (without `error: `).

use pyo3::exceptions::{PyDeprecationWarning, PyRuntimeError, PyValueError};
use pyo3::prelude::*;

pyo3::create_exception!(
    gastrosim,
    ScenarioError,
    PyValueError,
    "A scenario, a key or a value is not valid (the CLI's exit code 2): the message names the key, the value and what is allowed."
);
pyo3::create_exception!(
    gastrosim,
    RunError,
    PyRuntimeError,
    "A run failed after it started (the CLI's exit code 1): the message says where, why and which key to change; `summary.json` of its folder says `failed`."
);

/// A scenario error as a Python exception.
pub fn scenario_error(e: gastrosim::scenario::ScenarioError) -> PyErr {
    ScenarioError::new_err(e.to_string())
}

/// A run error as a Python exception: bad input is a [`ScenarioError`], a run that failed a
/// [`RunError`].
pub fn run_error(e: gastrosim::run::RunError) -> PyErr {
    match e.exit_code() {
        2 => ScenarioError::new_err(e.to_string()),
        _ => RunError::new_err(e.to_string()),
    }
}

/// One `DeprecationWarning` per old key name that was read under its new name.
pub fn warn_deprecations(
    py: Python<'_>,
    notes: &[gastrosim::scenario::Deprecation],
) -> PyResult<()> {
    for d in notes {
        let msg = std::ffi::CString::new(d.to_string()).unwrap_or_default();
        PyErr::warn(py, &py.get_type::<PyDeprecationWarning>(), &msg, 2)?;
    }
    Ok(())
}
