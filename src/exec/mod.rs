//! The executor: runs and sweeps, stored on disk.
//!
//! A sweep goes through three stages with the store in between:
//!
//! 1. [`prepare`]: the plan and what is already stored become a [`Job`]:
//!    the runs to run, the runs stored already (and why they are skipped),
//!    the settled beds to make and the ones found in the bed cache. The job
//!    and each pending run's fully resolved `config.toml` are written into
//!    the sweep folder (`jobs/<job-id>/`), so whoever executes it reads them
//!    and never expands the plan again (`--set` and `CANNONBALL_*` layering
//!    may differ on another host).
//! 2. an [`Executor`] carries the job out: [`Local`] in this process on a
//!    rayon pool, [`Slurm`] as job arrays whose tasks call [`task`]. Both
//!    write the store the same way (hidden partial folder, renamed into
//!    place when complete).
//! 3. [`summarise`] reads the `meta.json` files on disk, so it gives the
//!    same answer whichever executor ran.

mod bed_cache;
pub mod checkpoint;
mod identical;
mod local;
mod prepare;
mod progress;
mod rerun;
mod run;
pub mod slurm;
mod status;
mod submit;
mod summarise;
mod task;

pub use bed_cache::{cached_bed, read_bed, write_bed};
pub use identical::state_differences;
pub use local::Local;
pub use prepare::{
    BedPlan, BedUnit, ExecutorKind, Job, PrepareOpts, ShotUnit, StoredRun, Unit, prepare,
};
pub use rerun::{Rerun, frame_differences, rerun};
pub use run::{
    BedOrigin, BedSource, bed_from_file, default_run_dir, preflight_of, run_to_dir,
    run_to_dir_with, store_refused,
};
pub use slurm::Slurm;
pub use status::{SweepStatus, active_slurm_tasks, status};
pub use submit::{Allow, Checked, JobTable, SlurmRequest, Submission, SweepRequest, submit};
pub use summarise::{RunEnd, SweepSummary, finish, summarise};
pub use task::{run_unit, task_threads};

use std::path::Path;

use crate::plan::Plan;
use crate::store::{StoreError, xyz};

/// Remove the partial folders in `dir` (of `only` when given) whose writer
/// ran on this host and is gone, as [`store::clean_partials`] does, but
/// keep those holding a checkpoint while their run is not stored: the
/// next attempt of the run continues from them (and removes them then).
/// Returns the folders removed.
pub fn clean_stale(dir: &Path, only: Option<&str>) -> Vec<std::path::PathBuf> {
    let mut removed = Vec::new();
    for p in crate::store::partials(dir) {
        if only.is_some_and(|o| o != p.name) || !p.is_stale() {
            continue;
        }
        if p.path.join(checkpoint::FILE).exists() && !dir.join(&p.name).exists() {
            continue;
        }
        if std::fs::remove_dir_all(&p.path).is_ok() {
            removed.push(p.path);
        }
    }
    removed
}

/// Errors of the executor.
#[derive(Debug, thiserror::Error)]
pub enum ExecError {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error(transparent)]
    Bed(#[from] xyz::XyzError),
    /// A job folder that cannot be used (missing, malformed, unit out of range).
    #[error("{0}")]
    Job(String),
}

/// What an executor did with a job.
#[derive(Debug, Clone, Default)]
pub struct Executed {
    /// (run id, error) of runs that could not be stored at all.
    pub errors: Vec<(String, String)>,
    /// The scripts written (and their job ids when submitted): Slurm only.
    pub submitted: Vec<slurm::Submitted>,
}

/// Carries a prepared [`Job`] out. Every executor leaves the same store
/// behind; what it returns only says what could not be stored.
pub trait Executor {
    fn execute(&self, job: &Job) -> Result<Executed, ExecError>;
}

/// Options of a local sweep.
#[derive(Debug, Clone, Default)]
pub struct SweepOpts {
    /// Runs in parallel (rayon pool size); 0 = all cores.
    pub threads: usize,
    /// Rerun every run (old folders are moved aside, never deleted).
    pub force: bool,
    /// Rerun the runs stored as failed.
    pub retry_failed: bool,
    /// Stop starting runs after the first run that is not `done`.
    pub fail_fast: bool,
    /// Draw indicatif bars (else plain log lines).
    pub tty: bool,
    /// Runs stored as `refused` by `--skip-unstable`: see
    /// [`PrepareOpts::refused`].
    pub refused: std::collections::HashSet<String>,
}

impl SweepOpts {
    pub fn prepare(&self) -> PrepareOpts {
        PrepareOpts {
            force: self.force,
            retry_failed: self.retry_failed,
            write: true,
            move_aside: true,
            executor: ExecutorKind::Local,
            threads: self.local().pool_size(),
            refused: self.refused.clone(),
        }
    }
    pub fn local(&self) -> Local {
        Local {
            threads: self.threads,
            fail_fast: self.fail_fast,
            tty: self.tty,
        }
    }
}

/// Run a plan into `root/<name>/` on this machine: prepare, execute locally,
/// summarise. Runs already stored are skipped (see [`SweepOpts`]).
pub fn sweep(plan: &Plan, root: &Path, opts: &SweepOpts) -> Result<SweepSummary, ExecError> {
    let job = prepare(plan, root, &opts.prepare())?;
    let done = opts.local().execute(&job)?;
    finish(&job, &done)
}
