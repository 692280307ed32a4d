//! Runs: a scenario → its models → the time loop with its writers → the outputs. This is
//! the layer that knows both the scenario and the physics: it builds the models
//! ([`crate::scenario`]), puts them on the loop ([`crate::simulation`]) with the writers
//! the scenario asks for ([`crate::writers`]), and words every failure with the scenario
//! keys that change it.
//!
//! | `time.mode` | phases |
//! |---|---|
//! | `relax`, `dynamic` | the membrane ([`crate::model::MechanicsModel`]) |
//! | `frozen` | the layers on the reference surface ([`crate::model::FrozenElectro`]) |
//! | `electromechanical` | the inflation (a relaxation at the lumen pressure), then the coupled model ([`crate::model::Electromechanics`]) |
//!
//! [`run`] writes a run's outputs into a folder; [`Live`] holds the same loop in memory for a
//! caller that steps it and reads its fields (the Python package).

mod cell;
mod conclusion;
mod live;
mod memory;
mod messages;
mod phases;
pub mod resolution;
mod session;

pub use crate::simulation::{Observer, Progress, Silent, Status};
pub use cell::{run_cell, simulate_cell, CellFailure};
pub use live::{Ended, Live};
pub use memory::{check_memory, default_limit, estimate_memory, machine_memory, MemoryEstimate};
pub use phases::{inflate, relax, setup_coupled, Inflated, NotInflated};
pub use session::{read_checkpoint, RunOptions, CHECKPOINT_FILE};

use crate::geometry::ReferenceSurface;
use crate::mechanics::{MembraneStepper, Mode};
use crate::model::Field;
use crate::output::guard::{Manifest, OutputLock};
use crate::output::summary::Summary;
use crate::output::{prepare_output_dir, OutputError};
use crate::scenario::{Scenario, ScenarioError, TimeMode};
use crate::units;
use crate::vec3::V3;
use std::path::{Path, PathBuf};

/// Why a run did not complete.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// Bad scenario (exit code 2).
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The requested time step is above the measured stability limit (exit code 2).
    #[error("{message}")]
    StepTooLarge {
        /// The message, with the keys to change.
        message: String,
        /// The mechanics' error.
        #[source]
        source: crate::mechanics::MechanicsError,
    },
    /// Output could not be written before the run started (exit code 2).
    #[error(transparent)]
    Output(#[from] OutputError),
    /// The run started and failed (exit code 1); `summary.json` says `failed` (when
    /// `summary_written`: the file system may be what failed).
    #[error("run failed: {message}")]
    Failed {
        /// Where and why, with the keys to change.
        message: String,
        /// Whether `summary.json` (status `failed`) was written.
        summary_written: bool,
        /// The underlying error, when there is one.
        #[source]
        source: Option<ErrorSource>,
    },
    /// The run stopped before its stop rule was met (exit code 1); `summary.json` says
    /// `incomplete`.
    #[error("run incomplete: {0}")]
    Incomplete(String),
    /// The run was interrupted before its loop started (exit code 1 here; the CLI exits with
    /// 128 + the signal); `summary.json` says `interrupted`.
    #[error("run interrupted: {0}")]
    Interrupted(String),
    /// The checkpoint to resume from cannot be used (exit code 2).
    #[error(transparent)]
    Checkpoint(#[from] crate::output::checkpoint::CheckpointError),
    /// The output folder is in use by another run, or cannot be locked (exit code 2).
    #[error(transparent)]
    Guard(#[from] crate::output::guard::GuardError),
}

/// The cause of a [`RunError::Failed`].
pub type ErrorSource = Box<dyn std::error::Error + Send + Sync>;

impl RunError {
    /// Process exit code: 2 for bad input, 1 for a run that failed after starting.
    pub fn exit_code(&self) -> i32 {
        match self {
            RunError::Failed { .. } | RunError::Incomplete(_) | RunError::Interrupted(_) => 1,
            _ => 2,
        }
    }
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
    pub fields: Vec<Field>,
    /// Output folder.
    pub out: PathBuf,
}

/// Set up the mechanics of a scenario (no output): the resolved scenario, its reference
/// surface and the membrane stepper at rest. An electromechanical scenario's stepper is the
/// one of its inflation (automatic step; `time.dt_s` is the step of its coupled phase).
pub fn setup(scn: &Scenario) -> Result<(Scenario, ReferenceSurface, MembraneStepper), RunError> {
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
    let dt = if resolved.time.mode == TimeMode::Electromechanical {
        None
    } else {
        resolved.time.dt_s.map(|d| d * units::SECOND)
    };
    let stepper = MembraneStepper::new(mem, surf.x.clone(), mode, dt, resolved.time.safety)
        .map_err(|e| messages::step_too_large(e, "time.dt_s"))?;
    Ok((resolved, surf, stepper))
}

/// What [`check`] built: everything a run of the scenario builds before its first step.
#[derive(Debug)]
pub struct Checked {
    /// The resolved scenario.
    pub scenario: Scenario,
    /// Its reference surface.
    pub surface: ReferenceSurface,
    /// Reference volume (cm³).
    pub volume: f64,
    /// The membrane's measured stability limit and its step (ms), when the scenario has
    /// mechanics (not `frozen`).
    pub mechanics: Option<(f64, f64)>,
    /// The reaction step (ms) and the layers, when the scenario has an `[electro]` section.
    pub electro: Option<(f64, Vec<crate::electro::LayerKind>)>,
    /// The electrical layers' grid of their own (a coupled run with
    /// `grid.electro_refinement > 1`).
    pub electrical_grid: Option<crate::grid::Grid>,
    /// The implicit propagation's preconditioner, when the layers are integrated implicitly.
    pub preconditioner: Option<crate::electro::Preconditioner>,
    /// The memory the run will need.
    pub memory: MemoryEstimate,
    /// The resolution advice on the reference surface ([`resolution`]; empty without paced
    /// electrical layers).
    pub resolution: Vec<resolution::Advice>,
}

/// Build everything a run of `scn` builds before its first step (surface, membrane and its
/// stability limit, tissue, pacemakers, probes), write nothing, and report it: the errors
/// are those the run would give before it starts.
pub fn check(scn: &Scenario) -> Result<Checked, RunError> {
    let memory = check_memory(scn, default_limit())?;
    let resolved = scn.resolved()?;
    let surf = resolved.reference_surface()?;
    resolved.probe_sites(&surf)?;
    let mechanics = if resolved.time.mode == TimeMode::Frozen {
        None
    } else {
        let (_, _, stepper) = setup(&resolved)?;
        Some((stepper.stability().dt_max, stepper.dt()))
    };
    let electro = match resolved.electro {
        Some(_) => {
            let tissue = resolved.reference_tissue(&surf)?;
            let layers = tissue.layers().iter().map(|l| l.kind()).collect();
            Some((tissue.dt(), layers))
        }
        None => None,
    };
    if resolved.time.mode == TimeMode::Frozen && electro.is_none() {
        return Err(RunError::Scenario(crate::scenario::invalid(
            "time.mode",
            "frozen",
            "needs an [electro] section (nothing else moves on a frozen surface)".into(),
        )));
    }
    let volume = surf.volume();
    let resolution = resolution::advise_reference(&resolved, &surf)?;
    let r = resolved.grid.electro_refinement.unwrap_or(1);
    let electrical_grid =
        (electro.is_some() && r > 1 && resolved.time.mode == TimeMode::Electromechanical)
            .then(|| crate::transfer::GridTransfer::refine(surf.grid, r));
    let preconditioner = resolved
        .electro
        .as_ref()
        .is_some_and(|e| e.propagation_scheme.theta().is_some())
        .then(|| resolved.preconditioner());
    Ok(Checked {
        scenario: resolved,
        surface: surf,
        volume,
        mechanics,
        electro,
        electrical_grid,
        preconditioner,
        memory,
        resolution,
    })
}

/// Run a scenario and write its outputs into `out`.
pub fn run(scn: &Scenario, out: &Path, obs: &mut dyn Observer) -> Result<RunOutcome, RunError> {
    run_with(scn, out, obs, &RunOptions::default())
}

/// Run a scenario with `opts` (an interrupt) and write its outputs into `out`. The folder is
/// locked for the run (a second run into it is refused), the files the previous run there
/// wrote (its manifest) are removed first, and the run keeps its own manifest.
pub fn run_with(
    scn: &Scenario,
    out: &Path,
    obs: &mut dyn Observer,
    opts: &RunOptions,
) -> Result<RunOutcome, RunError> {
    check_memory(scn, opts.max_memory_bytes.unwrap_or_else(default_limit))?;
    let _claim = Claim::fresh(out)?;
    let result = dispatch(scn, out, obs, opts, None);
    finish_manifest(out, result)
}

/// An output folder held by one run: locked (a second run into it is refused) and recording
/// what the run writes into its manifest, until it drops.
#[derive(Debug)]
pub(crate) struct Claim {
    _lock: OutputLock,
    _recording: crate::output::atomic::Recording,
}

impl Claim {
    /// `out` for a new run: created if need be, locked, and emptied of the files the previous
    /// run there wrote (its manifest, and the checkpoint of a version without manifests).
    pub(crate) fn fresh(out: &Path) -> Result<Self, RunError> {
        prepare_output_dir(out)?;
        let lock = OutputLock::acquire(out)?;
        Manifest::read(out).remove_files()?;
        let recording = crate::output::atomic::record_into(out);
        let stale = out.join(CHECKPOINT_FILE);
        if stale.exists() {
            std::fs::remove_file(&stale).map_err(|e| OutputError::io(&stale, e))?;
        }
        Ok(Self {
            _lock: lock,
            _recording: recording,
        })
    }

    /// `out` of a run that goes on: locked and recording, its files kept.
    pub(crate) fn resumed(out: &Path) -> Result<Self, RunError> {
        let lock = OutputLock::acquire(out)?;
        Ok(Self {
            _lock: lock,
            _recording: crate::output::atomic::record_into(out),
        })
    }
}

/// Continue the run in `out` from its checkpoint (`checkpoint.gsck`), with the scenario the
/// checkpoint holds; the outputs are bitwise those of the run that was never stopped (apart
/// from wall times).
pub fn resume(
    out: &Path,
    obs: &mut dyn Observer,
    opts: &RunOptions,
) -> Result<RunOutcome, RunError> {
    if !out.is_dir() {
        return Err(RunError::Scenario(crate::scenario::invalid(
            "--resume",
            out.display(),
            "is not a folder of a run".into(),
        )));
    }
    let path = out.join(CHECKPOINT_FILE);
    let _claim = Claim::resumed(out)?;
    if !path.exists() {
        return Err(RunError::Scenario(crate::scenario::invalid(
            "--resume",
            out.display(),
            format!(
                "holds no {CHECKPOINT_FILE}: a run writes one every output.checkpoint_every_s of its main phase, on an interrupt and at the end (none before a coupled run's inflation is over); run the scenario again"
            ),
        )));
    }
    let ck = read_checkpoint(out)?;
    let source = path.display().to_string();
    let scn = Scenario::from_toml(&ck.scenario, Some(&source), &[])?;
    check_memory(&scn, opts.max_memory_bytes.unwrap_or_else(default_limit))?;
    let result = dispatch(&scn, out, obs, opts, Some(ck.state));
    finish_manifest(out, result)
}

/// The summary of an earlier run in `dir` (any status) when it was made by this gastrosim
/// version and ran the same resolved scenario as `s` (its `scenario.toml`).
pub fn earlier_run(s: &Scenario, dir: &Path) -> Option<Summary> {
    let text = std::fs::read_to_string(dir.join("scenario.toml")).ok()?;
    let earlier = Scenario::from_toml(&text, None, &[])
        .ok()?
        .resolved()
        .ok()?;
    if earlier != s.resolved().ok()? {
        return None;
    }
    let summary: Summary =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).ok()?).ok()?;
    (summary.gastrosim_version == env!("CARGO_PKG_VERSION")).then_some(summary)
}

/// Compact the manifest of `out` (the commits appended to it); a run that succeeded and
/// whose manifest cannot be written has failed.
pub(super) fn finish_manifest(
    out: &Path,
    result: Result<RunOutcome, RunError>,
) -> Result<RunOutcome, RunError> {
    let recorded = Manifest::compact(out);
    match (result, recorded) {
        (Ok(_), Err(e)) => Err(RunError::Failed {
            message: e.to_string(),
            summary_written: true,
            source: Some(Box::new(e)),
        }),
        (r, _) => r,
    }
}

fn dispatch(
    scn: &Scenario,
    out: &Path,
    obs: &mut dyn Observer,
    opts: &RunOptions,
    resume: Option<crate::state::State>,
) -> Result<RunOutcome, RunError> {
    match scn.time.mode {
        TimeMode::Frozen => phases::run_frozen(scn, out, obs, opts, resume),
        TimeMode::Electromechanical => phases::run_electromechanical(scn, out, obs, opts, resume),
        TimeMode::Relax | TimeMode::Dynamic => phases::run_mechanics(scn, out, obs, opts, resume),
    }
}
