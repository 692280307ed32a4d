//! Reading a scenario: TOML text (a file or a built-in) with `--set` overrides, into a
//! validated [`Scenario`]; and writing the resolved scenario back as TOML.

use super::builtins::BUILTINS;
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

    /// This scenario with more `key.path=value` overrides applied (validated again).
    pub fn with_overrides(&self, overrides: &[String]) -> Result<Self, ScenarioError> {
        Self::from_toml(&self.to_toml(), Some(&self.name), overrides)
    }

    /// The resolved scenario as TOML text.
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).unwrap_or_else(|e| format!("# could not serialise: {e}\n"))
    }
}
