//! Every key of a scenario file, described: its unit, its default, its allowed values and
//! what it means. The registry ([`KEY_TABLE`], `key_table.rs`) holds what only words can say
//! (unit, allowed, meaning); the defaults are read from the schema itself (a scenario that
//! gives no key but the required ones) and the built-in scenarios' own values from their
//! files, so they cannot drift. `gastrosim keys` prints it, `docs/parameters.md` holds its
//! tables as [`markdown`] writes them, and tests keep the registry, the schema and the doc
//! equal.

use super::builtins::BUILTINS;
use super::Scenario;
use std::collections::BTreeMap;

pub use super::key_table::KEY_TABLE;

/// A key as the registry gives it.
#[derive(Debug, Clone, Copy)]
pub struct Key {
    /// The dotted key (`pressure.p_kPa`; `pacemaker[].radius_cm` for every entry of an
    /// array of tables).
    pub key: &'static str,
    /// Unit (`—` for words and flags, `1` for dimensionless numbers).
    pub unit: &'static str,
    /// Allowed values.
    pub allowed: &'static str,
    /// What it means, and the source of its default.
    pub meaning: &'static str,
    /// The default when it is not a value of the schema (`(required)`, `automatic`, …);
    /// empty: the schema's default value.
    pub absent: &'static str,
}

/// A registry entry (for `key_table.rs`).
pub(crate) const fn k(
    key: &'static str,
    unit: &'static str,
    allowed: &'static str,
    meaning: &'static str,
    absent: &'static str,
) -> Key {
    Key {
        key,
        unit,
        allowed,
        meaning,
        absent,
    }
}

/// A key described in full.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Described {
    /// The dotted key.
    pub key: String,
    /// Its table (`pressure`, `electro.circular`, `pacemaker`, or empty for the top level).
    pub table: String,
    /// Unit.
    pub unit: String,
    /// The default (a TOML value, or words).
    pub default: String,
    /// The built-in scenarios that set another value: `(scenario, value)`.
    pub in_builtins: Vec<(String, String)>,
    /// Allowed values.
    pub allowed: String,
    /// Meaning and source.
    pub meaning: String,
}

/// The smallest scenario that has every table: what a file that gives no key but the
/// required ones gets. Its own values (the required keys and `time.mode`, needed with an
/// `[electro]` table) are words in the registry.
const BASE: &str = r#"
name = "keys"
[geometry]
kind = "stomach"
[electro]
[[electro.regional]]
region = "body"
rate = 1.0
[[pacemaker]]
layer = "circular"
region = "body-greater-anterior"
amplitude_uA_per_cm2 = 30.0
duration_ms = 40.0
[[probe]]
name = "probe"
region = "body-greater-anterior"
[[electrodes]]
name = "array"
at_deg_cm = [0.0, 8.0]
"#;

/// Keys every scenario has its own value of (their built-in values are not defaults).
const OWN_TO_EACH: &[&str] = &["name", "description"];

/// Every leaf of a TOML table, by dotted key (`[]` for the entries of an array of tables),
/// with the distinct values it takes.
fn flatten(v: &toml::Value, prefix: &str, out: &mut BTreeMap<String, Vec<String>>) {
    match v {
        toml::Value::Table(t) => {
            for (k, v) in t {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(v, &key, out);
            }
        }
        toml::Value::Array(a) if a.iter().all(|e| e.is_table()) && !a.is_empty() => {
            for e in a {
                flatten(e, &format!("{prefix}[]"), out);
            }
        }
        other => {
            let shown = show(other);
            let vals = out.entry(prefix.to_string()).or_default();
            if !vals.contains(&shown) {
                vals.push(shown);
            }
        }
    }
}

/// A value as a scenario file writes it.
fn show(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => format!("`{s}`"),
        toml::Value::Float(f) => {
            let s = format!("{f}");
            if f.abs() >= 1e5 || (f.abs() < 1e-3 && *f != 0.0) {
                format!("{f:e}")
            } else {
                s
            }
        }
        toml::Value::Array(a) => format!("[{}]", a.iter().map(show).collect::<Vec<_>>().join(", ")),
        other => other.to_string(),
    }
}

/// The leaves of a scenario as its file would write them.
fn leaves(s: &Scenario) -> BTreeMap<String, Vec<String>> {
    let mut out = BTreeMap::new();
    if let Ok(v) = toml::Value::try_from(s) {
        flatten(&v, "", &mut out);
    }
    out
}

/// The schema's defaults: the leaves of [`BASE`].
pub(crate) fn defaults() -> BTreeMap<String, Vec<String>> {
    let base: Scenario = toml::from_str(BASE).expect("the base scenario is valid");
    leaves(&base)
}

/// The leaves of every built-in scenario (as its file gives it, before it is resolved).
pub(crate) fn builtin_leaves() -> Vec<(&'static str, BTreeMap<String, Vec<String>>)> {
    BUILTINS
        .iter()
        .filter_map(|(name, _, _)| {
            Scenario::builtin(name, &[])
                .ok()
                .map(|s| (*name, leaves(&s)))
        })
        .collect()
}

fn table_of(key: &str) -> String {
    match key.rfind('.') {
        Some(i) => key[..i].trim_end_matches("[]").to_string(),
        None => String::new(),
    }
}

/// Every key, described, in the registry's order.
pub fn describe() -> Vec<Described> {
    let base = defaults();
    let builtins = builtin_leaves();
    KEY_TABLE
        .iter()
        .map(|k| {
            let mine = base.get(k.key);
            let default = if !k.absent.is_empty() {
                k.absent.to_string()
            } else {
                mine.map(|v| v.join(", ")).unwrap_or_else(|| "—".into())
            };
            let in_builtins = builtins
                .iter()
                .filter(|_| !OWN_TO_EACH.contains(&k.key))
                .filter_map(|(name, leaves)| {
                    let theirs = leaves.get(k.key)?;
                    (Some(theirs) != mine).then(|| (name.to_string(), theirs.join(", ")))
                })
                .collect();
            Described {
                key: k.key.to_string(),
                table: table_of(k.key),
                unit: k.unit.to_string(),
                default,
                in_builtins,
                allowed: k.allowed.to_string(),
                meaning: k.meaning.to_string(),
            }
        })
        .collect()
}

impl Described {
    /// The default and the built-ins' own values: `0.2 (inflation: 0.05)`.
    pub fn default_text(&self) -> String {
        if self.in_builtins.is_empty() {
            return self.default.clone();
        }
        let theirs: Vec<String> = self
            .in_builtins
            .iter()
            .map(|(n, v)| format!("`{n}`: {v}"))
            .collect();
        format!("{} ({})", self.default, theirs.join("; "))
    }

    /// The key within its table.
    pub fn short(&self) -> &str {
        let k = self.key.as_str();
        match k.rfind('.') {
            Some(i) if !self.table.is_empty() => &k[i + 1..],
            _ => k,
        }
    }
}

/// The tables of the registry, in its order.
pub fn tables() -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for k in KEY_TABLE {
        let t = table_of(k.key);
        if !out.contains(&t) {
            out.push(t);
        }
    }
    out
}

/// The Markdown table of the keys of `table`, as `docs/parameters.md` holds it (generated:
/// `gastrosim keys --markdown`).
pub fn markdown(table: &str) -> String {
    let mut s =
        String::from("| key | unit | default | allowed | meaning |\n|---|---|---|---|---|\n");
    for d in describe().iter().filter(|d| d.table == table) {
        let cell = |x: &str| {
            if x.is_empty() {
                " ".to_string()
            } else {
                x.replace('|', "\\|")
            }
        };
        s.push_str(&format!(
            "| `{}` | {} | {} | {} | {} |\n",
            d.short(),
            cell(&d.unit),
            cell(&d.default_text()),
            cell(&d.allowed),
            cell(&d.meaning)
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every leaf the schema writes for the base and every built-in is in the registry, and
    /// every registry key whose default is a value has one in the schema.
    #[test]
    fn the_registry_lists_every_key_of_the_schema() {
        let listed: Vec<&str> = KEY_TABLE.iter().map(|k| k.key).collect();
        let mut written = defaults();
        for (_, l) in builtin_leaves() {
            written.extend(l);
        }
        let unlisted: Vec<&String> = written
            .keys()
            .filter(|k| !listed.contains(&k.as_str()))
            .collect();
        assert!(
            unlisted.is_empty(),
            "keys missing from key_table.rs: {unlisted:?}"
        );
        let base = defaults();
        let valueless: Vec<&str> = KEY_TABLE
            .iter()
            .filter(|k| k.absent.is_empty() && !base.contains_key(k.key))
            .map(|k| k.key)
            .collect();
        assert!(valueless.is_empty(), "no schema default for: {valueless:?}");
        let mut seen = std::collections::BTreeSet::new();
        for k in KEY_TABLE {
            assert!(seen.insert(k.key), "{} listed twice", k.key);
            assert!(
                !k.unit.is_empty() && !k.meaning.is_empty(),
                "{}: unit and meaning",
                k.key
            );
        }
    }

    /// Every registry key is one the reader knows: `--set` on it is never "unknown field".
    #[test]
    fn every_listed_key_is_read() {
        for k in KEY_TABLE {
            let key = k.key.replace("[]", ".0");
            let r = Scenario::builtin("electromechanical", &[format!("{key}=1")]);
            if let Err(e) = r {
                let e = e.to_string();
                assert!(
                    !e.contains("unknown field") && !e.contains("unknown key"),
                    "{}: {e}",
                    k.key
                );
            }
        }
    }

    /// `docs/parameters.md` holds every table as [`markdown`] writes it: a changed default,
    /// unit or meaning in the program fails here until the doc is regenerated.
    #[test]
    fn docs_hold_the_generated_key_tables() {
        let doc = include_str!("../../../../docs/parameters.md");
        for t in tables() {
            let table = markdown(&t);
            assert!(
                doc.contains(&table),
                "docs/parameters.md does not hold the table of [{t}] as `gastrosim keys --markdown` writes it:\n{table}"
            );
        }
    }

    #[test]
    fn defaults_come_from_the_schema_and_the_builtins() {
        let d = describe();
        let p = d.iter().find(|d| d.key == "pressure.p_kPa").unwrap();
        assert_eq!(p.default, "0.2");
        assert!(
            p.in_builtins.contains(&("inflation".into(), "0.05".into())),
            "{p:?}"
        );
        let r = d.iter().find(|d| d.key == "pacemaker[].radius_cm").unwrap();
        assert_eq!(r.table, "pacemaker");
        assert_eq!(r.short(), "radius_cm");
    }
}
