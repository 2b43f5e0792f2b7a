#![allow(clippy::field_reassign_with_default)]
//! The `study-code` profile pinned defect by defect (SPEC §7),
//! each against its closed form where there is one, and beside the default
//! model, which must not show it.

mod common;

use cannonball::engine::run::EnergyBook;
use cannonball::engine::world::{Model, World};
use cannonball::engine::{BodyInit, V3};
use cannonball::scenario::Params;
use cannonball::scenario::params::{Limit, Profile};
use common::{ball, bead, series};

/// A bare scene (no gravity, no box, no ball, no settle) under `profile`,
/// with that profile's defaults (dt = 5e-5 s for the study's code).
fn bare(profile: Profile) -> Params {
    let mut p = Params::defaults_for(profile);
    p.gravity.vector = [0.0; 3];
    p.container.walls = false;
    p.container.floor = false;
    p.ball.enabled = false;
    p.settle.enabled = false;
    p.bed.count = 0;
    p
}

fn world(p: &Params, bodies: &[BodyInit]) -> World {
    World::new(Model::from_params(p), bodies)
}

/// The smallest bead of the paper: d = 0.015 m, m = 0.085 kg.
const D: f64 = 0.015;
const M: f64 = 0.085;

/// Drop the smallest bead on the floor at 1 m/s from `gap` above it; the
/// rebound speed over the impact speed, when the contact ends.
fn floor_restitution(p: &Params, gap: f64) -> f64 {
    let mut w = world(
        p,
        &[bead(1, [0.0, 0.0, 0.5 * D + gap], [0.0, 0.0, -1.0], D, M)],
    );
    let mut v_in = None;
    for _ in 0..2_000_000 {
        let before = w.beads.v[0].z;
        w.step();
        let xi = 0.5 * D - w.beads.x[0].z;
        if xi > 0.0 && v_in.is_none() {
            v_in = Some(-before);
        }
        if let (Some(v), true) = (v_in, xi <= 0.0) {
            return w.beads.v[0].z / v;
        }
    }
    panic!("the bead never left the floor");
}

fn floor_only(profile: Profile) -> Params {
    let mut p = bare(profile);
    p.container.floor = true;
    p
}

#[test]
fn study_walls_give_restitution_above_one_at_the_floor() {
    // SPEC §6 for the flipped dashpot: β = γ/2m, ω = √(k/m − β²),
    // e = exp(+β π/ω) = 2.193 for the smallest bead at the wall γ = 200.
    let p = Params::defaults_for(Profile::StudyCode);
    let (k, g) = (p.wall.kn, p.wall.gamma);
    let beta = g / (2.0 * M);
    let omega = (k / M - beta * beta).sqrt();
    let closed = (beta * std::f64::consts::PI / omega).exp();
    assert!((closed - 2.193).abs() < 1e-3, "{closed}");
    // The law itself, integrated finely (the study's scheme is first order).
    let mut fine = floor_only(Profile::StudyCode);
    fine.integrator.dt = 1e-8;
    let e = floor_restitution(&fine, 1e-6);
    assert!(
        (e - closed).abs() < 0.01 * closed,
        "dt = 1e-8: e = {e}, closed form {closed}"
    );
    // As the study ran it (dt = 5e-5, its integrator), over impacts that
    // start at 20 phases of a step: e ≈ 2.4 on average, each
    // between 2.2 and 2.6 (the contact lasts 13 steps, so where in a step
    // it starts matters).
    let study = floor_only(Profile::StudyCode);
    let dt = study.integrator.dt;
    let es: Vec<f64> = (0..20)
        .map(|k| floor_restitution(&study, 0.002 + dt * (k as f64 + 0.5) / 20.0))
        .collect();
    let mean = es.iter().sum::<f64>() / es.len() as f64;
    assert!((mean - 2.4).abs() < 0.05, "mean e = {mean}: {es:?}");
    assert!(es.iter().all(|e| (2.2..2.6).contains(e)), "{es:?}");
    // The default model at the same wall: e = exp(−β π/ω) = 1/2.193.
    let mut def = floor_only(Profile::Default);
    def.integrator.dt = 1e-6;
    let e_def = floor_restitution(&def, 1e-6);
    assert!((e_def * closed - 1.0).abs() < 0.01, "{e_def}");
}

#[test]
fn a_bead_resting_on_the_study_floor_starts_to_bounce() {
    let g = 9.81;
    let p0 = Params::defaults_for(Profile::StudyCode);
    let (k, gam) = (p0.wall.kn, p0.wall.gamma);
    let xi_eq = M * g / k;
    // Closed form: about its equilibrium ξ = m g / k the bead is an
    // oscillator with its damping's sign flipped, so each half period
    // multiplies the deviation by −exp(β π/ω) = −2.193.
    let mut p = floor_only(Profile::StudyCode);
    p.gravity.vector = [0.0, 0.0, -g];
    p.integrator.dt = 1e-7;
    let z_eq = 0.5 * D - xi_eq;
    let mut w = world(&p, &[bead(1, [0.0, 0.0, z_eq - 1e-9], [0.0; 3], D, M)]);
    let beta = gam / (2.0 * M);
    let omega = (k / M - beta * beta).sqrt();
    let growth = (beta * std::f64::consts::PI / omega).exp();
    let mut extremes = Vec::new();
    let (mut prev, mut last) = (0.0f64, -1e-9f64);
    for _ in 0..200_000 {
        w.step();
        let u = w.beads.x[0].z - z_eq;
        // A turning point of u while in contact.
        if (u - last) * (last - prev) < 0.0 && w.beads.x[0].z < 0.5 * D {
            extremes.push(last);
        }
        prev = last;
        last = u;
        if w.beads.x[0].z > 0.5 * D {
            break;
        }
    }
    assert!(extremes.len() >= 3, "{extremes:?}");
    for pair in extremes.windows(2) {
        let r = -pair[1] / pair[0];
        assert!(
            (r - growth).abs() < 0.02 * growth,
            "ratio {r} vs {growth}: {extremes:?}"
        );
    }
    assert!(w.beads.x[0].z > 0.5 * D, "the bead left the floor");

    // As the study runs (dt = 5e-5): a bead put down touching the floor, as
    // a generated bed's bottom layer is, leaves it and keeps bouncing.
    let mut p = floor_only(Profile::StudyCode);
    p.gravity.vector = [0.0, 0.0, -g];
    let mut w = world(&p, &[bead(1, [0.0, 0.0, 0.5 * D], [0.0; 3], D, M)]);
    let mut top = 0.0f64;
    let mut airborne = 0;
    for _ in 0..4000 {
        w.step();
        top = top.max(w.beads.x[0].z - 0.5 * D);
        airborne += (w.beads.x[0].z > 0.5 * D) as usize;
    }
    assert!(
        top > 1e-4 && airborne > 100,
        "top {top} m, {airborne} steps in the air"
    );
    // The default model: it settles at ξ = m g / k and stays there.
    let mut p = floor_only(Profile::Default);
    p.gravity.vector = [0.0, 0.0, -g];
    let mut w = world(&p, &[bead(1, [0.0, 0.0, 0.5 * D], [0.0; 3], D, M)]);
    for _ in 0..20_000 {
        w.step();
        assert!(w.beads.x[0].z <= 0.5 * D, "the default bead never leaves");
    }
    let xi = 0.5 * D - w.beads.x[0].z;
    assert!((xi - xi_eq).abs() < 1e-3 * xi_eq, "{xi} vs {xi_eq}");
}

/// The forces on a ball and a bead pressed together by ξ, the ball at
/// rest, the bead moving at `vx` along the line of centres (away from the
/// ball when positive).
fn ball_bead_forces(p: &Params, xi: f64, vx: f64) -> (V3, V3) {
    let (db, mb) = (p.ball.diameter, p.ball.mass);
    let x = 0.5 * (db + D) - xi;
    let w = world(
        p,
        &[
            bead(1, [x, 0.0, 0.0], [vx, 0.0, 0.0], D, M),
            ball(2, [0.0, 0.0, 0.0], [0.0; 3], db, mb),
        ],
    );
    (w.beads.a[0] * M, w.large.a[0] * mb)
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * b.abs().max(1.0)
}

#[test]
fn study_ball_bead_forces_break_the_third_law_by_two() {
    let xi = 1e-4;
    // The study's code: the bead feels its own k_n ξ, the ball its own,
    // which is `ball.kt` (the swap): 2e6 ξ against 4e6 ξ.
    let p = bare(Profile::StudyCode);
    let (f_bead, f_ball) = ball_bead_forces(&p, xi, 0.0);
    assert_eq!((f_bead.y, f_bead.z), (0.0, 0.0));
    assert!(close(f_bead.x, p.bead.kn * xi), "{f_bead}");
    assert!(close(f_ball.x, -p.ball.kt * xi), "{f_ball}");
    assert!(
        (f_ball.x / f_bead.x + 2.0).abs() < 1e-12,
        "{}",
        f_ball.x / f_bead.x
    );
    // The swap is a behaviour, not a default: other values swap too.
    let mut q = bare(Profile::StudyCode);
    q.ball.kn = 3e6;
    q.ball.kt = 5e6;
    let (_, f_ball) = ball_bead_forces(&q, xi, 0.0);
    assert!(close(f_ball.x, -5e6 * xi), "{f_ball}");
    // Each body its own dashpot too: separating at 1 m/s, the bead's force
    // is k_bead ξ − γ_bead, the ball's −(k_ball ξ − γ_ball).
    let (f_bead, f_ball) = ball_bead_forces(&p, xi, 1.0);
    assert!(close(f_bead.x, p.bead.kn * xi - p.bead.gamma), "{f_bead}");
    assert!(
        close(f_ball.x, -(p.ball.kt * xi - p.ball.gamma)),
        "{f_ball}"
    );
    // The default model: equal and opposite, the pair's (the ball's) k_n, γ.
    let d = bare(Profile::Default);
    for vx in [0.0, 1.0] {
        let (f_bead, f_ball) = ball_bead_forces(&d, xi, vx);
        assert!(close(f_bead.x, -f_ball.x), "{f_bead} {f_ball}");
        assert!(
            close(f_bead.x, d.ball.kn * xi - d.ball.gamma * vx),
            "{f_bead}"
        );
    }
}

#[test]
fn study_position_update_under_constant_acceleration() {
    // Gravity only. A moving ball starts with a_prev = g (the study's
    // backward estimate), so each step lacks 1/6 g dt² of Beeman's:
    // z(t) = z0 + v0 t + g t²/2 − g t dt / 6. A bead at rest starts with
    // a_prev = 0: z_n = z0 + g dt² (n²/2 + 1/6).
    let g = -9.81;
    for profile in [Profile::StudyCode, Profile::Default] {
        let mut p = bare(profile);
        p.gravity.vector = [0.0, 0.0, g];
        p.integrator.dt = 5e-5;
        let dt = p.integrator.dt;
        let (z0, v0) = (1.0, -20.0);
        let mut w = world(
            &p,
            &[
                bead(1, [0.0, 0.0, z0], [0.0; 3], D, M),
                ball(2, [1.0, 0.0, z0], [0.0, 0.0, v0], 0.175, 17.5),
            ],
        );
        let n = 400;
        for _ in 0..n {
            w.step();
        }
        let t = n as f64 * dt;
        let nf = n as f64;
        let (ball_z, bead_z) = (w.large.x[0].z, w.beads.x[0].z);
        let exact_ball = z0 + v0 * t + 0.5 * g * t * t;
        let exact_bead = z0 + 0.5 * g * t * t;
        if profile == Profile::StudyCode {
            let want = exact_ball - g * t * dt / 6.0;
            assert!((ball_z - want).abs() < 1e-12, "{ball_z} vs {want}");
            assert!((ball_z - exact_ball).abs() > 1e-8);
            let want = z0 + g * dt * dt * (nf * nf / 2.0 + 1.0 / 6.0);
            assert!((bead_z - want).abs() < 1e-12, "{bead_z} vs {want}");
            // Velocities: v0 + g t for the ball, (n + 1/6) g dt for the bead.
            assert!((w.large.v[0].z - (v0 + g * t)).abs() < 1e-11);
            assert!((w.beads.v[0].z - (nf + 1.0 / 6.0) * g * dt).abs() < 1e-11);
        } else {
            // SPEC §3's −1/6 with a_prev = a(0): exact for both.
            assert!(
                (ball_z - exact_ball).abs() < 1e-12,
                "{ball_z} vs {exact_ball}"
            );
            assert!(
                (bead_z - exact_bead).abs() < 1e-12,
                "{bead_z} vs {exact_bead}"
            );
        }
    }
}

#[test]
fn stale_neighbours_drain_a_moving_pairs_momentum() {
    // Two equal beads pressed together by ξ0 along x, both moving at
    // 1 m/s along x, no dashpot. Each side's force is evaluated from its
    // own predicted state against the other's old one, so the forces
    // differ by k (δ_i + δ_j) (δ: each bead's displacement in the step),
    // and the corrector's 1/3 a(t+dt) dt turns that into a momentum change
    // of −k (δ_i + δ_j) dt / 3 per step (once a_prev is the consistent
    // force, after the first step). The default model keeps it.
    for profile in [Profile::StudyCode, Profile::Default] {
        let mut p = bare(profile);
        p.bead.gamma = 0.0;
        let (k, dt) = (p.bead.kn, p.integrator.dt);
        let xi0 = 1e-4;
        let mut w = world(
            &p,
            &[
                bead(1, [0.0, 0.0, 0.0], [1.0, 0.0, 0.0], D, M),
                bead(2, [D - xi0, 0.0, 0.0], [1.0, 0.0, 0.0], D, M),
            ],
        );
        w.step();
        let mom = |w: &World| M * (w.beads.v[0].x + w.beads.v[1].x);
        let (p1, x1) = (mom(&w), [w.beads.x[0].x, w.beads.x[1].x]);
        w.step();
        let dp = mom(&w) - p1;
        let delta = (w.beads.x[0].x - x1[0]) + (w.beads.x[1].x - x1[1]);
        if profile == Profile::StudyCode {
            let want = -k * delta * dt / 3.0;
            assert!(want.abs() > 1e-3, "{want}");
            assert!((dp - want).abs() < 1e-9 * want.abs(), "{dp} vs {want}");
        } else {
            assert!(dp.abs() < 1e-15, "{dp}");
        }
    }
}

#[test]
fn study_energy_bookkeeping_counts_what_the_walls_feed_in() {
    // One bounce, no gravity: the kinetic energy rises by ½ m v0² (e² − 1)
    // and the dissipated energy falls by as much (the wall's dashpot power
    // −γ v_n² counted), so the residual stays at the quadrature's error.
    let mut p = floor_only(Profile::StudyCode);
    p.integrator.dt = 1e-7;
    let mut w = world(
        &p,
        &[bead(1, [0.0, 0.0, 0.5 * D + 1e-6], [0.0, 0.0, -1.0], D, M)],
    );
    let (mut book, start) = EnergyBook::open(&w, None);
    for _ in 0..20_000 {
        w.step();
    }
    let (end, _) = book.read(&w, None);
    assert_eq!(end.contacts, 0, "the bounce is over");
    let gain = end.kinetic_energy - start.kinetic_energy;
    let e = w.beads.v[0].z;
    assert!((gain - 0.5 * M * (e * e - 1.0)).abs() < 1e-12);
    assert!(gain > 0.1, "{gain}");
    assert!(
        (end.dissipated_energy + gain).abs() < 1e-3 * gain,
        "dissipated {} vs −{gain}",
        end.dissipated_energy
    );
}

#[test]
fn study_escape_is_three_box_sides_in_x_or_y() {
    // The study's bounds check: |x| or |y| above 3 W; no height check.
    let w_side = 0.4;
    let at = |profile, x: f64, y: f64, z: f64| {
        let mut p = bare(profile);
        p.container.walls = true;
        p.container.side = w_side;
        world(&p, &[bead(1, [x, y, z], [0.0; 3], D, M)]).escaped(2.0)
    };
    let s = Profile::StudyCode;
    assert!(at(s, 2.9 * w_side, 0.2, 0.1).is_none());
    assert!(at(s, 0.2, -2.9 * w_side, 0.1).is_none());
    assert!(at(s, 0.2, 0.2, 5.0).is_none());
    assert!(at(s, 3.1 * w_side, 0.2, 0.1).is_some());
    assert!(at(s, -3.1 * w_side, 0.2, 0.1).is_some());
    assert!(at(s, 0.2, 3.1 * w_side, 0.1).is_some());
    assert!(at(Profile::Default, 2.0 * w_side, 0.2, 0.1).is_some());
    assert!(at(Profile::Default, 0.2, 0.2, 5.0).is_some());
}

#[test]
fn study_runs_are_bit_identical_at_one_two_and_three_threads() {
    // 1500 beads: above the serial threshold, so both regions of the
    // study's step run in parallel, and lists are rebuilt between them.
    let mut p = Params::defaults_for(Profile::StudyCode);
    p.seed = 4;
    p.bed.count = 1500;
    p.container.side = 0.2;
    p.bed.d_lo = 0.008;
    p.bed.d_hi = 0.012;
    p.ball.diameter = 0.05;
    p.ball.mass = 0.5;
    p.settle.min_time = 0.2;
    p.settle.max_time = 0.25;
    p.stop.min_time = 0.03;
    p.stop.max_time = 0.03;
    let a = series(&p, 1);
    assert!(
        a.iter()
            .any(|s| s.obs.ball.is_some_and(|b| b.speed > 0.0) && s.obs.contacts > 1000)
    );
    assert_eq!(a, series(&p, 2));
    assert_eq!(a, series(&p, 3));
}

#[test]
fn the_profile_is_chosen_in_a_scenario_or_with_set_and_layers_its_defaults() {
    use cannonball::scenario::load_str;
    use std::path::Path;
    let path = Path::new("study.toml");
    // In the file: the study's defaults under it, the file's keys over them.
    let sc = load_str("profile = \"study-code\"\n[bead]\ngamma = 150\n", path, &[]).unwrap();
    let p = &sc.params;
    assert_eq!(p.profile, Profile::StudyCode);
    assert_eq!(p.integrator.dt, 5e-5);
    assert_eq!(p.settle.max_time, 0.7);
    assert_eq!(p.stop.window_steps, 1000);
    assert_eq!(
        p.stop.max_energy_gain,
        Params::default().stop.max_energy_gain
    );
    assert_eq!(p.stop.max_energy_residual, Limit::Off);
    assert_eq!(p.bead.gamma, 150.0);
    assert_eq!(
        sc.provenance.get("integrator.dt").map(String::as_str),
        Some("profile study-code")
    );
    assert_eq!(
        sc.provenance.get("bead.gamma").map(String::as_str),
        Some("file")
    );
    // A key the file sets wins over the profile's default.
    let sc = load_str(
        "profile = \"study-code\"\n[integrator]\ndt = 2e-5\n",
        path,
        &[],
    )
    .unwrap();
    assert_eq!(sc.params.integrator.dt, 2e-5);
    // With --set, the same; and --set of a key wins too.
    let sc = load_str("", path, &["profile=study-code".into()]).unwrap();
    assert_eq!(sc.params.integrator.dt, 5e-5);
    let sc = load_str(
        "",
        path,
        &["profile=study-code".into(), "stop.window_steps=200".into()],
    )
    .unwrap();
    assert_eq!(sc.params.stop.window_steps, 200);
    // The default profile is not written, so default run ids are unchanged.
    let d = load_str("", path, &[]).unwrap().params;
    assert_eq!(d, Params::default());
    assert!(!toml::to_string(&d).unwrap().contains("profile"));
    assert!(
        toml::to_string(&p.clone())
            .unwrap()
            .contains("profile = \"study-code\"")
    );
    // What the study's code never had is refused, naming the file and line.
    let e = load_str(
        "profile = \"study-code\"\n[contact]\ntangential = \"coulomb\"\n",
        path,
        &[],
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("study.toml:3") && e.contains("contact.tangential"),
        "{e}"
    );
    let e = load_str(
        "[integrator]\nscheme = \"verlet\"\n",
        path,
        &["profile=study-code".into()],
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("integrator.scheme") && e.contains("study-code"),
        "{e}"
    );
    let e = load_str("profile = \"study\"\n", path, &[])
        .unwrap_err()
        .to_string();
    assert!(e.contains("study.toml:1"), "{e}");
}

#[test]
fn the_preflight_checks_the_studys_scheme() {
    use cannonball::engine::preflight::{Verdict, preflight};
    // The study's sweeps at its dt = 5e-5 run (the bead–bead pairs are
    // within the study scheme's limit even at γ = 300), and the walls are
    // named as feeding energy in.
    for gamma in [100.0, 300.0] {
        let mut p = Params::defaults_for(Profile::StudyCode);
        p.bead.gamma = gamma;
        let f = preflight(&p, None, (1e7, "test"));
        assert_ne!(f.verdict, Verdict::Unstable, "{f}");
        assert!(
            f.findings
                .iter()
                .any(|x| x.text.contains("feeds energy in") && x.text.contains("2.193")),
            "{f}"
        );
        // The corrected model's Beeman at the same dt is past its limit
        // in a dense bed at γ = 300 (SPEC §6).
        let mut d = Params::default();
        d.bead.gamma = gamma;
        d.integrator.dt = 5e-5;
        let v = preflight(&d, None, (1e7, "test")).verdict;
        assert_eq!(v == Verdict::Unstable, gamma == 300.0, "{gamma}");
    }
    // Without damping the study's scheme amplifies every oscillation
    // (spectral radius 1 + O(h²)): no step is stable.
    let mut p = Params::defaults_for(Profile::StudyCode);
    p.bead.gamma = 0.0;
    let f = preflight(&p, None, (1e7, "test"));
    assert_eq!(f.verdict, Verdict::Unstable, "{f}");
}

#[test]
fn the_studys_sweeps_are_their_default_twins_under_the_profile() {
    use cannonball::plan::expand;
    use cannonball::scenario::load;
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    for name in ["gamma", "diameters", "angle", "particles"] {
        let study =
            expand(&load(&root.join("study").join(format!("{name}.toml")), &[]).unwrap()).unwrap();
        let twin = expand(&load(&root.join(format!("{name}.toml")), &[]).unwrap()).unwrap();
        assert_eq!(study.name, format!("study-{name}"));
        assert_eq!(study.base.profile, Profile::StudyCode, "{name}");
        assert_eq!(twin.base.profile, Profile::Default, "{name}");
        // The same swept values, repetitions and seeds: points line up.
        assert_eq!(study.axes, twin.axes, "{name}");
        assert_eq!(study.repetitions, 5);
        assert_eq!(study.repetitions, twin.repetitions);
        let seeds = |p: &cannonball::plan::Plan| p.runs.iter().map(|r| r.seed).collect::<Vec<_>>();
        assert_eq!(seeds(&study), seeds(&twin), "{name}");
        // Under the study's defaults.
        assert_eq!(study.base.integrator.dt, 5e-5);
        assert_eq!(study.base.stop.window_steps, 1000);
    }
}
