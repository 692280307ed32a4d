//! The one way every output file is written: into a uniquely named temporary file next to
//! the destination, synced to disk, then renamed over the destination. A reader (or a run
//! killed at any moment) sees either the previous complete file or the new complete file,
//! never a truncated one; on an error the temporary file is removed.

use std::fs;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;

/// The manifest file of a run folder: one path per line, relative to the folder, appended
/// by every commit under the folder while a run records into it ([`record_into`]).
pub const MANIFEST_FILE: &str = ".gastrosim-manifest";

/// The folders whose commits are appended to their manifest.
static RUN_DIRS: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

/// While this lives, every file committed under its folder is appended to the folder's
/// manifest (so that even a run killed a moment later leaves the list of what it wrote).
#[derive(Debug)]
pub struct Recording {
    dir: PathBuf,
}

/// Record the files committed under `dir` into its manifest until the returned guard drops.
pub fn record_into(dir: &Path) -> Recording {
    RUN_DIRS
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .push(dir.to_path_buf());
    Recording {
        dir: dir.to_path_buf(),
    }
}

impl Drop for Recording {
    fn drop(&mut self) {
        let mut dirs = RUN_DIRS.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(i) = dirs.iter().position(|d| *d == self.dir) {
            dirs.remove(i);
        }
    }
}

/// Append `path` to the manifest of every recording folder that holds it.
fn note_committed(path: &Path) {
    let dirs = RUN_DIRS.lock().unwrap_or_else(|e| e.into_inner());
    for d in dirs.iter() {
        if let Ok(rel) = path.strip_prefix(d) {
            if rel == Path::new(MANIFEST_FILE) {
                continue;
            }
            let line = format!("{}\n", rel.to_string_lossy());
            // Best effort: a manifest that cannot be appended to only means that a later
            // run may leave this file in place.
            let _ = fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(d.join(MANIFEST_FILE))
                .and_then(|mut f| f.write_all(line.as_bytes()));
        }
    }
}

/// A unique temporary path next to `path`, keeping its extension (some encoders pick the
/// format from it): `.<name>.<pid>.<n>.tmp.<ext>`.
fn temporary(path: &Path) -> io::Result<PathBuf> {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let name = path
        .file_name()
        .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "path has no file name"))?;
    let ext = path
        .extension()
        .map(|e| format!(".{}", e.to_string_lossy()))
        .unwrap_or_default();
    Ok(path.with_file_name(format!(
        ".{}.{}.{}.tmp{ext}",
        name.to_string_lossy(),
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    )))
}

/// The pid in the name of a temporary file of [`temporary`] (`.<name>.<pid>.<n>.tmp<ext>`).
fn temporary_pid(file_name: &str) -> Option<u32> {
    let rest = file_name.strip_prefix('.')?;
    let at = rest.rfind(".tmp")?;
    let tail = &rest[at + 4..];
    if !(tail.is_empty() || tail.starts_with('.')) {
        return None;
    }
    let mut parts = rest[..at].rsplitn(3, '.');
    let _n: u64 = parts.next()?.parse().ok()?;
    let pid: u32 = parts.next()?.parse().ok()?;
    parts.next().filter(|name| !name.is_empty())?;
    Some(pid)
}

/// Remove, under `dir` (recursively), the temporary files that a process killed while
/// writing left behind: those named by [`temporary`] whose process is not alive (`alive`).
/// Returns how many were removed.
pub fn remove_stale_temporaries(dir: &Path, alive: &dyn Fn(u32) -> bool) -> usize {
    let mut removed = 0;
    let Ok(rd) = fs::read_dir(dir) else {
        return 0;
    };
    for e in rd.flatten() {
        let p = e.path();
        let Ok(ft) = e.file_type() else { continue };
        if ft.is_dir() {
            removed += remove_stale_temporaries(&p, alive);
        } else if let Some(pid) = temporary_pid(&e.file_name().to_string_lossy()) {
            if !alive(pid) && fs::remove_file(&p).is_ok() {
                removed += 1;
            }
        }
    }
    removed
}

/// Create the parent folder of `path` if needed.
fn ensure_parent(path: &Path) -> io::Result<()> {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => fs::create_dir_all(p),
        _ => Ok(()),
    }
}

/// Sync `tmp` and rename it over `path`; remove it if anything failed.
fn commit(tmp: &Path, path: &Path, written: io::Result<()>) -> io::Result<()> {
    let result = written.and_then(|()| {
        fs::File::open(tmp)?.sync_all()?;
        fs::rename(tmp, path)
    });
    match result {
        Ok(()) => note_committed(path),
        Err(_) => {
            let _ = fs::remove_file(tmp);
        }
    }
    result
}

/// Write `path` through one buffered writer filled by `fill`, atomically (module docs).
/// Creates the parent folder.
pub fn write_with(
    path: &Path,
    fill: impl FnOnce(&mut BufWriter<fs::File>) -> io::Result<()>,
) -> io::Result<()> {
    ensure_parent(path)?;
    let tmp = temporary(path)?;
    let written = (|| {
        let mut w = BufWriter::with_capacity(1 << 16, fs::File::create(&tmp)?);
        fill(&mut w)?;
        w.flush()
    })();
    commit(&tmp, path, written)
}

/// Write `bytes` to `path` atomically (module docs). Creates the parent folder.
pub fn write_bytes(path: &Path, bytes: &[u8]) -> io::Result<()> {
    write_with(path, |w| w.write_all(bytes))
}

/// Let `produce` write a file at the temporary path it is given (for encoders that open
/// their own file), then commit it atomically to `path`. Creates the parent folder.
pub fn write_via<E>(
    path: &Path,
    produce: impl FnOnce(&Path) -> Result<(), E>,
    io_error: impl Fn(io::Error) -> E,
) -> Result<(), E> {
    ensure_parent(path).map_err(&io_error)?;
    let tmp = temporary(path).map_err(&io_error)?;
    if let Err(e) = produce(&tmp) {
        let _ = fs::remove_file(&tmp);
        return Err(e);
    }
    commit(&tmp, path, Ok(())).map_err(io_error)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn leftovers(dir: &Path) -> Vec<String> {
        fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.contains(".tmp"))
            .collect()
    }

    #[test]
    fn writes_replace_whole_files_and_leave_nothing_behind() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("sub").join("a.csv");
        write_bytes(&p, b"one\n").unwrap();
        write_bytes(&p, b"two\n").unwrap();
        assert_eq!(fs::read(&p).unwrap(), b"two\n");
        // A failing fill leaves the old file and no temporary.
        let e = write_with(&p, |w| {
            w.write_all(b"partial")?;
            Err(io::Error::other("disk full"))
        })
        .unwrap_err();
        assert_eq!(e.to_string(), "disk full");
        assert_eq!(fs::read(&p).unwrap(), b"two\n");
        // An encoder writing its own file sees a temporary with the same extension.
        let q = dir.path().join("b.png");
        write_via(
            &q,
            |tmp: &Path| {
                assert_eq!(tmp.extension().unwrap(), "png");
                fs::write(tmp, b"png")
            },
            |e| e,
        )
        .unwrap();
        assert_eq!(fs::read(&q).unwrap(), b"png");
        let e = write_via(
            &q,
            |tmp: &Path| {
                fs::write(tmp, b"half")?;
                Err(io::Error::other("encoder failed"))
            },
            |e| e,
        );
        assert!(e.is_err());
        assert_eq!(fs::read(&q).unwrap(), b"png");
        assert!(leftovers(dir.path()).is_empty());
        assert!(leftovers(&dir.path().join("sub")).is_empty());
        // A path without a file name is refused.
        assert!(write_bytes(Path::new("/"), b"x").is_err());
    }

    #[test]
    fn temporaries_of_dead_writers_are_found_and_removed() {
        let p = temporary(Path::new("/x/animation.gif")).unwrap();
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        assert_eq!(temporary_pid(&name), Some(std::process::id()));
        assert_eq!(temporary_pid(".summary.json.42.7.tmp"), Some(42));
        for other in [
            "summary.json",
            ".hidden",
            ".a.tmp",
            ".a.x.1.tmp",
            ".a.1.2.tmpx",
            "a.1.2.tmp",
        ] {
            assert_eq!(temporary_pid(other), None, "{other}");
        }
        let dir = tempfile::tempdir().unwrap();
        let sub = dir.path().join("figures");
        fs::create_dir_all(&sub).unwrap();
        fs::write(sub.join(".animation.gif.42.7.tmp.gif"), b"half").unwrap();
        fs::write(sub.join(".probes.png.43.1.tmp.png"), b"half").unwrap();
        fs::write(sub.join("keep.png"), b"x").unwrap();
        assert_eq!(remove_stale_temporaries(dir.path(), &|pid| pid == 43), 1);
        assert!(sub.join(".probes.png.43.1.tmp.png").exists() && sub.join("keep.png").exists());
    }
}
