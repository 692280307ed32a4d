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

/// The final fields of `model` (none unless `sound`: a failed run's are not results) and
/// their per-region tables.
pub(super) fn final_tables<M: Model>(
    surf: &ReferenceSurface,
    model: &M,
    sound: bool,
) -> (Vec<crate::model::Field>, FieldTables) {
    let fields = if sound { model.fields() } else { Vec::new() };
    let area = surf.nodal_areas();
    let tables = FieldTables::new(&fields, &area, &surf.region, &surf.region_names);
    (fields, tables)
}

/// The summary of a run of `scn` started at `start`, with `model` as it is now: its status
/// and reason, the final tables, the node updates per second of `loop_wall_s` and the run's
/// own sections. The one place a summary with results is made (`gastrosim run`, a live run).
#[allow(clippy::too_many_arguments)]
pub(super) fn summarize<M: Model>(
    scn: &Scenario,
    start: Instant,
    grid: crate::grid::Grid,
    model: &M,
    (status, reason): (Status, Option<String>),
    tables: &FieldTables,
    loop_wall_s: f64,
    sections: Sections,
) -> Summary {
    let facts = RunFacts {
        node_steps_per_s: model.work() / loop_wall_s.max(1e-9),
        ..RunFacts::now(status, reason, &scn.name, grid, start)
    };
    Summary::new(
        facts,
        model.time(),
        model.steps(),
        &model.summary_scalars(),
        tables,
        sections.electro,
        sections.coupling,
    )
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
        let facts = RunFacts::now(
            status,
            Some(reason.to_string()),
            &self.scn.name,
            grid,
            self.start,
        );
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
        let failure = outcome.failure.map(|f| {
            let message = describe(&f, &words);
            (message, Some(Box::new(f) as super::ErrorSource))
        });
        let (summary, fields) = self.end(
            &surf,
            model,
            (outcome.status, outcome.reason),
            failure,
            outcome.wall_s,
            sections,
        )?;
        Ok(RunOutcome {
            summary,
            x: model.positions().to_vec(),
            surface: surf,
            fields,
            out: self.out.to_path_buf(),
        })
    }

    /// The end of a run with `model` as it is now, `status` and its reason, or `failure`:
    /// the tables of a run that did not fail, then `summary.json`, always and last. The
    /// summary and the final fields (none for a failed run), or the failure.
    pub(super) fn end<M: Model>(
        &self,
        surf: &ReferenceSurface,
        model: &M,
        (status, reason): (Status, Option<String>),
        mut failure: Option<(String, Option<super::ErrorSource>)>,
        loop_wall_s: f64,
        sections: Sections,
    ) -> Result<(Summary, Vec<crate::model::Field>), RunError> {
        let (fields, tables) = final_tables(surf, model, failure.is_none());
        let over_run = sections
            .coupling
            .as_ref()
            .map(|c| c.regions_over_run.clone());
        if failure.is_none() {
            if let Err(e) = self.write_tables(&tables, over_run) {
                failure = Some((e.to_string(), Some(Box::new(e))));
            }
        }
        let (status, reason) = match &failure {
            Some(f) => (Status::Failed, Some(f.0.clone())),
            None => (status, reason),
        };
        let summary = summarize(
            self.scn,
            self.start,
            surf.grid,
            model,
            (status, reason),
            &tables,
            loop_wall_s,
            sections,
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
            (None, Ok(())) => Ok((summary, fields)),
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
