//! `cannonball task`: one unit of a prepared job (what a Slurm array task
//! runs), or the job's finish.

use std::path::PathBuf;

use super::summary_and_report;
use crate::console::{Console, Failure, Outcome, say, tell};
use crate::exec;

/// What `cannonball task` was asked.
#[derive(Debug, Clone, Default)]
pub struct TaskRequest {
    /// The sweep folder.
    pub dir: PathBuf,
    /// The job (a folder under `jobs/`; none: the newest).
    pub job: Option<String>,
    /// The unit (none: `$SLURM_ARRAY_TASK_ID`).
    pub index: Option<usize>,
    /// Summarise the job and build its report instead of a unit.
    pub finish: bool,
    /// Engine threads (none: `$SLURM_CPUS_PER_TASK`, else all cores).
    pub threads: Option<usize>,
}

pub fn task(req: &TaskRequest, con: &mut Console) -> Outcome {
    let t0 = std::time::Instant::now();
    let job = exec::Job::load(&req.dir, req.job.as_deref()).map_err(Failure::refused)?;
    if req.finish {
        let s = exec::finish(&job, &exec::Executed::default()).map_err(Failure::failed)?;
        let code = summary_and_report(&job.name, &s, &req.dir, con);
        say!(con, "finished job {}", job.id);
        return Ok(code);
    }
    let index = req
        .index
        .or_else(|| {
            std::env::var("SLURM_ARRAY_TASK_ID")
                .ok()
                .and_then(|v| v.parse().ok())
        })
        .ok_or_else(|| Failure::refused("give --index I (or run inside a Slurm array task)"))?;
    // SIGUSR1 (Slurm's --signal before the time limit) and SIGTERM
    // (preemption, scancel): a run with checkpoints writes one and stops.
    if let Err(e) = exec::checkpoint::stop_on_signals() {
        tell!(
            con,
            "warning: cannot handle SIGUSR1/SIGTERM ({e}): no checkpoint on a signal"
        );
    }
    let n = exec::task_threads(req.threads);
    let _ = rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build_global();
    say!(
        con,
        "cannonball task on {} (pid {}), {n} engine threads, started at {:.3}",
        crate::store::host(),
        std::process::id(),
        unix_now()
    );
    let res = exec::run_unit(&job, index, &mut |l| say!(con, "{l}"));
    // What a task costs beyond Slurm's launch: read the job and config,
    // load the bed, run, store.
    say!(
        con,
        "task unit {index} took {:.3} s, ended at {:.3}",
        t0.elapsed().as_secs_f64(),
        unix_now()
    );
    res.map(|()| 0).map_err(Failure::failed)
}

/// Seconds since the epoch, with a fraction (task logs).
fn unix_now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}
