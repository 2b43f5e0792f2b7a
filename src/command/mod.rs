//! One function per `cannonball` command: what the binary calls once it
//! has parsed the arguments. Each writes to a [`Console`] and returns its
//! exit code or the [`Failure`] the binary prints; the decisions (what the
//! preflight refuses, what a sweep stores, where it runs) live in the
//! layers below, where tests reach them.

mod check;
mod run;
mod sweep;
mod task;

pub use check::check;
pub use run::{RunRequest, run};
pub use sweep::{summary_and_report, sweep};
pub use task::{TaskRequest, task};

use std::path::{Path, PathBuf};

use crate::bench::BenchRequest;
use crate::console::{Console, Failure, Outcome, say};
use crate::engine::preflight;
use crate::{exec, report, scenario};

/// A scenario's base parameters with `integrator.dt_limit_fraction`
/// applied.
pub fn load_base(path: &Path, sets: &[String]) -> Result<scenario::Scenario, Failure> {
    let mut sc = scenario::load(path, sets).map_err(Failure::refused)?;
    preflight::resolve_dt(&mut sc.params).map_err(|why| {
        Failure::refused(format!(
            "{}: integrator.dt_limit_fraction is invalid: {why}",
            path.display()
        ))
    })?;
    Ok(sc)
}

/// `cannonball report DIR`: rebuild a sweep's page from its stored runs.
pub fn report(dir: &Path, con: &mut Console) -> Outcome {
    let p = report::build_report(dir).map_err(Failure::failed)?;
    say!(con, "{}", p.display());
    Ok(0)
}

/// `cannonball compare A B`: two sweeps on one page.
pub fn compare(a: &Path, b: &Path, out: Option<PathBuf>, con: &mut Console) -> Outcome {
    let out = out.unwrap_or_else(|| report::compare::default_out(a, b));
    let p = report::compare::build_compare(a, b, &out).map_err(Failure::failed)?;
    say!(con, "{}", p.display());
    Ok(0)
}

/// `cannonball status DIR`: where a sweep stands.
pub fn status(dir: &Path, json: bool, con: &mut Console) -> Outcome {
    let s = exec::status(dir).map_err(Failure::refused)?;
    if json {
        say!(con, "{}", serde_json::to_string_pretty(&s).expect("json"));
    } else {
        con.put(format_args!("{}", s.text()));
    }
    Ok(0)
}

/// `cannonball rerun RUN_DIR`: recompute a stored run; exit 1 when its
/// series differs from the stored one.
pub fn rerun(dir: &Path, con: &mut Console) -> Outcome {
    let r = exec::rerun(dir).map_err(Failure::refused)?;
    say!(
        con,
        "{}: rerun of {} -> status {} (stored {}); series bit-identical: {}",
        dir.display(),
        r.run_id,
        r.status.name(),
        r.stored_status.map_or("none", |s| s.name()),
        if r.identical { "yes" } else { "NO" }
    );
    for d in &r.differences {
        say!(con, "  differs: {d}");
    }
    Ok(if r.identical { 0 } else { 1 })
}

/// `cannonball bench`: time the engine on the paper scene.
pub fn bench(req: &BenchRequest, json: bool, con: &mut Console) -> Outcome {
    let r = crate::bench::run_request(req).map_err(Failure::refused)?;
    crate::bench::remember(&r);
    if json {
        say!(con, "{}", serde_json::to_string(&r).expect("json"));
    } else {
        con.put(format_args!("{r}"));
    }
    Ok(0)
}
