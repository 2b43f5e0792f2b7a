//! The integration schemes one step at a time, against closed forms of the
//! motion they are given (no run, no contact): uniform acceleration, which
//! every scheme carries exactly (position, velocity, and the velocity the
//! forces see, at the time the scheme documents); constant jerk, which
//! Beeman's position and both of its velocities carry exactly; a polynomial
//! spin, which Gear's predictor carries exactly; and the spin's decay
//! ω' = −λ ω against e^{−λt} and, for Gear, the textbook predictor–corrector
//! for a first-order equation. The runs (physics, numerics) reach the spin
//! only through friction, and the predicted velocity only through the
//! dashpot, where a wrong coefficient moves a restitution by less than their
//! tolerance.

use cannonball::engine::V3;
use cannonball::engine::integrate::{Beeman, Gear, Scheme, SymplecticEuler, Verlet};

fn close(got: V3, want: V3, tol: f64) -> bool {
    (got - want).norm() <= tol * (1.0 + want.norm())
}

/// The state of one body, in the order the kernels hand it to a scheme.
struct Body {
    x: V3,
    v: V3,
    vp: V3,
    a: V3,
    h: [V3; 4],
}

impl Body {
    fn at(x: V3, v: V3) -> Body {
        Body {
            x,
            v,
            vp: v,
            a: V3::zeros(),
            h: [V3::zeros(); 4],
        }
    }
    /// One call of `translate`; returns the predicted position, which the
    /// gather pass makes the body's position before the next force call.
    fn translate<S: Scheme>(&mut self, init: bool, a_new: V3, dt: f64) -> V3 {
        S::translate(
            init,
            &mut self.x,
            &mut self.v,
            &mut self.vp,
            &mut self.a,
            &mut self.h[..S::HIST],
            a_new,
            dt,
        )
    }
    fn spin<S: Scheme>(&mut self, init: bool, al_new: V3, dt: f64) {
        S::spin(
            init,
            &mut self.x,
            &mut self.vp,
            &mut self.a,
            &mut self.h[..S::SPIN_HIST],
            al_new,
            dt,
        );
    }
}

/// Where each scheme's force call sees the velocity, as a fraction of the
/// step past the time of the corrected state (the module's table): Beeman's
/// and Gear's predicted v(t+dt), Verlet's half-step v(t+dt/2), symplectic
/// Euler's v(t).
fn seen_at<S: Scheme>() -> f64 {
    use cannonball::scenario::params::Scheme as K;
    match S::KIND {
        K::Beeman | K::Gear => 1.0,
        K::Verlet => 0.5,
        K::Euler => 0.0,
    }
}

/// Uniform acceleration g from x0, v0: after step k the corrected state is
/// x0 + v0 t + g t²/2 and v0 + g t at t = k dt (symplectic Euler, positions
/// first, lags by its own closed form: x_k = x0 + v0 t + g dt² k(k−1)/2),
/// and the velocity the next force call sees is v0 + g (t + s dt) with s as
/// documented.
fn uniform_acceleration<S: Scheme>() {
    let (x0, v0, g) = (
        V3::new(0.3, -1.2, 2.5),
        V3::new(1.5, 0.25, -0.75),
        V3::new(0.5, -2.0, -9.81),
    );
    let dt = 1e-3;
    let euler = S::KIND == cannonball::scenario::params::Scheme::Euler;
    let mut b = Body::at(x0, v0);
    let mut xn = b.translate::<S>(true, g, dt);
    for k in 0..=200 {
        if k > 0 {
            b.x = xn;
            xn = b.translate::<S>(false, g, dt);
        }
        let t = k as f64 * dt;
        let kf = k as f64;
        let x = if euler {
            x0 + v0 * t + g * (dt * dt * kf * (kf - 1.0) / 2.0)
        } else {
            x0 + v0 * t + g * (t * t / 2.0)
        };
        let xnext = if euler {
            x0 + v0 * (t + dt) + g * (dt * dt * (kf + 1.0) * kf / 2.0)
        } else {
            x0 + v0 * (t + dt) + g * ((t + dt) * (t + dt) / 2.0)
        };
        let what = format!("{:?} step {k}", S::KIND);
        assert!(close(b.x, x, 1e-12), "{what}: x {} vs {x}", b.x);
        assert!(close(b.v, v0 + g * t, 1e-12), "{what}: v {}", b.v);
        assert!(close(b.a, g, 1e-12), "{what}: a {}", b.a);
        let vs = v0 + g * (t + seen_at::<S>() * dt);
        assert!(
            close(b.vp, vs, 1e-12),
            "{what}: velocity seen {} vs {vs}",
            b.vp
        );
        assert!(
            close(xn, xnext, 1e-12),
            "{what}: predicted x {xn} vs {xnext}"
        );
    }
}

#[test]
fn every_scheme_carries_uniform_acceleration_exactly() {
    uniform_acceleration::<Beeman>();
    uniform_acceleration::<Verlet>();
    uniform_acceleration::<SymplecticEuler>();
    uniform_acceleration::<Gear>();
}

/// The same for the spin under a constant angular acceleration: ω0 + α t,
/// and the angular velocity the next torque call sees at t + s dt.
fn uniform_spin<S: Scheme>() {
    let (w0, al) = (V3::new(3.0, -1.0, 0.5), V3::new(-40.0, 25.0, 7.5));
    let dt = 1e-3;
    let mut b = Body::at(w0, w0);
    b.spin::<S>(true, al, dt);
    for k in 0..=200 {
        if k > 0 {
            b.spin::<S>(false, al, dt);
        }
        let t = k as f64 * dt;
        let what = format!("{:?} step {k}", S::KIND);
        assert!(close(b.x, w0 + al * t, 1e-12), "{what}: ω {}", b.x);
        assert!(close(b.a, al, 1e-12), "{what}: α {}", b.a);
        let ws = w0 + al * (t + seen_at::<S>() * dt);
        assert!(close(b.vp, ws, 1e-12), "{what}: ω seen {} vs {ws}", b.vp);
    }
}

#[test]
fn every_scheme_carries_a_constant_angular_acceleration_exactly() {
    uniform_spin::<Beeman>();
    uniform_spin::<Verlet>();
    uniform_spin::<SymplecticEuler>();
    uniform_spin::<Gear>();
}

/// Beeman's position r + v dt + (2/3 a − 1/6 a_prev) dt² is the Taylor
/// series to dt³ when a is linear in t, and both of its velocities (the
/// predicted v + (3/2 a − 1/2 a_prev) dt and the corrected
/// v + (1/3 a_new + 5/6 a − 1/6 a_prev) dt) are exact then: so under a
/// constant jerk j, with a_prev = a(−dt) given, every step is exact:
/// x = j t³/6, v = j t²/2, the velocity seen v(t + dt). Likewise the spin
/// under α = j t.
#[test]
fn beeman_is_exact_under_a_constant_jerk() {
    let j = V3::new(6.0, -3.0, 1.5);
    let dt = 0.01;
    let (xt, vt) = (|t: f64| j * (t * t * t / 6.0), |t: f64| j * (t * t / 2.0));
    // The state at t = 0 after its step: a(0) = 0, a_prev = a(−dt).
    let mut b = Body::at(V3::zeros(), V3::zeros());
    b.h[0] = -j * dt;
    // The predicted state at dt, exact.
    let mut xn = xt(dt);
    b.vp = vt(dt);
    for k in 1..=100 {
        let t = k as f64 * dt;
        b.x = xn;
        xn = b.translate::<Beeman>(false, j * t, dt);
        assert!(close(b.x, xt(t), 1e-12), "x({t}) = {} vs {}", b.x, xt(t));
        assert!(close(b.v, vt(t), 1e-12), "v({t}) = {} vs {}", b.v, vt(t));
        assert!(close(b.vp, vt(t + dt), 1e-12), "v seen at {t}: {}", b.vp);
        assert!(close(xn, xt(t + dt), 1e-12), "x predicted at {t}: {xn}");
    }
    // The spin: ω = j t²/2 under α = j t, from α_prev = α(−dt).
    let mut s = Body::at(V3::zeros(), vt(dt));
    s.h[0] = -j * dt;
    for k in 1..=100 {
        let t = k as f64 * dt;
        s.spin::<Beeman>(false, j * t, dt);
        assert!(close(s.x, vt(t), 1e-12), "ω({t}) = {} vs {}", s.x, vt(t));
        assert!(close(s.vp, vt(t + dt), 1e-12), "ω seen at {t}: {}", s.vp);
    }
}

/// Gear's spin is a fourth-order Nordsieck vector (ω, α dt, ω'' dt²/2,
/// ω''' dt³/6, ω'''' dt⁴/24): once it holds the exact derivatives of a
/// quartic ω = c t⁴/24, the predictor is exact and every correction zero.
#[test]
fn gear_spin_predicts_a_quartic_exactly() {
    let c = V3::new(24.0, -12.0, 3.0);
    let dt = 0.05;
    let w = |t: f64| c * (t.powi(4) / 24.0);
    let al = |t: f64| c * (t.powi(3) / 6.0);
    // The predicted state at t = dt (the history holds the predicted α and
    // the scaled ω'', ω''', ω'''' at dt).
    let mut s = Body::at(V3::zeros(), w(dt));
    s.h = [
        al(dt),
        c * (dt * dt / 2.0) * (dt * dt / 2.0),
        c * dt * (dt * dt * dt / 6.0),
        c * (dt.powi(4) / 24.0),
    ];
    for k in 1..=40 {
        let t = k as f64 * dt;
        s.spin::<Gear>(false, al(t), dt);
        assert!(close(s.x, w(t), 1e-12), "ω({t}) = {} vs {}", s.x, w(t));
        assert!(
            close(s.vp, w(t + dt), 1e-12),
            "ω predicted at {t}: {}",
            s.vp
        );
        assert!(
            close(s.h[0], al(t + dt), 1e-12),
            "α predicted at {t}: {}",
            s.h[0]
        );
    }
}

/// Gear's spin on ω' = −λ ω_p (the torque on the predicted spin) against
/// the textbook predictor–corrector for a first-order equation, written
/// here from the table (Allen & Tildesley, app. E; Gear 1971): the
/// Nordsieck vector r = (ω, ω' dt, ω'' dt²/2, ω''' dt³/6, ω'''' dt⁴/24) is
/// predicted by Pascal's triangle, the torque taken on the predicted ω, and
/// r += c Δ with Δ = α dt − r₁ and c = (251/720, 1, 11/12, 1/3, 1/24),
/// started with the higher derivatives zero. Step by step the corrected ω
/// and α agree, and both follow e^{−λt}.
#[test]
fn gear_spin_is_the_textbook_predictor_corrector() {
    const C: [f64; 5] = [251.0 / 720.0, 1.0, 11.0 / 12.0, 1.0 / 3.0, 1.0 / 24.0];
    let binom = |n: usize, k: usize| -> f64 {
        (0..k).fold(1.0, |acc, i| acc * (n - i) as f64 / (i + 1) as f64)
    };
    let (lambda, dt, w0) = (2.0f64, 0.01, 1.5);
    let torque = |w: f64| -lambda * w;
    let mut r = [w0, torque(w0) * dt, 0.0, 0.0, 0.0];
    let mut s = Body::at(V3::new(w0, 0.0, 0.0), V3::zeros());
    s.spin::<Gear>(true, V3::new(torque(w0), 0.0, 0.0), dt);
    let mut worst = 0.0f64;
    for step in 1..=300 {
        let mut rp = [0.0; 5];
        for (i, p) in rp.iter_mut().enumerate() {
            *p = (i..5).map(|j| binom(j, i) * r[j]).sum();
        }
        let delta = torque(rp[0]) * dt - rp[1];
        for i in 0..5 {
            r[i] = rp[i] + C[i] * delta;
        }
        s.spin::<Gear>(false, V3::new(torque(s.vp.x), 0.0, 0.0), dt);
        let err = (s.x.x - r[0]).abs().max((s.a.x - r[1] / dt).abs());
        assert!(
            err < 1e-12,
            "step {step}: ω {} vs {}, α {} vs {}",
            s.x.x,
            r[0],
            s.a.x,
            r[1] / dt
        );
        let t = step as f64 * dt;
        let exact = w0 * (-lambda * t).exp();
        worst = worst.max((s.x.x - exact).abs() / w0);
    }
    // The textbook itself follows e^{−λt}, to the error of its start-up
    // with the higher derivatives zero (ω'' dt²/2 = λ² ω0 dt²/2 left out).
    assert!(
        worst < lambda * lambda * dt * dt / 2.0,
        "Gear's spin against e^(-λt): {worst:e}"
    );
}

/// Largest relative error of ω over t in [0, 1] on ω' = −λ ω seen (λ = 2)
/// at step dt.
fn decay_error<S: Scheme>(dt: f64) -> f64 {
    let (lambda, w0) = (2.0f64, 1.0);
    let mut s = Body::at(V3::new(w0, 0.0, 0.0), V3::zeros());
    s.spin::<S>(true, V3::new(-lambda * w0, 0.0, 0.0), dt);
    let steps = (1.0 / dt).round() as usize;
    let mut err = 0.0f64;
    for k in 1..=steps {
        s.spin::<S>(false, -s.vp * lambda, dt);
        err = err.max((s.x.x - (-lambda * k as f64 * dt).exp()).abs());
    }
    err
}

/// The spin's order on the decay against e^{−λt}: the error ratio between
/// dt and dt/2 is 2^order. Beeman 2; Gear 2 here, its start-up's: it
/// starts with ω'' = 0 where ω'' = λ² ω0, an error of λ² ω0 dt²/2 that
/// its 4th-order steps carry (its steps are pinned by the textbook test);
/// Verlet 1, like symplectic Euler: its torque sees the half-step spin, so
/// a step multiplies ω by (1 − λ dt/2)² = 1 − λ dt + λ² dt²/4 where
/// e^{−λ dt} has λ² dt²/2.
#[test]
fn each_scheme_spins_down_at_its_order() {
    let order = |e: fn(f64) -> f64| (e(0.02) / e(0.01)).log2();
    let b = order(decay_error::<Beeman>);
    let v = order(decay_error::<Verlet>);
    let e = order(decay_error::<SymplecticEuler>);
    let g = order(decay_error::<Gear>);
    assert!((b - 2.0).abs() < 0.2, "Beeman order {b}");
    assert!((v - 1.0).abs() < 0.2, "Verlet order {v}");
    assert!((e - 1.0).abs() < 0.2, "symplectic Euler order {e}");
    assert!((g - 2.0).abs() < 0.2, "Gear order {g}");
}
