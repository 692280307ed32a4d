//! A run held in memory and stepped by its caller (the Python package, a notebook): the model
//! and the stop rules of [`super::run`] on the same time loop. Without an output folder it
//! writes nothing; with one ([`Live::with_output`]) its loop carries the writers of `gastrosim
//! run` and it ends with the same files. The same scenario goes through the same states, step
//! for step, as `gastrosim run`.

use super::conclusion::{final_tables, summarize, Conclusion, Sections};
use super::messages::{describe, Context, Phase};
use super::phases::{
    attach_writers, carry_inflated, couple, coupled_electro_summary, coupling_summary,
    electrical_positions, inflate_until, mechanics_loop, resolution_advice, restore_inflated,
    timed_loop, with_advice, write_inflated, InflationFacts,
};
use super::resolution::Advice;
use super::{Claim, NotInflated, RunError};
use crate::geometry::ReferenceSurface;
use crate::model::{Electromechanics, Field, FrozenElectro, MechanicsModel, Model, ProbeSite};
use crate::output::summary::{electro_summary, Summary};
use crate::output::tables::Envelope;
use crate::output::write_atomic;
use crate::scenario::{Scenario, TimeMode};
use crate::simulation::{Interrupt, Observer, Schedule, Simulation, Status};
use crate::state::{State, StateError};
use crate::units;
use crate::vec3::V3;
use crate::writers::{EnvelopeRecorder, FrameWriter, ProbeRecorder, ProbeTable};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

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

/// The output folder of a live run: held (locked, recording its manifest) until the run ends
/// and its end-of-run files are written.
#[derive(Debug)]
struct Output {
    dir: PathBuf,
    claim: Option<Claim>,
    /// Why the end-of-run files could not be written (the run is then failed).
    failed: Option<String>,
}

/// A run of a scenario, stepped by its caller.
pub struct Live {
    scenario: Scenario,
    surface: Arc<ReferenceSurface>,
    phase: Phase,
    inner: Loop,
    /// The probes and their nodes.
    probe_sites: Vec<(String, ProbeSite)>,
    /// The probes' samples (at the start and every `output.probe_every_ms`, as `probes.csv`).
    probes: Arc<Mutex<ProbeTable>>,
    /// A coupled run's per-region envelope over the run (`regions_over_run.csv`).
    envelope: Option<Arc<Mutex<Envelope>>>,
    /// A coupled run's inflation.
    inflation: Option<InflationFacts>,
    /// The resolution advice measured before the loop (electrical runs).
    advice: Vec<Advice>,
    /// What a checkpoint carries besides the loop: a coupled run's inflated state.
    carry: State,
    /// The output folder, if the run writes one.
    output: Option<Output>,
    start: Instant,
    /// Wall time spent stepping.
    stepping: Duration,
}

/// The entry that marks a checkpoint of a [`Live`] run (its loop differs from `gastrosim
/// run`'s): 1 without an output folder, 2 with one (named by [`LIVE_OUT`]).
const LIVE_MARK: &str = "live.checkpoint";
/// The output folder of a checkpointed live run that writes one.
const LIVE_OUT: &str = "live.out";
/// The resolution advice measured before the run (JSON): a loaded run is the same run, and
/// does not measure it again.
const LIVE_ADVICE: &str = "live.advice";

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
    /// includes the inflation (reported to `obs`, ended early by `interrupt`). It writes
    /// nothing.
    pub fn new(
        scn: &Scenario,
        obs: &mut dyn Observer,
        interrupt: Option<&Interrupt>,
    ) -> Result<Self, RunError> {
        Self::build(scn, obs, interrupt, None, None)
    }

    /// [`Self::new`] with the outputs of `gastrosim run --out OUT`: the folder is claimed as a
    /// run claims it (locked, the previous run's files removed), the loop carries the same
    /// writers, and when the run ends its tables and `summary.json` are written. Until then
    /// `summary.json` says `running`.
    pub fn with_output(
        scn: &Scenario,
        out: &Path,
        obs: &mut dyn Observer,
        interrupt: Option<&Interrupt>,
    ) -> Result<Self, RunError> {
        let claim = Claim::fresh(out)?;
        Self::build(scn, obs, interrupt, None, Some((out, claim)))
    }

    /// Continue a run from a checkpoint that [`Self::save`] wrote (with the scenario it
    /// holds): the same states follow as if it had never stopped. A run that wrote an output
    /// folder goes on writing into it. A checkpoint of `gastrosim run` is refused (use
    /// `gastrosim run --resume`).
    pub fn load(path: &std::path::Path, interrupt: Option<&Interrupt>) -> Result<Self, RunError> {
        let ck = crate::output::checkpoint::read(path)?;
        let shown = path.display().to_string();
        let bad =
            |why: String| RunError::Scenario(crate::scenario::invalid("checkpoint", &shown, why));
        let Ok(mark) = ck.state.u64s_exact(LIVE_MARK, 1) else {
            return Err(bad(
                "was written by `gastrosim run`, whose loop has the writers on it: continue it with `gastrosim run --resume DIR`".into(),
            ));
        };
        let out = match mark[0] {
            1 => None,
            2 => Some(PathBuf::from(
                ck.state
                    .text(LIVE_OUT)
                    .map_err(|e| bad(format!("names no output folder: {e}")))?,
            )),
            m => return Err(bad(format!("is of an unknown kind of live run ({m})"))),
        };
        let scn = Scenario::from_toml(&ck.scenario, Some(&shown), &[])?;
        let output = match &out {
            Some(dir) => Some((dir.as_path(), Claim::resumed(dir)?)),
            None => None,
        };
        let mut live = Self::build(
            &scn,
            &mut crate::simulation::Silent,
            interrupt,
            Some(&ck.state),
            output,
        )?;
        live.restore(&ck.state)
            .map_err(|e| bad(format!("does not fit the run its scenario describes: {e}")))?;
        live.write_running()?;
        Ok(live)
    }

    /// Write a checkpoint of the run to `path` (atomically): the scenario, the loop's state
    /// (its writers' too), for a coupled run the inflated state, and the output folder if
    /// there is one; [`Self::load`] continues it.
    pub fn save(&self, path: &std::path::Path) -> Result<(), RunError> {
        let mut mark = State::new();
        match &self.output {
            None => mark.put_u64(LIVE_MARK, &[1]),
            Some(o) => {
                mark.put_u64(LIVE_MARK, &[2]);
                let dir = std::path::absolute(&o.dir).unwrap_or_else(|_| o.dir.clone());
                mark.put_text(LIVE_OUT, &dir.to_string_lossy());
            }
        }
        mark.put_text(
            LIVE_ADVICE,
            &serde_json::to_string(&self.advice).unwrap_or_default(),
        );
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
        out: Option<(&Path, Claim)>,
    ) -> Result<Self, RunError> {
        let start = Instant::now();
        let resolved = scn.resolved()?;
        let mut carry = State::new();
        let mut inflation = None;
        let mut advice = Vec::new();
        // The advice of a loaded run is the one its checkpoint carries.
        let carried: Option<Vec<Advice>> = from
            .and_then(|st| st.text(LIVE_ADVICE).ok())
            .and_then(|t| serde_json::from_str(t).ok());
        let measure = |scn: &Scenario, grid, x: &[V3], obs: &mut dyn Observer| match &carried {
            Some(a) => Ok(a.clone()),
            None => resolution_advice(scn, grid, x, obs),
        };
        if let Some((dir, _)) = &out {
            write_atomic(&dir.join("scenario.toml"), resolved.to_toml().as_bytes())?;
        }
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
                if !resolved.electrodes.is_empty() {
                    return Err(RunError::Scenario(crate::scenario::invalid(
                        "electrodes",
                        format!("({} arrays)", resolved.electrodes.len()),
                        "are recorded by `gastrosim run` and `gastrosim.run()`, not yet by a live run (`Simulation`): run it with those, or remove the arrays".into(),
                    )));
                }
                let tissue = resolved.tissue(&surf, &surf.x)?;
                advice = measure(&resolved, surf.grid, &surf.x, obs)?;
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
                inflation = Some(inflated.facts());
                advice = {
                    let egrid = resolved.electro_grid(&surf)?;
                    let (eg, ex) =
                        electrical_positions(egrid.as_ref(), &surf, inflated.stepper.positions());
                    measure(&resolved, eg, &ex, obs)?
                };
                if let (Some((dir, _)), None) = (&out, from) {
                    let markers = super::phases::map_markers(&resolved, &surf)?;
                    write_inflated(dir, &resolved.output, &surf, &inflated, &markers)?;
                }
                let em = couple(&resolved, &surf, inflated)?;
                (
                    surf,
                    Phase::Coupled,
                    Loop::Coupled(timed_loop(&resolved, em)),
                )
            }
        };
        let surface = Arc::new(surface);
        let probe_sites = resolved.probe_sites(&surface)?;
        let (recorder, probes) = ProbeRecorder::new(&probe_sites);
        let mut inner = inner;
        if !probe_sites.is_empty() {
            let every = Schedule::every_ms(resolved.output.probe_every_ms);
            each!(&mut inner, s => { s.add_callback(every, recorder); });
        }
        // A coupled run's envelope is recorded with or without outputs (the summary has it).
        let peaks = (phase == Phase::Coupled).then(|| EnvelopeRecorder::new(surface.clone()));
        let envelope = peaks.as_ref().map(|p| p.shared());
        match &out {
            Some((dir, _)) => {
                each!(&mut inner, s => attach_writers(s, &resolved, &surface, dir, &probe_sites, peaks))
            }
            None => {
                if let (Some(p), Loop::Coupled(s)) = (peaks, &mut inner) {
                    let every = Schedule::every_ms(resolved.output.peaks_every_ms);
                    s.add_callback(every, p);
                }
            }
        }
        if let Some(i) = interrupt {
            each!(&mut inner, s => { s.interrupt_on(i.clone()); });
        }
        let output = out.map(|(dir, claim)| Output {
            dir: dir.to_path_buf(),
            claim: Some(claim),
            failed: None,
        });
        let live = Self {
            scenario: resolved,
            surface,
            phase,
            inner,
            probe_sites,
            probes,
            envelope,
            inflation,
            advice,
            carry,
            output,
            start,
            stepping: Duration::ZERO,
        };
        if from.is_none() {
            live.write_running()?;
        }
        Ok(live)
    }

    /// `summary.json` with status `running` at the time now, in a run's output folder.
    fn write_running(&self) -> Result<(), RunError> {
        if let Some(o) = &self.output {
            let t = each!(&self.inner, s => s.model().time());
            let facts = crate::output::summary::RunFacts::now(
                Status::Running,
                None,
                &self.scenario.name,
                self.surface.grid,
                self.start,
            );
            let s = Summary::running(facts, t, self.steps());
            write_atomic(&o.dir.join("summary.json"), s.to_json().as_bytes())?;
        }
        Ok(())
    }

    /// The resolved scenario.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The reference surface (grid, reference positions, regions).
    pub fn surface(&self) -> &ReferenceSurface {
        &self.surface
    }

    /// The output folder, if the run writes one.
    pub fn output_dir(&self) -> Option<&Path> {
        self.output.as_ref().map(|o| o.dir.as_path())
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

    /// Advance by up to `n` steps; `true` once the run has ended ([`Self::ended`]). A run
    /// with an output folder writes its end-of-run files when it ends.
    pub fn step(&mut self, n: u64) -> bool {
        let t0 = Instant::now();
        let ended = each!(&mut self.inner, s => s.step(n));
        self.stepping += t0.elapsed();
        if ended {
            self.conclude_output();
        }
        ended
    }

    /// Step until the time reaches `t_s` (the first step that ends at or after it: the steps
    /// are those of the uninterrupted run), the run ends, or `wall` has passed; `true` once
    /// the run has ended.
    pub fn step_until(&mut self, t_s: f64, wall: std::time::Duration) -> bool {
        let start = std::time::Instant::now();
        let t = t_s * units::SECOND;
        let ended = each!(&mut self.inner, s => {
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
        });
        self.stepping += start.elapsed();
        if ended {
            self.conclude_output();
        }
        ended
    }

    /// How the run ended, once it has (a run whose end-of-run files could not be written
    /// has failed).
    pub fn ended(&self) -> Option<Ended> {
        let words = Context {
            scn: &self.scenario,
            surf: &self.surface,
            phase: self.phase,
        };
        let ended = each!(&self.inner, s => s.outcome().map(|o| Ended {
            status: o.status,
            reason: o
                .failure
                .as_ref()
                .map(|f| describe(f, &words))
                .or_else(|| o.reason.clone()),
        }));
        match self.output.as_ref().and_then(|o| o.failed.clone()) {
            Some(why) => ended.map(|_| Ended {
                status: Status::Failed,
                reason: Some(why),
            }),
            None => ended,
        }
    }

    /// The status now and its reason: `running` until the run ends.
    fn status_now(&self) -> (Status, Option<String>) {
        match self.ended() {
            Some(e) => (e.status, e.reason),
            None => (Status::Running, None),
        }
    }

    /// What the run's summary adds besides the model: the electrical layers (with the
    /// resolution advice) and a coupled run's coupling and envelope.
    fn sections(&self) -> Sections {
        let advice = || self.advice.clone();
        match &self.inner {
            Loop::Mechanics(_) => Sections::default(),
            Loop::Frozen(s) => Sections::of(
                Some(with_advice(
                    electro_summary(
                        s.model().tissue(),
                        &self.probe_sites,
                        &self.surface,
                        self.surface.grid,
                    ),
                    advice(),
                )),
                None,
            ),
            Loop::Coupled(s) => {
                let em = s.model();
                let over_run = self
                    .envelope
                    .as_ref()
                    .map(|e| e.lock().unwrap_or_else(|p| p.into_inner()).regions.clone())
                    .unwrap_or_default();
                let inflation = self.inflation.expect("a coupled run has an inflation");
                Sections::of(
                    Some(with_advice(
                        coupled_electro_summary(em, &self.probe_sites, &self.surface),
                        advice(),
                    )),
                    Some(coupling_summary(em, &inflation, over_run)),
                )
            }
        }
    }

    /// The summary of the run now, as `summary.json` holds it: `running` until the run ends,
    /// then as `gastrosim run` ends it (the same numbers for the same scenario, apart from
    /// wall times).
    pub fn summary(&self) -> Summary {
        let (status, reason) = self.status_now();
        let sound = status != Status::Failed;
        each!(&self.inner, s => {
            let (_, tables) = final_tables(&self.surface, s.model(), sound);
            summarize(
                &self.scenario,
                self.start,
                self.surface.grid,
                s.model(),
                (status, reason),
                &tables,
                self.stepping.as_secs_f64(),
                self.sections(),
            )
        })
    }

    /// The end-of-run files of a run with an output folder, once (its tables and
    /// `summary.json`; the writers on the loop have written the rest), then the folder is
    /// let go.
    fn conclude_output(&mut self) {
        let Some(dir) = self
            .output
            .as_ref()
            .filter(|o| o.claim.is_some())
            .map(|o| o.dir.clone())
        else {
            return;
        };
        let written = self.end_into(&dir);
        let compacted = crate::output::guard::Manifest::compact(&dir);
        if let Some(o) = self.output.as_mut() {
            o.failed = match (written, compacted) {
                (Err(e), _) => Some(e.to_string()),
                (Ok(_), Err(e)) => Some(e.to_string()),
                _ => None,
            };
            o.claim = None;
        }
    }

    /// The tables and `summary.json` of the run now into `dir`, as a run's conclusion writes
    /// them.
    fn end_into(&self, dir: &Path) -> Result<Summary, RunError> {
        let (status, reason) = self.status_now();
        let failure =
            (status == Status::Failed).then(|| (reason.clone().unwrap_or_default(), None));
        let c = Conclusion::new(&self.scenario, dir, self.start, self.phase);
        each!(&self.inner, s => c
            .end(
                &self.surface,
                s.model(),
                (status, reason),
                failure,
                self.stepping.as_secs_f64(),
                self.sections(),
            )
            .map(|(summary, _)| summary))
    }

    /// Write the run as it is now into `dir`, in the files of `gastrosim run`: `scenario.toml`,
    /// one VTK frame (`fields/frame_0000.vts`, `fields.pvd`), `probes.csv` (the samples so
    /// far, and the traces figure of a coupled run), the maps of every field, `regions.csv`
    /// (and a coupled run's `regions_over_run.csv`), and `summary.json` last (`running` if the
    /// run has not ended). The time series that a run writes as it goes (earlier frames,
    /// `regions_time.csv`, the maps at `output.maps_at_s`, the animation) are those of an
    /// output folder given when the run is built ([`Self::with_output`]). The folder is
    /// claimed as a run claims it; the run's own output folder is refused.
    pub fn write(&self, dir: &Path) -> Result<Summary, RunError> {
        if let Some(o) = &self.output {
            let same = match (std::fs::canonicalize(&o.dir), std::fs::canonicalize(dir)) {
                (Ok(a), Ok(b)) => a == b,
                _ => o.dir == dir,
            };
            if same {
                return Err(RunError::Scenario(crate::scenario::invalid(
                    "out",
                    dir.display(),
                    "is the run's own output folder, which its writers fill as it goes and which is concluded when it ends: write the state now into another folder".into(),
                )));
            }
        }
        let claim = Claim::fresh(dir)?;
        let result = self.snapshot_into(dir);
        drop(claim);
        let compacted = crate::output::guard::Manifest::compact(dir);
        let summary = result?;
        compacted?;
        Ok(summary)
    }

    fn snapshot_into(&self, dir: &Path) -> Result<Summary, RunError> {
        let o = &self.scenario.output;
        write_atomic(
            &dir.join("scenario.toml"),
            self.scenario.to_toml().as_bytes(),
        )?;
        let sound = self.status_now().0 != Status::Failed;
        each!(&self.inner, s => {
            let m = s.model();
            if o.vtk {
                FrameWriter::new(dir, self.surface.clone()).write_frame(m, m.time())?;
            }
            if sound && o.maps {
                let when = crate::writers::at_time(units::to_seconds(m.time()));
                let markers = super::phases::map_markers(&self.scenario, &self.surface)?;
                crate::writers::write_maps(
                    &dir.join("maps"),
                    &self.surface,
                    &m.fields(),
                    &when,
                    &markers,
                )?;
            }
        });
        if !self.probe_sites.is_empty() {
            let table = self.probes();
            write_atomic(&dir.join("probes.csv"), table.to_csv().as_bytes())?;
            #[cfg(feature = "plots")]
            if self.phase == Phase::Coupled && o.figures {
                super::phases::traces_figure(dir).draw(&table)?;
            }
        }
        self.end_into(dir)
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
    #[ignore = "slow in debug (20–36 s): release-mode target"]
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
    /// for each kind of loop (the coupled one with its inflated state). Slow in a debug
    /// build (84 s): the release-mode target, which CI runs (the Python package's
    /// `test_save_and_load_continue_bit_for_bit` covers the same in every run of the suite).
    #[test]
    #[ignore]
    fn a_saved_run_continues_bit_for_bit() {
        let mut cases = small_runs();
        // The electrical layers on the mechanics grid.
        cases.push(builtin(
            "electromechanical",
            &[
                "time.t_end_s=0.004",
                "grid.around=16",
                "grid.along=16",
                "grid.electro_refinement=1",
            ],
        ));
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

    /// Every file of a run folder (but the lock and the manifest), by path.
    fn files(dir: &Path) -> std::collections::BTreeMap<String, Vec<u8>> {
        fn walk(root: &Path, d: &Path, out: &mut std::collections::BTreeMap<String, Vec<u8>>) {
            for e in std::fs::read_dir(d).unwrap() {
                let p = e.unwrap().path();
                if p.is_dir() {
                    walk(root, &p, out);
                } else {
                    let rel = p.strip_prefix(root).unwrap().to_string_lossy().to_string();
                    if !rel.starts_with(".gastrosim") && rel != super::super::CHECKPOINT_FILE {
                        out.insert(rel, std::fs::read(&p).unwrap());
                    }
                }
            }
        }
        let mut out = Default::default();
        walk(dir, dir, &mut out);
        out
    }

    /// A summary's JSON without its wall times (the one thing two runs do not share).
    fn without_wall_times(json: &[u8]) -> serde_json::Value {
        let mut v: serde_json::Value = serde_json::from_slice(json).unwrap();
        let o = v.as_object_mut().unwrap();
        o.remove("wall_s");
        o.remove("node_steps_per_s");
        v
    }

    /// Two run folders hold the same files with the same bytes, the summaries apart from
    /// their wall times.
    fn assert_same_folders(a: &Path, b: &Path, what: &str) {
        let (fa, fb) = (files(a), files(b));
        assert_eq!(
            fa.keys().collect::<Vec<_>>(),
            fb.keys().collect::<Vec<_>>(),
            "{what}"
        );
        for (name, bytes) in &fa {
            if name == "summary.json" {
                assert_eq!(
                    without_wall_times(bytes),
                    without_wall_times(&fb[name]),
                    "{what}"
                );
            } else {
                assert!(*bytes == fb[name], "{what}: {name} differs");
            }
        }
    }

    /// A built-in scenario with `--set` entries.
    fn builtin(name: &str, set: &[&str]) -> Scenario {
        let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
        Scenario::builtin(name, &set).unwrap()
    }

    /// One short run of each kind of loop: a dynamic cylinder, `waves` (frozen) and a
    /// coupled run on an electrical grid of its own.
    fn small_runs() -> Vec<Scenario> {
        vec![
            cylinder(&["time.mode=dynamic", "time.t_end_s=0.004"]),
            builtin(
                "waves",
                &["time.t_end_s=0.01", "grid.around=16", "grid.along=16"],
            ),
            builtin(
                "electromechanical",
                &[
                    "time.t_end_s=0.004",
                    "grid.around=12",
                    "grid.along=12",
                    "grid.electro_refinement=2",
                    "output.every_s=0.002",
                ],
            ),
        ]
    }

    /// For one short run of each kind of loop, against the folder of `gastrosim run`:
    /// - a live run with an output folder ends with that folder (the same files byte for
    ///   byte, the same summary but for the wall times), and its `summary()` is that summary;
    /// - one saved half-way and loaded goes on writing into its folder and ends the same;
    /// - `write` at the end of a run without outputs gives the run's end-of-run files (the
    ///   same tables, probes and summary, its last frame under the first frame's name), and
    ///   half-way a `running` summary at the time now.
    ///
    /// Slow in a debug build (106 s): the release-mode target, which CI runs.
    #[test]
    #[ignore]
    fn live_runs_write_what_the_run_writes() {
        let dir = tempfile::tempdir().unwrap();
        for (k, scn) in small_runs().iter().enumerate() {
            let path = |name: &str| dir.path().join(format!("{name}{k}"));
            let run = super::super::run(scn, &path("run"), &mut Silent).unwrap();
            let steps = run.summary.steps;
            // Whole, with outputs.
            let mut live = Live::with_output(scn, &path("live"), &mut Silent, None).unwrap();
            let running: serde_json::Value =
                serde_json::from_slice(&std::fs::read(path("live").join("summary.json")).unwrap())
                    .unwrap();
            assert_eq!(running["status"], "running", "case {k}");
            while !live.step(7) {}
            assert_eq!(live.ended().unwrap().status, Status::Complete, "case {k}");
            assert_same_folders(&path("run"), &path("live"), &format!("case {k}"));
            assert_eq!(
                without_wall_times(live.summary().to_json().as_bytes()),
                without_wall_times(run.summary.to_json().as_bytes()),
                "case {k}"
            );
            // The folder is let go once the run has ended.
            drop(crate::output::guard::OutputLock::acquire(&path("live")).unwrap());
            drop(live);
            // Cut in two, with outputs.
            let mut first = Live::with_output(scn, &path("cut"), &mut Silent, None).unwrap();
            assert!(!first.step(steps / 2));
            let ck = path("ck");
            first.save(&ck).unwrap();
            drop(first);
            let mut second = Live::load(&ck, None).unwrap();
            let cut = std::path::absolute(path("cut")).unwrap();
            assert_eq!(second.output_dir(), Some(cut.as_path()));
            while !second.step(1000) {}
            assert_same_folders(&path("run"), &path("cut"), &format!("case {k}, cut"));
            drop(second);
            // Without outputs, written half-way and at the end.
            let mut live = Live::new(scn, &mut Silent, None).unwrap();
            assert!(!live.step(1), "case {k}: the run is longer than one step");
            let mid = live.write(&path("w")).unwrap();
            assert_eq!(mid.status, Status::Running, "case {k}");
            assert!((mid.t_end - live.time_s()).abs() < 1e-12, "case {k}");
            while !live.step(100) {}
            let end = live.write(&path("w")).unwrap();
            assert_eq!(end.status, Status::Complete, "case {k}");
            let (fa, fb) = (files(&path("run")), files(&path("w")));
            for name in [
                "regions.csv",
                "regions_over_run.csv",
                "probes.csv",
                "scenario.toml",
            ] {
                assert_eq!(fa.get(name), fb.get(name), "case {k}: {name}");
            }
            assert_eq!(
                without_wall_times(&fa["summary.json"]),
                without_wall_times(&fb["summary.json"]),
                "case {k}"
            );
            let last = fa
                .keys()
                .filter(|n| n.starts_with("fields/frame_"))
                .max()
                .unwrap();
            // The frame's own file name is not in it: the bytes are those of the last frame.
            assert!(fa[last] == fb["fields/frame_0000.vts"], "case {k}: {last}");
            assert_eq!(
                fb.keys().filter(|n| n.starts_with("fields/")).count(),
                1,
                "case {k}: one frame, of the state now"
            );
            for (name, bytes) in &fb {
                if name.starts_with("maps/") {
                    assert!(fa.get(name) == Some(bytes), "case {k}: {name}");
                }
            }
        }
    }

    #[test]
    fn write_refuses_the_runs_own_folder() {
        let dir = tempfile::tempdir().unwrap();
        let scn = cylinder(&["time.mode=dynamic", "time.t_end_s=0.002"]);
        let live = Live::with_output(&scn, dir.path(), &mut Silent, None).unwrap();
        let e = live.write(dir.path()).unwrap_err();
        assert_eq!(e.exit_code(), 2);
        assert!(e.to_string().contains("own output folder"), "{e}");
        // And a second run into the folder it holds is refused.
        let e = Live::with_output(&scn, dir.path(), &mut Silent, None).unwrap_err();
        assert_eq!(e.exit_code(), 2, "{e}");
    }

    #[test]
    fn live_runs_move_between_threads() {
        fn is_send<T: Send>() {}
        is_send::<Live>();
    }
}
