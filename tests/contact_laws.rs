//! The contact laws of `src/engine/contact.rs` one contact at a time (SPEC §2,
//! paper eqs. 1–4): each sub-model against its defining law and the energy
//! balance it must close, and the linear oscillator's closed forms against an
//! independent numerical solution of m ξ'' = −k ξ − γ ξ'. A pure-function
//! test binary, fast enough to be the mutation audit's target for this file.

use cannonball::engine::V3;
use cannonball::engine::contact::{
    CoulombTangential, Hooke, NoTangential, Normal, Oscillator, PairCoef, PaperTangential,
    Tangential, contact,
};
use cannonball::scenario::params::PairParams;

fn coef(kn: f64, kt: f64, gamma: f64, mu: f64) -> PairCoef {
    PairCoef {
        kn,
        kt,
        gamma,
        mu,
        mu_r: 0.0,
    }
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
}

fn vclose(a: &V3, b: &V3, tol: f64) -> bool {
    (a - b).norm() <= tol * (1.0 + a.norm().max(b.norm()))
}

/// A small deterministic generator (xorshift64*), values in [lo, hi).
struct Rng(u64);
impl Rng {
    fn next(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let u = (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64;
        lo + (hi - lo) * u
    }
    fn unit(&mut self) -> V3 {
        loop {
            let v = V3::new(
                self.next(-1.0, 1.0),
                self.next(-1.0, 1.0),
                self.next(-1.0, 1.0),
            );
            let n = v.norm();
            if n > 0.1 && n <= 1.0 {
                return v / n;
            }
        }
    }
}

#[test]
fn pair_coefficients_are_taken_from_the_pair_parameters() {
    let c = PairCoef::from(PairParams {
        kn: 1.5e6,
        kt: 2.5e5,
        gamma: 42.0,
        mu: 0.37,
    });
    assert_eq!(c, coef(1.5e6, 2.5e5, 42.0, 0.37));
}

#[test]
fn hooke_is_a_linear_spring_whose_energy_is_the_integral_of_its_force() {
    let c = coef(3.0e5, 0.0, 7.0, 0.0);
    for xi in [1e-6, 2e-3, 0.01] {
        // F = k ξ (eq. 1) and E = ½ k ξ²: E' = F, E(0) = 0, E(2ξ) = 4 E(ξ)
        assert!(close(Hooke::elastic(&c, xi), 3.0e5 * xi, 1e-15));
        assert!(close(Hooke::energy(&c, xi), 0.5 * 3.0e5 * xi * xi, 1e-15));
        let h = xi * 1e-4;
        let de = (Hooke::energy(&c, xi + h) - Hooke::energy(&c, xi - h)) / (2.0 * h);
        assert!(close(de, Hooke::elastic(&c, xi), 1e-8), "{de}");
        assert!(close(
            Hooke::energy(&c, 2.0 * xi),
            4.0 * Hooke::energy(&c, xi),
            1e-14
        ));
        // the dashpot: γ v_n, odd in v_n, independent of ξ
        for vn in [-0.3, 0.02, 1.7] {
            assert!(close(Hooke::damping(&c, xi, vn), 7.0 * vn, 1e-15));
        }
    }
    assert_eq!(Hooke::energy(&c, 0.0), 0.0);
    assert_eq!(Hooke::elastic(&c, 0.0), 0.0);
}

/// A contact in a random orientation: normal n, overlap ξ, relative
/// velocity of the contact points vc with normal part vn n and tangential
/// part vt.
fn geometry(r: &mut Rng, vn: f64, vt_mag: f64) -> (V3, V3, V3) {
    let n = r.unit();
    let mut t = r.unit().cross(&n);
    while t.norm() < 1e-3 {
        t = r.unit().cross(&n);
    }
    let t = t.normalize();
    let vt = t * vt_mag;
    (n, n * vn + vt, vt)
}

#[test]
fn the_normal_force_is_spring_minus_dashpot_along_n_and_the_clamp_only_stops_pulling() {
    let c = coef(2.0e6, 0.0, 300.0, 0.0);
    let xi = 1e-4; // k ξ = 200 N
    let mut r = Rng(7);
    for vn in [-0.5, -0.01, 0.0, 0.3, 0.5, 1.0] {
        let (n, vc, _) = geometry(&mut r, vn, 0.2);
        let mut s = V3::zeros();
        // undamped: k ξ n whatever the speed
        let (f, tq, p) =
            contact::<Hooke, NoTangential, false, false>(&c, xi, &n, &vc, &mut s, 1e-6);
        assert!(vclose(&f, &(n * 200.0), 1e-14), "{f}");
        assert_eq!(tq, V3::zeros());
        assert_eq!(p, 0.0);
        // damped: (k ξ − γ v_n) n; the clamp keeps it ≥ 0 (no pull)
        let want = 200.0 - 300.0 * vn;
        let (f, _, _) = contact::<Hooke, NoTangential, true, false>(&c, xi, &n, &vc, &mut s, 1e-6);
        assert!(vclose(&f, &(n * want), 1e-14), "vn = {vn}: {f} vs {want}");
        let (f, _, _) = contact::<Hooke, NoTangential, true, true>(&c, xi, &n, &vc, &mut s, 1e-6);
        assert!(
            vclose(&f, &(n * want.max(0.0)), 1e-14),
            "clamped, vn = {vn}: {f} vs {}",
            want.max(0.0)
        );
        // the clamp without a dashpot has nothing to clamp
        let (f, _, _) = contact::<Hooke, NoTangential, false, true>(&c, xi, &n, &vc, &mut s, 1e-6);
        assert!(vclose(&f, &(n * 200.0), 1e-14));
        assert_eq!(s, V3::zeros(), "a history-free model keeps no history");
    }
}

/// The energy balance of one contact: the power the contact takes from the
/// bodies, −F·v_c, is the rate at which its springs store energy plus the
/// power it dissipates. The normal spring stores at d(½ k_n ξ²)/dt = −k_n ξ v_n
/// (ξ' = −v_n), the history spring at Δ(½ k_t |s|²)/Δt. So
/// P = −F·v_c + k_n ξ v_n − Δ(½ k_t |s|²)/Δt, whatever the model.
fn balance<T: Tangential, const DAMP: bool, const CLAMP: bool>(seed: u64) {
    let mut r = Rng(seed);
    let dt = 1e-5;
    for _ in 0..400 {
        let c = coef(
            r.next(1e5, 3e6),
            r.next(0.0, 1e6),
            r.next(0.0, 500.0),
            r.next(0.0, 0.8),
        );
        let xi = r.next(1e-6, 1e-3);
        let (vn, vt) = (r.next(-1.0, 1.0), r.next(0.0, 1.0));
        let (n, vc, _) = geometry(&mut r, vn, vt);
        // a history from an earlier contact plane, partly out of this one
        let mut s = if T::HISTORY {
            r.unit() * r.next(0.0, 2.0 * c.mu * c.kn * xi / c.kt.max(1.0))
        } else {
            V3::zeros()
        };
        let s0 = s;
        let (f, tq, p) = contact::<Hooke, T, DAMP, CLAMP>(&c, xi, &n, &vc, &mut s, dt);
        let stored = 0.5 * c.kt * (s.norm_squared() - s0.norm_squared()) / dt;
        let want = -f.dot(&vc) + c.kn * xi * vc.dot(&n) - if T::HISTORY { stored } else { 0.0 };
        let scale = f.norm() * vc.norm() + c.kn * xi * vc.norm() + stored.abs() + 1e-300;
        if DAMP || T::DISSIPATES {
            assert!(
                (p - want).abs() <= 1e-9 * scale,
                "{}: P = {p}, balance {want}",
                std::any::type_name::<T>()
            );
            assert!(p >= -1e-9 * scale, "dissipated power {p} < 0");
        } else {
            assert_eq!(p, 0.0);
            assert!(
                (want).abs() <= 1e-9 * scale,
                "a lossless contact lost {want} W"
            );
        }
        // the torque lever: n × F_t for rotating models, nothing otherwise
        let ft = f - n * f.dot(&n);
        if T::ROTATION {
            assert!(vclose(&tq, &n.cross(&ft), 1e-12));
        } else {
            assert_eq!(tq, V3::zeros());
        }
    }
}

#[test]
fn every_model_closes_the_energy_balance_of_one_contact() {
    balance::<NoTangential, false, false>(1);
    balance::<NoTangential, true, false>(2);
    balance::<NoTangential, true, true>(3);
    balance::<NoTangential, false, true>(4);
    balance::<PaperTangential, false, false>(5);
    balance::<PaperTangential, true, false>(6);
    balance::<PaperTangential, true, true>(7);
    balance::<CoulombTangential, false, false>(8);
    balance::<CoulombTangential, true, false>(9);
    balance::<CoulombTangential, true, true>(10);
}

#[test]
fn the_dashpot_dissipates_gamma_vn_squared_and_the_clamp_the_spring_power() {
    let c = coef(2.0e6, 0.0, 300.0, 0.0);
    let xi = 1e-4;
    let mut r = Rng(11);
    for vn in [-0.4, 0.2, 0.9] {
        let (n, vc, _) = geometry(&mut r, vn, 0.0);
        let mut s = V3::zeros();
        let (_, _, p) = contact::<Hooke, NoTangential, true, false>(&c, xi, &n, &vc, &mut s, 1e-6);
        assert!(close(p, 300.0 * vn * vn, 1e-12), "{p}");
        let (_, _, p) = contact::<Hooke, NoTangential, true, true>(&c, xi, &n, &vc, &mut s, 1e-6);
        // clamped at v_n = 0.9 (γ v_n = 270 N > k ξ = 200 N): the clamp takes
        // what the spring gives back, k ξ v_n
        let want = if 300.0 * vn > 200.0 {
            200.0 * vn
        } else {
            300.0 * vn * vn
        };
        assert!(close(p, want, 1e-12), "vn = {vn}: {p} vs {want}");
    }
}

#[test]
fn paper_friction_is_kt_xi_against_the_slip_and_dissipates_all_its_work() {
    let c = coef(2.0e6, 5.0e5, 0.0, 0.0);
    let xi = 2e-4; // k_t ξ = 100 N
    let mut r = Rng(3);
    for vt_mag in [1e-6, 0.3, 40.0] {
        let (n, vc, vt) = geometry(&mut r, -0.2, vt_mag);
        let mut s = V3::zeros();
        let (f, tq, p) =
            contact::<Hooke, PaperTangential, false, false>(&c, xi, &n, &vc, &mut s, 1e-6);
        let ft = f - n * f.dot(&n);
        // (at |v_t| = 1e-6 |v_n|, v_t = v_c − v_n n carries a 1e-10 round-off)
        assert!(vclose(&ft, &(vt * (-100.0 / vt_mag)), 1e-9), "{ft}");
        assert!(close(p, 100.0 * vt_mag, 1e-9), "{p}");
        assert_eq!(tq, V3::zeros(), "paper friction applies no torque");
        assert_eq!(s, V3::zeros());
    }
}

#[test]
fn paper_friction_has_no_direction_without_slip() {
    let c = coef(2.0e6, 5.0e5, 100.0, 0.0);
    let n = V3::new(0.0, 0.0, 1.0);
    let mut s = V3::zeros();
    // at rest, and head-on: no tangential force, finite, no power from it
    for vc in [V3::zeros(), V3::new(0.0, 0.0, -0.7)] {
        let (f, _, p) =
            contact::<Hooke, PaperTangential, true, false>(&c, 1e-4, &n, &vc, &mut s, 1e-6);
        assert!(f.iter().all(|x| x.is_finite()), "{f}");
        assert_eq!((f.x, f.y), (0.0, 0.0));
        assert!(close(p, 100.0 * vc.z * vc.z, 1e-12), "{p}");
    }
    // a slip at round-off level of a fast approach (|v_t| = 1e-13 |v|) picks
    // no direction, at any speed; one at 1e-11 |v| is a real slip
    for speed in [1e-3, 1.0, 1e3] {
        let slip = |rel: f64| {
            let vc = V3::new(rel * speed, 0.0, -speed);
            let mut s = V3::zeros();
            contact::<Hooke, PaperTangential, false, false>(&c, 1e-4, &n, &vc, &mut s, 1e-6)
        };
        let (f, _, p) = slip(1e-13);
        assert_eq!(
            (f.x, p),
            (0.0, 0.0),
            "speed {speed}: round-off slip gave {f}"
        );
        let (f, _, p) = slip(1e-11);
        assert!(close(f.x, -50.0, 1e-12), "speed {speed}: {f}");
        assert!(close(p, 50.0 * 1e-11 * speed, 1e-9), "speed {speed}: {p}");
    }
}

#[test]
fn coulomb_sticks_as_a_spring_in_the_tangent_plane() {
    let c = coef(2.0e6, 4.0e5, 0.0, 0.5);
    let xi = 1e-4; // F_n = 200 N, cap 100 N
    let n = V3::new(0.0, 0.0, 1.0);
    let dt = 1e-5;
    let vc = V3::new(0.3, -0.4, -0.05); // v_t = (0.3, −0.4, 0), |v_t| = 0.5
    // an old spring partly along n: its normal part is dropped
    let mut s = V3::new(1e-5, 2e-5, 7e-5);
    let (f, tq, p) = contact::<Hooke, CoulombTangential, false, false>(&c, xi, &n, &vc, &mut s, dt);
    let want_s = V3::new(1e-5 + 0.3 * dt, 2e-5 - 0.4 * dt, 0.0);
    assert!(vclose(&s, &want_s, 1e-12), "shear {s}");
    let ft = want_s * -4.0e5;
    assert!(vclose(&f, &(n * 200.0 + ft), 1e-12), "{f}");
    assert!(vclose(&tq, &n.cross(&ft), 1e-12));
    // the power: −F_t·v_t less the growth of ½ k_t |s|² (with the dropped
    // normal part of the old spring counted as released)
    let old = 1e-10 + 4e-10 + 49e-10;
    let want = -ft.dot(&V3::new(0.3, -0.4, 0.0)) - 0.5 * 4.0e5 * (want_s.norm_squared() - old) / dt;
    assert!(close(p, want, 1e-10), "{p} vs {want}");
}

#[test]
fn coulomb_slides_at_mu_fn_and_dissipates_mu_fn_times_the_slip() {
    let c = coef(2.0e6, 4.0e5, 0.0, 0.5);
    let xi = 1e-4; // F_n = 200 N, cap 100 N, spring at the cap |s| = 2.5e-4
    let mut r = Rng(5);
    for _ in 0..50 {
        let (vn, vt) = (r.next(-0.5, 0.5), r.next(0.1, 2.0));
        let (n, vc, vt) = geometry(&mut r, vn, vt);
        let that = vt.normalize();
        // already sliding: the spring at the cap, stretched along the slip
        let mut s = that * 2.5e-4;
        let (f, _, p) =
            contact::<Hooke, CoulombTangential, false, false>(&c, xi, &n, &vc, &mut s, 1e-5);
        let ft = f - n * f.dot(&n);
        assert!(vclose(&ft, &(that * -100.0), 1e-12), "{ft}");
        assert!(vclose(&s, &(that * 2.5e-4), 1e-12), "{s}");
        assert!(
            close(p, 100.0 * vt.norm(), 1e-9),
            "{p} vs {}",
            100.0 * vt.norm()
        );
    }
    // a pulling (unclamped, negative) normal force caps at μ|F_n| too
    let c = coef(2.0e6, 4.0e5, 3000.0, 0.5);
    let n = V3::new(1.0, 0.0, 0.0);
    let vc = V3::new(0.1, 1.0, 0.0); // F_n = 200 − 300 = −100 N
    let mut s = V3::new(0.0, 1.0, 0.0);
    let (f, _, _) = contact::<Hooke, CoulombTangential, true, false>(&c, xi, &n, &vc, &mut s, 1e-5);
    assert!(close(f.x, -100.0, 1e-12) && close(f.y, -50.0, 1e-12), "{f}");
    assert!(close(s.y, 50.0 / 4.0e5, 1e-12), "{s}");
    // clamped, the same contact has no normal force and so no friction
    let mut s = V3::new(0.0, 1.0, 0.0);
    let (f, _, _) = contact::<Hooke, CoulombTangential, true, true>(&c, xi, &n, &vc, &mut s, 1e-5);
    assert_eq!(f, V3::zeros());
    assert_eq!(s, V3::zeros());
}

#[test]
fn coulomb_without_a_spring_keeps_no_history() {
    // k_t = 0: no force, no stored energy, and the history stays finite
    let c = coef(2.0e6, 0.0, 0.0, 0.5);
    let n = V3::new(0.0, 0.0, 1.0);
    let mut s = V3::zeros();
    for _ in 0..3 {
        let (f, _, p) = contact::<Hooke, CoulombTangential, false, false>(
            &c,
            1e-4,
            &n,
            &V3::new(0.5, 0.0, 0.0),
            &mut s,
            1e-5,
        );
        assert_eq!((f.x, f.y), (0.0, 0.0));
        assert_eq!(p, 0.0);
        assert!(s.iter().all(|x| x.is_finite()));
    }
    // μ = 0 with a spring: no force; the history is emptied, not grown
    let c = coef(2.0e6, 4.0e5, 0.0, 0.0);
    let mut s = V3::new(1e-4, 0.0, 0.0);
    let (f, _, p) = contact::<Hooke, CoulombTangential, false, false>(
        &c,
        1e-4,
        &n,
        &V3::new(0.5, 0.0, 0.0),
        &mut s,
        1e-5,
    );
    assert_eq!((f.x, f.y), (0.0, 0.0));
    assert_eq!(s, V3::zeros());
    // the released spring energy ½ k_t |s|² over the step is dissipated
    assert!(close(p, 0.5 * 4.0e5 * 1e-8 / 1e-5, 1e-12), "{p}");
}

/// m ξ'' = −k ξ − γ ξ', ξ(0) = 0, ξ'(0) = v0, integrated by RK4 at a tiny
/// step until the force (clamped) or the overlap (unclamped) returns to zero.
/// Returns (duration, restitution, largest overlap).
fn integrate(k: f64, g: f64, m: f64, v0: f64, clamped: bool) -> (f64, f64, f64) {
    let acc = |x: f64, v: f64| (-k * x - g * v) / m;
    let h = std::f64::consts::PI * (m / k).sqrt() / 2e5;
    let (mut x, mut v, mut t, mut xmax) = (0.0f64, v0, 0.0f64, 0.0f64);
    loop {
        let (k1x, k1v) = (v, acc(x, v));
        let (k2x, k2v) = (v + 0.5 * h * k1v, acc(x + 0.5 * h * k1x, v + 0.5 * h * k1v));
        let (k3x, k3v) = (v + 0.5 * h * k2v, acc(x + 0.5 * h * k2x, v + 0.5 * h * k2v));
        let (k4x, k4v) = (v + h * k3v, acc(x + h * k3x, v + h * k3v));
        let (nx, nv) = (
            x + h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x),
            v + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v),
        );
        let f_old = k * x + g * v;
        let f_new = k * nx + g * nv;
        xmax = xmax.max(nx);
        let ended = if clamped {
            t > 0.0 && f_new < 0.0
        } else {
            nx < 0.0
        };
        if ended {
            // interpolate the crossing inside the step
            let (a, b) = if clamped { (f_old, f_new) } else { (x, nx) };
            let s = a / (a - b);
            return (t + s * h, (v + s * (nv - v)).abs() / v0, xmax);
        }
        (x, v, t) = (nx, nv, t + h);
    }
}

#[test]
fn the_oscillator_closed_forms_match_the_integrated_equation_of_motion() {
    for (k, g, m) in [
        (2e6, 300.0, 0.0425),
        (2e6, 100.0, 0.05),
        (5e5, 20.0, 1.3),
        (1e4, 0.0, 0.2),
    ] {
        let o = Oscillator::new(k, g, m);
        assert!(close(o.omega0, (k / m).sqrt(), 1e-15));
        assert!(close(o.beta, g / (2.0 * m), 1e-15));
        assert!(close(o.zeta(), g / (2.0 * (k * m).sqrt()), 1e-14));
        assert!(close(o.omega(), (k / m - o.beta * o.beta).sqrt(), 1e-14));
        let v0 = 0.7;
        let (t, e, xmax) = integrate(k, g, m, v0, false);
        assert!(
            close(o.contact_time(), t, 1e-6),
            "t_c {} vs {t}",
            o.contact_time()
        );
        assert!(
            close(o.restitution(), e, 1e-6),
            "e {} vs {e}",
            o.restitution()
        );
        if g > 0.0 {
            assert!(
                close(o.max_overlap(v0), xmax, 1e-6),
                "ξ_max {} vs {xmax}",
                o.max_overlap(v0)
            );
            let (tc, ec) = o.clamped();
            let (t, e, _) = integrate(k, g, m, v0, true);
            assert!(close(tc, t, 1e-6), "clamped t_c {tc} vs {t}");
            assert!(close(ec, e, 1e-6), "clamped e {ec} vs {e}");
            // the clamp ends the contact early, and the rebound is faster
            assert!(tc < o.contact_time() && ec > o.restitution());
        } else {
            // undamped: half a period, e = 1, ξ_max = v0/ω0, nothing to clamp
            assert!(close(e, 1.0, 1e-6));
            assert!(close(xmax, v0 / o.omega0, 1e-6));
            assert!(close(o.max_overlap(v0), xmax, 1e-6));
            let (tc, ec) = o.clamped();
            assert!(close(tc, o.contact_time(), 1e-12) && close(ec, 1.0, 1e-12));
        }
    }
}

#[test]
fn coulomb_with_nothing_to_cap_stays_finite_and_silent() {
    // No slip, no old spring and a zero cap (μ = 0, or no normal force): the
    // trial force 0 is not above the cap 0, and nothing is divided by it.
    let n = V3::new(0.0, 0.0, 1.0);
    for (mu, vn) in [(0.0, -0.1), (0.5, 1.0)] {
        // (the second: a dashpot pulling harder than the spring, clamped to 0)
        let c = coef(2.0e6, 4.0e5, 3000.0, mu);
        let mut s = V3::zeros();
        let (f, tq, p) =
            contact::<Hooke, CoulombTangential, true, true>(&c, 1e-4, &n, &(n * vn), &mut s, 1e-5);
        assert!(
            f.iter()
                .chain(tq.iter())
                .chain(s.iter())
                .all(|x| x.is_finite()),
            "{f} {s}"
        );
        assert_eq!((f.x, f.y, tq.norm(), s.norm()), (0.0, 0.0, 0.0, 0.0));
        assert!(p.is_finite() && p >= 0.0, "{p}");
    }
}
