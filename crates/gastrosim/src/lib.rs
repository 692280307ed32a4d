//! # gastrosim
//!
//! Electromechanics of the human stomach modelled as a thin soft biological shell, after
//! R. N. Miftahof, *Stress-strain analysis in the stomach* (the "paper"). This crate is the
//! library; the `gastrosim` binary (crate `gastrosim-cli`) is a thin shell on top.
//!
//! The data path, one way:
//!
//! ```text
//! scenario (TOML) ─► validated Scenario ─► ReferenceSurface on a tube Grid (regions)
//!                                              │ scenario::build (units converted here)
//!                                              ▼
//!      physics: mechanics (Membrane, MembraneStepper) · electro (cells, Tissue) · params, state
//!                                              │
//!                                              ▼
//!      model: MechanicsModel · FrozenElectro · Electromechanics · SingleCell  (the Model contract)
//!                                              │
//!                                              ▼
//!      simulation: the one time loop (stop rules, schedules, callbacks, non-finite check)
//!                                              │
//!                                              ▼
//!      writers (frames, probes, regions, maps, figures) → output (atomic files, VTK, tables,
//!      summary) and plot (PNG/GIF, feature `plots`);  run: scenario → phases → outcome
//! ```
//!
//! Physics modules import no I/O and no scenario key; errors of each layer are their own
//! `thiserror` enums carrying numbers and node indices, and [`run`] words them with the
//! scenario's keys.
//!
//! Internal units (see `docs/model.md`): length cm, time ms, force mN, mass 1e-4 g
//! (= mN·ms²/cm), tension mN/cm, pressure mN/cm² (= 10 Pa). Conversions live in [`units`].

pub mod bench;
pub mod converge;
pub mod electro;
pub mod geometry;
pub mod grid;
pub mod krylov;
pub mod mechanics;
pub mod meshfile;
pub mod model;
pub mod output;
pub mod params;
#[cfg(feature = "plots")]
pub mod plot;
pub mod rng;
pub mod run;
pub mod scenario;
pub mod simulation;
pub mod state;
pub mod surface;
pub mod sweep;
pub mod transfer;
pub mod units;
pub mod vec3;
pub mod verify;
pub mod writers;
