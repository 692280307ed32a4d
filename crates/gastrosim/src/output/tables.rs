//! Per-region tables of `summary.json`, `regions.csv`, `regions_time.csv` and
//! `regions_over_run.csv`: min / mean / max of every field, overall and per region. Means are
//! weighted by the nodal reference area.

use crate::model::Field;
use serde::Serialize;
use std::collections::BTreeMap;

/// Min / mean / max of a field.
#[derive(Debug, Clone, Copy, Serialize, serde::Deserialize, PartialEq)]
pub struct Stats {
    /// Minimum.
    pub min: f64,
    /// Area-weighted mean.
    pub mean: f64,
    /// Maximum.
    pub max: f64,
}

/// Statistics of the finite `values` over the nodes where `select` is true, weighted by
/// `area` (non-finite entries, e.g. the NaN of a node never activated, are skipped).
pub fn stats(values: &[f64], area: &[f64], select: impl Fn(usize) -> bool) -> Option<Stats> {
    let (mut lo, mut hi, mut s, mut w) = (f64::INFINITY, f64::NEG_INFINITY, 0.0, 0.0);
    for (k, (&v, &a)) in values.iter().zip(area).enumerate() {
        if !select(k) || !v.is_finite() {
            continue;
        }
        lo = lo.min(v);
        hi = hi.max(v);
        s += a * v;
        w += a;
    }
    if w > 0.0 {
        Some(Stats {
            min: lo,
            mean: s / w,
            max: hi,
        })
    } else {
        None
    }
}

/// Per-field statistics overall and per region.
#[derive(Debug, Clone, Serialize, Default)]
pub struct FieldTables {
    /// Field → stats over the whole surface.
    pub fields: BTreeMap<String, Stats>,
    /// Region → field → stats.
    pub regions: BTreeMap<String, BTreeMap<String, Stats>>,
    /// Field → unit.
    pub units: BTreeMap<String, String>,
}

impl FieldTables {
    /// Compute the tables.
    pub fn new(fields: &[Field], area: &[f64], region: &[u16], names: &[String]) -> Self {
        let mut t = FieldTables::default();
        for f in fields {
            if let Some(s) = stats(&f.values, area, |_| true) {
                t.fields.insert(f.name.into(), s);
            }
            t.units.insert(f.name.into(), f.unit.into());
        }
        for (r, name) in names.iter().enumerate() {
            let mut m = BTreeMap::new();
            for f in fields {
                if let Some(s) = stats(&f.values, area, |k| region[k] as usize == r) {
                    m.insert(f.name.to_string(), s);
                }
            }
            if !m.is_empty() {
                t.regions.insert(name.clone(), m);
            }
        }
        t
    }

    /// Rows `t (s),region,field,unit,min,mean,max` of `regions_time.csv` for the output time
    /// `t_s`: the whole surface as region `(all)`, then every region.
    pub fn time_rows(&self, t_s: f64, out: &mut String) {
        let t = format!("{t_s:.6},");
        self.rows(&t, "(all)", &self.fields, out);
        for (r, m) in &self.regions {
            self.rows(&t, r, m, out);
        }
    }

    /// One CSV row `{prefix}region,field,unit,min,mean,max` per field of `m`.
    fn rows(&self, prefix: &str, region: &str, m: &BTreeMap<String, Stats>, out: &mut String) {
        for (f, st) in m {
            let unit = self.units.get(f).map(String::as_str).unwrap_or("");
            out.push_str(&format!(
                "{prefix}{region},{f},{unit},{:e},{:e},{:e}\n",
                st.min, st.mean, st.max
            ));
        }
    }

    /// `regions.csv`: one row per region and field.
    pub fn regions_csv(&self) -> String {
        let mut s = String::from("region,field,unit,min,mean,max\n");
        for (r, m) in &self.regions {
            self.rows("", r, m, &mut s);
        }
        s
    }
}

/// Per-region statistics accumulated over the output times of a run: the smallest minimum,
/// the largest maximum and the mean of the (area-weighted) means.
#[derive(Debug, Clone, Serialize, Default)]
pub struct Envelope {
    /// Region → field → statistics over the run.
    pub regions: BTreeMap<String, BTreeMap<String, Stats>>,
    /// Number of samples merged.
    pub samples: usize,
    #[serde(skip)]
    sums: BTreeMap<(String, String), f64>,
}

impl Envelope {
    /// Merge one output time.
    pub fn add(&mut self, t: &FieldTables) {
        self.samples += 1;
        for (r, m) in &t.regions {
            let e = self.regions.entry(r.clone()).or_default();
            for (f, s) in m {
                let sum = self.sums.entry((r.clone(), f.clone())).or_insert(0.0);
                *sum += s.mean;
                let n = self.samples as f64;
                let cur = e.entry(f.clone()).or_insert(*s);
                cur.min = cur.min.min(s.min);
                cur.max = cur.max.max(s.max);
                cur.mean = *sum / n;
            }
        }
    }
}

impl Envelope {
    /// Write the envelope (names, statistics and running sums) under `name` into `out`.
    pub fn save_state(&self, name: &str, out: &mut crate::state::State) {
        let mut keys = String::new();
        let mut values = Vec::new();
        for (r, m) in &self.regions {
            for (f, st) in m {
                let sum = self
                    .sums
                    .get(&(r.clone(), f.clone()))
                    .copied()
                    .unwrap_or(0.0);
                keys.push_str(&format!("{r}\t{f}\n"));
                values.extend_from_slice(&[st.min, st.mean, st.max, sum]);
            }
        }
        out.put_text(&format!("{name}.keys"), &keys);
        out.put_f64(&format!("{name}.values"), &values);
        out.put_u64(&format!("{name}.samples"), &[self.samples as u64]);
    }

    /// Read back what [`Self::save_state`] wrote.
    pub fn restore_state(
        &mut self,
        name: &str,
        s: &crate::state::State,
    ) -> Result<(), crate::state::StateError> {
        let keys = s.text(&format!("{name}.keys"))?;
        let lines: Vec<&str> = keys.lines().collect();
        let values = s.f64s_exact(&format!("{name}.values"), 4 * lines.len())?;
        *self = Envelope::default();
        self.samples = s.u64s_exact(&format!("{name}.samples"), 1)?[0] as usize;
        for (line, v) in lines.iter().zip(values.chunks_exact(4)) {
            let (r, f) = line.split_once('\t').unwrap_or((line, ""));
            self.regions.entry(r.to_string()).or_default().insert(
                f.to_string(),
                Stats {
                    min: v[0],
                    mean: v[1],
                    max: v[2],
                },
            );
            self.sums.insert((r.to_string(), f.to_string()), v[3]);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn weighted_stats_per_region() {
        let f = Field {
            name: "a",
            unit: "1",
            title: "a",
            values: vec![1.0, 2.0, 3.0, 10.0],
        };
        let t = FieldTables::new(
            &[f],
            &[1.0, 1.0, 2.0, 0.0],
            &[0, 0, 1, 1],
            &["r0".into(), "r1".into()],
        );
        assert_eq!(
            t.fields["a"],
            Stats {
                min: 1.0,
                mean: (1.0 + 2.0 + 6.0) / 4.0,
                max: 10.0
            }
        );
        assert_eq!(t.regions["r0"]["a"].mean, 1.5);
        assert_eq!(
            t.regions["r1"]["a"],
            Stats {
                min: 3.0,
                mean: 3.0,
                max: 10.0
            }
        );
        assert!(t.regions_csv().contains("r1,a,1,3e0,3e0,1e1"));
    }
}
