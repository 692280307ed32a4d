//! Snapshots of a model's state: named arrays of numbers, kept bit for bit.
//!
//! Every stepper writes what it needs to continue exactly where it stopped (positions,
//! velocities, gates, clocks, step counters, the warm-start vectors of its iterations) and
//! reads it back; restoring a snapshot into a stepper built from the same scenario and then
//! stepping gives bitwise the results of the run that was never interrupted. The snapshot
//! knows no file format: whatever stores it (a checkpoint file, a test) serialises its
//! entries.

use crate::vec3::V3;

/// One named array.
#[derive(Debug, Clone, PartialEq)]
pub enum Entry {
    /// Floating-point values (stored exactly).
    F64(Vec<f64>),
    /// Counters and codes.
    U64(Vec<u64>),
    /// Text (a writer's accumulated table, names).
    Text(String),
}

/// A snapshot: named arrays in the order they were written.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct State {
    entries: Vec<(String, Entry)>,
}

/// A snapshot that does not fit the model it is restored into.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StateError {
    /// An entry the model needs is absent.
    #[error("state entry '{0}' is missing")]
    Missing(String),
    /// An entry has the wrong length.
    #[error("state entry '{name}' has {got} values, the model needs {expected}")]
    Length {
        /// Entry name.
        name: String,
        /// Values the model needs.
        expected: usize,
        /// Values in the snapshot.
        got: usize,
    },
    /// An entry holds another type.
    #[error("state entry '{name}' holds {got} values, the model needs {expected} values")]
    Type {
        /// Entry name.
        name: String,
        /// The type the model needs (`floating-point`, `integer`).
        expected: &'static str,
        /// The type in the snapshot.
        got: &'static str,
    },
    /// A code in the snapshot is not one the model knows.
    #[error("state entry '{name}' holds the unknown code {code}")]
    Code {
        /// Entry name.
        name: String,
        /// The code.
        code: u64,
    },
}

impl State {
    /// An empty snapshot.
    pub fn new() -> Self {
        Self::default()
    }

    /// Whether `other` holds the same entries with the same bits (NaN equals NaN here,
    /// unlike `==`).
    pub fn same_bits(&self, other: &State) -> bool {
        self.entries.len() == other.entries.len()
            && self
                .entries
                .iter()
                .zip(&other.entries)
                .all(|((na, a), (nb, b))| {
                    na == nb
                        && match (a, b) {
                            (Entry::F64(x), Entry::F64(y)) => {
                                x.len() == y.len()
                                    && x.iter().zip(y).all(|(p, q)| p.to_bits() == q.to_bits())
                            }
                            (Entry::U64(x), Entry::U64(y)) => x == y,
                            (Entry::Text(x), Entry::Text(y)) => x == y,
                            _ => false,
                        }
                })
    }

    /// The entries in the order they were written.
    pub fn entries(&self) -> &[(String, Entry)] {
        &self.entries
    }

    /// Add (or replace) an entry.
    pub fn put(&mut self, name: &str, e: Entry) {
        match self.entries.iter_mut().find(|(n, _)| n == name) {
            Some(slot) => slot.1 = e,
            None => self.entries.push((name.to_string(), e)),
        }
    }

    /// Add floating-point values.
    pub fn put_f64(&mut self, name: &str, v: &[f64]) {
        self.put(name, Entry::F64(v.to_vec()));
    }

    /// Add node vectors (flattened, three values per node).
    pub fn put_v3(&mut self, name: &str, v: &[V3]) {
        self.put(name, Entry::F64(v.iter().flatten().copied().collect()));
    }

    /// Add pairs (flattened, two values per node).
    pub fn put_pairs(&mut self, name: &str, v: &[[f64; 2]]) {
        self.put(name, Entry::F64(v.iter().flatten().copied().collect()));
    }

    /// Add counters.
    pub fn put_u64(&mut self, name: &str, v: &[u64]) {
        self.put(name, Entry::U64(v.to_vec()));
    }

    /// Add text.
    pub fn put_text(&mut self, name: &str, v: &str) {
        self.put(name, Entry::Text(v.to_string()));
    }

    /// Add every entry of `other` (replacing those of the same name).
    pub fn extend(&mut self, other: &State) {
        for (n, e) in &other.entries {
            self.put(n, e.clone());
        }
    }

    fn get(&self, name: &str) -> Result<&Entry, StateError> {
        self.entries
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, e)| e)
            .ok_or_else(|| StateError::Missing(name.into()))
    }

    /// Floating-point values of an entry.
    pub fn f64s(&self, name: &str) -> Result<&[f64], StateError> {
        match self.get(name)? {
            Entry::F64(v) => Ok(v),
            other => Err(wrong_type(name, "floating-point", other.kind())),
        }
    }

    /// Counters of an entry.
    pub fn u64s(&self, name: &str) -> Result<&[u64], StateError> {
        match self.get(name)? {
            Entry::U64(v) => Ok(v),
            other => Err(wrong_type(name, "integer", other.kind())),
        }
    }

    /// Text of an entry.
    pub fn text(&self, name: &str) -> Result<&str, StateError> {
        match self.get(name)? {
            Entry::Text(v) => Ok(v),
            other => Err(wrong_type(name, "text", other.kind())),
        }
    }

    /// Whether an entry of this name exists.
    pub fn has(&self, name: &str) -> bool {
        self.entries.iter().any(|(n, _)| n == name)
    }

    /// Floating-point values of an entry that must hold exactly `n` of them.
    pub fn f64s_exact(&self, name: &str, n: usize) -> Result<&[f64], StateError> {
        exactly(name, self.f64s(name)?, n)
    }

    /// Counters of an entry that must hold exactly `n` of them.
    pub fn u64s_exact(&self, name: &str, n: usize) -> Result<&[u64], StateError> {
        exactly(name, self.u64s(name)?, n)
    }

    /// Copy `out.len()` values of an entry into `out`.
    pub fn read_f64(&self, name: &str, out: &mut [f64]) -> Result<(), StateError> {
        out.copy_from_slice(self.f64s_exact(name, out.len())?);
        Ok(())
    }

    /// Copy node vectors of an entry into `out`.
    pub fn read_v3(&self, name: &str, out: &mut [V3]) -> Result<(), StateError> {
        let v = self.f64s_exact(name, 3 * out.len())?;
        for (o, c) in out.iter_mut().zip(v.chunks_exact(3)) {
            *o = [c[0], c[1], c[2]];
        }
        Ok(())
    }

    /// Node vectors of an entry of any length (a multiple of three).
    pub fn v3s(&self, name: &str) -> Result<Vec<V3>, StateError> {
        let v = self.f64s(name)?;
        if v.len() % 3 != 0 {
            return Err(StateError::Length {
                name: name.into(),
                expected: 3 * (v.len() / 3),
                got: v.len(),
            });
        }
        Ok(v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
    }

    /// Copy pairs of an entry into `out`.
    pub fn read_pairs(&self, name: &str, out: &mut [[f64; 2]]) -> Result<(), StateError> {
        let v = self.f64s_exact(name, 2 * out.len())?;
        for (o, c) in out.iter_mut().zip(v.chunks_exact(2)) {
            *o = [c[0], c[1]];
        }
        Ok(())
    }
}

impl Entry {
    /// What the entry holds, for messages.
    pub fn kind(&self) -> &'static str {
        match self {
            Entry::F64(_) => "floating-point",
            Entry::U64(_) => "integer",
            Entry::Text(_) => "text",
        }
    }
}

/// An entry of the other number type.
fn wrong_type(name: &str, expected: &'static str, got: &'static str) -> StateError {
    StateError::Type {
        name: name.into(),
        expected,
        got,
    }
}

/// `v` if it holds exactly `n` values.
fn exactly<'a, T>(name: &str, v: &'a [T], n: usize) -> Result<&'a [T], StateError> {
    if v.len() == n {
        Ok(v)
    } else {
        Err(StateError::Length {
            name: name.into(),
            expected: n,
            got: v.len(),
        })
    }
}

/// `Some(x)` ↔ `x`, `None` ↔ NaN, for optional scalars in a snapshot.
pub fn opt_to_f64(v: Option<f64>) -> f64 {
    v.unwrap_or(f64::NAN)
}

/// The inverse of [`opt_to_f64`].
pub fn f64_to_opt(v: f64) -> Option<f64> {
    if v.is_nan() {
        None
    } else {
        Some(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn entries_round_trip_exactly_and_misfits_are_refused() {
        let mut s = State::new();
        let x = vec![[0.1, -2.5e-300, f64::MAX], [1.0 / 3.0, 0.0, -0.0]];
        s.put_v3("x", &x);
        s.put_u64("n", &[7, u64::MAX]);
        s.put_f64("t", &[f64::MIN_POSITIVE]);
        let mut y = vec![[0.0; 3]; 2];
        s.read_v3("x", &mut y).unwrap();
        for (a, b) in x.iter().flatten().zip(y.iter().flatten()) {
            assert_eq!(a.to_bits(), b.to_bits());
        }
        assert_eq!(s.u64s_exact("n", 2).unwrap(), &[7, u64::MAX]);
        assert_eq!(
            s.f64s_exact("t", 2),
            Err(StateError::Length {
                name: "t".into(),
                expected: 2,
                got: 1
            })
        );
        assert_eq!(
            s.f64s("missing"),
            Err(StateError::Missing("missing".into()))
        );
        assert!(s.u64s("t").is_err());
        s.put_f64("t", &[2.0]);
        assert_eq!(s.entries().len(), 3);
        let mut t = s.clone();
        t.put_f64("nan", &[f64::NAN]);
        assert!(t.same_bits(&t.clone()) && t != t.clone() && !t.same_bits(&s));
        assert_eq!(f64_to_opt(opt_to_f64(None)), None);
        assert_eq!(f64_to_opt(opt_to_f64(Some(0.5))), Some(0.5));
    }
}
