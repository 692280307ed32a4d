#![allow(clippy::needless_range_loop)]
//! Nodal forces are minus the gradient of the discrete potential (elastic + pressure), checked
//! against central finite differences, for both material laws and with wrinkling active.

use gastrosim::geometry::{build, thirds, Sides, Sphere};
use gastrosim::grid::Grid;
use gastrosim::mechanics::*;
use gastrosim::surface::enclosed_volume_grad;
use gastrosim::vec3::V3;

fn perturbed(x: &[V3], amp: f64) -> Vec<V3> {
    x.iter()
        .enumerate()
        .map(|(k, p)| {
            let s = (k as f64 * 0.731).sin();
            let c = (k as f64 * 1.37).cos();
            [
                p[0] * (1.0 + amp * s),
                p[1] * (1.0 + amp * c),
                p[2] + amp * (s - c),
            ]
        })
        .collect()
}

fn check(law: Law, pressure: PressureLaw, amp: f64) -> (f64, f64) {
    let g = Grid::new(10, 7);
    let surf = build(
        &Sphere {
            radius: 3.0,
            opening: 1.2,
        },
        g,
        &thirds(),
        Sides::None,
    )
    .unwrap();
    let mem = Membrane::new(
        &surf,
        law,
        1.0,
        0.0,
        [EndCondition::Slide, EndCondition::Slide],
        Pressure {
            law: pressure,
            ramp: 0.0,
        },
    );
    let x = perturbed(&surf.x, amp);
    let mut ws = Workspace::new(g);
    mem.forces(&x, None, 0.0, &mut ws);
    let pot = |x: &[V3]| mem.elastic_energy(x) + mem.pressure.potential(mem.volume(x));
    let h = 1e-6;
    let mut worst: f64 = 0.0;
    let fmax = ws
        .force
        .iter()
        .flat_map(|f| f.iter())
        .fold(0.0f64, |m, v| m.max(v.abs()));
    for k in 0..g.nodes() {
        for d in 0..3 {
            let mut xp = x.clone();
            xp[k][d] += h;
            let mut xm = x.clone();
            xm[k][d] -= h;
            let fd = -(pot(&xp) - pot(&xm)) / (2.0 * h);
            // Compare the admissible components only (slide rings: along the axis).
            let mut e = [0.0; 3];
            e[d] = 1.0;
            let proj = mem.constrain(k, e);
            let f_d = gastrosim::vec3::dot(ws.force[k], e);
            if proj == [0.0; 3] {
                continue;
            }
            if proj == e {
                worst = worst.max((f_d - fd).abs() / fmax);
            }
        }
    }
    // The volume gradient used by the force loop equals the serial reference gradient.
    let (_, gref) = enclosed_volume_grad(g, &x, mem.origin);
    for k in 0..g.nodes() {
        for d in 0..3 {
            assert!(
                (gref[k][d] * mem.orientation - ws.dv[k][d]).abs() < 1e-10,
                "dV mismatch at {k}"
            );
        }
    }
    (worst, mem.node_fields(&x, None).wrinkled_fraction)
}

fn paper(w: Wrinkling) -> Law {
    Law::Miftahof(Miftahof {
        wrinkling: w,
        ..Miftahof::default()
    })
}

#[test]
fn forces_are_minus_energy_gradient_paper_law() {
    let (e, _) = check(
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
    let (e, wrinkled) = check(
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
    let (e, _) = check(
        Law::NeoHookean(NeoHookean { mu_h: 4.0 }),
        PressureLaw::Constant { p: 1.0 },
        0.1,
    );
    println!("max |f + dΠ/dx| / max|f| = {e:.2e}");
    assert!(e < 1e-7, "max relative |f + dΠ/dx| = {e:e}");
}
