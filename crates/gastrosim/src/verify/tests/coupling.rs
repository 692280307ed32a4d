//! Verification of the coupled model: the energy balance of the viscous mechanics with
//! active and pressure work, a uniform contraction against its analytic equilibrium, the
//! coupled run under time refinement, and serial equals parallel.

use crate::verify::coupling::{coupled_refinement, energy_balance, viscous_contraction};
use crate::verify::fixtures::{run_coupled, small_coupled};

#[test]
fn viscous_mechanics_energy_balance_with_active_and_pressure_work() {
    // ΔE (kinetic + elastic + adiabatic gas) = W_active − D, up to the time error.
    let t_end = 40.0;
    let mut res = Vec::new();
    for n in [200, 400, 800] {
        let (de, wa, d, dv) = energy_balance(n, t_end).unwrap();
        let r = (de - wa + d).abs() / wa.abs();
        println!("n = {n}: ΔE = {de:.6e}, W_a = {wa:.6e}, D = {d:.6e}, ΔV = {dv:.4e} cm³, residual {r:.3e}");
        assert!(wa > 0.0 && d > 0.0 && dv.abs() > 0.0);
        res.push(r);
    }
    let orders: Vec<f64> = res.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
    println!("observed orders {orders:?}");
    assert!(res[2] < 2e-3, "balance residual {}", res[2]);
    assert!(
        orders.iter().all(|&o| o > 0.8),
        "the residual must shrink at least at first order: {orders:?}"
    );
}

#[test]
fn uniform_contraction_through_the_viscous_stepper_matches_relaxation_and_analytic() {
    // Closed-end tube (sliding ends, 32 × 61, k = 1 mN·s/cm), uniform circular
    // [Ca²⁺] = 0.6 µM: the viscous stepper comes to rest at the static equilibrium of the
    // same discrete problem (relaxation), which matches the analytic membrane solution.
    let (dx, m, exact, steps) = viscous_contraction().unwrap();
    println!(
        "{steps} viscous steps: max |x_dyn − x_static| = {dx:.3e} cm; λ_c = {:.6} (exact {:.6}), λ_l = {:.6} (exact {:.6})",
        m[0], exact[0], m[1], exact[1]
    );
    assert!(
        dx < 1e-6,
        "dynamic and static equilibria differ by {dx:e} cm"
    );
    assert!(
        (m[0] - exact[0]).abs() < 2e-3 && (m[1] - exact[1]).abs() < 2e-3,
        "λ = {m:?} vs {exact:?}"
    );
}

fn run(scn: &crate::scenario::Scenario) -> (Vec<[f64; 3]>, Vec<f64>, f64) {
    use crate::model::Model;
    let em = run_coupled(scn).unwrap();
    (
        em.positions().to_vec(),
        em.tissue().layers()[0].phi().to_vec(),
        em.stepper().info().volume,
    )
}

#[test]
#[ignore = "slow in debug (20–36 s): release-mode target"]
fn coupled_run_converges_under_time_refinement() {
    // Electrical step halved with the mechanics step (two electrical steps per mechanics
    // step): the volume change and the displacement field converge at first order (Lie
    // splitting, Godunov reaction–propagation, lagged T^a).
    let (xs, dvol, ta) = coupled_refinement().unwrap();
    let dx = |a: &[[f64; 3]], b: &[[f64; 3]]| {
        a.iter()
            .zip(b)
            .map(|(p, q)| crate::vec3::norm(crate::vec3::sub(*p, *q)))
            .fold(0.0, f64::max)
    };
    let e1 = dx(&xs[0], &xs[1]);
    let e2 = dx(&xs[1], &xs[2]);
    let v1 = (dvol[0] - dvol[1]).abs();
    let v2 = (dvol[1] - dvol[2]).abs();
    println!(
        "max T^a {:?}; volumes {dvol:?}; position differences {e1:.3e}, {e2:.3e} (order {:.2}); volume differences {v1:.3e}, {v2:.3e} (order {:.2})",
        ta,
        (e1 / e2).log2(),
        (v1 / v2).log2()
    );
    assert!(ta[0] > 1.0, "the pacemakers must contract the tube");
    let order = (e1 / e2).log2();
    assert!(order > 0.8 && order < 2.5, "observed order {order}");
    assert!(e2 < 1e-3, "finest difference {e2}");
}

#[test]
fn coupled_run_is_identical_with_one_and_two_threads() {
    let scn = small_coupled(&["time.t_end_s=0.03"]).unwrap();
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| run(&scn))
    };
    let a = run(1);
    let b = run(2);
    assert!(
        a.0 == b.0 && a.1 == b.1 && a.2.to_bits() == b.2.to_bits(),
        "1 and 2 threads differ"
    );
    assert!(a.1.iter().any(|&p| p > -60.0), "the pacemaker must fire");
}

#[test]
fn length_tension_factor_scales_the_active_force_by_the_fibre_stretch() {
    // λ_opt = 1 and width 0.4 on a tube inflated to λ_c ≈ 1.1: the factor
    // 1 − ((λ − 1)/0.4)² lowers the active force, by the factor at the nodes' stretch.
    let plain = run_coupled(&small_coupled(&["time.t_end_s=0.15"]).unwrap()).unwrap();
    let lt = run_coupled(
        &small_coupled(&[
            "time.t_end_s=0.15",
            "active.length_tension_width=0.4",
            "active.lambda_opt=1.0",
        ])
        .unwrap(),
    )
    .unwrap();
    let (a, b) = (plain.max_active()[0], lt.max_active()[0]);
    println!("max T^a_c without / with the length-tension factor: {a:.4} / {b:.4}");
    assert!(a > 1.0, "the pacemaker must contract the tube: {a}");
    assert!(b < 0.98 * a && b > 0.5 * a, "{b} vs {a}");
}

/// The macro step never asks the mechanics for more than the wanted step: several
/// electrical steps per mechanics step, or several mechanics steps per electrical step.
#[test]
fn the_macro_step_keeps_the_mechanics_step_under_the_wanted_one() {
    use crate::model::macro_step;
    for (want, dt_ep, expect) in [
        (0.8, 0.4, (2, 1)),
        (1.2, 0.4, (2, 1)),
        (0.399, 0.4, (1, 2)),
        (0.3, 0.4, (1, 2)),
        (0.1, 0.4, (1, 4)),
        (0.09, 0.4, (1, 5)),
    ] {
        let (n_ep, n_mech) = macro_step(want, dt_ep);
        assert_eq!((n_ep, n_mech), expect, "want {want}, dt_ep {dt_ep}");
        assert!(n_ep as f64 * dt_ep / n_mech as f64 <= want * (1.0 + 1e-12));
    }
}

/// A coupled run whose wanted mechanics step is below one electrical step sub-steps the
/// mechanics (it never steps past the measured limit), keeps the two clocks together and
/// closes its energy balance as well as the run without sub-steps.
#[test]
fn a_coupled_run_sub_steps_the_mechanics_below_one_electrical_step() {
    use crate::model::Model;
    let scn = small_coupled(&["time.t_end_s=0.02", "time.coupled_safety=0.05"]).unwrap();
    let (_, _, mut em) = crate::run::setup_coupled(&scn, &mut crate::run::Silent).unwrap();
    let n_mech = em.mech_steps_per_macro_step();
    assert!(n_mech >= 2, "n_mech = {n_mech}");
    assert_eq!(em.ep_steps_per_mech_step(), 1);
    assert!(em.dt_mech() <= 0.05 * em.start_limit() * (1.0 + 1e-12));
    for _ in 0..1000 {
        em.advance(f64::INFINITY).unwrap();
    }
    assert_eq!(em.stepper().steps(), 1000 * n_mech as u64);
    assert_eq!(em.stepper().time(), em.time());
    let (b, de, residual) = em.energy_balance();
    println!("{b:?} {de} {residual} max active {:?}", em.max_active());
    assert!(residual < 0.05, "energy balance residual {residual}");
}

/// The window test of the step halving: a closed balance (ΔE = W − D to 2 %) is resolved, a
/// balance off by more than half its largest term is not, and a window at rest is never
/// judged.
#[test]
fn the_window_energy_test_flags_only_a_balance_that_does_not_close() {
    use crate::model::window_unresolved;
    assert!(!window_unresolved(7.3, 82.4, 76.3, 1e-6));
    assert!(!window_unresolved(-1.0, 10.0, 10.8, 1e-6));
    assert!(window_unresolved(23.8, 176.7, 1357.5, 1e-6));
    assert!(window_unresolved(5.0, 1.0, 0.0, 1e-6));
    assert!(!window_unresolved(5e-9, 1e-9, 0.0, 1e-6));
}
