#![allow(clippy::field_reassign_with_default)]
//! Scenarios, plans, the sweep executor, the bed cache, resume and rerun.

use std::path::{Path, PathBuf};

use cannonball::exec::{self, SweepOpts};
use cannonball::plan::{self, expand, repetition_seed};
use cannonball::scenario::{ScenarioError, load_str};
use cannonball::store;

mod common;
use common::bin;

fn tmp(tag: &str) -> common::Scratch {
    common::tmp_dir("sweep", tag)
}

/// A tiny scene: 60 beads in a 0.12 m box, short phases.
const TINY: &str = r#"
[box]
side = 0.12
[bed]
count = 60
[ball]
diameter = 0.05
mass = 0.5
gap = 0.02
[settle]
min_time = 0.02
max_time = 0.05
[stop]
min_time = 0.02
max_time = 0.04
"#;

fn tiny(name: &str, extra: &str) -> String {
    format!("name = \"{name}\"\ndescription = \"tiny\"\nseed = 11\n{extra}\n{TINY}")
}

fn sc(text: &str) -> Result<cannonball::scenario::Scenario, ScenarioError> {
    load_str(text, Path::new("s.toml"), &[])
}

fn err(text: &str) -> String {
    let e = match sc(text).and_then(|s| expand(&s)) {
        Ok(_) => panic!("expected an error for:\n{text}"),
        Err(e) => e,
    };
    e.to_string()
}

#[test]
fn axes_expand_as_a_cartesian_product() {
    let s = sc(r#"
name = "x"
repetitions = 3
[sweep]
"ball.angle" = [80, 90]
"bead.gamma" = { from = 100, to = 300, step = 25 }
"#)
    .unwrap();
    let p = expand(&s).unwrap();
    assert_eq!(p.points, 18);
    assert_eq!(p.runs.len(), 54);
    assert_eq!(p.columns(), vec!["ball.angle", "bead.gamma"]);
    // First axis (by key) slowest, repetitions innermost.
    let r = &p.runs[3 * 9 + 2];
    assert_eq!(r.point, 9);
    assert_eq!(r.repetition, 2);
    assert_eq!(r.params.ball.angle, 90.0);
    assert_eq!(r.params.bead.gamma, 100.0);
    assert_eq!(p.runs[5].params.bead.gamma, 125.0);
    // Integer parameters take integer axes, even written as floats.
    let s = sc("name='x'\n[sweep]\n\"bed.count\" = { linspace = [100, 300, 3] }\n").unwrap();
    let p = expand(&s).unwrap();
    let c: Vec<usize> = p.runs.iter().map(|r| r.params.bed.count).collect();
    assert_eq!(c, vec![100, 200, 300]);
    // Nested-table spelling is the same axis.
    let s = sc("name='x'\n[sweep.ball]\nangle = [70, 80]\n").unwrap();
    assert_eq!(expand(&s).unwrap().columns(), vec!["ball.angle"]);
    // No sweep: one point.
    let p = expand(&sc("name='x'\nrepetitions = 2").unwrap()).unwrap();
    assert_eq!((p.points, p.runs.len()), (1, 2));
}

#[test]
fn zipped_axes_advance_together() {
    let s = sc(r#"
name = "d"
repetitions = 2
[sweep]
"ball.angle" = [80, 90]
[[sweep.zip]]
"bed.d_lo" = [0.015, 0.02, 0.025]
"bed.d_hi" = [0.03, 0.025, 0.03]
"#)
    .unwrap();
    let p = expand(&s).unwrap();
    assert_eq!(p.points, 6);
    assert_eq!(p.runs.len(), 12);
    let pairs: Vec<(f64, f64)> = p
        .runs
        .iter()
        .filter(|r| r.repetition == 0 && r.params.ball.angle == 80.0)
        .map(|r| (r.params.bed.d_lo, r.params.bed.d_hi))
        .collect();
    assert_eq!(pairs, vec![(0.015, 0.03), (0.02, 0.025), (0.025, 0.03)]);
    let e = err(r#"
name = "d"
[[sweep.zip]]
"bed.d_lo" = [0.015, 0.02]
"bed.d_hi" = [0.03, 0.025, 0.03]
"#);
    assert!(e.contains("same length"), "{e}");
    assert!(e.starts_with("s.toml:4:"), "{e}");
}

#[test]
fn repetition_seeds_are_pinned_and_shared_by_points() {
    assert_eq!(
        [
            repetition_seed(2024, 0),
            repetition_seed(2024, 1),
            repetition_seed(2024, 4)
        ],
        GOLDEN_2024
    );
    let s =
        sc("name='x'\nseed = 2024\nrepetitions = 2\n[sweep]\n\"ball.angle\" = [80, 90]\n").unwrap();
    let p = expand(&s).unwrap();
    let seeds: Vec<u64> = p.runs.iter().map(|r| r.seed).collect();
    assert_eq!(seeds[0], seeds[2]);
    assert_eq!(seeds[1], seeds[3]);
    assert_ne!(seeds[0], seeds[1]);
    assert_eq!(seeds[0], GOLDEN_2024[0]);
    assert!(p.runs.iter().all(|r| r.params.seed == r.seed));
    // Common random numbers: the angle does not touch the bed, so the two
    // points of one repetition share one settled bed.
    assert_eq!(p.runs[0].bed_key, p.runs[2].bed_key);
    assert_ne!(p.runs[0].bed_key, p.runs[1].bed_key);
    assert_eq!(p.beds(), 2);
}

const GOLDEN_2024: [u64; 3] = [
    3080959604347521991,
    18123447844947586703,
    12758052663091535568,
];

#[test]
fn run_ids_are_stable_under_formatting_and_change_with_physics() {
    let a = "name = 'x'\nseed = 3\n[bead]\ngamma = 150.0\nmu = 0.5\n[ball]\nangle = 80\n";
    let b = "seed=3\n\n[ball]\n  angle   = 80.0\n[bead]\nmu=0.5\ngamma=150\nname_is_not_here=0\n";
    let b = b.replace("name_is_not_here=0\n", "") + "";
    let b =
        format!("name = 'other'\ndescription = 'changed'\n{b}\n[output]\nsample_every = 0.002\n");
    let id = |t: &str| expand(&sc(t).unwrap()).unwrap().runs[0].run_id.clone();
    assert_eq!(id(a), id(&b));
    let c = a.replace("mu = 0.5", "mu = 0.50000001");
    assert_ne!(id(a), id(&c));
    let d = a.replace("seed = 3", "seed = 4");
    assert_ne!(id(a), id(&d));
    assert_eq!(id(a).len(), 12);
}

fn dry_ids(file: &Path, args: &[&str], env: &[(&str, &str)]) -> Vec<String> {
    let mut c = bin();
    c.arg("sweep").arg(file).arg("--dry-run").args(args);
    for (k, v) in env {
        c.env(k, v);
    }
    let o = c.output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8(o.stdout).unwrap();
    assert!(out.contains("total: "), "{out}");
    out.lines()
        .skip(1)
        .filter(|l| !l.starts_with("total"))
        .map(|l| l.split_whitespace().next().unwrap().to_string())
        .collect()
}

#[test]
fn layering_defaults_file_set_env() {
    let d = tmp("layer");
    let f = d.join("l.toml");
    std::fs::write(&f, "name = 'l'\n[bead]\ngamma = 120.0\n").unwrap();
    let g = |v: &str| {
        let f2 = d.join(format!("g{v}.toml"));
        std::fs::write(&f2, format!("name = 'l'\n[bead]\ngamma = {v}\n")).unwrap();
        dry_ids(&f2, &[], &[])
    };
    let file = dry_ids(&f, &[], &[]);
    let set = dry_ids(&f, &["--set", "bead.gamma=150"], &[]);
    let env = dry_ids(
        &f,
        &["--set", "bead.gamma=150"],
        &[("CANNONBALL_BEAD__GAMMA", "175")],
    );
    assert_eq!(file, g("120.0"));
    assert_eq!(set, g("150.0"));
    assert_eq!(env, g("175.0"));
    assert_ne!(file, set);
    // Provenance records where each non-default value came from.
    let s = load_str(
        "name='l'\n[bead]\ngamma = 120.0\n",
        Path::new("l.toml"),
        &["ball.angle=80".into()],
    )
    .unwrap();
    assert_eq!(s.provenance["bead.gamma"], "file");
    assert_eq!(s.provenance["ball.angle"], "--set");
}

#[test]
fn every_shipped_scenario_loads_expands_and_passes_check() {
    // The files the README and docs/ tell users to run: each loads, expands into
    // its plan, and `cannonball check` passes it (exit 0), except the
    // stiff suite, which holds steps beyond the limit on purpose (exit 2).
    let files = shipped();
    assert!(files.len() >= 14, "{files:?}");
    for f in &files {
        let name = f.display().to_string();
        let s = cannonball::scenario::load(f, &[]).unwrap_or_else(|e| panic!("{e}"));
        let plan = expand(&s).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(!plan.runs.is_empty(), "{name}");
        let out = bin().args(["check", &name]).output().unwrap();
        let want = if name.ends_with("stiff.toml") { 2 } else { 0 };
        assert_eq!(
            out.status.code(),
            Some(want),
            "{name}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

/// Every shipped scenario file, sorted.
fn shipped() -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let mut files = Vec::new();
    for dir in [root.clone(), root.join("study")] {
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "toml") {
                files.push(p);
            }
        }
    }
    files.sort();
    files
}

#[test]
fn every_shipped_scenario_passes_the_default_energy_guards() {
    // The first and last point of every shipped sweep (the ends of its
    // axes), on a bed cut to 300 beads (the default profile's) and
    // shortened phases, under the default guards: no energy guard may
    // fire. The stiff suite's points
    // past their predicted limit are left out (they are meant to fail);
    // its 0.9 points are the closest a stable run comes to its limit.
    // (The whole sweeps, at full size, are docs/' measurements.)
    // Points whose beds have one key share one settle, as a sweep's runs
    // do (the settle was most of this test's time: 5 of the study scenes'
    // 9 points settle one 2000-bead bed).
    use cannonball::engine::run::{
        Collect, Instability, PreparedBed, prepare_bed, shoot, simulate,
    };
    let mut worst = (0.0f64, 0.0f64, 0.0f64);
    let mut ran = 0;
    let mut beds: std::collections::HashMap<String, PreparedBed> = Default::default();
    let files = shipped();
    for f in &files {
        let name = f.display().to_string();
        let s = cannonball::scenario::load(f, &[]).unwrap_or_else(|e| panic!("{e}"));
        let plan = expand(&s).unwrap_or_else(|e| panic!("{name}: {e}"));
        let mut points: Vec<&plan::PlannedRun> = plan
            .runs
            .iter()
            .filter(|r| r.repetition == 0)
            .filter(|r| {
                r.params
                    .integrator
                    .dt_limit_fraction
                    .is_none_or(|x| x <= 0.9)
            })
            .collect();
        points.dedup_by_key(|r| r.point);
        let ends = [points.first(), points.last()];
        let mut seen = std::collections::BTreeSet::new();
        for r in ends.into_iter().flatten() {
            if !seen.insert(r.point) {
                continue;
            }
            let mut p = r.params.clone();
            // The study's walls feed energy in (restitution 2.19): on a bed
            // cut down, a bead has room to be pumped between them until the
            // step no longer resolves it, which the gain guard rightly stops
            // (at full size, 10 of the study sweeps' 100 runs, none of these
            // points). So the study's scenes keep their bed and settle.
            if p.profile.is_default() {
                p.bed.count = p.bed.count.min(300);
                p.settle.max_time = p.settle.max_time.min(0.3);
                p.settle.min_time = p.settle.min_time.min(p.settle.max_time);
            }
            p.stop.max_time = p.stop.max_time.min(0.15);
            p.stop.min_time = p.stop.min_time.min(p.stop.max_time);
            cannonball::engine::preflight::resolve_dt(&mut p).unwrap();
            let o = match plan::bed_key(&p) {
                Some(key) => {
                    let bed = beds.entry(key).or_insert_with(|| {
                        prepare_bed(&p, None, &mut Collect::default())
                            .unwrap_or_else(|e| panic!("{name} point {}: {e}", r.point))
                    });
                    shoot(&p, bed, &mut Collect::default()).0
                }
                None => {
                    simulate(&p, None, &mut Collect::default())
                        .unwrap_or_else(|e| panic!("{name} point {}: {e}", r.point))
                        .0
                }
            };
            for ph in o.settle.iter().chain(o.shot.iter()) {
                // The cut-down bed is thin: a 20 m/s ball can reach the
                // floor through it and trip the overlap guard, which is
                // not what this test is about; the energy guards must not
                // fire.
                assert!(
                    ph.cause
                        .is_none_or(|c| !c.made_energy() && c != Instability::Chatter),
                    "{name} point {} ({:?}): {}",
                    r.point,
                    ph.phase,
                    ph.detail
                );
                let e = ph.energy;
                worst.0 = worst.0.max(e.max_gain_ratio);
                worst.1 = worst.1.max(e.dissipated_ratio);
                worst.2 = worst.2.max(e.max_residual_ratio);
            }
            ran += 1;
        }
    }
    assert!(ran > files.len(), "{ran} runs of {} files", files.len());
    println!(
        "{ran} runs on {} settled beds: largest gain {:.3e}, dissipation {:.3}, residual {:.3e} of the available energy",
        beds.len(),
        worst.0,
        worst.1,
        worst.2
    );
}

#[test]
fn set_repetitions_changes_the_plan_and_refuses_a_bad_count() {
    let text = tiny(
        "r",
        "repetitions = 2\n[sweep]\n\"bead.gamma\" = [100.0, 200.0]",
    );
    let with = |sets: &[&str]| {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        load_str(&text, Path::new("r.toml"), &sets)
    };
    assert_eq!(with(&[]).unwrap().repetitions, 2);
    let five = with(&["repetitions=5"]).unwrap();
    assert_eq!(five.repetitions, 5);
    assert_eq!(
        expand(&five).unwrap().runs.len(),
        10,
        "2 points x 5 repetitions"
    );
    for bad in ["repetitions=0", "repetitions=2.5", "repetitions=many"] {
        let e = with(&[bad]).unwrap_err().to_string();
        assert!(
            e.contains(&format!("--set {bad}")) && e.contains("integer"),
            "{bad}: {e}"
        );
    }
}

#[test]
fn errors_point_at_the_place() {
    let e = err("name = 'x'\n[bead]\ngamma = [1,\n");
    assert!(e.starts_with("s.toml:3:"), "{e}");
    let e = err("name = 'x'\n[bead]\ngamma = 'a lot'\n");
    assert!(e.starts_with("s.toml:3:9"), "{e}");
    let e = err("name = 'x'\n[bead]\ngamam = 3.0\n");
    assert!(e.contains("did you mean `gamma`"), "{e}");
    assert!(e.starts_with("s.toml:3:"), "{e}");
    let e = err("name = 'x'\n[bed]\nd_lo = 0.04\nd_hi = 0.03\n");
    assert!(e.contains("bed.d_lo") && e.contains("bed.d_hi"), "{e}");
    assert!(e.starts_with("s.toml:3:"), "{e}");
    let e = err("name = 'x'\n[ball]\nangle = 190.0\n");
    assert!(
        e.contains("ball.angle") && e.starts_with("s.toml:3:"),
        "{e}"
    );
    let e = err("name = 'x'\n[integrator]\ndt = 0.0\n");
    assert!(e.contains("integrator.dt") && e.contains("> 0"), "{e}");
    let e = err("name = 'x'\n[ball]\nmass = -1.0\n");
    assert!(e.contains("ball.mass"), "{e}");
    let e = err("name = 'x'\nrepetitions = 0\n");
    assert!(
        e.contains("repetitions") && e.starts_with("s.toml:2:"),
        "{e}"
    );
    let e = err("name = 'x'\n[box]\nside = 0.025\n");
    assert!(e.contains("bed.d_hi") && e.contains("fit the box"), "{e}");
    // Sweep errors.
    let e = err("name = 'x'\n[sweep]\n\"ball.angle\" = []\n");
    assert!(e.contains("empty") && e.starts_with("s.toml:3:"), "{e}");
    let e = err("name = 'x'\n[sweep]\n\"bead.gama\" = [1.0]\n");
    assert!(e.contains("did you mean `bead.gamma`"), "{e}");
    assert!(e.starts_with("s.toml:3:"), "{e}");
    let e = err("name = 'x'\n\n[sweep]\n\"ball.angle\" = [90.0, 185.0]\n");
    assert!(
        e.contains("ball.angle") && e.contains("s.toml:4:") && e.contains("point 1"),
        "{e}"
    );
    let e = err("name = 'x'\n[sweep]\n\"bead.gamma\" = { from = 300, to = 100, step = 25 }\n");
    assert!(e.contains("empty"), "{e}");
    for bad in ["../up", "/abs", "a/b", "..", "", ".x", "a b", "a\\b", "a:b"] {
        let e = err(&format!("seed = 1\nname = {bad:?}\n"));
        assert!(
            e.starts_with("s.toml:2:") && e.contains("name = ") && e.contains("is invalid"),
            "{bad:?}: {e}"
        );
    }
    let long = "n".repeat(101);
    let e = err(&format!("name = {long:?}\n"));
    assert!(e.contains("at most 100"), "{e}");
    // a swept name is checked per point
    let e = err("name = 'x'\n[sweep]\nname = ['a', 'b/c']\n");
    assert!(e.contains("s.toml:3:") && e.contains("point 1"), "{e}");
}

#[test]
fn config_errors_exit_2_and_write_nothing() {
    let d = tmp("exit2");
    let f = d.join("bad.toml");
    std::fs::write(&f, "name = 'bad'\n[sweep]\n\"ball.angel\" = [80.0]\n").unwrap();
    let root = d.join("reports");
    let o = bin()
        .arg("sweep")
        .arg(&f)
        .arg("--root")
        .arg(&root)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("error:") && e.contains("ball.angle") && e.contains(":3:"),
        "{e}"
    );
    assert!(!root.exists());
}

#[test]
fn overriding_a_sweep_axis_is_refused_with_its_place() {
    let d = tmp("axis-set");
    let f = d.join("ax.toml");
    std::fs::write(
        &f,
        "name = 'ax'\n[bead]\ngamma = 120.0\n[sweep]\n\"bead.gamma\" = [100.0, 200.0]\n",
    )
    .unwrap();
    let root = d.join("reports");
    let run = |args: &[&str], env: &[(&str, &str)]| {
        let mut c = bin();
        c.arg("sweep").arg(&f).arg("--root").arg(&root).args(args);
        for (k, v) in env {
            c.env(k, v);
        }
        c.output().unwrap()
    };
    // Even at the default value: the axis would silently win.
    for (args, env, layer) in [
        (vec!["--set", "bead.gamma=100"], vec![], "--set bead.gamma"),
        (
            vec![],
            vec![("CANNONBALL_BEAD__GAMMA", "150")],
            "CANNONBALL_BEAD__GAMMA",
        ),
    ] {
        let o = run(&args, &env);
        assert_eq!(o.status.code(), Some(2));
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(
            e.contains(layer) && e.contains("sweep axis") && e.contains("ax.toml:5:"),
            "{e}"
        );
        assert!(!root.exists());
    }
    // Other keys still layer over the file.
    assert_eq!(dry_ids(&f, &["--set", "bead.mu=0.4"], &[]).len(), 2);
}

#[test]
fn zipped_axes_make_one_summary_with_every_pair_labelled() {
    let d = tmp("zip-report");
    let text = tiny(
        "zr",
        "[[sweep.zip]]\n\"bed.d_lo\" = [0.008, 0.01, 0.009]\n\"bed.d_hi\" = [0.016, 0.016, 0.012]\n",
    )
    // Stop each phase at its min_time: the runs end `done`.
    .replace("[settle]\n", "[settle]\nke_threshold = 1e3\ndelta_threshold = 1e3\n")
    .replace("[stop]\n", "[stop]\nke_threshold = 1e3\ndelta_threshold = 1e3\n");
    let p = expand(&sc(&text).unwrap()).unwrap();
    let sum = exec::sweep(&p, &d, &SweepOpts::default()).unwrap();
    assert_eq!(
        sum.by_status
            .get(&exec::RunEnd::Stored(cannonball::store::Status::Done)),
        Some(&3),
        "{sum:?}"
    );
    cannonball::report::build_report(&d.join("zr")).unwrap();
    let fig = d.join("zr/fig");
    // The zipped keys advance together: one panel, not one per d_hi value.
    assert!(fig.join("sum_ke_g0.svg").exists());
    assert!(!fig.join("sum_ke_g1.svg").exists());
    let svg = std::fs::read_to_string(fig.join("sum_ke_g0.svg")).unwrap();
    // d_hi repeats (0.016 twice): the points are categories, each pair labelled.
    for pair in ["0.016 / 0.008", "0.016 / 0.01", "0.012 / 0.009"] {
        assert_eq!(svg.matches(pair).count(), 1, "{pair} in\n{svg}");
    }
    assert!(svg.contains("bed.d_hi / bed.d_lo [m]"));
}

fn ids_of_plan(dir: &Path) -> Vec<String> {
    let t = std::fs::read_to_string(dir.join("plan.csv")).unwrap();
    t.lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap().to_string())
        .collect()
}

#[test]
fn bed_cache_hits_misses_and_matches_a_fresh_run() {
    let d = tmp("cache");
    let s = sc(&tiny(
        "cache",
        "repetitions = 1\n[sweep]\n\"ball.angle\" = [80.0, 90.0]\n",
    ))
    .unwrap();
    let p = expand(&s).unwrap();
    assert_eq!(p.beds(), 1);
    let opts = SweepOpts {
        threads: 2,
        ..SweepOpts::default()
    };
    let sum = exec::sweep(&p, &d, &opts).unwrap();
    assert_eq!((sum.ran, sum.beds_computed, sum.beds_cached), (2, 1, 0));
    // Resume: nothing to do.
    let sum = exec::sweep(&p, &d, &opts).unwrap();
    assert_eq!((sum.ran, sum.skipped), (0, 2));
    // --force reruns, the bed comes from the cache; old runs are moved aside.
    let forced = SweepOpts {
        force: true,
        ..opts.clone()
    };
    let sum = exec::sweep(&p, &d, &forced).unwrap();
    assert_eq!((sum.ran, sum.beds_computed, sum.beds_cached), (2, 0, 1));
    let aside = std::fs::read_dir(d.join("cache/runs"))
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .file_name()
                .to_string_lossy()
                .contains(".old-")
        })
        .count();
    assert_eq!(aside, 2);
    // A change of settle physics is a miss.
    let s2 = sc(&tiny(
        "cache",
        "repetitions = 1\n[bead]\ngamma = 150.0\n[sweep]\n\"ball.angle\" = [80.0]\n",
    ))
    .unwrap();
    let p2 = expand(&s2).unwrap();
    assert_ne!(p2.runs[0].bed_key, p.runs[0].bed_key);
    let sum = exec::sweep(&p2, &d, &opts).unwrap();
    assert_eq!((sum.ran, sum.beds_computed, sum.beds_cached), (1, 1, 0));
    // The shot from the cached bed equals a run computed from scratch.
    for r in &p.runs {
        let fresh = d.join(format!("fresh-{}", r.run_id));
        let m = exec::run_to_dir(&r.params, &fresh, &mut |_, _| {}).unwrap();
        assert!(!m.bed_cached);
        assert_eq!(m.settle_wall_time_s, None);
        let a = store::read_parquet(&fresh.join("series.parquet")).unwrap();
        let b = store::read_parquet(&d.join("cache/runs").join(&r.run_id).join("series.parquet"))
            .unwrap();
        assert!(a.height() > 10);
        assert_eq!(exec::frame_differences(&a, &b), Vec::<String>::new());
        let mb: store::Meta = serde_json::from_str(
            &std::fs::read_to_string(d.join("cache/runs").join(&r.run_id).join("meta.json"))
                .unwrap(),
        )
        .unwrap();
        assert!(mb.bed_cached);
        // The shared bed's settle time is kept apart from the shot's.
        assert!(mb.settle_wall_time_s.is_some_and(|s| s > 0.0), "{mb:?}");
        assert_eq!(mb.status, m.status);
        assert_eq!(mb.shot, m.shot);
        assert_eq!(mb.settle, m.settle);
    }
    // Layout for the report.
    let dir = d.join("cache");
    let ids = ids_of_plan(&dir);
    assert_eq!(ids.len(), 1); // plan.csv is the last plan swept (p2)
    let sj: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("sweep.json")).unwrap()).unwrap();
    assert_eq!(sj["name"], "cache");
    assert_eq!(sj["axes"][0]["key"], "ball.angle");
    assert!(sj["wall_time_s"].as_f64().unwrap() > 0.0);
    assert!(
        std::fs::read_to_string(dir.join("sweep.log"))
            .unwrap()
            .lines()
            .count()
            >= 6
    );
}

#[test]
fn rerun_is_bit_identical() {
    let d = tmp("rerun");
    let s = sc(&tiny(
        "rr",
        "repetitions = 2\n[sweep]\n\"ball.angle\" = [85.0]\n",
    ))
    .unwrap();
    let p = expand(&s).unwrap();
    exec::sweep(&p, &d, &SweepOpts::default()).unwrap();
    let run = d.join("rr/runs").join(&p.runs[1].run_id);
    let r = exec::rerun(&run).unwrap();
    assert!(r.identical, "{:?}", r.differences);
    assert_eq!(r.run_id, p.runs[1].run_id);
    let o = bin().arg("rerun").arg(&run).output().unwrap();
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stdout).contains("bit-identical: yes"));
    // A run whose stored series was tampered with is not identical.
    let other = d.join("rr/runs").join(&p.runs[0].run_id);
    std::fs::copy(other.join("series.parquet"), run.join("series.parquet")).unwrap();
    let r = exec::rerun(&run).unwrap();
    assert!(!r.identical);
}

#[test]
fn a_killed_sweep_resumes_and_runs_each_run_once() {
    let d = tmp("kill");
    let f = d.join("k.toml");
    std::fs::write(
        &f,
        tiny(
            "kill",
            "repetitions = 2\n[sweep]\n\"ball.angle\" = [75.0, 85.0, 90.0]\n",
        ),
    )
    .unwrap();
    let root = d.join("reports");
    let runs = root.join("kill/runs");
    let done = |r: &Path| -> Vec<String> {
        std::fs::read_dir(r)
            .map(|rd| {
                rd.flatten()
                    .map(|e| e.file_name().to_string_lossy().to_string())
                    .filter(|n| !n.starts_with('.'))
                    .collect()
            })
            .unwrap_or_default()
    };
    // Killed as SIGKILL would, right after its second run is stored
    // (`CANNONBALL_TEST_DIE_AFTER_RUNS`): no race with the clock.
    let killed = bin()
        .arg("sweep")
        .arg(&f)
        .arg("-j")
        .arg("1")
        .args(["--set", "bed.count=150"])
        .arg("--root")
        .arg(&root)
        .env("CANNONBALL_TEST_DIE_AFTER_RUNS", "2")
        .output()
        .unwrap();
    use std::os::unix::process::ExitStatusExt;
    assert_eq!(killed.status.signal(), Some(9), "{killed:?}");
    let before = done(&runs);
    assert_eq!(before.len(), 2, "{before:?}");
    let metas: Vec<String> = before
        .iter()
        .map(|id| std::fs::read_to_string(runs.join(id).join("meta.json")).unwrap())
        .collect();
    let o = bin()
        .arg("sweep")
        .arg(&f)
        .arg("-j")
        .arg("1")
        .args(["--set", "bed.count=150"])
        .arg("--root")
        .arg(&root)
        .output()
        .unwrap();
    // The tiny runs hit stop.max_time (status time_limit), so the sweep
    // reports them and exits 1; a config or store error would be 2.
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    assert!(String::from_utf8_lossy(&o.stdout).contains("time_limit 6"));
    let ids = ids_of_plan(&root.join("kill"));
    assert_eq!(ids.len(), 6);
    let mut after = done(&runs);
    after.sort();
    let mut want = ids.clone();
    want.sort();
    assert_eq!(after, want);
    for id in &ids {
        assert!(runs.join(id).join("meta.json").exists());
        assert!(runs.join(id).join("series.parquet").exists());
    }
    // The runs finished before the kill were not run again.
    for (id, m) in before.iter().zip(&metas) {
        assert_eq!(
            &std::fs::read_to_string(runs.join(id).join("meta.json")).unwrap(),
            m
        );
    }
    let log = std::fs::read_to_string(root.join("kill/sweep.log")).unwrap();
    for id in &ids {
        let n = log
            .lines()
            .filter(|l| l.contains(&format!(" {id} point=")))
            .count();
        assert_eq!(n, 1, "{id} logged {n} times: each run runs once");
    }
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains(&format!("{} already stored", before.len())),
        "{out}"
    );
    // A third invocation has nothing to do.
    let o = bin()
        .arg("sweep")
        .arg(&f)
        .args(["--set", "bed.count=150"])
        .arg("--root")
        .arg(&root)
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&o.stdout).contains("0 ran, 6 already stored"));
    let _ = plan::value_text(&serde_json::json!(1));
}

/// `tiny` runs that end `done` (each phase stops at its min_time).
fn tiny_done(name: &str, extra: &str) -> String {
    tiny(name, extra)
        .replace(
            "[settle]\n",
            "[settle]\nke_threshold = 1e3\ndelta_threshold = 1e3\n",
        )
        .replace(
            "[stop]\n",
            "[stop]\nke_threshold = 1e3\ndelta_threshold = 1e3\n",
        )
}

/// Stored runs of a sweep: run id → meta.json text (hidden folders left out).
fn stored(runs: &Path) -> std::collections::BTreeMap<String, String> {
    std::fs::read_dir(runs)
        .map(|rd| {
            rd.flatten()
                .map(|e| e.file_name().to_string_lossy().to_string())
                .filter(|n| !n.starts_with('.'))
                .map(|n| {
                    let m = std::fs::read_to_string(runs.join(&n).join("meta.json")).unwrap();
                    (n, m)
                })
                .collect()
        })
        .unwrap_or_default()
}

fn status_of(meta: &str) -> String {
    let v: serde_json::Value = serde_json::from_str(meta).unwrap();
    v["status"].as_str().unwrap().to_string()
}

#[test]
fn a_failing_run_does_not_stop_the_others_and_retry_failed_reruns_only_it() {
    // bed.max_height = 1 mm cannot hold 60 beads: that run fails (stored
    // as failed, with why); the two others run to `done`.
    let d = tmp("failing");
    let f = d.join("f.toml");
    std::fs::write(
        &f,
        tiny_done("fail", "[sweep]\n\"bed.max_height\" = [1.0, 0.001, 1.5]\n"),
    )
    .unwrap();
    let root = d.join("reports");
    let runs = root.join("fail/runs");
    let sweep = |args: &[&str]| {
        bin()
            .arg("sweep")
            .arg(&f)
            .args(["-j", "1", "--root"])
            .arg(&root)
            .args(args)
            .output()
            .unwrap()
    };
    let o = sweep(&[]);
    assert_eq!(o.status.code(), Some(1), "{o:?}");
    let first = stored(&runs);
    assert_eq!(first.len(), 3, "{first:?}");
    let failed: Vec<&String> = first
        .keys()
        .filter(|k| status_of(&first[*k]) == "failed")
        .collect();
    assert_eq!(failed.len(), 1, "{first:?}");
    let failed = failed[0].clone();
    assert!(
        first[&failed].contains("bed.max_height"),
        "{}",
        first[&failed]
    );
    assert!(
        first
            .iter()
            .filter(|(k, _)| **k != failed)
            .all(|(_, m)| status_of(m) == "done"),
        "{first:?}"
    );
    // Again: nothing runs, the failed run is kept as it is.
    let o = sweep(&[]);
    assert_eq!(o.status.code(), Some(1));
    assert_eq!(stored(&runs), first);
    // --retry-failed reruns the failed run only; the old one is moved aside.
    let o = sweep(&["--retry-failed"]);
    assert_eq!(o.status.code(), Some(1), "it fails again: {o:?}");
    let after = stored(&runs);
    assert_eq!(after.len(), 3);
    for (id, m) in &first {
        if *id == failed {
            assert_ne!(&after[id], m, "the failed run was not rerun");
            assert_eq!(status_of(&after[id]), "failed");
        } else {
            assert_eq!(&after[id], m, "a done run was rerun");
        }
    }
    let aside: Vec<String> = std::fs::read_dir(&runs)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().to_string())
        .filter(|n| n.contains(".old-"))
        .collect();
    assert_eq!(aside.len(), 1, "{aside:?}");
    assert!(
        aside[0].starts_with(&format!(".{failed}.old-")),
        "{aside:?}"
    );
}

#[test]
fn fail_fast_stops_starting_runs_after_the_first_failure() {
    // Every point fails (no bed fits 1–3 mm), so whatever the order, one run
    // is stored and two are never started; without --fail-fast all three run.
    let d = tmp("failfast");
    let f = d.join("ff.toml");
    std::fs::write(
        &f,
        tiny_done(
            "ff",
            "[sweep]\n\"bed.max_height\" = [0.001, 0.002, 0.003]\n",
        ),
    )
    .unwrap();
    let root = d.join("reports");
    let o = bin()
        .arg("sweep")
        .arg(&f)
        .args(["-j", "1", "--fail-fast", "--root"])
        .arg(&root)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1), "{o:?}");
    let runs = stored(&root.join("ff/runs"));
    assert_eq!(runs.len(), 1, "{runs:?}");
    assert!(runs.values().all(|m| status_of(m) == "failed"));
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("2 not started"),
        "{o:?}"
    );
    let o = bin()
        .arg("sweep")
        .arg(&f)
        .args(["-j", "1", "--root"])
        .arg(&root)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert_eq!(stored(&root.join("ff/runs")).len(), 3);
}

#[test]
fn validate_refuses_each_bad_value_and_accepts_its_boundary() {
    use cannonball::scenario::Params;
    use cannonball::scenario::params::{BodySpec, Material};
    use cannonball::scenario::validate::validate;
    type Edit = fn(&mut Params);
    let keys = |e: Edit| {
        let mut p = Params::default();
        e(&mut p);
        validate(&p).into_iter().map(|i| i.key).collect::<Vec<_>>()
    };
    assert_eq!(keys(|_| {}), Vec::<String>::new(), "the defaults are sound");
    const NAN: f64 = f64::NAN;
    const INF: f64 = f64::INFINITY;
    let body = || BodySpec {
        pos: [0.1, 0.1, 0.1],
        vel: [0.0; 3],
        diameter: 0.02,
        mass: 0.1,
        material: Material::Bead,
    };
    // (key, edits that must be refused naming the key, edits at the edge of
    // the legal range that must pass)
    let rows: Vec<(&str, Vec<Edit>, Vec<Edit>)> = vec![
        (
            "name",
            vec![|p| p.name = "n".repeat(101)],
            vec![|p| p.name = "n".repeat(100)],
        ),
        (
            "box.side",
            vec![
                |p| p.container.side = 0.0,
                |p| p.container.side = -0.4,
                |p| p.container.side = INF,
                |p| p.container.side = NAN,
            ],
            vec![],
        ),
        (
            "box.escape_height",
            vec![|p| p.container.escape_height = 0.0, |p| {
                p.container.escape_height = NAN
            }],
            vec![|p| p.container.escape_height = 1e-9],
        ),
        (
            "gravity.vector",
            vec![|p| p.gravity.vector = [NAN, 0.0, 0.0], |p| {
                p.gravity.vector = [0.0, 0.0, -INF]
            }],
            vec![|p| p.gravity.vector = [0.0; 3]],
        ),
        (
            "bed.d_lo",
            vec![|p| p.bed.d_lo = 0.0, |p| p.bed.d_lo = 0.0301, |p| {
                p.bed.d_lo = NAN
            }],
            vec![|p| p.bed.d_lo = 0.03],
        ),
        (
            "bed.d_hi",
            vec![|p| p.bed.d_hi = -1.0, |p| p.bed.d_hi = 0.4, |p| {
                p.bed.d_lo = 0.5;
                p.bed.d_hi = 0.5
            }],
            vec![|p| p.bed.d_hi = 0.399, |p| {
                p.bed.count = 0;
                p.bed.d_lo = 0.5;
                p.bed.d_hi = 0.5
            }],
        ),
        (
            "bed.p_mass",
            vec![|p| p.bed.p_mass = 0.0],
            vec![|p| p.bed.p_mass = 1e-9],
        ),
        (
            "bed.density",
            vec![|p| p.bed.density = 0.0],
            vec![|p| p.bed.density = 1e-9],
        ),
        ("bed.max_height", vec![|p| p.bed.max_height = 0.0], vec![]),
        (
            "bed.attempts",
            vec![|p| p.bed.attempts = 0],
            vec![|p| p.bed.attempts = 1],
        ),
        (
            "bead.kn",
            vec![|p| p.bead.kn = 0.0, |p| p.bead.kn = INF],
            vec![|p| p.bead.kn = 1e-9],
        ),
        (
            "bead.kt",
            vec![|p| p.bead.kt = -1.0, |p| p.bead.kt = NAN],
            vec![|p| p.bead.kt = 0.0],
        ),
        (
            "bead.gamma",
            vec![|p| p.bead.gamma = -1e-9],
            vec![|p| p.bead.gamma = 0.0],
        ),
        (
            "bead.mu",
            vec![|p| p.bead.mu = -1e-9, |p| p.bead.mu = INF],
            vec![|p| p.bead.mu = 0.0],
        ),
        (
            "wall.kn",
            vec![|p| p.wall.kn = 0.0],
            vec![|p| p.wall.kn = 1e-9],
        ),
        (
            "wall.kt",
            vec![|p| p.wall.kt = -1.0],
            vec![|p| p.wall.kt = 0.0],
        ),
        (
            "wall.gamma",
            vec![|p| p.wall.gamma = -1.0],
            vec![|p| p.wall.gamma = 0.0],
        ),
        (
            "wall.mu",
            vec![|p| p.wall.mu = -1.0],
            vec![|p| p.wall.mu = 0.0],
        ),
        (
            "ball.kn",
            vec![|p| p.ball.kn = 0.0],
            vec![|p| p.ball.kn = 1e-9],
        ),
        (
            "ball.kt",
            vec![|p| p.ball.kt = -1.0],
            vec![|p| p.ball.kt = 0.0],
        ),
        (
            "ball.gamma",
            vec![|p| p.ball.gamma = -1.0],
            vec![|p| p.ball.gamma = 0.0],
        ),
        (
            "ball.mu",
            vec![|p| p.ball.mu = -1.0],
            vec![|p| p.ball.mu = 0.0],
        ),
        (
            "ball.wall_kn",
            vec![|p| p.ball.wall_kn = 0.0, |p| p.ball.wall_kn = NAN],
            vec![|p| p.ball.wall_kn = 1e-9],
        ),
        (
            "ball.wall_kt",
            vec![|p| p.ball.wall_kt = -1.0, |p| p.ball.wall_kt = INF],
            vec![|p| p.ball.wall_kt = 0.0],
        ),
        (
            "ball.wall_gamma",
            vec![|p| p.ball.wall_gamma = -1.0],
            vec![|p| p.ball.wall_gamma = 0.0],
        ),
        (
            "ball.wall_mu",
            vec![|p| p.ball.wall_mu = -1.0],
            vec![|p| p.ball.wall_mu = 0.0],
        ),
        (
            "ball.diameter",
            vec![|p| p.ball.diameter = 0.0, |p| p.ball.diameter = 0.4],
            vec![
                |p| p.ball.diameter = 0.399,
                |p| {
                    p.ball.enabled = false;
                    p.ball.diameter = 0.4
                },
                |p| {
                    p.container.walls = false;
                    p.ball.diameter = 0.4
                },
            ],
        ),
        (
            "ball.mass",
            vec![|p| p.ball.mass = 0.0],
            vec![|p| p.ball.mass = 1e-9],
        ),
        (
            "ball.speed",
            vec![|p| p.ball.speed = -1.0, |p| p.ball.speed = INF],
            vec![|p| p.ball.speed = 0.0],
        ),
        (
            "ball.gap",
            vec![|p| p.ball.gap = -1e-9],
            vec![|p| p.ball.gap = 0.0],
        ),
        (
            "ball.angle",
            vec![
                |p| p.ball.angle = 0.0,
                |p| p.ball.angle = 180.0,
                |p| p.ball.angle = -10.0,
                |p| p.ball.angle = 190.0,
                |p| p.ball.angle = NAN,
            ],
            vec![|p| p.ball.angle = 1e-9, |p| p.ball.angle = 179.999],
        ),
        (
            "integrator.dt",
            vec![|p| p.integrator.dt = 0.0],
            vec![|p| p.integrator.dt = 1e-9],
        ),
        (
            "neighbor.skin",
            vec![|p| p.neighbor.skin = 0.0],
            vec![|p| p.neighbor.skin = 1e-9],
        ),
        (
            "settle.min_time",
            vec![|p| p.settle.min_time = -1e-9],
            vec![|p| p.settle.min_time = 0.0],
        ),
        (
            "settle.max_time",
            vec![|p| p.settle.max_time = p.settle.min_time, |p| {
                p.settle.max_time = INF
            }],
            vec![|p| p.settle.max_time = p.settle.min_time + 1e-9],
        ),
        (
            "settle.ke_threshold",
            vec![|p| p.settle.ke_threshold = -1.0],
            vec![|p| p.settle.ke_threshold = 0.0],
        ),
        (
            "settle.delta_threshold",
            vec![|p| p.settle.delta_threshold = -1.0],
            vec![|p| p.settle.delta_threshold = 0.0],
        ),
        (
            "settle.window_steps",
            vec![|p| p.settle.window_steps = 0],
            vec![|p| p.settle.window_steps = 1],
        ),
        (
            "stop.min_time",
            vec![|p| p.stop.min_time = -1.0],
            vec![|p| p.stop.min_time = 0.0],
        ),
        (
            "stop.max_time",
            vec![|p| p.stop.max_time = 0.0],
            vec![|p| p.stop.max_time = 1e-9],
        ),
        (
            "stop.ke_threshold",
            vec![|p| p.stop.ke_threshold = -1.0],
            vec![|p| p.stop.ke_threshold = 0.0],
        ),
        (
            "stop.delta_threshold",
            vec![|p| p.stop.delta_threshold = -1.0],
            vec![|p| p.stop.delta_threshold = 0.0],
        ),
        (
            "stop.window_steps",
            vec![|p| p.stop.window_steps = 0],
            vec![|p| p.stop.window_steps = 1],
        ),
        (
            "stop.max_overlap_ratio",
            vec![
                |p| p.stop.max_overlap_ratio = 0.0,
                |p| p.stop.max_overlap_ratio = 1.0001,
                |p| p.stop.max_overlap_ratio = NAN,
            ],
            vec![|p| p.stop.max_overlap_ratio = 1.0, |p| {
                p.stop.max_overlap_ratio = 1e-9
            }],
        ),
        (
            "output.sample_every",
            vec![|p| p.output.sample_every = 0.0],
            vec![|p| p.output.sample_every = 1e-9],
        ),
        (
            "output.trajectory_every",
            vec![|p| p.output.trajectory_every = Some(0.0)],
            vec![|p| p.output.trajectory_every = Some(1e-9)],
        ),
    ];
    for (key, bad, good) in rows {
        for (k, e) in bad.into_iter().enumerate() {
            let found = keys(e);
            assert!(
                found.iter().any(|f| f == key),
                "{key}: bad value {k} not refused (found {found:?})"
            );
        }
        for (k, e) in good.into_iter().enumerate() {
            assert_eq!(
                keys(e),
                Vec::<String>::new(),
                "{key}: legal value {k} refused"
            );
        }
    }
    // explicit bodies, checked one by one with their index
    let mut p = Params::default();
    p.bodies = vec![body(), body(), body(), body()];
    assert!(validate(&p).is_empty());
    p.bodies[1].diameter = 0.0;
    p.bodies[2].mass = -1.0;
    p.bodies[3].vel = [0.0, NAN, 0.0];
    p.bodies[0].pos = [INF, 0.0, 0.0];
    let found: Vec<String> = validate(&p).into_iter().map(|i| i.key).collect();
    assert_eq!(
        found,
        [
            "bodies.0.pos",
            "bodies.1.diameter",
            "bodies.2.mass",
            "bodies.3.pos"
        ]
    );
}

/// The values of the only axis of `spec` (`"KEY" = SPEC` in `[sweep]`).
fn axis_of(key: &str, spec: &str) -> Result<Vec<serde_json::Value>, String> {
    let text = format!("name = 'x'\n[sweep]\n\"{key}\" = {spec}\n");
    let s = sc(&text).map_err(|e| e.to_string())?;
    let a = plan::axes(&s).map_err(|e| e.to_string())?;
    assert_eq!(a.len(), 1);
    Ok(a[0].values.iter().map(|v| v[0].clone()).collect())
}

fn floats(v: &[serde_json::Value]) -> Vec<f64> {
    v.iter().map(|x| x.as_f64().unwrap()).collect()
}

#[test]
fn axis_specs_expand_to_exact_values() {
    // linspace: ends exact, interior a + (b − a) i / (n − 1)
    let v = floats(&axis_of("bead.mu", "{ linspace = [0.1, 0.9, 5] }").unwrap());
    assert_eq!(
        v,
        [
            0.1,
            0.1 + 0.8 * 0.25,
            0.1 + 0.8 * 0.5,
            0.1 + 0.8 * 0.75,
            0.9
        ]
    );
    assert_eq!(
        floats(&axis_of("bead.mu", "{ linspace = [0.3, 0.9, 1] }").unwrap()),
        [0.3]
    );
    assert_eq!(
        floats(&axis_of("bead.mu", "{ linspace = [0.3, 0.9, 2] }").unwrap()),
        [0.3, 0.9]
    );
    for bad in [
        "{ linspace = [0.3, 0.9, 0] }",
        "{ linspace = [0.3, 0.9, -2] }",
    ] {
        let e = axis_of("bead.mu", bad).unwrap_err();
        assert!(
            e.contains("s.toml:3:") && (e.contains("empty") || e.contains("integer n")),
            "{bad}: {e}"
        );
    }
    for bad in [
        "{ linspace = [0.3, 0.9] }",
        "{ linspace = ['a', 0.9, 3] }",
        "{ linspace = [0.3, 0.9, 2.5] }",
    ] {
        let e = axis_of("bead.mu", bad).unwrap_err();
        assert!(e.contains("[a, b, n]"), "{bad}: {e}");
    }
    // logspace: ends exact, interior exp(ln a + (ln b − ln a) i / (n − 1))
    let v = floats(&axis_of("bead.kn", "{ logspace = [1e3, 1e7, 5] }").unwrap());
    assert_eq!((v[0], v[4], v.len()), (1e3, 1e7, 5));
    for (k, x) in v.iter().enumerate() {
        let want = 10f64.powi(3 + k as i32);
        assert!(((x - want) / want).abs() < 1e-12, "{k}: {x} vs {want}");
    }
    assert_eq!(
        floats(&axis_of("bead.kn", "{ logspace = [2e5, 8e5, 1] }").unwrap()),
        [2e5]
    );
    assert_eq!(
        floats(&axis_of("bead.kn", "{ logspace = [2e5, 8e5, 2] }").unwrap()),
        [2e5, 8e5]
    );
    for bad in [
        "{ logspace = [0, 1e6, 3] }",
        "{ logspace = [1e3, -1e6, 3] }",
        "{ logspace = [-1e3, 1e6, 3] }",
        // Either bound at exactly 0 (plan.rs's `b > 0` → `b >= 0` let
        // this one through, to a ln 0 and a last value of 0).
        "{ logspace = [1e3, 0, 3] }",
        "{ logspace = [0.0, 1e3, 2] }",
    ] {
        let e = axis_of("bead.kn", bad).unwrap_err();
        assert!(e.contains("bounds must be > 0"), "{bad}: {e}");
    }
    // ranges: `to` included up to round-off, floats as from + step i
    let v = floats(&axis_of("bead.mu", "{ from = 0.1, to = 0.3, step = 0.1 }").unwrap());
    assert_eq!(v, [0.1, 0.1 + 0.1, 0.1 + 0.1 * 2.0]);
    let v = axis_of("bed.count", "{ from = 10, to = 40, step = 15 }").unwrap();
    assert_eq!(
        v,
        [
            serde_json::json!(10),
            serde_json::json!(25),
            serde_json::json!(40)
        ]
    );
    assert!(v.iter().all(|x| x.is_i64()), "integer ranges stay integers");
    let v = axis_of("bead.gamma", "{ from = 100, to = 101, step = 0.5 }").unwrap();
    assert_eq!(floats(&v), [100.0, 100.5, 101.0]);
    assert!(v.iter().all(|x| x.is_f64()), "a float step gives floats");
    assert_eq!(
        floats(&axis_of("bead.mu", "{ from = 0.2, to = 0.2, step = 1 }").unwrap()),
        [0.2]
    );
    for bad in [
        "{ from = 1, to = 2, step = 0 }",
        "{ from = 1, to = 2, step = -1 }",
        "{ from = 1, to = 2, step = nan }",
        "{ from = inf, to = 2, step = 1 }",
        "{ from = 1, to = -inf, step = 1 }",
    ] {
        let e = axis_of("bead.mu", bad).unwrap_err();
        assert!(e.contains("step must be > 0"), "{bad}: {e}");
    }
    for bad in [
        "{ from = 1, to = 2 }",
        "{ to = 2, step = 1 }",
        "{ from = 1, step = 1 }",
    ] {
        let e = axis_of("bead.mu", bad).unwrap_err();
        assert!(e.contains("needs numbers from, to and step"), "{bad}: {e}");
    }
    // a table without a spec key is a nested table of axes
    let e = axis_of("bead.mu", "{ every = 3 }").unwrap_err();
    assert!(e.contains("unknown sweep axis `bead.mu.every`"), "{e}");
    let e = axis_of("bead.mu", "0.5").unwrap_err();
    assert!(
        e.contains("expected a list of values or a range table"),
        "{e}"
    );
    // strings and booleans pass through lists
    let v = axis_of("contact.tangential", "['paper', 'coulomb']").unwrap();
    assert_eq!(
        v,
        [serde_json::json!("paper"), serde_json::json!("coulomb")]
    );
}

#[test]
fn sweep_tables_nest_zip_and_refuse_repeats() {
    // a spec table under a nested table is one axis, not more nesting
    let s = sc("name='x'\n[sweep.bead]\ngamma = { from = 100, to = 200, step = 50 }\nmu = [0.1]\n")
        .unwrap();
    let a = plan::axes(&s).unwrap();
    let keys: Vec<&str> = a.iter().map(|a| a.keys[0].as_str()).collect();
    assert_eq!(keys, ["bead.gamma", "bead.mu"]);
    assert_eq!(a[0].values.len(), 3);
    // one zip group written as a table (not an array of tables)
    let s = sc("name='x'\n[sweep.zip]\n\"bed.d_lo\" = [0.01, 0.02]\n\"bed.d_hi\" = [0.02, 0.03]\n")
        .unwrap();
    let a = plan::axes(&s).unwrap();
    assert_eq!((a.len(), a[0].keys.len(), a[0].values.len()), (1, 2, 2));
    for (text, want) in [
        // the same key as an axis and in a zip group, or twice by spelling
        (
            "name='x'\n[sweep]\n\"bed.d_lo\" = [0.01]\n[[sweep.zip]]\n\"bed.d_lo\" = [0.01]\n\"bed.d_hi\" = [0.03]\n",
            "given twice",
        ),
        (
            "name='x'\n[sweep]\n\"ball.angle\" = [80]\n[sweep.ball]\nangle = [85]\n",
            "given twice",
        ),
        ("name='x'\n[[sweep.zip]]\n", "empty"),
        ("name='x'\n[sweep]\nzip = 3\n", "[[sweep.zip]] tables"),
        ("name='x'\n[sweep]\nzip = [3]\n", "[[sweep.zip]] tables"),
    ] {
        let e = err(text);
        assert!(e.contains(want), "{text}: {e}");
    }
    // unknown keys: a hint for near misses only
    let e = err("name='x'\n[sweep]\n\"ball.angel\" = [80]\n");
    assert!(e.contains("did you mean `ball.angle`"), "{e}");
    let e = err("name='x'\n[sweep]\n\"completely.unrelated\" = [1]\n");
    assert!(
        e.contains("unknown sweep axis") && !e.contains("did you mean"),
        "{e}"
    );
}

#[test]
fn sweep_points_validate_name_their_axis_and_keep_integers() {
    // the invalid value is on the second axis: its line is named
    let e = err("name='x'\n[sweep]\n\"ball.angle\" = [80, 90]\n\"bead.gamma\" = [100, -5]\n");
    assert!(
        e.contains("s.toml:4:") && e.contains("bead.gamma") && e.contains("point 1"),
        "{e}"
    );
    // a float that is an integer fills an integer key; a fraction cannot
    let s = sc("name='x'\n[sweep]\n\"bed.count\" = [100.0, 200.0]\n").unwrap();
    let p = expand(&s).unwrap();
    assert_eq!(p.runs[1].params.bed.count, 200);
    let e = err("name='x'\n[sweep]\n\"bed.count\" = [100.5]\n");
    assert!(
        e.contains("sweep point 0") && e.contains("s.toml:3:"),
        "{e}"
    );
    // the error carries the offending line as a snippet
    let e = err("name='x'\n[sweep]\n\"bed.count\" = [100.5]\n");
    assert!(e.contains("3 | \"bed.count\" = [100.5]"), "{e}");
}

#[test]
fn plan_tables_records_and_bed_keys() {
    let s = sc(r#"
name = "t"
repetitions = 2
[sweep]
"contact.tangential" = ["paper", "coulomb"]
[[sweep.zip]]
"bed.d_lo" = [0.01, 0.02]
"bed.d_hi" = [0.02, 0.03]
"#)
    .unwrap();
    let p = expand(&s).unwrap();
    assert_eq!(p.runs.len(), 8);
    // strings are written unquoted
    assert_eq!(plan::value_text(&serde_json::json!("paper")), "paper");
    assert_eq!(plan::value_text(&serde_json::json!(0.5)), "0.5");
    let csv = p.csv();
    let row = csv.lines().nth(1).unwrap();
    assert_eq!(p.columns(), ["contact.tangential", "bed.d_hi", "bed.d_lo"]);
    assert!(row.ends_with(",paper,0.02,0.01"), "{row}");
    let rec = p.record(3, 7, Some(1.5));
    let zips: Vec<Option<Vec<String>>> = rec.axes.iter().map(|a| a.zip_group.clone()).collect();
    let pair = Some(vec!["bed.d_hi".to_string(), "bed.d_lo".to_string()]);
    assert_eq!(zips, [None, pair.clone(), pair]);
    assert_eq!(
        (rec.points, rec.repetitions, rec.runs, rec.beds),
        (4, 2, 8, 8)
    );
    assert_eq!(
        (rec.threads, rec.started_unix, rec.wall_time_s),
        (3, 7, Some(1.5))
    );
    assert_eq!(
        rec.axes[0].values,
        [serde_json::json!("paper"), serde_json::json!("coulomb")]
    );
    // the bed key: what settling reads, and nothing else
    let key = |text: &str| plan::bed_key(&sc(text).unwrap().params);
    let base = "name='b'\n[[bodies]]\npos = [0.1, 0.1, 0.1]\ndiameter = 0.02\nmass = 0.1\n";
    assert!(key(base).is_some());
    assert_eq!(
        key(base),
        key(&format!("{base}[ball]\nangle = 80\nkn = 1e6\n"))
    );
    assert_ne!(key(base), key(&format!("{base}[settle]\nmin_time = 0.3\n")));
    assert_ne!(
        key(base),
        key(&format!("{base}[stop]\nmax_overlap_ratio = 0.3\n"))
    );
    assert_eq!(key(base), key(&format!("{base}[stop]\nmax_time = 9.0\n")));
    assert_eq!(
        key(&format!("{base}[output]\ntrajectory_every = 0.01\n")),
        None
    );
    // with a ball among the bodies, the ball's parameters shape the settle
    let with_ball = format!(
        "{base}[[bodies]]\npos = [0.2, 0.2, 0.3]\ndiameter = 0.1\nmass = 1.0\nmaterial = 'ball'\n"
    );
    assert_ne!(
        key(&with_ball),
        key(&format!("{with_ball}[ball]\nkn = 1e6\n"))
    );
}

/// The bed key's optional entries appear only for the choice that adds
/// them: `profile` for study-code (not for the default profile, nor for
/// `profile = "default"` written out), `bed.generator` for a generator
/// other than the layers (as it resolves: `generator = "layers"` written
/// out is the default's bed and key; it was a key of its own, so the same
/// bed settled twice), and the key of a default scene names neither, so
/// the keys of beds cached before profiles and generators existed still
/// find them. (Killed plan.rs's mutant `!p.profile.is_default()` →
/// `p.profile.is_default()`: the study-code and default keys still
/// differed, but every default key changed, tests/MUTANTS.md.)
#[test]
fn the_bed_key_names_a_profile_or_generator_only_when_not_the_default() {
    let id = |text: &str| plan::bed_identity(&sc(text).unwrap().params).unwrap();
    let base = "name = 'b'\n";
    let plain = id(base);
    let keys =
        |v: &serde_json::Value| -> Vec<String> { v.as_object().unwrap().keys().cloned().collect() };
    assert!(
        !keys(&plain)
            .iter()
            .any(|k| k == "profile" || k == "bed.generator"),
        "{:?}",
        keys(&plain)
    );
    assert_eq!(id(&format!("profile = 'default'\n{base}")), plain);
    let study = id(&format!("profile = 'study-code'\n{base}"));
    assert_eq!(study["profile"], "study-code", "{:?}", keys(&study));
    assert_eq!(study["bed.generator"], "study", "{:?}", keys(&study));
    let generated = id(&format!("{base}[bed]\ngenerator = 'study'\n"));
    assert_eq!(generated["bed.generator"], "study");
    assert!(generated.get("profile").is_none());
    assert_eq!(id(&format!("{base}[bed]\ngenerator = 'layers'\n")), plain);
    // The key is the hash of exactly this identity.
    let p = sc(base).unwrap().params;
    assert_eq!(plan::bed_key(&p), Some(store::short_hash(&plain)));
}

/// `[[sweep.extra]]` points come after the product, one per table, each
/// with a value for every axis key (a zipped group's too) and repeated like
/// the others; a single `[sweep.extra]` table is one point; a point that
/// misses an axis, sets a key that is not one, or is not a table is refused
/// with the file and line. (Killed plan.rs's mutant deleting the
/// single-table arm, tests/MUTANTS.md; no test named `sweep.extra` before.)
#[test]
fn sweep_extra_points_follow_the_product_and_name_what_they_miss() {
    let base = r#"
name = "x"
repetitions = 2
[sweep]
"integrator.scheme" = ["beeman", "gear"]
"ball.angle" = [80, 90]
"#;
    let p = expand(
        &sc(&format!(
            "{base}[[sweep.extra]]\n\"integrator.scheme\" = \"verlet\"\n\"ball.angle\" = 45\n\
         [[sweep.extra]]\n\"integrator.scheme\" = \"gear\"\n\"ball.angle\" = 30.5\n"
        ))
        .unwrap(),
    )
    .unwrap();
    assert_eq!((p.points, p.runs.len()), (6, 12));
    let point = |k: usize| {
        let r = &p.runs[2 * k];
        assert_eq!((r.point, r.repetition), (k, 0));
        assert_eq!(
            p.runs[2 * k + 1].seed,
            p.runs[1].seed,
            "common random numbers"
        );
        (r.params.integrator.scheme.name(), r.params.ball.angle)
    };
    assert_eq!(point(0), ("beeman", 80.0));
    assert_eq!(point(3), ("gear", 90.0));
    assert_eq!(point(4), ("verlet", 45.0));
    assert_eq!(point(5), ("gear", 30.5));
    // One table, not an array of them: one point.
    let one = expand(
        &sc(&format!(
            "{base}[sweep.extra]\n\"integrator.scheme\" = \"verlet\"\n\"ball.angle\" = 45\n"
        ))
        .unwrap(),
    )
    .unwrap();
    assert_eq!(one.points, 5);
    assert_eq!(one.runs[8].params.ball.angle, 45.0);
    // Refused, with the place.
    let e = err(&format!("{base}[[sweep.extra]]\n\"ball.angle\" = 45\n"));
    assert!(
        e.contains("s.toml") && e.contains("gives no value for the axis integrator.scheme"),
        "{e}"
    );
    let e = err(&format!(
        "{base}[[sweep.extra]]\n\"integrator.scheme\" = \"verlet\"\n\"ball.angle\" = 45\n\"bead.kn\" = 1e6\n"
    ));
    assert!(e.contains("sets bead.kn, which is not a sweep axis"), "{e}");
    let e = err(&format!("{base}extra = 3\n"));
    assert!(
        e.contains("sweep.extra must be [[sweep.extra]] tables"),
        "{e}"
    );
    // And the value is checked as an axis value is.
    let e = err(&format!(
        "{base}[[sweep.extra]]\n\"integrator.scheme\" = \"nope\"\n\"ball.angle\" = 45\n"
    ));
    assert!(e.contains("s.toml"), "{e}");
}
