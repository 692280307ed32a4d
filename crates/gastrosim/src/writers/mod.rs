//! The output writers of the time loop: callbacks that read the model on a schedule and
//! write files (through [`crate::output`] and [`crate::plot`]).
//!
//! | writer | files | schedule |
//! |---|---|---|
//! | [`FrameWriter`] | `fields.pvd`, `fields/frame_*.vts` | start, every `output.every_s`, end |
//! | [`ProbeWriter`] | `probes.csv` (and `figures/probes.png`) | start, every `output.probe_every_ms` |
//! | [`ProbeRecorder`] | the same samples in memory (a [`crate::run::Live`] run) | start, every `output.probe_every_ms` |
//! | [`RegionsWriter`] | `regions_time.csv` | start, every `output.every_s`, end |
//! | [`EnvelopeRecorder`] | the envelope of `regions_over_run.csv` and `summary.json` | start, every `output.peaks_every_ms`, end |
//! | [`MapsWriter`] | `maps/t_<time>s/*.png`, `maps/*.png` (and the Fig. 2 analogues) | at `output.maps_at_s`, end |
//! | [`AnimationWriter`] | `figures/animation.gif` | start, every `output.animation_every_s` |
//! | [`ElectrodeWriter`] | `electrograms/<array>.csv` (and `.png`), `summary.json → electro.electrodes` | start, every `electrodes[].every_ms` |
//!
//! The final outputs (last frame, final maps) are written only when the run did not fail.

mod electrodes;
mod frames;
mod maps;
mod probes;
mod regions;

#[cfg(feature = "plots")]
mod figures;

pub use electrodes::ElectrodeWriter;
pub use frames::FrameWriter;
pub use maps::{at_time, write_maps, MapsWriter, Marker};
pub use probes::{ProbeRecorder, ProbeTable, ProbeWriter, TracesFigure};
pub use regions::{EnvelopeRecorder, RegionsWriter};

#[cfg(feature = "plots")]
pub use figures::{field_figures, AnimationWriter};
