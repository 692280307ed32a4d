//! Time stepping of the membrane: explicit leapfrog (kick–drift–kick velocity Verlet) with
//! the physical masses, in two modes, plus the stability-limit measurement and the
//! non-finite watchdog.
//!
//! **Step contract.** [`Simulation::step`] advances `(x, v, t)` by `dt` and leaves the
//! constrained total force at the new positions in the workspace; it allocates nothing and
//! its result is bitwise independent of the number of rayon threads.
//!
//! - `Dynamic`: `m v̇ = f(x, v, t)` with viscosity (the viscous force uses the half-step
//!   velocity). Without viscosity the scheme is symplectic and conserves
//!   `kinetic + elastic + pressure potential` to O(dt²).
//! - `Relax`: the same steps without viscosity and with *kinetic damping*: whenever the
//!   kinetic energy passes a maximum all velocities are zeroed. The run stops at static
//!   equilibrium, when ‖net force‖ / ‖pressure force‖ on the free nodes < tolerance.
//!
//! **Stability.** The largest stable step of the explicit scheme is measured, not guessed:
//! power iteration on `M⁻¹K` (K by directional differences of the force, pressure load
//! stiffness included) gives ω_max, and on `M⁻¹C` (viscous damping) gives the largest
//! damping rate `c`; then `dt_max = (2/ω)(√(1+ξ²) − ξ)` with `ξ = c/(2ω)`, the limit of the
//! central-difference scheme with damping.

use crate::mechanics::{ForceInfo, Membrane, Workspace};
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
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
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

/// Errors of a running simulation.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// A fixed time step above the measured stability limit.
    #[error("time.dt_s = {dt_s:e} s exceeds the explicit stability limit {limit_s:e} s measured at the {state} state (ω_max = {omega:.3e}/ms, damping rate {damping:.3e}/ms); use time.dt_s ≤ {limit_s:.3e} or omit time.dt_s for the automatic step")]
    DtTooLarge {
        /// Requested step (s).
        dt_s: f64,
        /// Where the limit was measured (`initial`, `inflated`).
        state: &'static str,
        /// Limit (s).
        limit_s: f64,
        /// ω_max (1/ms).
        omega: f64,
        /// Damping rate (1/ms).
        damping: f64,
    },
    /// The state went non-finite.
    #[error("non-finite {field} at t = {t_s:.6} s (step {step}) at node (i = {i}, j = {j}) in region '{region}': {remedy}")]
    NonFinite {
        /// Time (s).
        t_s: f64,
        /// Step number.
        step: u64,
        /// Field name.
        field: String,
        /// Node index around.
        i: usize,
        /// Ring index.
        j: usize,
        /// Region name.
        region: String,
        /// Suggested remedy.
        remedy: String,
    },
}

/// The membrane simulation: operator, state, clock and scratch.
#[derive(Debug)]
pub struct Simulation {
    /// The operator.
    pub membrane: Membrane,
    /// Positions (cm).
    pub x: Vec<V3>,
    /// Velocities (cm/ms).
    pub v: Vec<V3>,
    /// Time (ms).
    pub t: f64,
    /// Steps taken.
    pub steps: u64,
    /// Current time step (ms).
    pub dt: f64,
    /// Mode.
    pub mode: Mode,
    /// `Some(safety)` for the automatic step.
    pub auto_safety: Option<f64>,
    /// Steps between re-measurements of the stability limit (automatic step).
    pub recheck_every: u64,
    /// Last measured stability limit.
    pub stability: Stability,
    /// Scalars of the last force evaluation.
    pub info: ForceInfo,
    /// Last ‖net force‖ / ‖pressure force‖ on the free nodes.
    pub residual: f64,
    /// Last kinetic energy (mN·cm).
    pub kinetic: f64,
    /// Energy budget ([`Mode::Viscous`]).
    pub budget: Budget,
    viscous: Option<crate::mechanics::viscous::ImplicitViscosity>,
    ws: Workspace,
    inv_mass: Vec<f64>,
    row: Vec<[f64; 3]>,
    scratch: [Vec<V3>; 3],
    damping_vec: Vec<V3>,
    ke_prev: f64,
    region_of: Vec<u16>,
    region_names: Vec<String>,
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

impl Simulation {
    /// A simulation starting at rest at `x0`. `dt = None` selects the automatic step
    /// (`safety` × measured limit); a fixed `dt` above the limit is an error.
    pub fn new(
        membrane: Membrane,
        x0: Vec<V3>,
        mode: Mode,
        dt: Option<f64>,
        safety: f64,
        region_of: Vec<u16>,
        region_names: Vec<String>,
    ) -> Result<Self, SimError> {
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
            stability: Stability {
                omega_max: 0.0,
                damping_max: 0.0,
                dt_max: 0.0,
            },
            info: ForceInfo::default(),
            residual: f64::INFINITY,
            kinetic: 0.0,
            budget: Budget::default(),
            viscous: if mode == Mode::Viscous {
                Some(crate::mechanics::viscous::ImplicitViscosity::new(&membrane))
            } else {
                None
            },
            ws: Workspace::new(g),
            inv_mass,
            row: vec![[0.0; 3]; g.n2],
            scratch: [vec![[0.0; 3]; n], vec![[0.0; 3]; n], vec![[0.0; 3]; n]],
            damping_vec: Vec::new(),
            ke_prev: 0.0,
            region_of,
            region_names,
            membrane,
        };
        // Measure at the loaded state: the pressure as it will be after the ramp.
        let t_probe = sim.membrane.pressure.ramp.max(0.0);
        sim.stability = sim.measure_stability(t_probe);
        match dt {
            Some(dt) if dt > sim.stability.dt_max => {
                return Err(SimError::DtTooLarge {
                    dt_s: crate::units::to_seconds(dt),
                    state: "initial",
                    limit_s: crate::units::to_seconds(sim.stability.dt_max),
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
        self.info = self.membrane.forces(&self.x, v, self.t, &mut self.ws);
    }

    /// Switch the stepping mode at the current state (e.g. from the inflation's relaxation to
    /// the electromechanical [`Mode::Viscous`]): velocities are zeroed, the energy budget is
    /// reset, the stability limit is re-measured and, for the automatic step, the step is
    /// set to `safety` × the new limit.
    pub fn set_mode(&mut self, mode: Mode) {
        self.mode = mode;
        self.v.iter_mut().for_each(|v| *v = [0.0; 3]);
        self.viscous = if mode == Mode::Viscous {
            Some(crate::mechanics::viscous::ImplicitViscosity::new(
                &self.membrane,
            ))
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

    /// Re-evaluate the forces at the current state, after the operator's inputs changed
    /// (e.g. new active tensions).
    pub fn reevaluate(&mut self) {
        self.evaluate();
    }

    /// The constrained total nodal forces at the current state (mN).
    pub fn force(&self) -> &[V3] {
        &self.ws.force
    }

    /// The workspace of the last force evaluation (elastic force, volume gradient).
    pub fn workspace(&self) -> &Workspace {
        &self.ws
    }

    /// Measure the stability limit at the current positions and time `t` (ms).
    pub fn measure_stability(&mut self, t: f64) -> Stability {
        let n = self.x.len();
        let viscous = self.velocity_arg();
        let [u, xp, f0] = &mut self.scratch;
        // Warm start from the last dominant vector; otherwise a deterministic pseudo-random
        // start vector on the free degrees of freedom.
        let warm = self.stability.omega_max > 0.0 && u.iter().any(|a| *a != [0.0; 3]);
        let iterations = if warm { 10 } else { 40 };
        for (k, ui) in u.iter_mut().enumerate() {
            if warm {
                break;
            }
            let mut s = (k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0xD1B5_4A32_D192_ED03;
            let mut r = [0.0; 3];
            for c in r.iter_mut() {
                s ^= s >> 33;
                s = s.wrapping_mul(0xFF51_AFD7_ED55_8CCD);
                s ^= s >> 29;
                *c = (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
            }
            *ui = if self.inv_mass[k] > 0.0 {
                self.membrane.constrain(k, r)
            } else {
                [0.0; 3]
            };
        }
        let scale_len = {
            let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
            for p in &self.x {
                for d in 0..3 {
                    lo[d] = lo[d].min(p[d]);
                    hi[d] = hi[d].max(p[d]);
                }
            }
            (0..3).map(|d| hi[d] - lo[d]).fold(0.0, f64::max).max(1e-6)
        };
        self.membrane.forces(&self.x, None, t, &mut self.ws);
        f0.copy_from_slice(&self.ws.force);
        let power = |sim_mem: &Membrane,
                     ws: &mut Workspace,
                     x: &[V3],
                     u: &mut Vec<V3>,
                     xp: &mut Vec<V3>,
                     f0: &[V3],
                     inv_mass: &[f64],
                     velocity: Option<&[V3]>,
                     iterations: usize|
         -> f64 {
            let mut lam: f64 = 0.0;
            for _ in 0..iterations {
                let umax = u
                    .iter()
                    .map(|a| a.iter().fold(0.0f64, |m, c| m.max(c.abs())))
                    .fold(0.0, f64::max);
                if umax == 0.0 {
                    return 0.0;
                }
                let eps = 1e-7 * scale_len / umax;
                match velocity {
                    None => {
                        for k in 0..n {
                            xp[k] = crate::vec3::axpy(x[k], eps, u[k]);
                        }
                        sim_mem.forces(xp, None, t, ws);
                    }
                    Some(v) => {
                        for k in 0..n {
                            xp[k] = crate::vec3::axpy(v[k], eps, u[k]);
                        }
                        sim_mem.forces(x, Some(xp), t, ws);
                    }
                }
                // y = K u = −(f(x + εu) − f(x))/ε ; Rayleigh quotient with M.
                let (mut uku, mut umu) = (0.0, 0.0);
                for k in 0..n {
                    if inv_mass[k] == 0.0 {
                        continue;
                    }
                    let ku = crate::vec3::scale(-1.0 / eps, crate::vec3::sub(ws.force[k], f0[k]));
                    uku += dot(u[k], ku);
                    umu += dot(u[k], u[k]) / inv_mass[k];
                    u[k] = crate::vec3::scale(inv_mass[k], ku);
                }
                if umu > 0.0 {
                    lam = lam.max((uku / umu).abs());
                }
                // Normalise.
                let nrm = u.iter().map(|a| dot(*a, *a)).sum::<f64>().sqrt();
                if !(nrm > 0.0 && nrm.is_finite()) {
                    break;
                }
                for a in u.iter_mut() {
                    *a = crate::vec3::scale(1.0 / nrm, *a);
                }
            }
            lam
        };
        let lam_k = power(
            &self.membrane,
            &mut self.ws,
            &self.x,
            u,
            xp,
            f0,
            &self.inv_mass,
            None,
            iterations,
        );
        let mut damping = 0.0;
        if viscous {
            self.membrane
                .forces(&self.x, Some(&self.v), t, &mut self.ws);
            f0.copy_from_slice(&self.ws.force);
            // The damping operator has its own dominant vector: keep it in a scratch slot.
            let [_, xp, f0] = &mut self.scratch;
            let uc = &mut self.damping_vec;
            if !warm || uc.is_empty() {
                uc.clear();
                uc.extend((0..n).map(|k| {
                    let s = ((k * 7919) % 1000) as f64 / 1000.0 - 0.5;
                    if self.inv_mass[k] > 0.0 {
                        self.membrane.constrain(k, [s, -0.7 * s, 0.3])
                    } else {
                        [0.0; 3]
                    }
                }));
            }
            damping = power(
                &self.membrane,
                &mut self.ws,
                &self.x,
                uc,
                xp,
                f0,
                &self.inv_mass,
                Some(&self.v),
                iterations,
            );
        }
        // Power iteration approaches the extreme eigenvalue from below: add a 5 % margin.
        let omega = 1.05 * lam_k.sqrt();
        let c = 1.05 * damping;
        let xi = if omega > 0.0 {
            c / (2.0 * omega)
        } else {
            f64::INFINITY
        };
        let dt_max = if omega > 0.0 {
            2.0 / omega * ((1.0 + xi * xi).sqrt() - xi)
        } else if c > 0.0 {
            2.0 / c
        } else {
            f64::INFINITY
        };
        // Restore the workspace to the current state.
        self.evaluate();
        Stability {
            omega_max: omega,
            damping_max: c,
            dt_max,
        }
    }

    /// Advance one step.
    pub fn step(&mut self) -> Result<(), SimError> {
        self.step_inner(None)
    }

    /// Advance one step in which the active forces change to `next` at the end of the step:
    /// the first half kick uses the current `T^a`, the forces at the new positions (and the
    /// second half kick) use `next`. Saves the re-evaluation of [`Self::reevaluate`] in a
    /// coupled run. The active work is accounted with `T^a` frozen over the drift.
    pub fn step_with_active(&mut self, next: &[[f64; 2]]) -> Result<(), SimError> {
        self.step_inner(Some(next))
    }

    fn step_inner(&mut self, next: Option<&[[f64; 2]]>) -> Result<(), SimError> {
        if let Some(safety) = self.auto_safety {
            if self.steps > 0 && self.steps.is_multiple_of(self.recheck_every) {
                self.stability = self.measure_stability(self.t);
                self.dt = safety * self.stability.dt_max;
            }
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
                let e = self.membrane.active_potential(&self.x);
                match self.membrane.active.as_mut() {
                    Some(a) => a.copy_from_slice(ta),
                    None => self.membrane.active = Some(ta.to_vec()),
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

    /// The region name of node `k`.
    pub fn region_name(&self, k: usize) -> String {
        self.region_names
            .get(*self.region_of.get(k).unwrap_or(&0) as usize)
            .cloned()
            .unwrap_or_default()
    }

    fn non_finite(&self) -> SimError {
        let g = self.membrane.grid;
        let bad = |a: &V3| !a.iter().all(|c| c.is_finite());
        let (field, k) = if let Some(k) = self.x.iter().position(bad) {
            ("position", k)
        } else if let Some(k) = self.ws.force.iter().position(bad) {
            ("force", k)
        } else if let Some(k) = self.v.iter().position(bad) {
            ("velocity", k)
        } else {
            ("energy", 0)
        };
        let (i, j) = g.ij(k);
        let region = self
            .region_names
            .get(*self.region_of.get(k).unwrap_or(&0) as usize)
            .cloned()
            .unwrap_or_default();
        let remedy = match self.auto_safety {
            Some(_) => format!("the automatic step {:.3e} s was too large for the state reached; lower time.safety (measured limit {:.3e} s)", crate::units::to_seconds(self.dt), crate::units::to_seconds(self.stability.dt_max)),
            None => format!("reduce time.dt_s (now {:.3e} s; limit measured at start {:.3e} s) or omit it for the automatic step", crate::units::to_seconds(self.dt), crate::units::to_seconds(self.stability.dt_max)),
        };
        SimError::NonFinite {
            t_s: crate::units::to_seconds(self.t),
            step: self.steps + 1,
            field: field.into(),
            i,
            j,
            region,
            remedy,
        }
    }
}
