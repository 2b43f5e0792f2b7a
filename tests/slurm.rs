//! Sweeps through a real Slurm: job arrays, cancellation and resubmission,
//! a task killed mid-run and requeued, and sweeps handed between the local
//! executor and Slurm.
//!
//! These tests need a running Slurm that this user may submit to (`.ci/run`
//! starts a single-node one) and run only with `CANNONBALL_TEST_SLURM=1`;
//! then a Slurm that cannot be used fails them loudly. Without the variable
//! each prints one `skipped:` line.

use std::collections::BTreeMap;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use cannonball::exec::slurm::SlurmRecord;
use cannonball::exec::{self, Job};
use cannonball::store;

mod common;
use common::bin;

fn tmp(tag: &str) -> common::Scratch {
    common::tmp_dir("slurm", tag)
}

/// Whether to run: true with `CANNONBALL_TEST_SLURM=1` and a usable Slurm
/// (panics when it is not usable); false, saying so, without the variable.
fn slurm(test: &str) -> bool {
    if std::env::var("CANNONBALL_TEST_SLURM").as_deref() != Ok("1") {
        // Straight to stderr, in one write: the harness captures println!.
        let line = format!("{test}: skipped: set CANNONBALL_TEST_SLURM=1 with a running Slurm\n");
        let _ = std::io::stderr().write_all(line.as_bytes());
        return false;
    }
    let o = Command::new("sinfo")
        .args(["-h", "-o", "%T"])
        .output()
        .unwrap_or_else(|e| panic!("CANNONBALL_TEST_SLURM=1 but sinfo cannot run: {e}"));
    let states = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(
        o.status.success()
            && states
                .lines()
                .any(|s| ["idle", "mixed", "allocated", "completing"].contains(&s.trim())),
        "CANNONBALL_TEST_SLURM=1 but Slurm is not usable: sinfo says {:?} {}",
        states,
        String::from_utf8_lossy(&o.stderr)
    );
    true
}

/// `scenarios/quick.toml` with 3 repetitions × 2 ball angles, named `name`.
fn quick_sweep(dir: &Path, name: &str) -> PathBuf {
    let quick =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/quick.toml"))
            .unwrap();
    let text = format!(
        "repetitions = 3\n{}\n[sweep]\n\"ball.angle\" = [80.0, 90.0]\n",
        quick.replace("name = \"quick\"", &format!("name = \"{name}\""))
    );
    let f = dir.join(format!("{name}.toml"));
    std::fs::write(&f, text).unwrap();
    f
}

/// Shrinks quick.toml's scene so a run takes a fraction of a second.
const SMALL: [&str; 10] = [
    "--set",
    "bed.count=150",
    "--set",
    "settle.min_time=0.1",
    "--set",
    "settle.max_time=0.3",
    "--set",
    "stop.min_time=0.1",
    "--set",
    "stop.max_time=0.3",
];

fn run(c: &mut Command) -> Output {
    let o = c.output().unwrap();
    assert!(
        o.status.code().is_some_and(|c| c <= 1),
        "{:?} exited {:?}:\n{}\n{}",
        c,
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

/// `cannonball sweep SCENARIO --root ROOT <args>`.
fn sweep(scenario: &Path, root: &Path, args: &[&str]) -> Output {
    run(bin()
        .arg("sweep")
        .arg(scenario)
        .arg("--root")
        .arg(root)
        .args(args))
}

/// Cancels the Slurm jobs of every job folder of a sweep when dropped, so a
/// failing test leaves no jobs behind.
struct Jobs(PathBuf);

impl Jobs {
    fn ids(&self) -> Vec<String> {
        Job::list(&self.0)
            .iter()
            .filter_map(|j| SlurmRecord::read(&j.job_dir()))
            .flat_map(|r| r.job_ids())
            .collect()
    }
    fn cancel(&self) {
        let ids = self.ids();
        if !ids.is_empty() {
            let _ = Command::new("scancel").args(&ids).status();
        }
    }
    /// Wait until none of the sweep's Slurm jobs is queued or running.
    fn wait_gone(&self, within: Duration) {
        let t = Instant::now();
        loop {
            let q = exec::slurm::queue(&self.ids()).unwrap();
            if q.is_empty() {
                return;
            }
            assert!(t.elapsed() < within, "jobs still queued: {q:?}");
            std::thread::sleep(Duration::from_millis(200));
        }
    }
}

impl Drop for Jobs {
    fn drop(&mut self) {
        self.cancel();
    }
}

/// The newest job of the sweep folder and its Slurm record.
fn newest(dir: &Path) -> (Job, SlurmRecord) {
    let j = Job::load(dir, None).unwrap();
    let r = SlurmRecord::read(&j.job_dir()).expect("slurm.json of the newest job");
    (j, r)
}

/// Wait for the report job of `job` to finish; on a timeout say what Slurm
/// and the logs say.
fn wait_finished(job: &Job, within: Duration) -> String {
    let log = job.job_dir().join("logs/report.out");
    let t = Instant::now();
    loop {
        let text = std::fs::read_to_string(&log).unwrap_or_default();
        if text.contains(&format!("finished job {}", job.id)) {
            return text;
        }
        if t.elapsed() > within {
            let q = Command::new("squeue").output().unwrap();
            let mut logs = String::new();
            if let Ok(rd) = std::fs::read_dir(job.job_dir().join("logs")) {
                for e in rd.flatten() {
                    logs += &format!(
                        "--- {}\n{}\n",
                        e.path().display(),
                        std::fs::read_to_string(e.path()).unwrap_or_default()
                    );
                }
            }
            panic!(
                "job {} did not finish within {within:?}; squeue:\n{}\n{logs}",
                job.id,
                String::from_utf8_lossy(&q.stdout)
            );
        }
        std::thread::sleep(Duration::from_millis(200));
    }
}

/// Run ids of the plan (`plan.csv`).
fn plan_ids(dir: &Path) -> Vec<String> {
    store::schema::read_plan(dir)
        .unwrap()
        .rows
        .into_iter()
        .map(|r| r.run_id)
        .collect()
}

/// Stored runs: run id → meta.json text.
fn stored(dir: &Path) -> BTreeMap<String, String> {
    let mut m = BTreeMap::new();
    if let Ok(rd) = std::fs::read_dir(dir.join("runs")) {
        for e in rd.flatten() {
            let n = e.file_name().to_string_lossy().to_string();
            if n.starts_with('.') {
                continue;
            }
            if let Ok(t) = std::fs::read_to_string(e.path().join("meta.json")) {
                m.insert(n, t);
            }
        }
    }
    m
}

/// How often each run was stored, by the sweep log (one line per stored run,
/// whichever executor stored it).
fn times_run(dir: &Path, id: &str) -> usize {
    std::fs::read_to_string(dir.join("sweep.log"))
        .unwrap()
        .lines()
        .filter(|l| l.contains(&format!(" {id} point=")) && !l.contains("error:"))
        .count()
}

fn assert_every_run_once(dir: &Path) {
    let ids = plan_ids(dir);
    assert_eq!(ids.len(), 6);
    let st = stored(dir);
    for id in &ids {
        assert!(st.contains_key(id), "{id} not stored");
        for f in ["config.toml", "series.parquet", "bed.xyz", "final.xyz"] {
            assert!(dir.join("runs").join(id).join(f).exists(), "{id}/{f}");
        }
        assert_eq!(
            times_run(dir, id),
            1,
            "{id} stored {} times",
            times_run(dir, id)
        );
    }
    assert!(store::partials(&dir.join("runs")).is_empty());
}

fn wait_until(what: &str, within: Duration, mut f: impl FnMut() -> bool) {
    let t = Instant::now();
    while !f() {
        assert!(t.elapsed() < within, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_slurm_sweep_is_bit_identical_to_local_and_reports_itself() {
    if !slurm("a_slurm_sweep_is_bit_identical_to_local_and_reports_itself") {
        return;
    }
    let d = tmp("same");
    let f = quick_sweep(&d, "qs");
    let (local, remote) = (d.join("local"), d.join("slurm"));
    sweep(&f, &local, &SMALL);
    // The tasks see a CANNONBALL_ variable the submitter did not: they read
    // the configs written at prepare time, so it changes nothing.
    let mut args = SMALL.to_vec();
    args.extend([
        "--executor",
        "slurm",
        "--max-parallel",
        "2",
        "--sbatch-arg=--export=ALL,CANNONBALL_BEAD__GAMMA=321",
    ]);
    let o = sweep(&f, &remote, &args);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("submitted 3 beds and 6 runs to Slurm"),
        "{out}"
    );
    let dir = remote.join("qs");
    let jobs = Jobs(dir.clone());
    let (job, rec) = newest(&dir);
    assert_eq!(rec.job_ids().len(), 3, "{rec:?}");
    // What Slurm holds: the shots wait for the beds, the report for the shots.
    let dep = |what: &str| {
        let id = rec.scripts.iter().find(|s| s.what.name() == what).unwrap();
        let o = Command::new("squeue")
            .args(["-h", "-o", "%E", "-j", id.job_id.as_ref().unwrap()])
            .output()
            .unwrap();
        String::from_utf8_lossy(&o.stdout).to_string()
    };
    let id_of = |what: &str| {
        rec.scripts
            .iter()
            .find(|s| s.what.name() == what)
            .unwrap()
            .job_id
            .clone()
            .unwrap()
    };
    assert!(
        dep("shots").contains(&format!("afterany:{}", id_of("beds"))),
        "{}",
        dep("shots")
    );
    assert!(
        dep("report").contains(&format!("afterany:{}", id_of("shots"))),
        "{}",
        dep("report")
    );
    let report = wait_finished(&job, Duration::from_secs(240));
    assert_every_run_once(&dir);
    for id in plan_ids(&dir) {
        let a =
            store::read_parquet(&local.join("qs/runs").join(&id).join("series.parquet")).unwrap();
        let b = store::read_parquet(&dir.join("runs").join(&id).join("series.parquet")).unwrap();
        assert!(a.height() > 10);
        assert_eq!(
            exec::frame_differences(&a, &b),
            Vec::<String>::new(),
            "{id}"
        );
        let ma = store::schema::read_meta(&local.join("qs/runs").join(&id)).unwrap();
        let mb = store::schema::read_meta(&dir.join("runs").join(&id)).unwrap();
        assert_eq!(
            (ma.status, &ma.shot, &ma.settle),
            (mb.status, &mb.shot, &mb.settle)
        );
        assert!(mb.bed_cached);
    }
    // Each bed was settled once, by its own task.
    let log = std::fs::read_to_string(dir.join("sweep.log")).unwrap();
    for b in &job.beds {
        assert_eq!(log.matches(&format!("bed {} settled", b.key)).count(), 1);
    }
    // The report page was built by the dependent job.
    assert!(report.contains("report: "), "{report}");
    assert!(dir.join("index.html").exists());
    let sj = store::schema::read_sweep(&dir).unwrap();
    assert!(sj.wall_time_s.is_some_and(|w| w > 0.0));
    // status: everything stored, nothing queued.
    let o = run(bin().arg("status").arg(&dir).arg("--json"));
    let st: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(st["total"], 6);
    assert!(st["pending"].as_array().unwrap().is_empty(), "{st}");
    assert_eq!(st["job"]["executor"], "slurm");
    // Submitting again submits nothing.
    let o = sweep(&f, &remote, &args);
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("nothing to submit: all 6 runs are stored")
    );
    drop(jobs);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_cancelled_sweep_submitted_again_loses_nothing_and_reruns_nothing() {
    if !slurm("a_cancelled_sweep_submitted_again_loses_nothing_and_reruns_nothing") {
        return;
    }
    let d = tmp("cancel");
    let f = quick_sweep(&d, "qc");
    let root = d.join("reports");
    let mut args = SMALL.to_vec();
    args.extend(["--executor", "slurm", "--max-parallel", "1"]);
    sweep(&f, &root, &args);
    let dir = root.join("qc");
    let jobs = Jobs(dir.clone());
    // Half-way: some runs stored, not all.
    wait_until("a first stored run", Duration::from_secs(120), || {
        !stored(&dir).is_empty()
    });
    jobs.cancel();
    jobs.wait_gone(Duration::from_secs(60));
    let before = stored(&dir);
    assert!(
        before.len() < 6,
        "all runs ended before the cancel: {before:?}"
    );
    let o = sweep(&f, &root, &args);
    let out = String::from_utf8_lossy(&o.stdout);
    let (job, _) = newest(&dir);
    assert_eq!(job.shots.len(), 6 - before.len(), "{out}");
    assert_eq!(job.stored.len(), before.len());
    wait_finished(&job, Duration::from_secs(240));
    assert_every_run_once(&dir);
    for (id, meta) in &before {
        assert_eq!(&stored(&dir)[id], meta, "{id} was run again");
    }
    drop(jobs);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_task_killed_mid_run_and_requeued_leaves_no_half_run_and_finishes() {
    if !slurm("a_task_killed_mid_run_and_requeued_leaves_no_half_run_and_finishes") {
        return;
    }
    let d = tmp("requeue");
    let f = quick_sweep(&d, "qk");
    let root = d.join("reports");
    // Shots long enough (about a second) to be caught running.
    let args = [
        "--set",
        "bed.count=150",
        "--set",
        "settle.min_time=0.1",
        "--set",
        "settle.max_time=0.3",
        "--set",
        "stop.min_time=1.0",
        "--set",
        "stop.max_time=1.2",
        "--set",
        "stop.ke_threshold=0",
        "--executor",
        "slurm",
        "--max-parallel",
        "1",
    ];
    sweep(&f, &root, &args);
    let dir = root.join("qk");
    let runs = dir.join("runs");
    let jobs = Jobs(dir.clone());
    let (job, rec) = newest(&dir);
    // A shot being written by a task of this host.
    let mut victim = None;
    wait_until("a run being written", Duration::from_secs(120), || {
        victim = store::partials(&runs)
            .into_iter()
            .find(|p| p.host.as_deref() == Some(store::host()));
        victim.is_some()
    });
    let victim = victim.unwrap();
    let ok = Command::new("kill")
        .args(["-KILL", &victim.pid.to_string()])
        .status()
        .unwrap();
    assert!(ok.success());
    wait_until("the task to die", Duration::from_secs(10), || {
        !Path::new("/proc").join(victim.pid.to_string()).exists()
    });
    // Nothing half-written looks done; status calls the folder stale.
    assert!(!runs.join(&victim.name).exists());
    assert!(victim.path.exists());
    let o = run(bin().arg("status").arg(&dir).arg("--json"));
    let st: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let w = st["running"]
        .as_array()
        .unwrap()
        .iter()
        .find(|w| w["run_id"] == victim.name.as_str())
        .unwrap_or_else(|| panic!("{st}"));
    assert_eq!(w["stale"], true, "{st}");
    // Requeue that array task (and lift the requeue hold).
    let shots = rec
        .scripts
        .iter()
        .find(|s| s.what.name() == "shots")
        .unwrap();
    let unit = job.beds.len()
        + job
            .shots
            .iter()
            .position(|s| s.run_id == victim.name)
            .unwrap();
    let task = format!("{}_{}", shots.job_id.as_ref().unwrap(), unit - shots.offset);
    let rq = Command::new("scontrol")
        .args(["requeue", &task])
        .output()
        .unwrap();
    assert!(
        rq.status.success(),
        "{}",
        String::from_utf8_lossy(&rq.stderr)
    );
    let _ = Command::new("scontrol")
        .args(["update", &format!("JobId={task}"), "StartTime=now"])
        .status();
    wait_finished(&job, Duration::from_secs(240));
    assert_every_run_once(&dir);
    assert!(
        !victim.path.exists(),
        "the requeued task removes its dead partial folder"
    );
    let log = std::fs::read_to_string(
        job.job_dir()
            .join("logs")
            .join(format!("shots-{}.out", unit - shots.offset)),
    )
    .unwrap();
    assert!(log.contains("its writer on this host is gone"), "{log}");
    // The requeued run is the run an uninterrupted one would have stored.
    let o = run(bin().arg("rerun").arg(runs.join(&victim.name)));
    assert!(String::from_utf8_lossy(&o.stdout).contains("bit-identical: yes"));
    drop(jobs);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_sweep_started_locally_finishes_on_slurm_and_the_reverse() {
    if !slurm("a_sweep_started_locally_finishes_on_slurm_and_the_reverse") {
        return;
    }
    let d = tmp("handover");
    // Local first, killed after a run is stored; Slurm finishes it.
    let f = quick_sweep(&d, "ql");
    let root = d.join("reports");
    let dir = root.join("ql");
    let mut child = bin()
        .arg("sweep")
        .arg(&f)
        .args(["-j", "1", "--root"])
        .arg(&root)
        .args(SMALL)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    wait_until("a first local run", Duration::from_secs(60), || {
        !stored(&dir).is_empty()
    });
    child.kill().unwrap();
    child.wait().unwrap();
    let before = stored(&dir);
    assert!(before.len() < 6, "{before:?}");
    let mut args = SMALL.to_vec();
    args.extend(["--executor", "slurm", "--max-parallel", "2"]);
    sweep(&f, &root, &args);
    let jobs = Jobs(dir.clone());
    let (job, _) = newest(&dir);
    assert_eq!(job.shots.len(), 6 - before.len());
    wait_finished(&job, Duration::from_secs(240));
    assert_every_run_once(&dir);
    for (id, meta) in &before {
        assert_eq!(&stored(&dir)[id], meta, "{id} was run again");
    }
    drop(jobs);

    // Slurm first, cancelled after a run is stored; a local sweep finishes it.
    let f = quick_sweep(&d, "qr");
    let dir = root.join("qr");
    let mut args = SMALL.to_vec();
    args.extend(["--executor", "slurm", "--max-parallel", "1"]);
    sweep(&f, &root, &args);
    let jobs = Jobs(dir.clone());
    wait_until("a first Slurm run", Duration::from_secs(120), || {
        !stored(&dir).is_empty()
    });
    jobs.cancel();
    jobs.wait_gone(Duration::from_secs(60));
    let before = stored(&dir);
    assert!(before.len() < 6, "{before:?}");
    let mut args = SMALL.to_vec();
    args.extend(["-j", "2"]);
    let o = sweep(&f, &root, &args);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains(&format!(
            "({} ran, {} already stored",
            6 - before.len(),
            before.len()
        )),
        "{out}"
    );
    assert_every_run_once(&dir);
    for (id, meta) in &before {
        assert_eq!(&stored(&dir)[id], meta, "{id} was run again");
    }
    drop(jobs);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_sweep_with_tasks_still_queued_is_not_submitted_twice() {
    if !slurm("a_sweep_with_tasks_still_queued_is_not_submitted_twice") {
        return;
    }
    let d = tmp("twice");
    let f = quick_sweep(&d, "qt");
    let root = d.join("reports");
    let mut args = SMALL.to_vec();
    args.extend(["--executor", "slurm", "--max-parallel", "1"]);
    sweep(&f, &root, &args);
    let dir = root.join("qt");
    let jobs = Jobs(dir.clone());
    let o = bin()
        .arg("sweep")
        .arg(&f)
        .arg("--root")
        .arg(&root)
        .args(&args)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("still queued or running") && e.contains("run their runs twice"),
        "{e}"
    );
    assert_eq!(Job::list(&dir).len(), 1, "no second job was prepared");
    jobs.cancel();
    jobs.wait_gone(Duration::from_secs(60));
    drop(jobs);
    let _ = std::fs::remove_dir_all(&d);
}

/// One run of `quick.toml` as a sweep named `name`, with a shot of about
/// a second (100 000 steps) and checkpoints every 0.2 s of wall time.
fn checkpointed_sweep(dir: &Path, name: &str) -> (PathBuf, Vec<&'static str>) {
    let quick =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/quick.toml"))
            .unwrap();
    let f = dir.join(format!("{name}.toml"));
    std::fs::write(
        &f,
        quick.replace("name = \"quick\"", &format!("name = \"{name}\"")),
    )
    .unwrap();
    let args = vec![
        "--set",
        "output.checkpoint_every=0.2",
        "--set",
        "contact.tangential=\"coulomb\"",
        "--set",
        "integrator.scheme=\"gear\"",
        "--set",
        "stop.ke_threshold=0",
        "--set",
        "stop.min_time=1.0",
        "--set",
        "stop.max_time=1.0",
    ];
    (f, args)
}

/// The partial folder of the sweep's one run once it holds a checkpoint of
/// the shot.
fn wait_shot_checkpoint(runs: &Path) -> store::Partial {
    let mut found = None;
    wait_until("a shot checkpoint", Duration::from_secs(180), || {
        found = store::partials(runs).into_iter().find(|p| {
            std::fs::read(p.path.join(exec::checkpoint::FILE))
                .ok()
                .and_then(|b| exec::checkpoint::decode(&b).ok())
                .is_some_and(|c| c.snapshot.phase == cannonball::engine::Phase::Shot)
        });
        found.is_some()
    });
    found.unwrap()
}

/// Series (bit-exact text) and meta.json without times and threads of the
/// one run stored under `dir`.
fn one_run(dir: &Path) -> (String, serde_json::Value) {
    let st = stored(dir);
    assert_eq!(st.len(), 1, "{:?}", st.keys());
    let (id, meta) = st.into_iter().next().unwrap();
    let df = store::read_parquet(&dir.join("runs").join(&id).join("series.parquet")).unwrap();
    let series = format!("{:?}", store::samples_from_frame(&df).unwrap());
    let mut v: serde_json::Value = serde_json::from_str(&meta).unwrap();
    for k in [
        "wall_time_s",
        "particle_steps_per_second",
        "created_unix",
        "wall_time_min_s",
        "preflight",
        "git",
        "threads",
        "settle_wall_time_s",
    ] {
        v.as_object_mut().unwrap().remove(k);
    }
    (series, v)
}

#[test]
fn a_task_signalled_before_its_time_limit_checkpoints_requeues_itself_and_continues() {
    if !slurm("a_task_signalled_before_its_time_limit_checkpoints_requeues_itself_and_continues") {
        return;
    }
    let d = tmp("ckpt-signal");
    let (f, args) = checkpointed_sweep(&d, "qc");
    let local = d.join("local");
    sweep(&f, &local, &args);
    let root = d.join("slurm");
    let mut sargs = args.clone();
    sargs.extend(["--executor", "slurm"]);
    sweep(&f, &root, &sargs);
    let dir = root.join("qc");
    let jobs = Jobs(dir.clone());
    let (job, rec) = newest(&dir);
    let script = std::fs::read_to_string(job.job_dir().join("shots.sbatch")).unwrap();
    assert!(script.contains("#SBATCH --signal=B:USR1@120"), "{script}");
    assert!(script.contains("#SBATCH --requeue"), "{script}");
    let first = wait_shot_checkpoint(&dir.join("runs"));
    // What Slurm sends two minutes before the time limit (--signal=B:USR1).
    let shots = rec
        .scripts
        .iter()
        .find(|s| s.what.name() == "shots")
        .unwrap();
    let task = format!("{}_0", shots.job_id.as_ref().unwrap());
    let ok = Command::new("scancel")
        .args(["--signal=USR1", "--batch", &task])
        .status()
        .unwrap();
    assert!(ok.success());
    let log = job.job_dir().join("logs/shots-0.out");
    wait_until(
        "the task to requeue itself",
        Duration::from_secs(60),
        || {
            std::fs::read_to_string(&log)
                .unwrap_or_default()
                .contains("requeued Slurm task")
        },
    );
    // Its folder stays (its writer is gone), with the checkpoint.
    wait_until("the task to end", Duration::from_secs(30), || {
        !Path::new("/proc").join(first.pid.to_string()).exists()
    });
    // Pending again: Slurm holds a requeued task back for two minutes
    // (lifting that early can make the launch fail while the first
    // attempt's step is still being cleaned up), then starts it itself.
    wait_until(
        "the task to be pending again",
        Duration::from_secs(60),
        || {
            exec::slurm::queue(std::slice::from_ref(&task))
                .unwrap()
                .iter()
                .any(|q| q.state == "PENDING")
        },
    );
    wait_until(
        "the requeued task to start",
        Duration::from_secs(300),
        || {
            std::fs::read_to_string(&log)
                .unwrap_or_default()
                .contains("continues from its checkpoint at shot")
        },
    );
    wait_finished(&job, Duration::from_secs(240));
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(text.contains("stopping on the signal"), "{text}");
    assert_eq!(
        text.matches("unit 1 of job").count(),
        2,
        "the task ran twice: {text}"
    );
    assert!(!first.path.exists(), "the dead task's folder was removed");
    assert!(store::partials(&dir.join("runs")).is_empty());
    let (a, b) = (one_run(&local.join("qc")), one_run(&dir));
    assert!(a.0 == b.0, "series differ from the local run");
    assert_eq!(a.1, b.1, "meta differs from the local run");
    drop(jobs);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_task_killed_after_a_checkpoint_is_continued_by_the_next_submission() {
    if !slurm("a_task_killed_after_a_checkpoint_is_continued_by_the_next_submission") {
        return;
    }
    let d = tmp("ckpt-kill");
    let (f, args) = checkpointed_sweep(&d, "qd");
    let local = d.join("local");
    sweep(&f, &local, &args);
    let root = d.join("slurm");
    let mut sargs = args.clone();
    sargs.extend(["--executor", "slurm"]);
    sweep(&f, &root, &sargs);
    let dir = root.join("qd");
    let jobs = Jobs(dir.clone());
    let (job, _) = newest(&dir);
    let victim = wait_shot_checkpoint(&dir.join("runs"));
    let ok = Command::new("kill")
        .args(["-KILL", &victim.pid.to_string()])
        .status()
        .unwrap();
    assert!(ok.success());
    // The killed task fails (no requeue); the report job runs and says the
    // run is not stored.
    wait_finished(&job, Duration::from_secs(120));
    assert!(stored(&dir).is_empty());
    assert!(victim.path.join(exec::checkpoint::FILE).exists());
    let o = run(bin().arg("status").arg(&dir));
    let st = String::from_utf8_lossy(&o.stdout);
    assert!(
        st.contains("checkpoint at shot t =") && st.contains("the next attempt continues from it"),
        "{st}"
    );
    // Submitted again: the new task continues from the dead one's checkpoint.
    sweep(&f, &root, &sargs);
    let (job2, _) = newest(&dir);
    assert_ne!(job2.id, job.id);
    let jobs2 = Jobs(dir.clone());
    wait_finished(&job2, Duration::from_secs(240));
    let text = std::fs::read_to_string(job2.job_dir().join("logs/shots-0.out")).unwrap();
    assert!(
        text.contains("continues from its checkpoint at shot"),
        "{text}"
    );
    assert!(!victim.path.exists());
    assert!(store::partials(&dir.join("runs")).is_empty());
    let (a, b) = (one_run(&local.join("qd")), one_run(&dir));
    assert!(a.0 == b.0, "series differ from the local run");
    assert_eq!(a.1, b.1, "meta differs from the local run");
    drop(jobs2);
    drop(jobs);
    let _ = std::fs::remove_dir_all(&d);
}
