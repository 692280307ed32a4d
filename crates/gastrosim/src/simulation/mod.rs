//! The time loop: one for every run.
//!
//! A [`Simulation`] owns a [`Model`], the clock's stop rules and a list of callbacks, each on
//! a [`Schedule`]. [`Simulation::run`] is (after Oceananigans' `run!`):
//!
//! ```text
//! initialize every callback at the initial state
//! loop:
//!     the first stop rule that is met (time, steps, wall time) ends the run
//!     model.advance(t_stop)                       — a model error ends the run (failed)
//!     non-finite check (on its schedule)          — a non-finite value ends the run (failed)
//!     every callback whose schedule is due, in the order they were added
//!                                                 — a callback may end the run (e.g. at equilibrium)
//!     the checkpoint (on its schedule)            — a snapshot of the model, the schedules
//!                                                   and every callback, handed to its sink
//! an interrupt (checked before every step) ends the run (interrupted)
//! the checkpoint of a run that did not fail; model.finish(); finalize every callback
//! ```
//!
//! Progress, probes, frames, maps, figures and the equilibrium test are callbacks; the
//! non-finite check is on by default (every step). The loop never writes a file itself.
//! [`Simulation::resume`] continues from a snapshot: the model, the schedules and the
//! callbacks' states are restored and the callbacks' `resume` hooks run instead of their
//! `initialize` hooks, so that the resumed run writes bitwise what the uninterrupted one
//! writes.

mod callback;
mod interrupt;
mod progress;
pub mod schedule;

pub use callback::{Callback, Clock, Control, Done, End, FnCallback, Next};
pub use interrupt::{signal_name, Interrupt};
pub use progress::{Goal, Observer, Progress, ProgressReporter, Silent};
pub use schedule::Schedule;

use crate::model::{Model, NonFinite};
use crate::state::{State, StateError};
use serde::Serialize;
use std::time::Instant;

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Status {
    /// The stop rule was met (equilibrium reached, or the end time).
    Complete,
    /// Stopped at a limit before the stop rule was met.
    Incomplete,
    /// Stopped by an error.
    Failed,
    /// Stopped on request (a signal) at a step boundary; a checkpoint was written where the
    /// run asked for one, and it can be resumed.
    Interrupted,
    /// Still running (only in the `summary.json` of a run in progress, or of one that was
    /// killed).
    Running,
}

impl Status {
    /// The name used in `summary.json` and messages.
    pub fn name(self) -> &'static str {
        match self {
            Status::Complete => "complete",
            Status::Incomplete => "incomplete",
            Status::Failed => "failed",
            Status::Interrupted => "interrupted",
            Status::Running => "running",
        }
    }
}

/// What ended a failed run.
#[derive(Debug)]
pub enum Failure<E> {
    /// The model's step failed.
    Model(E),
    /// The non-finite check found a value.
    NonFinite(NonFinite),
    /// A callback or writer failed.
    Callback(CallbackError),
}

impl<E: std::fmt::Display> std::fmt::Display for Failure<E> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Failure::Model(e) => write!(f, "{e}"),
            Failure::NonFinite(e) => write!(f, "{e}"),
            Failure::Callback(e) => write!(f, "{e}"),
        }
    }
}

impl<E: std::error::Error + 'static> std::error::Error for Failure<E> {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Failure::Model(e) => Some(e),
            Failure::NonFinite(e) => Some(e),
            Failure::Callback(e) => Some(e),
        }
    }
}

/// Why a callback failed.
#[derive(Debug, thiserror::Error)]
pub enum CallbackError {
    /// An output file could not be written.
    #[error(transparent)]
    Output(#[from] crate::output::OutputError),
}

/// The end of a run.
#[derive(Debug)]
pub struct Outcome<E> {
    /// Complete, incomplete or failed.
    pub status: Status,
    /// Why it is incomplete (the stop rule's reason).
    pub reason: Option<String>,
    /// Why it failed.
    pub failure: Option<Failure<E>>,
    /// Wall time of the loop (s).
    pub wall_s: f64,
}

/// What a stop rule says when it ends the run.
#[derive(Debug, Clone, PartialEq)]
pub struct Stopped {
    /// The run's status.
    pub status: Status,
    /// Why (for an incomplete run).
    pub reason: Option<String>,
}

impl Stopped {
    /// The goal was reached.
    pub fn complete() -> Self {
        Self {
            status: Status::Complete,
            reason: None,
        }
    }
    /// A limit was reached first.
    pub fn incomplete(reason: String) -> Self {
        Self {
            status: Status::Incomplete,
            reason: Some(reason),
        }
    }
}

/// The quantity a stop rule watches.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Limit {
    /// Simulated time (ms): met when `t ≥ t_stop` (to 1e-9 relative).
    Time(f64),
    /// Steps: met when `steps ≥ n`.
    Steps(u64),
    /// Wall time of the loop (s).
    Wall(f64),
}

type Verdict<'a, M> = Box<dyn Fn(&M) -> Stopped + Send + 'a>;

struct StopRule<'a, M> {
    limit: Limit,
    verdict: Verdict<'a, M>,
}

struct Scheduled<'a, M> {
    schedule: Schedule,
    callback: Box<dyn Callback<M> + Send + 'a>,
}

/// Where the loop's snapshots go (a checkpoint file).
pub type CheckpointSink<'a> =
    Box<dyn FnMut(&State, &Clock) -> Result<(), CallbackError> + Send + 'a>;

/// A model, its stop rules and its callbacks.
pub struct Simulation<'a, M: Model> {
    model: M,
    stops: Vec<StopRule<'a, M>>,
    callbacks: Vec<Scheduled<'a, M>>,
    nan_check: Schedule,
    t_stop: f64,
    start: Option<Instant>,
    ended: Option<Outcome<M::Error>>,
    interrupt: Option<Interrupt>,
    checkpoint: Option<(Schedule, CheckpointSink<'a>)>,
}

impl<'a, M: Model> Simulation<'a, M> {
    /// A simulation of `model` with the non-finite check after every step and no stop rule
    /// (add one: [`Self::stop_at`]).
    pub fn new(model: M) -> Self {
        Self {
            model,
            stops: Vec::new(),
            callbacks: Vec::new(),
            nan_check: Schedule::every_steps(1),
            t_stop: f64::INFINITY,
            start: None,
            ended: None,
            interrupt: None,
            checkpoint: None,
        }
    }

    /// End the run (status [`Status::Interrupted`]) at the first step boundary after
    /// `interrupt` is raised.
    pub fn interrupt_on(&mut self, interrupt: Interrupt) -> &mut Self {
        self.interrupt = Some(interrupt);
        self
    }

    /// Hand a snapshot of the whole loop ([`Self::snapshot`]) to `sink` on `schedule`
    /// (after the callbacks of the step), and at the end of a run that did not fail (before
    /// the final hooks, so that a resumed run continues as if it had never stopped).
    pub fn checkpoint_on(
        &mut self,
        schedule: Schedule,
        sink: impl FnMut(&State, &Clock) -> Result<(), CallbackError> + Send + 'a,
    ) -> &mut Self {
        self.checkpoint = Some((schedule, Box::new(sink)));
        self
    }

    /// The state of the whole loop: the model's, every schedule's and every callback's.
    pub fn snapshot(&self) -> State {
        let mut s = self.model.save_state();
        for (i, c) in self.callbacks.iter().enumerate() {
            let p = format!("loop.{i}");
            c.schedule.save_state(&format!("{p}.schedule"), &mut s);
            c.callback.save_state(&p, &mut s);
        }
        if let Some((sched, _)) = &self.checkpoint {
            sched.save_state("loop.checkpoint", &mut s);
        }
        s
    }

    /// Continue from a snapshot of a loop built the same way (same model, callbacks in the
    /// same order): restores everything [`Self::snapshot`] wrote and runs the callbacks'
    /// `resume` hooks instead of their `initialize` hooks. Before the first step only.
    pub fn resume(&mut self, s: &State) -> Result<(), StateError> {
        assert!(self.start.is_none(), "resume before the first step");
        self.model.restore_state(s)?;
        for (i, c) in self.callbacks.iter_mut().enumerate() {
            let p = format!("loop.{i}");
            c.schedule.restore_state(&format!("{p}.schedule"), s)?;
            c.callback.restore_state(&p, s)?;
        }
        if let Some((sched, _)) = &mut self.checkpoint {
            sched.restore_state("loop.checkpoint", s)?;
        }
        self.start = Some(Instant::now());
        let clock = self.clock();
        for c in &mut self.callbacks {
            let r = c.callback.resume(&mut self.model, &clock);
            let end = match r {
                Ok(Control::Continue) => None,
                Ok(Control::Stop(st)) => Some((st, None)),
                Err(e) => Some((failed(), Some(Failure::Callback(e)))),
            };
            if let Some((st, f)) = end {
                self.end(st, f);
                return Ok(());
            }
        }
        // A snapshot taken at the end of a run that ended (not interrupted) only re-does the
        // final hooks: the run does not step on past where it stopped.
        if let Ok(code) = s.u64s_exact("loop.end", 1) {
            let status = match code[0] {
                0 => Some(Status::Complete),
                1 => Some(Status::Incomplete),
                _ => None,
            };
            if let Some(status) = status {
                let reason = s.text("loop.end_reason").ok().map(str::to_string);
                self.end(Stopped { status, reason }, None);
            }
        }
        Ok(())
    }

    /// Stop when `limit` is met; `verdict` says with which status (e.g. the end time of a
    /// dynamic run is complete, that of a relaxation incomplete). Rules are checked before
    /// every step, in the order they were added.
    pub fn stop_at(
        &mut self,
        limit: Limit,
        verdict: impl Fn(&M) -> Stopped + Send + 'a,
    ) -> &mut Self {
        if let Limit::Time(t) = limit {
            self.t_stop = self.t_stop.min(t);
        }
        self.stops.push(StopRule {
            limit,
            verdict: Box::new(verdict),
        });
        self
    }

    /// Run `callback` on `schedule` (and at the start and the end, through its hooks).
    pub fn add_callback(
        &mut self,
        schedule: Schedule,
        callback: impl Callback<M> + Send + 'a,
    ) -> &mut Self {
        self.callbacks.push(Scheduled {
            schedule,
            callback: Box::new(callback),
        });
        self
    }

    /// Check the state for non-finite values on `schedule` instead of after every step
    /// ([`Schedule::Never`] switches the check off).
    pub fn set_nan_check(&mut self, schedule: Schedule) -> &mut Self {
        self.nan_check = schedule;
        self
    }

    /// The model.
    pub fn model(&self) -> &M {
        &self.model
    }

    /// The model, after the run.
    pub fn into_model(self) -> M {
        self.model
    }

    fn clock(&self) -> Clock {
        Clock {
            t: self.model.time(),
            steps: self.model.steps(),
            dt: self.model.dt(),
            wall_s: self.start.map_or(0.0, |s| s.elapsed().as_secs_f64()),
        }
    }

    /// Call the initial hooks (once).
    fn initialize(&mut self) -> Option<(Stopped, Option<Failure<M::Error>>)> {
        self.start = Some(Instant::now());
        let clock = self.clock();
        for c in &mut self.callbacks {
            match c.callback.initialize(&mut self.model, &clock) {
                Ok(Control::Continue) => {}
                Ok(Control::Stop(s)) => return Some((s, None)),
                Err(e) => return Some((failed(), Some(Failure::Callback(e)))),
            }
        }
        None
    }

    /// The first stop rule that is met.
    fn stop_rule(&self, clock: &Clock) -> Option<Stopped> {
        self.stops.iter().find_map(|r| {
            let met = match r.limit {
                Limit::Time(t) => clock.t >= t - schedule::slack(t),
                Limit::Steps(n) => clock.steps >= n,
                Limit::Wall(s) => clock.wall_s >= s,
            };
            met.then(|| (r.verdict)(&self.model))
        })
    }

    /// One step and the callbacks it makes due; `Some` when the run ends.
    fn step_once(&mut self) -> Option<(Stopped, Option<Failure<M::Error>>)> {
        if let Some(s) = self.stop_rule(&self.clock()) {
            return Some((s, None));
        }
        if let Some(sig) = self.interrupt.as_ref().and_then(Interrupt::raised) {
            return Some((
                Stopped {
                    status: Status::Interrupted,
                    reason: Some(format!(
                        "interrupted by {} at t = {:.6} s",
                        signal_name(sig),
                        crate::units::to_seconds(self.model.time())
                    )),
                },
                None,
            ));
        }
        if let Err(e) = self.model.advance(self.t_stop) {
            return Some((failed(), Some(Failure::Model(e))));
        }
        let clock = self.clock();
        let mut check = false;
        self.nan_check.poll(&clock, |_| check = true);
        if check {
            if let Err(e) = self.model.check_finite() {
                return Some((failed(), Some(Failure::NonFinite(e))));
            }
        }
        for c in &mut self.callbacks {
            let mut result = Ok(Control::Continue);
            let (model, cb) = (&mut self.model, &mut c.callback);
            c.schedule.poll(&clock, |at| {
                if matches!(result, Ok(Control::Continue)) {
                    result = cb.call(model, &clock, at);
                }
            });
            match result {
                Ok(Control::Continue) => {}
                Ok(Control::Stop(s)) => return Some((s, None)),
                Err(e) => return Some((failed(), Some(Failure::Callback(e)))),
            }
        }
        let mut due = false;
        if let Some((sched, _)) = &mut self.checkpoint {
            sched.poll(&clock, |_| due = true);
        }
        if due {
            if let Err(e) = self.write_checkpoint(&clock, None) {
                return Some((failed(), Some(Failure::Callback(e))));
            }
        }
        None
    }

    /// Hand a snapshot to the checkpoint's sink; `ended`: how the run ended, when this is
    /// the checkpoint at its end.
    fn write_checkpoint(
        &mut self,
        clock: &Clock,
        ended: Option<&Stopped>,
    ) -> Result<(), CallbackError> {
        let mut snap = self.snapshot();
        if let Some(st) = ended {
            let code = match st.status {
                Status::Complete => 0,
                Status::Incomplete => 1,
                _ => 2,
            };
            snap.put_u64("loop.end", &[code]);
            if let Some(r) = &st.reason {
                snap.put_text("loop.end_reason", r);
            }
        }
        match &mut self.checkpoint {
            Some((_, sink)) => sink(&snap, clock),
            None => Ok(()),
        }
    }

    /// Finish the model and the callbacks and record the outcome.
    fn end(&mut self, stopped: Stopped, mut failure: Option<Failure<M::Error>>) {
        if failure.is_none() && stopped.status != Status::Failed && self.checkpoint.is_some() {
            let clock = self.clock();
            if let Err(e) = self.write_checkpoint(&clock, Some(&stopped)) {
                failure = Some(Failure::Callback(e));
            }
        }
        self.model.finish();
        let clock = self.clock();
        let mut end = End {
            status: stopped.status,
        };
        for c in &mut self.callbacks {
            if let Err(e) = c.callback.finalize(&mut self.model, &clock, &end) {
                failure.get_or_insert(Failure::Callback(e));
                // The writers after a failed one see a failed run.
                end.status = Status::Failed;
            }
        }
        let status = if failure.is_some() {
            Status::Failed
        } else {
            stopped.status
        };
        self.ended = Some(Outcome {
            status,
            reason: stopped.reason,
            failure,
            wall_s: clock.wall_s,
        });
    }

    /// Advance by up to `n` steps (with the callbacks they make due); returns `true` once the
    /// run has ended (see [`Self::outcome`]). The first call initializes the callbacks.
    pub fn step(&mut self, n: u64) -> bool {
        if self.ended.is_some() {
            return true;
        }
        if self.start.is_none() {
            if let Some((s, f)) = self.initialize() {
                self.end(s, f);
                return true;
            }
        }
        for _ in 0..n {
            if let Some((s, f)) = self.step_once() {
                self.end(s, f);
                return true;
            }
        }
        false
    }

    /// Run to the end: the first stop rule met, a callback's stop, or a failure.
    pub fn run(&mut self) -> &Outcome<M::Error> {
        while !self.step(u64::MAX) {}
        self.ended.as_ref().expect("the run has ended")
    }

    /// The outcome, once the run has ended.
    pub fn outcome(&self) -> Option<&Outcome<M::Error>> {
        self.ended.as_ref()
    }

    /// The model and the outcome, after the run.
    pub fn finish(self) -> (M, Option<Outcome<M::Error>>) {
        (self.model, self.ended)
    }
}

fn failed() -> Stopped {
    Stopped {
        status: Status::Failed,
        reason: None,
    }
}

#[cfg(test)]
mod tests;
