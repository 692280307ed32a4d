//! Electrical activity of the two smooth-muscle layers (paper eqs 8–14) and of the ICC
//! network that paces the slow waves: cell kinetics, the coupling between the layers,
//! surface propagation, the nonlocal bidomain term, pacemakers.

pub mod aliev2000;
pub mod cable;
pub mod cell;
pub mod coupling;
pub mod diffusion;
pub mod extracellular;
pub mod hh1952;
pub mod implicit;
pub mod lut;
pub mod model;
pub mod multigrid;
pub mod nagumo;
pub mod nonlocal;
pub mod ring_solver;
pub mod single_cell;
pub mod smooth_muscle;
pub mod tissue;

pub use cell::{CellError, CellModel};
pub use implicit::Preconditioner;
pub use model::Cell;
pub use tissue::{
    ElectroError, Layer, LayerKind, Pacemaker, Propagation, PropagationScheme, Splitting, Tissue,
};
