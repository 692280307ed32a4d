//! Per-region statistics over time: `regions_time.csv` at every output time, and their
//! envelope over the run (for `regions_over_run.csv` and `summary.json`).

use crate::geometry::ReferenceSurface;
use crate::model::Model;
use crate::output::tables::{Envelope, FieldTables};
use crate::output::write_atomic;
use crate::simulation::{Callback, Clock, Control, Done, End, Next};
use crate::state::{opt_to_f64, State, StateError};
use crate::units;
use std::path::{Path, PathBuf};

/// Appends the per-region statistics of every field to `regions_time.csv` (rewritten each
/// time) at the start, on its schedule and at the end (unless the last row is already at the
/// final time), and merges them into an [`Envelope`].
pub struct RegionsWriter<'a> {
    path: PathBuf,
    surface: &'a ReferenceSurface,
    area: Vec<f64>,
    text: String,
    envelope: Envelope,
    last_t: Option<f64>,
}

impl<'a> RegionsWriter<'a> {
    /// Tables of the model on `surface` into `out/regions_time.csv`.
    pub fn new(out: &Path, surface: &'a ReferenceSurface) -> Self {
        Self {
            path: out.join("regions_time.csv"),
            surface,
            area: surface.nodal_areas(),
            text: "t (s),region,field,unit,min,mean,max\n".into(),
            envelope: Envelope::default(),
            last_t: None,
        }
    }

    /// The envelope over the output times so far.
    pub fn envelope(&self) -> &Envelope {
        &self.envelope
    }

    fn emit<M: Model>(&mut self, model: &M, t_ms: f64) -> Done {
        let s = self.surface;
        let tables = FieldTables::new(&model.fields(), &self.area, &s.region, &s.region_names);
        let t_s = units::to_seconds(t_ms);
        self.envelope.add(&tables);
        tables.time_rows(t_s, &mut self.text);
        self.last_t = Some(t_s);
        Ok(write_atomic(&self.path, self.text.as_bytes())?)
    }
}

impl<M: Model> Callback<M> for RegionsWriter<'_> {
    fn call(&mut self, model: &mut M, clock: &Clock, _at: f64) -> Next {
        self.emit(model, clock.t)?;
        Ok(Control::Continue)
    }
    fn finalize(&mut self, model: &mut M, clock: &Clock, end: &End) -> Done {
        if end.sound() && self.last_t != Some(units::to_seconds(clock.t)) {
            self.emit(model, clock.t)?;
        }
        Ok(())
    }
    fn save_state(&self, prefix: &str, out: &mut State) {
        out.put_text(&format!("{prefix}.table"), &self.text);
        out.put_f64(&format!("{prefix}.last_t"), &[opt_to_f64(self.last_t)]);
        self.envelope.save_state(&format!("{prefix}.envelope"), out);
    }
    fn restore_state(&mut self, prefix: &str, s: &State) -> Result<(), StateError> {
        self.text = s.text(&format!("{prefix}.table"))?.to_string();
        self.last_t = crate::state::f64_to_opt(s.f64s_exact(&format!("{prefix}.last_t"), 1)?[0]);
        self.envelope
            .restore_state(&format!("{prefix}.envelope"), s)
    }
}
