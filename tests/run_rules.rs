#![allow(clippy::field_reassign_with_default)]
//! The bookkeeping of `src/engine/run.rs` that the physics tests do not pin:
//! the energy book's residual, gain and the scale they are measured
//! against, body numbering, and the work (body-steps) of a probe run.

mod common;

use cannonball::engine::observe::Obs;
use cannonball::engine::run::{Collect, EnergyBook, simulate};
use cannonball::scenario::params::{BodySpec, Material};

fn obs(ke: f64, pe: f64, el: f64, diss: f64) -> Obs {
    Obs {
        t: 0.0,
        kinetic_energy: ke,
        potential_energy: pe,
        elastic_energy: el,
        dissipated_energy: diss,
        energy_residual: f64::NAN,
        max_overlap_ratio: 0.0,
        contacts: 0,
        ball: None,
    }
}

#[test]
fn the_energy_book_measures_the_residual_against_the_energy_that_moved() {
    // A body at rest: nothing moved yet, so nothing to measure against; the
    // residual of the first state is 0 and so is its ratio (not 0/0).
    let mut first = obs(0.0, 10.0, 0.0, 0.0);
    let mut book = EnergyBook::new(&first);
    let n = book.note(&mut first);
    assert_eq!(first.energy_residual, 0.0);
    assert_eq!((n.residual_ratio, n.gain_ratio), (0.0, 0.0));
    // It falls: KE 3, elastic 1, PE 10 → 6.5, nothing dissipated. The
    // total is 10.5 against 10 at the start: residual +0.5 J, all of it a
    // gain. Energy in play: the largest KE + elastic (4) plus the largest
    // change of PE (3.5) = 7.5 J.
    let mut o = obs(3.0, 6.5, 1.0, 0.0);
    let n = book.note(&mut o);
    assert_eq!(o.energy_residual, 0.5);
    assert!(
        (n.residual_ratio - 0.5 / 7.5).abs() < 1e-15,
        "{}",
        n.residual_ratio
    );
    assert!((n.gain_ratio - 0.5 / 7.5).abs() < 1e-15, "{}", n.gain_ratio);
    // It slows in a contact: KE 1, elastic 0.5, PE 7, 1.2 J dissipated.
    // Total 9.7: residual −0.3 J; the mechanical energy 8.5 is 1.5 J below
    // its start, a gain of −1.5 J. The scale keeps its largest parts (4, 3.5).
    let mut o = obs(1.0, 7.0, 0.5, 1.2);
    let n = book.note(&mut o);
    assert!(
        (o.energy_residual + 0.3).abs() < 1e-12,
        "{}",
        o.energy_residual
    );
    assert!(
        (n.residual_ratio - 0.3 / 7.5).abs() < 1e-12,
        "{}",
        n.residual_ratio
    );
    assert!((n.gain_ratio + 1.5 / 7.5).abs() < 1e-12, "{}", n.gain_ratio);
    // The book keeps the largest of each.
    assert_eq!(book.max_abs, 0.5);
    assert!((book.max_ratio - 0.5 / 7.5).abs() < 1e-15);
    assert!((book.max_gain_ratio - 0.5 / 7.5).abs() < 1e-15);
    // A rise of PE counts by its size too: PE 10 → 14 (a throw up), KE 0.
    let mut first = obs(0.0, 10.0, 0.0, 0.0);
    let mut book = EnergyBook::new(&first);
    book.note(&mut first);
    let mut o = obs(0.0, 14.0, 0.0, 0.0);
    let n = book.note(&mut o);
    assert_eq!(o.energy_residual, 4.0);
    assert_eq!(n.residual_ratio, 1.0, "4 J made of 4 J moved");
}

fn spec(pos: [f64; 3], vel: [f64; 3]) -> BodySpec {
    BodySpec {
        pos,
        vel,
        diameter: 0.02,
        mass: 0.1,
        material: Material::Bead,
    }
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
