//! The one place a run ends: its tables and `summary.json`, for a loop that ended (complete,
//! incomplete or failed) and for a run that failed before its loop.

use super::messages::{describe, Context, Describe, Phase};
use super::{RunError, RunOutcome};
use crate::geometry::ReferenceSurface;
use crate::model::Model;
use crate::output::summary::{CouplingSummary, ElectroSummary, RunFacts, Summary};
use crate::output::tables::FieldTables;
use crate::output::{write_atomic, OutputError};
use crate::scenario::Scenario;
use crate::simulation::{Outcome, Status};
use std::path::Path;
use std::time::Instant;

/// Region → field → stats (the tables' region part).
type RegionTable = std::collections::BTreeMap<
    String,
    std::collections::BTreeMap<String, crate::output::tables::Stats>,
>;

/// Everything a run's conclusion needs besides its model.
pub(super) struct Conclusion<'a> {
    scn: &'a Scenario,
    out: &'a Path,
    start: Instant,
    phase: Phase,
}

/// What a run adds to its summary besides the model's facts.
#[derive(Default)]
pub(super) struct Sections {
    electro: Option<ElectroSummary>,
    coupling: Option<CouplingSummary>,
}

impl Sections {
    pub(super) fn of(electro: Option<ElectroSummary>, coupling: Option<CouplingSummary>) -> Self {
        Self { electro, coupling }
    }
}

impl<'a> Conclusion<'a> {
    pub(super) fn new(scn: &'a Scenario, out: &'a Path, start: Instant, phase: Phase) -> Self {
        Self {
            scn,
            out,
            start,
            phase,
        }
    }

    /// A run that ended before its loop: `summary.json` with `status` and `reason` (and the
    /// relaxation steps and residual reached, for an inflation). Whether it was written.
    pub(super) fn before_loop(
        &self,
        grid: crate::grid::Grid,
        status: Status,
        reason: &str,
        steps: u64,
        residual: f64,
    ) -> bool {
        let facts = RunFacts {
            status,
            reason: Some(reason.to_string()),
            scenario: self.scn.name.clone(),
            grid: [grid.n1, grid.n2],
            wall_s: self.start.elapsed().as_secs_f64(),
            node_steps_per_s: 0.0,
        };
        let s = Summary::before_start(facts, steps, residual);
        crate::output::write_status(&self.out.join("summary.json"), s.to_json().as_bytes()).is_ok()
    }

    /// A run that failed after it started and before its loop (an output or the coupling
    /// failed): the failed `summary.json`, and the error.
    pub(super) fn fail(
        &self,
        grid: crate::grid::Grid,
        message: String,
        source: Option<super::ErrorSource>,
    ) -> RunError {
        let summary_written = self.before_loop(grid, Status::Failed, &message, 0, f64::NAN);
        RunError::Failed {
            message,
            summary_written,
            source,
        }
    }

    /// The one place a run's loop ends: the final fields' tables (`regions.csv`, and
    /// `regions_over_run.csv` of a coupled run) of a run that did not fail, then
    /// `summary.json`, always and last (a run whose tables cannot be written is failed).
    pub(super) fn conclude<M: Model>(
        &self,
        surf: ReferenceSurface,
        model: &M,
        outcome: Outcome<M::Error>,
        sections: Sections,
    ) -> Result<RunOutcome, RunError>
    where
        M::Error: Describe + std::error::Error + Send + Sync + 'static,
    {
        let words = Context {
            scn: self.scn,
            surf: &surf,
            phase: self.phase,
        };
        let mut failure = outcome.failure.map(|f| {
            let message = describe(&f, &words);
            (message, Some(Box::new(f) as super::ErrorSource))
        });
        let fields = if failure.is_none() {
            model.fields()
        } else {
            Vec::new()
        };
        let area = surf.nodal_areas();
        let tables = FieldTables::new(&fields, &area, &surf.region, &surf.region_names);
        let over_run = sections
            .coupling
            .as_ref()
            .map(|c| c.regions_over_run.clone());
        if failure.is_none() {
            if let Err(e) = self.write_tables(&tables, over_run) {
                failure = Some((e.to_string(), Some(Box::new(e))));
            }
        }
        let g = surf.grid;
        let facts = RunFacts {
            status: if failure.is_some() {
                Status::Failed
            } else {
                outcome.status
            },
            reason: failure
                .as_ref()
                .map(|f| f.0.clone())
                .or_else(|| outcome.reason.clone()),
            scenario: self.scn.name.clone(),
            grid: [g.n1, g.n2],
            wall_s: self.start.elapsed().as_secs_f64(),
            node_steps_per_s: model.work() / outcome.wall_s.max(1e-9),
        };
        let summary = Summary::new(
            facts,
            model.time(),
            model.steps(),
            &model.summary_scalars(),
            &tables,
            sections.electro,
            sections.coupling,
        );
        let written = crate::output::write_status(
            &self.out.join("summary.json"),
            summary.to_json().as_bytes(),
        );
        match (failure, written) {
            (Some((message, source)), w) => Err(RunError::Failed {
                message,
                summary_written: w.is_ok(),
                source,
            }),
            (None, Err(e)) => Err(RunError::Failed {
                message: e.to_string(),
                summary_written: false,
                source: Some(Box::new(e)),
            }),
            (None, Ok(())) => Ok(RunOutcome {
                summary,
                x: model.positions().to_vec(),
                surface: surf,
                fields,
                out: self.out.to_path_buf(),
            }),
        }
    }

    /// `regions.csv` and, for a coupled run, `regions_over_run.csv`.
    fn write_tables(
        &self,
        tables: &FieldTables,
        over_run: Option<RegionTable>,
    ) -> Result<(), OutputError> {
        write_atomic(
            &self.out.join("regions.csv"),
            tables.regions_csv().as_bytes(),
        )?;
        if let Some(regions) = over_run {
            let t = FieldTables {
                fields: Default::default(),
                regions,
                units: tables.units.clone(),
            };
            write_atomic(
                &self.out.join("regions_over_run.csv"),
                t.regions_csv().as_bytes(),
            )?;
        }
        Ok(())
    }
}
