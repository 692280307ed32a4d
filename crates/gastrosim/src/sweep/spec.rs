//! A sweep file: the base scenario, the design, the parameters and the outputs
//! (`docs/sweeps.md` lists every key).

use super::design::{Kind, Scale};
use super::SweepError;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// The most points a sweep may have (each is a folder and a row of the table).
pub const MAX_POINTS: usize = 100_000;

/// A sweep file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Spec {
    /// The sweep's name (default: the file's stem).
    #[serde(default)]
    pub name: Option<String>,
    /// The scenario every point starts from.
    pub base: Base,
    /// How the points are chosen.
    pub design: DesignSpec,
    /// The parameters (at least one).
    #[serde(rename = "parameter", default)]
    pub parameters: Vec<ParameterSpec>,
    /// The outputs of the table, by name (as `gastrosim converge` names them; default: the
    /// volume, the activated areas, the probes' activation times and the whole surface's
    /// largest values).
    #[serde(default)]
    pub outputs: Vec<String>,
    /// Times (s) of the activated-area outputs (default: `output.maps_at_s` and the end).
    #[serde(default)]
    pub output_times_s: Vec<f64>,
}

/// The base scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Base {
    /// A built-in scenario's name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scenario: Option<String>,
    /// A scenario file, relative to the sweep file's folder.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file: Option<PathBuf>,
    /// Overrides of every point (`key=value`, as `--set`).
    #[serde(default)]
    pub set: Vec<String>,
}

/// The design.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DesignSpec {
    /// `list`, `grid`, `latin-hypercube`, `sobol` or `saltelli`.
    pub kind: Kind,
    /// Number of points (`latin-hypercube`, `sobol`) or of base rows (`saltelli`: `samples ×
    /// (parameters + 2)` points).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub samples: Option<usize>,
    /// Seed of the Latin hypercube's permutations and of the bootstrap.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Bootstrap resamples of the Sobol indices' intervals (`saltelli`).
    #[serde(default = "default_resamples")]
    pub resamples: usize,
}

fn default_seed() -> u64 {
    2026
}

fn default_resamples() -> usize {
    500
}

/// One parameter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParameterSpec {
    /// A scenario key (`material.c2`, `pacemaker.0.radius_cm`, …).
    pub key: String,
    /// Its values (`list`, `grid`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub values: Option<Vec<toml::Value>>,
    /// The lower end of its range (`latin-hypercube`, `sobol`, `saltelli`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min: Option<f64>,
    /// The upper end of its range.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max: Option<f64>,
    /// `linear` (default) or `log`.
    #[serde(default)]
    pub scale: Scale,
}

pub(super) fn bad(key: impl Into<String>, value: impl ToString, allowed: &str) -> SweepError {
    SweepError::Spec {
        key: key.into(),
        value: value.to_string(),
        allowed: allowed.into(),
    }
}

impl Spec {
    /// Parse a sweep file's text (`source` names it in errors) with `key.path=value`
    /// overrides of the sweep file itself (`design.samples=8`, as `--set` takes them).
    pub fn with_overrides(text: &str, source: &str, sets: &[String]) -> Result<Self, SweepError> {
        if sets.is_empty() {
            return Self::from_toml(text, source);
        }
        let mut table: toml::Table =
            text.parse()
                .map_err(|e: toml::de::Error| SweepError::Parse {
                    source_name: source.into(),
                    msg: e.message().to_string(),
                })?;
        for s in sets {
            crate::scenario::apply_override(&mut table, s).map_err(|e| SweepError::Parse {
                source_name: "--set".into(),
                msg: e.to_string(),
            })?;
        }
        let text = toml::to_string(&table).map_err(|e| SweepError::Parse {
            source_name: source.into(),
            msg: e.to_string(),
        })?;
        Self::from_toml(
            &text,
            &format!("{source} with --set {}", sets.join(" --set ")),
        )
    }

    /// Parse a sweep file's text (`source` names it in errors).
    pub fn from_toml(text: &str, source: &str) -> Result<Self, SweepError> {
        toml::from_str(text).map_err(|e| SweepError::Parse {
            source_name: source.into(),
            msg: e.message().to_string()
                + &e.span()
                    .map(|s| {
                        let line = text[..s.start].matches('\n').count() + 1;
                        format!(" (line {line})")
                    })
                    .unwrap_or_default(),
        })
    }

    /// Whether `other` runs the same points (the same base, design and parameters; the
    /// outputs, their times, the name and the bootstrap may differ).
    pub fn same_runs(&self, other: &Spec) -> bool {
        let (a, b) = (&self.design, &other.design);
        self.base == other.base
            && self.parameters == other.parameters
            && a.kind == b.kind
            && a.samples == b.samples
            && (a.seed == b.seed || a.kind != Kind::LatinHypercube)
    }

    /// The design's size and the parameters' values or ranges, checked.
    pub(super) fn check(&self) -> Result<(), SweepError> {
        let k = self.parameters.len();
        if k == 0 {
            return Err(bad(
                "parameter",
                "(none)",
                "a sweep needs at least one [[parameter]] with a key",
            ));
        }
        match (&self.base.scenario, &self.base.file) {
            (Some(_), Some(_)) => {
                return Err(bad(
                    "base",
                    "scenario and file",
                    "give one of base.scenario (a built-in) or base.file (a scenario file)",
                ))
            }
            (None, None) => {
                return Err(bad(
                    "base",
                    "(empty)",
                    "give base.scenario (a built-in) or base.file (a scenario file)",
                ))
            }
            _ => {}
        }
        let kind = self.design.kind;
        for (i, p) in self.parameters.iter().enumerate() {
            let name = |f: &str| format!("parameter[{i}].{f}");
            if self.parameters[..i].iter().any(|q| q.key == p.key) {
                return Err(bad(name("key"), &p.key, "each key may be swept once"));
            }
            if kind.samples_ranges() {
                if p.values.is_some() {
                    return Err(bad(
                        name("values"),
                        "(a list)",
                        &format!(
                            "design.kind = {} samples a range: give min and max, not values",
                            kind.name()
                        ),
                    ));
                }
                let (lo, hi) = match (p.min, p.max) {
                    (Some(lo), Some(hi)) => (lo, hi),
                    _ => {
                        return Err(bad(
                            name(if p.min.is_none() { "min" } else { "max" }),
                            "(missing)",
                            &format!("design.kind = {} needs min and max", kind.name()),
                        ))
                    }
                };
                if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                    return Err(bad(
                        name("max"),
                        hi,
                        &format!("must be finite and above min = {lo}"),
                    ));
                }
                if p.scale == Scale::Log && lo <= 0.0 {
                    return Err(bad(name("min"), lo, "must be > 0 on a log scale"));
                }
            } else {
                if p.min.is_some() || p.max.is_some() {
                    return Err(bad(
                        name(if p.min.is_some() { "min" } else { "max" }),
                        p.min.or(p.max).unwrap_or_default(),
                        &format!(
                            "design.kind = {} takes values, not a range (a range is sampled by latin-hypercube, sobol or saltelli)",
                            kind.name()
                        ),
                    ));
                }
                match &p.values {
                    Some(v) if !v.is_empty() => {}
                    _ => {
                        return Err(bad(
                            name("values"),
                            "(missing or empty)",
                            &format!("design.kind = {} needs a list of values", kind.name()),
                        ))
                    }
                }
            }
        }
        // The Sobol direction numbers are Joe & Kuo's first 1000 dimensions.
        let dims = match kind {
            Kind::Sobol => k,
            Kind::Saltelli => 2 * k,
            _ => 0,
        };
        if dims > 1000 {
            return Err(bad(
                "parameter",
                format!("{k} parameters"),
                &format!(
                    "design.kind = {} takes at most {} parameters (a Sobol sequence of at most 1000 dimensions)",
                    kind.name(),
                    if kind == Kind::Saltelli { 500 } else { 1000 }
                ),
            ));
        }
        let points = self.points_count()?;
        if points == 0 || points > MAX_POINTS {
            return Err(bad(
                "design",
                format!("{points} points"),
                &format!("a sweep has 1 … {MAX_POINTS} points"),
            ));
        }
        if let Some(t) = self
            .output_times_s
            .iter()
            .find(|t| !(t.is_finite() && **t >= 0.0))
        {
            return Err(bad("output_times_s", t, "times must be finite and ≥ 0 s"));
        }
        if kind == Kind::Saltelli && self.design.resamples > 100_000 {
            return Err(bad(
                "design.resamples",
                self.design.resamples,
                "must be at most 100000",
            ));
        }
        Ok(())
    }

    /// The number of points of the design.
    fn points_count(&self) -> Result<usize, SweepError> {
        let k = self.parameters.len();
        let len = |p: &ParameterSpec| p.values.as_ref().map_or(0, Vec::len);
        let samples = || {
            self.design.samples.ok_or_else(|| {
                bad(
                    "design.samples",
                    "(missing)",
                    &format!(
                        "design.kind = {} needs a number of samples",
                        self.design.kind.name()
                    ),
                )
            })
        };
        Ok(match self.design.kind {
            Kind::List => {
                let n = len(&self.parameters[0]);
                if let Some((i, p)) = self
                    .parameters
                    .iter()
                    .enumerate()
                    .find(|(_, p)| len(p) != n)
                {
                    return Err(bad(
                        format!("parameter[{i}].values"),
                        format!("{} values", len(p)),
                        &format!(
                            "design.kind = list needs lists of one length ({n}, as parameter[0]); use grid for every combination"
                        ),
                    ));
                }
                n
            }
            Kind::Grid => self
                .parameters
                .iter()
                .try_fold(1usize, |acc, p| acc.checked_mul(len(p)))
                .unwrap_or(usize::MAX),
            Kind::LatinHypercube | Kind::Sobol => samples()?,
            Kind::Saltelli => {
                let n = samples()?;
                if n < 2 {
                    return Err(bad(
                        "design.samples",
                        n,
                        "saltelli needs at least 2 base rows",
                    ));
                }
                n.saturating_mul(k + 2)
            }
        })
    }
}
