//! Writers: they only read state. VTK XML frames and collections, PNG maps, the run summary.

pub mod figures;
pub mod maps;
pub mod summary;
pub mod vtk;

use std::path::{Path, PathBuf};

/// An output file could not be written.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("cannot write {path}: {msg}")]
pub struct OutputError {
    /// The path.
    pub path: PathBuf,
    /// The cause.
    pub msg: String,
}

/// Write a file atomically (temporary file + rename), creating parent folders.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    let err = |e: std::io::Error| OutputError {
        path: path.to_path_buf(),
        msg: e.to_string(),
    };
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent).map_err(err)?;
    }
    let tmp = path.with_extension(format!(
        "{}.tmp",
        path.extension().and_then(|e| e.to_str()).unwrap_or("")
    ));
    std::fs::write(&tmp, bytes).map_err(err)?;
    std::fs::rename(&tmp, path).map_err(err)
}

/// The open-surface envelope map of field `f` on `surf`, with its regions.
pub fn envelope_spec<'a>(
    surf: &'a crate::geometry::ReferenceSurface,
    title: &'a str,
    f: &'a summary::NamedField,
    range: Option<(f64, f64)>,
    mask: Option<&'a [bool]>,
) -> maps::MapSpec<'a> {
    maps::MapSpec {
        title,
        unit: f.unit,
        n1: surf.grid.n1,
        n2: surf.grid.n2,
        values: &f.values,
        s1: &surf.s1_deg,
        s1_label: "angle from the greater curvature (deg)",
        s2: &surf.s2_cm,
        s2_label: "distance along the centreline from the start ring (cm)",
        regions: Some((&surf.region, &surf.region_names)),
        range,
        mask,
    }
}

/// Write one PNG map per field on the open surface envelope into `dir` (`<field>.png`),
/// with region boundaries and names; the force maps hatch the wrinkled nodes.
pub fn write_maps(
    dir: &Path,
    surf: &crate::geometry::ReferenceSurface,
    fields: &[summary::NamedField],
) -> Result<(), OutputError> {
    std::fs::create_dir_all(dir).map_err(|e| OutputError {
        path: dir.to_path_buf(),
        msg: e.to_string(),
    })?;
    let wrinkled: Option<Vec<bool>> = fields
        .iter()
        .find(|f| f.name == "wrinkled")
        .map(|f| f.values.iter().map(|&v| v > 0.5).collect());
    for f in fields {
        let path = dir.join(format!("{}.png", f.name));
        let mask = match (f.name, &wrinkled) {
            ("T_c" | "T_l" | "t_c" | "t_l", Some(w)) if w.iter().any(|&b| b) => Some(&w[..]),
            _ => None,
        };
        let title = format!("{} [{}]", f.title, f.name);
        let spec = envelope_spec(surf, &title, f, None, mask);
        maps::write_map_png(&path, &spec).map_err(|e| OutputError {
            path: path.clone(),
            msg: e.to_string(),
        })?;
    }
    Ok(())
}
