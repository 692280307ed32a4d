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

/// Conduction velocity (m/s) of the HH-1952 tube between the probes at 2 and 4 cm.
fn hh_cv(dz: f64, dt: f64) -> f64 {
    let along = format!("grid.along={}", (6.0 / dz).round() as usize + 1);
    let dt = format!("electro.dt_ms={dt}");
    let scn = gastrosim::scenario::Scenario::builtin(
        "cable-hh1952",
        &[
            along,
            dt,
            "output.vtk=false".into(),
            "output.maps=false".into(),
        ],
    )
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let out = gastrosim::run::run(&scn, dir.path(), &mut gastrosim::run::Silent).unwrap();
    let e = out.summary.electro.unwrap();
    let t = |p: &str| e.probes[p].activation_s["longitudinal"].expect("activated");
    0.02 / (t("z4cm") - t("z2cm"))
}

#[test]
fn hh1952_cable_conducts_near_the_published_velocity() {
    // Quick check at the scenario's own resolution (dz = 0.02 cm, dt = 0.01 ms); the
    // refinement table is the release-mode test below.
    let cv = hh_cv(0.02, 0.01);
    println!("CV = {cv:.4} m/s (published 18.8)");
    assert!((cv - 18.8).abs() / 18.8 < 0.06, "CV {cv}");
}

/// The table of CV against dz and dt (run by CI with `cargo test --release -- --ignored`).
#[test]
#[ignore = "slow: release-mode verification"]
fn hh1952_cable_velocity_converges_within_one_percent() {
    let mut rows = vec![];
    for (dz, dt) in [
        (0.04, 0.005),
        (0.02, 0.005),
        (0.01, 0.005),
        (0.02, 0.01),
        (0.02, 0.0025),
        (0.02, 0.00125),
    ] {
        let cv = hh_cv(dz, dt);
        println!(
            "dz = {dz} cm, dt = {dt} ms: CV = {cv:.4} m/s, error {:+.3} %",
            100.0 * (cv / 18.8 - 1.0)
        );
        rows.push((dz, dt, cv));
    }
    // Spatially converged at dz = 0.02 (dz halved changes CV by < 0.1 %).
    assert!((rows[1].2 - rows[2].2).abs() / rows[2].2 < 1e-3, "{rows:?}");
    // First order in dt: successive differences halve.
    let (a, b, c) = (rows[3].2, rows[1].2, rows[4].2);
    let ratio = (b - a) / (c - b);
    println!("dt-convergence ratio {ratio:.3} (2 = first order)");
    assert!(ratio > 1.6 && ratio < 2.5, "ratio {ratio}");
    let finest = rows[5].2;
    assert!((finest - 18.8).abs() / 18.8 < 0.01, "finest CV {finest}");
    let richardson = 2.0 * finest - rows[4].2;
    println!(
        "Richardson extrapolation in dt: {richardson:.4} m/s ({:+.3} %)",
        100.0 * (richardson / 18.8 - 1.0)
    );
    assert!((richardson - 18.8).abs() / 18.8 < 0.01);
}
