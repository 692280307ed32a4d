//! Scenario files: serde types, defaults, `--set` overrides and validation. This is the only
//! module that knows the file format (TOML). Every dimensional key carries its unit in its
//! name (`p_kpa`, `t_end_s`, `radius_cm`, …); material constants use the paper's names with
//! the units listed in `docs/parameters.md`.

use crate::geometry::{self, Band, GeometryError, ReferenceSurface, Sides};
use crate::grid::Grid;
use crate::mechanics::{self, EndCondition, Law, Membrane, Pressure, PressureLaw, Wrinkling};
use crate::units;
use serde::{Deserialize, Serialize};

mod cell;
mod electro;
pub use cell::CellScenario;
pub use electro::{
    CellKind, ElectroSpec, LayerName, LayerSpec, Location, PacemakerSpec, ProbeSpec,
};

/// Errors in a scenario: parse errors and invalid values, each naming the key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScenarioError {
    /// The text is not valid TOML or does not match the schema (unknown key, wrong type).
    #[error("scenario{}: {msg}", .source_name.as_ref().map(|s| format!(" {s}")).unwrap_or_default())]
    Parse {
        /// File or scenario name, if known.
        source_name: Option<String>,
        /// One-line description from the parser (names the key and the line).
        msg: String,
    },
    /// A value is out of its allowed range.
    #[error("{key} = {value}: {allowed}")]
    Invalid {
        /// Dotted key path, e.g. `material.c1`.
        key: String,
        /// The offending value.
        value: String,
        /// What is allowed.
        allowed: String,
    },
    /// A `--set` override is malformed or names no key.
    #[error("--set {arg}: {why}")]
    Override {
        /// The override as given.
        arg: String,
        /// What is wrong.
        why: String,
    },
    /// Unknown built-in scenario name.
    #[error("no built-in scenario named '{0}' (available: {1})")]
    UnknownBuiltin(String, String),
}

impl From<GeometryError> for ScenarioError {
    fn from(e: GeometryError) -> Self {
        match e {
            GeometryError::Invalid {
                key,
                value,
                allowed,
            } => ScenarioError::Invalid {
                key,
                value,
                allowed,
            },
            other => ScenarioError::Invalid {
                key: "geometry".into(),
                value: "(the resolved surface)".into(),
                allowed: other.to_string(),
            },
        }
    }
}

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
    /// Membrane material.
    #[serde(default)]
    pub material: MaterialSpec,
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
    pub active: crate::mechanics::ActiveLaw,
    /// Pacemakers (`[[pacemaker]]` tables).
    #[serde(default, rename = "pacemaker", skip_serializing_if = "Vec::is_empty")]
    pub pacemakers: Vec<PacemakerSpec>,
    /// Probes (`[[probe]]` tables).
    #[serde(default, rename = "probe", skip_serializing_if = "Vec::is_empty")]
    pub probes: Vec<ProbeSpec>,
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
    /// Stomach: nodes `[[x, y, a, b], …]` (mm); default: the scaffold of NOTES §5 + cardia.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nodes_mm: Option<Vec<[f64; 4]>>,
    /// Named along-bands `[{name, upto}, …]` (fractions of the along-coordinate). Default:
    /// cardia/fundus/body/antrum/pylorus for the stomach, proximal/middle/distal otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bands: Option<Vec<BandSpec>>,
    /// Cross the bands with greater/lesser curvature and anterior/posterior (default: true
    /// for the stomach, false otherwise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quadrants: Option<bool>,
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
}

/// Material law names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LawKind {
    /// The paper's eq 6 (+ shear term).
    Miftahof,
    /// Incompressible neo-Hookean membrane.
    NeoHookean,
}

/// Compression handling names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WrinklingKind {
    /// No special treatment.
    None,
    /// Tension field: fibres do not carry compression.
    TensionField,
}

/// `[material]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MaterialSpec {
    /// `miftahof` (paper eq 6) or `neo-hookean`.
    pub law: LawKind,
    /// c1 (mN/cm).
    pub c1: f64,
    /// c2 (mN/cm).
    pub c2: f64,
    /// c3 (mN/cm).
    pub c3: f64,
    /// c4 (1).
    pub c4: f64,
    /// c5 (1).
    pub c5: f64,
    /// c6 (1).
    pub c6: f64,
    /// c14 (mN/cm).
    pub c14: f64,
    /// Shear modulus on the fibre angle (mN/cm).
    pub c_shear: f64,
    /// Neo-Hookean μH (mN/cm).
    pub mu_h: f64,
    /// `none` or `tension-field`.
    pub wrinkling: WrinklingKind,
    /// Areal density ρ0 = ρh (g/cm²).
    pub rho0_g_per_cm2: f64,
    /// Viscosity k of eq 1 (mN·s/cm).
    pub k_mn_s_per_cm: f64,
}

impl Default for MaterialSpec {
    fn default() -> Self {
        let m = mechanics::Miftahof::default();
        Self {
            law: LawKind::Miftahof,
            c1: m.c1,
            c2: m.c2,
            c3: m.c3,
            c4: m.c4,
            c5: m.c5,
            c6: m.c6,
            c14: m.c14,
            c_shear: m.c_shear,
            mu_h: 10.0,
            wrinkling: WrinklingKind::TensionField,
            rho0_g_per_cm2: 0.3,
            k_mn_s_per_cm: 20.0,
        }
    }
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
    pub p_kpa: f64,
    /// Adiabatic exponent γ (1).
    pub gamma: f64,
    /// Adiabatic: volume at which p = p0 (mL); default: the reference volume.
    #[serde(default, skip_serializing_if = "Option::is_none")]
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
    /// Electromechanical runs: write `figures/` (Fig. 1 and Fig. 2 analogues as 3D views and
    /// envelopes, probe traces, an animation of the output frames).
    pub figures: bool,
    /// Electromechanical runs: interval between the frames of `figures/animation.gif` (s).
    pub animation_every_s: f64,
}

impl Default for OutputSpec {
    fn default() -> Self {
        Self {
            every_s: None,
            vtk: true,
            maps: true,
            maps_at_s: Vec::new(),
            probe_every_ms: 1.0,
            figures: true,
            animation_every_s: 0.04,
        }
    }
}

/// Built-in scenarios: `(name, one-line description, file text)`.
pub const BUILTINS: &[(&str, &str, &str)] = &[
    (
        "electromechanical",
        "Paper §5.2: inflation, then two pacemakers (n = 5) driving the coupled model for 6 s",
        include_str!("../../../../scenarios/electromechanical.toml"),
    ),
    (
        "inflation",
        "Paper §5.1: the stomach inflated to static equilibrium",
        include_str!("../../../../scenarios/inflation.toml"),
    ),
    (
        "cylinder",
        "A long clamped cylinder under pressure (hoop equilibrium check)",
        include_str!("../../../../scenarios/cylinder.toml"),
    ),
    (
        "cable-hh1952",
        "Hodgkin–Huxley 1952 axon as a tube: conduction velocity (published 18.8 m/s)",
        include_str!("../../../../scenarios/cable-hh1952.toml"),
    ),
    (
        "waves",
        "Paper §5.2 electrical waves: two pacemakers (n = 5) on the frozen stomach",
        include_str!("../../../../scenarios/waves.toml"),
    ),
];

/// The scenario run by `gastrosim run` without arguments.
pub const DEFAULT_SCENARIO: &str = "electromechanical";

/// One line from a toml error: "line N: `the offending line`: message".
fn describe_toml_error(e: &toml::de::Error, text: &str) -> String {
    let msg = e.message().replace('\n', " ");
    match e.span() {
        Some(span) => {
            let line_no = text[..span.start.min(text.len())].matches('\n').count() + 1;
            let line = text.lines().nth(line_no - 1).unwrap_or("").trim();
            format!("line {line_no}: `{line}`: {msg}")
        }
        None => msg,
    }
}

impl Scenario {
    /// Parse TOML text, apply `key.path=value` overrides, and validate.
    pub fn from_toml(
        text: &str,
        source_name: Option<&str>,
        overrides: &[String],
    ) -> Result<Self, ScenarioError> {
        let parse_err = |msg: String| ScenarioError::Parse {
            source_name: source_name.map(str::to_string),
            msg,
        };
        let mut value: toml::Table = text
            .parse::<toml::Table>()
            .map_err(|e| parse_err(describe_toml_error(&e, text)))?;
        // Deserialise from text so that errors carry a position: the file itself, or (with
        // overrides) the file with the overrides applied.
        let effective = if overrides.is_empty() {
            text.to_string()
        } else {
            for o in overrides {
                apply_override(&mut value, o)?;
            }
            toml::to_string(&value).map_err(|e| parse_err(e.to_string()))?
        };
        let scn: Scenario = toml::from_str(&effective)
            .map_err(|e| parse_err(describe_toml_error(&e, &effective)))?;
        scn.validate()?;
        Ok(scn)
    }

    /// A built-in scenario by name, with overrides.
    pub fn builtin(name: &str, overrides: &[String]) -> Result<Self, ScenarioError> {
        let (_, _, text) = BUILTINS
            .iter()
            .find(|(n, _, _)| *n == name)
            .ok_or_else(|| {
                ScenarioError::UnknownBuiltin(
                    name.into(),
                    BUILTINS.iter().map(|b| b.0).collect::<Vec<_>>().join(", "),
                )
            })?;
        Self::from_toml(text, Some(name), overrides)
    }

    /// The resolved scenario as TOML text.
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).unwrap_or_else(|e| format!("# could not serialise: {e}\n"))
    }

    /// Check every value; errors name the key, the value and the allowed range.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        let m = &self.material;
        finite_ge("material.c1", m.c1, 0.0)?;
        finite_ge("material.c2", m.c2, 0.0)?;
        finite("material.c3", m.c3)?;
        finite_ge("material.c4", m.c4, 0.0)?;
        finite_ge("material.c5", m.c5, 0.0)?;
        finite("material.c6", m.c6)?;
        finite_ge("material.c14", m.c14, 0.0)?;
        finite_ge("material.c_shear", m.c_shear, 0.0)?;
        finite_gt("material.rho0_g_per_cm2", m.rho0_g_per_cm2, 0.0)?;
        finite_ge("material.k_mn_s_per_cm", m.k_mn_s_per_cm, 0.0)?;
        match m.law {
            LawKind::Miftahof => {
                if m.c3 * m.c3 >= m.c1 * m.c2 && (m.c1 > 0.0 || m.c2 > 0.0) {
                    return Err(invalid(
                        "material.c3",
                        m.c3,
                        format!("must satisfy c3² < c1·c2 = {} (convexity)", m.c1 * m.c2),
                    ));
                }
                if m.c6 * m.c6 > m.c4 * m.c5 {
                    return Err(invalid(
                        "material.c6",
                        m.c6,
                        format!("must satisfy c6² ≤ c4·c5 = {} (convexity)", m.c4 * m.c5),
                    ));
                }
                if m.c1 + m.c14 * m.c4 <= 0.0 || m.c2 + m.c14 * m.c5 <= 0.0 {
                    return Err(invalid("material.c1", m.c1, "the law needs a positive stiffness in both fibre directions (c1 + c14·c4 > 0 and c2 + c14·c5 > 0)".into()));
                }
            }
            LawKind::NeoHookean => {
                finite_gt("material.mu_h", m.mu_h, 0.0)?;
                if m.wrinkling != WrinklingKind::None {
                    return Err(invalid(
                        "material.wrinkling",
                        "tension-field",
                        "the neo-Hookean law supports only wrinkling = \"none\"".into(),
                    ));
                }
            }
        }
        let p = &self.pressure;
        finite_ge("pressure.p_kpa", p.p_kpa, 0.0)?;
        if !(p.gamma.is_finite() && p.gamma >= 1.0 && p.gamma <= 3.0) {
            return Err(invalid(
                "pressure.gamma",
                p.gamma,
                "must be in [1, 3]".into(),
            ));
        }
        finite_ge("pressure.ramp_s", p.ramp_s, 0.0)?;
        if let Some(v) = p.v0_ml {
            finite_gt("pressure.v0_ml", v, 0.0)?;
        }
        let g = &self.grid;
        if let Some(a) = g.around {
            if !(Grid::MIN_AROUND..=8192).contains(&a) {
                return Err(invalid(
                    "grid.around",
                    a,
                    format!("must be in [{}, 8192]", Grid::MIN_AROUND),
                ));
            }
        }
        if let Some(a) = g.along {
            if !(Grid::MIN_ALONG..=8192).contains(&a) {
                return Err(invalid(
                    "grid.along",
                    a,
                    format!("must be in [{}, 8192]", Grid::MIN_ALONG),
                ));
            }
        }
        if let Some(h) = g.spacing_cm {
            finite_gt("grid.spacing_cm", h, 0.0)?;
        }
        let t = &self.time;
        if let Some(dt) = t.dt_s {
            finite_gt("time.dt_s", dt, 0.0)?;
        }
        if !(t.safety > 0.0 && t.safety <= 1.0) {
            return Err(invalid("time.safety", t.safety, "must be in (0, 1]".into()));
        }
        if !(t.coupled_safety > 0.0 && t.coupled_safety <= 1.0) {
            return Err(invalid(
                "time.coupled_safety",
                t.coupled_safety,
                "must be in (0, 1]".into(),
            ));
        }
        finite_gt("time.t_end_s", t.t_end_s, 0.0)?;
        finite_gt(
            "output.animation_every_s",
            self.output.animation_every_s,
            0.0,
        )?;
        if t.max_steps == 0 {
            return Err(invalid("time.max_steps", 0, "must be ≥ 1".into()));
        }
        finite_gt("time.tolerance", t.tolerance, 0.0)?;
        if let Some(e) = self.output.every_s {
            finite_gt("output.every_s", e, 0.0)?;
        }
        for (k, &t) in self.output.maps_at_s.iter().enumerate() {
            finite_ge(&format!("output.maps_at_s[{k}]"), t, 0.0)?;
        }
        finite_gt("output.probe_every_ms", self.output.probe_every_ms, 0.0)?;
        self.validate_electro()?;
        let geo = &self.geometry;
        let need = |key: &str, v: Option<f64>| -> Result<f64, ScenarioError> {
            v.ok_or_else(|| {
                invalid(
                    &format!("geometry.{key}"),
                    "(missing)",
                    format!("required for kind = \"{}\"", kind_name(geo.kind)),
                )
            })
        };
        match geo.kind {
            GeometryKind::Cylinder => {
                finite_gt("geometry.radius_cm", need("radius_cm", geo.radius_cm)?, 0.0)?;
                finite_gt("geometry.length_cm", need("length_cm", geo.length_cm)?, 0.0)?;
            }
            GeometryKind::Sphere => {
                let r = need("radius_cm", geo.radius_cm)?;
                finite_gt("geometry.radius_cm", r, 0.0)?;
                let o = need("opening_radius_cm", geo.opening_radius_cm)?;
                if !(o > 0.0 && o < r) {
                    return Err(invalid(
                        "geometry.opening_radius_cm",
                        o,
                        format!("must be in (0, radius_cm = {r})"),
                    ));
                }
            }
            GeometryKind::Revolution => {
                if geo.profile_cm.is_none() {
                    return Err(invalid(
                        "geometry.profile_cm",
                        "(missing)",
                        "required for kind = \"revolution\"".into(),
                    ));
                }
            }
            GeometryKind::Stomach => {}
        }
        if let Some(bands) = &geo.bands {
            if bands.is_empty() {
                return Err(invalid(
                    "geometry.bands",
                    "[]",
                    "needs at least one band".into(),
                ));
            }
            let mut prev = 0.0;
            for (k, b) in bands.iter().enumerate() {
                if !(b.upto > prev && b.upto <= 1.0) {
                    return Err(invalid(
                        &format!("geometry.bands[{k}].upto"),
                        b.upto,
                        format!("must increase and lie in ({prev}, 1]"),
                    ));
                }
                prev = b.upto;
            }
            if (prev - 1.0).abs() > 1e-12 {
                return Err(invalid(
                    "geometry.bands",
                    prev,
                    "the last band must end at upto = 1".into(),
                ));
            }
        }
        Ok(())
    }

    /// Build the reference surface (resolving the grid size).
    pub fn reference_surface(&self) -> Result<ReferenceSurface, ScenarioError> {
        let grid = self.resolved_grid()?;
        self.surface_on(grid)
    }

    /// Grid size after applying `spacing_cm` (measured on a coarse sampling of the surface).
    pub fn resolved_grid(&self) -> Result<Grid, ScenarioError> {
        let g = &self.grid;
        let (mut n1, mut n2) = (g.around, g.along);
        if let Some(h) = g.spacing_cm {
            if n1.is_none() || n2.is_none() {
                let probe = self.surface_on(Grid::new(96, 96))?;
                let (circ, merid) = extents(&probe);
                n1 = n1.or(Some(((circ / h).ceil() as usize).max(Grid::MIN_AROUND)));
                n2 = n2.or(Some(((merid / h).ceil() as usize + 1).max(Grid::MIN_ALONG)));
            }
        }
        let (n1, n2) = (n1.unwrap_or(64), n2.unwrap_or(64));
        if n1 > 8192 || n2 > 8192 {
            return Err(invalid(
                "grid.spacing_cm",
                g.spacing_cm.unwrap_or(0.0),
                format!("gives a {n1} × {n2} grid; at most 8192 per direction"),
            ));
        }
        Ok(Grid::new(n1, n2))
    }

    /// The scenario with the grid written out as node counts.
    pub fn resolved(&self) -> Result<Scenario, ScenarioError> {
        let g = self.resolved_grid()?;
        let mut s = self.clone();
        s.grid = GridSpec {
            around: Some(g.n1),
            along: Some(g.n2),
            spacing_cm: self.grid.spacing_cm,
        };
        Ok(s)
    }

    fn surface_on(&self, grid: Grid) -> Result<ReferenceSurface, ScenarioError> {
        let geo = &self.geometry;
        let bands: Vec<Band> = match &geo.bands {
            Some(b) => b
                .iter()
                .map(|b| Band {
                    name: b.name.clone(),
                    upto: b.upto,
                })
                .collect(),
            None if geo.kind == GeometryKind::Stomach => stomach_bands(),
            None => geometry::thirds(),
        };
        let sides = if geo.quadrants.unwrap_or(geo.kind == GeometryKind::Stomach) {
            Sides::Quadrants
        } else {
            Sides::None
        };
        let s = match geo.kind {
            GeometryKind::Cylinder => geometry::build(
                &geometry::Cylinder {
                    radius: geo.radius_cm.unwrap_or(1.0),
                    length: geo.length_cm.unwrap_or(1.0),
                },
                grid,
                &bands,
                sides,
            )?,
            GeometryKind::Sphere => geometry::build(
                &geometry::Sphere {
                    radius: geo.radius_cm.unwrap_or(1.0),
                    opening: geo.opening_radius_cm.unwrap_or(0.5),
                },
                grid,
                &bands,
                sides,
            )?,
            GeometryKind::Revolution => {
                let prof = geo
                    .profile_cm
                    .clone()
                    .unwrap_or_default()
                    .into_iter()
                    .map(|p| (p[0], p[1]))
                    .collect();
                geometry::build(&geometry::Revolution::new(prof)?, grid, &bands, sides)?
            }
            GeometryKind::Stomach => {
                let nodes = geo
                    .nodes_mm
                    .clone()
                    .unwrap_or_else(|| geometry::DEFAULT_STOMACH_NODES_MM.to_vec());
                geometry::build(&geometry::StomachShape::new(&nodes)?, grid, &bands, sides)?
            }
        };
        Ok(s)
    }

    /// The material law in internal form.
    pub fn law(&self) -> Law {
        let m = &self.material;
        match m.law {
            LawKind::Miftahof => Law::Miftahof(mechanics::Miftahof {
                c1: m.c1,
                c2: m.c2,
                c3: m.c3,
                c4: m.c4,
                c5: m.c5,
                c6: m.c6,
                c14: m.c14,
                c_shear: m.c_shear,
                wrinkling: match m.wrinkling {
                    WrinklingKind::None => Wrinkling::None,
                    WrinklingKind::TensionField => Wrinkling::TensionField,
                },
            }),
            LawKind::NeoHookean => Law::NeoHookean(mechanics::NeoHookean { mu_h: m.mu_h }),
        }
    }

    /// The membrane operator on a reference surface (internal units).
    pub fn membrane(&self, surf: &ReferenceSurface) -> Membrane {
        let end = |k: EndKind| match k {
            EndKind::Clamped => EndCondition::Clamped,
            EndKind::Slide => EndCondition::Slide,
        };
        let p = &self.pressure;
        let mut mem = Membrane::new(
            surf,
            self.law(),
            self.material.rho0_g_per_cm2 * units::G_PER_CM2,
            self.material.k_mn_s_per_cm * units::MN_S_PER_CM,
            [end(self.boundary.start), end(self.boundary.end)],
            Pressure {
                law: PressureLaw::Constant { p: 0.0 },
                ramp: p.ramp_s * units::SECOND,
            },
        );
        let v_ref = mem.volume(&surf.x);
        mem.pressure.law = match p.law {
            PressureKind::Constant => PressureLaw::Constant {
                p: p.p_kpa * units::KPA,
            },
            PressureKind::Adiabatic => PressureLaw::Adiabatic {
                p0: p.p_kpa * units::KPA,
                v0: p.v0_ml.map(|v| v / units::ML).unwrap_or(v_ref),
                gamma: p.gamma,
            },
        };
        mem
    }
}

/// Default stomach bands (fractions of the centreline length from the cardia).
pub fn stomach_bands() -> Vec<Band> {
    [
        ("cardia", 0.10),
        ("fundus", 0.30),
        ("body", 0.66),
        ("antrum", 0.92),
        ("pylorus", 1.0),
    ]
    .iter()
    .map(|(n, u)| Band {
        name: n.to_string(),
        upto: *u,
    })
    .collect()
}

fn kind_name(k: GeometryKind) -> &'static str {
    match k {
        GeometryKind::Stomach => "stomach",
        GeometryKind::Cylinder => "cylinder",
        GeometryKind::Revolution => "revolution",
        GeometryKind::Sphere => "sphere",
    }
}

/// Largest ring circumference and mean meridian length of a surface (cm).
fn extents(s: &ReferenceSurface) -> (f64, f64) {
    let g = s.grid;
    let mut circ: f64 = 0.0;
    for j in 0..g.n2 {
        let c: f64 = (0..g.n1)
            .map(|i| crate::vec3::norm(crate::vec3::sub(s.x[g.idx(i + 1, j)], s.x[g.idx(i, j)])))
            .sum();
        circ = circ.max(c);
    }
    let mut mer = 0.0;
    for i in 0..g.n1 {
        for j in 0..g.n2 - 1 {
            mer += crate::vec3::norm(crate::vec3::sub(s.x[g.idx(i, j + 1)], s.x[g.idx(i, j)]));
        }
    }
    (circ, mer / g.n1 as f64)
}

pub(crate) fn invalid(key: &str, value: impl std::fmt::Display, allowed: String) -> ScenarioError {
    ScenarioError::Invalid {
        key: key.into(),
        value: value.to_string(),
        allowed,
    }
}
pub(crate) fn finite(key: &str, v: f64) -> Result<(), ScenarioError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(invalid(key, v, "must be finite".into()))
    }
}
pub(crate) fn finite_ge(key: &str, v: f64, lo: f64) -> Result<(), ScenarioError> {
    if v.is_finite() && v >= lo {
        Ok(())
    } else {
        Err(invalid(key, v, format!("must be finite and ≥ {lo}")))
    }
}
pub(crate) fn finite_gt(key: &str, v: f64, lo: f64) -> Result<(), ScenarioError> {
    if v.is_finite() && v > lo {
        Ok(())
    } else {
        Err(invalid(key, v, format!("must be finite and > {lo}")))
    }
}

/// Apply one `a.b.c=value` override to a TOML table. The value is parsed as a TOML value
/// (number, bool, array, quoted string); a bare word is taken as a string.
pub fn apply_override(root: &mut toml::Table, arg: &str) -> Result<(), ScenarioError> {
    let err = |why: &str| ScenarioError::Override {
        arg: arg.into(),
        why: why.into(),
    };
    let (path, raw) = arg
        .split_once('=')
        .ok_or_else(|| err("expected key.path=value"))?;
    let path = path.trim();
    if path.is_empty() || path.split('.').any(|p| p.trim().is_empty()) {
        return Err(err("empty key"));
    }
    let raw = raw.trim();
    let value: toml::Value = match format!("v = {raw}").parse::<toml::Table>() {
        Ok(mut t) => t.remove("v").unwrap_or(toml::Value::String(raw.into())),
        Err(_) => toml::Value::String(raw.into()),
    };
    let keys: Vec<&str> = path.split('.').map(str::trim).collect();
    let mut table = root;
    for k in &keys[..keys.len() - 1] {
        let entry = table
            .entry(k.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        table = entry
            .as_table_mut()
            .ok_or_else(|| err(&format!("'{k}' is not a table")))?;
    }
    table.insert(keys[keys.len() - 1].to_string(), value);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtins_parse_and_validate() {
        for (name, _, _) in BUILTINS {
            let s = Scenario::builtin(name, &[]).unwrap_or_else(|e| panic!("{name}: {e}"));
            let again = Scenario::from_toml(&s.to_toml(), None, &[]).unwrap();
            assert_eq!(s, again, "round trip of {name}");
        }
    }

    #[test]
    fn errors_name_the_key() {
        let e = Scenario::builtin("cylinder", &["material.c1=-5".into()]).unwrap_err();
        assert!(e.to_string().starts_with("material.c1 = -5"), "{e}");
        let e = Scenario::builtin("cylinder", &["material.bogus=1".into()]).unwrap_err();
        assert!(e.to_string().contains("bogus"), "{e}");
        let e = Scenario::builtin("cylinder", &["grid.around=3".into()]).unwrap_err();
        assert!(e.to_string().contains("grid.around = 3"), "{e}");
        let e = Scenario::builtin("cylinder", &["pressure.p_kpa=\"high\"".into()]).unwrap_err();
        assert!(e.to_string().contains("p_kpa"), "{e}");
        let e = Scenario::builtin("cylinder", &["time.dt_s=nan".into()]).unwrap_err();
        assert!(e.to_string().contains("time.dt_s"), "{e}");
        let e = Scenario::from_toml("name = \"x\"\n[geometry]\nkind = \"cylinder\"\n", None, &[])
            .unwrap_err();
        assert!(e.to_string().contains("geometry.radius_cm"), "{e}");
        let e = Scenario::from_toml("name = [", Some("bad.toml"), &[]).unwrap_err();
        assert!(e.to_string().starts_with("scenario bad.toml"), "{e}");
    }

    #[test]
    fn overrides_set_nested_values() {
        let s = Scenario::builtin(
            "cylinder",
            &["grid.around=24".into(), "pressure.law=adiabatic".into()],
        )
        .unwrap();
        assert_eq!(s.grid.around, Some(24));
        assert_eq!(s.pressure.law, PressureKind::Adiabatic);
    }

    #[test]
    fn spacing_sets_the_grid() {
        let s = Scenario::builtin("cylinder", &[]).unwrap();
        let mut s2 = s.clone();
        s2.grid = GridSpec {
            around: None,
            along: None,
            spacing_cm: Some(0.5),
        };
        let g = s2.resolved_grid().unwrap();
        let r = s.geometry.radius_cm.unwrap();
        let l = s.geometry.length_cm.unwrap();
        assert_eq!(
            g.n1,
            ((2.0 * std::f64::consts::PI * r * (std::f64::consts::PI / 96.0).sin()
                / (std::f64::consts::PI / 96.0))
                / 0.5)
                .ceil() as usize
        );
        assert_eq!(g.n2, (l / 0.5).ceil() as usize + 1);
    }
}
