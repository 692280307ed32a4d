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
//! model.finish(); finalize every callback with the outcome
//! ```
//!
//! Progress, probes, frames, maps, figures and the equilibrium test are callbacks; the
//! non-finite check is on by default (every step). The loop never writes a file itself.

mod callback;
mod progress;
pub mod schedule;

pub use callback::{Callback, Clock, Control, Done, End, FnCallback, Next};
pub use progress::{Goal, Observer, Progress, ProgressReporter, Silent};
pub use schedule::Schedule;

use crate::model::{Model, NonFinite};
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

type Verdict<'a, M> = Box<dyn Fn(&M) -> Stopped + 'a>;

struct StopRule<'a, M> {
    limit: Limit,
    verdict: Verdict<'a, M>,
}

struct Scheduled<'a, M> {
    schedule: Schedule,
    callback: Box<dyn Callback<M> + 'a>,
}

/// A model, its stop rules and its callbacks.
pub struct Simulation<'a, M: Model> {
    model: M,
    stops: Vec<StopRule<'a, M>>,
    callbacks: Vec<Scheduled<'a, M>>,
    nan_check: Schedule,
    t_stop: f64,
    start: Option<Instant>,
    ended: Option<Outcome<M::Error>>,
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
        }
    }

    /// Stop when `limit` is met; `verdict` says with which status (e.g. the end time of a
    /// dynamic run is complete, that of a relaxation incomplete). Rules are checked before
    /// every step, in the order they were added.
    pub fn stop_at(&mut self, limit: Limit, verdict: impl Fn(&M) -> Stopped + 'a) -> &mut Self {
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
        callback: impl Callback<M> + 'a,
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
        None
    }

    /// Finish the model and the callbacks and record the outcome.
    fn end(&mut self, stopped: Stopped, mut failure: Option<Failure<M::Error>>) {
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
