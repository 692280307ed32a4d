//! `gastrosim.Simulation`: a run held in memory ([`gastrosim::run::Live`]), stepped from
//! Python, its fields read as numpy arrays; and `gastrosim.run`, the CLI's run with its
//! outputs.

use crate::blocking::interruptible;
use crate::convert::{from_json, grid_array};
use crate::errors::run_error;
use crate::scenario::PyScenario;
use gastrosim::run::{Live, Observer, Progress, RunOptions, Silent};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;
use std::sync::{Mutex, MutexGuard};
use std::time::Duration;

/// How long one stretch of steps runs without the GIL before Ctrl-C is looked at.
const CHUNK: Duration = Duration::from_millis(50);

/// Progress on stderr, one line every 5 s of wall time (`progress=True`).
struct Printer {
    last: Option<std::time::Instant>,
}

impl Observer for Printer {
    fn progress(&mut self, p: &Progress) {
        if self.last.is_some_and(|l| l.elapsed().as_secs_f64() < 5.0) {
            return;
        }
        self.last = Some(std::time::Instant::now());
        let at = match p.t_end_s {
            Some(end) => format!("t = {:.3}/{:.3} s", p.t_s, end),
            None => format!("t = {:.3} s", p.t_s),
        };
        eprintln!(
            "gastrosim: {}: {at}, {} steps, {:.1} s wall",
            p.phase, p.steps, p.wall_s
        );
    }
    fn note(&mut self, msg: &str) {
        eprintln!("gastrosim: {msg}");
    }
}

fn observer(progress: bool) -> Box<dyn Observer> {
    if progress {
        Box::new(Printer { last: None })
    } else {
        Box::new(Silent)
    }
}

/// A Python callable called on a schedule of simulated time.
struct PyCallback {
    f: Py<PyAny>,
    /// Period (s).
    every: f64,
    /// Next time due (s).
    next: f64,
    /// Last time called (s).
    last: Option<f64>,
}

/// A run of a scenario, stepped from Python: `step`, `run(until=…)`, the fields and the
/// positions as numpy arrays of shape (along, around). Building it does what a run does
/// before its first step (an electromechanical scenario is inflated first). The steps are
/// those of `gastrosim run`: the same scenario gives the same fields.
#[pyclass(module = "gastrosim", name = "Simulation")]
pub struct PySimulation {
    /// A `Mutex` makes the class `Sync` (PyO3 asks it of every class); Python holds the GIL
    /// around every use, so the lock is never contended.
    live: Mutex<Live>,
    callbacks: Vec<PyCallback>,
}

#[pymethods]
impl PySimulation {
    #[new]
    #[pyo3(signature = (scenario, out = None, progress = false))]
    fn new(
        py: Python<'_>,
        scenario: &PyScenario,
        out: Option<PathBuf>,
        progress: bool,
    ) -> PyResult<Self> {
        let scn = scenario.inner.clone();
        let live = interruptible(py, |interrupt| {
            let mut obs = observer(progress);
            match &out {
                None => Live::new(&scn, obs.as_mut(), Some(interrupt)),
                Some(dir) => Live::with_output(&scn, dir, obs.as_mut(), Some(interrupt)),
            }
        })?
        .map_err(run_error)?;
        Ok(Self {
            live: Mutex::new(live),
            callbacks: Vec::new(),
        })
    }

    /// Continue a run from a checkpoint that `save` wrote (with the scenario it holds): the
    /// same states follow as if it had never stopped.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let live = py.detach(|| Live::load(&path, None)).map_err(run_error)?;
        Ok(Self {
            live: Mutex::new(live),
            callbacks: Vec::new(),
        })
    }

    /// Write a checkpoint of the run (the scenario, the whole state of its loop, the inflated
    /// state of a coupled run) to `path`; `Simulation.load(path)` continues it.
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        let live = &self.live;
        py.detach(|| lock(live).save(&path)).map_err(run_error)
    }

    /// The run's summary now, as `summary.json` holds it (a dict): status `"running"` until
    /// the run ends, then the summary `gastrosim run` writes for the same scenario (the same
    /// numbers, apart from wall times).
    fn summary<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let live = &self.live;
        let text = py.detach(|| lock(live).summary().to_json());
        summary_dict(py, &text)
    }

    /// Write the run as it is now into the folder `out_dir`, in the files of `gastrosim run`:
    /// `scenario.toml`, one VTK frame (`fields.pvd`, `fields/frame_0000.vts`), `probes.csv`
    /// (the samples so far), the maps, `regions.csv` and `summary.json` (`"running"` if the
    /// run has not ended); returns the summary. The time series a run writes as it goes
    /// (every frame, `regions_time.csv`, the animation) are written into the folder given as
    /// `Simulation(scenario, out=...)`, which is refused here.
    fn write<'py>(&self, py: Python<'py>, out_dir: PathBuf) -> PyResult<Bound<'py, PyAny>> {
        let live = &self.live;
        let text = py
            .detach(|| lock(live).write(&out_dir).map(|s| s.to_json()))
            .map_err(run_error)?;
        summary_dict(py, &text)
    }

    /// The folder the run writes its outputs into as it goes (`out=`), or None.
    #[getter]
    fn out(&self) -> Option<String> {
        self.live()
            .output_dir()
            .map(|p| p.to_string_lossy().into_owned())
    }

    /// Advance by up to `n` steps; `True` once the run has ended (see `status`).
    #[pyo3(signature = (n = 1))]
    fn step(&mut self, py: Python<'_>, n: u64) -> PyResult<bool> {
        let mut left = n;
        loop {
            let start = std::time::Instant::now();
            let mut done = 0;
            let live = &self.live;
            let ended = py.detach(|| {
                let mut live = lock(live);
                while done < left {
                    if live.step(1) {
                        return true;
                    }
                    done += 1;
                    if start.elapsed() >= CHUNK {
                        break;
                    }
                }
                false
            });
            left -= done;
            if ended || left == 0 {
                return Ok(ended);
            }
            py.check_signals()?;
        }
    }

    /// Run to the scenario's end (`until=None`) or to the first step at or after `until`
    /// (s), calling the callbacks on their schedules; returns the status (`"running"` while
    /// the run has not ended). Ctrl-C raises `KeyboardInterrupt` at a step boundary and
    /// leaves the simulation where it was, ready to go on.
    #[pyo3(signature = (until = None))]
    fn run(slf: Bound<'_, Self>, until: Option<f64>) -> PyResult<String> {
        let py = slf.py();
        let target = until.unwrap_or(f64::INFINITY);
        loop {
            let (ended, t) = {
                let this = slf.borrow();
                let next_cb = this
                    .callbacks
                    .iter()
                    .map(|c| c.next)
                    .fold(f64::INFINITY, f64::min);
                let stop = target.min(next_cb);
                let live = &this.live;
                let ended = py.detach(|| lock(live).step_until(stop, CHUNK));
                let t = this.live().time_s();
                (ended, t)
            };
            // Callbacks due at this time, and at the end each once more unless it has just
            // been called at the end time.
            let due: Vec<Py<PyAny>> = {
                let mut this = slf.borrow_mut();
                let mut due = Vec::new();
                for c in this.callbacks.iter_mut() {
                    let tol = 1e-12 * t.abs().max(1.0);
                    let at_end = ended && c.last.is_none_or(|l| l < t - tol);
                    if t >= c.next - tol || at_end {
                        due.push(c.f.clone_ref(py));
                        c.last = Some(t);
                        while c.next <= t + tol {
                            c.next += c.every;
                        }
                    }
                }
                due
            };
            for f in due {
                f.call1(py, (slf.clone(),))?;
            }
            if ended || t >= target - 1e-12 * target.abs().max(1.0) {
                return Ok(slf.borrow().status());
            }
            py.check_signals()?;
        }
    }

    /// Call `f(simulation)` every `every_s` of simulated time (first at the current time)
    /// during `run`, and once when the run ends.
    fn add_callback(&mut self, f: Py<PyAny>, every_s: f64) -> PyResult<()> {
        if !(every_s.is_finite() && every_s > 0.0) {
            return Err(crate::errors::ScenarioError::new_err(format!(
                "every_s = {every_s}: must be finite and > 0"
            )));
        }
        let t = self.live().time_s();
        self.callbacks.push(PyCallback {
            f,
            every: every_s,
            next: t,
            last: None,
        });
        Ok(())
    }

    /// Simulated time (s).
    #[getter]
    fn time(&self) -> f64 {
        self.live().time_s()
    }

    /// Steps taken.
    #[getter]
    fn steps(&self) -> u64 {
        self.live().steps()
    }

    /// The current time step (s).
    #[getter]
    fn dt(&self) -> f64 {
        self.live().dt_s()
    }

    /// The scenario's end time (s).
    #[getter]
    fn t_end(&self) -> f64 {
        self.live().t_end_s()
    }

    /// `"running"`, or how the run ended: `"complete"`, `"incomplete"`, `"failed"`.
    #[getter]
    fn status(&self) -> String {
        self.live()
            .ended()
            .map_or("running".into(), |e| e.status.name().to_string())
    }

    /// Why the run is not complete (the stop rule, or the failure in the CLI's words).
    #[getter]
    fn reason(&self) -> Option<String> {
        self.live().ended().and_then(|e| e.reason)
    }

    /// The resolved scenario.
    #[getter]
    fn scenario(&self) -> PyScenario {
        PyScenario {
            inner: self.live().scenario().clone(),
        }
    }

    /// The nodal fields now: name → array of shape (along, around), in the units of
    /// `units` (the arrays of the VTK frames).
    fn fields<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let g = self.live().surface().grid;
        let d = PyDict::new(py);
        for f in self.live().fields() {
            d.set_item(f.name, grid_array(py, f.values, g.n1, g.n2)?)?;
        }
        Ok(d)
    }

    /// The run's scalars now, in the units of their names: `t_s`, `steps`, `dt_s`,
    /// `pressure_kPa`, `volume_mL`, `reference_volume_mL` (caps included),
    /// `wrinkled_fraction`, `equilibrium_residual` (relaxations; None otherwise).
    fn scalars<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        use gastrosim::units;
        let live = self.live();
        let s = live.scalars();
        let d = PyDict::new(py);
        d.set_item("t_s", live.time_s())?;
        d.set_item("steps", live.steps())?;
        d.set_item("dt_s", live.dt_s())?;
        d.set_item("pressure_kPa", units::to_kpa(s.pressure))?;
        d.set_item("volume_mL", s.volume / units::ML)?;
        d.set_item("reference_volume_mL", s.reference_volume / units::ML)?;
        d.set_item("wrinkled_fraction", s.wrinkled_fraction)?;
        d.set_item("equilibrium_residual", s.equilibrium_residual)?;
        Ok(d)
    }

    /// The probes' traces so far (sampled at the start and every `output.probe_every_ms`, as
    /// `probes.csv`): `t_s`, one array per column `probe.quantity` (the columns of
    /// `probes.csv`), and `units` (column → unit).
    fn probes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let table = self.live().probes();
        let d = PyDict::new(py);
        let units = PyDict::new(py);
        d.set_item("t_s", numpy::PyArray1::from_vec(py, table.t.clone()))?;
        units.set_item("t_s", "s")?;
        for (p, name) in table.probes.iter().enumerate() {
            for q in &table.quantities {
                let col = format!("{name}.{}", q.name);
                let trace = table.trace(p, q.name).unwrap_or_default();
                d.set_item(&col, numpy::PyArray1::from_vec(py, trace))?;
                units.set_item(&col, q.unit)?;
            }
        }
        d.set_item("units", units)?;
        Ok(d)
    }

    /// The unit of every field: name → unit.
    #[getter]
    fn units<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for f in self.live().fields() {
            d.set_item(f.name, f.unit)?;
        }
        Ok(d)
    }

    /// Node positions now (cm), shape (along, around, 3).
    fn positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let live = self.live();
        positions(py, live.positions(), live.surface().grid)
    }

    /// Reference node positions (cm), shape (along, around, 3).
    fn reference_positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let live = self.live();
        let s = live.surface();
        positions(py, &s.x, s.grid)
    }

    /// The surface coordinates: `angle_deg` (around), `along_cm` (along), `region` (along,
    /// around: the index into `region_names`) and `region_names`.
    fn coordinates<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let live = self.live();
        let s = live.surface();
        let d = PyDict::new(py);
        d.set_item("angle_deg", numpy::PyArray1::from_vec(py, s.s1_deg.clone()))?;
        d.set_item("along_cm", numpy::PyArray1::from_vec(py, s.s2_cm.clone()))?;
        let region: Vec<i64> = s.region.iter().map(|&r| r as i64).collect();
        d.set_item(
            "region",
            numpy::PyArrayMethods::reshape(
                &numpy::PyArray1::from_vec(py, region),
                [s.grid.n2, s.grid.n1],
            )?,
        )?;
        d.set_item("region_names", s.region_names.clone())?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        let status = self.status();
        let live = self.live();
        format!(
            "Simulation('{}', t = {} s, {} steps, {status})",
            live.scenario().name,
            live.time_s(),
            live.steps(),
        )
    }
}

/// The run, locked for this call.
fn lock(live: &Mutex<Live>) -> MutexGuard<'_, Live> {
    // A panic while it was held leaves it consistent at a step boundary or not at all: the
    // panic itself was raised in Python.
    live.lock().unwrap_or_else(|e| e.into_inner())
}

impl PySimulation {
    fn live(&self) -> MutexGuard<'_, Live> {
        lock(&self.live)
    }
}

fn positions<'py>(
    py: Python<'py>,
    x: &[[f64; 3]],
    g: gastrosim::grid::Grid,
) -> PyResult<Bound<'py, PyAny>> {
    let flat: Vec<f64> = x.iter().flatten().copied().collect();
    Ok(
        numpy::PyArrayMethods::reshape(&numpy::PyArray1::from_vec(py, flat), [g.n2, g.n1, 3])?
            .into_any(),
    )
}

/// Run a scenario as `gastrosim run --out OUT` does (every output file, `summary.json`,
/// the checkpoint) and return the summary as a dict. A run that fails raises `RunError`
/// (its folder holds the failed summary); Ctrl-C stops it at a step boundary with its final
/// outputs written (status `interrupted`) and raises `KeyboardInterrupt`.
#[pyfunction]
#[pyo3(signature = (scenario, out, progress = false))]
pub fn run<'py>(
    py: Python<'py>,
    scenario: &PyScenario,
    out: PathBuf,
    progress: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let scn = scenario.inner.clone();
    let outcome = interruptible(py, |interrupt| {
        let mut obs = observer(progress);
        let opts = RunOptions {
            interrupt: Some(interrupt.clone()),
            ..RunOptions::default()
        };
        gastrosim::run::run_with(&scn, &out, obs.as_mut(), &opts)
    })?
    .map_err(run_error)?;
    summary_dict(py, &outcome.summary.to_json())
}

/// A summary's JSON text as a dict.
fn summary_dict<'py>(py: Python<'py>, text: &str) -> PyResult<Bound<'py, PyAny>> {
    let json: serde_json::Value =
        serde_json::from_str(text).map_err(|e| crate::errors::RunError::new_err(e.to_string()))?;
    from_json(py, &json)
}
