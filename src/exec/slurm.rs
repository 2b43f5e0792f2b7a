//! The Slurm executor: a job as sbatch job arrays.
//!
//! Written into the job folder `jobs/<job-id>/`:
//!
//! - `beds.sbatch`: one array task per bed to settle (units `0..B`);
//! - `shots.sbatch`: one array task per pending run (units `B..B+S`),
//!   throttled to `--max-parallel` (`%K`), submitted with
//!   `--dependency=afterany:<beds>` (an `afterok` job whose dependency failed
//!   or was cancelled would stay pending forever; a run whose bed is missing
//!   fails itself, saying so);
//! - `report.sbatch`: the summary and the report page, `afterany` on the
//!   shots.
//!
//! Each task runs `cannonball task <sweep> --job <id> --index <unit>`; its
//! log is `logs/<script>-<array index>.out`. The submitted job ids go to
//! `slurm.json`. Arrays longer than Slurm's `MaxArraySize` are cut into
//! several (`shots-1.sbatch`, …; each passes its offset), chained with
//! `afterany` when throttled so `%K` holds across them.

use std::path::{Path, PathBuf};
use std::process::Command;

use serde::{Deserialize, Serialize};

use crate::store;

use super::prepare::Job;
use super::{ExecError, Executed, Executor};

/// Options of the Slurm executor (`cannonball sweep --executor slurm`).
#[derive(Debug, Clone, Default)]
pub struct Slurm {
    /// `--partition`.
    pub partition: Option<String>,
    /// Array tasks running at once (`--array=…%K`); none: Slurm decides.
    pub max_parallel: Option<usize>,
    /// `--time` of each task (HH:MM:SS, or any form sbatch takes).
    pub time: Option<String>,
    /// CPUs of each task (`--cpus-per-task`), and so the engine's threads
    /// in it; default 1.
    pub cpus_per_task: Option<usize>,
    /// More sbatch options, one argument each (`--account=x`, `--qos=y`).
    pub sbatch_args: Vec<String>,
    /// Submit the scripts (false: write them only, `--dry-run`).
    pub submit: bool,
    /// The `cannonball` binary the tasks run (must be on the shared filesystem).
    pub binary: PathBuf,
}

/// What a script runs: an array of bed settles, an array of shots, or
/// the report job (stored in `slurm.json` by its lower-case name).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Part {
    Beds,
    Shots,
    Report,
}

impl Part {
    pub fn name(self) -> &'static str {
        match self {
            Part::Beds => "beds",
            Part::Shots => "shots",
            Part::Report => "report",
        }
    }
}

impl std::fmt::Display for Part {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(self.name())
    }
}

/// One array (or the report job) as written and submitted.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Submitted {
    pub what: Part,
    pub script: PathBuf,
    /// First unit and number of units (0 for the report).
    pub offset: usize,
    pub count: usize,
    /// The Slurm job id, once submitted.
    pub job_id: Option<String>,
}

/// `jobs/<id>/slurm.json`: what was submitted for the job.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct SlurmRecord {
    pub submitted_unix: u64,
    pub scripts: Vec<Submitted>,
}

impl SlurmRecord {
    pub fn path(job_dir: &Path) -> PathBuf {
        job_dir.join("slurm.json")
    }
    pub fn read(job_dir: &Path) -> Option<SlurmRecord> {
        let t = std::fs::read_to_string(Self::path(job_dir)).ok()?;
        serde_json::from_str(&t).ok()
    }
    /// Every submitted Slurm job id.
    pub fn job_ids(&self) -> Vec<String> {
        self.scripts
            .iter()
            .filter_map(|s| s.job_id.clone())
            .collect()
    }
}

fn slurm_err(msg: impl std::fmt::Display) -> ExecError {
    ExecError::Job(format!("slurm: {msg}"))
}

/// Quote for a POSIX shell.
fn sh(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// The `MaxArraySize` of the cluster (array indices run below it); 1001,
/// Slurm's default, when it cannot be asked.
pub fn max_array_size() -> usize {
    Command::new("scontrol")
        .args(["show", "config"])
        .output()
        .ok()
        .and_then(|o| {
            String::from_utf8_lossy(&o.stdout).lines().find_map(|l| {
                let (k, v) = l.split_once('=')?;
                (k.trim() == "MaxArraySize")
                    .then(|| v.trim().parse().ok())
                    .flatten()
            })
        })
        .unwrap_or(1001)
}

/// Cut `n` units starting at `lo` into arrays of at most `max` tasks:
/// (offset, count) each.
pub fn chunks(lo: usize, n: usize, max: usize) -> Vec<(usize, usize)> {
    let max = max.max(1);
    (0..n.div_ceil(max))
        .map(|k| (lo + k * max, max.min(n - k * max)))
        .collect()
}

impl Slurm {
    fn header(&self, job: &Job, what: Part, log: &str, array: Option<&str>) -> String {
        let mut s = String::from("#!/bin/bash\n");
        s += &format!(
            "# cannonball sweep {}, job {}: {what}. Written by `cannonball sweep --executor slurm`.\n",
            job.name, job.id
        );
        s += &format!("#SBATCH --job-name=cb-{}-{what}\n", job.name);
        if let Some(a) = array {
            s += &format!("#SBATCH --array={a}\n");
        }
        s += &format!(
            "#SBATCH --output={}\n",
            job.job_dir().join("logs").join(log).display()
        );
        s += "#SBATCH --open-mode=append\n";
        s += "#SBATCH --requeue\n";
        if what == Part::Shots {
            // Two minutes before the time limit: a run with checkpoints
            // (output.checkpoint_every) writes one, requeues its task and
            // stops; the next attempt continues from it.
            s += "#SBATCH --signal=B:USR1@120\n";
        }
        let cpus = if what == Part::Report {
            1
        } else {
            self.cpus_per_task.unwrap_or(1)
        };
        s += &format!("#SBATCH --cpus-per-task={cpus}\n");
        if let Some(t) = &self.time {
            s += &format!("#SBATCH --time={t}\n");
        }
        if let Some(p) = &self.partition {
            s += &format!("#SBATCH --partition={p}\n");
        }
        for a in &self.sbatch_args {
            s += &format!("#SBATCH {a}\n");
        }
        s += "set -eu\n";
        s
    }

    fn task_line(&self, job: &Job, tail: &str) -> String {
        format!(
            "exec {} task {} --job {} {tail}\n",
            sh(&self.binary.display().to_string()),
            sh(&job.dir.display().to_string()),
            sh(&job.id),
        )
    }

    /// Write the scripts of `job` (none for an empty job).
    pub fn write_scripts(&self, job: &Job) -> Result<Vec<Submitted>, ExecError> {
        for a in &self.sbatch_args {
            if a.contains('\n') || !a.starts_with('-') {
                return Err(slurm_err(format!(
                    "--sbatch-arg {a:?}: give one sbatch option per --sbatch-arg, e.g. --sbatch-arg=--account=abc"
                )));
            }
        }
        if job.shots.is_empty() {
            return Ok(Vec::new());
        }
        let max = max_array_size();
        let throttle = self.max_parallel.map_or(String::new(), |k| format!("%{k}"));
        let threads = self.cpus_per_task.unwrap_or(1);
        let mut out = Vec::new();
        let parts = [
            (Part::Beds, chunks(0, job.beds.len(), max)),
            (Part::Shots, chunks(job.beds.len(), job.shots.len(), max)),
        ];
        for (what, cut) in parts {
            for (k, &(offset, count)) in cut.iter().enumerate() {
                let stem = if k == 0 {
                    what.name().to_string()
                } else {
                    format!("{what}-{k}")
                };
                let mut s = self.header(
                    job,
                    what,
                    &format!("{stem}-%a.out"),
                    Some(&format!("0-{}{throttle}", count - 1)),
                );
                s += &format!("# units {offset}..{} of the job\n", offset + count);
                s += &self.task_line(
                    job,
                    &format!("--threads {threads} --index $(( SLURM_ARRAY_TASK_ID + {offset} ))"),
                );
                let script = job.job_dir().join(format!("{stem}.sbatch"));
                store::write_atomic(&script, s.as_bytes())?;
                out.push(Submitted {
                    what,
                    script,
                    offset,
                    count,
                    job_id: None,
                });
            }
        }
        let mut s = self.header(job, Part::Report, "report.out", None);
        s += &self.task_line(job, "--finish");
        let script = job.job_dir().join("report.sbatch");
        store::write_atomic(&script, s.as_bytes())?;
        out.push(Submitted {
            what: Part::Report,
            script,
            offset: 0,
            count: 0,
            job_id: None,
        });
        Ok(out)
    }

    /// The scripts script `i` waits for (`afterany`): shots on every bed
    /// array (and, when throttled, on the shot array before it, so `%K`
    /// holds across arrays); the report on every shot array.
    fn depends_on(&self, scripts: &[Submitted], i: usize) -> Vec<usize> {
        let before = |what: Part| (0..i).filter(move |&j| scripts[j].what == what);
        match scripts[i].what {
            Part::Shots => {
                let mut d: Vec<usize> = before(Part::Beds).collect();
                if self.max_parallel.is_some()
                    && let Some(p) = before(Part::Shots).next_back()
                {
                    d.push(p);
                }
                d
            }
            Part::Report => before(Part::Shots).collect(),
            Part::Beds => Vec::new(),
        }
    }

    /// The sbatch command lines of the scripts, for a person to run by hand.
    pub fn commands(&self, scripts: &[Submitted]) -> Vec<String> {
        (0..scripts.len())
            .map(|i| {
                let deps: Vec<String> = self
                    .depends_on(scripts, i)
                    .iter()
                    .map(|j| format!("$J{j}"))
                    .collect();
                let dep = if deps.is_empty() {
                    String::new()
                } else {
                    format!(" --dependency=afterany:{}", deps.join(":"))
                };
                format!(
                    "J{i}=$(sbatch --parsable{dep} {})",
                    sh(&scripts[i].script.display().to_string())
                )
            })
            .collect()
    }

    fn sbatch(&self, script: &Path, deps: &[String]) -> Result<String, ExecError> {
        let mut c = Command::new("sbatch");
        c.arg("--parsable");
        if !deps.is_empty() {
            c.arg(format!("--dependency=afterany:{}", deps.join(":")));
        }
        c.arg(script);
        if let Some(d) = script.parent() {
            c.current_dir(d);
        }
        let o = c.output().map_err(|e| {
            slurm_err(format!(
                "cannot run sbatch ({e}): is Slurm installed here, and is this a node that may submit jobs?"
            ))
        })?;
        if !o.status.success() {
            return Err(slurm_err(format!(
                "sbatch {} failed: {}",
                script.display(),
                String::from_utf8_lossy(&o.stderr).trim()
            )));
        }
        let out = String::from_utf8_lossy(&o.stdout);
        let id = out.trim().split(';').next().unwrap_or("").to_string();
        if id.is_empty() || !id.chars().all(|c| c.is_ascii_digit()) {
            return Err(slurm_err(format!(
                "sbatch {} printed no job id: {out:?}",
                script.display()
            )));
        }
        Ok(id)
    }
}

impl Executor for Slurm {
    /// Write the scripts and, unless a dry run, submit them in order with
    /// their dependencies. A failed submission cancels what it submitted.
    fn execute(&self, job: &Job) -> Result<Executed, ExecError> {
        let mut scripts = self.write_scripts(job)?;
        if self.submit {
            for i in 0..scripts.len() {
                let deps: Vec<String> = self
                    .depends_on(&scripts, i)
                    .iter()
                    .filter_map(|&j| scripts[j].job_id.clone())
                    .collect();
                match self.sbatch(&scripts[i].script, &deps) {
                    Ok(id) => scripts[i].job_id = Some(id),
                    Err(e) => {
                        let ids: Vec<String> =
                            scripts.iter().filter_map(|s| s.job_id.clone()).collect();
                        if !ids.is_empty() {
                            let _ = Command::new("scancel").args(&ids).status();
                        }
                        return Err(ExecError::Job(format!(
                            "{e}{}",
                            if ids.is_empty() {
                                String::new()
                            } else {
                                format!(
                                    " (cancelled the jobs submitted before it: {})",
                                    ids.join(" ")
                                )
                            }
                        )));
                    }
                }
            }
            let rec = SlurmRecord {
                submitted_unix: store::now_unix(),
                scripts: scripts.clone(),
            };
            let json =
                serde_json::to_string_pretty(&rec).map_err(|e| ExecError::Job(e.to_string()))?;
            store::write_atomic(&SlurmRecord::path(&job.job_dir()), json.as_bytes())?;
            super::summarise::log_line(
                &job.dir,
                &format!(
                    "sweep {} submitted to Slurm (job {}): {}",
                    job.name,
                    job.id,
                    scripts
                        .iter()
                        .map(|s| format!("{} {}", s.what, s.job_id.as_deref().unwrap_or("?")))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            );
        }
        Ok(Executed {
            errors: Vec::new(),
            submitted: scripts,
        })
    }
}

/// A line of `squeue` for one job or array task.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Eq)]
pub struct QueueEntry {
    /// `123` or `123_4` (array task).
    pub id: String,
    pub state: String,
    pub reason: String,
}

/// What Slurm knows of the jobs `ids` now (`squeue`, array tasks one by
/// one). Jobs that ended are not listed.
pub fn queue(ids: &[String]) -> Result<Vec<QueueEntry>, String> {
    if ids.is_empty() {
        return Ok(Vec::new());
    }
    let o = Command::new("squeue")
        .args(["-h", "-r", "-o", "%i|%T|%r", "-j"])
        .arg(ids.join(","))
        .output()
        .map_err(|e| format!("cannot run squeue: {e}"))?;
    let err = String::from_utf8_lossy(&o.stderr);
    // squeue fails for ids it no longer knows ("Invalid job id specified").
    if !o.status.success() && !err.contains("Invalid job id") {
        return Err(format!("squeue: {}", err.trim()));
    }
    Ok(String::from_utf8_lossy(&o.stdout)
        .lines()
        .filter_map(|l| {
            let mut f = l.split('|');
            Some(QueueEntry {
                id: f.next()?.trim().to_string(),
                state: f.next()?.trim().to_string(),
                reason: f.next().unwrap_or("").trim().to_string(),
            })
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arrays_are_cut_below_the_max_array_size() {
        assert_eq!(chunks(0, 0, 1001), vec![]);
        assert_eq!(chunks(3, 5, 1001), vec![(3, 5)]);
        assert_eq!(chunks(2, 7, 3), vec![(2, 3), (5, 3), (8, 1)]);
        assert_eq!(chunks(0, 6, 3), vec![(0, 3), (3, 3)]);
    }

    fn script(what: Part) -> Submitted {
        Submitted {
            what,
            script: PathBuf::from(format!("{what}.sbatch")),
            offset: 0,
            count: 1,
            job_id: None,
        }
    }

    #[test]
    fn shots_wait_for_beds_and_the_report_for_shots() {
        let s = [
            script(Part::Beds),
            script(Part::Shots),
            script(Part::Shots),
            script(Part::Report),
        ];
        let free = Slurm::default();
        assert_eq!(free.depends_on(&s, 0), Vec::<usize>::new());
        assert_eq!(free.depends_on(&s, 1), vec![0]);
        assert_eq!(free.depends_on(&s, 2), vec![0]);
        assert_eq!(free.depends_on(&s, 3), vec![1, 2]);
        // Throttled: a shot array also waits for the one before it.
        let k = Slurm {
            max_parallel: Some(2),
            ..Slurm::default()
        };
        assert_eq!(k.depends_on(&s, 2), vec![0, 1]);
        // No beds to settle: the shots wait for nothing.
        let s = [script(Part::Shots), script(Part::Report)];
        assert_eq!(free.depends_on(&s, 0), Vec::<usize>::new());
        assert_eq!(free.depends_on(&s, 1), vec![0]);
    }

    #[test]
    fn shell_quoting() {
        assert_eq!(sh("/a b/c"), "'/a b/c'");
        assert_eq!(sh("it's"), r"'it'\''s'");
    }
}
