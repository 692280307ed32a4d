//! `gastrosim`: the command-line shell around the library.
//!
//! ```text
//! gastrosim run [FILE.toml | --scenario NAME] [--out DIR] [--set key.path=value]...
//! gastrosim run --resume DIR
//! gastrosim check FILE.toml [--set key.path=value]...
//! gastrosim scenarios
//! gastrosim cell [cell.toml | --model NAME] [--set key=value]...
//! gastrosim verify [--only SUBSTRING]
//! gastrosim bench [--quick]
//! gastrosim completions SHELL
//! gastrosim converge [FILE.toml | --scenario NAME] [--in space|time] [--levels 3] [--ratio R] [--out DIR]
//! gastrosim sweep SWEEP.toml [--out DIR] [--workers N] [--threads T] [--fresh] [--retry-failed]
//! mpirun -n N gastrosim sweep SWEEP.toml --mpi [--out DIR]     (a build with --features gastrosim-cli/mpi)
//! ```
//! Global options: `--quiet` (only warnings and errors on stderr), `--verbose`.
//! Exit codes: 0 success, 1 a run that failed (or stopped incomplete) after starting, 2 bad
//! input, 130 / 143 a run interrupted by SIGINT / SIGTERM (resumable with `--resume`).

use anyhow::Result;
use clap::{Parser, Subcommand};
use gastrosim::run::{Observer, Progress, RunError, Status};
use gastrosim::scenario::{Scenario, BUILTINS, DEFAULT_SCENARIO};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::path::PathBuf;

#[cfg(feature = "mpi")]
mod mpi_sweep;
mod sweep;

#[derive(Parser)]
#[command(
    name = "gastrosim",
    version,
    about = "Electromechanics of the human stomach as a thin soft shell"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Option<Cmd>,
    /// Only warnings and errors on stderr: no progress, no notes (the results on stdout stay).
    #[arg(short, long, global = true, conflicts_with = "verbose")]
    quiet: bool,
    /// More on stderr: debug messages, and a progress line every second without a terminal.
    #[arg(short, long, global = true)]
    verbose: bool,
}

/// How much goes to stderr (`--quiet`, `--verbose`).
#[derive(Clone, Copy, PartialEq, Eq)]
enum Verbosity {
    Quiet,
    Normal,
    Verbose,
}

static VERBOSITY: std::sync::OnceLock<Verbosity> = std::sync::OnceLock::new();

fn verbosity() -> Verbosity {
    *VERBOSITY.get().unwrap_or(&Verbosity::Normal)
}

#[derive(Subcommand)]
enum Cmd {
    /// Run a scenario file, a built-in scenario, or (with neither) the default scenario.
    Run {
        /// Scenario file (TOML).
        file: Option<PathBuf>,
        /// Built-in scenario name (see `gastrosim scenarios`).
        #[arg(long, conflicts_with = "file")]
        scenario: Option<String>,
        /// Output folder.
        #[arg(long, default_value = "results")]
        out: PathBuf,
        /// Override a scenario value, e.g. `--set pressure.p_kPa=0.5` (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Continue the run in DIR from its checkpoint (`DIR/checkpoint.gsck`), with the
        /// scenario it holds; the outputs are bitwise those of an uninterrupted run.
        #[arg(long, value_name = "DIR", conflicts_with_all = ["file", "scenario", "set", "out"])]
        resume: Option<PathBuf>,
        /// Refuse a run whose estimated memory exceeds this many GB (default: 80 % of the
        /// machine's memory).
        #[arg(long, value_name = "GB")]
        max_memory_gb: Option<f64>,
    },
    /// Validate a scenario file without running it and print the resolved scenario.
    Check {
        /// Scenario file (TOML), or a built-in name with --scenario.
        file: Option<PathBuf>,
        /// Built-in scenario name.
        #[arg(long, conflicts_with = "file")]
        scenario: Option<String>,
        /// Override a scenario value (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// List the built-in scenarios.
    Scenarios,
    /// Every key of a scenario file with its unit, default (and the built-in scenarios' own
    /// values), allowed values and meaning: the tables of docs/parameters.md.
    Keys {
        /// Only the keys that start with this (e.g. `electro.` or `pacemaker`).
        prefix: Option<String>,
        /// Print the tables as docs/parameters.md holds them (Markdown).
        #[arg(long, conflicts_with = "json")]
        markdown: bool,
        /// Print them as JSON (one object per key).
        #[arg(long)]
        json: bool,
    },
    /// Run a single cell under a stimulus train: `cell.csv` (every state and current),
    /// `cell.png` (φ and Ca²⁺) and `cell.toml` (the experiment, which `gastrosim cell
    /// cell.toml` runs again).
    Cell {
        /// A cell experiment (`cell.toml`; keys it lacks take its model's defaults).
        file: Option<PathBuf>,
        /// Cell model: smooth-muscle, hh1952, nagumo or aliev2000.
        #[arg(long, default_value = "smooth-muscle", conflicts_with = "file")]
        model: String,
        /// Output folder.
        #[arg(long, default_value = "results-cell")]
        out: PathBuf,
        /// Override a value, e.g. `--set stimulus.amplitude_uA_per_cm2=40` or `--set smooth_muscle.g_na=12`.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Refine a scenario in space, in time, in its electrical grid or in its mechanics grid
    /// (2–3 levels) and report, for its outputs, the observed order and the grid convergence
    /// index (GCI): `converge.json`, `converge.csv` and a table; each level's run in
    /// `<out>/<space|time|electrical-grid|mechanics-grid>-<k>`.
    Converge {
        /// Scenario file (TOML), or a built-in name with --scenario (default: the default
        /// scenario).
        file: Option<PathBuf>,
        /// Built-in scenario name.
        #[arg(long, conflicts_with = "file")]
        scenario: Option<String>,
        /// Override a scenario value of the coarsest level (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// What to refine: `space` (the grid), `time` (every step) or `electrical-grid`
        /// (`grid.electro_refinement` of a coupled run: its electrical layers' grid, the
        /// mechanics grid fixed; an integer ratio) or `mechanics-grid` (the mechanics grid up
        /// and `grid.electro_refinement` down by the ratio, the electrical grid fixed; the
        /// coarsest level's refinement divisible by ratio^(levels − 1)).
        #[arg(long = "in", default_value = "space")]
        axis: String,
        /// Number of levels (2 or 3).
        #[arg(long, default_value_t = 3)]
        levels: usize,
        /// Refinement ratio between levels.
        #[arg(long, default_value_t = std::f64::consts::SQRT_2)]
        ratio: f64,
        /// Times (s) of the activated-area outputs, comma separated (default: the
        /// scenario's `output.maps_at_s` and its end).
        #[arg(long, value_delimiter = ',')]
        times: Vec<f64>,
        /// Output folder.
        #[arg(long, default_value = "results-converge")]
        out: PathBuf,
        /// Run every level again, even where its folder holds a complete run of the same
        /// scenario by this version (reused by default).
        #[arg(long)]
        fresh: bool,
    },
    /// Run a scenario over a design of parameter values (lists, grids, Latin hypercubes,
    /// Sobol sequences, Saltelli's scheme for Sobol indices), one run per point in
    /// `<out>/points/p<k>`, and tabulate chosen outputs: `table.csv`, `sweep.json` and, for a
    /// Saltelli design, `sensitivity.csv`. Resumable: finished points are not run again
    /// (docs/sweeps.md).
    Sweep {
        /// The sweep file (TOML; docs/sweeps.md).
        spec: PathBuf,
        /// Override a value of the sweep file, e.g. `--set design.samples=8` or
        /// `--set base.set.0=grid.around=16` (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Output folder.
        #[arg(long, default_value = "results-sweep")]
        out: PathBuf,
        /// Points run at once (default: one per core).
        #[arg(long)]
        workers: Option<usize>,
        /// Threads of each point's run (default: the cores divided among the workers; 1
        /// per rank with --mpi).
        #[arg(long)]
        threads: Option<usize>,
        /// Empty the folder's points and run every point again.
        #[arg(long)]
        fresh: bool,
        /// Run the points that failed (or stopped at a limit) again.
        #[arg(long)]
        retry_failed: bool,
        /// Hand the points out to the ranks of an MPI job (`mpirun -n N gastrosim sweep
        /// FILE --mpi`; a build with `--features gastrosim-cli/mpi`).
        #[arg(long)]
        mpi: bool,
    },
    /// Benchmark the electrical kernels (64² … 1024² nodes per layer) and the HH-1952 cable at
    /// one thread and at all threads: a table, and `bench.json` with the machine's description.
    Bench {
        /// Only 64² and 256², shorter timings (a minute; for CI).
        #[arg(long)]
        quick: bool,
        /// Where to write the JSON report.
        #[arg(long, default_value = "bench.json")]
        out: PathBuf,
    },
    /// Run every quick verification case (mechanics, electrophysiology, coupling) and print
    /// a table; exits with 1 if any check fails.
    Verify {
        /// Run only the cases whose name contains this text (e.g. `coupling`).
        #[arg(long)]
        only: Option<String>,
    },
    /// Write a surface for another tool: a scenario's reference surface on its grid, or the
    /// deformed surface of a run's output frame (`--from DIR`), as STL, VTP or PLY (by the
    /// extension of --out).
    Surface {
        /// Scenario file (TOML), or a built-in name with --scenario (default: the default
        /// scenario).
        file: Option<PathBuf>,
        /// Built-in scenario name.
        #[arg(long, conflicts_with = "file")]
        scenario: Option<String>,
        /// Override a scenario value (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// A run's output folder: write the deformed surface of one of its frames
        /// (`DIR/fields/frame_NNNN.vts`) with its point arrays (VTP).
        #[arg(long, value_name = "DIR", conflicts_with_all = ["file", "scenario", "set"])]
        from: Option<PathBuf>,
        /// The frame number with --from (default: the last).
        #[arg(long, value_name = "N", requires = "from")]
        frame: Option<usize>,
        /// Length unit of the file: mm, cm or m.
        #[arg(long, default_value = "mm")]
        units: String,
        /// The file to write: `.stl` (binary), `.vtp` or `.ply` (binary); or `.png` for
        /// figures of a scenario's reference surface coloured by the angle around
        /// (`<stem>_3d.png`, two views, and `<stem>_map.png`).
        #[arg(long)]
        out: PathBuf,
    },
    /// Print a shell completion script, e.g. `gastrosim completions bash >
    /// ~/.local/share/bash-completion/completions/gastrosim`.
    Completions {
        /// bash, zsh, fish, elvish or powershell.
        shell: clap_complete::Shell,
    },
}

/// What the parametrisation of an imported mesh found, in one line (None for other
/// geometries).
fn mesh_line(scn: &Scenario) -> Result<Option<String>, Failure> {
    if scn.geometry.kind != gastrosim::scenario::GeometryKind::Mesh {
        return Ok(None);
    }
    let m = scn.mesh_surface().map_err(|e| Failure {
        code: 2,
        msg: e.to_string(),
    })?;
    Ok(Some(format!(
        "mesh {}: {}",
        scn.geometry.file.as_deref().unwrap_or_default(),
        m.report().line()
    )))
}

/// `gastrosim surface`: write a reference or deformed surface as STL, VTP or PLY.
fn surface_cmd(
    file: &Option<PathBuf>,
    scenario: &Option<String>,
    set: &[String],
    from: Option<&std::path::Path>,
    frame: Option<usize>,
    units: &str,
    out: &std::path::Path,
) -> Result<(), Failure> {
    use gastrosim::meshfile;
    let bad = |msg: String| Failure { code: 2, msg };
    let per_cm = match units {
        "mm" => 10.0,
        "cm" => 1.0,
        "m" => 0.01,
        u => return Err(bad(format!("--units {u}: allowed are mm, cm, m"))),
    };
    let ext = out
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .unwrap_or_default();
    if !["stl", "vtp", "ply", "png"].contains(&ext.as_str()) {
        return Err(bad(format!(
            "--out {}: the extension must be .stl, .vtp, .ply or .png",
            out.display()
        )));
    }
    if ext == "png" {
        if from.is_some() {
            return Err(bad(
                "--out *.png draws a scenario's reference surface; a run's frames have their figures in the run's folder".into(),
            ));
        }
        let s = load(file, scenario, set)?;
        let surf = s.reference_surface().map_err(|e| bad(e.to_string()))?;
        let g = surf.grid;
        let field = gastrosim::model::Field {
            name: "angle",
            unit: "deg",
            title: "angle around",
            values: (0..g.nodes()).map(|k| surf.s1_deg[k % g.n1]).collect(),
        };
        let dir = out
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(std::path::Path::new("."));
        let stem = out
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("surface");
        let title = format!(
            "{}: the angle around, from the {}",
            s.name, surf.words.angle_origin
        );
        gastrosim::writers::field_figures(
            dir,
            stem,
            &title,
            &surf,
            &surf.x,
            &field,
            Some((0.0, 360.0)),
        )
        .map_err(|e| Failure {
            code: 1,
            msg: e.to_string(),
        })?;
        println!(
            "wrote {}/{stem}_3d.png and {stem}_map.png ({} × {} grid): the reference surface of '{}'",
            dir.display(),
            g.n1,
            g.n2,
            s.name
        );
        return Ok(());
    }
    let (grid, x, arrays, what) = match from {
        Some(dir) => {
            let fields = dir.join("fields");
            let path = match frame {
                Some(n) => fields.join(format!("frame_{n:04}.vts")),
                None => {
                    let mut frames: Vec<PathBuf> = std::fs::read_dir(&fields)
                        .map_err(|e| {
                            bad(format!(
                                "--from {}: no frames ({}: {e})",
                                dir.display(),
                                fields.display()
                            ))
                        })?
                        .filter_map(|e| e.ok().map(|e| e.path()))
                        .filter(|p| {
                            let n = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
                            n.starts_with("frame_") && n.ends_with(".vts")
                        })
                        .collect();
                    // By frame number (frame_10000 after frame_9999).
                    let number = |p: &PathBuf| -> u64 {
                        p.file_stem()
                            .and_then(|n| n.to_str())
                            .and_then(|n| n.strip_prefix("frame_"))
                            .and_then(|n| n.parse().ok())
                            .unwrap_or(0)
                    };
                    frames.sort_by_key(number);
                    frames.pop().ok_or_else(|| {
                        bad(format!(
                            "--from {}: no frame_NNNN.vts in {}",
                            dir.display(),
                            fields.display()
                        ))
                    })?
                }
            };
            if !path.is_file() {
                return Err(bad(format!("--frame: {} does not exist", path.display())));
            }
            let (g, x, arrays) =
                meshfile::read_frame(&path).map_err(|e| bad(format!("{}: {e}", path.display())))?;
            (
                g,
                x,
                arrays,
                format!("the deformed surface of {}", path.display()),
            )
        }
        None => {
            let s = load(file, scenario, set)?;
            let surf = s.reference_surface().map_err(|e| bad(e.to_string()))?;
            let name = s.name.clone();
            (
                surf.grid,
                surf.x,
                Vec::new(),
                format!("the reference surface of '{name}'"),
            )
        }
    };
    let mut buf = Vec::new();
    match ext.as_str() {
        "stl" => meshfile::write_stl(&mut buf, grid, &x, per_cm),
        "vtp" => {
            let refs: Vec<(&str, &[f64])> = arrays
                .iter()
                .map(|(n, v)| (n.as_str(), v.as_slice()))
                .collect();
            meshfile::write_vtp(&mut buf, grid, &x, per_cm, &refs)
        }
        _ => meshfile::write_ply(
            &mut buf,
            &gastrosim::geometry::TriMesh {
                vertices: x.clone(),
                triangles: meshfile::grid_triangles(grid),
                point_data: Vec::new(),
            },
            per_cm,
        ),
    }
    .and_then(|_| std::fs::write(out, &buf))
    .map_err(|e| Failure {
        code: 1,
        msg: format!("cannot write {}: {e}", out.display()),
    })?;
    println!(
        "wrote {} ({} × {} grid, {} triangles, {units}): {what}",
        out.display(),
        grid.n1,
        grid.n2,
        2 * grid.n1 * (grid.n2 - 1)
    );
    Ok(())
}

/// A one-line error with an exit code.
struct Failure {
    code: i32,
    msg: String,
}

fn load(
    file: &Option<PathBuf>,
    scenario: &Option<String>,
    set: &[String],
) -> Result<Scenario, Failure> {
    let bad = |msg: String| Failure { code: 2, msg };
    let read = match (file, scenario) {
        (Some(path), _) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| bad(format!("cannot read scenario file {}: {e}", path.display())))?;
            Scenario::read(&text, Some(&path.display().to_string()), set).map(|mut r| {
                let dir = path.parent().unwrap_or(std::path::Path::new(""));
                let dir = if dir.as_os_str().is_empty() {
                    std::path::Path::new(".")
                } else {
                    dir
                };
                r.scenario.resolve_paths(dir);
                r
            })
        }
        (None, Some(name)) => Scenario::read_builtin(name, set).map(|mut r| {
            r.scenario.resolve_paths(std::path::Path::new("."));
            r
        }),
        (None, None) => Scenario::read_builtin(DEFAULT_SCENARIO, set),
    }
    .map_err(|e| bad(e.to_string()))?;
    warn_deprecations(&read.deprecations);
    Ok(read.scenario)
}

/// One line on stderr per old key name that was read under its new name.
fn warn_deprecations(notes: &[gastrosim::scenario::Deprecation]) {
    for d in notes {
        tracing::warn!("{d}");
    }
}

/// Refuse an output folder whose `scenario.toml` (the resolved scenario every run writes)
/// is the input file itself.
fn refuse_overwriting_input(file: &Option<PathBuf>, out: &std::path::Path) -> Result<(), Failure> {
    let Some(file) = file else { return Ok(()) };
    let target = out.join("scenario.toml");
    let same = match (std::fs::canonicalize(file), std::fs::canonicalize(&target)) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    };
    if same {
        return Err(Failure {
            code: 2,
            msg: format!(
                "--out {}: the run writes the resolved scenario to {}, which is the input file {}; choose another --out (or copy the file elsewhere)",
                out.display(),
                target.display(),
                file.display()
            ),
        });
    }
    Ok(())
}

struct Bar {
    bar: Option<ProgressBar>,
    last_log: std::time::Instant,
}

impl Bar {
    /// A progress bar on a terminal, log lines every 5 s otherwise.
    fn new() -> Self {
        let bar = (std::io::stderr().is_terminal() && verbosity() != Verbosity::Quiet).then(|| {
            let b = ProgressBar::with_draw_target(Some(1000), ProgressDrawTarget::stderr());
            b.set_style(
                ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:30} {msg}")
                    .unwrap_or_else(|_| ProgressStyle::default_bar()),
            );
            b
        });
        Self {
            bar,
            last_log: std::time::Instant::now(),
        }
    }
    fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

impl Observer for Bar {
    fn progress(&mut self, p: &Progress) {
        let mut msg = match (p.t_end_s, p.tolerance) {
            (Some(end), _) => format!("{}: t = {:.3}/{:.3} s", p.phase, p.t_s, end),
            (None, Some(_)) => format!("{}: pseudo-time {:.3} s", p.phase, p.t_s),
            (None, None) => format!("{}: t = {:.3} s", p.phase, p.t_s),
        };
        msg += &format!(
            "  steps {}  {:.0} steps/s  dt {:.2e} s",
            p.steps, p.steps_per_s, p.dt_s
        );
        match (p.residual.filter(|r| r.is_finite()), p.tolerance) {
            (Some(r), Some(tol)) => msg += &format!("  residual {r:.2e} → {tol:.0e}"),
            (Some(r), None) => msg += &format!("  residual {r:.2e}"),
            (None, Some(tol)) => msg += &format!("  residual — → {tol:.0e}"),
            (None, None) => {}
        }
        // The ETA from the measured rate of the phase's own progress (time to its end, or
        // the residual's decade-by-decade fall to the tolerance); none until it moved.
        let eta = p
            .fraction
            .filter(|f| *f > 0.02 && *f < 1.0 && p.wall_s > 0.0)
            .map(|f| p.wall_s * (1.0 / f - 1.0));
        match &self.bar {
            Some(b) => {
                b.set_position((1000.0 * p.fraction.unwrap_or(0.0)).min(1000.0) as u64);
                b.set_message(match eta {
                    Some(e) => format!("{msg}  ETA {}", human_s(e)),
                    None => format!("{msg}  ETA —"),
                });
            }
            None => {
                let every = if verbosity() == Verbosity::Verbose {
                    1.0
                } else {
                    5.0
                };
                if self.last_log.elapsed().as_secs_f64() >= every {
                    self.last_log = std::time::Instant::now();
                    match eta {
                        Some(e) => {
                            tracing::info!("{msg}  wall {:.1} s  ETA {}", p.wall_s, human_s(e))
                        }
                        None => tracing::info!("{msg}  wall {:.1} s", p.wall_s),
                    }
                }
            }
        }
    }
    fn note(&mut self, msg: &str) {
        match &self.bar {
            Some(b) => b.println(msg),
            None => tracing::info!("{msg}"),
        }
    }
    fn warn(&mut self, msg: &str) {
        match &self.bar {
            Some(b) => b.println(format!("warning: {msg}")),
            None => tracing::warn!("{msg}"),
        }
    }
}

/// SIGINT and SIGTERM raise `interrupt` (the run stops at the next step boundary, writes
/// its final frame, checkpoint and summary); a second one ends the process at once with
/// 128 + the signal.
fn install_signal_handlers(interrupt: &gastrosim::simulation::Interrupt) {
    #[cfg(unix)]
    {
        use signal_hook::consts::{SIGINT, SIGTERM};
        use std::sync::atomic::AtomicBool;
        use std::sync::Arc;
        let again = Arc::new(AtomicBool::new(false));
        for sig in [SIGINT, SIGTERM] {
            // Registered first, so that it sees the flag the first signal's handler sets.
            let _ = signal_hook::flag::register_conditional_shutdown(sig, 128 + sig, again.clone());
            let _ = signal_hook::flag::register(sig, again.clone());
            let _ = signal_hook::flag::register_usize(sig, interrupt.flag(), sig as usize);
        }
    }
    #[cfg(not(unix))]
    let _ = interrupt;
}

fn run_cmd(
    file: Option<PathBuf>,
    scenario: Option<String>,
    out: PathBuf,
    set: Vec<String>,
    resume: Option<PathBuf>,
    max_memory_gb: Option<f64>,
) -> Result<(), Failure> {
    if let Some(g) = max_memory_gb {
        if !(g.is_finite() && g > 0.0) {
            return Err(Failure {
                code: 2,
                msg: format!("--max-memory-gb = {g}: must be finite and > 0"),
            });
        }
    }
    let interrupt = gastrosim::simulation::Interrupt::new();
    let opts = gastrosim::run::RunOptions {
        interrupt: Some(interrupt.clone()),
        max_memory_bytes: max_memory_gb.map(|g| g * 1e9),
    };
    let mut obs = Bar::new();
    let res = match &resume {
        Some(dir) => {
            obs.note(&format!("resuming the run in {}", dir.display()));
            install_signal_handlers(&interrupt);
            gastrosim::run::resume(dir, &mut obs, &opts)
        }
        None => {
            let scn = load(&file, &scenario, &set)?;
            refuse_overwriting_input(&file, &out)?;
            obs.note(&format!("scenario '{}': {}", scn.name, scn.description));
            if let Some(line) = mesh_line(&scn)? {
                obs.note(&line);
            }
            install_signal_handlers(&interrupt);
            gastrosim::run::run_with(&scn, &out, &mut obs, &opts)
        }
    };
    obs.finish();
    let signal_code = || interrupt.raised().map_or(1, |s| 128 + s as i32);
    match res {
        Ok(o) => {
            let s = &o.summary;
            println!(
                "status      {}",
                match s.status {
                    Status::Complete => "complete".to_string(),
                    other => other.name().to_uppercase(),
                }
            );
            if let Some(r) = &s.reason {
                println!("reason      {r}");
            }
            println!("results     {}", o.out.display());
            println!(
                "simulated   {:.4} s in {} steps, {:.2} s wall, {:.3e} node-steps/s",
                s.t_end, s.steps, s.wall_s, s.node_steps_per_s
            );
            match (&s.electro, s.equilibrium_residual) {
                (Some(e), _) => {
                    println!(
                        "model       {}, dt {} ms, propagation {} with {} splitting, operator applications per step: {}",
                        e.model,
                        e.dt_ms,
                        e.propagation_scheme.name(),
                        match e.splitting {
                            gastrosim::electro::Splitting::Strang => "Strang",
                            gastrosim::electro::Splitting::Godunov => "Godunov",
                        },
                        per_layer(&e.substeps, |n| n.to_string())
                    );
                    println!(
                        "activated   {} of the surface (φ above {:.2} mV)",
                        per_layer(&e.activated_fraction, |a| format!("{a:.3}")),
                        e.activation_threshold
                    );
                    for w in &e.warnings {
                        println!("warning     {w}");
                    }
                    for (name, p) in &e.probes {
                        let electrical = p
                            .electrical_node
                            .map_or(String::new(), |[i, j]| format!(", electrical [{i}, {j}]"));
                        println!(
                            "probe       {name:<12} node [{}, {}]{electrical} ({}) activated at {}",
                            p.node[0],
                            p.node[1],
                            p.region,
                            per_layer(&p.activation_s, |t| t
                                .map_or("never".to_string(), |t| format!("{t:.4} s")))
                        );
                    }
                }
                (None, Some(r)) => {
                    println!(
                        "pressure    {:.4} kPa   volume {:.1} mL (reference {:.1} mL)",
                        s.pressure_kpa, s.volume_ml, s.reference_volume_ml
                    );
                    println!(
                        "residual    {r:.2e}   wrinkled area fraction {:.3}",
                        s.wrinkled_fraction
                    );
                }
                (None, None) => {}
            }
            if let Some(c) = &s.coupling {
                println!(
                    "inflation   {} steps, residual {:.2e}: {:.1} mL at {:.4} kPa",
                    c.inflation_steps,
                    c.inflation_residual,
                    c.inflated_volume_ml,
                    c.inflated_pressure_kpa
                );
                let per = if c.mech_steps_per_macro_step > 1 {
                    format!(
                        "{} mechanics steps per electrical step",
                        c.mech_steps_per_macro_step
                    )
                } else if c.ep_steps_per_mech_step == 1 {
                    "one electrical step per mechanics step".to_string()
                } else {
                    format!(
                        "{} electrical steps per mechanics step",
                        c.ep_steps_per_mech_step
                    )
                };
                println!(
                    "coupled     mechanics dt {:.3} ms (elastic limit {:.3} ms at the start), {per}, step halvings {}; final {:.1} mL at {:.4} kPa",
                    c.dt_mech_ms, c.mech_limit_ms, c.mech_step_halvings, s.volume_ml, s.pressure_kpa
                );
                println!(
                    "active      max T^a_c {:.3} mN/cm, max T^a_l {:.3} mN/cm",
                    c.max_active_mn_per_cm[0], c.max_active_mn_per_cm[1]
                );
                println!(
                    "energy      W_active {:.4e}, dissipation {:.4e} (kinetic loss {:.4e}), ΔE {:.4e} mN·cm; balance residual {:.2e}",
                    c.budget.active_work, c.budget.dissipation, c.budget.kinetic_loss, c.energy_change, c.energy_balance_residual
                );
                if c.energy_balance_residual > 0.1 {
                    println!(
                        "WARNING     the energy balance does not close (residual {:.2}): this run does not resolve the model at this grid and step; see docs/verification.md, \"Well-posedness of the contracting membrane\"",
                        c.energy_balance_residual
                    );
                }
            }
            println!(
                "{:<10} {:>10} {:>10} {:>10}  unit",
                "field", "min", "mean", "max"
            );
            for (name, st) in &s.fields {
                let unit = s
                    .units
                    .get(&format!("fields.{name}"))
                    .map(String::as_str)
                    .unwrap_or("");
                println!(
                    "{name:<10} {:>10.4} {:>10.4} {:>10.4}  {unit}",
                    st.min, st.mean, st.max
                );
            }
            match s.status {
                Status::Incomplete => Err(Failure {
                    code: 1,
                    msg: "run incomplete (see summary.json)".into(),
                }),
                Status::Interrupted => Err(Failure {
                    code: signal_code(),
                    msg: format!(
                        "{} (summary.json written with status \"interrupted\"; {})",
                        s.reason.as_deref().unwrap_or("run interrupted"),
                        if o.out.join(gastrosim::run::CHECKPOINT_FILE).exists() {
                            format!("continue with `gastrosim run --resume {}`", o.out.display())
                        } else {
                            "no checkpoint (output.checkpoint = false): run it again".to_string()
                        }
                    ),
                }),
                _ => Ok(()),
            }
        }
        Err(e) => {
            let code = match &e {
                RunError::Interrupted(_) => signal_code(),
                _ => e.exit_code(),
            };
            let msg = match &e {
                RunError::Failed {
                    summary_written: true,
                    ..
                } => format!("{e} (summary.json written with status \"failed\")"),
                RunError::Failed { .. } => format!("{e} (summary.json could not be written)"),
                RunError::Incomplete(_) => {
                    format!("{e} (summary.json written with status \"incomplete\")")
                }
                RunError::Interrupted(_) => {
                    format!("{e} (summary.json written with status \"interrupted\")")
                }
                _ => e.to_string(),
            };
            Err(Failure { code, msg })
        }
    }
}

fn converge_cmd(
    scn: &Scenario,
    axis: &str,
    levels: usize,
    ratio: f64,
    times_s: Vec<f64>,
    out: &std::path::Path,
    fresh: bool,
) -> Result<(), Failure> {
    use gastrosim::converge::{run_study, Axis, Plan};
    let bad = |msg: String| Failure { code: 2, msg };
    let axis = match axis {
        "space" => Axis::Space,
        "time" => Axis::Time,
        "electrical-grid" => Axis::ElectricalGrid,
        "mechanics-grid" => Axis::MechanicsGrid,
        other => {
            return Err(bad(format!(
                "--in {other}: must be space, time, electrical-grid or mechanics-grid"
            )))
        }
    };
    if let Some(t) = times_s.iter().find(|t| !(t.is_finite() && **t >= 0.0)) {
        return Err(bad(format!("--times {t}: times must be finite and ≥ 0 s")));
    }
    let plan = Plan {
        axis,
        levels,
        ratio,
        times_s,
        reuse: !fresh,
    };
    std::fs::create_dir_all(out)
        .map_err(|e| bad(format!("--out {}: cannot create it: {e}", out.display())))?;
    let mut bar = Bar::new();
    let study = run_study(scn, &plan, out, &mut bar).map_err(|e| Failure {
        code: match &e {
            gastrosim::converge::ConvergeError::Run { source, .. } => source.exit_code(),
            _ => 2,
        },
        msg: e.to_string(),
    })?;
    bar.finish();
    println!(
        "{} refinement of {} (ratio {:.4}), {} levels:",
        axis.name(),
        study.scenario,
        study.ratio,
        study.levels.len()
    );
    for l in &study.levels {
        println!(
            "  level {}: {:<44} h {:.4e}  {:?}{}  {:.1} s{}",
            l.level.index,
            l.level.overrides.join(" "),
            l.level.h,
            l.status,
            l.reason
                .as_deref()
                .map(|r| format!(" ({r})"))
                .unwrap_or_default(),
            l.wall_s,
            if l.reused { " (reused)" } else { "" }
        );
    }
    let pct = |v: Option<f64>| v.map_or("—".to_string(), |x| format!("{:.2} %", 100.0 * x));
    let num = |v: Option<f64>| v.map_or("—".to_string(), significant);
    println!(
        "{:<40} {:>6}  {:>34}  {:<11} {:>6} {:>10} {:>9}",
        "output (whole surface)", "unit", "coarse → fine", "behaviour", "order", "extrap.", "GCI"
    );
    let headline = |name: &str| {
        !name.contains('.')
            || name.ends_with(".(all)")
            || name.starts_with("activated_area")
            || name.starts_with("activation")
    };
    let (mut within, mut estimated, mut worst): (usize, usize, Option<(f64, &str)>) = (0, 0, None);
    let mut bounded = 0;
    for o in &study.outputs {
        if let Some(g) = o.estimate.and_then(|e| e.gci) {
            estimated += 1;
            if o.estimate
                .is_some_and(|e| e.safety_factor > 1.25 && e.order.is_some())
            {
                bounded += 1;
            }
            if g <= 0.05 {
                within += 1;
            }
            if worst.is_none_or(|(w, _)| g > w) {
                worst = Some((g, &o.name));
            }
        }
        if !headline(&o.name) {
            continue;
        }
        let values: Vec<String> = o.values.iter().map(|v| num(*v)).collect();
        let (behaviour, order, ext, gci) = match &o.estimate {
            Some(e) => (
                format!("{:?}", e.behaviour).to_lowercase(),
                num(e.order),
                num(e.extrapolated),
                pct(e.gci),
            ),
            None => ("—".into(), "—".into(), "—".into(), "—".into()),
        };
        println!(
            "{:<40} {:>6}  {:>34}  {:<11} {:>6} {:>10} {:>9}",
            o.name,
            o.unit,
            values.join(" → "),
            behaviour,
            order,
            ext,
            gci
        );
    }
    println!(
        "GCI ≤ 5 %: {within} of {estimated} outputs with an estimate (all regions: {}){}",
        study.outputs.len(),
        worst.map_or(String::new(), |(g, n)| format!(
            "; largest GCI {:.1} % ({n})",
            100.0 * g
        ))
    );
    if bounded > 0 && study.levels.len() == 3 {
        println!(
            "            {bounded} of them with an observed order more than 10 % from the formal order {} ({}): their GCI uses Fs = 3 and an order of at most {} (Roy 2005); an order far above it means the coarsest level is outside the asymptotic range",
            axis.formal_order(),
            match axis {
                Axis::Space | Axis::ElectricalGrid | Axis::MechanicsGrid => "space",
                Axis::Time => "time, the splitting",
            },
            axis.formal_order()
        );
    }
    println!("results     {}/converge.json, converge.csv", out.display());
    if !study.complete() {
        return Err(Failure {
            code: 1,
            msg: "a refinement level did not complete (see converge.json); its outputs have no estimate".into(),
        });
    }
    Ok(())
}

/// A duration for a person: `42 s`, `3.5 min`, `1.2 h`.
fn human_s(s: f64) -> String {
    if s < 90.0 {
        format!("{s:.0} s")
    } else if s < 5400.0 {
        format!("{:.1} min", s / 60.0)
    } else {
        format!("{:.1} h", s / 3600.0)
    }
}

/// `circular 1.000, longitudinal 0.866`: one entry per layer, in the map's order.
fn per_layer<T>(map: &std::collections::BTreeMap<String, T>, f: impl Fn(&T) -> String) -> String {
    map.iter()
        .map(|(layer, v)| format!("{layer} {}", f(v)))
        .collect::<Vec<_>>()
        .join(", ")
}

/// `x` to 5 significant digits, plainly between 1e-3 and 1e5.
fn significant(x: f64) -> String {
    let a = x.abs();
    if a == 0.0 {
        "0".into()
    } else if (1e-3..1e5).contains(&a) {
        let digits = (4 - a.log10().floor() as i32).max(0) as usize;
        format!("{x:.digits$}")
    } else {
        format!("{x:.4e}")
    }
}

/// The CPU model and core count of this machine (Linux; "unknown" elsewhere).
fn machine() -> serde_json::Value {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|v| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into());
    let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
    serde_json::json!({
        "cpu": cpu,
        "cores": cores,
        "os": std::env::consts::OS,
        "arch": std::env::consts::ARCH,
        "gastrosim_version": env!("CARGO_PKG_VERSION"),
    })
}

fn bench_cmd(quick: bool, out: &std::path::Path) -> Result<(), Failure> {
    let threads = rayon::current_num_threads();
    let fail = |code: i32| move |e: String| Failure { code, msg: e };
    let rows = gastrosim::bench::run(gastrosim::bench::Options { quick }, threads)
        .map_err(|e| e.to_string())
        .map_err(fail(1))?;
    println!(
        "{:<50} {:>11} {:>8} {:>7} {:>10} {:>14} {:>14}  note",
        "case", "grid", "nodes", "threads", "wall (s)", "node-steps/s", "per thread"
    );
    for r in &rows {
        println!(
            "{:<50} {:>11} {:>8} {:>7} {:>10.4} {:>14.3e} {:>14.3e}  {}",
            r.case,
            format!("{}×{}", r.grid[0], r.grid[1]),
            r.nodes,
            r.threads,
            r.wall_s,
            r.node_steps_per_s,
            r.per_thread,
            r.note
        );
    }
    let report = serde_json::json!({ "machine": machine(), "quick": quick, "rows": rows });
    let text = serde_json::to_string_pretty(&report)
        .map_err(|e| e.to_string())
        .map_err(fail(1))?;
    std::fs::write(out, text + "\n")
        .map_err(|e| format!("--out {}: cannot write: {e}", out.display()))
        .map_err(fail(1))?;
    println!("wrote {}", out.display());
    Ok(())
}

fn verify_cmd(only: Option<&str>) -> Result<(), Failure> {
    use gastrosim::verify::{run_cases, CASES};
    if let Some(f) = only {
        if !CASES.iter().any(|c| c.name.contains(f)) {
            let names: Vec<&str> = CASES.iter().map(|c| c.name).collect();
            return Err(Failure {
                code: 2,
                msg: format!("--only {f}: matches no case (cases: {})", names.join(", ")),
            });
        }
    }
    let start = std::time::Instant::now();
    let checks = run_cases(only);
    println!(
        "{:<30} {:<52} {:>13} {:>13} {:>10} {:>10}  pass",
        "case", "quantity", "expected", "obtained", "error", "tolerance"
    );
    for c in &checks {
        println!(
            "{:<30} {:<52} {:>13.6e} {:>13.6e} {:>10.2e} {:>10.2e}{} {}",
            c.case,
            c.quantity,
            c.expected,
            c.obtained,
            c.error,
            c.tolerance,
            if c.relative { "r" } else { " " },
            if c.pass { "yes" } else { "NO" }
        );
    }
    let failed = checks.iter().filter(|c| !c.pass).count();
    println!(
        "{} checks, {} failed, {:.1} s (tolerance r = relative)",
        checks.len(),
        failed,
        start.elapsed().as_secs_f64()
    );
    if failed > 0 {
        return Err(Failure {
            code: 1,
            msg: format!("verification failed: {failed} of {} checks", checks.len()),
        });
    }
    Ok(())
}

fn cell_cmd(
    file: Option<&std::path::Path>,
    model: &str,
    out: &std::path::Path,
    set: &[String],
) -> Result<(), Failure> {
    use gastrosim::scenario::CellScenario;
    let bad = |msg: String| Failure { code: 2, msg };
    let (spec, deprecations) = match file {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| bad(format!("cannot read cell file {}: {e}", path.display())))?;
            CellScenario::read_file(&text, &path.display().to_string(), set)
        }
        None => {
            let kind: gastrosim::scenario::CellKind =
                toml::Value::String(model.into()).try_into().map_err(|_| {
                    bad(format!(
                        "--model {model}: unknown cell model (available: {})",
                        gastrosim::scenario::CellKind::NAMES
                    ))
                })?;
            CellScenario::read(kind, set)
        }
    }
    .map_err(|e| bad(e.to_string()))?;
    warn_deprecations(&deprecations);
    let trace = gastrosim::run::run_cell(&spec, out).map_err(|e| Failure {
        code: e.exit_code(),
        msg: e.to_string(),
    })?;
    println!("results     {}", out.display());
    println!(
        "samples     {} over {} ms (dt {} ms)",
        trace.t.len(),
        spec.t_end_ms,
        spec.dt_ms
    );
    for (name, col) in trace.names.iter().zip(&trace.columns) {
        let (lo, hi) = col
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                (a.min(v), b.max(v))
            });
        let unit = trace.units[trace.names.iter().position(|n| n == name).unwrap_or(0)].clone();
        println!("{name:<10} min {lo:>12.5}  max {hi:>12.5}  {unit}");
    }
    Ok(())
}

fn main() {
    // A closed pipe (`gastrosim cell | head -1`) ends the process quietly, as for other
    // Unix tools, instead of a panic in `println!`. Rust ignores SIGPIPE by default.
    #[cfg(unix)]
    // SAFETY: restoring the default disposition of SIGPIPE before any thread exists.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::parse();
    let level = match (cli.quiet, cli.verbose) {
        (true, _) => Verbosity::Quiet,
        (_, true) => Verbosity::Verbose,
        _ => Verbosity::Normal,
    };
    let _ = VERBOSITY.set(level);
    let filter = match level {
        Verbosity::Quiet => "warn",
        Verbosity::Normal => "info",
        Verbosity::Verbose => "debug",
    };
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_target(false)
        .with_ansi(std::io::stderr().is_terminal())
        .with_env_filter(
            // RUST_LOG, when set, decides (e.g. RUST_LOG=gastrosim=debug).
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| filter.into()),
        )
        .init();
    // Everything runs on a worker of one thread pool, so that a parallel loop that finds too
    // little work for a second thread runs in place instead of being handed from the main
    // thread to the pool and back (measured on the HH-1952 cable: about 15 % of the run in
    // thread hand-offs and `sched_yield` before). RAYON_NUM_THREADS sets the size.
    let pool = match rayon::ThreadPoolBuilder::new().build() {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: cannot start the worker threads: {e}");
            std::process::exit(1);
        }
    };
    let result = pool.install(|| dispatch(cli.cmd));
    if let Err(f) = result {
        // An empty message: said elsewhere (by rank 0 of an MPI sweep).
        if !f.msg.is_empty() {
            eprintln!("error: {}", f.msg);
        }
        std::process::exit(f.code);
    }
}

/// Run one command.
fn dispatch(cmd: Option<Cmd>) -> Result<(), Failure> {
    match cmd.unwrap_or(Cmd::Run {
        file: None,
        scenario: None,
        out: PathBuf::from("results"),
        set: vec![],
        resume: None,
        max_memory_gb: None,
    }) {
        Cmd::Run {
            file,
            scenario,
            out,
            set,
            resume,
            max_memory_gb,
        } => run_cmd(file, scenario, out, set, resume, max_memory_gb),
        Cmd::Check {
            file,
            scenario,
            set,
        } => load(&file, &scenario, &set).and_then(|s| {
            let c = gastrosim::run::check(&s).map_err(|e| Failure {
                code: e.exit_code(),
                msg: e.to_string(),
            })?;
            print!("{}", c.scenario.to_toml());
            if let Some(line) = mesh_line(&c.scenario)? {
                println!("# {line}");
            }
            let g = c.surface.grid;
            let mut line = format!(
                "# ok: {} × {} grid, reference volume {:.4} mL, regions {}",
                g.n1,
                g.n2,
                c.volume,
                c.surface.region_names.len()
            );
            if let Some((limit, dt)) = c.mechanics {
                line += &format!(
                    ", stability limit {:.3e} s, dt {:.3e} s",
                    limit / 1000.0,
                    dt / 1000.0
                );
            }
            if let Some((dt, layers)) = &c.electro {
                let names: Vec<&str> = layers.iter().map(|l| l.name()).collect();
                line += &format!(", layers {} (reaction step {dt} ms)", names.join(", "));
                if let Some(f) = c.electrical_grid {
                    line += &format!(
                        " on an electrical grid of {} × {} (refined by {})",
                        f.n1,
                        f.n2,
                        c.scenario.grid.electro_refinement.unwrap_or(1)
                    );
                }
                if let Some(p) = c.preconditioner {
                    line += &format!(", implicit solves preconditioned by {}", p.name());
                }
            }
            line += &format!(", memory ≈ {:.2} GB", c.memory.total() / 1e9);
            println!("{line}");
            if !c.resolution.is_empty() {
                let coupled =
                    c.scenario.time.mode == gastrosim::scenario::TimeMode::Electromechanical;
                println!(
                    "# resolution, on the reference surface{}:",
                    if coupled {
                        " (the run measures it again once inflated)"
                    } else {
                        ""
                    }
                );
                for a in &c.resolution {
                    let w = if a.is_warning() { "warning: " } else { "" };
                    println!("#   {w}{}", a.line());
                }
            }
            Ok(())
        }),
        Cmd::Cell {
            file,
            model,
            out,
            set,
        } => cell_cmd(file.as_deref(), &model, &out, &set),
        Cmd::Completions { shell } => {
            use clap::CommandFactory;
            clap_complete::generate(
                shell,
                &mut Cli::command(),
                "gastrosim",
                &mut std::io::stdout(),
            );
            Ok(())
        }
        Cmd::Converge {
            file,
            scenario,
            set,
            axis,
            levels,
            ratio,
            times,
            out,
            fresh,
        } => load(&file, &scenario, &set)
            .and_then(|s| converge_cmd(&s, &axis, levels, ratio, times, &out, fresh)),
        Cmd::Verify { only } => verify_cmd(only.as_deref()),
        Cmd::Surface {
            file,
            scenario,
            set,
            from,
            frame,
            units,
            out,
        } => surface_cmd(&file, &scenario, &set, from.as_deref(), frame, &units, &out),
        Cmd::Bench { quick, out } => bench_cmd(quick, &out),
        Cmd::Sweep {
            spec,
            set,
            out,
            workers,
            threads,
            fresh,
            retry_failed,
            mpi,
        } => sweep::sweep_cmd(sweep::Options {
            spec: &spec,
            out: &out,
            set: &set,
            workers,
            threads,
            fresh,
            retry_failed,
            mpi,
        }),
        Cmd::Keys {
            prefix,
            markdown,
            json,
        } => keys_cmd(prefix.as_deref().unwrap_or(""), markdown, json),
        Cmd::Scenarios => {
            for (name, desc, _) in BUILTINS {
                println!("{name:<14} {desc}");
            }
            Ok(())
        }
    }
}

/// `gastrosim keys`: the key registry, as a list, Markdown tables or JSON.
fn keys_cmd(prefix: &str, markdown: bool, json: bool) -> Result<(), Failure> {
    use gastrosim::scenario::keys;
    let all = keys::describe();
    let chosen: Vec<&keys::Described> = all.iter().filter(|d| d.key.starts_with(prefix)).collect();
    if chosen.is_empty() {
        return Err(Failure {
            code: 2,
            msg: format!(
                "keys {prefix}: no key starts with it; the tables are {}",
                keys::tables()
                    .iter()
                    .map(|t| if t.is_empty() {
                        "(top level)".to_string()
                    } else {
                        t.clone()
                    })
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        });
    }
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&chosen).unwrap_or_default()
        );
    } else if markdown {
        for t in keys::tables() {
            if chosen.iter().any(|d| d.table == t) {
                let title = if t.is_empty() {
                    "(top level)".into()
                } else {
                    format!("[{t}]")
                };
                println!("<!-- keys {title} -->\n{}", keys::markdown(&t));
            }
        }
    } else {
        for d in chosen {
            println!("{}  ({})", d.key, d.unit);
            println!("    default  {}", d.default_text());
            if !d.allowed.is_empty() {
                println!("    allowed  {}", d.allowed);
            }
            println!("    {}", d.meaning);
        }
    }
    Ok(())
}
