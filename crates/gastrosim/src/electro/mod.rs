//! Electrical activity of the two smooth-muscle layers (paper eqs 8–14): cell kinetics,
//! surface propagation, the nonlocal bidomain term, pacemakers.

pub mod cell;
pub mod diffusion;
pub mod nagumo;
pub mod single_cell;
pub mod tissue;
