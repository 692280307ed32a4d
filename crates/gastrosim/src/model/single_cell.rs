//! One cell under a stimulus train as a [`Model`] (`gastrosim cell`): a single node whose
//! "probe" records every state variable and current.

use super::{
    find_non_finite, Field, Model, NonFinite, ProbeSite, Quantity, SummaryScalars, Timing,
};
use crate::electro::cell::{CellModel, MAX_CURRENTS, MAX_STATE};
use crate::electro::single_cell::StimulusTrain;
use crate::electro::Cell;
use crate::state::{State, StateError};
use crate::vec3::V3;

/// A cell, its state and its stimulus, stepped at a fixed `dt` from its resting state.
/// The clock is `steps · dt` (no accumulated round-off), and each step uses the stimulus'
/// mean over the step ([`StimulusTrain::mean_current`]), as
/// [`crate::electro::single_cell::simulate`] does.
#[derive(Debug, Clone)]
pub struct SingleCell {
    cell: Cell,
    stimulus: StimulusTrain,
    y: [f64; MAX_STATE],
    dt: f64,
    steps: u64,
}

impl SingleCell {
    /// The cell at rest.
    pub fn new(cell: Cell, stimulus: StimulusTrain, dt: f64) -> Self {
        Self {
            y: cell.resting_state(),
            cell,
            stimulus,
            dt,
            steps: 0,
        }
    }
    /// The cell model.
    pub fn cell(&self) -> &Cell {
        &self.cell
    }
    /// The state (entries beyond the model's count are 0).
    pub fn state(&self) -> &[f64; MAX_STATE] {
        &self.y
    }
}

/// A single cell has no grid.
const NO_POSITIONS: &[V3] = &[];

impl Model for SingleCell {
    type Error = std::convert::Infallible;

    fn timing(&self) -> Timing {
        Timing::new(self.steps as f64 * self.dt, self.steps, self.dt)
    }
    fn advance(&mut self, _t_stop: f64) -> Result<(), Self::Error> {
        let t = self.time();
        let i = self.stimulus.mean_current(t, t + self.dt);
        self.cell.step(&mut self.y, self.dt, i);
        self.steps += 1;
        Ok(())
    }
    fn positions(&self) -> &[V3] {
        NO_POSITIONS
    }
    fn fields(&self) -> Vec<Field> {
        Vec::new()
    }
    fn probe_quantities(&self) -> Vec<Quantity> {
        self.cell
            .state_names()
            .iter()
            .zip(self.cell.state_units())
            .chain(
                self.cell
                    .current_names()
                    .iter()
                    .zip(self.cell.current_units()),
            )
            .map(|(n, u)| Quantity::new(n, u))
            .collect()
    }
    fn probe_values(&self, sites: &[ProbeSite], out: &mut Vec<f64>) {
        let ns = self.cell.n_state();
        let mut cur = [0.0; MAX_CURRENTS];
        self.cell.eval_currents(&self.y, &mut cur);
        let nc = self.cell.current_names().len();
        for _ in sites {
            out.extend_from_slice(&self.y[..ns]);
            out.extend_from_slice(&cur[..nc]);
        }
    }
    fn check_finite(&self) -> Result<(), NonFinite> {
        let ns = self.cell.n_state();
        find_non_finite("state", self.y[..ns].iter().copied(), self.time())
    }
    fn summary_scalars(&self) -> SummaryScalars {
        SummaryScalars::without_membrane(self.dt, f64::INFINITY, 0.0, &[])
    }
    fn save_state(&self) -> State {
        let mut s = State::new();
        s.put_f64("cell.y", &self.y);
        s.put_u64("cell.steps", &[self.steps]);
        s
    }
    fn restore_state(&mut self, s: &State) -> Result<(), StateError> {
        s.read_f64("cell.y", &mut self.y)?;
        self.steps = s.u64s_exact("cell.steps", 1)?[0];
        Ok(())
    }
}
