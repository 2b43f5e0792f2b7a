//! The `cannonball` command line: it parses the arguments, calls the
//! library's function for the command ([`cannonball::command`]) and turns
//! its outcome into an exit code; nothing else is decided here.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

use cannonball::bench::BenchRequest;
use cannonball::command::{self, RunRequest, TaskRequest};
use cannonball::console::{Console, Outcome};
use cannonball::exec::{self, Allow, SlurmRequest, SweepRequest};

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

#[derive(clap::Args)]
struct SlurmArgs {
    /// Where the runs run.
    #[arg(long, value_enum, default_value = "local")]
    executor: exec::ExecutorKind,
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
    let tty = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let (mut out, mut err) = (std::io::stdout(), std::io::stderr());
    let con = &mut Console {
        out: &mut out,
        err: &mut err,
    };
    let outcome: Outcome = match cli.cmd {
        Cmd::Run {
            scenario,
            sets,
            out,
            threads,
            allow_unstable,
            allow_long,
        } => command::run(
            &RunRequest {
                scenario,
                sets,
                out,
                threads,
                allow: Allow {
                    unstable: allow_unstable,
                    long: allow_long,
                },
                tty,
            },
            con,
        ),
        Cmd::Check {
            scenario,
            sets,
            json,
        } => command::check(&scenario, &sets, json, con),
        Cmd::Report { dir } => command::report(&dir, con),
        Cmd::Compare { a, b, out } => command::compare(&a, &b, out, con),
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
        } => {
            let req = SweepRequest {
                executor: slurm.executor,
                slurm: SlurmRequest {
                    partition: slurm.partition,
                    max_parallel: slurm.max_parallel,
                    time: slurm.time,
                    cpus_per_task: slurm.cpus_per_task,
                    sbatch_args: slurm.sbatch_args,
                },
                dry_run,
                allow: Allow {
                    unstable: allow_unstable,
                    long: allow_long,
                },
                skip_unstable,
                opts: exec::SweepOpts {
                    threads: jobs.unwrap_or(0),
                    force,
                    retry_failed,
                    fail_fast,
                    tty,
                    refused: Default::default(),
                },
                root,
            };
            command::sweep(&scenario, &sets, req, con)
        }
        Cmd::Task {
            sweep_dir,
            job,
            index,
            finish,
            threads,
        } => command::task(
            &TaskRequest {
                dir: sweep_dir,
                job,
                index,
                finish,
                threads,
            },
            con,
        ),
        Cmd::Status { sweep_dir, json } => command::status(&sweep_dir, json, con),
        Cmd::Rerun { run_dir } => command::rerun(&run_dir, con),
        Cmd::Bench {
            json,
            beads,
            settle_steps,
            impact_steps,
            threads,
            skin,
            scheme,
        } => command::bench(
            &BenchRequest {
                beads,
                settle_steps,
                impact_steps,
                threads,
                skin,
                scheme,
            },
            json,
            con,
        ),
    };
    match outcome {
        Ok(code) => ExitCode::from(code),
        Err(f) => {
            con.tell(format_args!("error: {f}"));
            ExitCode::from(f.code)
        }
    }
}
