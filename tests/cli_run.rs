//! `cannonball run` end to end: files, formats, errors.

use std::path::Path;
use std::process::Command;

mod common;
use common::cb;

fn tmp(name: &str) -> common::Scratch {
    common::tmp_dir("run", name)
}

const TINY: &str = r#"
name = "tiny"
seed = 3
[box]
side = 0.12
[bed]
count = 80
[ball]
diameter = 0.05
mass = 0.5
[settle]
min_time = 0.02
max_time = 0.05
[stop]
min_time = 0.02
max_time = 0.04
[output]
trajectory_every = 0.01
"#;

#[test]
fn run_writes_every_file_and_never_overwrites() {
    let d = tmp("files");
    std::fs::write(d.join("tiny.toml"), TINY).unwrap();
    let out = cb(&["run", "tiny.toml", "--out", "r1"], &d);
    // Exit 1: the phases are cut short (`stop.max_time`), so the run ends
    // `time_limit`, not `done`; a panic (101) or a refusal (2) fails here.
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    assert!(
        String::from_utf8_lossy(&out.stdout).contains(": time_limit ("),
        "{out:?}"
    );
    let r = d.join("r1");
    for f in [
        "config.toml",
        "series.parquet",
        "bed.xyz",
        "final.xyz",
        "meta.json",
        "trajectory.xyz",
    ] {
        assert!(
            r.join(f).exists(),
            "missing {f}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(r.join("meta.json")).unwrap()).unwrap();
    assert_eq!(meta["seed"], 3);
    assert!(meta["particle_steps_per_second"].as_f64().unwrap() > 0.0);
    assert!(meta["model"].as_str().unwrap().contains("tangential=paper"));
    let status = meta["status"].as_str().unwrap();
    assert!(["done", "time_limit"].contains(&status), "{status}");
    // the resolved config parses back to the same parameters
    let cfg: cannonball::scenario::Params =
        toml::from_str(&std::fs::read_to_string(r.join("config.toml")).unwrap()).unwrap();
    assert_eq!(cfg.bed.count, 80);
    assert_eq!(cfg.container.side, 0.12);
    // series: both phases, ball columns, time labels from 0
    let df = cannonball::store::read_parquet(&r.join("series.parquet")).unwrap();
    for c in [
        "phase",
        "t",
        "kinetic_energy",
        "ball_speed",
        "ball_z",
        "ball_depth",
        "max_overlap_ratio",
        "contacts",
    ] {
        assert!(df.column(c).is_ok(), "no column {c}");
    }
    // bed.xyz is OVITO-style extended XYZ and reads back
    let text = std::fs::read_to_string(r.join("bed.xyz")).unwrap();
    assert!(text.lines().nth(1).unwrap().contains("pbc=\"F F F\""));
    assert!(text.lines().nth(1).unwrap().contains("Lattice="));
    let bed = cannonball::store::xyz::read_xyz(&r.join("bed.xyz"), |d| d).unwrap();
    assert_eq!(bed.len(), 80);
    // a second run into the same folder is refused, the first one kept
    let before = std::fs::read(r.join("series.parquet")).unwrap();
    let again = cb(&["run", "tiny.toml", "--out", "r1"], &d);
    assert!(String::from_utf8_lossy(&again.stderr).contains("never overwritten"));
    assert_eq!(before, std::fs::read(r.join("series.parquet")).unwrap());
}

#[test]
fn a_settled_bed_file_restarts_the_shot_bit_identically() {
    let d = tmp("bedfile");
    std::fs::write(d.join("tiny.toml"), TINY).unwrap();
    assert!(
        cb(&["run", "tiny.toml", "--out", "a"], &d)
            .status
            .code()
            .is_some()
    );
    // Start a second run from a's settled bed, without settling again.
    let from_file = format!("{TINY}\n")
        .replace(
            "[bed]\ncount = 80",
            "[bed]\ncount = 80\nfile = \"a/bed.xyz\"",
        )
        .replace("[settle]\nmin_time", "[settle]\nenabled = false\nmin_time");
    std::fs::write(d.join("again.toml"), from_file).unwrap();
    assert!(
        cb(&["run", "again.toml", "--out", "b"], &d)
            .status
            .code()
            .is_some()
    );
    let shot = |run: &str| {
        let df = cannonball::store::read_parquet(&d.join(run).join("series.parquet")).unwrap();
        let phase: Vec<Option<&str>> = df.column("phase").unwrap().str().unwrap().iter().collect();
        let ke: Vec<Option<f64>> = df
            .column("kinetic_energy")
            .unwrap()
            .f64()
            .unwrap()
            .iter()
            .collect();
        phase
            .iter()
            .zip(ke)
            .filter(|(p, _)| **p == Some("shot"))
            .map(|(_, k)| k)
            .collect::<Vec<_>>()
    };
    let (a, b) = (shot("a"), shot("b"));
    assert!(a.len() > 10);
    assert_eq!(a, b, "the shot from the stored bed must be bit-identical");
}

#[test]
fn config_errors_exit_2_name_the_line_and_write_nothing() {
    let d = tmp("errors");
    std::fs::write(d.join("bad.toml"), "name = \"bad\"\n[bead]\ngama = 100\n").unwrap();
    let out = cb(&["run", "bad.toml"], &d);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.toml:3"), "{err}");
    assert!(err.contains("did you mean `gamma`"), "{err}");
    std::fs::write(
        d.join("neg.toml"),
        "name = \"neg\"\n[integrator]\ndt = -1e-5\n",
    )
    .unwrap();
    let out = cb(&["run", "neg.toml"], &d);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("neg.toml:3") && err.contains("integrator.dt") && err.contains("> 0"),
        "{err}"
    );
    std::fs::write(d.join("syn.toml"), "name = \"syn\"\n[bed\ncount = 3\n").unwrap();
    let out = cb(&["run", "syn.toml"], &d);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("syn.toml:2"));
    assert!(
        !d.join("reports").exists(),
        "a config error must write nothing"
    );
}

#[test]
fn bench_json_has_the_agreed_keys() {
    let d = tmp("bench");
    let out = cb(
        &[
            "bench",
            "--json",
            // 1000 beads: the parallel path (below 1000 a step is serial,
            // and `identical` compares a serial run with itself)
            "--beads",
            "1000",
            "--settle-steps",
            "50",
            "--impact-steps",
            "50",
            "-j",
            "2",
        ],
        &d,
    );
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for k in ["settle_1t", "impact_1t", "settle_nt", "impact_nt"] {
        assert!(v[k].as_f64().unwrap() > 0.0, "{k}");
    }
    assert_eq!(v["threads"].as_u64(), Some(2));
    assert!(v["peak_rss_bytes"].as_u64().unwrap() > 0);
    assert_eq!(v["identical"], true);
    assert_eq!(v["differences"], serde_json::json!([]));
}

#[test]
fn set_and_env_errors_name_their_layer_and_suggest() {
    let d = tmp("layers");
    std::fs::write(d.join("tiny.toml"), TINY).unwrap();
    let out = cb(&["run", "tiny.toml", "--set", "bead.gama=3"], &d);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--set bead.gama=3") && err.contains("did you mean `gamma`"),
        "{err}"
    );
    let out = Command::new(env!("CARGO_BIN_EXE_cannonball"))
        .args(["run", "tiny.toml"])
        .env("CANNONBALL_BALL__SPEEDD", "3")
        .current_dir(&d)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("CANNONBALL_BALL__SPEEDD") && err.contains("did you mean `speed`"),
        "{err}"
    );
    assert!(!d.join("reports").exists());
}

// ---------------------------------------------------------------------------
// What `cannonball run` stores, checked from the files.
// ---------------------------------------------------------------------------

fn meta_of(run: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(run.join("meta.json")).unwrap()).unwrap()
}

/// Every column of a stored series as f64 bits (None for nulls), by name.
fn columns(run: &Path) -> Vec<(String, Vec<Option<u64>>)> {
    use polars::prelude::*;
    let df = cannonball::store::read_parquet(&run.join("series.parquet")).unwrap();
    let mut out = Vec::new();
    for c in df.columns() {
        let name = c.name().to_string();
        let vals = if name == "phase" {
            c.str()
                .unwrap()
                .iter()
                .map(|s| s.map(|s| (s == "shot") as u64))
                .collect()
        } else {
            c.cast(&DataType::Float64)
                .unwrap()
                .f64()
                .unwrap()
                .iter()
                .map(|x| x.map(f64::to_bits))
                .collect()
        };
        out.push((name, vals));
    }
    out
}

fn column(run: &Path, name: &str) -> Vec<f64> {
    columns(run)
        .into_iter()
        .find(|(n, _)| n == name)
        .unwrap_or_else(|| panic!("no column {name}"))
        .1
        .into_iter()
        .map(|x| f64::from_bits(x.expect("no nulls")))
        .collect()
}

#[test]
fn an_unstable_run_is_flagged_and_stores_no_blow_up() {
    let d = tmp("unstable");
    // dt = 4e-4 s, 40 times the paper's, on an unsettled bed: ω0 dt > 2.
    // The overlap guard is checked every step here (window_steps = 1) and
    // the series sampled every step, so the stored series can be held to
    // "ends where the guard fired": with the default window of 100 steps
    // the guard fires only at the window's end (docs/numerics.md, "The energy balance").
    // The preflight refuses such a scene, so it runs with --allow-unstable
    // (tests/numerics.rs holds the energy guards, which are off by default).
    std::fs::write(
        d.join("u.toml"),
        r#"
name = "unstable"
seed = 2
[box]
side = 0.2
[bed]
count = 300
[ball]
diameter = 0.1
mass = 3.0
[settle]
enabled = false
[integrator]
dt = 4e-4
[stop]
min_time = 0.05
max_time = 0.3
window_steps = 1
# The energy guards off: this is the overlap guard's test.
max_energy_gain = "off"
max_energy_residual = "off"
max_dissipation = "off"
[output]
sample_every = 4e-4
"#,
    )
    .unwrap();
    let refused = cb(&["run", "u.toml", "--out", "u"], &d);
    assert_eq!(refused.status.code(), Some(2), "{refused:?}");
    assert!(!d.join("u").exists(), "a refused run writes nothing");
    let out = cb(&["run", "u.toml", "--out", "u", "--allow-unstable"], &d);
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    let run = d.join("u");
    let meta = meta_of(&run);
    assert_eq!(meta["status"], "unstable", "{meta}");
    assert_eq!(meta["stop_reason"], "unstable");
    let detail = meta["detail"].as_str().unwrap();
    assert!(
        detail.contains("overlap reached") && detail.contains("stop.max_overlap_ratio = 0.5"),
        "{detail}"
    );
    let t_stop = meta["shot"]["time"].as_f64().unwrap();
    assert!(t_stop < 0.05, "the guard fired late: {t_stop}");
    for (name, vals) in columns(&run) {
        for x in vals {
            let x = f64::from_bits(x.unwrap_or_else(|| panic!("null in {name}")));
            assert!(x.is_finite(), "{name} stored {x}");
        }
    }
    let t = column(&run, "t");
    let ratio = column(&run, "max_overlap_ratio");
    assert_eq!(t.len() as u64, meta["shot"]["steps"].as_u64().unwrap() + 1);
    assert!(
        (t[t.len() - 1] - t_stop).abs() < 1e-12,
        "the series runs past the guard"
    );
    // every state before the one that tripped the guard is within the limit
    let n = ratio.len();
    assert!(ratio[..n - 1].iter().all(|&r| r <= 0.5), "{ratio:?}");
    assert!(ratio[n - 1] > 0.5 && ratio[n - 1] < 5.0, "{ratio:?}");
    // With the energy guards at their defaults the same run stops earlier,
    // on the energy it made, before any overlap grew past the limit.
    let text = std::fs::read_to_string(d.join("u.toml")).unwrap();
    let on: String = text
        .lines()
        .filter(|l| !l.contains("max_energy") && !l.contains("max_dissipation"))
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(d.join("u2.toml"), on).unwrap();
    let out = cb(&["run", "u2.toml", "--out", "u2", "--allow-unstable"], &d);
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    let meta2 = meta_of(&d.join("u2"));
    assert_eq!(meta2["status"], "unstable", "{meta2}");
    let why = meta2["detail"].as_str().unwrap();
    assert!(why.contains("energy made by the integration"), "{why}");
    assert!(meta2["shot"]["cause"].is_string(), "{meta2}");
    assert!(meta2["shot"]["time"].as_f64().unwrap() <= t_stop, "{meta2}");
    let r2 = column(&d.join("u2"), "max_overlap_ratio");
    assert!(r2.iter().all(|&r| r <= 0.5), "{r2:?}");

    // A non-finite state: two beads at one place (the line of centres is
    // 0/0). The guard must stop the run before a NaN is stored.
    std::fs::write(
        d.join("nan.toml"),
        r#"
name = "nan"
[box]
walls = false
floor = false
[gravity]
vector = [0.0, 0.0, 0.0]
[ball]
enabled = false
[settle]
enabled = false
[[bodies]]
pos = [0.0, 0.0, 0.0]
diameter = 0.02
mass = 0.1
[[bodies]]
pos = [0.0, 0.0, 0.0]
diameter = 0.02
mass = 0.1
"#,
    )
    .unwrap();
    let out = cb(&["run", "nan.toml", "--out", "nan", "--allow-unstable"], &d);
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    let meta = meta_of(&d.join("nan"));
    assert_eq!(meta["status"], "unstable", "{meta}");
    assert!(
        meta["detail"].as_str().unwrap().contains("non-finite"),
        "{meta}"
    );
    let ke = column(&d.join("nan"), "kinetic_energy");
    assert!(!ke.is_empty() && ke.iter().all(|k| k.is_finite()), "{ke:?}");
}

#[test]
fn a_scene_without_ball_and_walls_stores_no_ball_columns() {
    let d = tmp("noball");
    std::fs::write(
        d.join("nb.toml"),
        r#"
name = "noball"
[box]
walls = false
floor = false
[gravity]
vector = [0.0, 0.0, 0.0]
[ball]
enabled = false
[settle]
enabled = false
[stop]
min_time = 0.01
max_time = 0.05
ke_threshold = 0.0
delta_threshold = 0.0
[[bodies]]
pos = [0.0, 0.0, 0.0]
vel = [1.0, 0.0, 0.0]
diameter = 0.02
mass = 0.1
[[bodies]]
pos = [0.05, 0.0, 0.0]
vel = [-1.0, 0.0, 0.0]
diameter = 0.02
mass = 0.1
"#,
    )
    .unwrap();
    let out = cb(&["run", "nb.toml", "--out", "nb"], &d);
    assert_eq!(
        out.status.code(),
        Some(1),
        "time_limit is not done: {out:?}"
    );
    let run = d.join("nb");
    let meta = meta_of(&run);
    assert_eq!(meta["status"], "time_limit");
    assert_eq!(meta["bodies"], 2);
    assert!(meta["settle"].is_null());
    let names: Vec<String> = columns(&run).into_iter().map(|c| c.0).collect();
    assert!(!names.iter().any(|n| n.starts_with("ball")), "{names:?}");
    for c in ["phase", "t", "kinetic_energy", "contacts"] {
        assert!(names.iter().any(|n| n == c), "no {c} in {names:?}");
    }
    let fin = cannonball::store::xyz::read_xyz(&run.join("final.xyz"), |d| d).unwrap();
    assert_eq!(fin.len(), 2);
    assert!(
        fin.iter()
            .all(|b| b.material == cannonball::scenario::params::Material::Bead)
    );
    // the beads met and bounced back
    let by_id = |id| fin.iter().find(|b| b.id == id).unwrap();
    assert!(by_id(1).vel.x < 0.0 && by_id(2).vel.x > 0.0, "{fin:?}");
    let contacts = column(&run, "contacts");
    assert!(contacts.contains(&1.0));
}

#[test]
fn settled_is_false_only_when_the_settle_hit_its_cap() {
    let d = tmp("settled");
    // One bead resting on the floor at its equilibrium overlap: KE ≈ 0.
    let scene = |ke: f64, delta: f64| {
        format!(
            r#"
name = "rest"
[box]
walls = false
[ball]
enabled = false
[settle]
min_time = 0.01
max_time = 0.03
ke_threshold = {ke:?}
delta_threshold = {delta:?}
[stop]
max_time = 0.005
[[bodies]]
pos = [0.1, 0.1, 0.00999951]
diameter = 0.02
mass = 0.1
"#
        )
    };
    std::fs::write(d.join("a.toml"), scene(1e-3, 1e-3)).unwrap();
    std::fs::write(d.join("b.toml"), scene(0.0, 0.0)).unwrap();
    let a = cb(&["run", "a.toml", "--out", "a"], &d);
    let b = cb(&["run", "b.toml", "--out", "b"], &d);
    let (ma, mb) = (meta_of(&d.join("a")), meta_of(&d.join("b")));
    assert_eq!(ma["settled"], true, "{ma}");
    assert_eq!(ma["settle"]["reason"], "settled");
    assert!(
        (ma["settle"]["time"].as_f64().unwrap() - 0.01).abs() < 1e-9,
        "{ma}"
    );
    assert!(!String::from_utf8_lossy(&a.stdout).contains("never settled"));
    assert_eq!(mb["settled"], false, "{mb}");
    assert_eq!(mb["settle"]["reason"], "time_limit");
    assert!(
        (mb["settle"]["time"].as_f64().unwrap() - 0.03).abs() < 1e-9,
        "{mb}"
    );
    assert!(
        !mb["shot"].is_null(),
        "a bed that never settled is still shot"
    );
    assert!(
        String::from_utf8_lossy(&b.stdout).contains("warning: the bed never settled"),
        "{b:?}"
    );
}

/// Frames of an extended-XYZ trajectory: (phase, Time=, bodies).
fn frames(text: &str) -> Vec<(String, f64, Vec<cannonball::engine::BodyInit>)> {
    let lines: Vec<&str> = text.lines().collect();
    let mut out = Vec::new();
    let mut k = 0;
    while k < lines.len() {
        let n: usize = lines[k].trim().parse().unwrap();
        let header = lines[k + 1];
        let field = |key: &str| {
            header
                .split_whitespace()
                .find_map(|t| t.strip_prefix(key))
                .unwrap_or_else(|| panic!("no {key} in {header}"))
                .to_string()
        };
        assert!(header.contains("pbc=\"F F F\"") && header.contains("Lattice="));
        let chunk = lines[k..k + 2 + n].join("\n");
        let bodies = cannonball::store::xyz::parse_xyz(&chunk, "trajectory.xyz", |d| d).unwrap();
        out.push((field("phase="), field("Time=").parse().unwrap(), bodies));
        k += 2 + n;
    }
    out
}

#[test]
fn trajectory_frames_and_the_ball_placement_at_an_angle() {
    // θ = 60° from the horizontal: the ball starts at (W/2, W/2, z_top + gap
    // + D/2) moving at v (0, −cos θ, −sin θ), then flies ballistically until
    // it reaches the bed. trajectory.xyz holds a frame every 2 ms of each
    // phase, labelled with its phase and its own time.
    let d = tmp("traj");
    std::fs::write(
        d.join("t.toml"),
        r#"
name = "traj"
seed = 5
[box]
side = 0.12
[bed]
count = 40
[ball]
diameter = 0.04
mass = 0.3
speed = 2.0
angle = 60.0
gap = 0.03
[settle]
min_time = 0.02
max_time = 0.03
ke_threshold = 0.0
delta_threshold = 0.0
[stop]
min_time = 0.01
max_time = 0.012
[output]
trajectory_every = 0.002
"#,
    )
    .unwrap();
    let out = cb(&["run", "t.toml", "--out", "t"], &d);
    // Exit 1: the phases are cut short (`stop.max_time`), so the run ends
    // `time_limit`, not `done`; a panic (101) or a refusal (2) fails here.
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    assert!(
        String::from_utf8_lossy(&out.stdout).contains(": time_limit ("),
        "{out:?}"
    );
    let run = d.join("t");
    let fr = frames(&std::fs::read_to_string(run.join("trajectory.xyz")).unwrap());
    let settle: Vec<_> = fr.iter().filter(|f| f.0 == "settle").collect();
    let shot: Vec<_> = fr.iter().filter(|f| f.0 == "shot").collect();
    assert_eq!(settle.len() + shot.len(), fr.len());
    // settle 0.03 s (it cannot settle: thresholds 0), shot 0.012 s
    assert_eq!(settle.len(), 16, "settle frames");
    assert_eq!(shot.len(), 7, "shot frames");
    for (k, f) in settle.iter().enumerate() {
        assert!(
            (f.1 - 0.002 * k as f64).abs() < 1e-12,
            "settle frame {k} at {}",
            f.1
        );
        assert_eq!(f.2.len(), 40);
    }
    for (k, f) in shot.iter().enumerate() {
        assert!(
            (f.1 - 0.002 * k as f64).abs() < 1e-12,
            "shot frame {k} at {}",
            f.1
        );
        assert_eq!(f.2.len(), 41);
        assert_eq!(
            f.2.iter()
                .filter(|b| b.material == cannonball::scenario::params::Material::Ball)
                .count(),
            1
        );
    }
    // the first settle frame is the generated bed, the first shot frame's
    // beads are the settled bed (bed.xyz), the last shot frame is final.xyz
    let cfg: cannonball::scenario::Params =
        toml::from_str(&std::fs::read_to_string(run.join("config.toml")).unwrap()).unwrap();
    let generated = cannonball::engine::generate::generate_bed(&cfg, cfg.seed).unwrap();
    let key = |b: &cannonball::engine::BodyInit| (b.id, b.pos, b.radius, b.mass);
    let mut g: Vec<_> = generated.iter().map(key).collect();
    let mut f0: Vec<_> = settle[0].2.iter().map(key).collect();
    g.sort_by_key(|k| k.0);
    f0.sort_by_key(|k| k.0);
    assert_eq!(g, f0);
    let bed = cannonball::store::xyz::read_xyz(&run.join("bed.xyz"), |d| d).unwrap();
    let beads0: Vec<_> = shot[0]
        .2
        .iter()
        .filter(|b| b.material == cannonball::scenario::params::Material::Bead)
        .cloned()
        .collect();
    assert_eq!(bed, beads0);
    let fin = cannonball::store::xyz::read_xyz(&run.join("final.xyz"), |d| d).unwrap();
    assert_eq!(fin, shot[6].2);
    // the ball: placement, direction, then free flight under gravity
    let ztop = bed.iter().map(|b| b.pos.z).fold(f64::MIN, f64::max);
    let ball0 = shot[0]
        .2
        .iter()
        .find(|b| b.material == cannonball::scenario::params::Material::Ball)
        .unwrap();
    assert_eq!(ball0.id, 41);
    let th = 60f64.to_radians();
    let p0 = cannonball::engine::V3::new(0.06, 0.06, ztop + 0.03 + 0.02);
    let v0 = cannonball::engine::V3::new(0.0, -th.cos(), -th.sin()) * 2.0;
    assert!(
        (ball0.pos - p0).norm() < 1e-12,
        "ball at {} not {p0}",
        ball0.pos
    );
    assert!(
        (ball0.vel - v0).norm() < 1e-12,
        "ball moves {} not {v0}",
        ball0.vel
    );
    assert_eq!((ball0.radius, ball0.mass), (0.02, 0.3));
    let g = cannonball::engine::V3::new(0.0, 0.0, -9.81);
    for f in &shot[1..4] {
        let b =
            f.2.iter()
                .find(|b| b.material == cannonball::scenario::params::Material::Ball)
                .unwrap();
        let t = f.1;
        let want = p0 + v0 * t + g * (0.5 * t * t);
        assert!(
            (b.pos - want).norm() < 1e-9,
            "t = {t}: ball at {} not {want}",
            b.pos
        );
        assert!(
            (b.vel - (v0 + g * t)).norm() < 1e-9,
            "t = {t}: ball moves {}",
            b.vel
        );
    }
}

#[test]
fn a_renumbered_bed_of_1000_beads_restarts_the_shot_bit_identically() {
    // Beds of 1000 beads or more are stored in the engine's spatial order,
    // each bead under its original id; reloading one must give the very same
    // run (the same order, so the same sums, bit for bit).
    let d = tmp("bed1000");
    let scene = r#"
name = "big"
seed = 8
[box]
side = 0.2
[bed]
count = 1000
d_lo = 0.008
d_hi = 0.012
[ball]
diameter = 0.05
mass = 0.5
gap = 0.01
[settle]
min_time = 0.019
max_time = 0.02
[stop]
min_time = 0.015
max_time = 0.016
"#;
    std::fs::write(d.join("a.toml"), scene).unwrap();
    let again = scene
        .replace("d_hi = 0.012", "d_hi = 0.012\nfile = \"a/bed.xyz\"")
        .replace("[settle]\n", "[settle]\nenabled = false\n");
    std::fs::write(d.join("b.toml"), again).unwrap();
    assert!(
        cb(&["run", "a.toml", "--out", "a"], &d)
            .status
            .code()
            .is_some()
    );
    assert!(
        cb(&["run", "b.toml", "--out", "b"], &d)
            .status
            .code()
            .is_some()
    );
    let bed = cannonball::store::xyz::read_xyz(&d.join("a/bed.xyz"), |d| d).unwrap();
    let ids: Vec<u32> = bed.iter().map(|b| b.id).collect();
    let mut sorted = ids.clone();
    sorted.sort();
    assert_eq!(
        sorted,
        (1..=1000).collect::<Vec<u32>>(),
        "every bead under its id"
    );
    assert_ne!(ids, sorted, "a bed of 1000 beads is stored renumbered");
    let shot = |run: &str| -> Vec<(String, Vec<Option<u64>>)> {
        let cols = columns(&d.join(run));
        let phase = cols.iter().find(|c| c.0 == "phase").unwrap().1.clone();
        cols.into_iter()
            .map(|(n, v)| {
                let v = v
                    .into_iter()
                    .zip(&phase)
                    .filter(|(_, p)| **p == Some(1))
                    .map(|(x, _)| x)
                    .collect();
                (n, v)
            })
            .collect()
    };
    let (a, b) = (shot("a"), shot("b"));
    assert!(a[0].1.len() > 10);
    assert_eq!(a, b, "the shot from the stored bed must be bit-identical");
    assert_eq!(
        std::fs::read_to_string(d.join("a/final.xyz")).unwrap(),
        std::fs::read_to_string(d.join("b/final.xyz")).unwrap()
    );
}

#[test]
fn a_bed_file_without_masses_takes_the_mass_rule() {
    let d = tmp("massrule");
    std::fs::write(
        d.join("bed.xyz"),
        "2\nProperties=pos:R:3:radius:R:1\n0.05 0.05 0.01 0.01\n0.08 0.05 0.0075 0.0075\n",
    )
    .unwrap();
    std::fs::write(
        d.join("m.toml"),
        "name = \"m\"\n[box]\nside = 0.12\n[bed]\nfile = \"bed.xyz\"\nmass_rule = \"density\"\ndensity = 1000.0\n[integrator]\ndt = 2e-7\n[ball]\nenabled = false\n[settle]\nenabled = false\n[stop]\nmax_time = 0.002\n",
    )
    .unwrap();
    let out = cb(&["run", "m.toml", "--out", "m"], &d);
    // Exit 1, `time_limit` (`stop.max_time`): two beads resting on the
    // floor, whose only energy is their sinking into it (counted by the
    // drop bound; before, a yardstick of zero flagged them unstable).
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    assert!(
        String::from_utf8_lossy(&out.stdout).contains(": time_limit ("),
        "{out:?}"
    );
    let bed = cannonball::store::xyz::read_xyz(&d.join("m/bed.xyz"), |_| f64::NAN).unwrap();
    for b in &bed {
        let dd = 2.0 * b.radius;
        let m = 1000.0 * std::f64::consts::PI * dd.powi(3) / 6.0;
        assert!(
            (b.mass - m).abs() < 1e-15,
            "mass {} vs ρπd³/6 = {m}",
            b.mass
        );
    }
}

#[test]
fn a_name_that_is_not_one_plain_folder_is_a_config_error() {
    let d = tmp("names");
    for bad in [
        "",
        "a/b",
        "../up",
        "..",
        ".hidden",
        "a b",
        "a\\\\b",
        "/abs",
        "tab\\there",
    ] {
        // name on line 3, after a comment and the seed
        let text = format!("# a scenario\nseed = 1\nname = \"{bad}\"\n[bed]\ncount = 10\n");
        std::fs::write(d.join("bad.toml"), &text).unwrap();
        for cmd in ["run", "sweep"] {
            let out = cb(&[cmd, "bad.toml"], &d);
            assert_eq!(out.status.code(), Some(2), "{cmd} name = {bad:?}: {out:?}");
            let err = String::from_utf8_lossy(&out.stderr);
            assert!(
                err.contains("bad.toml:3:")
                    && err.contains("name = ")
                    && err.contains("is invalid"),
                "{cmd} {bad:?}: {err}"
            );
        }
    }
    // from the command line, named as such
    std::fs::write(d.join("ok.toml"), "name = \"ok\"\n").unwrap();
    let out = cb(&["run", "ok.toml", "--set", "name=\"x/y\""], &d);
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("--set name"),
        "{out:?}"
    );
    assert!(
        !d.join("reports").exists(),
        "a config error must write nothing"
    );
    // plain names pass, Unicode letters included
    for good in ["gamma", "gamma-2_b.v1", "ángulo", "N=2000,mu=0.5"] {
        std::fs::write(d.join("good.toml"), format!("name = \"{good}\"\n")).unwrap();
        let out = cb(&["sweep", "good.toml", "--dry-run"], &d);
        assert!(out.status.success(), "{good}: {out:?}");
    }
}

#[test]
fn timing_repeats_must_give_the_first_runs_results_bit_for_bit() {
    let d = tmp("repeats");
    std::fs::write(d.join("tiny.toml"), TINY).unwrap();
    let run = |out: &str, repeats: &str, differs: Option<&str>| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_cannonball"));
        c.args(["run", "tiny.toml", "--out", out, "--set"])
            .arg(format!("output.timing_repeats={repeats}"))
            .current_dir(&d);
        if let Some(k) = differs {
            c.env("CANNONBALL_TEST_REPEAT_DIFFERS", k);
        }
        let o = c.output().unwrap();
        let meta: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(d.join(out).join("meta.json")).unwrap())
                .unwrap();
        let series = cannonball::store::read_parquet(&d.join(out).join("series.parquet")).unwrap();
        (o, meta, series)
    };
    // Once, and three times: the same status, detail and series.
    let (o1, m1, s1) = run("once", "1", None);
    let (o3, m3, s3) = run("thrice", "3", None);
    assert_eq!(o1.status.code(), Some(1), "{o1:?}"); // time_limit, as above
    assert_eq!(o3.status.code(), o1.status.code(), "{o3:?}");
    assert_eq!(
        (&m3["status"], &m3["detail"]),
        (&m1["status"], &m1["detail"]),
        "{m3}"
    );
    assert_eq!(m3["timing_repeats"], 3);
    assert!(cannonball::exec::frame_differences(&s1, &s3).is_empty());
    // The third run made to differ (its ball 1e-9 faster): the run is
    // failed and says which repeat and what differed; its files are the
    // first run's.
    let (o, m, s) = run("differs", "3", Some("3"));
    assert_eq!(o.status.code(), Some(1), "{o:?}");
    assert_eq!(m["status"], "failed", "{m}");
    let detail = m["detail"].as_str().unwrap();
    assert!(
        detail.starts_with("output.timing_repeats: repeat 3 of 3 differs from the first run (")
            && detail.contains("series ")
            && detail.contains("ball_speed")
            && detail.contains("final state ")
            && detail.contains("large.v")
            && detail.ends_with("the run does not reproduce; its files are the first run's"),
        "{detail}"
    );
    assert!(cannonball::exec::frame_differences(&s1, &s).is_empty());
    // A repeat that is not run cannot differ: with two, the hook's third
    // never happens.
    let (o, m, _) = run("twice", "2", Some("3"));
    assert_eq!(o.status.code(), o1.status.code(), "{o:?}");
    assert_eq!(m["status"], m1["status"], "{m}");
    let _ = std::fs::remove_dir_all(&d);
}
