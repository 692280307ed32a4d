//! Writers: they only read state. VTK XML frames and collections, PNG maps, the run summary.

// pub mod maps; (arriving)
pub mod vtk;
