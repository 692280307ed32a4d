//! Solution verification: the observed order of convergence and the grid convergence index
//! ([`gci`]) of outputs refined in space or in time.

pub mod gci;
