//! Snapshots of the stepper's state ([`crate::state`]): everything needed to continue
//! bitwise where it stopped, the warm-start vectors of the stability measurement and the
//! force workspace included.

use super::{Budget, MembraneStepper, Mode, Stability};
use crate::mechanics::{ForceInfo, Pressure, PressureLaw};
use crate::state::{f64_to_opt, opt_to_f64, State, StateError};

impl MembraneStepper {
    /// Write everything the stepper needs to continue bitwise where it is (`prefix` names
    /// the entries) into `out`.
    pub fn save_state(&self, prefix: &str, out: &mut State) {
        let key = |k: &str| format!("{prefix}.{k}");
        out.put_v3(&key("x"), &self.x);
        out.put_v3(&key("v"), &self.v);
        let (st, inf, b) = (self.stability, self.info, self.budget);
        out.put_f64(
            &key("scalars"),
            &[
                self.t,
                self.dt,
                self.residual,
                self.kinetic,
                self.ke_prev,
                st.omega_max,
                st.damping_max,
                st.dt_max,
                inf.volume,
                inf.pressure,
                inf.elastic_energy,
                inf.active_potential,
                b.active_work,
                b.kinetic_loss,
                b.dissipation,
                opt_to_f64(self.auto_safety),
            ],
        );
        let mode = match self.mode {
            Mode::Relax => 0,
            Mode::Dynamic => 1,
            Mode::Viscous => 2,
        };
        out.put_u64(&key("counters"), &[self.steps, self.recheck_every, mode]);
        let pr = self.membrane.pressure;
        let law = match pr.law {
            PressureLaw::Constant { p } => [0.0, p, 0.0, 0.0],
            PressureLaw::Adiabatic { p0, v0, gamma } => [1.0, p0, v0, gamma],
        };
        out.put_f64(&key("pressure"), &[law[0], law[1], law[2], law[3], pr.ramp]);
        match &self.active {
            Some(a) => out.put_pairs(&key("active"), a),
            None => out.put_f64(&key("active"), &[]),
        }
        out.put_v3(&key("power_vector"), &self.scratch[0]);
        out.put_v3(&key("damping_vector"), &self.damping_vec);
        out.put_v3(&key("force"), &self.ws.force);
        out.put_v3(&key("f_el"), &self.ws.f_el);
        out.put_v3(&key("dv"), &self.ws.dv);
    }

    /// Read back what [`Self::save_state`] wrote. The stepper must have been built on the
    /// same membrane (same scenario and grid).
    pub fn restore_state(&mut self, prefix: &str, s: &State) -> Result<(), StateError> {
        let key = |k: &str| format!("{prefix}.{k}");
        s.read_v3(&key("x"), &mut self.x)?;
        s.read_v3(&key("v"), &mut self.v)?;
        let sc = s.f64s_exact(&key("scalars"), 16)?;
        self.t = sc[0];
        self.dt = sc[1];
        self.residual = sc[2];
        self.kinetic = sc[3];
        self.ke_prev = sc[4];
        self.stability = Stability {
            omega_max: sc[5],
            damping_max: sc[6],
            dt_max: sc[7],
        };
        self.info = ForceInfo {
            volume: sc[8],
            pressure: sc[9],
            elastic_energy: sc[10],
            active_potential: sc[11],
        };
        self.budget = Budget {
            active_work: sc[12],
            kinetic_loss: sc[13],
            dissipation: sc[14],
        };
        self.auto_safety = f64_to_opt(sc[15]);
        self.step_cap = None;
        let c = s.u64s_exact(&key("counters"), 3)?;
        self.steps = c[0];
        self.recheck_every = c[1];
        self.mode = match c[2] {
            0 => Mode::Relax,
            1 => Mode::Dynamic,
            2 => Mode::Viscous,
            code => {
                return Err(StateError::Code {
                    name: key("counters"),
                    code,
                })
            }
        };
        let p = s.f64s_exact(&key("pressure"), 5)?;
        let law = match p[0] {
            0.0 => PressureLaw::Constant { p: p[1] },
            1.0 => PressureLaw::Adiabatic {
                p0: p[1],
                v0: p[2],
                gamma: p[3],
            },
            code => {
                return Err(StateError::Code {
                    name: key("pressure"),
                    code: code as u64,
                })
            }
        };
        self.membrane.pressure = Pressure { law, ramp: p[4] };
        let a = s.f64s(&key("active"))?;
        self.active = if a.is_empty() {
            None
        } else {
            let mut v = vec![[0.0; 2]; self.x.len()];
            s.read_pairs(&key("active"), &mut v)?;
            Some(v)
        };
        s.read_v3(&key("power_vector"), &mut self.scratch[0])?;
        let damping = s.v3s(&key("damping_vector"))?;
        if !(damping.is_empty() || damping.len() == self.x.len()) {
            return Err(StateError::Length {
                name: key("damping_vector"),
                expected: 3 * self.x.len(),
                got: 3 * damping.len(),
            });
        }
        self.damping_vec = damping;
        s.read_v3(&key("force"), &mut self.ws.force)?;
        s.read_v3(&key("f_el"), &mut self.ws.f_el)?;
        s.read_v3(&key("dv"), &mut self.ws.dv)?;
        self.viscous = if self.mode == Mode::Viscous {
            Some(crate::mechanics::viscous::ImplicitViscosity::new(
                &self.membrane,
            ))
        } else {
            None
        };
        Ok(())
    }
}
