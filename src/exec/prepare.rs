//! Prepare: the plan and what is already stored → the [`Job`].
//!
//! The job says which runs will run and which are skipped (stored already,
//! with their status), which settled beds must be made and which are in the
//! bed cache, and which runs share which bed. It is written as
//! `jobs/<job-id>/job.json`, with each pending run's fully resolved
//! parameters in `jobs/<job-id>/configs/<run-id>.toml`: an executor (this
//! process, or a Slurm task on another node) reads them and never expands
//! the plan again.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::plan::Plan;
use crate::scenario::Params;
use crate::store::{self, Status, StoreError};

use super::ExecError;
use super::bed_cache;

/// Version of `job.json`.
pub const JOB_FORMAT: u32 = 1;

/// Options of [`prepare`].
/// Where a job runs (`job.json`'s `executor`: `local` or `slurm`; the
/// `--executor` values, whose help is the variants' comments).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum ExecutorKind {
    /// In this process, on all cores (or -j).
    #[default]
    Local,
    /// As Slurm job arrays (sbatch), one task per bed and per run.
    Slurm,
}

impl ExecutorKind {
    pub const fn name(self) -> &'static str {
        match self {
            ExecutorKind::Local => "local",
            ExecutorKind::Slurm => "slurm",
        }
    }
}

impl std::fmt::Display for ExecutorKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

#[derive(Debug, Clone)]
pub struct PrepareOpts {
    /// Run every run again (stored runs are moved aside, never deleted).
    pub force: bool,
    /// Run the runs stored as failed again.
    pub retry_failed: bool,
    /// Write the job (and `plan.csv`, `sweep.json`, move runs aside);
    /// false: only say what would be done (`--dry-run`), touching nothing.
    pub write: bool,
    /// Move the stored runs to redo aside (false: list them only; their
    /// tasks then find them stored, `--executor slurm --dry-run`).
    pub move_aside: bool,
    /// Which executor will run the job, and with how many threads
    /// (recorded in the job).
    pub executor: ExecutorKind,
    pub threads: usize,
    /// Runs the caller's preflight refused this time (`--skip-unstable`),
    /// stored as `refused` before the job is prepared: listed as stored
    /// (under a dry run, which stores nothing, as `refused`), never run,
    /// whatever `force` says (a run stored earlier under
    /// `--allow-unstable` keeps its status). They stay in `plan.csv`, so
    /// `status` and the report count them.
    pub refused: HashSet<String>,
}

impl Default for PrepareOpts {
    fn default() -> Self {
        PrepareOpts {
            force: false,
            retry_failed: false,
            write: true,
            move_aside: true,
            executor: ExecutorKind::Local,
            threads: 0,
            refused: HashSet::new(),
        }
    }
}

/// A run found stored and skipped.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StoredRun {
    pub run_id: String,
    pub status: Status,
}

/// Where the settled bed of a pending run comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BedPlan {
    /// Settled by one of the job's bed units, then shared.
    Settle,
    /// Found in the bed cache.
    Cached,
    /// The run settles its own bed (it cannot share one: it writes a trajectory).
    Own,
}

/// A settled bed the job makes: from the parameters of `run_id`, for `runs`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct BedUnit {
    pub key: String,
    pub run_id: String,
    pub runs: Vec<String>,
}

/// A pending run.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ShotUnit {
    pub run_id: String,
    pub point: usize,
    pub repetition: u32,
    pub seed: u64,
    /// Axis values of its point, `(key, value)` in axis order.
    pub values: Vec<(String, serde_json::Value)>,
    pub bed_key: Option<String>,
    pub bed: BedPlan,
}

/// One unit of work: units `0..beds.len()` are the beds, then the shots.
#[derive(Debug, Clone, Copy)]
pub enum Unit<'a> {
    Bed(&'a BedUnit),
    Shot(&'a ShotUnit),
}

/// What a sweep invocation has to do.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Job {
    pub format: u32,
    /// `<unix>-<host>-<pid>-<n>`: the folder `jobs/<id>/`.
    pub id: String,
    pub name: String,
    pub host: String,
    pub pid: u32,
    pub created_unix: f64,
    pub executor: ExecutorKind,
    pub threads: usize,
    /// Distinct runs of the plan.
    pub total: usize,
    /// Runs stored already and skipped.
    pub stored: Vec<StoredRun>,
    /// Stored runs run again (`--force`, `--retry-failed`, or a folder with
    /// no readable `meta.json`): moved aside to `runs/.<id>.old-…`.
    pub aside: Vec<String>,
    /// Beds to settle, in plan order.
    pub beds: Vec<BedUnit>,
    /// Keys of the beds found in the bed cache.
    pub cached_beds: Vec<String>,
    /// Runs to run, in plan order.
    pub shots: Vec<ShotUnit>,
    /// The sweep folder (where the job was read from or written to).
    #[serde(skip)]
    pub dir: PathBuf,
    /// Whether the job folder exists on disk.
    #[serde(skip)]
    pub written: bool,
}

impl Job {
    pub fn runs_dir(&self) -> PathBuf {
        self.dir.join("runs")
    }
    pub fn beds_dir(&self) -> PathBuf {
        self.dir.join("beds")
    }
    /// `jobs/<id>/`.
    pub fn job_dir(&self) -> PathBuf {
        self.dir.join("jobs").join(&self.id)
    }
    pub fn config_path(&self, run_id: &str) -> PathBuf {
        self.job_dir()
            .join("configs")
            .join(format!("{run_id}.toml"))
    }
    pub fn units(&self) -> usize {
        self.beds.len() + self.shots.len()
    }
    pub fn unit(&self, i: usize) -> Result<Unit<'_>, ExecError> {
        if i < self.beds.len() {
            Ok(Unit::Bed(&self.beds[i]))
        } else if i < self.units() {
            Ok(Unit::Shot(&self.shots[i - self.beds.len()]))
        } else {
            Err(ExecError::Job(format!(
                "{}: unit {i} out of range: the job has {} units ({} beds, {} runs)",
                self.job_dir().display(),
                self.units(),
                self.beds.len(),
                self.shots.len()
            )))
        }
    }
    pub fn shot(&self, run_id: &str) -> Option<&ShotUnit> {
        self.shots.iter().find(|s| s.run_id == run_id)
    }

    /// The resolved parameters of a pending run, read from the job's
    /// `configs/<run-id>.toml`. Refused unless they are exactly what was
    /// written: the same run id and the same text when written again.
    pub fn params(&self, run_id: &str) -> Result<Params, ExecError> {
        let path = self.config_path(run_id);
        let text = std::fs::read_to_string(&path).map_err(store::io_err(&path))?;
        let p: Params = toml::from_str(&text)
            .map_err(|e| ExecError::Job(format!("{}: {e}", path.display())))?;
        let again = toml::to_string(&p).map_err(|e| ExecError::Job(e.to_string()))?;
        let id = store::run_id(&p);
        if id != run_id || again != text {
            return Err(ExecError::Job(format!(
                "{}: does not hold run {run_id} as written (run id {id}); \
                 was it edited, or written by another version?",
                path.display()
            )));
        }
        Ok(p)
    }

    /// The bed groups of the local executor, in plan order: a shared bed
    /// (its key and plan) with its runs, or one run with its own bed.
    pub fn groups(&self) -> Vec<(Option<&str>, BedPlan, Vec<&ShotUnit>)> {
        let mut g: Vec<(Option<&str>, BedPlan, Vec<&ShotUnit>)> = Vec::new();
        for s in &self.shots {
            match (&s.bed_key, s.bed) {
                (Some(k), plan) if plan != BedPlan::Own => {
                    match g.iter_mut().find(|x| x.0 == Some(k.as_str())) {
                        Some(x) => x.2.push(s),
                        None => g.push((Some(k), plan, vec![s])),
                    }
                }
                _ => g.push((None, BedPlan::Own, vec![s])),
            }
        }
        g
    }

    /// Read `jobs/<id>/job.json` of the sweep folder `dir`; without an id,
    /// the newest job.
    pub fn load(dir: &Path, id: Option<&str>) -> Result<Job, ExecError> {
        let id = match id {
            Some(i) => i.to_string(),
            None => Job::list(dir).pop().map(|j| j.id).ok_or_else(|| {
                ExecError::Job(format!("{}: no job (no jobs/*/job.json)", dir.display()))
            })?,
        };
        let path = dir.join("jobs").join(&id).join("job.json");
        let text = std::fs::read_to_string(&path).map_err(store::io_err(&path))?;
        let mut job: Job = serde_json::from_str(&text)
            .map_err(|e| ExecError::Job(format!("{}: {e}", path.display())))?;
        if job.format != JOB_FORMAT {
            return Err(ExecError::Job(format!(
                "{}: job format {} (this version reads {JOB_FORMAT})",
                path.display(),
                job.format
            )));
        }
        job.dir = dir.to_path_buf();
        job.written = true;
        Ok(job)
    }

    /// Every readable job of the sweep folder `dir`, oldest first.
    pub fn list(dir: &Path) -> Vec<Job> {
        let Ok(rd) = std::fs::read_dir(dir.join("jobs")) else {
            return Vec::new();
        };
        let mut v: Vec<Job> = rd
            .flatten()
            .filter_map(|e| {
                let t = std::fs::read_to_string(e.path().join("job.json")).ok()?;
                let mut j: Job = serde_json::from_str(&t).ok()?;
                j.dir = dir.to_path_buf();
                j.written = true;
                Some(j)
            })
            .collect();
        v.sort_by(|a, b| a.created_unix.total_cmp(&b.created_unix));
        v
    }

    fn save(&self) -> Result<(), ExecError> {
        let json =
            serde_json::to_string_pretty(self).map_err(|e| StoreError::Other(e.to_string()))?;
        store::write_atomic(&self.job_dir().join("job.json"), json.as_bytes())?;
        Ok(())
    }
}

fn job_id() -> String {
    use std::sync::atomic::{AtomicU64, Ordering};
    static N: AtomicU64 = AtomicU64::new(0);
    format!(
        "{}-{}-{}-{}",
        store::now_unix(),
        store::host(),
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    )
}

/// Turn `plan` into a job for the sweep folder `root/<name>/`: see the
/// module doc. With `opts.write` the folder is set up (partial folders left
/// by dead processes of this host removed, `plan.csv` and `sweep.json`
/// written, runs to redo moved aside) and the job written when there is
/// anything to run; without it nothing on disk changes.
pub fn prepare(plan: &Plan, root: &Path, opts: &PrepareOpts) -> Result<Job, ExecError> {
    let dir = root.join(&plan.name);
    let runs_dir = dir.join("runs");
    let beds_dir = dir.join("beds");
    if opts.write {
        for d in [&runs_dir, &beds_dir] {
            std::fs::create_dir_all(d).map_err(store::io_err(d))?;
            super::clean_stale(d, None);
        }
    }
    let mut job = Job {
        format: JOB_FORMAT,
        id: job_id(),
        name: plan.name.clone(),
        host: store::host().to_string(),
        pid: std::process::id(),
        created_unix: store::now_f64(),
        executor: opts.executor,
        threads: opts.threads,
        total: 0,
        stored: Vec::new(),
        aside: Vec::new(),
        beds: Vec::new(),
        cached_beds: Vec::new(),
        shots: Vec::new(),
        dir: dir.clone(),
        written: false,
    };
    let mut seen = HashSet::new();
    let mut pending = Vec::new();
    for r in &plan.runs {
        if !seen.insert(r.run_id.clone()) {
            continue;
        }
        job.total += 1;
        let d = runs_dir.join(&r.run_id);
        if opts.refused.contains(&r.run_id) {
            // As stored (a folder already there keeps its status); under a
            // dry run, which stores nothing, as the sweep will store it.
            job.stored.push(StoredRun {
                run_id: r.run_id.clone(),
                status: store::stored_meta(&d).map_or(Status::Refused, |m| m.status),
            });
            continue;
        }
        if d.exists() {
            match store::stored_meta(&d) {
                // A run refused earlier runs once the preflight lets it
                // (the caller names the ones it refuses now: above).
                Some(m)
                    if !(opts.force
                        || opts.retry_failed && m.status == Status::Failed
                        || m.status == Status::Refused) =>
                {
                    job.stored.push(StoredRun {
                        run_id: r.run_id.clone(),
                        status: m.status,
                    });
                    continue;
                }
                _ => job.aside.push(r.run_id.clone()),
            }
        }
        pending.push(r);
    }
    // Which shared beds are in the cache; the others are bed units.
    for r in &pending {
        let Some(k) = &r.bed_key else { continue };
        if job.cached_beds.contains(k) || job.beds.iter().any(|b| &b.key == k) {
            if let Some(b) = job.beds.iter_mut().find(|b| &b.key == k) {
                b.runs.push(r.run_id.clone());
            }
            continue;
        }
        if bed_cache::read_bed(&beds_dir, k).0.is_some() {
            job.cached_beds.push(k.clone());
        } else {
            job.beds.push(BedUnit {
                key: k.clone(),
                run_id: r.run_id.clone(),
                runs: vec![r.run_id.clone()],
            });
        }
    }
    for r in pending {
        let bed = match &r.bed_key {
            None => BedPlan::Own,
            Some(k) if job.cached_beds.contains(k) => BedPlan::Cached,
            Some(_) => BedPlan::Settle,
        };
        job.shots.push(ShotUnit {
            run_id: r.run_id.clone(),
            point: r.point,
            repetition: r.repetition,
            seed: r.seed,
            values: r.values.clone(),
            bed_key: r.bed_key.clone(),
            bed,
        });
    }
    if !opts.write {
        return Ok(job);
    }
    store::write_atomic(&dir.join("plan.csv"), plan.csv().as_bytes())?;
    write_sweep_json(&job, plan, None)?;
    if opts.move_aside {
        for id in &job.aside {
            move_aside(&runs_dir.join(id))?;
        }
    }
    if job.shots.is_empty() {
        return Ok(job);
    }
    let configs = job.job_dir().join("configs");
    std::fs::create_dir_all(&configs).map_err(store::io_err(&configs))?;
    for r in &plan.runs {
        if job.shot(&r.run_id).is_some() {
            let text = toml::to_string(&r.params).map_err(|e| StoreError::Other(e.to_string()))?;
            store::write_atomic(&job.config_path(&r.run_id), text.as_bytes())?;
        }
    }
    std::fs::create_dir_all(job.job_dir().join("logs")).map_err(store::io_err(&job.job_dir()))?;
    job.save()?;
    job.written = true;
    Ok(job)
}

/// `sweep.json`: what the sweep is, for the report; `wall` once it ended.
pub(super) fn write_sweep_json(job: &Job, plan: &Plan, wall: Option<f64>) -> Result<(), ExecError> {
    let rec = plan.record(job.threads, job.created_unix as u64, wall);
    store::write_atomic(&job.dir.join("sweep.json"), rec.to_json().as_bytes())?;
    Ok(())
}

/// Move a stored run aside (never deleted): `runs/.<id>.old-<unix>-<n>`.
fn move_aside(dir: &Path) -> Result<(), ExecError> {
    let name = dir.file_name().and_then(|n| n.to_str()).unwrap_or("run");
    let parent = store::parent_dir(dir);
    for n in 0.. {
        let to = parent.join(format!(".{name}.old-{}-{n}", store::now_unix()));
        if !to.exists() {
            return std::fs::rename(dir, &to).map_err(|e| ExecError::Store(store::io_err(dir)(e)));
        }
    }
    Ok(())
}
