//! The driver of electrical runs on the frozen reference surface (`time.mode = "frozen"`):
//! pacemakers, splitting steps, probes, frames, maps at chosen times, activation maps.

use super::{Observer, Progress, RunError, RunOutcome, Status, Summary};
use crate::electro::cell::CellModel;
use crate::electro::model::Cell;
use crate::electro::tissue::{PropagationScheme, Tissue, TissueError};
use crate::geometry::ReferenceSurface;
use crate::output::summary::{FieldTables, NamedField};
use crate::output::{vtk, write_atomic, write_maps, OutputError};
use crate::scenario::Scenario;
use crate::units;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

/// Electrical facts in `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct ElectroSummary {
    /// Cell model.
    pub model: String,
    /// Reaction step (ms).
    pub dt_ms: f64,
    /// Propagation scheme (`euler` or `rkl1`).
    pub propagation_scheme: PropagationScheme,
    /// Propagation operator applications per reaction step, per layer (Euler sub-steps or
    /// RKL1 stages).
    pub substeps: BTreeMap<String, usize>,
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
}

/// One probe in the summary.
#[derive(Debug, Clone, Serialize)]
pub struct ProbeSummary {
    /// Grid node `[i, j]`.
    pub node: [usize; 2],
    /// Region name.
    pub region: String,
    /// Activation time per layer (s), null if the layer never activated there.
    pub activation_s: BTreeMap<String, Option<f64>>,
}

fn unit_phi(cell: &Cell) -> &'static str {
    match cell {
        Cell::Nagumo(_) => "1",
        _ => "mV",
    }
}

/// Nodal fields of the tissue, named as in the VTK arrays (`phi_c`, `ca_c`, `act_c`, …).
pub fn electro_fields(tissue: &Tissue<Cell>) -> Vec<NamedField> {
    let mut out = Vec::new();
    for layer in &tissue.layers {
        let s = if layer.name == "circular" { "c" } else { "l" };
        let leak = |x: String| -> &'static str { Box::leak(x.into_boxed_str()) };
        out.push(NamedField {
            name: leak(format!("phi_{s}")),
            unit: unit_phi(&layer.model),
            title: leak(format!("Membrane potential φ_{s} ({} layer)", layer.name)),
            values: layer.phi.clone(),
        });
        if let Some(v) = layer.variable_index("ca") {
            out.push(NamedField {
                name: leak(format!("ca_{s}")),
                unit: "µM",
                title: leak(format!("Free Ca²⁺ ({} layer)", layer.name)),
                values: layer.variable(v),
            });
        }
        out.push(NamedField {
            name: leak(format!("act_{s}")),
            unit: "ms",
            title: leak(format!("Activation time ({} layer)", layer.name)),
            values: layer.act.clone(),
        });
    }
    out
}

/// Write one VTK frame of `fields` on positions `x` and add it to the collection.
pub(super) fn write_frame(
    dir: &Path,
    pvd: &mut vtk::PvdCollection,
    count: &mut usize,
    surf: &ReferenceSurface,
    x: &[crate::vec3::V3],
    fields: &[NamedField],
    t_s: f64,
) -> Result<(), OutputError> {
    let name = format!("frame_{:04}.vts", *count);
    let path = dir.join("fields").join(&name);
    std::fs::create_dir_all(dir.join("fields")).map_err(|e| OutputError {
        path: dir.join("fields"),
        msg: e.to_string(),
    })?;
    let region: Vec<i32> = surf.region.iter().map(|&r| r as i32).collect();
    let mut arrays: Vec<vtk::NamedArray> = fields
        .iter()
        .map(|f| vtk::NamedArray {
            name: f.name,
            data: vtk::PointArray::Scalar(&f.values),
        })
        .collect();
    arrays.push(vtk::NamedArray {
        name: "region",
        data: vtk::PointArray::Int(&region),
    });
    let io = |e: vtk::VtkError| OutputError {
        path: path.clone(),
        msg: e.to_string(),
    };
    vtk::write_vts_at(&path, Some(t_s), surf.grid.n1, surf.grid.n2, x, &arrays).map_err(io)?;
    pvd.push(t_s, &format!("fields/{name}")).map_err(io)?;
    *count += 1;
    Ok(())
}

pub(super) struct Probes {
    pub(super) names: Vec<(String, usize)>,
    pub(super) header: String,
    pub(super) rows: String,
}

impl Probes {
    fn new(names: Vec<(String, usize)>, tissue: &Tissue<Cell>) -> Self {
        let mut header = String::from("t (s)");
        for (n, _) in &names {
            for layer in &tissue.layers {
                let s = if layer.name == "circular" { "c" } else { "l" };
                header.push_str(&format!(",{n}.phi_{s} ({})", unit_phi(&layer.model)));
                if layer.variable_index("ca").is_some() {
                    header.push_str(&format!(",{n}.ca_{s} (uM)"));
                }
            }
        }
        header.push('\n');
        Self {
            names,
            header,
            rows: String::new(),
        }
    }
    fn sample(&mut self, tissue: &Tissue<Cell>) {
        use std::fmt::Write;
        let _ = write!(self.rows, "{:.6}", units::to_seconds(tissue.t));
        for (_, k) in &self.names {
            for layer in &tissue.layers {
                let _ = write!(self.rows, ",{:.6e}", layer.phi[*k]);
                if let Some(v) = layer.variable_index("ca") {
                    let _ = write!(self.rows, ",{:.6e}", layer.node_state(*k)[v]);
                }
            }
        }
        self.rows.push('\n');
    }
    pub(super) fn write(&self, out: &Path) -> Result<(), OutputError> {
        if self.names.is_empty() {
            return Ok(());
        }
        write_atomic(
            &out.join("probes.csv"),
            format!("{}{}", self.header, self.rows).as_bytes(),
        )
    }
}

/// Run an electrical scenario on the frozen reference surface.
pub(super) fn run_frozen(
    scn: &Scenario,
    out: &Path,
    obs: &mut dyn Observer,
) -> Result<RunOutcome, RunError> {
    let resolved = scn.resolved()?;
    if resolved.electro.is_none() {
        return Err(RunError::Scenario(crate::scenario::invalid(
            "time.mode",
            "frozen",
            "needs an [electro] section (nothing else moves on a frozen surface)".into(),
        )));
    }
    let surf = resolved.reference_surface()?;
    let mut tissue = resolved.tissue(&surf, &surf.x)?;
    let probe_nodes = resolved.probe_nodes(&surf)?;
    write_atomic(&out.join("scenario.toml"), resolved.to_toml().as_bytes())?;
    let g = surf.grid;
    for (l, layer) in tissue.layers.iter().enumerate() {
        obs.note(&format!(
            "{} layer: {} × {} nodes, model {}, dt {} ms, {} (explicit limit {:.3e} ms)",
            layer.name,
            g.n1,
            g.n2,
            layer.model.name(),
            tissue.dt,
            propagation_note(tissue.scheme, tissue.n_sub[l]),
            layer.propagation_dt_limit()
        ));
    }
    let t_end = resolved.time.t_end_s * units::SECOND;
    let mut schedule = super::schedule::Schedule::new(&resolved.output);
    let mut pvd = vtk::PvdCollection::new(out.join("fields.pvd"));
    let mut frames = 0usize;
    if resolved.output.vtk {
        write_frame(
            out,
            &mut pvd,
            &mut frames,
            &surf,
            &surf.x,
            &electro_fields(&tissue),
            0.0,
        )?;
    }
    let mut probes = Probes::new(probe_nodes, &tissue);
    probes.sample(&tissue);
    let start = Instant::now();
    let mut last = Instant::now();
    let mut failure: Option<TissueError> = None;
    let area = surf.nodal_areas();
    while tissue.t < t_end - 1e-9 * t_end.max(1.0) {
        if let Err(err) = tissue.step() {
            failure = Some(err);
            break;
        }
        let t = tissue.t;
        if schedule.probe_due(t) {
            probes.sample(&tissue);
        }
        if resolved.output.vtk && schedule.frame_due(t) {
            write_frame(
                out,
                &mut pvd,
                &mut frames,
                &surf,
                &surf.x,
                &electro_fields(&tissue),
                units::to_seconds(t),
            )?;
            probes.write(out)?;
        }
        while let Some(ts) = schedule.map_due(t) {
            let dir = out.join("maps").join(format!("t_{ts:.3}s"));
            write_maps(&dir, &surf, &electro_fields(&tissue))?;
        }
        if last.elapsed().as_secs_f64() > 0.25 {
            last = Instant::now();
            let wall = start.elapsed().as_secs_f64();
            obs.progress(&Progress {
                t_s: units::to_seconds(t),
                t_end_s: resolved.time.t_end_s,
                steps: tissue.steps,
                dt_s: units::to_seconds(tissue.dt),
                residual: f64::NAN,
                wall_s: wall,
                steps_per_s: tissue.steps as f64 / wall.max(1e-9),
            });
        }
    }
    let wall = start.elapsed().as_secs_f64();
    let fields = electro_fields(&tissue);
    if failure.is_none()
        && resolved.output.vtk
        && frames > 0
        && pvd.entries().last().map(|e| e.0) != Some(units::to_seconds(tissue.t))
    {
        write_frame(
            out,
            &mut pvd,
            &mut frames,
            &surf,
            &surf.x,
            &fields,
            units::to_seconds(tissue.t),
        )?;
    }
    probes.write(out)?;
    let tables = FieldTables::new(&fields, &area, &surf.region, &surf.region_names);
    let electro = electro_summary(&tissue, &probes.names, &surf);
    let units_map = super::summary_units(
        [
            ("t_end", "s"),
            ("wall_s", "s"),
            ("node_steps_per_s", "1/s"),
            ("volume_ml", "mL"),
            ("dt_s", "s"),
        ],
        &tables,
    );
    let v_ref = crate::surface::enclosed_volume_grad(g, &surf.x, crate::surface::centroid(&surf.x))
        .0
        .abs();
    let n_layers = tissue.layers.len().max(1);
    let summary = Summary {
        status: if failure.is_some() {
            Status::Failed
        } else {
            Status::Complete
        },
        reason: failure.as_ref().map(|e| e.to_string()),
        scenario: resolved.name.clone(),
        t_end: units::to_seconds(tissue.t),
        steps: tissue.steps,
        wall_s: wall,
        node_steps_per_s: (g.nodes() * n_layers) as f64 * tissue.steps as f64 / wall.max(1e-9),
        pressure_kpa: 0.0,
        volume_ml: v_ref / units::ML,
        reference_volume_ml: v_ref / units::ML,
        wrinkled_fraction: 0.0,
        equilibrium_residual: None,
        dt_s: units::to_seconds(tissue.dt),
        stability_dt_s: units::to_seconds(
            tissue
                .layers
                .iter()
                .map(|l| l.propagation_dt_limit())
                .fold(f64::INFINITY, f64::min),
        ),
        grid: [g.n1, g.n2],
        units: units_map,
        fields: tables.fields.clone(),
        regions: tables.regions.clone(),
        electro: Some(electro),
        coupling: None,
    };
    let json = serde_json::to_string_pretty(&summary).unwrap_or_default();
    write_atomic(&out.join("summary.json"), json.as_bytes())?;
    if let Some(err) = failure {
        return Err(RunError::Electro(err));
    }
    write_atomic(&out.join("regions.csv"), tables.regions_csv().as_bytes())?;
    if resolved.output.maps {
        write_maps(&out.join("maps"), &surf, &fields)?;
    }
    let x = surf.x.clone();
    Ok(RunOutcome {
        summary,
        surface: surf,
        x,
        fields,
        out: out.to_path_buf(),
    })
}

/// How a step's propagation is done, for the log: `28 propagation sub-steps` or
/// `one RKL1 super-step of 8 stages`.
pub(super) fn propagation_note(scheme: PropagationScheme, n: usize) -> String {
    match scheme {
        PropagationScheme::Euler => format!("{n} propagation sub-steps"),
        PropagationScheme::Rkl1 => format!(
            "one RKL1 propagation super-step of {n} stages (= {} Euler sub-steps)",
            n * (n + 1) / 2
        ),
    }
}

/// The electrical facts of a run for `summary.json`: steps, limits, activated fractions and
/// the probes' activation times.
pub(super) fn electro_summary(
    tissue: &Tissue<Cell>,
    names: &[(String, usize)],
    surf: &ReferenceSurface,
) -> ElectroSummary {
    let g = surf.grid;
    let mut probe_summary = BTreeMap::new();
    for (name, k) in names {
        let (i, j) = g.ij(*k);
        let activation_s = tissue
            .layers
            .iter()
            .map(|l| {
                (
                    l.name.clone(),
                    if l.act[*k].is_nan() {
                        None
                    } else {
                        Some(units::to_seconds(l.act[*k]))
                    },
                )
            })
            .collect();
        probe_summary.insert(
            name.clone(),
            ProbeSummary {
                node: [i, j],
                region: surf.region_names[surf.region[*k] as usize].clone(),
                activation_s,
            },
        );
    }
    ElectroSummary {
        model: tissue
            .layers
            .first()
            .map(|l| l.model.name().to_string())
            .unwrap_or_default(),
        dt_ms: tissue.dt,
        propagation_scheme: tissue.scheme,
        substeps: tissue
            .layers
            .iter()
            .zip(&tissue.n_sub)
            .map(|(l, n)| (l.name.clone(), *n))
            .collect(),
        propagation_limit_ms: tissue
            .layers
            .iter()
            .map(|l| (l.name.clone(), l.propagation_dt_limit()))
            .collect(),
        activation_threshold: tissue.threshold,
        activated_fraction: tissue
            .layers
            .iter()
            .map(|l| {
                (
                    l.name.clone(),
                    l.act.iter().filter(|a| !a.is_nan()).count() as f64 / g.nodes() as f64,
                )
            })
            .collect(),
        activated_area_by_time: activated_area_by_time(tissue, surf),
        probes: probe_summary,
    }
}

/// The area fraction (reference surface) of each layer whose activation time is ≤ t, for
/// t = 0, 0.1, 0.2 … s up to the tissue's time.
fn activated_area_by_time<M: CellModel>(
    tissue: &Tissue<M>,
    surf: &ReferenceSurface,
) -> BTreeMap<String, Vec<f64>> {
    let area = surf.nodal_areas();
    let total: f64 = area.iter().sum();
    let n = (units::to_seconds(tissue.t) / 0.1 + 1e-9).floor() as usize;
    let times: Vec<f64> = (0..=n).map(|k| k as f64 * 0.1).collect();
    let mut out = BTreeMap::new();
    for l in &tissue.layers {
        let frac = times
            .iter()
            .map(|&t| {
                let t_ms = t * units::SECOND;
                l.act
                    .iter()
                    .zip(&area)
                    .filter(|(a, _)| **a <= t_ms)
                    .map(|(_, w)| w)
                    .sum::<f64>()
                    / total
            })
            .collect();
        out.insert(l.name.clone(), frac);
    }
    out.insert("t_s".into(), times);
    out
}

/// Run a single cell (`gastrosim cell`): writes `cell.toml`, `cell.csv` (every state
/// variable and current, with units) and `cell.png` (φ and, where the model has it, Ca²⁺).
pub fn run_cell(
    spec: &crate::scenario::CellScenario,
    out: &Path,
) -> Result<crate::electro::single_cell::Trace, RunError> {
    super::prepare_output_dir(out)?;
    let cell = spec.cell()?;
    let trace = crate::electro::single_cell::simulate(
        &cell,
        &spec.stimulus,
        spec.dt_ms,
        spec.t_end_ms,
        spec.record_every,
    );
    write_atomic(&out.join("cell.toml"), spec.to_toml().as_bytes())?;
    write_atomic(&out.join("cell.csv"), trace.to_csv().as_bytes())?;
    use crate::output::maps::{write_traces_png, PanelSpec, Series};
    let phi_label = format!("φ ({})", unit_phi(&cell));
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
    .map_err(|e| {
        RunError::Output(OutputError {
            path: path.clone(),
            msg: e.to_string(),
        })
    })?;
    Ok(trace)
}
