//! Intraluminal pressure (paper eq 15, corrected): `p = p0 (V0/V)^γ`, or a prescribed
//! constant pressure; both optionally ramped from 0 over `ramp` ms.
//!
//! The paper writes `p = p0 ΔV^1.41` with `ΔV = V0/V`; read as the adiabatic law of the
//! gas in the lumen, `V0` is the volume when `p = p0`. The pressure force on the nodes is
//! `p ∂V/∂x` with the exact gradient of the discrete enclosed volume, so the pressure work is
//! exactly `−dΠ` with the potentials below.

/// The pressure law of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PressureLaw {
    /// Prescribed pressure `p` (mN/cm²), independent of the volume.
    Constant {
        /// Pressure (mN/cm²).
        p: f64,
    },
    /// Adiabatic gas: `p = p0 (v0/V)^gamma`.
    Adiabatic {
        /// Pressure at volume `v0` (mN/cm²).
        p0: f64,
        /// Volume at which the pressure is `p0` (cm³).
        v0: f64,
        /// Adiabatic exponent (1.41 in the paper).
        gamma: f64,
    },
}

/// The pressure law with its ramp.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pressure {
    /// The law.
    pub law: PressureLaw,
    /// Ramp duration (ms): the pressure is multiplied by `min(1, t/ramp)`; 0 = no ramp.
    pub ramp: f64,
}

impl Pressure {
    /// Ramp factor at time `t` (ms).
    #[inline]
    pub fn ramp_factor(&self, t: f64) -> f64 {
        if self.ramp > 0.0 {
            (t / self.ramp).clamp(0.0, 1.0)
        } else {
            1.0
        }
    }
    /// Pressure (mN/cm²) at volume `v` (cm³) and time `t` (ms).
    #[inline]
    pub fn pressure(&self, v: f64, t: f64) -> f64 {
        self.ramp_factor(t)
            * match self.law {
                PressureLaw::Constant { p } => p,
                PressureLaw::Adiabatic { p0, v0, gamma } => p0 * (v0 / v).powf(gamma),
            }
    }
    /// Potential energy `Π(V)` of the pressure load after the ramp (mN·cm = 10 µJ), with
    /// `dΠ/dV = −p`.
    pub fn potential(&self, v: f64) -> f64 {
        match self.law {
            PressureLaw::Constant { p } => -p * v,
            PressureLaw::Adiabatic { p0, v0, gamma } => {
                if (gamma - 1.0).abs() < 1e-12 {
                    -p0 * v0 * v.ln()
                } else {
                    -p0 * v0.powf(gamma) * v.powf(1.0 - gamma) / (1.0 - gamma)
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn potential_derivative_is_minus_pressure() {
        for law in [
            PressureLaw::Constant { p: 3.0 },
            PressureLaw::Adiabatic {
                p0: 2.0,
                v0: 500.0,
                gamma: 1.41,
            },
            PressureLaw::Adiabatic {
                p0: 2.0,
                v0: 500.0,
                gamma: 1.0,
            },
        ] {
            let pr = Pressure { law, ramp: 0.0 };
            for v in [300.0, 500.0, 700.0] {
                let h = 1e-4;
                let d = (pr.potential(v + h) - pr.potential(v - h)) / (2.0 * h);
                assert!((d + pr.pressure(v, 0.0)).abs() < 1e-7, "{law:?} at {v}");
            }
        }
        let pr = Pressure {
            law: PressureLaw::Constant { p: 4.0 },
            ramp: 10.0,
        };
        assert_eq!(pr.pressure(1.0, 5.0), 2.0);
        assert_eq!(pr.pressure(1.0, 50.0), 4.0);
    }
}
