//! The driver: scenario → model → simulation loop → outputs. It owns the clock-based
//! schedules (frames, progress) and the stop rules; physics modules never see a file.

use crate::geometry::ReferenceSurface;
use crate::mechanics::NodeFields;
use crate::output::summary::{FieldTables, NamedField};
use crate::output::{vtk, write_atomic, OutputError};
use crate::scenario::{Scenario, ScenarioError, TimeMode};
use crate::simulation::{Mode, SimError, Simulation, Stability};
use crate::units;
use crate::vec3::{sub, V3};

mod coupled;
mod electro;
mod schedule;
pub use coupled::{setup_coupled, CoupledSetup, CouplingSummary, SetupFailure};
pub use electro::{run_cell, ElectroSummary, ProbeSummary};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Progress of a run, reported to an [`Observer`].
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Progress {
    /// Simulated time (s).
    pub t_s: f64,
    /// End time (s).
    pub t_end_s: f64,
    /// Steps so far.
    pub steps: u64,
    /// Current time step (s).
    pub dt_s: f64,
    /// Equilibrium residual (relaxation).
    pub residual: f64,
    /// Wall time so far (s).
    pub wall_s: f64,
    /// Steps per wall second.
    pub steps_per_s: f64,
}

/// Receives progress and notes from a run (the CLI draws a bar; tests ignore them).
pub trait Observer {
    /// Called every few hundred milliseconds of wall time.
    fn progress(&mut self, _p: &Progress) {}
    /// A one-line note (setup facts, frame written, …).
    fn note(&mut self, _msg: &str) {}
}

/// An observer that ignores everything.
pub struct Silent;
impl Observer for Silent {}

/// Why a run did not complete.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// Bad scenario (exit code 2).
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The time step is above the stability limit (exit code 2).
    #[error(transparent)]
    Setup(SimError),
    /// Output could not be written (exit code 2 before the run started, 1 after).
    #[error(transparent)]
    Output(#[from] OutputError),
    /// The run started and failed (exit code 1); `summary.json` says `failed`.
    #[error("run failed: {0}")]
    Failed(SimError),
    /// The electrical run started and failed (exit code 1); `summary.json` says `failed`.
    #[error("run failed: {0}")]
    Electro(crate::electro::tissue::TissueError),
    /// The coupled run started and failed (exit code 1); `summary.json` says `failed`.
    #[error("run failed: {0}")]
    Coupling(crate::coupling::CouplingError),
    /// The run stopped before its stop rule was met (exit code 1); `summary.json` says
    /// `incomplete`.
    #[error("run incomplete: {0}")]
    Incomplete(String),
}

impl RunError {
    /// Process exit code: 2 for bad input, 1 for a run that failed after starting.
    pub fn exit_code(&self) -> i32 {
        match self {
            RunError::Failed(_)
            | RunError::Electro(_)
            | RunError::Coupling(_)
            | RunError::Incomplete(_) => 1,
            _ => 2,
        }
    }
}

/// Status of a finished run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Status {
    /// The stop rule was met (equilibrium reached, or the end time).
    Complete,
    /// Stopped at a limit before the stop rule was met.
    Incomplete,
    /// Stopped by an error.
    Failed,
}

/// Contents of `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// `complete`, `incomplete` or `failed`.
    pub status: Status,
    /// Why the run is incomplete or failed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// Scenario name.
    pub scenario: String,
    /// Simulated end time (s).
    pub t_end: f64,
    /// Steps taken.
    pub steps: u64,
    /// Wall time (s).
    pub wall_s: f64,
    /// Node updates per wall second (nodes × steps / wall_s).
    pub node_steps_per_s: f64,
    /// Final pressure (kPa).
    pub pressure_kpa: f64,
    /// Final enclosed volume (mL), caps included.
    pub volume_ml: f64,
    /// Reference enclosed volume (mL).
    pub reference_volume_ml: f64,
    /// Reference-area fraction of wrinkled quadrature corners.
    pub wrinkled_fraction: f64,
    /// ‖net force‖ / ‖pressure force‖ on the free nodes at the end (null without mechanics).
    pub equilibrium_residual: Option<f64>,
    /// Last time step (s).
    pub dt_s: f64,
    /// Last measured stability limit (s).
    pub stability_dt_s: f64,
    /// Grid `[around, along]`.
    pub grid: [usize; 2],
    /// Units of the scalar entries above.
    pub units: std::collections::BTreeMap<String, String>,
    /// Field → min/mean/max (area-weighted mean).
    pub fields: std::collections::BTreeMap<String, crate::output::summary::Stats>,
    /// Region → field → min/mean/max.
    pub regions: std::collections::BTreeMap<
        String,
        std::collections::BTreeMap<String, crate::output::summary::Stats>,
    >,
    /// The electrical model's facts (absent without `[electro]`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub electro: Option<electro::ElectroSummary>,
    /// The coupled model's facts (electromechanical runs only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub coupling: Option<coupled::CouplingSummary>,
}

/// Units of the scalar entries of [`Summary`].
pub(crate) const SUMMARY_UNITS: &[(&str, &str)] = &[
    ("t_end", "s"),
    ("wall_s", "s"),
    ("node_steps_per_s", "1/s"),
    ("pressure_kpa", "kPa"),
    ("volume_ml", "mL"),
    ("reference_volume_ml", "mL"),
    ("wrinkled_fraction", "1"),
    ("equilibrium_residual", "1"),
    ("dt_s", "s"),
    ("stability_dt_s", "s"),
];

/// The `units` map of `summary.json`: the given top-level keys, then `fields.<name>` for
/// every field of `tables`.
pub(crate) fn summary_units<'a>(
    keys: impl IntoIterator<Item = (&'a str, &'a str)>,
    tables: &FieldTables,
) -> std::collections::BTreeMap<String, String> {
    let mut map: std::collections::BTreeMap<String, String> = keys
        .into_iter()
        .map(|(k, u)| (k.to_string(), u.to_string()))
        .collect();
    for (k, u) in &tables.units {
        map.insert(format!("fields.{k}"), u.clone());
    }
    map
}

/// Everything a finished run hands back.
#[derive(Debug)]
pub struct RunOutcome {
    /// The summary (also written to `summary.json`).
    pub summary: Summary,
    /// The reference surface.
    pub surface: ReferenceSurface,
    /// Final positions (cm).
    pub x: Vec<V3>,
    /// Final nodal fields.
    pub fields: Vec<NamedField>,
    /// Output folder.
    pub out: PathBuf,
}

/// The nodal fields of a state, with names and units as in the VTK arrays.
pub fn mechanics_fields(nf: &NodeFields, surf: &ReferenceSurface, x: &[V3]) -> Vec<NamedField> {
    let disp: Vec<f64> = x
        .iter()
        .zip(&surf.x)
        .map(|(a, b)| crate::vec3::norm(sub(*a, *b)))
        .collect();
    vec![
        NamedField {
            name: "lambda_c",
            unit: "1",
            title: "Circumferential stretch λ_c",
            values: nf.lambda_c.clone(),
        },
        NamedField {
            name: "lambda_l",
            unit: "1",
            title: "Longitudinal stretch λ_l",
            values: nf.lambda_l.clone(),
        },
        NamedField {
            name: "T_c",
            unit: "mN/cm",
            title: "Total circumferential force T_c (per reference length)",
            values: nf.t_nom_c.clone(),
        },
        NamedField {
            name: "T_l",
            unit: "mN/cm",
            title: "Total longitudinal force T_l (per reference length)",
            values: nf.t_nom_l.clone(),
        },
        NamedField {
            name: "t_c",
            unit: "mN/cm",
            title: "Circumferential force t_c (per current length)",
            values: nf.t_cur_c.clone(),
        },
        NamedField {
            name: "t_l",
            unit: "mN/cm",
            title: "Longitudinal force t_l (per current length)",
            values: nf.t_cur_l.clone(),
        },
        NamedField {
            name: "wrinkled",
            unit: "1",
            title: "Wrinkled (tension field)",
            values: nf.wrinkled.iter().map(|&w| w as f64).collect(),
        },
        NamedField {
            name: "displacement",
            unit: "cm",
            title: "Displacement magnitude",
            values: disp,
        },
    ]
}

struct Frames {
    pvd: vtk::PvdCollection,
    dir: PathBuf,
    count: usize,
}

impl Frames {
    fn write(&mut self, sim: &Simulation, surf: &ReferenceSurface) -> Result<(), OutputError> {
        let nf = sim.membrane.node_fields(
            &sim.x,
            if sim.mode == Mode::Dynamic {
                Some(&sim.v)
            } else {
                None
            },
        );
        let fields = mechanics_fields(&nf, surf, &sim.x);
        let name = format!("frame_{:04}.vts", self.count);
        let path = self.dir.join("fields").join(&name);
        let t_s = units::to_seconds(sim.t);
        let region: Vec<i32> = surf.region.iter().map(|&r| r as i32).collect();
        let disp: Vec<V3> = sim
            .x
            .iter()
            .zip(&surf.x)
            .map(|(a, b)| sub(*a, *b))
            .collect();
        let mut arrays: Vec<vtk::NamedArray> = fields
            .iter()
            .filter(|f| f.name != "wrinkled" && f.name != "displacement")
            .map(|f| vtk::NamedArray {
                name: f.name,
                data: vtk::PointArray::Scalar(&f.values),
            })
            .collect();
        arrays.push(vtk::NamedArray {
            name: "wrinkled",
            data: vtk::PointArray::Int(&nf.wrinkled),
        });
        arrays.push(vtk::NamedArray {
            name: "region",
            data: vtk::PointArray::Int(&region),
        });
        arrays.push(vtk::NamedArray {
            name: "displacement",
            data: vtk::PointArray::Vector(&disp),
        });
        let g = sim.membrane.grid;
        let io = |e: vtk::VtkError| OutputError {
            path: path.clone(),
            msg: e.to_string(),
        };
        std::fs::create_dir_all(self.dir.join("fields")).map_err(|e| OutputError {
            path: self.dir.join("fields"),
            msg: e.to_string(),
        })?;
        vtk::write_vts_at(&path, Some(t_s), g.n1, g.n2, &sim.x, &arrays).map_err(io)?;
        self.pvd.push(t_s, &format!("fields/{name}")).map_err(io)?;
        self.count += 1;
        Ok(())
    }
}

/// Check that `out` can be created and written, before any work.
pub fn prepare_output_dir(out: &Path) -> Result<(), OutputError> {
    std::fs::create_dir_all(out).map_err(|e| OutputError {
        path: out.to_path_buf(),
        msg: e.to_string(),
    })?;
    let probe = out.join(".gastrosim-write-test");
    std::fs::write(&probe, b"ok").map_err(|e| OutputError {
        path: out.to_path_buf(),
        msg: e.to_string(),
    })?;
    let _ = std::fs::remove_file(probe);
    Ok(())
}

/// Set up a simulation from a scenario (no output).
pub fn setup(scn: &Scenario) -> Result<(Scenario, ReferenceSurface, Simulation), RunError> {
    let resolved = scn.resolved()?;
    let surf = resolved.reference_surface()?;
    let mem = resolved.membrane(&surf);
    let mode = match resolved.time.mode {
        TimeMode::Relax | TimeMode::Electromechanical => Mode::Relax,
        TimeMode::Dynamic => Mode::Dynamic,
        TimeMode::Frozen => return Err(RunError::Scenario(crate::scenario::invalid(
            "time.mode",
            "frozen",
            "has no mechanics to set up (it runs the [electro] section on the reference surface)"
                .into(),
        ))),
    };
    let sim = Simulation::new(
        mem,
        surf.x.clone(),
        mode,
        // The inflation of an electromechanical run always takes the automatic step;
        // `time.dt_s` is the mechanics step of its coupled phase.
        if resolved.time.mode == TimeMode::Electromechanical {
            None
        } else {
            resolved.time.dt_s.map(|d| d * units::SECOND)
        },
        resolved.time.safety,
        surf.region.clone(),
        surf.region_names.clone(),
    )
    .map_err(RunError::Setup)?;
    Ok((resolved, surf, sim))
}

/// Run a scenario and write its outputs into `out`.
pub fn run(scn: &Scenario, out: &Path, obs: &mut dyn Observer) -> Result<RunOutcome, RunError> {
    prepare_output_dir(out)?;
    match scn.time.mode {
        TimeMode::Frozen => return electro::run_frozen(scn, out, obs),
        TimeMode::Electromechanical => return coupled::run_electromechanical(scn, out, obs),
        _ => {}
    }
    run_mechanics(scn, out, obs)
}

fn run_mechanics(
    scn: &Scenario,
    out: &Path,
    obs: &mut dyn Observer,
) -> Result<RunOutcome, RunError> {
    let (resolved, surf, mut sim) = setup(scn)?;
    write_atomic(&out.join("scenario.toml"), resolved.to_toml().as_bytes())?;
    let g = sim.membrane.grid;
    let v_ref = sim.membrane.volume(&surf.x);
    obs.note(&format!(
        "grid {} × {} ({} nodes), reference volume {:.1} mL, dt {:.3e} s (stability limit {:.3e} s)",
        g.n1,
        g.n2,
        g.nodes(),
        v_ref / units::ML,
        units::to_seconds(sim.dt),
        units::to_seconds(sim.stability.dt_max)
    ));
    let t_end = resolved.time.t_end_s * units::SECOND;
    let ramp = sim.membrane.pressure.ramp;
    let every = resolved.output.every_s.map(|e| e * units::SECOND);
    let mut frames = if resolved.output.vtk {
        Some(Frames {
            pvd: vtk::PvdCollection::new(out.join("fields.pvd")),
            dir: out.to_path_buf(),
            count: 0,
        })
    } else {
        None
    };
    if let Some(f) = frames.as_mut() {
        f.write(&sim, &surf)?;
    }
    let mut next_frame = every.unwrap_or(f64::INFINITY);
    let start = Instant::now();
    let mut last_report = Instant::now();
    let tol = resolved.time.tolerance;
    let max_steps = resolved.time.max_steps;
    let mut failure: Option<SimError> = None;
    let status;
    let mut reason = None;
    loop {
        if sim.mode == Mode::Relax && sim.steps % 10 == 0 {
            sim.update_residual();
            if sim.t >= ramp && sim.residual < tol {
                status = Status::Complete;
                break;
            }
        }
        if sim.t >= t_end - 1e-9 * t_end {
            if sim.mode == Mode::Dynamic {
                status = Status::Complete;
            } else {
                status = Status::Incomplete;
                reason = Some(format!("time.t_end_s = {} reached before equilibrium (residual {:.3e} > tolerance {:.1e})", resolved.time.t_end_s, sim.residual, tol));
            }
            break;
        }
        if sim.steps >= max_steps {
            status = Status::Incomplete;
            reason = Some(format!(
                "time.max_steps = {max_steps} reached (residual {:.3e})",
                sim.residual
            ));
            break;
        }
        if sim.mode == Mode::Dynamic && sim.t + sim.dt > t_end {
            sim.dt = (t_end - sim.t).max(1e-12);
        }
        if let Err(e) = sim.step() {
            failure = Some(e);
            status = Status::Failed;
            break;
        }
        if sim.t >= next_frame {
            if let Some(f) = frames.as_mut() {
                f.write(&sim, &surf)?;
            }
            next_frame += every.unwrap_or(f64::INFINITY);
        }
        if last_report.elapsed().as_secs_f64() > 0.25 {
            last_report = Instant::now();
            let wall = start.elapsed().as_secs_f64();
            obs.progress(&Progress {
                t_s: units::to_seconds(sim.t),
                t_end_s: resolved.time.t_end_s,
                steps: sim.steps,
                dt_s: units::to_seconds(sim.dt),
                residual: sim.residual,
                wall_s: wall,
                steps_per_s: sim.steps as f64 / wall.max(1e-9),
            });
        }
    }
    let wall = start.elapsed().as_secs_f64();
    sim.update_residual();
    if failure.is_none() {
        if let Some(f) = frames.as_mut() {
            f.write(&sim, &surf)?;
        }
    }
    let finite = failure.is_none();
    let nf = if finite {
        sim.membrane.node_fields(
            &sim.x,
            if sim.mode == Mode::Dynamic {
                Some(&sim.v)
            } else {
                None
            },
        )
    } else {
        NodeFields::default()
    };
    let fields = if finite {
        mechanics_fields(&nf, &surf, &sim.x)
    } else {
        Vec::new()
    };
    let tables = FieldTables::new(
        &fields,
        &sim.membrane.area,
        &surf.region,
        &surf.region_names,
    );
    let stab: Stability = sim.stability;
    let units_map = summary_units(SUMMARY_UNITS.iter().copied(), &tables);
    let summary = Summary {
        status,
        reason: failure.as_ref().map(|e| e.to_string()).or(reason),
        scenario: resolved.name.clone(),
        t_end: units::to_seconds(sim.t),
        steps: sim.steps,
        wall_s: wall,
        node_steps_per_s: g.nodes() as f64 * sim.steps as f64 / wall.max(1e-9),
        pressure_kpa: units::to_kpa(sim.info.pressure),
        volume_ml: sim.info.volume / units::ML,
        reference_volume_ml: v_ref / units::ML,
        wrinkled_fraction: nf.wrinkled_fraction,
        equilibrium_residual: Some(sim.residual),
        dt_s: units::to_seconds(sim.dt),
        stability_dt_s: units::to_seconds(stab.dt_max),
        grid: [g.n1, g.n2],
        units: units_map,
        fields: tables.fields.clone(),
        regions: tables.regions.clone(),
        electro: None,
        coupling: None,
    };
    let json = serde_json::to_string_pretty(&summary).unwrap_or_default();
    write_atomic(&out.join("summary.json"), json.as_bytes())?;
    if let Some(e) = failure {
        return Err(RunError::Failed(e));
    }
    write_atomic(&out.join("regions.csv"), tables.regions_csv().as_bytes())?;
    if resolved.output.maps {
        crate::output::write_maps(&out.join("maps"), &surf, &fields)?;
    }
    Ok(RunOutcome {
        summary,
        surface: surf,
        x: sim.x.clone(),
        fields,
        out: out.to_path_buf(),
    })
}
