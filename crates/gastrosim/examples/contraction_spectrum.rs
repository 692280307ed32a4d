//! The report behind `docs/verification.md`, "Well-posedness of the contracting membrane":
//! the inflated default stomach under a uniform calcium-activated circular force, continued
//! from 0 to 12 mN/cm, with the paper's length-independent force and with the force–length
//! relation; at each equilibrium the lowest eigenvalues of the tangent stiffness
//! (`mechanics::stiffness`), and at the first load without one the critical load and the
//! motion of the collapse.
//!
//! ```sh
//! cargo run --release -p gastrosim --example contraction_spectrum
//! ```

use gastrosim::mechanics::stiffness::{neighbour_correlation, settle, spectrum, Spectrum};
use gastrosim::mechanics::{ForceLength, MembraneStepper, Pressure, PressureLaw, Workspace};
use gastrosim::run::{inflate, setup, Silent};
use gastrosim::scenario::Scenario;

/// The default stomach on an `n × n` grid with the wall thickness `thickness` (cm; 0 = no
/// bending) inflated (§5.1), with the adiabatic lumen of the coupled phase and the
/// force–length relation `fl`.
fn inflated(n: usize, fl: ForceLength, thickness: f64) -> MembraneStepper {
    let o = [
        format!("grid.around={n}"),
        format!("grid.along={n}"),
        format!("material.wall_thickness_cm={thickness}"),
    ];
    let scn = Scenario::builtin("electromechanical", &o).unwrap();
    let (resolved, surf, stepper) = setup(&scn).unwrap();
    let inflated = inflate(&resolved, &surf, stepper, &mut Silent).unwrap();
    let mut s = inflated.stepper;
    s.set_pressure(Pressure {
        law: PressureLaw::Adiabatic {
            p0: inflated.pressure,
            v0: inflated.volume,
            gamma: resolved.pressure.gamma,
        },
        ramp: 0.0,
    });
    s.set_force_length(fl);
    s
}

/// Relax `s` under the uniform `T^a = [ta_c, 0]` from where it is: `Some(steps)` at
/// equilibrium (residual < 1e-6), `None` when it collapses (some λ_c below 0.5) or does not
/// settle within `max_steps`.
fn relax_under(s: &mut MembraneStepper, ta_c: f64, max_steps: u64) -> Option<u64> {
    let n = s.membrane().grid.nodes();
    settle(s, &vec![[ta_c, 0.0]; n], 1e-6, max_steps)
}

fn spectrum_of(s: &MembraneStepper, count: usize) -> Spectrum {
    let mem = s.membrane();
    let mut ws = Workspace::new(mem.grid);
    spectrum(mem, s.positions(), 1e-6, count, |x, f| {
        mem.forces(x, None, s.active(), s.time(), &mut ws);
        f.copy_from_slice(&ws.force);
    })
    .unwrap()
}

/// Continue the uniform contraction in steps of 0.5 mN/cm from 0 to 12 mN/cm (above the
/// calcium plateau of 10) and print, at each equilibrium, the smallest stretch, the wrinkled
/// area, the lowest ω² and the neighbour correlation of the lowest mode. At the first load
/// without an equilibrium, bisect (4 times) for the critical load and describe the motion
/// that takes the membrane away from its last equilibrium: how many nodes it involves (|Δx|
/// above half its largest value), where, and its neighbour correlation (−1 = zig-zag).
/// Returns the last load with an equilibrium.
fn continuation(n: usize, fl: ForceLength, thickness: f64) -> f64 {
    let mut s = inflated(n, fl, thickness);
    let mut last = 0.0;
    let mut x_last = s.positions().to_vec();
    for step in 0..=24 {
        let ta = 0.5 * step as f64;
        let Some(steps) = relax_under(&mut s, ta, 40_000) else {
            let (mut lo, mut hi) = (last, ta);
            for _ in 0..4 {
                let mid = 0.5 * (lo + hi);
                s.place(&x_last, 0.0);
                if relax_under(&mut s, mid, 40_000).is_some() {
                    lo = mid;
                    x_last = s.positions().to_vec();
                } else {
                    hi = mid;
                }
            }
            s.place(&x_last, 0.0);
            let _ = relax_under(&mut s, hi, 40_000);
            describe_collapse(&s, &x_last, lo, hi);
            return lo;
        };
        last = ta;
        x_last = s.positions().to_vec();
        if step % 2 == 1 && step < 20 {
            continue;
        }
        let sp = spectrum_of(&s, 3);
        let nf = s.node_fields();
        let lc_min = nf.lambda_c.iter().cloned().fold(f64::INFINITY, f64::min);
        let c = neighbour_correlation(s.membrane().grid, &sp.modes[0]);
        let w: Vec<String> = sp.omega2.iter().map(|w| format!("{w:.3e}")).collect();
        println!(
            "  n = {n:2}, T^a_c = {ta:4.1} mN/cm: {steps:5} steps, min λ_c {lc_min:.3}, wrinkled {:.3}, lowest ω² {} 1/ms², lowest mode correlation (around, along) {:.2?}",
            nf.wrinkled_fraction,
            w.join(" "),
            c,
        );
    }
    last
}

/// The motion from the last equilibrium `x_last` (at `lo`) to the collapsing state `s`
/// (under `hi`).
fn describe_collapse(s: &MembraneStepper, x_last: &[gastrosim::vec3::V3], lo: f64, hi: f64) {
    let g = s.membrane().grid;
    let dx: Vec<gastrosim::vec3::V3> = s
        .positions()
        .iter()
        .zip(x_last)
        .map(|(a, b)| gastrosim::vec3::sub(*a, *b))
        .collect();
    let size: Vec<f64> = dx.iter().map(|d| gastrosim::vec3::norm(*d)).collect();
    let top = size.iter().cloned().fold(0.0, f64::max);
    let involved = size.iter().filter(|&&v| v > 0.5 * top).count();
    let k = size.iter().position(|&v| v == top).unwrap_or(0);
    let (i, j) = g.ij(k);
    let c = neighbour_correlation(g, &dx);
    let lc = s.node_fields().lambda_c;
    let lc_min = lc.iter().cloned().fold(f64::INFINITY, f64::min);
    println!(
        "  n = {:2}: equilibrium up to T^a_c = {lo:.3}, none at {hi:.3} mN/cm; the collapse moves {involved} of {} nodes by more than half its largest displacement {top:.3} cm (at node i = {i}, j = {j}), neighbour correlation (around, along) {c:.2?}, min λ_c {lc_min:.3}",
        g.n1,
        g.nodes()
    );
}

fn main() {
    let fl = ForceLength {
        width: 0.4,
        lambda_opt: 1.2,
    };
    let models = [
        (
            "the paper's pure membrane, length-independent force",
            ForceLength::OFF,
            0.0,
        ),
        (
            "the force–length relation (λ_opt 1.2, width 0.4), no bending",
            fl,
            0.0,
        ),
        (
            "bending (wall 0.3 cm), length-independent force",
            ForceLength::OFF,
            0.3,
        ),
        (
            "the force–length relation and bending, wall 0.3 cm (the default)",
            fl,
            0.3,
        ),
    ];
    for (name, fl, h) in models {
        println!("{name}:");
        for n in [16, 24, 32] {
            let last = continuation(n, fl, h);
            println!("  n = {n:2}: last equilibrium at T^a_c = {last} mN/cm");
        }
    }
}
