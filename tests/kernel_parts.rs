//! The step's passes and the snapshot against their own definitions, where
//! the whole engine's tests (physics, numerics, runs) pass over them: the
//! ball–bead pass books a collision as the bead–bead pass does (the
//! contact's "held a force" test and the springs' switching correction),
//! a pair apart drops any spring it is carried with, a damaged snapshot is
//! refused. Written for the survivors of the kernels.rs and snapshot.rs
//! mutation samples (tests/MUTANTS.md).

mod common;

use cannonball::engine::run::EnergySummary;
use cannonball::engine::snapshot::BodiesState;
use cannonball::engine::{V3, World};
use cannonball::scenario::params::Tangential;

/// The energy book of one head-on collision of two bodies of 50 mm and
/// 85 g at ±0.5 m/s along `dir`, under the tangential law `tang`: the
/// first body a bead or a ball made like one (the bead's diameter, mass and
/// pair law). Returns the book and the bodies' final velocities.
fn head_on(ball: bool, dir: V3, tang: Tangential) -> (EnergySummary, Vec<V3>) {
    use cannonball::engine::run::Collect;
    use cannonball::engine::simulate;
    use cannonball::scenario::params::Material;
    let mut p = common::bare();
    p.contact.tangential = tang;
    let u = dir.normalize();
    let at = |s: f64| [s * u.x, s * u.y, s * u.z];
    let mut a = common::bead_spec(at(0.0), at(0.5), 0.05, 0.085);
    let b = common::bead_spec(at(0.0502), at(-0.5), 0.05, 0.085);
    if ball {
        a.material = Material::Ball;
        (p.ball.diameter, p.ball.mass) = (0.05, 0.085);
        (p.ball.kn, p.ball.kt) = (p.bead.kn, p.bead.kt);
        (p.ball.gamma, p.ball.mu) = (p.bead.gamma, p.bead.mu);
    }
    p.bodies = vec![a, b];
    p.stop.min_time = 0.01;
    p.stop.max_time = 0.01;
    let (o, _, w) = simulate(&p, None, &mut Collect::default()).unwrap();
    let v = w.beads.v.iter().chain(&w.large.v).copied().collect();
    (o.shot.unwrap().energy, v)
}

/// A ball made like a bead collides like a bead: the ball–bead pass (its
/// candidate slots, their "held a force" test, the springs' switching
/// correction where the contact begins and ends) books the collision as the
/// bead–bead pass does, to 1e-12, head on along x (a force with two zero
/// components) and along (1, 2, 2)/3, and both books close (residual under
/// 1e-3 of the energy in play; 4.0e-4 here, the dashpot's count against the
/// work's trapezoid). Killed kernels.rs's mutants of `nonzero` (`!=` → `==`,
/// and `|` → `&`, which calls a force along x zero) and of `switching`
/// (ξ_then = R − d → R / d), tests/MUTANTS.md.
#[test]
fn a_ball_made_like_a_bead_books_its_collision_like_a_bead() {
    let rel = |a: f64, b: f64| (a - b).abs() / a.abs().max(b.abs()).max(1e-300);
    for tang in [Tangential::Coulomb, Tangential::Paper] {
        for dir in [V3::x(), V3::new(1.0, 2.0, 2.0)] {
            let (bead, vb) = head_on(false, dir, tang);
            let (ball, vl) = head_on(true, dir, tang);
            let what = format!("{tang:?} along {:?}", dir.as_slice());
            println!("{what}: bead {bead:?}\n  ball {ball:?}");
            assert!(bead.dashpot_j > 0.5 * bead.available_j, "{what}: {bead:?}");
            for (name, x, y) in [
                ("dissipated", bead.dissipated_j, ball.dissipated_j),
                ("dashpot", bead.dashpot_j, ball.dashpot_j),
                ("friction", bead.friction_j, ball.friction_j),
                ("residual", bead.max_residual_j, ball.max_residual_j),
            ] {
                assert!(
                    rel(x, y) < 1e-12,
                    "{what}: {name} {x:e} (beads) vs {y:e} (ball)"
                );
            }
            for e in [&bead, &ball] {
                assert!(e.max_residual_ratio < 1e-3, "{what}: {e:?}");
            }
            // The same motion (the ball is listed after the beads): both
            // bodies rebound, at e ≈ 0.59.
            assert!(
                (vb[0] - vl[1]).norm() < 1e-12 && (vb[1] - vl[0]).norm() < 1e-12,
                "{what}: {vb:?} vs {vl:?}"
            );
            assert!(
                vb[0].dot(&dir) < -0.2 && vb[1].dot(&dir) > 0.2,
                "{what}: {vb:?}"
            );
        }
    }
}

/// A pair apart gives up its shear spring at the next step, whatever the
/// spring holds: carried into a restored world (as over a list build) with
/// the pair apart, a spring of (s, s, 0), (s, 0, 0), (0, 0, −s) or (s, 2s,
/// 3s) is zero after one step, and the pair, touching later, starts from
/// zero. (Killed kernels.rs's `mark_held_shear` mutant `|` → `^`, for which
/// a spring of two equal components and a zero one holds nothing.)
#[test]
fn a_pair_apart_drops_any_spring_it_was_carried_with() {
    use cannonball::engine::world::Model;
    let mut p = common::bare();
    p.contact.tangential = Tangential::Coulomb;
    let bodies = [
        common::bead(1, [0.0, 0.0, 0.0], [0.0; 3], 0.05, 0.085),
        // 1 mm apart: within the list's skin.
        common::bead(2, [0.051, 0.0, 0.0], [0.0; 3], 0.05, 0.085),
    ];
    let model = Model::from_params(&p);
    let base = World::new(model, &bodies).snapshot();
    assert_eq!(base.shear.len(), 1, "one listed pair, one spring");
    let s = 1e-4;
    for spring in [
        [s, s, 0.0],
        [s, 0.0, 0.0],
        [0.0, 0.0, -s],
        [s, 2.0 * s, 3.0 * s],
    ] {
        let mut state = base.clone();
        state.shear[0] = spring;
        let mut w = World::restore(model, &state).unwrap();
        w.step();
        let after = w.snapshot();
        assert_eq!(
            after.shear[0].map(f64::to_bits),
            [0u64; 3],
            "{spring:?}: {:?}",
            after.shear
        );
    }
}

/// A snapshot whose body arrays disagree in length (a damaged or
/// hand-edited checkpoint) is refused with an error naming it, not a panic
/// or a world built from part of it: the beads' or the ball's radius, mass
/// or position one short. (Killed snapshot.rs's `BodiesState::init`
/// mutant `||` → `&&`, under which a short radius list passed the check
/// and the restore indexed past it.)
#[test]
fn a_snapshot_with_body_arrays_of_different_lengths_is_refused() {
    use cannonball::engine::world::Model;
    let mut p = common::bare();
    p.contact.tangential = Tangential::Coulomb;
    let mut ball = common::bead(9, [0.0, 0.0, 0.2], [0.0; 3], 0.05, 0.5);
    ball.material = cannonball::scenario::params::Material::Ball;
    let bodies = [
        common::bead(1, [0.0, 0.0, 0.0], [0.0; 3], 0.05, 0.085),
        common::bead(2, [0.051, 0.0, 0.0], [0.0; 3], 0.05, 0.085),
        ball,
    ];
    let model = Model::from_params(&p);
    let base = World::new(model, &bodies).snapshot();
    assert!(World::restore(model, &base).is_ok());
    type Cut = fn(&mut BodiesState);
    let cuts: [(&str, Cut); 3] = [
        ("radius", |b| _ = b.radius.pop()),
        ("mass", |b| _ = b.mass.pop()),
        ("x", |b| _ = b.x.pop()),
    ];
    for (who, large) in [("beads", false), ("large", true)] {
        for (name, cut) in cuts {
            let mut s = base.clone();
            cut(if large { &mut s.large } else { &mut s.beads });
            let r = std::panic::catch_unwind(|| World::restore(model, &s).map(|_| ()));
            match r {
                Ok(Err(e)) => assert!(
                    e.to_string().contains("different lengths"),
                    "{who}.{name}: {e}"
                ),
                Ok(Ok(())) => panic!("{who}.{name} one short: restored"),
                Err(_) => panic!("{who}.{name} one short: the restore panicked"),
            }
        }
    }
}

/// A bead landing on the floor with a horizontal speed, Coulomb friction
/// and a soft tangential wall spring (k_t = 1e3 N/m: its energy at the
/// end, (μ m g)²/(2 k_t) at most, is a part in 10³ of the energy in play):
/// it slides, then rocks about rolling, and every joule it loses is the floor's, so the
/// book's share of the walls equals its whole dissipation to round-off,
/// the wall springs' energy counted with the walls'. (Killed world.rs's
/// `observe_energy` mutant that subtracted the wall springs' energy from
/// the walls' elastic sum, tests/MUTANTS.md.)
#[test]
fn a_bead_sliding_on_the_floor_books_all_its_loss_to_the_walls() {
    use cannonball::engine::run::Collect;
    use cannonball::engine::simulate;
    let mut p = common::bare();
    p.contact.tangential = Tangential::Coulomb;
    p.gravity.vector = [0.0, 0.0, -9.81];
    p.container.floor = true;
    p.wall.kt = 1e3;
    p.bodies = vec![common::bead_spec(
        [0.2, 0.2, 0.0255],
        [0.5, 0.0, 0.0],
        0.05,
        0.085,
    )];
    p.stop.min_time = 0.2;
    p.stop.max_time = 0.2;
    let mut c = Collect::default();
    let (o, _, w) = simulate(&p, None, &mut c).unwrap();
    let e = o.shot.unwrap().energy;
    println!("{e:?}, v {:?}, w {:?}", w.beads.v[0], w.beads.w[0]);
    // It still moves on, slower (on the soft spring its contact point
    // rocks about rolling).
    let v = w.beads.v[0];
    assert!(v.x > 0.2 && v.x < 0.45, "v {v:?}");
    assert!(e.walls_j > 1e-3 && e.dissipated_j > 1e-3, "{e:?}");
    assert!(
        (e.walls_j - e.dissipated_j).abs() < 1e-9 * e.available_j,
        "walls {:e} J, all {:e} J",
        e.walls_j,
        e.dissipated_j
    );
}

/// A body escapes above `box.escape_height`, not at it: at exactly that
/// height it is in, one float higher it is out, and below the floor or
/// past a side wall likewise. (Killed world.rs's `escaped` mutant `>` →
/// `>=`, tests/MUTANTS.md.)
#[test]
fn a_body_escapes_above_the_escape_height_not_at_it() {
    use cannonball::engine::world::Model;
    let mut p = common::bare();
    p.container.walls = true;
    p.container.floor = true;
    let (h, side) = (p.container.escape_height, p.container.side);
    let at = |z: f64, x: f64| {
        let w = World::new(
            Model::from_params(&p),
            &[common::bead(1, [x, 0.2, z], [0.0; 3], 0.01, 1e-3)],
        );
        w.escaped(h)
    };
    assert_eq!(at(h, 0.2), None);
    assert!(at(h.next_up(), 0.2).is_some_and(|s| s.contains("bead 1 left the box")));
    assert_eq!(at(0.0, 0.2), None);
    assert!(at(0.0f64.next_down(), 0.2).is_some());
    assert_eq!(at(0.1, side), None);
    assert!(at(0.1, side.next_up()).is_some());
}
