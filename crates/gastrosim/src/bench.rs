//! Benchmarks of the electrical kernels and of end-to-end cases (`gastrosim bench`): each
//! kernel on the built-in stomach from 64² to 1024² nodes per layer, at one thread and at the
//! pool's thread count, and the HH-1952 cable to a measured conduction velocity. The library
//! measures and returns rows; the CLI prints them and writes `bench.json`.
//!
//! Every timing is the best of `repeats` runs of a fixed number of steps after one warm-up
//! step, so that a concurrent job inflates no row; node-steps/s counts the nodes of every
//! layer that the kernel advances.

use crate::electro::{Cell, Tissue};
use crate::scenario::Scenario;
use serde::Serialize;
use std::time::Instant;

/// One measured row.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// What was timed.
    pub case: String,
    /// Grid `around × along` (nodes per layer).
    pub grid: [usize; 2],
    /// Nodes advanced per step (all layers).
    pub nodes: usize,
    /// Worker threads.
    pub threads: usize,
    /// Steps per timing.
    pub steps: usize,
    /// Best wall time of the steps (s).
    pub wall_s: f64,
    /// Node-steps per second.
    pub node_steps_per_s: f64,
    /// Node-steps per second per thread.
    pub per_thread: f64,
    /// Case-specific facts (iterations per solve, CV, …).
    pub note: String,
}

/// Which sizes and how long.
#[derive(Debug, Clone, Copy)]
pub struct Options {
    /// Only 64² and 256², and shorter timings (for CI).
    pub quick: bool,
}

/// Why a benchmark could not run.
#[derive(Debug, thiserror::Error)]
#[error("bench: {0}")]
pub struct BenchError(String);

fn err(e: impl std::fmt::Display) -> BenchError {
    BenchError(e.to_string())
}

/// The `waves` scenario (the §5.2 electrical model on the frozen stomach) at `n × n`.
fn waves_tissue(n: usize) -> Result<(Tissue<Cell>, [usize; 2]), BenchError> {
    let set = [format!("grid.around={n}"), format!("grid.along={n}")];
    let scn = Scenario::builtin("waves", &set)
        .and_then(|s| s.resolved())
        .map_err(err)?;
    let surf = scn.reference_surface().map_err(err)?;
    let tissue = scn.tissue(&surf, &surf.x).map_err(err)?;
    Ok((tissue, [n, n]))
}

/// Best wall time of `repeats` runs of `steps` calls of `f` (after one warm-up call).
fn time_best(
    repeats: usize,
    steps: usize,
    mut f: impl FnMut() -> Result<(), BenchError>,
) -> Result<f64, BenchError> {
    f()?;
    let mut best = f64::INFINITY;
    for _ in 0..repeats {
        let t = Instant::now();
        for _ in 0..steps {
            f()?;
        }
        best = best.min(t.elapsed().as_secs_f64());
    }
    Ok(best)
}

fn row(
    case: &str,
    grid: [usize; 2],
    nodes: usize,
    threads: usize,
    steps: usize,
    wall: f64,
    note: String,
) -> Row {
    let rate = (nodes * steps) as f64 / wall;
    Row {
        case: case.into(),
        grid,
        nodes,
        threads,
        steps,
        wall_s: wall,
        node_steps_per_s: rate,
        per_thread: rate / threads as f64,
        note,
    }
}

/// The kernels on one size at the current pool's thread count.
fn kernels_at(n: usize, quick: bool) -> Result<Vec<Row>, BenchError> {
    let threads = rayon::current_num_threads();
    let (mut tissue, grid) = waves_tissue(n)?;
    let per_layer = grid[0] * grid[1];
    let layers = tissue.layers().len();
    let work = if quick { 2e6 } else { 1e7 };
    let steps = ((work / (per_layer * layers) as f64) as usize).clamp(2, 2000);
    let repeats = if quick { 2 } else { 3 };
    let dt = tissue.dt();
    let mut rows = vec![];
    // Reaction (smooth muscle, both layers, lookup tables at dt/2 as in a Strang step).
    let wall = time_best(repeats, steps, || {
        for l in tissue.layers_mut() {
            l.reaction(0.5 * dt);
        }
        Ok(())
    })?;
    rows.push(row(
        "reaction, smooth muscle (2 layers)",
        grid,
        per_layer * layers,
        threads,
        steps,
        wall,
        String::new(),
    ));
    // The implicit propagation step of each layer, on a wave-like φ.
    for l in tissue.layers_mut() {
        let kind = l.kind();
        let phi: Vec<f64> = (0..per_layer)
            .map(|k| {
                let j = (k / grid[0]) as f64 / grid[1] as f64;
                -60.0 + 50.0 / (1.0 + ((j - 0.5) * 40.0).exp())
            })
            .collect();
        let wall = time_best(repeats, steps, || {
            l.set_phi(&phi);
            l.propagate_implicit(dt).map_err(err)
        })?;
        let it = l.implicit().map(|s| s.mean_applications()).unwrap_or(0.0);
        rows.push(row(
            &format!("implicit propagation, {kind} layer"),
            grid,
            per_layer,
            threads,
            steps,
            wall,
            format!("{it:.1} operator applications per solve"),
        ));
    }
    // The whole electrical step (stimuli, reaction, propagation, activation times).
    let wall = time_best(repeats, steps, || tissue.step().map_err(err))?;
    rows.push(row(
        "tissue step (2 layers, Crank–Nicolson + Strang)",
        grid,
        per_layer * layers,
        threads,
        steps,
        wall,
        String::new(),
    ));
    Ok(rows)
}

/// The HH-1952 cable scenario for 20 ms at its settings: wall time and CV.
fn cable(threads: usize) -> Result<Row, BenchError> {
    let scn = Scenario::builtin("cable-hh1952", &[])
        .and_then(|s| s.resolved())
        .map_err(err)?;
    let surf = scn.reference_surface().map_err(err)?;
    let probes = scn.probe_sites(&surf).map_err(err)?;
    let mut best = f64::INFINITY;
    let mut cv = f64::NAN;
    let mut steps = 0;
    for _ in 0..3 {
        let mut tissue = scn.tissue(&surf, &surf.x).map_err(err)?;
        let t = Instant::now();
        steps = 0;
        while tissue.time() < 20.0 - 1e-9 {
            tissue.step().map_err(err)?;
            steps += 1;
        }
        best = best.min(t.elapsed().as_secs_f64());
        let act = |name: &str| {
            probes
                .iter()
                .find(|p| p.0 == name)
                .map(|p| tissue.layers()[0].activation_times()[p.1.electrical])
                .unwrap_or(f64::NAN)
        };
        cv = 20.0 / (act("z4cm") - act("z2cm"));
    }
    let g = surf.grid;
    Ok(row(
        "HH-1952 cable, 20 ms (the scenario's settings)",
        [g.n1, g.n2],
        g.nodes(),
        threads,
        steps,
        best,
        format!(
            "CV {cv:.4} m/s ({:+.3} % from 18.734)",
            100.0 * (cv / 18.734 - 1.0)
        ),
    ))
}

/// Run every benchmark at one thread and at `threads` (if more than one).
pub fn run(opts: Options, threads: usize) -> Result<Vec<Row>, BenchError> {
    let sizes: &[usize] = if opts.quick {
        &[64, 256]
    } else {
        &[64, 128, 256, 512, 1024]
    };
    let mut counts = vec![1];
    if threads > 1 {
        counts.push(threads);
    }
    let mut rows = vec![];
    for &t in &counts {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .map_err(err)?;
        pool.install(|| -> Result<(), BenchError> {
            rows.push(cable(t)?);
            for &n in sizes {
                rows.extend(kernels_at(n, opts.quick)?);
            }
            Ok(())
        })?;
    }
    Ok(rows)
}
