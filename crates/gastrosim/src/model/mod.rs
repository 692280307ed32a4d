//! The stepping contract between a model and the time loop ([`crate::simulation`]).
//!
//! A model is state plus physics: it advances itself by one step of its own size, reports
//! its clock, exposes its nodal fields (named and with units, as the VTK arrays), the values
//! its probes record, a finiteness check, the facts of its summary, and a snapshot of its
//! state that a copy built from the same scenario can restore. It knows nothing of files,
//! schedules or scenario keys.
//!
//! | model | what steps | built by |
//! |---|---|---|
//! | [`MechanicsModel`] | the membrane alone (relaxation or dynamics) | `time.mode = "relax"`, `"dynamic"`, the inflation of `"electromechanical"` |
//! | [`FrozenElectro`] | the two muscle layers on the reference surface | `time.mode = "frozen"` |
//! | [`Electromechanics`] | layers, active forces and viscous mechanics together | the coupled phase of `"electromechanical"` |
//! | [`SingleCell`] | one cell under a stimulus train | `gastrosim cell` |
//!
//! Internal units throughout (cm, ms, mN; see `docs/model.md`).

mod electro;
mod electromechanics;
pub(crate) mod fields;
mod mechanics;
mod single_cell;

pub use electro::FrozenElectro;
pub use electromechanics::{
    macro_step, window_unresolved, CouplingError, CouplingParams, Electromechanics,
};
pub use fields::{
    active_fields, electro_fields, mechanics_fields, phi_unit, Field, FrameArray, Quantity,
};
pub use mechanics::MechanicsModel;
pub use single_cell::SingleCell;

use crate::state::{State, StateError};
use crate::vec3::V3;

/// Where a probe records: its node on the model's (mechanics) grid, for the membrane's
/// quantities, and its node on the electrical layers' grid, for theirs. The two are the
/// same node when the layers have no grid of their own; otherwise each is the node of its
/// own grid nearest the probe's position, so that an electrical probe does not move when
/// only the mechanics grid is refined.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ProbeSite {
    /// The node of the model's grid.
    pub node: usize,
    /// The node of the electrical layers' grid.
    pub electrical: usize,
}

impl ProbeSite {
    /// A probe at `node` of a model whose layers (if any) share its grid.
    pub fn at(node: usize) -> Self {
        Self {
            node,
            electrical: node,
        }
    }
}

/// A model that the time loop can step.
pub trait Model {
    /// Why a step failed.
    type Error: std::error::Error + Send + Sync + 'static;

    /// The model's clock: time and step (ms), steps taken.
    fn timing(&self) -> Timing;
    /// Time (ms).
    fn time(&self) -> f64 {
        self.timing().t
    }
    /// Steps taken.
    fn steps(&self) -> u64 {
        self.timing().steps
    }
    /// The step the next [`Model::advance`] will take (ms).
    fn dt(&self) -> f64 {
        self.timing().dt
    }
    /// Advance by one step. `t_stop` (ms) is the loop's stop time: a model whose step is
    /// free (explicit dynamics) ends its last step on it; models with a fixed step ignore it.
    fn advance(&mut self, t_stop: f64) -> Result<(), Self::Error>;
    /// Bring diagnostics that are computed only on demand up to date (the loop calls it once
    /// when it stops, before the final outputs).
    fn finish(&mut self) {}

    /// Node positions (cm) on which the fields live.
    fn positions(&self) -> &[V3];
    /// Every nodal field, named as in the outputs.
    fn fields(&self) -> Vec<Field>;
    /// The arrays of a VTK frame; [`FrameArray::Region`] marks where the writer puts the
    /// region ids. By default every field as a scalar, then the regions.
    fn frame_arrays(&self) -> Vec<FrameArray> {
        let mut a: Vec<FrameArray> = self
            .fields()
            .into_iter()
            .map(|f| FrameArray::Scalar(f.name, f.values))
            .collect();
        a.push(FrameArray::Region);
        a
    }
    /// The quantities a probe records at its node, in column order.
    fn probe_quantities(&self) -> Vec<Quantity> {
        Vec::new()
    }
    /// Append, for each probe site of `sites`, the values of [`Model::probe_quantities`].
    fn probe_values(&self, _sites: &[ProbeSite], _out: &mut Vec<f64>) {}

    /// The net outward membrane current of the electrical layers at every node of
    /// [`Model::positions`] (µA/cm²), the sources of extracellular potentials, into `out`;
    /// false for a model without them on those nodes (nothing written).
    fn membrane_current(&mut self, _out: &mut [f64]) -> bool {
        false
    }

    /// The first non-finite value of the state, if any.
    fn check_finite(&self) -> Result<(), NonFinite>;

    /// The facts of `summary.json` that depend on the model.
    fn summary_scalars(&self) -> SummaryScalars;
    /// Node updates done so far (nodes × layers × steps), for the throughput; by default
    /// the steps (one node).
    fn work(&self) -> f64 {
        self.steps() as f64
    }
    /// The equilibrium residual, for models that relax to one.
    fn residual(&self) -> Option<f64> {
        None
    }

    /// A snapshot of the state.
    fn save_state(&self) -> State;
    /// Continue from a snapshot taken from a model built from the same scenario.
    fn restore_state(&mut self, s: &State) -> Result<(), StateError>;
}

/// A model's clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Timing {
    /// Time (ms).
    pub t: f64,
    /// Steps taken.
    pub steps: u64,
    /// The next step (ms).
    pub dt: f64,
}

impl Timing {
    /// A clock at time `t` (ms) after `steps` steps, the next of `dt` (ms).
    pub fn new(t: f64, steps: u64, dt: f64) -> Self {
        Self { t, steps, dt }
    }
}

/// A non-finite value found by [`Model::check_finite`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("non-finite {field} at t = {t:.6e} ms at node {node}")]
pub struct NonFinite {
    /// What went non-finite (`position`, `phi_c`, …).
    pub field: &'static str,
    /// Node index.
    pub node: usize,
    /// Time (ms).
    pub t: f64,
}

/// The first non-finite entry of `values` as a [`NonFinite`].
pub fn find_non_finite(
    field: &'static str,
    values: impl IntoIterator<Item = f64>,
    t: f64,
) -> Result<(), NonFinite> {
    match values.into_iter().position(|v| !v.is_finite()) {
        Some(node) => Err(NonFinite { field, node, t }),
        None => Ok(()),
    }
}

/// The first non-finite node of `x`.
pub fn find_non_finite_v3(field: &'static str, x: &[V3], t: f64) -> Result<(), NonFinite> {
    match x.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
        Some(node) => Err(NonFinite { field, node, t }),
        None => Ok(()),
    }
}

/// Which summary entry a model fills (for the `units` map of `summary.json`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SummaryKey {
    /// Final time.
    TEnd,
    /// Wall time.
    Wall,
    /// Node updates per second.
    NodeSteps,
    /// Final pressure.
    Pressure,
    /// Final volume.
    Volume,
    /// Reference volume.
    ReferenceVolume,
    /// Wrinkled area fraction.
    Wrinkled,
    /// Equilibrium residual.
    Residual,
    /// Last step.
    Dt,
    /// Stability limit.
    Stability,
}

impl SummaryKey {
    /// Every key, in the order of `summary.json`.
    pub const ALL: [SummaryKey; 10] = [
        SummaryKey::TEnd,
        SummaryKey::Wall,
        SummaryKey::NodeSteps,
        SummaryKey::Pressure,
        SummaryKey::Volume,
        SummaryKey::ReferenceVolume,
        SummaryKey::Wrinkled,
        SummaryKey::Residual,
        SummaryKey::Dt,
        SummaryKey::Stability,
    ];
}

/// The model's facts of `summary.json`, in internal units (the summary converts them).
#[derive(Debug, Clone, PartialEq)]
pub struct SummaryScalars {
    /// Final lumen pressure (mN/cm²).
    pub pressure: f64,
    /// Final enclosed volume (cm³).
    pub volume: f64,
    /// Reference enclosed volume (cm³).
    pub reference_volume: f64,
    /// Reference-area fraction of wrinkled quadrature corners.
    pub wrinkled_fraction: f64,
    /// Equilibrium residual (relaxations only).
    pub equilibrium_residual: Option<f64>,
    /// Last time step (ms).
    pub dt: f64,
    /// Last measured stability limit (ms).
    pub stability_dt: f64,
    /// The entries that carry a meaning for this model (they get a unit).
    pub keys: &'static [SummaryKey],
}

impl SummaryScalars {
    /// The facts of a model without a membrane: no pressure, a fixed `volume` (cm³), the
    /// step `dt` and its limit (ms).
    pub fn without_membrane(
        dt: f64,
        stability_dt: f64,
        volume: f64,
        keys: &'static [SummaryKey],
    ) -> Self {
        Self {
            pressure: 0.0,
            volume,
            reference_volume: volume,
            wrinkled_fraction: 0.0,
            equilibrium_residual: None,
            dt,
            stability_dt,
            keys,
        }
    }

    /// The facts of a membrane stepper whose reference positions are `reference`.
    pub fn of_membrane(
        stepper: &crate::mechanics::MembraneStepper,
        reference: &[V3],
        equilibrium_residual: Option<f64>,
    ) -> Self {
        let info = stepper.info();
        Self {
            pressure: info.pressure,
            volume: info.volume,
            reference_volume: stepper.membrane().volume(reference),
            wrinkled_fraction: stepper.node_fields().wrinkled_fraction,
            equilibrium_residual,
            dt: stepper.dt(),
            stability_dt: stepper.stability().dt_max,
            keys: &SummaryKey::ALL,
        }
    }
}

#[cfg(test)]
mod tests;
