//! The two muscle layers on the frozen reference surface as a [`Model`] (`time.mode =
//! "frozen"`: no mechanics).

use super::fields::{check_layers, layer_quantities, layer_values};
use super::{
    electro_fields, Field, Model, NonFinite, ProbeSite, Quantity, SummaryKey, SummaryScalars,
    Timing,
};
use crate::electro::{Cell, ElectroError, Tissue};
use crate::state::{State, StateError};
use crate::vec3::V3;

/// The electrical tissue on fixed positions.
#[derive(Debug)]
pub struct FrozenElectro {
    tissue: Tissue<Cell>,
    x: Vec<V3>,
    volume: f64,
    scratch: Vec<f64>,
}

impl FrozenElectro {
    /// The tissue on the surface `x` (cm), which encloses `volume` (cm³).
    pub fn new(tissue: Tissue<Cell>, x: Vec<V3>, volume: f64) -> Self {
        Self {
            tissue,
            x,
            volume,
            scratch: Vec::new(),
        }
    }
    /// The tissue.
    pub fn tissue(&self) -> &Tissue<Cell> {
        &self.tissue
    }
}

/// The summary entries an electrical run on a frozen surface fills.
const KEYS: &[SummaryKey] = &[
    SummaryKey::TEnd,
    SummaryKey::Wall,
    SummaryKey::NodeSteps,
    SummaryKey::Volume,
    SummaryKey::Dt,
];

impl Model for FrozenElectro {
    type Error = ElectroError;

    fn timing(&self) -> Timing {
        Timing::new(self.tissue.time(), self.tissue.steps(), self.tissue.dt())
    }
    fn advance(&mut self, _t_stop: f64) -> Result<(), ElectroError> {
        self.tissue.step()
    }
    fn positions(&self) -> &[V3] {
        &self.x
    }
    fn fields(&self) -> Vec<Field> {
        electro_fields(&self.tissue, Some(&self.x))
    }
    fn probe_quantities(&self) -> Vec<Quantity> {
        layer_quantities(&self.tissue, false)
    }
    fn probe_values(&self, sites: &[ProbeSite], out: &mut Vec<f64>) {
        for s in sites {
            layer_values(&self.tissue, s.electrical, None, out);
        }
    }
    fn membrane_current(&mut self, out: &mut [f64]) -> bool {
        self.scratch.resize(out.len(), 0.0);
        self.tissue.membrane_current(out, &mut self.scratch);
        true
    }
    fn check_finite(&self) -> Result<(), NonFinite> {
        check_layers(&self.tissue)
    }
    fn summary_scalars(&self) -> SummaryScalars {
        let limit = self
            .tissue
            .layers()
            .iter()
            .map(|l| l.propagation_dt_limit())
            .fold(f64::INFINITY, f64::min);
        SummaryScalars::without_membrane(self.tissue.dt(), limit, self.volume, KEYS)
    }
    fn work(&self) -> f64 {
        let n = self.x.len() * self.tissue.layers().len().max(1);
        n as f64 * self.tissue.steps() as f64
    }
    fn save_state(&self) -> State {
        let mut s = State::new();
        self.tissue.save_state("electro", &mut s);
        s
    }
    fn restore_state(&mut self, s: &State) -> Result<(), StateError> {
        self.tissue.restore_state("electro", s)
    }
}
