//! The single-cell run of `gastrosim cell`: a model, its parameters and a stimulus train.

use super::deprecated::{as_typed, rename_keys, rename_overrides, Deprecation, CELL_RENAMES};
use super::error::{finite_gt, invalid, param_error};
use super::schema::CellKind;
use super::{apply_override, ScenarioError};
use crate::electro::aliev2000::Aliev2000Params;
use crate::electro::hh1952::Hh1952Params;
use crate::electro::model::Cell;
use crate::electro::nagumo::NagumoParams;
use crate::electro::single_cell::StimulusTrain;
use crate::electro::smooth_muscle::SmoothMuscleParams;
use serde::{Deserialize, Serialize};

/// A single-cell experiment (keys as in `[electro]`, plus the stimulus).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CellScenario {
    /// Model.
    pub model: CellKind,
    /// Time step (ms).
    pub dt_ms: f64,
    /// End time (ms).
    pub t_end_ms: f64,
    /// Record every this many steps.
    pub record_every: usize,
    /// Stimulus train: amplitude (µA/cm²), duration (ms), count, period (ms), start (ms).
    pub stimulus: StimulusTrain,
    /// Smooth-muscle parameters.
    pub smooth_muscle: SmoothMuscleParams,
    /// HH-1952 parameters.
    pub hh1952: Hh1952Params,
    /// Nagumo parameters.
    pub nagumo: NagumoParams,
    /// Slow-wave cell parameters.
    pub aliev2000: Aliev2000Params,
}

impl Default for CellScenario {
    fn default() -> Self {
        Self {
            model: CellKind::SmoothMuscle,
            dt_ms: 0.01,
            t_end_ms: 1500.0,
            record_every: 10,
            stimulus: StimulusTrain {
                amplitude: 30.0,
                duration: 5.0,
                count: 5,
                period: 200.0,
                start: 10.0,
            },
            smooth_muscle: SmoothMuscleParams::default(),
            hh1952: Hh1952Params::default(),
            nagumo: NagumoParams::default(),
            aliev2000: Aliev2000Params::default(),
        }
    }
}

/// `extra` laid over `base`: tables merged key by key, any other value replaced.
fn merge(base: &mut toml::Table, extra: toml::Table) {
    for (k, v) in extra {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(e)) => merge(b, e),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

impl CellScenario {
    /// Defaults for a model, with `key=value` overrides.
    pub fn new(model: CellKind, overrides: &[String]) -> Result<Self, ScenarioError> {
        Self::read(model, overrides).map(|(s, _)| s)
    }

    /// As [`CellScenario::new`], and say which old key names the overrides used.
    pub fn read(
        model: CellKind,
        overrides: &[String],
    ) -> Result<(Self, Vec<Deprecation>), ScenarioError> {
        let (renamed, deprecations) = rename_overrides(overrides, CELL_RENAMES);
        Self::read_renamed(model, toml::Table::new(), "cell", &renamed)
            .map(|s| (s, deprecations))
            .map_err(|e| as_typed(e, overrides, &renamed))
    }

    /// A cell experiment from the text of a `cell.toml` (the file every `gastrosim cell` run
    /// writes; a key it lacks takes its model's default), with overrides, and the old key
    /// names it used.
    pub fn read_file(
        text: &str,
        source: &str,
        overrides: &[String],
    ) -> Result<(Self, Vec<Deprecation>), ScenarioError> {
        let parse_err = |msg: String| ScenarioError::Parse {
            source_name: Some(source.to_string()),
            msg,
        };
        let mut file: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| parse_err(e.message().replace('\n', " ")))?;
        let mut deprecations = rename_keys(&mut file, CELL_RENAMES);
        let model: CellKind = match file.get("model") {
            Some(v) => v.clone().try_into().map_err(|_| {
                invalid(
                    "model",
                    v,
                    format!("is not a cell model ({})", CellKind::NAMES),
                )
            })?,
            None => CellKind::SmoothMuscle,
        };
        let (renamed, notes) = rename_overrides(overrides, CELL_RENAMES);
        deprecations.extend(notes);
        Self::read_renamed(model, file, source, &renamed)
            .map(|s| (s, deprecations))
            .map_err(|e| as_typed(e, overrides, &renamed))
    }

    /// The defaults of an experiment with `model`: its step, length, sampling and stimulus
    /// (HH-1952: 30 ms, one 20 µA/cm² × 1 ms pulse at 0.005 ms; the slow-wave cell: two
    /// minutes, 5.7 cycles of the ICC cell, at 1 ms, with one kick of 0.05 µA/cm² × 200 ms
    /// that sets it going from its unstable fixed point; the others 1.5 s of the calibrated
    /// train at 0.01 ms).
    fn defaults(model: CellKind) -> Self {
        // (dt, t_end, record_every, amplitude, duration, count, period, start)
        let (dt_ms, t_end_ms, record_every, amplitude, duration, count, period, start) = match model
        {
            CellKind::Hh1952 => (0.005, 30.0, 2, 20.0, 1.0, 1, 1.0, 2.0),
            CellKind::Aliev2000 => (1.0, 120_000.0, 10, 0.05, 200.0, 1, 200.0, 10.0),
            CellKind::SmoothMuscle | CellKind::Nagumo => {
                return Self {
                    model,
                    ..Self::default()
                }
            }
        };
        Self {
            model,
            dt_ms,
            t_end_ms,
            record_every,
            stimulus: StimulusTrain {
                amplitude,
                duration,
                count,
                period,
                start,
            },
            ..Self::default()
        }
    }

    /// The model's defaults, then the keys of `file`, then the overrides.
    fn read_renamed(
        model: CellKind,
        file: toml::Table,
        source: &str,
        overrides: &[String],
    ) -> Result<Self, ScenarioError> {
        let base = Self::defaults(model);
        let mut table: toml::Table = toml::Value::try_from(&base)
            .ok()
            .and_then(|v| v.as_table().cloned())
            .unwrap_or_default();
        merge(&mut table, file);
        let mut all = table.clone();
        for o in overrides {
            if o.split('=').next().map(str::trim) == Some("model") {
                return Err(ScenarioError::Override {
                    arg: o.clone(),
                    why: format!(
                        "the model is chosen by --model or the file's `model` (here {}); use those instead",
                        toml::Value::try_from(model)
                            .ok()
                            .and_then(|v| v.as_str().map(str::to_string))
                            .unwrap_or_default()
                    ),
                });
            }
            apply_override(&mut all, o)?;
            // Each override alone on the defaults, so that a type error names its --set.
            let mut one = table.clone();
            apply_override(&mut one, o)?;
            if let Err(e) = toml::Value::Table(one).try_into::<CellScenario>() {
                return Err(ScenarioError::Override {
                    arg: o.clone(),
                    why: e.message().replace('\n', " "),
                });
            }
        }
        let s: CellScenario =
            toml::Value::Table(all)
                .try_into()
                .map_err(|e: toml::de::Error| ScenarioError::Parse {
                    source_name: Some(source.into()),
                    msg: e.message().replace('\n', " "),
                })?;
        s.validate()?;
        Ok(s)
    }

    /// The most trace rows a run may record (each a few hundred bytes: ≈ 10 GB).
    pub const MAX_ROWS: f64 = 5e7;

    /// Every value against its range.
    fn validate(&self) -> Result<(), ScenarioError> {
        finite_gt("dt_ms", self.dt_ms, 0.0)?;
        if self.dt_ms > 10.0 {
            return Err(invalid(
                "dt_ms",
                self.dt_ms,
                "must be ≤ 10 ms (the kinetics' time constants are ≈ 1 ms)".into(),
            ));
        }
        finite_gt("t_end_ms", self.t_end_ms, 0.0)?;
        if self.t_end_ms < 2.0 * self.dt_ms {
            return Err(invalid(
                "t_end_ms",
                self.t_end_ms,
                format!(
                    "must be at least two steps (2 × dt_ms = {} ms)",
                    2.0 * self.dt_ms
                ),
            ));
        }
        if self.record_every == 0 {
            return Err(invalid("record_every", 0, "must be ≥ 1".into()));
        }
        let rows = self.t_end_ms / self.dt_ms / self.record_every as f64;
        if rows > Self::MAX_ROWS {
            return Err(invalid(
                "t_end_ms",
                self.t_end_ms,
                format!(
                    "records {rows:.3e} rows of the trace (t_end_ms / dt_ms / record_every), more than {:.0e}; raise record_every or dt_ms, or shorten t_end_ms",
                    Self::MAX_ROWS
                ),
            ));
        }
        self.stimulus
            .validate()
            .map_err(|m| param_error("stimulus", &m))?;
        let st = &self.stimulus;
        if st.count > 0 && st.amplitude != 0.0 && st.duration < self.dt_ms {
            return Err(invalid(
                "dt_ms",
                self.dt_ms,
                format!(
                    "must be ≤ stimulus.duration_ms = {} ms, or the stimulus falls between steps",
                    st.duration
                ),
            ));
        }
        Ok(())
    }

    /// The cell model.
    pub fn cell(&self) -> Result<Cell, ScenarioError> {
        super::build::build_cell(
            self.model,
            &self.smooth_muscle,
            &self.hh1952,
            &self.nagumo,
            &self.aliev2000,
            "",
        )
    }

    /// The resolved experiment as TOML.
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_written_cell_toml_reads_back_and_a_partial_one_takes_its_models_defaults() {
        let spec = CellScenario::new(CellKind::Hh1952, &["t_end_ms=12".into()]).unwrap();
        let (again, notes) = CellScenario::read_file(&spec.to_toml(), "cell.toml", &[]).unwrap();
        assert_eq!(again, spec);
        assert!(notes.is_empty());
        let (partial, notes) = CellScenario::read_file(
            "model = \"hh1952\"\n[stimulus]\namplitude = 25.0\n",
            "c.toml",
            &["t_end_ms=5".into()],
        )
        .unwrap();
        let defaults = CellScenario::new(CellKind::Hh1952, &[]).unwrap();
        assert_eq!(partial.dt_ms, defaults.dt_ms);
        assert_eq!(partial.stimulus.amplitude, 25.0);
        assert_eq!(partial.t_end_ms, 5.0);
        assert_eq!(notes.len(), 1, "{notes:?}");
        let e = CellScenario::read_file("model = \"heart\"\n", "c.toml", &[]).unwrap_err();
        assert!(e.to_string().starts_with("model = "), "{e}");
        let e = CellScenario::read_file("bogus = 1\n", "c.toml", &[]).unwrap_err();
        assert!(e.to_string().contains("bogus"), "{e}");
    }
}
