//! Verification of the membrane mechanics against exact solutions (docs/verification.md).

use super::{cylinder, newton2, orders, relax, ring_means};
use crate::geometry::{Cylinder, Sphere, SurfaceMap};
use crate::grid::Grid;
use crate::mechanics::MembraneLaw;
use crate::mechanics::{EndCondition, Law, Miftahof, NeoHookean, PressureLaw, Wrinkling};
use crate::surface::{area, enclosed_volume_grad};
use crate::verify::fixtures::closed_tube_state;
use crate::verify::mechanics::PerturbedSphere;
use std::f64::consts::PI;

#[test]
fn volume_and_area_converge_at_second_order() {
    let cyl = Cylinder {
        radius: 1.3,
        length: 5.0,
    };
    let sph = Sphere {
        radius: 2.0,
        opening: 0.6,
    };
    let (v_cyl, a_cyl) = (PI * 1.3 * 1.3 * 5.0, 2.0 * PI * 1.3 * 5.0);
    let mut errs = [vec![], vec![], vec![], vec![]];
    for n in [8usize, 16, 32, 64] {
        let g = Grid::new(n, n / 2 + 1);
        let c = cyl.surface(g).unwrap();
        let s = sph.surface(g).unwrap();
        let vc = enclosed_volume_grad(g, &c.x, [0.0; 3]).0.abs();
        let vs = enclosed_volume_grad(g, &s.x, [0.0; 3]).0.abs();
        errs[0].push((vc - v_cyl).abs() / v_cyl);
        errs[1].push((area(g, &c.x) - a_cyl).abs() / a_cyl);
        errs[2].push((vs - sph.exact_volume()).abs() / sph.exact_volume());
        errs[3].push((area(g, &s.x) - sph.exact_area()).abs() / sph.exact_area());
    }
    for (name, e) in [
        "cylinder volume",
        "cylinder area",
        "sphere volume",
        "sphere area",
    ]
    .iter()
    .zip(&errs)
    {
        let p = orders(e);
        println!("{name}: errors {e:?} orders {p:.3?}");
        assert!(
            p.last().unwrap() > &1.9 && p.last().unwrap() < &2.1,
            "{name}: order {p:?}"
        );
        assert!(e[3] < 5e-3, "{name}: error at n = 64 is {}", e[3]);
    }
}

#[test]
fn clamped_cylinder_hoop_equilibrium() {
    // Away from the clamped ends: t_c = p r (t per current length) holds up to the polygon
    // factor cos(π/n1) of the discrete ring, and λ_c solves T_c(λ_c, λ_l)/λ_l = p R λ_c.
    let scn = cylinder(&["grid.around=48", "grid.along=91"]);
    let (_, sim) = relax(&scn);
    let p = sim.info().pressure;
    let g = sim.membrane().grid;
    let m = ring_means(&sim, g.n2 / 2);
    let (r, lc, ll, tc) = (m[0], m[1], m[2], m[3]);
    let hoop = tc / (p * r) - 1.0;
    println!("mid ring: r = {r:.6}, λ_c = {lc:.6}, λ_l = {ll:.6}, t_c = {tc:.6}, p r = {:.6}, t_c/(p r) − 1 = {hoop:.3e}", p * r);
    let polygon = (PI / g.n1 as f64).cos() - 1.0;
    assert!(
        (hoop - polygon).abs() < 2e-4,
        "hoop error {hoop:e}, polygon factor {polygon:e}"
    );
    assert!(hoop.abs() < 3e-3);
    // Analytic λ_c for the measured λ_l.
    let law = scn.material.law();
    let mut x = lc;
    for _ in 0..60 {
        let f = |x: f64| law.fibre_tensions(x, ll).0 / ll - p * 1.0 * x;
        let d = (f(x + 1e-7) - f(x - 1e-7)) / 2e-7;
        x -= f(x) / d;
    }
    println!("analytic λ_c = {x:.6}, computed {lc:.6}");
    assert!(
        (x - lc).abs() / (x - 1.0) < 5e-3,
        "λ_c {lc} vs analytic {x}"
    );
}

/// Sliding-end (closed-end) tube: at mid-length both t_c = p r and t_l = p r / 2.
fn sliding_tube(law_overrides: &[&str], n1: usize, p_kpa: f64) -> (f64, f64, f64) {
    let along = format!(
        "grid.along={}",
        (n1 as f64 * 12.0 / (2.0 * PI)).round() as usize * 2 + 1
    );
    let around = format!("grid.around={n1}");
    let p = format!("pressure.p_kPa={p_kpa}");
    let mut o = vec![
        "boundary.start=slide",
        "boundary.end=slide",
        around.as_str(),
        along.as_str(),
        p.as_str(),
    ];
    o.extend_from_slice(law_overrides);
    let scn = cylinder(&o);
    let (_, sim) = relax(&scn);
    let g = sim.membrane().grid;
    let m = ring_means(&sim, g.n2 / 2);
    (m[1], m[2], sim.info().pressure)
}

#[test]
fn closed_end_tube_paper_law_converges_at_second_order() {
    let law = cylinder(&[]).material.law();
    let mut errs = vec![];
    let mut exact = [0.0; 2];
    for n1 in [16, 32, 64] {
        let (lc, ll, p) = sliding_tube(&[], n1, 0.1);
        // Analytic: T_c/λ_l = p R λ_c and T_l/λ_c = p R λ_c / 2 (R = 1 cm).
        exact = newton2(
            |x| {
                let (tc, tl) = law.fibre_tensions(x[0], x[1]);
                [tc / x[1] - p * x[0], tl / x[0] - 0.5 * p * x[0]]
            },
            [1.2, 1.1],
        );
        let e = ((lc - exact[0]).abs()).max((ll - exact[1]).abs());
        println!(
            "n1 = {n1}: λ_c = {lc:.6}, λ_l = {ll:.6}; exact {:.6}, {:.6}; error {e:.3e}",
            exact[0], exact[1]
        );
        errs.push(e);
    }
    let p = orders(&errs);
    println!("orders {p:.3?}");
    assert!(errs[2] < 1e-3, "error at n1 = 64: {}", errs[2]);
    assert!(p[1] > 1.8, "observed order {p:?}");
    assert!(exact[0] > 1.05);
}

#[test]
#[ignore = "slow in debug (20–36 s): release-mode target"]
fn closed_end_neo_hookean_tube_matches_reference_values() {
    // docs/paper-notes.md §6: P/(μH/R) = 0.323626 at λθ = 1.1 and 0.527772 at λθ = 1.2 (μH = 10 mN/cm, R = 1 cm).
    for (ratio, lam) in [(0.323626, 1.1), (0.527772, 1.2)] {
        let p_kpa = ratio * 10.0 / 100.0;
        let (lc, ll, _) = sliding_tube(
            &[
                "material.law=neo-hookean",
                "material.mu_h=10",
                "material.wrinkling=none",
            ],
            64,
            p_kpa,
        );
        // The closed-end condition (2λz² − λθ²)λθ²λz² = 1 gives λz.
        let lz = {
            let mut z = 1.0f64;
            for _ in 0..50 {
                let f = (2.0 * z * z - lam * lam) * lam * lam * z * z - 1.0;
                let d = (8.0 * z * z * z - 2.0 * lam * lam * z) * lam * lam;
                z -= f / d;
            }
            z
        };
        println!("P/(μH/R) = {ratio}: λθ = {lc:.6} (exact {lam}), λz = {ll:.6} (exact {lz:.6})");
        assert!((lc - lam).abs() < 1.5e-3, "λθ = {lc}, expected {lam}");
        assert!((ll - lz).abs() < 1.5e-3, "λz = {ll}, expected {lz}");
    }
}

#[test]
fn undamped_dynamics_conserves_energy_at_second_order() {
    // Adiabatic gas at p0 in the reference volume: the tube oscillates; no viscosity.
    let drift = |dt_s: f64| {
        let dt = format!("time.dt_s={dt_s}");
        let scn = cylinder(&[
            "time.mode=dynamic",
            "material.k_mN_s_per_cm=0",
            "pressure.law=adiabatic",
            "pressure.ramp_s=0",
            "pressure.p_kPa=0.05",
            "material.wrinkling=none",
            "grid.around=16",
            "grid.along=31",
            dt.as_str(),
        ]);
        let (_, _, mut sim) = crate::run::setup(&scn).unwrap();
        let e0 = sim.energy().total();
        let t_end = 20.0; // ms
        let mut worst: f64 = 0.0;
        let mut scale: f64 = 0.0;
        while sim.time() < t_end - 1e-9 {
            sim.step().unwrap();
            let e = sim.energy();
            worst = worst.max((e.total() - e0).abs());
            scale = scale.max(e.kinetic);
        }
        (worst / scale, sim.stability().dt_max)
    };
    let (d1, limit) = drift(2e-5);
    let (d2, _) = drift(1e-5);
    println!("relative energy drift: dt = 0.02 ms: {d1:.3e}; dt = 0.01 ms: {d2:.3e}; ratio {:.2}; stability limit {limit:.3e} ms", d1 / d2);
    assert!(d1 < 1e-2, "drift {d1}");
    assert!(
        d1 / d2 > 3.0,
        "energy error must shrink as dt²: ratio {}",
        d1 / d2
    );
}

#[test]
fn uniform_active_contraction_of_a_closed_tube_matches_the_analytic_equilibrium() {
    // Closed-end tube (sliding ends) at p = 0.1 kPa with a uniform [Ca²⁺] = 0.6 µM in the
    // circular layer only: at mid-length (T_c^p + T^a)/λ_l = p R λ_c and T_l^p/λ_c = p R λ_c / 2.
    let active = crate::mechanics::ActiveLaw::default();
    let ta = active.tension(0.6);
    let scn = cylinder(&[
        "boundary.start=slide",
        "boundary.end=slide",
        "grid.around=64",
        "grid.along=123",
    ]);
    let (resolved, _surf, mut sim) = crate::run::setup(&scn).unwrap();
    let n = sim.membrane().grid.nodes();
    let ramp = sim.membrane().pressure.ramp;
    // Inflate passively first (an active hoop force on a slack tube collapses it), then
    // switch the contraction on and relax again.
    for phase in 0..2 {
        if phase == 1 {
            sim.set_active(&vec![[ta, 0.0]; n]);
        }
        loop {
            sim.step().unwrap();
            if sim.steps() % 10 == 0
                && sim.time() >= ramp
                && sim.update_residual() < resolved.time.tolerance
            {
                break;
            }
            assert!(sim.steps() < resolved.time.max_steps);
        }
    }
    let g = sim.membrane().grid;
    let m = ring_means(&sim, g.n2 / 2);
    let (lc, ll, tc_nominal) = (m[1], m[2], m[5]);
    let p = sim.info().pressure;
    let law = scn.material.law();
    let exact = closed_tube_state(&law, p, ta);
    let passive = closed_tube_state(&law, p, 0.0);
    println!("T^a(0.6 µM) = {ta:.4} mN/cm; λ_c = {lc:.6} (exact {:.6}, passive {:.6}), λ_l = {ll:.6} (exact {:.6}); nominal T_c = {tc_nominal:.4}", exact[0], passive[0], exact[1]);
    assert!(
        exact[0] < passive[0] - 0.01,
        "the active force must contract the tube"
    );
    assert!(
        (lc - exact[0]).abs() < 5e-4 && (ll - exact[1]).abs() < 5e-4,
        "λ = ({lc}, {ll}) vs {exact:?}"
    );
    // The reported total force includes the active part.
    let (tcp, _) = law.fibre_tensions(lc, ll);
    assert!(
        (tc_nominal - (tcp + ta)).abs() < 0.02 * (tcp + ta),
        "T_c {tc_nominal} vs {}",
        tcp + ta
    );
}

// Nodal forces are minus the gradient of the discrete potential (elastic + pressure),
// checked against central finite differences, for both material laws and with wrinkling.

#[allow(clippy::needless_range_loop)]
/// The perturbed sphere with sliding ends: the force error and the wrinkled fraction; and the
/// volume gradient of the force loop equals the serial reference gradient.
fn derivative_check(law: Law, pressure: PressureLaw, amp: f64) -> (f64, f64) {
    let p = PerturbedSphere::new(law, pressure, EndCondition::Slide, amp);
    let (mem, x, ws) = (&p.mem, &p.x, &p.ws);
    let g = mem.grid;
    let (_, gref) = enclosed_volume_grad(g, x, mem.origin);
    for k in 0..g.nodes() {
        for d in 0..3 {
            assert!(
                (gref[k][d] * mem.orientation - ws.dv[k][d]).abs() < 1e-10,
                "dV mismatch at {k}"
            );
        }
    }
    (
        p.gradient_error(),
        mem.node_fields(x, None, None).wrinkled_fraction,
    )
}

fn paper(w: Wrinkling) -> Law {
    Law::Miftahof(Miftahof::default().with_wrinkling(w))
}

#[test]
fn forces_are_minus_energy_gradient_paper_law() {
    let (e, _) = derivative_check(
        paper(Wrinkling::None),
        PressureLaw::Constant { p: 2.0 },
        0.08,
    );
    println!("max |f + dΠ/dx| / max|f| = {e:.2e}");
    assert!(e < 1e-7, "max relative |f + dΠ/dx| = {e:e}");
}

#[test]
fn forces_are_minus_energy_gradient_with_wrinkling_and_gas() {
    // amp large enough that some corners are compressed and wrinkle.
    let (e, wrinkled) = derivative_check(
        paper(Wrinkling::TensionField),
        PressureLaw::Adiabatic {
            p0: 2.0,
            v0: 80.0,
            gamma: 1.41,
        },
        0.15,
    );
    println!("max |f + dΠ/dx| / max|f| = {e:.2e}");
    assert!(e < 1e-7, "max relative |f + dΠ/dx| = {e:e}");
    assert!(
        wrinkled > 0.05,
        "the check must exercise wrinkled corners (fraction {wrinkled})"
    );
}

#[test]
fn forces_are_minus_energy_gradient_neo_hookean() {
    let (e, _) = derivative_check(
        Law::NeoHookean(NeoHookean { mu_h: 4.0 }),
        PressureLaw::Constant { p: 1.0 },
        0.1,
    );
    println!("max |f + dΠ/dx| / max|f| = {e:.2e}");
    assert!(e < 1e-7, "max relative |f + dΠ/dx| = {e:e}");
}

/// The active forces are minus the gradient of the active potential, with and without the
/// force–length relation (whose stretches here span both limbs and the outside of the
/// support), so the active work of the energy budget is exact for any width.
#[test]
fn active_forces_are_minus_the_active_potential_gradient() {
    use crate::mechanics::ForceLength;
    use crate::verify::mechanics::PerturbedSphere;
    for fl in [
        ForceLength::OFF,
        ForceLength {
            width: 0.12,
            lambda_opt: 1.0,
        },
    ] {
        let p = PerturbedSphere::with_active(
            paper(Wrinkling::TensionField),
            PressureLaw::Constant { p: 2.0 },
            EndCondition::Slide,
            0.15,
            true,
            fl,
        );
        let e = p.gradient_error();
        let lc = p.mem.node_fields(&p.x, None, None).lambda_c;
        let (lo, hi) = lc
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(a, b), &v| (a.min(v), b.max(v)));
        println!("{fl:?}: λ_c in [{lo:.3}, {hi:.3}], max |f + dΠ/dx| / max|f| = {e:.2e}");
        assert!(e < 1e-7, "{fl:?}: max relative |f + dΠ/dx| = {e:e}");
        if fl.is_on() {
            let (a, b) = (fl.lambda_opt - fl.width, fl.lambda_opt + fl.width);
            assert!(
                lo < a && hi > b,
                "the stretches must span [{a}, {b}] and beyond"
            );
        }
    }
}
