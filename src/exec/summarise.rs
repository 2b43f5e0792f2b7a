//! Summarise: what a job left in the store, read from the `meta.json` files
//! on disk, so it is the same whichever executor ran the job.

use std::collections::BTreeMap;
use std::io::Write as _;
use std::path::Path;

use crate::store::{self, Status};

use super::prepare::Job;
use super::{ExecError, Executed, bed_cache};

/// How a run of a job ended, as a summary counts it: its stored status,
/// or `error` (it could not be stored). Ordered by name, as the summary
/// prints them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RunEnd {
    Stored(Status),
    Error,
}

impl RunEnd {
    pub fn name(self) -> &'static str {
        match self {
            RunEnd::Stored(s) => s.name(),
            RunEnd::Error => "error",
        }
    }
}

impl std::fmt::Display for RunEnd {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl Ord for RunEnd {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.name().cmp(other.name())
    }
}

impl PartialOrd for RunEnd {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl serde::Serialize for RunEnd {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

/// What a sweep invocation did.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct SweepSummary {
    pub total: usize,
    /// Runs found stored and skipped.
    pub skipped: usize,
    /// Runs of the job that are stored now, or failed to store.
    pub ran: usize,
    /// Runs of the job with nothing stored (`--fail-fast`, or not run yet).
    pub not_started: usize,
    /// Status name → runs of the job and skipped ones (`error`: could not
    /// be stored).
    pub by_status: BTreeMap<RunEnd, usize>,
    /// (run id, status, detail) of every run that is not done.
    pub problems: Vec<(String, RunEnd, String)>,
    /// Beds the job settled (in the cache now), beds it found in the cache.
    pub beds_computed: usize,
    pub beds_cached: usize,
    /// Wall time of the whole sweep and the sum of the runs' own wall times.
    pub wall_time_s: f64,
    pub run_wall_time_s: f64,
}

impl SweepSummary {
    pub fn ok(&self) -> bool {
        self.problems.is_empty() && self.not_started == 0
    }
}

/// The summary of `job` from the store, with the errors its executor met.
pub fn summarise(job: &Job, done: &Executed) -> SweepSummary {
    let runs = job.runs_dir();
    let mut s = SweepSummary {
        total: job.total,
        skipped: job.stored.len(),
        ..SweepSummary::default()
    };
    let count = |s: &mut SweepSummary, id: &str, status: Status, detail: &str| {
        *s.by_status.entry(RunEnd::Stored(status)).or_default() += 1;
        if status != Status::Done {
            s.problems
                .push((id.to_string(), RunEnd::Stored(status), detail.to_string()));
        }
    };
    for r in &job.stored {
        // A meta.json gone since the job was prepared counts as it was then.
        match store::stored_meta(&runs.join(&r.run_id)) {
            Some(m) => count(&mut s, &r.run_id, m.status, &m.detail),
            None => count(&mut s, &r.run_id, r.status, "meta.json no longer readable"),
        }
    }
    for r in &job.shots {
        if let Some(m) = store::stored_meta(&runs.join(&r.run_id)) {
            count(&mut s, &r.run_id, m.status, &m.detail);
            s.ran += 1;
            s.run_wall_time_s += m.wall_time_s;
        } else if let Some((_, e)) = done.errors.iter().find(|(id, _)| id == &r.run_id) {
            s.ran += 1;
            *s.by_status.entry(RunEnd::Error).or_default() += 1;
            s.problems
                .push((r.run_id.clone(), RunEnd::Error, e.clone()));
        } else {
            s.not_started += 1;
        }
    }
    s.beds_computed = job
        .beds
        .iter()
        .filter(|b| bed_cache::read_bed(&job.beds_dir(), &b.key).0.is_some())
        .count();
    s.beds_cached = job.cached_beds.len();
    s
}

/// Append one line to the sweep's `sweep.log` (one write, so lines of
/// concurrent writers do not interleave on a local filesystem).
pub fn log_line(dir: &Path, line: &str) {
    let path = dir.join("sweep.log");
    if let Ok(mut f) = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
    {
        let _ = f.write_all(format!("{} {line}\n", store::now_unix()).as_bytes());
    }
}

/// The end of a job, whichever executor ran it: the summary from disk, the
/// sweep's wall time into `sweep.json`, a closing line in `sweep.log`.
pub fn finish(job: &Job, done: &Executed) -> Result<SweepSummary, ExecError> {
    let mut s = summarise(job, done);
    s.wall_time_s = (store::now_f64() - job.created_unix).max(0.0);
    if let Ok(mut rec) = store::schema::read_sweep(&job.dir) {
        rec.wall_time_s = Some(s.wall_time_s);
        store::write_atomic(&job.dir.join("sweep.json"), rec.to_json().as_bytes())?;
    }
    log_line(
        &job.dir,
        &format!(
            "sweep {} finished (job {}): ran {}, skipped {}, not started {}, problems {}, beds computed {} cached {}, {:.2} s",
            job.name,
            job.id,
            s.ran,
            s.skipped,
            s.not_started,
            s.problems.len(),
            s.beds_computed,
            s.beds_cached,
            s.wall_time_s
        ),
    );
    Ok(s)
}
