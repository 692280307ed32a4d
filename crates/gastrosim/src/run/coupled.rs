//! The driver of electromechanical runs (`time.mode = "electromechanical"`, paper §5.2):
//! inflation to static equilibrium (§5.1), then the coupled model of [`crate::coupling`] for
//! `time.t_end_s`, with frames, probes, per-region statistics over time and maps.

use super::electro::{electro_fields, electro_summary, write_frame, Probes};
use super::{mechanics_fields, Observer, Progress, RunError, RunOutcome, Status, Summary};
use crate::coupling::{CouplingError, Electromechanics};
use crate::electro::cell::CellModel;
use crate::mechanics::{NodeFields, PressureLaw};
use crate::output::summary::{Envelope, FieldTables, NamedField};
use crate::output::{vtk, write_atomic, write_maps, OutputError};
use crate::scenario::{PressureKind, Scenario};
use crate::simulation::Budget;
use crate::units;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

/// The coupled run's facts in `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct CouplingSummary {
    /// Relaxation steps of the inflation.
    pub inflation_steps: u64,
    /// Equilibrium residual reached by the inflation.
    pub inflation_residual: f64,
    /// Volume at the end of the inflation (mL).
    pub inflated_volume_ml: f64,
    /// Pressure at the end of the inflation (kPa).
    pub inflated_pressure_kpa: f64,
    /// Mechanics step (ms).
    pub dt_mech_ms: f64,
    /// Electrical steps per mechanics step.
    pub ep_steps_per_mech_step: usize,
    /// Measured elastic stability limit of the mechanics at the start (ms).
    pub mech_limit_ms: f64,
    /// Mechanics steps taken.
    pub mech_steps: u64,
    /// Largest active forces reached `[T^a_c, T^a_l]` (mN/cm).
    pub max_active_mn_per_cm: [f64; 2],
    /// Energy budget of the coupled phase (mN·cm).
    pub budget: Budget,
    /// Change of kinetic + elastic + pressure energy over the coupled phase (mN·cm).
    pub energy_change: f64,
    /// `|ΔE − W_active + D| / max(|W_active|, |D|, |ΔE|)`: the relative energy-balance residual.
    pub energy_balance_residual: f64,
    /// Per region and field: smallest minimum, largest maximum and mean of the means over
    /// the output times.
    pub regions_over_run: BTreeMap<String, BTreeMap<String, crate::output::summary::Stats>>,
}

fn active_fields(em: &Electromechanics) -> Vec<NamedField> {
    let ta = em.active_forces();
    vec![
        NamedField {
            name: "Ta_c",
            unit: "mN/cm",
            title: "Active force T^a_c (circular layer, per reference length)",
            values: ta.iter().map(|t| t[0]).collect(),
        },
        NamedField {
            name: "Ta_l",
            unit: "mN/cm",
            title: "Active force T^a_l (longitudinal layer, per reference length)",
            values: ta.iter().map(|t| t[1]).collect(),
        },
    ]
}

fn all_fields(
    em: &Electromechanics,
    surf: &crate::geometry::ReferenceSurface,
) -> (Vec<NamedField>, NodeFields) {
    let nf = em.sim.membrane.node_fields(&em.sim.x, Some(&em.sim.v));
    let mut f = mechanics_fields(&nf, surf, &em.sim.x);
    f.extend(electro_fields(&em.tissue));
    f.extend(active_fields(em));
    (f, nf)
}

/// Probe traces of the coupled run: per layer φ, Ca²⁺, T^a, and λ_c, λ_l, T_c, T_l.
struct CoupledProbes {
    inner: Probes,
    traces: crate::output::figures::Traces,
}

const TRACE_LABELS: [&str; 7] = [
    "φ_c (mV)",
    "φ_l (mV)",
    "[Ca²⁺]_c (µM)",
    "T^a_c (mN/cm)",
    "T^a_l (mN/cm)",
    "λ_c (1)",
    "T_c (mN/cm)",
];

impl CoupledProbes {
    fn new(names: Vec<(String, usize)>) -> Self {
        let mut header = String::from("t (s)");
        for (n, _) in &names {
            for s in ["c", "l"] {
                header.push_str(&format!(
                    ",{n}.phi_{s} (mV),{n}.ca_{s} (uM),{n}.Ta_{s} (mN/cm)"
                ));
            }
            header.push_str(&format!(
                ",{n}.lambda_c (1),{n}.lambda_l (1),{n}.T_c (mN/cm),{n}.T_l (mN/cm)"
            ));
        }
        header.push('\n');
        let traces = crate::output::figures::Traces::new(
            names.iter().map(|n| n.0.clone()).collect(),
            &TRACE_LABELS,
        );
        Self {
            inner: Probes {
                names,
                header,
                rows: String::new(),
            },
            traces,
        }
    }
    fn sample(&mut self, em: &Electromechanics) {
        use std::fmt::Write;
        if self.inner.names.is_empty() {
            return;
        }
        let nf = em.sim.membrane.node_fields(&em.sim.x, Some(&em.sim.v));
        let rows = &mut self.inner.rows;
        let _ = write!(rows, "{:.6}", units::to_seconds(em.t()));
        let ta = em.active_forces();
        self.traces.t.push(units::to_seconds(em.t()));
        let layer = |name: &str| em.tissue.layers.iter().find(|l| l.name == name);
        for (p, (_, k)) in self.inner.names.iter().enumerate() {
            let phi = |name: &str| layer(name).map_or(f64::NAN, |l| l.phi[*k]);
            let ca_c = layer("circular").map_or(f64::NAN, |l| {
                l.variable_index("ca")
                    .map_or(f64::NAN, |v| l.state_at(v, *k))
            });
            let vals = [
                phi("circular"),
                phi("longitudinal"),
                ca_c,
                ta[*k][0],
                ta[*k][1],
                nf.lambda_c[*k],
                nf.t_nom_c[*k],
            ];
            for (q, v) in vals.iter().enumerate() {
                self.traces.quantities[q].1[p].push(*v);
            }
        }
        for (_, k) in &self.inner.names {
            for (slot, name) in ["circular", "longitudinal"].iter().enumerate() {
                match em.tissue.layers.iter().find(|l| l.name == *name) {
                    Some(layer) => {
                        let ca = layer
                            .variable_index("ca")
                            .map_or(f64::NAN, |v| layer.state_at(v, *k));
                        let _ = write!(
                            rows,
                            ",{:.6e},{:.6e},{:.6e}",
                            layer.phi[*k], ca, ta[*k][slot]
                        );
                    }
                    None => {
                        let _ = write!(rows, ",,,{:.6e}", ta[*k][slot]);
                    }
                }
            }
            let _ = write!(
                rows,
                ",{:.6e},{:.6e},{:.6e},{:.6e}",
                nf.lambda_c[*k], nf.lambda_l[*k], nf.t_nom_c[*k], nf.t_nom_l[*k]
            );
        }
        rows.push('\n');
    }
}

fn regions_time_header() -> String {
    "t (s),region,field,unit,min,mean,max\n".into()
}

fn regions_time_rows(t_s: f64, t: &FieldTables, out: &mut String) {
    for (f, s) in &t.fields {
        let unit = t.units.get(f).map(String::as_str).unwrap_or("");
        out.push_str(&format!(
            "{t_s:.6},(all),{f},{unit},{:e},{:e},{:e}\n",
            s.min, s.mean, s.max
        ));
    }
    for (r, m) in &t.regions {
        for (f, s) in m {
            let unit = t.units.get(f).map(String::as_str).unwrap_or("");
            out.push_str(&format!(
                "{t_s:.6},{r},{f},{unit},{:e},{:e},{:e}\n",
                s.min, s.mean, s.max
            ));
        }
    }
}

/// The coupled model set up from a scenario: inflated, coupled, ready to step.
#[derive(Debug)]
pub struct CoupledSetup {
    /// The resolved scenario.
    pub resolved: Scenario,
    /// The reference surface.
    pub surf: crate::geometry::ReferenceSurface,
    /// The coupled model at t = 0 of the coupled phase.
    pub em: Electromechanics,
    /// Relaxation steps of the inflation.
    pub inflation_steps: u64,
    /// Residual reached by the inflation.
    pub inflation_residual: f64,
    /// Volume (cm³) and pressure (mN/cm²) at the end of the inflation.
    pub inflated: (f64, f64),
    /// Mechanical fields of the inflated state (the paper's Fig. 1).
    pub inflated_fields: Vec<NamedField>,
}

/// Why [`setup_coupled`] stopped: a hard error, or an inflation that did not converge
/// (with its summary facts: steps and residual).
#[derive(Debug)]
pub enum SetupFailure {
    /// Bad input or a failed inflation.
    Error(RunError),
    /// The inflation did not reach equilibrium within `time.max_steps`.
    NotInflated {
        /// Steps taken.
        steps: u64,
        /// Residual reached.
        residual: f64,
        /// One-line reason.
        reason: String,
    },
}

impl From<RunError> for SetupFailure {
    fn from(e: RunError) -> Self {
        SetupFailure::Error(e)
    }
}

impl From<crate::scenario::ScenarioError> for SetupFailure {
    fn from(e: crate::scenario::ScenarioError) -> Self {
        SetupFailure::Error(e.into())
    }
}

/// Inflate the stomach of an electromechanical scenario to static equilibrium (§5.1) and
/// couple it to the tissue at rest (no output is written).
pub fn setup_coupled(scn: &Scenario, obs: &mut dyn Observer) -> Result<CoupledSetup, SetupFailure> {
    let (resolved, surf, mut sim) = super::setup(scn)?;
    let e = resolved.electro.clone().unwrap_or_default();
    // Build the tissue and probes first: bad electrical input is reported before any work.
    let _ = resolved.tissue(&surf, &surf.x)?;
    let _ = resolved.probe_nodes(&surf)?;
    let g = sim.membrane.grid;
    let v_ref = sim.membrane.volume(&surf.x);
    // The adiabatic law's V0 is the inflated volume unless given: inflate at constant p0.
    let adiabatic = resolved.pressure.law == PressureKind::Adiabatic;
    let p0 = resolved.pressure.p_kpa * units::KPA;
    if adiabatic && resolved.pressure.v0_ml.is_none() {
        sim.membrane.pressure.law = PressureLaw::Constant { p: p0 };
    }
    obs.note(&format!(
        "inflation: grid {} × {} ({} nodes), reference volume {:.1} mL, p0 {} kPa, relaxation dt {:.3e} s",
        g.n1,
        g.n2,
        g.nodes(),
        v_ref / units::ML,
        resolved.pressure.p_kpa,
        units::to_seconds(sim.dt)
    ));
    let start = Instant::now();
    let mut last = Instant::now();
    let tol = resolved.time.tolerance;
    let ramp = sim.membrane.pressure.ramp;
    loop {
        if sim.steps % 10 == 0 {
            sim.update_residual();
            if sim.t >= ramp && sim.residual < tol {
                break;
            }
        }
        if sim.steps >= resolved.time.max_steps {
            break;
        }
        sim.step().map_err(RunError::Failed)?;
        if last.elapsed().as_secs_f64() > 0.25 {
            last = Instant::now();
            let wall = start.elapsed().as_secs_f64();
            obs.progress(&Progress {
                t_s: 0.0,
                t_end_s: resolved.time.t_end_s,
                steps: sim.steps,
                dt_s: units::to_seconds(sim.dt),
                residual: sim.residual,
                wall_s: wall,
                steps_per_s: sim.steps as f64 / wall.max(1e-9),
            });
        }
    }
    let inflation_steps = sim.steps;
    let inflation_residual = sim.update_residual();
    if inflation_residual.is_nan() || inflation_residual >= tol {
        return Err(SetupFailure::NotInflated {
            steps: inflation_steps,
            residual: inflation_residual,
            reason: format!(
                "the inflation did not reach equilibrium within time.max_steps = {} (residual {:.3e} > time.tolerance {:.1e}); the coupled phase was not run",
                resolved.time.max_steps, inflation_residual, tol
            ),
        });
    }
    let inflated = (sim.info.volume, sim.info.pressure);
    if adiabatic {
        sim.membrane.pressure.law = PressureLaw::Adiabatic {
            p0: inflated.1,
            v0: inflated.0,
            gamma: resolved.pressure.gamma,
        };
    }
    obs.note(&format!(
        "inflated in {} steps ({:.1} s): volume {:.1} mL, pressure {:.4} kPa, residual {:.2e}",
        inflation_steps,
        start.elapsed().as_secs_f64(),
        inflated.0 / units::ML,
        units::to_kpa(inflated.1),
        inflation_residual
    ));
    let inflated_nf = sim.membrane.node_fields(&sim.x, None);
    let inflated_fields = mechanics_fields(&inflated_nf, &surf, &sim.x);
    let tissue = resolved.tissue(&surf, &sim.x)?;
    let em = Electromechanics::new(
        sim,
        tissue,
        resolved.active,
        resolved.time.dt_s.map(|d| d * units::SECOND),
        resolved.time.coupled_safety,
        e.stretch_feedback,
        e.feedback_interval_ms,
    )
    .map_err(|err| match err {
        CouplingError::Mechanics(s) => RunError::Setup(s),
        other => RunError::Coupling(other),
    })?;
    Ok(CoupledSetup {
        resolved,
        surf,
        em,
        inflation_steps,
        inflation_residual,
        inflated,
        inflated_fields,
    })
}

/// Run an electromechanical scenario.
pub(super) fn run_electromechanical(
    scn: &Scenario,
    out: &Path,
    obs: &mut dyn Observer,
) -> Result<RunOutcome, RunError> {
    let start = Instant::now();
    let resolved0 = scn.resolved()?;
    write_atomic(&out.join("scenario.toml"), resolved0.to_toml().as_bytes())?;
    let CoupledSetup {
        resolved,
        surf,
        mut em,
        inflation_steps,
        inflation_residual,
        inflated,
        inflated_fields,
    } = match setup_coupled(scn, obs) {
        Ok(s) => s,
        Err(f) => {
            let (status, reason, steps, residual, err) = match f {
                SetupFailure::Error(e @ RunError::Failed(_)) => {
                    (Status::Failed, format!("inflation: {e}"), 0, f64::NAN, e)
                }
                SetupFailure::Error(e) => return Err(e),
                SetupFailure::NotInflated {
                    steps,
                    residual,
                    reason,
                } => (
                    Status::Incomplete,
                    reason.clone(),
                    steps,
                    residual,
                    RunError::Incomplete(reason),
                ),
            };
            let g = resolved0.resolved_grid()?;
            let s = Summary {
                status,
                reason: Some(reason),
                scenario: resolved0.name.clone(),
                t_end: 0.0,
                steps,
                wall_s: start.elapsed().as_secs_f64(),
                node_steps_per_s: 0.0,
                pressure_kpa: f64::NAN,
                volume_ml: f64::NAN,
                reference_volume_ml: f64::NAN,
                wrinkled_fraction: f64::NAN,
                equilibrium_residual: Some(residual),
                dt_s: 0.0,
                stability_dt_s: 0.0,
                grid: [g.n1, g.n2],
                units: BTreeMap::new(),
                fields: BTreeMap::new(),
                regions: BTreeMap::new(),
                electro: None,
                coupling: None,
            };
            write_atomic(
                &out.join("summary.json"),
                serde_json::to_string_pretty(&s)
                    .unwrap_or_default()
                    .as_bytes(),
            )?;
            return Err(err);
        }
    };
    let probe_nodes = resolved.probe_nodes(&surf)?;
    let g = surf.grid;
    let v_ref = em.sim.membrane.volume(&surf.x);
    let (inflated_volume, inflated_pressure) = inflated;
    if resolved.output.maps {
        write_maps(&out.join("maps").join("inflated"), &surf, &inflated_fields)?;
    }
    let figures = resolved.output.figures;
    let fig_dir = out.join("figures");
    if figures {
        for name in ["lambda_l", "lambda_c", "T_l", "T_c"] {
            if let Some(f) = inflated_fields.iter().find(|f| f.name == name) {
                let title = format!(
                    "Fig. 1 analogue: {} of the inflated stomach [{}]",
                    f.title, f.name
                );
                crate::output::figures::field_figures(
                    &fig_dir,
                    &format!("fig1_{name}"),
                    &title,
                    &surf,
                    &em.sim.x,
                    f,
                    None,
                )?;
            }
        }
    }
    let mut animation = crate::output::figures::Animation::new(&[
        ("phi_c", "φ_c (mV)"),
        ("phi_l", "φ_l (mV)"),
        ("T_c", "T_c (mN/cm)"),
    ]);
    let mut last = Instant::now();
    let mech_limit = em.sim.stability.dt_max;
    obs.note(&format!(
        "coupled phase: mechanics dt {:.3} ms (elastic limit {:.3} ms, viscosity implicit), {} electrical steps of {} ms per mechanics step",
        em.dt_mech(),
        mech_limit,
        em.n_ep,
        em.tissue.dt
    ));
    for (l, layer) in em.tissue.layers.iter().enumerate() {
        obs.note(&format!(
            "{} layer: model {}, {} per electrical step (explicit limit {:.3e} ms)",
            layer.name,
            layer.model.name(),
            super::electro::propagation_note(em.tissue.scheme, em.tissue.n_sub[l]),
            layer.propagation_dt_limit()
        ));
    }
    let e0 = {
        let en = em.sim.energy();
        en.total()
    };
    let t_end = resolved.time.t_end_s * units::SECOND;
    let mut schedule = super::schedule::Schedule::new(&resolved.output);
    let mut pvd = vtk::PvdCollection::new(out.join("fields.pvd"));
    let mut frames = 0usize;
    let area = surf.nodal_areas();
    let mut envelope = Envelope::default();
    let mut regions_time = regions_time_header();
    let emit = |em: &Electromechanics,
                pvd: &mut vtk::PvdCollection,
                frames: &mut usize,
                envelope: &mut Envelope,
                regions_time: &mut String|
     -> Result<(), OutputError> {
        let (fields, _) = all_fields(em, &surf);
        let t_s = units::to_seconds(em.t());
        if resolved.output.vtk {
            write_frame(out, pvd, frames, &surf, &em.sim.x, &fields, t_s)?;
        }
        let tables = FieldTables::new(&fields, &area, &surf.region, &surf.region_names);
        envelope.add(&tables);
        regions_time_rows(t_s, &tables, regions_time);
        write_atomic(&out.join("regions_time.csv"), regions_time.as_bytes())
    };
    emit(&em, &mut pvd, &mut frames, &mut envelope, &mut regions_time)?;
    let mut probes = CoupledProbes::new(probe_nodes);
    probes.sample(&em);
    let anim_every = resolved.output.animation_every_s * units::SECOND;
    let mut next_anim = anim_every;
    if figures {
        animation.push(0.0, &all_fields(&em, &surf).0);
    }
    let coupled_start = Instant::now();
    let mut failure: Option<CouplingError> = None;
    while em.t() < t_end - 1e-9 * t_end.max(1.0) {
        if let Err(err) = em.step() {
            failure = Some(err);
            break;
        }
        let t = em.t();
        if schedule.probe_due(t) {
            probes.sample(&em);
        }
        if schedule.frame_due(t) {
            emit(&em, &mut pvd, &mut frames, &mut envelope, &mut regions_time)?;
            probes.inner.write(out)?;
        }
        if figures && t >= next_anim - 1e-9 {
            animation.push(units::to_seconds(t), &all_fields(&em, &surf).0);
            next_anim += anim_every;
        }
        while let Some(ts) = schedule.map_due(t) {
            let dir = out.join("maps").join(format!("t_{ts:.3}s"));
            let fields = all_fields(&em, &surf).0;
            write_maps(&dir, &surf, &fields)?;
            if figures {
                for name in ["phi_l", "phi_c"] {
                    if let Some(f) = fields.iter().find(|f| f.name == name) {
                        let title =
                            format!("Fig. 2 analogue: {} at t = {ts} s [{}]", f.title, f.name);
                        crate::output::figures::field_figures(
                            &fig_dir,
                            &format!("fig2_{name}_t{ts}s"),
                            &title,
                            &surf,
                            &em.sim.x,
                            f,
                            None,
                        )?;
                    }
                }
            }
        }
        if last.elapsed().as_secs_f64() > 0.25 {
            last = Instant::now();
            let wall = start.elapsed().as_secs_f64();
            obs.progress(&Progress {
                t_s: units::to_seconds(t),
                t_end_s: resolved.time.t_end_s,
                steps: em.steps,
                dt_s: units::to_seconds(em.dt_mech()),
                residual: f64::NAN,
                wall_s: wall,
                steps_per_s: em.steps as f64 / coupled_start.elapsed().as_secs_f64().max(1e-9),
            });
        }
    }
    let wall = start.elapsed().as_secs_f64();
    let finite = failure.is_none();
    if finite && pvd.entries().last().map(|e| e.0) != Some(units::to_seconds(em.t())) {
        emit(&em, &mut pvd, &mut frames, &mut envelope, &mut regions_time)?;
    }
    probes.inner.write(out)?;
    if figures {
        probes
            .traces
            .write(&fig_dir.join("probes.png"), "Probe traces (coupled phase)")?;
        animation.write(
            &fig_dir.join("animation.gif"),
            "φ_c, φ_l and T_c on the open surface",
            &surf,
        )?;
    }
    let (fields, nf) = if finite {
        all_fields(&em, &surf)
    } else {
        (Vec::new(), NodeFields::default())
    };
    let tables = FieldTables::new(&fields, &area, &surf.region, &surf.region_names);
    let budget = em.sim.budget;
    let de = em.sim.energy().total() - e0;
    let scale = budget
        .active_work
        .abs()
        .max(budget.dissipation.abs())
        .max(de.abs())
        .max(1e-300);
    let electro = electro_summary(&em.tissue, &probes.inner.names, &surf);
    let units_map = super::summary_units(
        super::SUMMARY_UNITS.iter().copied().chain([
            ("coupling.dt_mech_ms", "ms"),
            ("coupling.mech_limit_ms", "ms"),
            ("coupling.inflated_volume_ml", "mL"),
            ("coupling.inflated_pressure_kpa", "kPa"),
            ("coupling.max_active_mn_per_cm", "mN/cm"),
            ("coupling.budget", "mN·cm (= 10 µJ)"),
            ("coupling.energy_change", "mN·cm"),
        ]),
        &tables,
    );
    let n_layers = em.tissue.layers.len();
    let summary = Summary {
        status: if finite {
            Status::Complete
        } else {
            Status::Failed
        },
        reason: failure.as_ref().map(|e| e.to_string()),
        scenario: resolved.name.clone(),
        t_end: units::to_seconds(em.t()),
        steps: em.steps,
        wall_s: wall,
        node_steps_per_s: (g.nodes() * n_layers) as f64 * em.tissue.steps as f64
            / coupled_start.elapsed().as_secs_f64().max(1e-9),
        pressure_kpa: units::to_kpa(em.sim.info.pressure),
        volume_ml: em.sim.info.volume / units::ML,
        reference_volume_ml: v_ref / units::ML,
        wrinkled_fraction: nf.wrinkled_fraction,
        equilibrium_residual: None,
        dt_s: units::to_seconds(em.dt_mech()),
        stability_dt_s: units::to_seconds(em.sim.stability.dt_max),
        grid: [g.n1, g.n2],
        units: units_map,
        fields: tables.fields.clone(),
        regions: tables.regions.clone(),
        electro: Some(electro),
        coupling: Some(CouplingSummary {
            inflation_steps,
            inflation_residual,
            inflated_volume_ml: inflated_volume / units::ML,
            inflated_pressure_kpa: units::to_kpa(inflated_pressure),
            dt_mech_ms: em.dt_mech(),
            ep_steps_per_mech_step: em.n_ep,
            mech_limit_ms: mech_limit,
            mech_steps: em.steps,
            max_active_mn_per_cm: em.max_active,
            budget,
            energy_change: de,
            energy_balance_residual: (de - budget.active_work + budget.dissipation).abs() / scale,
            regions_over_run: envelope.regions.clone(),
        }),
    };
    let json = serde_json::to_string_pretty(&summary).unwrap_or_default();
    write_atomic(&out.join("summary.json"), json.as_bytes())?;
    if let Some(err) = failure {
        return Err(RunError::Coupling(err));
    }
    write_atomic(&out.join("regions.csv"), tables.regions_csv().as_bytes())?;
    let over_run = FieldTables {
        fields: BTreeMap::new(),
        regions: envelope.regions.clone(),
        units: tables.units.clone(),
    };
    write_atomic(
        &out.join("regions_over_run.csv"),
        over_run.regions_csv().as_bytes(),
    )?;
    if resolved.output.maps {
        write_maps(&out.join("maps"), &surf, &fields)?;
    }
    Ok(RunOutcome {
        summary,
        surface: surf,
        x: em.sim.x.clone(),
        fields,
        out: out.to_path_buf(),
    })
}
