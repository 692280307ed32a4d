//! Quick cases of the coupled model, and the problems they run.

use super::fixtures::{
    closed_tube_state, law_of, max_dx, positions, relax, ring_stretch, run_coupled, scenario,
    small_coupled, TUBE,
};
use super::Check;
use crate::mechanics::{Mode, Pressure, PressureLaw};
use crate::run::setup;
use crate::vec3::V3;

/// Run the viscous stepper on the inflated 16 × 31 clamped tube (adiabatic lumen, k = 20
/// mN·s/cm) with a prescribed active pulse on the middle third for `t_end` ms in `n` steps.
/// Returns `(ΔE, W_active, D, ΔV)` (mN·cm, mN·cm, mN·cm, cm³).
pub(crate) fn energy_balance(n: usize, t_end: f64) -> Result<(f64, f64, f64, f64), String> {
    let scn = scenario(TUBE, &["grid.around=16", "grid.along=31"])?;
    let mut sim = relax(&scn)?;
    let (v, p) = (sim.info().volume, sim.info().pressure);
    sim.set_pressure(Pressure {
        law: PressureLaw::Adiabatic {
            p0: p,
            v0: v,
            gamma: 1.41,
        },
        ramp: 0.0,
    });
    sim.begin_phase(Mode::Viscous, 0.8);
    let limit = sim.stability().dt_max;
    sim.set_fixed_step(t_end / n as f64);
    if sim.dt() > 0.8 * limit {
        return Err(format!("dt {} above 0.8 × the limit {}", sim.dt(), limit));
    }
    let g = sim.membrane().grid;
    let pulse = |t: f64| -> Vec<[f64; 2]> {
        let s = (std::f64::consts::PI * t / t_end).sin().powi(2);
        (0..g.nodes())
            .map(|k| {
                let z = g.ij(k).1 as f64 / (g.n2 - 1) as f64 * 12.0;
                let b = if z > 4.0 && z < 8.0 {
                    (std::f64::consts::PI * (z - 4.0) / 4.0).sin().powi(2)
                } else {
                    0.0
                };
                [8.0 * s * b, 4.0 * s * b]
            })
            .collect()
    };
    sim.set_active(&pulse(0.0));
    let e0 = sim.energy().total();
    for s in 0..n {
        let next = pulse((s + 1) as f64 * sim.dt());
        sim.step_with_active(&next).map_err(|e| e.to_string())?;
    }
    Ok((
        sim.energy().total() - e0,
        sim.budget().active_work,
        sim.budget().dissipation,
        sim.info().volume - v,
    ))
}

pub(super) fn energy_balance_case(case: &str) -> Result<Vec<Check>, String> {
    let (de, wa, d, _) = energy_balance(400, 40.0)?;
    Ok(vec![Check::abs(
        case,
        "|ΔE − W_active + D| / W_active (400 steps)",
        0.0,
        (de - wa + d).abs() / wa,
        1e-3,
    )])
}

/// The closed-end tube (sliding ends, 32 × 61, k = 1 mN·s/cm) contracted by a uniform
/// circular [Ca²⁺] = 0.6 µM, by relaxation and by the viscous stepper to rest. Returns
/// `(max |x_dynamic − x_static| (cm), [λ_c, λ_l] of the dynamic state, analytic state,
/// viscous steps)`.
pub(crate) fn viscous_contraction() -> Result<(f64, [f64; 2], [f64; 2], usize), String> {
    let ta = crate::mechanics::ActiveLaw::default().tension(0.6);
    let scn = scenario(
        TUBE,
        &[
            "boundary.start=slide",
            "boundary.end=slide",
            "material.k_mN_s_per_cm=1.0",
        ],
    )?;
    let inflated = relax(&scn)?;
    let n = inflated.membrane().grid.nodes();
    let (resolved, _, mut stat) = setup(&scn).map_err(|e| e.to_string())?;
    let ramp = stat.membrane().pressure.ramp;
    stat.set_active(&vec![[ta, 0.0]; n]);
    stat.place(inflated.positions(), ramp);
    loop {
        stat.step().map_err(|e| e.to_string())?;
        if stat.steps() % 10 == 0 && stat.update_residual() < resolved.time.tolerance {
            break;
        }
        if stat.steps() >= resolved.time.max_steps {
            return Err("static contraction did not converge".into());
        }
    }
    let mut dynm = inflated;
    dynm.set_pressure(Pressure {
        ramp: 0.0,
        ..dynm.membrane().pressure
    });
    dynm.set_active(&vec![[ta, 0.0]; n]);
    dynm.set_automatic_step(0.8);
    dynm.set_mode(Mode::Viscous);
    let mut steps = 0;
    loop {
        dynm.step().map_err(|e| e.to_string())?;
        steps += 1;
        if steps % 50 == 0 && dynm.update_residual() < 1e-8 && dynm.kinetic() < 1e-14 {
            break;
        }
        if steps > 100_000 {
            return Err(format!("no rest: residual {}", dynm.residual()));
        }
    }
    let dx = max_dx(dynm.positions(), stat.positions());
    let m = ring_stretch(&dynm, dynm.membrane().grid.n2 / 2);
    let exact = closed_tube_state(&law_of(&scn), dynm.info().pressure, ta);
    Ok((dx, m, exact, steps))
}

pub(super) fn uniform_contraction(case: &str) -> Result<Vec<Check>, String> {
    let (dx, m, exact, _) = viscous_contraction()?;
    Ok(vec![
        Check::abs(case, "max |x_viscous − x_relaxed| (cm)", 0.0, dx, 1e-6),
        Check::abs(case, "λ_c at mid-length", exact[0], m[0], 2e-3),
        Check::abs(case, "λ_l at mid-length", exact[1], m[1], 2e-3),
    ])
}

/// Positions per level, volumes per level (cm³), largest active forces of the finest level.
pub(crate) type Refinement = (Vec<Vec<V3>>, Vec<f64>, [f64; 2]);

/// The coupled tube at electrical steps 0.1, 0.05, 0.025 ms (mechanics 2×): the positions
/// and volumes at 0.3 s, and the largest active force of the finest run.
pub(crate) fn coupled_refinement() -> Result<Refinement, String> {
    let mut xs = Vec::new();
    let mut vols = Vec::new();
    let mut ta = [0.0; 2];
    for (dt_ep, dt_s) in [(0.1, "2e-4"), (0.05, "1e-4"), (0.025, "5e-5")] {
        let scn = small_coupled(&[
            &format!("electro.dt_ms={dt_ep}"),
            &format!("time.dt_s={dt_s}"),
        ])?;
        let em = run_coupled(&scn)?;
        xs.push(positions(&em));
        vols.push(em.stepper().info().volume);
        ta = em.max_active();
    }
    Ok((xs, vols, ta))
}

pub(super) fn time_refinement(case: &str) -> Result<Vec<Check>, String> {
    let (xs, _, ta) = coupled_refinement()?;
    let e1 = max_dx(&xs[0], &xs[1]);
    let e2 = max_dx(&xs[1], &xs[2]);
    Ok(vec![
        Check::abs(
            case,
            "observed order of the positions",
            1.0,
            (e1 / e2).log2(),
            0.3,
        ),
        Check::at_least(
            case,
            "max T^a_c reached (mN/cm): the tube contracts",
            1.0,
            ta[0],
        ),
    ])
}

pub(super) fn serial_parallel(case: &str) -> Result<Vec<Check>, String> {
    let scn = small_coupled(&["time.t_end_s=0.03"])?;
    let run = |threads: usize| -> Result<(Vec<V3>, Vec<f64>), String> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| e.to_string())?;
        pool.install(|| {
            let em = run_coupled(&scn)?;
            Ok((positions(&em), em.tissue().layers()[0].phi().to_vec()))
        })
    };
    let (a, b) = (run(1)?, run(2)?);
    let dphi =
        a.1.iter()
            .zip(&b.1)
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, f64::max);
    let identical = a.0 == b.0 && a.1 == b.1;
    Ok(vec![
        Check::abs(case, "max |x₁ − x₂| (cm)", 0.0, max_dx(&a.0, &b.0), 0.0),
        Check::abs(case, "max |φ₁ − φ₂| (mV)", 0.0, dphi, 0.0),
        Check::abs(
            case,
            "bitwise identical (1 = yes)",
            1.0,
            identical as u8 as f64,
            0.0,
        ),
    ])
}
