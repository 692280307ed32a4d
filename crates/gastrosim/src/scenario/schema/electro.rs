//! The schema of the electrical tables: `[electro]`, `[electro.circular]`,
//! `[electro.longitudinal]`, the cell-model parameter tables, `[[pacemaker]]`, `[[probe]]`.

use crate::electro::aliev2000::Aliev2000Params;
use crate::electro::diffusion::{Conductivity, FibreDirection};
use crate::electro::hh1952::Hh1952Params;
use crate::electro::nagumo::NagumoParams;
use crate::electro::smooth_muscle::SmoothMuscleParams;
use crate::electro::{LayerKind, PropagationScheme, Splitting};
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
    /// The slow-wave cell of Aliev, Richards & Wikswo (2000).
    Aliev2000,
}

impl CellKind {
    /// The names of every cell model, as the scenario and `--model` spell them.
    pub const NAMES: &'static str = "smooth-muscle, hh1952, nagumo, aliev2000";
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
    pub(crate) fn isotropic(s: f64) -> Self {
        Self {
            sigma_i_along: s,
            sigma_i_across: s,
            sigma_o_along: s,
            sigma_o_across: s,
            nonlocal: false,
        }
    }
    /// The monodomain (harmonic) effective conductivity σ_iσ_o/(σ_i+σ_o) per direction:
    /// exact when the anisotropy ratios are equal (docs/paper-notes.md §2).
    pub fn effective(&self, fibre: FibreDirection) -> Conductivity {
        let h = |a: f64, b: f64| a * b / (a + b);
        Conductivity {
            fibre,
            along: h(self.sigma_i_along, self.sigma_o_along),
            across: h(self.sigma_i_across, self.sigma_o_across),
        }
    }
}

impl RegionalSpec {
    /// Does the entry apply to layer `kind` (every layer when `layers` is empty)?
    pub fn applies_to(&self, kind: LayerKind) -> bool {
        self.layers.is_empty() || self.layers.contains(&kind)
    }
}

impl ElectroSpec {
    /// The conductivities of layer `kind`.
    pub fn layer_spec(&self, kind: LayerKind) -> LayerSpec {
        match kind {
            LayerKind::Circular => self.circular,
            LayerKind::Longitudinal => self.longitudinal,
            LayerKind::Icc => self.icc,
        }
    }
}

/// `electro.preconditioner`: the implicit solves' preconditioner, or `auto`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PreconditionerChoice {
    /// `ring` on an undeformed surface of revolution (a cylinder, a sphere, a surface of
    /// revolution, in a run without mechanics), `multigrid` otherwise.
    #[default]
    Auto,
    /// One geometric multigrid V-cycle.
    Multigrid,
    /// The exact solve of the ring-averaged operator.
    Ring,
}

/// `[electro]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ElectroSpec {
    /// Cell model of every layer.
    pub model: CellKind,
    /// Simulated layers.
    pub layers: Vec<LayerKind>,
    /// Reaction time step (ms); propagation is sub-cycled below its explicit limit.
    pub dt_ms: f64,
    /// Fraction of the explicit propagation limit used by each sub-step, in (0, 1].
    pub propagation_safety: f64,
    /// Integration of the propagation: `euler` sub-steps, one `rkl1` super-step, or one
    /// implicit `crank-nicolson` or `backward-euler` step (a linear solve).
    pub propagation_scheme: PropagationScheme,
    /// Composition of reaction and propagation in a step: `godunov` (reaction, then
    /// propagation) or `strang` (half reaction, propagation, half reaction in reverse order:
    /// second order with `crank-nicolson`).
    pub splitting: Splitting,
    /// Lookup tables of the cell step's potential-dependent coefficients (gate updates) at
    /// the reaction step, as openCARP does; `false` evaluates the rates exactly at every node
    /// and step.
    pub lookup_tables: bool,
    /// Implicit schemes: relative residual at which each linear solve stops, in (0, 0.1].
    pub implicit_tolerance: f64,
    /// Implicit schemes: iteration limit of each linear solve (a solve that reaches it stops
    /// the run with an error).
    pub implicit_max_iterations: usize,
    /// Implicit schemes: the preconditioner of the linear solves, `multigrid` (a geometric
    /// V-cycle; iterations independent of the grid), `ring` (the exact solve of the
    /// ring-averaged operator) or `auto` (`ring` on a surface of revolution that stays
    /// undeformed, where it is exact for the local operator; `multigrid` otherwise).
    pub preconditioner: PreconditionerChoice,
    /// Electromechanical runs: re-assemble the propagation operators on the deformed surface
    /// after every mechanics step (the paper's `g/λ` feedback).
    pub stretch_feedback: bool,
    /// Interval between re-assemblies of the propagation operators on the deformed surface
    /// (ms; rounded to whole mechanics steps). The surface moves by far less than a grid
    /// spacing in a millisecond.
    pub feedback_interval_ms: f64,
    /// Activation threshold (mV, absolute); default: rest + `activation_rise_mV`.
    #[serde(
        rename = "activation_threshold_mV",
        skip_serializing_if = "Option::is_none"
    )]
    pub activation_threshold_mv: Option<f64>,
    /// Rise above rest that marks activation when no threshold is given (mV; for the
    /// dimensionless Nagumo model, 0.5 × this value in units of u … see docs).
    #[serde(rename = "activation_rise_mV")]
    pub activation_rise_mv: f64,
    /// Circular layer conductivities.
    pub circular: LayerSpec,
    /// Longitudinal layer conductivities.
    pub longitudinal: LayerSpec,
    /// ICC network conductivities.
    pub icc: LayerSpec,
    /// The gap-junction conductance between the ICC network and each muscle layer at a
    /// node (mS/cm²; `docs/model.md`, "The ICC network and its coupling").
    #[serde(rename = "icc_coupling_mS_per_cm2")]
    pub icc_coupling_ms_per_cm2: f64,
    /// The ICC network's cell: the slow-wave cell with these parameters (the oscillating
    /// ICC set by default).
    pub icc_cell: Aliev2000Params,
    /// Cell parameters set by region (`[[electro.regional]]`).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub regional: Vec<RegionalSpec>,
    /// Smooth-muscle cell parameters.
    pub smooth_muscle: SmoothMuscleParams,
    /// HH-1952 parameters.
    pub hh1952: Hh1952Params,
    /// Nagumo parameters.
    pub nagumo: NagumoParams,
    /// Slow-wave cell parameters.
    pub aliev2000: Aliev2000Params,
}

impl Default for ElectroSpec {
    fn default() -> Self {
        Self {
            model: CellKind::SmoothMuscle,
            layers: vec![LayerKind::Circular, LayerKind::Longitudinal],
            dt_ms: 0.05,
            propagation_safety: 0.8,
            propagation_scheme: PropagationScheme::CrankNicolson,
            splitting: Splitting::Strang,
            lookup_tables: true,
            implicit_tolerance: 1e-6,
            implicit_max_iterations: 200,
            preconditioner: PreconditionerChoice::Auto,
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
            icc: LayerSpec::isotropic(2e-4),
            icc_coupling_ms_per_cm2: 1e-4,
            icc_cell: Aliev2000Params::default(),
            regional: Vec::new(),
            smooth_muscle: SmoothMuscleParams::default(),
            hh1952: Hh1952Params::default(),
            nagumo: NagumoParams::default(),
            aliev2000: Aliev2000Params::default(),
        }
    }
}

/// `[[electro.regional]]`: a region's own cell kinetics. The nodes are those of `region`,
/// those within `radius_cm` of the point `at_deg_cm`, or the ring of `along_cm`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RegionalSpec {
    /// A region name (`antrum-greater-anterior`) or a band (`antrum`: all its regions).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub region: Option<String>,
    /// The centre of a disc `[angle (deg), along (cm)]`, as a pacemaker's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub at_deg_cm: Option<[f64; 2]>,
    /// The disc's radius (cm, reference surface), with `at_deg_cm`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius_cm: Option<f64>,
    /// A ring all around: the nodes whose along-coordinate is in `[from, to]` (cm).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub along_cm: Option<[f64; 2]>,
    /// The layers it applies to (default: every simulated layer).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub layers: Vec<LayerKind>,
    /// Rate factor of the cell kinetics (> 0): every rate of the cell's equations at the
    /// region's nodes × this factor, an exact rescaling of its time (an oscillating cell's
    /// intrinsic frequency × the factor).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate: Option<f64>,
    /// Factor of the layer's conductivities at the region's nodes (> 0; local layers only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub conductivity_factor: Option<f64>,
    /// The ICC network is absent at the region's nodes (ICC depletion): no cell there, no
    /// current through it, no coupling to the muscle (`layers = ["icc"]` only).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub absent: bool,
}

/// `[[electrodes]]`: an array of extracellular electrodes over the surface, as in
/// high-resolution serosal mapping: `rows` along the stomach × `columns` around it,
/// `spacing_mm` apart on the surface, `height_mm` off it (`docs/model.md`, "Extracellular
/// potentials"); frozen runs only.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ElectrodeArraySpec {
    /// Column prefix in `electrodes.csv` and the key in `summary.json`.
    pub name: String,
    /// The array's centre `[angle (deg), along (cm)]` on the reference surface.
    pub at_deg_cm: [f64; 2],
    /// Electrodes along the stomach.
    #[serde(default = "default_rows")]
    pub rows: usize,
    /// Electrodes around it.
    #[serde(default = "default_columns")]
    pub columns: usize,
    /// Centre-to-centre distance on the surface (mm).
    #[serde(default = "default_spacing", rename = "spacing_mm")]
    pub spacing_mm: f64,
    /// Distance of the electrodes from the surface, outwards (mm).
    #[serde(default = "default_height", rename = "height_mm")]
    pub height_mm: f64,
    /// Conductivity of the volume conductor around the stomach (mS/cm).
    #[serde(default = "default_sigma_b", rename = "sigma_mS_per_cm")]
    pub sigma_ms_per_cm: f64,
    /// Membrane area of the wall per unit of its surface (1).
    #[serde(default = "default_kappa")]
    pub membrane_area_ratio: f64,
    /// Sampling interval (ms).
    #[serde(default = "default_electrode_every", rename = "every_ms")]
    pub every_ms: f64,
}

fn default_rows() -> usize {
    8
}
fn default_columns() -> usize {
    16
}
fn default_spacing() -> f64 {
    7.62
}
fn default_height() -> f64 {
    1.0
}
fn default_sigma_b() -> f64 {
    ELECTRODE_SIGMA_B
}
fn default_kappa() -> f64 {
    ELECTRODE_KAPPA
}
fn default_electrode_every() -> f64 {
    100.0
}

/// The default conductivity of the medium around the stomach (mS/cm): `docs/parameters.md`.
pub const ELECTRODE_SIGMA_B: f64 = 2.0;
/// The default membrane area per unit wall area (1): `docs/parameters.md`.
pub const ELECTRODE_KAPPA: f64 = 240.0;

/// Where a pacemaker or a probe sits: exactly one of `region`, `at_deg_cm`, `node`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Location {
    /// A region name: the node of the region nearest to the region's centroid (on the grid
    /// it is resolved on: the layers' for a pacemaker, each grid's for a probe).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub region: Option<String>,
    /// `[angle from the θ = 0 line (deg), distance along (cm)]`: a pacemaker's centre is
    /// this point itself ([`Location::point`]), a probe records at each grid's nearest node.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub at_deg_cm: Option<[f64; 2]>,
    /// `[i, j]` indices of the mechanics grid.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub node: Option<[usize; 2]>,
}

/// `[[pacemaker]]`: a train of current pulses on a patch of one layer (the paper's
/// pacemaker cell "of a given amplitude φ0 and duration t_d", applied as a current density).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PacemakerSpec {
    /// Layer.
    pub layer: LayerKind,
    /// Position.
    #[serde(flatten)]
    pub at: Location,
    /// Patch radius (cm): nodes within it (reference distance) are stimulated; at least one.
    #[serde(default = "default_radius")]
    pub radius_cm: f64,
    /// Pulse current density (µA/cm², positive depolarises).
    #[serde(rename = "amplitude_uA_per_cm2")]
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
