//! File formats and the summary: they only read state. The atomic writer every file goes
//! through, VTK XML frames and collections, per-region tables, `summary.json`. The writers
//! that put them on the time loop's schedules are in [`crate::writers`]; the figures are
//! drawn by [`crate::plot`].

pub mod atomic;
pub mod checkpoint;
pub mod electrograms;
pub mod guard;
pub mod slow_waves;
pub mod summary;
pub mod tables;
pub mod vtk;

use std::path::{Path, PathBuf};

/// An output file could not be written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// A file system operation failed.
    #[error("cannot write {}: {source}", .path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// A VTK file could not be written.
    #[error("cannot write {}: {source}", .path.display())]
    Vtk {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: vtk::VtkError,
    },
    /// A figure could not be drawn or written.
    #[cfg(feature = "plots")]
    #[error("cannot write {}: {source}", .path.display())]
    Plot {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: crate::plot::PlotError,
    },
}

impl OutputError {
    /// An I/O error on `path`.
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        Self::Io {
            path: path.to_path_buf(),
            source,
        }
    }
    /// The file the error is about.
    pub fn path(&self) -> &Path {
        match self {
            Self::Io { path, .. } | Self::Vtk { path, .. } => path,
            #[cfg(feature = "plots")]
            Self::Plot { path, .. } => path,
        }
    }
}

/// Write `bytes` to `path` atomically ([`atomic`]), creating parent folders.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    atomic::write_bytes(path, bytes).map_err(|e| OutputError::io(path, e))
}

/// Write `summary.json` (or another small status file): atomically, and when that fails (a
/// full disk has no room for the temporary copy) in place over the previous one, whose
/// space the truncation frees. A reader may then see a truncated file only if the process
/// dies during that one write.
pub fn write_status(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    match write_atomic(path, bytes) {
        Ok(()) => Ok(()),
        Err(e) => match std::fs::write(path, bytes) {
            Ok(()) => Ok(()),
            Err(_) => Err(e),
        },
    }
}

/// Check that `out` can be created and written, before any work.
pub fn prepare_output_dir(out: &Path) -> Result<(), OutputError> {
    std::fs::create_dir_all(out).map_err(|e| OutputError::io(out, e))?;
    let probe = out.join(".gastrosim-write-test");
    std::fs::write(&probe, b"ok").map_err(|e| OutputError::io(out, e))?;
    let _ = std::fs::remove_file(probe);
    Ok(())
}
