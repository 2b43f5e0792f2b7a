#![allow(clippy::field_reassign_with_default)]
//! Mindlin's tangential spring on the Hertz law, against closed forms
//! computed here from E, ν, R, m, μ and g (not from the engine's own): a
//! sphere sliding on the floor rolls at 5/7 of its speed after
//! 2 v₀ / (7 μ g); a resting sphere nudged below the Coulomb cap rocks at
//! √(3.5 k_t / m) with k_t = 8 G* √(R ξ); the unloading rule never makes
//! energy; a frictional bed closes its energy book; and the scenario
//! errors of the style.

mod common;

use cannonball::engine::V3;
use cannonball::engine::contact::{
    Hertz, MindlinTangential, Normal as _, PairCoef, contact_parts_then, hertz_pair, mindlin_energy,
};
use cannonball::scenario::Params;
use cannonball::scenario::params::{MaterialSpec, Normal, Scheme, Tangential};
use common::*;

const GLASS: MaterialSpec = MaterialSpec {
    youngs_modulus: 5e7,
    poisson_ratio: 0.22,
    restitution: 0.5,
    friction: 0.3,
    rolling_friction: 0.0,
    density: None,
};
const G: f64 = 9.81;
const D: f64 = 0.005;

/// A scene under Hertz–Mindlin, every body of material `m`.
fn mindlin(mut p: Params, m: MaterialSpec) -> Params {
    p.contact.normal = Normal::Hertz;
    p.contact.tangential = Tangential::Mindlin;
    p.materials.insert("glass".into(), m);
    p.bed.material = Some("glass".into());
    p.container.material = Some("glass".into());
    p.ball.material = Some("glass".into());
    p
}

/// A 5 mm glass bead of density 2500 on a glass floor (no side walls),
/// under gravity.
fn on_the_floor(m: MaterialSpec, scheme: Scheme, dt: f64) -> Params {
    let mut p = mindlin(bare(), m);
    p.gravity.vector = [0.0, 0.0, -G];
    p.container.floor = true;
    p.integrator.scheme = scheme;
    p.integrator.dt = dt;
    p
}

fn bead_mass() -> f64 {
    2500.0 * std::f64::consts::PI / 6.0 * D * D * D
}

/// E* and G* of a sphere of material `m` on a plane of the same material:
/// E / (2 (1 − ν²)) and G / (2 (2 − ν)), G = E / (2 (1 + ν)).
fn reduced(m: &MaterialSpec) -> (f64, f64) {
    let nu = m.poisson_ratio;
    let g = m.youngs_modulus / (2.0 * (1.0 + nu));
    (
        m.youngs_modulus / (2.0 * (1.0 - nu * nu)),
        g / (2.0 * (2.0 - nu)),
    )
}

/// The overlap at which the floor carries the bead's weight:
/// (4/3) E* √R ξ^{3/2} = m g.
fn static_overlap(m: &MaterialSpec) -> f64 {
    let (e_star, _) = reduced(m);
    let k = 4.0 / 3.0 * e_star * (0.5 * D).sqrt();
    (bead_mass() * G / k).powf(2.0 / 3.0)
}

/// The bead resting on the floor at its static overlap, moving along x at
/// `v0` without spin; stepped `steps` steps, `each` called after every step
/// with the time, x velocity and the spin about y.
fn slide(p: &Params, v0: f64, steps: usize, mut each: impl FnMut(f64, f64, f64)) {
    let xi = static_overlap(&p.materials["glass"]);
    let z = 0.5 * D - xi;
    let mut w = world(p, &[bead(0, [0.0, 0.0, z], [v0, 0.0, 0.0], D, bead_mass())]);
    for k in 1..=steps {
        w.step();
        each(k as f64 * p.integrator.dt, w.beads.v[0].x, w.beads.w[0].y);
    }
}

#[test]
fn a_sphere_sliding_on_the_floor_rolls_at_five_sevenths_of_its_speed() {
    // Friction μ m g decelerates it and spins it up, ω r = (5/2) μ g t,
    // until v = ω r at t* = 2 v₀ / (7 μ g), v = 5/7 v₀ (its angular
    // momentum about the contact point kept); then it rolls on.
    let v0 = 0.5;
    let t_star = 2.0 * v0 / (7.0 * GLASS.friction * G);
    for scheme in schemes() {
        let p = on_the_floor(GLASS, scheme, 1e-5);
        let steps = (2.0 * t_star / p.integrator.dt) as usize;
        let r = 0.5 * D;
        let mut rolled_at = None;
        let mut last = (0.0, 0.0);
        slide(&p, v0, steps, |t, v, w| {
            // Rolling: the contact point at rest (ω_y r = v_x).
            if rolled_at.is_none() && (v - w * r).abs() < 1e-3 * v0 {
                rolled_at = Some(t);
            }
            // Halfway through the slide: v = v₀ − μ g t.
            if (t - 0.5 * t_star).abs() < 0.5 * p.integrator.dt {
                let want = v0 - GLASS.friction * G * t;
                assert!(
                    rel(v, want) < 2e-3,
                    "{scheme:?}: v {v} at t {t}, want {want}"
                );
            }
            last = (v, w);
        });
        let t = rolled_at.expect("it must roll");
        let (v, w) = last;
        println!(
            "{scheme:?}: rolls at t {t:.5} s (closed form {t_star:.5}), v {v:.6} (5/7 v0 = {:.6}), ω r {:.6}",
            5.0 / 7.0 * v0,
            w * r
        );
        assert!(
            rel(t, t_star) < 0.02,
            "{scheme:?}: rolled at {t}, want {t_star}"
        );
        assert!(rel(v, 5.0 / 7.0 * v0) < 2e-3, "{scheme:?}: v {v}");
        assert!(
            rel(w * r, 5.0 / 7.0 * v0) < 2e-3,
            "{scheme:?}: ω r {}",
            w * r
        );
    }
}

#[test]
fn a_resting_sphere_nudged_below_the_cap_rocks_at_mindlins_tangential_frequency() {
    // Below the cap the contact sticks: a tangential spring k_t = 8 G*
    // √(R ξ) against the bead's translation and spin together, one mode of
    // ω_t = √(k_t (1/m + R²/I)) = √(3.5 k_t / m), and the rolling mode: from
    // v₀ without spin, v(t) = 5/7 v₀ + 2/7 v₀ cos ω_t t. Elastic (e = 1),
    // so the mode keeps its amplitude.
    let m = MaterialSpec {
        restitution: 1.0,
        ..GLASS
    };
    let (_, g_star) = reduced(&m);
    let kt = 8.0 * g_star * (0.5 * D * static_overlap(&m)).sqrt();
    let omega = (3.5 * kt / bead_mass()).sqrt();
    // The spring's largest force 2/7 m v₀ ω_t: a tenth of the cap.
    let v0 = 0.1 * m.friction * G * 3.5 / omega;
    let period = 2.0 * std::f64::consts::PI / omega;
    for scheme in schemes() {
        let p = on_the_floor(m, scheme, period / 200.0);
        let mut crossings = Vec::new();
        let mut prev: Option<(f64, f64)> = None;
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        slide(&p, v0, 2000, |t, v, _| {
            let u = v - 5.0 / 7.0 * v0;
            if let Some((t0, u0)) = prev
                && u0 > 0.0
                && u <= 0.0
            {
                crossings.push(t0 + (t - t0) * u0 / (u0 - u));
            }
            prev = Some((t, u));
            lo = lo.min(u);
            hi = hi.max(u);
        });
        let n = crossings.len() - 1;
        let measured = (crossings[n] - crossings[0]) / n as f64;
        println!(
            "{scheme:?}: period {measured:.6e} s over {n} (closed form {period:.6e}), swing {lo:.3e}..{hi:.3e} (2/7 v0 = {:.3e})",
            2.0 / 7.0 * v0
        );
        assert!(n >= 8, "{scheme:?}: {n} periods");
        assert!(
            rel(measured, period) < 0.005,
            "{scheme:?}: period {measured}, want {period}"
        );
        let swing = 0.5 * (hi - lo);
        assert!(
            rel(swing, 2.0 / 7.0 * v0) < 0.02,
            "{scheme:?}: swing {swing}"
        );
    }
}

/// One glass–glass contact of reduced radius R and mass m*, its spring
/// loaded by a slow slide at fixed overlap ξ₀, then unloaded to ξ₀/100,
/// loaded again to 2 ξ₀ and unloaded to ξ₀/10⁴, with no tangential
/// motion: unloading scales the force with the contact radius a = √(R ξ),
/// F = F₀ √(ξ/ξ₀) (the rule's steps telescope), reloading holds it, and
/// where μ F_n ∝ ξ^{3/2} falls below it the cap holds it at μ F_n; the
/// spring's energy |F|² / (2 k_t) never grows and the step's dissipated
/// power is never negative.
#[test]
fn the_mindlin_spring_never_makes_energy_as_the_overlap_changes() {
    let pair = hertz_pair(&GLASS, &GLASS, None, false);
    let (r_eff, m_eff) = (0.25 * D, 0.5 * bead_mass());
    let c: PairCoef = Hertz::of_contact(&pair, r_eff, m_eff);
    let dt = 1e-6;
    let n = V3::new(0.0, 0.0, 1.0);
    let mut shear = V3::zeros();
    let step = |xi: f64, then: f64, vt: f64, shear: &mut V3| {
        let vc = V3::new(vt, 0.0, 0.0);
        contact_parts_then::<Hertz, MindlinTangential, false, false>(
            &c,
            xi,
            then,
            &n,
            &vc,
            shear,
            &mut V3::zeros(),
            dt,
            &V3::zeros(),
            r_eff,
        )
    };
    let xi0 = 1e-5;
    for _ in 0..100 {
        step(xi0, xi0, 1e-4, &mut shear);
    }
    let f0 = shear.norm();
    // k_t = 8 G* √(R ξ) stepped 100 times by v_t dt; the cap μ F_n stays
    // above F₀ √(ξ/ξ₀) down to ξ₀/100.
    let (_, g_star) = reduced(&GLASS);
    let kt = 8.0 * g_star * (r_eff * xi0).sqrt();
    assert!(
        rel(f0, kt * 100.0 * 1e-4 * dt) < 1e-12,
        "{f0} against {}",
        kt * 1e-8
    );
    let cap = |xi: f64| GLASS.friction * Hertz::elastic(&c, xi);
    assert!(0.1 * f0 < cap(0.01 * xi0));
    let unload = (0..=100).map(|k| xi0 * 0.01f64.powf(k as f64 / 100.0));
    let reload = (1..=100).map(|k| xi0 * 0.01 * 200f64.powf(k as f64 / 100.0));
    let last = (1..=100).map(|k| 2.0 * xi0 * 5e-5f64.powf(k as f64 / 100.0));
    let (mut then, mut u_then) = (xi0, mindlin_energy(&c, xi0, &shear));
    let mut capped = 0;
    for (k, xi) in unload.chain(reload).chain(last).enumerate() {
        let f_then = shear.norm();
        let out = step(xi, then, 0.0, &mut shear);
        let f = shear.norm();
        let u = mindlin_energy(&c, xi, &shear);
        assert!(
            u <= u_then * (1.0 + 1e-12),
            "step {k}: the energy grew, {u_then} -> {u}"
        );
        assert!(
            out.tangential_power >= -1e-9 * u_then / dt,
            "step {k}: {}",
            out.tangential_power
        );
        assert!(rel(out.force.x, -f) < 1e-12);
        let want = match k {
            // F₀ √(ξ/ξ₀) down to ξ₀/100, then held at F₀/10.
            0..=100 => f0 * (xi / xi0).sqrt(),
            101..=200 => 0.1 * f0,
            // Unloading again: scaled by √(ξ/ξ_then), or the cap.
            _ => (f_then * (xi / then).sqrt()).min(cap(xi)),
        };
        capped += (k > 200 && want == cap(xi)) as usize;
        assert!(rel(f, want) < 1e-12, "step {k}: F {f} against {want}");
        (then, u_then) = (xi, u);
    }
    println!(
        "F0 {f0:.4e} N; capped at the last {capped} steps, F {:.4e} N",
        shear.norm()
    );
    assert!(capped > 10, "the cap never held it: {capped}");
}

/// 64 glass beads with friction dropped into a glass box, without a
/// rolling law, with the constant torque and with the EPSD spring (its
/// energy counted as the springs' with Mindlin's): the springs' and
/// dashpots' book closes (residual under 1e-3 of the energy in play),
/// friction dissipates beside the dashpots, and nothing is made.
#[test]
fn a_frictional_hertz_mindlin_bed_closes_its_energy_book() {
    use cannonball::scenario::params::Rolling;
    for rolling in [Rolling::None, Rolling::Cdt, Rolling::Epsd] {
        let m = MaterialSpec {
            rolling_friction: 0.1,
            ..GLASS
        };
        let mut p = mindlin(Params::default(), m);
        p.contact.rolling = rolling;
        p.container.side = 0.04;
        p.bed.count = 64;
        p.bed.d_lo = 0.004;
        p.bed.d_hi = 0.006;
        p.bed.mass_rule = cannonball::scenario::params::MassRule::Density;
        p.bed.density = 2500.0;
        p.ball.enabled = false;
        p.settle.enabled = false;
        p.integrator.scheme = Scheme::Verlet;
        p.integrator.dt = 2e-6;
        p.stop.min_time = 0.1;
        p.stop.max_time = 0.1;
        let mut c = cannonball::engine::run::Collect::default();
        let (o, _, _) = cannonball::engine::simulate(&p, None, &mut c).unwrap();
        let shot = o.shot.unwrap();
        let e = shot.energy;
        let last = c.samples.last().unwrap().obs;
        println!(
            "{rolling:?}: {:?} {e:?}, {} contacts at the end",
            shot.reason, last.contacts
        );
        use cannonball::engine::StopReason;
        assert!(
            matches!(shot.reason, StopReason::TimeLimit | StopReason::Settled),
            "{rolling:?}: {:?}",
            shot.reason
        );
        assert!(last.contacts > 50, "{} contacts", last.contacts);
        assert!(e.dashpot_j > 0.05 * e.available_j, "{rolling:?}: {e:?}");
        assert!(
            e.friction_j > 0.05 * e.available_j,
            "{rolling:?}: friction booked {e:?}"
        );
        assert!(e.max_residual_ratio < 1e-3, "{rolling:?}: {e:?}");
        assert!(e.max_gain_ratio < 1e-9, "{rolling:?}: {e:?}");
    }
}

/// A glass bed above the serial threshold (1500 beads: the parallel region,
/// its chunks and the spatial renumbering all run) with Mindlin's spring,
/// and with the rolling couple beside it, settled and shot: every sample
/// bit-identical on 1, 2 and 3 threads.
#[test]
fn hertz_mindlin_runs_are_bit_identical_at_one_two_and_three_threads() {
    for rolling in [
        cannonball::scenario::params::Rolling::None,
        cannonball::scenario::params::Rolling::Cdt,
        cannonball::scenario::params::Rolling::Epsd,
    ] {
        let mut p = mindlin(
            Params::default(),
            MaterialSpec {
                rolling_friction: 0.1,
                ..GLASS
            },
        );
        p.contact.rolling = rolling;
        p.seed = 4;
        p.bed.count = 1500;
        p.container.side = 0.2;
        p.bed.d_lo = 0.008;
        p.bed.d_hi = 0.012;
        p.bed.mass_rule = cannonball::scenario::params::MassRule::Density;
        p.bed.density = 2500.0;
        p.ball.diameter = 0.05;
        p.ball.mass = 0.5;
        p.ball.speed = 5.0;
        p.integrator.scheme = Scheme::Verlet;
        p.settle.min_time = 0.1;
        p.settle.max_time = 0.1;
        p.stop.min_time = 0.03;
        p.stop.max_time = 0.03;
        let a = series(&p, 1);
        assert!(a.iter().any(|s| s.obs.contacts > 1000), "too few contacts");
        assert!(a.iter().any(|s| s.obs.ball.is_some_and(|b| b.speed > 0.0)));
        assert_eq!(a, series(&p, 2), "{rolling:?}");
        assert_eq!(a, series(&p, 3), "{rolling:?}");
    }
}

#[test]
fn mindlin_is_the_hertz_laws_and_its_errors_name_the_line() {
    let hertz = "[bed]\ncount = 10\nmaterial = \"glass\"\n[box]\nmaterial = \"glass\"\n[ball]\nenabled = false\n[contact]\nnormal = \"hertz\"\ntangential = \"mindlin\"\n[materials.glass]\nyoungs_modulus = 5e7\npoisson_ratio = 0.22\nrestitution = 0.8\nfriction = 0.4\n";
    let s = cannonball::scenario::load_str(hertz, std::path::Path::new("s.toml"), &[]).unwrap();
    let m = cannonball::engine::world::Model::from_params(&s.params);
    // 8 G* by hand: G = E / (2 (1 + ν)), G* = G / (2 (2 − ν)).
    let g_star = 5e7 / (2.0 * 1.22) / (2.0 * 1.78);
    assert!(
        rel(m.bead_bead.kt, 8.0 * g_star) < 1e-12,
        "{}",
        m.bead_bead.kt
    );
    assert!(rel(m.bead_bead.mu, 0.4) < 1e-12);
    // Under the linear law: refused, with its line.
    let e = load_err("[contact]\ntangential = \"mindlin\"\n", &[]);
    assert!(
        e.contains("s.toml:2:") && e.contains("contact.tangential"),
        "{e}"
    );
    assert!(e.contains("needs contact.normal = \"hertz\""), "{e}");
    // The linear law's springs under Hertz: refused, naming what is.
    let e = load_err(hertz, &["contact.tangential=coulomb"]);
    assert!(
        e.contains("contact.tangential") && e.contains("\"mindlin\" or \"none\""),
        "{e}"
    );
    // The rolling couple: with Mindlin's spring, its μ_r the materials'.
    let rolled = format!("{hertz}rolling_friction = 0.05\n").replace(
        "tangential = \"mindlin\"\n",
        "tangential = \"mindlin\"\nrolling = \"cdt\"\n",
    );
    let s = cannonball::scenario::load_str(&rolled, std::path::Path::new("s.toml"), &[]).unwrap();
    let m = cannonball::engine::world::Model::from_params(&s.params);
    assert_eq!(m.bead_bead.mu_r, 0.05);
    let e = load_err(&rolled, &["contact.tangential=none"]);
    assert!(
        e.contains("contact.rolling") && e.contains("mindlin"),
        "{e}"
    );
    let e = load_err(
        "[contact]\ntangential = \"coulomb\"\nrolling = \"cdt\"\n",
        &[],
    );
    assert!(
        e.contains("s.toml:3:") && e.contains("contact.rolling"),
        "{e}"
    );
    let e = load_err(&rolled.replace("0.05", "-1"), &[]);
    assert!(
        e.contains("s.toml:17:") && e.contains("rolling_friction"),
        "{e}"
    );
}

/// The rocking bead of the test above, elastic, under velocity Verlet at
/// `omega_dt` of its tangential mode's ω_t (the static one), for 20 000
/// steps: the scene, and how its run ended.
fn rocking(omega_dt: f64) -> (Params, cannonball::engine::StopReason) {
    let m = MaterialSpec {
        restitution: 1.0,
        ..GLASS
    };
    let (_, g_star) = reduced(&m);
    let xi = static_overlap(&m);
    let kt = 8.0 * g_star * (0.5 * D * xi).sqrt();
    let omega = (3.5 * kt / bead_mass()).sqrt();
    let v0 = 0.1 * m.friction * G * 3.5 / omega;
    let mut p = on_the_floor(m, Scheme::Verlet, omega_dt / omega);
    p.bodies = vec![bead_spec(
        [0.0, 0.0, 0.5 * D - xi],
        [v0, 0.0, 0.0],
        D,
        bead_mass(),
    )];
    p.output.sample_every = 100.0 * p.integrator.dt;
    p.stop.max_time = 20_000.0 * p.integrator.dt;
    p.stop.min_time = p.stop.max_time;
    p.stop.ke_threshold = 0.0;
    p.stop.delta_threshold = 0.0;
    let mut c = cannonball::engine::run::Collect::default();
    let (o, _, _) = cannonball::engine::simulate(&p, None, &mut c).unwrap();
    (p, o.shot.unwrap().reason)
}

/// Mindlin's tangential mode is √3 times as fast as the normal one
/// (3.5 k_t / m against dF_n/dξ / m, k_t / (dF_n/dξ) = 4 G*/E* = 0.88 for
/// glass), so it sets the time step: the rocking bead runs at ω_t·dt = 1.9
/// and blows up at 2.1 (velocity Verlet's limit is 2), where its normal
/// mode's ω_n·dt is 1.2, far inside it. The preflight (which takes each
/// mode at the largest overlap of the scene's fastest impact, and the
/// dense-packing factor) flags a dt at 0.9 of its normal mode's limit for
/// the tangential mode alone, and passes its own stable dt.
#[test]
fn mindlins_tangential_mode_sets_the_step_and_the_preflight_says_so() {
    use cannonball::engine::StopReason;
    use cannonball::engine::preflight::{Verdict, preflight};
    let m = GLASS;
    let (e_star, g_star) = reduced(&m);
    let xi = static_overlap(&m);
    let w_n = (2.0 * e_star * (0.5 * D * xi).sqrt() / bead_mass()).sqrt();
    let w_t = (3.5 * 8.0 * g_star * (0.5 * D * xi).sqrt() / bead_mass()).sqrt();
    assert!(rel(w_t / w_n, (3.5 * 4.0 * g_star / e_star).sqrt()) < 1e-12);
    assert_eq!(rocking(1.9).1, StopReason::TimeLimit);
    let (mut p, r) = rocking(2.1);
    assert_eq!(r, StopReason::Unstable);
    assert!(2.1 * w_n / w_t < 1.25, "ω_t / ω_n = {}", w_t / w_n);
    let f = preflight(&p, None, (1e6, "test"));
    let fastest = f.rows.iter().map(|r| r.omega0).fold(0.0, f64::max);
    p.integrator.dt = 0.9 * 2.0 / (f.dense_factor * fastest);
    let f = preflight(&p, None, (1e6, "test"));
    println!("{f}");
    assert_eq!(f.verdict, Verdict::Unstable, "{f}");
    for r in &f.rows {
        let w = r.tangential_omega0.unwrap();
        assert!(
            rel(w / r.omega0, w_t / w_n) < 1e-9,
            "{}: {w} / {}",
            r.pair,
            r.omega0
        );
        assert!(r.omega_dt < 0.91 * 2.0, "{}", r.pair);
    }
    let unstable: Vec<_> = f
        .findings
        .iter()
        .filter(|x| x.verdict == Verdict::Unstable)
        .collect();
    assert!(!unstable.is_empty());
    assert!(
        unstable.iter().all(|x| x.text.contains("tangential mode")),
        "{f}"
    );
    p.integrator.dt = f.stable_dt.unwrap();
    let f = preflight(&p, None, (1e6, "test"));
    assert!(f.verdict < Verdict::Unstable, "{f}");
}

/// A bead rolling on the floor at v₀ (ω r = v₀) under the constant
/// directional torque μ_r R |F_n| (R* = R at a plane): m a = F_f and
/// I α = −R F_f − μ_r R m g give a = −(5/7) μ_r g, so it stops after
/// t_s = 7 v₀ / (5 μ_r g) and stays stopped. The EPSD spring slides at
/// that couple too, so stops the bead at the same time; then it rocks on
/// the energy its spring held, at most R M²/(2 k_r) worth: a speed of
/// R μ_r R m g / √(k_r I_c) (I_c = 7/5 m R², k_r = 2.25 (m g/ξ) μ_r² R²).
/// Without the rolling law (or at μ_r = 0) it rolls on at v₀.
#[test]
fn a_rolling_sphere_under_the_constant_torque_stops_at_its_closed_form_time() {
    use cannonball::scenario::params::Rolling;
    let (v0, mu_r) = (0.1, 0.1);
    let t_s = 7.0 * v0 / (5.0 * mu_r * G);
    let m = MaterialSpec {
        rolling_friction: mu_r,
        ..GLASS
    };
    for scheme in schemes() {
        for rolling in [Rolling::Cdt, Rolling::Epsd, Rolling::None] {
            let mut p = on_the_floor(m, scheme, 1e-5);
            p.contact.rolling = rolling;
            let xi = static_overlap(&m);
            let mut b = bead(0, [0.0, 0.0, 0.5 * D - xi], [v0, 0.0, 0.0], D, bead_mass());
            b.omega = V3::new(0.0, v0 / (0.5 * D), 0.0);
            let mut w = world(&p, &[b]);
            let steps = (1.3 * t_s / p.integrator.dt) as usize;
            let mut half = None;
            for k in 1..=steps {
                w.step();
                let t = k as f64 * p.integrator.dt;
                if half.is_none() && t >= 0.5 * t_s {
                    half = Some(w.beads.v[0].x);
                }
            }
            let (half, end) = (half.unwrap(), w.beads.v[0].x);
            println!(
                "{scheme:?} {rolling:?}: v {half:.6} at t_s/2, {end:.3e} at 1.3 t_s (v0 {v0})"
            );
            match rolling {
                Rolling::Cdt => {
                    assert!(rel(half, 0.5 * v0) < 0.01, "{scheme:?}: {half} at t_s/2");
                    assert!(end.abs() < 1e-3 * v0, "{scheme:?}: still rolling at {end}");
                    assert!(
                        w.beads.w[0].norm() * 0.5 * D < 1e-3 * v0,
                        "{scheme:?}: still spinning"
                    );
                }
                Rolling::Epsd => {
                    let (r, mb) = (0.5 * D, bead_mass());
                    let kr = 2.25 * (mb * G / xi) * mu_r * mu_r * r * r;
                    let rock = r * mu_r * r * mb * G / (kr * 1.4 * mb * r * r).sqrt();
                    println!("  rocking bound {rock:.3e} m/s");
                    assert!(rel(half, 0.5 * v0) < 0.01, "{scheme:?}: {half} at t_s/2");
                    assert!(
                        end.abs() <= 1.02 * rock && rock < 0.05 * v0,
                        "{scheme:?}: {end} at 1.3 t_s, rocking bound {rock}"
                    );
                    assert!(
                        w.beads.w[0].norm() * r <= 1.02 * rock,
                        "{scheme:?}: spin {}",
                        w.beads.w[0].norm()
                    );
                }
                Rolling::None => {
                    assert!(
                        rel(half, v0) < 1e-4 && rel(end, v0) < 1e-4,
                        "{scheme:?}: {half}, {end}"
                    );
                }
            }
        }
    }
}

/// The rolling couple is internal: M on one body, −M on the other, whatever
/// their radii (the kernels carry it in the slot of n × F_t, scaled by each
/// body's own radius). Two beads of 4 and 6 mm, and a bead and the ball,
/// meet head on spinning against each other, frictionless (μ = 0: the
/// couple is the only torque): their spin angular momentum Σ I ω is kept to
/// round-off while their relative spin falls.
#[test]
fn the_rolling_couple_is_equal_and_opposite_on_unequal_bodies() {
    use cannonball::scenario::params::Rolling;
    let m = MaterialSpec {
        friction: 0.0,
        rolling_friction: 0.2,
        ..GLASS
    };
    let mut p = mindlin(bare(), m);
    p.contact.rolling = Rolling::Cdt;
    p.integrator.scheme = Scheme::Verlet;
    p.integrator.dt = 1e-7;
    let mass = |d: f64| 2500.0 * std::f64::consts::PI / 6.0 * d * d * d;
    let (d1, d2) = (0.004, 0.006);
    let spin = |w: &cannonball::engine::world::World| {
        let mut l = V3::zeros();
        for b in [&w.beads, &w.large] {
            for i in 0..b.len() {
                l += b.w[i] * (0.4 * b.mass[i] * b.radius[i] * b.radius[i]);
            }
        }
        l
    };
    for (rolling, with_ball) in [
        (Rolling::Cdt, false),
        (Rolling::Cdt, true),
        (Rolling::Epsd, false),
        (Rolling::Epsd, true),
    ] {
        p.contact.rolling = rolling;
        let mut a = bead(0, [0.0, 0.0, 0.0], [0.5, 0.0, 0.0], d1, mass(d1));
        a.omega = V3::new(80.0, 300.0, 0.0);
        let mut b = bead(
            1,
            [0.5 * (d1 + d2) + 1e-6, 0.0, 0.0],
            [-0.5, 0.0, 0.0],
            d2,
            mass(d2),
        );
        b.omega = V3::new(0.0, -100.0, 50.0);
        if with_ball {
            b.material = cannonball::scenario::params::Material::Ball;
        }
        let mut w = world(&p, &[a, b]);
        let l0 = spin(&w);
        let rel0 = w.beads.w[0]
            - if with_ball {
                w.large.w[0]
            } else {
                w.beads.w[1]
            };
        collide(&mut w, 1_000_000);
        let l1 = spin(&w);
        let rel1 = w.beads.w[0]
            - if with_ball {
                w.large.w[0]
            } else {
                w.beads.w[1]
            };
        println!(
            "{rolling:?}, ball {with_ball}: Σ I ω {l0:?} -> {l1:?}; relative spin {:.3} -> {:.3}",
            rel0.norm(),
            rel1.norm()
        );
        assert!(
            (l1 - l0).norm() < 1e-12 * l0.norm(),
            "{rolling:?}, ball {with_ball}: {l0:?} -> {l1:?}"
        );
        assert!(
            rel1.y.abs() < 0.99 * rel0.y.abs(),
            "{rolling:?}, ball {with_ball}: the couple did nothing"
        );
        // The twist about the normal (x) is not rolling: untouched.
        assert_eq!(rel1.x, rel0.x);
    }
}

/// The EPSD spring of one glass–glass contact (R*, m* of two 5 mm beads,
/// at rest against each other but for a relative spin about y): below the
/// cap its couple grows by k_r ω dt a step, k_r = 2.25 K √ξ μ_r² R*²
/// (computed here from E, ν, R), opposite the spin; driven on it stops at
/// μ_r R* F_n; then the overlap falls to a hundredth and comes back with
/// no spin: the spring's energy |M|² / (2 k_r) never grows, the power the
/// contact books as dissipated is never negative, and the couple follows
/// k_r down (M ∝ k_r while unloading, held while loading).
#[test]
fn the_epsd_spring_steps_at_its_stiffness_caps_at_the_cdt_couple_and_never_makes_energy() {
    use cannonball::engine::contact::{Epsd, Rolled};
    type Law = Rolled<MindlinTangential, Epsd>;
    let m = MaterialSpec {
        rolling_friction: 0.1,
        ..GLASS
    };
    let pair = hertz_pair(&m, &m, None, false);
    let (r_eff, m_eff) = (0.25 * D, 0.5 * bead_mass());
    let c: PairCoef = Hertz::of_contact(&pair, r_eff, m_eff);
    let (e_star, _) = reduced(&m);
    // Two beads: E* = E / (2 (1 − ν²)) as against a plane of the same.
    let k_hertz = 4.0 / 3.0 * e_star * r_eff.sqrt();
    let dt = 1e-6;
    let n = V3::new(0.0, 0.0, 1.0);
    let (mut shear, mut roll) = (V3::zeros(), V3::zeros());
    let step = |xi: f64, then: f64, w: f64, shear: &mut V3, roll: &mut V3| {
        contact_parts_then::<Hertz, Law, false, false>(
            &c,
            xi,
            then,
            &n,
            &V3::zeros(),
            shear,
            roll,
            dt,
            &V3::new(0.0, w, 0.0),
            r_eff,
        )
    };
    let xi0: f64 = 1e-5;
    let kr = 2.25 * k_hertz * xi0.sqrt() * 0.01 * r_eff * r_eff;
    let cap = 0.1 * r_eff * k_hertz * xi0.powf(1.5);
    let w = 1.0;
    for _ in 0..10 {
        step(xi0, xi0, w, &mut shear, &mut roll);
    }
    assert!(
        rel(roll.y, -10.0 * kr * w * dt) < 1e-12 && roll.x == 0.0 && roll.z == 0.0,
        "{roll:?}, want {:e} along −y",
        10.0 * kr * w * dt
    );
    assert!(
        10.0 * kr * w * dt < 0.5 * cap,
        "the test must start below the cap"
    );
    let mut k = step(xi0, xi0, w, &mut shear, &mut roll);
    for _ in 0..100_000 {
        k = step(xi0, xi0, w, &mut shear, &mut roll);
    }
    assert!(
        rel(k.rolling.norm(), cap) < 1e-12,
        "{:?} want {cap}",
        k.rolling
    );
    assert!(rel(roll.norm(), cap) < 1e-12);
    // Sliding at the cap: all of the couple's work is dissipated.
    assert!(
        rel(k.tangential_power, cap * w) < 1e-9,
        "{}",
        k.tangential_power
    );
    // A fresh spring below the cap, then unloaded to ξ₀/2 and back.
    roll = V3::zeros();
    for _ in 0..10 {
        step(xi0, xi0, w, &mut shear, &mut roll);
    }
    let held = roll;
    let energy = |xi: f64, m: &V3| 0.5 * m.norm_squared() / (kr * (xi / xi0).sqrt());
    let mut u = energy(xi0, &roll);
    let mut xi = xi0;
    let mut lowest = roll.norm();
    for s in 1..=200 {
        let next = xi0 * (1.0 - 0.5 * (s as f64 / 200.0 * std::f64::consts::PI).sin());
        let k = step(next, xi, 0.0, &mut shear, &mut roll);
        let u_next = energy(next, &roll);
        assert!(
            u_next <= u * (1.0 + 1e-12),
            "energy grew {u} -> {u_next} at ξ {next:e}"
        );
        assert!(
            k.tangential_power >= -1e-12 * u / dt,
            "power {}",
            k.tangential_power
        );
        lowest = lowest.min(roll.norm());
        (u, xi) = (u_next, next);
    }
    // Down to ξ₀/2 the couple scaled with k_r ∝ √ξ (the steps telescope),
    // and on the way up it was held: √½ of where it started, both.
    assert!(
        rel(lowest, 0.5f64.sqrt() * held.norm()) < 1e-9,
        "{lowest:e} from {:e}",
        held.norm()
    );
    assert!(
        rel(roll.norm(), 0.5f64.sqrt() * held.norm()) < 1e-9,
        "{roll:?} from {held:?}"
    );
}

/// A bead resting on the floor, rolled gently (ω r = v₀) under the EPSD
/// spring: below its cap the spring k_r = 2.25 k_n μ_r² R² (k_n = m g / ξ
/// at rest, the Hertz secant) turns it back, and it rocks about its
/// contact point (friction sticks) at Ω = √(k_r / I_c), I_c = (7/5) m R²:
/// a period computed from E, ν, R, m, μ_r and g alone. Under the constant
/// torque the same bead stops and stays stopped: no rocking.
#[test]
fn a_resting_sphere_rolled_below_the_rolling_cap_rocks_at_the_epsd_frequency() {
    use cannonball::scenario::params::Rolling;
    let mu_r = 0.1;
    let m = MaterialSpec {
        rolling_friction: mu_r,
        ..GLASS
    };
    let xi = static_overlap(&m);
    let r = 0.5 * D;
    let kr = 2.25 * (bead_mass() * G / xi) * mu_r * mu_r * r * r;
    let omega = (kr / (1.4 * bead_mass() * r * r)).sqrt();
    let period = 2.0 * std::f64::consts::PI / omega;
    // The spring's largest couple √(k_r I_c) ω₀: a third of the cap
    // μ_r R m g.
    let w0 = 0.3 * mu_r * r * bead_mass() * G / (kr * 1.4 * bead_mass() * r * r).sqrt();
    for scheme in schemes() {
        for rolling in [Rolling::Epsd, Rolling::Cdt] {
            let mut p = on_the_floor(m, scheme, 1e-5);
            p.contact.rolling = rolling;
            let mut b = bead(0, [0.0, 0.0, r - xi], [w0 * r, 0.0, 0.0], D, bead_mass());
            b.omega = V3::new(0.0, w0, 0.0);
            let mut w = world(&p, &[b]);
            let steps = (3.2 * period / p.integrator.dt) as usize;
            let (mut crossings, mut prev) = (Vec::new(), (0.0, w0));
            let mut top = 0.0f64;
            for k in 1..=steps {
                w.step();
                let (t, s) = (k as f64 * p.integrator.dt, w.beads.w[0].y);
                if (prev.1 > 0.0) != (s > 0.0) {
                    crossings.push(prev.0 + (t - prev.0) * prev.1 / (prev.1 - s));
                }
                if !crossings.is_empty() {
                    top = top.max(s.abs());
                }
                prev = (t, s);
            }
            println!(
                "{scheme:?} {rolling:?}: {} spin reversals, largest spin after the first {top:.3e} (ω0 {w0:.3e}); period {period:.4e} s",
                crossings.len()
            );
            match rolling {
                Rolling::Epsd => {
                    assert!(crossings.len() >= 6, "{scheme:?}: {crossings:?}");
                    let n = (crossings.len() - 1) / 2 * 2;
                    let measured = 2.0 * (crossings[n] - crossings[0]) / n as f64;
                    println!("  measured {measured:.4e} s");
                    assert!(
                        rel(measured, period) < 0.01,
                        "{scheme:?}: period {measured}, want {period}"
                    );
                    // Rocking, not stopped: the swing is kept to a tenth.
                    assert!(top > 0.9 * w0, "{scheme:?}: swing {top} of {w0}");
                }
                Rolling::None => unreachable!(),
                Rolling::Cdt => {
                    // Stopped within 7 v₀ / (5 μ_r g), then only the
                    // chatter: a few of the couple's steps μ_r R m g dt / I
                    // in spin (the floor's friction passes some back; Gear's
                    // corrector overshoots most), never the swing back.
                    let chatter =
                        mu_r * r * bead_mass() * G * p.integrator.dt / (0.4 * bead_mass() * r * r);
                    assert!(
                        top <= 0.2 * w0,
                        "{scheme:?}: spin {top} after stopping (chatter {chatter}, ω0 {w0})"
                    );
                }
            }
        }
    }
}

/// What each contact keeps, read from the sub-models' declarations that
/// size every history buffer: no history under the paper's law, the shear
/// spring under Coulomb's and Mindlin's (the constant torque needs none),
/// and the rolling spring beside it only under EPSD.
#[test]
fn only_the_epsd_spring_adds_a_history_vector_per_contact() {
    use cannonball::engine::world::Model;
    use cannonball::scenario::params::Rolling;
    let width = |p: &Params| Model::from_params(p).needs().history_width;
    let mut p = Params::default();
    assert_eq!(width(&p), 0);
    p.contact.tangential = Tangential::Coulomb;
    assert_eq!(width(&p), 1);
    let mut p = mindlin(
        Params::default(),
        MaterialSpec {
            rolling_friction: 0.1,
            ..GLASS
        },
    );
    assert_eq!(width(&p), 1);
    p.contact.rolling = Rolling::Cdt;
    assert_eq!(width(&p), 1);
    p.contact.rolling = Rolling::Epsd;
    assert_eq!(width(&p), 2);
    p.contact.tangential = Tangential::None;
    assert_eq!(width(&p), 0, "no history without a tangential spring");
}
