//! A sweep's request applied to its plan: the preflight of every run and
//! what it refuses (`--allow-unstable`, `--allow-long`), the runs
//! `--skip-unstable` stores as `refused`, the dry run's table, and the
//! executor the rest runs on (here, or Slurm job arrays).

use std::collections::{BTreeMap, HashSet};
use std::fmt;
use std::path::{Path, PathBuf};

use super::{
    BedPlan, Executed, Executor, ExecutorKind, Job, PrepareOpts, Slurm, SweepOpts, SweepSummary,
    active_slurm_tasks, finish, preflight_of, prepare, store_refused,
};
use crate::console::{Console, Failure, say, tell};
use crate::engine::preflight::{Preflight, Verdict};
use crate::plan::{self, Plan};

/// What a run may do that `cannonball check` would refuse.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Allow {
    /// Run a scene the preflight finds unstable (`--allow-unstable`).
    pub unstable: bool,
    /// Run a scene of more than 1e10 steps (`--allow-long`).
    pub long: bool,
}

impl Allow {
    /// Why `pf` is refused under these permissions (empty: it may run),
    /// each reason a line, the flag that would run it anyway last.
    pub fn refusals(&self, pf: &Preflight) -> Vec<String> {
        let mut out = Vec::new();
        if !self.unstable {
            out.extend(
                pf.findings
                    .iter()
                    .filter(|f| f.verdict == Verdict::Unstable)
                    .map(|f| f.text.clone()),
            );
            if !out.is_empty() {
                out.push("--allow-unstable runs it anyway".into());
            }
        }
        if let (Some(t), false) = (&pf.too_long, self.long) {
            out.push(t.clone());
            out.push("--allow-long runs it anyway".into());
        }
        out
    }
}

/// The Slurm options of a request (see [`Slurm`]).
#[derive(Debug, Clone, Default)]
pub struct SlurmRequest {
    pub partition: Option<String>,
    pub max_parallel: Option<usize>,
    pub time: Option<String>,
    pub cpus_per_task: Option<usize>,
    pub sbatch_args: Vec<String>,
}

impl SlurmRequest {
    fn any(&self) -> bool {
        self.partition.is_some()
            || self.max_parallel.is_some()
            || self.time.is_some()
            || self.cpus_per_task.is_some()
            || !self.sbatch_args.is_empty()
    }
}

/// What `cannonball sweep` was asked to do with a plan.
#[derive(Debug, Clone, Default)]
pub struct SweepRequest {
    pub executor: ExecutorKind,
    pub slurm: SlurmRequest,
    /// Print the job (and with Slurm write its scripts); run nothing.
    pub dry_run: bool,
    pub allow: Allow,
    /// Store the runs the preflight refuses as `refused` and run the others.
    pub skip_unstable: bool,
    pub opts: SweepOpts,
    /// Root of the reports: the sweep goes to `root/<name>/`.
    pub root: PathBuf,
}

impl SweepRequest {
    /// The options that do not go together (the message names them).
    pub fn validate(&self) -> Result<(), Failure> {
        if self.executor == ExecutorKind::Local && self.slurm.any() {
            return Err(Failure::refused(
                "--partition, --max-parallel, --time, --cpus-per-task and --sbatch-arg are for --executor slurm",
            ));
        }
        if self.executor == ExecutorKind::Slurm && (self.opts.threads != 0 || self.opts.fail_fast) {
            return Err(Failure::refused(
                "-j and --fail-fast are for the local executor (with Slurm: --max-parallel, --cpus-per-task)",
            ));
        }
        if self.slurm.max_parallel == Some(0) || self.slurm.cpus_per_task == Some(0) {
            return Err(Failure::refused(
                "--max-parallel and --cpus-per-task must be at least 1",
            ));
        }
        Ok(())
    }
}

/// The preflight of every run of a plan, and the runs it refuses.
#[derive(Debug, Clone)]
pub struct Checked {
    /// One per run of the plan, in its order.
    pub checks: Vec<Preflight>,
    /// (index in the plan, reasons) of the runs refused.
    pub refused: Vec<(usize, Vec<String>)>,
}

impl Checked {
    pub fn of(plan: &Plan, allow: Allow) -> Self {
        let checks: Vec<Preflight> = plan.runs.iter().map(|r| preflight_of(&r.params)).collect();
        let refused = checks
            .iter()
            .enumerate()
            .map(|(i, pf)| (i, allow.refusals(pf)))
            .filter(|(_, why)| !why.is_empty())
            .collect();
        Checked { checks, refused }
    }

    /// The run ids refused (a run repeated in the plan once).
    pub fn ids(&self, plan: &Plan) -> HashSet<String> {
        self.refused
            .iter()
            .map(|(i, _)| plan.runs[*i].run_id.clone())
            .collect()
    }
}

/// What [`submit`] did.
#[derive(Debug)]
pub enum Submission {
    /// A dry run printed the job (with Slurm: wrote its scripts); nothing ran.
    DryRun,
    /// The runs ran here, or nothing was left to submit to Slurm: the
    /// summary of the store.
    Ran(SweepSummary),
    /// The job was submitted to Slurm.
    Submitted,
}

/// Apply `req` to `plan` (read from `path`): refuse the sweep if the
/// preflight refuses a run (or store those as `refused` with
/// `--skip-unstable`), print the job on a dry run, then run it here or
/// submit it to Slurm. What is stored is never overwritten: a rerun moves
/// the old folder aside.
pub fn submit(
    path: &Path,
    plan: &Plan,
    mut req: SweepRequest,
    con: &mut Console,
) -> Result<Submission, Failure> {
    req.validate()?;
    let checked = Checked::of(plan, req.allow);
    let refused = &checked.refused;
    let ids = checked.ids(plan);
    let distinct: HashSet<&str> = plan.runs.iter().map(|r| r.run_id.as_str()).collect();
    // The job lists the refused runs as stored and never runs them (a dry
    // run lists them as the sweep will store them).
    if req.skip_unstable {
        req.opts.refused = ids.clone();
    }
    let root = req.root.clone();
    if req.dry_run {
        let prep = PrepareOpts {
            write: false,
            ..req.opts.prepare()
        };
        let job = prepare(plan, &root, &prep).map_err(Failure::failed)?;
        con.put(format_args!(
            "{}",
            JobTable {
                plan,
                job: &job,
                root: &root,
                checked: &checked,
            }
        ));
        if !refused.is_empty() && req.skip_unstable {
            say!(
                con,
                "{} run(s) to store as refused (--skip-unstable); {} to run",
                ids.len(),
                distinct.len() - ids.len()
            );
        } else if !refused.is_empty() {
            say!(
                con,
                "the sweep will be refused: {} of {} runs refused before running \
                 (--skip-unstable stores them as refused and runs the others)",
                refused.len(),
                plan.runs.len()
            );
        }
        if req.executor == ExecutorKind::Local {
            return Ok(Submission::DryRun);
        }
    }
    if !refused.is_empty() {
        if !req.skip_unstable {
            let mut m = format!(
                "{}: {} of {} runs refused before running (see `cannonball check`):",
                path.display(),
                refused.len(),
                plan.runs.len()
            );
            for (i, why) in refused {
                m += &format!("\n  {}:", plan.runs[*i].run_id);
                for w in why {
                    m += &format!("\n    - {w}");
                }
            }
            m += "\n--skip-unstable stores them as refused and runs the others";
            return Err(Failure::refused(m));
        }
        // A dry run stores nothing (and said what it would store).
        if !req.dry_run {
            let runs_dir = root.join(&plan.name).join("runs");
            for (i, why) in refused {
                let r = &plan.runs[*i];
                let dest = runs_dir.join(&r.run_id);
                store_refused(&r.params, &dest, &checked.checks[*i], why)
                    .map_err(Failure::failed)?;
            }
            // They stay in the plan (plan.csv, status, the report count
            // them).
            say!(
                con,
                "{} run(s) stored as refused (--skip-unstable); {} to run",
                ids.len(),
                distinct.len() - ids.len()
            );
        }
    }
    if req.executor == ExecutorKind::Slurm {
        return submit_slurm(plan, req.dry_run, req.slurm, &req.opts, &root, con);
    }
    let active = active_slurm_tasks(&root.join(&plan.name));
    if !active.is_empty() {
        tell!(
            con,
            "warning: {} Slurm task(s) of this sweep are still queued or running; runs they are \
             writing may be run here too (the first stored copy is kept)",
            active.len()
        );
    }
    super::sweep(plan, &root, &req.opts)
        .map(Submission::Ran)
        .map_err(Failure::failed)
}

/// `--executor slurm`: prepare, write the scripts, submit them.
fn submit_slurm(
    plan: &Plan,
    dry_run: bool,
    sl: SlurmRequest,
    opts: &SweepOpts,
    root: &Path,
    con: &mut Console,
) -> Result<Submission, Failure> {
    // The tasks run this very binary (it must be on the shared filesystem).
    let binary = std::env::current_exe()
        .and_then(|p| p.canonicalize())
        .map_err(|e| Failure::failed(format!("cannot tell where this binary is ({e})")))?;
    // The scripts name the sweep folder by its absolute path.
    let root = std::fs::create_dir_all(root)
        .and_then(|_| root.canonicalize())
        .map_err(|e| Failure::failed(format!("{}: {e}", root.display())))?;
    let dir = root.join(&plan.name);
    let active = active_slurm_tasks(&dir);
    if !dry_run && !active.is_empty() {
        let ids: Vec<&str> = active.iter().map(|q| q.id.as_str()).collect();
        return Err(Failure::failed(format!(
            "{} task(s) of an earlier submission of this sweep are still queued or running ({}); \
             submitting again would run their runs twice. Wait for them (cannonball status {}) or scancel them.",
            ids.len(),
            ids.join(" "),
            dir.display()
        )));
    }
    let prep = PrepareOpts {
        move_aside: !dry_run,
        executor: ExecutorKind::Slurm,
        threads: sl.cpus_per_task.unwrap_or(1),
        ..opts.prepare()
    };
    let job = prepare(plan, &root, &prep).map_err(Failure::failed)?;
    if job.shots.is_empty() {
        say!(
            con,
            "sweep {}: nothing to submit: all {} runs are stored",
            plan.name,
            job.total
        );
        if dry_run {
            return Ok(Submission::DryRun);
        }
        return finish(&job, &Executed::default())
            .map(Submission::Ran)
            .map_err(Failure::failed);
    }
    let slurm = Slurm {
        partition: sl.partition,
        max_parallel: sl.max_parallel,
        time: sl.time,
        cpus_per_task: sl.cpus_per_task,
        sbatch_args: sl.sbatch_args,
        submit: !dry_run,
        binary,
    };
    let done = Executor::execute(&slurm, &job).map_err(Failure::failed)?;
    if dry_run {
        say!(
            con,
            "wrote the job and its scripts to {}; submit them with:",
            job.job_dir().display()
        );
        for c in slurm.commands(&done.submitted) {
            say!(con, "  {c}");
        }
        return Ok(Submission::DryRun);
    }
    say!(
        con,
        "sweep {}: submitted {} beds and {} runs to Slurm (job {}, {} already stored):",
        plan.name,
        job.beds.len(),
        job.shots.len(),
        job.id,
        job.stored.len()
    );
    for s in &done.submitted {
        say!(
            con,
            "  {:<7} slurm job {} ({} tasks) {}",
            s.what,
            s.job_id.as_deref().unwrap_or("?"),
            s.count.max(1),
            s.script.display()
        );
    }
    say!(con, "watch it with: cannonball status {}", dir.display());
    Ok(Submission::Submitted)
}

/// The job of a sweep as a table (the dry run's): every run of the plan,
/// what will happen to it (run, rerun, or stored and skipped with its
/// status), where its settled bed comes from and its preflight; then the
/// totals.
pub struct JobTable<'a> {
    pub plan: &'a Plan,
    pub job: &'a Job,
    pub root: &'a Path,
    pub checked: &'a Checked,
}

impl fmt::Display for JobTable<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (plan, job) = (self.plan, self.job);
        let refused = &self.checked.refused;
        let cols = plan.columns();
        write!(
            f,
            "{:<12}  {:>5}  {:>3}  {:>20}  {:<18}  {:<19}",
            "run_id", "point", "rep", "seed", "action", "bed"
        )?;
        for c in &cols {
            write!(f, "  {c:>12}")?;
        }
        writeln!(f, "  {:>15}  {:>10}", "check", "dt_max s")?;
        for (k, r) in plan.runs.iter().enumerate() {
            let action = match job.stored.iter().find(|s| s.run_id == r.run_id) {
                Some(s) => format!("skip: {}", s.status.name()),
                None if job.aside.contains(&r.run_id) => "rerun (moved aside)".into(),
                None => "run".into(),
            };
            let bed = match (job.shot(&r.run_id), &r.bed_key) {
                (Some(s), Some(k)) => match s.bed {
                    BedPlan::Settle => format!("{k} settle"),
                    BedPlan::Cached => format!("{k} cached"),
                    BedPlan::Own => "own".into(),
                },
                (None, Some(k)) => k.clone(),
                (_, None) => "own".into(),
            };
            write!(
                f,
                "{:<12}  {:>5}  {:>3}  {:>20}  {:<18}  {:<19}",
                r.run_id, r.point, r.repetition, r.seed, action, bed
            )?;
            for (_, v) in &r.values {
                write!(f, "  {:>12}", plan::value_text(v))?;
            }
            let pf = &self.checked.checks[k];
            let verdict = if refused.iter().any(|(i, _)| *i == k) {
                format!("{} (refused)", pf.verdict.name())
            } else {
                pf.verdict.name().to_string()
            };
            let limit = pf.stable_dt.map_or("-".into(), |d| format!("{d:.2e}"));
            writeln!(f, "  {verdict:>15}  {limit:>10}")?;
        }
        for (i, why) in refused {
            writeln!(
                f,
                "refused by the preflight: {} ({})",
                plan.runs[*i].run_id,
                why.first().map_or("", String::as_str)
            )?;
        }
        writeln!(
            f,
            "total: {} runs ({} points x {} repetitions), {} settled beds; output {}",
            plan.runs.len(),
            plan.points,
            plan.repetitions,
            plan.beds(),
            self.root.join(&plan.name).display()
        )?;
        let mut stored: BTreeMap<&str, usize> = Default::default();
        for s in &job.stored {
            *stored.entry(s.status.name()).or_default() += 1;
        }
        let stored: Vec<String> = stored.iter().map(|(k, v)| format!("{k} {v}")).collect();
        writeln!(
            f,
            "total to run: {} of {} distinct runs ({} stored{}{}); beds: {} to settle, {} in the bed cache",
            job.shots.len(),
            job.total,
            job.stored.len(),
            if stored.is_empty() {
                String::new()
            } else {
                format!(": {}", stored.join(", "))
            },
            if job.aside.is_empty() {
                String::new()
            } else {
                format!(", {} to move aside and rerun", job.aside.len())
            },
            job.beds.len(),
            job.cached_beds.len()
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::{Params, load_str};

    /// A sweep over a bead stiffness the default scheme takes (2e6) and one
    /// past its limit (2e9, dense ω0·dt 3.07 at dt = 1e-5 s), two angles.
    fn plan() -> Plan {
        let text = r#"name = "sub"
seed = 3
repetitions = 1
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
[sweep]
"bead.kn" = [2e6, 2e9]
"ball.angle" = [80.0, 90.0]
"#;
        crate::plan::expand(&load_str(text, Path::new("s.toml"), &[]).unwrap()).unwrap()
    }

    /// A sweep root not yet made, in a scratch folder removed when the test
    /// ends.
    fn root(tag: &str) -> (tempfile::TempDir, PathBuf) {
        let t = tempfile::Builder::new()
            .prefix(&format!("cannonball-submit-{tag}-"))
            .tempdir()
            .unwrap();
        let d = t.path().join("root");
        (t, d)
    }

    fn submit_to(req: SweepRequest) -> (Result<Submission, Failure>, String, String) {
        let (mut out, mut err) = (Vec::new(), Vec::new());
        let r = submit(
            Path::new("s.toml"),
            &plan(),
            req,
            &mut Console {
                out: &mut out,
                err: &mut err,
            },
        );
        let s = |b: Vec<u8>| String::from_utf8(b).unwrap();
        (r, s(out), s(err))
    }

    #[test]
    fn options_that_do_not_go_together_are_refused_by_name() {
        let bad = |f: fn(&mut SweepRequest)| {
            let mut r = SweepRequest::default();
            f(&mut r);
            r.validate().unwrap_err()
        };
        assert_eq!(SweepRequest::default().validate(), Ok(()));
        let e = bad(|r| r.slurm.partition = Some("p".into()));
        assert_eq!(e.code, 2);
        assert!(e.message.starts_with("--partition, --max-parallel"), "{e}");
        let e = bad(|r| r.slurm.sbatch_args = vec!["--qos=x".into()]);
        assert!(e.message.contains("are for --executor slurm"), "{e}");
        let e = bad(|r| {
            r.executor = ExecutorKind::Slurm;
            r.opts.fail_fast = true;
        });
        assert!(e.message.starts_with("-j and --fail-fast"), "{e}");
        let e = bad(|r| {
            r.executor = ExecutorKind::Slurm;
            r.slurm.cpus_per_task = Some(0);
        });
        assert_eq!(e.code, 2);
        assert!(e.message.contains("at least 1"), "{e}");
        let mut ok = SweepRequest {
            executor: ExecutorKind::Slurm,
            ..Default::default()
        };
        ok.slurm.max_parallel = Some(4);
        assert_eq!(ok.validate(), Ok(()));
    }

    #[test]
    fn an_unstable_scene_is_refused_unless_allowed_and_says_which_flag_runs_it() {
        let mut p = Params::default();
        (p.bead.kn, p.bead.kt) = (2e9, 4e9);
        let pf = preflight_of(&p);
        assert_eq!(pf.verdict, Verdict::Unstable);
        let why = Allow::default().refusals(&pf);
        assert!(why.len() >= 2, "{why:?}");
        assert_eq!(why.last().unwrap(), "--allow-unstable runs it anyway");
        let allowed = Allow {
            unstable: true,
            long: false,
        };
        assert!(allowed.refusals(&pf).is_empty());
        // A stable scene has nothing to refuse.
        assert!(
            Allow::default()
                .refusals(&preflight_of(&Params::default()))
                .is_empty()
        );
    }

    #[test]
    fn a_refused_sweep_names_every_refused_run_and_writes_nothing() {
        let (_scratch, root) = root("deny");
        let p = plan();
        let stiff: Vec<&str> = p
            .runs
            .iter()
            .filter(|r| r.params.bead.kn == 2e9)
            .map(|r| r.run_id.as_str())
            .collect();
        assert_eq!(stiff.len(), 2);
        let req = SweepRequest {
            root: root.clone(),
            ..Default::default()
        };
        let (r, out, _) = submit_to(req.clone());
        let e = r.unwrap_err();
        assert_eq!(e.code, 2);
        assert!(
            e.message
                .starts_with("s.toml: 2 of 4 runs refused before running"),
            "{e}"
        );
        for id in &stiff {
            assert!(
                e.message.contains(&format!("\n  {id}:\n    - ")),
                "{id}: {e}"
            );
        }
        assert!(
            e.message
                .ends_with("\n--skip-unstable stores them as refused and runs the others")
        );
        assert!(out.is_empty(), "{out}");
        assert!(!root.exists(), "a refused sweep wrote {}", root.display());
        // Allowed, the same plan is not refused (a dry run, to run nothing).
        let (r, out, _) = submit_to(SweepRequest {
            dry_run: true,
            allow: Allow {
                unstable: true,
                long: false,
            },
            ..req.clone()
        });
        assert!(matches!(r, Ok(Submission::DryRun)), "{r:?}");
        assert!(!out.contains("refused"), "{out}");
        // A dry run without the flag says the sweep will be refused; it
        // writes nothing either.
        let (r, out, _) = submit_to(SweepRequest {
            dry_run: true,
            ..req
        });
        assert!(matches!(r, Ok(Submission::DryRun)), "{r:?}");
        assert!(
            out.contains("the sweep will be refused: 2 of 4 runs"),
            "{out}"
        );
        for id in &stiff {
            let row = out.lines().find(|l| l.starts_with(id)).unwrap();
            assert!(row.contains("unstable (refused)"), "{row}");
        }
        assert!(!root.exists());
    }
}
