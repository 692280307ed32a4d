//! What keeps a run safe on the loop: the interrupt, the periodic checkpoint and the
//! running `summary.json`, and the state a resumed run continues from.

use crate::model::Model;
use crate::output::checkpoint::{self, CheckpointError};
use crate::output::summary::{RunFacts, Summary};
use crate::output::write_atomic;
use crate::simulation::{
    Callback, CallbackError, Clock, Control, Interrupt, Next, Schedule, Simulation, Status,
};
use crate::state::State;
use crate::units;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The checkpoint file of a run, in its output folder.
pub const CHECKPOINT_FILE: &str = "checkpoint.gsck";

/// How a run is driven besides its scenario.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Stop at the next step boundary once raised (status `interrupted`, a checkpoint).
    pub interrupt: Option<Interrupt>,
    /// Refuse a scenario whose memory estimate exceeds this (bytes); `None`: 80 % of the
    /// machine's memory ([`super::memory::default_limit`]).
    pub max_memory_bytes: Option<f64>,
}

/// One run's guards, shared by its phases.
pub(super) struct Session {
    out: PathBuf,
    scenario_toml: String,
    scenario_name: String,
    grid: crate::grid::Grid,
    start: Instant,
    interrupt: Option<Interrupt>,
    checkpoint_every_ms: Option<f64>,
    output_every_ms: f64,
    /// Run-level entries every checkpoint carries (the inflated state of a coupled run).
    extra: State,
    /// The state to continue from.
    resume: Option<State>,
}

impl Session {
    pub(super) fn new(
        scn: &crate::scenario::Scenario,
        out: &Path,
        grid: crate::grid::Grid,
        opts: &RunOptions,
        resume: Option<State>,
    ) -> Self {
        let o = &scn.output;
        Self {
            out: out.to_path_buf(),
            scenario_toml: scn.to_toml(),
            scenario_name: scn.name.clone(),
            grid,
            start: Instant::now(),
            interrupt: opts.interrupt.clone(),
            checkpoint_every_ms: o.checkpoint.then_some(o.checkpoint_every_s * units::SECOND),
            output_every_ms: o.every_s.map_or(f64::INFINITY, |s| s * units::SECOND),
            extra: State::new(),
            resume,
        }
    }

    /// The state the run continues from, if it is resumed.
    pub(super) fn resumed(&self) -> Option<&State> {
        self.resume.as_ref()
    }

    /// The interrupt, if any.
    pub(super) fn interrupt(&self) -> Option<&Interrupt> {
        self.interrupt.as_ref()
    }

    /// Carry `entries` in every checkpoint of the run.
    pub(super) fn carry(&mut self, entries: State) {
        self.extra.extend(&entries);
    }

    /// The running summary now (`status = running`), e.g. before a phase without a loop.
    pub(super) fn running(&self, t: f64, steps: u64) -> Result<(), crate::output::OutputError> {
        write_running(&self.out, &self.facts(), t, steps)
    }

    fn facts(&self) -> RunFacts {
        RunFacts::now(
            Status::Running,
            None,
            &self.scenario_name,
            self.grid,
            self.start,
        )
    }

    /// Put the guards on the loop: the interrupt, the checkpoint (every
    /// `output.checkpoint_every_s`, on an interrupt and at the end) and the running summary
    /// (at the start and every `output.every_s`). Add them after the writers and before
    /// the progress reporter, in the same order for a fresh and a resumed run.
    pub(super) fn attach<'a, M: Model + 'a>(&'a self, sim: &mut Simulation<'a, M>) {
        if let Some(i) = &self.interrupt {
            sim.interrupt_on(i.clone());
        }
        sim.add_callback(
            Schedule::every_ms(self.output_every_ms),
            RunningSummary { session: self },
        );
        if let Some(every) = self.checkpoint_every_ms {
            let path = self.out.join(CHECKPOINT_FILE);
            sim.checkpoint_on(Schedule::every_ms(every), move |s: &State, _c: &Clock| {
                let bytes = checkpoint::encode_parts(&self.scenario_toml, &[&self.extra, s]);
                write_atomic(&path, &bytes).map_err(CallbackError::Output)
            });
        }
    }
}

fn write_running(
    out: &Path,
    facts: &RunFacts,
    t: f64,
    steps: u64,
) -> Result<(), crate::output::OutputError> {
    let s = Summary::running(facts.clone(), t, steps);
    write_atomic(&out.join("summary.json"), s.to_json().as_bytes())
}

/// `summary.json` with `status = running`, at the start and on its schedule.
struct RunningSummary<'s> {
    session: &'s Session,
}

impl<M: Model> Callback<M> for RunningSummary<'_> {
    fn call(&mut self, _m: &mut M, clock: &Clock, _at: f64) -> Next {
        let s = self.session;
        write_running(&s.out, &s.facts(), clock.t, clock.steps)?;
        Ok(Control::Continue)
    }
    fn resume(&mut self, m: &mut M, clock: &Clock) -> Next {
        self.call(m, clock, clock.t)
    }
}

/// Read the checkpoint of the run in `out`.
pub fn read_checkpoint(out: &Path) -> Result<checkpoint::Checkpoint, CheckpointError> {
    checkpoint::read(&out.join(CHECKPOINT_FILE))
}

/// The error of a checkpoint whose state does not fit the run it is resumed into.
pub(super) fn misfit(e: crate::state::StateError) -> super::RunError {
    super::RunError::Scenario(crate::scenario::invalid(
        "--resume",
        CHECKPOINT_FILE,
        format!("does not fit the run its scenario describes: {e}"),
    ))
}
