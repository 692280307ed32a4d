//! A run held in memory and stepped by its caller (the Python package, a notebook): the model
//! and the stop rules of [`super::run`] on the same time loop, without its outputs. The same
//! scenario goes through the same states, step for step, as `gastrosim run`.

use super::messages::{describe, Context, Phase};
use super::phases::{
    carry_inflated, couple, inflate_until, mechanics_loop, restore_inflated, timed_loop,
};
use super::{NotInflated, RunError};
use crate::geometry::ReferenceSurface;
use crate::model::{Electromechanics, Field, FrozenElectro, MechanicsModel, Model};
use crate::scenario::{Scenario, TimeMode};
use crate::simulation::{Interrupt, Observer, Schedule, Simulation, Status};
use crate::state::{State, StateError};
use crate::units;
use crate::vec3::V3;
use crate::writers::{ProbeRecorder, ProbeTable};
use std::sync::{Arc, Mutex};

/// The loop of one kind of run (one per `Live`, never moved in a hot path: the sizes of
/// the variants do not matter).
#[allow(clippy::large_enum_variant)]
enum Loop {
    Mechanics(Simulation<'static, MechanicsModel>),
    Frozen(Simulation<'static, FrozenElectro>),
    Coupled(Simulation<'static, Electromechanics>),
}

/// `$body` with `$s` bound to the loop's simulation, whatever its model.
macro_rules! each {
    ($loop:expr, $s:ident => $body:expr) => {
        match $loop {
            Loop::Mechanics($s) => $body,
            Loop::Frozen($s) => $body,
            Loop::Coupled($s) => $body,
        }
    };
}

/// How a live run ended.
#[derive(Debug, Clone, PartialEq)]
pub struct Ended {
    /// Complete, incomplete, failed or interrupted.
    pub status: Status,
    /// Why it is not complete: the stop rule's reason, or the failure in the words of
    /// `gastrosim run` (where, why, which key to change).
    pub reason: Option<String>,
}

/// A run of a scenario, stepped by its caller.
pub struct Live {
    scenario: Scenario,
    surface: ReferenceSurface,
    phase: Phase,
    inner: Loop,
    /// The probes' samples (at the start and every `output.probe_every_ms`, as `probes.csv`).
    probes: Arc<Mutex<ProbeTable>>,
    /// What a checkpoint carries besides the loop: a coupled run's inflated state.
    carry: State,
}

/// The entry that marks a checkpoint of a [`Live`] run (its loop differs from `gastrosim
/// run`'s, which has writers on it).
const LIVE_MARK: &str = "live.checkpoint";

impl std::fmt::Debug for Live {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Live")
            .field("scenario", &self.scenario.name)
            .field("t_s", &self.time_s())
            .field("steps", &self.steps())
            .finish()
    }
}

impl Live {
    /// Build the run of `scn` up to its first step: for an electromechanical scenario that
    /// includes the inflation (reported to `obs`, ended early by `interrupt`).
    pub fn new(
        scn: &Scenario,
        obs: &mut dyn Observer,
        interrupt: Option<&Interrupt>,
    ) -> Result<Self, RunError> {
        Self::build(scn, obs, interrupt, None)
    }

    /// Continue a run from a checkpoint that [`Self::save`] wrote (with the scenario it
    /// holds): the same states follow as if it had never stopped. A checkpoint of
    /// `gastrosim run` is refused (use `gastrosim run --resume`).
    pub fn load(path: &std::path::Path, interrupt: Option<&Interrupt>) -> Result<Self, RunError> {
        let ck = crate::output::checkpoint::read(path)?;
        let shown = path.display().to_string();
        if ck.state.u64s_exact(LIVE_MARK, 1).is_err() {
            return Err(RunError::Scenario(crate::scenario::invalid(
                "checkpoint",
                &shown,
                "was written by `gastrosim run`, whose loop has the writers on it: continue it with `gastrosim run --resume DIR`".into(),
            )));
        }
        let scn = Scenario::from_toml(&ck.scenario, Some(&shown), &[])?;
        let mut live = Self::build(
            &scn,
            &mut crate::simulation::Silent,
            interrupt,
            Some(&ck.state),
        )?;
        live.restore(&ck.state).map_err(|e| {
            RunError::Scenario(crate::scenario::invalid(
                "checkpoint",
                &shown,
                format!("does not fit the run its scenario describes: {e}"),
            ))
        })?;
        Ok(live)
    }

    /// Write a checkpoint of the run to `path` (atomically): the scenario, the loop's state
    /// and, for a coupled run, the inflated state; [`Self::load`] continues it.
    pub fn save(&self, path: &std::path::Path) -> Result<(), RunError> {
        let mut mark = State::new();
        mark.put_u64(LIVE_MARK, &[1]);
        let bytes = crate::output::checkpoint::encode_parts(
            &self.scenario.to_toml(),
            &[&mark, &self.carry, &self.snapshot()],
        );
        crate::output::write_atomic(path, &bytes)?;
        Ok(())
    }

    fn build(
        scn: &Scenario,
        obs: &mut dyn Observer,
        interrupt: Option<&Interrupt>,
        from: Option<&State>,
    ) -> Result<Self, RunError> {
        let resolved = scn.resolved()?;
        let mut carry = State::new();
        let (surface, phase, inner) = match resolved.time.mode {
            TimeMode::Relax | TimeMode::Dynamic => {
                let (_, surf, stepper) = super::setup(&resolved)?;
                let sim = mechanics_loop(&resolved, stepper, &surf);
                (surf, Phase::Mechanics, Loop::Mechanics(sim))
            }
            TimeMode::Frozen => {
                let surf = resolved.reference_surface()?;
                if resolved.electro.is_none() {
                    return Err(RunError::Scenario(crate::scenario::invalid(
                        "time.mode",
                        "frozen",
                        "needs an [electro] section (nothing else moves on a frozen surface)"
                            .into(),
                    )));
                }
                let tissue = resolved.tissue(&surf, &surf.x)?;
                let model = FrozenElectro::new(tissue, surf.x.clone(), surf.volume());
                (
                    surf,
                    Phase::Frozen,
                    Loop::Frozen(timed_loop(&resolved, model)),
                )
            }
            TimeMode::Electromechanical => {
                let (_, surf, stepper) = super::setup(&resolved)?;
                let _ = resolved.reference_tissue(&surf)?;
                // A loaded run takes its inflated state from the checkpoint.
                let inflated =
                    match from {
                        Some(st) => restore_inflated(&surf, stepper, st).map_err(|e| {
                            RunError::Scenario(crate::scenario::invalid(
                                "checkpoint",
                                "(loaded)",
                                format!("holds no inflated state that fits the scenario: {e}"),
                            ))
                        })?,
                        None => inflate_until(&resolved, &surf, stepper, obs, interrupt).map_err(
                            |n| match n {
                                NotInflated::Failed { message } => RunError::Failed {
                                    message,
                                    summary_written: false,
                                    source: None,
                                },
                                NotInflated::Unconverged { reason, .. } => {
                                    RunError::Incomplete(reason)
                                }
                                NotInflated::Interrupted { reason } => {
                                    RunError::Interrupted(reason)
                                }
                            },
                        )?,
                    };
                carry = carry_inflated(&inflated);
                let em = couple(&resolved, &surf, inflated)?;
                (
                    surf,
                    Phase::Coupled,
                    Loop::Coupled(timed_loop(&resolved, em)),
                )
            }
        };
        let probe_nodes = resolved.probe_nodes(&surface)?;
        let (recorder, probes) = ProbeRecorder::new(&probe_nodes);
        let mut inner = inner;
        if !probe_nodes.is_empty() {
            let every = Schedule::every_ms(resolved.output.probe_every_ms);
            each!(&mut inner, s => { s.add_callback(every, recorder); });
        }
        if let Some(i) = interrupt {
            each!(&mut inner, s => { s.interrupt_on(i.clone()); });
        }
        Ok(Self {
            scenario: resolved,
            surface,
            phase,
            inner,
            probes,
            carry,
        })
    }

    /// The resolved scenario.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The reference surface (grid, reference positions, regions).
    pub fn surface(&self) -> &ReferenceSurface {
        &self.surface
    }

    /// Simulated time (s).
    pub fn time_s(&self) -> f64 {
        units::to_seconds(each!(&self.inner, s => s.model().time()))
    }

    /// Steps taken.
    pub fn steps(&self) -> u64 {
        each!(&self.inner, s => s.model().steps())
    }

    /// The current step (s).
    pub fn dt_s(&self) -> f64 {
        units::to_seconds(each!(&self.inner, s => s.model().dt()))
    }

    /// The scenario's end time (s).
    pub fn t_end_s(&self) -> f64 {
        self.scenario.time.t_end_s
    }

    /// Advance by up to `n` steps; `true` once the run has ended ([`Self::ended`]).
    pub fn step(&mut self, n: u64) -> bool {
        each!(&mut self.inner, s => s.step(n))
    }

    /// Step until the time reaches `t_s` (the first step that ends at or after it: the steps
    /// are those of the uninterrupted run), the run ends, or `wall` has passed; `true` once
    /// the run has ended.
    pub fn step_until(&mut self, t_s: f64, wall: std::time::Duration) -> bool {
        let start = std::time::Instant::now();
        let t = t_s * units::SECOND;
        each!(&mut self.inner, s => {
            loop {
                if s.model().time() >= t - crate::simulation::schedule::slack(t) {
                    break false;
                }
                if s.step(1) {
                    break true;
                }
                if start.elapsed() >= wall {
                    break false;
                }
            }
        })
    }

    /// How the run ended, once it has.
    pub fn ended(&self) -> Option<Ended> {
        let words = Context {
            scn: &self.scenario,
            surf: &self.surface,
            phase: self.phase,
        };
        each!(&self.inner, s => s.outcome().map(|o| Ended {
            status: o.status,
            reason: o
                .failure
                .as_ref()
                .map(|f| describe(f, &words))
                .or_else(|| o.reason.clone()),
        }))
    }

    /// The nodal fields now (the arrays of the VTK frames), in the output units.
    pub fn fields(&self) -> Vec<Field> {
        each!(&self.inner, s => s.model().fields())
    }

    /// The probes' samples so far: times (s), and per probe every quantity of
    /// `probes.csv`.
    pub fn probes(&self) -> ProbeTable {
        self.probes
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }

    /// The model's scalars now (pressure, volume, wrinkled fraction, residual; internal
    /// units, as [`crate::model::SummaryScalars`] documents).
    pub fn scalars(&self) -> crate::model::SummaryScalars {
        each!(&self.inner, s => s.model().summary_scalars())
    }

    /// Node positions now (cm), index `i + n1·j`.
    pub fn positions(&self) -> &[V3] {
        each!(&self.inner, s => s.model().positions())
    }

    /// The state of the whole loop (as a checkpoint holds it).
    pub fn snapshot(&self) -> State {
        each!(&self.inner, s => s.snapshot())
    }

    /// Continue from a [`Self::snapshot`] of a run of the same scenario; before the first
    /// step only.
    pub fn restore(&mut self, state: &State) -> Result<(), StateError> {
        each!(&mut self.inner, s => s.resume(state))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::simulation::Silent;

    fn cylinder(extra: &[&str]) -> Scenario {
        let mut set: Vec<String> = ["grid.around=16", "grid.along=12"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        set.extend(extra.iter().map(|s| s.to_string()));
        Scenario::builtin("cylinder", &set).unwrap()
    }

    /// The same fields, in the same order, bit for bit.
    fn assert_same_fields(a: &[Field], b: &[Field], what: &str) {
        assert_eq!(a.len(), b.len(), "{what}");
        for (a, b) in a.iter().zip(b) {
            assert_eq!(a.name, b.name, "{what}");
            let same = a
                .values
                .iter()
                .zip(&b.values)
                .all(|(x, y)| x.to_bits() == y.to_bits());
            assert!(same, "{what}: {}", a.name);
        }
    }

    #[test]
    fn a_live_run_ends_where_the_run_ends_with_the_same_fields() {
        let scn = cylinder(&[]);
        let dir = tempfile::tempdir().unwrap();
        let run = super::super::run(&scn, dir.path(), &mut Silent).unwrap();
        let mut live = Live::new(&scn, &mut Silent, None).unwrap();
        while !live.step(7) {}
        let ended = live.ended().unwrap();
        assert_eq!(ended.status, run.summary.status);
        assert_eq!(live.steps(), run.summary.steps);
        assert_eq!(live.positions(), &run.x[..]);
        assert_same_fields(&live.fields(), &run.fields, "live vs run");
    }

    #[test]
    fn step_until_stops_at_the_first_step_past_the_time() {
        let scn = cylinder(&["time.mode=dynamic", "time.t_end_s=0.002"]);
        let mut live = Live::new(&scn, &mut Silent, None).unwrap();
        let dt = live.dt_s();
        assert!(!live.step_until(0.001, std::time::Duration::from_secs(60)));
        assert!(live.time_s() >= 0.001 - 1e-12 && live.time_s() < 0.001 + dt);
        assert!(live.ended().is_none());
        assert!(live.step_until(1.0, std::time::Duration::from_secs(60)));
        assert_eq!(live.ended().unwrap().status, Status::Complete);
        assert!((live.time_s() - 0.002).abs() < 1e-12);
    }

    #[test]
    fn a_frozen_live_run_activates_and_a_failure_is_worded() {
        let scn = Scenario::builtin("waves", &["time.t_end_s=0.02".into()]).unwrap();
        let mut live = Live::new(&scn, &mut Silent, None).unwrap();
        while !live.step(100) {}
        assert_eq!(live.ended().unwrap().status, Status::Complete);
        let act = live
            .fields()
            .into_iter()
            .find(|f| f.name == "act_c")
            .unwrap();
        assert_eq!(act.unit, "s");
        assert!(act.values.iter().any(|t| t.is_finite()));
        // A run that goes non-finite ends failed, in the words of `gastrosim run` (a fixed
        // step just under the limit at the reference state, beyond it once inflated).
        let bad = Scenario::builtin(
            "cylinder",
            &[
                "pressure.p_kPa=0.5".into(),
                "pressure.ramp_s=0".into(),
                "time.dt_s=3.0e-3".into(),
            ],
        )
        .unwrap();
        let mut live = Live::new(&bad, &mut Silent, None).unwrap();
        while !live.step(50) {}
        let ended = live.ended().unwrap();
        assert_eq!(ended.status, Status::Failed);
        let why = ended.reason.unwrap();
        assert!(
            why.contains("non-finite") && why.contains("reduce time.dt_s"),
            "{why}"
        );
    }

    #[test]
    fn the_probes_record_what_probes_csv_holds() {
        let scn = Scenario::builtin(
            "waves",
            &[
                "time.t_end_s=0.01".into(),
                "grid.around=16".into(),
                "grid.along=16".into(),
            ],
        )
        .unwrap();
        let dir = tempfile::tempdir().unwrap();
        super::super::run(&scn, dir.path(), &mut Silent).unwrap();
        let mut live = Live::new(&scn, &mut Silent, None).unwrap();
        while !live.step(100) {}
        let p = live.probes();
        assert!(!p.probes.is_empty() && p.t.len() >= 2, "{:?}", p.t);
        let csv = std::fs::read_to_string(dir.path().join("probes.csv")).unwrap();
        assert_eq!(csv, p.to_csv());
    }

    /// A run saved half-way and loaded continues bit for bit as the run that never stopped,
    /// for each kind of loop (the coupled one with its inflated state).
    #[test]
    fn a_saved_run_continues_bit_for_bit() {
        let cases = [
            cylinder(&["time.mode=dynamic", "time.t_end_s=0.004"]),
            Scenario::builtin(
                "waves",
                &[
                    "time.t_end_s=0.01".into(),
                    "grid.around=16".into(),
                    "grid.along=16".into(),
                ],
            )
            .unwrap(),
            Scenario::builtin(
                "electromechanical",
                &[
                    "time.t_end_s=0.004".into(),
                    "grid.around=16".into(),
                    "grid.along=16".into(),
                    "grid.electro_refinement=1".into(),
                ],
            )
            .unwrap(),
            // The electrical layers on a grid of their own.
            Scenario::builtin(
                "electromechanical",
                &[
                    "time.t_end_s=0.004".into(),
                    "grid.around=12".into(),
                    "grid.along=12".into(),
                    "grid.electro_refinement=2".into(),
                ],
            )
            .unwrap(),
        ];
        let dir = tempfile::tempdir().unwrap();
        for (k, scn) in cases.iter().enumerate() {
            let mut whole = Live::new(scn, &mut Silent, None).unwrap();
            while !whole.step(1000) {}
            let mut first = Live::new(scn, &mut Silent, None).unwrap();
            let half = whole.steps() / 2;
            assert!(!first.step(half));
            let path = dir.path().join(format!("{k}.gsck"));
            first.save(&path).unwrap();
            let mut second = Live::load(&path, None).unwrap();
            assert_eq!(second.steps(), half);
            while !second.step(1000) {}
            assert_eq!(second.steps(), whole.steps(), "case {k}");
            assert_eq!(second.positions(), whole.positions(), "case {k}");
            assert_same_fields(&second.fields(), &whole.fields(), &format!("case {k}"));
            assert_eq!(
                second.probes().to_csv(),
                whole.probes().to_csv(),
                "case {k}"
            );
        }
        // A checkpoint of `gastrosim run` is not a live run's.
        let out = dir.path().join("run");
        super::super::run(&cases[1], &out, &mut Silent).unwrap();
        let e = Live::load(&out.join(super::super::CHECKPOINT_FILE), None).unwrap_err();
        assert!(e.to_string().contains("gastrosim run --resume"), "{e}");
    }

    #[test]
    fn live_runs_move_between_threads() {
        fn is_send<T: Send>() {}
        is_send::<Live>();
    }
}
