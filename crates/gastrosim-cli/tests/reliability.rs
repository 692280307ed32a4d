//! Fault tests of the `gastrosim` binary (`docs/reliability.md`): runs interrupted by SIGINT
//! and SIGTERM or killed with SIGKILL at random points and then resumed give bitwise the
//! outputs of an uninterrupted run; a folder in use is refused; a re-run removes its own
//! earlier files and nothing else; a damaged checkpoint is refused; a full disk fails the run
//! with exit 1 and leaves no temporary file.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_gastrosim"))
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The short coupled run of these tests: every writer on (frames, probes, regions, maps at a
/// listed time, figures with the animation), output and checkpoints every 0.05 s.
fn coupled_args(out: &Path) -> Vec<String> {
    let mut a: Vec<String> = ["run", "--scenario", "electromechanical", "--out"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    a.push(out.display().to_string());
    for s in [
        "grid.around=16",
        "grid.along=16",
        "time.t_end_s=0.3",
        "output.every_s=0.05",
        "output.checkpoint_every_s=0.05",
        "output.maps_at_s=[0.15]",
        "output.animation_every_s=0.02",
    ] {
        a.push("--set".into());
        a.push(s.into());
    }
    a
}

/// Every file under `dir` (relative path → bytes), the lock excluded; `summary.json`
/// without its wall times.
fn contents(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    fn walk(root: &Path, d: &Path, out: &mut BTreeMap<PathBuf, Vec<u8>>) {
        for e in std::fs::read_dir(d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(root, &p, out);
            } else {
                out.insert(
                    p.strip_prefix(root).unwrap().to_path_buf(),
                    std::fs::read(&p).unwrap(),
                );
            }
        }
    }
    let mut m = BTreeMap::new();
    walk(dir, dir, &mut m);
    m.remove(Path::new(".gastrosim.lock"));
    if let Some(s) = m.get_mut(Path::new("summary.json")) {
        let mut v: serde_json::Value = serde_json::from_slice(s).unwrap();
        let o = v.as_object_mut().unwrap();
        o.remove("wall_s");
        o.remove("node_steps_per_s");
        *s = serde_json::to_vec_pretty(&v).unwrap();
    }
    m
}

/// `b` holds exactly the files of `a`, byte for byte.
fn assert_same(a: &Path, b: &Path, what: &str) {
    let (ca, cb) = (contents(a), contents(b));
    let names = |c: &BTreeMap<PathBuf, Vec<u8>>| c.keys().cloned().collect::<Vec<_>>();
    assert_eq!(names(&ca), names(&cb), "{what}: the files differ");
    for (k, v) in &ca {
        assert!(v == &cb[k], "{what}: {} differs", k.display());
    }
}

/// `gastrosim run --resume out`.
fn resume(out: &Path) -> Output {
    bin()
        .args(["run", "--resume", out.to_str().unwrap()])
        .output()
        .unwrap()
}

fn summary(out: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

/// A small pseudo-random sequence (the seed is printed, so a failure can be replayed with
/// `GASTROSIM_FAULT_SEED`).
struct Lcg(u64);

impl Lcg {
    fn from_env() -> Self {
        let seed = std::env::var("GASTROSIM_FAULT_SEED")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or_else(|| {
                std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .unwrap()
                    .as_nanos() as u64
            });
        eprintln!("fault seed {seed} (GASTROSIM_FAULT_SEED replays it)");
        Self(seed)
    }
    fn uniform(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Run the coupled case into `out`, send `signal` after `delay`, and return the exit code.
fn run_and_signal(out: &Path, signal: i32, delay: Duration) -> Option<i32> {
    let mut child = bin()
        .args(coupled_args(out))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while start.elapsed() < delay {
        if child.try_wait().unwrap().is_some() {
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    // SAFETY: sending a signal to our own child process.
    unsafe {
        libc::kill(child.id() as i32, signal);
    }
    let status = child.wait().unwrap();
    use std::os::unix::process::ExitStatusExt;
    status.code().or_else(|| status.signal().map(|s| 128 + s))
}

/// Interrupt or kill the coupled run at `n` random points for each signal, resume each, and
/// compare every output file with the uninterrupted run's.
fn faults_resume_bitwise(n: usize) {
    let dir = tempfile::tempdir().unwrap();
    let reference = dir.path().join("reference");
    let t0 = Instant::now();
    let o = bin().args(coupled_args(&reference)).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let wall = t0.elapsed();
    assert_eq!(summary(&reference)["status"], "complete");
    let mut rng = Lcg::from_env();
    let mut resumed = 0;
    for (signal, code, status) in [
        (libc::SIGINT, 130, "interrupted"),
        (libc::SIGTERM, 143, "interrupted"),
        (libc::SIGKILL, 137, "running"),
    ] {
        for k in 0..n {
            let out = dir.path().join(format!("sig{signal}-{k}"));
            let delay = wall.mul_f64(0.1 + 0.8 * rng.uniform());
            let got = run_and_signal(&out, signal, delay);
            let what = format!("signal {signal} after {delay:?}");
            if got == Some(0) {
                // It finished first: nothing to resume, and it must equal the reference.
                assert_same(&reference, &out, &what);
                continue;
            }
            assert_eq!(got, Some(code), "{what}");
            if out.join("summary.json").exists() {
                assert_eq!(summary(&out)["status"], status, "{what}");
            }
            if !out.join("checkpoint.gsck").exists() {
                // Stopped before the first checkpoint (during the inflation): a resume is
                // refused with one line, and the run is started again.
                let o = resume(&out);
                assert_eq!(o.status.code(), Some(2), "{what}: {}", stderr(&o));
                assert!(stderr(&o).contains("holds no checkpoint.gsck"), "{what}");
                let o = bin().args(coupled_args(&out)).output().unwrap();
                assert!(o.status.success(), "{what}: {}", stderr(&o));
            } else {
                let o = resume(&out);
                assert!(o.status.success(), "{what}: {}", stderr(&o));
                resumed += 1;
            }
            assert_same(&reference, &out, &what);
        }
    }
    eprintln!(
        "{resumed} of {} faulted runs resumed from a checkpoint",
        3 * n
    );
}

/// At two random points per signal (the release-mode target: it took 90 s in debug; 2 per
/// signal keeps CI within its budget, and each CI run draws new points).
#[test]
#[ignore = "slow: release-mode target"]
fn interrupted_and_killed_runs_resume_bitwise_at_many_points() {
    faults_resume_bitwise(2);
}

#[test]
fn a_second_run_into_a_folder_in_use_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("busy");
    let mut first = bin()
        .args(coupled_args(&out))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while !out.join(".gastrosim.lock").exists() && start.elapsed() < Duration::from_secs(30) {
        std::thread::sleep(Duration::from_millis(5));
    }
    let second = bin().args(coupled_args(&out)).output().unwrap();
    let running = first.try_wait().unwrap().is_none();
    assert!(first.wait().unwrap().success());
    if running {
        assert_eq!(second.status.code(), Some(2), "{}", stderr(&second));
        let e = stderr(&second);
        assert!(e.contains("in use by the run of process"), "{e}");
        // The first run's outputs are its own, complete.
        assert_eq!(summary(&out)["status"], "complete");
    }
    assert!(!out.join(".gastrosim.lock").exists());
}

#[test]
fn a_rerun_removes_its_own_earlier_files_and_nothing_else() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("rerun");
    let o = out.to_str().unwrap();
    let base = ["run", "--scenario", "cylinder", "--out", o];
    let r = bin()
        .args(base)
        .args(["--set", "output.every_s=0.5"])
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", stderr(&r));
    let frames = std::fs::read_dir(out.join("fields")).unwrap().count();
    assert!(frames > 3, "{frames} frames");
    std::fs::write(out.join("my-notes.txt"), "mine").unwrap();
    std::fs::write(out.join("fields").join("mine.vts"), "mine").unwrap();
    // Fewer frames: the extra ones go.
    let r = bin().args(base).output().unwrap();
    assert!(r.status.success(), "{}", stderr(&r));
    let left: Vec<String> = std::fs::read_dir(out.join("fields"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    let pvd = std::fs::read_to_string(out.join("fields.pvd")).unwrap();
    for f in &left {
        assert!(
            f == "mine.vts" || pvd.contains(f.as_str()),
            "{f} is not in fields.pvd"
        );
    }
    // No frames at all: every frame of the run goes, the user's files stay.
    let r = bin()
        .args(base)
        .args(["--set", "output.vtk=false"])
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", stderr(&r));
    assert!(!out.join("fields.pvd").exists());
    let left: Vec<_> = std::fs::read_dir(out.join("fields")).unwrap().collect();
    assert_eq!(left.len(), 1);
    assert!(out.join("my-notes.txt").exists() && out.join("fields").join("mine.vts").exists());
}

#[test]
fn the_input_scenario_is_never_overwritten() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x");
    std::fs::create_dir_all(&out).unwrap();
    let file = out.join("scenario.toml");
    let text = "# my comments\nname = \"mine\"\n[geometry]\nkind = \"cylinder\"\nradius_cm = 1.0\nlength_cm = 4.0\n";
    std::fs::write(&file, text).unwrap();
    let o = bin()
        .args([
            "run",
            file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("which is the input file"),
        "{}",
        stderr(&o)
    );
    assert_eq!(std::fs::read_to_string(&file).unwrap(), text);
}

#[test]
fn a_damaged_or_foreign_checkpoint_is_refused_with_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ck");
    let o = bin()
        .args([
            "run",
            "--scenario",
            "cylinder",
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let ck = out.join("checkpoint.gsck");
    let mut bytes = std::fs::read(&ck).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0xff;
    std::fs::write(&ck, &bytes).unwrap();
    let o = resume(&out);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    let last = e.lines().last().unwrap();
    assert!(
        last.starts_with("error: ") && last.contains("corrupted"),
        "{e}"
    );
    std::fs::write(&ck, b"[geometry]\n").unwrap();
    let o = resume(&out);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("is not a gastrosim checkpoint"));
}

/// A full disk (a 1 MiB tmpfs; needs root, as in CI): the run fails with exit 1 and one line
/// naming the file, `summary.json` says `failed` (written in place when no temporary copy
/// fits), and no temporary file is left.
#[test]
#[ignore]
fn a_full_disk_fails_the_run_with_exit_1_and_leaves_no_temporary_file() {
    let dir = tempfile::tempdir().unwrap();
    let mnt = dir.path().join("small");
    std::fs::create_dir_all(&mnt).unwrap();
    let m = Command::new("mount")
        .args([
            "-t",
            "tmpfs",
            "-o",
            "size=1m",
            "tmpfs",
            mnt.to_str().unwrap(),
        ])
        .output();
    if !m.map(|m| m.status.success()).unwrap_or(false) {
        // Without root there is no small disk to fill; the injected write error of
        // `cli.rs`, `an_output_that_fails_mid_run_fails_the_run_with_exit_1`, covers the path.
        eprintln!(
            "cannot mount a tmpfs here (needs root, as in CI): the full-disk case is skipped"
        );
        return;
    }
    let out = mnt.join("run");
    let o = bin().args(coupled_args(&out)).output().unwrap();
    let e = stderr(&o);
    let tmp: Vec<String> = walk_names(&out)
        .into_iter()
        .filter(|n| {
            Path::new(n)
                .file_name()
                .is_some_and(|f| f.to_string_lossy().contains(".tmp"))
        })
        .collect();
    let s = std::fs::read_to_string(out.join("summary.json")).ok();
    let _ = Command::new("umount").arg(&mnt).status();
    assert_eq!(o.status.code(), Some(1), "{e}");
    let last = e.lines().last().unwrap();
    assert!(
        last.starts_with("error: ") && last.contains("No space left"),
        "{e}"
    );
    assert!(tmp.is_empty(), "temporary files left: {tmp:?}");
    let v: serde_json::Value = serde_json::from_str(&s.expect("summary.json")).unwrap();
    assert_eq!(v["status"], "failed", "{v}");
    assert!(
        v["reason"].as_str().unwrap().contains("No space left"),
        "{v}"
    );
}

fn walk_names(d: &Path) -> Vec<String> {
    let mut v = Vec::new();
    if let Ok(rd) = std::fs::read_dir(d) {
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                v.extend(walk_names(&p));
            } else {
                v.push(p.display().to_string());
            }
        }
    }
    v
}

/// A relaxation ends at equilibrium (a callback's stop, not a stop rule): resuming its final
/// checkpoint re-does only the final outputs, bit for bit, and takes no step.
#[test]
fn resuming_a_finished_run_changes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("done");
    let o = bin()
        .args([
            "run",
            "--scenario",
            "cylinder",
            "--out",
            out.to_str().unwrap(),
            "--set",
            "output.every_s=0.5",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let before = contents(&out);
    let r = resume(&out);
    assert!(r.status.success(), "{}", stderr(&r));
    assert_same_as(&before, &out, "relaxation");
    // A coupled run (its probe figure is drawn from the restored samples at the end).
    let coupled = dir.path().join("coupled");
    let o = bin().args(coupled_args(&coupled)).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let before = contents(&coupled);
    let r = resume(&coupled);
    assert!(r.status.success(), "{}", stderr(&r));
    assert_same_as(&before, &coupled, "coupled");
}

fn assert_same_as(before: &BTreeMap<PathBuf, Vec<u8>>, dir: &Path, what: &str) {
    let after = contents(dir);
    assert_eq!(
        before.keys().collect::<Vec<_>>(),
        after.keys().collect::<Vec<_>>(),
        "{what}"
    );
    for (k, v) in before {
        assert!(
            v == &after[k],
            "{what}: {} differs after the resume",
            k.display()
        );
    }
}

/// A sweep killed with SIGKILL in the middle and started again runs only the points that
/// had not finished: the finished ones keep their runs (their summaries are untouched), and
/// the table at the end has every point complete.
#[test]
fn a_killed_sweep_restarted_runs_only_the_missing_points() {
    let dir = tempfile::tempdir().unwrap();
    let spec = dir.path().join("sweep.toml");
    std::fs::write(
        &spec,
        r#"
outputs = ["volume"]
[base]
scenario = "inflation"
set = ["grid.around=16", "grid.along=17", "output.vtk=false", "output.maps=false"]
[design]
kind = "list"
[[parameter]]
key = "pressure.p_kPa"
values = [0.030, 0.035, 0.040, 0.045, 0.050, 0.055, 0.060, 0.065, 0.070, 0.075, 0.080, 0.085]
"#,
    )
    .unwrap();
    let out = dir.path().join("sw");
    let args = |extra: &[&str]| {
        let mut a = vec![
            "sweep".to_string(),
            spec.display().to_string(),
            "--out".into(),
            out.display().to_string(),
            "--workers".into(),
            "1".into(),
        ];
        a.extend(extra.iter().map(|s| s.to_string()));
        a
    };
    let complete = || -> BTreeMap<PathBuf, String> {
        (0..12)
            .filter_map(|i| {
                let p = out.join(format!("points/p{i:02}/summary.json"));
                let text = std::fs::read_to_string(&p).ok()?;
                text.contains("\"status\": \"complete\"")
                    .then_some((p, text))
            })
            .collect()
    };
    let mut child = bin()
        .args(args(&[]))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while complete().len() < 2 && start.elapsed() < Duration::from_secs(120) {
        std::thread::sleep(Duration::from_millis(5));
    }
    // SAFETY: sending a signal to our own child process.
    unsafe {
        libc::kill(child.id() as i32, libc::SIGKILL);
    }
    child.wait().unwrap();
    let before = complete();
    assert!(
        (2..12).contains(&before.len()),
        "killed after {} points",
        before.len()
    );
    let o = bin().args(args(&[])).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let note = stderr(&o);
    let want = format!(
        "{} to run ({} finished earlier)",
        12 - before.len(),
        before.len()
    );
    assert!(note.contains(&want), "expected {want:?} in\n{note}");
    let after = complete();
    assert_eq!(after.len(), 12);
    for (p, text) in &before {
        assert_eq!(&after[p], text, "{} was run again", p.display());
    }
    let table = std::fs::read_to_string(out.join("table.csv")).unwrap();
    assert_eq!(table.matches(",complete,").count(), 12, "{table}");
    // A third run has nothing left to do.
    let o = bin().args(args(&[])).output().unwrap();
    assert!(
        stderr(&o).contains("0 to run (12 finished earlier)"),
        "{}",
        stderr(&o)
    );
}
