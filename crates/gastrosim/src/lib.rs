//! # gastrosim
//!
//! Electromechanics of the human stomach modelled as a thin soft biological shell, after
//! R. N. Miftahof, *Stress-strain analysis in the stomach* (the "paper"). This crate is the
//! library: geometry, surface measures, membrane mechanics, scenario files, the simulation
//! driver and the output writers. The `gastrosim` binary (crate `gastrosim-cli`) is a thin
//! shell on top.
//!
//! Data path: [`scenario::Scenario`] (validated TOML) → [`geometry::ReferenceSurface`] on a
//! [`grid::Grid`] → [`mechanics::Membrane`] (operators) → [`simulation`] (clock, stepper,
//! stop rules, watchdog) → [`output`] (summary, VTK, maps).
//!
//! Internal units (see `docs/model.md`): length cm, time ms, force mN, mass 1e-4 g
//! (= mN·ms²/cm), tension mN/cm, pressure mN/cm² (= 10 Pa). Conversions live in [`units`].

pub mod coupling;
pub mod electro;
pub mod geometry;
pub mod grid;
pub mod mechanics;
pub mod output;
pub mod run;
pub mod scenario;
pub mod simulation;
pub mod surface;
pub mod units;
pub mod vec3;
pub mod verify;
