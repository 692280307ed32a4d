//! The time loop on a model with a known solution: exponential decay `y' = −k y` stepped by
//! explicit Euler, whose discrete solution after n steps is exactly `(1 − k dt)ⁿ y₀`.

use super::*;
use crate::model::{Field, NonFinite, SummaryScalars, Timing};
use crate::state::{State, StateError};
use crate::vec3::V3;
use std::sync::Arc;
use std::sync::Mutex;

#[derive(Debug, thiserror::Error)]
#[error("decay failed at step {0}")]
struct DecayError(u64);

/// `y' = −k y` on one node; optionally a NaN (`nan_at`) or an error (`fail_at`) at a step.
struct Decay {
    y: f64,
    k: f64,
    dt: f64,
    steps: u64,
    nan_at: Option<u64>,
    fail_at: Option<u64>,
    stops_seen: Vec<f64>,
}

impl Decay {
    fn new(dt: f64) -> Self {
        Self {
            y: 1.0,
            k: 0.5,
            dt,
            steps: 0,
            nan_at: None,
            fail_at: None,
            stops_seen: Vec::new(),
        }
    }
    fn exact(&self) -> f64 {
        (1.0 - self.k * self.dt).powi(self.steps as i32)
    }
}

const ORIGIN: &[V3] = &[[0.0; 3]];

impl Model for Decay {
    type Error = DecayError;
    fn timing(&self) -> Timing {
        Timing::new(self.steps as f64 * self.dt, self.steps, self.dt)
    }
    fn advance(&mut self, t_stop: f64) -> Result<(), DecayError> {
        self.stops_seen.push(t_stop);
        if self.fail_at == Some(self.steps + 1) {
            return Err(DecayError(self.steps + 1));
        }
        self.y -= self.k * self.dt * self.y;
        self.steps += 1;
        if self.nan_at == Some(self.steps) {
            self.y = f64::NAN;
        }
        Ok(())
    }
    fn positions(&self) -> &[V3] {
        ORIGIN
    }
    fn fields(&self) -> Vec<Field> {
        vec![Field {
            name: "y",
            unit: "1",
            title: "y",
            values: vec![self.y],
        }]
    }
    fn check_finite(&self) -> Result<(), NonFinite> {
        crate::model::find_non_finite("y", [self.y], self.time())
    }
    fn summary_scalars(&self) -> SummaryScalars {
        SummaryScalars::without_membrane(self.dt, f64::INFINITY, 0.0, &[])
    }
    fn save_state(&self) -> State {
        let mut s = State::new();
        s.put_f64("y", &[self.y]);
        s.put_u64("steps", &[self.steps]);
        s
    }
    fn restore_state(&mut self, s: &State) -> Result<(), StateError> {
        self.y = s.f64s_exact("y", 1)?[0];
        self.steps = s.u64s_exact("steps", 1)?[0];
        Ok(())
    }
}

/// A callback that logs what it sees into a shared journal.
struct Log {
    tag: &'static str,
    journal: Arc<Mutex<Vec<String>>>,
    stop_at_step: Option<u64>,
}

impl Callback<Decay> for Log {
    fn initialize(&mut self, m: &mut Decay, c: &Clock) -> Next {
        self.journal
            .lock()
            .unwrap()
            .push(format!("{} init t={} y={}", self.tag, c.t, m.y));
        Ok(Control::Continue)
    }
    fn call(&mut self, m: &mut Decay, c: &Clock, at: f64) -> Next {
        self.journal
            .lock()
            .unwrap()
            .push(format!("{} step={} at={at}", self.tag, c.steps));
        if self.stop_at_step == Some(m.steps) {
            return Ok(Control::Stop(Stopped::incomplete("asked to stop".into())));
        }
        Ok(Control::Continue)
    }
    fn finalize(&mut self, _m: &mut Decay, c: &Clock, end: &End) -> Done {
        self.journal.lock().unwrap().push(format!(
            "{} end step={} sound={}",
            self.tag,
            c.steps,
            end.sound()
        ));
        Ok(())
    }
}

fn log(tag: &'static str, j: &Arc<Mutex<Vec<String>>>) -> Log {
    Log {
        tag,
        journal: j.clone(),
        stop_at_step: None,
    }
}

#[test]
fn the_stop_time_ends_the_run_complete_with_the_exact_discrete_solution() {
    let mut sim = Simulation::new(Decay::new(0.25));
    sim.stop_at(Limit::Time(2.0), |_: &Decay| Stopped::complete());
    let o = sim.run();
    assert_eq!(o.status, Status::Complete);
    assert!(o.failure.is_none() && o.reason.is_none());
    let m = sim.model();
    assert_eq!(m.steps, 8);
    assert_eq!(m.y.to_bits(), m.exact().to_bits());
    // The model was told the stop time before every step.
    assert!(m.stops_seen.iter().all(|&t| t == 2.0) && m.stops_seen.len() == 8);
}

#[test]
fn stop_rules_are_checked_in_order_and_say_their_status() {
    let mut sim = Simulation::new(Decay::new(0.1));
    sim.stop_at(Limit::Steps(5), |m: &Decay| {
        Stopped::incomplete(format!("5 steps, y = {:.4}", m.y))
    })
    .stop_at(Limit::Time(0.3), |_: &Decay| Stopped::complete());
    let o = sim.run();
    // t = 0.3 comes first (3 steps), to 1e-9 relative: 3 × 0.1 = 0.30000000000000004.
    assert_eq!(o.status, Status::Complete);
    assert_eq!(sim.model().steps, 3);
    let mut sim = Simulation::new(Decay::new(0.1));
    sim.stop_at(Limit::Steps(5), |m: &Decay| {
        Stopped::incomplete(format!("5 steps, y = {:.4}", m.y))
    });
    let o = sim.run();
    assert_eq!(o.status, Status::Incomplete);
    assert_eq!(o.reason.as_deref(), Some("5 steps, y = 0.7738"));
    // A wall-time limit of zero stops before the first step.
    let mut sim = Simulation::new(Decay::new(0.1));
    sim.stop_at(Limit::Wall(0.0), |_: &Decay| {
        Stopped::incomplete("wall".into())
    });
    assert_eq!(sim.run().status, Status::Incomplete);
    assert_eq!(sim.model().steps, 0);
}

#[test]
fn callbacks_act_on_their_schedules_in_order_and_once_at_each_end() {
    let j = Arc::new(Mutex::new(Vec::new()));
    let mut sim = Simulation::new(Decay::new(0.5));
    sim.stop_at(Limit::Time(3.0), |_: &Decay| Stopped::complete())
        .add_callback(Schedule::every_ms(1.0), log("every", &j))
        .add_callback(Schedule::at_ms([2.5, 0.75]), log("at", &j))
        .add_callback(Schedule::every_steps(4), log("steps", &j));
    sim.run();
    let got = j.lock().unwrap().clone();
    let want = [
        "every init t=0 y=1",
        "at init t=0 y=1",
        "steps init t=0 y=1",
        "at step=2 at=0.75",
        "every step=2 at=1",
        "every step=4 at=2",
        "steps step=4 at=2",
        "at step=5 at=2.5",
        "every step=6 at=3",
        "every end step=6 sound=true",
        "at end step=6 sound=true",
        "steps end step=6 sound=true",
    ];
    // Within a step the callbacks act in the order they were added.
    let mut sorted = got.clone();
    sorted.sort_by_key(|l| {
        let step: u64 = l
            .split("step=")
            .nth(1)
            .map_or(0, |s| s.split(' ').next().unwrap().parse().unwrap());
        let tag = ["every", "at", "steps"]
            .iter()
            .position(|t| l.starts_with(t))
            .unwrap();
        (l.contains(" end "), step, tag)
    });
    assert_eq!(got, sorted, "callbacks out of order: {got:#?}");
    let mut g = got.clone();
    let mut w: Vec<String> = want.iter().map(|s| s.to_string()).collect();
    g.sort();
    w.sort();
    assert_eq!(g, w, "{got:#?}");
}

#[test]
fn a_callback_can_end_the_run_and_step_by_step_equals_run() {
    let j = Arc::new(Mutex::new(Vec::new()));
    let mut sim = Simulation::new(Decay::new(0.1));
    sim.stop_at(Limit::Time(10.0), |_: &Decay| Stopped::complete())
        .add_callback(
            Schedule::every_steps(1),
            Log {
                tag: "stopper",
                journal: j.clone(),
                stop_at_step: Some(7),
            },
        );
    let o = sim.run();
    assert_eq!(o.status, Status::Incomplete);
    assert_eq!(o.reason.as_deref(), Some("asked to stop"));
    assert_eq!(sim.model().steps, 7);
    // The same run in pieces of 3 steps.
    let mut pieces = Simulation::new(Decay::new(0.1));
    pieces.stop_at(Limit::Time(1.0), |_: &Decay| Stopped::complete());
    let mut calls = 0;
    while !pieces.step(3) {
        calls += 1;
        assert!(pieces.outcome().is_none());
    }
    assert_eq!(calls, 3);
    let mut whole = Simulation::new(Decay::new(0.1));
    whole.stop_at(Limit::Time(1.0), |_: &Decay| Stopped::complete());
    whole.run();
    assert_eq!(pieces.model().steps, whole.model().steps);
    assert_eq!(pieces.model().y.to_bits(), whole.model().y.to_bits());
    assert!(pieces.step(1), "an ended run stays ended");
}

#[test]
fn failures_end_the_run_failed_and_the_final_hooks_see_it() {
    // A model error.
    let j = Arc::new(Mutex::new(Vec::new()));
    let mut m = Decay::new(0.1);
    m.fail_at = Some(4);
    let mut sim = Simulation::new(m);
    sim.stop_at(Limit::Time(10.0), |_: &Decay| Stopped::complete())
        .add_callback(Schedule::Never, log("w", &j));
    let o = sim.run();
    assert_eq!(o.status, Status::Failed);
    assert!(matches!(o.failure, Some(Failure::Model(DecayError(4)))));
    assert_eq!(sim.model().steps, 3);
    assert_eq!(
        j.lock().unwrap().last().unwrap(),
        "w end step=3 sound=false"
    );
    // A NaN without an error: the default check catches it at that step.
    let mut m = Decay::new(0.1);
    m.nan_at = Some(6);
    let mut sim = Simulation::new(m);
    sim.stop_at(Limit::Time(10.0), |_: &Decay| Stopped::complete());
    let o = sim.run();
    match &o.failure {
        Some(Failure::NonFinite(e)) => {
            assert_eq!((e.field, e.node), ("y", 0));
            assert!((e.t - 0.6).abs() < 1e-12);
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(sim.model().steps, 6);
    // With the check every 4 steps it is found at step 8; switched off, not at all.
    let mut m = Decay::new(0.1);
    m.nan_at = Some(6);
    let mut sim = Simulation::new(m);
    sim.stop_at(Limit::Time(10.0), |_: &Decay| Stopped::complete())
        .set_nan_check(Schedule::every_steps(4));
    assert_eq!(sim.run().status, Status::Failed);
    assert_eq!(sim.model().steps, 8);
    let mut m = Decay::new(0.1);
    m.nan_at = Some(6);
    let mut sim = Simulation::new(m);
    sim.stop_at(Limit::Steps(20), |_: &Decay| Stopped::complete())
        .set_nan_check(Schedule::Never);
    assert_eq!(sim.run().status, Status::Complete);
    assert!(sim.model().y.is_nan());
}

#[test]
fn a_failing_writer_fails_the_run() {
    struct Broken;
    impl Callback<Decay> for Broken {
        fn call(&mut self, _: &mut Decay, c: &Clock, _: f64) -> Next {
            if c.steps < 3 {
                return Ok(Control::Continue);
            }
            let e = std::io::Error::other("disk full");
            Err(crate::output::OutputError::io(std::path::Path::new("/x/y.csv"), e).into())
        }
    }
    let mut sim = Simulation::new(Decay::new(0.1));
    sim.stop_at(Limit::Time(1.0), |_: &Decay| Stopped::complete())
        .add_callback(Schedule::every_steps(3), Broken);
    let o = sim.run();
    assert_eq!(o.status, Status::Failed);
    match &o.failure {
        Some(Failure::Callback(e)) => assert_eq!(e.to_string(), "cannot write /x/y.csv: disk full"),
        other => panic!("{other:?}"),
    }
    assert_eq!(sim.model().steps, 3);
}

#[test]
fn a_closure_is_a_callback_and_a_restored_model_continues_bitwise() {
    let mut seen = Vec::new();
    {
        let mut sim = Simulation::new(Decay::new(0.3));
        sim.stop_at(Limit::Steps(4), |_: &Decay| Stopped::complete())
            .add_callback(
                Schedule::every_steps(2),
                FnCallback(|m: &mut Decay, _c: &Clock, _at: f64| {
                    seen.push(m.y);
                    Ok(Control::Continue)
                }),
            );
        sim.run();
    }
    // At the start (the default initialize) and after steps 2 and 4.
    assert_eq!(seen.len(), 3);
    // Run 10 steps; save after 4; a new model restored from the save and run 6 more agrees.
    let mut a = Simulation::new(Decay::new(0.3));
    a.stop_at(Limit::Steps(4), |_: &Decay| Stopped::complete());
    a.run();
    let saved = a.model().save_state();
    let mut full = Simulation::new(Decay::new(0.3));
    full.stop_at(Limit::Steps(10), |_: &Decay| Stopped::complete());
    full.run();
    let mut b = Decay::new(0.3);
    b.restore_state(&saved).unwrap();
    let mut rest = Simulation::new(b);
    rest.stop_at(Limit::Steps(10), |_: &Decay| Stopped::complete());
    rest.run();
    assert_eq!(rest.model().y.to_bits(), full.model().y.to_bits());
    assert_eq!(rest.model().steps, 10);
}

/// A callback with state: the sum of `y` at its actuations.
struct Sum {
    total: f64,
    calls: u64,
}

impl Callback<Decay> for Sum {
    fn call(&mut self, m: &mut Decay, _c: &Clock, _at: f64) -> Next {
        self.total += m.y;
        self.calls += 1;
        Ok(Control::Continue)
    }
    fn save_state(&self, prefix: &str, out: &mut State) {
        out.put_f64(&format!("{prefix}.total"), &[self.total]);
        out.put_u64(&format!("{prefix}.calls"), &[self.calls]);
    }
    fn restore_state(&mut self, prefix: &str, s: &State) -> Result<(), StateError> {
        self.total = s.f64s_exact(&format!("{prefix}.total"), 1)?[0];
        self.calls = s.u64s_exact(&format!("{prefix}.calls"), 1)?[0];
        Ok(())
    }
}

#[test]
fn an_interrupt_ends_the_run_at_a_step_boundary_and_the_checkpoint_resumes_it_bitwise() {
    // The straight run: t = 0 … 5 ms in 0.25 ms steps, a stateful callback every 0.5 ms.
    let straight = |interrupt_at: Option<u64>| {
        let checkpoints = Arc::new(Mutex::new(Vec::<(u64, State)>::new()));
        let interrupt = Interrupt::new();
        let mut sum = Sum {
            total: 0.0,
            calls: 0,
        };
        let (steps, status) = {
            let mut sim = Simulation::new(Decay::new(0.25));
            sim.stop_at(Limit::Time(5.0), |_: &Decay| Stopped::complete());
            sim.add_callback(Schedule::every_ms(0.5), &mut sum);
            let i = interrupt.clone();
            sim.add_callback(
                Schedule::every_steps(1),
                FnCallback(move |m: &mut Decay, _c: &Clock, _at: f64| {
                    if Some(m.steps) == interrupt_at {
                        i.raise(15);
                    }
                    Ok(Control::Continue)
                }),
            );
            sim.interrupt_on(interrupt.clone());
            let ck = checkpoints.clone();
            sim.checkpoint_on(Schedule::every_ms(1.0), move |s: &State, c: &Clock| {
                ck.lock().unwrap().push((c.steps, s.clone()));
                Ok(())
            });
            let o = sim.run();
            let status = (o.status, o.reason.clone());
            (sim.model().steps, status)
        };
        let cks = checkpoints.lock().unwrap().clone();
        (steps, status, sum.total, sum.calls, cks)
    };
    let (n, (status, _), total, calls, cks) = straight(None);
    assert_eq!((n, status), (20, Status::Complete));
    // Every 1 ms (4 steps) and at the end.
    let at: Vec<u64> = cks.iter().map(|c| c.0).collect();
    assert_eq!(at, vec![4, 8, 12, 16, 20, 20]);

    // Interrupted after step 7: the run ends there, interrupted, with a checkpoint.
    let (n7, (status, reason), _, _, cks7) = straight(Some(7));
    assert_eq!((n7, status), (7, Status::Interrupted));
    assert!(reason.unwrap().contains("SIGTERM"));
    let (last_steps, last) = cks7.last().cloned().unwrap();
    assert_eq!(last_steps, 7);

    // Resumed from that checkpoint: the same end, bit for bit, callback state included.
    let mut sum = Sum {
        total: f64::NAN,
        calls: 99,
    };
    let mut journal = Vec::new();
    let model = {
        let mut sim = Simulation::new(Decay::new(0.25));
        sim.stop_at(Limit::Time(5.0), |_: &Decay| Stopped::complete());
        sim.add_callback(Schedule::every_ms(0.5), &mut sum);
        sim.add_callback(
            Schedule::every_steps(1),
            FnCallback(|_m: &mut Decay, _c: &Clock, _at: f64| Ok(Control::Continue)),
        );
        sim.checkpoint_on(Schedule::every_ms(1.0), |_s: &State, c: &Clock| {
            journal.push(c.steps);
            Ok(())
        });
        sim.resume(&last).unwrap();
        assert_eq!(sim.run().status, Status::Complete);
        sim.into_model()
    };
    assert_eq!(model.steps, 20);
    assert_eq!(model.y.to_bits(), model.exact().to_bits());
    assert_eq!((sum.total.to_bits(), sum.calls), (total.to_bits(), calls));
    // The resumed checkpoint schedule goes on where it was (8, 12, …), not from the start.
    assert_eq!(journal, vec![8, 12, 16, 20, 20]);

    // The checkpoint at the end of a complete run resumes to the same end, without a step.
    let (end_steps, end_state) = cks.last().cloned().unwrap();
    let mut sum2 = Sum {
        total: 0.0,
        calls: 0,
    };
    let mut sim = Simulation::new(Decay::new(0.25));
    sim.stop_at(Limit::Time(100.0), |_: &Decay| Stopped::complete());
    sim.add_callback(Schedule::every_ms(0.5), &mut sum2);
    sim.add_callback(
        Schedule::every_steps(1),
        FnCallback(|_m: &mut Decay, _c: &Clock, _at: f64| Ok(Control::Continue)),
    );
    sim.resume(&end_state).unwrap();
    assert_eq!(sim.run().status, Status::Complete);
    assert_eq!(sim.model().steps, end_steps);
    drop(sim);

    // A snapshot of another loop does not fit.
    let mut fresh = Sum {
        total: 0.0,
        calls: 0,
    };
    let mut other = Simulation::new(Decay::new(0.25));
    other.add_callback(Schedule::at_ms([1.0]), &mut fresh);
    assert!(other.resume(&last).is_err());
}
