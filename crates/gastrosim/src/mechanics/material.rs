//! Membrane material laws (paper eq 6 and a neo-Hookean reference law).
//!
//! A law gives the strain-energy density per unit *reference* area, `ρ0W`, as a function of
//! the metric `a_αβ = r,α · r,β` of a quadrature corner, given the reference metric `A_αβ`,
//! together with `S^αβ = ∂(ρ0W)/∂a_αβ` (with `a12` counted once). Fibre stretches are
//! `λ_c = √(a11/A11)` (circular layer, along s̃1) and `λ_l = √(a22/A22)` (longitudinal layer,
//! along s̃2) — docs/paper-notes.md §1.1 — and the nominal fibre force (per unit reference length, the
//! paper's `T`) conjugate to `λ_α` is `T_α = ∂(ρ0W)/∂λ_α = 2 λ_α A_αα S^αα`.

use crate::params::{Checks, ParamErrors};
use crate::surface::RefCorner;
use serde::{Deserialize, Serialize};

/// Result of evaluating a law at one corner.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LawEval {
    /// Energy density per reference area (mN/cm).
    pub w: f64,
    /// `[S11, S22, S12] = ∂(ρ0W)/∂[a11, a22, a12]`.
    pub s: [f64; 3],
    /// Is this corner wrinkled (a fibre direction slack under the tension-field rule)?
    pub wrinkled: bool,
}

/// Kinematics of one quadrature corner: the metric and the fibre stretches derived from it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kinematics {
    /// `[a11, a22, a12]`.
    pub a: [f64; 3],
    /// `[λ_c, λ_l] = [√(a11/A11), √(a22/A22)]`.
    pub lambda: [f64; 2],
}

impl Kinematics {
    /// From the metric.
    #[inline(always)]
    pub fn new(a: [f64; 3], r: &RefCorner) -> Self {
        Self {
            a,
            lambda: [(a[0] * r.inv_a11).sqrt(), (a[1] * r.inv_a22).sqrt()],
        }
    }
}

/// A hyperelastic membrane law. Implementations must be exact derivatives: `s` is the
/// gradient of `w` (tested against central differences).
pub trait MembraneLaw: Sync + Send {
    /// Energy density and its metric gradient at the corner kinematics `k`.
    fn eval(&self, k: &Kinematics, r: &RefCorner) -> LawEval;
    /// Passive fibre tensions `(T_c, T_l)` (mN/cm per reference length) at fibre stretches
    /// `(λ_c, λ_l)` with no shear, for analytic reference solutions.
    fn fibre_tensions(&self, lambda_c: f64, lambda_l: f64) -> (f64, f64);
}

/// How compressive fibre stresses are handled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Wrinkling {
    /// The law is used as it is, compression included.
    None,
    /// Tension field (no compression): the energy is relaxed to
    /// `W̃(λ) = min_{μ ≥ λ} W(μ)` componentwise in the fibre stretches, i.e. a fibre that would
    /// be compressed wrinkles (its material stretch exceeds the geometric one) and carries no
    /// force. By the envelope theorem the forces remain the exact gradient of `W̃`.
    TensionField,
}

/// Which membrane law a [`MaterialParams`] selects.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LawKind {
    /// The paper's eq 6 (+ shear term), see [`Miftahof`].
    Miftahof,
    /// Incompressible neo-Hookean membrane, see [`NeoHookean`].
    NeoHookean,
}

/// The membrane material (the scenario's `[material]` table, deserialized as it is): the law,
/// its constants, the areal density and the viscosity of eq 1. The one place the default
/// constants (docs/paper-notes.md §4) are written; the scenario defaults and the tests read them from here.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MaterialParams {
    /// `miftahof` (paper eq 6) or `neo-hookean`.
    pub law: LawKind,
    /// c1 (mN/cm): longitudinal linear modulus.
    pub c1: f64,
    /// c2 (mN/cm): circumferential linear modulus.
    pub c2: f64,
    /// c3 (mN/cm): linear coupling.
    pub c3: f64,
    /// c4 (1): longitudinal exponent.
    pub c4: f64,
    /// c5 (1): circumferential exponent.
    pub c5: f64,
    /// c6 (1): exponent coupling.
    pub c6: f64,
    /// c14 (mN/cm): exponential amplitude.
    pub c14: f64,
    /// Shear modulus on the fibre angle (mN/cm).
    pub c_shear: f64,
    /// Neo-Hookean μH: shear modulus × thickness (mN/cm); used by `law = "neo-hookean"` only.
    pub mu_h: f64,
    /// Compression handling of the paper's law.
    pub wrinkling: Wrinkling,
    /// Areal density ρ0 = ρh (g/cm²); converted to internal units where the membrane is built.
    pub rho0_g_per_cm2: f64,
    /// Viscosity k of eq 1 (mN·s/cm); converted to internal units where the membrane is built.
    #[serde(rename = "k_mN_s_per_cm")]
    pub k_mn_s_per_cm: f64,
    /// Wall thickness for the bending stiffness (cm; [`super::bending`]); 0 = none, the
    /// paper's pure membrane.
    pub wall_thickness_cm: f64,
}

impl Default for MaterialParams {
    /// The starting set of docs/paper-notes.md §4.
    fn default() -> Self {
        Self {
            law: LawKind::Miftahof,
            c1: 5.0,
            c2: 10.0,
            c3: 1.0,
            c4: 1.5,
            c5: 4.0,
            c6: 0.3,
            c14: 18.85,
            c_shear: 0.5,
            mu_h: 10.0,
            wrinkling: Wrinkling::TensionField,
            rho0_g_per_cm2: 0.3,
            k_mn_s_per_cm: 20.0,
            wall_thickness_cm: 0.0,
        }
    }
}

impl MaterialParams {
    /// Check every constant (finiteness, signs, the convexity of eq 6): each failure names
    /// the field, its value and what is allowed.
    pub fn validate(&self) -> Result<(), ParamErrors> {
        let mut c = Checks::new();
        c.require("c1", self.c1, self.c1 >= 0.0, "must be finite and ≥ 0")
            .require("c2", self.c2, self.c2 >= 0.0, "must be finite and ≥ 0")
            .require("c3", self.c3, true, "must be finite")
            .require("c4", self.c4, self.c4 >= 0.0, "must be finite and ≥ 0")
            .require("c5", self.c5, self.c5 >= 0.0, "must be finite and ≥ 0")
            .require("c6", self.c6, true, "must be finite")
            .require("c14", self.c14, self.c14 >= 0.0, "must be finite and ≥ 0")
            .require(
                "c_shear",
                self.c_shear,
                self.c_shear >= 0.0,
                "must be finite and ≥ 0",
            )
            .require(
                "rho0_g_per_cm2",
                self.rho0_g_per_cm2,
                self.rho0_g_per_cm2 > 0.0,
                "must be finite and > 0",
            )
            .require(
                "k_mN_s_per_cm",
                self.k_mn_s_per_cm,
                self.k_mn_s_per_cm >= 0.0,
                "must be finite and ≥ 0",
            )
            .require(
                "wall_thickness_cm",
                self.wall_thickness_cm,
                (0.0..=2.0).contains(&self.wall_thickness_cm),
                "must be in [0, 2] cm (0 = no bending stiffness)",
            );
        c.finish()?;
        let mut c = Checks::new();
        match self.law {
            LawKind::Miftahof => {
                if self.c3 * self.c3 >= self.c1 * self.c2 && (self.c1 > 0.0 || self.c2 > 0.0) {
                    c.fail(
                        "c3",
                        self.c3,
                        &format!(
                            "must satisfy c3² < c1·c2 = {} (convexity)",
                            self.c1 * self.c2
                        ),
                    );
                }
                if self.c6 * self.c6 > self.c4 * self.c5 {
                    c.fail(
                        "c6",
                        self.c6,
                        &format!(
                            "must satisfy c6² ≤ c4·c5 = {} (convexity)",
                            self.c4 * self.c5
                        ),
                    );
                }
                if self.c1 + self.c14 * self.c4 <= 0.0 || self.c2 + self.c14 * self.c5 <= 0.0 {
                    c.fail("c1", self.c1, "the law needs a positive stiffness in both fibre directions (c1 + c14·c4 > 0 and c2 + c14·c5 > 0)");
                }
            }
            LawKind::NeoHookean => {
                c.require("mu_h", self.mu_h, self.mu_h > 0.0, "must be finite and > 0");
                if self.wrinkling != Wrinkling::None {
                    c.fail(
                        "wrinkling",
                        "tension-field",
                        "the neo-Hookean law supports only wrinkling = \"none\"",
                    );
                }
            }
        }
        c.finish()
    }

    /// The law selected by these parameters.
    pub fn law(&self) -> Law {
        match self.law {
            LawKind::Miftahof => Law::Miftahof(Miftahof::new(*self)),
            LawKind::NeoHookean => Law::NeoHookean(NeoHookean { mu_h: self.mu_h }),
        }
    }
}

/// The paper's passive law (eq 6) plus a small fibre-angle shear term:
///
/// `ρ0W = ½[c1 x² + 2c3 x y + c2 y² + c14 (exp(c4 x² + c5 y² + 2c6 x y) − 1)] + ½ c_shear γ²`
///
/// with `x = λ_l − 1`, `y = λ_c − 1`, and `γ = cos φ − cos Φ` the change of the cosine of the
/// angle between the two fibre families (0 when they stay at their reference angle). The
/// paper's law has no shear term; without one the fibre net is a mechanism, so a shear modulus
/// of the order of the paper's measured 0.01 T_max (its §3) is added (`c_shear`). The
/// constants and the wrinkling rule are those of its [`MaterialParams`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Miftahof {
    p: MaterialParams,
}

impl Default for Miftahof {
    /// The law with the default constants of [`MaterialParams`].
    fn default() -> Self {
        Self::new(MaterialParams::default())
    }
}

impl Miftahof {
    /// The law with these constants (validated by [`MaterialParams::validate`]).
    pub fn new(p: MaterialParams) -> Self {
        Self { p }
    }

    /// The constants.
    pub fn params(&self) -> &MaterialParams {
        &self.p
    }

    /// The same law with another wrinkling rule.
    pub fn with_wrinkling(mut self, w: Wrinkling) -> Self {
        self.p.wrinkling = w;
        self
    }

    /// Fibre part: energy and `(∂W/∂y, ∂W/∂x) = (T_c, T_l)` at `x = λ_l − 1`, `y = λ_c − 1`.
    #[inline(always)]
    fn fibre(&self, x: f64, y: f64) -> (f64, f64, f64) {
        let q = self.p.c4 * x * x + self.p.c5 * y * y + 2.0 * self.p.c6 * x * y;
        let e = q.exp();
        let w = 0.5
            * (self.p.c1 * x * x
                + 2.0 * self.p.c3 * x * y
                + self.p.c2 * y * y
                + self.p.c14 * (e - 1.0));
        let tl = self.p.c1 * x + self.p.c3 * y + self.p.c14 * (self.p.c4 * x + self.p.c6 * y) * e;
        let tc = self.p.c3 * x + self.p.c2 * y + self.p.c14 * (self.p.c5 * y + self.p.c6 * x) * e;
        (w, tc, tl)
    }

    /// ∂T_c/∂y and ∂T_l/∂x (positive for a convex law).
    #[inline(always)]
    fn fibre_stiff(&self, x: f64, y: f64) -> (f64, f64) {
        let q = self.p.c4 * x * x + self.p.c5 * y * y + 2.0 * self.p.c6 * x * y;
        let e = q.exp();
        let gc = self.p.c5 * y + self.p.c6 * x;
        let gl = self.p.c4 * x + self.p.c6 * y;
        (
            self.p.c2 + self.p.c14 * e * (self.p.c5 + 2.0 * gc * gc),
            self.p.c1 + self.p.c14 * e * (self.p.c4 + 2.0 * gl * gl),
        )
    }

    /// Solve `T_c(x, y) = 0` for `y ≥ y0` (or `T_l = 0` for `x ≥ x0` when `circ` is false):
    /// Newton safeguarded by a bracket (the tension increases with its own stretch).
    fn slack(&self, x: f64, y: f64, circ: bool) -> f64 {
        let t_at = |s: f64| {
            let (xx, yy) = if circ { (x, s) } else { (s, y) };
            let (_, tc, tl) = self.fibre(xx, yy);
            let (kc, kl) = self.fibre_stiff(xx, yy);
            if circ {
                (tc, kc)
            } else {
                (tl, kl)
            }
        };
        let mut lo = if circ { y } else { x };
        let mut hi = lo.abs() + 1.0;
        while t_at(hi).0 < 0.0 {
            hi = 2.0 * hi + 1.0;
        }
        let mut s = lo;
        for _ in 0..100 {
            let (t, k) = t_at(s);
            if t < 0.0 {
                lo = s;
            } else {
                hi = s;
            }
            let mut next = s - t / k;
            if !(next > lo && next < hi) {
                next = 0.5 * (lo + hi);
            }
            if (next - s).abs() <= 1e-15 * (1.0 + s.abs()) || hi - lo <= 1e-15 * (1.0 + s.abs()) {
                return next;
            }
            s = next;
        }
        s
    }

    /// Relaxed fibre energy and tensions under the selected wrinkling rule.
    #[inline]
    pub fn fibre_relaxed(&self, lambda_c: f64, lambda_l: f64) -> (f64, f64, f64, bool) {
        let (x, y) = (lambda_l - 1.0, lambda_c - 1.0);
        let (w, tc, tl) = self.fibre(x, y);
        if self.p.wrinkling == Wrinkling::None || (tc >= 0.0 && tl >= 0.0) {
            return (w, tc, tl, false);
        }
        // KKT cases of min_{μ ≥ λ} W(μ) for a convex W: c slack, l slack, both slack.
        if tc < 0.0 {
            let ys = self.slack(x, y, true);
            let (w2, _, tl2) = self.fibre(x, ys);
            if tl2 >= 0.0 && ys >= y {
                return (w2, 0.0, tl2, true);
            }
        }
        if tl < 0.0 {
            let xs = self.slack(x, y, false);
            let (w2, tc2, _) = self.fibre(xs, y);
            if tc2 >= 0.0 && xs >= x {
                return (w2, tc2, 0.0, true);
            }
        }
        // Both slack: the unconstrained minimum (x, y) = (0, 0), which lies above λ.
        (0.0, 0.0, 0.0, true)
    }
}

impl MembraneLaw for Miftahof {
    #[inline]
    fn eval(&self, k: &Kinematics, r: &RefCorner) -> LawEval {
        let [lc, ll] = k.lambda;
        let a = k.a;
        let (w_f, tc, tl, wrinkled) = self.fibre_relaxed(lc, ll);
        let (ilc, ill) = (1.0 / lc, 1.0 / ll);
        // ∂λ_c/∂a11 = 1/(2 λ_c A11)
        let mut s = [0.5 * tc * ilc * r.inv_a11, 0.5 * tl * ill * r.inv_a22, 0.0];
        let mut w = w_f;
        if self.p.c_shear != 0.0 {
            // 1/√(a11 a22) = 1/(λ_c λ_l √(A11 A22))
            let inv = r.inv_sqrt_a11a22 * ilc * ill;
            let cos_phi = a[2] * inv;
            let g = cos_phi - r.cos_ref;
            w += 0.5 * self.p.c_shear * g * g;
            let kk = self.p.c_shear * g;
            // ∂cosφ/∂a11 = −cosφ/(2 a11), a11 = λ_c² A11
            s[0] -= kk * 0.5 * cos_phi * ilc * ilc * r.inv_a11;
            s[1] -= kk * 0.5 * cos_phi * ill * ill * r.inv_a22;
            s[2] += kk * inv;
        }
        LawEval { w, s, wrinkled }
    }

    fn fibre_tensions(&self, lambda_c: f64, lambda_l: f64) -> (f64, f64) {
        let (_, tc, tl, _) = self.fibre_relaxed(lambda_c, lambda_l);
        (tc, tl)
    }
}

/// Incompressible neo-Hookean membrane: `ρ0W = (μH/2)(tr C + 1/det C − 3)` with the 2D right
/// Cauchy–Green tensor `C = A⁻¹a`: `tr C = A^{αβ} a_αβ`, `det C = a/A`. Used for the
/// closed-end tube benchmark (docs/paper-notes.md §6).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NeoHookean {
    /// μH: shear modulus × thickness (mN/cm).
    pub mu_h: f64,
}

impl MembraneLaw for NeoHookean {
    #[inline]
    fn eval(&self, k: &Kinematics, r: &RefCorner) -> LawEval {
        let a = k.a;
        let big_a = r.sqrt_a * r.sqrt_a;
        let det_a = a[0] * a[1] - a[2] * a[2];
        let tr = (r.a22 * a[0] + r.a11 * a[1] - 2.0 * r.a12 * a[2]) / big_a;
        let inv_det = big_a / det_a;
        let h = 0.5 * self.mu_h;
        let w = h * (tr + inv_det - 3.0);
        // ∂(1/detC)/∂a_αβ = −A/a² ∂a/∂a_αβ, with ∂a/∂[a11,a22,a12] = [a22, a11, −2a12].
        let k = -inv_det / det_a;
        let s = [
            h * (r.a22 / big_a + k * a[1]),
            h * (r.a11 / big_a + k * a[0]),
            h * (-2.0 * r.a12 / big_a + k * (-2.0 * a[2])),
        ];
        LawEval {
            w,
            s,
            wrinkled: false,
        }
    }

    fn fibre_tensions(&self, lambda_c: f64, lambda_l: f64) -> (f64, f64) {
        let j2 = (lambda_c * lambda_l).powi(2);
        (
            self.mu_h * (lambda_c - 1.0 / (lambda_c * j2)),
            self.mu_h * (lambda_l - 1.0 / (lambda_l * j2)),
        )
    }
}

/// The material law selected by a scenario (static dispatch in the hot loop).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Law {
    /// Paper eq 6 (+ shear), see [`Miftahof`].
    Miftahof(Miftahof),
    /// Neo-Hookean reference law.
    NeoHookean(NeoHookean),
}

impl MembraneLaw for Law {
    #[inline(always)]
    fn eval(&self, k: &Kinematics, r: &RefCorner) -> LawEval {
        match self {
            Law::Miftahof(m) => m.eval(k, r),
            Law::NeoHookean(m) => m.eval(k, r),
        }
    }
    fn fibre_tensions(&self, lambda_c: f64, lambda_l: f64) -> (f64, f64) {
        match self {
            Law::Miftahof(m) => m.fibre_tensions(lambda_c, lambda_l),
            Law::NeoHookean(m) => m.fibre_tensions(lambda_c, lambda_l),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper(wr: Wrinkling) -> Miftahof {
        Miftahof::default().with_wrinkling(wr)
    }

    fn fd_check(law: &dyn MembraneLaw, r: &RefCorner, a: [f64; 3]) -> f64 {
        let e = law.eval(&Kinematics::new(a, r), r);
        let mut worst: f64 = 0.0;
        for d in 0..3 {
            let h = 1e-6 * a[d].abs().max(1e-3);
            let mut ap = a;
            ap[d] += h;
            let mut am = a;
            am[d] -= h;
            let fd = (law.eval(&Kinematics::new(ap, r), r).w
                - law.eval(&Kinematics::new(am, r), r).w)
                / (2.0 * h);
            worst = worst.max((fd - e.s[d]).abs() / (1.0 + e.s[d].abs()));
        }
        worst
    }

    #[test]
    fn stresses_are_exact_energy_gradients() {
        let r = RefCorner::from_edges([0.3, 0.05, 0.0], [0.02, 0.0, 0.5]);
        let laws: Vec<Box<dyn MembraneLaw>> = vec![
            Box::new(paper(Wrinkling::None)),
            Box::new(paper(Wrinkling::TensionField)),
            Box::new(NeoHookean { mu_h: 7.0 }),
        ];
        for law in &laws {
            for &(sc, sl, sh) in &[
                (1.2, 1.3, 0.01),
                (1.05, 0.9, -0.02),
                (0.8, 1.4, 0.03),
                (0.9, 0.85, 0.0),
            ] {
                let c = [0.3 * sc, 0.05 * sc, 0.0];
                let l = [0.02 * sl + sh, sh, 0.5 * sl];
                let a = [
                    crate::vec3::dot(c, c),
                    crate::vec3::dot(l, l),
                    crate::vec3::dot(c, l),
                ];
                let err = fd_check(law.as_ref(), &r, a);
                assert!(
                    err < 1e-6,
                    "relative FD error {err:e} at stretches ({sc}, {sl})"
                );
            }
        }
    }

    #[test]
    fn paper_law_reproduces_the_calibration_point() {
        // docs/paper-notes.md §4: λ_l = 1.35, λ_c = 1.24 give T_c ≈ 34.7 mN/cm (the paper's max T_c).
        let (tc, tl) = paper(Wrinkling::None).fibre_tensions(1.24, 1.35);
        assert!((tc - 34.69).abs() < 0.05, "T_c = {tc}");
        assert!(tl > 0.0);
    }

    #[test]
    fn tension_field_never_compresses_and_is_continuous() {
        let m = paper(Wrinkling::TensionField);
        for ic in 0..40 {
            for il in 0..40 {
                let lc = 0.6 + 0.02 * ic as f64;
                let ll = 0.6 + 0.02 * il as f64;
                let (_, tc, tl, wr) = m.fibre_relaxed(lc, ll);
                assert!(
                    tc >= 0.0 && tl >= 0.0,
                    "compression at ({lc}, {ll}): {tc}, {tl}"
                );
                let (_, tc0, tl0, _) = paper(Wrinkling::None).fibre_relaxed(lc, ll);
                if tc0 >= 0.0 && tl0 >= 0.0 {
                    assert!(!wr && tc == tc0 && tl == tl0);
                }
                // Continuity across the wrinkling boundary.
                let (_, tc2, tl2, _) = m.fibre_relaxed(lc + 1e-7, ll + 1e-7);
                assert!((tc2 - tc).abs() < 1e-4 && (tl2 - tl).abs() < 1e-4);
            }
        }
    }

    #[test]
    fn neo_hookean_fibre_tensions_match_metric_form() {
        let m = NeoHookean { mu_h: 3.0 };
        let r = RefCorner::from_edges([0.2, 0.0, 0.0], [0.0, 0.0, 0.3]);
        let (lc, ll) = (1.3, 1.1);
        let a = [(0.2 * lc) * (0.2 * lc), (0.3 * ll) * (0.3 * ll), 0.0];
        let e = m.eval(&Kinematics::new(a, &r), &r);
        let (tc, tl) = m.fibre_tensions(lc, ll);
        assert!((2.0 * lc * r.a11 * e.s[0] - tc).abs() < 1e-12);
        assert!((2.0 * ll * r.a22 * e.s[1] - tl).abs() < 1e-12);
    }
}
