//! Scenario sections of the electrical model: `[electro]`, `[electro.circular]`,
//! `[electro.longitudinal]`, the cell-model parameter tables, `[[pacemaker]]`, `[[probe]]`.

use super::{finite_ge, finite_gt, invalid, Scenario, ScenarioError, TimeMode};
use crate::electro::cell::CellModel;
use crate::electro::diffusion::{Conductivity, FibreDirection, SurfaceDiffusion};
use crate::electro::hh1952::{Hh1952, Hh1952Params};
use crate::electro::model::Cell;
use crate::electro::nagumo::{Nagumo, NagumoParams};
use crate::electro::nonlocal::{NonlocalOperator, NonlocalParams};
use crate::electro::single_cell::StimulusTrain;
use crate::electro::smooth_muscle::{SmoothMuscle, SmoothMuscleParams};
use crate::electro::tissue::{Layer, Pacemaker, Propagation, PropagationScheme, Tissue};
use crate::geometry::ReferenceSurface;
use crate::vec3::{norm, sub, V3};
use serde::{Deserialize, Serialize};

/// Cell model names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CellKind {
    /// The paper's smooth-muscle cell.
    SmoothMuscle,
    /// Hodgkin–Huxley 1952.
    Hh1952,
    /// Nagumo bistable reaction.
    Nagumo,
}

/// Layer names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LayerName {
    /// Circular muscle: fibres around (s̃1), eq 14.
    Circular,
    /// Longitudinal muscle: fibres along (s̃2), eqs 10–11.
    Longitudinal,
}

impl LayerName {
    /// Output suffix (`c` or `l`), as in `phi_c`, `phi_l`.
    pub fn suffix(self) -> &'static str {
        match self {
            LayerName::Circular => "c",
            LayerName::Longitudinal => "l",
        }
    }
    /// Name.
    pub fn as_str(self) -> &'static str {
        match self {
            LayerName::Circular => "circular",
            LayerName::Longitudinal => "longitudinal",
        }
    }
    fn fibre(self) -> FibreDirection {
        match self {
            LayerName::Circular => FibreDirection::Around,
            LayerName::Longitudinal => FibreDirection::Along,
        }
    }
}

/// `[electro.circular]` / `[electro.longitudinal]`: surface conductivities (mS, i.e. the
/// volume-to-surface ratio M_vs times the tissue conductivity) along and across the layer's
/// fibres, intracellular (i) and interstitial (o).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LayerSpec {
    /// Intracellular, along the fibres (mS).
    #[serde(rename = "sigma_i_along_mS")]
    pub sigma_i_along: f64,
    /// Intracellular, across the fibres (mS).
    #[serde(rename = "sigma_i_across_mS")]
    pub sigma_i_across: f64,
    /// Interstitial, along the fibres (mS).
    #[serde(rename = "sigma_o_along_mS")]
    pub sigma_o_along: f64,
    /// Interstitial, across the fibres (mS).
    #[serde(rename = "sigma_o_across_mS")]
    pub sigma_o_across: f64,
    /// Reduced bidomain with the nonlocal term (eqs 10–11) instead of the local harmonic
    /// mean; only meaningful when the anisotropy ratios differ.
    #[serde(default)]
    pub nonlocal: bool,
}

impl LayerSpec {
    fn isotropic(s: f64) -> Self {
        Self {
            sigma_i_along: s,
            sigma_i_across: s,
            sigma_o_along: s,
            sigma_o_across: s,
            nonlocal: false,
        }
    }
    /// The monodomain (harmonic) effective conductivity σ_iσ_o/(σ_i+σ_o) per direction:
    /// exact when the anisotropy ratios are equal (NOTES §2).
    pub fn effective(&self, fibre: FibreDirection) -> Conductivity {
        let h = |a: f64, b: f64| a * b / (a + b);
        Conductivity {
            fibre,
            along: h(self.sigma_i_along, self.sigma_o_along),
            across: h(self.sigma_i_across, self.sigma_o_across),
        }
    }
}

/// `[electro]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ElectroSpec {
    /// Cell model of every layer.
    pub model: CellKind,
    /// Simulated layers.
    pub layers: Vec<LayerName>,
    /// Reaction time step (ms); propagation is sub-cycled below its explicit limit.
    pub dt_ms: f64,
    /// Fraction of the explicit propagation limit used by each sub-step, in (0, 1].
    pub propagation_safety: f64,
    /// Integration of the propagation: `euler` sub-steps or one `rkl1` super-step.
    pub propagation_scheme: PropagationScheme,
    /// Electromechanical runs: re-assemble the propagation operators on the deformed surface
    /// after every mechanics step (the paper's `g/λ` feedback).
    pub stretch_feedback: bool,
    /// Interval between re-assemblies of the propagation operators on the deformed surface
    /// (ms; rounded to whole mechanics steps). The surface moves by far less than a grid
    /// spacing in a millisecond.
    pub feedback_interval_ms: f64,
    /// Activation threshold (mV, absolute); default: rest + `activation_rise_mv`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub activation_threshold_mv: Option<f64>,
    /// Rise above rest that marks activation when no threshold is given (mV; for the
    /// dimensionless Nagumo model, 0.5 × this value in units of u … see docs).
    pub activation_rise_mv: f64,
    /// Circular layer conductivities.
    pub circular: LayerSpec,
    /// Longitudinal layer conductivities.
    pub longitudinal: LayerSpec,
    /// Smooth-muscle cell parameters.
    pub smooth_muscle: SmoothMuscleParams,
    /// HH-1952 parameters.
    pub hh1952: Hh1952Params,
    /// Nagumo parameters.
    pub nagumo: NagumoParams,
}

impl Default for ElectroSpec {
    fn default() -> Self {
        Self {
            model: CellKind::SmoothMuscle,
            layers: vec![LayerName::Circular, LayerName::Longitudinal],
            dt_ms: 0.05,
            propagation_safety: 0.8,
            propagation_scheme: PropagationScheme::Euler,
            stretch_feedback: true,
            feedback_interval_ms: 1.0,
            activation_threshold_mv: None,
            activation_rise_mv: 10.0,
            circular: LayerSpec::isotropic(2e-4),
            longitudinal: LayerSpec {
                sigma_i_along: 2e-4,
                sigma_i_across: 2e-5,
                sigma_o_along: 2e-4,
                sigma_o_across: 5e-5,
                nonlocal: true,
            },
            smooth_muscle: SmoothMuscleParams::default(),
            hh1952: Hh1952Params::default(),
            nagumo: NagumoParams::default(),
        }
    }
}

/// Where a pacemaker or a probe sits: exactly one of `region`, `at_deg_cm`, `node`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Location {
    /// A region name: the node of the region nearest to the region's centroid.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub region: Option<String>,
    /// `[angle from the θ = 0 line (deg), distance along (cm)]`: the nearest node.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub at_deg_cm: Option<[f64; 2]>,
    /// `[i, j]` grid indices.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub node: Option<[usize; 2]>,
}

/// `[[pacemaker]]`: a train of current pulses on a patch of one layer (the paper's
/// pacemaker cell "of a given amplitude φ0 and duration t_d", applied as a current density).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PacemakerSpec {
    /// Layer.
    pub layer: LayerName,
    /// Position.
    #[serde(flatten)]
    pub at: Location,
    /// Patch radius (cm): nodes within it (reference distance) are stimulated; at least one.
    #[serde(default = "default_radius")]
    pub radius_cm: f64,
    /// Pulse current density (µA/cm², positive depolarises).
    pub amplitude_ua_per_cm2: f64,
    /// Pulse duration (ms).
    pub duration_ms: f64,
    /// Number of pulses.
    #[serde(default = "one")]
    pub count: u32,
    /// Onset-to-onset period (ms).
    #[serde(default)]
    pub period_ms: f64,
    /// First onset (ms).
    #[serde(default)]
    pub start_ms: f64,
}

fn default_radius() -> f64 {
    0.3
}
fn one() -> u32 {
    1
}

/// `[[probe]]`: a point whose φ (and Ca where the model has it) is written to `probes.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProbeSpec {
    /// Column prefix in `probes.csv`.
    pub name: String,
    /// Position.
    #[serde(flatten)]
    pub at: Location,
}

impl Scenario {
    pub(super) fn validate_electro(&self) -> Result<(), ScenarioError> {
        let Some(e) = &self.electro else {
            if self.time.mode == TimeMode::Electromechanical {
                return Err(invalid(
                    "time.mode",
                    "electromechanical",
                    "needs an [electro] section (the coupled model drives the mechanics by the electrical activity)".into(),
                ));
            }
            if !self.pacemakers.is_empty() {
                return Err(invalid(
                    "pacemaker",
                    "[[pacemaker]]",
                    "needs an [electro] section".into(),
                ));
            }
            return Ok(());
        };
        if !matches!(
            self.time.mode,
            TimeMode::Frozen | TimeMode::Electromechanical
        ) {
            return Err(invalid(
                "time.mode",
                format!("{:?}", self.time.mode).to_lowercase(),
                "an [electro] section needs time.mode = \"frozen\" (reference surface) or \"electromechanical\" (coupled)".into(),
            ));
        }
        if self.time.mode == TimeMode::Electromechanical && e.model != CellKind::SmoothMuscle {
            return Err(invalid(
                "electro.model",
                format!("{:?}", e.model).to_lowercase(),
                "the coupled model needs a cell model with calcium: \"smooth-muscle\"".into(),
            ));
        }
        if let Err(m) = self.active.validate() {
            // "key = value: allowed" → the same with the table name.
            let (kv, allowed) = m.split_once(": ").unwrap_or((m.as_str(), ""));
            let (k, v) = kv.split_once(" = ").unwrap_or((kv, ""));
            return Err(invalid(&format!("active.{k}"), v, allowed.to_string()));
        }
        finite_gt("electro.dt_ms", e.dt_ms, 0.0)?;
        finite_gt("electro.feedback_interval_ms", e.feedback_interval_ms, 0.0)?;
        if !(e.propagation_safety > 0.0 && e.propagation_safety <= 1.0) {
            return Err(invalid(
                "electro.propagation_safety",
                e.propagation_safety,
                "must be in (0, 1]".into(),
            ));
        }
        if e.layers.is_empty() {
            return Err(invalid(
                "electro.layers",
                "[]",
                "needs at least one of \"circular\", \"longitudinal\"".into(),
            ));
        }
        if let Some(t) = e.activation_threshold_mv {
            super::finite("electro.activation_threshold_mv", t)?;
        }
        finite_gt("electro.activation_rise_mv", e.activation_rise_mv, 0.0)?;
        for (name, l) in [("circular", &e.circular), ("longitudinal", &e.longitudinal)] {
            for (k, v) in [
                ("sigma_i_along_mS", l.sigma_i_along),
                ("sigma_i_across_mS", l.sigma_i_across),
                ("sigma_o_along_mS", l.sigma_o_along),
                ("sigma_o_across_mS", l.sigma_o_across),
            ] {
                finite_gt(&format!("electro.{name}.{k}"), v, 0.0)?;
            }
        }
        // The reaction step: each model's step is stable for any dt but accurate only below
        // its hint; far above it the results are meaningless, so refuse.
        if let Ok(cell) = self.cell() {
            let hint = cell.dt_max_hint();
            if e.dt_ms > 20.0 * hint {
                return Err(invalid(
                    "electro.dt_ms",
                    e.dt_ms,
                    format!("is more than 20 × the accuracy limit {hint} ms of the {} model; use ≤ {} ms", cell.name(), 20.0 * hint),
                ));
            }
        }
        // The cell's `key = value: allowed[; …]` becomes `electro.<table>.key = value: allowed`.
        let cell_err = |table: &str, msg: String| {
            let mut parts = msg.split("; ");
            let first = parts.next().unwrap_or_default();
            let rest: Vec<&str> = parts.collect();
            let also = if rest.is_empty() {
                String::new()
            } else {
                format!(" (also: {})", rest.join("; "))
            };
            match first.split_once(" = ").and_then(|(k, r)| {
                r.split_once(": ")
                    .map(|(v, a)| (k.to_string(), v.to_string(), a.to_string()))
            }) {
                Some((k, v, a)) => invalid(&format!("electro.{table}.{k}"), v, a + &also),
                None => invalid(&format!("electro.{table}"), "(the parameters)", msg),
            }
        };
        match e.model {
            CellKind::SmoothMuscle => e
                .smooth_muscle
                .validate()
                .map_err(|m| cell_err("smooth_muscle", m))?,
            CellKind::Hh1952 => e.hh1952.validate().map_err(|m| cell_err("hh1952", m))?,
            CellKind::Nagumo => e.nagumo.validate().map_err(|m| cell_err("nagumo", m))?,
        }
        for (k, p) in self.pacemakers.iter().enumerate() {
            let key = |f: &str| format!("pacemaker[{k}].{f}");
            if !e.layers.contains(&p.layer) {
                return Err(invalid(
                    &key("layer"),
                    p.layer.as_str(),
                    "is not among electro.layers".into(),
                ));
            }
            finite_ge(&key("radius_cm"), p.radius_cm, 0.0)?;
            super::finite(&key("amplitude_ua_per_cm2"), p.amplitude_ua_per_cm2)?;
            finite_gt(&key("duration_ms"), p.duration_ms, 0.0)?;
            finite_ge(&key("start_ms"), p.start_ms, 0.0)?;
            if p.count > 1 && !(p.period_ms.is_finite() && p.period_ms >= p.duration_ms) {
                return Err(invalid(
                    &key("period_ms"),
                    p.period_ms,
                    format!("must be ≥ duration_ms = {} when count > 1", p.duration_ms),
                ));
            }
            p.at.check(&format!("pacemaker[{k}]"))?;
        }
        for (k, p) in self.probes.iter().enumerate() {
            if p.name.is_empty() || p.name.contains([',', '"', '\n']) {
                return Err(invalid(
                    &format!("probe[{k}].name"),
                    &p.name,
                    "must be non-empty without commas or quotes".into(),
                ));
            }
            p.at.check(&format!("probe[{k}]"))?;
        }
        Ok(())
    }

    /// The cell model of the scenario.
    pub fn cell(&self) -> Result<Cell, ScenarioError> {
        let e = self.electro.clone().unwrap_or_default();
        let err = |t: &'static str| move |m: String| invalid(&format!("electro.{t}"), "", m);
        Ok(match e.model {
            CellKind::SmoothMuscle => Cell::SmoothMuscle(
                SmoothMuscle::new(e.smooth_muscle).map_err(err("smooth_muscle"))?,
            ),
            CellKind::Hh1952 => Cell::Hh1952(Hh1952::new(e.hh1952).map_err(err("hh1952"))?),
            CellKind::Nagumo => Cell::Nagumo(Nagumo { p: e.nagumo }),
        })
    }

    /// Build the tissue on the surface `x` (positions, cm) of `surf`.
    pub fn tissue(&self, surf: &ReferenceSurface, x: &[V3]) -> Result<Tissue<Cell>, ScenarioError> {
        let e = self.electro.clone().unwrap_or_default();
        let cell = self.cell()?;
        let grid = surf.grid;
        let layers: Vec<Layer<Cell>> = e
            .layers
            .iter()
            .map(|&name| {
                let spec = match name {
                    LayerName::Circular => e.circular,
                    LayerName::Longitudinal => e.longitudinal,
                };
                let prop = if spec.nonlocal {
                    let fibre = name.fibre();
                    let l0 = SurfaceDiffusion::new(
                        grid,
                        x,
                        Conductivity {
                            fibre,
                            along: spec.sigma_o_along,
                            across: spec.sigma_o_across,
                        },
                    );
                    // Directions 1 = around, 2 = along.
                    let (i, o) = match fibre {
                        FibreDirection::Around => (
                            [spec.sigma_i_along, spec.sigma_i_across],
                            [spec.sigma_o_along, spec.sigma_o_across],
                        ),
                        FibreDirection::Along => (
                            [spec.sigma_i_across, spec.sigma_i_along],
                            [spec.sigma_o_across, spec.sigma_o_along],
                        ),
                    };
                    let (h1, h2) = mean_spacings(grid, x);
                    let p = NonlocalParams {
                        n1: grid.n1,
                        n2: grid.n2,
                        h1,
                        h2,
                        sigma_i: i,
                        sigma_o: o,
                    };
                    let nonlocal = NonlocalOperator::new(&p)
                        .map_err(|m| invalid(&format!("electro.{}", name.as_str()), "", m))?;
                    Propagation::Bidomain {
                        l0,
                        nonlocal: Box::new(nonlocal),
                        psi: vec![0.0; grid.nodes()],
                        npsi: vec![0.0; grid.nodes()],
                    }
                } else {
                    Propagation::Local(SurfaceDiffusion::new(grid, x, spec.effective(name.fibre())))
                };
                Ok(Layer::new(name.as_str(), grid, cell.clone(), prop))
            })
            .collect::<Result<_, ScenarioError>>()?;
        let mut pacemakers = Vec::new();
        for (k, p) in self.pacemakers.iter().enumerate() {
            let centre = p.at.resolve(surf, &format!("pacemaker[{k}]"))?;
            let c = surf.x[centre];
            let mut nodes: Vec<usize> = (0..grid.nodes())
                .filter(|&n| norm(sub(surf.x[n], c)) <= p.radius_cm)
                .collect();
            if nodes.is_empty() {
                nodes.push(centre);
            }
            let layer = e.layers.iter().position(|&l| l == p.layer).unwrap_or(0);
            let train = StimulusTrain {
                amplitude: p.amplitude_ua_per_cm2,
                duration: p.duration_ms,
                count: p.count,
                period: if p.count > 1 {
                    p.period_ms
                } else {
                    p.duration_ms
                },
                start: p.start_ms,
            };
            train
                .validate()
                .map_err(|m| invalid(&format!("pacemaker[{k}]"), "", m))?;
            pacemakers.push(Pacemaker {
                layer,
                nodes,
                train,
            });
        }
        let rest = cell.resting_state()[0];
        let threshold = e.activation_threshold_mv.unwrap_or(match e.model {
            CellKind::Nagumo => 0.5,
            _ => rest + e.activation_rise_mv,
        });
        Ok(
            Tissue::new(layers, pacemakers, e.dt_ms, e.propagation_safety, threshold)
                .with_scheme(e.propagation_scheme),
        )
    }

    /// Probe names and nodes.
    pub fn probe_nodes(
        &self,
        surf: &ReferenceSurface,
    ) -> Result<Vec<(String, usize)>, ScenarioError> {
        self.probes
            .iter()
            .enumerate()
            .map(|(k, p)| Ok((p.name.clone(), p.at.resolve(surf, &format!("probe[{k}]"))?)))
            .collect()
    }
}

/// Mean edge lengths around and along (cm): the frozen spacings of the nonlocal operator.
fn mean_spacings(grid: crate::grid::Grid, x: &[V3]) -> (f64, f64) {
    let (mut a, mut b) = (0.0, 0.0);
    for j in 0..grid.n2 {
        for i in 0..grid.n1 {
            a += norm(sub(x[grid.idx(i + 1, j)], x[grid.idx(i, j)]));
            if j + 1 < grid.n2 {
                b += norm(sub(x[grid.idx(i, j + 1)], x[grid.idx(i, j)]));
            }
        }
    }
    (
        a / grid.nodes() as f64,
        b / (grid.n1 * (grid.n2 - 1)) as f64,
    )
}

impl Location {
    fn check(&self, key: &str) -> Result<(), ScenarioError> {
        let n = self.region.is_some() as u8
            + self.at_deg_cm.is_some() as u8
            + self.node.is_some() as u8;
        if n != 1 {
            return Err(invalid(
                key,
                format!("{n} positions"),
                "give exactly one of region, at_deg_cm, node".into(),
            ));
        }
        if let Some([a, s]) = self.at_deg_cm {
            if !(a.is_finite() && s.is_finite()) {
                return Err(invalid(
                    &format!("{key}.at_deg_cm"),
                    format!("[{a}, {s}]"),
                    "must be finite".into(),
                ));
            }
        }
        Ok(())
    }

    /// The node index on `surf`.
    pub fn resolve(&self, surf: &ReferenceSurface, key: &str) -> Result<usize, ScenarioError> {
        let g = surf.grid;
        if let Some(name) = &self.region {
            let r = surf
                .region_names
                .iter()
                .position(|n| n == name)
                .ok_or_else(|| {
                    invalid(
                        &format!("{key}.region"),
                        name,
                        format!(
                            "is not a region; available: {}",
                            surf.region_names.join(", ")
                        ),
                    )
                })?;
            let members: Vec<usize> = (0..g.nodes())
                .filter(|&k| surf.region[k] as usize == r)
                .collect();
            let mut c = [0.0; 3];
            for &k in &members {
                crate::vec3::add_to(&mut c, surf.x[k]);
            }
            let c = crate::vec3::scale(1.0 / members.len().max(1) as f64, c);
            return members
                .iter()
                .copied()
                .min_by(|&a, &b| norm(sub(surf.x[a], c)).total_cmp(&norm(sub(surf.x[b], c))))
                .ok_or_else(|| {
                    invalid(
                        &format!("{key}.region"),
                        name,
                        "has no nodes on this grid".into(),
                    )
                });
        }
        if let Some([i, j]) = self.node {
            if i >= g.n1 || j >= g.n2 {
                return Err(invalid(
                    &format!("{key}.node"),
                    format!("[{i}, {j}]"),
                    format!("outside the {} × {} grid", g.n1, g.n2),
                ));
            }
            return Ok(g.idx(i, j));
        }
        let [a, s] = self.at_deg_cm.unwrap_or([0.0, 0.0]);
        let smax = *surf.s2_cm.last().unwrap_or(&0.0);
        if !(0.0..=smax).contains(&s) {
            return Err(invalid(
                &format!("{key}.at_deg_cm"),
                format!("[{a}, {s}]"),
                format!("outside the surface: the along-coordinate must be in [0, {smax:.3}] cm"),
            ));
        }
        let i = ((a.rem_euclid(360.0) / 360.0 * g.n1 as f64).round() as usize) % g.n1;
        let j = (0..g.n2)
            .min_by(|&x, &y| {
                (surf.s2_cm[x] - s)
                    .abs()
                    .total_cmp(&(surf.s2_cm[y] - s).abs())
            })
            .unwrap_or(0);
        Ok(g.idx(i, j))
    }
}
