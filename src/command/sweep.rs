//! `cannonball sweep`: a scenario's plan under a request (see
//! [`exec::submit`]), then its summary and report.

use std::path::Path;

use crate::console::{Console, Failure, Outcome, say, tell};
use crate::exec::{self, Submission, SweepRequest, SweepSummary};
use crate::{plan, report, scenario};

/// Expand the scenario, submit its plan; exit 1 when a run did not end
/// `done`.
pub fn sweep(path: &Path, sets: &[String], req: SweepRequest, con: &mut Console) -> Outcome {
    req.validate()?;
    let plan = scenario::load(path, sets)
        .and_then(|sc| plan::expand(&sc))
        .map_err(Failure::refused)?;
    let dir = req.root.join(&plan.name);
    match exec::submit(path, &plan, req, con)? {
        Submission::DryRun | Submission::Submitted => Ok(0),
        Submission::Ran(s) => Ok(summary_and_report(&plan.name, &s, &dir, con)),
    }
}

/// Print a sweep's summary and build its report; 1 when a run is not done.
pub fn summary_and_report(name: &str, s: &SweepSummary, dir: &Path, con: &mut Console) -> u8 {
    let st: Vec<String> = s
        .by_status
        .iter()
        .map(|(k, v)| format!("{k} {v}"))
        .collect();
    say!(
        con,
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
        say!(con, "  {id}: {status} ({detail})");
    }
    match report::build_report(dir) {
        Ok(page) => say!(con, "report: {}", page.display()),
        Err(e) => tell!(con, "warning: the report could not be built: {e}"),
    }
    if s.ok() {
        0
    } else {
        say!(
            con,
            "{} run(s) did not finish as done; see {}",
            s.problems.len() + s.not_started,
            dir.join("sweep.log").display()
        );
        1
    }
}
