//! The internal unit system and the conversions at the boundary.
//!
//! Internally: length **cm**, time **ms**, force **mN**, so that
//! - tension (membrane force per length): mN/cm (the paper's unit),
//! - pressure: mN/cm² = 10 Pa = 0.01 kPa,
//! - mass: mN·ms²/cm = 1e-4 g,
//! - areal density: 1e-4 g/cm²,
//! - viscosity k of eq 1: mN·ms/cm.
//!
//! Scenario files carry the unit in the key name (`p_kPa`, `t_end_s`, `radius_cm`, …); each
//! conversion below is the only place that knows the factor.

/// kPa → mN/cm² (1 kPa = 1000 N/m² = 100 mN/cm²).
pub const KPA: f64 = 100.0;
/// s → ms.
pub const SECOND: f64 = 1000.0;
/// mm → cm.
pub const MM: f64 = 0.1;
/// g/cm² → internal areal density (1e-4 g)/cm².
pub const G_PER_CM2: f64 = 1.0e4;
/// mN·s/cm → mN·ms/cm.
pub const MN_S_PER_CM: f64 = 1000.0;
/// cm³ → mL.
pub const ML: f64 = 1.0;

/// Internal pressure → kPa.
#[inline]
pub fn to_kpa(p: f64) -> f64 {
    p / KPA
}
/// Internal time → s.
#[inline]
pub fn to_seconds(t: f64) -> f64 {
    t / SECOND
}
