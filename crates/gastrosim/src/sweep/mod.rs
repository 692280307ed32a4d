//! Parameter sweeps (`gastrosim sweep`): a base scenario, a design over some of its keys
//! ([`design`]), one run per point in its own folder, and a tidy table of chosen outputs per
//! point; for a Saltelli design, the first-order and total Sobol indices of each output
//! ([`indices`]).
//!
//! A sweep folder holds `sweep.toml` (the sweep file, its base scenario's path made
//! absolute), `design.csv` (the points' parameter values), `points/p<k>/` (each point's run,
//! as `gastrosim run` writes it), `table.csv` (one row per point: its parameters, its status,
//! its outputs, why it failed), `sweep.json` (the same with wall times and units, and the
//! indices) and, for a Saltelli design, `sensitivity.csv`.
//!
//! The table is made from the point folders alone, so it is the same however the points were
//! run (on local workers or on MPI ranks, in one go or over several). A sweep is resumable:
//! a point whose folder holds a finished run of its scenario by this gastrosim version
//! (`complete`, `failed` or `incomplete`) is not run again (`retry_failed` reruns the failed
//! ones); an interrupted point continues from its checkpoint.

pub mod design;
pub mod indices;
pub mod spec;

pub use spec::{Spec, MAX_POINTS};

use crate::converge::Metric;
use crate::output::guard::{GuardError, OutputLock};
use crate::output::summary::Summary;
use crate::output::{write_atomic, OutputError};
use crate::run::{RunError, RunOptions};
use crate::scenario::{Scenario, ScenarioError, TimeMode};
use crate::simulation::Status;
use design::Kind;
use serde::{Deserialize, Serialize};
use spec::bad;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Why a sweep could not be set up (bad input: exit code 2).
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// The sweep file is not valid TOML or has unknown keys.
    #[error("{source_name}: {msg}")]
    Parse {
        /// The file.
        source_name: String,
        /// What is wrong, and where.
        msg: String,
    },
    /// A bad value in the sweep file.
    #[error("{key} = {value}: {allowed}")]
    Spec {
        /// The key.
        key: String,
        /// Its value.
        value: String,
        /// What is allowed.
        allowed: String,
    },
    /// The base scenario is invalid.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// One point's scenario is invalid.
    #[error("point {point} ({overrides}): {source}")]
    Point {
        /// The point.
        point: usize,
        /// Its overrides.
        overrides: String,
        /// The scenario's error.
        #[source]
        source: ScenarioError,
    },
    /// The base scenario refuses to run (before any point starts).
    #[error("base scenario: {0}")]
    Run(#[source] Box<RunError>),
    /// The sweep folder cannot be written.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// The sweep folder is in use by another sweep.
    #[error(transparent)]
    Guard(#[from] GuardError),
}

/// A swept parameter.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Parameter {
    /// Its scenario key.
    pub key: String,
    /// Its unit (from the key registry; empty when unknown).
    pub unit: String,
}

/// How one point's run ended (`points/p<k>/sweep-point.json` when the run refused its input
/// before it wrote a summary).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Outcome {
    /// `complete`, `incomplete`, `failed` or `interrupted`.
    pub status: Status,
    /// Why it is not complete.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub reason: Option<String>,
    /// Wall time of the run (s).
    pub wall_s: f64,
}

impl Outcome {
    /// Whether the point needs no more running (unless failed points are retried).
    pub fn finished(&self) -> bool {
        matches!(
            self.status,
            Status::Complete | Status::Failed | Status::Incomplete
        )
    }
}

/// The file a point's folder holds when its run refused its input.
const REFUSED_FILE: &str = "sweep-point.json";

/// A sweep, planned: its points, each a set of overrides of the base scenario.
#[derive(Debug, Clone)]
pub struct Sweep {
    /// Its name.
    pub name: String,
    /// The sweep file (the base file's path absolute).
    pub spec: Spec,
    /// Its folder.
    pub out: PathBuf,
    /// The swept parameters.
    pub parameters: Vec<Parameter>,
    /// The points' parameter values (one row per point, one value per parameter).
    pub points: Vec<Vec<toml::Value>>,
    base: Scenario,
    times: Vec<f64>,
}

/// A value as a `--set` takes it and as the table shows it.
fn show(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        toml::Value::Float(f) => format!("{f:?}"),
        other => other.to_string(),
    }
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// The unit of a scenario key (indices of arrays dropped: `pacemaker.0.radius_cm` →
/// `pacemaker.radius_cm`).
fn key_unit(key: &str) -> String {
    let plain: Vec<&str> = key
        .split('.')
        .filter(|p| p.parse::<usize>().is_err())
        .collect();
    let plain = plain.join(".");
    crate::scenario::keys::describe()
        .into_iter()
        .find(|d| d.key == plain)
        .map(|d| d.unit)
        .filter(|u| u != "—")
        .unwrap_or_default()
}

impl Sweep {
    /// Read a sweep file, apply `sets` to it (`key.path=value` of the sweep file) and plan it
    /// into `out`; the sweep's name defaults to the file's stem.
    pub fn read(path: &Path, sets: &[String], out: &Path) -> Result<Self, SweepError> {
        let text = std::fs::read_to_string(path).map_err(|e| SweepError::Parse {
            source_name: path.display().to_string(),
            msg: format!("cannot read it: {e}"),
        })?;
        let mut spec = Spec::with_overrides(&text, &path.display().to_string(), sets)?;
        if spec.name.is_none() {
            spec.name = path.file_stem().map(|s| s.to_string_lossy().into_owned());
        }
        let dir = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d,
            _ => Path::new("."),
        };
        Self::plan(spec, dir, out)
    }

    /// Plan `spec` (whose relative paths are relative to `dir`) into `out`: the design's
    /// points, every point's scenario validated, the outputs' names checked. Writes nothing.
    pub fn plan(mut spec: Spec, dir: &Path, out: &Path) -> Result<Self, SweepError> {
        spec.check()?;
        let mut base = match (&spec.base.scenario, &spec.base.file) {
            (Some(name), _) => {
                let mut s = Scenario::builtin(name, &spec.base.set)?;
                s.resolve_paths(Path::new("."));
                s
            }
            (None, Some(file)) => {
                let path = if file.is_absolute() {
                    file.clone()
                } else {
                    dir.join(file)
                };
                let path = std::path::absolute(&path).unwrap_or(path);
                let text = std::fs::read_to_string(&path).map_err(|e| {
                    bad("base.file", path.display(), &format!("cannot read it: {e}"))
                })?;
                let mut s =
                    Scenario::from_toml(&text, Some(&path.display().to_string()), &spec.base.set)?;
                s.resolve_paths(path.parent().unwrap_or(Path::new(".")));
                spec.base.file = Some(path);
                s
            }
            (None, None) => unreachable!("checked"),
        };
        base = base.resolved()?;
        let parameters: Vec<Parameter> = spec
            .parameters
            .iter()
            .map(|p| Parameter {
                key: p.key.clone(),
                unit: key_unit(&p.key),
            })
            .collect();
        let points = design_points(&spec);
        let times = if spec.output_times_s.is_empty() {
            crate::converge::default_times(&base)
        } else {
            spec.output_times_s.clone()
        };
        let sweep = Self {
            name: spec.name.clone().unwrap_or_else(|| "sweep".into()),
            spec,
            out: out.to_path_buf(),
            parameters,
            points,
            base,
            times,
        };
        let layers: Vec<&str> = sweep
            .base
            .electro
            .as_ref()
            .map(|e| e.layers.iter().map(|k| k.name()).collect())
            .unwrap_or_default();
        let regions = sweep.base.reference_surface()?.region_names;
        sweep.check_outputs(&regions, &layers)?;
        for i in 0..sweep.points.len() {
            sweep.scenario(i).map_err(|source| SweepError::Point {
                point: i,
                overrides: sweep.overrides(i).join(" "),
                source,
            })?;
        }
        // Last, as it is the slowest: the base builds everything a run builds.
        crate::run::check(&sweep.base).map_err(|e| SweepError::Run(Box::new(e)))?;
        Ok(sweep)
    }

    /// The requested outputs' names, checked against what a run of the base scenario reports
    /// (its regions, its electrical layers, its probes, the activated-area times).
    fn check_outputs(&self, regions: &[String], layers: &[&str]) -> Result<(), SweepError> {
        let coupled = self.base.time.mode == TimeMode::Electromechanical;
        let prefix = if coupled { "max_over_run" } else { "max" };
        let probes: Vec<&str> = self.base.probes.iter().map(|p| p.name.as_str()).collect();
        let times: Vec<String> = self.times.iter().map(|t| format!("{t:.1}")).collect();
        let list = |v: &[&str]| {
            if v.is_empty() {
                "(none in this scenario)".to_string()
            } else {
                v.join(", ")
            }
        };
        for (i, name) in self.spec.outputs.iter().enumerate() {
            let key = format!("outputs[{i}]");
            if name == "volume" {
                continue;
            }
            if let Some(rest) = name.strip_prefix("activated_area.") {
                let (layer, t) = rest.split_once('@').unwrap_or((rest, ""));
                let t = t.strip_suffix('s').unwrap_or("");
                if !layers.contains(&layer) || !times.iter().any(|x| x == t) {
                    return Err(bad(
                        key,
                        name,
                        &format!(
                            "an activated area is activated_area.<layer>@<t>s with a layer of {} and a time of output_times_s written with one decimal ({})",
                            list(layers),
                            times.iter().map(|t| format!("{t}s")).collect::<Vec<_>>().join(", ")
                        ),
                    ));
                }
                continue;
            }
            if let Some(rest) = name.strip_prefix("activation.") {
                let ok = rest
                    .rsplit_once('.')
                    .is_some_and(|(p, l)| probes.contains(&p) && layers.contains(&l));
                if !ok {
                    return Err(bad(
                        key,
                        name,
                        &format!(
                            "an activation time is activation.<probe>.<layer> with a probe of {} and a layer of {}",
                            list(&probes),
                            list(layers)
                        ),
                    ));
                }
                continue;
            }
            let mut parts = name.splitn(3, '.');
            let (p, field, region) = (parts.next(), parts.next(), parts.next());
            let allowed = format!(
                "an output is volume, activated_area.<layer>@<t>s, activation.<probe>.<layer> or {prefix}.<field>.<region> with a field of {} and a region of (all), {}",
                crate::converge::MAX_FIELDS.join(", "),
                regions.join(", ")
            );
            let ok = p == Some(prefix)
                && field.is_some_and(|f| crate::converge::MAX_FIELDS.contains(&f))
                && region.is_some_and(|r| r == "(all)" || regions.iter().any(|n| n == r));
            if !ok {
                return Err(bad(key, name, &allowed));
            }
        }
        Ok(())
    }

    /// The number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether the sweep has no points (never: a planned sweep has at least one).
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Point `i`'s overrides of the base scenario (`key=value`).
    pub fn overrides(&self, i: usize) -> Vec<String> {
        self.parameters
            .iter()
            .zip(&self.points[i])
            .map(|(p, v)| match v {
                toml::Value::String(s) => format!("{}={}", p.key, toml::Value::String(s.clone())),
                other => format!("{}={}", p.key, show(other)),
            })
            .collect()
    }

    /// Point `i`'s scenario.
    pub fn scenario(&self, i: usize) -> Result<Scenario, ScenarioError> {
        self.base.with_overrides(&self.overrides(i))?.resolved()
    }

    /// Point `i`'s folder.
    pub fn point_dir(&self, i: usize) -> PathBuf {
        let width = (self.len().max(2) - 1).to_string().len();
        self.out.join("points").join(format!("p{i:0width$}"))
    }

    /// Create and lock the sweep folder and write `sweep.toml` and `design.csv`. A folder
    /// that holds another sweep (a different `sweep.toml`) is refused unless `fresh`, which
    /// empties its `points/` first.
    pub fn prepare(&self, fresh: bool) -> Result<OutputLock, SweepError> {
        crate::output::prepare_output_dir(&self.out)?;
        let lock = OutputLock::acquire(&self.out)?;
        let spec_path = self.out.join("sweep.toml");
        let text = toml::to_string_pretty(&self.spec).map_err(|e| SweepError::Parse {
            source_name: spec_path.display().to_string(),
            msg: e.to_string(),
        })?;
        if let Ok(earlier) = std::fs::read_to_string(&spec_path) {
            let same = Spec::from_toml(&earlier, "").is_ok_and(|s| s.same_runs(&self.spec));
            if !same && !fresh {
                return Err(bad(
                    "--out",
                    self.out.display(),
                    "holds a sweep of other runs (its sweep.toml has another base, design or parameters): give another folder, or --fresh to run this one there from scratch",
                ));
            }
        }
        if fresh {
            let points = self.out.join("points");
            if points.exists() {
                std::fs::remove_dir_all(&points).map_err(|e| OutputError::io(&points, e))?;
            }
        }
        write_atomic(&spec_path, text.as_bytes())?;
        write_atomic(&self.out.join("design.csv"), self.design_csv().as_bytes())?;
        Ok(lock)
    }

    fn header(&self) -> String {
        let mut s = String::from("point");
        for p in &self.parameters {
            s += ",";
            s += &csv_field(&labelled(&p.key, &p.unit));
        }
        s
    }

    /// `design.csv`: the points' parameter values.
    pub fn design_csv(&self) -> String {
        let mut s = self.header() + "\n";
        for (i, row) in self.points.iter().enumerate() {
            s += &i.to_string();
            for v in row {
                s += ",";
                s += &csv_field(&show(v));
            }
            s += "\n";
        }
        s
    }

    /// The run of point `i` recorded in its folder, with its summary when it wrote one:
    /// `None` when the folder holds no run of the point's scenario by this version.
    pub fn recorded(&self, i: usize) -> Option<(Outcome, Option<Summary>)> {
        let dir = self.point_dir(i);
        let scn = self.scenario(i).ok()?;
        let summary = crate::run::earlier_run(&scn, &dir);
        let finished = summary.as_ref().is_some_and(|s| {
            matches!(
                s.status,
                Status::Complete | Status::Failed | Status::Incomplete
            )
        });
        if let Some(s) = summary.filter(|_| finished || !dir.join(REFUSED_FILE).exists()) {
            let status = match s.status {
                // A run killed without a word left `running`: it was interrupted.
                Status::Running => Status::Interrupted,
                other => other,
            };
            return Some((
                Outcome {
                    status,
                    reason: s.reason.clone(),
                    wall_s: s.wall_s,
                },
                Some(s),
            ));
        }
        #[derive(Deserialize)]
        struct Refused {
            scenario: String,
            gastrosim_version: String,
            #[serde(flatten)]
            outcome: Outcome,
        }
        let text = std::fs::read_to_string(dir.join(REFUSED_FILE)).ok()?;
        let r: Refused = serde_json::from_str(&text).ok()?;
        (r.scenario == scn.to_toml() && r.gastrosim_version == env!("CARGO_PKG_VERSION"))
            .then_some((r.outcome, None))
    }

    /// The points that still need running: those without a finished run (and the failed
    /// ones when `retry_failed`).
    pub fn todo(&self, retry_failed: bool) -> Vec<usize> {
        (0..self.len())
            .filter(|&i| match self.recorded(i) {
                Some((o, _)) => !o.finished() || (retry_failed && o.status != Status::Complete),
                None => true,
            })
            .collect()
    }

    /// Run point `i` into its folder (continuing an interrupted run from its checkpoint), and
    /// say how it ended. Never an error: a refusal or a failure is the point's outcome.
    pub fn run_point(&self, i: usize, opts: &RunOptions) -> Outcome {
        let dir = self.point_dir(i);
        let _ = std::fs::remove_file(dir.join(REFUSED_FILE));
        let start = std::time::Instant::now();
        let mut silent = crate::run::Silent;
        let resumable = matches!(self.recorded(i), Some((o, _)) if o.status == Status::Interrupted)
            && dir.join(crate::run::CHECKPOINT_FILE).exists();
        // A panic is a bug of ours, not of the point; it must not take the sweep with it.
        let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            match self.scenario(i) {
                Err(e) => Err(RunError::Scenario(e)),
                Ok(_) if resumable => crate::run::resume(&dir, &mut silent, opts),
                Ok(scn) => crate::run::run_with(&scn, &dir, &mut silent, opts),
            }
        }))
        .unwrap_or_else(|panic| {
            let why = panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default();
            Err(RunError::Failed {
                message: format!("the run panicked (a bug of gastrosim; please report it): {why}"),
                summary_written: false,
                source: None,
            })
        });
        let wall_s = start.elapsed().as_secs_f64();
        match result {
            Ok(o) => Outcome {
                status: o.summary.status,
                reason: o.summary.reason,
                wall_s,
            },
            Err(e) => {
                let status = match &e {
                    RunError::Incomplete(_) => Status::Incomplete,
                    RunError::Interrupted(_) => Status::Interrupted,
                    _ => Status::Failed,
                };
                let outcome = Outcome {
                    status,
                    reason: Some(e.to_string()),
                    wall_s,
                };
                // A run that refused its input (or panicked) left no finished summary: say
                // why in the folder.
                let summarised = self
                    .recorded(i)
                    .is_some_and(|(o, s)| s.is_some() && o.finished());
                if !summarised && status != Status::Interrupted {
                    let record = serde_json::json!({
                        "overrides": self.overrides(i),
                        "scenario": self.scenario(i).map(|s| s.to_toml()).unwrap_or_default(),
                        "gastrosim_version": env!("CARGO_PKG_VERSION"),
                        "status": outcome.status,
                        "reason": outcome.reason,
                        "wall_s": outcome.wall_s,
                    });
                    let _ = std::fs::create_dir_all(&dir);
                    let _ = write_atomic(
                        &dir.join(REFUSED_FILE),
                        serde_json::to_string_pretty(&record)
                            .unwrap_or_default()
                            .as_bytes(),
                    );
                }
                outcome
            }
        }
    }

    /// Collect every point's recorded run into the table and, for a Saltelli design, the
    /// Sobol indices; write `table.csv`, `sweep.json` and `sensitivity.csv`.
    pub fn finish(&self) -> Result<Report, SweepError> {
        let mut rows = Vec::with_capacity(self.len());
        for i in 0..self.len() {
            let recorded = self.recorded(i);
            let state = match &recorded {
                Some((o, _)) => o.status.name(),
                None => "pending",
            };
            let (outcome, summary) = match recorded {
                Some((o, s)) => (Some(o), s),
                None => (None, None),
            };
            // Only a complete run's outputs are results; the others' are left empty.
            let complete = outcome
                .as_ref()
                .is_some_and(|o| o.status == Status::Complete);
            let metrics = summary
                .as_ref()
                .filter(|_| complete)
                .map(|s| crate::converge::metrics(s, &self.times))
                .unwrap_or_default();
            rows.push(Row {
                point: i,
                overrides: self.overrides(i),
                state,
                reason: outcome.as_ref().and_then(|o| o.reason.clone()),
                wall_s: outcome.as_ref().map_or(0.0, |o| o.wall_s),
                outcome,
                metrics: metrics.into_iter().map(|m| (m.name.clone(), m)).collect(),
            });
        }
        let outputs = self.columns(&rows);
        let sensitivity = if self.spec.design.kind == Kind::Saltelli {
            self.sensitivity(&rows, &outputs)
        } else {
            Vec::new()
        };
        let report = Report {
            name: self.name.clone(),
            status: sweep_status(&rows),
            design: self.spec.design.kind,
            points: rows.len(),
            complete: count(&rows, |o| o.status == Status::Complete),
            failed: count(&rows, |o| o.finished() && o.status != Status::Complete),
            unfinished: rows
                .iter()
                .filter(|r| !r.outcome.as_ref().is_some_and(Outcome::finished))
                .count(),
            parameters: self.parameters.clone(),
            outputs,
            rows,
            sensitivity,
        };
        write_atomic(
            &self.out.join("table.csv"),
            report.table_csv(self).as_bytes(),
        )?;
        write_atomic(
            &self.out.join("sweep.json"),
            serde_json::to_string_pretty(&report)
                .unwrap_or_default()
                .as_bytes(),
        )?;
        if self.spec.design.kind == Kind::Saltelli {
            write_atomic(
                &self.out.join("sensitivity.csv"),
                report.sensitivity_csv().as_bytes(),
            )?;
        }
        Ok(report)
    }

    /// The table's output columns: the requested ones, or (by default) the volume, the
    /// activated areas, the activation times and the whole surface's largest values, in the
    /// order the points first report them.
    fn columns(&self, rows: &[Row]) -> Vec<OutputColumn> {
        let mut cols: Vec<OutputColumn> = Vec::new();
        let unit_of = |name: &str| {
            rows.iter()
                .find_map(|r| r.metrics.get(name).map(|m| m.unit.clone()))
                .unwrap_or_default()
        };
        if !self.spec.outputs.is_empty() {
            for name in &self.spec.outputs {
                cols.push(OutputColumn {
                    name: name.clone(),
                    unit: unit_of(name),
                });
            }
            return cols;
        }
        let chosen = |n: &str| {
            n == "volume"
                || n.starts_with("activated_area.")
                || n.starts_with("activation.")
                || n.ends_with(".(all)")
        };
        for r in rows {
            let mut names: Vec<&Metric> = r.metrics.values().filter(|m| chosen(&m.name)).collect();
            names.sort_by_key(|m| default_rank(&m.name));
            for m in names {
                if !cols.iter().any(|c| c.name == m.name) {
                    cols.push(OutputColumn {
                        name: m.name.clone(),
                        unit: m.unit.clone(),
                    });
                }
            }
        }
        cols
    }

    fn sensitivity(&self, rows: &[Row], outputs: &[OutputColumn]) -> Vec<Sensitivity> {
        let k = self.parameters.len();
        outputs
            .iter()
            .map(|c| {
                let y: Vec<Option<f64>> = rows
                    .iter()
                    .map(|r| {
                        r.complete()
                            .then(|| r.metrics.get(&c.name).map(|m| m.value))
                            .flatten()
                    })
                    .collect();
                let missing = y.iter().filter(|v| v.is_none()).count();
                if missing > 0 {
                    return Sensitivity {
                        output: c.name.clone(),
                        indices: BTreeMap::new(),
                        reason: Some(format!(
                            "{missing} of {} points have no complete value: the estimators need every point",
                            y.len()
                        )),
                    };
                }
                let y: Vec<f64> = y.into_iter().flatten().collect();
                match indices::sobol_indices(&y, k, self.spec.design.resamples, self.spec.design.seed) {
                    Some(ind) => Sensitivity {
                        output: c.name.clone(),
                        indices: self
                            .parameters
                            .iter()
                            .map(|p| p.key.clone())
                            .zip(ind)
                            .collect(),
                        reason: None,
                    },
                    None => Sensitivity {
                        output: c.name.clone(),
                        indices: BTreeMap::new(),
                        reason: Some("the output does not vary over the points".into()),
                    },
                }
            })
            .collect()
    }
}

fn labelled(name: &str, unit: &str) -> String {
    if unit.is_empty() {
        name.to_string()
    } else {
        format!("{name} ({unit})")
    }
}

/// The default columns' order: the volume, the activated areas, the activation times, the
/// largest values.
fn default_rank(name: &str) -> (u8, String) {
    let rank = if name == "volume" {
        0
    } else if name.starts_with("activated_area.") {
        1
    } else if name.starts_with("activation.") {
        2
    } else {
        3
    };
    (rank, name.to_string())
}

fn count(rows: &[Row], f: impl Fn(&Outcome) -> bool) -> usize {
    rows.iter()
        .filter(|r| r.outcome.as_ref().is_some_and(&f))
        .count()
}

fn sweep_status(rows: &[Row]) -> &'static str {
    if rows
        .iter()
        .any(|r| !r.outcome.as_ref().is_some_and(Outcome::finished))
    {
        "incomplete"
    } else if rows.iter().all(Row::complete) {
        "complete"
    } else {
        "complete-with-failed-points"
    }
}

/// The design points from the sweep file.
fn design_points(spec: &Spec) -> Vec<Vec<toml::Value>> {
    let k = spec.parameters.len();
    let values = |p: &spec::ParameterSpec| p.values.clone().unwrap_or_default();
    let ranges: Vec<design::Range> = spec
        .parameters
        .iter()
        .map(|p| design::Range {
            min: p.min.unwrap_or(0.0),
            max: p.max.unwrap_or(1.0),
            scale: p.scale,
        })
        .collect();
    let samples = spec.design.samples.unwrap_or(0);
    let unit = match spec.design.kind {
        Kind::List => {
            let n = spec.parameters[0].values.as_ref().map_or(0, Vec::len);
            return (0..n)
                .map(|j| {
                    spec.parameters
                        .iter()
                        .map(|p| values(p)[j].clone())
                        .collect()
                })
                .collect();
        }
        Kind::Grid => return design::grid(&spec.parameters.iter().map(values).collect::<Vec<_>>()),
        Kind::LatinHypercube => design::latin_hypercube(samples, k, spec.design.seed),
        Kind::Sobol => design::sobol_points(samples, k),
        Kind::Saltelli => design::saltelli(samples, k),
    };
    unit.iter()
        .map(|u| {
            u.iter()
                .zip(&ranges)
                .map(|(&u, r)| toml::Value::Float(r.at(u)))
                .collect()
        })
        .collect()
}

/// One point of a finished sweep.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// The point.
    pub point: usize,
    /// Its overrides.
    pub overrides: Vec<String>,
    /// `complete`, `failed`, `incomplete`, `interrupted` (or killed), or `pending` (never
    /// started).
    pub state: &'static str,
    /// How its run ended (`None`: pending).
    #[serde(skip)]
    pub outcome: Option<Outcome>,
    /// Why it is not complete.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// Wall time of its run (s).
    pub wall_s: f64,
    /// Its outputs (a complete point's: every output its summary gives).
    #[serde(skip)]
    pub metrics: BTreeMap<String, Metric>,
}

impl Row {
    /// Whether its run is complete.
    pub fn complete(&self) -> bool {
        self.outcome
            .as_ref()
            .is_some_and(|o| o.status == Status::Complete)
    }
}

/// An output column.
#[derive(Debug, Clone, Serialize)]
pub struct OutputColumn {
    /// Name (as `gastrosim converge` names it).
    pub name: String,
    /// Unit.
    pub unit: String,
}

/// The Sobol indices of one output.
#[derive(Debug, Clone, Serialize)]
pub struct Sensitivity {
    /// The output.
    pub output: String,
    /// Per parameter key.
    pub indices: BTreeMap<String, indices::Indices>,
    /// Why there are none.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
}

/// A sweep's result (`sweep.json`).
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// The sweep's name.
    pub name: String,
    /// `complete`, `complete-with-failed-points` or `incomplete` (some points not run or
    /// interrupted: run the sweep again to finish them).
    pub status: &'static str,
    /// The design.
    pub design: Kind,
    /// Number of points.
    pub points: usize,
    /// Points complete.
    pub complete: usize,
    /// Points that failed or stopped at a limit (recorded, not rerun).
    pub failed: usize,
    /// Points not run yet or interrupted.
    pub unfinished: usize,
    /// The parameters.
    pub parameters: Vec<Parameter>,
    /// The output columns.
    pub outputs: Vec<OutputColumn>,
    /// Every point.
    pub rows: Vec<Row>,
    /// The Sobol indices (Saltelli designs).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub sensitivity: Vec<Sensitivity>,
}

impl Report {
    /// `table.csv`: one row per point (its parameters, status, outputs and reason); no wall
    /// times, so that the same sweep gives the same bytes however it was run.
    pub fn table_csv(&self, sweep: &Sweep) -> String {
        let mut s = sweep.header() + ",status";
        for c in &self.outputs {
            s += ",";
            s += &csv_field(&labelled(&c.name, &c.unit));
        }
        s += ",reason\n";
        for (r, values) in self.rows.iter().zip(&sweep.points) {
            s += &r.point.to_string();
            for v in values {
                s += ",";
                s += &csv_field(&show(v));
            }
            s += ",";
            s += r.state;
            for c in &self.outputs {
                s += ",";
                if let Some(m) = r.metrics.get(&c.name) {
                    s += &format!("{}", m.value);
                }
            }
            s += ",";
            s += &csv_field(r.reason.as_deref().unwrap_or(""));
            s += "\n";
        }
        s
    }

    /// `sensitivity.csv`: one row per output and parameter.
    pub fn sensitivity_csv(&self) -> String {
        let mut s = String::from(
            "output,parameter,first_order,first_order_low,first_order_high,total,total_low,total_high,reason\n",
        );
        for e in &self.sensitivity {
            if e.indices.is_empty() {
                s += &format!(
                    "{},,,,,,,,{}\n",
                    csv_field(&e.output),
                    csv_field(e.reason.as_deref().unwrap_or(""))
                );
            }
            for p in &self.parameters {
                if let Some(i) = e.indices.get(&p.key) {
                    s += &format!(
                        "{},{},{},{},{},{},{},{},\n",
                        csv_field(&e.output),
                        csv_field(&p.key),
                        i.first,
                        i.first_ci[0],
                        i.first_ci[1],
                        i.total,
                        i.total_ci[0],
                        i.total_ci[1]
                    );
                }
            }
        }
        s
    }
}

/// Run the points `todo` of `sweep` on `workers` local workers of `threads` threads each,
/// handing each worker the next point as it becomes free; `on_done` hears of every point as
/// it ends. Stops handing out points once `opts.interrupt` is raised.
pub fn run_local(
    sweep: &Sweep,
    todo: &[usize],
    workers: usize,
    threads: usize,
    opts: &RunOptions,
    on_done: &mut dyn FnMut(usize, &Outcome),
) {
    use std::sync::atomic::{AtomicUsize, Ordering};
    let next = AtomicUsize::new(0);
    let (tx, rx) = std::sync::mpsc::channel::<(usize, Outcome)>();
    let interrupted = || {
        opts.interrupt
            .as_ref()
            .is_some_and(|i| i.raised().is_some())
    };
    std::thread::scope(|s| {
        for _ in 0..workers.clamp(1, todo.len().max(1)) {
            let tx = tx.clone();
            let next = &next;
            s.spawn(move || {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads.max(1))
                    .build();
                loop {
                    if interrupted() {
                        break;
                    }
                    let k = next.fetch_add(1, Ordering::SeqCst);
                    let Some(&i) = todo.get(k) else { break };
                    let outcome = match &pool {
                        Ok(p) => p.install(|| sweep.run_point(i, opts)),
                        Err(_) => sweep.run_point(i, opts),
                    };
                    if tx.send((i, outcome)).is_err() {
                        break;
                    }
                }
            });
        }
        drop(tx);
        for (i, o) in rx {
            on_done(i, &o);
        }
    });
}

#[cfg(test)]
mod tests;
