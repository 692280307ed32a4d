//! The figures of a coupled run in `figures/`: the paper's Fig. 1 and Fig. 2 analogues (3D
//! views of the stomach and open-surface envelopes), probe traces and an animation.

use super::maps::{
    write_animation_gif, write_map_png, write_traces_png, write_view3d_png, AnimPanel, PanelSpec,
    Series, View3dSpec,
};
use super::summary::NamedField;
use super::OutputError;
use crate::geometry::ReferenceSurface;
use crate::vec3::V3;
use std::path::Path;

fn err(path: &Path, e: impl std::fmt::Display) -> OutputError {
    OutputError {
        path: path.to_path_buf(),
        msg: e.to_string(),
    }
}

/// The two viewing directions (eye → object) and captions: from the anterior side and from
/// the posterior side. The anterior side is where the nodes at θ = 90° lie (the regions
/// `*-anterior` span 0 < θ < 180°).
pub fn views(surf: &ReferenceSurface, x: &[V3]) -> [(V3, &'static str); 2] {
    let g = surf.grid;
    let j = g.n2 / 2;
    let mut c = [0.0; 3];
    for i in 0..g.n1 {
        crate::vec3::add_to(&mut c, x[g.idx(i, j)]);
    }
    let c = crate::vec3::scale(1.0 / g.n1 as f64, c);
    let a = crate::vec3::sub(x[g.idx(g.n1 / 4, j)], c);
    let n = crate::vec3::norm(a).max(1e-300);
    let a = crate::vec3::scale(1.0 / n, a);
    [
        (crate::vec3::scale(-1.0, a), "anterior view"),
        (a, "posterior view"),
    ]
}

/// Write `<stem>_3d.png` (anterior and posterior views on positions `x`) and `<stem>_map.png`
/// (the open surface envelope with regions) of one field.
pub fn field_figures(
    dir: &Path,
    stem: &str,
    title: &str,
    surf: &ReferenceSurface,
    x: &[V3],
    f: &NamedField,
    range: Option<(f64, f64)>,
) -> Result<(), OutputError> {
    let g = surf.grid;
    std::fs::create_dir_all(dir).map_err(|e| err(dir, e))?;
    let v = views(surf, x);
    let p3 = dir.join(format!("{stem}_3d.png"));
    write_view3d_png(
        &p3,
        &View3dSpec {
            title,
            unit: f.unit,
            n1: g.n1,
            n2: g.n2,
            x,
            values: &f.values,
            range,
            views: &[(v[0].0, v[0].1), (v[1].0, v[1].1)],
        },
    )
    .map_err(|e| err(&p3, e))?;
    let pm = dir.join(format!("{stem}_map.png"));
    write_map_png(&pm, &super::envelope_spec(surf, title, f, range, None)).map_err(|e| err(&pm, e))
}

/// Probe traces over time: one panel per quantity, one line per probe.
pub struct Traces {
    /// Times (s).
    pub t: Vec<f64>,
    /// Probe names.
    pub probes: Vec<String>,
    /// Quantities: `(panel label, per probe: values)`.
    pub quantities: Vec<(String, Vec<Vec<f64>>)>,
}

impl Traces {
    /// Empty traces for these probes and quantity labels.
    pub fn new(probes: Vec<String>, labels: &[&str]) -> Self {
        let n = probes.len();
        Self {
            t: Vec::new(),
            probes,
            quantities: labels
                .iter()
                .map(|l| (l.to_string(), vec![Vec::new(); n]))
                .collect(),
        }
    }

    /// Write `probes.png`.
    pub fn write(&self, path: &Path, title: &str) -> Result<(), OutputError> {
        if self.probes.is_empty() || self.t.len() < 2 {
            return Ok(());
        }
        if let Some(d) = path.parent() {
            std::fs::create_dir_all(d).map_err(|e| err(d, e))?;
        }
        let panels: Vec<PanelSpec> = self
            .quantities
            .iter()
            .map(|(label, per)| PanelSpec {
                y_label: label,
                series: per
                    .iter()
                    .zip(&self.probes)
                    .map(|(y, name)| Series {
                        label: name,
                        t: &self.t,
                        y,
                    })
                    .collect(),
            })
            .collect();
        write_traces_png(path, title, "t (s)", &panels).map_err(|e| err(path, e))
    }
}

/// Snapshots of fields for the animation.
pub struct Animation {
    /// Times (s).
    pub t: Vec<f64>,
    /// `(caption, field name, frames)`.
    pub fields: Vec<(String, &'static str, Vec<Vec<f64>>)>,
}

impl Animation {
    /// Record these fields (by name) with these captions.
    pub fn new(fields: &[(&'static str, &str)]) -> Self {
        Self {
            t: Vec::new(),
            fields: fields
                .iter()
                .map(|(n, c)| (c.to_string(), *n, Vec::new()))
                .collect(),
        }
    }

    /// Add a frame from the named fields.
    pub fn push(&mut self, t_s: f64, fields: &[NamedField]) {
        self.t.push(t_s);
        for (_, name, frames) in &mut self.fields {
            let v = fields
                .iter()
                .find(|f| f.name == *name)
                .map(|f| f.values.clone())
                .unwrap_or_default();
            frames.push(v);
        }
    }

    /// Write the GIF (fixed colour range per field: its min..max over all frames).
    pub fn write(
        &self,
        path: &Path,
        title: &str,
        surf: &ReferenceSurface,
    ) -> Result<(), OutputError> {
        if self.t.is_empty() {
            return Ok(());
        }
        if let Some(d) = path.parent() {
            std::fs::create_dir_all(d).map_err(|e| err(d, e))?;
        }
        let g = surf.grid;
        let panels: Vec<AnimPanel> = self
            .fields
            .iter()
            .map(|(caption, _, frames)| {
                let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
                for v in frames.iter().flatten().filter(|v| v.is_finite()) {
                    lo = lo.min(*v);
                    hi = hi.max(*v);
                }
                if lo.is_nan() || hi.is_nan() || lo >= hi {
                    let m = if lo.is_finite() { lo } else { 0.0 };
                    lo = m - 0.5;
                    hi = m + 0.5;
                }
                AnimPanel {
                    caption: caption.clone(),
                    range: (lo, hi),
                    frames,
                }
            })
            .collect();
        write_animation_gif(
            path,
            title,
            g.n1,
            g.n2,
            &surf.s1_deg,
            &surf.s2_cm,
            &self.t,
            &panels,
            150,
        )
        .map_err(|e| err(path, e))
    }
}
