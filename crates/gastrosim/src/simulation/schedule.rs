//! When a callback or writer of the time loop acts: every Δt of simulated time, every n
//! steps, at given times, or every Δt of wall time (after Oceananigans' `TimeInterval`,
//! `IterationInterval`, `SpecifiedTimes` and `WallTimeInterval`).
//!
//! A schedule is polled once after every step with the loop's [`Clock`] and reports the
//! actuations that are due. An interval schedule acts at most once per step (if one step
//! jumps over several intervals it acts once, and its next time moves on past the step:
//! no burst of catch-up actuations on the steps after); a list of times acts once for every
//! listed time the step reached, and reports that time. "Reached" allows the stop rule's
//! slack, `1e-9 · max(|t|, 1 ms)`, for the rounding of accumulated steps.

use super::Clock;

/// Slack for "the run has reached time `t`" (ms): the stop rule's
/// ([`super::Limit::Time`]).
pub(crate) fn slack(t: f64) -> f64 {
    1e-9 * t.abs().max(1.0)
}

/// When a callback acts.
#[derive(Debug, Clone, PartialEq)]
pub enum Schedule {
    /// Every `every` ms of simulated time, first at the initial `next`.
    TimeInterval {
        /// Interval (ms).
        every: f64,
        /// The next time it acts (ms).
        next: f64,
    },
    /// After every `every` steps (at step counts that are multiples of `every`).
    StepInterval {
        /// Steps.
        every: u64,
    },
    /// Once at each of these times (ms), in increasing order.
    Times {
        /// The times (ms), sorted.
        at: Vec<f64>,
        /// Index of the next one.
        next: usize,
    },
    /// Every `every` seconds of wall time.
    WallInterval {
        /// Interval (s).
        every: f64,
        /// The next wall time it acts (s since the loop started).
        next: f64,
    },
    /// Never (only at the start and the end, through the callback's own hooks).
    Never,
}

impl Schedule {
    /// Every `every` ms of simulated time, first at `every`; `every = ∞` never acts.
    pub fn every_ms(every: f64) -> Self {
        if every.is_finite() {
            Schedule::TimeInterval { every, next: every }
        } else {
            Schedule::Never
        }
    }
    /// Every `n` steps (`n ≥ 1`).
    pub fn every_steps(n: u64) -> Self {
        Schedule::StepInterval { every: n.max(1) }
    }
    /// At these times (ms), sorted here.
    pub fn at_ms(times: impl IntoIterator<Item = f64>) -> Self {
        let mut at: Vec<f64> = times.into_iter().collect();
        at.sort_by(f64::total_cmp);
        Schedule::Times { at, next: 0 }
    }
    /// Every `every` seconds of wall time.
    pub fn every_wall_s(every: f64) -> Self {
        Schedule::WallInterval { every, next: every }
    }

    /// Whether the schedule is due at `clock` (at least once): [`Self::poll`] without an
    /// action, for a writer that only needs to know (a file rewritten when due).
    pub fn due(&mut self, clock: &Clock) -> bool {
        let mut due = false;
        self.poll(clock, |_| due = true);
        due
    }

    /// Call `act(time)` for each actuation due at `clock`, advancing the schedule. `time` is
    /// the listed time for [`Schedule::Times`] and the clock's time otherwise (ms).
    pub fn poll(&mut self, clock: &Clock, mut act: impl FnMut(f64)) {
        match self {
            Schedule::TimeInterval { every, next } => {
                if clock.t >= *next - slack(*next) {
                    // The first multiple past the clock (one interval after a normal step).
                    let k = ((clock.t + slack(clock.t) - *next) / *every)
                        .floor()
                        .max(0.0)
                        + 1.0;
                    *next += k * *every;
                    act(clock.t);
                }
            }
            Schedule::StepInterval { every } => {
                if clock.steps.is_multiple_of(*every) {
                    act(clock.t);
                }
            }
            Schedule::Times { at, next } => {
                while let Some(&t) = at.get(*next) {
                    if clock.t < t - slack(t) {
                        break;
                    }
                    *next += 1;
                    act(t);
                }
            }
            Schedule::WallInterval { every, next } => {
                if clock.wall_s > *next {
                    *next = clock.wall_s + *every;
                    act(clock.t);
                }
            }
            Schedule::Never => {}
        }
    }
}

impl Schedule {
    /// Write where the schedule is (its next time or index) into `out` under `name`. A wall
    /// interval restarts with the resumed loop's wall clock and writes nothing.
    pub fn save_state(&self, name: &str, out: &mut crate::state::State) {
        match self {
            Schedule::TimeInterval { next, .. } => out.put_f64(name, &[*next]),
            Schedule::Times { next, .. } => out.put_u64(name, &[*next as u64]),
            Schedule::StepInterval { .. } | Schedule::WallInterval { .. } | Schedule::Never => {}
        }
    }

    /// Read back what [`Self::save_state`] wrote.
    pub fn restore_state(
        &mut self,
        name: &str,
        s: &crate::state::State,
    ) -> Result<(), crate::state::StateError> {
        match self {
            Schedule::TimeInterval { next, .. } => *next = s.f64s_exact(name, 1)?[0],
            Schedule::Times { next, at } => {
                let n = s.u64s_exact(name, 1)?[0];
                if n as usize > at.len() {
                    return Err(crate::state::StateError::Code {
                        name: name.into(),
                        code: n,
                    });
                }
                *next = n as usize;
            }
            Schedule::StepInterval { .. } | Schedule::WallInterval { .. } | Schedule::Never => {}
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn clock(t: f64, steps: u64) -> Clock {
        Clock {
            t,
            steps,
            dt: 0.5,
            wall_s: 0.0,
        }
    }

    #[test]
    fn schedules_act_once_each_at_or_after_their_times() {
        let mut probe = Schedule::every_ms(1.0);
        let mut frame = Schedule::every_ms(2.0);
        let mut maps = Schedule::at_ms([5.0, 1.0]);
        let mut tenth = Schedule::every_steps(4);
        let mut never = Schedule::every_ms(f64::INFINITY);
        let (mut p, mut f, mut m, mut s, mut n) = (vec![], vec![], vec![], vec![], vec![]);
        for k in 1..=12u64 {
            let c = clock(0.5 * k as f64, k);
            probe.poll(&c, |t| p.push(t));
            frame.poll(&c, |t| f.push(t));
            maps.poll(&c, |at| m.push((c.t, at)));
            tenth.poll(&c, |t| s.push(t));
            never.poll(&c, |t| n.push(t));
        }
        assert_eq!(p, vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        assert_eq!(f, vec![2.0, 4.0, 6.0]);
        assert_eq!(m, vec![(1.0, 1.0), (5.0, 5.0)]);
        assert_eq!(s, vec![2.0, 4.0, 6.0]);
        assert!(n.is_empty());
        // A step over several listed times acts for each; an interval acts once.
        let mut maps = Schedule::at_ms([1.0, 2.0, 3.0]);
        let mut every = Schedule::every_ms(1.0);
        let (mut m, mut e) = (vec![], vec![]);
        let c = clock(3.5, 1);
        maps.poll(&c, |at| m.push(at));
        every.poll(&c, |t| e.push(t));
        assert_eq!(m, vec![1.0, 2.0, 3.0]);
        assert_eq!(e, vec![3.5]);
        // ... and does not catch up on the steps after: next at 4.
        for t in [3.75, 4.0] {
            every.poll(&clock(t, 2), |t| e.push(t));
        }
        assert_eq!(e, vec![3.5, 4.0]);
        // The slack is relative: at t ≈ 1e6 ms a rounding of 1e-7 ms still counts.
        let mut late = Schedule::every_ms(1e6);
        let mut l = vec![];
        late.poll(&clock(1e6 - 1e-7, 1), |t| l.push(t));
        late.poll(&clock(1e6 + 1.0, 2), |t| l.push(t));
        assert_eq!(l, vec![1e6 - 1e-7]);
        // Wall time.
        let mut w = Schedule::every_wall_s(0.25);
        let mut hits = 0;
        for wall in [0.1, 0.3, 0.35, 0.6, 0.7] {
            let c = Clock {
                wall_s: wall,
                ..clock(1.0, 1)
            };
            w.poll(&c, |_| hits += 1);
        }
        assert_eq!(hits, 2);
    }
}
