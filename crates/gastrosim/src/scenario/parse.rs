//! Reading a scenario: TOML text (a file or a built-in) with `--set` overrides, into a
//! validated [`Scenario`]; and writing the resolved scenario back as TOML.

use super::builtins::BUILTINS;
use super::deprecated::{as_typed, rename_keys, rename_overrides, Deprecation, SCENARIO_RENAMES};
use super::overrides::apply_override;
use super::{Scenario, ScenarioError};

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

/// The first `--set` that alone makes `text` (valid without it) fail to match the schema,
/// as an error naming it.
fn blame_override(text: &str, overrides: &[String]) -> Option<ScenarioError> {
    if overrides.is_empty() || toml::from_str::<Scenario>(text).is_err() {
        return None;
    }
    for o in overrides {
        let mut value: toml::Table = text.parse().ok()?;
        apply_override(&mut value, o).ok()?;
        rename_keys(&mut value, SCENARIO_RENAMES);
        if let Err(e) = toml::Value::Table(value).try_into::<Scenario>() {
            let msg = e.message().replace('\n', " ");
            let why = if msg.starts_with("missing field") {
                format!(
                    "{msg}: the scenario has no such table, and the one this --set creates needs its other keys too (set them as well, or add the table to the file)"
                )
            } else {
                msg
            };
            return Some(ScenarioError::Override {
                arg: o.clone(),
                why,
            });
        }
    }
    None
}

/// `text` with each renamed key written under its new name where it is a key (a word
/// followed by `=`), so that the lines, and the line numbers of errors, stay the user's.
fn rename_in_text(text: &str, notes: &[Deprecation]) -> String {
    let leaf = |k: &str| k.rsplit('.').next().unwrap_or(k).to_string();
    let mut out = text.to_string();
    for d in notes {
        let (old, new) = (leaf(&d.old), leaf(&d.new));
        let mut result = String::with_capacity(out.len());
        let mut rest = out.as_str();
        while let Some(pos) = rest.find(&old) {
            let before = rest[..pos].chars().next_back();
            let after = rest[pos + old.len()..].trim_start_matches([' ', '\t']);
            let word_start = before.is_none_or(|c| !(c.is_alphanumeric() || c == '_' || c == '-'));
            result.push_str(&rest[..pos]);
            result.push_str(if word_start && after.starts_with('=') {
                &new
            } else {
                &old
            });
            rest = &rest[pos + old.len()..];
        }
        result.push_str(rest);
        out = result;
    }
    out
}

/// A scenario as read, with the old key names it used (`docs/naming.md`).
#[derive(Debug, Clone)]
pub struct ReadScenario {
    /// The validated scenario.
    pub scenario: Scenario,
    /// Each old key name that was read under its new name, in the order met.
    pub deprecations: Vec<Deprecation>,
}

impl Scenario {
    /// Parse TOML text, apply `key.path=value` overrides, and validate.
    pub fn from_toml(
        text: &str,
        source_name: Option<&str>,
        overrides: &[String],
    ) -> Result<Self, ScenarioError> {
        Self::read(text, source_name, overrides).map(|r| r.scenario)
    }

    /// As [`Scenario::from_toml`], and say which old key names were read under their new names.
    pub fn read(
        text: &str,
        source_name: Option<&str>,
        overrides: &[String],
    ) -> Result<ReadScenario, ScenarioError> {
        let (renamed, set_notes) = rename_overrides(overrides, SCENARIO_RENAMES);
        let mut read = Self::read_renamed(text, source_name, &renamed)
            .map_err(|e| as_typed(e, overrides, &renamed))?;
        read.deprecations.extend(set_notes);
        Ok(read)
    }

    /// [`Scenario::read`] with the overrides' keys already renamed.
    fn read_renamed(
        text: &str,
        source_name: Option<&str>,
        overrides: &[String],
    ) -> Result<ReadScenario, ScenarioError> {
        let parse_err = |msg: String| ScenarioError::Parse {
            source_name: source_name.map(str::to_string),
            msg,
        };
        let mut value: toml::Table = text
            .parse::<toml::Table>()
            .map_err(|e| parse_err(describe_toml_error(&e, text)))?;
        let mut deprecations = rename_keys(&mut value, SCENARIO_RENAMES);
        let text = &rename_in_text(text, &deprecations);
        // Deserialise from text so that errors carry a position: the file itself, or (with
        // overrides) the file with the overrides applied.
        let effective = if overrides.is_empty() {
            text.to_string()
        } else {
            for o in overrides {
                apply_override(&mut value, o)?;
            }
            // Old names inside a table that a --set gives whole (`pacemaker=[{…}]`).
            deprecations.extend(rename_keys(&mut value, SCENARIO_RENAMES));
            toml::to_string(&value).map_err(|e| parse_err(e.to_string()))?
        };
        let scn: Scenario = match toml::from_str(&effective) {
            Ok(s) => s,
            Err(e) => {
                // With overrides, the rewritten text's line numbers mean nothing to the user:
                // name the `--set` that breaks a file that is fine without it.
                if let Some(blame) = blame_override(text, overrides) {
                    return Err(blame);
                }
                return Err(parse_err(describe_toml_error(&e, &effective)));
            }
        };
        scn.validate()?;
        Ok(ReadScenario {
            scenario: scn,
            deprecations,
        })
    }

    /// A built-in scenario by name, with overrides.
    pub fn builtin(name: &str, overrides: &[String]) -> Result<Self, ScenarioError> {
        Self::read_builtin(name, overrides).map(|r| r.scenario)
    }

    /// As [`Scenario::builtin`], and say which old key names the overrides used.
    pub fn read_builtin(name: &str, overrides: &[String]) -> Result<ReadScenario, ScenarioError> {
        let (_, _, text) = BUILTINS
            .iter()
            .find(|(n, _, _)| *n == name)
            .ok_or_else(|| {
                ScenarioError::UnknownBuiltin(
                    name.into(),
                    BUILTINS.iter().map(|b| b.0).collect::<Vec<_>>().join(", "),
                )
            })?;
        Self::read(text, Some(name), overrides)
    }

    /// This scenario with more `key.path=value` overrides applied (validated again).
    pub fn with_overrides(&self, overrides: &[String]) -> Result<Self, ScenarioError> {
        Self::from_toml(&self.to_toml(), Some(&self.name), overrides)
    }

    /// The resolved scenario as TOML text.
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).unwrap_or_else(|e| format!("# could not serialise: {e}\n"))
    }
}
