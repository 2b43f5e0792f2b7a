#![allow(clippy::field_reassign_with_default)]
//! Whole runs: generation, phases, determinism, composition.

mod common;

use cannonball::engine::generate::{BedError, generate_bed};
use cannonball::engine::run::Collect;
use cannonball::engine::{Phase, StopReason, simulate};
use cannonball::scenario::Params;
use cannonball::store::series_frame;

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
    let t = std::time::Instant::now();
    let e = generate_bed(&p, 1).unwrap_err();
    assert!(matches!(e, BedError::TooTall { .. }), "{e}");
    assert!(e.to_string().contains("bed.max_height"), "{e}");
    assert!(t.elapsed().as_secs_f64() < 1.0);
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

fn series(p: &Params, threads: usize) -> Vec<cannonball::engine::Sample> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut c = Collect::default();
        simulate(p, None, &mut c).unwrap();
        c.samples
    })
}

#[test]
fn same_seed_same_series_at_one_and_two_threads() {
    let p = small(11);
    let a = series(&p, 1);
    let b = series(&p, 2);
    let c = series(&p, 2);
    assert!(a.len() > 100);
    assert!(a.iter().any(|s| s.phase == Phase::Shot));
    // bit-identical, field by field
    assert_eq!(a, b);
    assert_eq!(b, c);
    let d = series(&small(12), 2);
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
    for tangential in [
        cannonball::scenario::params::Tangential::Paper,
        cannonball::scenario::params::Tangential::Coulomb,
    ] {
        let mut p = parallel_scene(4);
        p.contact.tangential = tangential;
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
fn coulomb_runs_are_thread_count_independent_too() {
    let mut p = small(3);
    p.contact.tangential = cannonball::scenario::params::Tangential::Coulomb;
    assert_eq!(series(&p, 1), series(&p, 2));
}

#[test]
fn scene_without_ball_and_walls_has_no_ball_columns() {
    let mut p = common::bare();
    p.bodies = vec![
        cannonball::scenario::params::BodySpec {
            pos: [0.0, 0.0, 0.0],
            vel: [1.0, 0.0, 0.0],
            diameter: 0.02,
            mass: 0.1,
            material: cannonball::scenario::params::Material::Bead,
        },
        cannonball::scenario::params::BodySpec {
            pos: [0.05, 0.0, 0.0],
            vel: [-1.0, 0.0, 0.0],
            diameter: 0.02,
            mass: 0.1,
            material: cannonball::scenario::params::Material::Bead,
        },
    ];
    p.stop.min_time = 0.01;
    p.stop.max_time = 0.05;
    p.stop.ke_threshold = 0.0;
    p.stop.delta_threshold = 0.0;
    let mut c = Collect::default();
    let (out, _, w) = simulate(&p, None, &mut c).unwrap();
    assert!(out.settle.is_none());
    assert!(w.large.is_empty());
    let df = series_frame(&c.samples, !w.large.is_empty()).unwrap();
    let names: Vec<String> = df
        .get_column_names()
        .iter()
        .map(|s| s.to_string())
        .collect();
    assert!(!names.iter().any(|n| n.starts_with("ball")), "{names:?}");
    assert!(names.contains(&"kinetic_energy".to_string()));
    // the beads collided and bounced back
    assert!(w.beads.v[0].x < 0.0 && w.beads.v[1].x > 0.0);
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
    let mut p = small(2);
    p.integrator.dt = 4e-4;
    p.settle.enabled = false;
    let mut c = Collect::default();
    let (out, _, _) = simulate(&p, None, &mut c).unwrap();
    let last = out.shot.unwrap();
    assert!(
        matches!(last.reason, StopReason::Unstable | StopReason::Escaped),
        "{last:?}"
    );
    assert!(
        c.samples.iter().all(|s| s.obs.kinetic_energy.is_finite()),
        "no NaN is stored"
    );
}

#[test]
fn avx2_and_baseline_builds_give_identical_states() {
    use cannonball::engine::world::{Model, World, simd_available};
    if !simd_available() {
        eprintln!("no AVX2 on this CPU: nothing to compare");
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
        assert_eq!(a.beads.x, b.beads.x, "{tangential:?}");
        assert_eq!(a.beads.v, b.beads.v, "{tangential:?}");
        assert_eq!(a.beads.w, b.beads.w, "{tangential:?}");
    }
}
