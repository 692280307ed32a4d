//! Guarded output folders: a lock that keeps a second run out of a folder in use, and a
//! manifest of the files a run wrote, so that the next run into the folder removes exactly
//! those (its own earlier outputs: stale frames, maps of other times) and never anything
//! else.

pub use super::atomic::MANIFEST_FILE;
use super::OutputError;
use std::collections::BTreeSet;
use std::path::{Component, Path, PathBuf};

/// The lock file of a folder in use (holds the pid of the run).
pub const LOCK_FILE: &str = ".gastrosim.lock";

/// Why a folder cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum GuardError {
    /// Another live process holds the lock.
    #[error("--out {dir}: the folder is in use by the run of process {pid} on {host} (lock {lock}); wait for it to end, or choose another --out")]
    Busy {
        /// The folder.
        dir: String,
        /// The holder's pid.
        pid: u32,
        /// The holder's host.
        host: String,
        /// The lock file.
        lock: String,
    },
    /// A file operation failed.
    #[error(transparent)]
    Output(#[from] OutputError),
}

/// The lock on an output folder: an advisory file lock (`flock` on Unix, `LockFileEx` on
/// Windows, through `std::fs::File::try_lock`) on `.gastrosim.lock`, which holds the pid and
/// host of the run for the message a second run gets. The operating system releases the lock
/// when the process ends, however it ends, so a killed run leaves no stale lock.
#[derive(Debug)]
pub struct OutputLock {
    path: PathBuf,
    file: std::fs::File,
}

/// Whether process `pid` is alive (where `/proc` tells; elsewhere it is assumed alive, and
/// its temporary files are kept).
fn alive(pid: u32) -> bool {
    let proc = Path::new("/proc");
    if proc.is_dir() {
        proc.join(pid.to_string()).exists()
    } else {
        true
    }
}

/// This machine's name, for the lock's message (where the OS tells).
fn host() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|h| h.trim().to_string())
        .unwrap_or_else(|_| "this host".into())
}

/// Whether `file` is still the file at `path` (a holder that just released the lock may have
/// removed and another run re-created it).
fn same_file(file: &std::fs::File, path: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        match (file.metadata(), std::fs::metadata(path)) {
            (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
            _ => false,
        }
    }
    #[cfg(not(unix))]
    {
        let _ = (file, path);
        true
    }
}

impl OutputLock {
    /// Lock `dir` (which exists) for this process, or say who holds it. Once locked, the
    /// temporary files that killed writers left in the folders of the previous run are
    /// removed.
    pub fn acquire(dir: &Path) -> Result<Self, GuardError> {
        let path = dir.join(LOCK_FILE);
        loop {
            let file = std::fs::OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(&path)
                .map_err(|e| OutputError::io(&path, e))?;
            match file.try_lock() {
                Ok(()) => {
                    if !same_file(&file, &path) {
                        continue;
                    }
                    use std::io::{Seek, Write};
                    let mut f = &file;
                    let text = format!("{} {}\n", std::process::id(), host());
                    f.set_len(0)
                        .and_then(|()| f.seek(std::io::SeekFrom::Start(0)).map(|_| ()))
                        .and_then(|()| f.write_all(text.as_bytes()))
                        .map_err(|e| OutputError::io(&path, e))?;
                    let me = std::process::id();
                    let mut dirs = vec![dir.to_path_buf()];
                    dirs.extend(Manifest::read(dir).folders());
                    for d in dirs {
                        super::atomic::remove_stale_temporaries(&d, &|pid| pid == me || alive(pid));
                    }
                    return Ok(Self { path, file });
                }
                Err(std::fs::TryLockError::WouldBlock) => {
                    let holder = std::fs::read_to_string(&path).unwrap_or_default();
                    let mut it = holder.split_whitespace();
                    let pid = it.next().and_then(|p| p.parse().ok()).unwrap_or(0);
                    let on = it.next().unwrap_or("?").to_string();
                    return Err(GuardError::Busy {
                        dir: dir.display().to_string(),
                        pid,
                        host: on,
                        lock: path.display().to_string(),
                    });
                }
                Err(std::fs::TryLockError::Error(e)) => {
                    return Err(OutputError::io(&path, e).into())
                }
            }
        }
    }
}

impl Drop for OutputLock {
    fn drop(&mut self) {
        // Removed while still held, so that no other run locks the old file meanwhile (it
        // re-checks that the file it locked is the one at the path).
        let _ = std::fs::remove_file(&self.path);
        let _ = self.file.unlock();
    }
}

/// The files a run in `dir` wrote, as the manifest keeps them.
#[derive(Debug)]
pub struct Manifest {
    dir: PathBuf,
    files: BTreeSet<PathBuf>,
}

/// A manifest path is plain and inside the folder (no `..`, not absolute).
fn inside(rel: &Path) -> bool {
    rel.components().all(|c| matches!(c, Component::Normal(_)))
}

impl Manifest {
    /// The manifest of the previous run in `dir` (empty if there is none).
    pub fn read(dir: &Path) -> Self {
        let files = std::fs::read_to_string(dir.join(MANIFEST_FILE))
            .map(|t| {
                t.lines()
                    .map(PathBuf::from)
                    .filter(|p| !p.as_os_str().is_empty() && inside(p))
                    .collect()
            })
            .unwrap_or_default();
        Self {
            dir: dir.to_path_buf(),
            files,
        }
    }

    /// Remove every file of the manifest (and the folders that this leaves empty), then
    /// the manifest itself: `dir` holds no output of the earlier run any more. Returns how
    /// many files were removed.
    pub fn remove_files(&mut self) -> Result<usize, OutputError> {
        let mut removed = 0;
        let mut parents = BTreeSet::new();
        for rel in &self.files {
            let p = self.dir.join(rel);
            match std::fs::remove_file(&p) {
                Ok(()) => removed += 1,
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => return Err(OutputError::io(&p, e)),
            }
            let mut a = rel.parent();
            while let Some(d) = a.filter(|d| !d.as_os_str().is_empty()) {
                parents.insert(d.to_path_buf());
                a = d.parent();
            }
        }
        // Deepest first; a folder that still holds something (the user's) stays.
        for d in parents.iter().rev() {
            let _ = std::fs::remove_dir(self.dir.join(d));
        }
        self.files.clear();
        let m = self.dir.join(MANIFEST_FILE);
        match std::fs::remove_file(&m) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(OutputError::io(&m, e)),
        }
        Ok(removed)
    }

    /// Rewrite the manifest on disk without duplicate lines (the commits append to it while
    /// a run records; [`super::atomic::record_into`]).
    pub fn compact(dir: &Path) -> Result<(), OutputError> {
        let m = Self::read(dir);
        if m.files.is_empty() {
            return Ok(());
        }
        let mut text = String::new();
        for f in &m.files {
            text.push_str(&f.to_string_lossy());
            text.push('\n');
        }
        super::write_atomic(&dir.join(MANIFEST_FILE), text.as_bytes())
    }

    /// The folders that hold the manifest's files (absolute, the run folder excluded).
    pub fn folders(&self) -> Vec<PathBuf> {
        let set: BTreeSet<PathBuf> = self
            .files
            .iter()
            .filter_map(|f| f.parent())
            .filter(|p| !p.as_os_str().is_empty())
            .map(|p| self.dir.join(p))
            .collect();
        set.into_iter().collect()
    }

    /// The files (relative to the folder).
    pub fn files(&self) -> impl Iterator<Item = &Path> {
        self.files.iter().map(PathBuf::as_path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_held_lock_is_refused_and_released_when_dropped() {
        let d = tempfile::tempdir().unwrap();
        let l = OutputLock::acquire(d.path()).unwrap();
        let text = std::fs::read_to_string(d.path().join(LOCK_FILE)).unwrap();
        assert!(text.starts_with(&std::process::id().to_string()), "{text}");
        // A second lock (another open file description, as another process has) is refused.
        let e = OutputLock::acquire(d.path()).unwrap_err().to_string();
        assert!(e.contains("in use by the run of process"), "{e}");
        drop(l);
        assert!(!d.path().join(LOCK_FILE).exists());
        // A lock file left behind (a killed run) holds no lock: it is taken.
        std::fs::write(d.path().join(LOCK_FILE), "4294967294 elsewhere\n").unwrap();
        let l = OutputLock::acquire(d.path()).unwrap();
        drop(l);
    }

    #[test]
    fn the_manifest_removes_the_runs_files_and_nothing_else() {
        let d = tempfile::tempdir().unwrap();
        let dir = d.path();
        std::fs::write(dir.join("mine.txt"), "user").unwrap();
        {
            let _rec = super::super::atomic::record_into(dir);
            super::super::write_atomic(&dir.join("fields").join("frame_0000.vts"), b"a").unwrap();
            super::super::write_atomic(&dir.join("summary.json"), b"{}").unwrap();
            super::super::write_atomic(&dir.join("summary.json"), b"{1}").unwrap();
        }
        // Written after the recording ended: not listed.
        super::super::write_atomic(&dir.join("later.txt"), b"x").unwrap();
        Manifest::compact(dir).unwrap();
        let listed: Vec<_> = Manifest::read(dir).files().map(Path::to_path_buf).collect();
        assert_eq!(
            listed,
            vec![
                PathBuf::from("fields/frame_0000.vts"),
                PathBuf::from("summary.json")
            ]
        );
        // A user's file in the run's folder, and a manifest line outside the folder.
        std::fs::write(dir.join("fields").join("notes.txt"), "user").unwrap();
        let mut text = std::fs::read_to_string(dir.join(MANIFEST_FILE)).unwrap();
        text.push_str("../outside.txt\n/etc/passwd\n");
        std::fs::write(dir.join(MANIFEST_FILE), text).unwrap();
        let mut again = Manifest::read(dir);
        assert_eq!(again.remove_files().unwrap(), 2);
        assert!(dir.join("mine.txt").exists() && dir.join("later.txt").exists());
        assert!(dir.join("fields").join("notes.txt").exists());
        assert!(!dir.join("summary.json").exists());
        assert!(!dir.join(MANIFEST_FILE).exists());
    }
}
