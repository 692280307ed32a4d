//! The electromechanical coupling (paper §2–4 together): each layer's calcium drives its
//! active fibre force (eq 7), the deformed surface carries the propagation operators (the
//! paper's `g/λ` feedback), and the lumen pressure follows the adiabatic law (eq 15).
//!
//! **Multirate splitting.** One macro step of `Δ = n_ep · dt_ep` from `t_n`:
//! 1. electrophysiology: `n_ep` steps of the tissue (each: stimuli, cell kinetics and
//!    calcium with the reaction step `dt_ep`, then propagation in its own explicit sub-steps,
//!    see [`crate::electro::tissue`]) on the surface `x_n`;
//! 2. coupling: `T^a_α = T^a([Ca²⁺]_α(t_{n+1}))` (× the optional length–tension factor at
//!    the stretch of `x_n`) at every node, circular layer → circumferential fibres,
//!    longitudinal layer → longitudinal fibres;
//! 3. mechanics: one step of [`Mode::Viscous`] over `Δ` (kick–drift–kick of the elastic,
//!    active and pressure forces, each half kick followed by the implicit viscous damping):
//!    the first half kick uses `T^a_n`, the forces at `x_{n+1}` and the second half kick use
//!    `T^a_{n+1}` — one force evaluation per step, as in a plain step with a time-dependent
//!    load;
//! 4. feedback: every `feedback_every` macro steps the propagation operators are
//!    re-assembled on `x_{n+1}`.
//!
//! The splitting is first order in `Δ` (Lie); the measured order is in
//! `docs/verification.md`. The mechanics step is limited by the elastic stability limit only
//! (measured by power iteration, re-measured every `recheck_every` macro steps; `n_ep` is
//! lowered if the limit falls).

use crate::electro::model::Cell;
use crate::electro::tissue::{Tissue, TissueError};
use crate::mechanics::ActiveLaw;
use crate::simulation::{Mode, SimError, Simulation};

/// Why a coupled step failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CouplingError {
    /// The mechanics failed.
    #[error(transparent)]
    Mechanics(#[from] SimError),
    /// The electrophysiology failed (with the region of the node).
    #[error("{source} (region '{region}')")]
    Electro {
        /// The tissue's error.
        source: TissueError,
        /// Region of the node.
        region: String,
    },
    /// An active force went non-finite (a calcium value out of range).
    #[error("non-finite active force T^a_{layer} at t = {t_s:.6} s at node (i = {i}, j = {j}) in region '{region}': [Ca²⁺] = {ca} µM; reduce electro.dt_ms")]
    Active {
        /// `c` or `l`.
        layer: &'static str,
        /// Time (s).
        t_s: f64,
        /// Node around.
        i: usize,
        /// Ring.
        j: usize,
        /// Region.
        region: String,
        /// The calcium value.
        ca: f64,
    },
}

/// The coupled model: the membrane simulation and the tissue, advanced together.
#[derive(Debug)]
pub struct Electromechanics {
    /// The mechanics (in [`Mode::Viscous`]).
    pub sim: Simulation,
    /// The electrophysiology, on the same grid.
    pub tissue: Tissue<Cell>,
    /// Eq 7.
    pub active: ActiveLaw,
    /// Tissue steps per mechanics step.
    pub n_ep: usize,
    /// Re-assemble the propagation operators on the deformed surface after every mechanics
    /// step (the paper's mechano-electric feedback).
    pub feedback: bool,
    /// Macro steps between re-assemblies of the propagation operators (feedback): the
    /// requested interval rounded to whole mechanics steps, at least 1.
    pub feedback_every: u64,
    /// Safety factor on the measured mechanics limit.
    pub safety: f64,
    /// Macro steps between re-measurements of the mechanics limit.
    pub recheck_every: u64,
    /// Macro steps taken.
    pub steps: u64,
    /// The largest active forces reached so far, `[T^a_c, T^a_l]` (mN/cm).
    pub max_active: [f64; 2],
    /// `(layer index in the tissue, index of its calcium variable)` for `[c, l]`.
    ca_of: [Option<(usize, usize)>; 2],
    ta: Vec<[f64; 2]>,
    stretch: Vec<[f64; 2]>,
}

impl Electromechanics {
    /// Couple an inflated simulation and a tissue at rest. The simulation is switched to
    /// [`Mode::Viscous`] with its clock and the tissue's set to 0; the mechanics step is
    /// `n_ep · dt_ep` with `n_ep = ⌊dt_mech / dt_ep⌋ ≥ 1`, where `dt_mech` is the requested
    /// step or `safety` × the measured limit.
    pub fn new(
        mut sim: Simulation,
        tissue: Tissue<Cell>,
        active: ActiveLaw,
        dt_mech: Option<f64>,
        safety: f64,
        feedback: bool,
        feedback_interval: f64,
    ) -> Result<Self, CouplingError> {
        sim.t = 0.0;
        sim.membrane.pressure.ramp = 0.0;
        sim.auto_safety = Some(safety);
        sim.set_mode(Mode::Viscous);
        let limit = sim.stability.dt_max;
        let want = match dt_mech {
            Some(d) if d > limit => {
                return Err(SimError::DtTooLarge {
                    dt_s: crate::units::to_seconds(d),
                    state: "inflated",
                    limit_s: crate::units::to_seconds(limit),
                    omega: sim.stability.omega_max,
                    damping: 0.0,
                }
                .into())
            }
            Some(d) => d,
            None => safety * limit,
        };
        // The coupling owns the step: keep it fixed between its own re-measurements.
        sim.auto_safety = None;
        let dt_ep = tissue.dt;
        let n_ep = ((want / dt_ep).floor() as usize).max(1);
        sim.dt = n_ep as f64 * tissue.dt;
        let n = sim.membrane.grid.nodes();
        let mut ca_of = [None, None];
        for (l, layer) in tissue.layers.iter().enumerate() {
            let slot = if layer.name == "circular" { 0 } else { 1 };
            ca_of[slot] = layer.variable_index("ca").map(|v| (l, v));
        }
        let mut em = Self {
            sim,
            tissue,
            active,
            n_ep,
            feedback,
            feedback_every: ((feedback_interval / (n_ep as f64 * dt_ep)).round() as u64).max(1),
            safety,
            recheck_every: 50,
            steps: 0,
            max_active: [0.0; 2],
            ca_of,
            ta: vec![[0.0; 2]; n],
            stretch: vec![[1.0; 2]; n],
        };
        em.tissue.t = 0.0;
        if em.feedback {
            em.tissue.update_geometry(&em.sim.x);
        }
        em.update_active()?;
        Ok(em)
    }

    /// Mechanics step (ms).
    pub fn dt_mech(&self) -> f64 {
        self.sim.dt
    }

    /// Time (ms).
    pub fn t(&self) -> f64 {
        self.tissue.t
    }

    /// The current active forces `[T^a_c, T^a_l]` per node (mN/cm).
    pub fn active_forces(&self) -> &[[f64; 2]] {
        &self.ta
    }

    /// Compute `T^a` from the tissue's calcium into `self.ta`.
    fn compute_active(&mut self) -> Result<(), CouplingError> {
        let law = self.active;
        if law.length_tension_width > 0.0 {
            self.sim
                .membrane
                .node_stretches(&self.sim.x, &mut self.stretch);
        }
        for (slot, ca) in self.ca_of.iter().enumerate() {
            let Some((l, v)) = *ca else {
                self.ta.iter_mut().for_each(|t| t[slot] = 0.0);
                continue;
            };
            let layer = &self.tissue.layers[l];
            for (k, t) in self.ta.iter_mut().enumerate() {
                let c = layer.state_at(v, k);
                let ta = law.tension(c) * law.length_tension(self.stretch[k][slot]);
                if !ta.is_finite() {
                    let (i, j) = self.sim.membrane.grid.ij(k);
                    return Err(CouplingError::Active {
                        layer: if slot == 0 { "c" } else { "l" },
                        t_s: crate::units::to_seconds(self.tissue.t),
                        i,
                        j,
                        region: self.sim.region_name(k),
                        ca: c,
                    });
                }
                t[slot] = ta;
                if ta > self.max_active[slot] {
                    self.max_active[slot] = ta;
                }
            }
        }
        Ok(())
    }

    /// Compute `T^a` and apply it to the membrane at the current state (re-evaluating the
    /// forces).
    fn update_active(&mut self) -> Result<(), CouplingError> {
        self.compute_active()?;
        match self.sim.membrane.active.as_mut() {
            Some(a) => a.copy_from_slice(&self.ta),
            None => self.sim.membrane.active = Some(self.ta.clone()),
        }
        self.sim.reevaluate();
        Ok(())
    }

    /// Advance one macro step (`n_ep` tissue steps and one mechanics step).
    pub fn step(&mut self) -> Result<(), CouplingError> {
        if self.steps > 0 && self.steps.is_multiple_of(self.recheck_every) {
            let st = self.sim.measure_stability(self.sim.t);
            self.sim.stability = st;
            if self.sim.dt > self.safety * st.dt_max {
                self.n_ep = ((self.safety * st.dt_max / self.tissue.dt).floor() as usize).max(1);
                self.sim.dt = self.n_ep as f64 * self.tissue.dt;
            }
        }
        for _ in 0..self.n_ep {
            if let Err(e) = self.tissue.step() {
                let TissueError::NonFinite { i, j, .. } = &e;
                let k = self.sim.membrane.grid.idx(*i, *j);
                return Err(CouplingError::Electro {
                    region: self.sim.region_name(k),
                    source: e,
                });
            }
        }
        self.compute_active()?;
        self.sim.step_with_active(&self.ta)?;
        // Keep the two clocks identical (the mechanics clock accumulates the same steps).
        self.sim.t = self.tissue.t;
        self.steps += 1;
        if self.feedback && self.steps.is_multiple_of(self.feedback_every) {
            self.tissue.update_geometry(&self.sim.x);
        }
        Ok(())
    }
}
