//! The memory a run will need, estimated before anything is allocated, and the guard that
//! refuses a scenario needing more than the limit (exit 2, with the estimate).
//!
//! The per-node costs are measured (`docs/reliability.md`, "Memory guard"): the peak
//! resident set of runs at several grids, per node, rounded up. The outputs that grow with
//! the run (probe samples, the animation's frames, the per-region tables) are counted from
//! the scenario's schedules; each is held once by its writer and once more in a checkpoint
//! while it is encoded.

use super::RunError;
use crate::scenario::{Scenario, TimeMode};
use crate::units;

/// Measured: resident bytes per node of the membrane (relaxation or explicit dynamics).
pub const MECHANICS_BYTES_PER_NODE: f64 = 1000.0;
/// Measured: the implicit viscosity's extra bytes per node (coupled runs).
pub const VISCOUS_BYTES_PER_NODE: f64 = 500.0;
/// Measured: bytes per node and electrical layer (state, operator, implicit solver with its
/// multigrid hierarchy, FFT buffers, output fields).
pub const LAYER_BYTES_PER_NODE: f64 = 650.0;
/// The process itself (code, font, thread stacks, allocator).
pub const BASE_BYTES: f64 = 64e6;

/// What a scenario will need.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MemoryEstimate {
    /// Nodes of the grid.
    pub nodes: usize,
    /// Nodes of the electrical layers' grid (the grid's, or its refinement's).
    pub electrical_nodes: usize,
    /// Electrical layers.
    pub layers: usize,
    /// The models (bytes).
    pub models: f64,
    /// The outputs that grow with the run (bytes).
    pub outputs: f64,
}

impl MemoryEstimate {
    /// Everything (bytes).
    pub fn total(&self) -> f64 {
        BASE_BYTES + self.models + self.outputs
    }
}

/// Estimate the memory of a run of `scn` (resolved here; nothing is allocated).
pub fn estimate_memory(scn: &Scenario) -> Result<MemoryEstimate, RunError> {
    let g = scn.resolved_grid()?;
    let nodes = g.nodes();
    let n = nodes as f64;
    let layers = match (&scn.electro, scn.time.mode) {
        (Some(e), TimeMode::Frozen | TimeMode::Electromechanical) => e.layers.len(),
        _ => 0,
    };
    // The electrical layers may run on a refined grid of their own.
    let r = scn.grid.electro_refinement.unwrap_or(1).max(1);
    let ne = if r > 1 && scn.time.mode == TimeMode::Electromechanical {
        crate::transfer::GridTransfer::refine(g, r).nodes() as f64
    } else {
        n
    };
    let mut models = layers as f64 * LAYER_BYTES_PER_NODE * ne;
    if scn.time.mode != TimeMode::Frozen {
        models += MECHANICS_BYTES_PER_NODE * n;
    }
    if matches!(
        scn.time.mode,
        TimeMode::Electromechanical | TimeMode::Dynamic
    ) {
        models += VISCOUS_BYTES_PER_NODE * n;
    }
    let t_ms = scn.time.t_end_s * units::SECOND;
    let o = &scn.output;
    // Writers hold their samples, and a checkpoint copies them while it is encoded.
    let held = if o.checkpoint { 2.0 } else { 1.0 };
    let probes = scn.probes.len() as f64;
    let probe_rows = (t_ms / o.probe_every_ms).ceil() + 2.0;
    let mut outputs = held * probe_rows * probes * 16.0 * 8.0;
    if scn.time.mode == TimeMode::Electromechanical {
        let every_ms = o.every_s.map_or(t_ms, |s| s * units::SECOND);
        let rows = (t_ms / every_ms).ceil() + 2.0;
        // regions_time.csv: about 30 regions × 25 fields × 80 bytes a row.
        outputs += held * rows * 30.0 * 25.0 * 80.0;
        if o.figures {
            let frames = (scn.time.t_end_s / o.animation_every_s).ceil() + 2.0;
            outputs += held * frames * 3.0 * n * 8.0;
        }
    }
    Ok(MemoryEstimate {
        nodes,
        electrical_nodes: ne as usize,
        layers,
        models,
        outputs,
    })
}

/// The machine's memory (bytes), where `/proc/meminfo` tells.
pub fn machine_memory() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024.0)
}

/// The default limit: 80 % of the machine's memory (16 GiB where it cannot be read).
pub fn default_limit() -> f64 {
    0.8 * machine_memory().unwrap_or(16.0 * (1u64 << 30) as f64)
}

/// Refuse `scn` when its estimate exceeds `limit` bytes; otherwise the estimate.
pub fn check_memory(scn: &Scenario, limit: f64) -> Result<MemoryEstimate, RunError> {
    let e = estimate_memory(scn)?;
    if e.total() > limit {
        let gb = |b: f64| b / 1e9;
        return Err(RunError::Scenario(crate::scenario::invalid(
            "grid",
            if e.electrical_nodes == e.nodes || e.layers == 0 {
                format!("{} nodes × {} layers", e.nodes, e.layers)
            } else {
                format!(
                    "{} nodes, {} electrical nodes × {} layers",
                    e.nodes, e.electrical_nodes, e.layers
                )
            },
            format!(
                "needs about {:.1} GB ({:.1} GB for the models, {:.1} GB for the outputs held during the run), more than the limit of {:.1} GB (--max-memory-gb); use a coarser grid (grid.around, grid.along, grid.spacing_cm, grid.electro_refinement), fewer samples (output.probe_every_ms, output.animation_every_s, output.figures) or a higher --max-memory-gb",
                gb(e.total()),
                gb(e.models),
                gb(e.outputs),
                gb(limit)
            ),
        )));
    }
    Ok(e)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn huge_grids_and_long_samplings_are_refused_before_allocation() {
        let big = Scenario::builtin(
            "electromechanical",
            &["grid.around=8192".into(), "grid.along=8192".into()],
        )
        .unwrap();
        let e = check_memory(&big, 20e9).unwrap_err().to_string();
        assert!(
            e.contains("needs about") && e.contains("--max-memory-gb"),
            "{e}"
        );
        // The default run fits in a few hundred MB.
        let d = check_memory(&Scenario::builtin("electromechanical", &[]).unwrap(), 20e9).unwrap();
        assert!(d.total() < 1e9, "{d:?}");
        // A probe sampled every µs for ten days does not.
        let long = Scenario::builtin(
            "waves",
            &[
                "time.t_end_s=1e6".into(),
                "output.probe_every_ms=1e-6".into(),
            ],
        )
        .unwrap();
        assert!(check_memory(&long, 20e9).is_err());
        assert!(machine_memory().is_none_or(|m| m > 1e8));
    }
}
