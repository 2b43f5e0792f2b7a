//! The executor's seam: prepare (the job and its configs on disk), the
//! local executor, summarise, and the store's partial folders.

use std::path::{Path, PathBuf};

use cannonball::exec::{self, Executor, Job, PrepareOpts, SweepOpts};
use cannonball::plan::expand;
use cannonball::scenario::load_str;
use cannonball::store;

mod common;
use common::bin;

fn tmp(tag: &str) -> common::Scratch {
    common::tmp_dir("exec", tag)
}

/// A tiny scene: 60 beads in a 0.12 m box, short phases.
fn tiny(name: &str, extra: &str) -> String {
    format!(
        r#"name = "{name}"
description = "tiny"
seed = 11
{extra}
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
"#
    )
}

fn plan_of(text: &str) -> cannonball::plan::Plan {
    expand(&load_str(text, Path::new("s.toml"), &[]).unwrap()).unwrap()
}

fn log_of(dir: &Path) -> String {
    std::fs::read_to_string(dir.join("sweep.log")).unwrap()
}

/// The `bed=` word of a run's line in sweep.log (the last one).
fn bed_word(log: &str, id: &str) -> String {
    let l = log
        .lines()
        .rfind(|l| l.contains(&format!(" {id} point=")))
        .unwrap_or_else(|| panic!("{id} not in\n{log}"));
    l.rsplit("bed=").next().unwrap().to_string()
}

#[test]
fn the_sweep_log_says_where_each_bed_came_from() {
    let d = tmp("bedword");
    let p = plan_of(&tiny(
        "bw",
        "repetitions = 1\n[sweep]\n\"ball.angle\" = [80.0, 90.0]\n",
    ));
    let opts = SweepOpts {
        threads: 2,
        ..SweepOpts::default()
    };
    exec::sweep(&p, &d, &opts).unwrap();
    let dir = d.join("bw");
    // Settled by this sweep and shared: not "cached".
    for r in &p.runs {
        assert_eq!(bed_word(&log_of(&dir), &r.run_id), "settled");
    }
    let forced = SweepOpts {
        force: true,
        ..opts.clone()
    };
    exec::sweep(&p, &d, &forced).unwrap();
    for r in &p.runs {
        assert_eq!(bed_word(&log_of(&dir), &r.run_id), "cache");
    }
    // A run writing a trajectory settles its own bed.
    let p = plan_of(&tiny(
        "bw",
        "[output]\ntrajectory_every = 0.01\n[sweep]\n\"ball.angle\" = [85.0]\n",
    ));
    exec::sweep(&p, &d, &opts).unwrap();
    assert_eq!(bed_word(&log_of(&dir), &p.runs[0].run_id), "own");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn prepare_writes_the_job_and_each_runs_resolved_config() {
    let d = tmp("prepare");
    let p = plan_of(&tiny(
        "pr",
        "repetitions = 2\n[sweep]\n\"ball.angle\" = [80.0, 90.0]\n",
    ));
    // A dry run writes nothing at all.
    let dry = PrepareOpts {
        write: false,
        ..PrepareOpts::default()
    };
    let job = exec::prepare(&p, &d, &dry).unwrap();
    assert!(!d.join("pr").exists());
    assert_eq!(
        (job.shots.len(), job.beds.len(), job.stored.len()),
        (4, 2, 0)
    );
    let job = exec::prepare(&p, &d, &PrepareOpts::default()).unwrap();
    assert!(job.written);
    // One bed unit per repetition, shared by both angles.
    assert_eq!(job.beds.len(), 2);
    assert_eq!(job.beds[0].runs.len(), 2);
    for r in &p.runs {
        let text = std::fs::read_to_string(job.config_path(&r.run_id)).unwrap();
        assert_eq!(text, toml::to_string(&r.params).unwrap());
        assert_eq!(store::run_id(&job.params(&r.run_id).unwrap()), r.run_id);
    }
    let again = Job::load(&d.join("pr"), Some(&job.id)).unwrap();
    assert_eq!(again.shots.len(), 4);
    assert_eq!(Job::load(&d.join("pr"), None).unwrap().id, job.id);
    // The executor reads the configs, not the plan: an edited config is
    // refused, and that run alone is not stored.
    let victim = &p.runs[3].run_id;
    let path = job.config_path(victim);
    let edited = std::fs::read_to_string(&path)
        .unwrap()
        .replace("angle = 90.0", "angle = 91.0");
    std::fs::write(&path, edited).unwrap();
    let done = exec::Local::default().execute(&job).unwrap();
    assert_eq!(done.errors.len(), 1, "{:?}", done.errors);
    assert!(
        done.errors[0].1.contains("does not hold run"),
        "{:?}",
        done.errors
    );
    let s = exec::summarise(&job, &done);
    assert_eq!((s.ran, s.not_started), (4, 0));
    assert_eq!(s.by_status.get(&exec::RunEnd::Error), Some(&1));
    assert!(!d.join("pr/runs").join(victim).exists());
    // The next prepare sees three stored runs and one to run, whose bed is
    // in the cache now.
    let job = exec::prepare(&p, &d, &PrepareOpts::default()).unwrap();
    assert_eq!((job.stored.len(), job.shots.len()), (3, 1));
    assert_eq!((job.beds.len(), job.cached_beds.len()), (0, 1));
    assert_eq!(job.shots[0].bed, exec::BedPlan::Cached);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn dry_run_prints_what_will_run_and_where_beds_come_from() {
    let d = tmp("dry");
    let f = d.join("dr.toml");
    let root = d.join("reports");
    let write = |angles: &str| {
        std::fs::write(
            &f,
            tiny(
                "dr",
                &format!("repetitions = 1\n[sweep]\n\"ball.angle\" = [{angles}]\n"),
            ),
        )
        .unwrap();
    };
    let dry = || {
        let o = bin()
            .arg("sweep")
            .arg(&f)
            .arg("--dry-run")
            .arg("--root")
            .arg(&root)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8(o.stdout).unwrap()
    };
    write("80.0");
    let out = dry();
    assert!(!root.exists(), "a dry run writes nothing");
    assert!(out.contains(" run ") && out.contains(" settle"), "{out}");
    assert!(
        out.contains(
            "total to run: 1 of 1 distinct runs (0 stored); beds: 1 to settle, 0 in the bed cache"
        ),
        "{out}"
    );
    let o = bin()
        .arg("sweep")
        .arg(&f)
        .arg("--root")
        .arg(&root)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1)); // the tiny run ends time_limit
    write("80.0, 90.0");
    let out = dry();
    assert!(out.contains("skip: time_limit"), "{out}");
    assert!(out.contains(" cached"), "{out}");
    assert!(
        out.contains("total to run: 1 of 2 distinct runs (1 stored: time_limit 1); beds: 0 to settle, 1 in the bed cache"),
        "{out}"
    );
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn partial_folders_are_removed_only_by_their_own_host() {
    let d = tmp("partials");
    let p = plan_of(&tiny("pa", "[sweep]\n\"ball.angle\" = [80.0]\n"));
    let runs = d.join("pa/runs");
    std::fs::create_dir_all(&runs).unwrap();
    let id = &p.runs[0].run_id;
    // A dead process of this host (pid beyond pid_max), another host's
    // writer (maybe alive right now), and an older version's folder.
    let dead = runs.join(format!(".{id}.partial-{}-99999999-1", store::host()));
    let other = runs.join(format!(".{id}.partial-elsewhere_node-1-2"));
    let legacy = runs.join(format!(".{id}.partial-99999999-3"));
    for f in [&dead, &other, &legacy] {
        std::fs::create_dir_all(f).unwrap();
        std::fs::write(f.join("config.toml"), "half").unwrap();
    }
    let parsed = store::parse_partial(&other).unwrap();
    assert_eq!(parsed.host.as_deref(), Some("elsewhere_node"));
    assert_eq!((parsed.pid, parsed.name.as_str()), (1, id.as_str()));
    assert!(!parsed.is_stale());
    assert!(store::parse_partial(&dead).unwrap().is_stale());
    assert_eq!(store::parse_partial(&legacy).unwrap().host, None);
    let sum = exec::sweep(&p, &d, &SweepOpts::default()).unwrap();
    assert_eq!(sum.ran, 1);
    assert!(!dead.exists());
    assert!(other.join("config.toml").exists());
    assert!(legacy.join("config.toml").exists());
    // A partial folder names its writer: this host and this process.
    let w = store::RunWriter::begin(&runs.join("x")).unwrap();
    let me = store::parse_partial(&w.tmp).unwrap();
    assert_eq!(me.host.as_deref(), Some(store::host()));
    assert_eq!(me.pid, std::process::id());
    assert!(!me.is_stale());
    w.abort();
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn test_switches_are_not_parameters() {
    let d = tmp("testvar");
    let f = d.join("t.toml");
    std::fs::write(&f, tiny("tv", "")).unwrap();
    let o = bin()
        .arg("sweep")
        .arg(&f)
        .arg("--dry-run")
        .env("CANNONBALL_TEST_SLURM", "1")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // Other unknown CANNONBALL_ variables still are errors.
    let o = bin()
        .arg("sweep")
        .arg(&f)
        .arg("--dry-run")
        .env("CANNONBALL_TESTS", "1")
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let _ = std::fs::remove_dir_all(&d);
}

/// Regression: a run writing its series through Polars waited on Polars'
/// pool, and rayon let that wait start the next run; with one thread every
/// run of a sweep nested inside the previous one's write and none was stored
/// until the last finished.
#[test]
fn one_thread_runs_are_stored_one_after_the_other() {
    let d = tmp("nesting");
    let f = d.join("n.toml");
    std::fs::write(
        &f,
        tiny(
            "nest",
            "repetitions = 2\n[sweep]\n\"ball.angle\" = [80.0, 85.0, 90.0]\n",
        ),
    )
    .unwrap();
    let o = bin()
        .arg("sweep")
        .arg(&f)
        .args(["-j", "1", "--root"])
        .arg(d.join("reports"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    let lines: Vec<&str> = err
        .lines()
        .filter(|l| l.starts_with("start") || l.starts_with('['))
        .collect();
    assert_eq!(lines.len(), 12, "{err}");
    for pair in lines.chunks(2) {
        let id = pair[0].split_whitespace().nth(1).unwrap();
        assert!(
            pair[1].starts_with('[') && pair[1].contains(id),
            "run {id} was not stored before the next one started:\n{err}"
        );
    }
    let _ = std::fs::remove_dir_all(&d);
}

fn out(o: &std::process::Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// `cannonball task` runs units of a job written by prepare, the way a
/// Slurm array task does, but here by hand (no Slurm needed).
#[test]
fn tasks_run_the_units_of_a_written_job() {
    let d = tmp("task");
    let f = d.join("t.toml");
    std::fs::write(
        &f,
        tiny(
            "tk",
            "repetitions = 1\n[sweep]\n\"ball.angle\" = [80.0, 90.0]\n",
        ),
    )
    .unwrap();
    let root = d.join("reports");
    let dir = root.join("tk");
    // The Slurm dry run writes the job and its scripts, submits nothing.
    let o = bin()
        .arg("sweep")
        .arg(&f)
        .args([
            "--executor",
            "slurm",
            "--dry-run",
            "--max-parallel",
            "3",
            "--root",
        ])
        .arg(&root)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", out(&o));
    let job = Job::load(&dir, None).unwrap();
    assert_eq!((job.beds.len(), job.shots.len()), (1, 2));
    assert!(out(&o).contains("--dependency=afterany:$J0"), "{}", out(&o));
    let shots = std::fs::read_to_string(job.job_dir().join("shots.sbatch")).unwrap();
    assert!(shots.contains("#SBATCH --array=0-1%3"), "{shots}");
    assert!(
        shots.contains("--index $(( SLURM_ARRAY_TASK_ID + 1 ))"),
        "{shots}"
    );
    assert!(job.job_dir().join("beds.sbatch").exists());
    assert!(job.job_dir().join("report.sbatch").exists());
    assert!(!job.job_dir().join("slurm.json").exists());
    let task = |index: &str, env: &[(&str, &str)]| {
        let mut c = bin();
        c.arg("task")
            .arg(&dir)
            .args(["--index", index, "--threads", "1"]);
        for (k, v) in env {
            c.env(k, v);
        }
        c.output().unwrap()
    };
    // A shot whose bed task has not run fails, says why, stores nothing.
    let o = task("1", &[]);
    assert_eq!(o.status.code(), Some(1), "{}", out(&o));
    assert!(out(&o).contains("is not in the bed cache"), "{}", out(&o));
    assert!(stored_runs(&dir).is_empty());
    // The bed, then the shots; a layering variable on the worker's host
    // changes nothing (the task reads the job's config).
    let o = task("0", &[]);
    assert!(o.status.success(), "{}", out(&o));
    assert!(out(&o).contains("settled"), "{}", out(&o));
    for i in ["1", "2"] {
        let o = task(i, &[("CANNONBALL_BEAD__GAMMA", "999")]);
        assert!(o.status.success(), "{}", out(&o));
    }
    assert_eq!(stored_runs(&dir).len(), 2);
    let o = task("2", &[]);
    assert!(o.status.success());
    assert!(out(&o).contains("stored already"), "{}", out(&o));
    let o = task("3", &[]);
    assert_eq!(o.status.code(), Some(1));
    assert!(out(&o).contains("out of range"), "{}", out(&o));
    // Bit-identical to the local executor.
    let local = d.join("local");
    let p = plan_of(&std::fs::read_to_string(&f).unwrap());
    exec::sweep(&p, &local, &SweepOpts::default()).unwrap();
    for r in &p.runs {
        let a = store::read_parquet(&local.join("tk/runs").join(&r.run_id).join("series.parquet"))
            .unwrap();
        let b =
            store::read_parquet(&dir.join("runs").join(&r.run_id).join("series.parquet")).unwrap();
        assert_eq!(exec::frame_differences(&a, &b), Vec::<String>::new());
    }
    // The report job's part: the summary from disk, then the page.
    let o = bin()
        .arg("task")
        .arg(&dir)
        .arg("--finish")
        .output()
        .unwrap();
    assert!(
        out(&o).contains("sweep tk: 2 runs (2 ran, 0 already stored)"),
        "{}",
        out(&o)
    );
    assert!(out(&o).contains(&format!("finished job {}", job.id)));
    assert!(dir.join("index.html").exists());
    let log = log_of(&dir);
    assert_eq!(log.matches("bed=cache task=").count(), 2, "{log}");
    let _ = std::fs::remove_dir_all(&d);
}

fn stored_runs(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir.join("runs"))
        .map(|rd| {
            rd.flatten()
                .map(|e| e.file_name().to_string_lossy().to_string())
                .filter(|n| !n.starts_with('.'))
                .collect()
        })
        .unwrap_or_default()
}

/// Two beads of `bed.d_lo` meeting head on (`[probe]`: one contact and
/// nothing else in the preflight), Verlet, swept over k_n.
const PROBE_KN: &str = r#"
name = "dry-verdicts"
[probe]
collision = true
speed = 1.0
[integrator]
scheme = "verlet"
dt = 1e-5
[stop]
max_time = 0.01
[sweep]
"bead.kn" = [2e6, 2e8, 2e9]
"#;

/// `x` rounded down to two significant digits.
fn two_digits_down(x: f64) -> f64 {
    let s = 10f64.powf(x.log10().floor() - 1.0);
    (x / s).floor() * s
}

#[test]
fn the_dry_run_shows_each_runs_verdict_and_largest_stable_dt() {
    let d = tmp("dryverdict");
    let f = d.join("v.toml");
    std::fs::write(&f, PROBE_KN).unwrap();
    let root = d.join("reports");
    let dry = |extra: &[&str]| {
        let o = bin()
            .arg("sweep")
            .arg(&f)
            .arg("--dry-run")
            .arg("--root")
            .arg(&root)
            .args(extra)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8(o.stdout).unwrap()
    };
    let plan = plan_of(PROBE_KN);
    assert_eq!(plan.runs.len(), 3);
    for (extra, refusing) in [(&[][..], true), (&["--allow-unstable"][..], false)] {
        let out = dry(extra);
        let head = out.lines().next().unwrap();
        assert!(head.ends_with("check    dt_max s"), "{head}");
        for r in &plan.runs {
            // Verlet's limit ω·dt = 2(√(1 + ζ²) − ζ), taken at the dense
            // packing's √2 ω0 and √2 ζ; ω0 = √(k/m_eff), m_eff = m/2 for
            // two equal beads, ζ = γ/(2√(k m_eff)). The column: 0.8 of
            // the largest stable dt, rounded down to two digits.
            let p = &r.params;
            let (k, m_eff) = (p.bead.kn, 0.5 * p.bed.mass_of(p.bed.d_lo));
            let (w0, zeta) = (
                (k / m_eff).sqrt(),
                p.bead.gamma / (2.0 * (k * m_eff).sqrt()),
            );
            let z = std::f64::consts::SQRT_2 * zeta;
            let limit = 2.0 * ((1.0 + z * z).sqrt() - z) / (std::f64::consts::SQRT_2 * w0);
            let dt_max = two_digits_down(0.8 * limit);
            // The verdict: k = 2e6 takes 46 steps a contact and overlaps
            // by 0.02 of the radius (ok); 2e8, 4.6 steps (inaccurate);
            // 2e9 is past the limit (dt = 1e-5 s > dt_max / 0.8).
            let want = if k == 2e6 {
                "ok"
            } else if k == 2e8 {
                "inaccurate"
            } else if refusing {
                "unstable (refused)"
            } else {
                "unstable"
            };
            assert_eq!(want.starts_with("unstable"), 1e-5 > limit, "k = {k}");
            let line = out
                .lines()
                .find(|l| l.starts_with(r.run_id.as_str()))
                .unwrap_or_else(|| panic!("{} not in\n{out}", r.run_id));
            let words: Vec<&str> = line.split_whitespace().collect();
            let n = words.len();
            assert_eq!(words[n - 1], format!("{dt_max:.2e}"), "k = {k}: {line}");
            let verdict = if words[n - 2] == "(refused)" {
                format!("{} (refused)", words[n - 3])
            } else {
                words[n - 2].to_string()
            };
            assert_eq!(verdict, want, "k = {k}: {line}");
        }
        let stiff = &plan
            .runs
            .iter()
            .find(|r| r.params.bead.kn == 2e9)
            .unwrap()
            .run_id;
        let said = out
            .lines()
            .find(|l| l.starts_with("refused by the preflight: "));
        if refusing {
            let l = said.unwrap_or_else(|| panic!("no refusal in\n{out}"));
            assert!(
                l.starts_with(&format!(
                    "refused by the preflight: {stiff} (bead-bead (probe"
                )) && l.contains("past the verlet limit"),
                "{l}"
            );
        } else {
            assert!(said.is_none(), "{out}");
        }
    }
    assert!(!root.exists(), "a dry run writes nothing");
    let _ = std::fs::remove_dir_all(&d);
}

/// The cells of the dry run's row of `run_id` (cells are two or more
/// spaces apart; a cell such as `skip: refused` holds single ones).
fn dry_row(out: &str, run_id: &str) -> Vec<String> {
    let line = out
        .lines()
        .find(|l| l.starts_with(run_id))
        .unwrap_or_else(|| panic!("{run_id} not in\n{out}"));
    line.split("  ")
        .map(str::trim)
        .filter(|c| !c.is_empty())
        .map(String::from)
        .collect()
}

#[test]
fn the_dry_run_shows_what_skip_unstable_will_do_with_the_refused_runs() {
    // The tiny scene over k_n = 2e6, 2e9 and two angles: the two k_n = 2e9
    // runs are past Beeman's limit. The dry run under --skip-unstable
    // shows them as the sweep will leave them (stored as refused, never
    // run, their bed not settled), then the sweep does what it said.
    let d = tmp("dryskip");
    let f = d.join("k.toml");
    let text = tiny(
        "dryskip",
        "repetitions = 1\n[sweep]\n\"bead.kn\" = [2e6, 2e9]\n\"ball.angle\" = [80.0, 90.0]\n",
    );
    std::fs::write(&f, &text).unwrap();
    let root = d.join("reports");
    let sweep = |extra: &[&str]| {
        bin()
            .arg("sweep")
            .arg(&f)
            .arg("--root")
            .arg(&root)
            .args(["-j", "1"])
            .args(extra)
            .output()
            .unwrap()
    };
    let plan = plan_of(&text);
    let (stiff, soft): (Vec<_>, Vec<_>) = plan.runs.iter().partition(|r| r.params.bead.kn == 2e9);
    assert_eq!((stiff.len(), soft.len()), (2, 2));
    let soft_bed = soft[0].bed_key.clone().unwrap();
    assert!(soft.iter().all(|r| r.bed_key.as_ref() == Some(&soft_bed)));
    let o = sweep(&["--dry-run", "--skip-unstable"]);
    assert!(o.status.success(), "{}", out(&o));
    let dry = String::from_utf8_lossy(&o.stdout).to_string();
    // Cells: run_id, point, rep, seed, action, bed, the two axes, check,
    // dt_max.
    for r in &stiff {
        let row = dry_row(&dry, &r.run_id);
        assert_eq!(row.len(), 10, "{row:?}");
        assert_eq!(row[4], "skip: refused", "{}: {row:?}\n{dry}", r.run_id);
        assert_eq!(row[5], r.bed_key.clone().unwrap(), "not settled: {row:?}");
        assert_eq!(row[8], "unstable (refused)", "{row:?}");
    }
    for r in &soft {
        let row = dry_row(&dry, &r.run_id);
        assert_eq!(row[4], "run", "{}: {row:?}", r.run_id);
        assert_eq!(row[5], format!("{soft_bed} settle"), "{row:?}");
        assert_eq!(row[8], "inaccurate", "{row:?}");
    }
    assert!(
        dry.contains("2 run(s) to store as refused (--skip-unstable); 2 to run"),
        "{dry}"
    );
    assert!(
        dry.contains(
            "total to run: 2 of 4 distinct runs (2 stored: refused 2); beds: 1 to settle, 0 in the bed cache"
        ),
        "{dry}"
    );
    assert!(!root.exists(), "a dry run writes nothing");
    // Without the flag the dry run says the sweep will be refused.
    let o = sweep(&["--dry-run"]);
    assert!(o.status.success(), "{}", out(&o));
    let plain = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(
        plain.contains(
            "the sweep will be refused: 2 of 4 runs refused before running \
             (--skip-unstable stores them as refused and runs the others)"
        ),
        "{plain}"
    );
    for r in &stiff {
        assert_eq!(dry_row(&plain, &r.run_id)[4], "run", "{plain}");
    }
    assert!(!root.exists(), "a dry run writes nothing");
    // The sweep does what the dry run said: 2 run, 1 bed settled, the
    // stiff two stored as refused.
    let o = sweep(&["--skip-unstable"]);
    let ran = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(
        ran.contains("sweep dryskip: 4 runs (2 ran, 2 already stored): ")
            && ran.contains("refused 2")
            && ran.contains("beds: 1 settled, 0 loaded from the bed cache"),
        "{ran}"
    );
    // And a dry run after it finds all four stored, the refused as refused.
    let o = sweep(&["--dry-run", "--skip-unstable"]);
    let after = String::from_utf8_lossy(&o.stdout).to_string();
    for r in &stiff {
        assert_eq!(dry_row(&after, &r.run_id)[4], "skip: refused", "{after}");
    }
    for r in &soft {
        assert!(
            dry_row(&after, &r.run_id)[4].starts_with("skip: "),
            "{after}"
        );
    }
    assert!(
        after.contains("total to run: 0 of 4 distinct runs (4 stored: "),
        "{after}"
    );
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn skip_unstable_stores_the_refused_runs_as_refused_and_runs_the_others() {
    let d = tmp("skip");
    let f = d.join("k.toml");
    // k_n = 2e9 at dt = 1e-5 s is past Beeman's limit (dense ω0·dt 3.07).
    let text = tiny(
        "skip",
        "repetitions = 1\n[sweep]\n\"bead.kn\" = [2e6, 2e9]\n\"ball.angle\" = [80.0, 90.0]\n",
    );
    std::fs::write(&f, &text).unwrap();
    let root = d.join("reports");
    let sweep = |extra: &[&str]| {
        bin()
            .arg("sweep")
            .arg(&f)
            .arg("--root")
            .arg(&root)
            .args(["-j", "1"])
            .args(extra)
            .output()
            .unwrap()
    };
    let plan = plan_of(&text);
    let (stiff, soft): (Vec<_>, Vec<_>) = plan.runs.iter().partition(|r| r.params.bead.kn == 2e9);
    assert_eq!((stiff.len(), soft.len()), (2, 2));
    // Without the flag: the whole sweep refused, nothing written.
    let o = sweep(&[]);
    assert_eq!(o.status.code(), Some(2), "{}", out(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("2 of 4 runs refused before running")
            && err.contains("--skip-unstable stores them as refused and runs the others"),
        "{err}"
    );
    assert!(!root.exists(), "a refused sweep wrote {}", root.display());
    // With it: the two refused runs stored as such, the others run; the
    // sweep is not all done (exit 1).
    let o = sweep(&["--skip-unstable"]);
    assert_eq!(o.status.code(), Some(1), "{}", out(&o));
    let text_out = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(
        text_out.contains("2 run(s) stored as refused (--skip-unstable); 2 to run"),
        "{text_out}"
    );
    assert!(
        text_out.contains("sweep skip: 4 runs (2 ran, 2 already stored): ")
            && text_out.contains("refused 2"),
        "{text_out}"
    );
    let dir = root.join("skip");
    let meta = |id: &str| -> serde_json::Value {
        serde_json::from_str(
            &std::fs::read_to_string(dir.join("runs").join(id).join("meta.json")).unwrap(),
        )
        .unwrap()
    };
    for r in &stiff {
        let run = dir.join("runs").join(&r.run_id);
        let m = meta(&r.run_id);
        assert_eq!(m["status"], "refused", "{m}");
        assert_eq!(
            (m["steps"].as_u64(), m["shot"].is_null()),
            (Some(0), true),
            "{m}"
        );
        let detail = m["detail"].as_str().unwrap();
        assert!(
            detail.contains("bead-bead (lightest, d 0.0150 m): ω·dt = 3.068")
                && detail.contains("past the beeman limit")
                && detail.ends_with("--allow-unstable runs it anyway"),
            "{detail}"
        );
        assert_eq!(m["preflight"]["verdict"], "unstable", "{m}");
        assert!(m["preflight"]["stable_dt"].as_f64().unwrap() < 1e-5, "{m}");
        // Its config is the run's own, and nothing ran.
        let p = store::schema::read_config(&run).unwrap();
        assert_eq!(store::run_id(&p), r.run_id);
        assert!(!run.join("series.parquet").exists());
    }
    for r in &soft {
        let m = meta(&r.run_id);
        assert_ne!(m["status"], "refused", "{m}");
        assert!(
            dir.join("runs")
                .join(&r.run_id)
                .join("series.parquet")
                .exists()
        );
    }
    // The refused runs are the sweep's: in plan.csv, `status` and the
    // report's run table.
    let csv = std::fs::read_to_string(dir.join("plan.csv")).unwrap();
    let page = std::fs::read_to_string(dir.join("index.html")).unwrap();
    for r in &plan.runs {
        assert!(
            csv.contains(&r.run_id),
            "{} not in plan.csv:\n{csv}",
            r.run_id
        );
        assert!(page.contains(&r.run_id), "{} not on the page", r.run_id);
    }
    let st = exec::status(&dir).unwrap();
    assert_eq!(
        (st.total, st.counts.get("refused")),
        (4, Some(&2)),
        "{st:?}"
    );
    for r in &stiff {
        assert!(
            st.not_done
                .iter()
                .any(|(id, s, _)| id == &r.run_id && s == "refused"),
            "{st:?}"
        );
    }
    // Again: nothing runs, the refused runs are left as they were.
    let before: Vec<String> = stiff
        .iter()
        .map(|r| {
            std::fs::read_to_string(dir.join("runs").join(&r.run_id).join("meta.json")).unwrap()
        })
        .collect();
    let o = sweep(&["--skip-unstable"]);
    let again = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(
        again.contains("sweep skip: 4 runs (0 ran, 4 already stored)"),
        "{again}"
    );
    for (r, b) in stiff.iter().zip(&before) {
        let now =
            std::fs::read_to_string(dir.join("runs").join(&r.run_id).join("meta.json")).unwrap();
        assert_eq!(&now, b, "{} rewritten", r.run_id);
    }
    // --force does not run them either (the preflight still refuses).
    let o = sweep(&["--skip-unstable", "--force"]);
    let forced = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(
        forced.contains("sweep skip: 4 runs (2 ran, 2 already stored)"),
        "{forced}"
    );
    // Allowed, they run: a refused run is not a result to keep.
    let o = sweep(&["--allow-unstable"]);
    let allowed = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(
        allowed.contains("sweep skip: 4 runs (2 ran, 2 already stored)"),
        "{allowed}"
    );
    for r in &stiff {
        let m = meta(&r.run_id);
        assert_ne!(m["status"], "refused", "{m}");
        assert!(m["steps"].as_u64().unwrap() > 0, "{m}");
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn status_without_slurm_says_what_is_stored_running_stale_and_pending() {
    let d = tmp("status");
    let f = d.join("s.toml");
    let root = d.join("reports");
    let scene = |angles: &str| {
        tiny(
            "st",
            &format!(
                "repetitions = 1\n[sweep]\n\"ball.angle\" = [{angles}]\n[output]\ncheckpoint_every = 1e6\n"
            ),
        )
    };
    let sweep = |env: Option<&str>| {
        let mut c = bin();
        c.arg("sweep")
            .arg(&f)
            .arg("--root")
            .arg(&root)
            .args(["-j", "1"]);
        if let Some(at) = env {
            c.env("CANNONBALL_TEST_DIE_AT", at);
        }
        c.output().unwrap()
    };
    // Two runs stored.
    std::fs::write(&f, scene("80.0, 90.0")).unwrap();
    let o = sweep(None);
    assert!(matches!(o.status.code(), Some(0 | 1)), "{}", out(&o));
    // Four more; the first of them killed after shot step 1500 with a
    // checkpoint at step 1000 (t = 0.010 s), the other three never started.
    let text = scene("80.0, 90.0, 70.0, 60.0, 50.0, 40.0");
    std::fs::write(&f, &text).unwrap();
    let o = sweep(Some("shot:1000:1500"));
    assert_eq!(
        std::os::unix::process::ExitStatusExt::signal(&o.status),
        Some(9),
        "{}",
        out(&o)
    );
    let plan = plan_of(&text);
    let dir = root.join("st");
    let runs = dir.join("runs");
    let parts = store::partials(&runs);
    assert_eq!(parts.len(), 1, "{parts:?}");
    let killed = parts[0].name.clone();
    assert!(parts[0].is_stale() && parts[0].path.join("checkpoint.bin").exists());
    let stored: Vec<&str> = plan.runs[..2].iter().map(|r| r.run_id.as_str()).collect();
    let rest: Vec<&str> = plan
        .runs
        .iter()
        .map(|r| r.run_id.as_str())
        .filter(|id| !stored.contains(id) && *id != killed)
        .collect();
    assert_eq!(rest.len(), 3);
    // Of the three: one written by another host (maybe alive), one by a
    // live process of this host (this test), one left by a dead process of
    // this host without a checkpoint.
    let host = store::host();
    let me = std::process::id();
    let other = runs.join(format!(".{}.partial-elsewhere_node-1-2", rest[0]));
    let live = runs.join(format!(".{}.partial-{host}-{me}-3", rest[1]));
    let dead = runs.join(format!(".{}.partial-{host}-99999999-4", rest[2]));
    for p in [&other, &live, &dead] {
        std::fs::create_dir_all(p).unwrap();
    }
    let o = bin()
        .arg("status")
        .arg(&dir)
        .arg("--json")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", out(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["total"], 6, "{v}");
    // The stored ones by their own status; the killed and the dead one's
    // runs pending (every writer gone), the other two running.
    let metas: Vec<store::Meta> = stored
        .iter()
        .map(|id| store::schema::read_meta(&runs.join(id)).unwrap())
        .collect();
    let mut want = std::collections::BTreeMap::new();
    for m in &metas {
        *want.entry(m.status.name().to_string()).or_insert(0u64) += 1;
    }
    want.insert("pending".into(), 2);
    want.insert("running".into(), 2);
    let counts: std::collections::BTreeMap<String, u64> =
        serde_json::from_value(v["counts"].clone()).unwrap();
    assert_eq!(counts, want, "{v}");
    let done: Vec<&str> = stored
        .iter()
        .zip(&metas)
        .filter(|(_, m)| m.status == store::Status::Done)
        .map(|(id, _)| *id)
        .collect();
    assert_eq!(v["done"], serde_json::json!(done), "{v}");
    for (id, m) in stored.iter().zip(&metas) {
        if m.status != store::Status::Done {
            assert!(
                v["not_done"]
                    .as_array()
                    .unwrap()
                    .contains(&serde_json::json!([id, m.status.name(), m.detail])),
                "{id}: {v}"
            );
        }
    }
    assert_eq!(
        v["pending"],
        serde_json::json!(
            plan.runs
                .iter()
                .map(|r| r.run_id.as_str())
                .filter(|id| *id == killed || *id == rest[2])
                .collect::<Vec<_>>()
        ),
        "{v}"
    );
    let writing = |id: &str| -> serde_json::Value {
        v["running"]
            .as_array()
            .unwrap()
            .iter()
            .find(|w| w["run_id"] == id)
            .unwrap_or_else(|| panic!("{id} not running in {v}"))
            .clone()
    };
    let k = writing(&killed);
    assert_eq!(
        (k["stale"].as_bool(), k["host"].as_str()),
        (Some(true), Some(host)),
        "{k}"
    );
    assert_eq!(k["checkpoint"], "shot t = 0.010 s", "{k}");
    let o2 = writing(rest[0]);
    assert_eq!(
        (
            o2["stale"].as_bool(),
            o2["host"].as_str(),
            o2["pid"].as_u64()
        ),
        (Some(false), Some("elsewhere_node"), Some(1)),
        "{o2}"
    );
    let l = writing(rest[1]);
    assert_eq!(
        (l["stale"].as_bool(), l["pid"].as_u64()),
        (Some(false), Some(me as u64)),
        "{l}"
    );
    let g = writing(rest[2]);
    assert_eq!(
        (g["stale"].as_bool(), g["checkpoint"].is_null()),
        (Some(true), true),
        "{g}"
    );
    // One settled bed, shared by all six and in the cache; the newest job
    // is the killed local one: four runs, its bed from the cache, nothing
    // submitted to Slurm and no queue asked.
    assert_eq!(
        (v["beds"].as_u64(), v["beds_cached"].as_u64()),
        (Some(1), Some(1)),
        "{v}"
    );
    let job = &v["job"];
    assert_eq!(job["executor"], "local", "{job}");
    assert_eq!(
        (job["beds"].as_u64(), job["runs"].as_u64()),
        (Some(0), Some(4)),
        "{job}"
    );
    assert_eq!(job["submitted"], serde_json::json!([]), "{job}");
    assert_eq!(job["queue"], serde_json::json!([]), "{job}");
    assert!(job["queue_error"].is_null(), "{job}");
    // The same as text.
    let o = bin().arg("status").arg(&dir).output().unwrap();
    assert!(o.status.success(), "{}", out(&o));
    let t = String::from_utf8_lossy(&o.stdout).to_string();
    let kp = &parts[0];
    for line in [
        format!(
            "  stale      {killed} (partial folder of host {host}, pid {}, which is gone, checkpoint at shot t = 0.010 s: the next attempt continues from it)",
            kp.pid
        ),
        format!("  running    {} (host elsewhere_node, pid 1)", rest[0]),
        format!("  running    {} (host {host}, pid {me})", rest[1]),
        format!(
            "  stale      {} (partial folder of host {host}, pid 99999999, which is gone; the next sweep or task here removes it)",
            rest[2]
        ),
        format!(
            "  pending    {}",
            v["pending"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_str().unwrap())
                .collect::<Vec<_>>()
                .join(" ")
        ),
        format!(
            "newest job {} (local): 0 beds, 4 runs",
            job["id"].as_str().unwrap()
        ),
    ] {
        assert!(t.lines().any(|l| l == line), "no line {line:?} in\n{t}");
    }
    let counts_text: Vec<String> = want.iter().map(|(k, n)| format!("{k} {n}")).collect();
    assert_eq!(
        t.lines().next().unwrap(),
        format!(
            "sweep st ({}): 6 runs: {}; beds 1 of 1 in the cache",
            dir.display(),
            counts_text.join(", ")
        ),
        "{t}"
    );
    assert!(!t.contains("slurm"), "{t}");
    // Not a sweep folder: exit 2, saying so.
    let o = bin().arg("status").arg(&d).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", out(&o));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("a sweep folder?"),
        "{}",
        out(&o)
    );
    let _ = std::fs::remove_dir_all(&d);
}

/// A sweep's `--root` as a user types it (bare, `./`, `../`, absolute):
/// each form names the same folder, so a sweep stored through one form is
/// found stored through every other (the dry run counts it stored), and a
/// second sweep through a relative form runs nothing again and leaves the
/// stored run's files as they were.
#[test]
fn a_sweeps_root_is_the_same_folder_whatever_form_it_is_typed_in() {
    let d = tmp("rootforms");
    let work = d.join("work");
    let beside = d.join("beside");
    std::fs::create_dir_all(&work).unwrap();
    std::fs::create_dir_all(&beside).unwrap();
    let f = d.join("rf.toml");
    std::fs::write(
        &f,
        tiny("rf", "repetitions = 1\n[sweep]\n\"ball.angle\" = [80.0]\n"),
    )
    .unwrap();
    let sweep = |cwd: &Path, root: &str, dry: bool| {
        let mut c = bin();
        c.current_dir(cwd)
            .arg("sweep")
            .arg(&f)
            .arg("--root")
            .arg(root);
        if dry {
            c.arg("--dry-run");
        }
        let o = c.output().unwrap();
        assert!(
            o.status.code().is_some_and(|c| c <= 1),
            "{root}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        String::from_utf8(o.stdout).unwrap()
    };
    // Stored through the bare form, from `work`.
    sweep(&work, "reports", false);
    let runs = work.join("reports/rf/runs");
    let stored: Vec<PathBuf> = std::fs::read_dir(&runs)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(stored.len(), 1, "{stored:?}");
    let meta = std::fs::read(stored[0].join("meta.json")).unwrap();
    let abs = work.join("reports");
    for (cwd, root) in [
        (&work, "reports"),
        (&work, "./reports"),
        (&beside, "../work/reports"),
        (&beside, abs.to_str().unwrap()),
    ] {
        let out = sweep(cwd, root, true);
        assert!(
            out.contains("total to run: 0 of 1 distinct runs (1 stored"),
            "{root} from {}: {out}",
            cwd.display()
        );
    }
    for (cwd, root) in [(&work, "./reports"), (&beside, "../work/reports")] {
        sweep(cwd, root, false);
        let now: Vec<PathBuf> = std::fs::read_dir(&runs)
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        assert_eq!(now, stored, "{root}");
        assert_eq!(
            std::fs::read(stored[0].join("meta.json")).unwrap(),
            meta,
            "{root}"
        );
    }
    assert!(!beside.join("reports").exists() && !d.join("reports").exists());
}
