//! Electrograms of electrode arrays: `electrograms/<array>.csv` (and, with figures,
//! `electrograms/<array>.png`), and what they measure for `summary.json`
//! ([`crate::output::electrograms`]).

use crate::electro::extracellular::{ElectrodeArray, ExtracellularWeights};
use crate::grid::Grid;
use crate::model::Model;
use crate::output::electrograms::{summarize, ArraySummary};
use crate::output::{write_atomic, OutputError};
use crate::simulation::{Callback, Clock, Control, Done, End, Next, Schedule};
use crate::state::{State, StateError};
use crate::units;
use crate::vec3::V3;
use std::fmt::Write;
use std::path::{Path, PathBuf};

/// One array's weights and samples.
struct Recording {
    array: ElectrodeArray,
    weights: ExtracellularWeights,
    t: Vec<f64>,
    /// One row of potentials (mV) per sample.
    rows: Vec<Vec<f64>>,
}

impl Recording {
    fn csv(&self) -> String {
        let mut s = String::from("t (s)");
        for e in 0..self.array.points.len() {
            let _ = write!(s, ",{}.{} (mV)", self.array.name, self.array.label(e));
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

    fn traces(&self) -> Vec<Vec<f64>> {
        (0..self.array.points.len())
            .map(|e| self.rows.iter().map(|r| r[e]).collect())
            .collect()
    }
}

/// Samples the extracellular potentials of every array on one schedule; rewrites the CSV
/// files whenever `flush` is due and at the end.
pub struct ElectrodeWriter {
    dir: PathBuf,
    recordings: Vec<Recording>,
    source: Vec<f64>,
    flush: Schedule,
    figures: bool,
}

impl ElectrodeWriter {
    /// The arrays over the surface `x` (cm) of `grid`, written to `out/electrograms/`.
    pub fn new(
        out: &Path,
        grid: Grid,
        x: &[V3],
        arrays: Vec<ElectrodeArray>,
        flush: Schedule,
    ) -> Self {
        let recordings = arrays
            .into_iter()
            .map(|array| Recording {
                weights: ExtracellularWeights::new(
                    grid,
                    x,
                    &array.points,
                    array.sigma_b,
                    array.kappa,
                ),
                array,
                t: Vec::new(),
                rows: Vec::new(),
            })
            .collect();
        Self {
            dir: out.join("electrograms"),
            recordings,
            source: vec![0.0; grid.nodes()],
            flush,
            figures: false,
        }
    }

    /// Also draw each array's electrograms at the end.
    pub fn with_figures(mut self, on: bool) -> Self {
        self.figures = on;
        self
    }

    /// Bytes of weights held.
    pub fn bytes(&self) -> usize {
        self.recordings.iter().map(|r| r.weights.bytes()).sum()
    }

    /// What each array measured, by name.
    pub fn summaries(&self) -> Vec<(String, ArraySummary)> {
        self.recordings
            .iter()
            .map(|r| {
                let s = summarize(
                    &r.t,
                    &r.traces(),
                    r.array.rows,
                    r.array.columns,
                    r.array.spacing,
                );
                (r.array.name.clone(), s)
            })
            .collect()
    }

    fn write(&self) -> Result<(), OutputError> {
        if self.recordings.is_empty() {
            return Ok(());
        }
        std::fs::create_dir_all(&self.dir).map_err(|e| OutputError::io(&self.dir, e))?;
        for r in &self.recordings {
            let path = self.dir.join(format!("{}.csv", r.array.name));
            write_atomic(&path, r.csv().as_bytes())?;
        }
        Ok(())
    }

    #[cfg(feature = "plots")]
    fn write_figures(&self) -> Result<(), OutputError> {
        use crate::plot::{write_traces_png, PanelSpec, Series};
        if !self.figures {
            return Ok(());
        }
        for r in &self.recordings {
            if r.t.len() < 2 {
                continue;
            }
            // The last minute: one panel per column at a quarter, half and three quarters
            // of the way around, one line per row.
            let t_end = *r.t.last().unwrap_or(&0.0);
            let from = r.t.partition_point(|&t| t < t_end - 60.0);
            let t = &r.t[from..];
            let traces = r.traces();
            let cols: Vec<usize> = {
                let mut c = vec![
                    r.array.columns / 4,
                    r.array.columns / 2,
                    (3 * r.array.columns) / 4,
                ];
                c.dedup();
                c
            };
            let labels: Vec<Vec<String>> = cols
                .iter()
                .map(|&c| {
                    (0..r.array.rows)
                        .map(|row| r.array.label(row * r.array.columns + c))
                        .collect()
                })
                .collect();
            let y_labels: Vec<String> = cols
                .iter()
                .map(|&c| format!("column {}: φ_e (mV)", c + 1))
                .collect();
            let panels: Vec<PanelSpec> = cols
                .iter()
                .zip(&labels)
                .zip(&y_labels)
                .map(|((&c, l), y)| PanelSpec {
                    y_label: y,
                    series: (0..r.array.rows)
                        .map(|row| Series {
                            label: &l[row],
                            t,
                            y: &traces[row * r.array.columns + c][from..],
                        })
                        .collect(),
                })
                .collect();
            let path = self.dir.join(format!("{}.png", r.array.name));
            let title = format!(
                "electrograms of array {}: {} × {} electrodes, {:.2} mm apart",
                r.array.name,
                r.array.rows,
                r.array.columns,
                10.0 * r.array.spacing
            );
            write_traces_png(&path, &title, "t (s)", &panels)
                .map_err(|source| OutputError::Plot { path, source })?;
        }
        Ok(())
    }

    #[cfg(not(feature = "plots"))]
    fn write_figures(&self) -> Result<(), OutputError> {
        Ok(())
    }
}

impl<M: Model> Callback<M> for ElectrodeWriter {
    fn call(&mut self, model: &mut M, clock: &Clock, _at: f64) -> Next {
        if !self.recordings.is_empty() && model.membrane_current(&mut self.source) {
            let t = units::to_seconds(clock.t);
            for r in &mut self.recordings {
                let mut row = vec![0.0; r.weights.electrodes()];
                r.weights.potentials(&self.source, &mut row);
                r.t.push(t);
                r.rows.push(row);
            }
        }
        let mut due = false;
        self.flush.poll(clock, |_| due = true);
        if due {
            self.write()?;
        }
        Ok(Control::Continue)
    }
    fn finalize(&mut self, _model: &mut M, _clock: &Clock, _end: &End) -> Done {
        self.write()?;
        self.write_figures()?;
        Ok(())
    }
    fn save_state(&self, prefix: &str, out: &mut State) {
        for r in &self.recordings {
            let key = format!("{prefix}.{}", r.array.name);
            out.put_f64(&format!("{key}.t"), &r.t);
            let rows: Vec<f64> = r.rows.iter().flatten().copied().collect();
            out.put_f64(&format!("{key}.rows"), &rows);
        }
        self.flush.save_state(&format!("{prefix}.flush"), out);
    }
    fn restore_state(&mut self, prefix: &str, s: &State) -> Result<(), StateError> {
        for r in &mut self.recordings {
            let key = format!("{prefix}.{}", r.array.name);
            let t = s.f64s(&format!("{key}.t"))?.to_vec();
            let n = r.weights.electrodes();
            let rows = s.f64s_exact(&format!("{key}.rows"), t.len() * n)?;
            r.rows = rows.chunks(n.max(1)).map(<[f64]>::to_vec).collect();
            r.t = t;
        }
        self.flush.restore_state(&format!("{prefix}.flush"), s)
    }
}
