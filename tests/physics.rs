#![allow(clippy::field_reassign_with_default)]
//! The engine against closed forms and conservation laws (SPEC §6).

mod common;

use cannonball::engine::V3;
use cannonball::engine::contact::Oscillator;
use cannonball::scenario::params::{Scheme, Tangential};
use common::*;

/// Head-on collision of two beads; returns (restitution, contact time, steps
/// per contact, momentum error).
fn binary(scheme: Scheme, clamp: bool, gamma: f64, steps_per_contact: f64) -> (f64, f64, f64, f64) {
    let (d, m, v0) = (0.02, 0.1, 0.5);
    let osc = Oscillator::new(2e6, gamma, m * m / (2.0 * m));
    let mut p = bare();
    p.bead.gamma = gamma;
    p.contact.clamp = clamp;
    p.integrator.scheme = scheme;
    p.integrator.dt = osc.contact_time() / steps_per_contact;
    let bodies = [
        bead(1, [0.0, 0.0, 0.0], [v0, 0.0, 0.0], d, m),
        bead(2, [d + 1e-4, 0.0, 0.0], [-v0, 0.0, 0.0], d, m),
    ];
    let mut w = world(&p, &bodies);
    let p0 = momentum(&w);
    let (overlap, force) = collide(&mut w, 100_000);
    let n_contact = if clamp { force } else { overlap };
    // relative normal velocity along the line of centres
    let n = (w.beads.x[0] - w.beads.x[1]).normalize();
    let vrel = (w.beads.v[0] - w.beads.v[1]).dot(&n);
    let v_in = (bodies[0].vel - bodies[1].vel).dot(&(bodies[0].pos - bodies[1].pos).normalize());
    let e = (vrel / v_in).abs();
    let dp = (momentum(&w) - p0).norm() / (m * v0);
    (e, n_contact as f64 * p.integrator.dt, n_contact as f64, dp)
}

#[test]
fn spec_restitution_numbers() {
    // SPEC §6: bead–bead at γ = 300 (d_lo beads, 0.085 kg): 0.152 unclamped, 0.290 clamped.
    let o = Oscillator::new(2e6, 300.0, 0.085 / 2.0);
    assert!(
        (o.restitution() - 0.152).abs() < 5e-4,
        "{}",
        o.restitution()
    );
    assert!((o.clamped().1 - 0.290).abs() < 5e-4, "{}", o.clamped().1);
    assert!(o.clamped().0 < o.contact_time());
}

#[test]
fn binary_bead_collision_matches_closed_form() {
    for scheme in schemes() {
        for clamp in [false, true] {
            for gamma in [100.0, 300.0] {
                let (e, tc, steps, dp) = binary(scheme, clamp, gamma, 200.0);
                let osc = Oscillator::new(2e6, gamma, 0.05);
                let (tc0, e0) = if clamp {
                    osc.clamped()
                } else {
                    (osc.contact_time(), osc.restitution())
                };
                assert!(steps >= 50.0);
                assert!(
                    rel(e, e0) < 0.01,
                    "{scheme:?} clamp={clamp} γ={gamma}: e = {e}, closed form {e0}"
                );
                assert!(
                    rel(tc, tc0) < 0.01,
                    "{scheme:?} clamp={clamp} γ={gamma}: t_c = {tc}, closed form {tc0}"
                );
                assert!(dp < 1e-12, "momentum changed by {dp} (relative)");
            }
        }
    }
}

#[test]
fn restitution_error_falls_with_dt() {
    let osc = Oscillator::new(2e6, 200.0, 0.05);
    let err = |spc| (binary(Scheme::Beeman, false, 200.0, spc).0 - osc.restitution()).abs();
    let (coarse, fine) = (err(25.0), err(400.0));
    assert!(
        fine < coarse,
        "error did not fall with dt: {coarse} -> {fine}"
    );
}

/// A bead thrown at the floor: the wall is an infinite-mass plane (m_eff = m).
fn wall_hit(scheme: Scheme, clamp: bool) -> (f64, f64, f64, f64) {
    let (d, m, v0) = (0.02, 0.1, 0.5);
    let gamma = 200.0;
    let osc = Oscillator::new(2e6, gamma, m);
    let mut p = bare();
    p.container.floor = true;
    // the bead pair's k_n set apart: the floor must use the wall's
    p.bead.kn = 1e6;
    p.contact.clamp = clamp;
    p.integrator.scheme = scheme;
    p.integrator.dt = osc.contact_time() / 200.0;
    let mut w = world(
        &p,
        &[bead(1, [0.2, 0.2, 0.5 * d + 1e-4], [0.0, 0.0, -v0], d, m)],
    );
    let (overlap, force) = collide(&mut w, 100_000);
    let steps = if clamp { force } else { overlap };
    let e = w.beads.v[0].z / v0;
    let (tc0, e0) = if clamp {
        osc.clamped()
    } else {
        (osc.contact_time(), osc.restitution())
    };
    (e, e0, steps as f64 * p.integrator.dt, tc0)
}

#[test]
fn bead_wall_collision_matches_closed_form() {
    for scheme in schemes() {
        for clamp in [false, true] {
            let (e, e0, tc, tc0) = wall_hit(scheme, clamp);
            assert!(
                rel(e, e0) < 0.01,
                "{scheme:?} clamp={clamp}: e = {e} vs {e0}"
            );
            assert!(
                rel(tc, tc0) < 0.01,
                "{scheme:?} clamp={clamp}: t_c = {tc} vs {tc0}"
            );
        }
    }
}

#[test]
fn regression_wall_damping_dissipates() {
    // SPEC §7: the study's wall damping had the wrong sign (e > 1 at walls).
    let (e, _, _, _) = wall_hit(Scheme::Beeman, false);
    assert!(e > 0.0 && e < 1.0, "wall restitution {e} must be in (0, 1)");
}

#[test]
fn bead_resting_on_floor_has_overlap_mg_over_k() {
    let (d, m) = (0.02, 0.1);
    let mut p = bare();
    p.container.floor = true;
    p.gravity.vector = [0.0, 0.0, -9.81];
    p.bead.kn = 1e6; // set apart from wall.kn = 2e6
    let mut w = world(&p, &[bead(1, [0.2, 0.2, 0.5 * d], [0.0; 3], d, m)]);
    for _ in 0..50_000 {
        w.step();
    }
    let xi = 0.5 * d - w.beads.x[0].z;
    let xi0 = m * 9.81 / p.wall.kn;
    assert!(rel(xi, xi0) < 1e-3, "overlap {xi} vs m g / k_n = {xi0}");
}

fn total_energy(w: &cannonball::engine::World) -> f64 {
    let o = w.observe(None);
    o.kinetic_energy + o.potential_energy + o.elastic_energy
}

#[test]
fn undamped_frictionless_box_conserves_energy() {
    for scheme in schemes() {
        let mut p = bare();
        p.container.walls = true;
        p.container.floor = true;
        p.container.side = 0.1;
        p.contact.tangential = Tangential::None;
        p.bead.gamma = 0.0;
        p.wall.gamma = 0.0;
        // Symplectic Euler's velocity is half a step ahead of its positions,
        // so its energy is first order: a ten times smaller step.
        p.integrator.dt = if scheme == Scheme::Euler { 2e-7 } else { 2e-6 };
        p.integrator.scheme = scheme;
        // 27 beads on a lattice with pseudo-random velocities.
        let mut bodies = Vec::new();
        let mut rnd = centred_rng(12345);
        for i in 0..3 {
            for j in 0..3 {
                for k in 0..3 {
                    let pos = [
                        0.02 + 0.03 * i as f64,
                        0.02 + 0.03 * j as f64,
                        0.02 + 0.03 * k as f64,
                    ];
                    let vel = [2.0 * rnd(), 2.0 * rnd(), 2.0 * rnd()];
                    bodies.push(bead(bodies.len() as u32 + 1, pos, vel, 0.02, 0.05));
                }
            }
        }
        let mut w = world(&p, &bodies);
        let e0 = total_energy(&w);
        let mut contacts_seen = 0u64;
        let mut worst: f64 = 0.0;
        let steps = (0.2 / p.integrator.dt).round() as usize;
        for step in 0..steps {
            w.step();
            if step % (steps / 1000) == 0 {
                let o = w.observe(None);
                contacts_seen += o.contacts;
                worst = worst.max(rel(total_energy(&w), e0));
            }
        }
        assert!(
            contacts_seen > 100,
            "too few collisions ({contacts_seen}) to test anything"
        );
        assert!(
            worst < 1e-4,
            "{scheme:?}: energy drifted by {worst:e} (relative)"
        );
    }
}

#[test]
fn regression_ball_bead_newton_third_law() {
    // SPEC §7: pair forces were not equal and opposite.
    let mut p = bare();
    p.integrator.dt = 1e-6;
    let bodies = [
        ball(1, [0.0, 0.0, 0.0], [0.0, 0.0, -3.0], 0.175, 17.5),
        bead(
            2,
            [0.01, 0.0, -0.0875 - 0.0075 - 1e-4],
            [0.0, 0.0, 1.0],
            0.015,
            0.085,
        ),
    ];
    let mut w = world(&p, &bodies);
    let p0 = momentum(&w);
    collide(&mut w, 100_000);
    let dp = (momentum(&w) - p0).norm() / p0.norm();
    assert!(dp < 1e-12, "ball–bead momentum changed by {dp}");
    assert!(
        w.beads.v[0].z < -3.0,
        "the bead must be knocked away, v = {}",
        w.beads.v[0]
    );
}

#[test]
fn regression_ball_uses_its_own_kn_not_kt() {
    // SPEC §7: ball k_n and k_t were swapped. Give them different values and
    // check the contact lasts as long as k_n says.
    let mut p = bare();
    p.contact.tangential = Tangential::None;
    p.ball.kn = 1e6;
    p.ball.kt = 5e6;
    p.ball.gamma = 0.0;
    let (mb, m) = (17.5, 0.085);
    let osc = Oscillator::new(p.ball.kn, 0.0, mb * m / (mb + m));
    p.integrator.dt = osc.contact_time() / 400.0;
    let bodies = [
        ball(1, [0.0, 0.0, 0.0], [0.0; 3], 0.175, mb),
        bead(
            2,
            [0.0, 0.0, -0.0875 - 0.0075 - 1e-5],
            [0.0, 0.0, 1.0],
            0.015,
            m,
        ),
    ];
    let mut w = world(&p, &bodies);
    let (n, _) = collide(&mut w, 100_000);
    let tc = n as f64 * p.integrator.dt;
    assert!(
        rel(tc, osc.contact_time()) < 0.01,
        "t_c = {tc}, expected {}",
        osc.contact_time()
    );
}

#[test]
fn regression_beeman_position_coefficient() {
    // SPEC §7: the study used −1/3 a_prev. Under constant acceleration,
    // Beeman with 2/3 − 1/6 = 1/2 is exact; −1/3 would give 1/3.
    let mut p = bare();
    p.gravity.vector = [0.0, 0.0, -9.81];
    p.integrator.dt = 1e-4;
    let mut w = world(&p, &[bead(1, [0.0, 0.0, 10.0], [1.0, 0.0, 2.0], 0.02, 0.1)]);
    for _ in 0..1000 {
        w.step();
    }
    let t = w.time;
    let z = 10.0 + 2.0 * t - 0.5 * 9.81 * t * t;
    assert!(
        (w.beads.x[0].z - z).abs() < 1e-10,
        "z = {} vs {z}",
        w.beads.x[0].z
    );
    assert!((w.beads.v[0].z - (2.0 - 9.81 * t)).abs() < 1e-10);
    assert!((w.beads.x[0].x - t).abs() < 1e-12);
}

#[test]
fn coulomb_friction_sliding_bead_stops_by_rolling_or_friction() {
    // A bead sliding on the floor with friction μ: its centre speed falls
    // to the rolling speed 5/7 v0 (solid sphere), a closed form of
    // Coulomb friction with rotation.
    let (d, m, v0) = (0.02, 0.1, 1.0);
    let mut p = bare();
    p.container.floor = true;
    p.gravity.vector = [0.0, 0.0, -9.81];
    p.contact.tangential = Tangential::Coulomb;
    p.wall.mu = 0.3;
    p.wall.gamma = 50.0;
    let z0 = 0.5 * d - 0.1 * 9.81 / p.wall.kn;
    let mut w = world(&p, &[bead(1, [0.1, 0.1, z0], [v0, 0.0, 0.0], d, m)]);
    for _ in 0..100_000 {
        w.step();
    }
    let v = w.beads.v[0].x;
    assert!(
        rel(v, 5.0 / 7.0 * v0) < 0.01,
        "rolling speed {v} vs {}",
        5.0 / 7.0 * v0
    );
    // rolling without slipping: ω R = v
    let wy = w.beads.w[0].y;
    assert!(
        rel(wy * 0.5 * d, v) < 0.01,
        "ω R = {} vs v = {v}",
        wy * 0.5 * d
    );
}

#[test]
fn max_overlap_matches_closed_form() {
    let (d, m, v0) = (0.02, 0.1, 0.5);
    let mut p = bare();
    p.bead.gamma = 100.0;
    let osc = Oscillator::new(2e6, 100.0, 0.05);
    p.integrator.dt = osc.contact_time() / 400.0;
    let mut w = world(
        &p,
        &[
            bead(1, [0.0; 3], [v0, 0.0, 0.0], d, m),
            bead(2, [d + 1e-5, 0.0, 0.0], [-v0, 0.0, 0.0], d, m),
        ],
    );
    let mut best: f64 = 0.0;
    for _ in 0..2000 {
        w.step();
        best = best.max(w.observe(None).max_overlap_ratio * d);
    }
    let xm = osc.max_overlap(2.0 * v0);
    assert!(rel(best, xm) < 0.01, "max overlap {best} vs {xm}");
}

#[test]
fn neighbour_lists_find_every_contact() {
    // Against brute force on a dense random bed (no O(N²) in the engine, but
    // the test may use it).
    let mut p = cannonball::scenario::Params::default();
    p.bed.count = 600;
    p.container.side = 0.2;
    let prepared = cannonball::engine::prepare_bed(
        &{
            let mut q = p.clone();
            q.settle.min_time = 0.3;
            q.settle.max_time = 0.4;
            q
        },
        None,
        &mut cannonball::engine::run::Collect::default(),
    )
    .unwrap();
    let w = world(&p, &prepared.bodies);
    let b = &w.beads;
    let mut brute = 0u64;
    for i in 0..b.len() {
        for j in i + 1..b.len() {
            if (b.x[i] - b.x[j]).norm() < b.radius[i] + b.radius[j] {
                brute += 1;
            }
        }
        for (axis, lim) in [(0, 0.0), (0, 0.2), (1, 0.0), (1, 0.2), (2, 0.0)] {
            if (b.x[i][axis] - lim).abs() < b.radius[i] {
                brute += 1;
            }
        }
    }
    let o = w.observe(None);
    assert!(brute > 500, "bed not dense enough: {brute}");
    assert_eq!(o.contacts, brute);
    let _ = V3::zeros();
}

#[test]
fn regression_head_on_paper_friction_ignores_round_off_sliding() {
    // The paper's F_t = −k_t ξ t̂ has full strength for any v_t ≠ 0. In a
    // head-on impact v_t is zero up to round-off, and a round-off t̂ must not
    // add k_t ξ along the line of centres: the restitution must be the
    // normal-only closed form.
    let (d, m, v0) = (0.02, 0.1, 0.5);
    let osc = Oscillator::new(2e6, 100.0, 0.05);
    let mut p = bare();
    p.integrator.dt = osc.contact_time() / 200.0;
    let u = V3::new(1.0, 0.0, 0.0);
    let sep = u * (d + 1e-4);
    let bodies = [
        bead(1, [0.0; 3], (u * v0).into(), d, m),
        bead(2, sep.into(), (-u * v0).into(), d, m),
    ];
    let mut w = world(&p, &bodies);
    collide(&mut w, 100_000);
    let e = -(w.beads.v[0] - w.beads.v[1]).dot(&u) / (2.0 * v0);
    assert!(
        rel(e, osc.restitution()) < 0.01,
        "e = {e} vs {}",
        osc.restitution()
    );
}

// ---------------------------------------------------------------------------
// Every wall, every material pair: each pair's own k_n, γ and μ.
// ---------------------------------------------------------------------------

/// The five planes of the box of side `w`: (name, axis, position, inward unit
/// normal along the axis).
fn walls_of(w: f64) -> [(&'static str, usize, f64, f64); 5] {
    [
        ("x = 0", 0, 0.0, 1.0),
        ("x = W", 0, w, -1.0),
        ("y = 0", 1, 0.0, 1.0),
        ("y = W", 1, w, -1.0),
        ("floor", 2, 0.0, 1.0),
    ]
}

/// A box with walls and floor, no gravity, and material pairs set apart
/// from each other, so a kernel that reads the wrong pair fails.
fn boxed() -> cannonball::scenario::Params {
    let mut p = bare();
    p.container.walls = true;
    p.container.floor = true;
    p.bead.kn = 1e6;
    p.bead.gamma = 60.0;
    p.wall.kn = 3e6;
    p.ball.kn = 1.5e6;
    p.ball.gamma = 20.0;
    p.ball.wall_kn = 4e6;
    p.ball.wall_gamma = 3000.0;
    p.bead.mu = 0.1;
    p.wall.mu = 0.3;
    p.ball.mu = 0.25;
    p.ball.wall_mu = 0.15;
    p
}

/// A body of mass `m` and diameter `d` near the middle of the box, moved to
/// touch (plus `gap`) the wall `(axis, pos, sign)` and heading into it at `v0`.
fn at_wall(
    w: f64,
    axis: usize,
    pos: f64,
    sign: f64,
    d: f64,
    gap: f64,
    v0: f64,
) -> ([f64; 3], [f64; 3]) {
    let mut x = [0.5 * w; 3];
    x[axis] = pos + sign * (0.5 * d + gap);
    let mut v = [0.0; 3];
    v[axis] = -sign * v0;
    (x, v)
}

#[test]
fn every_wall_rebounds_with_the_closed_form_restitution() {
    // SPEC §6 with m_eff = m at each of the five planes and two wall γ:
    // a wrong damping sign at x = W or y = W gives e > 1, a wall that takes
    // the bead's k_n gives the wrong contact time.
    let (d, m, v0) = (0.02, 0.1, 0.5);
    for gamma in [150.0, 400.0] {
        let mut p = boxed();
        p.wall.gamma = gamma;
        let osc = Oscillator::new(p.wall.kn, gamma, m);
        p.integrator.dt = osc.contact_time() / 200.0;
        let side = p.container.side;
        for (name, axis, pos, sign) in walls_of(side) {
            let (x, v) = at_wall(side, axis, pos, sign, d, 1e-4, v0);
            let mut w = world(&p, &[bead(1, x, v, d, m)]);
            let (steps, _) = collide(&mut w, 100_000);
            let vn = w.beads.v[0][axis] * sign;
            let e = vn / v0;
            let tc = steps as f64 * p.integrator.dt;
            assert!(
                rel(e, osc.restitution()) < 0.01,
                "{name}, γ = {gamma}: e = {e} vs {}",
                osc.restitution()
            );
            assert!(
                rel(tc, osc.contact_time()) < 0.01,
                "{name}, γ = {gamma}: t_c = {tc} vs {}",
                osc.contact_time()
            );
            let mut along = w.beads.v[0];
            along[axis] = 0.0;
            assert!(
                along.norm() < 1e-12,
                "{name}: the rebound left the normal: {along}"
            );
        }
    }
}

#[test]
fn beads_rest_against_every_wall_at_mg_over_the_wall_kn() {
    // Gravity turned into each plane in turn; the wall's k_n (3e6) is not
    // the bead's (1e6), so ξ = m g / k_n names the pair.
    let (d, m, g) = (0.02, 0.1, 9.81);
    let p0 = boxed();
    let side = p0.container.side;
    for (name, axis, pos, sign) in walls_of(side) {
        let mut p = p0.clone();
        p.wall.gamma = 300.0;
        let mut gv = [0.0; 3];
        gv[axis] = -sign * g;
        p.gravity.vector = gv;
        let (x, _) = at_wall(side, axis, pos, sign, d, 0.0, 0.0);
        let mut w = world(&p, &[bead(1, x, [0.0; 3], d, m)]);
        for _ in 0..20_000 {
            w.step();
        }
        let xi = 0.5 * d - sign * (w.beads.x[0][axis] - pos);
        let xi0 = m * g / p.wall.kn;
        assert!(
            rel(xi, xi0) < 1e-3,
            "{name}: overlap {xi} vs m g / k_n(wall) = {xi0}"
        );
    }
}

#[test]
fn ball_wall_contacts_use_the_ball_wall_pair() {
    // The ball against the floor and the x = W wall: ball.wall_kn and
    // ball.wall_gamma (set apart from wall.* and ball.*), m_eff = M.
    let (d, m, v0) = (0.175, 17.5, 1.0);
    let p0 = boxed();
    let osc = Oscillator::new(p0.ball.wall_kn, p0.ball.wall_gamma, m);
    let side = p0.container.side;
    for (name, axis, pos, sign) in [walls_of(side)[1], walls_of(side)[4]] {
        let mut p = p0.clone();
        p.integrator.dt = osc.contact_time() / 200.0;
        let (x, v) = at_wall(side, axis, pos, sign, d, 1e-4, v0);
        let mut w = world(&p, &[ball(1, x, v, d, m)]);
        let (steps, _) = collide(&mut w, 100_000);
        let e = w.large.v[0][axis] * sign / v0;
        let tc = steps as f64 * p.integrator.dt;
        assert!(
            rel(e, osc.restitution()) < 0.01,
            "{name}: ball e = {e} vs {}",
            osc.restitution()
        );
        assert!(
            rel(tc, osc.contact_time()) < 0.01,
            "{name}: ball t_c = {tc} vs {}",
            osc.contact_time()
        );
    }
    // At rest on the floor: ξ = M g / k_n(ball–wall).
    let mut p = p0.clone();
    p.gravity.vector = [0.0, 0.0, -9.81];
    let mut w = world(&p, &[ball(1, [0.2, 0.2, 0.5 * d], [0.0; 3], d, m)]);
    for _ in 0..20_000 {
        w.step();
    }
    let xi = 0.5 * d - w.large.x[0].z;
    let xi0 = m * 9.81 / p.ball.wall_kn;
    assert!(rel(xi, xi0) < 1e-3, "ball overlap {xi} vs {xi0}");
}

/// A sphere launched sliding along +x on the floor with Coulomb friction:
/// returns (time at which the contact point stops slipping, distance slid
/// by then, centre speed at half the closed-form sliding time).
fn slide_on_floor(
    p: &cannonball::scenario::Params,
    body: cannonball::engine::BodyInit,
) -> (f64, f64, f64, f64) {
    let large = body.material == cannonball::scenario::params::Material::Ball;
    let (v0, r) = (body.vel.x, body.radius);
    let x0 = body.pos.x;
    let mut w = world(p, &[body]);
    let state = |w: &cannonball::engine::World| {
        let b = if large { &w.large } else { &w.beads };
        (b.x[0].x, b.v[0].x, b.w[0].y)
    };
    let mu = if large { p.ball.wall_mu } else { p.wall.mu };
    let ts0 = 2.0 * v0 / (7.0 * mu * 9.81);
    let mut v_half = f64::NAN;
    for _ in 0..1_000_000 {
        w.step();
        let (x, v, wy) = state(&w);
        if v_half.is_nan() && w.time >= 0.5 * ts0 {
            v_half = v;
        }
        if v - wy * r < 1e-3 * v0 {
            return (w.time, x - x0, v_half, v);
        }
    }
    panic!("the sphere never stopped slipping");
}

#[test]
fn coulomb_sliding_time_and_distance_follow_each_pairs_mu() {
    // Sliding under μ m g: v = v0 − μ g t, ω R = (5/2) μ g t, so slipping
    // stops at t_s = 2 v0 / (7 μ g) after 12 v0² / (49 μ g), at 5/7 v0. The
    // bead reads wall.mu (0.3), the ball ball.wall_mu (0.15); bead.mu (0.1)
    // and ball.mu (0.25) are set apart, so a kernel taking another pair's μ,
    // or no cap, fails.
    let g = 9.81;
    let mut p = boxed();
    p.container.walls = false;
    p.gravity.vector = [0.0, 0.0, -g];
    p.contact.tangential = Tangential::Coulomb;
    p.wall.gamma = 50.0;
    p.ball.wall_gamma = 2000.0;
    let v0 = 1.0;
    let (d, m) = (0.02, 0.1);
    let (db, mb) = (0.175, 17.5);
    let cases = [
        (
            "bead on the floor (wall.mu)",
            p.wall.mu,
            bead(
                1,
                [0.05, 0.2, 0.5 * d - m * g / p.wall.kn],
                [v0, 0.0, 0.0],
                d,
                m,
            ),
        ),
        (
            "ball on the floor (ball.wall_mu)",
            p.ball.wall_mu,
            ball(
                1,
                [0.1, 0.2, 0.5 * db - mb * g / p.ball.wall_kn],
                [v0, 0.0, 0.0],
                db,
                mb,
            ),
        ),
    ];
    for (name, mu, body) in cases {
        let (ts, dist, v_half, v_end) = slide_on_floor(&p, body);
        let ts0 = 2.0 * v0 / (7.0 * mu * g);
        let d0 = 12.0 * v0 * v0 / (49.0 * mu * g);
        assert!(rel(ts, ts0) < 2e-3, "{name}: sliding time {ts} vs {ts0}");
        assert!(
            rel(dist, d0) < 2e-3,
            "{name}: sliding distance {dist} vs {d0}"
        );
        let vh0 = v0 - mu * g * 0.5 * ts0;
        assert!(
            rel(v_half, vh0) < 2e-3,
            "{name}: speed at t_s/2 {v_half} vs {vh0}"
        );
        assert!(
            rel(v_end, 5.0 / 7.0 * v0) < 5e-3,
            "{name}: rolling speed {v_end}"
        );
    }
}

/// Oblique impact of `a` on `b` (no gravity, no damping on the pair, so
/// e = 1) in the gross-sliding regime: returns (∫|F_t| dt / ∫F_n dt on
/// body a, the largest per-step |F_t| / F_n deviation from `mu` over the
/// steps with F_n above a tenth of its peak, |ω| of a and b at the end).
fn oblique(
    p: &cannonball::scenario::Params,
    a: cannonball::engine::BodyInit,
    b: cannonball::engine::BodyInit,
    mu: f64,
) -> (f64, f64, f64, f64) {
    let ball_a = a.material == cannonball::scenario::params::Material::Ball;
    let mut w = world(p, &[a, b]);
    let (ma, dt) = (a.mass, p.integrator.dt);
    let get = |w: &cannonball::engine::World| {
        // (position of a, position of b, acceleration of a)
        if ball_a {
            (w.large.x[0], w.beads.x[0], w.large.a[0])
        } else {
            (w.beads.x[0], w.beads.x[1], w.beads.a[0])
        }
    };
    let (mut jn, mut jt) = (0.0, 0.0);
    let mut ratios = Vec::new();
    let mut started = false;
    for _ in 0..100_000 {
        w.step();
        let (xa, xb, acc) = get(&w);
        let f = acc * ma;
        let n = (xa - xb).normalize();
        let fnn = f.dot(&n);
        let ft = (f - n * fnn).norm();
        if f.norm() > 0.0 {
            started = true;
            jn += fnn * dt;
            jt += ft * dt;
            ratios.push((fnn, ft));
        } else if started {
            break;
        }
    }
    assert!(ratios.len() > 50, "too few contact steps: {}", ratios.len());
    let peak = ratios.iter().map(|r| r.0).fold(0.0, f64::max);
    let worst = ratios
        .iter()
        .filter(|r| r.0 > 0.1 * peak)
        .map(|r| (r.1 / r.0 - mu).abs())
        .fold(0.0, f64::max);
    let (wa, wb) = if ball_a {
        (w.large.w[0].norm(), w.beads.w[0].norm())
    } else {
        (w.beads.w[0].norm(), w.beads.w[1].norm())
    };
    (jt / jn, worst, wa, wb)
}

#[test]
fn coulomb_cap_is_the_mu_of_each_contact_pair() {
    // While the contact slides, |F_t| = μ F_n with the pair's own μ
    // (bead–bead 0.1, ball–bead 0.25; the walls' 0.3 and 0.15 are not
    // touched), so the tangential impulse is μ J_n with J_n = m_eff (1+e) v_n,
    // and each sphere spins up to |ω| = μ J_n R / I (I = 2/5 m R²).
    let mut p = boxed();
    p.container.walls = false;
    p.container.floor = false;
    p.contact.tangential = Tangential::Coulomb;
    p.bead.gamma = 0.0;
    p.ball.gamma = 0.0;
    // Stiff, short contacts: the line of centres turns by v_t t_c / (R_a +
    // R_b) during one, which mixes v_t into v_n; kept below 1%.
    p.bead.kn = 2e7;
    p.ball.kn = 1.5e7;
    let (vn, vt) = (0.1, 0.3);
    // bead on bead: equal spheres, each closing at vn/2, sliding at vt/2
    let (d, m) = (0.02, 0.1);
    let osc = Oscillator::new(p.bead.kn, 0.0, 0.5 * m);
    p.integrator.dt = osc.contact_time() / 400.0;
    let a = bead(1, [0.0; 3], [0.5 * vn, 0.5 * vt, 0.0], d, m);
    let b = bead(2, [d + 1e-5, 0.0, 0.0], [-0.5 * vn, -0.5 * vt, 0.0], d, m);
    let (ratio, worst, wa, wb) = oblique(&p, a, b, p.bead.mu);
    assert!(
        rel(ratio, p.bead.mu) < 5e-3,
        "bead–bead J_t / J_n = {ratio} vs μ = {}",
        p.bead.mu
    );
    assert!(worst < 1e-9, "bead–bead |F_t| / F_n off μ by {worst}");
    let jn = 0.5 * m * 2.0 * vn;
    let w0 = p.bead.mu * jn * (0.5 * d) / (0.4 * m * 0.25 * d * d);
    assert!(
        rel(wa, w0) < 0.02 && rel(wb, w0) < 0.02,
        "bead spins {wa}, {wb} vs {w0}"
    );
    // ball on bead
    let (db, mb, dd, md) = (0.175, 17.5, 0.015, 0.085);
    let meff = mb * md / (mb + md);
    let osc = Oscillator::new(p.ball.kn, 0.0, meff);
    p.integrator.dt = osc.contact_time() / 400.0;
    let a = ball(1, [0.0; 3], [0.0; 3], db, mb);
    let b = bead(
        2,
        [0.5 * (db + dd) + 1e-5, 0.0, 0.0],
        [-vn, -vt, 0.0],
        dd,
        md,
    );
    let (ratio, worst, wa, wb) = oblique(&p, a, b, p.ball.mu);
    assert!(
        rel(ratio, p.ball.mu) < 5e-3,
        "ball–bead J_t / J_n = {ratio} vs μ = {}",
        p.ball.mu
    );
    assert!(worst < 1e-9, "ball–bead |F_t| / F_n off μ by {worst}");
    let jn = meff * 2.0 * vn;
    let (w_ball, w_bead) = (
        p.ball.mu * jn * (0.5 * db) / (0.4 * mb * 0.25 * db * db),
        p.ball.mu * jn * (0.5 * dd) / (0.4 * md * 0.25 * dd * dd),
    );
    assert!(rel(wa, w_ball) < 0.02, "ball spin {wa} vs {w_ball}");
    assert!(rel(wb, w_bead) < 0.02, "bead spin {wb} vs {w_bead}");
}

/// Per contact step of bead 1 on bead 2 (equal spheres, no gravity):
/// (F_n, |F_t|, F_t · v_t of the slip) from bead 1's acceleration.
fn contact_forces(p: &cannonball::scenario::Params, vn: f64, vt: f64) -> Vec<(f64, f64, f64)> {
    let (d, m) = (0.02, 0.1);
    let bodies = [
        bead(1, [0.0; 3], [0.5 * vn, 0.5 * vt, 0.0], d, m),
        bead(2, [d + 1e-6, 0.0, 0.0], [-0.5 * vn, -0.5 * vt, 0.0], d, m),
    ];
    let mut w = world(p, &bodies);
    let mut out = Vec::new();
    for _ in 0..100_000 {
        // the predicted velocities this step's forces are evaluated with
        let vrel = w.beads.vp[0] - w.beads.vp[1];
        w.step();
        let f = w.beads.a[0] * m;
        if f.norm() == 0.0 {
            if !out.is_empty() {
                break;
            }
            continue;
        }
        let n = (w.beads.x[0] - w.beads.x[1]).normalize();
        let ft = f - n * f.dot(&n);
        let slip = vrel - n * vrel.dot(&n);
        out.push((f.dot(&n), ft.norm(), ft.dot(&slip)));
    }
    out
}

#[test]
fn paper_friction_is_kt_xi_against_the_slip() {
    // SPEC §2: F_t = −k_t ξ t̂, full strength for any real slip. With γ = 0,
    // F_n = k_n ξ, so |F_t| / F_n = k_t / k_n (here 1.5) at every step, and
    // F_t opposes the slip; the same for a slip of 1e-11 of the speed (real,
    // not round-off) at a relative speed of 0.1 m/s.
    let mut p = bare();
    p.contact.tangential = Tangential::Paper;
    p.bead.gamma = 0.0;
    p.bead.kt = 3e6;
    p.wall.kt = 7e6;
    let osc = Oscillator::new(p.bead.kn, 0.0, 0.05);
    p.integrator.dt = osc.contact_time() / 200.0;
    let want = p.bead.kt / p.bead.kn;
    for (vn, vt) in [(0.5, 0.3), (0.1, 1e-12)] {
        let steps = contact_forces(&p, vn, vt);
        assert!(steps.len() > 100, "{vn} {vt}: {} steps", steps.len());
        let peak = steps.iter().map(|s| s.0).fold(0.0, f64::max);
        for (k, &(fnn, ft, power)) in steps.iter().enumerate() {
            if fnn > 0.05 * peak {
                assert!(
                    (ft / fnn - want).abs() < 1e-6,
                    "{vn} {vt} step {k}: |F_t|/F_n = {}",
                    ft / fnn
                );
            }
            assert!(power <= 0.0, "{vn} {vt} step {k}: friction along the slip");
        }
    }
}

/// A dense, jostling gas of 2016 beads, no walls or gravity: the bed is cut
/// into eight blocks of the list (it has over 1000 beads), so its pairs are
/// summed both ways, within a block where the pair pass meets them and
/// across blocks through their slots. Every pair force is felt equal and
/// opposite either way: the momentum stays what it was to rounding.
#[test]
fn a_gas_cut_into_blocks_keeps_its_momentum() {
    let (d, m, gap) = (0.02, 0.05, 0.0195);
    let mut rnd = centred_rng(12345);
    let mut bodies = Vec::new();
    for k in 0..14 {
        for j in 0..12 {
            for i in 0..12 {
                let pos = [i as f64 * gap, j as f64 * gap, k as f64 * gap];
                let vel = [rnd(), rnd(), rnd()];
                bodies.push(bead(bodies.len() as u32, pos, vel, d, m));
            }
        }
    }
    for (scheme, tangential) in [
        (Scheme::Verlet, Tangential::Coulomb),
        (Scheme::Beeman, Tangential::Paper),
    ] {
        let mut p = bare();
        p.contact.tangential = tangential;
        p.integrator.scheme = scheme;
        p.integrator.dt = 1e-5;
        let mut w = world(&p, &bodies);
        let p0 = momentum(&w);
        let scale: f64 = bodies.iter().map(|b| b.mass * b.vel.norm()).sum();
        let mut touching = 0;
        for _ in 0..300 {
            w.step();
            touching = touching.max(w.observe(None).contacts);
        }
        // Every bead starts overlapping its lattice neighbours.
        assert!(touching > 5000, "{scheme:?}: {touching} contacts");
        let dp = (momentum(&w) - p0).norm() / scale;
        assert!(
            dp < 1e-13,
            "{scheme:?} {tangential:?}: momentum changed by {dp}"
        );
        // And the gas moved: the forces were felt.
        let moved = (0..w.beads.len())
            .filter(|&i| (w.beads.v[i] - bodies[w.beads.id[i] as usize].vel).norm() > 0.01)
            .count();
        assert!(moved > 1000, "{scheme:?}: {moved} beads moved");
    }
}
