//! VTK frames of the model's fields on its positions, collected in `fields.pvd`.

use crate::geometry::ReferenceSurface;
use crate::model::{FrameArray, Model};
use crate::output::vtk::{self, NamedArray, PointArray, PvdCollection};
use crate::output::OutputError;
use crate::simulation::{Callback, Clock, Control, Done, End, Next};
use crate::state::{State, StateError};
use crate::units;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Writes `fields/frame_NNNN.vts` at the start, on its schedule and at the end (when the
/// last frame is not already at the final time), and keeps `fields.pvd` listing them.
pub struct FrameWriter {
    dir: PathBuf,
    surface: Arc<ReferenceSurface>,
    pvd: PvdCollection,
    count: usize,
}

impl FrameWriter {
    /// Frames into `out` for a model on `surface`.
    pub fn new(out: &Path, surface: Arc<ReferenceSurface>) -> Self {
        Self {
            dir: out.to_path_buf(),
            surface,
            pvd: PvdCollection::new(out.join("fields.pvd")),
            count: 0,
        }
    }

    /// Frames written so far.
    pub fn count(&self) -> usize {
        self.count
    }

    /// Write a frame of `model` at `t_ms` (ms) now, and list it in `fields.pvd`.
    pub fn write_frame<M: Model>(&mut self, model: &M, t_ms: f64) -> Result<(), OutputError> {
        let t_s = units::to_seconds(t_ms);
        let name = format!("frame_{:04}.vts", self.count);
        let path = self.dir.join("fields").join(&name);
        let region: Vec<i32> = self.surface.region.iter().map(|&r| r as i32).collect();
        let owned = model.frame_arrays();
        let arrays: Vec<NamedArray> = owned
            .iter()
            .map(|a| match a {
                FrameArray::Scalar(n, v) => NamedArray {
                    name: n,
                    data: PointArray::Scalar(v),
                },
                FrameArray::Int(n, v) => NamedArray {
                    name: n,
                    data: PointArray::Int(v),
                },
                FrameArray::Vector(n, v) => NamedArray {
                    name: n,
                    data: PointArray::Vector(v),
                },
                FrameArray::Region => NamedArray {
                    name: "region",
                    data: PointArray::Int(&region),
                },
            })
            .collect();
        let g = self.surface.grid;
        let vtk_err = |p: &Path| {
            let p = p.to_path_buf();
            move |source| OutputError::Vtk { path: p, source }
        };
        std::fs::create_dir_all(self.dir.join("fields"))
            .map_err(|e| OutputError::io(&self.dir.join("fields"), e))?;
        vtk::write_vts_at(&path, Some(t_s), g.n1, g.n2, model.positions(), &arrays)
            .map_err(vtk_err(&path))?;
        self.pvd
            .push(t_s, &format!("fields/{name}"))
            .map_err(vtk_err(self.pvd.path()))?;
        self.count += 1;
        Ok(())
    }
}

impl<M: Model> Callback<M> for FrameWriter {
    fn call(&mut self, model: &mut M, clock: &Clock, _at: f64) -> Next {
        self.write_frame(model, clock.t)?;
        Ok(Control::Continue)
    }
    fn finalize(&mut self, model: &mut M, clock: &Clock, end: &End) -> Done {
        let t_s = units::to_seconds(clock.t);
        if end.sound() && self.pvd.entries().last().map(|e| e.0) != Some(t_s) {
            self.write_frame(model, clock.t)?;
        }
        Ok(())
    }
    fn save_state(&self, prefix: &str, out: &mut State) {
        let e = self.pvd.entries();
        out.put_f64(
            &format!("{prefix}.frame_times"),
            &e.iter().map(|e| e.0).collect::<Vec<_>>(),
        );
        let names: Vec<&str> = e.iter().map(|e| e.1.as_str()).collect();
        out.put_text(&format!("{prefix}.frame_files"), &names.join("\n"));
    }
    fn restore_state(&mut self, prefix: &str, s: &State) -> Result<(), StateError> {
        let t = s.f64s(&format!("{prefix}.frame_times"))?;
        let files = s.text(&format!("{prefix}.frame_files"))?;
        let files: Vec<&str> = if t.is_empty() {
            Vec::new()
        } else {
            files.split('\n').collect()
        };
        if files.len() != t.len() {
            return Err(StateError::Length {
                name: format!("{prefix}.frame_files"),
                expected: t.len(),
                got: files.len(),
            });
        }
        self.count = t.len();
        self.pvd.set_entries(
            t.iter()
                .zip(files)
                .map(|(&t, f)| (t, f.to_string()))
                .collect(),
        );
        Ok(())
    }
}
