//! Reports: the paper's figures from a sweep folder, as an HTML page of SVG
//! plots. [`build_report`] reads only what is stored; it simulates nothing.
//!
//! `data` loads a sweep folder, `chart` is the chart toolkit (and
//! `animate` the animation), `sections` the page's sections, one file
//! each, and `page` lays them out; `compare` sets two sweeps side by side.
//! The markup and prose of the pages are templates (`templates/`, through
//! `html`).

pub mod animate;
pub mod chart;
pub mod compare;
pub mod data;
mod html;
pub mod page;
pub mod sections;
pub mod stats;

use std::path::{Path, PathBuf};

use polars::prelude::*;

use crate::store::{StoreError, write_atomic, write_parquet};

/// Errors building a report.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("{path}: {source}")]
    Polars { path: String, source: PolarsError },
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{0}")]
    Other(String),
}

impl ReportError {
    pub(crate) fn polars(path: &Path) -> impl FnOnce(PolarsError) -> ReportError + '_ {
        move |source| ReportError::Polars {
            path: path.display().to_string(),
            source,
        }
    }
    pub(crate) fn io(path: &Path) -> impl FnOnce(std::io::Error) -> ReportError + '_ {
        move |source| ReportError::Io {
            path: path.display().to_string(),
            source,
        }
    }
}

/// Build `<dir>/index.html` (with `fig/*.svg`, `series.parquet`,
/// `summary.parquet`, `summary.csv`, `runs.csv`) from the runs stored in the
/// sweep folder `dir`. Returns the path of the page.
pub fn build_report(dir: &Path) -> Result<PathBuf, ReportError> {
    let d = data::load(dir)?;
    let mut agg = data::aggregate(&d)?;
    write_parquet(&dir.join("series.parquet"), &mut agg.series)?;
    write_parquet(&dir.join("series_runs.parquet"), &mut agg.long)?;
    write_parquet(&dir.join("summary.parquet"), &mut agg.summary)?;
    write_csv(&dir.join("summary.csv"), &mut agg.summary)?;
    write_csv(&dir.join("runs.csv"), &mut agg.runs)?;
    let sections = sections::render(&d, &agg)?;
    let html = page::render(&d, &agg, &sections)?;
    let out = dir.join("index.html");
    write_atomic(&out, html.as_bytes())?;
    Ok(out)
}

/// Escape text for HTML and SVG (element text and quoted attributes).
pub(crate) fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn write_csv(path: &Path, df: &mut DataFrame) -> Result<(), ReportError> {
    let mut buf = Vec::new();
    CsvWriter::new(&mut buf)
        .finish(df)
        .map_err(ReportError::polars(path))?;
    write_atomic(path, &buf)?;
    Ok(())
}
