//! `summary.json`: what a run is (status, reason), how far it got, what it cost, and the
//! statistics of its fields. Built in one place ([`Summary::new`]) for every kind of run.

use super::tables::{FieldTables, Stats};
use crate::electro::{Cell, CellModel, PropagationScheme, Splitting, Tissue};
use crate::geometry::ReferenceSurface;
use crate::grid::Grid;
use crate::mechanics::Budget;
use crate::model::{ProbeSite, SummaryKey, SummaryScalars};
use crate::simulation::Status;
use crate::units;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Contents of `summary.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Summary {
    /// `complete`, `incomplete`, `failed`, `interrupted` or `running`.
    pub status: Status,
    /// Why the run is incomplete or failed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// Scenario name.
    pub scenario: String,
    /// The gastrosim version that made the run.
    #[serde(default)]
    pub gastrosim_version: String,
    /// Simulated end time (s).
    #[serde(rename = "t_end_s", alias = "t_end")]
    pub t_end: f64,
    /// Steps taken.
    pub steps: u64,
    /// Wall time (s).
    pub wall_s: f64,
    /// Node updates per wall second (nodes × layers × steps / wall time of the loop).
    pub node_steps_per_s: f64,
    /// Final pressure (kPa).
    #[serde(rename = "pressure_kPa", alias = "pressure_kpa")]
    pub pressure_kpa: f64,
    /// Final enclosed volume (mL), caps included.
    #[serde(rename = "volume_mL", alias = "volume_ml")]
    pub volume_ml: f64,
    /// Reference enclosed volume (mL).
    #[serde(rename = "reference_volume_mL", alias = "reference_volume_ml")]
    pub reference_volume_ml: f64,
    /// Reference-area fraction of wrinkled quadrature corners.
    pub wrinkled_fraction: f64,
    /// ‖net force‖ / ‖pressure force‖ on the free nodes at the end (null without a
    /// relaxation).
    pub equilibrium_residual: Option<f64>,
    /// Last time step (s).
    pub dt_s: f64,
    /// Last measured stability limit (s).
    pub stability_dt_s: f64,
    /// Grid `[around, along]`.
    pub grid: [usize; 2],
    /// Units of the entries.
    pub units: BTreeMap<String, String>,
    /// Field → min/mean/max (area-weighted mean).
    pub fields: BTreeMap<String, Stats>,
    /// Region → field → min/mean/max.
    pub regions: BTreeMap<String, BTreeMap<String, Stats>>,
    /// The electrical model's facts (absent without `[electro]`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub electro: Option<ElectroSummary>,
    /// The coupled model's facts (electromechanical runs only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub coupling: Option<CouplingSummary>,
}

/// Electrical facts in `summary.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ElectroSummary {
    /// Cell model.
    pub model: String,
    /// The electrical layers' grid `[around, along]`: the mechanics grid, or its refinement
    /// by `grid.electro_refinement` (absent from summaries before 0.3).
    #[serde(default)]
    pub grid: [usize; 2],
    /// Reaction step (ms).
    pub dt_ms: f64,
    /// Propagation scheme (`crank-nicolson`, `backward-euler`, `euler` or `rkl1`).
    pub propagation_scheme: PropagationScheme,
    /// Composition of reaction and propagation (`strang` or `godunov`).
    pub splitting: Splitting,
    /// Propagation operator applications per reaction step, per layer: Euler sub-steps, RKL1
    /// stages, or for the implicit schemes the mean over the run's solves (rounded up).
    pub substeps: BTreeMap<String, usize>,
    /// Implicit schemes: the most Krylov iterations of one solve, per layer.
    #[serde(skip_serializing_if = "BTreeMap::is_empty", default)]
    pub max_solver_iterations: BTreeMap<String, usize>,
    /// Implicit schemes: the preconditioner of the solves (absent for the explicit schemes
    /// and from summaries before 0.4).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub preconditioner: Option<crate::electro::Preconditioner>,
    /// Explicit propagation limit per layer (ms).
    pub propagation_limit_ms: BTreeMap<String, f64>,
    /// Activation threshold (mV, or 1 for Nagumo).
    pub activation_threshold: f64,
    /// Fraction of nodes activated, per layer.
    pub activated_fraction: BTreeMap<String, f64>,
    /// Fraction of the reference area activated by each time (from the activation maps):
    /// `t_s` every 0.1 s to the end of the run, and one list per layer.
    pub activated_area_by_time: BTreeMap<String, Vec<f64>>,
    /// Per probe: node and first activation time per layer (s; null if never).
    pub probes: BTreeMap<String, ProbeSummary>,
    /// What the run's activation says that the user must know: a layer whose pacemakers did
    /// not fire, or fired without a wave spreading from them.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
    /// The resolution advice measured before the run (one entry per paced layer and
    /// direction; [`crate::run::resolution`]); its warnings are also in `warnings`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub resolution: Vec<crate::run::resolution::Advice>,
    /// Per layer of the slow-wave cell: frequencies, speeds and the travel of a wave
    /// ([`super::slow_waves`]; absent for the other cells and from summaries of earlier builds).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub slow_waves: BTreeMap<String, super::slow_waves::SlowWaves>,
    /// Per electrode array: amplitudes, period, speed and direction of the waves it
    /// recorded ([`super::electrograms`]; absent without `[[electrodes]]`).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub electrodes: BTreeMap<String, super::electrograms::ArraySummary>,
}

/// One probe in the summary.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ProbeSummary {
    /// Grid node `[i, j]` (of the mechanics grid in a coupled run).
    pub node: [usize; 2],
    /// Node `[i, j]` of the electrical layers' own grid, where the activation times are
    /// taken, when they have one (`grid.electro_refinement` > 1 in a coupled run).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub electrical_node: Option<[usize; 2]>,
    /// Region name.
    pub region: String,
    /// Activation time per layer (s), null if the layer never activated there.
    pub activation_s: BTreeMap<String, Option<f64>>,
}

/// The coupled run's facts in `summary.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CouplingSummary {
    /// Relaxation steps of the inflation.
    pub inflation_steps: u64,
    /// Equilibrium residual reached by the inflation.
    pub inflation_residual: f64,
    /// Volume at the end of the inflation (mL).
    #[serde(rename = "inflated_volume_mL", alias = "inflated_volume_ml")]
    pub inflated_volume_ml: f64,
    /// Pressure at the end of the inflation (kPa).
    #[serde(rename = "inflated_pressure_kPa", alias = "inflated_pressure_kpa")]
    pub inflated_pressure_kpa: f64,
    /// Mechanics step (ms).
    pub dt_mech_ms: f64,
    /// Electrical steps per macro step (of `n_ep · dt_ep`).
    pub ep_steps_per_mech_step: usize,
    /// Mechanics steps per macro step at the end (more than 1 when the elastic limit is
    /// below one electrical step, or after halvings).
    pub mech_steps_per_macro_step: usize,
    /// Times the mechanics step was halved because the velocities were not resolved in
    /// time (`docs/model.md`, the coupled model); 0 in a resolved run.
    pub mech_step_halvings: u64,
    /// Measured elastic stability limit of the mechanics at the start (ms).
    pub mech_limit_ms: f64,
    /// Mechanics steps taken.
    pub mech_steps: u64,
    /// Largest active forces reached `[T^a_c, T^a_l]` (mN/cm).
    #[serde(rename = "max_active_mN_per_cm", alias = "max_active_mn_per_cm")]
    pub max_active_mn_per_cm: [f64; 2],
    /// Energy budget of the coupled phase (mN·cm).
    pub budget: Budget,
    /// Change of kinetic + elastic + pressure energy over the coupled phase (mN·cm).
    pub energy_change: f64,
    /// `|ΔE − W_active + D| / max(|W_active|, |D|, |ΔE|)`: the relative energy-balance residual.
    pub energy_balance_residual: f64,
    /// Per region and field: smallest minimum, largest maximum and mean of the means over
    /// the output times.
    pub regions_over_run: BTreeMap<String, BTreeMap<String, Stats>>,
}

/// Units of the coupling section's entries.
pub const COUPLING_UNITS: &[(&str, &str)] = &[
    ("coupling.dt_mech_ms", "ms"),
    ("coupling.mech_limit_ms", "ms"),
    ("coupling.inflated_volume_mL", "mL"),
    ("coupling.inflated_pressure_kPa", "kPa"),
    ("coupling.max_active_mN_per_cm", "mN/cm"),
    ("coupling.budget", "mN·cm (= 10 µJ)"),
    ("coupling.energy_change", "mN·cm"),
];

/// The name and unit of a summary entry.
fn key_unit(k: SummaryKey) -> (&'static str, &'static str) {
    match k {
        SummaryKey::TEnd => ("t_end_s", "s"),
        SummaryKey::Wall => ("wall_s", "s"),
        SummaryKey::NodeSteps => ("node_steps_per_s", "1/s"),
        SummaryKey::Pressure => ("pressure_kPa", "kPa"),
        SummaryKey::Volume => ("volume_mL", "mL"),
        SummaryKey::ReferenceVolume => ("reference_volume_mL", "mL"),
        SummaryKey::Wrinkled => ("wrinkled_fraction", "1"),
        SummaryKey::Residual => ("equilibrium_residual", "1"),
        SummaryKey::Dt => ("dt_s", "s"),
        SummaryKey::Stability => ("stability_dt_s", "s"),
    }
}

/// The facts of a run that do not come from the model.
#[derive(Debug, Clone)]
pub struct RunFacts {
    /// How it ended.
    pub status: Status,
    /// Why it is incomplete or failed.
    pub reason: Option<String>,
    /// Scenario name.
    pub scenario: String,
    /// Grid `[around, along]`.
    pub grid: [usize; 2],
    /// Wall time of the whole run (s).
    pub wall_s: f64,
    /// Node updates per second of the phase's loop.
    pub node_steps_per_s: f64,
}

impl RunFacts {
    /// The facts of a run of scenario `scenario` on `grid` started at `start`, now (no node
    /// updates counted yet: set `node_steps_per_s` for a loop that ran).
    pub fn now(
        status: Status,
        reason: Option<String>,
        scenario: &str,
        grid: crate::grid::Grid,
        start: std::time::Instant,
    ) -> Self {
        Self {
            status,
            reason,
            scenario: scenario.to_string(),
            grid: [grid.n1, grid.n2],
            wall_s: start.elapsed().as_secs_f64(),
            node_steps_per_s: 0.0,
        }
    }
}

impl Summary {
    /// The summary of a run whose model ended at time `t` (ms) after `steps` steps.
    pub fn new(
        run: RunFacts,
        t: f64,
        steps: u64,
        model: &SummaryScalars,
        tables: &FieldTables,
        electro: Option<ElectroSummary>,
        coupling: Option<CouplingSummary>,
    ) -> Self {
        let mut units: BTreeMap<String, String> = model
            .keys
            .iter()
            .map(|&k| key_unit(k))
            .chain(
                if coupling.is_some() {
                    COUPLING_UNITS
                } else {
                    &[]
                }
                .iter()
                .copied(),
            )
            .map(|(k, u)| (k.to_string(), u.to_string()))
            .collect();
        for (k, u) in &tables.units {
            units.insert(format!("fields.{k}"), u.clone());
        }
        Self {
            status: run.status,
            reason: run.reason,
            scenario: run.scenario,
            gastrosim_version: env!("CARGO_PKG_VERSION").to_string(),
            t_end: units::to_seconds(t),
            steps,
            wall_s: run.wall_s,
            node_steps_per_s: run.node_steps_per_s,
            pressure_kpa: units::to_kpa(model.pressure),
            volume_ml: model.volume / units::ML,
            reference_volume_ml: model.reference_volume / units::ML,
            wrinkled_fraction: model.wrinkled_fraction,
            equilibrium_residual: model.equilibrium_residual,
            dt_s: units::to_seconds(model.dt),
            stability_dt_s: units::to_seconds(model.stability_dt),
            grid: run.grid,
            units,
            fields: tables.fields.clone(),
            regions: tables.regions.clone(),
            electro,
            coupling,
        }
    }

    /// The summary of a run that stopped before its model existed (an inflation that did
    /// not converge or failed): no fields, NaN where nothing was measured.
    pub fn before_start(run: RunFacts, steps: u64, residual: f64) -> Self {
        Self {
            status: run.status,
            reason: run.reason,
            scenario: run.scenario,
            gastrosim_version: env!("CARGO_PKG_VERSION").to_string(),
            t_end: 0.0,
            steps,
            wall_s: run.wall_s,
            node_steps_per_s: 0.0,
            pressure_kpa: f64::NAN,
            volume_ml: f64::NAN,
            reference_volume_ml: f64::NAN,
            wrinkled_fraction: f64::NAN,
            equilibrium_residual: Some(residual),
            dt_s: 0.0,
            stability_dt_s: 0.0,
            grid: run.grid,
            units: BTreeMap::new(),
            fields: BTreeMap::new(),
            regions: BTreeMap::new(),
            electro: None,
            coupling: None,
        }
    }

    /// The summary of a run in progress (`status = running`) at time `t` (ms) after `steps`
    /// steps: what a killed run leaves behind.
    pub fn running(run: RunFacts, t: f64, steps: u64) -> Self {
        let mut s = Self::before_start(run, steps, f64::NAN);
        s.status = Status::Running;
        s.t_end = units::to_seconds(t);
        s.equilibrium_residual = None;
        s
    }

    /// The JSON text.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default()
    }
}

/// How long after its first pulse a pacemaker's wave must have spread before the run says
/// it did not (ms): a front at the slowest conduction of the built-in settings (≈ 1 cm/s)
/// crosses a few grid spacings in this time.
const SPREAD_WAIT_MS: f64 = 200.0;

/// How far (in grid spacings) from the stimulated nodes an activation must be to count as a
/// wave rather than the electrotonic spread around the pacemaker.
const SPREAD_HALO_SPACINGS: f64 = 3.0;

/// A layer whose pacemakers did not fire, or fired without a wave leaving them, once the run
/// has gone [`SPREAD_WAIT_MS`] past their first pulse.
fn spread_warnings(tissue: &Tissue<Cell>, surf: &ReferenceSurface) -> Vec<String> {
    let mut out = Vec::new();
    let spacing = surf.nodal_areas().iter().sum::<f64>().sqrt() / (surf.grid.nodes() as f64).sqrt();
    for (li, layer) in tissue.layers().iter().enumerate() {
        let mut stimulated = std::collections::BTreeSet::new();
        let mut first_end = f64::INFINITY;
        for p in tissue.pacemakers().iter().filter(|p| p.layer == li) {
            if p.train.count == 0 || p.train.amplitude == 0.0 {
                continue;
            }
            stimulated.extend(p.nodes.iter().copied());
            first_end = first_end.min(p.train.start + p.train.duration);
        }
        if stimulated.is_empty() || tissue.time() < first_end + SPREAD_WAIT_MS {
            continue;
        }
        let act = layer.activation_times();
        let activated = act.iter().filter(|a| !a.is_nan()).count();
        let name = layer.kind().name();
        // A wave has spread when a node more than a few grid spacings from every stimulated
        // node activated (electrotonic spread alone reaches the first rings around them).
        let halo = SPREAD_HALO_SPACINGS * spacing;
        let spread = act.iter().enumerate().any(|(k, a)| {
            !a.is_nan()
                && !stimulated.contains(&k)
                && stimulated
                    .iter()
                    .all(|&s| crate::vec3::norm(crate::vec3::sub(surf.x[k], surf.x[s])) > halo)
        });
        if activated == 0 {
            out.push(format!(
                "the {name} layer's pacemakers ({} nodes) did not fire: no node reached the activation threshold {:.2} (raise the pacemakers' amplitude_uA_per_cm2 or duration_ms)",
                stimulated.len(),
                tissue.threshold()
            ));
        } else if !spread {
            out.push(format!(
                "the {name} layer's pacemakers fired but no wave spread: {activated} nodes activated ({} stimulated), none farther than {SPREAD_HALO_SPACINGS} grid spacings (≈ {halo:.2} cm) from the pacemakers, {:.0} ms after the first pulse; the grid may be too coarse for this layer's front, or the pacemaker region too small to start one (docs/model.md, \"The §5.2 tissue setting\")",
                stimulated.len(),
                tissue.time() - first_end
            ));
        }
    }
    out
}

/// The electrical facts of a run: steps, limits, activated fractions and the probes'
/// activation times. `surf` is the tissue's surface; `probes` are named by their node of
/// `mechanics` (the run's grid), their activation times taken at their electrical node.
pub fn electro_summary(
    tissue: &Tissue<Cell>,
    probes: &[(String, ProbeSite)],
    surf: &ReferenceSurface,
    mechanics: Grid,
) -> ElectroSummary {
    let g = surf.grid;
    let name = |l: &crate::electro::Layer<Cell>| l.kind().name().to_string();
    let mut probe_summary = BTreeMap::new();
    for (probe, site) in probes {
        let (i, j) = mechanics.ij(site.node);
        let k = site.electrical;
        let electrical_node = (g != mechanics).then(|| {
            let (i, j) = g.ij(k);
            [i, j]
        });
        let activation_s = tissue
            .layers()
            .iter()
            .map(|l| {
                let a = l.activation_times()[k];
                (name(l), (!a.is_nan()).then(|| units::to_seconds(a)))
            })
            .collect();
        probe_summary.insert(
            probe.clone(),
            ProbeSummary {
                node: [i, j],
                electrical_node,
                region: surf.region_names[surf.region[k] as usize].clone(),
                activation_s,
            },
        );
    }
    let layers = tissue.layers();
    ElectroSummary {
        grid: [g.n1, g.n2],
        model: layers
            .first()
            .map(|l| l.model().name().to_string())
            .unwrap_or_default(),
        dt_ms: tissue.dt(),
        propagation_scheme: tissue.scheme(),
        splitting: tissue.splitting(),
        max_solver_iterations: layers
            .iter()
            .filter_map(|l| l.implicit().map(|s| (name(l), s.max_iterations())))
            .collect(),
        preconditioner: layers
            .iter()
            .find_map(|l| l.implicit().map(|s| s.preconditioner())),
        substeps: layers
            .iter()
            .zip(tissue.applications())
            .map(|(l, n)| (name(l), *n))
            .collect(),
        propagation_limit_ms: layers
            .iter()
            .map(|l| (name(l), l.propagation_dt_limit()))
            .collect(),
        activation_threshold: tissue.threshold(),
        activated_fraction: layers
            .iter()
            .map(|l| {
                let act = l.activation_times();
                let n = act.iter().filter(|a| !a.is_nan()).count();
                (name(l), n as f64 / g.nodes() as f64)
            })
            .collect(),
        activated_area_by_time: activated_area_by_time(tissue, surf),
        probes: probe_summary,
        warnings: spread_warnings(tissue, surf),
        resolution: Vec::new(),
        slow_waves: super::slow_waves::slow_waves(tissue, surf),
        electrodes: BTreeMap::new(),
    }
}

/// The area fraction (reference surface) of each layer whose activation time is ≤ t, for
/// t = 0, 0.1, 0.2 … s up to the tissue's time.
fn activated_area_by_time(
    tissue: &Tissue<Cell>,
    surf: &ReferenceSurface,
) -> BTreeMap<String, Vec<f64>> {
    let area = surf.nodal_areas();
    let total: f64 = area.iter().sum();
    let n = (units::to_seconds(tissue.time()) / 0.1 + 1e-9).floor() as usize;
    let times: Vec<f64> = (0..=n).map(|k| k as f64 * 0.1).collect();
    let mut out = BTreeMap::new();
    for l in tissue.layers() {
        let frac = times
            .iter()
            .map(|&t| {
                let t_ms = t * units::SECOND;
                l.activation_times()
                    .iter()
                    .zip(&area)
                    .filter(|(a, _)| **a <= t_ms)
                    .map(|(_, w)| w)
                    .sum::<f64>()
                    / total
            })
            .collect();
        out.insert(l.kind().name().to_string(), frac);
    }
    out.insert("t_s".into(), times);
    out
}

#[cfg(test)]
mod spread_tests {
    use crate::run::run;
    use crate::scenario::Scenario;
    use crate::simulation::Silent;

    fn warnings(extra: &[&str]) -> Vec<String> {
        let mut set: Vec<String> = ["grid.around=32", "grid.along=32", "time.t_end_s=0.3"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        set.extend(extra.iter().map(|s| s.to_string()));
        let scn = Scenario::builtin("waves", &set).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let out = run(&scn, dir.path(), &mut Silent).unwrap();
        // The resolution advice's warnings come first (32² is too coarse for three of the four
        // fronts; `run::resolution`, tested there): the rest are this test's.
        let w = out.summary.electro.unwrap().warnings;
        w.into_iter()
            .filter(|w| !w.starts_with("before the run: "))
            .collect()
    }

    #[test]
    #[ignore = "slow in debug (20–36 s): release-mode target"]
    fn a_run_says_when_pacemakers_did_not_fire_or_no_wave_spread() {
        assert!(warnings(&[]).is_empty(), "{:?}", warnings(&[]));
        let w = warnings(&[
            "pacemaker.0.amplitude_uA_per_cm2=0.001",
            "pacemaker.1.amplitude_uA_per_cm2=0.001",
        ]);
        assert_eq!(w.len(), 2, "{w:?}");
        assert!(w.iter().all(|w| w.contains("did not fire")), "{w:?}");
        let w = warnings(&[
            "pacemaker.0.radius_cm=0.3",
            "pacemaker.0.amplitude_uA_per_cm2=30",
            "pacemaker.1.radius_cm=0.3",
            "pacemaker.1.amplitude_uA_per_cm2=30",
        ]);
        assert!(
            !w.is_empty() && w.iter().all(|w| w.contains("fired but no wave spread")),
            "{w:?}"
        );
    }
}
