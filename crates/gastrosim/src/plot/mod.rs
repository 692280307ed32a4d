//! Figures (behind the default-on `plots` feature): open-surface envelope maps of nodal
//! fields, 3D views of the surface, stacked time traces and animations, drawn with
//! `plotters` in the embedded DejaVu Sans font (no system fonts or libraries).
//!
//! | file | concept |
//! |---|---|
//! | [`font`] | the embedded font, its metrics (from `ab_glyph`) and glyph-by-glyph text |
//! | [`colour`] | the viridis colour map, the trace palette, hatching |
//! | [`ticks`] | tick positions, number formats, colour ranges |
//! | [`draw`] | lines, frames, blits, the title and the colour bar |
//! | [`map`] | the envelope map of a field ([`map::write_map_png`]) |
//! | [`view3d`] | the software-rasterised 3D view ([`view3d::write_view3d_png`]) |
//! | [`traces`] | stacked time traces ([`traces::write_traces_png`]) |
//! | [`animation`] | an animated GIF of envelope maps ([`animation::write_animation_gif`]) |
//!
//! Every file is written through [`crate::output::atomic`]: drawn into a temporary file and
//! renamed into place.

pub mod animation;
pub mod colour;
pub mod draw;
pub mod font;
pub mod map;
pub mod ticks;
pub mod traces;
pub mod view3d;

pub use animation::{write_animation_gif, AnimPanel};
pub use colour::colormap;
pub use map::{write_map_png, MapSpec, Marker};
pub use traces::{write_traces_png, PanelSpec, Series};
pub use view3d::{write_view3d_png, View3dSpec};

use std::path::Path;

/// Error of the figure writers.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The input data are inconsistent (lengths, sizes, non-monotone coordinates, bad colour
    /// range, bad output path); the message names the problem.
    #[error("invalid plot input: {}", one_line(.0))]
    Input(String),
    /// Rendering or encoding the image failed (font, drawing, PNG or GIF encoding).
    #[error("plot drawing failed: {}", one_line(.0))]
    Draw(String),
    /// Writing the file failed.
    #[error("plot output: {0}")]
    Io(#[from] std::io::Error),
}

/// Collapse line breaks so that `Display` stays on one line.
fn one_line(s: &str) -> String {
    s.split(['\n', '\r'])
        .filter(|p| !p.is_empty())
        .collect::<Vec<_>>()
        .join(" ")
}

/// Convert any plotters error into [`PlotError::Draw`].
pub(crate) fn de<E: std::fmt::Display>(e: E) -> PlotError {
    PlotError::Draw(e.to_string())
}

/// Draw a figure with `draw(temporary path)` and commit it atomically to `path`.
pub(crate) fn write_atomically(
    path: &Path,
    draw: impl FnOnce(&Path) -> Result<(), PlotError>,
) -> Result<(), PlotError> {
    crate::output::atomic::write_via(path, draw, PlotError::Io)
}

#[cfg(test)]
pub(crate) mod test_util {
    use std::path::PathBuf;

    pub(crate) fn out_dir() -> PathBuf {
        let d = std::env::temp_dir().join(format!("gastrosim_maps_test_{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    /// Width and height from a PNG file's signature + IHDR chunk.
    pub(crate) fn png_size(bytes: &[u8]) -> (u32, u32) {
        assert!(bytes.len() > 33, "file too short for a PNG");
        assert_eq!(
            &bytes[0..8],
            &[0x89, b'P', b'N', b'G', 0x0D, 0x0A, 0x1A, 0x0A],
            "PNG signature"
        );
        assert_eq!(&bytes[12..16], b"IHDR", "first chunk must be IHDR");
        let w = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
        let h = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
        (w, h)
    }
}
