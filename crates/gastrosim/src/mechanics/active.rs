//! Active membrane force from the free calcium of a muscle layer (paper eq 7, corrected).
//!
//! `T^a([Ca²⁺]) = 0` for `[Ca²⁺] ≤ ca_min`, `P([Ca²⁺]) − P(ca_min)` on `(ca_min, ca_max]` and
//! `P(ca_max) − P(ca_min)` above, with `P(c) = c7 + c8 c⁴ + c9 c³ + c10 c² + c11 c` (c in µM).
//! The printed law (`T^a(λ_c)`, and `max T^a` as a separate constant) is corrected as in
//! docs/paper-notes.md §1.4: the force depends on the layer's own calcium, and subtracting `P(ca_min)` and taking
//! the plateau as `P(ca_max) − P(ca_min)` makes it continuous for any coefficients. The
//! default coefficients (docs/paper-notes.md §4) fit a Hill curve (K = 0.4 µM, n = 2) rising from 0 at
//! 0.1 µM to 10 mN/cm at 1 µM, monotone in between (checked by `validate`).

use crate::params::{Checks, ParamErrors};
use serde::{Deserialize, Serialize};

/// Coefficients of eq 7.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ActiveLaw {
    /// c7 (mN/cm).
    pub c7: f64,
    /// c8 (mN/cm per µM⁴).
    pub c8: f64,
    /// c9 (mN/cm per µM³).
    pub c9: f64,
    /// c10 (mN/cm per µM²).
    pub c10: f64,
    /// c11 (mN/cm per µM).
    pub c11: f64,
    /// Threshold below which there is no active force (µM).
    #[serde(rename = "ca_min_uM")]
    pub ca_min_um: f64,
    /// Saturation above which the force is maximal (µM).
    #[serde(rename = "ca_max_uM")]
    pub ca_max_um: f64,
    /// Optional length–tension factor `max(0, 1 − ((λ − λ_opt)/width)²)` on the fibre
    /// stretch; `0` (the default) switches it off. Width of the parabola (1).
    pub length_tension_width: f64,
    /// Fibre stretch of the largest active force (1), for the length–tension factor.
    pub lambda_opt: f64,
}

impl Default for ActiveLaw {
    fn default() -> Self {
        Self {
            c7: -1.635,
            c8: 23.75,
            c9: -51.47,
            c10: 25.02,
            c11: 14.34,
            ca_min_um: 0.1,
            ca_max_um: 1.0,
            length_tension_width: 0.0,
            lambda_opt: 1.2,
        }
    }
}

/// The active force–length relation: the active nominal force of a fibre at stretch `λ` is
/// `T^a([Ca²⁺]) f(λ)` with the parabola `f(λ) = max(0, 1 − ((λ − λ_opt)/w)²)` (1 when
/// `w = 0`, the paper's length-independent force). It enters the forces through the
/// potential `Σ_q w_q T^a G(λ)` with `G' = f`: `G(λ) = w (u − u³/3)` for `u = (λ − λ_opt)/w`
/// clipped to `[−1, 1]` (and `G(λ) = λ` when off), so the work of the active forces over a
/// step with frozen `T^a([Ca²⁺])` is the drop of that potential, whatever `w`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ForceLength {
    /// Half-width `w` of the parabola (1); 0 = off.
    pub width: f64,
    /// Stretch of the largest force `λ_opt` (1).
    pub lambda_opt: f64,
}

impl ForceLength {
    /// The paper's length-independent active force.
    pub const OFF: ForceLength = ForceLength {
        width: 0.0,
        lambda_opt: 1.0,
    };
    /// Whether the relation is on.
    #[inline(always)]
    pub fn is_on(&self) -> bool {
        self.width > 0.0
    }
    /// The applied fibre forces `[T^a_c f(λ_c), T^a_l f(λ_l)]` of the calcium-activated
    /// forces `ta` at the fibre stretches `lambda`.
    pub fn applied(&self, ta: [f64; 2], lambda: [f64; 2]) -> [f64; 2] {
        [
            ta[0] * self.factor(lambda[0]),
            ta[1] * self.factor(lambda[1]),
        ]
    }
    /// `f(λ)`.
    #[inline(always)]
    pub fn factor(&self, lambda: f64) -> f64 {
        if self.is_on() {
            let u = (lambda - self.lambda_opt) / self.width;
            (1.0 - u * u).max(0.0)
        } else {
            1.0
        }
    }
    /// `f'(λ)` (0 outside the support).
    #[inline(always)]
    pub fn slope(&self, lambda: f64) -> f64 {
        if self.is_on() {
            let u = (lambda - self.lambda_opt) / self.width;
            if u.abs() < 1.0 {
                -2.0 * u / self.width
            } else {
                0.0
            }
        } else {
            0.0
        }
    }
    /// The potential `G(λ)` with `G' = f`.
    #[inline(always)]
    pub fn potential(&self, lambda: f64) -> f64 {
        if self.is_on() {
            let u = ((lambda - self.lambda_opt) / self.width).clamp(-1.0, 1.0);
            self.width * (u - u * u * u / 3.0)
        } else {
            lambda
        }
    }
}

impl ActiveLaw {
    #[inline(always)]
    fn poly(&self, c: f64) -> f64 {
        self.c7 + c * (self.c11 + c * (self.c10 + c * (self.c9 + c * self.c8)))
    }
    /// Active force per unit reference length (mN/cm) at free calcium `ca` (µM).
    #[inline]
    pub fn tension(&self, ca: f64) -> f64 {
        if ca <= self.ca_min_um {
            0.0
        } else {
            self.poly(ca.min(self.ca_max_um)) - self.poly(self.ca_min_um)
        }
    }
    /// The length–tension factor at fibre stretch `lambda` (1 when switched off).
    #[inline]
    pub fn length_tension(&self, lambda: f64) -> f64 {
        self.force_length().factor(lambda)
    }
    /// The force–length relation of the active force (off when the width is 0).
    pub fn force_length(&self) -> ForceLength {
        ForceLength {
            width: self.length_tension_width,
            lambda_opt: self.lambda_opt,
        }
    }
    /// The plateau `max T^a` (mN/cm).
    pub fn max_tension(&self) -> f64 {
        self.poly(self.ca_max_um) - self.poly(self.ca_min_um)
    }
    /// Check finiteness, `0 ≤ ca_min < ca_max` and monotonicity on the ramp: each failure
    /// names the field, its value and what is allowed.
    pub fn validate(&self) -> Result<(), ParamErrors> {
        let mut c = Checks::new();
        for (k, v) in [
            ("c7", self.c7),
            ("c8", self.c8),
            ("c9", self.c9),
            ("c10", self.c10),
            ("c11", self.c11),
        ] {
            c.require(k, v, true, "must be finite");
        }
        c.require(
            "ca_max_uM",
            self.ca_max_um,
            self.ca_min_um >= 0.0 && self.ca_max_um > self.ca_min_um,
            &format!("must be finite and > ca_min_uM = {} ≥ 0", self.ca_min_um),
        )
        .require(
            "length_tension_width",
            self.length_tension_width,
            self.length_tension_width >= 0.0,
            "must be ≥ 0 (0 = off)",
        )
        .require(
            "lambda_opt",
            self.lambda_opt,
            self.lambda_opt > 0.0,
            "must be > 0",
        );
        c.finish()?;
        let n = 1000;
        let mut prev = 0.0;
        for k in 1..=n {
            let ca = self.ca_min_um + (self.ca_max_um - self.ca_min_um) * k as f64 / n as f64;
            let t = self.tension(ca);
            if t < prev - 1e-12 {
                return Err(ParamErrors::one(
                    "c7..c11",
                    "(the polynomial)",
                    format!(
                        "the active force must not decrease with calcium (it does at {ca:.3} µM)"
                    ),
                ));
            }
            prev = t;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn default_law_is_continuous_monotone_and_saturates_at_ten() {
        let a = ActiveLaw::default();
        a.validate().unwrap();
        assert_eq!(a.tension(0.05), 0.0);
        assert_eq!(a.tension(0.1), 0.0);
        assert!(
            a.tension(0.1 + 1e-9).abs() < 1e-7,
            "continuous at the threshold"
        );
        assert!((a.tension(1.0) - a.max_tension()).abs() < 1e-15);
        assert_eq!(a.tension(3.0), a.max_tension());
        assert!(
            (a.max_tension() - 10.0).abs() < 0.01,
            "plateau {}",
            a.max_tension()
        );
        let bad = ActiveLaw { c9: 50.0, ..a };
        assert!(bad.validate().is_err() || bad.tension(0.5) >= 0.0);
        let dec = ActiveLaw {
            c11: -30.0,
            c10: 0.0,
            c9: 0.0,
            c8: 0.0,
            ..a
        };
        assert!(dec
            .validate()
            .unwrap_err()
            .to_string()
            .contains("must not decrease"));
    }

    /// `G' = f` and `f' = slope` by central differences, inside and outside the support.
    #[test]
    fn force_length_potential_and_slope_are_the_derivatives() {
        let fl = ForceLength {
            width: 0.4,
            lambda_opt: 1.2,
        };
        let h = 1e-6;
        for lambda in [0.5, 0.81, 0.9, 1.0, 1.15, 1.2, 1.3, 1.55, 1.7] {
            let dg = (fl.potential(lambda + h) - fl.potential(lambda - h)) / (2.0 * h);
            assert!((dg - fl.factor(lambda)).abs() < 1e-8, "G' at {lambda}");
            let df = (fl.factor(lambda + h) - fl.factor(lambda - h)) / (2.0 * h);
            assert!((df - fl.slope(lambda)).abs() < 1e-6, "f' at {lambda}");
        }
        assert_eq!(ForceLength::OFF.potential(1.3), 1.3);
        assert_eq!(ForceLength::OFF.factor(0.2), 1.0);
    }

    #[test]
    fn length_tension_factor_is_one_when_off_and_a_parabola_when_on() {
        let a = ActiveLaw::default();
        assert_eq!(a.length_tension(0.7), 1.0);
        assert_eq!(a.length_tension(1.6), 1.0);
        let lt = ActiveLaw {
            length_tension_width: 0.4,
            lambda_opt: 1.2,
            ..a
        };
        lt.validate().unwrap();
        assert_eq!(lt.length_tension(1.2), 1.0);
        assert!((lt.length_tension(1.4) - 0.75).abs() < 1e-12);
        assert!((lt.length_tension(1.0) - 0.75).abs() < 1e-12);
        assert_eq!(lt.length_tension(1.7), 0.0);
        assert_eq!(lt.length_tension(0.7), 0.0);
        let bad = ActiveLaw {
            length_tension_width: -1.0,
            ..a
        };
        assert!(bad
            .validate()
            .unwrap_err()
            .to_string()
            .starts_with("length_tension_width = -1"));
    }
}
