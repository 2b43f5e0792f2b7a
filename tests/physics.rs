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
        p.integrator.dt = 2e-6;
        p.integrator.scheme = scheme;
        // 27 beads on a lattice with pseudo-random velocities.
        let mut bodies = Vec::new();
        let mut s = 12345u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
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
        for step in 0..100_000 {
            w.step();
            if step % 100 == 0 {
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
