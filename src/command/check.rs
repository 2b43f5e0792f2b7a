//! `cannonball check`: the preflight of a scenario, and of every run of its
//! sweep.

use std::collections::HashSet;
use std::path::Path;

use super::load_base;
use crate::console::{Console, Failure, Outcome, say};
use crate::exec::{self, Allow};
use crate::plan;

/// Print the base scene's preflight table (or its JSON) and a line per run
/// of the sweep; exit 2 when a run would be refused.
pub fn check(path: &Path, sets: &[String], json: bool, con: &mut Console) -> Outcome {
    let t0 = std::time::Instant::now();
    let sc = load_base(path, sets)?;
    let base = exec::preflight_of(&sc.params);
    if json {
        say!(
            con,
            "{}",
            serde_json::to_string_pretty(&base).expect("json")
        );
    } else {
        say!(con, "{}: {}", path.display(), sc.params.name);
        say!(con, "{base}");
    }
    let mut refused = !Allow::default().refusals(&base).is_empty();
    if sc.sweep.is_some() {
        let plan = plan::expand(&sc).map_err(Failure::refused)?;
        if !json {
            say!(con, "\nruns of the sweep ({}):", plan.runs.len());
        }
        let mut seen = HashSet::new();
        for r in &plan.runs {
            if !seen.insert(&r.run_id) {
                continue;
            }
            let pf = exec::preflight_of(&r.params);
            refused |= !Allow::default().refusals(&pf).is_empty();
            if !json {
                let vals: Vec<String> = r
                    .values
                    .iter()
                    .map(|(k, v)| format!("{k}={}", plan::value_text(v)))
                    .collect();
                say!(
                    con,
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
        say!(con, "checked in {:.3} s", t0.elapsed().as_secs_f64());
    }
    Ok(if refused { 2 } else { 0 })
}
