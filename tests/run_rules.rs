#![allow(clippy::field_reassign_with_default)]
//! The bookkeeping of `src/engine/run.rs` that the physics tests do not pin:
//! the energy book's residual, gain and the scale they are measured
//! against, body numbering, and the work (body-steps) of a probe run.

mod common;

use cannonball::engine::observe::Obs;
use cannonball::engine::run::{Collect, EnergyBook, simulate};
use cannonball::engine::world::EnergyRaw;
use cannonball::scenario::params::{BodySpec, Material};
use common::bead_spec;

fn obs(ke: f64, pe: f64, el: f64) -> Obs {
    Obs {
        t: 0.0,
        kinetic_energy: ke,
        potential_energy: pe,
        elastic_energy: el,
        dissipated_energy: f64::NAN,
        energy_residual: f64::NAN,
        max_overlap_ratio: 0.0,
        contacts: 0,
        ball: None,
    }
}

/// The raw sums of a state: the contacts' work, the walls' share of it,
/// the dashpots' count, the walls' share of the elastic energy.
fn raw(work: f64, wall_work: f64, dashpot: f64, elastic_walls: f64) -> EnergyRaw {
    EnergyRaw {
        dissipates: true,
        work,
        wall_work,
        dashpot,
        elastic_walls,
    }
}

fn near(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * (1.0 + b.abs())
}

#[test]
fn the_energy_book_measures_against_what_physics_could_supply() {
    // The start: KE 2, PE 10, elastic 1 (0.25 of it against walls), and
    // the walls let the bodies drop 3 J at most: 6 J available.
    let mut first = obs(2.0, 10.0, 1.0);
    let r0 = raw(0.0, 0.0, 0.0, 0.25);
    let mut book = EnergyBook::new(&first, &r0, Some(3.0), false);
    let n = book.note(&mut first, &r0);
    assert_eq!((first.energy_residual, first.dissipated_energy), (0.0, 0.0));
    assert_eq!(
        (n.available, n.residual_ratio, n.gain_ratio),
        (6.0, 0.0, 0.0)
    );
    // The contacts did −3.4 J of work (−0.5 J of it the walls'), the
    // springs hold 0.5 J less (the walls' 0.25 J less): 3.9 J dissipated,
    // 0.75 J of it at the walls, 1 J by the dashpots' count, the rest
    // (2.15 J) friction. KE 1, PE 8: mechanical 9.5 of 13, residual
    // 9.5 + 3.9 − 13 = 0.4 J, a gain of −3.5 J.
    let mut o = obs(1.0, 8.0, 0.5);
    let n = book.note(&mut o, &raw(-3.4, -0.5, 1.0, 0.0));
    assert!(near(o.dissipated_energy, 3.9), "{}", o.dissipated_energy);
    assert!(near(o.energy_residual, 0.4), "{}", o.energy_residual);
    assert!(near(n.residual_ratio, 0.4 / 6.0) && near(n.gain_ratio, -3.5 / 6.0));
    assert!(near(n.dissipated_ratio, 3.9 / 6.0));
    let s = book.summary;
    assert!(near(s.walls_j, 0.75) && near(s.dashpot_j, 1.0) && near(s.friction_j, 2.15));
    assert_eq!(
        s.max_gain_j, 0.0,
        "the first state's gain is the largest yet"
    );
    // Energy made from nothing: KE 50 with nothing dissipated. The
    // yardstick stays at 6 J: the gain is 48 J, 8 times it.
    let mut o = obs(50.0, 10.0, 1.0);
    let n = book.note(&mut o, &raw(0.0, 0.0, 0.0, 0.25));
    assert_eq!(n.available, 6.0, "the yardstick grew with the energy made");
    assert!(near(n.gain_ratio, 48.0 / 6.0), "{}", n.gain_ratio);
    assert!(near(book.summary.max_gain_j, 48.0) && near(book.summary.max_gain_ratio, 8.0));
    // Then damped: back at rest, 60 J dissipated, 10 times the 6 J
    // available; the yardstick still 6 J.
    let mut o = obs(0.0, 10.0, 1.0);
    let n = book.note(&mut o, &raw(-60.0, 0.0, 0.0, 0.25));
    assert_eq!(n.available, 6.0);
    assert!(near(n.dissipated_ratio, 10.0) && near(o.energy_residual, 58.0));
    assert!(
        near(book.summary.max_gain_ratio, 8.0),
        "the largest gain is kept"
    );
    assert!(near(book.summary.max_residual_j, 58.0));
    // A non-finite state is measured (the guards see it) but not stored.
    let mut o = obs(f64::NAN, 10.0, 1.0);
    let n = book.note(&mut o, &raw(-60.0, 0.0, 0.0, 0.25));
    assert!(n.gain_ratio.is_nan());
    assert!(near(book.summary.max_gain_j, 48.0) && book.summary.dissipated_j == 60.0);
}

#[test]
fn an_unbounded_drop_counts_the_drop_seen_and_a_driven_wall_its_feed() {
    // No floor: the drop is unbounded, so the largest drop seen stands in
    // for it; kinetic energy gained without a drop is not available.
    let mut first = obs(1.0, 10.0, 0.0);
    let r0 = raw(0.0, 0.0, 0.0, 0.0);
    let mut book = EnergyBook::new(&first, &r0, None, false);
    assert_eq!(book.note(&mut first, &r0).available, 1.0);
    let n = book.note(&mut obs(5.0, 10.0, 0.0), &r0);
    assert_eq!(n.available, 1.0);
    assert!(near(n.gain_ratio, 4.0));
    let n = book.note(&mut obs(4.0, 7.0, 0.0), &r0);
    assert_eq!(n.available, 4.0, "the 3 J fallen are available");
    assert!(near(n.gain_ratio, 0.0));
    // Driven walls (the study's): 5 J fed in is a source, not a gain.
    let mut first = obs(1.0, 0.0, 0.0);
    let mut book = EnergyBook::new(&first, &r0, Some(0.0), true);
    book.note(&mut first, &r0);
    let mut o = obs(6.0, 0.0, 0.0);
    let n = book.note(&mut o, &raw(5.0, 5.0, 0.0, 0.0));
    assert_eq!(n.available, 6.0);
    assert!(near(n.gain_ratio, 0.0) && near(book.summary.walls_j, -5.0));
    // The same feed from passive walls is energy made.
    let mut book = EnergyBook::new(&obs(1.0, 0.0, 0.0), &r0, Some(0.0), false);
    let n = book.note(&mut o, &raw(5.0, 5.0, 0.0, 0.0));
    assert_eq!(n.available, 1.0);
    assert!(near(n.gain_ratio, 5.0));
    // A scene without dissipation counts none, whatever its work.
    let mut o = obs(1.0, 0.0, 0.0);
    let none = EnergyRaw {
        dissipates: false,
        ..raw(-7.0, -1.0, 0.0, 0.0)
    };
    book.note(&mut o, &none);
    assert_eq!(o.dissipated_energy, 0.0);
}

fn spec(pos: [f64; 3], vel: [f64; 3]) -> BodySpec {
    bead_spec(pos, vel, 0.02, 0.1)
}

#[test]
fn explicit_bodies_are_numbered_from_one_and_the_ball_after_the_largest() {
    let mut p = common::bare();
    p.bodies = vec![
        spec([0.1, 0.1, 0.1], [0.0; 3]),
        spec([0.2, 0.1, 0.1], [0.0; 3]),
        spec([0.3, 0.1, 0.1], [0.0; 3]),
    ];
    p.stop.max_time = 1e-4;
    let (_, prepared, w) = simulate(&p, None, &mut Collect::default()).unwrap();
    let ids: Vec<u32> = prepared.bodies.iter().map(|b| b.id).collect();
    assert_eq!(ids, [1, 2, 3]);
    let mut ids = w.beads.id.clone();
    ids.sort();
    assert_eq!(ids, [1, 2, 3]);
    // a bed given by the caller keeps its ids; the ball takes max + 1
    p.bodies.clear();
    p.ball.enabled = true;
    p.ball.gap = 0.5;
    let bed: Vec<_> = [7u32, 3, 41]
        .iter()
        .enumerate()
        .map(|(k, &id)| common::bead(id, [0.1 * (k + 1) as f64, 0.1, 0.1], [0.0; 3], 0.02, 0.1))
        .collect();
    let (_, _, w) = simulate(&p, Some(bed), &mut Collect::default()).unwrap();
    let mut ids = w.beads.id.clone();
    ids.sort();
    assert_eq!(ids, [3, 7, 41]);
    let ball = w.large.to_init(Material::Ball);
    assert_eq!(ball.len(), 1);
    assert_eq!(ball[0].id, 42);
}

#[test]
fn a_probe_run_counts_its_two_bodies_steps() {
    let mut p = cannonball::scenario::Params::default();
    p.probe.collision = true;
    let (out, prepared, w) = simulate(&p, None, &mut Collect::default()).unwrap();
    let shot = out.shot.unwrap();
    assert_eq!(w.len(), 2);
    assert!(shot.steps > 10, "{shot:?}");
    assert_eq!(out.particle_steps, 2 * shot.steps);
    assert!(out.settle.is_none() && out.collision.is_some());
    assert_eq!(prepared.bodies.len(), 2);
}

#[test]
fn the_overlap_guard_fires_above_its_limit_not_at_it() {
    // A bead at rest with its centre on the floor plane overlaps it by its
    // radius, half its diameter, exactly; with a floor of k_n = 0 nothing
    // moves, so every check sees the ratio 0.5.
    let mut p = common::bare();
    p.container.floor = true;
    (p.wall.kn, p.wall.kt, p.wall.gamma) = (0.0, 0.0, 0.0);
    p.bodies = vec![spec([0.1, 0.1, 0.0], [0.0; 3])];
    p.stop.max_time = 0.002;
    (p.stop.ke_threshold, p.stop.delta_threshold) = (0.0, 0.0);
    p.stop.max_overlap_ratio = 0.5;
    let mut c = Collect::default();
    let (out, _, _) = simulate(&p, None, &mut c).unwrap();
    let shot = out.shot.unwrap();
    assert_eq!(c.samples.last().unwrap().obs.max_overlap_ratio, 0.5);
    assert_eq!(
        shot.reason,
        cannonball::engine::StopReason::TimeLimit,
        "an overlap at the limit is not over it: {shot:?}"
    );
    p.stop.max_overlap_ratio = 0.4999;
    let (out, _, _) = simulate(&p, None, &mut Collect::default()).unwrap();
    let shot = out.shot.unwrap();
    assert_eq!(shot.reason, cannonball::engine::StopReason::Unstable);
    assert!(shot.detail.contains("overlap reached 0.500"), "{shot:?}");
    // at the first check, after one window
    assert_eq!(shot.steps, p.stop.window_steps as u64);
}
