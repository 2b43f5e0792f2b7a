//! The study's Beeman variant (`BeemanIntegrator.kt`), per body:
//!
//! ```text
//! a      = F(r, v; neighbours at t) / m                 (fresh each step)
//! r(t+dt) = r + v dt + (2/3) a dt² − (1/3) a_prev dt²   (SPEC §3: −1/6)
//! v_p    = v + (3/2) a dt − (1/2) a_prev dt
//! a_p    = F(r(t+dt), v_p; neighbours at t) / m          (their old states)
//! v(t+dt) = v + (1/3) a_p dt + (5/6) a dt − (1/6) a_prev dt
//! a_prev ← a
//! ```
//!
//! Start-up (each phase): a_prev = 0 for a body at rest (v = 0 exactly); for
//! a moving one, the force on the state one step back as the study's code
//! wrote it, r − v dt + F dt²/(2m) and v − F dt (F the force, not F/m),
//! against the others' current states. A ball in free flight gets
//! a_prev = g, the bodies of a fresh bed 0.
//!
//! Under a constant acceleration a body at rest ends each step 1/6 a dt²
//! ahead of the exact parabola (its start-up gives v₁ = 7/6 a dt, which the
//! −1/3 coefficient then offsets step after step); a moving one with
//! a_prev = a falls behind it by a t dt / 6 (first order: the position
//! lacks 1/6 a dt² every step).

use crate::engine::V3;
use crate::engine::integrate::{first_unstable, step_map_radius};

/// The study's Beeman variant (see the module).
pub struct StudyBeeman;

impl StudyBeeman {
    /// The predictor: r(t+dt) and v_p from a = a(t) and a_prev.
    #[inline(always)]
    pub fn predict(x: &V3, v: &V3, a: &V3, a_prev: &V3, dt: f64) -> (V3, V3) {
        let xn = x + v * dt + (a * (2.0 / 3.0) - a_prev * (1.0 / 3.0)) * (dt * dt);
        let vp = v + (a * 1.5 - a_prev * 0.5) * dt;
        (xn, vp)
    }

    /// The corrector: v(t+dt) from a_p (the force on the predicted state).
    #[inline(always)]
    pub fn correct(v: &V3, a: &V3, a_prev: &V3, a_p: &V3, dt: f64) -> V3 {
        v + (a_p * (1.0 / 3.0) + a * (5.0 / 6.0) - a_prev * (1.0 / 6.0)) * dt
    }

    /// The state one step back that the start-up evaluates the force on,
    /// for a body of mass `m` under the total force `f` (gravity included).
    #[inline(always)]
    pub fn backward(x: &V3, v: &V3, f: &V3, m: f64, dt: f64) -> (V3, V3) {
        (x - v * dt + f * (dt * dt / (2.0 * m)), v - f * dt)
    }
}

/// The spectral radius of one step of the study's scheme on the oscillator
/// a = −ω0² x − 2 ζ ω0 v (unit ω0, h = ω0·dt), when the corrector's force
/// sees the predicted displacement with weight `w`: 1 against a wall or a
/// body that does not move, 1/2 for the relative coordinate of two equal
/// bodies (each side sees its own predicted state and the other's old
/// one, so the pair's relative coordinate is evaluated half-way); in
/// general (m_i² + m_j²)/(m_i + m_j)². Built from [`StudyBeeman`] itself,
/// column by column on the state (x, v, a_prev).
pub fn spectral_radius(h: f64, zeta: f64, w: f64) -> f64 {
    let f = |x: f64, v: f64| -x - 2.0 * zeta * v;
    step_map_radius(3, |s, out| {
        let (x, v, ap) = (
            V3::new(s[0], 0.0, 0.0),
            V3::new(s[1], 0.0, 0.0),
            V3::new(s[2], 0.0, 0.0),
        );
        let a = V3::new(f(x.x, v.x), 0.0, 0.0);
        let (xp, vp) = StudyBeeman::predict(&x, &v, &a, &ap, h);
        let (xe, ve) = (x + (xp - x) * w, v + (vp - v) * w);
        let a_p = V3::new(f(xe.x, ve.x), 0.0, 0.0);
        let vn = StudyBeeman::correct(&v, &a, &ap, &a_p, h);
        out.copy_from_slice(&[xp.x, vn.x, a.x]);
    })
}

/// The largest ω0·dt at which the study's scheme is stable on that
/// oscillator (the scan and bisection of `integrate::first_unstable`);
/// `None` when stable up to 20.
pub fn stability_limit(zeta: f64, w: f64) -> Option<f64> {
    first_unstable(|h| spectral_radius(h, zeta, w))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Constant acceleration from rest with the study's start-up
    /// (a_prev = 0): v_n = (n + 1/6) a dt, r_n = (n²/2 + 1/6) a dt².
    #[test]
    fn at_rest_under_constant_acceleration() {
        let (dt, a) = (0.01, V3::new(0.0, 0.0, -9.81));
        let (mut x, mut v, mut ap) = (V3::zeros(), V3::zeros(), V3::zeros());
        for n in 1..=100 {
            let (xn, vp) = StudyBeeman::predict(&x, &v, &a, &ap, dt);
            let _ = vp;
            v = StudyBeeman::correct(&v, &a, &ap, &a, dt);
            x = xn;
            ap = a;
            let nf = n as f64;
            assert!((v.z - (nf + 1.0 / 6.0) * a.z * dt).abs() < 1e-12);
            let want = (nf * nf / 2.0 + 1.0 / 6.0) * a.z * dt * dt;
            assert!((x.z - want).abs() < 1e-12, "{n}: {} vs {want}", x.z);
        }
    }

    /// Without damping the scheme amplifies every oscillation: against a
    /// wall its spectral radius is 1 + h²/12 + O(h⁴), so no step is stable.
    /// Damped, it has a limit, which more damping lowers.
    #[test]
    fn undamped_it_has_no_stable_step_damped_it_has_a_limit() {
        assert_eq!(stability_limit(0.0, 1.0), Some(0.0));
        for h in [0.01, 0.03, 0.1] {
            let r = spectral_radius(h, 0.0, 1.0);
            let c = (r - 1.0) / (h * h);
            assert!((c - 1.0 / 12.0).abs() < 0.02 / 12.0, "h = {h}: {c}");
        }
        let l1 = stability_limit(0.1, 1.0).unwrap();
        let l5 = stability_limit(0.5, 1.0).unwrap();
        assert!(l1 > 1.0 && l1 < 2.0, "{l1}");
        assert!(l5 < l1, "{l5} vs {l1}");
        // Half-way evaluation (two equal beads) is a different map.
        let h = stability_limit(0.5, 0.5).unwrap();
        assert!((h - l5).abs() > 1e-3, "{h}");
    }
}
