//! Verification of the propagation operators and the splitting with reference models
//! (docs/verification.md, electrophysiology).

use crate::electro::diffusion::{Conductivity, FibreDirection, SurfaceDiffusion};
use crate::electro::Propagation;
use crate::geometry::{Cylinder, SurfaceMap};
use crate::grid::Grid;
use crate::verify::electro::{hh1952_cv, section_5_2_setting, smooth_muscle_cable_cv};
use crate::verify::fixtures::{relative_max_difference, tube_operator};

fn nagumo_speed(dz: f64, dt: f64) -> f64 {
    // Explicit Euler sub-steps.
    crate::verify::electro::nagumo_speed(dz, dt).unwrap()
}

/// The explicit Euler sub-steps converge to the same front speed as Crank–Nicolson + Strang
/// (whose orders the quick case `electro/nagumo-front` asserts): the gap between the two at
/// dz = 0.1, 0.05 (Euler at dt ∝ dz², its sub-step ∝ dz²) shrinks at least 3× per halving.
#[test]
fn explicit_and_implicit_nagumo_fronts_converge_to_each_other() {
    use crate::electro::PropagationScheme::CrankNicolson;
    use crate::electro::Splitting::Strang;
    let gap = |dz: f64| {
        let e = nagumo_speed(dz, 0.25 * dz * dz);
        let i =
            crate::verify::electro::nagumo_speed_split(dz, 0.025, CrankNicolson, Strang).unwrap();
        println!("dz = {dz}: explicit {e:.7}, implicit {i:.7}");
        (e - i).abs()
    };
    let (g1, g2) = (gap(0.2), gap(0.1));
    println!("gaps {g1:.3e}, {g2:.3e}");
    assert!(g2 < g1 / 3.0, "gaps {g1:e} {g2:e}");
}

/// Conduction velocity (m/s) of the HH-1952 tube between the probes at 2 and 4 cm.
fn hh_cv(dz: f64, dt: f64) -> f64 {
    hh1952_cv(dz, dt).unwrap()
}

#[test]
fn hh1952_cable_conducts_near_the_published_velocity() {
    // Quick check at a coarse resolution (dz = 0.04 cm, dt = 0.01 ms, Crank–Nicolson +
    // Strang as the scenario); the refinement table is the release-mode test below.
    let cv = hh_cv(0.04, 0.01);
    println!("CV = {cv:.4} m/s (converged 18.734, published 18.8)");
    assert!((cv - 18.734).abs() / 18.734 < 0.01, "CV {cv}");
}

/// The table of CV against dz and dt with the scenario's scheme (run by CI with `cargo test
/// --release -- --ignored`): second order in both, and the Richardson value within 0.05 % of
/// NEURON's converged 18.734 m/s.
#[test]
#[ignore = "slow: release-mode verification"]
fn hh1952_cable_velocity_converges_at_second_order_to_neurons_value() {
    let cv = |dz: f64, dt: f64| {
        let v = hh_cv(dz, dt);
        println!(
            "dz = {dz} cm, dt = {dt} ms: CV = {v:.5} m/s ({:+.4} % from 18.734)",
            100.0 * (v / 18.734 - 1.0)
        );
        v
    };
    // In dt at dz = 0.01 cm.
    let (t1, t2, t3) = (cv(0.01, 0.02), cv(0.01, 0.01), cv(0.01, 0.005));
    let order_t = ((t2 - t1) / (t3 - t2)).log2();
    // In dz at dt = 0.0025 ms.
    let (x1, x2, x3) = (cv(0.04, 0.0025), cv(0.02, 0.0025), cv(0.01, 0.0025));
    let order_x = ((x2 - x1) / (x3 - x2)).log2();
    println!("observed orders: dt {order_t:.3}, dz {order_x:.3}");
    assert!((1.8..2.3).contains(&order_t), "order in dt {order_t}");
    assert!((1.7..2.4).contains(&order_x), "order in dz {order_x}");
    // Extrapolate both: CV(0.01, 0.0025) + its dt and dz corrections.
    let dt_corr = (t3 - t2) / 3.0 * (0.0025f64 / 0.005).powi(2);
    let dz_corr = (x3 - x2) / 3.0;
    let extrapolated = x3 + dt_corr + dz_corr;
    println!(
        "extrapolated CV {extrapolated:.4} m/s ({:+.4} % from NEURON's 18.734)",
        100.0 * (extrapolated / 18.734 - 1.0)
    );
    assert!((extrapolated - 18.734).abs() / 18.734 < 5e-4);
}

fn bidomain_layer(grid: Grid, x: &[[f64; 3]], si: [f64; 2], so: [f64; 2]) -> Propagation {
    use crate::electro::nonlocal::{NonlocalOperator, NonlocalParams};
    // Longitudinal layer: fibres along s2; directions 1 = around (across), 2 = along.
    let l0 = SurfaceDiffusion::new(
        grid,
        x,
        Conductivity {
            fibre: FibreDirection::Along,
            along: so[1],
            across: so[0],
        },
    );
    let h1 = crate::vec3::norm(crate::vec3::sub(x[1], x[0]));
    let h2 = crate::vec3::norm(crate::vec3::sub(x[grid.n1], x[0]));
    let p = NonlocalParams {
        n1: grid.n1,
        n2: grid.n2,
        h1,
        h2,
        sigma_i: si,
        sigma_o: so,
    };
    let nonlocal = Box::new(NonlocalOperator::new(&p).unwrap());
    Propagation::Bidomain {
        l0,
        nonlocal,
        psi: vec![0.0; grid.nodes()],
        npsi: vec![0.0; grid.nodes()],
    }
}

#[test]
fn reduced_bidomain_equals_the_full_discrete_bidomain_on_a_cylinder() {
    // I_m = L_i (L_i + L_0)⁻¹ L_0 φ solved directly (conjugate gradients in the area-weighted
    // inner product) against the layer's c ψ + N ψ.
    let grid = Grid::new(16, 13);
    let surf = Cylinder::new(1.0, 3.0).surface(grid).unwrap();
    let (si, so) = ([2e-5, 2e-4], [5e-5, 2e-4]); // unequal anisotropy ratios: μ = (2.5, 1)
    let mut prop = bidomain_layer(grid, &surf.x, si, so);
    let li = SurfaceDiffusion::new(
        grid,
        &surf.x,
        Conductivity {
            fibre: FibreDirection::Along,
            along: si[1],
            across: si[0],
        },
    );
    let l0 = SurfaceDiffusion::new(
        grid,
        &surf.x,
        Conductivity {
            fibre: FibreDirection::Along,
            along: so[1],
            across: so[0],
        },
    );
    let lsum = SurfaceDiffusion::new(
        grid,
        &surf.x,
        Conductivity {
            fibre: FibreDirection::Along,
            along: si[1] + so[1],
            across: si[0] + so[0],
        },
    );
    let n = grid.nodes();
    let phi: Vec<f64> = (0..n)
        .map(|k| ((k * 37 % 101) as f64 / 101.0 - 0.5) + (k as f64 * 0.3).sin())
        .collect();
    let mut psi = vec![0.0; n];
    l0.apply(&phi, &mut psi);
    // Solve −L_sum u = −ψ (SPD on the zero-mean subspace in the area-weighted product).
    let w = lsum.areas().to_vec();
    let dotw = |a: &[f64], b: &[f64]| {
        a.iter()
            .zip(b)
            .zip(&w)
            .map(|((x, y), m)| x * y * m)
            .sum::<f64>()
    };
    let mut u = vec![0.0; n];
    let mut r: Vec<f64> = psi.iter().map(|v| -v).collect();
    let mut p = r.clone();
    let mut ap = vec![0.0; n];
    let mut rr = dotw(&r, &r);
    for _ in 0..2000 {
        lsum.apply(&p, &mut ap);
        for v in ap.iter_mut() {
            *v = -*v;
        }
        let alpha = rr / dotw(&p, &ap);
        for k in 0..n {
            u[k] += alpha * p[k];
            r[k] -= alpha * ap[k];
        }
        let rr2 = dotw(&r, &r);
        if rr2.sqrt() < 1e-15 * dotw(&psi, &psi).sqrt() {
            break;
        }
        for k in 0..n {
            p[k] = r[k] + rr2 / rr * p[k];
        }
        rr = rr2;
    }
    let mut exact = vec![0.0; n];
    li.apply(&u, &mut exact); // u solves L_sum u = ψ
    let mut got = vec![0.0; n];
    prop.apply(&phi, &mut got);
    let err = relative_max_difference(&exact, &got, &exact);
    println!("reduced vs full discrete bidomain: max relative difference {err:.2e}");
    assert!(err < 1e-8, "{err:e}");
    // And the nonlocal part is not negligible here (the test must see it).
    let local = SurfaceDiffusion::new(
        grid,
        &surf.x,
        Conductivity {
            fibre: FibreDirection::Along,
            along: 1e-4,
            across: si[0] * so[0] / (si[0] + so[0]),
        },
    );
    let mut harm = vec![0.0; n];
    local.apply(&phi, &mut harm);
    let diff = relative_max_difference(&exact, &harm, &exact);
    println!("harmonic-mean local operator differs by {diff:.2e}");
    assert!(diff > 1e-3, "the nonlocal part must be visible: {diff:e}");
}

#[test]
fn reduced_bidomain_with_equal_ratios_is_exactly_the_local_operator_on_the_stomach() {
    let scn = crate::scenario::Scenario::builtin(
        "inflation",
        &["grid.around=24".into(), "grid.along=20".into()],
    )
    .unwrap();
    let surf = scn.reference_surface().unwrap();
    let grid = surf.grid;
    let (si, so) = ([3e-5, 2e-4], [4.5e-5, 3e-4]); // μ = 1.5 in both directions
    let mut prop = bidomain_layer(grid, &surf.x, si, so);
    let eff = |a: f64, b: f64| a * b / (a + b);
    let mut local = Propagation::Local(SurfaceDiffusion::new(
        grid,
        &surf.x,
        Conductivity {
            fibre: FibreDirection::Along,
            along: eff(si[1], so[1]),
            across: eff(si[0], so[0]),
        },
    ));
    let n = grid.nodes();
    let phi: Vec<f64> = (0..n).map(|k| (k as f64 * 0.77).cos()).collect();
    let (mut a, mut b) = (vec![0.0; n], vec![0.0; n]);
    prop.apply(&phi, &mut a);
    local.apply(&phi, &mut b);
    let err = relative_max_difference(&a, &b, &b);
    println!("equal ratios: bidomain vs local max relative difference {err:.2e}");
    assert!(err < 1e-12, "{err:e}");
}

/// The time scale of the smooth-muscle cell is an exact rescaling of the tissue equations:
/// the cable with (s, D, dt, impulse a × d) is the unscaled cable with (1, s·D, dt/s,
/// impulse s·a × d/s) with time stretched by s, so CV_s(D) = CV_1(s·D)/s to rounding.
#[test]
fn time_scaled_cable_is_the_unscaled_cable_with_s_times_the_diffusivity() {
    use crate::electro::single_cell::StimulusTrain;
    use crate::electro::smooth_muscle::SmoothMuscleParams;
    use crate::electro::PropagationScheme::Euler;
    let s = 5.0;
    let slow = SmoothMuscleParams {
        time_scale: s,
        ..Default::default()
    };
    let cv_s = smooth_muscle_cable_cv(
        slow,
        75.0,
        0.4,
        0.4,
        StimulusTrain::single(6.0, 25.0, 10.0),
        Euler,
    )
    .unwrap();
    let cv_1 = smooth_muscle_cable_cv(
        SmoothMuscleParams::default(),
        75.0 * s,
        0.4,
        0.4 / s,
        StimulusTrain::single(30.0, 5.0, 2.0),
        Euler,
    )
    .unwrap();
    let rel = (cv_s - cv_1 / s).abs() / cv_s;
    println!(
        "CV_5(75) = {cv_s:.6} cm/s, CV_1(375)/5 = {:.6} cm/s, rel {rel:e}",
        cv_1 / s
    );
    assert!(rel < 1e-9, "{rel:e}");
}

/// Prints the cable speed of the §5.2 tissue setting against the spacing, for
/// docs/verification.md (`cargo test --release -p gastrosim --lib -- --ignored --nocapture
/// section_5_2_spacing_report`).
#[test]
#[ignore]
fn section_5_2_spacing_report() {
    use crate::electro::single_cell::StimulusTrain;
    use crate::electro::smooth_muscle::SmoothMuscleParams;
    use crate::electro::PropagationScheme;
    for (s, d) in [(5.0, 75.0), (5.0, 150.0), (8.0, 120.0)] {
        let stim = StimulusTrain::single(30.0 / s, 5.0 * s, 10.0);
        let p = SmoothMuscleParams {
            time_scale: s,
            ..Default::default()
        };
        for dz in [0.1, 0.2, 0.4, 0.5, 0.6, 0.8] {
            for scheme in [PropagationScheme::Euler, PropagationScheme::Rkl1] {
                let cv = smooth_muscle_cable_cv(p, d, dz, 0.4, stim, scheme);
                println!("s = {s}, D = {d} cm²/s, dz = {dz} cm, {scheme:?}: CV = {cv:?} cm/s");
            }
        }
    }
    // Time refinement of the §5.2 setting at dz = 0.2 and 0.5 cm, every propagation scheme.
    use crate::electro::Splitting;
    let (p, d, stim) = section_5_2_setting().unwrap();
    for dz in [0.2, 0.5] {
        for dt in [0.8, 0.4, 0.2, 0.1, 0.05, 0.0125] {
            for (scheme, sp) in [
                (PropagationScheme::Euler, Splitting::Godunov),
                (PropagationScheme::Rkl1, Splitting::Godunov),
                (PropagationScheme::CrankNicolson, Splitting::Strang),
            ] {
                if dt < 0.05 && scheme != PropagationScheme::CrankNicolson {
                    continue;
                }
                let cv = crate::verify::electro::smooth_muscle_cable_cv_split(
                    p, d, dz, dt, stim, scheme, sp,
                );
                println!(
                    "§5.2 setting, dz = {dz} cm, dt = {dt} ms, {scheme:?} + {sp:?}: CV = {cv:?} cm/s"
                );
            }
        }
    }
}

/// The RKL1 super-step on pure diffusion (Nagumo with k = 0: no reaction) on a cylinder:
/// against a reference of Euler sub-steps at 1/1000 of the explicit limit, one super-step
/// per dt converges at first order in dt (errors 2.92e-2, 1.64e-2, 8.75e-3 for 2, 4, 8
/// super-steps over 40 explicit limits), stays stable at 40× the explicit Euler limit, and
/// conserves Σ A φ to round-off.
#[test]
fn rkl1_super_step_is_first_order_stable_and_conservative_on_pure_diffusion() {
    use crate::electro::{LayerKind, PropagationScheme, Tissue};
    let tube = || tube_operator(0.3, 4.0, 0.1, 1.0).unwrap();
    let (grid, x, _) = tube();
    let phi0: Vec<f64> = x
        .iter()
        .map(|&[xx, _, z]| (-(z - 1.5) * (z - 1.5) / 0.3).exp() + 0.2 * xx)
        .collect();
    let (limit, runner) = diffusion_runner(
        grid,
        LayerKind::Circular,
        || tube().2,
        &phi0,
        Tissue::<crate::electro::nagumo::Nagumo>::DEFAULT_TOLERANCE,
    );
    let t_end = 40.0 * limit;
    let run = |dt: f64, scheme: PropagationScheme, safety: f64| -> Vec<f64> {
        runner(dt, (t_end / dt).round() as usize, scheme, safety)
    };
    let reference = run(t_end / 4.0, PropagationScheme::Euler, 1e-3);
    let area = SurfaceDiffusion::new(
        grid,
        &x,
        Conductivity {
            fibre: FibreDirection::Along,
            along: 1.0,
            across: 1.0,
        },
    )
    .areas()
    .to_vec();
    let charge = |p: &[f64]| p.iter().zip(&area).map(|(a, b)| a * b).sum::<f64>();
    let q0 = charge(&phi0);
    let mut errs = vec![];
    for m in [1usize, 2, 4, 8] {
        let phi = run(t_end / m as f64, PropagationScheme::Rkl1, 0.9);
        let e = phi
            .iter()
            .zip(&reference)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        let dq = (charge(&phi) - q0).abs() / q0.abs();
        println!(
            "RKL1, {m} super-step(s) over 40 Euler limits: max error {e:.3e}, charge {dq:.1e}"
        );
        assert!(
            phi.iter().all(|p| p.is_finite() && p.abs() < 2.0),
            "unstable"
        );
        assert!(dq < 1e-12, "charge not conserved: {dq:e}");
        errs.push(e);
    }
    // One super-step over 40 limits (9 stages) is stable but pre-asymptotic; from two on
    // the error halves with dt.
    for w in errs[1..].windows(2) {
        let order = (w[0] / w[1]).log2();
        assert!((0.7..1.5).contains(&order), "order {order}: {errs:?}");
    }
}

/// Pure diffusion (Nagumo with k = 0) on a cylinder, integrated by the implicit θ-scheme,
/// against a reference of explicit Euler sub-steps at 1/1000 of the explicit limit:
/// Crank–Nicolson converges at second order in dt and backward Euler at first order, both
/// stay stable at 40 and 1000 explicit limits per step (backward Euler within the initial
/// range: the maximum principle), and both conserve Σ A φ to the solver's tolerance.
#[test]
fn implicit_theta_step_orders_stability_and_conservation_on_pure_diffusion() {
    use crate::electro::{LayerKind, PropagationScheme};
    use crate::krylov::Tolerance;
    let tube = || tube_operator(0.3, 4.0, 0.1, 1.0).unwrap();
    let (grid, x, _) = tube();
    let phi0: Vec<f64> = x
        .iter()
        .map(|&[xx, _, z]| (-(z - 1.5) * (z - 1.5) / 0.3).exp() + 0.2 * xx)
        .collect();
    let tol = Tolerance {
        relative: 1e-13,
        max_iterations: 100,
    };
    let (limit, run) = diffusion_runner(grid, LayerKind::Circular, || tube().2, &phi0, tol);
    let t_end = 40.0 * limit;
    let reference = run(t_end / 4.0, 4, PropagationScheme::Euler, 1e-3);
    let area = SurfaceDiffusion::new(
        grid,
        &x,
        Conductivity {
            fibre: FibreDirection::Along,
            along: 1.0,
            across: 1.0,
        },
    )
    .areas()
    .to_vec();
    let charge = |p: &[f64]| p.iter().zip(&area).map(|(a, b)| a * b).sum::<f64>();
    let q0 = charge(&phi0);
    let (lo, hi) = phi0
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    for (scheme, formal) in [
        (PropagationScheme::CrankNicolson, 2.0),
        (PropagationScheme::BackwardEuler, 1.0),
    ] {
        let mut errs = vec![];
        for m in [4usize, 8, 16] {
            let phi = run(t_end / m as f64, m, scheme, 0.9);
            let e = phi
                .iter()
                .zip(&reference)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            let dq = (charge(&phi) - q0).abs() / q0.abs();
            println!(
                "{scheme:?}, {m} steps over 40 explicit limits: max error {e:.3e}, charge {dq:.1e}"
            );
            assert!(dq < 1e-11, "{scheme:?}: charge not conserved: {dq:e}");
            errs.push(e);
        }
        for w in errs.windows(2) {
            let order = (w[0] / w[1]).log2();
            assert!(
                (formal - 0.3..formal + 0.3).contains(&order),
                "{scheme:?}: order {order} (formal {formal}): {errs:?}"
            );
        }
        // One step of 1000 explicit limits.
        let phi = run(1000.0 * limit, 1, scheme, 0.9);
        assert!(
            phi.iter().all(|p| p.is_finite() && p.abs() < 2.0),
            "{scheme:?} unstable"
        );
        if scheme == PropagationScheme::BackwardEuler {
            assert!(
                phi.iter().all(|&p| p >= lo - 1e-9 && p <= hi + 1e-9),
                "backward Euler left the initial range"
            );
        }
    }
}

/// The implicit step of the reduced bidomain (nonlocal term included, BiCGSTAB) on a
/// cylinder with unequal anisotropy ratios: Crank–Nicolson converges at second order in dt
/// against explicit Euler sub-steps at 1/1000 of the explicit limit.
#[test]
fn implicit_bidomain_step_converges_at_second_order() {
    use crate::electro::{LayerKind, PropagationScheme};
    use crate::krylov::Tolerance;
    let grid = Grid::new(16, 41);
    let surf = Cylinder::new(1.0, 4.0).surface(grid).unwrap();
    let (si, so) = ([2e-5, 2e-4], [5e-5, 2e-4]);
    let phi0: Vec<f64> = surf
        .x
        .iter()
        .map(|&[xx, _, z]| {
            (-(z - 1.5) * (z - 1.5) / 0.3).exp() + 0.3 * xx * (-(z - 2.0) * (z - 2.0)).exp()
        })
        .collect();
    let tol = Tolerance {
        relative: 1e-12,
        max_iterations: 200,
    };
    let (limit, run) = diffusion_runner(
        grid,
        LayerKind::Longitudinal,
        || bidomain_layer(grid, &surf.x, si, so),
        &phi0,
        tol,
    );
    let t_end = 40.0 * limit;
    let reference = run(t_end / 4.0, 4, PropagationScheme::Euler, 1e-3);
    let mut errs = vec![];
    for m in [4usize, 8, 16] {
        let phi = run(t_end / m as f64, m, PropagationScheme::CrankNicolson, 0.9);
        errs.push(relative_max_difference(&phi, &reference, &reference));
    }
    let orders: Vec<f64> = errs.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
    println!("bidomain Crank–Nicolson errors {errs:?}, orders {orders:.3?}");
    assert!(orders.iter().all(|o| (1.7..2.3).contains(o)), "{errs:?}");
}

/// The `waves` stomach on an n × n grid with `pre` (and `extra` settings), and a front-like φ
/// on it (the implicit-solver tests and measurements).
fn stomach_tissue(
    n: usize,
    pre: crate::electro::Preconditioner,
    extra: &[&str],
) -> (crate::electro::Tissue<crate::electro::Cell>, Vec<f64>) {
    let mut set = vec![
        format!("grid.around={n}"),
        format!("grid.along={n}"),
        format!("electro.preconditioner={:?}", pre.name()),
    ];
    set.extend(extra.iter().map(|s| s.to_string()));
    let scn = crate::scenario::Scenario::builtin("waves", &set)
        .unwrap()
        .resolved()
        .unwrap();
    let surf = scn.reference_surface().unwrap();
    let tissue = scn.tissue(&surf, &surf.x).unwrap();
    let phi = surf
        .x
        .iter()
        .map(|p| -60.0 + 50.0 / (1.0 + ((p[2] - 8.0) * 2.0).exp()) + 3.0 * (p[0] * 1.3).sin())
        .collect();
    (tissue, phi)
}

/// On the stomach (reference surface, the §5.2 conductivities, one 0.4 ms step of a
/// wave-like φ) the multigrid preconditioner keeps the solves short on every grid: conjugate
/// gradients for the circular layer and BiCGSTAB for the longitudinal one converge to 1e-8 in
/// at most 8 iterations on 64², 128² and 256², and the count does not grow with the grid.
/// The ring-averaged preconditioner is measured beside it (printed, and asserted to converge).
#[test]
fn implicit_solves_on_the_stomach_converge_in_few_iterations() {
    use crate::electro::Preconditioner;
    let mut counts = vec![];
    for n in [64usize, 128, 256] {
        for pre in [Preconditioner::Multigrid, Preconditioner::Ring] {
            let (mut tissue, phi) = stomach_tissue(n, pre, &["electro.implicit_tolerance=1e-8"]);
            for layer in tissue.layers_mut() {
                layer.set_phi(&phi);
                layer.propagate_implicit(0.4).unwrap();
                let s = layer.implicit().unwrap();
                assert_eq!(s.preconditioner(), pre);
                println!(
                    "{n}²: {} layer, {}: {} iterations",
                    layer.kind(),
                    pre.name(),
                    s.max_iterations()
                );
                if pre == Preconditioner::Multigrid {
                    counts.push(s.max_iterations());
                }
                assert!(layer.phi().iter().all(|v| v.is_finite()));
            }
        }
    }
    assert!(counts.iter().all(|&k| k <= 8), "{counts:?}");
    // [64² c, 64² l, 128² c, 128² l, 256² c, 256² l]
    assert!(
        counts[4] <= counts[0] + 1 && counts[5] <= counts[1] + 1,
        "{counts:?}"
    );
}

/// The calibrated cell at the physiological setting (time scale 1, D = 0.1 cm²/s) on a cable,
/// Crank–Nicolson + Strang (`cargo test --release -p gastrosim --lib -- --ignored --nocapture
/// physiological_cable`): the table of docs/verification.md. Asserted: the front fails at 0.2
/// mm, the CV is second order in dz (dt 0.1 ms; 0.05/0.025/0.0125 mm) and in dt (0.05 mm;
/// 0.4/0.2/0.1 ms), 0.05 mm is within 5 % of the extrapolated value and 0.1 mm is not, and the
/// extrapolated CV is the independent method-of-lines value 0.909 cm/s within 0.5 %.
#[test]
#[ignore = "slow: release-mode verification"]
fn physiological_cable_needs_a_twentieth_of_a_millimetre() {
    use crate::electro::PropagationScheme::CrankNicolson;
    use crate::electro::Splitting::Strang;
    use crate::verify::electro::physiological_cable_cv;
    let cv = |dz: f64, dt: f64| {
        let t = std::time::Instant::now();
        let v = physiological_cable_cv(dz, dt, CrankNicolson, Strang);
        println!(
            "physiological cable, dz = {dz} cm, dt = {dt} ms: CV = {v:?} cm/s ({:.1} s)",
            t.elapsed().as_secs_f64()
        );
        v
    };
    assert!(cv(0.02, 0.1).is_err(), "a front at 0.2 mm should fail");
    let x: Vec<f64> = [0.01, 0.0075, 0.005, 0.0025, 0.00125]
        .iter()
        .map(|&dz| cv(dz, 0.1).unwrap())
        .collect();
    let t: Vec<f64> = [0.4, 0.2, 0.05]
        .iter()
        .map(|&dt| cv(0.005, dt).unwrap())
        .collect();
    let (x3, x4, x5) = (x[2], x[3], x[4]);
    let order_x = ((x4 - x3) / (x5 - x4)).log2();
    // dt levels 0.4, 0.2, 0.1 (= x3), 0.05.
    let order_t = ((t[1] - t[0]) / (x3 - t[1])).log2();
    let dz_limit = x5 + (x5 - x4) / 3.0;
    let dt_corr = (t[2] - x3) * 4.0 / 3.0;
    let converged = dz_limit + dt_corr;
    println!("orders: dz {order_x:.3}, dt {order_t:.3}; extrapolated CV {converged:.4} cm/s");
    assert!((1.7..2.6).contains(&order_x), "order in dz {order_x}");
    assert!((1.7..2.4).contains(&order_t), "order in dt {order_t}");
    assert!((converged - 0.909).abs() / 0.909 < 5e-3, "{converged}");
    assert!((x3 - converged).abs() / converged < 0.05, "0.05 mm: {x3}");
    assert!(
        (x[0] - converged).abs() / converged > 0.05,
        "0.1 mm: {}",
        x[0]
    );
}

/// Pure diffusion (Nagumo with k = 0) of `phi0` under the operator `prop()`: the explicit
/// limit of the layer, and a runner of `steps` steps of `dt` with `scheme` (explicit schemes
/// at `safety` × the limit, implicit ones solved to `tol`) returning the final φ.
fn diffusion_runner<'a>(
    grid: Grid,
    kind: crate::electro::LayerKind,
    prop: impl Fn() -> Propagation + 'a,
    phi0: &'a [f64],
    tol: crate::krylov::Tolerance,
) -> (
    f64,
    impl Fn(f64, usize, crate::electro::PropagationScheme, f64) -> Vec<f64> + 'a,
) {
    use crate::electro::nagumo::{Nagumo, NagumoParams};
    use crate::electro::{Layer, Tissue};
    let layer = move || {
        let mut l = Layer::new(
            kind,
            grid,
            Nagumo {
                p: NagumoParams { k: 0.0, a: 0.1 },
            },
            prop(),
        );
        l.set_phi(phi0);
        l
    };
    let limit = layer().propagation_dt_limit();
    let run =
        move |dt: f64, steps: usize, scheme: crate::electro::PropagationScheme, safety: f64| {
            let mut t = Tissue::new(vec![layer()], vec![], dt, safety, 0.5)
                .with_scheme_and_tolerance(scheme, tol);
            for _ in 0..steps {
                t.step().unwrap();
            }
            t.layers()[0].phi().to_vec()
        };
    (limit, run)
}

/// Wall time of the implicit step per preconditioner on the stomach (a measurement, printed:
/// `cargo test --release -p gastrosim --lib -- --ignored --nocapture implicit_step_wall_time`).
#[test]
#[ignore = "a measurement"]
fn implicit_step_wall_time() {
    use crate::electro::Preconditioner;
    for n in [128usize, 256] {
        for pre in [Preconditioner::Multigrid, Preconditioner::Ring] {
            let (mut tissue, phi) = stomach_tissue(n, pre, &[]);
            for layer in tissue.layers_mut() {
                layer.set_phi(&phi);
                layer.propagate_implicit(0.4).unwrap();
                let t = std::time::Instant::now();
                let reps = 20;
                for _ in 0..reps {
                    layer.set_phi(&phi);
                    layer.propagate_implicit(0.4).unwrap();
                }
                let s = layer.implicit().unwrap();
                println!(
                    "{n}²: {} layer, {}: {:.2} ms per step, {:.1} applications per solve",
                    layer.kind(),
                    pre.name(),
                    1e3 * t.elapsed().as_secs_f64() / reps as f64,
                    s.mean_applications()
                );
            }
        }
    }
}
