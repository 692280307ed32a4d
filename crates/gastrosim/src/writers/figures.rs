//! The figures of a coupled run in `figures/`: the paper's Fig. 1 and Fig. 2 analogues (3D
//! views of the stomach and open-surface envelopes) and the animation of the coupled phase.

use crate::geometry::ReferenceSurface;
use crate::model::{Field, Model};
use crate::output::OutputError;
use crate::plot::{write_animation_gif, write_map_png, write_view3d_png, AnimPanel, View3dSpec};
use crate::simulation::{Callback, Clock, Control, Done, End, Next};
use crate::units;
use crate::vec3::V3;
use std::path::{Path, PathBuf};
use std::sync::Arc;

fn err(path: &Path) -> impl FnOnce(crate::plot::PlotError) -> OutputError {
    let path = path.to_path_buf();
    move |source| OutputError::Plot { path, source }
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
    f: &Field,
    range: Option<(f64, f64)>,
) -> Result<(), OutputError> {
    let g = surf.grid;
    std::fs::create_dir_all(dir).map_err(|e| OutputError::io(dir, e))?;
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
    .map_err(err(&p3))?;
    let pm = dir.join(format!("{stem}_map.png"));
    write_map_png(
        &pm,
        &super::maps::envelope_spec(surf, title, f, range, None, &[]),
    )
    .map_err(err(&pm))
}

/// Snapshots of fields for the animation: at the start and on its schedule; the GIF is
/// written at the end (also after a failure: it shows how the run got there).
pub struct AnimationWriter {
    path: PathBuf,
    title: String,
    surface: Arc<ReferenceSurface>,
    /// Times (s).
    t: Vec<f64>,
    /// `(caption, field name, frames)`.
    fields: Vec<(String, &'static str, Vec<Vec<f64>>)>,
}

impl AnimationWriter {
    /// Record these fields `(name, caption)` for the GIF `path`.
    pub fn new(
        path: &Path,
        title: &str,
        surface: Arc<ReferenceSurface>,
        fields: &[(&'static str, &str)],
    ) -> Self {
        Self {
            path: path.to_path_buf(),
            title: title.to_string(),
            surface,
            t: Vec::new(),
            fields: fields
                .iter()
                .map(|(n, c)| (c.to_string(), *n, Vec::new()))
                .collect(),
        }
    }

    /// Add a frame from the named fields.
    fn push(&mut self, t_s: f64, fields: &[Field]) {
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
    fn write(&self) -> Result<(), OutputError> {
        let (path, title, surf) = (&self.path, &self.title, &*self.surface);
        if self.t.is_empty() {
            return Ok(());
        }
        if let Some(d) = path.parent() {
            std::fs::create_dir_all(d).map_err(|e| OutputError::io(d, e))?;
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
            &format!(
                "around: 0° ({}) → 360°; along: {} (top) → {}",
                surf.words.angle_origin, surf.words.ends[0], surf.words.ends[1]
            ),
        )
        .map_err(err(path))
    }
}

impl<M: Model> Callback<M> for AnimationWriter {
    fn call(&mut self, model: &mut M, clock: &Clock, _at: f64) -> Next {
        self.push(units::to_seconds(clock.t), &model.fields());
        Ok(Control::Continue)
    }
    fn finalize(&mut self, _model: &mut M, _clock: &Clock, _end: &End) -> Done {
        Ok(self.write()?)
    }
    fn save_state(&self, prefix: &str, out: &mut crate::state::State) {
        out.put_f64(&format!("{prefix}.animation_t"), &self.t);
        for (_, name, frames) in &self.fields {
            let lens: Vec<u64> = frames.iter().map(|f| f.len() as u64).collect();
            out.put_u64(&format!("{prefix}.animation.{name}.lengths"), &lens);
            let v: Vec<f64> = frames.iter().flatten().copied().collect();
            out.put_f64(&format!("{prefix}.animation.{name}"), &v);
        }
    }
    fn restore_state(
        &mut self,
        prefix: &str,
        s: &crate::state::State,
    ) -> Result<(), crate::state::StateError> {
        self.t = s.f64s(&format!("{prefix}.animation_t"))?.to_vec();
        for (_, name, frames) in &mut self.fields {
            let key = format!("{prefix}.animation.{name}.lengths");
            let lens = s.u64s_exact(&key, self.t.len())?;
            let total = lens.iter().try_fold(0u64, |a, &n| a.checked_add(n)).ok_or(
                crate::state::StateError::Code {
                    name: key.clone(),
                    code: u64::MAX,
                },
            )?;
            let v = s.f64s_exact(&format!("{prefix}.animation.{name}"), total as usize)?;
            frames.clear();
            let mut at = 0;
            for &n in lens {
                frames.push(v[at..at + n as usize].to_vec());
                at += n as usize;
            }
        }
        Ok(())
    }
}
