//! Solution verification of a scenario (`gastrosim converge`): the scenario run at 2–3
//! levels refined in space (the grid) or in time (the steps), and, for each output, its
//! observed order of convergence and grid convergence index ([`gci`]), in the spirit of ASME
//! V&V 20.
//!
//! Levels are numbered from the scenario as given (level 0, the coarsest) to the finest.
//! Space refines `grid.around` and `grid.along` by the ratio (rounded to whole nodes; the
//! step measure is `h = 1/√(around × along)`, so the effective ratios are exact). Time
//! refines every step of the run by the ratio: `electro.dt_ms`, and the mechanics step
//! (`time.dt_s` when set, otherwise the safety factor of the automatic step,
//! `time.coupled_safety` for a coupled run and `time.safety` for a dynamic one). The
//! electrical grid refines `grid.electro_refinement` only (an integer ratio; a coupled run's
//! electrical layers on a finer grid of their own, the mechanics grid fixed), which separates
//! the electrical share of the space error from the mechanics' share. The mechanics grid
//! refines the mechanics grid at a fixed electrical grid: `grid.around × f`, `(grid.along −
//! 1) × f + 1` (the rings nest) and `grid.electro_refinement ÷ f`, so that every level runs
//! its electrical layers on the same grid; the coarsest level's refinement must be divisible
//! by `ratio^(levels − 1)`.
//!
//! The outputs of a level come from its `summary.json`: the final volume; the activated
//! area of each layer at the requested times; the activation time of each layer at each
//! probe; and, for every region and for the whole surface, the largest value over the run of
//! `T_c`, `Ta_c`, `Ta_l`, `lambda_c`, `lambda_l`, `phi_c`, `phi_l` (sampled every
//! `output.peaks_every_ms` in a coupled run; of the final state otherwise).

pub mod gci;

use crate::output::summary::Summary;
use crate::run::{Observer, RunError};
use crate::scenario::{Scenario, ScenarioError, TimeMode};
use crate::simulation::Status;
use gci::{estimate_bounded, Estimate};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// What is refined.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Axis {
    /// The grid.
    Space,
    /// The time steps.
    Time,
    /// The electrical layers' grid at a fixed mechanics grid (`grid.electro_refinement`).
    ElectricalGrid,
    /// The mechanics grid at a fixed electrical grid (`grid.around`, `grid.along` up and
    /// `grid.electro_refinement` down by the ratio).
    MechanicsGrid,
}

impl Axis {
    /// The formal order of the discretisation along this axis: second in space (the
    /// membrane and the surface operators), first in time (the multirate splitting of the
    /// coupled step).
    pub fn formal_order(self) -> f64 {
        match self {
            Axis::Space | Axis::ElectricalGrid | Axis::MechanicsGrid => 2.0,
            Axis::Time => 1.0,
        }
    }

    /// `space`, `time`, `electrical-grid` or `mechanics-grid`.
    pub fn name(self) -> &'static str {
        match self {
            Axis::Space => "space",
            Axis::Time => "time",
            Axis::ElectricalGrid => "electrical-grid",
            Axis::MechanicsGrid => "mechanics-grid",
        }
    }
}

/// A refinement study.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// What is refined.
    pub axis: Axis,
    /// Number of levels (2 or 3).
    pub levels: usize,
    /// Refinement ratio between levels (> 1).
    pub ratio: f64,
    /// Times (s) of the activated-area outputs; empty = `output.maps_at_s` and the end.
    pub times_s: Vec<f64>,
    /// Reuse a level whose folder already holds a complete run of the same resolved
    /// scenario by this gastrosim version (so that an interrupted or extended study does
    /// not repeat its finished levels).
    pub reuse: bool,
}

/// Why a study could not be set up or run (bad input: exit code 2).
#[derive(Debug, thiserror::Error)]
pub enum ConvergeError {
    /// A bad study option.
    #[error("{key} = {value}: {allowed}")]
    Plan {
        /// The option.
        key: &'static str,
        /// Its value.
        value: String,
        /// What is allowed.
        allowed: String,
    },
    /// The scenario (or one of its refined levels) is invalid.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// A level's run refused its input (before it started).
    #[error("level {level}: {source}")]
    Run {
        /// Level index.
        level: usize,
        /// The run's error.
        #[source]
        source: RunError,
    },
}

/// One refinement level.
#[derive(Debug, Clone, Serialize)]
pub struct Level {
    /// 0 = the scenario as given (the coarsest).
    pub index: usize,
    /// The overrides of this level (`key=value`, as `--set`).
    pub overrides: Vec<String>,
    /// The step measure `h` (relative; decreasing with the level).
    pub h: f64,
}

fn plan_error(key: &'static str, value: impl ToString, allowed: &str) -> ConvergeError {
    ConvergeError::Plan {
        key,
        value: value.to_string(),
        allowed: allowed.into(),
    }
}

/// The levels of `plan` for the (resolved) scenario `scn`.
pub fn levels(scn: &Scenario, plan: &Plan) -> Result<Vec<Level>, ConvergeError> {
    if !(2..=3).contains(&plan.levels) {
        return Err(plan_error("--levels", plan.levels, "must be 2 or 3"));
    }
    if !(plan.ratio.is_finite() && plan.ratio > 1.0 && plan.ratio <= 4.0) {
        return Err(plan_error("--ratio", plan.ratio, "must be in (1, 4]"));
    }
    let r = plan.ratio;
    let g = scn.resolved_grid()?;
    let r0 = scn.grid.electro_refinement.unwrap_or(1);
    if matches!(plan.axis, Axis::ElectricalGrid | Axis::MechanicsGrid) {
        let name = plan.axis.name();
        if r.fract() != 0.0 {
            return Err(plan_error(
                "--ratio",
                r,
                &format!("must be a whole number (2, 3 or 4) for --in {name}"),
            ));
        }
        if scn.time.mode != TimeMode::Electromechanical {
            return Err(plan_error(
                "--in",
                name,
                "refines a grid of an electromechanical run; this scenario is not one (use --in space)",
            ));
        }
    }
    if plan.axis == Axis::MechanicsGrid {
        let f = (r as usize).pow(plan.levels as u32 - 1);
        if !r0.is_multiple_of(f) {
            return Err(plan_error(
                "grid.electro_refinement",
                r0,
                &format!(
                    "must be divisible by ratio^(levels - 1) = {f} for --in mechanics-grid (the finest level's mechanics grid is the electrical grid; e.g. --set grid.electro_refinement={f})"
                ),
            ));
        }
    }
    let mut out = Vec::new();
    for k in 0..plan.levels {
        let f = r.powi(k as i32);
        let (overrides, h) = match plan.axis {
            Axis::Space => {
                let (n1, n2) = (g.n1, g.n2);
                let (m1, m2) = (
                    (n1 as f64 * f).round() as usize,
                    (n2 as f64 * f).round() as usize,
                );
                (
                    vec![format!("grid.around={m1}"), format!("grid.along={m2}")],
                    1.0 / ((m1 * m2) as f64).sqrt(),
                )
            }
            Axis::Time => time_overrides(scn, f)?,
            Axis::ElectricalGrid => {
                let e = r0 * f.round() as usize;
                (
                    vec![format!("grid.electro_refinement={e}")],
                    1.0 / (e as f64 * ((g.n1 * g.n2) as f64).sqrt()),
                )
            }
            Axis::MechanicsGrid => {
                let k = f.round() as usize;
                let (m1, m2) = (g.n1 * k, (g.n2 - 1) * k + 1);
                (
                    vec![
                        format!("grid.around={m1}"),
                        format!("grid.along={m2}"),
                        format!("grid.electro_refinement={}", r0 / k),
                    ],
                    1.0 / ((m1 * m2) as f64).sqrt(),
                )
            }
        };
        out.push(Level {
            index: k,
            overrides,
            h,
        });
    }
    if out
        .windows(2)
        .any(|w| w[1].h.partial_cmp(&w[0].h) != Some(std::cmp::Ordering::Less))
    {
        return Err(plan_error(
            "--ratio",
            r,
            "is too small for this grid: two levels round to the same number of nodes",
        ));
    }
    Ok(out)
}

/// The overrides that divide every step of `scn` by `f`, and the step measure (ms).
fn time_overrides(scn: &Scenario, f: f64) -> Result<(Vec<String>, f64), ConvergeError> {
    let t = &scn.time;
    let mut o = Vec::new();
    let electro_dt = scn.electro.as_ref().map(|e| e.dt_ms);
    if let Some(dt) = electro_dt {
        o.push(format!("electro.dt_ms={}", dt / f));
    }
    let mech = match t.mode {
        TimeMode::Relax => {
            return Err(plan_error(
                "--in",
                "time",
                "time.mode = relax has no physical time to refine (its clock is a pseudo-time); refine in space",
            ))
        }
        TimeMode::Frozen => None,
        TimeMode::Dynamic => Some(match t.dt_s {
            Some(dt) => format!("time.dt_s={}", dt / f),
            None => format!("time.safety={}", t.safety / f),
        }),
        TimeMode::Electromechanical => Some(match t.dt_s {
            Some(dt) => format!("time.dt_s={}", dt / f),
            None => format!("time.coupled_safety={}", t.coupled_safety / f),
        }),
    };
    o.extend(mech);
    let h = match (electro_dt, t.dt_s) {
        (Some(dt), _) => dt / f,
        (None, Some(dt)) => dt * 1e3 / f,
        (None, None) => 1.0 / f,
    };
    Ok((o, h))
}

/// One output of one level.
#[derive(Debug, Clone, PartialEq)]
pub struct Metric {
    /// Name, e.g. `activated_area.circular@0.8s`, `max_over_run.T_c.(all)`.
    pub name: String,
    /// Unit.
    pub unit: String,
    /// Value.
    pub value: f64,
}

/// The fields whose largest values are outputs.
pub const MAX_FIELDS: &[&str] = &[
    "T_c", "Ta_c", "Ta_l", "lambda_c", "lambda_l", "phi_c", "phi_l",
];

/// The outputs of a run from its summary; `times_s` are the activated-area times (s).
pub fn metrics(s: &Summary, times_s: &[f64]) -> Vec<Metric> {
    let mut m = vec![Metric {
        name: "volume".into(),
        unit: "mL".into(),
        value: s.volume_ml,
    }];
    if let Some(e) = &s.electro {
        let sampled = e
            .activated_area_by_time
            .get("t_s")
            .cloned()
            .unwrap_or_default();
        for (layer, by_time) in &e.activated_area_by_time {
            if layer == "t_s" {
                continue;
            }
            for &t in times_s {
                // The summary samples every 0.1 s; t = 0 is trivial.
                let k = sampled
                    .iter()
                    .position(|&ts| (ts - t).abs() < 0.05 && ts > 0.0);
                if let Some(&a) = k.and_then(|k| by_time.get(k)) {
                    m.push(Metric {
                        name: format!("activated_area.{layer}@{:.1}s", sampled[k.unwrap_or(0)]),
                        unit: "1".into(),
                        value: a,
                    });
                }
            }
        }
        for (probe, p) in &e.probes {
            for (layer, t) in &p.activation_s {
                if let Some(t) = t {
                    m.push(Metric {
                        name: format!("activation.{probe}.{layer}"),
                        unit: "s".into(),
                        value: *t,
                    });
                }
            }
        }
    }
    let (regions, prefix) = match &s.coupling {
        Some(c) => (&c.regions_over_run, "max_over_run"),
        None => (&s.regions, "max"),
    };
    for field in MAX_FIELDS {
        let unit = s
            .units
            .get(&format!("fields.{field}"))
            .cloned()
            .unwrap_or_default();
        let mut all = f64::NEG_INFINITY;
        for (region, stats) in regions {
            if let Some(st) = stats.get(*field) {
                all = all.max(st.max);
                m.push(Metric {
                    name: format!("{prefix}.{field}.{region}"),
                    unit: unit.clone(),
                    value: st.max,
                });
            }
        }
        if all.is_finite() {
            m.push(Metric {
                name: format!("{prefix}.{field}.(all)"),
                unit,
                value: all,
            });
        }
    }
    m
}

/// How a level's run ended.
#[derive(Debug, Clone, Serialize)]
pub struct LevelRun {
    /// The level.
    #[serde(flatten)]
    pub level: Level,
    /// Its status.
    pub status: Status,
    /// Why it is incomplete or failed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// Wall time (s) of the run (of the earlier run when reused).
    pub wall_s: f64,
    /// Whether an earlier, complete run of the same scenario was reused.
    pub reused: bool,
    /// Its output folder.
    pub out: PathBuf,
}

/// One output across the levels.
#[derive(Debug, Clone, Serialize)]
pub struct Output {
    /// Name.
    pub name: String,
    /// Unit.
    pub unit: String,
    /// Value per level (coarse to fine); `None` where the level has none (it failed, or the
    /// quantity did not occur, e.g. a probe that never activated).
    pub values: Vec<Option<f64>>,
    /// The refinement estimate, when every level has a value.
    pub estimate: Option<Estimate>,
}

/// A finished study.
#[derive(Debug, Clone, Serialize)]
pub struct Study {
    /// Scenario name.
    pub scenario: String,
    /// What was refined.
    pub axis: Axis,
    /// Refinement ratio.
    pub ratio: f64,
    /// The levels, coarse to fine, with how their runs ended.
    pub levels: Vec<LevelRun>,
    /// Every output.
    pub outputs: Vec<Output>,
}

impl Study {
    /// Whether every level completed.
    pub fn complete(&self) -> bool {
        self.levels.iter().all(|l| l.status == Status::Complete)
    }

    /// `converge.json`.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a study serialises")
    }

    /// `converge.csv`: one row per output.
    pub fn to_csv(&self) -> String {
        let n = self.levels.len();
        let mut s = String::from("output,unit");
        for k in 0..n {
            s += &format!(",level_{k}");
        }
        s += ",behaviour,order,extrapolated,gci_relative,gci_abs\n";
        let num = |v: Option<f64>| v.map_or(String::new(), |x| format!("{x:.10e}"));
        for o in &self.outputs {
            s += &format!("{},{}", o.name, o.unit);
            for v in &o.values {
                s += &format!(",{}", num(*v));
            }
            match &o.estimate {
                Some(e) => {
                    s += &format!(
                        ",{},{},{},{},{}\n",
                        serde_json::to_value(e.behaviour)
                            .ok()
                            .and_then(|v| v.as_str().map(String::from))
                            .unwrap_or_default(),
                        num(e.order),
                        num(e.extrapolated),
                        num(e.gci),
                        num(e.gci_abs)
                    )
                }
                None => s += ",,,,,\n",
            }
        }
        s
    }
}

/// The default activated-area times: `output.maps_at_s` and the end time (s).
pub fn default_times(scn: &Scenario) -> Vec<f64> {
    let mut t: Vec<f64> = scn
        .output
        .maps_at_s
        .iter()
        .copied()
        .filter(|&t| t <= scn.time.t_end_s)
        .collect();
    t.push(scn.time.t_end_s);
    t.sort_by(f64::total_cmp);
    t.dedup_by(|a, b| (*a - *b).abs() < 0.05);
    t
}

/// Run the study: every level into `out/<axis>-<k>`, then the estimates; writes
/// `out/converge.json` and `out/converge.csv`. A level that fails after it started is
/// recorded (its outputs are missing); a level that refuses its input is an error.
pub fn run_study(
    scn: &Scenario,
    plan: &Plan,
    out: &Path,
    obs: &mut dyn Observer,
) -> Result<Study, ConvergeError> {
    let resolved = scn.resolved()?;
    let lv = levels(&resolved, plan)?;
    let times = if plan.times_s.is_empty() {
        default_times(&resolved)
    } else {
        plan.times_s.clone()
    };
    // Every level's scenario is checked before any runs.
    let mut scenarios = Vec::new();
    for l in &lv {
        let s = resolved.with_overrides(&l.overrides)?;
        crate::run::check(&s).map_err(|source| ConvergeError::Run {
            level: l.index,
            source,
        })?;
        scenarios.push(s);
    }
    let mut runs = Vec::new();
    let mut per_level: Vec<BTreeMap<String, Metric>> = Vec::new();
    for (l, s) in lv.iter().zip(&scenarios) {
        let dir = out.join(format!("{}-{}", plan.axis.name(), l.index));
        obs.note(&format!(
            "level {} (levels 0–{}, {}): {}",
            l.index,
            lv.len() - 1,
            plan.axis.name(),
            l.overrides.join(" ")
        ));
        let start = std::time::Instant::now();
        if plan.reuse {
            if let Some(summary) = earlier_run(s, &dir) {
                obs.note(&format!(
                    "level {}: reusing the complete run in {} ({:.1} s wall)",
                    l.index,
                    dir.display(),
                    summary.wall_s
                ));
                runs.push(LevelRun {
                    level: l.clone(),
                    status: summary.status,
                    reason: None,
                    wall_s: summary.wall_s,
                    reused: true,
                    out: dir,
                });
                per_level.push(
                    metrics(&summary, &times)
                        .into_iter()
                        .map(|m| (m.name.clone(), m))
                        .collect(),
                );
                continue;
            }
        }
        let (status, reason, found) = match crate::run::run(s, &dir, obs) {
            Ok(o) => (
                o.summary.status,
                o.summary.reason.clone(),
                metrics(&o.summary, &times),
            ),
            Err(e @ (RunError::Failed { .. } | RunError::Incomplete(_))) => {
                (failed_status(&e), Some(e.to_string()), Vec::new())
            }
            Err(source) => {
                return Err(ConvergeError::Run {
                    level: l.index,
                    source,
                })
            }
        };
        runs.push(LevelRun {
            level: l.clone(),
            status,
            reason,
            wall_s: start.elapsed().as_secs_f64(),
            reused: false,
            out: dir,
        });
        per_level.push(found.into_iter().map(|m| (m.name.clone(), m)).collect());
    }
    let outputs = combine(&lv, &per_level, plan.axis.formal_order());
    let study = Study {
        scenario: resolved.name.clone(),
        axis: plan.axis,
        ratio: plan.ratio,
        levels: runs,
        outputs,
    };
    crate::output::write_atomic(&out.join("converge.json"), study.to_json().as_bytes()).map_err(
        |e| ConvergeError::Run {
            level: 0,
            source: RunError::Output(e),
        },
    )?;
    crate::output::write_atomic(&out.join("converge.csv"), study.to_csv().as_bytes()).map_err(
        |e| ConvergeError::Run {
            level: 0,
            source: RunError::Output(e),
        },
    )?;
    Ok(study)
}

/// The summary of an earlier, complete run of `s` in `dir` by this gastrosim version.
fn earlier_run(s: &Scenario, dir: &Path) -> Option<Summary> {
    crate::run::earlier_run(s, dir).filter(|summary| summary.status == Status::Complete)
}

fn failed_status(e: &RunError) -> Status {
    match e {
        RunError::Incomplete(_) => Status::Incomplete,
        _ => Status::Failed,
    }
}

/// The outputs across levels (in the order of the first level that has them) with their
/// estimates (fine to coarse).
fn combine(lv: &[Level], per_level: &[BTreeMap<String, Metric>], formal_order: f64) -> Vec<Output> {
    let mut names: Vec<(String, String)> = Vec::new();
    for m in per_level {
        for (name, metric) in m {
            if !names.iter().any(|(n, _)| n == name) {
                names.push((name.clone(), metric.unit.clone()));
            }
        }
    }
    let h: Vec<f64> = lv.iter().rev().map(|l| l.h).collect();
    names
        .into_iter()
        .map(|(name, unit)| {
            let values: Vec<Option<f64>> = per_level
                .iter()
                .map(|m| m.get(&name).map(|x| x.value))
                .collect();
            let estimate = if values.iter().all(Option::is_some) {
                let phi: Vec<f64> = values.iter().rev().map(|v| v.unwrap_or(f64::NAN)).collect();
                estimate_bounded(&h, &phi, formal_order)
            } else {
                None
            };
            Output {
                name,
                unit,
                values,
                estimate,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan(axis: Axis, ratio: f64) -> Plan {
        Plan {
            axis,
            levels: 3,
            ratio,
            times_s: Vec::new(),
            reuse: true,
        }
    }

    #[test]
    fn the_electrical_grid_axis_refines_only_the_electrical_grid() {
        let scn = Scenario::builtin(
            "electromechanical",
            &[
                "grid.around=20".into(),
                "grid.along=30".into(),
                "grid.electro_refinement=1".into(),
            ],
        )
        .unwrap();
        let lv = levels(&scn, &plan(Axis::ElectricalGrid, 2.0)).unwrap();
        let o: Vec<_> = lv.iter().map(|l| l.overrides.join(" ")).collect();
        assert_eq!(
            o,
            [
                "grid.electro_refinement=1",
                "grid.electro_refinement=2",
                "grid.electro_refinement=4"
            ]
        );
        // The step measure halves with each level.
        assert!((lv[0].h / lv[1].h - 2.0).abs() < 1e-12 && (lv[1].h / lv[2].h - 2.0).abs() < 1e-12);
        // From a refined scenario, the levels multiply its factor.
        let scn3 =
            Scenario::builtin("electromechanical", &["grid.electro_refinement=3".into()]).unwrap();
        let lv = levels(&scn3, &plan(Axis::ElectricalGrid, 2.0)).unwrap();
        assert_eq!(lv[2].overrides, ["grid.electro_refinement=12"]);
        // Whole ratios only, coupled runs only.
        let e = levels(&scn, &plan(Axis::ElectricalGrid, 1.5)).unwrap_err();
        assert!(e.to_string().contains("whole number"), "{e}");
        let waves = Scenario::builtin("waves", &[]).unwrap();
        let e = levels(&waves, &plan(Axis::ElectricalGrid, 2.0)).unwrap_err();
        assert!(e.to_string().contains("electromechanical"), "{e}");
    }

    #[test]
    fn the_mechanics_grid_axis_keeps_the_electrical_grid() {
        let scn = Scenario::builtin(
            "electromechanical",
            &[
                "grid.around=16".into(),
                "grid.along=17".into(),
                "grid.electro_refinement=4".into(),
            ],
        )
        .unwrap();
        let lv = levels(&scn, &plan(Axis::MechanicsGrid, 2.0)).unwrap();
        let o: Vec<_> = lv.iter().map(|l| l.overrides.join(" ")).collect();
        assert_eq!(
            o,
            [
                "grid.around=16 grid.along=17 grid.electro_refinement=4",
                "grid.around=32 grid.along=33 grid.electro_refinement=2",
                "grid.around=64 grid.along=65 grid.electro_refinement=1"
            ]
        );
        // Every level resolves to the same electrical grid.
        let grids: Vec<_> = lv
            .iter()
            .map(|l| {
                let s = scn.with_overrides(&l.overrides).unwrap();
                let g = s.resolved_grid().unwrap();
                let e = s.grid.electro_refinement.unwrap_or(1);
                (g.n1 * e, (g.n2 - 1) * e + 1)
            })
            .collect();
        assert_eq!(grids, [(64, 65); 3]);
        assert!(lv[0].h > lv[1].h && lv[1].h > lv[2].h);
        // The coarsest level's refinement must leave a whole factor on the finest.
        let scn2 =
            Scenario::builtin("electromechanical", &["grid.electro_refinement=2".into()]).unwrap();
        let e = levels(&scn2, &plan(Axis::MechanicsGrid, 2.0)).unwrap_err();
        assert!(e.to_string().contains("grid.electro_refinement = 2"), "{e}");
        let two = Plan {
            levels: 2,
            ..plan(Axis::MechanicsGrid, 2.0)
        };
        assert_eq!(
            levels(&scn2, &two).unwrap()[1].overrides[2],
            "grid.electro_refinement=1"
        );
        let e = levels(&scn, &plan(Axis::MechanicsGrid, 1.5)).unwrap_err();
        assert!(e.to_string().contains("whole number"), "{e}");
    }
}
