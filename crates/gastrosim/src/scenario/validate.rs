//! Validation of a scenario: every value against its allowed range, before anything is
//! built. Each error names the key, the value and what is allowed.

use super::error::{finite, finite_ge, finite_gt, invalid, param_error};
use super::schema::{CellKind, GeometryKind, Location, TimeMode};
use super::{Scenario, ScenarioError};
use crate::electro::{CellModel, LayerKind};
use crate::grid::Grid;

impl Scenario {
    /// Check every value; errors name the key, the value and the allowed range.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        self.material
            .validate()
            .map_err(|e| param_error("material", &e))?;
        let p = &self.pressure;
        finite_ge("pressure.p_kPa", p.p_kpa, 0.0)?;
        if !(p.gamma.is_finite() && p.gamma >= 1.0 && p.gamma <= 3.0) {
            return Err(invalid(
                "pressure.gamma",
                p.gamma,
                "must be in [1, 3]".into(),
            ));
        }
        finite_ge("pressure.ramp_s", p.ramp_s, 0.0)?;
        if let Some(v) = p.v0_ml {
            finite_gt("pressure.v0_mL", v, 0.0)?;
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
        if let Some(r) = g.electro_refinement {
            if !(1..=16).contains(&r) {
                return Err(invalid(
                    "grid.electro_refinement",
                    r,
                    "must be an integer in [1, 16]".into(),
                ));
            }
            if r > 1 && self.time.mode != TimeMode::Electromechanical {
                return Err(invalid(
                    "grid.electro_refinement",
                    r,
                    "applies to electromechanical runs only (a run on a fixed surface refines \
                     its one grid with grid.around and grid.along)"
                        .into(),
                ));
            }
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
        finite_gt(
            "output.checkpoint_every_s",
            self.output.checkpoint_every_s,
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
        finite_gt("output.peaks_every_ms", self.output.peaks_every_ms, 0.0)?;
        self.validate_electro()?;
        self.validate_probes()?;
        self.validate_electrodes()?;
        super::ranges::check_plausible(self)?;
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
            GeometryKind::Mesh => match geo.file.as_deref() {
                None | Some("") => {
                    return Err(invalid(
                        "geometry.file",
                        "(missing)",
                        "required for kind = \"mesh\": an STL, OBJ, PLY, VTP or VTK file".into(),
                    ))
                }
                Some(_) => {
                    for (key, p) in [
                        ("geometry.start_cm", geo.start_cm),
                        ("geometry.angle_origin_cm", geo.angle_origin_cm),
                    ] {
                        if let Some(p) = p {
                            if p.iter().any(|c| !c.is_finite()) {
                                return Err(invalid(
                                    key,
                                    format!("{p:?}"),
                                    "three finite numbers (cm)".into(),
                                ));
                            }
                        }
                    }
                }
            },
        }
        if geo.region_names.is_some() && geo.region_array.is_none() {
            return Err(invalid(
                "geometry.region_names",
                "(given)",
                "only with geometry.region_array".into(),
            ));
        }
        if geo.region_array.is_some() && (geo.bands.is_some() || geo.quadrants.is_some()) {
            return Err(invalid(
                "geometry.region_array",
                geo.region_array.clone().unwrap_or_default(),
                "the regions come from the labels: not with geometry.bands or geometry.quadrants"
                    .into(),
            ));
        }
        if let Some(names) = &geo.region_names {
            for (k, n) in names.iter().enumerate() {
                check_name(&format!("geometry.region_names[{k}]"), n)?;
                if names[..k].contains(n) {
                    return Err(invalid(
                        &format!("geometry.region_names[{k}]"),
                        n,
                        "region names must be unique".into(),
                    ));
                }
            }
        }
        if geo.kind != GeometryKind::Mesh {
            for (key, given) in [
                ("file", geo.file.is_some()),
                ("units", geo.units.is_some()),
                ("start_cm", geo.start_cm.is_some()),
                ("angle_origin_cm", geo.angle_origin_cm.is_some()),
                ("anatomy", geo.anatomy.is_some()),
                ("region_array", geo.region_array.is_some()),
                ("region_names", geo.region_names.is_some()),
            ] {
                if given {
                    return Err(invalid(
                        &format!("geometry.{key}"),
                        "(given)",
                        format!("only for kind = \"mesh\", not \"{}\"", kind_name(geo.kind)),
                    ));
                }
            }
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
                check_name(&format!("geometry.bands[{k}].name"), &b.name)?;
                if let Some(first) = bands[..k].iter().position(|c| c.name == b.name) {
                    return Err(invalid(
                        &format!("geometry.bands[{k}].name"),
                        &b.name,
                        format!("is already the name of geometry.bands[{first}]; band names must be unique"),
                    ));
                }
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
        self.active
            .validate()
            .map_err(|e| param_error("active", &e))?;
        finite_gt("electro.dt_ms", e.dt_ms, 0.0)?;
        finite_gt("electro.feedback_interval_ms", e.feedback_interval_ms, 0.0)?;
        if !(e.propagation_safety > 0.0 && e.propagation_safety <= 1.0) {
            return Err(invalid(
                "electro.propagation_safety",
                e.propagation_safety,
                "must be in (0, 1]".into(),
            ));
        }
        if !(e.implicit_tolerance > 0.0 && e.implicit_tolerance <= 0.1) {
            return Err(invalid(
                "electro.implicit_tolerance",
                e.implicit_tolerance,
                "must be in (0, 0.1]".into(),
            ));
        }
        if !(1..=100_000).contains(&e.implicit_max_iterations) {
            return Err(invalid(
                "electro.implicit_max_iterations",
                e.implicit_max_iterations,
                "must be in 1 ..= 100000".into(),
            ));
        }
        if e.layers.is_empty() {
            return Err(invalid(
                "electro.layers",
                "[]",
                "needs at least one of \"circular\", \"longitudinal\", \"icc\"".into(),
            ));
        }
        if let Some(t) = e.activation_threshold_mv {
            finite("electro.activation_threshold_mV", t)?;
        }
        finite_gt("electro.activation_rise_mV", e.activation_rise_mv, 0.0)?;
        for (name, l) in [
            ("circular", &e.circular),
            ("longitudinal", &e.longitudinal),
            ("icc", &e.icc),
        ] {
            for (k, v) in [
                ("sigma_i_along_mS", l.sigma_i_along),
                ("sigma_i_across_mS", l.sigma_i_across),
                ("sigma_o_along_mS", l.sigma_o_along),
                ("sigma_o_across_mS", l.sigma_o_across),
            ] {
                finite_gt(&format!("electro.{name}.{k}"), v, 0.0)?;
            }
        }
        if let Some((k, l)) = e
            .layers
            .iter()
            .enumerate()
            .find(|(k, l)| e.layers[..*k].contains(l))
        {
            return Err(invalid(
                "electro.layers",
                format!("[{}] (entry {k})", l.name()),
                "lists a layer twice; each of circular, longitudinal, icc at most once".into(),
            ));
        }
        if e.layers.contains(&LayerKind::Icc) && e.model == CellKind::Nagumo {
            return Err(invalid(
                "electro.model",
                "nagumo",
                "is dimensionless, and the icc layer's cell (aliev2000) is in mV: use aliev2000, smooth-muscle or hh1952 for the muscle layers with an icc layer".into(),
            ));
        }
        let g = e.icc_coupling_ms_per_cm2;
        if !(g.is_finite() && (0.0..=1e3).contains(&g)) {
            return Err(invalid(
                "electro.icc_coupling_mS_per_cm2",
                g,
                "must be in [0, 1000] mS/cm²".into(),
            ));
        }
        e.icc_cell
            .validate()
            .map_err(|m| param_error("electro.icc_cell", &m))?;
        for (k, r) in e.regional.iter().enumerate() {
            for (name, v) in [
                ("rate", r.rate),
                ("conductivity_factor", r.conductivity_factor),
            ] {
                if let Some(v) = v {
                    if !(v.is_finite() && v > 0.0 && v <= 100.0) {
                        return Err(invalid(
                            &format!("electro.regional[{k}].{name}"),
                            v,
                            "must be in (0, 100]".into(),
                        ));
                    }
                }
            }
            if r.absent {
                if r.layers != [LayerKind::Icc] {
                    return Err(invalid(
                        &format!("electro.regional[{k}].layers"),
                        format!(
                            "[{}]",
                            r.layers.iter().map(|l| l.name()).collect::<Vec<_>>().join(", ")
                        ),
                        "must be [\"icc\"] with `absent = true`: only the ICC network can be absent".into(),
                    ));
                }
                if r.rate.is_some() || r.conductivity_factor.is_some() {
                    return Err(invalid(
                        &format!("electro.regional[{k}].absent"),
                        "true",
                        "takes no `rate` or `conductivity_factor`: an absent network has neither"
                            .into(),
                    ));
                }
            } else if r.rate.is_none() && r.conductivity_factor.is_none() {
                return Err(invalid(
                    &format!("electro.regional[{k}]"),
                    "(no factor)",
                    "needs `rate`, `conductivity_factor`, both, or `absent = true`".into(),
                ));
            }
            if let Some(rad) = r.radius_cm {
                finite_gt(&format!("electro.regional[{k}].radius_cm"), rad, 0.0)?;
            }
            if let Some([a, b]) = r.along_cm {
                if !(a.is_finite() && b.is_finite() && a <= b) {
                    return Err(invalid(
                        &format!("electro.regional[{k}].along_cm"),
                        format!("[{a}, {b}]"),
                        "must be [from, to] cm with from ≤ to".into(),
                    ));
                }
            }
            if let Some(l) = r.layers.iter().find(|l| !e.layers.contains(l)) {
                return Err(invalid(
                    &format!("electro.regional[{k}].layers"),
                    l.name(),
                    format!(
                        "is not a simulated layer; electro.layers = [{}]",
                        e.layers
                            .iter()
                            .map(|l| l.name())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                ));
            }
        }
        // The reaction step: each model's step is stable for any dt but accurate only below
        // its hint; far above it the results are meaningless, so refuse. A node with a rate
        // factor r takes steps of r·dt.
        for &layer in &e.layers {
            let cell = if layer == LayerKind::Icc {
                self.icc_cell()
            } else {
                self.cell()
            };
            let Ok(cell) = cell else { continue };
            let r = e
                .regional
                .iter()
                .filter(|g| g.applies_to(layer))
                .filter_map(|g| g.rate)
                .fold(1.0, f64::max);
            let hint = cell.dt_max_hint();
            if r * e.dt_ms > 20.0 * hint {
                let why = if r > 1.0 {
                    format!(" (at the rate factor {r} of electro.regional, steps of {} ms in the {layer} layer)", r * e.dt_ms)
                } else {
                    String::new()
                };
                return Err(invalid(
                    "electro.dt_ms",
                    e.dt_ms,
                    format!("is more than 20 × the accuracy limit {hint} ms of the {} model{why}; use ≤ {} ms", cell.name(), 20.0 * hint / r),
                ));
            }
        }
        match e.model {
            CellKind::SmoothMuscle => e
                .smooth_muscle
                .validate()
                .map_err(|m| param_error("electro.smooth_muscle", &m))?,
            CellKind::Hh1952 => e
                .hh1952
                .validate()
                .map_err(|m| param_error("electro.hh1952", &m))?,
            CellKind::Nagumo => e
                .nagumo
                .validate()
                .map_err(|m| param_error("electro.nagumo", &m))?,
            CellKind::Aliev2000 => e
                .aliev2000
                .validate()
                .map_err(|m| param_error("electro.aliev2000", &m))?,
        }
        for (k, p) in self.pacemakers.iter().enumerate() {
            let key = |f: &str| format!("pacemaker[{k}].{f}");
            if !e.layers.contains(&p.layer) {
                return Err(invalid(
                    &key("layer"),
                    p.layer.name(),
                    "is not among electro.layers".into(),
                ));
            }
            finite_ge(&key("radius_cm"), p.radius_cm, 0.0)?;
            finite(&key("amplitude_uA_per_cm2"), p.amplitude_ua_per_cm2)?;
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
        Ok(())
    }
}

/// A name that becomes part of file names, CSV columns and table keys: non-empty, without
/// commas, quotes or control characters.
fn check_name(key: &str, name: &str) -> Result<(), ScenarioError> {
    if name.is_empty() || name.contains([',', '"']) || name.chars().any(char::is_control) {
        return Err(invalid(
            key,
            name,
            "must be non-empty, without commas, quotes or control characters (tabs, newlines)"
                .into(),
        ));
    }
    Ok(())
}

impl Scenario {
    /// Probe names (unique, usable as CSV column prefixes) and positions.
    fn validate_probes(&self) -> Result<(), ScenarioError> {
        for (k, p) in self.probes.iter().enumerate() {
            check_name(&format!("probe[{k}].name"), &p.name)?;
            p.at.check(&format!("probe[{k}]"))?;
            if let Some(first) = self.probes[..k].iter().position(|q| q.name == p.name) {
                return Err(invalid(
                    &format!("probe[{k}].name"),
                    &p.name,
                    format!("is already the name of probe[{first}]; probe names must be unique"),
                ));
            }
        }
        Ok(())
    }
}

impl Scenario {
    /// Electrode arrays: unique names, a place on the surface, sizes and constants in range,
    /// a frozen run with electrical layers (the memory of the weights is checked where the
    /// grid is known, [`Scenario::electrode_arrays`]).
    fn validate_electrodes(&self) -> Result<(), ScenarioError> {
        for (k, a) in self.electrodes.iter().enumerate() {
            let key = |f: &str| format!("electrodes[{k}].{f}");
            check_name(&key("name"), &a.name)?;
            if let Some(first) = self.electrodes[..k].iter().position(|b| b.name == a.name) {
                return Err(invalid(
                    &key("name"),
                    &a.name,
                    format!(
                        "is already the name of electrodes[{first}]; array names must be unique"
                    ),
                ));
            }
            if self.time.mode != TimeMode::Frozen || self.electro.is_none() {
                return Err(invalid(
                    "electrodes",
                    format!("[{}]", a.name),
                    "need time.mode = \"frozen\" with an [electro] section (the electrodes see the fixed reference surface)".into(),
                ));
            }
            let [deg, cm] = a.at_deg_cm;
            if !(deg.is_finite() && cm.is_finite()) {
                return Err(invalid(
                    &key("at_deg_cm"),
                    format!("[{deg}, {cm}]"),
                    "must be finite [angle (deg), along (cm)]".into(),
                ));
            }
            for (f, v) in [("rows", a.rows), ("columns", a.columns)] {
                if !(1..=64).contains(&v) {
                    return Err(invalid(&key(f), v, "must be in 1 … 64".into()));
                }
            }
            for (f, v, hi) in [
                ("spacing_mm", a.spacing_mm, 100.0),
                ("height_mm", a.height_mm, 100.0),
                ("sigma_mS_per_cm", a.sigma_ms_per_cm, 1000.0),
                ("membrane_area_ratio", a.membrane_area_ratio, 1e6),
            ] {
                if !(v.is_finite() && v > 0.0 && v <= hi) {
                    return Err(invalid(&key(f), v, format!("must be in (0, {hi}]")));
                }
            }
            finite_gt(&key("every_ms"), a.every_ms, 0.0)?;
        }
        Ok(())
    }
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
}

pub(crate) fn kind_name(k: GeometryKind) -> &'static str {
    match k {
        GeometryKind::Stomach => "stomach",
        GeometryKind::Cylinder => "cylinder",
        GeometryKind::Revolution => "revolution",
        GeometryKind::Sphere => "sphere",
        GeometryKind::Mesh => "mesh",
    }
}
