//! The words of a failure: the physics errors carry times, nodes and step sizes in internal
//! units; here they get the region of the node, seconds, and the scenario keys that change
//! the outcome.

use super::RunError;
use crate::electro::ElectroError;
use crate::geometry::ReferenceSurface;
use crate::mechanics::MechanicsError;
use crate::model::{CouplingError, NonFinite};
use crate::scenario::Scenario;
use crate::simulation::{CallbackError, Failure};
use crate::units::to_seconds;

/// Which phase of a run failed (the keys that control its step differ).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Phase {
    /// A relaxation or a dynamic run (`time.dt_s`, `time.safety`).
    Mechanics,
    /// The inflation of an electromechanical run (`time.safety`).
    Inflation,
    /// An electrical run on the frozen surface (`electro.dt_ms`).
    Frozen,
    /// The coupled phase (`time.coupled_safety`, `time.dt_s`, `electro.dt_ms`).
    Coupled,
}

/// What the words need: the scenario, the surface (regions) and the phase.
pub(super) struct Context<'a> {
    pub scn: &'a Scenario,
    pub surf: &'a ReferenceSurface,
    pub phase: Phase,
}

impl Context<'_> {
    fn region(&self, node: usize) -> &str {
        self.surf
            .region
            .get(node)
            .and_then(|&r| self.surf.region_names.get(r as usize))
            .map_or("", String::as_str)
    }
    fn at(&self, node: usize) -> String {
        let (i, j) = self.surf.grid.ij(node);
        format!(
            "at node (i = {i}, j = {j}) in region '{}'",
            self.region(node)
        )
    }
    fn electro_remedy(&self) -> String {
        let dt = self.scn.electro.as_ref().map_or(f64::NAN, |e| e.dt_ms);
        format!("reduce electro.dt_ms (now {dt}) or the stimulus amplitude")
    }
}

/// A step above the measured limit, worded with the key that sets the step.
pub(super) fn step_too_large(e: MechanicsError, key: &str) -> RunError {
    let message = match &e {
        MechanicsError::StepTooLarge {
            dt,
            state,
            limit,
            omega,
            damping,
        } => format!(
            "{key} = {:e} s exceeds the explicit stability limit {:e} s measured at the {state} state (ω_max = {omega:.3e}/ms, damping rate {damping:.3e}/ms); use {key} ≤ {:.3e} or omit {key} for the automatic step",
            to_seconds(*dt),
            to_seconds(*limit),
            to_seconds(*limit)
        ),
        other => other.to_string(),
    };
    RunError::StepTooLarge { message, source: e }
}

/// The words of an error of the run's model.
pub(super) trait Describe {
    fn describe(&self, c: &Context) -> String;
}

impl Describe for MechanicsError {
    fn describe(&self, c: &Context) -> String {
        let MechanicsError::NonFinite {
            field,
            t,
            step,
            node,
            dt,
            limit,
            automatic,
            ..
        } = self
        else {
            return self.to_string();
        };
        let (dt_s, limit_s) = (to_seconds(*dt), to_seconds(*limit));
        let remedy = match (c.phase, automatic) {
            (Phase::Coupled, _) => format!(
                "the mechanics step {dt_s:.3e} s was too large for the state reached; lower time.coupled_safety (now {}) or set a smaller time.dt_s (measured limit {limit_s:.3e} s)",
                c.scn.time.coupled_safety
            ),
            (_, true) => format!(
                "the automatic step {dt_s:.3e} s was too large for the state reached; lower time.safety (measured limit {limit_s:.3e} s)"
            ),
            (_, false) => format!(
                "reduce time.dt_s (now {dt_s:.3e} s; limit measured at start {limit_s:.3e} s) or omit it for the automatic step"
            ),
        };
        let prefix = if c.phase == Phase::Inflation {
            "inflation: "
        } else {
            ""
        };
        format!(
            "{prefix}non-finite {} at t = {:.6} s (step {step}) {}: {remedy}",
            field.name(),
            to_seconds(*t),
            c.at(*node)
        )
    }
}

impl Describe for ElectroError {
    fn describe(&self, c: &Context) -> String {
        match self {
            ElectroError::NonFinite { layer, t, node, .. } => format!(
                "non-finite phi in the {layer} layer at t = {:.6} s {}: {}",
                to_seconds(*t),
                c.at(*node),
                c.electro_remedy()
            ),
            ElectroError::Solve { layer, t, source } => format!(
                "the implicit propagation solve of the {layer} layer failed at t = {:.6} s: {source}; reduce electro.dt_ms or raise electro.implicit_max_iterations",
                to_seconds(*t)
            ),
        }
    }
}

impl Describe for CouplingError {
    fn describe(&self, c: &Context) -> String {
        match self {
            CouplingError::Mechanics(e) => e.describe(c),
            CouplingError::Electro(e) => e.describe(c),
            CouplingError::Active {
                layer, t, node, ca, ..
            } => format!(
                "non-finite active force T^a_{} at t = {:.6} s {}: [Ca²⁺] = {ca} µM; reduce electro.dt_ms",
                layer.suffix(),
                to_seconds(*t),
                c.at(*node)
            ),
        }
    }
}

impl Describe for std::convert::Infallible {
    fn describe(&self, _c: &Context) -> String {
        match *self {}
    }
}

impl Describe for NonFinite {
    fn describe(&self, c: &Context) -> String {
        let remedy = if self.field.starts_with("phi") {
            c.electro_remedy()
        } else {
            match c.phase {
                Phase::Coupled => "lower time.coupled_safety or time.dt_s".to_string(),
                _ => "lower time.safety, or time.dt_s if it is set".to_string(),
            }
        };
        let prefix = if c.phase == Phase::Inflation {
            "inflation: "
        } else {
            ""
        };
        format!(
            "{prefix}non-finite {} at t = {:.6} s {} (found by the non-finite check): {remedy}",
            self.field,
            to_seconds(self.t),
            c.at(self.node)
        )
    }
}

impl Describe for CallbackError {
    fn describe(&self, _c: &Context) -> String {
        self.to_string()
    }
}

/// The words of a failure of the loop.
pub(super) fn describe<E: Describe>(f: &Failure<E>, c: &Context) -> String {
    match f {
        Failure::Model(e) => e.describe(c),
        Failure::NonFinite(e) => e.describe(c),
        Failure::Callback(e) => e.describe(c),
    }
}
