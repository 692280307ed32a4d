//! The phases of each kind of run, each one model on the one time loop with its writers
//! (concluded in [`super::conclusion`]).

use super::conclusion::{Conclusion, Sections};
use super::messages::{describe, step_too_large, Context, Describe, Phase};
use super::session::Session;
use super::{RunError, RunOutcome};
use crate::electro::{Cell, CellModel, PropagationScheme, Tissue};
use crate::geometry::ReferenceSurface;
use crate::mechanics::{MechanicsError, MembraneStepper, Mode, Pressure, PressureLaw};
use crate::model::{
    mechanics_fields, CouplingError, CouplingParams, Electromechanics, Field, FrozenElectro,
    MechanicsModel, Model, ProbeSite,
};
use crate::output::summary::{electro_summary, CouplingSummary};
use crate::output::{write_atomic, OutputError};
use crate::scenario::{PressureKind, Scenario};
use crate::simulation::{
    Callback, Clock, Control, Goal, Interrupt, Limit, Next, Observer, Outcome, ProgressReporter,
    Schedule, Simulation, Status, Stopped,
};
use crate::state::State;
use crate::units;
use crate::writers::{
    write_maps, ElectrodeWriter, EnvelopeRecorder, FrameWriter, MapsWriter, ProbeWriter,
    RegionsWriter,
};
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

/// How often the progress is reported (s of wall time).
const PROGRESS_EVERY_S: f64 = 0.25;

/// A relaxation's stop: every 10 steps (and at the start) the equilibrium residual is
/// recomputed; once the pressure ramp is over and it is below the tolerance, the run is
/// complete.
struct Equilibrium {
    tolerance: f64,
    ramp: f64,
}

impl Equilibrium {
    fn check(&self, m: &mut MechanicsModel) -> Control {
        let r = m.update_residual();
        if m.time() >= self.ramp && r < self.tolerance {
            Control::Stop(Stopped::complete())
        } else {
            Control::Continue
        }
    }
}

impl Callback<MechanicsModel> for Equilibrium {
    fn call(&mut self, m: &mut MechanicsModel, _c: &Clock, _at: f64) -> Next {
        Ok(self.check(m))
    }
}

/// The loop of a relaxation or a dynamic run, with its stop rules (the end time, the step
/// limit, and a relaxation's equilibrium) and no outputs.
pub(super) fn mechanics_loop<'a>(
    resolved: &Scenario,
    stepper: MembraneStepper,
    surf: &ReferenceSurface,
) -> Simulation<'a, MechanicsModel> {
    let t = &resolved.time;
    let (t_end_s, tolerance, max_steps) = (t.t_end_s, t.tolerance, t.max_steps);
    let dynamic = stepper.mode() == Mode::Dynamic;
    let ramp = stepper.membrane().pressure.ramp;
    let mut sim = Simulation::new(MechanicsModel::new(stepper, surf.x.clone()));
    sim.stop_at(Limit::Time(t_end_s * units::SECOND), move |m: &MechanicsModel| {
        if dynamic {
            Stopped::complete()
        } else {
            Stopped::incomplete(format!(
                "time.t_end_s = {t_end_s} reached before equilibrium (residual {:.3e} > tolerance {tolerance:.1e})",
                m.stepper().residual()
            ))
        }
    })
    .stop_at(Limit::Steps(max_steps), move |m: &MechanicsModel| {
        Stopped::incomplete(format!(
            "time.max_steps = {max_steps} reached (residual {:.3e})",
            m.stepper().residual()
        ))
    });
    if !dynamic {
        sim.add_callback(Schedule::every_steps(10), Equilibrium { tolerance, ramp });
    }
    sim
}

/// The loop of a run that ends complete at `time.t_end_s` (an electrical run on the frozen
/// surface, the coupled phase), no outputs.
pub(super) fn timed_loop<'a, M: Model + Send + 'a>(
    resolved: &Scenario,
    model: M,
) -> Simulation<'a, M> {
    let mut sim = Simulation::new(model);
    sim.stop_at(
        Limit::Time(resolved.time.t_end_s * units::SECOND),
        |_: &M| Stopped::complete(),
    );
    sim
}

/// Put the session's guards on the loop (the interrupt, checkpoints and the running summary;
/// [`Session::attach`]), report the progress of the phase to `obs` (every 0.25 s of wall
/// time), continue from the session's checkpoint if it is resumed, run the loop to its end,
/// and hand back the model and the outcome. A checkpoint that does not fit the loop is
/// refused (exit 2).
fn run_reporting<'a, M: Model + 'a>(
    mut sim: Simulation<'a, M>,
    obs: &'a mut dyn Observer,
    phase: &'static str,
    goal: Goal,
    session: &'a Session,
) -> Result<(M, Outcome<M::Error>), RunError> {
    session.attach(&mut sim);
    sim.add_callback(
        Schedule::every_wall_s(PROGRESS_EVERY_S),
        ProgressReporter::new(obs, phase, goal),
    );
    if let Some(state) = session.resumed() {
        sim.resume(state).map_err(super::session::misfit)?;
    }
    sim.run();
    let (model, outcome) = sim.finish();
    Ok((model, outcome.expect("the loop has run")))
}

/// Report the progress of a phase without guards (an inflation) and run it.
fn run_plain<'a, M: Model + 'a>(
    mut sim: Simulation<'a, M>,
    obs: &'a mut dyn Observer,
    phase: &'static str,
    goal: Goal,
    interrupt: Option<&Interrupt>,
) -> (M, Outcome<M::Error>) {
    if let Some(i) = interrupt {
        sim.interrupt_on(i.clone());
    }
    sim.add_callback(
        Schedule::every_wall_s(PROGRESS_EVERY_S),
        ProgressReporter::new(obs, phase, goal),
    );
    sim.run();
    let (model, outcome) = sim.finish();
    (model, outcome.expect("the loop has run"))
}

/// `grid n1 × n2 (N nodes), reference volume V mL` for the log (`volume` in cm³).
fn grid_note(g: crate::grid::Grid, volume: f64) -> String {
    format!(
        "grid {} × {} ({} nodes), reference volume {:.1} mL",
        g.n1,
        g.n2,
        g.nodes(),
        volume / units::ML
    )
}

/// The pacemakers (their centres, by layer) and the probes of `scn` on `surf`, to mark on the
/// maps.
pub(super) fn map_markers(
    scn: &Scenario,
    surf: &ReferenceSurface,
) -> Result<Vec<crate::writers::Marker>, RunError> {
    #[cfg(feature = "plots")]
    {
        let at = |k: usize, label: String, pacemaker: bool| {
            let (i, j) = surf.grid.ij(k);
            crate::writers::Marker {
                s1: surf.s1_deg[i],
                s2: surf.s2_cm[j],
                label,
                pacemaker,
            }
        };
        // Pacemakers at one centre are one marker naming their layers.
        let mut centres: Vec<(usize, Vec<String>)> = Vec::new();
        for (k, p) in scn.pacemakers.iter().enumerate() {
            let centre = p.at.resolve(surf, &format!("pacemaker[{k}]"))?;
            match centres.iter_mut().find(|(c, _)| *c == centre) {
                Some((_, layers)) => layers.push(p.layer.to_string()),
                None => centres.push((centre, vec![p.layer.to_string()])),
            }
        }
        // A probe on a pacemaker's centre is named in the pacemaker's label (two labels on
        // one spot would hide each other).
        let probes = scn.probe_sites(surf)?;
        let mut m: Vec<_> = centres
            .iter()
            .map(|(c, layers)| {
                let what = if layers.len() > 1 {
                    "pacemakers"
                } else {
                    "pacemaker"
                };
                let mut label = format!("{what} ({})", layers.join(", "));
                for (name, _) in probes.iter().filter(|(_, site)| site.node == *c) {
                    label.push_str(&format!(", probe {name}"));
                }
                at(*c, label, true)
            })
            .collect();
        for (name, site) in probes {
            if !centres.iter().any(|(c, _)| *c == site.node) {
                m.push(at(site.node, name, false));
            }
        }
        Ok(m)
    }
    #[cfg(not(feature = "plots"))]
    {
        let _ = (scn, surf);
        Ok(Vec::new())
    }
}

/// The writers of a run's main loop into `out`, as `[output]` asks: the probe traces, the VTK
/// frames and the maps of every run; a coupled run's also `regions_time.csv`, the envelope
/// over the run (`envelope`, recorded between the two on the loop), the probe traces figure,
/// the animation and the Fig. 2 analogues. The one place they are chosen, for `gastrosim run`
/// and for a [`super::Live`] run with an output folder.
pub(super) fn attach_writers<'a, M: Model + 'a>(
    sim: &mut Simulation<'a, M>,
    scn: &Scenario,
    surf: &Arc<ReferenceSurface>,
    out: &Path,
    probes: &[(String, ProbeSite)],
    envelope: Option<EnvelopeRecorder>,
) {
    let o = &scn.output;
    let coupled = envelope.is_some();
    let every = o.every_s.map_or(f64::INFINITY, |s| s * units::SECOND);
    if !probes.is_empty() {
        let writer = ProbeWriter::new(out, probes, Schedule::every_ms(every));
        #[cfg(feature = "plots")]
        let writer = if coupled && o.figures {
            writer.with_figure(traces_figure(out))
        } else {
            writer
        };
        sim.add_callback(Schedule::every_ms(o.probe_every_ms), writer);
    }
    if o.vtk {
        sim.add_callback(
            Schedule::every_ms(every),
            FrameWriter::new(out, surf.clone()),
        );
    }
    if let Some(peaks) = envelope {
        sim.add_callback(
            Schedule::every_ms(every),
            RegionsWriter::new(out, surf.clone()),
        );
        sim.add_callback(Schedule::every_ms(o.peaks_every_ms), peaks);
        #[cfg(feature = "plots")]
        if o.figures {
            sim.add_callback(
                Schedule::every_ms(o.animation_every_s * units::SECOND),
                crate::writers::AnimationWriter::new(
                    &out.join("figures").join("animation.gif"),
                    "φ_c, φ_l and T_c on the open surface",
                    surf.clone(),
                    &[
                        ("phi_c", "φ_c (mV)"),
                        ("phi_l", "φ_l (mV)"),
                        ("T_c", "T_c (mN/cm)"),
                    ],
                ),
            );
        }
    }
    let markers = map_markers(scn, surf).unwrap_or_default();
    let maps = MapsWriter::new(out, surf.clone(), o.maps).with_markers(markers);
    let maps = if coupled && o.figures {
        maps.with_fig2(&["phi_l", "phi_c"])
    } else {
        maps
    };
    sim.add_callback(
        Schedule::at_ms(o.maps_at_s.iter().map(|s| s * units::SECOND)),
        maps,
    );
}

/// A relaxation to static equilibrium or a dynamic run of the membrane.
pub(super) fn run_mechanics(
    scn: &Scenario,
    out: &Path,
    obs: &mut dyn Observer,
    opts: &super::RunOptions,
    resume: Option<State>,
) -> Result<RunOutcome, RunError> {
    let start = Instant::now();
    let (resolved, surf, stepper) = super::setup(scn)?;
    let probes = resolved.probe_sites(&surf)?;
    let session = Session::new(&resolved, out, surf.grid, opts, resume);
    let c = Conclusion::new(&resolved, out, start, Phase::Mechanics);
    if let Err(e) = write_atomic(&out.join("scenario.toml"), resolved.to_toml().as_bytes()) {
        return Err(c.fail(surf.grid, e.to_string(), Some(Box::new(e))));
    }
    obs.note(&format!(
        "{}, dt {:.3e} s (stability limit {:.3e} s)",
        grid_note(surf.grid, stepper.membrane().volume(&surf.x)),
        units::to_seconds(stepper.dt()),
        units::to_seconds(stepper.stability().dt_max)
    ));
    let (t_end_s, tolerance) = (resolved.time.t_end_s, resolved.time.tolerance);
    let dynamic = stepper.mode() == Mode::Dynamic;
    let surf = Arc::new(surf);
    let (model, outcome) = {
        let mut sim = mechanics_loop(&resolved, stepper, &surf);
        attach_writers(&mut sim, &resolved, &surf, out, &probes, None);
        let phase = if dynamic { "dynamics" } else { "relaxation" };
        let goal = if dynamic {
            Goal::Time(t_end_s)
        } else {
            Goal::Residual(tolerance)
        };
        run_reporting(sim, obs, phase, goal, &session)?
    };
    c.conclude(
        Arc::unwrap_or_clone(surf),
        &model,
        outcome,
        Sections::default(),
    )
}

/// The log line of one layer's propagation.
fn layer_note(layer: &crate::electro::Layer<Cell>, scheme: PropagationScheme, n: usize) -> String {
    let how = match scheme {
        PropagationScheme::Euler => format!("{n} propagation sub-steps"),
        PropagationScheme::Rkl1 => format!(
            "one RKL1 propagation super-step of {n} stages (= {} Euler sub-steps)",
            n * (n + 1) / 2
        ),
        PropagationScheme::CrankNicolson | PropagationScheme::BackwardEuler => {
            format!("one implicit {} step (a linear solve)", scheme.name())
        }
    };
    format!(
        "{} layer: model {}, {how} per electrical step (explicit limit {:.3e} ms)",
        layer.kind(),
        layer.model().name(),
        layer.propagation_dt_limit()
    )
}

fn layer_notes(tissue: &Tissue<Cell>, obs: &mut dyn Observer) {
    for (layer, &n) in tissue.layers().iter().zip(tissue.applications()) {
        obs.note(&layer_note(layer, tissue.scheme(), n));
    }
}

/// The resolution advice for the electrical layers at the positions `x` (cm) on `grid`
/// ([`super::resolution`]): each line logged, the warnings as warnings.
pub(super) fn resolution_advice(
    scn: &Scenario,
    grid: crate::grid::Grid,
    x: &[crate::vec3::V3],
    obs: &mut dyn Observer,
) -> Result<Vec<super::resolution::Advice>, RunError> {
    let advice = super::resolution::advise(scn, grid, x)?;
    for a in &advice {
        if a.is_warning() {
            obs.warn(&format!("resolution: {}", a.line()));
        } else {
            obs.note(&format!("resolution: {}", a.line()));
        }
    }
    Ok(advice)
}

/// `e` with the resolution advice measured before the run: its warnings first.
pub(super) fn with_advice(
    mut e: crate::output::summary::ElectroSummary,
    advice: Vec<super::resolution::Advice>,
) -> crate::output::summary::ElectroSummary {
    let mut w: Vec<String> = advice
        .iter()
        .filter(|a| a.is_warning())
        .map(|a| format!("before the run: {}", a.line()))
        .collect();
    w.append(&mut e.warnings);
    e.warnings = w;
    e.resolution = advice;
    e
}

/// The electrical layers' grid and positions (cm) of a coupled run whose mechanics are at
/// `x_mech` on `surf`: its electrical grid of its own (the positions prolonged) or `surf`'s.
pub(super) fn electrical_positions(
    egrid: Option<&crate::transfer::ElectroGrid>,
    surf: &ReferenceSurface,
    x_mech: &[crate::vec3::V3],
) -> (crate::grid::Grid, Vec<crate::vec3::V3>) {
    match egrid {
        None => (surf.grid, x_mech.to_vec()),
        Some(g) => {
            let (mut disp, mut x) = (Vec::new(), Vec::new());
            g.transfer
                .prolong_positions(x_mech, &surf.x, &g.surface.x, &mut disp, &mut x);
            (g.surface.grid, x)
        }
    }
}

/// The electrical layers on the frozen reference surface.
pub(super) fn run_frozen(
    scn: &Scenario,
    out: &Path,
    obs: &mut dyn Observer,
    opts: &super::RunOptions,
    resume: Option<State>,
) -> Result<RunOutcome, RunError> {
    let start = Instant::now();
    let resolved = scn.resolved()?;
    if resolved.electro.is_none() {
        return Err(RunError::Scenario(crate::scenario::invalid(
            "time.mode",
            "frozen",
            "needs an [electro] section (nothing else moves on a frozen surface)".into(),
        )));
    }
    let surf = resolved.reference_surface()?;
    let tissue = resolved.tissue(&surf, &surf.x)?;
    let probes = resolved.probe_sites(&surf)?;
    let g = surf.grid;
    let session = Session::new(&resolved, out, g, opts, resume);
    let c = Conclusion::new(&resolved, out, start, Phase::Frozen);
    if let Err(e) = write_atomic(&out.join("scenario.toml"), resolved.to_toml().as_bytes()) {
        return Err(c.fail(g, e.to_string(), Some(Box::new(e))));
    }
    obs.note(&format!(
        "grid {} × {} ({} nodes per layer), reaction step {} ms",
        g.n1,
        g.n2,
        g.nodes(),
        tissue.dt()
    ));
    layer_notes(&tissue, obs);
    let advice = resolution_advice(&resolved, g, &surf.x, obs)?;
    let t_end_s = resolved.time.t_end_s;
    // One writer per electrode array, on the array's own schedule; its file is rewritten
    // every `output.every_s`, but at most once per simulated minute (it grows long).
    let every = resolved.output.every_s.map_or(f64::INFINITY, |s| {
        (s * units::SECOND).max(60.0 * units::SECOND)
    });
    let mut electrodes: Vec<ElectrodeWriter> = resolved
        .electrode_arrays(&surf)?
        .into_iter()
        .map(|a| {
            ElectrodeWriter::new(out, g, &surf.x, a, Schedule::every_ms(every))
                .with_figures(resolved.output.figures)
        })
        .collect();
    for (w, a) in electrodes.iter().zip(&resolved.electrodes) {
        obs.note(&format!(
            "electrode array {}: {} × {} electrodes, {:.1} MB of weights",
            a.name,
            a.rows,
            a.columns,
            w.bytes() as f64 / 1e6
        ));
    }
    let surf = Arc::new(surf);
    let (model, outcome) = {
        let model = FrozenElectro::new(tissue, surf.x.clone(), surf.volume());
        let mut sim = timed_loop(&resolved, model);
        attach_writers(&mut sim, &resolved, &surf, out, &probes, None);
        for (w, a) in electrodes.iter_mut().zip(&resolved.electrodes) {
            sim.add_callback(Schedule::every_ms(a.every_ms), w);
        }
        run_reporting(sim, obs, "electrical", Goal::Time(t_end_s), &session)?
    };
    let mut electro = with_advice(
        electro_summary(model.tissue(), &probes, &surf, surf.grid),
        advice,
    );
    electro.electrodes = electrodes.iter().map(|w| w.summary()).collect();
    c.conclude(
        Arc::unwrap_or_clone(surf),
        &model,
        outcome,
        Sections::of(Some(electro), None),
    )
}

/// The membrane inflated to static equilibrium (§5.1), ready to be coupled.
#[derive(Debug)]
pub struct Inflated {
    /// The stepper at equilibrium.
    pub stepper: MembraneStepper,
    /// Relaxation steps.
    pub steps: u64,
    /// Equilibrium residual reached.
    pub residual: f64,
    /// Enclosed volume (cm³) at the end.
    pub volume: f64,
    /// Lumen pressure (mN/cm²) at the end.
    pub pressure: f64,
    /// Mechanical fields of the inflated state (the paper's Fig. 1).
    pub fields: Vec<Field>,
}

impl Inflated {
    /// What a coupled run's summary says of its inflation.
    pub(super) fn facts(&self) -> InflationFacts {
        InflationFacts {
            steps: self.steps,
            residual: self.residual,
            volume: self.volume,
            pressure: self.pressure,
        }
    }
}

/// What a coupled run's summary says of its inflation (internal units).
#[derive(Debug, Clone, Copy)]
pub(super) struct InflationFacts {
    steps: u64,
    residual: f64,
    /// cm³.
    volume: f64,
    /// mN/cm².
    pressure: f64,
}

/// The coupling section of a coupled run's summary: its inflation, the coupled model's steps
/// and energy balance now, and the per-region envelope over the run.
pub(super) fn coupling_summary(
    em: &Electromechanics,
    inflation: &InflationFacts,
    regions_over_run: std::collections::BTreeMap<
        String,
        std::collections::BTreeMap<String, crate::output::tables::Stats>,
    >,
) -> CouplingSummary {
    let (budget, energy_change, energy_balance_residual) = em.energy_balance();
    CouplingSummary {
        inflation_steps: inflation.steps,
        inflation_residual: inflation.residual,
        inflated_volume_ml: inflation.volume / units::ML,
        inflated_pressure_kpa: units::to_kpa(inflation.pressure),
        dt_mech_ms: em.dt_mech(),
        ep_steps_per_mech_step: em.ep_steps_per_mech_step(),
        mech_steps_per_macro_step: em.mech_steps_per_macro_step(),
        mech_step_halvings: em.step_halvings(),
        mech_limit_ms: em.start_limit(),
        mech_steps: em.stepper().steps(),
        max_active_mn_per_cm: em.max_active(),
        budget,
        energy_change,
        energy_balance_residual,
        regions_over_run,
    }
}

/// Why an inflation did not give an inflated membrane.
#[derive(Debug)]
pub enum NotInflated {
    /// It did not reach equilibrium within `time.max_steps` (summary: incomplete).
    Unconverged {
        /// Steps taken.
        steps: u64,
        /// Residual reached.
        residual: f64,
        /// One-line reason.
        reason: String,
    },
    /// It failed (summary: failed).
    Failed {
        /// Where and why.
        message: String,
    },
    /// It was interrupted (summary: interrupted; no checkpoint, a resume starts again).
    Interrupted {
        /// Why.
        reason: String,
    },
}

/// Relax a membrane to static equilibrium on the time loop: the residual is checked every 10
/// steps once the pressure ramp is over; the loop stops there, or after `max_steps` steps.
/// Returns the model either way (check its residual), or the failure.
pub fn relax(
    stepper: MembraneStepper,
    reference: Vec<crate::vec3::V3>,
    tolerance: f64,
    max_steps: u64,
    obs: &mut dyn Observer,
    phase: &'static str,
) -> Result<MechanicsModel, crate::simulation::Failure<MechanicsError>> {
    relax_until(stepper, reference, tolerance, max_steps, obs, phase, None).map(|r| r.0)
}

/// [`relax`], ended early (and the status saying so) when `interrupt` is raised.
fn relax_until(
    stepper: MembraneStepper,
    reference: Vec<crate::vec3::V3>,
    tolerance: f64,
    max_steps: u64,
    obs: &mut dyn Observer,
    phase: &'static str,
    interrupt: Option<&Interrupt>,
) -> Result<(MechanicsModel, Stopped), crate::simulation::Failure<MechanicsError>> {
    let ramp = stepper.membrane().pressure.ramp;
    let mut sim = Simulation::new(MechanicsModel::new(stepper, reference));
    sim.stop_at(Limit::Steps(max_steps), move |m: &MechanicsModel| {
        Stopped::incomplete(format!(
            "{phase}: time.max_steps = {max_steps} reached (residual {:.3e} > tolerance {tolerance:.1e})",
            m.stepper().residual()
        ))
    })
    .add_callback(Schedule::every_steps(10), Equilibrium { tolerance, ramp });
    let (model, outcome) = run_plain(sim, obs, phase, Goal::Residual(tolerance), interrupt);
    match outcome.failure {
        Some(f) => Err(f),
        None => Ok((
            model,
            Stopped {
                status: outcome.status,
                reason: outcome.reason,
            },
        )),
    }
}

/// Inflate the stomach of an electromechanical scenario to static equilibrium (§5.1): a
/// relaxation at the constant lumen pressure `p0` (or the adiabatic law, when its `V0` is
/// given), on the one time loop.
pub fn inflate(
    scn: &Scenario,
    surf: &ReferenceSurface,
    stepper: MembraneStepper,
    obs: &mut dyn Observer,
) -> Result<Inflated, NotInflated> {
    inflate_until(scn, surf, stepper, obs, None)
}

/// [`inflate`], ended early when `interrupt` is raised.
pub(super) fn inflate_until(
    scn: &Scenario,
    surf: &ReferenceSurface,
    mut stepper: MembraneStepper,
    obs: &mut dyn Observer,
    interrupt: Option<&Interrupt>,
) -> Result<Inflated, NotInflated> {
    let p = &scn.pressure;
    if p.law == PressureKind::Adiabatic && p.v0_ml.is_none() {
        let ramp = stepper.membrane().pressure.ramp;
        stepper.set_pressure(Pressure {
            law: PressureLaw::Constant {
                p: p.p_kpa * units::KPA,
            },
            ramp,
        });
    }
    obs.note(&format!(
        "inflation: {}, p0 {} kPa, relaxation dt {:.3e} s",
        grid_note(surf.grid, stepper.membrane().volume(&surf.x)),
        p.p_kpa,
        units::to_seconds(stepper.dt())
    ));
    let start = Instant::now();
    let (tolerance, max_steps) = (scn.time.tolerance, scn.time.max_steps);
    let (model, stopped) = relax_until(
        stepper,
        surf.x.clone(),
        tolerance,
        max_steps,
        obs,
        "inflation",
        interrupt,
    )
    .map_err(|f| NotInflated::Failed {
        message: describe(
            &f,
            &Context {
                scn,
                surf,
                phase: Phase::Inflation,
            },
        ),
    })?;
    if stopped.status == Status::Interrupted {
        return Err(NotInflated::Interrupted {
            reason: format!(
                "{} during the inflation (no checkpoint yet: run the scenario again)",
                stopped.reason.unwrap_or_else(|| "interrupted".into())
            ),
        });
    }
    let (steps, residual) = (model.steps(), model.stepper().residual());
    if residual.is_nan() || residual >= tolerance {
        return Err(NotInflated::Unconverged {
            steps,
            residual,
            reason: format!(
                "the inflation did not reach equilibrium within time.max_steps = {max_steps} (residual {residual:.3e} > time.tolerance {tolerance:.1e}); the coupled phase was not run"
            ),
        });
    }
    let info = model.stepper().info();
    obs.note(&format!(
        "inflated in {} steps ({:.1} s): volume {:.1} mL, pressure {:.4} kPa, residual {:.2e}",
        steps,
        start.elapsed().as_secs_f64(),
        info.volume / units::ML,
        units::to_kpa(info.pressure),
        residual
    ));
    let stepper = model.into_stepper();
    let fields = mechanics_fields(&stepper.node_fields(), &surf.x, stepper.positions());
    Ok(Inflated {
        stepper,
        steps,
        residual,
        volume: info.volume,
        pressure: info.pressure,
        fields,
    })
}

/// The lumen of the coupled phase after an inflation to `(volume, pressure)`: the adiabatic
/// law from the inflated state (eq 15), or the scenario's constant pressure; no ramp.
fn coupled_pressure(
    scn: &Scenario,
    stepper: &MembraneStepper,
    volume: f64,
    pressure: f64,
) -> Pressure {
    let law = match scn.pressure.law {
        PressureKind::Adiabatic => PressureLaw::Adiabatic {
            p0: pressure,
            v0: volume,
            gamma: scn.pressure.gamma,
        },
        PressureKind::Constant => stepper.membrane().pressure.law,
    };
    Pressure { law, ramp: 0.0 }
}

/// The electrical summary of a coupled run, measured on the electrical grid (activated areas
/// with its own nodal areas; probes at their electrical nodes, named by their mechanics node).
pub(crate) fn coupled_electro_summary(
    em: &Electromechanics,
    probes: &[(String, ProbeSite)],
    surf: &ReferenceSurface,
) -> crate::output::summary::ElectroSummary {
    let esurf = em.electro_grid().map_or(surf, |g| &g.surface);
    electro_summary(em.tissue(), probes, esurf, surf.grid)
}

/// Couple an inflated membrane to the scenario's tissue (built on the inflated surface).
pub(crate) fn couple(
    scn: &Scenario,
    surf: &ReferenceSurface,
    inflated: Inflated,
) -> Result<Electromechanics, RunError> {
    let e = scn.electro.clone().unwrap_or_default();
    let egrid = scn.electro_grid(surf)?;
    let tissue = match &egrid {
        None => scn.tissue(surf, inflated.stepper.positions())?,
        Some(g) => {
            let (_, x) = electrical_positions(Some(g), surf, inflated.stepper.positions());
            scn.tissue_on(surf, Some(g), &x)?
        }
    };
    let pressure = coupled_pressure(scn, &inflated.stepper, inflated.volume, inflated.pressure);
    let params = CouplingParams {
        active: scn.active,
        pressure,
        dt_mech: scn.time.dt_s.map(|d| d * units::SECOND),
        safety: scn.time.coupled_safety,
        feedback: e.stretch_feedback,
        feedback_interval: e.feedback_interval_ms,
    };
    Electromechanics::new(inflated.stepper, tissue, params, surf.x.clone(), egrid).map_err(|err| {
        match err {
            CouplingError::Mechanics(m @ MechanicsError::StepTooLarge { .. }) => {
                step_too_large(m, "time.dt_s")
            }
            other => RunError::Failed {
                message: other.describe(&Context {
                    scn,
                    surf,
                    phase: Phase::Coupled,
                }),
                summary_written: false,
                source: Some(Box::new(other)),
            },
        }
    })
}

/// The coupled model of an electromechanical scenario, inflated and at rest (no output):
/// the resolved scenario, its surface and the model at t = 0 of the coupled phase.
pub fn setup_coupled(
    scn: &Scenario,
    obs: &mut dyn Observer,
) -> Result<(Scenario, ReferenceSurface, Electromechanics), RunError> {
    let (resolved, surf, stepper) = super::setup(scn)?;
    let inflated = inflate(&resolved, &surf, stepper, obs).map_err(|n| match n {
        NotInflated::Failed { message } => RunError::Failed {
            message,
            summary_written: false,
            source: None,
        },
        NotInflated::Unconverged { reason, .. } | NotInflated::Interrupted { reason } => {
            RunError::Incomplete(reason)
        }
    })?;
    let em = couple(&resolved, &surf, inflated)?;
    Ok((resolved, surf, em))
}

/// The paper's Fig. 1 analogues: the inflated stomach's stretches and forces.
#[cfg(feature = "plots")]
fn fig1(
    out: &Path,
    surf: &ReferenceSurface,
    x: &[crate::vec3::V3],
    fields: &[Field],
) -> Result<(), OutputError> {
    for name in ["lambda_l", "lambda_c", "T_l", "T_c"] {
        if let Some(f) = fields.iter().find(|f| f.name == name) {
            let title = format!(
                "Fig. 1 analogue: {} of the inflated stomach [{}]",
                f.title, f.name
            );
            crate::writers::field_figures(
                &out.join("figures"),
                &format!("fig1_{name}"),
                &title,
                surf,
                x,
                f,
                None,
            )?;
        }
    }
    Ok(())
}

/// Why the mechanics of a coupled scenario is the ill-posed pure membrane of the paper, if
/// it is: no bending stiffness, or a length-independent active force.
fn ill_posed(scn: &Scenario) -> Option<String> {
    let mut why = Vec::new();
    if scn.material.wall_thickness_cm == 0.0 {
        why.push("material.wall_thickness_cm = 0 (no bending stiffness)");
    }
    if scn.active.length_tension_width == 0.0 {
        why.push("active.length_tension_width = 0 (a length-independent active force)");
    }
    (!why.is_empty()).then(|| why.join(" and "))
}

/// The maps and the Fig. 1 analogues of the inflated state, as `[output]` asks.
pub(super) fn write_inflated(
    out: &Path,
    o: &crate::scenario::OutputSpec,
    surf: &ReferenceSurface,
    inflated: &Inflated,
    markers: &[crate::writers::Marker],
) -> Result<(), OutputError> {
    if o.maps {
        write_maps(
            &out.join("maps").join("inflated"),
            surf,
            &inflated.fields,
            "inflated (the start of the coupled phase)",
            markers,
        )?;
    }
    #[cfg(feature = "plots")]
    if o.figures {
        fig1(out, surf, inflated.stepper.positions(), &inflated.fields)?;
    }
    Ok(())
}

/// The probe traces figure of the coupled phase.
#[cfg(feature = "plots")]
pub(super) fn traces_figure(out: &Path) -> crate::writers::TracesFigure {
    crate::writers::TracesFigure {
        path: out.join("figures").join("probes.png"),
        title: "Probe traces (coupled phase)".into(),
        panels: vec![
            ("φ_c (mV)", "phi_c"),
            ("φ_l (mV)", "phi_l"),
            ("[Ca²⁺]_c (µM)", "ca_c"),
            ("[Ca²⁺]_l (µM)", "ca_l"),
            ("T^a_c (mN/cm)", "Ta_c"),
            ("T^a_l (mN/cm)", "Ta_l"),
            ("λ_c (1)", "lambda_c"),
            ("λ_l (1)", "lambda_l"),
            ("T_c (mN/cm)", "T_c"),
            ("T_l (mN/cm)", "T_l"),
        ],
    }
}

/// The inflated state a checkpoint carries (the coupled model is built on it).
pub(super) fn carry_inflated(inflated: &Inflated) -> State {
    let mut s = State::new();
    inflated.stepper.save_state("inflated", &mut s);
    s.put_u64("run.inflation_steps", &[inflated.steps]);
    s.put_f64(
        "run.inflation",
        &[inflated.residual, inflated.volume, inflated.pressure],
    );
    s
}

/// The inflated state of a resumed coupled run, from its checkpoint (`stepper`: the
/// scenario's stepper at rest).
pub(super) fn restore_inflated(
    surf: &ReferenceSurface,
    mut stepper: MembraneStepper,
    s: &State,
) -> Result<Inflated, crate::state::StateError> {
    stepper.restore_state("inflated", s)?;
    let steps = s.u64s_exact("run.inflation_steps", 1)?[0];
    let f = s.f64s_exact("run.inflation", 3)?;
    let fields = mechanics_fields(&stepper.node_fields(), &surf.x, stepper.positions());
    Ok(Inflated {
        stepper,
        steps,
        residual: f[0],
        volume: f[1],
        pressure: f[2],
        fields,
    })
}

/// Paper §5.2: the inflation, then the coupled model for `time.t_end_s`. A resumed run
/// takes the inflated state from its checkpoint.
pub(super) fn run_electromechanical(
    scn: &Scenario,
    out: &Path,
    obs: &mut dyn Observer,
    opts: &super::RunOptions,
    resume: Option<State>,
) -> Result<RunOutcome, RunError> {
    let start = Instant::now();
    let (resolved, surf, stepper) = super::setup(scn)?;
    // Bad electrical input is reported before any work.
    let _ = resolved.reference_tissue(&surf)?;
    let probes = resolved.probe_sites(&surf)?;
    let c = Conclusion::new(&resolved, out, start, Phase::Coupled);
    let g = surf.grid;
    let mut session = Session::new(&resolved, out, g, opts, resume);
    let resumed = session.resumed().is_some();
    // A resumed run checks its checkpoint against the scenario before it writes anything.
    let start_from = match session.resumed() {
        Some(st) => Ok(restore_inflated(&surf, stepper, st).map_err(super::session::misfit)?),
        None => Err(stepper),
    };
    let started = write_atomic(&out.join("scenario.toml"), resolved.to_toml().as_bytes())
        .and_then(|()| session.running(0.0, 0));
    if let Err(e) = started {
        return Err(c.fail(g, e.to_string(), Some(Box::new(e))));
    }
    // `Ok`: the inflated state of a resumed run; `Err`: the stepper a fresh run inflates.
    let inflated = match start_from {
        Ok(i) => i,
        Err(stepper) => match inflate_until(&resolved, &surf, stepper, obs, session.interrupt()) {
            Ok(i) => i,
            Err(NotInflated::Failed { message }) => return Err(c.fail(g, message, None)),
            Err(NotInflated::Unconverged {
                steps,
                residual,
                reason,
            }) => {
                c.before_loop(g, Status::Incomplete, &reason, steps, residual);
                return Err(RunError::Incomplete(reason));
            }
            Err(NotInflated::Interrupted { reason }) => {
                c.before_loop(g, Status::Interrupted, &reason, 0, f64::NAN);
                return Err(RunError::Interrupted(reason));
            }
        },
    };
    session.carry(carry_inflated(&inflated));
    let inflation = inflated.facts();
    let o = &resolved.output;
    // The advice on the inflated surface, where the layers live.
    let advice = {
        let egrid = resolved.electro_grid(&surf)?;
        let (eg, ex) = electrical_positions(egrid.as_ref(), &surf, inflated.stepper.positions());
        resolution_advice(&resolved, eg, &ex, obs)?
    };
    if !resumed {
        let markers = map_markers(&resolved, &surf)?;
        if let Err(e) = write_inflated(out, o, &surf, &inflated, &markers) {
            return Err(c.fail(g, e.to_string(), Some(Box::new(e))));
        }
    }
    let em = match couple(&resolved, &surf, inflated) {
        Ok(em) => em,
        Err(RunError::Failed {
            message, source, ..
        }) => return Err(c.fail(g, message, source)),
        // Checked before the inflation; should the inflated surface still be refused, the
        // summary says so.
        Err(RunError::Scenario(e)) => {
            let message = e.to_string();
            return Err(c.fail(g, message, Some(Box::new(e))));
        }
        Err(other) => return Err(other),
    };
    let per_macro = match em.mech_steps_per_macro_step() {
        1 => format!(
            "{} electrical steps of {} ms per mechanics step",
            em.ep_steps_per_mech_step(),
            em.tissue().dt()
        ),
        n => format!(
            "{n} mechanics steps per electrical step of {} ms",
            em.tissue().dt()
        ),
    };
    obs.note(&format!(
        "coupled phase: mechanics dt {:.3} ms (elastic limit {:.3} ms, viscosity implicit), {per_macro}",
        em.dt_mech(),
        em.start_limit(),
    ));
    if let Some(g) = em.electro_grid() {
        let f = g.transfer.fine();
        obs.note(&format!(
            "electrical grid {} × {} ({} nodes): the mechanics grid refined by {}",
            f.n1,
            f.n2,
            f.nodes(),
            g.transfer.factor()
        ));
    }
    layer_notes(em.tissue(), obs);
    if let Some(why) = ill_posed(&resolved) {
        obs.note(&format!(
            "note: {why}: the contracting wall has no equilibrium beyond a load that falls under refinement, and the run does not converge (docs/verification.md, \"Well-posedness of the contracting membrane\")"
        ));
    }
    let t_end_s = resolved.time.t_end_s;
    let surf = Arc::new(surf);
    let peaks = EnvelopeRecorder::new(surf.clone());
    let envelope = peaks.shared();
    let (em, outcome) = {
        let mut sim = timed_loop(&resolved, em);
        attach_writers(&mut sim, &resolved, &surf, out, &probes, Some(peaks));
        run_reporting(sim, obs, "coupled", Goal::Time(t_end_s), &session)?
    };
    let regions_over_run = envelope
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .regions
        .clone();
    let coupling = coupling_summary(&em, &inflation, regions_over_run);
    let electro = with_advice(coupled_electro_summary(&em, &probes, &surf), advice);
    c.conclude(
        Arc::unwrap_or_clone(surf),
        &em,
        outcome,
        Sections::of(Some(electro), Some(coupling)),
    )
}

#[cfg(all(test, feature = "plots"))]
mod tests {
    use super::*;

    /// The maps mark the two pacemakers of `waves` (one centre) once, naming both layers and
    /// the probe on that centre, and each other probe at its node.
    #[test]
    fn the_maps_mark_the_pacemakers_and_the_probes() {
        let scn = Scenario::builtin("waves", &[]).unwrap().resolved().unwrap();
        let surf = scn.reference_surface().unwrap();
        let m = map_markers(&scn, &surf).unwrap();
        let pacemakers: Vec<_> = m.iter().filter(|m| m.pacemaker).collect();
        assert_eq!(pacemakers.len(), 1, "{m:?}");
        assert_eq!(
            pacemakers[0].label,
            "pacemakers (circular, longitudinal), probe pacemaker"
        );
        let probes: Vec<_> = scn
            .probe_sites(&surf)
            .unwrap()
            .into_iter()
            .filter(|(name, _)| name != "pacemaker")
            .collect();
        assert_eq!(m.len(), 1 + probes.len());
        for ((name, site), mark) in probes.iter().zip(m.iter().skip(1)) {
            let (i, j) = surf.grid.ij(site.node);
            assert_eq!(&mark.label, name);
            assert_eq!((mark.s1, mark.s2), (surf.s1_deg[i], surf.s2_cm[j]));
        }
    }
}
