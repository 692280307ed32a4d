//! Key names of an earlier release, still read under their new name with a note
//! (`docs/naming.md`, "Renames"). Applied to the TOML table before it is deserialized, and to
//! the key of every `--set`, so that the rest of the reader sees only the new names.

/// `(table, old key, new key)`. The table is a dotted path; `pacemaker[]` is every entry of the
/// `[[pacemaker]]` array.
type Rename = (&'static str, &'static str, &'static str);

/// The renames of a scenario file (release 0.1 → 0.2).
pub const SCENARIO_RENAMES: &[Rename] = &[
    ("pressure", "p_kpa", "p_kPa"),
    ("pressure", "v0_ml", "v0_mL"),
    ("material", "k_mn_s_per_cm", "k_mN_s_per_cm"),
    ("active", "ca_min_um", "ca_min_uM"),
    ("active", "ca_max_um", "ca_max_uM"),
    ("electro", "activation_rise_mv", "activation_rise_mV"),
    // Missed by the 0.2 renames (found by the key registry's test, 0.4).
    (
        "electro",
        "activation_threshold_mv",
        "activation_threshold_mV",
    ),
    ("electro.hh1952", "temperature_c", "temperature_degC"),
    (
        "pacemaker[]",
        "amplitude_ua_per_cm2",
        "amplitude_uA_per_cm2",
    ),
];

/// The renames of `gastrosim cell`'s keys.
pub const CELL_RENAMES: &[Rename] = &[
    ("hh1952", "temperature_c", "temperature_degC"),
    ("stimulus", "amplitude", "amplitude_uA_per_cm2"),
    ("stimulus", "duration", "duration_ms"),
    ("stimulus", "period", "period_ms"),
    ("stimulus", "start", "start_ms"),
];

/// This release, which still reads the old names (they were to be read up to 0.2; no
/// release has refused them yet, and the message says so rather than name a past release).
const THIS_RELEASE: &str = env!("CARGO_PKG_VERSION");

/// One old name that was read under its new name.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Deprecation {
    /// Where it was read: the dotted key as written (`pressure.p_kpa`, `pacemaker[1].…`).
    pub old: String,
    /// The key it was read as.
    pub new: String,
}

impl std::fmt::Display for Deprecation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "`{}` is the old name of `{}`: read as it (rename it: release {THIS_RELEASE} still reads the old names, a later release will refuse them)",
            self.old, self.new
        )
    }
}

fn join(table: &str, key: &str) -> String {
    if table.is_empty() {
        key.to_string()
    } else {
        format!("{table}.{key}")
    }
}

/// Rename one key of `t` (found at `path`) if it is there under its old name. Both names
/// present: the table is left alone, so that the schema reports the old one as unknown.
fn rename_in(t: &mut toml::Table, path: &str, old: &str, new: &str, out: &mut Vec<Deprecation>) {
    if t.contains_key(new) {
        return;
    }
    if let Some(v) = t.remove(old) {
        t.insert(new.to_string(), v);
        out.push(Deprecation {
            old: join(path, old),
            new: join(path, new),
        });
    }
}

/// The table at a dotted path, if every part is a table.
fn table_at<'a>(root: &'a mut toml::Table, path: &str) -> Option<&'a mut toml::Table> {
    let mut t = root;
    for part in path.split('.').filter(|p| !p.is_empty()) {
        t = t.get_mut(part)?.as_table_mut()?;
    }
    Some(t)
}

/// Rename every old key of `root` to its new name; the notes say which.
pub fn rename_keys(root: &mut toml::Table, renames: &[Rename]) -> Vec<Deprecation> {
    let mut out = Vec::new();
    for &(table, old, new) in renames {
        if let Some(array) = table.strip_suffix("[]") {
            if let Some(toml::Value::Array(items)) = root.get_mut(array) {
                for (k, item) in items.iter_mut().enumerate() {
                    if let Some(t) = item.as_table_mut() {
                        rename_in(t, &format!("{array}[{k}]"), old, new, &mut out);
                    }
                }
            }
        } else if let Some(t) = table_at(root, table) {
            rename_in(t, table, old, new, &mut out);
        }
    }
    out
}

/// A `--set key.path=value` with an old key name rewritten to the new one (and the note), or
/// the argument unchanged.
pub fn rename_override(arg: &str, renames: &[Rename]) -> (String, Option<Deprecation>) {
    let Some((path, value)) = arg.split_once('=') else {
        return (arg.to_string(), None);
    };
    let keys: Vec<&str> = path.trim().split('.').map(str::trim).collect();
    let Some((last, tables)) = keys.split_last() else {
        return (arg.to_string(), None);
    };
    for &(table, old, new) in renames {
        if *last != old {
            continue;
        }
        let matches = match table.strip_suffix("[]") {
            // `pacemaker.0.amplitude_ua_per_cm2`
            Some(array) => {
                tables.len() == 2 && tables[0] == array && tables[1].parse::<usize>().is_ok()
            }
            None => tables.join(".") == table,
        };
        if matches {
            let prefix = tables.join(".");
            return (
                format!("{}={value}", join(&prefix, new)),
                Some(Deprecation {
                    old: join(&prefix, old),
                    new: join(&prefix, new),
                }),
            );
        }
    }
    (arg.to_string(), None)
}

/// Every override with its old key name rewritten ([`rename_override`]), and the notes.
pub fn rename_overrides(
    overrides: &[String],
    renames: &[Rename],
) -> (Vec<String>, Vec<Deprecation>) {
    let mut notes = Vec::new();
    let renamed = overrides
        .iter()
        .map(|o| {
            let (o, note) = rename_override(o, renames);
            notes.extend(note);
            o
        })
        .collect();
    (renamed, notes)
}

/// An error about a renamed `--set` (`renamed[k]`), worded with the argument as the user
/// typed it (`typed[k]`).
pub fn as_typed(
    e: super::ScenarioError,
    typed: &[String],
    renamed: &[String],
) -> super::ScenarioError {
    match e {
        super::ScenarioError::Override { arg, why } => {
            let arg = renamed
                .iter()
                .position(|r| *r == arg)
                .and_then(|k| typed.get(k).cloned())
                .unwrap_or(arg);
            super::ScenarioError::Override { arg, why }
        }
        other => other,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn old_keys_are_renamed_with_a_note() {
        let mut t: toml::Table = "[pressure]\np_kpa = 0.3\n[[pacemaker]]\namplitude_ua_per_cm2 = 2.0\n[[pacemaker]]\namplitude_uA_per_cm2 = 3.0\n[electro.hh1952]\ntemperature_c = 6.3\n"
            .parse()
            .unwrap();
        let notes = rename_keys(&mut t, SCENARIO_RENAMES);
        let names: Vec<&str> = notes.iter().map(|d| d.old.as_str()).collect();
        assert_eq!(
            names,
            [
                "pressure.p_kpa",
                "electro.hh1952.temperature_c",
                "pacemaker[0].amplitude_ua_per_cm2"
            ]
        );
        assert_eq!(t["pressure"]["p_kPa"].as_float(), Some(0.3));
        assert!(t["pressure"].get("p_kpa").is_none());
        assert_eq!(
            t["pacemaker"][0]["amplitude_uA_per_cm2"].as_float(),
            Some(2.0)
        );
        assert_eq!(
            t["electro"]["hh1952"]["temperature_degC"].as_float(),
            Some(6.3)
        );
        assert_eq!(notes.len(), 3);
        assert!(notes[0]
            .to_string()
            .contains("`pressure.p_kpa` is the old name of `pressure.p_kPa`"));
    }

    #[test]
    fn both_names_are_left_for_the_schema_to_refuse() {
        let mut t: toml::Table = "[pressure]\np_kpa = 0.3\np_kPa = 0.4\n".parse().unwrap();
        assert!(rename_keys(&mut t, SCENARIO_RENAMES).is_empty());
        assert!(t["pressure"].get("p_kpa").is_some());
    }

    #[test]
    fn overrides_with_old_keys_are_rewritten() {
        let (a, d) = rename_override("pressure.p_kpa=0.5", SCENARIO_RENAMES);
        assert_eq!(a, "pressure.p_kPa=0.5");
        assert_eq!(d.unwrap().new, "pressure.p_kPa");
        let (a, d) = rename_override("pacemaker.1.amplitude_ua_per_cm2 = 4", SCENARIO_RENAMES);
        assert_eq!(a, "pacemaker.1.amplitude_uA_per_cm2= 4");
        assert_eq!(d.unwrap().old, "pacemaker.1.amplitude_ua_per_cm2");
        let (a, d) = rename_override("stimulus.amplitude=4", CELL_RENAMES);
        assert_eq!(a, "stimulus.amplitude_uA_per_cm2=4");
        assert!(d.is_some());
        for unchanged in [
            "pressure.p_kPa=1",
            "material.p_kpa=1",
            "p_kpa=1",
            "nonsense",
        ] {
            let (a, d) = rename_override(unchanged, SCENARIO_RENAMES);
            assert_eq!(a, unchanged);
            assert!(d.is_none());
        }
    }
}
