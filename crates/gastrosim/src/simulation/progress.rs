//! Progress reports of a running loop, for a progress bar or a log.

use super::{Callback, Clock, Control, Next};
use crate::model::Model;
use crate::units;
use serde::Serialize;

/// Progress of a run, reported to an [`Observer`].
#[derive(Debug, Clone, Serialize)]
pub struct Progress {
    /// The phase (`inflation`, `coupled`, `relaxation`, …).
    pub phase: &'static str,
    /// Simulated time (s).
    pub t_s: f64,
    /// End time (s) of the phase, if it has one.
    pub t_end_s: Option<f64>,
    /// The residual a relaxation stops at, if the phase is one.
    pub tolerance: Option<f64>,
    /// How far the phase is, 0 to 1, when it can be measured: `t/t_end` for a phase with an
    /// end time; for a relaxation the residual's progress on a log scale from the largest
    /// residual seen to the tolerance, `ln(r_max/r)/ln(r_max/tol)` (the best so far, so
    /// that it does not run backwards). `None` until there is something to measure.
    pub fraction: Option<f64>,
    /// Steps so far.
    pub steps: u64,
    /// Current time step (s).
    pub dt_s: f64,
    /// Equilibrium residual (relaxations).
    pub residual: Option<f64>,
    /// Wall time of the phase so far (s).
    pub wall_s: f64,
    /// Steps per wall second.
    pub steps_per_s: f64,
}

/// Receives progress and notes from a run (the CLI draws a bar; tests ignore them).
pub trait Observer: Send {
    /// Called every few hundred milliseconds of wall time.
    fn progress(&mut self, _p: &Progress) {}
    /// A one-line note (setup facts, frame written, …).
    fn note(&mut self, _msg: &str) {}
    /// A one-line warning: something the user must know before trusting the run (by default
    /// a note).
    fn warn(&mut self, msg: &str) {
        self.note(msg)
    }
}

/// An observer that ignores everything.
pub struct Silent;
impl Observer for Silent {}

/// What ends a phase, for its progress.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Goal {
    /// An end time (s).
    Time(f64),
    /// A relaxation to this residual.
    Residual(f64),
}

/// A callback that reports [`Progress`] to an observer (on a wall-time schedule).
pub struct ProgressReporter<'o> {
    observer: &'o mut dyn Observer,
    phase: &'static str,
    goal: Goal,
    largest_residual: f64,
    best: f64,
}

impl<'o> ProgressReporter<'o> {
    /// Report the phase `phase`, which ends at `goal`, to `observer`.
    pub fn new(observer: &'o mut dyn Observer, phase: &'static str, goal: Goal) -> Self {
        Self {
            observer,
            phase,
            goal,
            largest_residual: 0.0,
            best: 0.0,
        }
    }

    /// The measured fraction of the phase done (see [`Progress::fraction`]).
    fn fraction(&mut self, t_s: f64, residual: Option<f64>) -> Option<f64> {
        match self.goal {
            Goal::Time(end) if end > 0.0 => Some((t_s / end).clamp(0.0, 1.0)),
            Goal::Time(_) => None,
            Goal::Residual(tol) => {
                let r = residual.filter(|r| r.is_finite() && *r > 0.0)?;
                self.largest_residual = self.largest_residual.max(r);
                if tol.is_nan() || tol <= 0.0 || self.largest_residual <= tol {
                    return (r <= tol).then_some(1.0);
                }
                let f = (self.largest_residual / r).ln() / (self.largest_residual / tol).ln();
                self.best = self.best.max(f.clamp(0.0, 1.0));
                Some(self.best)
            }
        }
    }
}

impl<M: Model> Callback<M> for ProgressReporter<'_> {
    fn call(&mut self, model: &mut M, clock: &Clock, _at: f64) -> Next {
        let t_s = units::to_seconds(clock.t);
        let residual = model.residual();
        let fraction = self.fraction(t_s, residual);
        self.observer.progress(&Progress {
            phase: self.phase,
            t_s,
            t_end_s: match self.goal {
                Goal::Time(end) => Some(end),
                Goal::Residual(_) => None,
            },
            tolerance: match self.goal {
                Goal::Residual(tol) => Some(tol),
                Goal::Time(_) => None,
            },
            fraction,
            steps: clock.steps,
            dt_s: units::to_seconds(clock.dt),
            residual,
            wall_s: clock.wall_s,
            steps_per_s: clock.steps as f64 / clock.wall_s.max(1e-9),
        });
        Ok(Control::Continue)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The fraction of a relaxation follows the residual on a log scale from the largest
    /// seen to the tolerance and never runs backwards; a timed phase is t / t_end.
    #[test]
    fn progress_fractions_are_measured() {
        let mut silent = Silent;
        let mut r = ProgressReporter::new(&mut silent, "inflation", Goal::Residual(1e-6));
        assert_eq!(r.fraction(0.1, None), None);
        assert_eq!(r.fraction(0.1, Some(f64::NAN)), None);
        assert_eq!(r.fraction(0.1, Some(1e-2)), Some(0.0));
        let f = r.fraction(0.2, Some(1e-4)).unwrap();
        assert!((f - 0.5).abs() < 1e-12, "{f}");
        assert_eq!(r.fraction(0.3, Some(1e-3)), Some(f), "no running backwards");
        assert_eq!(r.fraction(0.4, Some(1e-6)), Some(1.0));
        let mut silent = Silent;
        let mut t = ProgressReporter::new(&mut silent, "coupled", Goal::Time(6.0));
        assert_eq!(t.fraction(1.5, None), Some(0.25));
        assert_eq!(t.fraction(7.0, None), Some(1.0));
    }
}
