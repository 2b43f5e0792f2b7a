//! `cannonball task`: one unit of a job, as a Slurm array task runs it.
//!
//! A unit writes into the shared store exactly as the local executor does
//! (hidden partial folder naming host and pid, renamed into place when
//! complete), so the store stays consistent when tasks fail, are preempted,
//! requeued or run twice: a unit whose result is stored already returns at
//! once, and of two writers of one run the first rename wins.

use crate::engine::Phase;
use crate::store;

use super::prepare::{Job, Unit};
use super::run::{BedOrigin, BedSource, run_to_dir, run_to_dir_with};
use super::summarise::log_line;
use super::{ExecError, bed_cache, local::run_line};

/// Threads of a task's engine: `--threads`, else `SLURM_CPUS_PER_TASK`,
/// else every core.
pub fn task_threads(arg: Option<usize>) -> usize {
    arg.or_else(|| {
        std::env::var("SLURM_CPUS_PER_TASK")
            .ok()
            .and_then(|v| v.parse().ok())
    })
    .filter(|&n| n > 0)
    .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

/// Progress lines for a log file: one per 0.1 s of simulated time.
fn progress(say: &mut dyn FnMut(&str)) -> impl FnMut(Phase, f64) + '_ {
    let mut last = -1.0f64;
    move |phase: Phase, t: f64| {
        if t - last >= 0.1 || t < last {
            say(&format!("  {} t = {t:.3} s", phase.name()));
            last = t;
        }
    }
}

/// Run unit `i` of `job`. `say` hears what happens (the task's log).
/// Returns an error only when nothing could be stored for the unit.
pub fn run_unit(job: &Job, i: usize, say: &mut dyn FnMut(&str)) -> Result<(), ExecError> {
    let me = format!("{}:{}", store::host(), std::process::id());
    match job.unit(i)? {
        Unit::Bed(b) => {
            say(&format!(
                "unit {i} of job {}: bed {} for {} run(s), settled from run {}",
                job.id,
                b.key,
                b.runs.len(),
                b.run_id
            ));
            let beds = job.beds_dir();
            if let (Some((_, dir)), _) = bed_cache::read_bed(&beds, &b.key) {
                say(&format!(
                    "bed {} is in the cache already: {}",
                    b.key,
                    dir.display()
                ));
                return Ok(());
            }
            for gone in super::clean_stale(&beds, Some(&b.key)) {
                say(&format!(
                    "removed {} (its writer on this host is gone)",
                    gone.display()
                ));
            }
            let p = job.params(&b.run_id)?;
            let t0 = std::time::Instant::now();
            let settled = bed_cache::settle(&p, &mut progress(say))?;
            match settled {
                Some(bed) => {
                    let dir = bed_cache::write_bed(&beds, &b.key, &p, &bed)?;
                    let line = format!(
                        "bed {} settled in {:.2} s by task {me}: {}",
                        b.key,
                        t0.elapsed().as_secs_f64(),
                        dir.display()
                    );
                    log_line(&job.dir, &line);
                    say(&line);
                }
                // The engine cannot make this bed (an impossible bed, an
                // empty scene): each run stores that failure itself, as in a
                // local sweep, so its shot task finds it stored.
                None => {
                    say(&format!("bed {} cannot be made; its runs store why", b.key));
                    for id in &b.runs {
                        let dest = job.runs_dir().join(id);
                        if dest.exists() {
                            continue;
                        }
                        let p = job.params(id)?;
                        let m = run_to_dir(&p, &dest, &mut |_, _| {})?;
                        let line = format!("{id} status={} ({})", m.status.name(), m.detail);
                        log_line(&job.dir, &line);
                        say(&line);
                    }
                }
            }
            Ok(())
        }
        Unit::Shot(r) => {
            say(&format!(
                "unit {i} of job {}: run {} point {} rep {}",
                job.id, r.run_id, r.point, r.repetition
            ));
            let dest = job.runs_dir().join(&r.run_id);
            if let Some(m) = crate::store::stored_meta(&dest) {
                say(&format!(
                    "run {} is stored already (status {}): nothing to do",
                    r.run_id,
                    m.status.name()
                ));
                return Ok(());
            }
            for gone in super::clean_stale(&job.runs_dir(), Some(&r.run_id)) {
                say(&format!(
                    "removed {} (its writer on this host is gone)",
                    gone.display()
                ));
            }
            let p = job.params(&r.run_id)?;
            let bed = match &r.bed_key {
                None => None,
                Some(k) => match bed_cache::read_bed(&job.beds_dir(), k) {
                    (Some((b, _)), _) => Some((b, k.as_str())),
                    (None, passed) => {
                        return Err(ExecError::Job(format!(
                            "run {}: its bed {k} is not in the bed cache ({}): the bed's task \
                             did not finish (see {}/logs/beds-*.out); submit the sweep again",
                            r.run_id,
                            if passed.is_empty() {
                                "no entry".to_string()
                            } else {
                                passed.join("; ")
                            },
                            job.job_dir().display()
                        )));
                    }
                },
            };
            let src = match &bed {
                None => BedSource::Compute,
                Some((b, k)) => BedSource::Shared {
                    bed: b,
                    key: k,
                    origin: BedOrigin::Loaded,
                },
            };
            let res = run_to_dir_with(&p, &dest, src, &mut progress(say));
            let line = format!("{} task={me}", run_line(r, &res, src.log_word()));
            log_line(&job.dir, &line);
            say(&line);
            res.map(|_| ())
        }
    }
}
