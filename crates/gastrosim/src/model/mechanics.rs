//! The membrane alone as a [`Model`]: relaxation to static equilibrium or explicit dynamics.

use super::fields::{membrane_quantities, membrane_values};
use super::{
    find_non_finite_v3, mechanics_fields, Field, FrameArray, Model, NonFinite, ProbeSite, Quantity,
    SummaryScalars, Timing,
};
use crate::mechanics::{MechanicsError, MembraneStepper, Mode};
use crate::state::{State, StateError};
use crate::vec3::{sub, V3};

/// The membrane stepper with the reference positions its displacements are measured from.
#[derive(Debug)]
pub struct MechanicsModel {
    stepper: MembraneStepper,
    reference: Vec<V3>,
}

impl MechanicsModel {
    /// A model of `stepper`, displacements measured from `reference` (cm).
    pub fn new(stepper: MembraneStepper, reference: Vec<V3>) -> Self {
        Self { stepper, reference }
    }
    /// The stepper.
    pub fn stepper(&self) -> &MembraneStepper {
        &self.stepper
    }
    /// The stepper, e.g. to hand an inflated membrane to the coupled model.
    pub fn into_stepper(self) -> MembraneStepper {
        self.stepper
    }
    /// Recompute the equilibrium residual ‖net force‖ / ‖pressure force‖ of the free nodes.
    pub fn update_residual(&mut self) -> f64 {
        self.stepper.update_residual()
    }
}

impl Model for MechanicsModel {
    type Error = MechanicsError;

    fn timing(&self) -> Timing {
        Timing::new(self.stepper.time(), self.stepper.steps(), self.stepper.dt())
    }
    fn advance(&mut self, t_stop: f64) -> Result<(), MechanicsError> {
        // Physical dynamics ends its last step on the stop time; a relaxation's clock is a
        // pseudo-time and takes its full steps.
        if self.stepper.mode() == Mode::Dynamic {
            self.stepper.limit_step(t_stop - self.stepper.time());
        }
        self.stepper.step()
    }
    fn finish(&mut self) {
        self.stepper.update_residual();
    }
    fn positions(&self) -> &[V3] {
        self.stepper.positions()
    }
    fn fields(&self) -> Vec<Field> {
        mechanics_fields(
            &self.stepper.node_fields(),
            &self.reference,
            self.stepper.positions(),
        )
    }
    fn frame_arrays(&self) -> Vec<FrameArray> {
        // The stretches and forces as scalars, the wrinkling flag as an integer and the
        // displacement as a vector (ParaView's Warp By Vector).
        let nf = self.stepper.node_fields();
        let x = self.stepper.positions();
        let mut a: Vec<FrameArray> = self
            .fields()
            .into_iter()
            .filter(|f| f.name != "wrinkled" && f.name != "displacement")
            .map(|f| FrameArray::Scalar(f.name, f.values))
            .collect();
        a.push(FrameArray::Int("wrinkled", nf.wrinkled));
        a.push(FrameArray::Region);
        a.push(FrameArray::Vector(
            "displacement",
            x.iter()
                .zip(&self.reference)
                .map(|(p, q)| sub(*p, *q))
                .collect(),
        ));
        a
    }
    fn probe_quantities(&self) -> Vec<Quantity> {
        membrane_quantities()
    }
    fn probe_values(&self, sites: &[ProbeSite], out: &mut Vec<f64>) {
        if sites.is_empty() {
            return;
        }
        let nf = self.stepper.node_fields();
        for s in sites {
            membrane_values(&nf, s.node, out);
        }
    }
    fn check_finite(&self) -> Result<(), NonFinite> {
        find_non_finite_v3("position", self.stepper.positions(), self.time())?;
        find_non_finite_v3("velocity", self.stepper.velocities(), self.time())
    }
    fn summary_scalars(&self) -> SummaryScalars {
        SummaryScalars::of_membrane(
            &self.stepper,
            &self.reference,
            Some(self.stepper.residual()),
        )
    }
    fn work(&self) -> f64 {
        self.stepper.membrane().grid.nodes() as f64 * self.stepper.steps() as f64
    }
    fn residual(&self) -> Option<f64> {
        Some(self.stepper.residual())
    }
    fn save_state(&self) -> State {
        let mut s = State::new();
        self.stepper.save_state("mechanics", &mut s);
        s
    }
    fn restore_state(&mut self, s: &State) -> Result<(), StateError> {
        self.stepper.restore_state("mechanics", s)
    }
}
