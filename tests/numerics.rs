#![allow(clippy::field_reassign_with_default)]
//! Numerics (issue 8): each scheme's order on the binary collision, the
//! preflight's stability limit against a column of beads that really goes
//! unstable, extreme cases that end as run, refused or flagged, and the
//! energy residual against conservation and dissipation.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use cannonball::engine::preflight;
use cannonball::engine::run::Collect;
use cannonball::engine::{StopReason, simulate};
use cannonball::scenario::Params;
use cannonball::scenario::params::{BodySpec, Material, Scheme, Tangential};
use common::*;

fn tmp(tag: &str) -> PathBuf {
    common::tmp_dir("numerics", tag)
}

/// The collision probe of `scenarios/convergence.toml` at one dt and seed:
/// relative errors of (restitution, contact time, largest overlap).
fn probe(scheme: Scheme, dt: f64, seed: u64) -> (f64, f64, f64) {
    let mut p = Params::default();
    p.probe.collision = true;
    p.integrator.scheme = scheme;
    p.integrator.dt = dt;
    p.seed = seed;
    p.stop.max_time = 0.01;
    let (o, _, _) = simulate(&p, None, &mut Collect::default()).unwrap();
    let m = o.collision.expect("a probe measures the collision");
    let (a, b, c) = m.errors();
    (a.unwrap(), b.unwrap(), c.unwrap())
}

/// Least-squares slope of log10 y on log10 x.
fn slope(pts: &[(f64, f64)]) -> f64 {
    let n = pts.len() as f64;
    let (mx, my) = pts.iter().fold((0.0, 0.0), |(a, b), (x, y)| {
        (a + x.log10() / n, b + y.log10() / n)
    });
    let (mut sxx, mut sxy) = (0.0, 0.0);
    for (x, y) in pts {
        sxx += (x.log10() - mx).powi(2);
        sxy += (x.log10() - mx) * (y.log10() - my);
    }
    sxy / sxx
}

/// The orders the README documents for the binary collision of the paper's
/// contact law (γ = 100 kg/s): (restitution, contact time, largest overlap).
/// Contacts that switch on within a step make most errors first order.
fn documented(s: Scheme) -> (f64, f64, f64) {
    match s {
        Scheme::Beeman => (1.0, 2.0, 1.0),
        Scheme::Verlet | Scheme::Euler => (1.3, 1.0, 1.0),
        Scheme::Gear => (1.0, 2.0, 1.0),
    }
}

#[test]
fn each_scheme_converges_at_its_documented_order_on_the_binary_collision() {
    // dt from 1/5 of the collision down by 1.5 decades (about 10 to 300
    // steps per contact), each point averaged over 6 contact phases.
    let tc = 4.65e-4;
    for s in Scheme::ALL {
        let mut e = [Vec::new(), Vec::new(), Vec::new()];
        for k in 0..6 {
            let dt = tc / 10.0 * 10f64.powf(-1.5 * k as f64 / 5.0);
            let mut sum = (0.0, 0.0, 0.0);
            for seed in 1..=6 {
                let (a, b, c) = probe(s, dt, seed);
                sum = (sum.0 + a / 6.0, sum.1 + b / 6.0, sum.2 + c / 6.0);
            }
            e[0].push((dt, sum.0));
            e[1].push((dt, sum.1));
            e[2].push((dt, sum.2));
        }
        let want = documented(s);
        let got = (slope(&e[0]), slope(&e[1]), slope(&e[2]));
        println!("{s:?}: orders {got:.2?} (documented {want:?})");
        for (name, g, w) in [
            ("restitution", got.0, want.0),
            ("contact time", got.1, want.1),
            ("largest overlap", got.2, want.2),
        ] {
            assert!(
                (g - w).abs() <= 0.3,
                "{s:?} {name}: fitted order {g:.2}, documented {w}"
            );
        }
    }
}

/// A column of 10 beads resting on the floor, exactly touching at the start
/// (persistent contacts: a chain), run for `steps` at `fraction` of the
/// predicted limit. Returns the shot's outcome.
fn column(scheme: Scheme, fraction: f64, steps: u64) -> (StopReason, String, f64) {
    column_with(scheme, fraction, steps, None, None)
}

fn column_with(
    scheme: Scheme,
    fraction: f64,
    steps: u64,
    gain: Option<f64>,
    residual: Option<f64>,
) -> (StopReason, String, f64) {
    let mut p = Params::default();
    p.stop.max_energy_gain = gain;
    if let Some(r) = residual {
        p.stop.max_energy_residual = r;
    }
    let (d, m) = (0.02, 0.05);
    p.container.walls = false;
    p.ball.enabled = false;
    p.settle.enabled = false;
    p.contact.tangential = Tangential::None;
    p.wall.gamma = p.bead.gamma;
    p.integrator.scheme = scheme;
    p.integrator.dt_limit_fraction = Some(fraction);
    p.output.sample_every = 1e-4;
    p.bodies = (0..10)
        .map(|k| BodySpec {
            pos: [0.2, 0.2, 0.5 * d + k as f64 * d],
            vel: [0.0; 3],
            diameter: d,
            mass: m,
            material: Material::Bead,
        })
        .collect();
    preflight::resolve_dt(&mut p).unwrap();
    let dt = p.integrator.dt;
    p.stop.max_time = steps as f64 * dt;
    p.stop.min_time = p.stop.max_time;
    p.stop.ke_threshold = 0.0;
    p.stop.delta_threshold = 0.0;
    let mut c = Collect::default();
    let (o, _, _) = simulate(&p, None, &mut c).unwrap();
    assert!(
        c.samples
            .iter()
            .all(|s| s.obs.kinetic_energy.is_finite() && s.obs.energy_residual.is_finite()),
        "a stored NaN"
    );
    let shot = o.shot.unwrap();
    (shot.reason, shot.detail, dt)
}

#[test]
fn the_predicted_limit_holds_for_a_resting_column() {
    for s in Scheme::ALL {
        let (r, why, dt) = column(s, 0.9, 100_000);
        assert_eq!(
            r,
            StopReason::TimeLimit,
            "{s:?} at 0.9 of the limit (dt = {dt:e}) must stay bounded: {why}"
        );
        let (r, why, dt) = column(s, 1.1, 100_000);
        assert_eq!(
            r,
            StopReason::Unstable,
            "{s:?} at 1.1 of the limit (dt = {dt:e}) must blow up and be flagged: {why}"
        );
    }
}

#[test]
fn the_energy_guards_stop_a_blow_up_when_set() {
    // The column at twice its limit, with the gain guard set: it stops on
    // energy made from nothing, long before the overlap guard would.
    let mut p = Params::default();
    p.stop.max_energy_gain = Some(0.5);
    let (r, why, _) = column_with(Scheme::Verlet, 2.0, 100_000, Some(0.5), None);
    assert_eq!(r, StopReason::Unstable, "{why}");
    assert!(
        why.contains("mechanical energy rose") && why.contains("max_energy_gain"),
        "{why}"
    );
    // The residual guard on a frictionless, undamped blow-up.
    let (r, why, _) = column_with(Scheme::Beeman, 2.0, 100_000, None, Some(0.5));
    assert_eq!(r, StopReason::Unstable, "{why}");
    assert!(
        why.contains("energy residual") && why.contains("max_energy_residual"),
        "{why}"
    );
    drop(p);
}

/// The measured limit of the column, as a fraction of the predicted one
/// (bisection on 1e5-step runs). `cargo test --release --test numerics
/// measured_column_limits -- --ignored --nocapture` prints the README's
/// figures.
#[test]
#[ignore]
fn measured_column_limits() {
    for s in Scheme::ALL {
        let bad = |f: f64| {
            matches!(
                column(s, f, 100_000).0,
                StopReason::Unstable | StopReason::Escaped
            )
        };
        let (mut lo, mut hi) = (0.5, 3.0);
        assert!(bad(hi), "{s:?} still stable at {hi}");
        while hi - lo > 0.002 {
            let mid = 0.5 * (lo + hi);
            if bad(mid) {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        println!(
            "{s:?}: the column goes unstable between {lo:.3} and {hi:.3} of the predicted limit"
        );
    }
}

/// [`cb`] with a wall-clock guard: when the physics breaks, an extreme case
/// can run for many minutes; fail naming it instead of hanging the suite.
/// (A guard against a hang, far above the seconds these runs take, not a
/// speed check.)
fn cb_within(args: &[&str], dir: &Path, limit: std::time::Duration) -> std::process::Output {
    let (o, e) = (dir.join(".stdout"), dir.join(".stderr"));
    let mut child = Command::new(env!("CARGO_BIN_EXE_cannonball"))
        .args(args)
        .current_dir(dir)
        .stdout(std::fs::File::create(&o).unwrap())
        .stderr(std::fs::File::create(&e).unwrap())
        .spawn()
        .expect("runs the binary");
    let start = std::time::Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            panic!(
                "`cannonball {}` still running after {limit:?}",
                args.join(" ")
            );
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    };
    std::process::Output {
        status,
        stdout: std::fs::read(&o).unwrap(),
        stderr: std::fs::read(&e).unwrap(),
    }
}

/// A small scene with a ball: 300 beads in a 0.2 m box, short phases.
const SMALL: &str = r#"
name = "x"
seed = 4
[box]
side = 0.2
[bed]
count = 300
[ball]
diameter = 0.08
mass = 2.0
[settle]
min_time = 0.05
max_time = 0.1
[stop]
min_time = 0.02
max_time = 0.03
"#;

#[test]
fn extreme_cases_end_as_run_refused_or_flagged() {
    let d = tmp("extreme");
    std::fs::write(d.join("s.toml"), SMALL).unwrap();
    let cases: [(&str, &[&str]); 3] = [
        ("overdamped", &["--set", "bead.gamma=1000"]),
        ("fast", &["--set", "ball.speed=500"]),
        (
            "stiff",
            &[
                "--set",
                "bead.kn=2e9",
                "--set",
                "wall.kn=2e9",
                "--set",
                "ball.kn=2e9",
            ],
        ),
    ];
    for (name, sets) in cases {
        let out = |extra: &[&str]| {
            let mut a = vec!["run", "s.toml", "--out", name];
            a.extend_from_slice(sets);
            a.extend_from_slice(extra);
            cb_within(&a, &d, std::time::Duration::from_secs(600))
        };
        let first = out(&[]);
        let code = first.status.code();
        assert!(
            matches!(code, Some(0) | Some(1) | Some(2)),
            "{name}: exit {code:?} (a panic is 101): {first:?}"
        );
        if code == Some(2) {
            // Refused: nothing written, and the reason names the pair.
            let err = String::from_utf8_lossy(&first.stderr);
            assert!(
                err.contains("refused") && err.contains("allow-unstable"),
                "{name}: {err}"
            );
            assert!(
                !d.join(name).exists(),
                "{name}: a refused run wrote its folder"
            );
            let forced = out(&["--allow-unstable"]);
            assert!(
                matches!(forced.status.code(), Some(0) | Some(1)),
                "{name}: {forced:?}"
            );
        }
        // What ran is stored without a NaN, with a status that says how it ended.
        let meta: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(d.join(name).join("meta.json")).unwrap())
                .unwrap();
        let status = meta["status"].as_str().unwrap().to_string();
        assert!(
            ["done", "unstable", "escaped", "time_limit"].contains(&status.as_str()),
            "{name}: {status}"
        );
        let df = cannonball::store::read_parquet(&d.join(name).join("series.parquet")).unwrap();
        for c in df.columns() {
            if let Ok(f) = c.f64() {
                assert!(
                    f.iter().flatten().all(f64::is_finite),
                    "{name}: {} stores a non-finite value",
                    c.name()
                );
            }
        }
        println!("{name}: exit {code:?}, then {status}: {}", meta["detail"]);
    }
}

/// 27 beads bouncing in a box (the test of tests/physics.rs), γ as given,
/// no friction: the samples of a run.
fn box_run(scheme: Scheme, gamma: f64, dt: f64) -> Vec<cannonball::engine::Sample> {
    let mut p = Params::default();
    p.container.side = 0.1;
    p.gravity.vector = [0.0, 0.0, -9.81];
    p.ball.enabled = false;
    p.settle.enabled = false;
    p.contact.tangential = Tangential::None;
    p.bead.gamma = gamma;
    p.wall.gamma = gamma;
    p.integrator.dt = dt;
    p.integrator.scheme = scheme;
    p.output.sample_every = 1e-3;
    p.stop.min_time = 0.2;
    p.stop.max_time = 0.2;
    p.stop.ke_threshold = 0.0;
    p.stop.delta_threshold = 0.0;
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
                p.bodies.push(BodySpec {
                    pos: [
                        0.02 + 0.03 * i as f64,
                        0.02 + 0.03 * j as f64,
                        0.02 + 0.03 * k as f64,
                    ],
                    vel: [2.0 * rnd(), 2.0 * rnd(), 2.0 * rnd()],
                    diameter: 0.02,
                    mass: 0.05,
                    material: Material::Bead,
                });
            }
        }
    }
    let mut c = Collect::default();
    simulate(&p, None, &mut c).unwrap();
    c.samples
}

#[test]
fn the_energy_residual_is_the_energy_error_without_dissipation() {
    // Symplectic Euler reports positions and velocities half a step apart,
    // so its energy is first order: it gets a five times smaller step.
    for s in Scheme::ALL {
        let dt = if s == Scheme::Euler { 2e-7 } else { 2e-6 };
        let samples = box_run(s, 0.0, dt);
        let o0 = samples[0].obs;
        let e0 = o0.kinetic_energy + o0.potential_energy + o0.elastic_energy;
        let worst = samples
            .iter()
            .map(|x| x.obs.energy_residual.abs())
            .fold(0.0, f64::max);
        assert!(samples.iter().all(|x| x.obs.dissipated_energy == 0.0));
        assert!(
            worst < 1e-4 * e0.abs(),
            "{s:?}: residual {worst:e} J against an initial energy of {e0} J"
        );
        assert!(worst > 0.0, "{s:?}: a residual of exactly 0 tests nothing");
    }
}

#[test]
fn the_energy_residual_closes_over_the_dissipated_energy() {
    for s in Scheme::ALL {
        let samples = box_run(s, 20.0, 2e-6);
        let last = samples.last().unwrap().obs;
        let o0 = samples[0].obs;
        let lost = (o0.kinetic_energy + o0.potential_energy + o0.elastic_energy)
            - (last.kinetic_energy + last.potential_energy + last.elastic_energy);
        assert!(
            last.dissipated_energy > 0.2 * o0.kinetic_energy,
            "{s:?}: too little dissipated ({}) to test anything",
            last.dissipated_energy
        );
        // The dissipated energy accounts for what the system lost.
        assert!(
            (lost - last.dissipated_energy).abs() < 1e-2 * last.dissipated_energy,
            "{s:?}: lost {lost} J, counted dissipated {} J",
            last.dissipated_energy
        );
        let worst = samples
            .iter()
            .map(|x| x.obs.energy_residual.abs())
            .fold(0.0, f64::max);
        assert!(
            worst < 1e-2 * last.dissipated_energy,
            "{s:?}: residual {worst} J against {} J dissipated",
            last.dissipated_energy
        );
    }
}

#[test]
fn sliding_friction_dissipates_what_the_slide_loses() {
    // A sphere launched sliding on the floor (Coulomb, μ = 0.3) slides,
    // then rolls: kinetic energy lost = work of friction = what the cap
    // counted as dissipated (no dashpot, no bounce).
    let mut p = bare();
    p.container.floor = true;
    p.gravity.vector = [0.0, 0.0, -9.81];
    p.contact.tangential = Tangential::Coulomb;
    p.wall.gamma = 0.0;
    p.wall.mu = 0.3;
    p.integrator.dt = 1e-6;
    let (d, m) = (0.02, 0.05);
    let xi = m * 9.81 / p.wall.kn;
    let mut w = world(
        &p,
        &[bead(1, [0.1, 0.1, 0.5 * d - xi], [1.0, 0.0, 0.0], d, m)],
    );
    let e0 = {
        let o = w.observe(None);
        o.kinetic_energy + o.potential_energy + o.elastic_energy
    };
    for _ in 0..200_000 {
        w.step();
    }
    let o = w.observe(None);
    let lost = e0 - (o.kinetic_energy + o.potential_energy + o.elastic_energy);
    // Sliding ends at 5/7 v0: (1 − 5/7) of the kinetic energy is dissipated... of
    // translation; rotation keeps 2/7 of the rest: KE_end = ½ m (5/7 v0)² (1 + 2/5).
    let ke0 = 0.5 * m;
    let want = ke0 - 0.5 * m * (5.0f64 / 7.0).powi(2) * 1.4;
    assert!(
        rel(o.dissipated_energy, want) < 2e-2,
        "dissipated {} J, closed form {want} J",
        o.dissipated_energy
    );
    assert!(
        (lost - o.dissipated_energy).abs() < 2e-2 * want,
        "lost {lost} J, dissipated {} J",
        o.dissipated_energy
    );
}

#[test]
fn check_prints_the_table_and_refuses_what_would_blow_up() {
    let d = tmp("check");
    std::fs::write(d.join("s.toml"), SMALL).unwrap();
    let ok = cb(&["check", "s.toml"], &d);
    assert_eq!(ok.status.code(), Some(0), "{ok:?}");
    let text = String::from_utf8_lossy(&ok.stdout);
    for needle in [
        "bead-bead",
        "bead-wall",
        "ball-bead",
        "ball-wall",
        "verdict:",
        "estimated",
    ] {
        assert!(text.contains(needle), "no {needle:?} in\n{text}");
    }
    // Stiff springs at the default step: refused, with a stable dt named.
    let stiff = cb(&["check", "s.toml", "--set", "bead.kn=5e9"], &d);
    assert_eq!(stiff.status.code(), Some(2), "{stiff:?}");
    assert!(String::from_utf8_lossy(&stiff.stdout).contains("would be stable"));
    // A step so small the run would never end: refused as too long, and
    // `run` refuses it before anything is written.
    let tiny = cb(
        &[
            "run",
            "s.toml",
            "--set",
            "integrator.dt=1e-30",
            "--out",
            "t",
        ],
        &d,
    );
    assert_eq!(tiny.status.code(), Some(2), "{tiny:?}");
    assert!(String::from_utf8_lossy(&tiny.stderr).contains("allow-long"));
    assert!(!d.join("t").exists());
    // A ball at 1e5 m/s crosses more than its radius per step.
    let fast = cb(&["check", "s.toml", "--set", "ball.speed=1e5"], &d);
    assert_eq!(fast.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&fast.stdout).contains("of its radius in one step"));
}
