//! The mechanics stepper: explicit leapfrog (kick–drift–kick velocity Verlet) of the membrane
//! with the physical masses, in three modes (relaxation, dynamics, dynamics with implicit
//! viscosity), plus the stability-limit measurement and the
//! non-finite watchdog. It owns the mechanical state (positions, velocities, clock, active
//! forces) and changes it only through its methods.
//!
//! **Step contract.** [`MembraneStepper::step`] advances `(x, v, t)` by `dt` and leaves the
//! constrained total force at the new positions in the workspace; it allocates nothing
//! (except the first [`MembraneStepper::step_with_active`] of a passive stepper, which
//! allocates the active forces once) and its result is bitwise independent of the number of
//! rayon threads.
//!
//! - `Dynamic`: `m v̇ = f(x, v, t)` with viscosity (the viscous force uses the half-step
//!   velocity). Without viscosity the scheme is symplectic and conserves
//!   `kinetic + elastic + pressure potential` to O(dt²).
//! - `Relax`: the same steps without viscosity and with *kinetic damping*: whenever the
//!   kinetic energy passes a maximum all velocities are zeroed. The run stops at static
//!   equilibrium, when ‖net force‖ / ‖pressure force‖ on the free nodes < tolerance.
//! - `Viscous`: the dynamics with the viscous force implicit (a damping sub-step after each
//!   half kick, [`crate::mechanics::viscous`]), so only the elastic limit bounds the step;
//!   the coupled model's mode, with a running energy budget.
//!
//! **Stability.** The largest stable step of the explicit scheme is measured, not guessed:
//! power iteration on `M⁻¹K` (K by directional differences of the force, pressure load
//! stiffness included) gives ω_max, and on `M⁻¹C` (viscous damping) gives the largest
//! damping rate `c`; then `dt_max = (2/ω)(√(1+ξ²) − ξ)` with `ξ = c/(2ω)`, the limit of the
//! central-difference scheme with damping.

mod snapshot;
mod stability;

use super::{ForceInfo, Membrane, Pressure, Workspace};
use crate::vec3::{dot, V3};
use rayon::prelude::*;
use serde::Serialize;

/// Stepping mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// Kinetic-damping relaxation to static equilibrium (viscosity off).
    Relax,
    /// Physical explicit dynamics (viscosity on).
    Dynamic,
    /// Physical dynamics with the viscous term implicit (the electromechanical stepper):
    /// each half kick of the elastic, active and pressure forces is followed by the implicit
    /// damping sub-step of [`crate::mechanics::viscous`], so only the elastic limit `2/ω_max`
    /// restricts the step.
    Viscous,
}

/// The running energy budget of a [`Mode::Viscous`] run (mN·cm), from the start.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct Budget {
    /// Work done by the active forces, `Σ −ΔΦ_a` over steps with frozen `T^a`.
    pub active_work: f64,
    /// Kinetic energy removed by the damping sub-steps (exact).
    pub kinetic_loss: f64,
    /// Viscous dissipation `Σ h v⁺ᵀ C v⁺` (the physical dissipation of the scheme's velocities).
    pub dissipation: f64,
}

/// The measured explicit stability limit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stability {
    /// Largest angular frequency of `M⁻¹K` (1/ms).
    pub omega_max: f64,
    /// Largest damping rate of `M⁻¹C` (1/ms); 0 without viscosity.
    pub damping_max: f64,
    /// Largest stable time step (ms).
    pub dt_max: f64,
}

/// Which mechanical quantity went non-finite.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum NonFiniteField {
    /// A node position.
    Position,
    /// A nodal force.
    Force,
    /// A node velocity.
    Velocity,
    /// The kinetic, elastic or pressure energy (no node is at fault).
    Energy,
}

impl NonFiniteField {
    /// Lower-case name (`position`, `force`, …).
    pub fn name(self) -> &'static str {
        match self {
            Self::Position => "position",
            Self::Force => "force",
            Self::Velocity => "velocity",
            Self::Energy => "energy",
        }
    }
}

/// Errors of the mechanics stepper. Times and steps are in internal units (ms); the driver
/// that knows the scenario adds the keys to change.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MechanicsError {
    /// A fixed time step above the measured stability limit.
    #[error("time step {dt:e} ms exceeds the explicit stability limit {limit:e} ms measured at the {state} state (ω_max = {omega:.3e}/ms, damping rate {damping:.3e}/ms)")]
    StepTooLarge {
        /// Requested step (ms).
        dt: f64,
        /// Where the limit was measured (`initial`, `inflated`).
        state: &'static str,
        /// Limit (ms).
        limit: f64,
        /// ω_max (1/ms).
        omega: f64,
        /// Damping rate (1/ms).
        damping: f64,
    },
    /// The state went non-finite.
    #[error("non-finite {} at t = {t:.6e} ms (step {step}) at node (i = {i}, j = {j}); step {dt:.3e} ms, measured limit {limit:.3e} ms", .field.name())]
    NonFinite {
        /// What went non-finite.
        field: NonFiniteField,
        /// Time (ms).
        t: f64,
        /// Step number (of the step that failed, from 1).
        step: u64,
        /// Node index.
        node: usize,
        /// Node index around.
        i: usize,
        /// Ring index.
        j: usize,
        /// The step in use (ms).
        dt: f64,
        /// The last measured stability limit (ms).
        limit: f64,
        /// Whether the step was the automatic one (a fraction of the measured limit).
        automatic: bool,
    },
}

/// The mechanics stepper: operator, state, clock and scratch.
#[derive(Debug)]
pub struct MembraneStepper {
    membrane: Membrane,
    x: Vec<V3>,
    v: Vec<V3>,
    t: f64,
    steps: u64,
    dt: f64,
    mode: Mode,
    /// `Some(safety)` for the automatic step.
    auto_safety: Option<f64>,
    /// Steps between re-measurements of the stability limit (automatic step).
    recheck_every: u64,
    /// The cap on the next step set by [`Self::limit_step`] (ms), applied after an
    /// automatic re-measurement too.
    step_cap: Option<f64>,
    stability: Stability,
    info: ForceInfo,
    residual: f64,
    kinetic: f64,
    budget: Budget,
    /// Active fibre forces `[T^a_c, T^a_l]` per node (mN/cm), `None` when passive.
    active: Option<Vec<[f64; 2]>>,
    viscous: Option<super::viscous::ImplicitViscosity>,
    ws: Workspace,
    inv_mass: Vec<f64>,
    row: Vec<[f64; 3]>,
    scratch: [Vec<V3>; 3],
    damping_vec: Vec<V3>,
    ke_prev: f64,
}

/// The energy budget of the state (mN·cm).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Energy {
    /// ½ Σ m v².
    pub kinetic: f64,
    /// Strain energy.
    pub elastic: f64,
    /// Potential of the pressure load (after the ramp).
    pub pressure: f64,
}

impl Energy {
    /// Sum.
    pub fn total(&self) -> f64 {
        self.kinetic + self.elastic + self.pressure
    }
}

impl MembraneStepper {
    /// A stepper starting at rest at `x0`. `dt = None` selects the automatic step
    /// (`safety` × measured limit); a fixed `dt` above the limit is an error.
    pub fn new(
        membrane: Membrane,
        x0: Vec<V3>,
        mode: Mode,
        dt: Option<f64>,
        safety: f64,
    ) -> Result<Self, MechanicsError> {
        let g = membrane.grid;
        let n = g.nodes();
        let inv_mass = (0..n)
            .map(|k| {
                if membrane.is_fixed(k) || membrane.mass[k] <= 0.0 {
                    0.0
                } else {
                    1.0 / membrane.mass[k]
                }
            })
            .collect();
        let mut sim = Self {
            x: x0,
            v: vec![[0.0; 3]; n],
            t: 0.0,
            steps: 0,
            dt: 0.0,
            mode,
            auto_safety: if dt.is_none() { Some(safety) } else { None },
            recheck_every: 50,
            step_cap: None,
            stability: Stability {
                omega_max: 0.0,
                damping_max: 0.0,
                dt_max: 0.0,
            },
            info: ForceInfo::default(),
            residual: f64::INFINITY,
            kinetic: 0.0,
            budget: Budget::default(),
            active: None,
            viscous: if mode == Mode::Viscous {
                Some(super::viscous::ImplicitViscosity::new(&membrane))
            } else {
                None
            },
            ws: Workspace::new(g),
            inv_mass,
            row: vec![[0.0; 3]; g.n2],
            scratch: [vec![[0.0; 3]; n], vec![[0.0; 3]; n], vec![[0.0; 3]; n]],
            damping_vec: Vec::new(),
            ke_prev: 0.0,
            membrane,
        };
        // Measure at the loaded state: the pressure as it will be after the ramp.
        let t_probe = sim.membrane.pressure.ramp.max(0.0);
        sim.stability = sim.measure_stability(t_probe);
        match dt {
            Some(dt) if dt > sim.stability.dt_max => {
                return Err(MechanicsError::StepTooLarge {
                    dt,
                    state: "initial",
                    limit: sim.stability.dt_max,
                    omega: sim.stability.omega_max,
                    damping: sim.stability.damping_max,
                })
            }
            Some(dt) => sim.dt = dt,
            None => sim.dt = safety * sim.stability.dt_max,
        }
        sim.evaluate();
        sim.update_residual();
        Ok(sim)
    }

    fn velocity_arg(&self) -> bool {
        self.mode == Mode::Dynamic && self.membrane.viscosity > 0.0
    }

    fn evaluate(&mut self) {
        let v = if self.velocity_arg() {
            Some(&self.v[..])
        } else {
            None
        };
        self.info = self
            .membrane
            .forces(&self.x, v, self.active.as_deref(), self.t, &mut self.ws);
    }

    /// Switch the stepping mode at the current state (e.g. from the inflation's relaxation to
    /// the electromechanical [`Mode::Viscous`]): velocities are zeroed, the energy budget is
    /// reset, the stability limit is re-measured and, for the automatic step, the step is
    /// set to `safety` × the new limit.
    pub fn set_mode(&mut self, mode: Mode) {
        self.mode = mode;
        self.v.iter_mut().for_each(|v| *v = [0.0; 3]);
        self.viscous = if mode == Mode::Viscous {
            Some(super::viscous::ImplicitViscosity::new(&self.membrane))
        } else {
            None
        };
        self.budget = Budget::default();
        self.ke_prev = 0.0;
        self.kinetic = 0.0;
        self.stability = self.measure_stability(self.t);
        if let Some(safety) = self.auto_safety {
            self.dt = safety * self.stability.dt_max;
        }
        self.evaluate();
    }

    /// `vᵀ C v` (mN·cm/ms) at the current state: twice the Rayleigh dissipation function of
    /// the viscous term (0 outside [`Mode::Viscous`]).
    pub fn dissipation_rate(&self) -> f64 {
        self.viscous.as_ref().map_or(0.0, |iv| {
            iv.dissipation_rate(&self.membrane, &self.x, &self.v)
        })
    }

    /// Set the active fibre forces `[T^a_c, T^a_l]` per node (mN/cm) at the current state
    /// and re-evaluate the forces.
    pub fn set_active(&mut self, ta: &[[f64; 2]]) {
        match self.active.as_mut() {
            Some(a) => a.copy_from_slice(ta),
            None => self.active = Some(ta.to_vec()),
        }
        self.evaluate();
    }

    /// Replace the pressure law (e.g. the adiabatic lumen after an inflation at constant
    /// pressure) and re-evaluate the forces.
    pub fn set_pressure(&mut self, pressure: Pressure) {
        self.membrane.pressure = pressure;
        self.evaluate();
    }

    /// Set the force–length relation of the active forces and re-evaluate the forces.
    pub fn set_force_length(&mut self, fl: super::ForceLength) {
        self.membrane.force_length = fl;
        self.evaluate();
    }

    /// Start a new phase at the current positions: the clock and the step count restart at
    /// 0, the stepping mode becomes `mode` (see [`Self::set_mode`]) and the automatic step
    /// uses `safety` × the limit measured now.
    pub fn begin_phase(&mut self, mode: Mode, safety: f64) {
        self.t = 0.0;
        self.steps = 0;
        self.auto_safety = Some(safety);
        self.set_mode(mode);
    }

    /// Use the automatic step from now on: `safety` × the measured limit, re-measured every
    /// few steps (takes effect at the next [`Self::set_mode`] or re-measurement).
    pub fn set_automatic_step(&mut self, safety: f64) {
        self.auto_safety = Some(safety);
    }

    /// Put the membrane at rest at positions `x` (cm) at time `t` (ms), e.g. the initial
    /// state of a verification case, and re-evaluate the forces.
    pub fn place(&mut self, x: &[V3], t: f64) {
        self.x.copy_from_slice(x);
        self.v.iter_mut().for_each(|v| *v = [0.0; 3]);
        self.t = t;
        self.evaluate();
    }

    /// The last kinetic energy (mN·cm).
    pub fn kinetic(&self) -> f64 {
        self.kinetic
    }

    /// Use the fixed step `dt` (ms) from now on (no automatic re-measurement).
    pub fn set_fixed_step(&mut self, dt: f64) {
        self.auto_safety = None;
        self.dt = dt;
    }

    /// Set the clock to `t` (ms): a coupled model keeps the mechanics clock equal to the
    /// electrical one, which accumulates the same steps in smaller pieces.
    pub(crate) fn sync_clock(&mut self, t: f64) {
        self.t = t;
    }

    /// Re-measure the stability limit at the current state and keep it.
    pub fn remeasure_stability(&mut self) -> Stability {
        self.stability = self.measure_stability(self.t);
        self.stability
    }

    /// The operator.
    pub fn membrane(&self) -> &Membrane {
        &self.membrane
    }
    /// Positions (cm).
    pub fn positions(&self) -> &[V3] {
        &self.x
    }
    /// Velocities (cm/ms).
    pub fn velocities(&self) -> &[V3] {
        &self.v
    }
    /// Time (ms).
    pub fn time(&self) -> f64 {
        self.t
    }
    /// Steps taken in this phase.
    pub fn steps(&self) -> u64 {
        self.steps
    }
    /// Current time step (ms).
    pub fn dt(&self) -> f64 {
        self.dt
    }
    /// Limit the next step to `dt_max` (ms): the last step of a dynamic run ends on its
    /// stop time. The shortened step is kept.
    pub fn limit_step(&mut self, dt_max: f64) {
        let cap = dt_max.max(1e-12);
        self.dt = self.dt.min(cap);
        self.step_cap = Some(cap);
    }
    /// The stepping mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }
    /// Whether the step is the automatic one.
    pub fn automatic_step(&self) -> bool {
        self.auto_safety.is_some()
    }
    /// The last measured stability limit.
    pub fn stability(&self) -> Stability {
        self.stability
    }
    /// Scalars of the last force evaluation (volume, pressure, energies).
    pub fn info(&self) -> ForceInfo {
        self.info
    }
    /// The last equilibrium residual ‖net force‖ / ‖pressure force‖ on the free nodes
    /// (see [`Self::update_residual`]).
    pub fn residual(&self) -> f64 {
        self.residual
    }
    /// The running energy budget ([`Mode::Viscous`]).
    pub fn budget(&self) -> Budget {
        self.budget
    }
    /// The active forces `[T^a_c, T^a_l]` per node (mN/cm), `None` when passive.
    pub fn active(&self) -> Option<&[[f64; 2]]> {
        self.active.as_deref()
    }
    /// Nodal diagnostic fields of the current state (with the viscous part when the
    /// velocities carry one: dynamic and viscous modes).
    pub fn node_fields(&self) -> super::NodeFields {
        let v = match self.mode {
            Mode::Relax => None,
            Mode::Dynamic | Mode::Viscous => Some(&self.v[..]),
        };
        self.membrane.node_fields(&self.x, v, self.active())
    }

    /// The constrained total nodal forces at the current state (mN).
    pub fn force(&self) -> &[V3] {
        &self.ws.force
    }

    /// The workspace of the last force evaluation (elastic force, volume gradient).
    pub fn workspace(&self) -> &Workspace {
        &self.ws
    }

    /// Advance one step.
    pub fn step(&mut self) -> Result<(), MechanicsError> {
        self.step_inner(None)
    }

    /// Advance one step in which the active forces change to `next` at the end of the step:
    /// the first half kick uses the current `T^a`, the forces at the new positions (and the
    /// second half kick) use `next`. Saves the re-evaluation of [`Self::set_active`] in a
    /// coupled run. The active work is accounted with `T^a` frozen over the drift.
    pub fn step_with_active(&mut self, next: &[[f64; 2]]) -> Result<(), MechanicsError> {
        self.step_inner(Some(next))
    }

    fn step_inner(&mut self, next: Option<&[[f64; 2]]>) -> Result<(), MechanicsError> {
        if let Some(safety) = self.auto_safety {
            if self.steps > 0 && self.steps.is_multiple_of(self.recheck_every) {
                self.stability = self.measure_stability(self.t);
                self.dt = safety * self.stability.dt_max;
            }
        }
        if let Some(cap) = self.step_cap.take() {
            self.dt = self.dt.min(cap);
        }
        let dt = self.dt;
        let h = 0.5 * dt;
        let phi_a_start = self.info.active_potential;
        {
            let (v, f, im) = (&mut self.v, &self.ws.force, &self.inv_mass);
            v.par_iter_mut().enumerate().for_each(|(k, vk)| {
                *vk = crate::vec3::axpy(*vk, h * im[k], f[k]);
            });
        }
        if let Some(visc) = self.viscous.as_mut() {
            let d = visc.damp(&self.membrane, &self.x, &mut self.v, h);
            self.budget.kinetic_loss += d.kinetic_loss;
            self.budget.dissipation += d.dissipation;
        }
        {
            let v = &self.v;
            self.x
                .par_iter_mut()
                .zip(v.par_iter())
                .for_each(|(xk, vk)| *xk = crate::vec3::axpy(*xk, dt, *vk));
        }
        self.t += dt;
        let phi_a_end_frozen = match next {
            Some(ta) => {
                let e = self
                    .membrane
                    .active_potential(&self.x, self.active.as_deref());
                match self.active.as_mut() {
                    Some(a) => a.copy_from_slice(ta),
                    None => self.active = Some(ta.to_vec()),
                }
                Some(e)
            }
            None => None,
        };
        self.evaluate();
        if !(self.info.volume.is_finite() && self.info.elastic_energy.is_finite()) {
            return Err(self.non_finite());
        }
        {
            let (v, f, im) = (&mut self.v, &self.ws.force, &self.inv_mass);
            let n1 = self.membrane.grid.n1;
            v.par_chunks_mut(n1)
                .zip(self.row.par_iter_mut())
                .enumerate()
                .for_each(|(j, (vr, r))| {
                    let mut ke = 0.0;
                    for (i, vk) in vr.iter_mut().enumerate() {
                        let k = i + n1 * j;
                        let a = im[k];
                        *vk = crate::vec3::axpy(*vk, h * a, f[k]);
                        if a > 0.0 {
                            ke += 0.5 * dot(*vk, *vk) / a;
                        }
                    }
                    r[0] = ke;
                });
        }
        self.steps += 1;
        if self.mode == Mode::Viscous {
            self.budget.active_work +=
                phi_a_start - phi_a_end_frozen.unwrap_or(self.info.active_potential);
        }
        if let Some(visc) = self.viscous.as_mut() {
            let d = visc.damp(&self.membrane, &self.x, &mut self.v, h);
            self.budget.kinetic_loss += d.kinetic_loss;
            self.budget.dissipation += d.dissipation;
            let n1 = self.membrane.grid.n1;
            let (v, im) = (&self.v, &self.inv_mass);
            self.row.par_iter_mut().enumerate().for_each(|(j, r)| {
                let mut ke = 0.0;
                for i in 0..n1 {
                    let k = i + n1 * j;
                    if im[k] > 0.0 {
                        ke += 0.5 * dot(v[k], v[k]) / im[k];
                    }
                }
                r[0] = ke;
            });
        }
        let ke: f64 = self.row.iter().map(|r| r[0]).sum();
        if !ke.is_finite() {
            return Err(self.non_finite());
        }
        self.kinetic = ke;
        if self.mode == Mode::Relax {
            if ke < self.ke_prev {
                self.v.par_iter_mut().for_each(|v| *v = [0.0; 3]);
                self.ke_prev = 0.0;
                self.kinetic = 0.0;
            } else {
                self.ke_prev = ke;
            }
        }
        Ok(())
    }

    /// Recompute the residual ‖net force‖/‖pressure force‖ over the free nodes.
    pub fn update_residual(&mut self) -> f64 {
        let n1 = self.membrane.grid.n1;
        let p = self.info.pressure;
        let (f, dv, mem) = (&self.ws.force, &self.ws.dv, &self.membrane);
        self.row.par_iter_mut().enumerate().for_each(|(j, r)| {
            let (mut a, mut b) = (0.0, 0.0);
            for i in 0..n1 {
                let k = i + n1 * j;
                a += dot(f[k], f[k]);
                let pd = mem.constrain(k, crate::vec3::scale(p, dv[k]));
                b += dot(pd, pd);
            }
            r[1] = a;
            r[2] = b;
        });
        let (a, b) = self
            .row
            .iter()
            .fold((0.0, 0.0), |(a, b), r| (a + r[1], b + r[2]));
        self.residual = if b > 0.0 {
            (a / b).sqrt()
        } else if a == 0.0 {
            0.0
        } else {
            f64::INFINITY
        };
        self.residual
    }

    /// The energy budget of the current state.
    pub fn energy(&self) -> Energy {
        let ke: f64 = (0..self.x.len())
            .map(|k| {
                if self.inv_mass[k] > 0.0 {
                    0.5 * dot(self.v[k], self.v[k]) / self.inv_mass[k]
                } else {
                    0.0
                }
            })
            .sum();
        Energy {
            kinetic: ke,
            elastic: self.info.elastic_energy,
            pressure: self.membrane.pressure.potential(self.info.volume),
        }
    }

    fn non_finite(&self) -> MechanicsError {
        let g = self.membrane.grid;
        let bad = |a: &V3| !a.iter().all(|c| c.is_finite());
        let (field, k) = if let Some(k) = self.x.iter().position(bad) {
            (NonFiniteField::Position, k)
        } else if let Some(k) = self.ws.force.iter().position(bad) {
            (NonFiniteField::Force, k)
        } else if let Some(k) = self.v.iter().position(bad) {
            (NonFiniteField::Velocity, k)
        } else {
            (NonFiniteField::Energy, 0)
        };
        let (i, j) = g.ij(k);
        MechanicsError::NonFinite {
            field,
            t: self.t,
            step: self.steps + 1,
            node: k,
            i,
            j,
            dt: self.dt,
            limit: self.stability.dt_max,
            automatic: self.auto_safety.is_some(),
        }
    }
}
