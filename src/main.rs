//! The `cannonball` command line.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};

use cannonball::engine::preflight;
use cannonball::scenario::Params;
use cannonball::scenario::params::Scheme;
use cannonball::{bench, exec, plan, report, scenario, store};

#[derive(Parser)]
#[command(
    name = "cannonball",
    version,
    about = "DEM cannonball impacts on granular beds, with declarative sweeps"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

/// Where a sweep runs.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum ExecutorKind {
    /// In this process, on all cores (or -j).
    Local,
    /// As Slurm job arrays (sbatch), one task per bed and per run.
    Slurm,
}

#[derive(clap::Args)]
struct SlurmArgs {
    /// Where the runs run.
    #[arg(long, value_enum, default_value = "local")]
    executor: ExecutorKind,
    /// Slurm partition.
    #[arg(long)]
    partition: Option<String>,
    /// Slurm: array tasks running at once (%K).
    #[arg(long)]
    max_parallel: Option<usize>,
    /// Slurm: time limit of each task (HH:MM:SS).
    #[arg(long)]
    time: Option<String>,
    /// Slurm: CPUs of each task, and so the engine's threads in it (default 1).
    #[arg(long)]
    cpus_per_task: Option<usize>,
    /// Slurm: one more sbatch option, e.g. --sbatch-arg=--account=abc (repeatable).
    #[arg(long = "sbatch-arg", value_name = "OPTION", allow_hyphen_values = true)]
    sbatch_args: Vec<String>,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run one simulation of a scenario's base parameters.
    Run {
        /// Scenario file (TOML).
        scenario: PathBuf,
        /// Override a parameter: --set bead.gamma=150 (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
        /// Output folder (default reports/<name>/runs/<run-id>/).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Threads inside the run (default: all cores).
        #[arg(long, short = 'j')]
        threads: Option<usize>,
        /// Run even when `cannonball check` finds the scene unstable.
        #[arg(long)]
        allow_unstable: bool,
        /// Run even when it would take more than 1e10 steps.
        #[arg(long)]
        allow_long: bool,
    },
    /// Check a scenario before running it: for every material pair, the
    /// contact's frequency, damping ratio, restitution, duration and steps
    /// per contact, the overlap predicted at the top approach speed, and the
    /// scheme's stability limit; the steps and an estimated run time.
    /// Exits 0 when the scene would run (ok or inaccurate), 2 when it would
    /// be refused.
    Check {
        /// Scenario file (TOML); with a [sweep], every run is checked.
        scenario: PathBuf,
        /// Override a parameter: --set integrator.dt=2e-5 (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
        /// Print the base scene's table as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Rebuild a sweep's report (index.html) from its stored runs.
    Report {
        /// Sweep folder, e.g. reports/gamma.
        dir: PathBuf,
    },
    /// Set two sweeps of the same swept keys side by side (e.g. one sweep
    /// under two profiles): one page, both sets of curves on shared axes.
    Compare {
        /// First sweep folder (solid curves), e.g. reports/study-gamma.
        a: PathBuf,
        /// Second sweep folder (dashed curves), e.g. reports/gamma.
        b: PathBuf,
        /// Output folder (default: compare-<A>-<B> next to A).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Run every (point, repetition) of a scenario's sweep; resumable.
    Sweep {
        /// Scenario file (TOML) with [sweep] axes and repetitions.
        scenario: PathBuf,
        /// Override a base parameter: --set bead.mu=0.4 (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
        /// Print the job (what runs, what is stored, which beds); run nothing.
        /// With --executor slurm, also write the sbatch scripts, unsubmitted.
        #[arg(long)]
        dry_run: bool,
        /// Runs in parallel (default: all cores); local executor only.
        #[arg(long, short = 'j')]
        jobs: Option<usize>,
        /// Rerun every run (stored runs are moved aside, never deleted).
        #[arg(long)]
        force: bool,
        /// Rerun the runs stored as failed.
        #[arg(long)]
        retry_failed: bool,
        /// Stop starting new runs after the first one that is not done.
        #[arg(long)]
        fail_fast: bool,
        /// Root of the reports (the sweep goes to ROOT/<name>/).
        #[arg(long, default_value = "reports")]
        root: PathBuf,
        /// Run the runs `cannonball check` finds unstable too.
        #[arg(long)]
        allow_unstable: bool,
        /// Run the runs of more than 1e10 steps too.
        #[arg(long)]
        allow_long: bool,
        /// Store the runs `check` would refuse as `refused` (with their
        /// preflight) and run the others, instead of refusing the sweep.
        #[arg(long, conflicts_with = "allow_unstable")]
        skip_unstable: bool,
        #[command(flatten)]
        slurm: SlurmArgs,
    },
    /// Run one unit of a prepared sweep job (what a Slurm array task runs).
    Task {
        /// The sweep folder, e.g. reports/gamma.
        sweep_dir: PathBuf,
        /// The job (a folder name under jobs/; default: the newest).
        #[arg(long)]
        job: Option<String>,
        /// The unit: beds first, then runs (default: $SLURM_ARRAY_TASK_ID).
        #[arg(long)]
        index: Option<usize>,
        /// Instead of a unit: summarise the job and build the report.
        #[arg(long, conflicts_with = "index")]
        finish: bool,
        /// Engine threads (default: $SLURM_CPUS_PER_TASK, else all cores).
        #[arg(long)]
        threads: Option<usize>,
    },
    /// Where a sweep stands: done, not done, running and pending runs, and
    /// the Slurm state of its newest job.
    Status {
        /// The sweep folder, e.g. reports/gamma.
        sweep_dir: PathBuf,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Recompute a stored run from its config and seed; report whether the
    /// new series is bit-identical to the stored one.
    Rerun {
        /// A run folder, e.g. reports/gamma/runs/0123abcd4567.
        run_dir: PathBuf,
    },
    /// Benchmark the engine on the paper scene.
    Bench {
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
        /// Beads in the bed.
        #[arg(long, default_value_t = 2000)]
        beads: usize,
        /// Steps of the settle phase to time.
        #[arg(long, default_value_t = 20000)]
        settle_steps: u64,
        /// Steps of the impact to time.
        #[arg(long, default_value_t = 20000)]
        impact_steps: u64,
        /// Threads for the multi-thread figures (default: all cores).
        #[arg(long, short = 'j')]
        threads: Option<usize>,
        /// Verlet skin [m] (default: the parameter default, neighbor.skin).
        #[arg(long)]
        skin: Option<f64>,
        /// Integrator scheme to time (beeman, verlet, symplectic_euler, gear).
        #[arg(long, default_value = "beeman")]
        scheme: String,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.cmd {
        Cmd::Run {
            scenario,
            sets,
            out,
            threads,
            allow_unstable,
            allow_long,
        } => run(
            scenario,
            sets,
            out,
            threads,
            Allow {
                unstable: allow_unstable,
                long: allow_long,
            },
        ),
        Cmd::Check {
            scenario,
            sets,
            json,
        } => check(scenario, sets, json),
        Cmd::Report { dir } => match report::build_report(&dir) {
            Ok(p) => {
                println!("{}", p.display());
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(1)
            }
        },
        Cmd::Compare { a, b, out } => {
            let out = out.unwrap_or_else(|| report::compare::default_out(&a, &b));
            match report::compare::build_compare(&a, &b, &out) {
                Ok(p) => {
                    println!("{}", p.display());
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::from(1)
                }
            }
        }
        Cmd::Sweep {
            scenario,
            sets,
            dry_run,
            jobs,
            force,
            retry_failed,
            fail_fast,
            root,
            allow_unstable,
            allow_long,
            skip_unstable,
            slurm,
        } => sweep(
            scenario,
            sets,
            dry_run,
            slurm,
            Allow {
                unstable: allow_unstable,
                long: allow_long,
            },
            skip_unstable,
            exec::SweepOpts {
                threads: jobs.unwrap_or(0),
                force,
                retry_failed,
                fail_fast,
                tty: std::io::IsTerminal::is_terminal(&std::io::stderr()),
                refused: Default::default(),
            },
            root,
        ),
        Cmd::Task {
            sweep_dir,
            job,
            index,
            finish,
            threads,
        } => task(sweep_dir, job, index, finish, threads),
        Cmd::Status { sweep_dir, json } => match exec::status(&sweep_dir) {
            Ok(s) => {
                if json {
                    println!("{}", serde_json::to_string_pretty(&s).expect("json"));
                } else {
                    print!("{}", s.text());
                }
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(2)
            }
        },
        Cmd::Rerun { run_dir } => match exec::rerun(&run_dir) {
            Ok(r) => {
                println!(
                    "{}: rerun of {} -> status {} (stored {}); series bit-identical: {}",
                    run_dir.display(),
                    r.run_id,
                    r.status.name(),
                    r.stored_status.map_or("none", |s| s.name()),
                    if r.identical { "yes" } else { "NO" }
                );
                for d in &r.differences {
                    println!("  differs: {d}");
                }
                if r.identical {
                    ExitCode::SUCCESS
                } else {
                    ExitCode::from(1)
                }
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(2)
            }
        },
        Cmd::Bench {
            json,
            beads,
            settle_steps,
            impact_steps,
            threads,
            skin,
            scheme,
        } => {
            let n = threads
                .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
            let Some(scheme) = Scheme::ALL.into_iter().find(|s| s.name() == scheme) else {
                eprintln!(
                    "error: --scheme {scheme}: expected one of {}",
                    Scheme::ALL.map(|s| s.name()).join(", ")
                );
                return ExitCode::from(2);
            };
            let r = bench::run(beads, settle_steps, impact_steps, n, skin, scheme);
            bench::remember(&r);
            if json {
                println!("{}", serde_json::to_string(&r).expect("json"));
            } else {
                println!(
                    "cannonball bench: {} beads, paper model, {}, dt = 1e-5 s",
                    r.beads, r.scheme
                );
                println!(
                    "  settle  1 thread : {:.3e} particle-steps/s ({} steps)",
                    r.settle_1t, r.settle_steps
                );
                println!(
                    "  impact  1 thread : {:.3e} particle-steps/s ({} steps)",
                    r.impact_1t, r.impact_steps
                );
                println!(
                    "  settle {:2} threads: {:.3e} particle-steps/s ({:.2}x)",
                    r.threads,
                    r.settle_nt,
                    r.settle_nt / r.settle_1t
                );
                println!(
                    "  impact {:2} threads: {:.3e} particle-steps/s ({:.2}x)",
                    r.threads,
                    r.impact_nt,
                    r.impact_nt / r.impact_1t
                );
                println!(
                    "  peak memory      : {:.1} MiB",
                    r.peak_rss_bytes as f64 / 1048576.0
                );
                println!(
                    "  1 vs {} threads bit-identical: {}{}",
                    r.threads,
                    r.identical,
                    if r.identical {
                        String::new()
                    } else {
                        format!(" ({} differ)", r.differences.join(", "))
                    }
                );
                println!(
                    "  per CPU second   : settle {:.3e}, impact {:.3e} (1 thread)",
                    r.settle_1t_cpu, r.impact_1t_cpu
                );
                println!(
                    "  list rebuilds    : settle {}, impact {} ({} pairs listed at the end)",
                    r.settle_list_builds, r.impact_list_builds, r.impact_pairs
                );
                println!(
                    "  impact stages    : list build {:.2} µs, pair pass {:.2} µs, gather + integrate {:.2} µs, ball {:.2} µs per step (1 thread, timed run)",
                    r.stage_list_us, r.stage_pair_us, r.stage_gather_us, r.stage_large_us
                );
            }
            ExitCode::SUCCESS
        }
    }
}

/// What a run may do that `check` would refuse.
#[derive(Debug, Clone, Copy, Default)]
struct Allow {
    unstable: bool,
    long: bool,
}

impl Allow {
    /// Why `pf` is refused under these permissions (empty: it may run).
    fn refusals(&self, pf: &preflight::Preflight) -> Vec<String> {
        let mut out = Vec::new();
        if !self.unstable {
            out.extend(
                pf.findings
                    .iter()
                    .filter(|f| f.verdict == preflight::Verdict::Unstable)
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

/// The preflight of `p`, as its run stores it.
fn preflight_of(p: &Params) -> preflight::Preflight {
    exec::preflight_of(p)
}

/// Load a scenario's base parameters with `integrator.dt_limit_fraction`
/// applied, or print the error.
fn load_base(path: &std::path::Path, sets: &[String]) -> Result<scenario::Scenario, ExitCode> {
    let mut sc = match scenario::load(path, sets) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return Err(ExitCode::from(2));
        }
    };
    if let Err(why) = preflight::resolve_dt(&mut sc.params) {
        eprintln!(
            "error: {}: integrator.dt_limit_fraction is invalid: {why}",
            path.display()
        );
        return Err(ExitCode::from(2));
    }
    Ok(sc)
}

fn check(path: PathBuf, sets: Vec<String>, json: bool) -> ExitCode {
    let t0 = std::time::Instant::now();
    let sc = match load_base(&path, &sets) {
        Ok(s) => s,
        Err(c) => return c,
    };
    let base = preflight_of(&sc.params);
    if json {
        println!("{}", serde_json::to_string_pretty(&base).expect("json"));
    } else {
        println!("{}: {}", path.display(), sc.params.name);
        println!("{base}");
    }
    let mut refused = !Allow::default().refusals(&base).is_empty();
    if sc.sweep.is_some() {
        let plan = match plan::expand(&sc) {
            Ok(p) => p,
            Err(e) => {
                eprintln!("error: {e}");
                return ExitCode::from(2);
            }
        };
        if !json {
            println!("\nruns of the sweep ({}):", plan.runs.len());
        }
        let mut seen = std::collections::HashSet::new();
        for r in &plan.runs {
            if !seen.insert(&r.run_id) {
                continue;
            }
            let pf = preflight_of(&r.params);
            refused |= !Allow::default().refusals(&pf).is_empty();
            if !json {
                let vals: Vec<String> = r
                    .values
                    .iter()
                    .map(|(k, v)| format!("{k}={}", plan::value_text(v)))
                    .collect();
                println!(
                    "  {} rep {} {}: {}{}{}",
                    r.run_id,
                    r.repetition,
                    vals.join(" "),
                    pf.verdict.name(),
                    if pf.too_long.is_some() {
                        ", too long"
                    } else {
                        ""
                    },
                    pf.findings
                        .iter()
                        .max_by_key(|f| f.verdict)
                        .map_or(String::new(), |f| format!(" ({})", f.text))
                );
            }
        }
    }
    if !json {
        println!("checked in {:.3} s", t0.elapsed().as_secs_f64());
    }
    if refused {
        ExitCode::from(2)
    } else {
        ExitCode::SUCCESS
    }
}

fn run(
    path: PathBuf,
    sets: Vec<String>,
    out: Option<PathBuf>,
    threads: Option<usize>,
    allow: Allow,
) -> ExitCode {
    let sc = match load_base(&path, &sets) {
        Ok(s) => s,
        Err(c) => return c,
    };
    let pf = preflight_of(&sc.params);
    let no = allow.refusals(&pf);
    if !no.is_empty() {
        eprintln!(
            "error: {}: refused before running (see `cannonball check`):",
            path.display()
        );
        for r in &no {
            eprintln!("  - {r}");
        }
        return ExitCode::from(2);
    }
    if pf.verdict == preflight::Verdict::Inaccurate {
        for f in &pf.findings {
            eprintln!("warning: {}", f.text);
        }
    }
    if let Some(n) = threads {
        let _ = rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global();
    }
    let p = sc.params;
    let dest = out.unwrap_or_else(|| exec::default_run_dir(&PathBuf::from("reports"), &p));
    if dest.join("meta.json").exists() {
        eprintln!(
            "{} already holds this run (id {}); it is never overwritten. Remove the folder to run it again.",
            dest.display(),
            store::run_id(&p)
        );
        return ExitCode::SUCCESS;
    }
    let bar = if std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        let b = ProgressBar::new_spinner();
        b.set_style(ProgressStyle::with_template("{spinner} {msg} [{elapsed}]").expect("template"));
        Some(b)
    } else {
        None
    };
    let mut last = -1.0f64;
    let mut progress = |phase: cannonball::engine::Phase, t: f64| {
        if let Some(b) = &bar {
            b.set_message(format!("{} t = {:.3} s", phase.name(), t));
            b.tick();
        } else if t - last >= 0.1 || t < last {
            eprintln!("{} t = {:.3} s", phase.name(), t);
            last = t;
        }
    };
    let res = exec::run_to_dir(&p, &dest, &mut progress);
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    match res {
        Ok(m) => {
            println!(
                "{}: {} ({}) after {} steps, {:.1} s wall, {:.3e} particle-steps/s",
                dest.display(),
                m.status.name(),
                m.detail,
                m.steps,
                m.wall_time_s,
                m.particle_steps_per_second
            );
            if m.settled == Some(false) {
                println!(
                    "warning: the bed never settled (its settle ended {}); the run is flagged",
                    m.settle.as_ref().map_or("?", |o| o.reason.name())
                );
            }
            if m.status == store::Status::Done {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            }
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(1)
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn sweep(
    path: PathBuf,
    sets: Vec<String>,
    dry_run: bool,
    sl: SlurmArgs,
    allow: Allow,
    skip_unstable: bool,
    mut opts: exec::SweepOpts,
    root: PathBuf,
) -> ExitCode {
    let slurm_only = sl.partition.is_some()
        || sl.max_parallel.is_some()
        || sl.time.is_some()
        || sl.cpus_per_task.is_some()
        || !sl.sbatch_args.is_empty();
    if sl.executor == ExecutorKind::Local && slurm_only {
        eprintln!(
            "error: --partition, --max-parallel, --time, --cpus-per-task and --sbatch-arg are for --executor slurm"
        );
        return ExitCode::from(2);
    }
    if sl.executor == ExecutorKind::Slurm && (opts.threads != 0 || opts.fail_fast) {
        eprintln!(
            "error: -j and --fail-fast are for the local executor (with Slurm: --max-parallel, --cpus-per-task)"
        );
        return ExitCode::from(2);
    }
    if sl.max_parallel == Some(0) || sl.cpus_per_task == Some(0) {
        eprintln!("error: --max-parallel and --cpus-per-task must be at least 1");
        return ExitCode::from(2);
    }
    let plan = match scenario::load(&path, &sets).and_then(|sc| plan::expand(&sc)) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    // Preflight of every run: refuse the sweep before anything runs, or
    // (--skip-unstable) store the refused runs as such and run the others.
    let checks: Vec<preflight::Preflight> =
        plan.runs.iter().map(|r| preflight_of(&r.params)).collect();
    let refused: Vec<(usize, Vec<String>)> = checks
        .iter()
        .enumerate()
        .map(|(i, pf)| (i, allow.refusals(pf)))
        .filter(|(_, why)| !why.is_empty())
        .collect();
    let ids: std::collections::HashSet<String> = refused
        .iter()
        .map(|(i, _)| plan.runs[*i].run_id.clone())
        .collect();
    let distinct: std::collections::HashSet<&str> =
        plan.runs.iter().map(|r| r.run_id.as_str()).collect();
    // The job lists the refused runs as stored and never runs them (a dry
    // run lists them as the sweep will store them).
    if skip_unstable {
        opts.refused = ids.clone();
    }
    if dry_run {
        let prep = exec::PrepareOpts {
            write: false,
            ..opts.prepare()
        };
        match exec::prepare(&plan, &root, &prep) {
            Ok(job) => print_job(&plan, &job, &root, &checks, &refused),
            Err(e) => {
                eprintln!("error: {e}");
                return ExitCode::from(1);
            }
        }
        if !refused.is_empty() && skip_unstable {
            println!(
                "{} run(s) to store as refused (--skip-unstable); {} to run",
                ids.len(),
                distinct.len() - ids.len()
            );
        } else if !refused.is_empty() {
            println!(
                "the sweep will be refused: {} of {} runs refused before running \
                 (--skip-unstable stores them as refused and runs the others)",
                refused.len(),
                plan.runs.len()
            );
        }
        if sl.executor == ExecutorKind::Local {
            return ExitCode::SUCCESS;
        }
    }
    if !refused.is_empty() {
        if !skip_unstable {
            eprintln!(
                "error: {}: {} of {} runs refused before running (see `cannonball check`):",
                path.display(),
                refused.len(),
                plan.runs.len()
            );
            for (i, why) in &refused {
                eprintln!("  {}:", plan.runs[*i].run_id);
                for w in why {
                    eprintln!("    - {w}");
                }
            }
            eprintln!("--skip-unstable stores them as refused and runs the others");
            return ExitCode::from(2);
        }
        // A dry run stores nothing (and said what it would store).
        if !dry_run {
            let runs_dir = root.join(&plan.name).join("runs");
            for (i, why) in &refused {
                let r = &plan.runs[*i];
                let dest = runs_dir.join(&r.run_id);
                if let Err(e) = exec::store_refused(&r.params, &dest, &checks[*i], why) {
                    eprintln!("error: {e}");
                    return ExitCode::from(1);
                }
            }
            // They stay in the plan (plan.csv, status, the report count
            // them).
            println!(
                "{} run(s) stored as refused (--skip-unstable); {} to run",
                ids.len(),
                distinct.len() - ids.len()
            );
        }
    }
    if sl.executor == ExecutorKind::Slurm {
        return sweep_slurm(&plan, dry_run, sl, &opts, &root);
    }
    let active = exec::active_slurm_tasks(&root.join(&plan.name));
    if !active.is_empty() {
        eprintln!(
            "warning: {} Slurm task(s) of this sweep are still queued or running; runs they are \
             writing may be run here too (the first stored copy is kept)",
            active.len()
        );
    }
    match exec::sweep(&plan, &root, &opts) {
        Ok(s) => summary_and_report(&plan.name, &s, &root.join(&plan.name)),
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(1)
        }
    }
}

/// Print a sweep's summary, build its report; exit 1 when a run is not done.
fn summary_and_report(name: &str, s: &exec::SweepSummary, dir: &std::path::Path) -> ExitCode {
    let st: Vec<String> = s
        .by_status
        .iter()
        .map(|(k, v)| format!("{k} {v}"))
        .collect();
    println!(
        "sweep {}: {} runs ({} ran, {} already stored{}): {}; beds: {} settled, {} loaded from the bed cache; {:.1} s wall ({:.1} s in runs)",
        name,
        s.total,
        s.ran,
        s.skipped,
        if s.not_started > 0 {
            format!(", {} not started", s.not_started)
        } else {
            String::new()
        },
        st.join(", "),
        s.beds_computed,
        s.beds_cached,
        s.wall_time_s,
        s.run_wall_time_s
    );
    for (id, status, detail) in &s.problems {
        println!("  {id}: {status} ({detail})");
    }
    match report::build_report(dir) {
        Ok(page) => println!("report: {}", page.display()),
        Err(e) => eprintln!("warning: the report could not be built: {e}"),
    }
    if s.ok() {
        ExitCode::SUCCESS
    } else {
        println!(
            "{} run(s) did not finish as done; see {}",
            s.problems.len() + s.not_started,
            dir.join("sweep.log").display()
        );
        ExitCode::from(1)
    }
}

/// `sweep --executor slurm`: prepare, write the scripts, submit them.
fn sweep_slurm(
    plan: &plan::Plan,
    dry_run: bool,
    sl: SlurmArgs,
    opts: &exec::SweepOpts,
    root: &std::path::Path,
) -> ExitCode {
    let binary = match std::env::current_exe().and_then(|p| p.canonicalize()) {
        Ok(b) => b,
        Err(e) => {
            eprintln!("error: cannot tell where this binary is ({e})");
            return ExitCode::from(1);
        }
    };
    // The scripts name the sweep folder by its absolute path.
    let root = match std::fs::create_dir_all(root).and_then(|_| root.canonicalize()) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {}: {e}", root.display());
            return ExitCode::from(1);
        }
    };
    let active = exec::active_slurm_tasks(&root.join(&plan.name));
    if !dry_run && !active.is_empty() {
        let ids: Vec<&str> = active.iter().map(|q| q.id.as_str()).collect();
        eprintln!(
            "error: {} task(s) of an earlier submission of this sweep are still queued or running ({}); \
             submitting again would run their runs twice. Wait for them (cannonball status {}) or scancel them.",
            ids.len(),
            ids.join(" "),
            root.join(&plan.name).display()
        );
        return ExitCode::from(1);
    }
    let cpus = sl.cpus_per_task.unwrap_or(1);
    let prep = exec::PrepareOpts {
        move_aside: !dry_run,
        executor: "slurm".into(),
        threads: cpus,
        ..opts.prepare()
    };
    let job = match exec::prepare(plan, &root, &prep) {
        Ok(j) => j,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(1);
        }
    };
    let dir = root.join(&plan.name);
    if job.shots.is_empty() {
        println!(
            "sweep {}: nothing to submit: all {} runs are stored",
            plan.name, job.total
        );
        if dry_run {
            return ExitCode::SUCCESS;
        }
        return match exec::finish(&job, &exec::Executed::default()) {
            Ok(s) => summary_and_report(&plan.name, &s, &dir),
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(1)
            }
        };
    }
    let slurm = exec::Slurm {
        partition: sl.partition,
        max_parallel: sl.max_parallel,
        time: sl.time,
        cpus_per_task: sl.cpus_per_task,
        sbatch_args: sl.sbatch_args,
        submit: !dry_run,
        binary,
    };
    match exec::Executor::execute(&slurm, &job) {
        Ok(done) => {
            if dry_run {
                println!(
                    "wrote the job and its scripts to {}; submit them with:",
                    job.job_dir().display()
                );
                for c in slurm.commands(&done.submitted) {
                    println!("  {c}");
                }
            } else {
                println!(
                    "sweep {}: submitted {} beds and {} runs to Slurm (job {}, {} already stored):",
                    plan.name,
                    job.beds.len(),
                    job.shots.len(),
                    job.id,
                    job.stored.len()
                );
                for s in &done.submitted {
                    println!(
                        "  {:<7} slurm job {} ({} tasks) {}",
                        s.what,
                        s.job_id.as_deref().unwrap_or("?"),
                        s.count.max(1),
                        s.script.display()
                    );
                }
                println!("watch it with: cannonball status {}", dir.display());
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(1)
        }
    }
}

/// `cannonball task`: one unit of a job, or its finish (summary + report).
fn task(
    dir: PathBuf,
    job: Option<String>,
    index: Option<usize>,
    finish: bool,
    threads: Option<usize>,
) -> ExitCode {
    let t0 = std::time::Instant::now();
    let job = match exec::Job::load(&dir, job.as_deref()) {
        Ok(j) => j,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    if finish {
        return match exec::finish(&job, &exec::Executed::default()) {
            Ok(s) => {
                let code = summary_and_report(&job.name, &s, &dir);
                println!("finished job {}", job.id);
                code
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(1)
            }
        };
    }
    let index = match index.or_else(|| {
        std::env::var("SLURM_ARRAY_TASK_ID")
            .ok()
            .and_then(|v| v.parse().ok())
    }) {
        Some(i) => i,
        None => {
            eprintln!("error: give --index I (or run inside a Slurm array task)");
            return ExitCode::from(2);
        }
    };
    // SIGUSR1 (Slurm's --signal before the time limit) and SIGTERM
    // (preemption, scancel): a run with checkpoints writes one and stops.
    if let Err(e) = exec::checkpoint::stop_on_signals() {
        eprintln!("warning: cannot handle SIGUSR1/SIGTERM ({e}): no checkpoint on a signal");
    }
    let n = exec::task_threads(threads);
    let _ = rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build_global();
    println!(
        "cannonball task on {} (pid {}), {n} engine threads, started at {:.3}",
        cannonball::store::host(),
        std::process::id(),
        unix_now()
    );
    let res = exec::run_unit(&job, index, &mut |l| println!("{l}"));
    // What a task costs beyond Slurm's launch: read the job and config,
    // load the bed, run, store.
    println!(
        "task unit {index} took {:.3} s, ended at {:.3}",
        t0.elapsed().as_secs_f64(),
        unix_now()
    );
    match res {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(1)
        }
    }
}

/// The job of a sweep as a table: every run of the plan, what will happen
/// to it (run, rerun, or stored and skipped with its status) and where its
/// settled bed comes from; then the totals.
fn print_job(
    plan: &plan::Plan,
    job: &exec::Job,
    root: &std::path::Path,
    checks: &[preflight::Preflight],
    refused: &[(usize, Vec<String>)],
) {
    let cols = plan.columns();
    print!(
        "{:<12}  {:>5}  {:>3}  {:>20}  {:<18}  {:<19}",
        "run_id", "point", "rep", "seed", "action", "bed"
    );
    for c in &cols {
        print!("  {c:>12}");
    }
    println!("  {:>15}  {:>10}", "check", "dt_max s");
    for (k, r) in plan.runs.iter().enumerate() {
        let action = match job.stored.iter().find(|s| s.run_id == r.run_id) {
            Some(s) => format!("skip: {}", s.status.name()),
            None if job.aside.contains(&r.run_id) => "rerun (moved aside)".into(),
            None => "run".into(),
        };
        let bed = match (job.shot(&r.run_id), &r.bed_key) {
            (Some(s), Some(k)) => match s.bed {
                exec::BedPlan::Settle => format!("{k} settle"),
                exec::BedPlan::Cached => format!("{k} cached"),
                exec::BedPlan::Own => "own".into(),
            },
            (None, Some(k)) => k.clone(),
            (_, None) => "own".into(),
        };
        print!(
            "{:<12}  {:>5}  {:>3}  {:>20}  {:<18}  {:<19}",
            r.run_id, r.point, r.repetition, r.seed, action, bed
        );
        for (_, v) in &r.values {
            print!("  {:>12}", plan::value_text(v));
        }
        let pf = &checks[k];
        let verdict = if refused.iter().any(|(i, _)| *i == k) {
            format!("{} (refused)", pf.verdict.name())
        } else {
            pf.verdict.name().to_string()
        };
        let limit = pf.stable_dt.map_or("-".into(), |d| format!("{d:.2e}"));
        println!("  {verdict:>15}  {limit:>10}");
    }
    for (i, why) in refused {
        println!(
            "refused by the preflight: {} ({})",
            plan.runs[*i].run_id,
            why.first().map_or("", String::as_str)
        );
    }
    println!(
        "total: {} runs ({} points x {} repetitions), {} settled beds; output {}",
        plan.runs.len(),
        plan.points,
        plan.repetitions,
        plan.beds(),
        root.join(&plan.name).display()
    );
    let mut stored: std::collections::BTreeMap<&str, usize> = Default::default();
    for s in &job.stored {
        *stored.entry(s.status.name()).or_default() += 1;
    }
    let stored: Vec<String> = stored.iter().map(|(k, v)| format!("{k} {v}")).collect();
    println!(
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
    );
}

/// Seconds since the epoch, with a fraction (task logs).
fn unix_now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}
