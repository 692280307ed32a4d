//! `gastrosim cell`: one cell under a stimulus train, on the time loop like every run.

use super::RunError;
use crate::electro::single_cell::Trace;
use crate::model::{phi_unit, Model, SingleCell};
use crate::output::{prepare_output_dir, write_atomic};
use crate::scenario::CellScenario;
use crate::simulation::{Callback, Clock, Control, Limit, Next, Schedule, Simulation, Stopped};
use std::path::Path;

/// Records the cell's state and currents (at the start and every `record_every` steps).
struct TraceRecorder {
    trace: Trace,
}

impl TraceRecorder {
    fn record(&mut self, m: &SingleCell) {
        self.trace.push(m.cell(), m.time(), m.state());
    }
}

impl Callback<SingleCell> for TraceRecorder {
    fn call(&mut self, m: &mut SingleCell, _c: &Clock, _at: f64) -> Next {
        self.record(m);
        Ok(Control::Continue)
    }
}

/// Run a single cell (`gastrosim cell`): writes `cell.toml`, `cell.csv` (every state
/// variable and current, with units) and `cell.png` (φ and, where the model has it, Ca²⁺).
/// A cell that goes non-finite is [`RunError::Failed`], after the files of the trace up to
/// there are written.
pub fn run_cell(spec: &CellScenario, out: &Path) -> Result<Trace, RunError> {
    prepare_output_dir(out)?;
    let cell = spec.cell()?;
    #[cfg(not(feature = "plots"))]
    let _ = cell;
    let (trace, failure) = simulate_cell(spec)?;
    write_atomic(&out.join("cell.toml"), spec.to_toml().as_bytes())?;
    write_atomic(&out.join("cell.csv"), trace.to_csv().as_bytes())?;
    #[cfg(feature = "plots")]
    {
        use crate::electro::CellModel;
        use crate::plot::{write_traces_png, PanelSpec, Series};
        let phi_label = format!("φ ({})", phi_unit(&cell));
        let mut panels = vec![PanelSpec {
            y_label: &phi_label,
            series: vec![Series {
                label: "phi",
                t: &trace.t,
                y: trace.column("phi").unwrap_or(&[]),
            }],
        }];
        if let Some(ca) = trace.column("ca") {
            panels.push(PanelSpec {
                y_label: "[Ca²⁺] (µM)",
                series: vec![Series {
                    label: "ca",
                    t: &trace.t,
                    y: ca,
                }],
            });
        }
        let path = out.join("cell.png");
        write_traces_png(
            &path,
            &format!("Single cell: {}", cell.name()),
            "t (ms)",
            &panels,
        )
        .map_err(|source| RunError::Output(crate::output::OutputError::Plot { path, source }))?;
    }
    #[cfg(not(feature = "plots"))]
    let _ = phi_unit;
    match failure {
        None => Ok(trace),
        Some(f) => Err(RunError::Failed {
            message: format!("{f} (reduce dt_ms; cell.csv holds the trace up to the failure)"),
            summary_written: false,
            source: Some(Box::new(f)),
        }),
    }
}

/// Why a single-cell run failed.
pub type CellFailure = crate::simulation::Failure<std::convert::Infallible>;

/// The single cell's trace (state variables and currents every `record_every` steps) without
/// any file, and, if it went non-finite, the failure (the trace then ends there).
pub fn simulate_cell(spec: &CellScenario) -> Result<(Trace, Option<CellFailure>), RunError> {
    let cell = spec.cell()?;
    let mut recorder = TraceRecorder {
        trace: Trace::for_model(&cell),
    };
    let n_steps = (spec.t_end_ms / spec.dt_ms).round() as u64;
    let mut sim = Simulation::new(SingleCell::new(cell, spec.stimulus, spec.dt_ms));
    sim.stop_at(Limit::Steps(n_steps), |_: &SingleCell| Stopped::complete())
        .add_callback(
            Schedule::every_steps(spec.record_every as u64),
            &mut recorder,
        );
    sim.run();
    let (_, outcome) = sim.finish();
    Ok((recorder.trace, outcome.and_then(|o| o.failure)))
}
