//! Verification of the coupled model: the energy balance of the viscous mechanics with
//! active and pressure work, a uniform contraction against its analytic equilibrium, the
//! coupled run under time refinement, and serial equals parallel.

mod common;
use common::{closed_tube_state, cylinder, relax, ring_means};
use gastrosim::mechanics::{ActiveLaw, PressureLaw};
use gastrosim::run::{setup_coupled, Silent};
use gastrosim::scenario::Scenario;
use gastrosim::simulation::{Mode, Simulation};

/// Prescribed active forces: a smooth pulse in time on the middle third of the tube.
fn prescribed(sim: &Simulation, t: f64, t_end: f64) -> Vec<[f64; 2]> {
    let s = (std::f64::consts::PI * t / t_end).sin().powi(2);
    let (zmin, zmax) = (4.0, 8.0);
    let g = sim.membrane.grid;
    (0..g.nodes())
        .map(|k| {
            let z = g.ij(k).1 as f64 / (g.n2 - 1) as f64 * 12.0;
            let b = if z > zmin && z < zmax {
                (std::f64::consts::PI * (z - zmin) / (zmax - zmin))
                    .sin()
                    .powi(2)
            } else {
                0.0
            };
            [8.0 * s * b, 4.0 * s * b]
        })
        .collect()
}

/// Run the viscous stepper from the inflated tube for `t_end` ms with `n` steps; returns
/// `(ΔE, W_active, D, volume change)`.
fn balance(n: usize, t_end: f64) -> (f64, f64, f64, f64) {
    let scn = cylinder(&["grid.around=16", "grid.along=31"]);
    let (_, mut sim) = relax(&scn);
    let (v, p) = (sim.info.volume, sim.info.pressure);
    sim.membrane.pressure.law = PressureLaw::Adiabatic {
        p0: p,
        v0: v,
        gamma: 1.41,
    };
    sim.membrane.pressure.ramp = 0.0;
    sim.t = 0.0;
    sim.auto_safety = Some(0.8);
    sim.set_mode(Mode::Viscous);
    let limit = sim.stability.dt_max;
    sim.auto_safety = None;
    sim.dt = t_end / n as f64;
    assert!(
        sim.dt <= 0.8 * limit,
        "dt {} above the limit {}",
        sim.dt,
        limit
    );
    sim.membrane.active = Some(prescribed(&sim, 0.0, t_end));
    sim.reevaluate();
    let e0 = sim.energy().total();
    for s in 0..n {
        let next = prescribed(&sim, (s + 1) as f64 * sim.dt, t_end);
        sim.step_with_active(&next).unwrap();
    }
    let de = sim.energy().total() - e0;
    (
        de,
        sim.budget.active_work,
        sim.budget.dissipation,
        sim.info.volume - v,
    )
}

#[test]
fn viscous_mechanics_energy_balance_with_active_and_pressure_work() {
    // ΔE (kinetic + elastic + adiabatic gas) = W_active − D, up to the time error.
    let t_end = 40.0;
    let mut res = Vec::new();
    for n in [200, 400, 800] {
        let (de, wa, d, dv) = balance(n, t_end);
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
    // Closed-end tube (sliding ends), uniform circular [Ca²⁺] = 0.6 µM. The dynamic path
    // (viscous stepper) must come to rest at the static equilibrium of the same discrete
    // problem (relaxation), which matches the analytic membrane solution.
    let active = ActiveLaw::default();
    let ta = active.tension(0.6);
    let scn = cylinder(&[
        "boundary.start=slide",
        "boundary.end=slide",
        "grid.around=32",
        "grid.along=61",
        "material.k_mn_s_per_cm=1.0",
    ]);
    let (_, inflated) = relax(&scn);
    let x_inflated = inflated.x.clone();
    let n = inflated.membrane.grid.nodes();
    // Static: relax with the active force on.
    let (resolved, _, mut stat) = gastrosim::run::setup(&scn).unwrap();
    stat.x = x_inflated.clone();
    stat.membrane.active = Some(vec![[ta, 0.0]; n]);
    stat.t = stat.membrane.pressure.ramp;
    stat.reevaluate();
    loop {
        stat.step().unwrap();
        if stat.steps % 10 == 0 && stat.update_residual() < resolved.time.tolerance {
            break;
        }
        assert!(stat.steps < resolved.time.max_steps);
    }
    // Dynamic: the viscous stepper from the inflated state.
    let mut dynm = inflated;
    dynm.membrane.pressure.ramp = 0.0;
    dynm.membrane.active = Some(vec![[ta, 0.0]; n]);
    dynm.auto_safety = Some(0.8);
    dynm.set_mode(Mode::Viscous);
    let mut steps = 0;
    loop {
        dynm.step().unwrap();
        steps += 1;
        if steps % 50 == 0 && dynm.update_residual() < 1e-8 && dynm.kinetic < 1e-14 {
            break;
        }
        assert!(steps < 20_000, "no rest: residual {}", dynm.residual);
    }
    let dx = dynm
        .x
        .iter()
        .zip(&stat.x)
        .map(|(a, b)| gastrosim::vec3::norm(gastrosim::vec3::sub(*a, *b)))
        .fold(0.0, f64::max);
    let g = dynm.membrane.grid;
    let m = ring_means(&dynm, g.n2 / 2);
    let p = dynm.info.pressure;
    let law = scn.law();
    let exact = closed_tube_state(&law, p, ta);
    println!(
        "{steps} viscous steps (dt {:.4} ms): max |x_dyn − x_static| = {dx:.3e} cm; λ_c = {:.6} (exact {:.6}), λ_l = {:.6} (exact {:.6})",
        dynm.dt, m[1], exact[0], m[2], exact[1]
    );
    assert!(
        dx < 1e-6,
        "dynamic and static equilibria differ by {dx:e} cm"
    );
    assert!(
        (m[1] - exact[0]).abs() < 2e-3 && (m[2] - exact[1]).abs() < 2e-3,
        "λ = ({}, {}) vs {exact:?}",
        m[1],
        m[2]
    );
}

/// A small coupled cylinder: one pacemaker on each layer at mid-length.
fn small_coupled(extra: &[&str]) -> Scenario {
    let text = r#"
name = "coupled-cylinder"
[geometry]
kind = "cylinder"
radius_cm = 1.0
length_cm = 6.0
[grid]
around = 16
along = 31
[pressure]
law = "adiabatic"
p_kpa = 0.1
ramp_s = 0.1
[time]
mode = "electromechanical"
tolerance = 1e-8
t_end_s = 0.3
[electro]
model = "smooth-muscle"
layers = ["circular", "longitudinal"]
dt_ms = 0.1
[[pacemaker]]
layer = "circular"
at_deg_cm = [0.0, 3.0]
radius_cm = 0.8
amplitude_ua_per_cm2 = 30.0
duration_ms = 5.0
count = 2
period_ms = 100.0
[[pacemaker]]
layer = "longitudinal"
at_deg_cm = [0.0, 3.0]
radius_cm = 0.8
amplitude_ua_per_cm2 = 30.0
duration_ms = 5.0
count = 2
period_ms = 100.0
[output]
vtk = false
maps = false
"#;
    let o: Vec<String> = extra.iter().map(|s| s.to_string()).collect();
    Scenario::from_toml(text, Some("test"), &o).unwrap()
}

fn run_coupled(scn: &Scenario) -> (Vec<[f64; 3]>, Vec<f64>, f64, [f64; 2]) {
    let mut s = match setup_coupled(scn, &mut Silent) {
        Ok(s) => s,
        Err(e) => panic!("setup: {e:?}"),
    };
    let t_end = s.resolved.time.t_end_s * 1000.0;
    while s.em.t() < t_end - 1e-9 {
        s.em.step().unwrap();
    }
    (
        s.em.sim.x.clone(),
        s.em.tissue.layers[0].phi.clone(),
        s.em.sim.info.volume,
        s.em.max_active,
    )
}

#[test]
fn coupled_run_converges_under_time_refinement() {
    // Electrical step halved with the mechanics step (two electrical steps per mechanics
    // step): the volume change and the displacement field converge at first order (Lie
    // splitting, Godunov reaction–propagation, lagged T^a).
    let mut out = Vec::new();
    for (dt_ep, dt_s) in [(0.1, "2e-4"), (0.05, "1e-4"), (0.025, "5e-5")] {
        let scn = small_coupled(&[
            &format!("electro.dt_ms={dt_ep}"),
            &format!("time.dt_s={dt_s}"),
        ]);
        out.push(run_coupled(&scn));
    }
    let dvol: Vec<f64> = out.iter().map(|o| o.2).collect();
    let dx = |a: &Vec<[f64; 3]>, b: &Vec<[f64; 3]>| {
        a.iter()
            .zip(b)
            .map(|(p, q)| gastrosim::vec3::norm(gastrosim::vec3::sub(*p, *q)))
            .fold(0.0, f64::max)
    };
    let e1 = dx(&out[0].0, &out[1].0);
    let e2 = dx(&out[1].0, &out[2].0);
    let v1 = (dvol[0] - dvol[1]).abs();
    let v2 = (dvol[1] - dvol[2]).abs();
    println!(
        "max T^a {:?}; volumes {dvol:?}; position differences {e1:.3e}, {e2:.3e} (order {:.2}); volume differences {v1:.3e}, {v2:.3e} (order {:.2})",
        out[2].3,
        (e1 / e2).log2(),
        (v1 / v2).log2()
    );
    assert!(out[2].3[0] > 1.0, "the pacemakers must contract the tube");
    let order = (e1 / e2).log2();
    assert!(order > 0.8 && order < 2.5, "observed order {order}");
    assert!(e2 < 1e-3, "finest difference {e2}");
}

#[test]
fn coupled_run_is_identical_with_one_and_two_threads() {
    let scn = small_coupled(&["time.t_end_s=0.03"]);
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| run_coupled(&scn))
    };
    let a = run(1);
    let b = run(2);
    assert!(
        a.0 == b.0 && a.1 == b.1 && a.2.to_bits() == b.2.to_bits(),
        "1 and 2 threads differ"
    );
    assert!(a.1.iter().any(|&p| p > -60.0), "the pacemaker must fire");
}
