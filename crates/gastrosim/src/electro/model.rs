//! The cell model chosen by a scenario, as one enum: static dispatch by `match` (one
//! predictable branch per node-step; every arm inlines).

use super::aliev2000::Aliev2000;
use super::cell::{CellModel, MAX_CURRENTS, MAX_STATE};
use super::hh1952::Hh1952;
use super::nagumo::Nagumo;
use super::smooth_muscle::SmoothMuscle;

/// Any of the built-in cell models.
#[derive(Debug, Clone)]
pub enum Cell {
    /// The paper's smooth-muscle cell (eqs 8, 9, 12, 13, corrected).
    SmoothMuscle(SmoothMuscle),
    /// Hodgkin–Huxley 1952 squid axon.
    Hh1952(Hh1952),
    /// Nagumo bistable reaction.
    Nagumo(Nagumo),
    /// The two-variable slow-wave cell of Aliev, Richards & Wikswo (2000).
    Aliev2000(Aliev2000),
}

macro_rules! forward {
    ($self:ident, $m:ident => $e:expr) => {
        match $self {
            Cell::SmoothMuscle($m) => $e,
            Cell::Hh1952($m) => $e,
            Cell::Nagumo($m) => $e,
            Cell::Aliev2000($m) => $e,
        }
    };
}

impl CellModel for Cell {
    fn name(&self) -> &'static str {
        forward!(self, m => m.name())
    }
    fn n_state(&self) -> usize {
        forward!(self, m => m.n_state())
    }
    fn state_names(&self) -> &'static [&'static str] {
        forward!(self, m => m.state_names())
    }
    fn state_units(&self) -> &'static [&'static str] {
        forward!(self, m => m.state_units())
    }
    fn resting_state(&self) -> [f64; MAX_STATE] {
        forward!(self, m => m.resting_state())
    }
    fn rhs(&self, y: &[f64; MAX_STATE], i_stim: f64, dy: &mut [f64; MAX_STATE]) {
        forward!(self, m => m.rhs(y, i_stim, dy))
    }
    #[inline(always)]
    fn step(&self, y: &mut [f64; MAX_STATE], dt: f64, i_stim: f64) {
        forward!(self, m => m.step(y, dt, i_stim))
    }
    fn prepare_step_tables(&mut self, dts: &[f64]) {
        forward!(self, m => m.prepare_step_tables(dts))
    }
    #[inline(always)]
    fn step_adjoint(&self, y: &mut [f64; MAX_STATE], dt: f64, i_stim: f64) {
        forward!(self, m => m.step_adjoint(y, dt, i_stim))
    }
    fn i_ion(&self, y: &[f64; MAX_STATE]) -> f64 {
        forward!(self, m => m.i_ion(y))
    }
    fn c_m(&self) -> f64 {
        forward!(self, m => m.c_m())
    }
    fn dt_max_hint(&self) -> f64 {
        forward!(self, m => m.dt_max_hint())
    }
    fn current_names(&self) -> &'static [&'static str] {
        forward!(self, m => m.current_names())
    }
    fn current_units(&self) -> &'static [&'static str] {
        forward!(self, m => m.current_units())
    }
    fn eval_currents(&self, y: &[f64; MAX_STATE], out: &mut [f64; MAX_CURRENTS]) {
        forward!(self, m => m.eval_currents(y, out))
    }
}
