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

/// Samples the extracellular potentials of one array on its schedule; rewrites its CSV file
/// whenever `flush` is due and at the end.
pub struct ElectrodeWriter {
    dir: PathBuf,
    rec: Recording,
    source: Vec<f64>,
    flush: Schedule,
    figures: bool,
}

impl ElectrodeWriter {
    /// The array over the surface `x` (cm) of `grid`, written to `out/electrograms/`.
    pub fn new(out: &Path, grid: Grid, x: &[V3], array: ElectrodeArray, flush: Schedule) -> Self {
        let rec = Recording {
            weights: ExtracellularWeights::new(grid, x, &array.points, array.sigma_b, array.kappa),
            array,
            t: Vec::new(),
            rows: Vec::new(),
        };
        Self {
            dir: out.join("electrograms"),
            rec,
            source: vec![0.0; grid.nodes()],
            flush,
            figures: false,
        }
    }

    /// Also draw the array's electrograms at the end.
    pub fn with_figures(mut self, on: bool) -> Self {
        self.figures = on;
        self
    }

    /// Bytes of weights held.
    pub fn bytes(&self) -> usize {
        self.rec.weights.bytes()
    }

    /// What the array measured, with its name.
    pub fn summary(&self) -> (String, ArraySummary) {
        let r = &self.rec;
        let (rows, columns) = (r.array.rows, r.array.columns);
        let s = summarize(&r.t, &r.traces(), rows, columns, r.array.spacing);
        (r.array.name.clone(), s)
    }

    fn write(&self) -> Result<(), OutputError> {
        std::fs::create_dir_all(&self.dir).map_err(|e| OutputError::io(&self.dir, e))?;
        let path = self.dir.join(format!("{}.csv", self.rec.array.name));
        write_atomic(&path, self.rec.csv().as_bytes())
    }

    #[cfg(feature = "plots")]
    fn write_figures(&self) -> Result<(), OutputError> {
        use crate::plot::{write_traces_png, PanelSpec, Series};
        let r = &self.rec;
        if !self.figures || r.t.len() < 2 {
            return Ok(());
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
            .map_err(|source| OutputError::Plot { path, source })
    }

    #[cfg(not(feature = "plots"))]
    fn write_figures(&self) -> Result<(), OutputError> {
        Ok(())
    }
}

impl<M: Model> Callback<M> for ElectrodeWriter {
    fn call(&mut self, model: &mut M, clock: &Clock, _at: f64) -> Next {
        if model.membrane_current(&mut self.source) {
            let r = &mut self.rec;
            let mut row = vec![0.0; r.weights.electrodes()];
            r.weights.potentials(&self.source, &mut row);
            r.t.push(units::to_seconds(clock.t));
            r.rows.push(row);
        }
        if self.flush.due(clock) {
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
        let r = &self.rec;
        let key = format!("{prefix}.{}", r.array.name);
        out.put_f64(&format!("{key}.t"), &r.t);
        let rows: Vec<f64> = r.rows.iter().flatten().copied().collect();
        out.put_f64(&format!("{key}.rows"), &rows);
        self.flush.save_state(&format!("{prefix}.flush"), out);
    }
    fn restore_state(&mut self, prefix: &str, s: &State) -> Result<(), StateError> {
        let r = &mut self.rec;
        let key = format!("{prefix}.{}", r.array.name);
        let t = s.f64s(&format!("{key}.t"))?.to_vec();
        let n = r.weights.electrodes();
        let rows = s.f64s_exact(&format!("{key}.rows"), t.len() * n)?;
        r.rows = rows.chunks(n.max(1)).map(<[f64]>::to_vec).collect();
        r.t = t;
        self.flush.restore_state(&format!("{prefix}.flush"), s)
    }
}
