#![allow(clippy::field_reassign_with_default)]
//! Numerics: each scheme's order on the binary collision, the
//! preflight's stability limit against a column of beads that really goes
//! unstable, extreme cases that end as run, refused or flagged, and the
//! energy residual against conservation and dissipation.

mod common;

use std::path::Path;
use std::process::Command;

use cannonball::engine::preflight;
use cannonball::engine::run::{Collect, EnergyBook, Instability, PhaseOutcome};
use cannonball::engine::{StopReason, simulate};
use cannonball::scenario::Params;
use cannonball::scenario::params::{Limit, Scheme, Tangential};
use common::*;

fn tmp(tag: &str) -> common::Scratch {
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

/// The orders docs/numerics.md documents for the binary collision of the paper's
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
    let (o, dt) = column_with(scheme, fraction, steps, |_| {});
    (o.reason, o.detail, dt)
}

fn column_with(
    scheme: Scheme,
    fraction: f64,
    steps: u64,
    set: impl Fn(&mut Params),
) -> (PhaseOutcome, f64) {
    let mut p = Params::default();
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
        .map(|k| bead_spec([0.2, 0.2, 0.5 * d + k as f64 * d], [0.0; 3], d, m))
        .collect();
    set(&mut p);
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
    (o.shot.unwrap(), dt)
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

/// Only the energy guard `on` at its default; the others off.
fn only(on: &str) -> impl Fn(&mut Params) + '_ {
    move |p: &mut Params| {
        let d = Params::default().stop;
        let pick = |name: &str, l: Limit| if name == on { l } else { Limit::Off };
        p.stop.max_energy_gain = pick("gain", d.max_energy_gain);
        p.stop.max_energy_residual = pick("residual", d.max_energy_residual);
        p.stop.max_dissipation = pick("dissipation", d.max_dissipation);
    }
}

#[test]
fn each_energy_guard_stops_a_blow_up_on_its_own() {
    // The column at twice its limit blows up: with every guard on, the
    // gain guard stops it first, on energy made from nothing, long before
    // the overlap guard would.
    let (o, _) = column_with(Scheme::Verlet, 2.0, 100_000, |_| {});
    assert_eq!(o.cause, Some(Instability::EnergyGain), "{}", o.detail);
    assert!(
        o.detail.contains("mechanical energy rose") && o.detail.contains("max_energy_gain"),
        "{}",
        o.detail
    );
    let (g, _) = column_with(Scheme::Beeman, 2.0, 100_000, only("gain"));
    assert_eq!(g.cause, Some(Instability::EnergyGain), "{}", g.detail);
    // The residual guard alone: the energy made is the integrator's error,
    // and the residual holds it.
    let (o, _) = column_with(Scheme::Beeman, 2.0, 100_000, only("residual"));
    assert_eq!(o.cause, Some(Instability::Residual), "{}", o.detail);
    assert!(
        o.detail.contains("energy residual") && o.detail.contains("max_energy_residual"),
        "{}",
        o.detail
    );
    // Just past the limit the resting column chatters without making much
    // energy (its contacts open and close every step, which bounds the
    // growth): the gain and residual guards let it run to its end; the
    // dashpots' count, at a velocity that flips every step, is what gives
    // it away.
    for s in Scheme::ALL {
        for guard in ["gain", "residual"] {
            let (o, _) = column_with(s, 1.1, 20_000, only(guard));
            assert_eq!(
                o.reason,
                StopReason::TimeLimit,
                "{s:?} {guard}: {}",
                o.detail
            );
        }
        let (o, _) = column_with(s, 1.1, 100_000, only("dissipation"));
        assert_eq!(o.cause, Some(Instability::Chatter), "{s:?}: {}", o.detail);
        assert!(o.detail.contains("max_dissipation"), "{}", o.detail);
        assert!(o.energy.dashpot_j > o.energy.available_j);
        assert!(o.energy.dissipated_ratio < 0.5, "{:?}", o.energy);
    }
    // With every energy guard off, the overlap guard catches the state
    // once it has blown up, or a body leaves the box.
    let (o, _) = column_with(Scheme::Beeman, 2.0, 100_000, only("none"));
    assert!(
        o.reason == StopReason::Escaped
            || matches!(o.cause, Some(Instability::Overlap | Instability::NonFinite)),
        "{:?}: {}",
        o.cause,
        o.detail
    );
}

/// Three beads of 0.02 kg and 20 mm on the floor, in the middle of the box,
/// k_n = 3e7 N/m at the beads and the floor, γ = 100 kg/s, each contact
/// `deeper` [m] past its equilibrium overlap, no friction. `dt` sets the
/// step: at ω0·dt = `Dt::OmegaDt` (ω0 = √(k_n/m), the floor contact of one
/// bead) or at a fraction of the limit the preflight predicts.
enum Dt {
    OmegaDt(f64),
    Fraction(f64),
}

fn three(scheme: Scheme, dt: &Dt, deeper: f64, max_time: f64) -> PhaseOutcome {
    three_with(scheme, dt, deeper, max_time, |_| {})
}

fn three_with(
    scheme: Scheme,
    dt: &Dt,
    deeper: f64,
    max_time: f64,
    set: impl Fn(&mut Params),
) -> PhaseOutcome {
    let mut p = Params::default();
    let (d, m, k) = (0.02, 0.02, 3e7);
    p.ball.enabled = false;
    p.settle.enabled = false;
    p.contact.tangential = Tangential::None;
    p.bead.kn = k;
    p.wall.kn = k;
    p.wall.gamma = p.bead.gamma;
    p.integrator.scheme = scheme;
    match dt {
        Dt::OmegaDt(h) => p.integrator.dt = h / (k / m).sqrt(),
        Dt::Fraction(f) => p.integrator.dt_limit_fraction = Some(*f),
    }
    p.output.sample_every = p.integrator.dt * 10.0;
    let g = 9.81;
    // Overlaps carrying 3, 2 and 1 beads' weight.
    let mut z = 0.0;
    p.bodies = (0..3)
        .map(|i| {
            let below = 3 - i;
            let xi = below as f64 * m * g / k + deeper;
            z += if i == 0 { 0.5 * d - xi } else { d - xi };
            bead_spec([0.2, 0.2, z], [0.0; 3], d, m)
        })
        .collect();
    set(&mut p);
    preflight::resolve_dt(&mut p).unwrap();
    p.output.sample_every = p.integrator.dt * 10.0;
    p.stop.max_time = max_time;
    let (o, _, _) = simulate(&p, None, &mut Collect::default()).unwrap();
    o.shot.unwrap()
}

/// The fraction of the predicted limit just past which each scheme's
/// three-bead column, at rest or 0.1 mm deep, blows up: with no energy
/// guard, both runs make more energy than they had or throw a bead out of
/// the box (the smallest of 1.4, 1.7, 2, 2.5, 3, 4 where both do; the
/// preflight's limit, for the densest pair with the dense factor √2, is
/// conservative for a three-bead chain, and past the linear limit its
/// contacts open, which bounds the growth until the step is larger still).
fn blow_up_fraction(s: Scheme) -> f64 {
    match s {
        Scheme::Beeman | Scheme::Euler => 2.0,
        Scheme::Verlet => 1.7,
        Scheme::Gear => 4.0,
    }
}

#[test]
fn energy_made_by_an_unstable_step_never_ends_done_or_escaped() {
    // The columns at ω0·dt = 3 (Beeman, at rest or 0.1 mm deep), and every
    // scheme just past where its column blows up.
    let mut cases = vec![
        (Scheme::Beeman, Dt::OmegaDt(3.0), 0.0),
        (Scheme::Beeman, Dt::OmegaDt(3.0), 1e-4),
    ];
    for s in Scheme::ALL {
        cases.push((s, Dt::Fraction(blow_up_fraction(s)), 0.0));
        cases.push((s, Dt::Fraction(blow_up_fraction(s)), 1e-4));
    }
    for (s, dt, deeper) in &cases {
        // What happens with no guard: the run blows up.
        let free = three_with(*s, dt, *deeper, 1.0, |p| {
            p.stop.max_energy_gain = Limit::Off;
            p.stop.max_energy_residual = Limit::Off;
            p.stop.max_dissipation = Limit::Off;
        });
        assert!(
            free.reason == StopReason::Escaped || free.energy.max_gain_ratio > 1.0,
            "{s:?} {deeper} m deep: no blow-up without the guards: {:?} {:?}",
            free.reason,
            free.energy
        );
        // With the default guards: stopped for the energy it made, the
        // gain in the reason as the book stored it.
        let o = three(*s, dt, *deeper, 1.0);
        let e = o.energy;
        assert_eq!(
            o.reason,
            StopReason::Unstable,
            "{s:?} {deeper} m deep: {}",
            o.detail
        );
        assert!(
            o.cause.is_some_and(|c| c.made_energy()),
            "{s:?} {deeper} m deep: {:?} {}",
            o.cause,
            o.detail
        );
        let quoted = format!(
            "largest gain of the phase {:.4e} J, {:.3} of",
            e.max_gain_j, e.max_gain_ratio
        );
        assert!(o.detail.contains(&quoted), "{quoted:?} not in {}", o.detail);
        assert!(o.time <= free.time, "{s:?}: stopped after the blow-up");
        println!("{s:?}, {deeper} m deep: {:?}: {}", o.cause, o.detail);
    }
    // The columns at ω0·dt = 3 are stopped by the gain guard itself.
    for (s, dt, deeper) in &cases[..2] {
        let o = three(*s, dt, *deeper, 1.0);
        assert_eq!(o.cause, Some(Instability::EnergyGain), "{}", o.detail);
        assert!(o.energy.max_gain_ratio > 0.05, "{:?}", o.energy);
    }
}

#[test]
fn a_stable_column_at_half_its_limit_settles_without_making_energy() {
    for s in Scheme::ALL {
        for deeper in [0.0, 1e-4] {
            let o = three(s, &Dt::Fraction(0.5), deeper, 2.0);
            assert!(
                matches!(o.reason, StopReason::Settled | StopReason::Stagnant),
                "{s:?} {deeper} m deep: {:?} {}",
                o.reason,
                o.detail
            );
            let tol = Params::default().stop.max_energy_gain.value().unwrap();
            let e = o.energy;
            assert!(
                e.max_gain_ratio < 0.1 * tol,
                "{s:?} {deeper} m deep: gain {} of the available",
                e.max_gain_ratio
            );
            assert!(e.available_j > 0.0 && e.dissipated_ratio < 1.0, "{e:?}");
            println!("{s:?}, {deeper} m deep: {e:?}");
        }
    }
}

/// The measured limit of the column, as a fraction of the predicted one
/// (bisection on 1e5-step runs). `cargo test --release --test numerics
/// measured_column_limits -- --ignored --nocapture` prints docs/numerics.md's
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
        assert!(bad(3.0), "{s:?} still stable at 3.0");
        let (lo, hi) = bisect_bad(0.5, 3.0, |_| 0.002, bad);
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

/// `cannonball run s.toml --out <name>` (SMALL) with `sets` and `extra`:
/// its output, and its meta.json when it wrote one, after checking that
/// what it stored holds no non-finite value.
fn extreme_run(
    d: &Path,
    name: &str,
    sets: &[&str],
    extra: &[&str],
) -> (std::process::Output, Option<serde_json::Value>) {
    let mut a = vec!["run", "s.toml", "--out", name];
    a.extend_from_slice(sets);
    a.extend_from_slice(extra);
    let out = cb_within(&a, d, std::time::Duration::from_secs(600));
    let Ok(text) = std::fs::read_to_string(d.join(name).join("meta.json")) else {
        return (out, None);
    };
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
    (out, Some(serde_json::from_str(&text).unwrap()))
}

/// The preflight's row of `pair` in a stored meta.json.
fn pair_row<'a>(meta: &'a serde_json::Value, pair: &str) -> &'a serde_json::Value {
    meta["preflight"]["rows"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["pair"].as_str().unwrap().starts_with(pair))
        .unwrap_or_else(|| panic!("no {pair} row in {}", meta["preflight"]))
}

#[test]
fn an_overdamped_bed_is_not_refused_makes_no_energy_and_ends_at_its_time_limit() {
    // γ = 1000 kg/s at the beads: the lightest bead-bead contact has
    // ζ = γ / (2 √(k_n m_eff)) = 1000 / (2 √(2e6 · 0.0425)) = 1.715 > 1,
    // overdamped (e = 0), and its dense ω·dt = √2 √(k_n/m_eff) dt = 0.097
    // is below Beeman's limit at √2 ζ (0.123): stable, so `run` does not
    // refuse it (exit 1, not 2: its shot is cut by stop.max_time = 0.03 s
    // with the 20 m/s ball still ploughing, before any stop rule can fire).
    // A dashpot only takes energy: the phases make none.
    let d = tmp("overdamped");
    std::fs::write(d.join("s.toml"), SMALL).unwrap();
    let (out, meta) = extreme_run(&d, "o", &["--set", "bead.gamma=1000"], &[]);
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    let meta = meta.expect("the run is stored");
    assert_eq!(meta["status"], "time_limit", "{meta}");
    assert_eq!(meta["detail"], "reached 0.03 s", "{meta}");
    assert_eq!(meta["shot"]["reason"], "time_limit", "{meta}");
    assert!(meta["shot"]["cause"].is_null(), "{meta}");
    // Not refused: the worst finding is the 20 m/s ball's overlaps.
    assert_eq!(
        meta["preflight"]["verdict"], "inaccurate",
        "{}",
        meta["preflight"]
    );
    let bb = pair_row(&meta, "bead-bead (lightest");
    let (kn, m_eff) = (bb["kn"].as_f64().unwrap(), bb["m_eff"].as_f64().unwrap());
    let zeta = 1000.0 / (2.0 * (kn * m_eff).sqrt());
    assert!(
        zeta > 1.0 && rel(bb["zeta"].as_f64().unwrap(), zeta) < 1e-12,
        "{bb}"
    );
    assert_eq!(bb["restitution"], 0.0, "{bb}");
    assert_eq!(bb["verdict"], "ok", "{bb}");
    for phase in ["settle", "shot"] {
        let e = &meta[phase]["energy"];
        assert!(
            e["max_gain_ratio"].as_f64().unwrap() < 1e-12,
            "{phase} made energy: {e}"
        );
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_500_m_s_ball_is_refused_at_every_dt_and_run_anyway_trips_the_overlap_guard_at_its_first_check()
{
    // A binary impact at v overlaps by v/ω0 · f(ζ) (SPEC §6), whatever the
    // step: at 500 m/s every pair of the ball and the beads would pass
    // through each other (ball-bead: 12 of the bead's radius), so the
    // preflight refuses it at every dt, here over three decades of it.
    let d = tmp("fast");
    std::fs::write(d.join("s.toml"), SMALL).unwrap();
    let fast = ["--set", "ball.speed=500"];
    for dt in ["1e-5", "1e-6", "1e-7"] {
        let set = format!("integrator.dt={dt}");
        let c = cb(
            &["check", "s.toml", "--set", "ball.speed=500", "--set", &set],
            &d,
        );
        assert_eq!(c.status.code(), Some(2), "dt = {dt}: {c:?}");
        let text = String::from_utf8_lossy(&c.stdout);
        for pair in ["ball-bead (lightest", "ball-bead (heaviest", "ball-wall"] {
            assert!(
                text.lines().any(|l| l.contains("unstable: ")
                    && l.contains(pair)
                    && l.contains("would pass through each other")),
                "dt = {dt}: no pass-through of {pair} in\n{text}"
            );
        }
    }
    let (out, meta) = extreme_run(&d, "f", &fast, &[]);
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("refused before running")
            && err.contains("would pass through each other")
            && err.contains("--allow-unstable runs it anyway"),
        "{err}"
    );
    assert!(
        meta.is_none() && !d.join("f").exists(),
        "a refused run wrote its folder"
    );
    // Run anyway: the bed settles as any other (the ball is not in it),
    // then the ball, 0.5 m into the bed by the first sample (1 ms), trips
    // the overlap guard there; stored unstable, exit 1.
    let (out, meta) = extreme_run(&d, "f", &fast, &["--allow-unstable"]);
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    let meta = meta.expect("the run is stored");
    assert_eq!(meta["status"], "unstable", "{meta}");
    assert_eq!(
        meta["preflight"]["verdict"], "unstable",
        "{}",
        meta["preflight"]
    );
    assert_ne!(meta["settle"]["reason"], "unstable", "{meta}");
    let shot = &meta["shot"];
    assert_eq!(shot["cause"], "overlap", "{shot}");
    assert_eq!(shot["time"].as_f64(), Some(1e-3), "{shot}");
    let detail = meta["detail"].as_str().unwrap();
    assert!(
        detail.starts_with("overlap reached ")
            && detail.ends_with(" of a diameter (stop.max_overlap_ratio = 0.5)"),
        "{detail}"
    );
    let ratio: f64 = detail["overlap reached ".len()..]
        .split(' ')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!(ratio > 0.5, "{detail}");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn stiff_springs_past_the_limit_are_refused_and_run_anyway_make_energy_in_the_settle() {
    // k_n = 2e9 N/m everywhere: the lightest bead-bead contact has
    // ω0 = √(2e9 / 0.0425) = 2.17e5 1/s, dense ω·dt = √2 ω0 dt = 3.07 at
    // dt = 1e-5 s, past even the undamped limit of Beeman's positions (2,
    // Verlet's): refused, naming the dt that would pass. Run anyway, the
    // resting bed's contacts are amplified every step: the settle makes
    // energy and the gain guard stops it there; no shot is fired.
    let d = tmp("stiff");
    std::fs::write(d.join("s.toml"), SMALL).unwrap();
    let stiff = [
        "--set",
        "bead.kn=2e9",
        "--set",
        "wall.kn=2e9",
        "--set",
        "ball.kn=2e9",
    ];
    let (out, meta) = extreme_run(&d, "k", &stiff, &[]);
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("refused before running")
            && err.contains("bead-bead (lightest, d 0.0150 m): ω·dt = 3.068")
            && err.contains("past the beeman limit")
            && err.contains("would be stable")
            && err.contains("--allow-unstable runs it anyway"),
        "{err}"
    );
    assert!(
        meta.is_none() && !d.join("k").exists(),
        "a refused run wrote its folder"
    );
    let (out, meta) = extreme_run(&d, "k", &stiff, &["--allow-unstable"]);
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    let meta = meta.expect("the run is stored");
    assert_eq!(meta["status"], "unstable", "{meta}");
    assert_eq!(
        meta["preflight"]["verdict"], "unstable",
        "{}",
        meta["preflight"]
    );
    let settle = &meta["settle"];
    assert_eq!(settle["reason"], "unstable", "{settle}");
    assert_eq!(settle["cause"], "energy_gain", "{settle}");
    let gain = settle["energy"]["max_gain_ratio"].as_f64().unwrap();
    assert!(gain > 0.05, "{settle}");
    assert!(
        meta["shot"].is_null(),
        "a shot after an unstable settle: {meta}"
    );
    assert_eq!(meta["settled"], false, "a bed that blew up has not settled");
    assert!(
        String::from_utf8_lossy(&out.stdout)
            .contains("warning: the bed never settled (its settle ended unstable)"),
        "{out:?}"
    );
    assert!(
        meta["detail"]
            .as_str()
            .unwrap()
            .contains("(stop.max_energy_gain = 0.05): energy made by the integration"),
        "{meta}"
    );
    let bb = pair_row(&meta, "bead-bead (lightest");
    let w0 = (2e9 / bb["m_eff"].as_f64().unwrap()).sqrt();
    let odt = std::f64::consts::SQRT_2 * w0 * 1e-5;
    assert!(
        odt > 2.0 && rel(bb["omega_dt"].as_f64().unwrap(), odt) < 1e-12,
        "{bb}"
    );
    let _ = std::fs::remove_dir_all(&d);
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
    let mut rnd = centred_rng(12345);
    for i in 0..3 {
        for j in 0..3 {
            for k in 0..3 {
                p.bodies.push(bead_spec(
                    [
                        0.02 + 0.03 * i as f64,
                        0.02 + 0.03 * j as f64,
                        0.02 + 0.03 * k as f64,
                    ],
                    [2.0 * rnd(), 2.0 * rnd(), 2.0 * rnd()],
                    0.02,
                    0.05,
                ));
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
fn elastic_bounces_dissipate_nothing_their_springs_error_is_the_residual() {
    // Beads dropped onto the floor and onto each other, head-on, with no
    // dashpot: nothing dissipates. The Coulomb model keeps the energy book
    // on (it could dissipate), and with no tangential motion it does
    // nothing. Where a contact switches on or off within a step the
    // trapezoid misses the spring's work by −½ k ξ_then ξ_now: that is the
    // integrator's error, so it must show in the residual, not as
    // dissipation.
    for s in Scheme::ALL {
        let mut p = bare();
        p.container.floor = true;
        p.gravity.vector = [0.0, 0.0, -9.81];
        p.contact.tangential = Tangential::Coulomb;
        p.bead.gamma = 0.0;
        p.wall.gamma = 0.0;
        p.integrator.scheme = s;
        p.integrator.dt = 2e-5;
        let (d, m) = (0.02, 0.05);
        let mut w = world(
            &p,
            &[
                bead(1, [0.1, 0.1, 0.03], [0.0; 3], d, m),
                bead(2, [0.1, 0.1, 0.07], [0.0, 0.0, -0.5], d, m),
            ],
        );
        let (mut book, o0) = EnergyBook::open(&w, None);
        let e0 = o0.kinetic_energy + o0.potential_energy + o0.elastic_energy;
        let mut bounces = 0;
        let mut touching = false;
        let mut worst = 0.0f64;
        for _ in 0..25_000 {
            w.step();
            let (o, _) = book.read(&w, None);
            if (o.contacts > 0) != touching {
                touching = o.contacts > 0;
                bounces += touching as u32;
            }
            worst = worst.max(o.energy_residual.abs());
            // Gear evaluates the forces at its predicted positions, then
            // corrects them: the work on the corrected path is not the
            // springs' (here up to about 1e-4 of the energy, drifting).
            let tol = if s == Scheme::Gear { 1e-3 } else { 1e-12 };
            assert!(
                o.dissipated_energy.abs() < tol * e0,
                "{s:?}: {} J dissipated by elastic contacts",
                o.dissipated_energy
            );
        }
        assert!(bounces >= 10, "{s:?}: {bounces} contacts");
        // The switching errors are there, in the residual, and small
        // (symplectic Euler's velocity is half a step ahead of its
        // positions: its measured energy swings by ½ F·v dt in a contact).
        let bound = if s == Scheme::Euler { 0.1 } else { 1e-2 };
        assert!(
            worst > 1e-9 * e0 && worst < bound * e0,
            "{s:?}: residual {worst} of {e0} J"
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
    let (mut book, o) = EnergyBook::open(&w, None);
    let e0 = o.kinetic_energy + o.potential_energy + o.elastic_energy;
    for _ in 0..200_000 {
        w.step();
    }
    let (o, _) = book.read(&w, None);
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

/// The preflight's approach speed of the ball, √(v₀² + 2 |g| gap), takes
/// the length of the gravity vector whichever way it points: under
/// (3, 4, 0), (0, −4, 3), (4, 0, −3) and (0, 0, −5) m/s² every ball row
/// (ball-bead, ball-wall) is checked at the same √(v₀² + 10 gap), and the
/// bead rows at the same speed under every direction. (Killed the
/// preflight's mutant |g|² = g_x² g_y² + g_z², tests/MUTANTS.md.)
#[test]
fn the_preflight_takes_gravitys_length_whichever_way_it_points() {
    let mut p = Params::default();
    p.ball.speed = 3.0;
    p.ball.gap = 0.2;
    let want = (3.0f64 * 3.0 + 10.0 * 0.2).sqrt();
    let mut seen = Vec::new();
    for g in [
        [3.0, 4.0, 0.0],
        [0.0, -4.0, 3.0],
        [4.0, 0.0, -3.0],
        [0.0, 0.0, -5.0],
    ] {
        p.gravity.vector = g;
        let f = preflight::preflight(&p, None, (1e6, "test"));
        let ball: Vec<_> = f
            .rows
            .iter()
            .filter(|r| r.pair.starts_with("ball-"))
            .collect();
        assert!(ball.len() >= 2, "{f}");
        for r in &ball {
            assert!(
                (r.approach_speed - want).abs() < 1e-12 * want,
                "g = {g:?}, {}: approach {} m/s, want {want}",
                r.pair,
                r.approach_speed
            );
        }
        let beads: Vec<f64> = f
            .rows
            .iter()
            .filter(|r| r.pair.starts_with("bead-"))
            .map(|r| r.approach_speed)
            .collect();
        assert!(!beads.is_empty(), "{f}");
        seen.push(beads);
    }
    // The beads' rows see the same speed under every direction of g.
    for s in &seen[1..] {
        assert_eq!(s, &seen[0]);
    }
}
