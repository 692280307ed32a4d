//! The contract of a callback or output writer on the time loop.

use super::{CallbackError, Status, Stopped};
use crate::state::{State, StateError};

/// What a callback's start and due hooks return: go on or stop, or why it failed.
pub type Next = Result<Control, CallbackError>;

/// What a callback's final hook returns.
pub type Done = Result<(), CallbackError>;

/// The loop's clock when a callback acts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clock {
    /// Simulated time (ms).
    pub t: f64,
    /// Steps taken.
    pub steps: u64,
    /// The model's current step (ms).
    pub dt: f64,
    /// Wall time since the loop started (s).
    pub wall_s: f64,
}

/// What a callback tells the loop.
#[derive(Debug, Clone, PartialEq)]
pub enum Control {
    /// Go on.
    Continue,
    /// End the run with this status (e.g. equilibrium reached).
    Stop(Stopped),
}

/// How the run ended, for the final hooks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct End {
    /// Complete, incomplete or failed.
    pub status: Status,
}

impl End {
    /// Whether the state is a sound one (the run did not fail): final frames, maps and
    /// tables are written only then.
    pub fn sound(&self) -> bool {
        self.status != Status::Failed
    }
}

/// A callback: acts at the start, whenever its schedule is due, and at the end. Writers only
/// read the model; the mutable access is for diagnostics that a callback brings up to date
/// (an equilibrium residual).
pub trait Callback<M: ?Sized> {
    /// At the initial state, before the first step. By default the start counts as a due
    /// time (`call` at the clock's time), so writers record the initial state.
    fn initialize(&mut self, model: &mut M, clock: &Clock) -> Next {
        self.call(model, clock, clock.t)
    }
    /// When the schedule is due; `at` is the scheduled time (ms: a listed time, or the
    /// clock's time for interval schedules).
    fn call(&mut self, model: &mut M, clock: &Clock, at: f64) -> Next;
    /// Once, after the loop stopped (also after a failure: see [`End::sound`]).
    fn finalize(&mut self, _model: &mut M, _clock: &Clock, _end: &End) -> Done {
        Ok(())
    }
    /// Instead of [`Self::initialize`], when the run continues from a checkpoint: the
    /// callback's state has been restored ([`Self::restore_state`]) and the state it saw at
    /// the checkpoint is the model's. Writes nothing by default.
    fn resume(&mut self, _model: &mut M, _clock: &Clock) -> Next {
        Ok(Control::Continue)
    }
    /// Write what the callback has accumulated (a writer's table, its frame count) under
    /// `prefix` into `out`, for a checkpoint. A callback whose output depends only on the
    /// model at the time it acts keeps the default (nothing).
    fn save_state(&self, _prefix: &str, _out: &mut State) {}
    /// Read back what [`Self::save_state`] wrote.
    fn restore_state(&mut self, _prefix: &str, _s: &State) -> Result<(), StateError> {
        Ok(())
    }
}

/// A borrowed callback is a callback: the caller keeps it and reads its results after the
/// run.
impl<M: ?Sized, C: Callback<M> + ?Sized> Callback<M> for &mut C {
    fn initialize(&mut self, model: &mut M, clock: &Clock) -> Next {
        (**self).initialize(model, clock)
    }
    fn call(&mut self, model: &mut M, clock: &Clock, at: f64) -> Next {
        (**self).call(model, clock, at)
    }
    fn finalize(&mut self, model: &mut M, clock: &Clock, end: &End) -> Done {
        (**self).finalize(model, clock, end)
    }
    fn resume(&mut self, model: &mut M, clock: &Clock) -> Next {
        (**self).resume(model, clock)
    }
    fn save_state(&self, prefix: &str, out: &mut State) {
        (**self).save_state(prefix, out)
    }
    fn restore_state(&mut self, prefix: &str, s: &State) -> Result<(), StateError> {
        (**self).restore_state(prefix, s)
    }
}

/// A closure `f(model, clock, at)` is a callback.
pub struct FnCallback<F>(pub F);

impl<M, F> Callback<M> for FnCallback<F>
where
    F: FnMut(&mut M, &Clock, f64) -> Next,
{
    fn call(&mut self, model: &mut M, clock: &Clock, at: f64) -> Next {
        (self.0)(model, clock, at)
    }
}
