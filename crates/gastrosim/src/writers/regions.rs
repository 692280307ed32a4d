//! Per-region statistics over time: `regions_time.csv` at every output time
//! ([`RegionsWriter`]), and their envelope over the run, sampled on a schedule of its own
//! (every `output.peaks_every_ms`; [`EnvelopeRecorder`], for `regions_over_run.csv` and
//! `summary.json`): a peak between two output times is a peak of the run.

use crate::geometry::ReferenceSurface;
use crate::model::Model;
use crate::output::tables::{Envelope, FieldTables};
use crate::output::write_atomic;
use crate::simulation::{Callback, Clock, Control, Done, End, Next};
use crate::state::{opt_to_f64, State, StateError};
use crate::units;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

/// Appends the per-region statistics of every field to `regions_time.csv` (rewritten each
/// time) at the start, on its schedule and at the end (unless the last row is already at the
/// final time).
pub struct RegionsWriter {
    path: PathBuf,
    surface: Arc<ReferenceSurface>,
    area: Vec<f64>,
    text: String,
    last_t: Option<f64>,
}

impl RegionsWriter {
    /// Tables of the model on `surface` into `out/regions_time.csv`.
    pub fn new(out: &Path, surface: Arc<ReferenceSurface>) -> Self {
        Self {
            path: out.join("regions_time.csv"),
            area: surface.nodal_areas(),
            surface,
            text: "t (s),region,field,unit,min,mean,max\n".into(),
            last_t: None,
        }
    }

    fn emit<M: Model>(&mut self, model: &M, t_ms: f64) -> Done {
        let s = &*self.surface;
        let tables = FieldTables::new(&model.fields(), &self.area, &s.region, &s.region_names);
        let t_s = units::to_seconds(t_ms);
        tables.time_rows(t_s, &mut self.text);
        self.last_t = Some(t_s);
        Ok(write_atomic(&self.path, self.text.as_bytes())?)
    }
}

impl<M: Model> Callback<M> for RegionsWriter {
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
    }
    fn restore_state(&mut self, prefix: &str, s: &State) -> Result<(), StateError> {
        self.text = s.text(&format!("{prefix}.table"))?.to_string();
        self.last_t = crate::state::f64_to_opt(s.f64s_exact(&format!("{prefix}.last_t"), 1)?[0]);
        Ok(())
    }
}

/// Merges the per-region statistics of every field into an [`Envelope`] at the start, on its
/// schedule and at the end: the smallest minimum and largest maximum over the sampled
/// states, and the mean of the area-weighted means.
pub struct EnvelopeRecorder {
    surface: Arc<ReferenceSurface>,
    area: Vec<f64>,
    envelope: Arc<Mutex<Envelope>>,
    last_t: Option<f64>,
}

impl EnvelopeRecorder {
    /// The envelope of the model's fields on `surface`.
    pub fn new(surface: Arc<ReferenceSurface>) -> Self {
        Self {
            area: surface.nodal_areas(),
            surface,
            envelope: Arc::default(),
            last_t: None,
        }
    }

    /// The envelope over the samples so far.
    pub fn envelope(&self) -> Envelope {
        lock(&self.envelope).clone()
    }

    /// The envelope, shared: it follows the samples while the recorder is on a loop.
    pub fn shared(&self) -> Arc<Mutex<Envelope>> {
        self.envelope.clone()
    }

    fn sample<M: Model>(&mut self, model: &M, t_ms: f64) {
        let s = &*self.surface;
        let tables = FieldTables::new(&model.fields(), &self.area, &s.region, &s.region_names);
        lock(&self.envelope).add(&tables);
        self.last_t = Some(t_ms);
    }
}

impl<M: Model> Callback<M> for EnvelopeRecorder {
    fn call(&mut self, model: &mut M, clock: &Clock, _at: f64) -> Next {
        self.sample(model, clock.t);
        Ok(Control::Continue)
    }
    fn finalize(&mut self, model: &mut M, clock: &Clock, end: &End) -> Done {
        if end.sound() && self.last_t != Some(clock.t) {
            self.sample(model, clock.t);
        }
        Ok(())
    }
    fn save_state(&self, prefix: &str, out: &mut State) {
        out.put_f64(&format!("{prefix}.last_t"), &[opt_to_f64(self.last_t)]);
        lock(&self.envelope).save_state(&format!("{prefix}.envelope"), out);
    }
    fn restore_state(&mut self, prefix: &str, s: &State) -> Result<(), StateError> {
        self.last_t = crate::state::f64_to_opt(s.f64s_exact(&format!("{prefix}.last_t"), 1)?[0]);
        lock(&self.envelope).restore_state(&format!("{prefix}.envelope"), s)
    }
}

/// The envelope, whoever held the lock last (a sample is added whole or not at all).
fn lock(e: &Mutex<Envelope>) -> std::sync::MutexGuard<'_, Envelope> {
    e.lock().unwrap_or_else(|p| p.into_inner())
}

#[cfg(test)]
mod tests {
    use crate::output::summary::Summary;
    use crate::run::Silent;
    use crate::verify::fixtures::small_coupled;

    fn run(peaks_every_ms: f64) -> (Summary, String) {
        let dir = tempfile::tempdir().unwrap();
        let scn = small_coupled(&[
            "time.t_end_s=0.2",
            "output.every_s=0.05",
            "output.probe_every_ms=1",
            &format!("output.peaks_every_ms={peaks_every_ms}"),
            r#"probe=[{name = "mid", at_deg_cm = [0.0, 3.0]}, {name = "end", at_deg_cm = [90.0, 5.5]}]"#,
        ])
        .unwrap();
        crate::run::run(&scn, dir.path(), &mut Silent).unwrap();
        let read = |f: &str| std::fs::read_to_string(dir.path().join(f)).unwrap();
        (
            serde_json::from_str(&read("summary.json")).unwrap(),
            read("probes.csv"),
        )
    }

    fn peak(s: &Summary, field: &str) -> f64 {
        let regions = &s.coupling.as_ref().unwrap().regions_over_run;
        regions
            .values()
            .map(|m| m[field].max)
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// The envelope sampled every millisecond holds the spike that the output times miss:
    /// it is at least every probe's largest sample (probes sampled at the same times), and
    /// above the envelope of the output times alone.
    #[test]
    fn the_envelope_catches_the_peaks_between_output_times() {
        let (fine, probes) = run(1.0);
        let (coarse, _) = run(50.0);
        let mut lines = probes.lines();
        let head: Vec<&str> = lines.next().unwrap().split(',').collect();
        let cols: Vec<usize> = (0..head.len())
            .filter(|&c| head[c].contains(".phi_c"))
            .collect();
        assert!(!cols.is_empty(), "{head:?}");
        let probe_max = lines
            .flat_map(|l| {
                let v: Vec<f64> = l
                    .split(',')
                    .map(|x| x.parse().unwrap_or(f64::NAN))
                    .collect();
                cols.iter().map(move |&c| v[c]).collect::<Vec<_>>()
            })
            .fold(f64::NEG_INFINITY, f64::max);
        let (f, c) = (peak(&fine, "phi_c"), peak(&coarse, "phi_c"));
        println!(
            "max φ_c: probes {probe_max:.4} mV, envelope every 1 ms {f:.4}, every 50 ms {c:.4}"
        );
        assert!(f >= probe_max - 1e-3, "{f} < {probe_max}");
        assert!(
            f > c + 1.0,
            "{f} vs {c}: the 1 ms envelope should catch the spike"
        );
    }
}
