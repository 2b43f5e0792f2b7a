//! `cannonball run`: one simulation of a scenario's base parameters.

use std::path::PathBuf;

use indicatif::{ProgressBar, ProgressStyle};

use super::load_base;
use crate::console::{Console, Failure, Outcome, say, tell};
use crate::engine::preflight::Verdict;
use crate::exec::{self, Allow};
use crate::store;

/// What `cannonball run` was asked.
#[derive(Debug, Clone, Default)]
pub struct RunRequest {
    pub scenario: PathBuf,
    pub sets: Vec<String>,
    /// The run's folder (default `reports/<name>/runs/<run-id>/`).
    pub out: Option<PathBuf>,
    /// Threads inside the run (default: all cores).
    pub threads: Option<usize>,
    pub allow: Allow,
    /// Draw a spinner (else a progress line every 0.1 s of simulated time).
    pub tty: bool,
}

/// Run it unless the preflight refuses it or the folder holds it already;
/// exit 1 when it does not end `done`.
pub fn run(req: &RunRequest, con: &mut Console) -> Outcome {
    let path = &req.scenario;
    let sc = load_base(path, &req.sets)?;
    let pf = exec::preflight_of(&sc.params);
    let no = req.allow.refusals(&pf);
    if !no.is_empty() {
        let mut m = format!(
            "{}: refused before running (see `cannonball check`):",
            path.display()
        );
        for r in &no {
            m += &format!("\n  - {r}");
        }
        return Err(Failure::refused(m));
    }
    if pf.verdict == Verdict::Inaccurate {
        for f in &pf.findings {
            tell!(con, "warning: {}", f.text);
        }
    }
    if let Some(n) = req.threads {
        let _ = rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global();
    }
    let p = sc.params;
    let dest = req
        .out
        .clone()
        .unwrap_or_else(|| exec::default_run_dir(&PathBuf::from("reports"), &p));
    if dest.join("meta.json").exists() {
        tell!(
            con,
            "{} already holds this run (id {}); it is never overwritten. Remove the folder to run it again.",
            dest.display(),
            store::run_id(&p)
        );
        return Ok(0);
    }
    let bar = req.tty.then(|| {
        let b = ProgressBar::new_spinner();
        b.set_style(ProgressStyle::with_template("{spinner} {msg} [{elapsed}]").expect("template"));
        b
    });
    let mut last = -1.0f64;
    let res = {
        let mut progress = |phase: crate::engine::Phase, t: f64| {
            if let Some(b) = &bar {
                b.set_message(format!("{} t = {:.3} s", phase.name(), t));
                b.tick();
            } else if t - last >= 0.1 || t < last {
                tell!(con, "{} t = {:.3} s", phase.name(), t);
                last = t;
            }
        };
        exec::run_to_dir(&p, &dest, &mut progress)
    };
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let m = res.map_err(Failure::failed)?;
    say!(
        con,
        "{}: {} ({}) after {} steps, {:.1} s wall, {:.3e} particle-steps/s",
        dest.display(),
        m.status.name(),
        m.detail,
        m.steps,
        m.wall_time_s,
        m.particle_steps_per_second
    );
    if m.settled == Some(false) {
        say!(
            con,
            "warning: the bed never settled (its settle ended {}); the run is flagged",
            m.settle.as_ref().map_or("?", |o| o.reason.name())
        );
    }
    Ok(if m.status == store::Status::Done {
        0
    } else {
        1
    })
}
