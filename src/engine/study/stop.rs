//! The study's stop rules (`KineticEnergyAndTimeCutCondition.kt`), checked
//! before every step on the kinetic energy of that state:
//!
//! 1. the time limit (t ≥ max_time);
//! 2. a body outside |x|, |y| ≤ 3 W;
//! 3. once `window` energies are kept: when |KE − mean of the last `window`
//!    energies| < threshold, the phase ends if t > min_time — and before
//!    that the check returns without keeping this energy (the window stays
//!    as it was while the condition holds); otherwise the oldest energy
//!    leaves the window and this one enters;
//! 4. KE ≤ threshold and t > min_time.
//!
//! The same threshold serves both rules (`energyThreshold`); the profile
//! takes `ke_threshold` for it.

use serde::{Deserialize, Serialize};

/// What ended the phase.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StudyEnd {
    TimeLimit,
    Escaped,
    Stagnant,
    Settled,
}

/// The rule's state: the last `window` kinetic energies, oldest first in
/// ring order. Allocated once per phase; part of a checkpoint's cursor.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StudyStop {
    min_time: f64,
    max_time: f64,
    threshold: f64,
    ring: Vec<f64>,
    head: usize,
    len: usize,
    /// The mean of the window at the last check [J] (for the message).
    pub last_mean: f64,
}

impl StudyStop {
    pub fn new(min_time: f64, max_time: f64, threshold: f64, window: u32) -> Self {
        StudyStop {
            min_time,
            max_time,
            threshold,
            ring: vec![0.0; window.max(1) as usize],
            head: 0,
            len: 0,
            last_mean: f64::NAN,
        }
    }

    /// Check the state at time `t` with kinetic energy `ke`; `escaped`
    /// says whether a body is out of bounds. `dt` makes "t ≥ max_time"
    /// robust to the rounding of t.
    pub fn check(&mut self, t: f64, dt: f64, ke: f64, escaped: bool) -> Option<StudyEnd> {
        if t >= self.max_time - 0.5 * dt {
            return Some(StudyEnd::TimeLimit);
        }
        if escaped {
            return Some(StudyEnd::Escaped);
        }
        let n = self.ring.len();
        if self.len < n {
            self.ring[(self.head + self.len) % n] = ke;
            self.len += 1;
        } else {
            // The mean in the study's order (oldest first).
            let mut sum = 0.0;
            for k in 0..n {
                sum += self.ring[(self.head + k) % n];
            }
            let mean = sum / n as f64;
            self.last_mean = mean;
            if (mean - ke).abs() < self.threshold {
                return (t > self.min_time).then_some(StudyEnd::Stagnant);
            }
            self.ring[self.head] = ke;
            self.head = (self.head + 1) % n;
        }
        (t > self.min_time && ke <= self.threshold).then_some(StudyEnd::Settled)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stagnation_against_the_window_mean() {
        // A linear decay of 1 J/s sampled every 1 ms over a window of 10:
        // the mean lags by 5.5 ms, 5.5e-3 J: stagnant with a 6e-3 threshold
        // once past min_time, never with 5e-3.
        for (thr, want) in [(6e-3, Some(StudyEnd::Stagnant)), (5e-3, None)] {
            let mut r = StudyStop::new(0.05, 1.0, thr, 10);
            let mut end = None;
            for k in 0..200 {
                let t = k as f64 * 1e-3;
                end = r.check(t, 1e-3, 10.0 - t, false);
                if end.is_some() {
                    assert!(t > 0.05, "{t}");
                    break;
                }
            }
            assert_eq!(end, want, "threshold {thr}");
        }
    }

    #[test]
    fn time_limit_first_then_escape_then_energy() {
        let mut r = StudyStop::new(0.0, 1.0, 1.0, 3);
        assert_eq!(r.check(1.0, 1e-3, 0.0, true), Some(StudyEnd::TimeLimit));
        assert_eq!(r.check(0.5, 1e-3, 0.0, true), Some(StudyEnd::Escaped));
        assert_eq!(r.check(0.5, 1e-3, 0.5, false), Some(StudyEnd::Settled));
        // Not before min_time, even at zero energy.
        let mut r = StudyStop::new(0.6, 3.0, 1e-3, 1000);
        assert_eq!(r.check(0.6, 1e-3, 0.0, false), None);
    }
}
