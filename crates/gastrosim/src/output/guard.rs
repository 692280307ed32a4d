//! Guarded output folders: a lock that keeps a second run out of a folder in use, and a
//! manifest of the files a run wrote, so that the next run into the folder removes exactly
//! those (its own earlier outputs: stale frames, maps of other times) and never anything
//! else.

use super::atomic::take_written_under;
use super::OutputError;
use std::collections::BTreeSet;
use std::path::{Component, Path, PathBuf};

/// The lock file of a folder in use (holds the pid of the run).
pub const LOCK_FILE: &str = ".gastrosim.lock";

/// The manifest: one path per line, relative to the folder.
pub const MANIFEST_FILE: &str = ".gastrosim-manifest";

/// Why a folder cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum GuardError {
    /// Another live process holds the lock.
    #[error("--out {dir}: the folder is in use by the run of process {pid} (lock {lock}); wait for it to end, or choose another --out")]
    Busy {
        /// The folder.
        dir: String,
        /// The holder.
        pid: u32,
        /// The lock file.
        lock: String,
    },
    /// A file operation failed.
    #[error(transparent)]
    Output(#[from] OutputError),
}

/// The lock on an output folder, released when dropped.
#[derive(Debug)]
pub struct OutputLock {
    path: PathBuf,
}

/// Whether process `pid` is alive (where `/proc` tells; elsewhere a lock is assumed live).
fn alive(pid: u32) -> bool {
    let proc = Path::new("/proc");
    if proc.is_dir() {
        proc.join(pid.to_string()).exists()
    } else {
        true
    }
}

impl OutputLock {
    /// Lock `dir` (which exists) for this process. A lock left by a process that is gone
    /// (killed) is taken over; one held by a live process is refused. Once locked, the
    /// temporary files that killed writers left in the folder are removed.
    pub fn acquire(dir: &Path) -> Result<Self, GuardError> {
        let path = dir.join(LOCK_FILE);
        let me = std::process::id();
        for _ in 0..2 {
            match std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&path)
            {
                Ok(mut f) => {
                    use std::io::Write;
                    writeln!(f, "{me}").map_err(|e| OutputError::io(&path, e))?;
                    super::atomic::remove_stale_temporaries(dir, &|pid| pid == me || alive(pid));
                    return Ok(Self { path });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let holder = std::fs::read_to_string(&path)
                        .ok()
                        .and_then(|s| s.trim().parse::<u32>().ok());
                    match holder {
                        Some(pid) if pid != me && alive(pid) => {
                            return Err(GuardError::Busy {
                                dir: dir.display().to_string(),
                                pid,
                                lock: path.display().to_string(),
                            })
                        }
                        // Stale (its process is gone), unreadable, or ours from before.
                        _ => std::fs::remove_file(&path).map_err(|e| OutputError::io(&path, e))?,
                    }
                }
                Err(e) => return Err(OutputError::io(&path, e).into()),
            }
        }
        Err(OutputError::io(
            &path,
            std::io::Error::other("the lock was taken by another run meanwhile"),
        )
        .into())
    }
}

impl Drop for OutputLock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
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

    /// Add the files this process wrote into the folder since the last update, and write
    /// the manifest (atomically).
    pub fn update(&mut self) -> Result<(), OutputError> {
        for p in take_written_under(&self.dir) {
            if let Ok(rel) = p.strip_prefix(&self.dir) {
                if rel != Path::new(MANIFEST_FILE) && inside(rel) {
                    self.files.insert(rel.to_path_buf());
                }
            }
        }
        let mut text = String::new();
        for f in &self.files {
            text.push_str(&f.to_string_lossy());
            text.push('\n');
        }
        super::write_atomic(&self.dir.join(MANIFEST_FILE), text.as_bytes())?;
        // The manifest's own commit is not one of the run's outputs.
        let _ = take_written_under(&self.dir.join(MANIFEST_FILE));
        Ok(())
    }

    /// Merge the files this process wrote into `dir` since the last record into the
    /// manifest on disk (a run calls this at each output time, so that even a killed run
    /// leaves a manifest of what it wrote).
    pub fn record(dir: &Path) -> Result<(), OutputError> {
        Self::read(dir).update()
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
    fn a_live_lock_is_refused_and_a_stale_one_taken_over() {
        let d = tempfile::tempdir().unwrap();
        let l = OutputLock::acquire(d.path()).unwrap();
        assert!(d.path().join(LOCK_FILE).exists());
        drop(l);
        assert!(!d.path().join(LOCK_FILE).exists());
        // Held by a live process (pid 1 exists on Linux).
        std::fs::write(d.path().join(LOCK_FILE), "1\n").unwrap();
        if Path::new("/proc/1").exists() {
            let e = OutputLock::acquire(d.path()).unwrap_err().to_string();
            assert!(e.contains("in use by the run of process 1"), "{e}");
        }
        // Left by a process that is gone.
        std::fs::write(d.path().join(LOCK_FILE), format!("{}\n", u32::MAX - 1)).unwrap();
        let l = OutputLock::acquire(d.path()).unwrap();
        assert_eq!(
            std::fs::read_to_string(d.path().join(LOCK_FILE))
                .unwrap()
                .trim(),
            std::process::id().to_string()
        );
        drop(l);
    }

    #[test]
    fn the_manifest_removes_the_runs_files_and_nothing_else() {
        let d = tempfile::tempdir().unwrap();
        let dir = d.path();
        std::fs::write(dir.join("mine.txt"), "user").unwrap();
        let mut m = Manifest::read(dir);
        super::super::write_atomic(&dir.join("fields").join("frame_0000.vts"), b"a").unwrap();
        super::super::write_atomic(&dir.join("summary.json"), b"{}").unwrap();
        m.update().unwrap();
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
        assert!(dir.join("mine.txt").exists());
        assert!(dir.join("fields").join("notes.txt").exists());
        assert!(!dir.join("summary.json").exists());
        assert!(!dir.join(MANIFEST_FILE).exists());
    }
}
