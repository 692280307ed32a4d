//! Quick verification cases (`gastrosim verify`): each case runs a small problem with a
//! known answer and reports checks `(quantity, expected, obtained, error, tolerance, pass)`.
//! The same cases run in the test suite (`tests/verify.rs`); the deeper refinement studies
//! are the `verification_*` tests, documented in `docs/verification.md`.
//!
//! No case writes a file.

use crate::coupling::Electromechanics;
use crate::electro::diffusion::{Conductivity, FibreDirection, SurfaceDiffusion};
use crate::electro::nagumo::{Nagumo, NagumoParams};
use crate::electro::tissue::{Layer, Propagation, Tissue};
use crate::geometry::{build, thirds, Cylinder, Sides, Sphere};
use crate::grid::Grid;
use crate::mechanics::{
    EndCondition, Law, Membrane, MembraneLaw, Miftahof, Pressure, PressureLaw, Workspace,
};
use crate::run::{setup, setup_coupled, Silent};
use crate::scenario::Scenario;
use crate::simulation::{Mode, Simulation};
use crate::vec3::V3;
use serde::Serialize;

/// One check of a case.
#[derive(Debug, Clone, Serialize)]
pub struct Check {
    /// Case name (`group/name`).
    pub case: String,
    /// What is compared, with its unit.
    pub quantity: String,
    /// Expected value.
    pub expected: f64,
    /// Obtained value.
    pub obtained: f64,
    /// |obtained − expected| (relative when `relative`).
    pub error: f64,
    /// Allowed error.
    pub tolerance: f64,
    /// Is the error relative to |expected|?
    pub relative: bool,
    /// `error ≤ tolerance` (and finite).
    pub pass: bool,
}

impl Check {
    fn new(case: &str, quantity: &str, expected: f64, obtained: f64, tol: f64, rel: bool) -> Self {
        let mut error = (obtained - expected).abs();
        if rel {
            error /= expected.abs();
        }
        Self {
            case: case.into(),
            quantity: quantity.into(),
            expected,
            obtained,
            error,
            tolerance: tol,
            relative: rel,
            pass: error.is_finite() && error <= tol,
        }
    }
    fn abs(case: &str, quantity: &str, expected: f64, obtained: f64, tol: f64) -> Self {
        Self::new(case, quantity, expected, obtained, tol, false)
    }
    /// `obtained ≥ bound`: the error is the shortfall.
    fn at_least(case: &str, quantity: &str, bound: f64, obtained: f64) -> Self {
        let error = (bound - obtained).max(0.0);
        Self {
            case: case.into(),
            quantity: quantity.into(),
            expected: bound,
            obtained,
            error,
            tolerance: 0.0,
            relative: false,
            pass: obtained.is_finite() && error == 0.0,
        }
    }
    fn rel(case: &str, quantity: &str, expected: f64, obtained: f64, tol: f64) -> Self {
        Self::new(case, quantity, expected, obtained, tol, true)
    }
}

/// A verification case.
pub struct Case {
    /// `group/name`.
    pub name: &'static str,
    /// One line on what it checks.
    pub what: &'static str,
    /// Runs it.
    pub run: fn(&str) -> Result<Vec<Check>, String>,
}

/// Every quick case, in order: mechanics, electrophysiology, coupling.
pub const CASES: &[Case] = &[
    Case {
        name: "mechanics/cylinder-volume",
        what: "discrete enclosed volume of a cylinder converges at second order",
        run: cylinder_volume,
    },
    Case {
        name: "mechanics/force-gradient",
        what: "nodal forces = −∇(elastic + pressure potential) by central differences",
        run: force_gradient,
    },
    Case {
        name: "mechanics/closed-tube",
        what: "closed-end tube, paper law: mid-length stretches against the membrane solution",
        run: closed_tube,
    },
    Case {
        name: "mechanics/neo-hookean-tube",
        what: "closed-end neo-Hookean tube at P/(μH/R) = 0.323626: λθ = 1.1 (NOTES §6)",
        run: neo_hookean_tube,
    },
    Case {
        name: "electro/nagumo-front",
        what: "Nagumo front on a cylinder: exact speed √(2Dk)(1/2 − a)",
        run: nagumo_front,
    },
    Case {
        name: "electro/hh1952-cable",
        what: "Hodgkin–Huxley 1952 axon as a tube: published conduction velocity 18.8 m/s",
        run: hh1952_cable,
    },
    Case {
        name: "electro/section-5.2-cable",
        what: "the §5.2 tissue setting (time_scale 8, D = 120 cm²/s): exact time rescaling, resolved at 5 mm and 0.4 ms",
        run: section_5_2_cable,
    },
    Case {
        name: "electro/nonlocal-fft",
        what: "the nonlocal term of eq 11 by FFT/DCT equals the direct O(N²) sum",
        run: nonlocal_fft,
    },
    Case {
        name: "coupling/energy-balance",
        what: "viscous mechanics: ΔE = W_active − D with an adiabatic lumen",
        run: energy_balance_case,
    },
    Case {
        name: "coupling/uniform-contraction",
        what: "uniform [Ca²⁺] in a closed tube: viscous stepper at rest = relaxation = analytic",
        run: uniform_contraction,
    },
    Case {
        name: "coupling/time-refinement",
        what: "coupled tube under halving of the time steps: first order",
        run: time_refinement,
    },
    Case {
        name: "coupling/serial-parallel",
        what: "coupled tube: 1 and 2 threads bitwise identical",
        run: serial_parallel,
    },
];

/// Run the cases whose name contains `filter` (all for `None`); a case that cannot run
/// gives one failed check saying why.
pub fn run_cases(filter: Option<&str>) -> Vec<Check> {
    let mut out = Vec::new();
    for c in CASES {
        if filter.is_some_and(|f| !c.name.contains(f)) {
            continue;
        }
        match (c.run)(c.name) {
            Ok(v) => out.extend(v),
            Err(e) => out.push(Check {
                case: c.name.into(),
                quantity: format!("case ran ({e})"),
                expected: 1.0,
                obtained: 0.0,
                error: f64::NAN,
                tolerance: 0.0,
                relative: false,
                pass: false,
            }),
        }
    }
    out
}

fn scenario(text: &str, overrides: &[&str]) -> Result<Scenario, String> {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Scenario::from_toml(text, Some("verify"), &o).map_err(|e| e.to_string())
}

/// The test tube: R = 1 cm, 12 cm, 32 × 61, paper law, constant 0.1 kPa ramped over 0.1 s,
/// relaxation to a residual of 1e-9.
pub const TUBE: &str = r#"
name = "verify-tube"
[geometry]
kind = "cylinder"
radius_cm = 1.0
length_cm = 12.0
[grid]
around = 32
along = 61
[pressure]
law = "constant"
p_kpa = 0.1
ramp_s = 0.1
[time]
mode = "relax"
tolerance = 1e-9
t_end_s = 100.0
[output]
vtk = false
maps = false
"#;

/// Relax a scenario to equilibrium.
pub fn relax(scn: &Scenario) -> Result<Simulation, String> {
    let (resolved, _, mut sim) = setup(scn).map_err(|e| e.to_string())?;
    let tol = resolved.time.tolerance;
    let ramp = sim.membrane.pressure.ramp;
    for _ in 0..resolved.time.max_steps {
        sim.step().map_err(|e| e.to_string())?;
        if sim.steps % 10 == 0 && sim.t >= ramp && sim.update_residual() < tol {
            return Ok(sim);
        }
    }
    Err(format!("no equilibrium: residual {}", sim.residual))
}

/// Mean `[λ_c, λ_l]` of ring `j`.
pub fn ring_stretch(sim: &Simulation, j: usize) -> [f64; 2] {
    let g = sim.membrane.grid;
    let nf = sim.membrane.node_fields(&sim.x, None);
    let mut m = [0.0; 2];
    for i in 0..g.n1 {
        m[0] += nf.lambda_c[g.idx(i, j)] / g.n1 as f64;
        m[1] += nf.lambda_l[g.idx(i, j)] / g.n1 as f64;
    }
    m
}

/// Analytic mid-length state `[λ_c, λ_l]` of a closed-end tube of radius 1 cm at pressure `p`
/// (mN/cm²) with a uniform circumferential active force `ta` (mN/cm):
/// `(T_c + T^a)/λ_l = p R λ_c` and `T_l/λ_c = p R λ_c / 2`, by Newton's method.
pub fn closed_tube_state(law: &Law, p: f64, ta: f64) -> [f64; 2] {
    let f = |x: [f64; 2]| {
        let (tc, tl) = law.fibre_tensions(x[0], x[1]);
        [(tc + ta) / x[1] - p * x[0], tl / x[0] - 0.5 * p * x[0]]
    };
    let mut x = [1.1, 1.1];
    for _ in 0..100 {
        let r = f(x);
        let h = 1e-7;
        let mut j = [[0.0; 2]; 2];
        for c in 0..2 {
            let mut xp = x;
            xp[c] += h;
            let rp = f(xp);
            j[0][c] = (rp[0] - r[0]) / h;
            j[1][c] = (rp[1] - r[1]) / h;
        }
        let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
        x[0] -= (j[1][1] * r[0] - j[0][1] * r[1]) / det;
        x[1] -= (-j[1][0] * r[0] + j[0][0] * r[1]) / det;
        if r[0].abs() + r[1].abs() < 1e-13 {
            break;
        }
    }
    x
}

fn cylinder_volume(case: &str) -> Result<Vec<Check>, String> {
    let (r, l) = (1.0, 4.0);
    let exact = std::f64::consts::PI * r * r * l;
    let mut errs = Vec::new();
    for n in [16, 32] {
        let g = Grid::new(n, n / 2 + 1);
        let s = build(
            &Cylinder {
                radius: r,
                length: l,
            },
            g,
            &thirds(),
            Sides::None,
        )
        .map_err(|e| e.to_string())?;
        let v = crate::surface::enclosed_volume_grad(g, &s.x, crate::surface::centroid(&s.x))
            .0
            .abs();
        errs.push((v - exact).abs() / exact);
    }
    Ok(vec![Check::abs(
        case,
        "observed order of the volume error (n = 16 → 32)",
        2.0,
        (errs[0] / errs[1]).log2(),
        0.05,
    )])
}

fn force_gradient(case: &str) -> Result<Vec<Check>, String> {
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
    .map_err(|e| e.to_string())?;
    let mem = Membrane::new(
        &surf,
        Law::Miftahof(Miftahof::default()),
        1.0,
        0.0,
        [EndCondition::Clamped; 2],
        Pressure {
            law: PressureLaw::Adiabatic {
                p0: 2.0,
                v0: 100.0,
                gamma: 1.41,
            },
            ramp: 0.0,
        },
    );
    let x: Vec<V3> = surf
        .x
        .iter()
        .enumerate()
        .map(|(k, p)| {
            let (s, c) = ((k as f64 * 0.731).sin(), (k as f64 * 1.37).cos());
            [
                p[0] * (1.0 + 0.1 * s),
                p[1] * (1.0 + 0.1 * c),
                p[2] + 0.1 * (s - c),
            ]
        })
        .collect();
    let mut ws = Workspace::new(g);
    mem.forces(&x, None, 0.0, &mut ws);
    let pot = |x: &[V3]| mem.elastic_energy(x) + mem.pressure.potential(mem.volume(x));
    let fmax = ws
        .force
        .iter()
        .flat_map(|f| f.iter())
        .fold(0.0f64, |m, v| m.max(v.abs()));
    let h = 1e-6;
    let mut worst: f64 = 0.0;
    for k in 0..g.nodes() {
        if mem.is_constrained(k) {
            continue;
        }
        for d in 0..3 {
            let (mut xp, mut xm) = (x.clone(), x.clone());
            xp[k][d] += h;
            xm[k][d] -= h;
            let fd = -(pot(&xp) - pot(&xm)) / (2.0 * h);
            worst = worst.max((ws.force[k][d] - fd).abs() / fmax);
        }
    }
    Ok(vec![Check::abs(
        case,
        "max |f − f_FD| / max |f|",
        0.0,
        worst,
        1e-6,
    )])
}

fn sliding_tube(extra: &[&str]) -> Result<(Simulation, Scenario), String> {
    let mut o = vec!["boundary.start=slide", "boundary.end=slide"];
    o.extend_from_slice(extra);
    let scn = scenario(TUBE, &o)?;
    Ok((relax(&scn)?, scn))
}

fn closed_tube(case: &str) -> Result<Vec<Check>, String> {
    let (sim, scn) = sliding_tube(&[])?;
    let m = ring_stretch(&sim, sim.membrane.grid.n2 / 2);
    let exact = closed_tube_state(&scn.law(), sim.info.pressure, 0.0);
    Ok(vec![
        Check::abs(case, "λ_c at mid-length (n1 = 32)", exact[0], m[0], 2e-3),
        Check::abs(case, "λ_l at mid-length (n1 = 32)", exact[1], m[1], 2e-3),
    ])
}

fn neo_hookean_tube(case: &str) -> Result<Vec<Check>, String> {
    let p = format!("pressure.p_kpa={}", 0.323626 * 10.0 / 100.0);
    let (sim, _) = sliding_tube(&[
        "material.law=neo-hookean",
        "material.mu_h=10",
        "material.wrinkling=none",
        &p,
    ])?;
    let m = ring_stretch(&sim, sim.membrane.grid.n2 / 2);
    Ok(vec![Check::abs(
        case,
        "λθ at mid-length (n1 = 32)",
        1.1,
        m[0],
        3e-3,
    )])
}

/// A thin tube for the electrical cases: a cylinder of `radius` and `length` (cm) on an
/// 8 × (length/dz + 1) grid, and an isotropic local propagation operator of conductivity
/// `sigma` (mS) on it. Returns the grid, the node positions and the operator.
pub fn tube_operator(
    radius: f64,
    length: f64,
    dz: f64,
    sigma: f64,
) -> Result<(Grid, Vec<V3>, Propagation), String> {
    let n2 = (length / dz).round() as usize + 1;
    let grid = Grid::new(8, n2);
    let surf = build(&Cylinder { radius, length }, grid, &thirds(), Sides::None)
        .map_err(|e| e.to_string())?;
    let op = SurfaceDiffusion::new(
        grid,
        &surf.x,
        Conductivity {
            fibre: FibreDirection::Along,
            along: sigma,
            across: sigma,
        },
    );
    Ok((grid, surf.x, Propagation::Local(op)))
}

/// Speed of a Nagumo front (D = k = 1, a = 0.1) on a thin tube with spacing `dz` and step
/// `dt`, measured between t = 20 and 40.
pub fn nagumo_speed(dz: f64, dt: f64) -> Result<f64, String> {
    let len = 40.0;
    let (grid, x, op) = tube_operator(0.3, len, dz, 1.0)?;
    let n2 = grid.n2;
    let mut layer = Layer::new(
        "test",
        grid,
        Nagumo {
            p: NagumoParams { k: 1.0, a: 0.1 },
        },
        op,
    );
    let z: Vec<f64> = (0..n2).map(|j| x[grid.idx(0, j)][2]).collect();
    for (p, xk) in layer.phi.iter_mut().zip(&x) {
        *p = if xk[2] < 5.0 { 1.0 } else { 0.0 };
    }
    let front = |phi: &[f64]| -> f64 {
        let mean =
            |j: usize| (0..grid.n1).map(|i| phi[grid.idx(i, j)]).sum::<f64>() / grid.n1 as f64;
        for j in 0..grid.n2 - 1 {
            let (a, b) = (mean(j), mean(j + 1));
            if a >= 0.5 && b < 0.5 {
                return z[j] + (a - 0.5) / (a - b) * (z[j + 1] - z[j]);
            }
        }
        f64::NAN
    };
    let mut tissue = Tissue::new(vec![layer], vec![], dt, 0.9, 0.5);
    let (t1, t2) = (20.0, 40.0);
    let mut z1 = f64::NAN;
    while tissue.t < t2 - 1e-9 {
        tissue.step().map_err(|e| e.to_string())?;
        if (tissue.t - t1).abs() < 0.5 * dt {
            z1 = front(&tissue.layers[0].phi);
        }
    }
    Ok((front(&tissue.layers[0].phi) - z1) / (t2 - t1))
}

/// Conduction velocity (cm/s) of the smooth-muscle cell with parameters `p` on a cable: a
/// cylinder of radius 0.2 cm and length 20 cm, isotropic effective diffusivity `d_cm2_per_s`,
/// axial spacing `dz` (cm), step `dt` (ms), the train `stim` applied to the rings within
/// 4 cm of the start (a source must be about as wide as the front, several cm here),
/// propagation integrated with `scheme`. The
/// speed is the distance over the difference of the activation times (first crossing of
/// rest + 10 mV) of the rings at z = 8 and z = 16 cm. An error if the front does not reach
/// z = 16 cm within 4 s.
pub fn smooth_muscle_cable_cv(
    p: crate::electro::smooth_muscle::SmoothMuscleParams,
    d_cm2_per_s: f64,
    dz: f64,
    dt: f64,
    stim: crate::electro::single_cell::StimulusTrain,
    scheme: crate::electro::tissue::PropagationScheme,
) -> Result<f64, String> {
    use crate::electro::cell::CellModel;
    use crate::electro::smooth_muscle::SmoothMuscle;
    let len = 20.0;
    let d = d_cm2_per_s * 1e-3; // cm²/ms; with C_m the conductivity (mS) is D·C_m
    let (grid, x, op) = tube_operator(0.2, len, dz, d * p.c_m)?;
    let n2 = grid.n2;
    let model = SmoothMuscle::new(p)?;
    let rest = model.resting_state()[0];
    let layer = Layer::new("cable", grid, model, op);
    let nodes: Vec<usize> = (0..grid.nodes()).filter(|&k| x[k][2] < 4.0).collect();
    let pm = crate::electro::tissue::Pacemaker {
        layer: 0,
        nodes,
        train: stim,
    };
    let mut tissue = Tissue::new(vec![layer], vec![pm], dt, 0.9, rest + 10.0).with_scheme(scheme);
    let ring = |z: f64| (z / len * (n2 - 1) as f64).round() as usize;
    let (j1, j2) = (ring(8.0), ring(16.0));
    let (z1, z2) = (x[grid.idx(0, j1)][2], x[grid.idx(0, j2)][2]);
    while tissue.layers[0].act[grid.idx(0, j2)].is_nan() {
        if tissue.t > 4000.0 {
            return Err(format!(
                "no propagation to z = 16 cm within 4 s (D = {d_cm2_per_s} cm²/s, dz = {dz} cm)"
            ));
        }
        tissue.step().map_err(|e| e.to_string())?;
    }
    let act = &tissue.layers[0].act;
    let (t1, t2) = (act[grid.idx(0, j1)], act[grid.idx(0, j2)]);
    Ok((z2 - z1) / (t2 - t1) * 1e3)
}

/// The §5.2 tissue setting as the built-in `electromechanical` scenario has it: the cell
/// parameters, the effective along-fibre diffusivity of the circular layer (cm²/s,
/// σ_iσ_o/((σ_i + σ_o) C_m)) and the pacemaker impulse (one pulse of the first pacemaker,
/// from t = 10 ms).
pub fn section_5_2_setting() -> Result<
    (
        crate::electro::smooth_muscle::SmoothMuscleParams,
        f64,
        crate::electro::single_cell::StimulusTrain,
    ),
    String,
> {
    let scn = Scenario::builtin("electromechanical", &[]).map_err(|e| e.to_string())?;
    let e = scn
        .electro
        .as_ref()
        .ok_or("the electromechanical scenario has no [electro]")?;
    let p = e.smooth_muscle;
    let c = &e.circular;
    let sigma = c.sigma_i_along * c.sigma_o_along / (c.sigma_i_along + c.sigma_o_along);
    let d = sigma / p.c_m * 1e3; // mS/µF = 1/ms → cm²/ms; × 1e3 → cm²/s
    let pm = scn
        .pacemakers
        .first()
        .ok_or("the electromechanical scenario has no pacemaker")?;
    let stim = crate::electro::single_cell::StimulusTrain::single(
        pm.amplitude_ua_per_cm2,
        pm.duration_ms,
        10.0,
    );
    Ok((p, d, stim))
}

fn section_5_2_cable(case: &str) -> Result<Vec<Check>, String> {
    use crate::electro::single_cell::StimulusTrain;
    let (p, d, stim) = section_5_2_setting()?;
    let s = p.time_scale;
    use crate::electro::tissue::PropagationScheme::{Euler, Rkl1};
    let cv = |dz: f64| smooth_muscle_cable_cv(p, d, dz, 0.4, stim, Euler);
    let (coarse, fine) = (cv(0.5)?, cv(0.1)?);
    // The same cable unscaled, with s·D, dt/s and the impulse s·a × d/s: time × 1/s.
    let unscaled = crate::electro::smooth_muscle::SmoothMuscleParams {
        time_scale: 1.0,
        ..p
    };
    let one = smooth_muscle_cable_cv(
        unscaled,
        s * d,
        0.5,
        0.4 / s,
        StimulusTrain::single(s * stim.amplitude, stim.duration / s, stim.start / s),
        Euler,
    )?;
    // The scenarios' propagation: one RKL1 super-step per 0.4 ms, against the time-converged
    // Euler cable (dt 0.05 ms, one sub-step).
    let rkl = smooth_muscle_cable_cv(p, d, 0.5, 0.4, stim, Rkl1)?;
    let converged = smooth_muscle_cable_cv(p, d, 0.5, 0.05, stim, Euler)?;
    Ok(vec![
        Check::rel(
            case,
            "CV (dz 0.5) vs unscaled CV(s·D)/s, cm/s",
            one / s,
            coarse,
            1e-9,
        ),
        Check::rel(case, "CV at dz 0.5 vs dz 0.1 cm, cm/s", fine, coarse, 5e-2),
        Check::rel(
            case,
            "CV (dz 0.5), RKL1 at dt 0.4 vs Euler at dt 0.05 ms",
            converged,
            rkl,
            7e-2,
        ),
        Check::rel(
            case,
            "CV at dz 0.1 vs the paper's ≈ 12 cm/s",
            12.0,
            fine,
            0.15,
        ),
    ])
}

fn nagumo_front(case: &str) -> Result<Vec<Check>, String> {
    let exact = 2f64.sqrt() * (0.5 - 0.1);
    Ok(vec![Check::rel(
        case,
        "front speed (dz = 0.2, dt = 0.01)",
        exact,
        nagumo_speed(0.2, 0.01)?,
        1e-2,
    )])
}

/// Conduction velocity (m/s) of the built-in `cable-hh1952` tube between its probes at 2 and
/// 4 cm, with spacing `dz` (cm) and step `dt` (ms).
pub fn hh1952_cv(dz: f64, dt: f64) -> Result<f64, String> {
    let along = format!("grid.along={}", (6.0 / dz).round() as usize + 1);
    let dt = format!("electro.dt_ms={dt}");
    let scn = Scenario::builtin("cable-hh1952", &[along, dt]).map_err(|e| e.to_string())?;
    let scn = scn.resolved().map_err(|e| e.to_string())?;
    let surf = scn.reference_surface().map_err(|e| e.to_string())?;
    let mut tissue = scn.tissue(&surf, &surf.x).map_err(|e| e.to_string())?;
    let probes = scn.probe_nodes(&surf).map_err(|e| e.to_string())?;
    let t_end = scn.time.t_end_s * crate::units::SECOND;
    while tissue.t < t_end - 1e-9 {
        tissue.step().map_err(|e| e.to_string())?;
    }
    let act = |name: &str| -> Result<f64, String> {
        let k = probes
            .iter()
            .find(|p| p.0 == name)
            .ok_or(format!("no probe {name}"))?
            .1;
        let a = tissue.layers[0].act[k];
        if a.is_nan() {
            Err(format!("probe {name} never activated"))
        } else {
            Ok(a)
        }
    };
    // cm/ms = 10 m/s.
    Ok(2.0 / (act("z4cm")? - act("z2cm")?) * 10.0)
}

fn hh1952_cable(case: &str) -> Result<Vec<Check>, String> {
    Ok(vec![Check::rel(
        case,
        "conduction velocity, m/s (dz = 0.02 cm, dt = 0.01 ms)",
        18.8,
        hh1952_cv(0.02, 0.01)?,
        2e-2,
    )])
}

fn nonlocal_fft(case: &str) -> Result<Vec<Check>, String> {
    use crate::electro::nonlocal::{NonlocalOperator, NonlocalParams};
    // Unequal anisotropy ratios (μ = 2.5 around, 1 along): a non-trivial remainder.
    let p = NonlocalParams {
        n1: 16,
        n2: 13,
        h1: 0.3,
        h2: 0.4,
        sigma_i: [2e-5, 2e-4],
        sigma_o: [5e-5, 2e-4],
    };
    let mut op = NonlocalOperator::new(&p)?;
    let n = p.n1 * p.n2;
    let psi: Vec<f64> = (0..n)
        .map(|k| (k as f64 * 0.77).cos() + 0.3 * (k as f64 * 0.131).sin())
        .collect();
    let (mut fast, mut direct) = (vec![0.0; n], vec![0.0; n]);
    op.apply_nonlocal(&psi, &mut fast);
    op.apply_nonlocal_direct(&psi, &mut direct);
    let scale = direct.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let err = fast
        .iter()
        .zip(&direct)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()))
        / scale;
    Ok(vec![
        Check::abs(
            case,
            "max |N ψ (FFT/DCT) − N ψ (direct sum)| / max |N ψ|",
            0.0,
            err,
            1e-12,
        ),
        Check::at_least(
            case,
            "max |N ψ| > 0 (the remainder is not trivial)",
            1e-12,
            scale,
        ),
    ])
}

/// Run the viscous stepper on the inflated 16 × 31 clamped tube (adiabatic lumen, k = 20
/// mN·s/cm) with a prescribed active pulse on the middle third for `t_end` ms in `n` steps.
/// Returns `(ΔE, W_active, D, ΔV)` (mN·cm, mN·cm, mN·cm, cm³).
pub fn energy_balance(n: usize, t_end: f64) -> Result<(f64, f64, f64, f64), String> {
    let scn = scenario(TUBE, &["grid.around=16", "grid.along=31"])?;
    let mut sim = relax(&scn)?;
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
    if sim.dt > 0.8 * limit {
        return Err(format!("dt {} above 0.8 × the limit {}", sim.dt, limit));
    }
    let g = sim.membrane.grid;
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
    sim.membrane.active = Some(pulse(0.0));
    sim.reevaluate();
    let e0 = sim.energy().total();
    for s in 0..n {
        let next = pulse((s + 1) as f64 * sim.dt);
        sim.step_with_active(&next).map_err(|e| e.to_string())?;
    }
    Ok((
        sim.energy().total() - e0,
        sim.budget.active_work,
        sim.budget.dissipation,
        sim.info.volume - v,
    ))
}

fn energy_balance_case(case: &str) -> Result<Vec<Check>, String> {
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
pub fn viscous_contraction() -> Result<(f64, [f64; 2], [f64; 2], usize), String> {
    let ta = crate::mechanics::ActiveLaw::default().tension(0.6);
    let scn = scenario(
        TUBE,
        &[
            "boundary.start=slide",
            "boundary.end=slide",
            "material.k_mn_s_per_cm=1.0",
        ],
    )?;
    let inflated = relax(&scn)?;
    let n = inflated.membrane.grid.nodes();
    let (resolved, _, mut stat) = setup(&scn).map_err(|e| e.to_string())?;
    stat.x = inflated.x.clone();
    stat.membrane.active = Some(vec![[ta, 0.0]; n]);
    stat.t = stat.membrane.pressure.ramp;
    stat.reevaluate();
    loop {
        stat.step().map_err(|e| e.to_string())?;
        if stat.steps % 10 == 0 && stat.update_residual() < resolved.time.tolerance {
            break;
        }
        if stat.steps >= resolved.time.max_steps {
            return Err("static contraction did not converge".into());
        }
    }
    let mut dynm = inflated;
    dynm.membrane.pressure.ramp = 0.0;
    dynm.membrane.active = Some(vec![[ta, 0.0]; n]);
    dynm.auto_safety = Some(0.8);
    dynm.set_mode(Mode::Viscous);
    let mut steps = 0;
    loop {
        dynm.step().map_err(|e| e.to_string())?;
        steps += 1;
        if steps % 50 == 0 && dynm.update_residual() < 1e-8 && dynm.kinetic < 1e-14 {
            break;
        }
        if steps > 100_000 {
            return Err(format!("no rest: residual {}", dynm.residual));
        }
    }
    let dx = dynm
        .x
        .iter()
        .zip(&stat.x)
        .map(|(a, b)| crate::vec3::norm(crate::vec3::sub(*a, *b)))
        .fold(0.0, f64::max);
    let m = ring_stretch(&dynm, dynm.membrane.grid.n2 / 2);
    let exact = closed_tube_state(&scn.law(), dynm.info.pressure, ta);
    Ok((dx, m, exact, steps))
}

fn uniform_contraction(case: &str) -> Result<Vec<Check>, String> {
    let (dx, m, exact, _) = viscous_contraction()?;
    Ok(vec![
        Check::abs(case, "max |x_viscous − x_relaxed| (cm)", 0.0, dx, 1e-6),
        Check::abs(case, "λ_c at mid-length", exact[0], m[0], 2e-3),
        Check::abs(case, "λ_l at mid-length", exact[1], m[1], 2e-3),
    ])
}

/// A small coupled tube (R = 1 cm, 6 cm, 16 × 31, adiabatic lumen): one pacemaker on each
/// layer at mid-length, two pulses of 30 µA/cm² × 5 ms, 0.3 s.
pub fn small_coupled(extra: &[&str]) -> Result<Scenario, String> {
    scenario(
        r#"
name = "coupled-tube"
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
"#,
        extra,
    )
}

/// Inflate and run a coupled scenario to its end time (no output); returns the model.
pub fn run_coupled(scn: &Scenario) -> Result<Electromechanics, String> {
    let mut s = setup_coupled(scn, &mut Silent).map_err(|e| format!("{e:?}"))?;
    let t_end = s.resolved.time.t_end_s * crate::units::SECOND;
    while s.em.t() < t_end - 1e-9 {
        s.em.step().map_err(|e| e.to_string())?;
    }
    Ok(s.em)
}

fn max_dx(a: &[V3], b: &[V3]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| crate::vec3::norm(crate::vec3::sub(*p, *q)))
        .fold(0.0, f64::max)
}

/// Positions per level, volumes per level (cm³), largest active forces of the finest level.
pub type Refinement = (Vec<Vec<V3>>, Vec<f64>, [f64; 2]);

/// The coupled tube at electrical steps 0.1, 0.05, 0.025 ms (mechanics 2×): the positions
/// and volumes at 0.3 s, and the largest active force of the finest run.
pub fn coupled_refinement() -> Result<Refinement, String> {
    let mut xs = Vec::new();
    let mut vols = Vec::new();
    let mut ta = [0.0; 2];
    for (dt_ep, dt_s) in [(0.1, "2e-4"), (0.05, "1e-4"), (0.025, "5e-5")] {
        let scn = small_coupled(&[
            &format!("electro.dt_ms={dt_ep}"),
            &format!("time.dt_s={dt_s}"),
        ])?;
        let em = run_coupled(&scn)?;
        xs.push(em.sim.x.clone());
        vols.push(em.sim.info.volume);
        ta = em.max_active;
    }
    Ok((xs, vols, ta))
}

fn time_refinement(case: &str) -> Result<Vec<Check>, String> {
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

fn serial_parallel(case: &str) -> Result<Vec<Check>, String> {
    let scn = small_coupled(&["time.t_end_s=0.03"])?;
    let run = |threads: usize| -> Result<(Vec<V3>, Vec<f64>), String> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| e.to_string())?;
        pool.install(|| {
            let em = run_coupled(&scn)?;
            Ok((em.sim.x.clone(), em.tissue.layers[0].phi.clone()))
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
