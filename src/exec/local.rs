//! The local executor: the job's runs on a rayon pool in this process.
//!
//! Bed groups are spawned in plan order; each settles its bed (or loads it
//! from the cache, or, for a run that cannot share one, leaves it to the
//! run) and then spawns its runs on the shared bed. The engine's own
//! parallel regions run on the same pool, so idle cores help running runs.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

use crate::engine::Phase;
use crate::engine::run::PreparedBed;
use crate::store::{Meta, Status, StoreError};

use super::prepare::{BedPlan, Job, ShotUnit};
use super::progress::{Display, label};
use super::run::{BedOrigin, BedSource, run_to_dir_with};
use super::summarise::log_line;
use super::{ExecError, Executed, Executor, bed_cache};

/// Runs the job here: `threads` runs at once (0 = all cores).
#[derive(Debug, Clone, Default)]
pub struct Local {
    pub threads: usize,
    /// Stop starting runs after the first one that is not `done`.
    pub fail_fast: bool,
    /// Draw indicatif bars (else plain log lines).
    pub tty: bool,
}

impl Local {
    /// The pool size: `threads`, or every core.
    pub fn pool_size(&self) -> usize {
        if self.threads == 0 {
            std::thread::available_parallelism().map_or(1, |n| n.get())
        } else {
            self.threads
        }
    }
}

/// The sweep-log line of a run that was run.
pub(super) fn run_line(r: &ShotUnit, res: &Result<Meta, ExecError>, bed: &str) -> String {
    match res {
        Ok(m) => format!(
            "{} point={} rep={} seed={} status={} wall={:.2}s bed={bed}",
            r.run_id,
            r.point,
            r.repetition,
            r.seed,
            m.status.name(),
            m.wall_time_s,
        ),
        Err(e) => format!(
            "{} point={} rep={} error: {e}",
            r.run_id, r.point, r.repetition
        ),
    }
}

/// The tests' deterministic kill of a sweep:
/// `CANNONBALL_TEST_DIE_AFTER_RUNS=<k>` makes the local executor die as
/// under SIGKILL right after the k-th run of this invocation is stored and
/// logged (a kill timed by polling the runs folder races with the runs).
/// Unset in normal use.
fn test_die_after_runs() -> Option<usize> {
    std::env::var("CANNONBALL_TEST_DIE_AFTER_RUNS")
        .ok()?
        .parse()
        .ok()
        .filter(|&k| k > 0)
}

impl Executor for Local {
    fn execute(&self, job: &Job) -> Result<Executed, ExecError> {
        let threads = self.pool_size();
        let runs_dir = job.runs_dir();
        let beds_dir = job.beds_dir();
        let logln = |s: &str| log_line(&job.dir, s);
        logln(&format!(
            "sweep {} started (job {}): {} runs, {} threads, pid {}",
            job.name,
            job.id,
            job.total,
            threads,
            std::process::id()
        ));
        let display = Display::new(self.tty, job.total);
        if let Some(b) = &display.overall {
            b.set_position(job.stored.len() as u64);
        }
        display.done.store(job.stored.len(), Ordering::Relaxed);
        display.line(format!(
            "sweep {}: {} runs, {} already stored, {} to run on {} threads",
            job.name,
            job.total,
            job.stored.len(),
            job.shots.len(),
            threads
        ));
        let stop = AtomicBool::new(false);
        let die_after = test_die_after_runs();
        let ran = AtomicUsize::new(0);
        let errors: Mutex<Vec<(String, String)>> = Mutex::new(Vec::new());
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| ExecError::Store(StoreError::Other(e.to_string())))?;
        let run_one = |r: &ShotUnit, src: BedSource<'_>| {
            if stop.load(Ordering::Relaxed) {
                return;
            }
            let bar = display.active(&format!("{} starting", label(r)));
            if bar.is_none() {
                display.line(format!("start  {}", label(r)));
            }
            let lab = label(r);
            let mut progress = |phase: Phase, t: f64| {
                if let Some(b) = &bar {
                    b.set_message(format!("{lab} {} t = {t:.3} s", phase.name()));
                }
            };
            let res = job
                .params(&r.run_id)
                .and_then(|p| run_to_dir_with(&p, &runs_dir.join(&r.run_id), src, &mut progress));
            if let Some(b) = bar {
                b.finish_and_clear();
            }
            let n = display.finished();
            let line = run_line(r, &res, src.log_word());
            logln(&line);
            display.line(format!("[{n}/{}] {line}", display.total));
            if die_after.is_some_and(|k| ran.fetch_add(1, Ordering::SeqCst) + 1 >= k) {
                super::checkpoint::test_die();
            }
            let bad = !matches!(&res, Ok(m) if m.status == Status::Done);
            if bad && self.fail_fast {
                stop.store(true, Ordering::Relaxed);
            }
            if let Err(e) = res
                && let Ok(mut v) = errors.lock()
            {
                v.push((r.run_id.clone(), e.to_string()));
            }
        };
        let groups = job.groups();
        pool.scope(|s| {
            for (key, plan, group) in &groups {
                let run_one = &run_one;
                let (beds_dir, stop, display, logln) = (&beds_dir, &stop, &display, &logln);
                s.spawn(move |s| {
                    if stop.load(Ordering::Relaxed) {
                        return;
                    }
                    let Some(key) = key else {
                        for &r in group {
                            run_one(r, BedSource::Compute);
                        }
                        return;
                    };
                    let first = group[0];
                    let what = match plan {
                        BedPlan::Cached => "loading",
                        _ => "settling",
                    };
                    let bar =
                        display.active(&format!("bed {key} (rep {}) {what}", first.repetition));
                    let mut progress = |phase: Phase, t: f64| {
                        if let Some(b) = &bar {
                            b.set_message(format!(
                                "bed {key} (rep {}) {} t = {t:.3} s",
                                first.repetition,
                                phase.name()
                            ));
                        }
                    };
                    let mut note = |n: String| logln(&format!("bed {key}: passed over {n}"));
                    let bed = job.params(&first.run_id).and_then(|p| {
                        bed_cache::cached_bed(beds_dir, key, &p, &mut progress, &mut note)
                    });
                    if let Some(b) = bar {
                        b.finish_and_clear();
                    }
                    match bed {
                        Ok(Some((bed, hit))) => {
                            let origin = if hit {
                                BedOrigin::Loaded
                            } else {
                                BedOrigin::Settled
                            };
                            let bed: Arc<PreparedBed> = Arc::new(bed);
                            for &r in group {
                                let bed = Arc::clone(&bed);
                                s.spawn(move |_| {
                                    run_one(
                                        r,
                                        BedSource::Shared {
                                            bed: &bed,
                                            key,
                                            origin,
                                        },
                                    )
                                });
                            }
                        }
                        // The bed cannot be prepared: each run records why.
                        res => {
                            if let Err(e) = res {
                                logln(&format!("bed {key}: {e}"));
                            }
                            for &r in group {
                                s.spawn(move |_| run_one(r, BedSource::Compute));
                            }
                        }
                    }
                });
            }
        });
        if let Some(b) = &display.overall {
            b.finish_and_clear();
        }
        Ok(Executed {
            errors: errors.into_inner().unwrap_or_default(),
            submitted: Vec::new(),
        })
    }
}
