//! `gastrosim sweep SPEC.toml`: the points on local workers or (with `--mpi`, in a build
//! with the `mpi` feature) on the ranks of an MPI job; the table and the indices at the end.

use super::{install_signal_handlers, verbosity, Failure, Verbosity};
use gastrosim::run::{RunOptions, Status};
use gastrosim::sweep::{run_local, Outcome, Report, Sweep};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::path::Path;

/// The options of `gastrosim sweep`.
pub struct Options<'a> {
    pub spec: &'a Path,
    pub out: &'a Path,
    pub set: &'a [String],
    pub workers: Option<usize>,
    pub threads: Option<usize>,
    pub fresh: bool,
    pub retry_failed: bool,
    pub mpi: bool,
}

fn bad(msg: String) -> Failure {
    Failure { code: 2, msg }
}

/// Points done, on a bar (a terminal) or a line every 10 % (otherwise).
pub(crate) struct Tally {
    bar: Option<ProgressBar>,
    total: usize,
    done: usize,
    failed: usize,
    last_tenth: usize,
}

impl Tally {
    pub(crate) fn new(total: usize) -> Self {
        let bar = (std::io::stderr().is_terminal() && verbosity() != Verbosity::Quiet).then(|| {
            let b = ProgressBar::with_draw_target(Some(total as u64), ProgressDrawTarget::stderr());
            b.set_style(
                ProgressStyle::with_template(
                    "[{elapsed_precise}] {bar:30} {pos}/{len} points, ETA {eta} {msg}",
                )
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
            );
            b
        });
        Self {
            bar,
            total,
            done: 0,
            failed: 0,
            last_tenth: 0,
        }
    }

    /// Point `i` of `sweep` ended with `o`.
    pub(crate) fn point(&mut self, sweep: &Sweep, i: usize, o: &Outcome) {
        self.done += 1;
        if o.status != Status::Complete {
            self.failed += 1;
            let msg = format!(
                "point {i} ({}): {}{}",
                sweep.overrides(i).join(" "),
                o.status.name(),
                o.reason
                    .as_deref()
                    .map(|r| format!(": {r}"))
                    .unwrap_or_default()
            );
            match &self.bar {
                Some(b) => b.println(format!("warning: {msg}")),
                None => tracing::warn!("{msg}"),
            }
        }
        match &self.bar {
            Some(b) => {
                b.set_position(self.done as u64);
                if self.failed > 0 {
                    b.set_message(format!("({} not complete)", self.failed));
                }
            }
            None => {
                let tenth = 10 * self.done / self.total.max(1);
                if tenth > self.last_tenth && verbosity() != Verbosity::Quiet {
                    self.last_tenth = tenth;
                    tracing::info!("{} of {} points run", self.done, self.total);
                }
            }
        }
    }

    pub(crate) fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

/// Run `gastrosim sweep`.
pub fn sweep_cmd(o: Options) -> Result<(), Failure> {
    let cores = rayon::current_num_threads();
    for (key, v) in [("--workers", o.workers), ("--threads", o.threads)] {
        if v == Some(0) || v.is_some_and(|v| v > 4096) {
            return Err(bad(format!(
                "{key} = {}: must be 1 … 4096",
                v.unwrap_or_default()
            )));
        }
    }
    if o.mpi {
        #[cfg(feature = "mpi")]
        return super::mpi_sweep::sweep_on_ranks(&o);
        #[cfg(not(feature = "mpi"))]
        return Err(bad(
            "--mpi: this gastrosim was built without MPI; build it with `cargo build --release --features gastrosim-cli/mpi` (Open MPI's development files installed, docs/sweeps.md)".into(),
        ));
    }
    let sweep = Sweep::read(o.spec, o.set, o.out).map_err(|e| bad(e.to_string()))?;
    let _lock = sweep.prepare(o.fresh).map_err(|e| bad(e.to_string()))?;
    let todo = sweep.todo(o.retry_failed);
    let workers = o.workers.unwrap_or(cores).min(todo.len().max(1));
    let threads = o.threads.unwrap_or((cores / workers).max(1));
    announce(
        &sweep,
        todo.len(),
        &format!("{workers} worker(s) × {threads} thread(s)"),
    );
    let interrupt = gastrosim::simulation::Interrupt::new();
    install_signal_handlers(&interrupt);
    let opts = RunOptions {
        interrupt: Some(interrupt.clone()),
        max_memory_bytes: None,
    };
    let mut tally = Tally::new(todo.len());
    run_local(&sweep, &todo, workers, threads, &opts, &mut |i, out| {
        tally.point(&sweep, i, out)
    });
    tally.finish();
    conclude(&sweep, interrupt.raised())
}

/// The first note of a sweep: its size and what is left.
pub(crate) fn announce(sweep: &Sweep, todo: usize, how: &str) {
    if verbosity() == Verbosity::Quiet {
        return;
    }
    tracing::info!(
        "sweep '{}': {} design, {} points over {}; {} to run ({} finished earlier), on {how}",
        sweep.name,
        sweep.spec.design.kind.name(),
        sweep.len(),
        sweep
            .parameters
            .iter()
            .map(|p| p.key.as_str())
            .collect::<Vec<_>>()
            .join(", "),
        todo,
        sweep.len() - todo
    );
}

/// Write the table and the indices, print them, and give the exit status.
pub(crate) fn conclude(sweep: &Sweep, signal: Option<usize>) -> Result<(), Failure> {
    let report = sweep.finish().map_err(|e| bad(e.to_string()))?;
    print_report(sweep, &report);
    if let Some(sig) = signal {
        return Err(Failure {
            code: 128 + sig as i32,
            msg: format!(
                "sweep interrupted by {}: {} of {} points finished; the same command finishes the rest",
                gastrosim::simulation::signal_name(sig),
                report.points - report.unfinished,
                report.points
            ),
        });
    }
    if report.unfinished > 0 {
        return Err(Failure {
            code: 1,
            msg: format!(
                "sweep incomplete: {} of {} points are not finished; the same command runs them",
                report.unfinished, report.points
            ),
        });
    }
    Ok(())
}

fn print_report(sweep: &Sweep, r: &Report) {
    println!(
        "status      {}",
        if r.status == "complete" {
            r.status.to_string()
        } else {
            r.status.to_uppercase()
        }
    );
    println!(
        "points      {} complete, {} failed or stopped at a limit, {} not finished (of {})",
        r.complete, r.failed, r.unfinished, r.points
    );
    println!("table       {}", sweep.out.join("table.csv").display());
    if r.sensitivity.is_empty() {
        return;
    }
    println!(
        "indices     {} (first order S1 and total ST, 95 % bootstrap intervals)",
        sweep.out.join("sensitivity.csv").display()
    );
    let width = r
        .parameters
        .iter()
        .map(|p| p.key.len())
        .max()
        .unwrap_or(9)
        .max(9);
    for s in &r.sensitivity {
        println!("{}", s.output);
        if let Some(why) = &s.reason {
            println!("  no indices: {why}");
            continue;
        }
        for p in &r.parameters {
            if let Some(i) = s.indices.get(&p.key) {
                println!(
                    "  {:<width$}  S1 {:>6.3} [{:>6.3}, {:>6.3}]   ST {:>6.3} [{:>6.3}, {:>6.3}]",
                    p.key,
                    i.first,
                    i.first_ci[0],
                    i.first_ci[1],
                    i.total,
                    i.total_ci[0],
                    i.total_ci[1]
                );
            }
        }
    }
}
