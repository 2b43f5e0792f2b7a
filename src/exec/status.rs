//! `cannonball status`: where a sweep stands, from the store and, when the
//! newest job went to Slurm, from the queue.

use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::store::{self, Status};

use super::prepare::Job;
use super::slurm::{QueueEntry, SlurmRecord, Submitted, queue};
use super::{ExecError, bed_cache};

/// A run with a partial folder: being written, or left by a writer of this
/// host that is gone (`stale`, removed by the next sweep or task here).
#[derive(Debug, Clone, Serialize)]
pub struct Writing {
    pub run_id: String,
    pub host: Option<String>,
    pub pid: u32,
    pub stale: bool,
    /// Where its checkpoint stands (`shot t = 0.85 s`), when it holds one:
    /// the next attempt of the run continues from it.
    pub checkpoint: Option<String>,
}

/// The newest job of the sweep.
#[derive(Debug, Clone, Serialize)]
pub struct JobStatus {
    pub id: String,
    pub executor: super::ExecutorKind,
    pub created_unix: f64,
    pub beds: usize,
    pub runs: usize,
    /// The Slurm scripts and their job ids (Slurm jobs only).
    pub submitted: Vec<Submitted>,
    /// What `squeue` says of them now (ended jobs are not listed).
    pub queue: Vec<QueueEntry>,
    pub queue_error: Option<String>,
}

/// Where a sweep stands.
#[derive(Debug, Clone, Serialize)]
pub struct SweepStatus {
    pub dir: PathBuf,
    pub name: String,
    /// Distinct runs of the plan (`plan.csv`).
    pub total: usize,
    /// Stored status name → runs (`done`, `time_limit`, …), then `running`
    /// and `pending`.
    pub counts: BTreeMap<String, usize>,
    pub done: Vec<String>,
    /// Stored runs that are not done: (run id, status, detail).
    pub not_done: Vec<(String, String, String)>,
    /// The partial folders of runs not stored.
    pub running: Vec<Writing>,
    /// Runs with nothing stored and no partial folder whose writer may be
    /// alive.
    pub pending: Vec<String>,
    /// Settled beds of the plan in the bed cache, and the plan's beds.
    pub beds_cached: usize,
    pub beds: usize,
    pub job: Option<JobStatus>,
}

/// Bed and shot array tasks of the sweep's Slurm jobs that are still in
/// the queue: submitting the sweep again (or running it locally) now would
/// run their runs a second time. Empty when Slurm cannot be asked.
pub fn active_slurm_tasks(dir: &Path) -> Vec<QueueEntry> {
    let ids: Vec<String> = Job::list(dir)
        .iter()
        .filter_map(|j| SlurmRecord::read(&j.job_dir()))
        .flat_map(|r| r.scripts)
        .filter(|s| s.what != super::slurm::Part::Report)
        .filter_map(|s| s.job_id)
        .collect();
    queue(&ids).unwrap_or_default()
}

/// The status of the sweep folder `dir`.
pub fn status(dir: &Path) -> Result<SweepStatus, ExecError> {
    let plan = store::schema::read_plan(dir)
        .map_err(|e| ExecError::Job(format!("{e} (is {} a sweep folder?)", dir.display())))?;
    let name = store::schema::read_sweep(dir)
        .map(|r| r.name)
        .unwrap_or_else(|_| {
            dir.file_name()
                .map_or("sweep".into(), |n| n.to_string_lossy().to_string())
        });
    let runs = dir.join("runs");
    let partials = store::partials(&runs);
    let mut st = SweepStatus {
        dir: dir.to_path_buf(),
        name,
        total: 0,
        counts: BTreeMap::new(),
        done: Vec::new(),
        not_done: Vec::new(),
        running: Vec::new(),
        pending: Vec::new(),
        beds_cached: 0,
        beds: 0,
        job: None,
    };
    let mut seen = HashSet::new();
    let mut keys = Vec::new();
    for r in &plan.rows {
        if let Some(k) = &r.bed_key
            && !keys.contains(k)
        {
            keys.push(k.clone());
        }
        if !seen.insert(r.run_id.clone()) {
            continue;
        }
        st.total += 1;
        if let Some(m) = crate::store::stored_meta(&runs.join(&r.run_id)) {
            *st.counts.entry(m.status.name().into()).or_default() += 1;
            if m.status == Status::Done {
                st.done.push(r.run_id.clone());
            } else {
                st.not_done
                    .push((r.run_id.clone(), m.status.name().into(), m.detail));
            }
            continue;
        }
        let writing: Vec<&store::Partial> =
            partials.iter().filter(|p| p.name == r.run_id).collect();
        // Only partial folders whose writer may be alive make a run running.
        if writing.iter().all(|p| p.is_stale()) {
            st.pending.push(r.run_id.clone());
            *st.counts.entry("pending".into()).or_default() += 1;
        } else {
            *st.counts.entry("running".into()).or_default() += 1;
        }
        {
            for p in writing {
                st.running.push(Writing {
                    run_id: r.run_id.clone(),
                    host: p.host.clone(),
                    pid: p.pid,
                    stale: p.is_stale(),
                    checkpoint: std::fs::read(p.path.join(super::checkpoint::FILE))
                        .ok()
                        .and_then(|b| super::checkpoint::decode(&b).ok())
                        .map(|c| {
                            format!(
                                "{} t = {:.3} s",
                                c.snapshot.phase.name(),
                                c.snapshot.world.time
                            )
                        }),
                });
            }
        }
    }
    st.beds = keys.len();
    st.beds_cached = keys
        .iter()
        .filter(|k| bed_cache::read_bed(&dir.join("beds"), k).0.is_some())
        .count();
    if let Some(job) = Job::list(dir).pop() {
        let rec = SlurmRecord::read(&job.job_dir());
        let submitted = rec.as_ref().map(|r| r.scripts.clone()).unwrap_or_default();
        let (queue, queue_error) = match &rec {
            Some(r) => match queue(&r.job_ids()) {
                Ok(q) => (q, None),
                Err(e) => (Vec::new(), Some(e)),
            },
            None => (Vec::new(), None),
        };
        st.job = Some(JobStatus {
            id: job.id.clone(),
            executor: job.executor,
            created_unix: job.created_unix,
            beds: job.beds.len(),
            runs: job.shots.len(),
            submitted,
            queue,
            queue_error,
        });
    }
    Ok(st)
}

impl SweepStatus {
    /// The status as text for a person.
    pub fn text(&self) -> String {
        let mut s = String::new();
        let counts: Vec<String> = self
            .counts
            .iter()
            .map(|(k, v)| format!("{k} {v}"))
            .collect();
        s += &format!(
            "sweep {} ({}): {} runs: {}; beds {} of {} in the cache\n",
            self.name,
            self.dir.display(),
            self.total,
            if counts.is_empty() {
                "none".into()
            } else {
                counts.join(", ")
            },
            self.beds_cached,
            self.beds
        );
        for (id, st, detail) in &self.not_done {
            s += &format!("  {st:<10} {id} ({detail})\n");
        }
        for w in &self.running {
            let who = format!(
                "host {}, pid {}",
                w.host.as_deref().unwrap_or("? (older version)"),
                w.pid
            );
            let ckpt = w
                .checkpoint
                .as_ref()
                .map_or(String::new(), |c| format!(", checkpoint at {c}"));
            if w.stale && w.checkpoint.is_some() {
                s += &format!(
                    "  stale      {} (partial folder of {who}, which is gone{ckpt}: the next attempt continues from it)\n",
                    w.run_id
                );
            } else if w.stale {
                s += &format!(
                    "  stale      {} (partial folder of {who}, which is gone; the next sweep or task here removes it)\n",
                    w.run_id
                );
            } else {
                s += &format!("  running    {} ({who}{ckpt})\n", w.run_id);
            }
        }
        if !self.pending.is_empty() {
            s += &format!("  pending    {}\n", self.pending.join(" "));
        }
        if let Some(j) = &self.job {
            s += &format!(
                "newest job {} ({}): {} beds, {} runs\n",
                j.id, j.executor, j.beds, j.runs
            );
            for sub in &j.submitted {
                s += &format!(
                    "  slurm {:<7} job {} ({})\n",
                    sub.what,
                    sub.job_id.as_deref().unwrap_or("not submitted"),
                    sub.script.display()
                );
            }
            if let Some(e) = &j.queue_error {
                s += &format!("  slurm state unknown: {e}\n");
            } else if !j.submitted.is_empty() {
                if j.queue.is_empty() {
                    s += "  slurm: none of these jobs is in the queue (all ended)\n";
                }
                for q in &j.queue {
                    s += &format!("  slurm {:<12} {:<10} {}\n", q.id, q.state, q.reason);
                }
            }
        }
        s
    }
}
