//! `cannonball run` end to end: files, formats, errors.

use std::path::{Path, PathBuf};
use std::process::Command;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("cb-run-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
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

fn cb(args: &[&str], dir: &Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_cannonball"))
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap()
}

#[test]
fn run_writes_every_file_and_never_overwrites() {
    let d = tmp("files");
    std::fs::write(d.join("tiny.toml"), TINY).unwrap();
    let out = cb(&["run", "tiny.toml", "--out", "r1"], &d);
    assert!(out.status.code().is_some(), "{out:?}");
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
            "--beads",
            "300",
            "--settle-steps",
            "50",
            "--impact-steps",
            "50",
        ],
        &d,
    );
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for k in ["settle_1t", "impact_1t", "settle_nt", "impact_nt"] {
        assert!(v[k].as_f64().unwrap() > 0.0, "{k}");
    }
    assert!(v["threads"].as_u64().unwrap() >= 1);
    assert!(v["peak_rss_bytes"].as_u64().unwrap() > 0);
    assert_eq!(v["identical"], true);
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
