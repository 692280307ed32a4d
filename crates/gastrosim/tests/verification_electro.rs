//! Verification of the propagation operators and the splitting with reference models
//! (docs/verification.md, electrophysiology).

use gastrosim::electro::diffusion::{Conductivity, FibreDirection, SurfaceDiffusion};
use gastrosim::electro::nagumo::{Nagumo, NagumoParams};
use gastrosim::electro::tissue::{Layer, Propagation, Tissue};
use gastrosim::geometry::{build, thirds, Cylinder, Sides};
use gastrosim::grid::Grid;

/// Axial position where the ring-mean of φ crosses `level` (linear interpolation).
fn front(phi: &[f64], grid: Grid, z: &[f64], level: f64) -> f64 {
    let mean = |j: usize| (0..grid.n1).map(|i| phi[grid.idx(i, j)]).sum::<f64>() / grid.n1 as f64;
    for j in 0..grid.n2 - 1 {
        let (a, b) = (mean(j), mean(j + 1));
        if a >= level && b < level {
            return z[j] + (a - level) / (a - b) * (z[j + 1] - z[j]);
        }
    }
    f64::NAN
}

fn nagumo_speed(dz: f64, dt: f64) -> f64 {
    let len = 40.0;
    let n2 = (len / dz).round() as usize + 1;
    let grid = Grid::new(8, n2);
    // A thin tube: the front is axial, so its speed is exact for any radius.
    let surf = build(
        &Cylinder {
            radius: 0.3,
            length: len,
        },
        grid,
        &thirds(),
        Sides::None,
    )
    .unwrap();
    let sigma = Conductivity {
        fibre: FibreDirection::Along,
        along: 1.0,
        across: 1.0,
    };
    let op = SurfaceDiffusion::new(grid, &surf.x, sigma);
    let mut layer = Layer::new(
        "test",
        grid,
        Nagumo {
            p: NagumoParams { k: 1.0, a: 0.1 },
        },
        Propagation::Local(op),
    );
    let z: Vec<f64> = (0..n2).map(|j| surf.x[grid.idx(0, j)][2]).collect();
    for k in 0..grid.nodes() {
        layer.phi[k] = if surf.x[k][2] < 5.0 { 1.0 } else { 0.0 };
    }
    let mut tissue = Tissue::new(vec![layer], vec![], dt, 0.9, 0.5);
    let (t1, t2) = (20.0, 40.0);
    let mut z1 = f64::NAN;
    while tissue.t < t2 - 1e-9 {
        tissue.step().unwrap();
        if (tissue.t - t1).abs() < 0.5 * dt {
            z1 = front(&tissue.layers[0].phi, grid, &z, 0.5);
        }
    }
    let z2 = front(&tissue.layers[0].phi, grid, &z, 0.5);
    (z2 - z1) / (t2 - t1)
}

#[test]
fn nagumo_front_speed_converges_to_the_exact_value() {
    let exact = (2.0f64).sqrt() * (0.5 - 0.1);
    let mut errs = vec![];
    for (dz, dt) in [(0.4, 0.04), (0.2, 0.01), (0.1, 0.0025)] {
        let c = nagumo_speed(dz, dt);
        let e = (c - exact).abs() / exact;
        println!("dz = {dz}, dt = {dt}: c = {c:.6} (exact {exact:.6}), relative error {e:.3e}");
        errs.push(e);
    }
    assert!(
        errs.windows(2).all(|w| w[1] < w[0]),
        "error must shrink: {errs:?}"
    );
    assert!(errs[2] < 0.01, "finest error {}", errs[2]);
}
