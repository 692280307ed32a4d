//! `--set key.path=value` overrides applied to the TOML table of a scenario before it is
//! deserialized.

use super::ScenarioError;

/// Apply one `a.b.c=value` override to a TOML table. The value is parsed as a TOML value
/// (number, bool, array, quoted string); a bare word is taken as a string. A number after an
/// array names one of its entries: `pacemaker.0.radius_cm=3`, `output.maps_at_s.1=0.5`.
pub fn apply_override(root: &mut toml::Table, arg: &str) -> Result<(), ScenarioError> {
    let mut whole = toml::Value::Table(std::mem::take(root));
    let result = apply_to_value(&mut whole, arg);
    if let toml::Value::Table(t) = whole {
        *root = t;
    }
    result
}

/// Entry `k` (a number) of an array of `n` entries.
fn index(k: &str, n: usize) -> Result<usize, String> {
    match k.parse::<usize>() {
        Ok(i) if i < n => Ok(i),
        Ok(i) => Err(format!(
            "index {i} is past the end of an array of {n} entr{} (0 … {})",
            if n == 1 { "y" } else { "ies" },
            n.saturating_sub(1)
        )),
        Err(_) => Err(format!(
            "'{k}' is not an index: an array's entries are numbered 0 … {}",
            n.saturating_sub(1)
        )),
    }
}

fn apply_to_value(root: &mut toml::Value, arg: &str) -> Result<(), ScenarioError> {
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
    let (last, parents) = keys.split_last().ok_or_else(|| err("empty key"))?;
    // Walk the tables; a number after an array of tables (`pacemaker.0.radius_cm`) is the
    // index of one of its entries.
    let mut node: &mut toml::Value = root;
    for k in parents {
        node = match node {
            toml::Value::Table(t) => t
                .entry(k.to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new())),
            toml::Value::Array(a) => {
                let n = a.len();
                let i = index(k, n).map_err(|why| err(&why))?;
                &mut a[i]
            }
            _ => return Err(err(&format!("'{k}' is not inside a table"))),
        };
        if !matches!(node, toml::Value::Table(_) | toml::Value::Array(_)) {
            return Err(err(&format!("'{k}' is not a table")));
        }
    }
    match node {
        toml::Value::Table(t) => {
            t.insert(last.to_string(), value);
        }
        toml::Value::Array(a) => {
            let n = a.len();
            let i = index(last, n).map_err(|why| err(&why))?;
            a[i] = value;
        }
        _ => return Err(err("not a table")),
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_index_names_an_entry_of_an_array() {
        let mut t: toml::Table =
            "[[pacemaker]]\nradius_cm = 1.0\n[[pacemaker]]\nradius_cm = 2.0\n[output]\nmaps_at_s = [0.1, 0.2]\n"
                .parse()
                .unwrap();
        apply_override(&mut t, "pacemaker.1.radius_cm=3.5").unwrap();
        apply_override(&mut t, "output.maps_at_s.0=0.5").unwrap();
        assert_eq!(t["pacemaker"][1]["radius_cm"].as_float(), Some(3.5));
        assert_eq!(t["pacemaker"][0]["radius_cm"].as_float(), Some(1.0));
        assert_eq!(t["output"]["maps_at_s"][0].as_float(), Some(0.5));
        let e = apply_override(&mut t, "pacemaker.2.radius_cm=1").unwrap_err();
        assert!(
            e.to_string()
                .contains("index 2 is past the end of an array of 2 entries (0 … 1)"),
            "{e}"
        );
        let e = apply_override(&mut t, "pacemaker.first.radius_cm=1").unwrap_err();
        assert!(e.to_string().contains("'first' is not an index"), "{e}");
        let e = apply_override(&mut t, "pacemaker.0.radius_cm.x=1").unwrap_err();
        assert!(e.to_string().contains("'radius_cm' is not a table"), "{e}");
    }
}
