//! Quick cases of the electrical model, and the reference problems they run.

use super::fixtures::{relative_max_difference, tube_operator};
use super::Check;
use crate::electro::nagumo::{Nagumo, NagumoParams};
use crate::electro::{Layer, LayerKind, Tissue};
use crate::scenario::Scenario;

/// Speed of a Nagumo front (D = k = 1, a = 0.1) on a thin tube with spacing `dz` and step
/// `dt`, measured between t = 20 and 40 (explicit Euler sub-steps).
pub(crate) fn nagumo_speed(dz: f64, dt: f64) -> Result<f64, String> {
    nagumo_speed_with(dz, dt, crate::electro::PropagationScheme::Euler)
}

/// [`nagumo_speed`] with the propagation integrated by `scheme`.
pub(crate) fn nagumo_speed_with(
    dz: f64,
    dt: f64,
    scheme: crate::electro::PropagationScheme,
) -> Result<f64, String> {
    nagumo_speed_split(dz, dt, scheme, crate::electro::Splitting::Godunov)
}

/// [`nagumo_speed_with`] with reaction and propagation composed by `splitting`.
pub(crate) fn nagumo_speed_split(
    dz: f64,
    dt: f64,
    scheme: crate::electro::PropagationScheme,
    splitting: crate::electro::Splitting,
) -> Result<f64, String> {
    let len = 40.0;
    let (grid, x, op) = tube_operator(0.3, len, dz, 1.0)?;
    let n2 = grid.n2;
    let mut layer = Layer::new(
        LayerKind::Circular,
        grid,
        Nagumo {
            p: NagumoParams { k: 1.0, a: 0.1 },
        },
        op,
    );
    let z: Vec<f64> = (0..n2).map(|j| x[grid.idx(0, j)][2]).collect();
    let phi0: Vec<f64> = x
        .iter()
        .map(|xk| if xk[2] < 5.0 { 1.0 } else { 0.0 })
        .collect();
    layer.set_phi(&phi0);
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
    let mut tissue = Tissue::new(vec![layer], vec![], dt, 0.9, 0.5)
        .with_scheme(scheme)
        .with_splitting(splitting);
    let (t1, t2) = (20.0, 40.0);
    let mut z1 = f64::NAN;
    while tissue.time() < t2 - 1e-9 {
        tissue.step().map_err(|e| e.to_string())?;
        if (tissue.time() - t1).abs() < 0.5 * dt {
            z1 = front(tissue.layers()[0].phi());
        }
    }
    Ok((front(tissue.layers()[0].phi()) - z1) / (t2 - t1))
}

/// Conduction velocity (cm/s) of the smooth-muscle cell with parameters `p` on a cable: a
/// cylinder of radius 0.2 cm and length 20 cm, isotropic effective diffusivity `d_cm2_per_s`,
/// axial spacing `dz` (cm), step `dt` (ms), the train `stim` applied to the rings within
/// 4 cm of the start (a source must be about as wide as the front, several cm here),
/// propagation integrated with `scheme`. The
/// speed is the distance over the difference of the activation times (first crossing of
/// rest + 10 mV) of the rings at z = 8 and z = 16 cm. An error if the front does not reach
/// z = 16 cm within 4 s.
#[cfg(test)]
pub(crate) fn smooth_muscle_cable_cv(
    p: crate::electro::smooth_muscle::SmoothMuscleParams,
    d_cm2_per_s: f64,
    dz: f64,
    dt: f64,
    stim: crate::electro::single_cell::StimulusTrain,
    scheme: crate::electro::PropagationScheme,
) -> Result<f64, String> {
    smooth_muscle_cable_cv_split(p, d_cm2_per_s, dz, dt, stim, scheme, Default::default())
}

/// [`smooth_muscle_cable_cv`] with reaction and propagation composed by `splitting`.
pub(crate) fn smooth_muscle_cable_cv_split(
    p: crate::electro::smooth_muscle::SmoothMuscleParams,
    d_cm2_per_s: f64,
    dz: f64,
    dt: f64,
    stim: crate::electro::single_cell::StimulusTrain,
    scheme: crate::electro::PropagationScheme,
    splitting: crate::electro::Splitting,
) -> Result<f64, String> {
    let cable = Cable {
        length: 20.0,
        source: 4.0,
        z1: 8.0,
        z2: 16.0,
        t_max_ms: 4000.0,
    };
    cable_cv(&cable, p, d_cm2_per_s, dz, dt, stim, scheme, splitting)
}

/// A cable for [`cable_cv`]: radius 0.2 cm, `length` (cm), the train applied to the rings
/// within `source` cm of the start, the speed measured between the rings at `z1` and `z2`,
/// an error if `z2` is not reached within `t_max_ms`.
pub(crate) struct Cable {
    pub length: f64,
    pub source: f64,
    pub z1: f64,
    pub z2: f64,
    pub t_max_ms: f64,
}

/// Conduction velocity (cm/s) of the smooth-muscle cell on `cable`
/// ([`crate::electro::cable::front`], activation at rest + 10 mV, tabulated rates).
#[allow(clippy::too_many_arguments)]
pub(crate) fn cable_cv(
    cable: &Cable,
    p: crate::electro::smooth_muscle::SmoothMuscleParams,
    d_cm2_per_s: f64,
    dz: f64,
    dt: f64,
    stim: crate::electro::single_cell::StimulusTrain,
    scheme: crate::electro::PropagationScheme,
    splitting: crate::electro::Splitting,
) -> Result<f64, String> {
    use crate::electro::cable::{front, CableNumerics, Front};
    use crate::electro::cell::CellModel;
    use crate::electro::smooth_muscle::SmoothMuscle;
    let d = d_cm2_per_s * 1e-3; // cm²/ms; with C_m the conductivity (mS) is D·C_m
    let model = SmoothMuscle::new(p).map_err(|e| e.to_string())?;
    let rest = model.resting_state()[0];
    let spec = crate::electro::cable::Cable {
        length_cm: cable.length,
        source_cm: cable.source,
        z1_cm: cable.z1,
        z2_cm: cable.z2,
        t_max_ms: cable.t_max_ms,
    };
    let num = CableNumerics {
        dt_ms: dt,
        scheme,
        splitting,
        lookup_tables: true,
        threshold: rest + 10.0,
    };
    match front(&spec, model, d * p.c_m, dz, stim, &num).map_err(|e| e.to_string())? {
        Front::Speed(v) => Ok(v),
        Front::Failed { reached_cm, at_ms } => Err(format!(
            "no propagation to z = {} cm (D = {d_cm2_per_s} cm²/s, dz = {dz} cm): the front reached {reached_cm:.2} cm and was given up at {at_ms:.0} ms",
            cable.z2
        )),
    }
}

/// The physiological setting of the calibrated cell (time scale 1, D = 0.1 cm²/s) on a 1.5 cm
/// cable: the calibrated impulse (30 µA/cm² for 5 ms) on the first 0.2 cm, the speed between
/// 0.5 and 1.0 cm.
#[cfg(test)]
pub(crate) fn physiological_cable_cv(
    dz: f64,
    dt: f64,
    scheme: crate::electro::PropagationScheme,
    splitting: crate::electro::Splitting,
) -> Result<f64, String> {
    let cable = Cable {
        length: 1.5,
        source: 0.2,
        z1: 0.5,
        z2: 1.0,
        t_max_ms: 3000.0,
    };
    let p = crate::electro::smooth_muscle::SmoothMuscleParams::default();
    let stim = crate::electro::single_cell::StimulusTrain::single(30.0, 5.0, 1.0);
    cable_cv(&cable, p, 0.1, dz, dt, stim, scheme, splitting)
}

/// The §5.2 tissue setting as the built-in `electromechanical` scenario has it: the cell
/// parameters, the effective along-fibre diffusivity of the circular layer (cm²/s,
/// σ_iσ_o/((σ_i + σ_o) C_m)) and the pacemaker impulse (one pulse of the first pacemaker,
/// from t = 10 ms).
pub(crate) fn section_5_2_setting() -> Result<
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

pub(super) fn section_5_2_cable(case: &str) -> Result<Vec<Check>, String> {
    use crate::electro::single_cell::StimulusTrain;
    use crate::electro::PropagationScheme::{CrankNicolson, Euler};
    use crate::electro::Splitting::{Godunov, Strang};
    let (p, d, stim) = section_5_2_setting()?;
    let s = p.time_scale;
    // The scenarios' integration: Crank–Nicolson propagation, Strang splitting.
    let cv =
        |dz: f64, dt: f64| smooth_muscle_cable_cv_split(p, d, dz, dt, stim, CrankNicolson, Strang);
    let (coarse, fine) = (cv(0.5, 0.4)?, cv(0.1, 0.4)?);
    // The same cable unscaled, with s·D, dt/s and the impulse s·a × d/s: time × 1/s (exact
    // with explicit sub-steps, whose count scales with the step).
    let unscaled = crate::electro::smooth_muscle::SmoothMuscleParams {
        time_scale: 1.0,
        ..p
    };
    let one = smooth_muscle_cable_cv_split(
        unscaled,
        s * d,
        0.5,
        0.4 / s,
        StimulusTrain::single(s * stim.amplitude, stim.duration / s, stim.start / s),
        Euler,
        Godunov,
    )?;
    let scaled = smooth_muscle_cable_cv_split(p, d, 0.5, 0.4, stim, Euler, Godunov)?;
    // Second order in dt: the Richardson value of dt 0.2 and 0.1 ms against dt 0.4.
    let (half, quarter) = (cv(0.5, 0.2)?, cv(0.5, 0.1)?);
    let richardson = quarter + (quarter - half) / 3.0;
    let order = ((half - coarse) / (quarter - half)).log2();
    Ok(vec![
        Check::rel(
            case,
            "CV (dz 0.5, Euler sub-steps) vs unscaled CV(s·D)/s, cm/s",
            one / s,
            scaled,
            1e-9,
        ),
        Check::rel(case, "CV at dz 0.5 vs dz 0.1 cm, cm/s", fine, coarse, 5e-2),
        Check::rel(
            case,
            "CV (dz 0.5) at dt 0.4 ms vs its dt → 0 (Richardson, dt 0.2/0.1), cm/s",
            richardson,
            coarse,
            3e-3,
        ),
        Check::within(
            case,
            "observed order in dt (dt 0.4/0.2/0.1 ms; formal 2)",
            1.7,
            2.5,
            order,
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

pub(super) fn nagumo_front(case: &str) -> Result<Vec<Check>, String> {
    use crate::electro::PropagationScheme::CrankNicolson;
    use crate::electro::Splitting::Strang;
    let exact = 2f64.sqrt() * (0.5 - 0.1);
    // Crank–Nicolson with Strang splitting: second order in dt (at dz 0.2) and in dz (at a
    // dt whose error is far below the spatial one), both from three levels (the measured
    // speed's dz → 0 limit is 3e-4 below the exact one: the front is measured at finite time).
    let c = |dz: f64, dt: f64| nagumo_speed_split(dz, dt, CrankNicolson, Strang);
    let (t1, t2, t3) = (c(0.2, 0.2)?, c(0.2, 0.1)?, c(0.2, 0.05)?);
    let order_t = ((t2 - t1) / (t3 - t2)).log2();
    let (x1, x2, x3) = (c(0.4, 0.025)?, c(0.2, 0.025)?, c(0.1, 0.025)?);
    let order_x = ((x2 - x1) / (x3 - x2)).log2();
    Ok(vec![
        Check::rel(
            case,
            "front speed (dz = 0.2, dt = 0.01, explicit sub-steps)",
            exact,
            nagumo_speed(0.2, 0.01)?,
            1e-2,
        ),
        Check::rel(
            case,
            "front speed (dz = 0.1, dt = 0.025, Crank–Nicolson + Strang)",
            exact,
            x3,
            1e-3,
        ),
        Check::within(
            case,
            "observed order in dt (dz 0.2, dt 0.2/0.1/0.05; formal 2)",
            1.7,
            2.6,
            order_t,
        ),
        Check::within(
            case,
            "observed order in dz (dt 0.025, dz 0.4/0.2/0.1; formal 2)",
            1.7,
            2.6,
            order_x,
        ),
    ])
}

/// Conduction velocity (m/s) of the built-in `cable-hh1952` tube between its probes at 2 and
/// 4 cm, with spacing `dz` (cm) and step `dt` (ms).
pub(crate) fn hh1952_cv(dz: f64, dt: f64) -> Result<f64, String> {
    hh1952_cv_with(dz, dt, &[])
}

/// [`hh1952_cv`] with more `key=value` overrides of the scenario.
pub(crate) fn hh1952_cv_with(dz: f64, dt: f64, extra: &[&str]) -> Result<f64, String> {
    let mut set = vec![
        format!("grid.along={}", (6.0 / dz).round() as usize + 1),
        format!("electro.dt_ms={dt}"),
    ];
    set.extend(extra.iter().map(|s| s.to_string()));
    let scn = Scenario::builtin("cable-hh1952", &set).map_err(|e| e.to_string())?;
    let scn = scn.resolved().map_err(|e| e.to_string())?;
    let surf = scn.reference_surface().map_err(|e| e.to_string())?;
    let mut tissue = scn.tissue(&surf, &surf.x).map_err(|e| e.to_string())?;
    let probes = scn.probe_sites(&surf).map_err(|e| e.to_string())?;
    let t_end = scn.time.t_end_s * crate::units::SECOND;
    while tissue.time() < t_end - 1e-9 {
        tissue.step().map_err(|e| e.to_string())?;
    }
    let act = |name: &str| -> Result<f64, String> {
        let k = probes
            .iter()
            .find(|p| p.0 == name)
            .ok_or(format!("no probe {name}"))?
            .1
            .electrical;
        let a = tissue.layers()[0].activation_times()[k];
        if a.is_nan() {
            Err(format!("probe {name} never activated"))
        } else {
            Ok(a)
        }
    };
    // cm/ms = 10 m/s.
    Ok(2.0 / (act("z4cm")? - act("z2cm")?) * 10.0)
}

/// The converged conduction velocity of the HH-1952 cable model (m/s): NEURON 9.0.2,
/// Crank–Nicolson (`secondorder = 2`), 600 segments, dt → 0, on the matched cable (a = 238
/// µm, Ri = 35.4 Ω·cm, 18.5 °C); gastrosim's own Richardson value agrees to 0.02 %
/// (`docs/verification.md`).
pub(crate) const HH1952_CONVERGED_CV: f64 = 18.734;

pub(super) fn hh1952_cable(case: &str) -> Result<Vec<Check>, String> {
    let exact_rates = hh1952_cv_with(0.02, 0.005, &["electro.lookup_tables=false"])?;
    let cv = hh1952_cv(0.02, 0.005)?;
    Ok(vec![
        Check::rel(
            case,
            "CV, m/s (the scenario: dz 0.02 cm, dt 0.005 ms) vs the converged 18.734",
            HH1952_CONVERGED_CV,
            cv,
            1e-3,
        ),
        Check::rel(
            case,
            "CV with rate lookup tables vs exact rates, m/s",
            exact_rates,
            cv,
            1e-4,
        ),
        Check::rel(
            case,
            "CV vs the published 18.8 m/s (Hodgkin & Huxley 1952)",
            18.8,
            cv,
            1e-2,
        ),
    ])
}

pub(super) fn nonlocal_fft(case: &str) -> Result<Vec<Check>, String> {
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
    let mut op = NonlocalOperator::new(&p).map_err(|e| e.to_string())?;
    let n = p.n1 * p.n2;
    let psi: Vec<f64> = (0..n)
        .map(|k| (k as f64 * 0.77).cos() + 0.3 * (k as f64 * 0.131).sin())
        .collect();
    let (mut fast, mut direct) = (vec![0.0; n], vec![0.0; n]);
    op.apply_nonlocal(&psi, &mut fast);
    op.apply_nonlocal_direct(&psi, &mut direct);
    let scale = direct.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let err = relative_max_difference(&fast, &direct, &direct);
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

/// The slow-wave cell (`aliev2000`, the default ICC set): its frequency is the gastric one it
/// was fitted to, its span is the independent integration's (scipy LSODA, rtol 1e-11:
/// −72.950 … −22.050 mV), and its phase after ten cycles converges at second order in dt.
pub(super) fn slow_wave_cell(case: &str) -> Result<Vec<Check>, String> {
    use crate::electro::aliev2000::{Aliev2000, Aliev2000Params};
    let m = Aliev2000::new(Aliev2000Params::default()).map_err(|e| e.to_string())?;
    let run = |dt: f64| {
        m.free_oscillation(dt, 12)
            .ok_or(format!("no oscillation at dt {dt} ms"))
    };
    let o = run(1.0)?;
    let phase = |dt: f64| run(dt).map(|o| o.after_ten_cycles_ms);
    let (p40, p20, p10, p_ref) = (phase(40.0)?, phase(20.0)?, phase(10.0)?, phase(0.25)?);
    let order = |a: f64, b: f64| ((a - p_ref).abs() / (b - p_ref).abs()).log2();
    Ok(vec![
        Check::abs(
            case,
            "frequency at dt 1 ms (cycles/min)",
            2.83,
            60_000.0 / o.period_ms,
            0.005,
        ),
        Check::abs(case, "lowest φ of the cycle (mV)", -72.950, o.phi_min, 0.02),
        Check::abs(
            case,
            "highest φ of the cycle (mV)",
            -22.050,
            o.phi_max,
            0.02,
        ),
        Check::within(
            case,
            "observed order of the phase after ten cycles, dt 40 → 20 ms",
            1.8,
            2.2,
            order(p40, p20),
        ),
        Check::within(
            case,
            "observed order of the phase after ten cycles, dt 20 → 10 ms",
            1.8,
            2.2,
            order(p20, p10),
        ),
    ])
}

/// The slow-wave tissue (`docs/model.md`, "The ICC network and its coupling", "Regional cell
/// kinetics and conductivity"): on a tube of 8 × 41 nodes, (1) uncoupled ICC oscillators with
/// a rate factor of ½ have twice the period of the free cell at half the step; (2) an ICC
/// network with a pacemaker (the first 5 rings at rate 1, the rest at 0.8) coupled to an
/// excitable muscle layer entrains to the pacemaker's period within 15 cycles, and the muscle
/// follows it; (3) the coupling keeps the charge Σ C φ.
pub(super) fn slow_wave_tissue(case: &str) -> Result<Vec<Check>, String> {
    use super::fixtures::{slow_wave_tube, SLOW_WAVE_DT};
    use crate::electro::aliev2000::{Aliev2000, Aliev2000Params};
    use crate::electro::LayerKind;
    let icc = Aliev2000Params::default();
    let cycle = 60_000.0 / 2.83;
    let run = |t: &mut crate::electro::Tissue<crate::electro::Cell>, until: f64| {
        while t.time() < until {
            t.step().map_err(|e| e.to_string())?;
        }
        Ok::<(), String>(())
    };
    // (1) The rate factor.
    let mut t = slow_wave_tube(&[(LayerKind::Icc, icc)], 1e-12);
    let n = t.layers()[0].phi().len();
    t.layers_mut()[0].set_rate(&(0..n / 2).collect::<Vec<_>>(), 0.5);
    run(&mut t, 9.0 * cycle)?;
    let cell = Aliev2000::new(icc).map_err(|e| e.to_string())?;
    let free = cell
        .free_oscillation(0.5 * SLOW_WAVE_DT, 12)
        .ok_or("the free cell does not oscillate")?
        .period_ms;
    let slow = t.layers()[0]
        .latest_period(0)
        .ok_or("no second activation")?;
    // (2) Entrainment.
    let smc = Aliev2000Params::smooth_muscle();
    let mut t = slow_wave_tube(&[(LayerKind::Icc, icc), (LayerKind::Circular, smc)], 1e-4)
        .with_coupling(&[(0, 1, 0.01)]);
    let g = t.layers()[0].grid();
    let distal: Vec<usize> = (g.idx(0, 5)..g.nodes()).collect();
    t.layers_mut()[0].set_rate(&distal, 0.8);
    run(&mut t, 15.0 * cycle)?;
    let (i, m) = (&t.layers()[0], &t.layers()[1]);
    let far = g.nodes() - 1;
    let p0 = i.latest_period(0).ok_or("the pacemaker did not cycle")?;
    let p_far = i.latest_period(far).ok_or("the far end did not cycle")?;
    let m_far = m.latest_period(far).ok_or("the muscle did not cycle")?;
    // (3) The coupling's charge over one step of every length it uses.
    let mut c = crate::electro::coupling::LayerCoupling::new(&[1.0, 2.0], &[(0, 1, 0.3)]);
    c.prepare(600.0);
    let (mut a, mut b) = (vec![-70.0, 5.0], vec![-20.0, -40.0]);
    let q0: f64 = (0..2).map(|k| a[k] + 2.0 * b[k]).sum();
    c.apply(600.0, &mut [&mut a, &mut b]);
    let q1: f64 = (0..2).map(|k| a[k] + 2.0 * b[k]).sum();
    Ok(vec![
        Check::rel(
            case,
            "period at rate ½ over twice the free cell's at dt/2",
            2.0 * free,
            slow,
            1e-4,
        ),
        Check::rel(
            case,
            "entrained: far-end ICC period over the pacemaker's (15 cycles)",
            p0,
            p_far,
            2e-3,
        ),
        Check::rel(
            case,
            "muscle period over the ICC's at the far end",
            p_far,
            m_far,
            1e-3,
        ),
        Check::abs(
            case,
            "activations, muscle − ICC at the far end",
            0.0,
            f64::from(m.activation_counts()[far]) - f64::from(i.activation_counts()[far]),
            0.0,
        ),
        Check::rel(
            case,
            "coupling over 600 ms: Σ C φ after (nC/cm²)",
            q0,
            q1,
            1e-13,
        ),
    ])
}

/// Extracellular potentials (`electro/extracellular.rs`): a uniform membrane current on a
/// cylinder seen from the middle of its axis against the exact `κ R I asinh(L/2R)/σ_b`, and
/// the observed order of that error under refinement.
pub(super) fn extracellular_cylinder(case: &str) -> Result<Vec<Check>, String> {
    use crate::electro::extracellular::ExtracellularWeights;
    use crate::geometry::{Cylinder, SurfaceMap};
    use crate::grid::Grid;
    let (r, len, sigma, kappa): (f64, f64, f64, f64) = (1.0, 4.0, 2.0, 3.0);
    let exact = kappa * r * (len / (2.0 * r)).asinh() / sigma;
    let mut got = Vec::new();
    for n in [16usize, 32] {
        let g = Grid::new(4 * n, 4 * n + 1);
        let x = Cylinder::new(r, len)
            .surface(g)
            .map_err(|e| e.to_string())?
            .x;
        let w = ExtracellularWeights::new(g, &x, &[[0.0, 0.0, 0.5 * len]], sigma, kappa);
        let mut out = [0.0];
        w.potentials(&vec![1.0; g.nodes()], &mut out);
        got.push(out[0]);
    }
    let order = ((got[0] - exact) / (got[1] - exact)).abs().log2();
    Ok(vec![
        Check::rel(
            case,
            "axis potential (mV), 128 × 129 nodes",
            exact,
            got[1],
            2e-3,
        ),
        Check::within(case, "observed order of its error", 1.8, 2.3, order),
    ])
}
