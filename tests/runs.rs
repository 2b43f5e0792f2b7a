#![allow(clippy::field_reassign_with_default)]
//! Whole runs: generation, phases, determinism, composition.

mod common;

use cannonball::bench;
use cannonball::engine::generate::{BedError, generate_bed};
use cannonball::engine::run::{Collect, ball_body};
use cannonball::engine::snapshot::{BodiesState, WorldState};
use cannonball::engine::{Phase, StopReason, V3, World, simulate};
use cannonball::exec::state_differences;
use cannonball::scenario::Params;
use cannonball::scenario::params::{Scheme, Tangential};
use common::series;

fn small(seed: u64) -> Params {
    let mut p = Params::default();
    p.seed = seed;
    p.bed.count = 300;
    p.container.side = 0.2;
    p.ball.diameter = 0.1;
    p.ball.mass = 3.0;
    p.settle.min_time = 0.05;
    p.settle.max_time = 0.1;
    p.stop.min_time = 0.05;
    p.stop.max_time = 0.08;
    p
}

#[test]
fn generated_beds_respect_the_box_and_never_overlap() {
    for seed in [1, 2, 3] {
        let p = Params {
            seed,
            ..Params::default()
        };
        let bed = generate_bed(&p, seed).unwrap();
        assert_eq!(bed.len(), 2000);
        let w = p.container.side;
        for b in &bed {
            let d = 2.0 * b.radius;
            assert!(d >= p.bed.d_lo && d <= p.bed.d_hi);
            assert!(b.pos.x >= b.radius && b.pos.x <= w - b.radius);
            assert!(b.pos.y >= b.radius && b.pos.y <= w - b.radius);
            assert!(b.pos.z >= b.radius);
            assert!((b.mass - p.bed.p_mass * d / p.bed.d_lo).abs() < 1e-15);
        }
        for i in 0..bed.len() {
            for j in i + 1..bed.len() {
                let r = (bed[i].pos - bed[j].pos).norm();
                assert!(
                    r >= bed[i].radius + bed[j].radius,
                    "beads {i} and {j} overlap"
                );
            }
        }
    }
}

#[test]
fn impossible_bed_fails_fast_with_a_message() {
    let mut p = Params::default();
    p.bed.count = 200_000;
    // Refused from the estimate, before a bead is placed (`TooTall` is the
    // up-front check's; a failed placement is `Incomplete`): no clock needed.
    let e = generate_bed(&p, 1).unwrap_err();
    match &e {
        BedError::TooTall {
            count,
            need,
            max_height,
            ..
        } => assert!(*count == 200_000 && need > max_height, "{e}"),
        _ => panic!("not refused up front: {e}"),
    }
    assert!(e.to_string().contains("bed.max_height"), "{e}");
    let mut p = Params::default();
    p.bed.d_lo = 0.5;
    p.bed.d_hi = 0.5;
    let e = generate_bed(&p, 1).unwrap_err();
    assert!(e.to_string().contains("does not fit"), "{e}");
    // Just above what RSA can place below max_height: fails, never hangs.
    let mut p = Params::default();
    p.bed.max_height = 0.35;
    p.bed.count = 2600;
    let e = generate_bed(&p, 1).unwrap_err();
    assert!(e.to_string().contains("bed.max_height"), "{e}");
}

#[test]
fn seeded_beds_are_reproducible_and_seeds_differ() {
    let p = Params::default();
    assert_eq!(generate_bed(&p, 5).unwrap(), generate_bed(&p, 5).unwrap());
    assert_ne!(generate_bed(&p, 5).unwrap(), generate_bed(&p, 6).unwrap());
}

/// The smallest bed that steps in parallel: `SERIAL_BELOW` in
/// `src/engine/world.rs` is 1000; below it every run is serial whatever the
/// pool, and a thread-count test there compares a serial run with itself.
const PARALLEL_BEADS: usize = 1000;

/// A short scene on the parallel path: 1000 small beads, settle and shot.
fn parallel_small(seed: u64) -> Params {
    let mut p = small(seed);
    p.bed.count = PARALLEL_BEADS;
    p.bed.d_lo = 0.008;
    p.bed.d_hi = 0.012;
    p.ball.diameter = 0.05;
    p.ball.mass = 0.5;
    p.settle.min_time = 0.03;
    p.settle.max_time = 0.03;
    p.stop.min_time = 0.02;
    p.stop.max_time = 0.02;
    p
}

#[test]
fn same_seed_same_series_at_one_and_two_threads() {
    let p = parallel_small(11);
    let a = series(&p, 1);
    let b = series(&p, 2);
    let c = series(&p, 2);
    assert!(a.len() > 40);
    assert!(
        a.iter()
            .any(|s| s.phase == Phase::Shot && s.obs.ball.is_some_and(|b| b.speed > 0.0))
    );
    assert!(
        a.iter().any(|s| s.obs.contacts > 100),
        "too few contacts to test"
    );
    // bit-identical, field by field
    assert_eq!(a, b);
    assert_eq!(b, c);
    let d = series(&parallel_small(12), 2);
    assert_ne!(a, d, "different seeds must give different runs");
}

/// A scene above the serial threshold (1000 beads), so the parallel region,
/// its chunk stealing and the spatial renumbering are all exercised.
fn parallel_scene(seed: u64) -> Params {
    let mut p = small(seed);
    p.bed.count = 1500;
    p.bed.d_lo = 0.008;
    p.bed.d_hi = 0.012;
    p.ball.diameter = 0.05;
    p.ball.mass = 0.5;
    p.settle.min_time = 0.1;
    p.settle.max_time = 0.1;
    p.stop.min_time = 0.03;
    p.stop.max_time = 0.03;
    p
}

#[test]
fn parallel_steps_are_bit_identical_at_one_two_and_three_threads() {
    use cannonball::scenario::params::{Scheme, Tangential};
    // The paper model with Beeman, and the other instantiations of the
    // generic passes (history and rotation, clamped normal force) with
    // velocity Verlet.
    for (tangential, clamp, scheme) in [
        (Tangential::Paper, false, Scheme::Beeman),
        (Tangential::Coulomb, true, Scheme::Verlet),
    ] {
        let mut p = parallel_scene(4);
        p.contact.tangential = tangential;
        p.contact.clamp = clamp;
        p.integrator.scheme = scheme;
        let a = series(&p, 1);
        assert!(
            a.iter()
                .any(|s| s.phase == Phase::Shot && s.obs.contacts > 1000)
        );
        assert!(a.iter().any(|s| s.obs.ball.is_some_and(|b| b.speed > 0.0)));
        assert_eq!(a, series(&p, 2), "{tangential:?}");
        assert_eq!(a, series(&p, 3), "{tangential:?}");
    }
}

#[test]
fn renumbered_beds_keep_every_body() {
    use cannonball::engine::world::{Model, World};
    let p = parallel_scene(5);
    let bodies = generate_bed(&p, 5).unwrap();
    let w = World::new(Model::from_params(&p), &bodies);
    let mut back = w
        .beads
        .to_init(cannonball::scenario::params::Material::Bead);
    assert_ne!(back, bodies, "large beds are renumbered in space");
    back.sort_by_key(|b| b.id);
    let mut given = bodies.clone();
    given.sort_by_key(|b| b.id);
    assert_eq!(back.len(), given.len());
    for (a, b) in back.iter().zip(&given) {
        assert_eq!(
            (a.id, a.pos, a.vel, a.radius, a.mass),
            (b.id, b.pos, b.vel, b.radius, b.mass)
        );
    }
}

#[test]
fn samples_are_labelled_with_their_own_time_and_never_dropped() {
    // SPEC §7: frames were labelled one step late, and samples after ~1 s were dropped.
    let mut p = common::bare();
    p.gravity.vector = [0.0, 0.0, -9.81];
    p.bodies = vec![cannonball::scenario::params::BodySpec {
        pos: [0.0, 0.0, 100.0],
        vel: [0.0; 3],
        diameter: 0.02,
        mass: 0.1,
        material: cannonball::scenario::params::Material::Bead,
    }];
    p.stop.min_time = 10.0;
    p.stop.max_time = 1.5;
    p.output.sample_every = 1e-2;
    let mut c = Collect::default();
    let (out, _, _) = simulate(&p, None, &mut c).unwrap();
    assert_eq!(out.shot.unwrap().reason, StopReason::TimeLimit);
    assert_eq!(c.samples.len(), 151);
    for (k, s) in c.samples.iter().enumerate() {
        let t = k as f64 * 1e-2;
        assert!((s.obs.t - t).abs() < 1e-9);
        let ke = 0.5 * 0.1 * (9.81 * t).powi(2);
        assert!(
            (s.obs.kinetic_energy - ke).abs() <= 1e-9 * ke.max(1.0),
            "t = {t}"
        );
    }
}

#[test]
fn the_paper_shot_hits_the_bed_and_records_depth() {
    let p = small(4);
    let mut c = Collect::default();
    let (out, _, _) = simulate(&p, None, &mut c).unwrap();
    assert!(out.settle.is_some());
    let shot: Vec<_> = c
        .samples
        .iter()
        .filter(|s| s.phase == Phase::Shot)
        .collect();
    let first = shot[0].obs.ball.unwrap();
    assert!((first.speed - 20.0).abs() < 1e-9);
    assert!(
        first.depth.unwrap() < 0.0,
        "the ball starts above the surface"
    );
    let deepest = shot
        .iter()
        .filter_map(|s| s.obs.ball.and_then(|b| b.depth))
        .fold(f64::MIN, f64::max);
    assert!(deepest > 0.0, "the ball must penetrate the bed");
    let settle: Vec<_> = c
        .samples
        .iter()
        .filter(|s| s.phase == Phase::Settle)
        .collect();
    assert!(settle.iter().all(|s| s.obs.ball.is_none()));
}

#[test]
fn escaped_bodies_stop_the_run_and_are_flagged() {
    let mut p = common::bare();
    p.container.floor = true;
    p.container.walls = true;
    p.bodies = vec![cannonball::scenario::params::BodySpec {
        pos: [0.2, 0.2, 0.1],
        vel: [0.0, 0.0, 50.0],
        diameter: 0.02,
        mass: 0.1,
        material: cannonball::scenario::params::Material::Bead,
    }];
    let mut c = Collect::default();
    let (out, _, _) = simulate(&p, None, &mut c).unwrap();
    let shot = out.shot.unwrap();
    assert_eq!(shot.reason, StopReason::Escaped);
    assert!(shot.detail.contains("left the box"));
}

#[test]
fn unstable_time_step_is_caught_by_the_guard() {
    // dt = 4e-4 s, 40 times the paper's: ω0 dt ≈ 2.7 > 2 for the lightest
    // bead pair, so the bed blows up at once. A runtime guard must stop the
    // shot within its first window (100 steps): the energy-gain guard at a
    // sample (the mechanical energy rose above its start), or the overlap
    // guard at the window's check; an escape or a time limit would mean no
    // guard fired. (`tests/cli_run.rs` checks what such a run stores.)
    let mut p = small(2);
    p.integrator.dt = 4e-4;
    p.settle.enabled = false;
    let mut c = Collect::default();
    let (out, _, _) = simulate(&p, None, &mut c).unwrap();
    let last = out.shot.unwrap();
    assert_eq!(last.reason, StopReason::Unstable, "{last:?}");
    assert!(
        last.detail.contains("overlap reached") && last.detail.contains("stop.max_overlap_ratio")
            || last.detail.contains("mechanical energy rose")
                && last.detail.contains("stop.max_energy_gain"),
        "{last:?}"
    );
    assert!(last.steps <= p.stop.window_steps as u64, "{last:?}");
    assert!(
        c.samples.iter().all(|s| s.obs.kinetic_energy.is_finite()),
        "no NaN is stored"
    );
    // The same scene at the paper's dt is stable: the guard does not fire.
    p.integrator.dt = 1e-5;
    let (out, _, _) = simulate(&p, None, &mut Collect::default()).unwrap();
    assert_ne!(out.shot.unwrap().reason, StopReason::Unstable);
}

#[test]
fn avx2_and_baseline_builds_give_identical_states() {
    use cannonball::engine::world::{Model, World, simd_available};
    if !simd_available() {
        // Written to stderr directly, past libtest's capture, so the line
        // shows in a passing run: this test did not run.
        use std::io::Write;
        let _ = writeln!(
            std::io::stderr(),
            "SKIPPED avx2_and_baseline_builds_give_identical_states: this CPU has no AVX2+FMA, \
             so the AVX2 build of the hot passes was NOT compared with the baseline"
        );
        return;
    }
    for tangential in [
        cannonball::scenario::params::Tangential::Paper,
        cannonball::scenario::params::Tangential::Coulomb,
    ] {
        let mut p = small(9);
        p.contact.tangential = tangential;
        let bodies = generate_bed(&p, 9).unwrap();
        let mut m = Model::from_params(&p);
        m.simd = true;
        let mut a = World::new(m, &bodies);
        m.simd = false;
        let mut b = World::new(m, &bodies);
        for _ in 0..3000 {
            a.step();
            b.step();
        }
        for (what, x, y) in [
            ("positions", &a.beads.x, &b.beads.x),
            ("velocities", &a.beads.v, &b.beads.v),
            ("spins", &a.beads.w, &b.beads.w),
        ] {
            let first = x.iter().zip(y).position(|(p, q)| p != q);
            assert!(
                first.is_none(),
                "{tangential:?}: {what} differ, first at bead {first:?}"
            );
        }
    }
}

// ---------------------------------------------------------------------------
// Stop rules against the closed-form energy of a throw.
// ---------------------------------------------------------------------------

/// A bead of 0.1 kg thrown straight up at 1 m/s, gravity only (no walls, so
/// nothing escapes): KE(t) = ½ m (v0 − g t)², exact under Beeman.
fn throw() -> Params {
    let mut p = common::bare();
    p.gravity.vector = [0.0, 0.0, -9.81];
    p.bodies = vec![cannonball::scenario::params::BodySpec {
        pos: [0.0, 0.0, 1.0],
        vel: [0.0, 0.0, 1.0],
        diameter: 0.02,
        mass: 0.1,
        material: cannonball::scenario::params::Material::Bead,
    }];
    p
}

/// The rules of SPEC §4 applied to the closed-form KE of [`throw`]: checked
/// every `window` steps (and at the last step); from `min_time` on, KE <
/// `ke` is `Settled`, a change of less than `delta` since the previous check
/// is `Stagnant`; else `TimeLimit` at `max_time`. Returns the reason and
/// the time it fires, and how far the deciding value was from its threshold
/// (relative), so a test can refuse an ambiguous case.
fn rule_closed_form(
    dt: f64,
    min_time: f64,
    max_time: f64,
    ke: f64,
    delta: f64,
    window: u64,
) -> (StopReason, f64, f64) {
    let e = |t: f64| 0.5 * 0.1 * (1.0 - 9.81 * t).powi(2);
    let last = (max_time / dt).round() as u64;
    let mut prev = e(0.0);
    let mut margin = f64::INFINITY;
    let mut s = window.min(last);
    loop {
        let t = s as f64 * dt;
        let k = e(t);
        if t >= min_time - 0.5 * dt {
            margin = margin.min(rel(k, ke)).min(rel((k - prev).abs(), delta));
            if k < ke {
                return (StopReason::Settled, t, margin);
            }
            if (k - prev).abs() < delta {
                return (StopReason::Stagnant, t, margin);
            }
        }
        prev = k;
        if s >= last {
            return (StopReason::TimeLimit, t, margin);
        }
        s = (s + window).min(last);
    }
}

fn rel(a: f64, b: f64) -> f64 {
    if b == 0.0 {
        f64::INFINITY
    } else {
        ((a - b) / b).abs()
    }
}

#[test]
fn stop_rules_fire_when_the_closed_form_energy_says() {
    let dt = 1e-5;
    // (min_time, max_time, ke_threshold, delta_threshold, window, expected)
    let cases = [
        // KE < 1e-3 J once |v| < 0.141 m/s: t = 0.088 s (delta off)
        (0.02, 0.5, 1e-3, 0.0, 100, StopReason::Settled),
        // ... but not before min_time: fires at exactly 0.09 s
        (0.09, 0.5, 1e-3, 0.0, 100, StopReason::Settled),
        // |ΔKE| over 100 steps < 1e-4 J near the apex (KE rule off)
        (0.02, 0.5, 0.0, 1e-4, 100, StopReason::Stagnant),
        // the same over 50 steps: the window is counted in steps
        (0.02, 0.5, 0.0, 1e-4, 50, StopReason::Stagnant),
        // gated past the apex: KE grows again, nothing fires
        (0.15, 0.2055, 1e-3, 1e-4, 100, StopReason::TimeLimit),
    ];
    for (min_time, max_time, ke, delta, window, want) in cases {
        let (reason, t, margin) = rule_closed_form(dt, min_time, max_time, ke, delta, window);
        assert_eq!(
            reason, want,
            "closed form of case {min_time} {ke} {delta} {window}"
        );
        assert!(margin > 1e-3, "ambiguous case ({margin})");
        // in the shot phase ...
        let mut p = throw();
        p.integrator.dt = dt;
        (p.stop.min_time, p.stop.max_time) = (min_time, max_time);
        (p.stop.ke_threshold, p.stop.delta_threshold) = (ke, delta);
        p.stop.window_steps = window as u32;
        let (out, _, _) = simulate(&p, None, &mut Collect::default()).unwrap();
        let shot = out.shot.unwrap();
        assert_eq!(
            shot.reason, reason,
            "shot {min_time} {ke} {delta} {window}: {shot:?}"
        );
        assert!(
            (shot.time - t).abs() < 0.5 * dt,
            "shot fired at {} not {t}",
            shot.time
        );
        let word = match reason {
            StopReason::Settled => "kinetic energy",
            StopReason::Stagnant => "changed by",
            _ => "reached",
        };
        assert!(shot.detail.contains(word), "{shot:?}");
        // ... and in the settle phase, with its own constants (the shot's
        // are set to stop it at once).
        let mut p = throw();
        p.integrator.dt = dt;
        p.settle.enabled = true;
        (p.settle.min_time, p.settle.max_time) = (min_time, max_time);
        (p.settle.ke_threshold, p.settle.delta_threshold) = (ke, delta);
        p.settle.window_steps = window as u32;
        (p.stop.min_time, p.stop.max_time) = (0.0, 1e-3);
        let (out, _, _) = simulate(&p, None, &mut Collect::default()).unwrap();
        let settle = out.settle.unwrap();
        assert_eq!(settle.reason, reason, "settle: {settle:?}");
        assert!(
            (settle.time - t).abs() < 0.5 * dt,
            "settle fired at {} not {t}",
            settle.time
        );
        assert!(out.shot.is_some(), "a settle that ends by a rule is shot");
    }
}

#[test]
fn density_mass_rule_gives_rho_pi_d3_over_6() {
    let mut p = Params::default();
    p.bed.count = 200;
    p.bed.mass_rule = cannonball::scenario::params::MassRule::Density;
    p.bed.density = 7800.0;
    let bed = generate_bed(&p, 1).unwrap();
    let mut spread = (f64::INFINITY, 0.0f64);
    for b in &bed {
        let d = 2.0 * b.radius;
        let m = 7800.0 * std::f64::consts::PI * d.powi(3) / 6.0;
        assert!(
            (b.mass - m).abs() <= 1e-12 * m,
            "mass {} vs ρπd³/6 = {m}",
            b.mass
        );
        spread = (spread.0.min(b.mass), spread.1.max(b.mass));
    }
    // d from 0.015 to 0.03: masses span nearly 2³, not the linear rule's 2
    assert!(spread.1 / spread.0 > 5.0, "{spread:?}");
}

/// Contacts of the current state, counted the way `World::observe` counts
/// them but by brute force over all pairs, the large bodies and, in a box
/// of side `side`, its five planes.
fn brute_contacts(w: &cannonball::engine::World, side: Option<f64>) -> u64 {
    let (b, lg) = (&w.beads, &w.large);
    // (axis, position in units of the side, inward sign)
    let planes = [
        (0, 0.0, 1.0),
        (0, 1.0, -1.0),
        (1, 0.0, 1.0),
        (1, 1.0, -1.0),
        (2, 0.0, 1.0),
    ];
    let mut n = 0;
    for i in 0..b.len() {
        for j in i + 1..b.len() {
            n += ((b.x[i] - b.x[j]).norm() < b.radius[i] + b.radius[j]) as u64;
        }
        for k in 0..lg.len() {
            n += ((b.x[i] - lg.x[k]).norm() < b.radius[i] + lg.radius[k]) as u64;
        }
    }
    let Some(side) = side else {
        return n;
    };
    let planes = planes.map(|(axis, pos, sign)| (axis, pos * side, sign));
    for bodies in [b, lg] {
        for i in 0..bodies.len() {
            for (axis, pos, sign) in planes {
                n += (bodies.radius[i] - sign * (bodies.x[i][axis] - pos) > 0.0) as u64;
            }
        }
    }
    n
}

#[test]
fn verlet_lists_stay_complete_under_motion_and_match_a_brute_force_run() {
    // A hot gas of 294 beads (2 m/s, random directions) and a ball crossing
    // it, in a closed box, Coulomb friction (history kept over rebuilds).
    // Every step, the contacts the lists see must be those brute force
    // finds; a list rebuilt too late (at a full skin instead of half) misses
    // pairs that closed in between. And the run must be bit-identical to one
    // whose skin spans the box, so that every pair is listed and the list is
    // never rebuilt: below 1000 beads the order of the bodies, and so of
    // every sum, does not depend on the skin.
    use cannonball::engine::world::{Model, World};
    let side = 0.1;
    let mut p = common::bare();
    p.container.walls = true;
    p.container.floor = true;
    p.container.side = side;
    p.contact.tangential = cannonball::scenario::params::Tangential::Coulomb;
    p.bead.gamma = 5.0;
    p.wall.gamma = 5.0;
    let mut rnd = common::centred_rng(99);
    let mut bodies = Vec::new();
    for i in 0..7 {
        for j in 0..7 {
            for k in 0..6 {
                let v = V3::new(rnd(), rnd(), rnd()).normalize() * 2.0;
                let pos = [
                    0.008 + 0.0143 * i as f64,
                    0.008 + 0.0143 * j as f64,
                    0.008 + 0.0143 * k as f64,
                ];
                bodies.push(common::bead(
                    bodies.len() as u32 + 1,
                    pos,
                    v.into(),
                    0.01,
                    0.01,
                ));
            }
        }
    }
    bodies.push(common::ball(
        1000,
        [0.05, 0.05, 0.095],
        [0.0, 0.0, -3.0],
        0.02,
        0.05,
    ));
    assert!(bodies.len() < 1000);
    let world = |skin: f64| {
        let mut q = p.clone();
        q.neighbor.skin = skin;
        World::new(Model::from_params(&q), &bodies)
    };
    let mut a = world(p.neighbor.skin);
    let mut touching = 0;
    let mut half = None;
    for step in 1..=3000 {
        a.step();
        let brute = brute_contacts(&a, Some(side));
        assert_eq!(
            a.observe(None).contacts,
            brute,
            "step {step}: the lists miss contacts"
        );
        touching += brute;
        if step == 1500 {
            half = Some((
                a.beads.x.clone(),
                a.beads.v.clone(),
                a.beads.w.clone(),
                a.large.x.clone(),
                a.list_stats().1,
            ));
        }
    }
    assert!(
        a.list_stats().1 > 40,
        "too few rebuilds to test: {}",
        a.list_stats().1
    );
    assert!(touching > 10_000, "too few contacts to test: {touching}");
    // the brute-force run: a skin wider than the box lists every pair
    let mut b = world(1.0);
    for _ in 0..1500 {
        b.step();
    }
    assert_eq!(b.list_stats().1, 1, "the wide list must never be rebuilt");
    let (x, v, w, lx, builds) = half.unwrap();
    assert!(builds > 20, "{builds}");
    assert_eq!(x, b.beads.x);
    assert_eq!(v, b.beads.v);
    assert_eq!(w, b.beads.w);
    assert_eq!(lx, b.large.x);
}

#[test]
fn ball_candidates_are_redrawn_after_half_a_skin_of_the_balls_own_motion() {
    // A ball at 10 m/s and a bead at 5 m/s closing head-on from 3.8 mm apart
    // (the skin is 3 mm): the bead is not a candidate at the first draw, the
    // bead lists are not rebuilt before the two touch (the bead moves half a
    // skin only after 0.3 ms, they touch after 0.25 ms), so the ball's own
    // half-skin trigger must redraw its candidates in time; at a full skin
    // (0.3 ms) the contact would go unseen for several steps.
    use cannonball::engine::world::{Model, World};
    let p = common::bare();
    let (rb, r) = (0.01, 0.005);
    let bodies = [
        common::ball(2, [0.0; 3], [10.0, 0.0, 0.0], 2.0 * rb, 0.05),
        common::bead(
            1,
            [rb + r + 3.8e-3, 0.0, 0.0],
            [-5.0, 0.0, 0.0],
            2.0 * r,
            0.01,
        ),
    ];
    let mut w = World::new(Model::from_params(&p), &bodies);
    let mut touching = 0;
    for step in 1..=40 {
        w.step();
        let brute = brute_contacts(&w, None);
        assert_eq!(
            w.observe(None).contacts,
            brute,
            "step {step}: the ball's candidates miss the bead"
        );
        touching += brute;
    }
    assert!(touching >= 5, "the two never touched ({touching} steps)");
}

#[test]
fn stop_reason_names_are_the_stored_names() {
    for r in [
        StopReason::Settled,
        StopReason::Stagnant,
        StopReason::Escaped,
        StopReason::TimeLimit,
        StopReason::Unstable,
    ] {
        assert_eq!(serde_json::to_value(r).unwrap(), r.name(), "{r:?}");
    }
}

#[test]
fn zero_thresholds_never_fire_on_a_body_at_rest() {
    // KE = 0 exactly and unchanged: "below 0" and "changed by less than 0"
    // are both false, so each phase runs to its time limit.
    let mut p = common::bare();
    p.bodies = vec![cannonball::scenario::params::BodySpec {
        pos: [0.0; 3],
        vel: [0.0; 3],
        diameter: 0.02,
        mass: 0.1,
        material: cannonball::scenario::params::Material::Bead,
    }];
    p.settle.enabled = true;
    (p.settle.min_time, p.settle.max_time) = (0.0, 0.003);
    (p.settle.ke_threshold, p.settle.delta_threshold) = (0.0, 0.0);
    (p.stop.min_time, p.stop.max_time) = (0.0, 0.002);
    (p.stop.ke_threshold, p.stop.delta_threshold) = (0.0, 0.0);
    let (out, _, _) = simulate(&p, None, &mut Collect::default()).unwrap();
    let (settle, shot) = (out.settle.unwrap(), out.shot.unwrap());
    assert_eq!((settle.reason, settle.steps), (StopReason::TimeLimit, 300));
    assert_eq!((shot.reason, shot.steps), (StopReason::TimeLimit, 200));
}

/// A sink that records every call.
#[derive(Default)]
struct Record {
    samples: Vec<cannonball::engine::Sample>,
    frames: Vec<(Phase, f64, usize)>,
    progress: Vec<(Phase, f64)>,
}

impl cannonball::engine::Sink for Record {
    fn sample(&mut self, s: &cannonball::engine::Sample) {
        self.samples.push(*s);
    }
    fn frame(&mut self, phase: Phase, w: &cannonball::engine::World) {
        self.frames.push((phase, w.time, w.len()));
    }
    fn progress(&mut self, phase: Phase, t: f64) {
        self.progress.push((phase, t));
    }
}

#[test]
fn a_run_reports_samples_frames_progress_and_its_work() {
    // 300 beads settled for 0.05 s then shot for 0.03 s (both capped):
    // the sink sees every sample, a frame every 10 ms and a progress call at
    // every rule check (every 100 steps); the particle-steps are steps ×
    // bodies per phase; the prepared bed keeps the settle samples it sent.
    let mut p = small(6);
    p.settle.max_time = 0.05;
    p.stop.max_time = 0.03;
    (p.settle.ke_threshold, p.settle.delta_threshold) = (0.0, 0.0);
    (p.stop.ke_threshold, p.stop.delta_threshold) = (0.0, 0.0);
    p.output.trajectory_every = Some(0.01);
    let mut r = Record::default();
    let (out, prepared, w) = simulate(&p, None, &mut r).unwrap();
    let (settle, shot) = (out.settle.unwrap(), out.shot.unwrap());
    assert_eq!((settle.steps, shot.steps), (5000, 3000));
    assert_eq!(w.len(), 301);
    assert_eq!(out.particle_steps, 5000 * 300 + 3000 * 301);
    assert_eq!(prepared.particle_steps, 5000 * 300);
    let of = |ph: Phase| {
        r.samples
            .iter()
            .filter(|s| s.phase == ph)
            .copied()
            .collect::<Vec<_>>()
    };
    assert_eq!(of(Phase::Settle).len(), 51);
    assert_eq!(of(Phase::Shot).len(), 31);
    assert_eq!(prepared.samples, of(Phase::Settle));
    let frames: Vec<(Phase, usize)> = r.frames.iter().map(|f| (f.0, f.2)).collect();
    let mut want = vec![(Phase::Settle, 300); 6];
    want.extend(vec![(Phase::Shot, 301); 4]);
    assert_eq!(frames, want);
    let checks = |ph: Phase| r.progress.iter().filter(|x| x.0 == ph).count();
    assert_eq!((checks(Phase::Settle), checks(Phase::Shot)), (50, 30));
    assert!(prepared.wall_time_s > 0.0);
}

/// A sink that takes the settled bed (`Sink::settled`): the engine lets
/// the bed's bodies go once the shot's world holds them, and the run is
/// the run of a sink that does not, bit for bit; both sinks hear of the
/// same bed, the one the engine returns to the sink that keeps none.
#[derive(Default)]
struct TakesBed {
    samples: Vec<cannonball::engine::Sample>,
    heard: Vec<String>,
    take: bool,
}

impl cannonball::engine::Sink for TakesBed {
    fn sample(&mut self, s: &cannonball::engine::Sample) {
        self.samples.push(*s);
    }
    fn settled(&mut self, bed: &cannonball::engine::run::PreparedBed) -> bool {
        self.heard
            .push(format!("{:?} {:?}", bed.bodies, bed.outcome));
        self.take
    }
}

#[test]
fn a_sink_that_takes_the_settled_bed_leaves_the_run_as_it_is() {
    let mut p = small(4);
    p.contact.tangential = Tangential::Coulomb;
    p.settle.max_time = 0.02;
    p.stop.max_time = 0.01;
    let run = |take: bool| {
        let mut sink = TakesBed {
            take,
            ..Default::default()
        };
        let (out, prepared, w) = simulate(&p, None, &mut sink).unwrap();
        (out, prepared, w, sink)
    };
    let (out_k, kept, w_k, keeps) = run(false);
    let (out_t, taken, w_t, takes) = run(true);
    // (Compared whole, reported short: a bed's text is long.)
    assert_eq!(keeps.heard.len(), 1, "heard once");
    assert!(keeps.heard == takes.heard, "both sinks hear the same bed");
    let returned = format!("{:?} {:?}", kept.bodies, kept.outcome);
    assert!(
        keeps.heard[0] == returned,
        "the bed heard is the bed returned"
    );
    assert_eq!(kept.bodies.len(), 300);
    assert!(taken.bodies.is_empty(), "the taken bed's bodies are let go");
    assert!(
        format!("{out_k:?}") == format!("{out_t:?}"),
        "outcomes differ"
    );
    let bits = |s: &[cannonball::engine::Sample]| format!("{s:?}");
    assert!(
        bits(&keeps.samples) == bits(&takes.samples),
        "series differ"
    );
    assert!(state_differences(&w_k.snapshot(), &w_t.snapshot()).is_empty());
    assert!(out_t.shot.is_some_and(|s| s.steps > 0));
}

#[test]
fn an_empty_scene_is_an_error_and_a_ball_alone_is_a_scene() {
    let mut p = common::bare();
    p.bed.count = 0;
    let e = simulate(&p, None, &mut Collect::default()).unwrap_err();
    assert!(matches!(e, cannonball::engine::EngineError::Empty), "{e}");
    // a ball and no beads: no settle, the ball falls
    p.ball.enabled = true;
    p.settle.enabled = true;
    p.gravity.vector = [0.0, 0.0, -9.81];
    p.ball.speed = 0.0;
    p.stop.max_time = 0.01;
    let mut c = Collect::default();
    let (out, _, w) = simulate(&p, None, &mut c).unwrap();
    assert!(out.settle.is_none(), "no beads, nothing to settle");
    assert_eq!((w.beads.len(), w.large.len()), (0, 1));
    let last = c.samples.last().unwrap().obs.ball.unwrap();
    assert!((last.speed - 9.81 * 0.01).abs() < 1e-9, "{last:?}");
}

/// Change a value by the least it can change: a float's last bit, an
/// integer by one, a bool; an array or list at its first element (an
/// empty list gets one).
trait Nudge {
    fn nudge(&mut self);
}
impl Nudge for f64 {
    fn nudge(&mut self) {
        *self = f64::from_bits(self.to_bits() ^ 1);
    }
}
macro_rules! nudge_int {
    ($($t:ty),*) => {$(
        impl Nudge for $t {
            fn nudge(&mut self) {
                *self = self.wrapping_add(1);
            }
        }
    )*};
}
nudge_int!(u32, u64, usize);
impl Nudge for bool {
    fn nudge(&mut self) {
        *self = !*self;
    }
}
impl<T: Nudge, const N: usize> Nudge for [T; N] {
    fn nudge(&mut self) {
        self[0].nudge();
    }
}
impl<T: Nudge + Default> Nudge for Vec<T> {
    fn nudge(&mut self) {
        match self.first_mut() {
            Some(x) => x.nudge(),
            None => self.push(T::default()),
        }
    }
}

/// An edit of a body list's state, of a world's, and a named one.
type BodyEdit = fn(&mut BodiesState);
type StateEdit = fn(&mut WorldState);
type Named = (String, Box<dyn Fn(&mut WorldState)>);

fn beads_of(s: &mut WorldState) -> &mut BodiesState {
    &mut s.beads
}
fn large_of(s: &mut WorldState) -> &mut BodiesState {
    &mut s.large
}

/// A ball 3000 steps into a frictional bed with walls, under Gear (the
/// most history per body): every list of its state holds values.
fn world_in_the_impact() -> World {
    let mut p = small(5);
    p.bed.count = 200;
    p.contact.tangential = Tangential::Coulomb;
    p.integrator.scheme = Scheme::Gear;
    p.ball.gap = 0.002;
    p.ball.speed = 3.0;
    let bodies = generate_bed(&p, p.seed).unwrap();
    let mut w = common::world(&p, &bodies);
    let top = w.bed_top().map(|t| t.0);
    w.add_large(ball_body(&p, top, u32::MAX));
    for _ in 0..3000 {
        w.step();
    }
    w
}

#[test]
fn the_identical_check_names_every_part_of_the_state_that_differs() {
    let w = world_in_the_impact();
    let base = w.snapshot();
    assert!(state_differences(&base, &w.clone().snapshot()).is_empty());
    // The ball is in the bed: its springs with beads and its candidates
    // hold values, as the beads' with each other and the walls.
    let held = |v: &[[f64; 3]]| v.iter().any(|s| s.iter().any(|&x| x != 0.0));
    assert!(held(&base.shear) && held(&base.large_shear) && held(&base.large.w));
    assert!(!base.cand.is_empty() && held(&base.beads.hist));
    let body_fields: [(&str, BodyEdit); 19] = [
        ("id", |b| b.id.nudge()),
        ("radius", |b| b.radius.nudge()),
        ("mass", |b| b.mass.nudge()),
        ("x", |b| b.x.nudge()),
        ("xn", |b| b.xn.nudge()),
        ("v", |b| b.v.nudge()),
        ("vp", |b| b.vp.nudge()),
        ("a", |b| b.a.nudge()),
        ("hist", |b| b.hist.nudge()),
        ("w", |b| b.w.nudge()),
        ("wp", |b| b.wp.nudge()),
        ("alpha", |b| b.alpha.nudge()),
        ("spin_hist", |b| b.spin_hist.nudge()),
        ("work", |b| b.work.nudge()),
        ("dashpot", |b| b.dashpot.nudge()),
        ("wall_work", |b| b.wall_work.nudge()),
        ("wall_f", |b| b.wall_f.nudge()),
        ("wall_t", |b| b.wall_t.nudge()),
        ("last_step", |b| b.last_step.nudge()),
    ];
    let world_fields: [(&str, StateEdit); 17] = [
        ("time", |s| s.time.nudge()),
        ("steps", |s| s.steps.nudge()),
        ("list_builds", |s| s.list_builds.nudge()),
        ("candidate_builds", |s| s.candidate_builds.nudge()),
        ("list_dirty", |s| s.list_dirty.nudge()),
        ("pending_maxd2", |s| s.pending_maxd2.nudge()),
        ("x_ref", |s| s.x_ref.nudge()),
        ("nl_builds", |s| s.nl_builds.nudge()),
        ("shear", |s| s.shear.nudge()),
        ("wall_shear", |s| s.wall_shear.nudge()),
        ("large_wall_shear", |s| s.large_wall_shear.nudge()),
        ("large_shear", |s| s.large_shear.nudge()),
        ("cand", |s| s.cand.nudge()),
        ("cand_start", |s| s.cand_start.nudge()),
        ("cand_ref", |s| s.cand_ref.nudge()),
        ("touched", |s| s.touched.nudge()),
        ("cand_f", |s| s.cand_f.nudge()),
    ];
    let mut edits: Vec<Named> = Vec::new();
    for (who, of) in [
        ("beads", beads_of as fn(&mut WorldState) -> &mut BodiesState),
        ("large", large_of),
    ] {
        for (name, f) in body_fields {
            edits.push((format!("{who}.{name}"), Box::new(move |s| f(of(s)))));
        }
    }
    for (name, f) in world_fields {
        edits.push((name.to_string(), Box::new(f)));
    }
    for (name, edit) in &edits {
        let mut s = base.clone();
        edit(&mut s);
        assert_eq!(
            state_differences(&base, &s),
            [name.as_str()],
            "{name} changed"
        );
        assert_eq!(
            state_differences(&s, &base),
            [name.as_str()],
            "{name} changed"
        );
    }
    // Two at once are both named, in the state's order.
    let mut s = base.clone();
    s.large.v.nudge();
    s.beads.w.nudge();
    assert_eq!(state_differences(&base, &s), ["beads.w", "large.v"]);
    // `bench` compares its 1- and n-thread worlds by this: the ball's
    // velocity and the beads' spin, which it used to pass over.
    assert!(bench::differences(&w, &w.clone()).is_empty());
    let mut v = w.clone();
    v.large.v[0].x = f64::from_bits(v.large.v[0].x.to_bits() ^ 1);
    assert_eq!(bench::differences(&w, &v), ["large.v"]);
    let mut s = w.clone();
    s.beads.w[7].z = f64::from_bits(s.beads.w[7].z.to_bits() ^ 1);
    assert_eq!(bench::differences(&w, &s), ["beads.w"]);
}
