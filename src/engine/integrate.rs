//! Time-integration schemes (SPEC §3) as sub-model slots. A scheme is chosen
//! once when the scene is assembled and compiled into the step (the force
//! passes are generic over it, like the contact sub-models). Each scheme
//! declares the per-body state it needs beyond position, velocity and
//! acceleration, and the bodies' buffers are sized from that declaration.
//!
//! Every scheme evaluates the forces once per step, on one predicted state
//! (positions `x`, velocities `vp`) shared by all bodies; `vp` is the
//! velocity the damping and the friction see. The corrector of one step is
//! fused with the predictor of the next, so each body's state is read and
//! written once per step.
//!
//! | scheme | formal order | force calls / step | damping sees | state beyond x, v, a |
//! | --- | --- | --- | --- | --- |
//! | `beeman` | 2 (positions 3rd-order locally) | 1 | Beeman's predicted v(t+dt) | a(t−dt) |
//! | `verlet` | 2 | 1 | the half-step velocity v(t+dt/2) | none |
//! | `euler` (symplectic) | 1 | 1 | v(t), one step behind the positions | none |
//! | `gear` (5th order) | 5 (with smooth forces) | 1 | Gear's predicted v(t+dt) | 3 higher derivatives (translation), 3 (spin) |
//!
//! With forces that switch on and off at contact and a velocity-dependent
//! dashpot, the measured orders are lower (SPEC §6): see `cannonball check`
//! and `scenarios/convergence.toml`.

use super::V3;
use crate::scenario::params::Scheme as SchemeKind;

/// A time-integration scheme. Per body and per vector quantity it advances
/// `x` (position) or, for the spin, the angular velocity `w`:
///
/// - `translate` runs once per step after the forces on the predicted state
///   are known: it corrects (or, with `init`, starts up from the forces on
///   the initial state) and predicts the next step, returning the predicted
///   position and writing the predicted velocity into `vp`.
/// - `spin` does the same for the angular velocity (a first-order equation).
///
/// `h` holds the scheme's own per-body history (`HIST` vectors for the
/// translation, `SPIN_HIST` for the spin).
#[allow(clippy::too_many_arguments)]
pub trait Scheme: Send + Sync + 'static {
    const KIND: SchemeKind;
    /// History vectors per body for the translation, beyond x, v, vp, a.
    const HIST: usize;
    /// History vectors per body for the spin, beyond w, wp, alpha.
    const SPIN_HIST: usize;
    /// The corrector moves the position (then the gather pass writes `x`).
    const CORRECTS_X: bool;

    /// Correct with `a_new` (the acceleration on the predicted state), or
    /// start up when `init`, then predict: returns x(t+dt) predicted and
    /// writes the velocity the next force evaluation uses into `vp`.
    fn translate(
        init: bool,
        x: &mut V3,
        v: &mut V3,
        vp: &mut V3,
        a: &mut V3,
        h: &mut [V3],
        a_new: V3,
        dt: f64,
    ) -> V3;

    /// The same for the spin: corrects `w` with the angular acceleration
    /// `al_new` and writes the angular velocity the next force evaluation
    /// uses into `wp`.
    fn spin(init: bool, w: &mut V3, wp: &mut V3, al: &mut V3, h: &mut [V3], al_new: V3, dt: f64);
}

/// Beeman's predictor–corrector (SPEC §3, paper §2.6):
/// r(t+dt) = r + v dt + (2/3 a − 1/6 a_prev) dt²,
/// v_p = v + (3/2 a − 1/2 a_prev) dt, a(t+dt) = F(r(t+dt), v_p)/m,
/// v(t+dt) = v + (1/3 a(t+dt) + 5/6 a − 1/6 a_prev) dt.
/// Start-up: a_prev = a(0).
pub struct Beeman;

impl Scheme for Beeman {
    const KIND: SchemeKind = SchemeKind::Beeman;
    const HIST: usize = 1;
    const SPIN_HIST: usize = 1;
    const CORRECTS_X: bool = false;

    #[inline(always)]
    fn translate(
        init: bool,
        x: &mut V3,
        v: &mut V3,
        vp: &mut V3,
        a: &mut V3,
        h: &mut [V3],
        a_new: V3,
        dt: f64,
    ) -> V3 {
        let [a_prev] = h else { unreachable!() };
        beeman_correct(init, v, a, a_prev, a_new, dt);
        let xn = *x + *v * dt + (*a * (2.0 / 3.0) - *a_prev * (1.0 / 6.0)) * (dt * dt);
        *vp = *v + (*a * 1.5 - *a_prev * 0.5) * dt;
        xn
    }

    #[inline(always)]
    fn spin(init: bool, w: &mut V3, wp: &mut V3, al: &mut V3, h: &mut [V3], al_new: V3, dt: f64) {
        let [al_prev] = h else { unreachable!() };
        beeman_correct(init, w, al, al_prev, al_new, dt);
        *wp = *w + (*al * 1.5 - *al_prev * 0.5) * dt;
    }
}

#[inline(always)]
fn beeman_correct(init: bool, v: &mut V3, a: &mut V3, a_prev: &mut V3, a_new: V3, dt: f64) {
    if init {
        *a = a_new;
        *a_prev = a_new;
    } else {
        // SPEC §3: v += (1/3 a(t+dt) + 5/6 a − 1/6 a_prev) dt
        *v += (a_new * (1.0 / 3.0) + *a * (5.0 / 6.0) - *a_prev * (1.0 / 6.0)) * dt;
        *a_prev = *a;
        *a = a_new;
    }
}

/// Velocity Verlet: v(t+dt/2) = v + a dt/2, r(t+dt) = r + v(t+dt/2) dt,
/// a(t+dt) = F(r(t+dt), v(t+dt/2))/m, v(t+dt) = v(t+dt/2) + a(t+dt) dt/2.
pub struct Verlet;

impl Scheme for Verlet {
    const KIND: SchemeKind = SchemeKind::Verlet;
    const HIST: usize = 0;
    const SPIN_HIST: usize = 0;
    const CORRECTS_X: bool = false;

    #[inline(always)]
    fn translate(
        init: bool,
        x: &mut V3,
        v: &mut V3,
        vp: &mut V3,
        a: &mut V3,
        _: &mut [V3],
        a_new: V3,
        dt: f64,
    ) -> V3 {
        if !init {
            *v = *vp + a_new * (0.5 * dt);
        }
        *a = a_new;
        let vh = *v + *a * (0.5 * dt);
        *vp = vh;
        *x + vh * dt
    }

    #[inline(always)]
    fn spin(init: bool, w: &mut V3, wp: &mut V3, al: &mut V3, _: &mut [V3], al_new: V3, dt: f64) {
        if !init {
            *w = *wp + al_new * (0.5 * dt);
        }
        *al = al_new;
        *wp = *w + *al * (0.5 * dt);
    }
}

/// Symplectic Euler, positions first: r(t+dt) = r + v dt,
/// v(t+dt) = v + F(r(t+dt), v)/m dt. First order; symplectic for
/// conservative forces; the damping sees the velocity one step behind the
/// positions. Keeps no history (the acceleration is stored for observers).
pub struct SymplecticEuler;

impl Scheme for SymplecticEuler {
    const KIND: SchemeKind = SchemeKind::Euler;
    const HIST: usize = 0;
    const SPIN_HIST: usize = 0;
    const CORRECTS_X: bool = false;

    #[inline(always)]
    fn translate(
        init: bool,
        x: &mut V3,
        v: &mut V3,
        vp: &mut V3,
        a: &mut V3,
        _: &mut [V3],
        a_new: V3,
        dt: f64,
    ) -> V3 {
        if !init {
            *v += a_new * dt;
        }
        *a = a_new;
        *vp = *v;
        *x + *v * dt
    }

    #[inline(always)]
    fn spin(init: bool, w: &mut V3, wp: &mut V3, al: &mut V3, _: &mut [V3], al_new: V3, dt: f64) {
        if !init {
            *w += al_new * dt;
        }
        *al = al_new;
        *wp = *w;
    }
}

/// Gear's predictor–corrector of 5th order (Allen & Tildesley, app. E;
/// Pöschel & Schwager, §2.1): the position and its first five derivatives,
/// scaled as r_k = dt^k/k! d^k r/dt^k, predicted by the Taylor series
/// (Pascal's triangle), then corrected with Δ = (a(t+dt) − a_p) dt²/2 as
/// r_k += c_k Δ, c = (3/16, 251/360, 1, 11/18, 1/6, 1/60) (the values for
/// second-order equations). The spin ω is a first-order equation: ω and its
/// first four derivatives, corrected with c = (251/720, 1, 11/12, 1/3, 1/24).
/// Start-up: the higher derivatives are zero.
///
/// History: the predicted a and r_3..r_5 (translation); the predicted α and
/// w_2..w_4 (spin). `a`/`alpha` hold the corrected values.
pub struct Gear;

const GEAR2: [f64; 6] = [
    3.0 / 16.0,
    251.0 / 360.0,
    1.0,
    11.0 / 18.0,
    1.0 / 6.0,
    1.0 / 60.0,
];
const GEAR1: [f64; 5] = [251.0 / 720.0, 1.0, 11.0 / 12.0, 1.0 / 3.0, 1.0 / 24.0];

impl Scheme for Gear {
    const KIND: SchemeKind = SchemeKind::Gear;
    const HIST: usize = 4;
    const SPIN_HIST: usize = 4;
    const CORRECTS_X: bool = true;

    #[inline(always)]
    fn translate(
        init: bool,
        x: &mut V3,
        v: &mut V3,
        vp: &mut V3,
        a: &mut V3,
        h: &mut [V3],
        a_new: V3,
        dt: f64,
    ) -> V3 {
        let [ap, r3, r4, r5] = h else { unreachable!() };
        let half = 0.5 * dt * dt;
        if init {
            *r3 = V3::zeros();
            *r4 = V3::zeros();
            *r5 = V3::zeros();
        } else {
            // Corrector on the predicted values (x and vp hold the predicted
            // position and velocity, ap, r3..r5 the predicted rest).
            let d = (a_new - *ap) * half;
            *x += d * GEAR2[0];
            *v = *vp + d * (GEAR2[1] / dt);
            *r3 += d * GEAR2[3];
            *r4 += d * GEAR2[4];
            *r5 += d * GEAR2[5];
        }
        *a = a_new;
        // Predictor (Taylor series of the scaled derivatives).
        let r1 = *v * dt;
        let r2 = *a * half;
        let xn = *x + r1 + r2 + *r3 + *r4 + *r5;
        *vp = (r1 + r2 * 2.0 + *r3 * 3.0 + *r4 * 4.0 + *r5 * 5.0) * (1.0 / dt);
        *ap = (r2 + *r3 * 3.0 + *r4 * 6.0 + *r5 * 10.0) * (1.0 / half);
        *r3 += *r4 * 4.0 + *r5 * 10.0;
        *r4 += *r5 * 5.0;
        xn
    }

    #[inline(always)]
    fn spin(init: bool, w: &mut V3, wp: &mut V3, al: &mut V3, h: &mut [V3], al_new: V3, dt: f64) {
        let [alp, w2, w3, w4] = h else { unreachable!() };
        if init {
            *w2 = V3::zeros();
            *w3 = V3::zeros();
            *w4 = V3::zeros();
        } else {
            let d = (al_new - *alp) * dt;
            *w = *wp + d * GEAR1[0];
            *w2 += d * GEAR1[2];
            *w3 += d * GEAR1[3];
            *w4 += d * GEAR1[4];
        }
        *al = al_new;
        let w1 = *al * dt;
        *wp = *w + w1 + *w2 + *w3 + *w4;
        *alp = (w1 + *w2 * 2.0 + *w3 * 3.0 + *w4 * 4.0) * (1.0 / dt);
        *w2 += *w3 * 3.0 + *w4 * 6.0;
        *w3 += *w4 * 4.0;
    }
}

/// The spectral radius of one step of scheme `S` on the damped oscillator
/// x'' = −ω0² x − 2 ζ ω0 v_p (unit mass, the damping on the velocity the
/// scheme evaluates forces with), at h = ω0·dt. The step map is linear in the
/// scheme's state (predicted position, v, v_p, a, history); its matrix is
/// built column by column by running the implemented `translate` on the
/// unit states, so the limit is that of the code, not of a textbook.
pub fn spectral_radius<S: Scheme>(h: f64, zeta: f64) -> f64 {
    let (dt, w0) = (1.0, h);
    step_map_radius(4 + S::HIST, |s, out| {
        // State: [x_pred, v, vp, a, hist...] as the x components.
        let mut x = V3::new(s[0], 0.0, 0.0);
        let mut v = V3::new(s[1], 0.0, 0.0);
        let mut vp = V3::new(s[2], 0.0, 0.0);
        let mut a = V3::new(s[3], 0.0, 0.0);
        let mut hist = [V3::zeros(); 8];
        for k in 0..S::HIST {
            hist[k] = V3::new(s[4 + k], 0.0, 0.0);
        }
        let a_new = -(w0 * w0) * x.x - 2.0 * zeta * w0 * vp.x;
        let xn = S::translate(
            false,
            &mut x,
            &mut v,
            &mut vp,
            &mut a,
            &mut hist[..S::HIST],
            V3::new(a_new, 0.0, 0.0),
            dt,
        );
        out[..4].copy_from_slice(&[xn.x, v.x, vp.x, a.x]);
        for k in 0..S::HIST {
            out[4 + k] = hist[k].x;
        }
    })
}

/// The spectral radius of a linear step map on `n` state variables: its
/// matrix built column by column by applying `step(state, next)` to the unit
/// states, then its largest eigenvalue modulus (nalgebra).
pub fn step_map_radius(n: usize, step: impl Fn(&[f64], &mut [f64])) -> f64 {
    let mut m = nalgebra::DMatrix::<f64>::zeros(n, n);
    let (mut s, mut out) = (vec![0.0; n], vec![0.0; n]);
    for col in 0..n {
        s.fill(0.0);
        s[col] = 1.0;
        out.fill(0.0);
        step(&s, &mut out);
        for (r, o) in out.iter().enumerate() {
            m[(r, col)] = *o;
        }
    }
    m.complex_eigenvalues()
        .iter()
        .map(|z| z.norm())
        .fold(0.0, f64::max)
}

/// The stability limit of scheme `S` on ω0·dt at damping ratio `zeta`: the
/// first h at which the step's spectral radius exceeds 1 (see
/// [`first_unstable`]). `None` when stable up to h = 20.
pub fn stability_limit<S: Scheme>(zeta: f64) -> Option<f64> {
    first_unstable(|h| spectral_radius::<S>(h, zeta))
}

/// The largest h for which `radius(h)` stays at most 1 (to 1e-9): a
/// geometric scan from h = 0.01 by 5%, then bisection to 1e-4 relative.
/// `Some(0.0)` when already unstable at 0.01, `None` when stable up to 20.
pub fn first_unstable(radius: impl Fn(f64) -> f64) -> Option<f64> {
    let unstable = |h: f64| radius(h) > 1.0 + 1e-9;
    let mut lo = 0.01;
    if unstable(lo) {
        return Some(0.0);
    }
    let mut hi = lo;
    loop {
        hi *= 1.05;
        if hi > 20.0 {
            return None;
        }
        if unstable(hi) {
            break;
        }
        lo = hi;
    }
    while (hi - lo) > 1e-4 * hi {
        let mid = 0.5 * (lo + hi);
        if unstable(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    Some(lo)
}

/// [`stability_limit`] for a scheme named at run time.
pub fn limit_of(kind: SchemeKind, zeta: f64) -> Option<f64> {
    match kind {
        SchemeKind::Beeman => stability_limit::<Beeman>(zeta),
        SchemeKind::Verlet => stability_limit::<Verlet>(zeta),
        SchemeKind::Euler => stability_limit::<SymplecticEuler>(zeta),
        SchemeKind::Gear => stability_limit::<Gear>(zeta),
    }
}

/// Formal order, force calls per step and the velocity the damping sees,
/// for tables and reports.
pub fn describe(kind: SchemeKind) -> (u32, u32, &'static str) {
    match kind {
        SchemeKind::Beeman => (2, 1, "Beeman's predicted v(t+dt)"),
        SchemeKind::Verlet => (2, 1, "half-step v(t+dt/2)"),
        SchemeKind::Euler => (1, 1, "v(t), one step behind"),
        SchemeKind::Gear => (5, 1, "Gear's predicted v(t+dt)"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Gear's step against the textbook predictor–corrector, written here
    /// from the table and not from the code (Allen & Tildesley, §3.2): the
    /// Nordsieck vector r = (x, v dt, a dt²/2!, x⁽³⁾ dt³/3!, x⁽⁴⁾ dt⁴/4!,
    /// x⁽⁵⁾ dt⁵/5!) is predicted by Pascal's triangle, the force is taken at
    /// the predicted x and v, and r += c Δ with Δ = a dt²/2 − r₂ and
    /// c = (3/16, 251/360, 1, 11/18, 1/6, 1/60). The corrected position and
    /// velocity agree step by step on a damped oscillator, which pins every
    /// coefficient (the orders alone do not pin c₀: any c₀ keeps order 5).
    #[test]
    fn gear_is_the_textbook_predictor_corrector() {
        const C: [f64; 6] = [
            3.0 / 16.0,
            251.0 / 360.0,
            1.0,
            11.0 / 18.0,
            1.0 / 6.0,
            1.0 / 60.0,
        ];
        let binom = |n: usize, k: usize| -> f64 {
            (0..k).fold(1.0, |acc, i| acc * (n - i) as f64 / (i + 1) as f64)
        };
        let (zeta, dt) = (0.1f64, 0.1);
        let force = |x: f64, v: f64| -x - 2.0 * zeta * v;
        // The textbook, from x = 1 at rest with the higher derivatives zero.
        let mut r = [1.0, 0.0, force(1.0, 0.0) * dt * dt / 2.0, 0.0, 0.0, 0.0];
        // The code, from the same state.
        let (mut x, mut v, mut vp, mut a) = (
            V3::new(1.0, 0.0, 0.0),
            V3::zeros(),
            V3::zeros(),
            V3::zeros(),
        );
        let mut hist = [V3::zeros(); 4];
        let a0 = V3::new(force(1.0, 0.0), 0.0, 0.0);
        let mut xn = Gear::translate(true, &mut x, &mut v, &mut vp, &mut a, &mut hist, a0, dt);
        let mut worst = 0.0f64;
        for step in 0..300 {
            let mut rp = [0.0; 6];
            for (i, p) in rp.iter_mut().enumerate() {
                *p = (i..6).map(|j| binom(j, i) * r[j]).sum();
            }
            let a_new = force(rp[0], rp[1] / dt);
            let delta = a_new * dt * dt / 2.0 - rp[2];
            for i in 0..6 {
                r[i] = rp[i] + C[i] * delta;
            }
            x = xn;
            let an = V3::new(force(x.x, vp.x), 0.0, 0.0);
            xn = Gear::translate(false, &mut x, &mut v, &mut vp, &mut a, &mut hist, an, dt);
            let err = (x.x - r[0]).abs().max((v.x - r[1] / dt).abs());
            assert!(
                err < 1e-12,
                "step {step}: x {} vs {}, v {} vs {}",
                x.x,
                r[0],
                v.x,
                r[1] / dt
            );
            worst = worst.max(err);
        }
        // The oscillator really moved (and decayed) over the 30 periods/2π.
        assert!(r[0].abs() < 0.5 && worst < 1e-12, "{r:?}");
    }

    #[test]
    fn verlet_limit_matches_its_closed_form() {
        // Damping on the half-step velocity: ω·dt < 2(√(1+ζ²) − ζ).
        for zeta in [0.0f64, 0.1, 0.2, 0.5, 1.0, 2.0] {
            let want = 2.0 * ((1.0 + zeta * zeta).sqrt() - zeta);
            let got = stability_limit::<Verlet>(zeta).unwrap();
            assert!(
                (got - want).abs() < 2e-3 * want,
                "ζ = {zeta}: {got} vs {want}"
            );
        }
    }

    #[test]
    fn undamped_euler_limit_is_two() {
        let got = stability_limit::<SymplecticEuler>(0.0).unwrap();
        assert!((got - 2.0).abs() < 2e-3, "{got}");
    }

    #[test]
    fn damping_lowers_every_limit() {
        for kind in [
            SchemeKind::Beeman,
            SchemeKind::Verlet,
            SchemeKind::Euler,
            SchemeKind::Gear,
        ] {
            let a = limit_of(kind, 0.05).unwrap();
            let b = limit_of(kind, 0.5).unwrap();
            assert!(b < a, "{kind:?}: {a} at ζ = 0.05, {b} at ζ = 0.5");
        }
    }

    #[test]
    fn gear_predicts_a_quintic_exactly() {
        // x(t) = t³/6 (constant jerk): once the history holds the exact
        // derivatives, Gear's predictor is exact and every correction is
        // zero, step after step.
        let dt = 0.1f64;
        let (mut v, mut a) = (V3::zeros(), V3::zeros());
        // The predicted state at t = dt.
        let mut xn = V3::repeat(dt * dt * dt / 6.0);
        let mut vp = V3::repeat(dt * dt / 2.0);
        let mut h = [
            V3::repeat(dt),
            V3::repeat(dt * dt * dt / 6.0),
            V3::zeros(),
            V3::zeros(),
        ];
        for k in 1..=20 {
            let t = k as f64 * dt;
            let mut x = xn;
            xn = Gear::translate(
                false,
                &mut x,
                &mut v,
                &mut vp,
                &mut a,
                &mut h,
                V3::repeat(t),
                dt,
            );
            assert!((x.x - t * t * t / 6.0).abs() < 1e-12, "x({t}) = {}", x.x);
            assert!((v.x - t * t / 2.0).abs() < 1e-12, "v({t}) = {}", v.x);
        }
    }

    /// Largest position error over one period of x'' = −x, x(0) = 1, at step dt.
    fn oscillator_error<S: Scheme>(dt: f64) -> f64 {
        let (mut x, mut v, mut vp, mut a) = (
            V3::new(1.0, 0.0, 0.0),
            V3::zeros(),
            V3::zeros(),
            V3::zeros(),
        );
        let mut h = [V3::zeros(); 4];
        let h = &mut h[..S::HIST];
        let a0 = -x;
        let mut xn = S::translate(true, &mut x, &mut v, &mut vp, &mut a, h, a0, dt);
        let steps = (2.0 * std::f64::consts::PI / dt).round() as usize;
        let mut err = 0.0f64;
        for k in 1..=steps {
            x = xn;
            let a_new = -x;
            xn = S::translate(false, &mut x, &mut v, &mut vp, &mut a, h, a_new, dt);
            err = err.max((x.x - (k as f64 * dt).cos()).abs());
        }
        err
    }

    #[test]
    fn orders_on_a_smooth_oscillator() {
        // Error ratio between dt and dt/2: 2^order.
        let order = |e1: f64, e2: f64| (e1 / e2).log2();
        let b = order(
            oscillator_error::<Beeman>(0.02),
            oscillator_error::<Beeman>(0.01),
        );
        let v = order(
            oscillator_error::<Verlet>(0.02),
            oscillator_error::<Verlet>(0.01),
        );
        let e = order(
            oscillator_error::<SymplecticEuler>(0.02),
            oscillator_error::<SymplecticEuler>(0.01),
        );
        let g = order(
            oscillator_error::<Gear>(0.02),
            oscillator_error::<Gear>(0.01),
        );
        assert!((b - 2.0).abs() < 0.2, "Beeman order {b}");
        assert!((v - 2.0).abs() < 0.2, "Verlet order {v}");
        assert!((e - 1.0).abs() < 0.2, "symplectic Euler order {e}");
        assert!(g > 3.5, "Gear order {g}");
    }
}

#[cfg(test)]
mod limits_table {
    use super::*;

    /// `cargo test --release --lib limits_table -- --nocapture` prints the
    /// table docs/numerics.md quotes; the assertions check its anchors: undamped
    /// second-order schemes at ω·dt = 2, Beeman ≈ 0.55 at ζ = 0.5 (SPEC §6),
    /// symplectic Euler on velocity Verlet's limit (it is the same leapfrog
    /// map in staggered variables), Gear far below both once damped.
    #[test]
    fn stability_limits_of_every_scheme() {
        let zetas = [0.0, 0.1, 0.2, 0.3, 0.5, 0.7, 1.0, 1.5, 2.0];
        for kind in [
            SchemeKind::Beeman,
            SchemeKind::Verlet,
            SchemeKind::Euler,
            SchemeKind::Gear,
        ] {
            let row: Vec<String> = zetas
                .iter()
                .map(|&z| limit_of(kind, z).map_or("none".into(), |h| format!("{h:.3}")))
                .collect();
            println!("{:<17} {}", kind.name(), row.join("  "));
        }
        let at = |k, z| limit_of(k, z).unwrap();
        assert!((at(SchemeKind::Beeman, 0.0) - 2.0).abs() < 1e-2);
        assert!((at(SchemeKind::Beeman, 0.5) - 0.55).abs() < 0.01);
        for z in zetas {
            assert!((at(SchemeKind::Euler, z) - at(SchemeKind::Verlet, z)).abs() < 1e-3);
        }
        assert!(at(SchemeKind::Gear, 0.2) < 0.5 * at(SchemeKind::Beeman, 0.2));
    }
}
