//! `gastrosim.Scenario`: a validated scenario, read and changed with the keys and the checks
//! of the CLI (`--set`).

use crate::convert::{from_toml, to_toml};
use crate::errors::{run_error, scenario_error, warn_deprecations};
use gastrosim::scenario::{Scenario, BUILTINS};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;

/// A scenario: what a run is (geometry, grid, material, pressure, time, outputs, electrical
/// layers, pacemakers, probes), validated like a scenario file of the CLI.
#[pyclass(module = "gastrosim", name = "Scenario", from_py_object)]
#[derive(Clone)]
pub struct PyScenario {
    pub inner: Scenario,
}

#[pymethods]
impl PyScenario {
    /// A built-in scenario by name (`gastrosim.scenarios()` lists them).
    #[staticmethod]
    fn builtin(name: &str) -> PyResult<Self> {
        Scenario::builtin(name, &[])
            .map(|inner| Self { inner })
            .map_err(scenario_error)
    }

    /// A scenario file (TOML).
    #[staticmethod]
    fn from_file(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let text = std::fs::read_to_string(&path).map_err(|e| {
            crate::errors::ScenarioError::new_err(format!(
                "cannot read scenario file {}: {e}",
                path.display()
            ))
        })?;
        let mut this = Self::read(py, &text, Some(&path.display().to_string()))?;
        // A mesh file named relative to the scenario file is found from its folder.
        let dir = path.parent().filter(|d| !d.as_os_str().is_empty());
        this.inner
            .resolve_paths(dir.unwrap_or(std::path::Path::new(".")));
        Ok(this)
    }

    /// A scenario from TOML text.
    #[staticmethod]
    fn from_toml(py: Python<'_>, text: &str) -> PyResult<Self> {
        Self::read(py, text, None)
    }

    /// A scenario from a dict with the tables and keys of a scenario file.
    #[staticmethod]
    fn from_dict(py: Python<'_>, d: &Bound<'_, PyDict>) -> PyResult<Self> {
        let value = to_toml(d.as_any(), "")?;
        let text = toml::to_string(&value).map_err(|e| {
            crate::errors::ScenarioError::new_err(format!("the dict is not a scenario: {e}"))
        })?;
        Self::read(py, &text, None)
    }

    /// The resolved scenario as a dict (every key, defaults included).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let value = toml::Value::try_from(&self.inner).map_err(|e| {
            crate::errors::ScenarioError::new_err(format!("cannot convert the scenario: {e}"))
        })?;
        from_toml(py, &value)
    }

    /// The resolved scenario as TOML text (what `gastrosim check` prints).
    fn to_toml(&self) -> String {
        self.inner.to_toml()
    }

    /// Set one value by its dotted key, as `--set key=value` does (`"pressure.p_kPa"`,
    /// `"pacemaker.0.radius_cm"`), and validate; returns the scenario. A bad key or value
    /// raises `ScenarioError` and leaves the scenario as it was.
    fn set<'py>(
        slf: Bound<'py, Self>,
        key: &str,
        value: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, Self>> {
        let v = to_toml(value, key)?;
        let arg = format!("{key}={v}");
        let py = slf.py();
        let read = {
            let this = slf.borrow();
            Scenario::read(&this.inner.to_toml(), Some(&this.inner.name), &[arg])
                .map_err(scenario_error)?
        };
        warn_deprecations(py, &read.deprecations)?;
        slf.borrow_mut().inner = read.scenario;
        Ok(slf)
    }

    /// Validate again, and build what a run builds before its first step (surface,
    /// membrane, layers, pacemakers, probes, the memory estimate), as `gastrosim check`
    /// does; returns its facts.
    fn check<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let c = py
            .detach(|| gastrosim::run::check(&self.inner))
            .map_err(run_error)?;
        let d = PyDict::new(py);
        d.set_item("grid", (c.surface.grid.n1, c.surface.grid.n2))?;
        d.set_item("nodes", c.surface.grid.nodes())?;
        d.set_item("reference_volume_mL", c.volume / gastrosim::units::ML)?;
        if let Some((limit, dt)) = c.mechanics {
            d.set_item("mechanics_limit_ms", limit)?;
            d.set_item("mechanics_dt_ms", dt)?;
        }
        if let Some((dt, layers)) = &c.electro {
            d.set_item("electro_dt_ms", dt)?;
            let names: Vec<&str> = layers.iter().map(|l| l.name()).collect();
            d.set_item("layers", names)?;
            if let Some(f) = c.electrical_grid {
                d.set_item("electrical_grid", (f.n1, f.n2))?;
            }
            if let Some(p) = c.preconditioner {
                d.set_item("preconditioner", p.name())?;
            }
            let advice = serde_json::to_value(&c.resolution)
                .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
            d.set_item("resolution", crate::convert::from_json(py, &advice)?)?;
        }
        d.set_item("memory_bytes", c.memory.total())?;
        if self.inner.geometry.kind == gastrosim::scenario::GeometryKind::Mesh {
            let m = py
                .detach(|| self.inner.mesh_surface())
                .map_err(scenario_error)?;
            let r = m.report();
            let mesh = PyDict::new(py);
            mesh.set_item("vertices", r.vertices)?;
            mesh.set_item("triangles", r.triangles)?;
            mesh.set_item("median_edge_cm", r.median_edge_cm)?;
            mesh.set_item("centreline_cm", r.centreline_cm)?;
            mesh.set_item("angle_origin", &r.angle_origin)?;
            d.set_item("mesh", mesh)?;
        }
        Ok(d)
    }

    /// Validate: raises `ScenarioError` if a value is not allowed.
    fn validate(&self) -> PyResult<()> {
        self.inner.validate().map_err(scenario_error)
    }

    /// The scenario's name.
    #[getter]
    fn name(&self) -> String {
        self.inner.name.clone()
    }

    /// The one-line description.
    #[getter]
    fn description(&self) -> String {
        self.inner.description.clone()
    }

    fn __eq__(&self, other: &Self) -> bool {
        self.inner == other.inner
    }

    fn __repr__(&self) -> String {
        format!("Scenario('{}')", self.inner.name)
    }
}

impl PyScenario {
    fn read(py: Python<'_>, text: &str, source: Option<&str>) -> PyResult<Self> {
        let read = Scenario::read(text, source, &[]).map_err(scenario_error)?;
        warn_deprecations(py, &read.deprecations)?;
        Ok(Self {
            inner: read.scenario,
        })
    }
}

/// The built-in scenarios: name → one-line description.
#[pyfunction]
pub fn scenarios<'py>(py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (name, description, _) in BUILTINS {
        d.set_item(name, description)?;
    }
    Ok(d)
}

/// Every key of a scenario file, as `gastrosim keys --json` prints it: a list of dicts with
/// `key`, `table`, `unit`, `default`, `in_builtins` (the built-in scenarios' own values, as
/// `[scenario, value]` pairs), `allowed` and `meaning` (`docs/parameters.md`).
#[pyfunction]
pub fn keys<'py>(py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
    let text = serde_json::to_string(&gastrosim::scenario::keys::describe())
        .map_err(|e| crate::errors::RunError::new_err(e.to_string()))?;
    let json: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| crate::errors::RunError::new_err(e.to_string()))?;
    crate::convert::from_json(py, &json)
}
