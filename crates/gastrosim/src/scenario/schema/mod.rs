//! The scenario file's schema: one serde struct per table, with its defaults. The physics
//! parameter sets (`[material]`, `[active]`, the cell models of `[electro.*]`) are the
//! physics crate's own parameter structs, deserialized as they are.

mod electro;

pub use electro::{
    CellKind, ElectroSpec, ElectrodeArraySpec, LayerSpec, Location, PacemakerSpec,
    PreconditionerChoice, ProbeSpec, RegionalSpec,
};

use crate::mechanics::{ActiveLaw, MaterialParams};
use serde::{Deserialize, Serialize};

/// A complete scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name (used in `summary.json`).
    pub name: String,
    /// One-line description.
    #[serde(default)]
    pub description: String,
    /// Reference geometry.
    pub geometry: GeometrySpec,
    /// Grid resolution.
    #[serde(default)]
    pub grid: GridSpec,
    /// Membrane material (paper eq 6, the density and the viscosity of eq 1).
    #[serde(default)]
    pub material: MaterialParams,
    /// Intraluminal pressure.
    #[serde(default)]
    pub pressure: PressureSpec,
    /// End-ring conditions.
    #[serde(default)]
    pub boundary: BoundarySpec,
    /// Time stepping and stop rules.
    #[serde(default)]
    pub time: TimeSpec,
    /// Output schedule.
    #[serde(default)]
    pub output: OutputSpec,
    /// Electrical activity (absent: mechanics only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub electro: Option<ElectroSpec>,
    /// Active force law (eq 7) of the coupled model.
    #[serde(default)]
    pub active: ActiveLaw,
    /// Pacemakers (`[[pacemaker]]` tables).
    #[serde(default, rename = "pacemaker", skip_serializing_if = "Vec::is_empty")]
    pub pacemakers: Vec<PacemakerSpec>,
    /// Probes (`[[probe]]` tables).
    #[serde(default, rename = "probe", skip_serializing_if = "Vec::is_empty")]
    pub probes: Vec<ProbeSpec>,
    /// Extracellular electrode arrays (`[[electrodes]]` tables).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub electrodes: Vec<ElectrodeArraySpec>,
    /// Which checks the validation runs (written out only when changed).
    #[serde(default, skip_serializing_if = "ValidationSpec::is_default")]
    pub validation: ValidationSpec,
}

/// `[validation]`: the checks beyond the allowed ranges.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ValidationSpec {
    /// Refuse values outside the plausible ranges (`docs/parameters.md`, "Plausible
    /// ranges"); `false` lets a deliberate experiment with extreme values through.
    pub plausible_ranges: bool,
}

impl Default for ValidationSpec {
    fn default() -> Self {
        Self {
            plausible_ranges: true,
        }
    }
}

impl ValidationSpec {
    fn is_default(&self) -> bool {
        *self == Self::default()
    }
}

/// Kind of reference surface.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GeometryKind {
    /// Parametric human stomach (centreline + elliptical sections).
    Stomach,
    /// Circular cylinder along +z.
    Cylinder,
    /// Surface of revolution from a `(z, r)` profile.
    Revolution,
    /// Sphere with two polar openings.
    Sphere,
    /// A triangulated tube read from a file (`docs/geometry.md`).
    Mesh,
}

/// Length unit of a mesh file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum LengthUnit {
    /// Millimetres (imaging and segmentation tools).
    #[default]
    #[serde(rename = "mm")]
    Mm,
    /// Centimetres (gastrosim's unit).
    #[serde(rename = "cm")]
    Cm,
    /// Metres.
    #[serde(rename = "m")]
    M,
}

impl LengthUnit {
    /// Centimetres per unit.
    pub fn cm(self) -> f64 {
        match self {
            Self::Mm => 0.1,
            Self::Cm => 1.0,
            Self::M => 100.0,
        }
    }
}

/// `[geometry]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GeometrySpec {
    /// `stomach`, `cylinder`, `revolution` or `sphere`.
    pub kind: GeometryKind,
    /// Cylinder / sphere radius (cm).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius_cm: Option<f64>,
    /// Cylinder length (cm).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub length_cm: Option<f64>,
    /// Sphere: radius of the two polar openings (cm).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub opening_radius_cm: Option<f64>,
    /// Revolution: meridian profile `[[z, r], …]` (cm).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub profile_cm: Option<Vec<[f64; 2]>>,
    /// Stomach: nodes `[[x, y, a, b], …]` (mm); default: the scaffold of docs/paper-notes.md §5 + cardia.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nodes_mm: Option<Vec<[f64; 4]>>,
    /// Named along-bands `[{name, upto}, …]` (fractions of the along-coordinate). Default:
    /// cardia/fundus/body/antrum/pylorus for the stomach, proximal/middle/distal otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bands: Option<Vec<BandSpec>>,
    /// Cross the bands with greater/lesser curvature and anterior/posterior (default: true
    /// for the stomach and a mesh with anatomy, false otherwise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quadrants: Option<bool>,
    /// Mesh: the file (STL, OBJ, PLY, VTP, VTK), relative to the scenario file's folder, or
    /// `builtin:segmented-stomach`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file: Option<String>,
    /// Mesh: the file's length unit (default mm).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub units: Option<LengthUnit>,
    /// Mesh: a point (cm) near the start ring (the cardia): the nearer boundary loop starts
    /// the tube. Default: the loop with the lowest-numbered vertex.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_cm: Option<[f64; 3]>,
    /// Mesh: a point (cm) on the side where the angle starts (the greater curvature).
    /// Default: the convex side of the centreline's bend.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub angle_origin_cm: Option<[f64; 3]>,
    /// Mesh: the stomach's words, bands and quadrants (default true).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub anatomy: Option<bool>,
    /// Mesh: take the regions from this per-vertex array of integer labels (PLY vertex
    /// property, VTK/VTP point array) instead of bands and quadrants.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub region_array: Option<String>,
    /// Mesh with `region_array`: the regions' names, one per distinct label in increasing
    /// order of the label (default `label-<value>`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub region_names: Option<Vec<String>>,
}

impl GeometrySpec {
    /// Whether the surface has the stomach's anatomy (bands, quadrants, words).
    pub fn anatomy(&self) -> bool {
        match self.kind {
            GeometryKind::Stomach => true,
            GeometryKind::Mesh => self.anatomy.unwrap_or(true),
            _ => false,
        }
    }
}

/// One along-band.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BandSpec {
    /// Band name.
    pub name: String,
    /// Upper end of the band as a fraction of the along-coordinate, in (0, 1].
    pub upto: f64,
}

/// `[grid]`: either node counts or a target spacing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct GridSpec {
    /// Nodes around (periodic), ≥ 8. Default 64.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub around: Option<usize>,
    /// Rings along, ≥ 3. Default 64.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub along: Option<usize>,
    /// Target node spacing (cm); sets `around` from the largest circumference and `along`
    /// from the mean meridian length when those are not given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spacing_cm: Option<f64>,
    /// The electrical layers' grid: the mechanics grid refined by this integer factor in
    /// both directions (`r·around × r·(along − 1) + 1` nodes), electromechanical runs only.
    /// Default 1 (one grid).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub electro_refinement: Option<usize>,
}

/// Pressure law names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PressureKind {
    /// Prescribed pressure.
    Constant,
    /// Adiabatic gas law (eq 15).
    Adiabatic,
}

/// `[pressure]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PressureSpec {
    /// `constant` or `adiabatic`.
    pub law: PressureKind,
    /// Pressure (constant) or p0 (adiabatic), kPa.
    #[serde(rename = "p_kPa")]
    pub p_kpa: f64,
    /// Adiabatic exponent γ (1).
    pub gamma: f64,
    /// Adiabatic: volume at which p = p0 (mL); default: the reference volume.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[serde(rename = "v0_mL")]
    pub v0_ml: Option<f64>,
    /// Linear ramp from 0 over this time (s); 0 = applied at once.
    pub ramp_s: f64,
}

impl Default for PressureSpec {
    fn default() -> Self {
        Self {
            law: PressureKind::Constant,
            p_kpa: 0.2,
            gamma: 1.41,
            v0_ml: None,
            ramp_s: 0.5,
        }
    }
}

/// End-ring condition names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EndKind {
    /// Fixed ring.
    Clamped,
    /// Ring free to slide along the end axis.
    Slide,
}

/// `[boundary]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BoundarySpec {
    /// Start ring (j = 0; the cardia on the stomach).
    pub start: EndKind,
    /// End ring (j = n2−1; the pylorus on the stomach).
    pub end: EndKind,
}

impl Default for BoundarySpec {
    fn default() -> Self {
        Self {
            start: EndKind::Clamped,
            end: EndKind::Clamped,
        }
    }
}

/// Time-stepping modes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TimeMode {
    /// Damped (kinetic damping) relaxation to static equilibrium.
    Relax,
    /// Explicit dynamics with the physical masses and viscosity.
    Dynamic,
    /// No mechanics: the surface stays at its reference shape (electrical runs).
    Frozen,
    /// The coupled model (paper §5.2): inflation to static equilibrium (as `relax`), then
    /// the electrical activity and the mechanics together for `t_end_s`, with the viscous
    /// term implicit.
    Electromechanical,
}

/// `[time]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TimeSpec {
    /// `relax` or `dynamic`.
    pub mode: TimeMode,
    /// Time step (s); omit for automatic (a fraction `safety` of the measured stability
    /// limit, re-measured during the run). In `electromechanical` mode: the mechanics step,
    /// rounded down to a multiple of `electro.dt_ms` (the inflation always uses the
    /// automatic step).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dt_s: Option<f64>,
    /// Fraction of the stability limit used by the automatic step, in (0, 1].
    pub safety: f64,
    /// Electromechanical runs: fraction of the measured elastic limit used by the mechanics
    /// step of the coupled phase, in (0, 1] (the viscous damping is implicit there).
    pub coupled_safety: f64,
    /// End time (s): the end of a dynamic run, the time limit of a relaxation, the duration
    /// of the coupled phase of an electromechanical run.
    pub t_end_s: f64,
    /// Step limit (relaxation, and the inflation of an electromechanical run).
    pub max_steps: u64,
    /// Relaxation stops when ‖net force‖ / ‖pressure force‖ on the free nodes is below this.
    pub tolerance: f64,
}

impl Default for TimeSpec {
    fn default() -> Self {
        Self {
            mode: TimeMode::Relax,
            dt_s: None,
            safety: 0.5,
            coupled_safety: 0.8,
            t_end_s: 60.0,
            max_steps: 2_000_000,
            tolerance: 1e-6,
        }
    }
}

/// `[output]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OutputSpec {
    /// Interval between VTK frames (s of simulated time); omit for the first and last only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub every_s: Option<f64>,
    /// Write `fields.pvd` + `fields/*.vts`.
    pub vtk: bool,
    /// Write PNG maps of the final state in `maps/`.
    pub maps: bool,
    /// Also write PNG maps at these times (s), in `maps/t_<time>s/`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub maps_at_s: Vec<f64>,
    /// Sampling interval of `probes.csv` (ms).
    pub probe_every_ms: f64,
    /// Electromechanical runs: sampling interval of the per-region envelope over the run
    /// (`regions_over_run.csv`, `summary.json` → `coupling.regions_over_run`) (ms).
    pub peaks_every_ms: f64,
    /// Electromechanical runs: write `figures/` (Fig. 1 and Fig. 2 analogues as 3D views and
    /// envelopes, probe traces, an animation of the output frames).
    pub figures: bool,
    /// Electromechanical runs: interval between the frames of `figures/animation.gif` (s).
    pub animation_every_s: f64,
    /// Write `checkpoint.gsck` (the whole state of the run, for `gastrosim run --resume`)
    /// every `checkpoint_every_s`, on an interrupt and at the end.
    pub checkpoint: bool,
    /// Interval between checkpoints (s of simulated time).
    pub checkpoint_every_s: f64,
}

impl Default for OutputSpec {
    fn default() -> Self {
        Self {
            every_s: None,
            vtk: true,
            maps: true,
            maps_at_s: Vec::new(),
            probe_every_ms: 1.0,
            peaks_every_ms: 1.0,
            figures: true,
            animation_every_s: 0.1,
            checkpoint: true,
            checkpoint_every_s: 1.0,
        }
    }
}
