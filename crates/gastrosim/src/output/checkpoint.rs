//! Checkpoint files: a run's whole state ([`State`]: the model, the loop's schedules and
//! every writer's accumulated output), with the resolved scenario it belongs to, in one
//! versioned, checksummed binary file written atomically.
//!
//! The container is written by hand (about a hundred lines): the state is a list of named
//! arrays that must come back bit for bit (NaN payloads and signed zeros included), which a
//! text format does not give, and no binary serde format is a dependency of the library.
//!
//! ```text
//! magic            8 bytes   "GSCKPT\r\n"
//! format           u32       CHECKPOINT_FORMAT
//! version          u32 n, n bytes UTF-8   gastrosim version that wrote it
//! scenario         u32 n, n bytes UTF-8   the resolved scenario (TOML)
//! entries          u64 count, then per entry:
//!     name         u32 n, n bytes UTF-8
//!     kind         u8        0 = f64, 1 = u64, 2 = text
//!     length       u64       values (f64, u64) or bytes (text)
//!     data         little-endian values, or the UTF-8 bytes
//! checksum         u32       CRC-32 (IEEE) of every byte before it
//! ```

use crate::state::{Entry, State};
use std::path::Path;

/// The first bytes of every checkpoint file.
const MAGIC: &[u8; 8] = b"GSCKPT\r\n";

/// The layout version of the container (above).
pub const CHECKPOINT_FORMAT: u32 = 1;

/// The version of gastrosim that writes checkpoints; a checkpoint is resumed only by the
/// same version (the state's layout and the numerics may change between versions).
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

/// A decoded checkpoint.
#[derive(Debug, Clone)]
pub struct Checkpoint {
    /// The gastrosim version that wrote it.
    pub version: String,
    /// The resolved scenario of the run (TOML).
    pub scenario: String,
    /// The run's state.
    pub state: State,
}

/// Why a checkpoint cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// The file cannot be read.
    #[error("cannot read the checkpoint {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// Not a checkpoint file.
    #[error("{0} is not a gastrosim checkpoint")]
    NotACheckpoint(String),
    /// Damaged: the checksum or the layout does not match.
    #[error("the checkpoint {path} is corrupted ({what})")]
    Corrupt {
        /// The file.
        path: String,
        /// What does not match.
        what: String,
    },
    /// Written by another version.
    #[error("the checkpoint {path} was written by gastrosim {found} (container format {format}); this is gastrosim {VERSION} (format {CHECKPOINT_FORMAT}), which resumes only its own checkpoints")]
    Version {
        /// The file.
        path: String,
        /// The version that wrote it.
        found: String,
        /// Its container format.
        format: u32,
    },
}

/// The bytes of a checkpoint of `state` for the resolved scenario `scenario` (TOML).
pub fn encode(scenario: &str, state: &State) -> Vec<u8> {
    encode_parts(scenario, &[state])
}

/// The bytes of a checkpoint of the entries of all `parts`, in order (a later entry of the
/// same name replaces an earlier one when read back).
pub fn encode_parts(scenario: &str, parts: &[&State]) -> Vec<u8> {
    let values: usize = parts
        .iter()
        .flat_map(|p| p.entries())
        .map(|(n, e)| {
            n.len()
                + 16
                + match e {
                    Entry::F64(v) => 8 * v.len(),
                    Entry::U64(v) => 8 * v.len(),
                    Entry::Text(s) => s.len(),
                }
        })
        .sum();
    let mut b = Vec::with_capacity(64 + scenario.len() + values);
    b.extend_from_slice(MAGIC);
    b.extend_from_slice(&CHECKPOINT_FORMAT.to_le_bytes());
    put_str(&mut b, VERSION);
    put_str(&mut b, scenario);
    let count: usize = parts.iter().map(|p| p.entries().len()).sum();
    b.extend_from_slice(&(count as u64).to_le_bytes());
    for (name, e) in parts.iter().flat_map(|p| p.entries()) {
        put_str(&mut b, name);
        match e {
            Entry::F64(v) => {
                b.push(0);
                b.extend_from_slice(&(v.len() as u64).to_le_bytes());
                for x in v {
                    b.extend_from_slice(&x.to_bits().to_le_bytes());
                }
            }
            Entry::U64(v) => {
                b.push(1);
                b.extend_from_slice(&(v.len() as u64).to_le_bytes());
                for x in v {
                    b.extend_from_slice(&x.to_le_bytes());
                }
            }
            Entry::Text(s) => {
                b.push(2);
                b.extend_from_slice(&(s.len() as u64).to_le_bytes());
                b.extend_from_slice(s.as_bytes());
            }
        }
    }
    let crc = crc32fast::hash(&b);
    b.extend_from_slice(&crc.to_le_bytes());
    b
}

fn put_str(b: &mut Vec<u8>, s: &str) {
    b.extend_from_slice(&(s.len() as u32).to_le_bytes());
    b.extend_from_slice(s.as_bytes());
}

/// A reader over the checked bytes; every length is checked against what is left, so a
/// damaged length cannot ask for more memory than the file holds.
struct Reader<'a> {
    b: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        if n > self.b.len() - self.at {
            return Err(format!(
                "a length of {n} bytes at byte {} runs past the end",
                self.at
            ));
        }
        let s = &self.b[self.at..self.at + n];
        self.at += n;
        Ok(s)
    }
    fn u32(&mut self) -> Result<u32, String> {
        Ok(u32::from_le_bytes(
            self.take(4)?.try_into().expect("4 bytes"),
        ))
    }
    fn u64(&mut self) -> Result<u64, String> {
        Ok(u64::from_le_bytes(
            self.take(8)?.try_into().expect("8 bytes"),
        ))
    }
    fn str(&mut self) -> Result<&'a str, String> {
        let n = self.u32()? as usize;
        std::str::from_utf8(self.take(n)?).map_err(|_| "a name is not UTF-8".to_string())
    }
    fn count(&mut self, width: usize) -> Result<usize, String> {
        let n = self.u64()?;
        let left = (self.b.len() - self.at) / width;
        if n > left as u64 {
            return Err(format!("an entry of {n} values runs past the end"));
        }
        Ok(n as usize)
    }
}

/// Decode the bytes of a checkpoint file (`path` names it in the errors).
pub fn decode(path: &str, bytes: &[u8]) -> Result<Checkpoint, CheckpointError> {
    if bytes.len() < MAGIC.len() + 8 || &bytes[..MAGIC.len()] != MAGIC {
        return Err(CheckpointError::NotACheckpoint(path.into()));
    }
    let corrupt = |what: String| CheckpointError::Corrupt {
        path: path.into(),
        what,
    };
    let (body, tail) = bytes.split_at(bytes.len() - 4);
    let stored = u32::from_le_bytes(tail.try_into().expect("4 bytes"));
    let mut r = Reader {
        b: body,
        at: MAGIC.len(),
    };
    let format = r.u32().map_err(corrupt)?;
    // The version is read before the checksum is judged, so that a file of another format
    // gets the version message rather than a checksum one.
    let version = r.str().map(str::to_string);
    let foreign = format != CHECKPOINT_FORMAT || version.as_deref().ok() != Some(VERSION);
    if foreign && crc32fast::hash(body) == stored {
        return Err(CheckpointError::Version {
            path: path.into(),
            found: version.unwrap_or_else(|_| "?".into()),
            format,
        });
    }
    let computed = crc32fast::hash(body);
    if computed != stored {
        return Err(corrupt(format!(
            "checksum {stored:08x} stored, {computed:08x} computed"
        )));
    }
    let version = version.map_err(corrupt)?;
    let scenario = r.str().map_err(corrupt)?.to_string();
    let n = r.u64().map_err(corrupt)?;
    let mut state = State::new();
    for _ in 0..n {
        let name = r.str().map_err(corrupt)?;
        let kind = r.take(1).map_err(corrupt)?[0];
        let e = match kind {
            0 => {
                let n = r.count(8).map_err(corrupt)?;
                let raw = r.take(8 * n).map_err(corrupt)?;
                Entry::F64(
                    raw.chunks_exact(8)
                        .map(|c| f64::from_bits(u64::from_le_bytes(c.try_into().expect("8"))))
                        .collect(),
                )
            }
            1 => {
                let n = r.count(8).map_err(corrupt)?;
                let raw = r.take(8 * n).map_err(corrupt)?;
                Entry::U64(
                    raw.chunks_exact(8)
                        .map(|c| u64::from_le_bytes(c.try_into().expect("8")))
                        .collect(),
                )
            }
            2 => {
                let n = r.count(1).map_err(corrupt)?;
                let raw = r.take(n).map_err(corrupt)?;
                Entry::Text(
                    std::str::from_utf8(raw)
                        .map_err(|_| corrupt(format!("entry '{name}' is not UTF-8")))?
                        .to_string(),
                )
            }
            k => return Err(corrupt(format!("entry '{name}' has the unknown kind {k}"))),
        };
        state.put(name, e);
    }
    if r.at != body.len() {
        return Err(corrupt(format!(
            "{} bytes after the last entry",
            body.len() - r.at
        )));
    }
    Ok(Checkpoint {
        version,
        scenario,
        state,
    })
}

/// Read and decode the checkpoint file `path`.
pub fn read(path: &Path) -> Result<Checkpoint, CheckpointError> {
    let shown = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|source| CheckpointError::Io {
        path: shown.clone(),
        source,
    })?;
    decode(&shown, &bytes)
}

/// Write a checkpoint of `state` for `scenario` to `path`, atomically.
pub fn write(path: &Path, scenario: &str, state: &State) -> Result<(), super::OutputError> {
    super::write_atomic(path, &encode(scenario, state))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> State {
        let mut s = State::new();
        s.put_f64("x", &[0.1, -0.0, f64::NAN, f64::INFINITY, 5e-324]);
        s.put_u64("n", &[0, u64::MAX]);
        s.put_text("table", "t (s),a\n0.0,1\n");
        s.put_f64("empty", &[]);
        s
    }

    #[test]
    fn a_checkpoint_round_trips_bit_for_bit() {
        let s = sample();
        let b = encode("name = \"x\"\n", &s);
        let c = decode("f", &b).unwrap();
        assert!(c.state.same_bits(&s));
        assert_eq!(c.scenario, "name = \"x\"\n");
        assert_eq!(c.version, VERSION);
    }

    #[test]
    fn damaged_foreign_and_other_version_checkpoints_are_refused() {
        let b = encode("s", &sample());
        // Every single flipped bit of the body is caught.
        for i in (MAGIC.len()..b.len()).step_by(7) {
            let mut d = b.clone();
            d[i] ^= 0x10;
            let e = decode("f", &d).unwrap_err().to_string();
            assert!(
                e.contains("corrupted") || e.contains("written by gastrosim"),
                "byte {i}: {e}"
            );
        }
        // Truncated.
        let e = decode("f", &b[..b.len() - 9]).unwrap_err().to_string();
        assert!(e.contains("corrupted"), "{e}");
        // Not a checkpoint.
        let e = decode("f", b"name = 1\n").unwrap_err().to_string();
        assert!(e.contains("not a gastrosim checkpoint"), "{e}");
        // Another version, with a valid checksum.
        let mut o = Vec::new();
        o.extend_from_slice(MAGIC);
        o.extend_from_slice(&CHECKPOINT_FORMAT.to_le_bytes());
        put_str(&mut o, "0.0.1");
        put_str(&mut o, "s");
        o.extend_from_slice(&0u64.to_le_bytes());
        let crc = crc32fast::hash(&o);
        o.extend_from_slice(&crc.to_le_bytes());
        let e = decode("f", &o).unwrap_err().to_string();
        assert!(e.contains("written by gastrosim 0.0.1"), "{e}");
        // A huge length with a valid checksum asks for no memory.
        let mut h = Vec::new();
        h.extend_from_slice(MAGIC);
        h.extend_from_slice(&CHECKPOINT_FORMAT.to_le_bytes());
        put_str(&mut h, VERSION);
        put_str(&mut h, "s");
        h.extend_from_slice(&1u64.to_le_bytes());
        put_str(&mut h, "x");
        h.push(0);
        h.extend_from_slice(&u64::MAX.to_le_bytes());
        let crc = crc32fast::hash(&h);
        h.extend_from_slice(&crc.to_le_bytes());
        let e = decode("f", &h).unwrap_err().to_string();
        assert!(e.contains("runs past the end"), "{e}");
    }
}
