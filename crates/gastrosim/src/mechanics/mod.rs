//! Membrane mechanics of the shell (paper eqs 1–6 and 15, corrected as in `docs/model.md`).
//!
//! The equation of motion (eq 1) is used in its variational form (docs/paper-notes.md §1.3):
//!
//! `m_i ẍ_i = −∂E/∂x_i − ∂R/∂ẋ_i + p ∂V/∂x_i`,
//!
//! with the discrete strain energy `E = Σ_corners w_q ρ0W(a_q)` (corner quadrature, see
//! [`crate::surface`]), the Rayleigh dissipation `R = Σ w_q ½ k (λ̇_c² + λ̇_l²)` of the viscous
//! term `k ∂(λ−1)/∂t`, lumped masses `m_i = ρ0 × nodal reference area`, and the pressure `p`
//! acting on the exact gradient of the discrete enclosed volume `V`. The nominal fibre forces
//! of eq 1 are `T_α = ∂(ρ0W)/∂λ_α + k λ̇_α (+ T^a_α later)`, per unit reference length.

pub mod active;
pub mod bending;
pub mod material;
mod membrane;
pub mod pressure;
pub mod stepper;
pub mod stiffness;
pub mod viscous;

pub use active::{ActiveLaw, ForceLength};
pub use bending::Bending;
pub use material::{
    Kinematics, Law, LawEval, LawKind, MaterialParams, MembraneLaw, Miftahof, NeoHookean, Wrinkling,
};
pub use membrane::{
    eval_corner, Active, CornerState, EndCondition, ForceInfo, Membrane, NodeFields, Workspace,
};
pub use pressure::{Pressure, PressureLaw};
pub use stepper::{
    Budget, Energy, MechanicsError, MembraneStepper, Mode, NonFiniteField, Stability,
};
