//! When the time-stepping drivers write their outputs: probe samples, VTK frames and maps at
//! chosen times. One schedule for the electrical and the electromechanical drivers.

use crate::scenario::OutputSpec;
use crate::units;

/// The output times of a run (all in ms), advanced as the run reaches them.
#[derive(Debug, Clone)]
pub(super) struct Schedule {
    probe_every: f64,
    next_probe: f64,
    frame_every: f64,
    next_frame: f64,
    maps_at: Vec<f64>,
    next_map: usize,
}

/// Slack for "the run has reached this output time" (ms).
const EPS: f64 = 1e-9;

impl Schedule {
    /// From the scenario's `[output]`: probes every `probe_every_ms`, frames every `every_s`
    /// (never if unset), maps at each of `maps_at_s` (sorted).
    pub(super) fn new(o: &OutputSpec) -> Self {
        let frame_every = o.every_s.map_or(f64::INFINITY, |s| s * units::SECOND);
        let mut maps_at: Vec<f64> = o.maps_at_s.iter().map(|s| s * units::SECOND).collect();
        maps_at.sort_by(f64::total_cmp);
        Self {
            probe_every: o.probe_every_ms,
            next_probe: o.probe_every_ms,
            frame_every,
            next_frame: frame_every,
            maps_at,
            next_map: 0,
        }
    }

    /// Whether a probe sample is due at `t` (ms); if so, the next one is scheduled.
    pub(super) fn probe_due(&mut self, t: f64) -> bool {
        let due = t >= self.next_probe - EPS;
        if due {
            self.next_probe += self.probe_every;
        }
        due
    }

    /// Whether a frame is due at `t` (ms); if so, the next one is scheduled.
    pub(super) fn frame_due(&mut self, t: f64) -> bool {
        let due = t >= self.next_frame - EPS;
        if due {
            self.next_frame += self.frame_every;
        }
        due
    }

    /// The next map time (s) reached by `t` (ms), if any; call until `None`.
    pub(super) fn map_due(&mut self, t: f64) -> Option<f64> {
        let at = *self.maps_at.get(self.next_map)?;
        if t >= at - EPS {
            self.next_map += 1;
            Some(units::to_seconds(at))
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outputs_fire_once_each_at_or_after_their_times() {
        let o = OutputSpec {
            every_s: Some(0.002),
            maps_at_s: vec![0.005, 0.001],
            probe_every_ms: 1.0,
            ..Default::default()
        };
        let mut s = Schedule::new(&o);
        let (mut probes, mut frames, mut maps) = (vec![], vec![], vec![]);
        for k in 1..=12 {
            let t = 0.5 * k as f64; // ms
            if s.probe_due(t) {
                probes.push(t);
            }
            if s.frame_due(t) {
                frames.push(t);
            }
            while let Some(m) = s.map_due(t) {
                maps.push((t, m));
            }
        }
        assert_eq!(probes, vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        assert_eq!(frames, vec![2.0, 4.0, 6.0]);
        assert_eq!(maps, vec![(1.0, 0.001), (5.0, 0.005)]);
        let mut none = Schedule::new(&OutputSpec::default());
        assert!(!none.frame_due(1e12) && none.map_due(1e12).is_none());
    }
}
