//! Time traces at chosen nodes: `probes.csv` (and, with figures, `figures/probes.png`).

use crate::model::{Model, ProbeSite, Quantity};
use crate::output::{write_atomic, OutputError};
use crate::simulation::{Callback, Clock, Control, Done, End, Next, Schedule};
use crate::state::{State, StateError};
use crate::units;
use std::fmt::Write;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

/// The recorded samples: for every sample time, the values of every quantity at every probe
/// (probe-major, in the order of [`Model::probe_quantities`]).
#[derive(Debug, Clone, Default)]
pub struct ProbeTable {
    /// Probe names.
    pub probes: Vec<String>,
    /// The quantities recorded at each probe.
    pub quantities: Vec<Quantity>,
    /// Sample times (s).
    pub t: Vec<f64>,
    /// One row per sample: `probes × quantities` values.
    pub rows: Vec<Vec<f64>>,
}

impl ProbeTable {
    /// The trace of `quantity` at probe `p`, if recorded.
    pub fn trace(&self, p: usize, quantity: &str) -> Option<Vec<f64>> {
        let q = self.quantities.iter().position(|q| q.name == quantity)?;
        let w = self.quantities.len();
        Some(self.rows.iter().map(|r| r[p * w + q]).collect())
    }

    /// Record the model's probe quantities at `sites` (one per probe) at time `t_s`.
    pub fn record<M: Model>(&mut self, model: &M, sites: &[ProbeSite], t_s: f64) {
        if sites.is_empty() {
            return;
        }
        if self.quantities.is_empty() {
            self.quantities = model.probe_quantities();
        }
        let mut row = Vec::with_capacity(sites.len() * self.quantities.len());
        model.probe_values(sites, &mut row);
        self.t.push(t_s);
        self.rows.push(row);
    }

    /// The samples into a snapshot.
    pub fn save_state(&self, prefix: &str, out: &mut State) {
        out.put_f64(&format!("{prefix}.probe_t"), &self.t);
        let rows: Vec<f64> = self.rows.iter().flatten().copied().collect();
        out.put_f64(&format!("{prefix}.probe_rows"), &rows);
    }

    /// The samples from a snapshot (the quantities are the model's: see
    /// [`Self::restore_quantities`]).
    pub fn restore_state(&mut self, prefix: &str, s: &State) -> Result<(), StateError> {
        let t = s.f64s(&format!("{prefix}.probe_t"))?.to_vec();
        let rows = s.f64s(&format!("{prefix}.probe_rows"))?;
        let per = if t.is_empty() {
            0
        } else {
            rows.len() / t.len()
        };
        if per * t.len() != rows.len() {
            return Err(StateError::Length {
                name: format!("{prefix}.probe_rows"),
                expected: per * t.len(),
                got: rows.len(),
            });
        }
        self.rows = if per == 0 {
            vec![Vec::new(); t.len()]
        } else {
            rows.chunks(per).map(<[f64]>::to_vec).collect()
        };
        self.t = t;
        Ok(())
    }

    /// After a restore, the quantities' names and units (they are not in the snapshot).
    pub fn restore_quantities<M: Model>(&mut self, model: &M) {
        if !self.t.is_empty() && self.quantities.is_empty() {
            self.quantities = model.probe_quantities();
        }
    }

    /// The CSV text: `t (s),probe.quantity (unit),…`, times with 6 decimals, values with 7
    /// significant digits.
    pub fn to_csv(&self) -> String {
        let mut s = String::from("t (s)");
        for p in &self.probes {
            for q in &self.quantities {
                let _ = write!(s, ",{p}.{} ({})", q.name, q.unit);
            }
        }
        s.push('\n');
        for (t, row) in self.t.iter().zip(&self.rows) {
            let _ = write!(s, "{t:.6}");
            for v in row {
                let _ = write!(s, ",{v:.6e}");
            }
            s.push('\n');
        }
        s
    }
}

/// The probe traces figure: one panel per `(label, quantity)`, one line per probe.
#[derive(Debug, Clone)]
pub struct TracesFigure {
    /// The PNG file.
    pub path: PathBuf,
    /// Figure title.
    pub title: String,
    /// Panels: y-axis label and the quantity drawn.
    pub panels: Vec<(&'static str, &'static str)>,
}

impl TracesFigure {
    /// Draw the traces of `t` (nothing before two samples).
    #[cfg(feature = "plots")]
    pub fn draw(&self, t: &ProbeTable) -> Result<(), OutputError> {
        use crate::plot::{write_traces_png, PanelSpec, Series};
        if t.probes.is_empty() || t.t.len() < 2 {
            return Ok(());
        }
        if let Some(dir) = self.path.parent() {
            std::fs::create_dir_all(dir).map_err(|e| OutputError::io(dir, e))?;
        }
        let traces: Vec<Vec<Vec<f64>>> = self
            .panels
            .iter()
            .map(|(_, q)| {
                (0..t.probes.len())
                    .map(|p| t.trace(p, q).unwrap_or_else(|| vec![f64::NAN; t.t.len()]))
                    .collect()
            })
            .collect();
        let panels: Vec<PanelSpec> = self
            .panels
            .iter()
            .zip(&traces)
            .map(|((label, _), per)| PanelSpec {
                y_label: label,
                series: per
                    .iter()
                    .zip(&t.probes)
                    .map(|(y, name)| Series {
                        label: name,
                        t: &t.t,
                        y,
                    })
                    .collect(),
            })
            .collect();
        write_traces_png(&self.path, &self.title, "t (s)", &panels).map_err(|source| {
            OutputError::Plot {
                path: self.path.clone(),
                source,
            }
        })
    }

    /// Without plots, no figure.
    #[cfg(not(feature = "plots"))]
    pub fn draw(&self, _t: &ProbeTable) -> Result<(), OutputError> {
        Ok(())
    }
}

/// Samples the model's probe quantities at the probe nodes: at the start and on its
/// schedule; rewrites `probes.csv` whenever `flush` is due and at the end.
pub struct ProbeWriter {
    path: PathBuf,
    sites: Vec<ProbeSite>,
    table: ProbeTable,
    flush: Schedule,
    figure: Option<TracesFigure>,
}

impl ProbeWriter {
    /// Probes `(name, site)` written to `out/probes.csv`, flushed on `flush`.
    pub fn new(out: &Path, probes: &[(String, ProbeSite)], flush: Schedule) -> Self {
        Self {
            path: out.join("probes.csv"),
            sites: probes.iter().map(|p| p.1).collect(),
            table: ProbeTable {
                probes: probes.iter().map(|p| p.0.clone()).collect(),
                ..Default::default()
            },
            flush,
            figure: None,
        }
    }

    /// Also draw the traces figure at the end.
    pub fn with_figure(mut self, figure: TracesFigure) -> Self {
        self.figure = Some(figure);
        self
    }

    /// The samples.
    pub fn table(&self) -> &ProbeTable {
        &self.table
    }

    fn write(&self) -> Result<(), OutputError> {
        if self.sites.is_empty() {
            return Ok(());
        }
        write_atomic(&self.path, self.table.to_csv().as_bytes())
    }

    fn write_figure(&self) -> Result<(), OutputError> {
        match &self.figure {
            Some(fig) => fig.draw(&self.table),
            None => Ok(()),
        }
    }
}

impl<M: Model> Callback<M> for ProbeWriter {
    fn call(&mut self, model: &mut M, clock: &Clock, _at: f64) -> Next {
        self.table
            .record(model, &self.sites, units::to_seconds(clock.t));
        if self.flush.due(clock) {
            self.write()?;
        }
        Ok(Control::Continue)
    }
    fn finalize(&mut self, _model: &mut M, _clock: &Clock, _end: &End) -> Done {
        self.write()?;
        self.write_figure()?;
        Ok(())
    }
    fn resume(&mut self, model: &mut M, _clock: &Clock) -> Next {
        self.table.restore_quantities(model);
        Ok(Control::Continue)
    }
    fn save_state(&self, prefix: &str, out: &mut State) {
        self.table.save_state(prefix, out);
        self.flush.save_state(&format!("{prefix}.flush"), out);
    }
    fn restore_state(&mut self, prefix: &str, s: &State) -> Result<(), StateError> {
        self.table.restore_state(prefix, s)?;
        self.flush.restore_state(&format!("{prefix}.flush"), s)
    }
}

/// Samples the model's probe quantities at the probe nodes into a table its owner shares (a
/// run held in memory, [`crate::run::Live`]): at the start and on its schedule; no file.
pub struct ProbeRecorder {
    sites: Vec<ProbeSite>,
    table: Arc<Mutex<ProbeTable>>,
}

impl ProbeRecorder {
    /// Probes `(name, site)`, recorded into the table it returns beside itself.
    pub fn new(probes: &[(String, ProbeSite)]) -> (Self, Arc<Mutex<ProbeTable>>) {
        let table = Arc::new(Mutex::new(ProbeTable {
            probes: probes.iter().map(|p| p.0.clone()).collect(),
            ..Default::default()
        }));
        let rec = Self {
            sites: probes.iter().map(|p| p.1).collect(),
            table: table.clone(),
        };
        (rec, table)
    }

    fn table(&self) -> std::sync::MutexGuard<'_, ProbeTable> {
        self.table.lock().unwrap_or_else(|e| e.into_inner())
    }
}

impl<M: Model> Callback<M> for ProbeRecorder {
    fn call(&mut self, model: &mut M, clock: &Clock, _at: f64) -> Next {
        self.table()
            .record(model, &self.sites, units::to_seconds(clock.t));
        Ok(Control::Continue)
    }
    fn resume(&mut self, model: &mut M, _clock: &Clock) -> Next {
        self.table().restore_quantities(model);
        Ok(Control::Continue)
    }
    fn save_state(&self, prefix: &str, out: &mut State) {
        self.table().save_state(prefix, out);
    }
    fn restore_state(&mut self, prefix: &str, s: &State) -> Result<(), StateError> {
        self.table().restore_state(prefix, s)
    }
}
