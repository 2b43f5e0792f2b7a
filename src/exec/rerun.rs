//! `cannonball rerun`: recompute a stored run from its `config.toml` and
//! check the new series against the stored one bit for bit.

use std::path::Path;

use crate::engine;
use crate::scenario::Params;
use crate::store::{self, Status, StoreError};

use super::ExecError;
use super::run::bed_from_file;

/// The outcome of `cannonball rerun`.
#[derive(Debug, Clone)]
pub struct Rerun {
    pub run_id: String,
    pub stored_status: Option<Status>,
    pub status: Status,
    pub identical: bool,
    /// Columns (or shapes) that differ.
    pub differences: Vec<String>,
}

/// Recompute the run stored at `dir` from its `config.toml` (seed included)
/// and compare the new series with the stored `series.parquet` bit for bit.
pub fn rerun(dir: &Path) -> Result<Rerun, ExecError> {
    let cfg = dir.join("config.toml");
    let text =
        std::fs::read_to_string(&cfg).map_err(|e| ExecError::Store(store::io_err(&cfg)(e)))?;
    let p: Params = toml::from_str(&text)
        .map_err(|e| ExecError::Store(StoreError::Other(format!("{}: {e}", cfg.display()))))?;
    let stored = crate::store::stored_meta(dir);
    let mut sink = engine::run::Collect::default();
    let bed = bed_from_file(&p)?;
    let (status, samples, has_ball) = match engine::simulate(&p, bed, &mut sink) {
        Ok((o, _, w)) => {
            let last = o.shot.as_ref().or(o.settle.as_ref());
            (
                last.map_or(Status::Done, Status::from_outcome),
                sink.samples,
                !w.large.is_empty(),
            )
        }
        Err(_) => (Status::Failed, Vec::new(), false),
    };
    let mut differences = Vec::new();
    let series = dir.join("series.parquet");
    if series.exists() {
        let old = store::read_parquet(&series)?;
        let new = store::series_frame(&samples, has_ball).map_err(|source| StoreError::Polars {
            path: series.display().to_string(),
            source,
        })?;
        differences = frame_differences(&old, &new);
    } else if status != Status::Failed {
        differences.push("no stored series.parquet".into());
    }
    if let Some(m) = &stored
        && m.status != status
    {
        differences.push(format!("status {} → {}", m.status.name(), status.name()));
    }
    Ok(Rerun {
        run_id: store::run_id(&p),
        stored_status: stored.map(|m| m.status),
        status,
        identical: differences.is_empty(),
        differences,
    })
}

/// Columns of two frames that are not bit-identical.
pub fn frame_differences(
    a: &polars::prelude::DataFrame,
    b: &polars::prelude::DataFrame,
) -> Vec<String> {
    let mut out = Vec::new();
    if a.height() != b.height() {
        out.push(format!("rows {} vs {}", a.height(), b.height()));
    }
    let names_a: Vec<String> = a.get_column_names().iter().map(|s| s.to_string()).collect();
    let names_b: Vec<String> = b.get_column_names().iter().map(|s| s.to_string()).collect();
    if names_a != names_b {
        out.push(format!("columns {names_a:?} vs {names_b:?}"));
        return out;
    }
    if !out.is_empty() {
        return out;
    }
    for n in &names_a {
        let (ca, cb) = (
            a.column(n).map(|c| c.as_materialized_series().clone()),
            b.column(n).map(|c| c.as_materialized_series().clone()),
        );
        let (Ok(sa), Ok(sb)) = (ca, cb) else {
            out.push(n.clone());
            continue;
        };
        let same = match (sa.f64(), sb.f64()) {
            (Ok(fa), Ok(fb)) => fa
                .iter()
                .zip(fb.iter())
                .all(|(x, y)| x.map(f64::to_bits) == y.map(f64::to_bits)),
            _ => sa.equals_missing(&sb),
        };
        if !same {
            out.push(n.clone());
        }
    }
    out
}
