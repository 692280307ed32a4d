//! Is the relaxed inflated state a stable equilibrium? The report behind `docs/verification.md`,
//! "Stability of the inflated equilibria": for the `cylinder` and `inflation` scenarios, relaxed
//! to equilibrium, the lowest eigenvalues ω² of the tangent stiffness (`mechanics::stiffness`,
//! central differences of the exact forces; ω² < 0 is an unstable direction), with the shipped
//! shear constant and larger ones, and the shape of the lowest mode (neighbour correlation:
//! +1 smooth, −1 zig-zag). The spectrum is that of the symmetric part of the stiffness; its
//! asymmetry (the pressure load) is printed beside it.
//!
//! ```sh
//! cargo run --release -p gastrosim --example inflation_spectrum
//! ```

use gastrosim::mechanics::stiffness::{neighbour_correlation, spectrum};
use gastrosim::mechanics::{MembraneStepper, Workspace};
use gastrosim::run::{relax, setup, Silent};
use gastrosim::scenario::Scenario;

/// `name` with `overrides`, relaxed to a residual of 1e-9 from its (perfectly symmetric)
/// reference.
fn relaxed(name: &str, overrides: &[String]) -> MembraneStepper {
    let scn = Scenario::builtin(name, overrides).unwrap();
    let (resolved, surf, stepper) = setup(&scn).unwrap();
    let model = relax(
        stepper,
        surf.x.clone(),
        1e-9,
        resolved.time.max_steps,
        &mut Silent,
        "relaxation",
    )
    .unwrap_or_else(|e| panic!("{name}: {e:?}"));
    model.into_stepper()
}

fn report(label: &str, s: &MembraneStepper) {
    let mem = s.membrane();
    let mut ws = Workspace::new(mem.grid);
    let sp = spectrum(mem, s.positions(), 1e-6, 3, |x, f| {
        mem.forces(x, None, s.active(), s.time(), &mut ws);
        f.copy_from_slice(&ws.force);
    })
    .unwrap();
    let w: Vec<String> = sp.omega2.iter().map(|w| format!("{w:+.3e}")).collect();
    let c = neighbour_correlation(mem.grid, &sp.modes[0]);
    println!(
        "  {label}: lowest ω² {} 1/ms² (stiffness asymmetry {:.1e}); lowest mode: neighbour correlation (around, along) {:.2?}",
        w.join(" "),
        sp.asymmetry,
        c
    );
}

fn main() {
    println!("cylinder (16 × 13, 0.1 kPa, clamped ends, pure membrane):");
    for c_shear in [0.5, 2.0, 5.0, 10.0] {
        let o = [
            "grid.around=16".to_string(),
            "grid.along=13".to_string(),
            format!("material.c_shear={c_shear}"),
        ];
        report(
            &format!("c_shear {c_shear:>4} mN/cm"),
            &relaxed("cylinder", &o),
        );
    }
    println!("inflation (§5.1 stomach, 0.05 kPa, wall 0.3 cm):");
    for n in [16, 24] {
        for (c_shear, h) in [(0.5, 0.3), (0.5, 0.0), (10.0, 0.3)] {
            let o = [
                format!("grid.around={n}"),
                format!("grid.along={n}"),
                format!("material.c_shear={c_shear}"),
                format!("material.wall_thickness_cm={h}"),
            ];
            report(
                &format!("{n}², c_shear {c_shear:>4} mN/cm, wall {h} cm"),
                &relaxed("inflation", &o),
            );
        }
    }
}
