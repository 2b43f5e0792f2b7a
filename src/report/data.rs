//! Loading a sweep folder and aggregating its runs with polars.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use polars::prelude::*;
use serde_json::Value;

use super::ReportError;
use crate::analysis::drag::DragStatus;
use crate::engine::StopReason;
use crate::scenario::Params;
use crate::store::schema::{self, Meta, Metric, Observable, SweepRecord};
use crate::store::{GitState, Status, read_parquet};

/// Observables drawn on log axes, by name: aggregated also as geometric
/// mean and geometric std (the statistics of ln x), which stay positive.
fn log_observables() -> impl Iterator<Item = &'static str> {
    Observable::ALL
        .into_iter()
        .filter(|o| o.log_axis())
        .map(Observable::name)
}

/// Observables aggregated per point and time, by name: the schema's list.
fn observables() -> impl Iterator<Item = &'static str> {
    Observable::ALL.into_iter().map(Observable::name)
}

/// Per-run metrics summarised per point, by name: the schema's list.
fn metrics() -> impl Iterator<Item = &'static str> {
    Metric::ALL.into_iter().map(Metric::name)
}

/// The bed counts as settled once the total kinetic energy stays below this
/// fraction of its peak in the shot (`bed_settle_time`).
pub const SETTLE_FRACTION: f64 = 1e-4;

/// One sweep axis from `sweep.json`.
#[derive(Debug, Clone, Default)]
pub struct Axis {
    pub key: String,
    pub values: Vec<Value>,
    /// The keys zipped with this one (itself included); empty when alone.
    pub zip_group: Vec<String>,
}

/// What the page says about the sweep: `sweep.json` when it is there.
#[derive(Debug, Clone, Default)]
pub struct SweepInfo {
    pub name: String,
    pub description: String,
    pub axes: Vec<Axis>,
    pub repetitions: usize,
    /// The base parameters (defaults when sweep.json is absent).
    pub base: Params,
    pub provenance: BTreeMap<String, String>,
    /// `sweep.json` itself; `None` when the folder has none.
    pub record: Option<SweepRecord>,
}

/// What is stored for a planned run.
#[derive(Debug, Clone, PartialEq)]
pub enum RunState {
    /// No `meta.json` (not run yet, or killed before it was stored).
    Missing,
    /// A `meta.json` that does not match the schema (the error).
    Unreadable(String),
    Stored(Status),
}

/// One row of `plan.csv` joined with what is on disk for it.
#[derive(Debug, Clone)]
pub struct RunInfo {
    pub run_id: String,
    pub point: usize,
    pub repetition: usize,
    pub seed: u64,
    /// (axis column, value text) in plan.csv order.
    pub axis_values: Vec<(String, String)>,
    pub state: RunState,
    pub meta: Option<Meta>,
    /// The run's own resolved parameters (`config.toml`), else the base.
    pub params: Params,
    /// The rule that stopped the run's last phase (none when nothing is stored).
    pub stop_reason: Option<StopReason>,
    pub detail: String,
    pub wall_time_s: Option<f64>,
    /// Shot outcome time [s] and its rule.
    pub shot_time: Option<f64>,
    pub shot_reason: Option<StopReason>,
    pub folder: PathBuf,
    pub has_series: bool,
    /// `trajectory.xyz`, when the run recorded frames.
    pub trajectory: Option<PathBuf>,
}

impl RunInfo {
    /// Stored with status done.
    pub fn done(&self) -> bool {
        self.state == RunState::Stored(Status::Done)
    }
    /// done | escaped | time_limit | unstable | failed | missing | unreadable
    pub fn status_name(&self) -> &'static str {
        match &self.state {
            RunState::Missing => "missing",
            RunState::Unreadable(_) => "unreadable",
            RunState::Stored(s) => s.name(),
        }
    }
    /// The shot's stop rule, else the last phase's, by name ("" when
    /// nothing is stored).
    pub fn reason_name(&self) -> &'static str {
        self.shot_reason
            .or(self.stop_reason)
            .map_or("", StopReason::name)
    }
    /// Sampling interval of the run's series [s].
    pub fn sample_every(&self) -> f64 {
        self.params.output.sample_every
    }
    /// Side of the run's box [m].
    pub fn box_side(&self) -> f64 {
        self.params.container.side
    }
}

/// A sweep point: its index and axis values.
#[derive(Debug, Clone)]
pub struct Point {
    pub point: usize,
    pub axis_values: Vec<(String, String)>,
}

impl Point {
    /// Legend text, e.g. `bead.gamma = 150`.
    pub fn label(&self) -> String {
        if self.axis_values.is_empty() {
            return format!("point {}", self.point);
        }
        self.axis_values
            .iter()
            .map(|(k, v)| format!("{k} = {}", legend_value(v)))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// A swept value as a legend, a panel title or a point's label prints it:
/// as the sweep wrote it, or, for a number a generated axis computed (a
/// `logspace` or `linspace` value: more than 10 significant digits, e.g.
/// 0.4361026750842235), to 4 significant digits (0.4361). Tables keep the
/// value as stored.
pub fn legend_value(text: &str) -> String {
    let Ok(x) = text.parse::<f64>() else {
        return text.to_string();
    };
    let mantissa = text.split(['e', 'E']).next().unwrap_or("");
    let digits: String = mantissa.chars().filter(char::is_ascii_digit).collect();
    let significant = digits.trim_start_matches('0').trim_end_matches('0').len();
    if significant <= 10 || !x.is_finite() || x == 0.0 {
        return text.to_string();
    }
    let e = x.abs().log10().floor() as i32;
    if (-4..6).contains(&e) {
        let s = format!("{:.*}", (3 - e).max(0) as usize, x);
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    } else {
        format!("{x:.3e}")
    }
}

/// Shot-phase series of one run, extracted to plain vectors.
#[derive(Debug, Clone, Default)]
pub struct RunSeries {
    /// Sample index: round(t / sample interval of the run).
    pub idx: Vec<i64>,
    /// The time of the index (idx · sample interval) [s].
    pub t_bin: Vec<f64>,
    pub t: Vec<f64>,
    pub cols: BTreeMap<&'static str, Vec<Option<f64>>>,
    /// Maximum overlap ratio over the whole run (all phases).
    pub max_overlap_all: Option<f64>,
}

/// Everything loaded from a sweep folder.
#[derive(Debug, Clone)]
pub struct SweepData {
    pub dir: PathBuf,
    pub info: SweepInfo,
    pub axis_columns: Vec<String>,
    pub runs: Vec<RunInfo>,
    pub points: Vec<Point>,
    /// Series of runs with status done, keyed by index into `runs`.
    pub series: BTreeMap<usize, RunSeries>,
    /// Problems met while loading (unreadable files), shown on the page.
    pub warnings: Vec<String>,
}

impl SweepData {
    /// The git checkouts the runs ran in: (short commit or "none recorded",
    /// number of stored runs), most runs first.
    pub fn commits(&self) -> Vec<(String, usize)> {
        let mut m: BTreeMap<String, usize> = BTreeMap::new();
        for r in &self.runs {
            if let Some(meta) = &r.meta {
                let k = meta
                    .git
                    .as_ref()
                    .map_or_else(|| "none recorded".to_string(), GitState::short);
                *m.entry(k).or_default() += 1;
            }
        }
        let mut v: Vec<(String, usize)> = m.into_iter().collect();
        v.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
        v
    }
}

/// Text of a JSON value for tables and legends.
pub fn value_text(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        o => o.to_string(),
    }
}

/// `sweep.json` through the schema. Absent: defaults and a warning; present
/// but not matching the schema: an error naming the file, line and column.
pub fn read_sweep_info(dir: &Path, warnings: &mut Vec<String>) -> Result<SweepInfo, ReportError> {
    let dir_name = dir
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or("sweep")
        .to_string();
    if !dir.join("sweep.json").exists() {
        warnings.push(format!(
            "{}: not found; base parameters and axes unknown (shown as defaults)",
            dir.join("sweep.json").display()
        ));
        return Ok(SweepInfo {
            name: dir_name,
            ..Default::default()
        });
    }
    let r = schema::read_sweep(dir).map_err(|e| ReportError::Other(e.to_string()))?;
    Ok(SweepInfo {
        name: if r.name.is_empty() {
            dir_name
        } else {
            r.name.clone()
        },
        description: if r.description.is_empty() {
            r.base.description.clone()
        } else {
            r.description.clone()
        },
        axes: r
            .axes
            .iter()
            .map(|a| Axis {
                key: a.key.clone(),
                values: a.values.clone(),
                zip_group: a.zip_group.clone().unwrap_or_default(),
            })
            .collect(),
        repetitions: r.repetitions as usize,
        base: r.base.clone(),
        provenance: r.provenance.clone(),
        record: Some(r),
    })
}

fn f64_col(df: &DataFrame, name: &str) -> Option<Vec<Option<f64>>> {
    let c = df.column(name).ok()?;
    let c = c.cast(&DataType::Float64).ok()?;
    let a = c.f64().ok()?;
    Some((0..a.len()).map(|i| a.get(i)).collect())
}

/// Load the series of one run sampled every `sample_every` seconds: shot
/// phase only, aligned on the sample index.
pub fn load_run_series(path: &Path, sample_every: f64) -> Result<RunSeries, ReportError> {
    let df = read_parquet(path)?;
    let phase: Vec<Option<String>> = df
        .column("phase")
        .map_err(ReportError::polars(path))?
        .str()
        .map(|a| (0..a.len()).map(|i| a.get(i).map(str::to_string)).collect())
        .map_err(ReportError::polars(path))?;
    let t = f64_col(&df, "t")
        .ok_or_else(|| ReportError::Other(format!("{}: no column t", path.display())))?;
    let all: BTreeMap<&'static str, Vec<Option<f64>>> = observables()
        .filter_map(|n| f64_col(&df, n).map(|v| (n, v)))
        .collect();
    let max_overlap_all = all
        .get(Observable::MaxOverlapRatio.name())
        .and_then(|v| v.iter().flatten().copied().reduce(f64::max));
    let mut rs = RunSeries {
        max_overlap_all,
        ..Default::default()
    };
    for n in observables() {
        rs.cols.insert(n, Vec::new());
    }
    for i in 0..phase.len() {
        if phase[i].as_deref() != Some("shot") {
            continue;
        }
        let Some(ti) = t[i] else { continue };
        let k = (ti / sample_every).round() as i64;
        rs.idx.push(k);
        rs.t_bin.push(k as f64 * sample_every);
        rs.t.push(ti);
        for n in observables() {
            let v = all.get(n).and_then(|c| c[i]).filter(|x| x.is_finite());
            rs.cols.get_mut(n).unwrap().push(v);
        }
    }
    Ok(rs)
}

/// Load a sweep folder: sweep.json, plan.csv, each run's meta.json,
/// config.toml and series, all through the store's schema.
pub fn load(dir: &Path) -> Result<SweepData, ReportError> {
    let mut warnings = Vec::new();
    let info = read_sweep_info(dir, &mut warnings)?;
    let plan = schema::read_plan(dir).map_err(|e| match e {
        schema::SchemaError::Io { path, source } => {
            ReportError::Other(format!("{path}: {source} (not a sweep folder?)"))
        }
        e => ReportError::Other(e.to_string()),
    })?;
    let axis_columns = plan.axes.clone();
    let mut runs = Vec::new();
    let mut series = BTreeMap::new();
    for row in &plan.rows {
        let folder = dir.join("runs").join(&row.run_id);
        let (state, meta) = if !folder.join("meta.json").exists() {
            (RunState::Missing, None)
        } else {
            match schema::read_meta(&folder) {
                Ok(m) => (RunState::Stored(m.status), Some(m)),
                Err(e) => {
                    warnings.push(e.to_string());
                    (RunState::Unreadable(e.to_string()), None)
                }
            }
        };
        let params = if folder.join("config.toml").exists() {
            schema::read_config(&folder).unwrap_or_else(|e| {
                warnings.push(format!("{e} (the base parameters are used instead)"));
                info.base.clone()
            })
        } else {
            info.base.clone()
        };
        let shot = meta.as_ref().and_then(|m| m.shot.as_ref());
        let sp = folder.join("series.parquet");
        let traj = folder.join("trajectory.xyz");
        let r = RunInfo {
            run_id: row.run_id.clone(),
            point: row.point,
            repetition: row.repetition as usize,
            seed: row.seed,
            axis_values: axis_columns
                .iter()
                .cloned()
                .zip(row.values.clone())
                .collect(),
            stop_reason: meta.as_ref().and_then(|m| m.stop_reason),
            detail: match (&meta, &state) {
                (Some(m), _) => m.detail.clone(),
                (None, RunState::Unreadable(e)) => e.clone(),
                _ => String::new(),
            },
            wall_time_s: meta.as_ref().map(|m| m.wall_time_s),
            shot_time: shot.map(|s| s.time),
            shot_reason: shot.map(|s| s.reason),
            has_series: sp.exists(),
            trajectory: traj.exists().then_some(traj),
            folder,
            state,
            meta,
            params,
        };
        if r.done() && r.has_series {
            match load_run_series(&sp, r.sample_every()) {
                Ok(s) => {
                    series.insert(runs.len(), s);
                }
                Err(e) => warnings.push(format!("run {}: {e}", r.run_id)),
            }
        }
        runs.push(r);
    }
    let mut points: BTreeMap<usize, Point> = BTreeMap::new();
    for r in &runs {
        points.entry(r.point).or_insert_with(|| Point {
            point: r.point,
            axis_values: r.axis_values.clone(),
        });
    }
    Ok(SweepData {
        dir: dir.to_path_buf(),
        info,
        axis_columns,
        runs,
        points: points.into_values().collect(),
        series,
        warnings,
    })
}

/// The time after which the total kinetic energy `ke` stays below
/// `fraction` of its peak: the first sample after the last one at or above
/// it. `None` when the last sample is still above (not settled in the run).
pub fn settle_time(t: &[f64], ke: &[Option<f64>], fraction: f64) -> Option<f64> {
    let peak = ke
        .iter()
        .flatten()
        .copied()
        .fold(f64::NEG_INFINITY, f64::max);
    if !peak.is_finite() || peak <= 0.0 {
        return None;
    }
    let thr = fraction * peak;
    let last_above = (0..t.len())
        .rev()
        .find(|&i| ke[i].is_some_and(|k| k >= thr))?;
    t.get(last_above + 1).copied()
}

/// Per-point, per-time statistics of one observable.
#[derive(Debug, Clone, Default)]
pub struct Band {
    pub t: Vec<f64>,
    pub mean: Vec<f64>,
    /// Sample std (ddof = 1); None where count < 2.
    pub std: Vec<Option<f64>>,
    pub count: Vec<u32>,
    /// Geometric mean exp(mean ln x) over the positive values (log-axis
    /// observables only, else empty); None where no value is positive.
    pub gmean: Vec<Option<f64>>,
    /// Geometric std exp(sample std of ln x, ddof = 1): the band is
    /// gmean ÷ gsd … gmean × gsd; None where fewer than 2 positive values.
    pub gsd: Vec<Option<f64>>,
}

/// (mean, sample std with ddof = 1, count) of a per-run metric over a point.
pub type MeanStdCount = (Option<f64>, Option<f64>, u32);

/// Aggregates of a sweep.
#[derive(Debug, Clone)]
pub struct Aggregates {
    /// Long frame: one row per (run, shot sample).
    pub long: DataFrame,
    /// Per point and sample index: mean/std/count of each observable.
    pub series: DataFrame,
    /// Per run metrics.
    pub runs: DataFrame,
    /// Per point mean/std/count of the per-run metrics.
    pub summary: DataFrame,
    /// (point, observable) → band, from `series`.
    pub bands: BTreeMap<(usize, String), Band>,
    /// (point, metric) → (mean, std, count), from `summary`.
    pub point_metrics: BTreeMap<(usize, String), MeanStdCount>,
    /// Common time span of the shot over all runs loaded [s].
    pub t_max: f64,
}

fn u32_vals(df: &DataFrame, n: &str) -> Vec<u32> {
    df.column(n)
        .ok()
        .and_then(|c| c.cast(&DataType::UInt32).ok())
        .map(|c| {
            c.u32()
                .map(|a| (0..a.len()).map(|i| a.get(i).unwrap_or(0)).collect())
                .unwrap_or_default()
        })
        .unwrap_or_default()
}

/// Build the frames and the per-point statistics.
pub fn aggregate(d: &SweepData) -> Result<Aggregates, ReportError> {
    let pe = |e: PolarsError| ReportError::Other(format!("aggregate: {e}"));
    // Long frame.
    let mut run_id = Vec::new();
    let mut point = Vec::new();
    let mut rep = Vec::new();
    let mut idx = Vec::new();
    let mut t = Vec::new();
    let mut t_bin = Vec::new();
    let mut obs: BTreeMap<&'static str, Vec<Option<f64>>> =
        observables().map(|n| (n, Vec::new())).collect();
    let mut axis_cols: Vec<Vec<String>> = vec![Vec::new(); d.axis_columns.len()];
    let mut t_max: f64 = 0.0;
    for (&ri, s) in &d.series {
        let r = &d.runs[ri];
        let n = s.idx.len();
        run_id.extend(std::iter::repeat_n(r.run_id.as_str(), n));
        point.extend(std::iter::repeat_n(r.point as u32, n));
        rep.extend(std::iter::repeat_n(r.repetition as u32, n));
        for (k, col) in axis_cols.iter_mut().enumerate() {
            let v = r
                .axis_values
                .get(k)
                .map(|x| x.1.clone())
                .unwrap_or_default();
            col.extend(std::iter::repeat_n(v, n));
        }
        idx.extend_from_slice(&s.idx);
        t.extend_from_slice(&s.t);
        t_bin.extend_from_slice(&s.t_bin);
        if let Some(&last) = s.t.last() {
            t_max = t_max.max(last);
        }
        for (&k, v) in &s.cols {
            obs.get_mut(k).unwrap().extend_from_slice(v);
        }
    }
    let h = run_id.len();
    let mut cols = id_columns(run_id, point, rep, &d.axis_columns, axis_cols);
    cols.push(Column::new("idx".into(), idx));
    cols.push(Column::new("t".into(), t));
    cols.push(Column::new("t_bin".into(), t_bin));
    for (&k, v) in &obs {
        cols.push(Column::new(k.into(), v.clone()));
    }
    let long = DataFrame::new(h, cols).map_err(pe)?;
    // ln of the log-axis observables (null where not positive), for the
    // geometric statistics (plain Rust: Polars' log needs another feature).
    let mut ln_cols = Vec::new();
    for k in log_observables() {
        let ln: Vec<Option<f64>> = obs[k]
            .iter()
            .map(|v| v.filter(|&x| x > 0.0).map(f64::ln))
            .collect();
        ln_cols.push(Column::new(format!("ln_{k}").into(), ln));
    }
    let agg_input = long.hstack(&ln_cols).map_err(pe)?;

    // Per point and time.
    let mut aggs = vec![col("t_bin").first().alias("t")];
    for k in observables() {
        aggs.push(col(k).mean().alias(format!("{k}_mean")));
        aggs.push(col(k).std(1).alias(format!("{k}_std")));
        aggs.push(
            col(k)
                .count()
                .cast(DataType::UInt32)
                .alias(format!("{k}_count")),
        );
    }
    for k in log_observables() {
        let ln = format!("ln_{k}");
        aggs.push(col(ln.as_str()).mean().alias(format!("{ln}_mean")));
        aggs.push(col(ln.as_str()).std(1).alias(format!("{ln}_std")));
        aggs.push(
            col(ln.as_str())
                .count()
                .cast(DataType::UInt32)
                .alias(format!("{ln}_count")),
        );
    }
    let mut series = agg_input
        .lazy()
        .group_by([col("point"), col("idx")])
        .agg(aggs)
        .sort(["point", "idx"], SortMultipleOptions::default())
        .collect()
        .map_err(pe)?;
    // Geometric mean and std from the statistics of ln x.
    for k in log_observables() {
        let m = f64_col(&series, &format!("ln_{k}_mean")).unwrap_or_default();
        let sd = f64_col(&series, &format!("ln_{k}_std")).unwrap_or_default();
        let c = u32_vals(&series, &format!("ln_{k}_count"));
        let gm: Vec<Option<f64>> = m.iter().map(|v| v.map(f64::exp)).collect();
        let gs: Vec<Option<f64>> = (0..sd.len())
            .map(|i| sd[i].filter(|_| c[i] >= 2).map(f64::exp))
            .collect();
        for n in [
            format!("ln_{k}_mean"),
            format!("ln_{k}_std"),
            format!("ln_{k}_count"),
        ] {
            let _ = series.drop_in_place(&n);
        }
        series
            .with_column(Column::new(format!("{k}_gmean").into(), gm))
            .map_err(pe)?;
        series
            .with_column(Column::new(format!("{k}_gsd").into(), gs))
            .map_err(pe)?;
    }
    let mut bands = BTreeMap::new();
    if series.height() > 0 {
        let pts = u32_vals(&series, "point");
        let ts = f64_col(&series, "t").unwrap_or_default();
        for k in observables() {
            let m = f64_col(&series, &format!("{k}_mean")).unwrap_or_default();
            let s = f64_col(&series, &format!("{k}_std")).unwrap_or_default();
            let c = u32_vals(&series, &format!("{k}_count"));
            let gm = f64_col(&series, &format!("{k}_gmean"));
            let gs = f64_col(&series, &format!("{k}_gsd"));
            for i in 0..pts.len() {
                let (Some(mi), Some(ti)) = (m[i], ts[i]) else {
                    continue;
                };
                let b: &mut Band = bands.entry((pts[i] as usize, k.to_string())).or_default();
                b.t.push(ti);
                b.mean.push(mi);
                b.std.push(if c[i] >= 2 { s[i] } else { None });
                b.count.push(c[i]);
                if let (Some(gm), Some(gs)) = (&gm, &gs) {
                    b.gmean.push(gm[i]);
                    b.gsd.push(gs[i]);
                }
            }
        }
    }

    // Per run metrics (plain Rust), then per point with polars.
    let mut m_run = Vec::new();
    let mut m_point = Vec::new();
    let mut m_rep = Vec::new();
    let mut m_status = Vec::new();
    let mut m_reason = Vec::new();
    let mut m_axis: Vec<Vec<String>> = vec![Vec::new(); d.axis_columns.len()];
    let mut mv: BTreeMap<&'static str, Vec<Option<f64>>> =
        metrics().map(|n| (n, Vec::new())).collect();
    for (ri, r) in d.runs.iter().enumerate() {
        m_run.push(r.run_id.clone());
        m_point.push(r.point as u32);
        m_rep.push(r.repetition as u32);
        m_status.push(r.status_name().to_string());
        m_reason.push(r.reason_name().to_string());
        for (k, col) in m_axis.iter_mut().enumerate() {
            col.push(
                r.axis_values
                    .get(k)
                    .map(|x| x.1.clone())
                    .unwrap_or_default(),
            );
        }
        let s = d.series.get(&ri);
        let get = |o: Observable| s.and_then(|s| s.cols.get(o.name()));
        let total: Option<Vec<Option<f64>>> = s.map(|s| {
            (0..s.idx.len())
                .map(|i| {
                    let a = s.cols[Observable::KineticEnergy.name()][i]?;
                    let b = s.cols[Observable::PotentialEnergy.name()][i].unwrap_or(0.0);
                    let c = s.cols[Observable::ElasticEnergy.name()][i].unwrap_or(0.0);
                    Some(a + b + c)
                })
                .collect()
        });
        let maxv =
            |o: Observable| get(o).and_then(|v| v.iter().flatten().copied().reduce(f64::max));
        let meanv = |o: Observable| {
            get(o).and_then(|v| {
                let x: Vec<f64> = v.iter().flatten().copied().collect();
                (!x.is_empty()).then(|| x.iter().sum::<f64>() / x.len() as f64)
            })
        };
        let done = s.is_some();
        let mut push = |m: Metric, x: Option<f64>| mv.get_mut(m.name()).unwrap().push(x);
        push(
            Metric::TimeToStabilisation,
            if done { r.shot_time } else { None },
        );
        push(
            Metric::BedSettleTime,
            s.and_then(|s| {
                settle_time(
                    &s.t,
                    &s.cols[Observable::KineticEnergy.name()],
                    SETTLE_FRACTION,
                )
            }),
        );
        push(Metric::MaxDepth, maxv(Observable::BallDepth));
        push(
            Metric::FinalKineticEnergy,
            get(Observable::KineticEnergy).and_then(|v| v.iter().rev().flatten().next().copied()),
        );
        push(
            Metric::EnergyDissipated,
            total.and_then(|e| {
                let a = e.iter().flatten().next()?;
                let b = e.iter().rev().flatten().next()?;
                Some(a - b)
            }),
        );
        push(Metric::MaxOverlapRatio, s.and_then(|s| s.max_overlap_all));
        push(Metric::MeanKineticEnergy, meanv(Observable::KineticEnergy));
        push(Metric::MeanBallSpeed, meanv(Observable::BallSpeed));
        let drag = r
            .meta
            .as_ref()
            .and_then(|m| m.drag.as_ref())
            .filter(|m| m.status == DragStatus::Fitted);
        push(Metric::DragK, drag.and_then(|m| m.k));
        push(Metric::DragD1, drag.and_then(|m| m.d1));
    }
    let n = m_run.len();
    let mut cols = id_columns(m_run, m_point, m_rep, &d.axis_columns, m_axis);
    cols.push(Column::new("status".into(), m_status));
    cols.push(Column::new("stop_rule".into(), m_reason));
    for (&k, v) in &mv {
        cols.push(Column::new(k.into(), v.clone()));
    }
    let runs = DataFrame::new(n, cols).map_err(pe)?;
    let mut aggs: Vec<Expr> = d
        .axis_columns
        .iter()
        .map(|k| col(k.as_str()).first())
        .collect();
    for k in metrics() {
        aggs.push(col(k).mean().alias(format!("{k}_mean")));
        aggs.push(col(k).std(1).alias(format!("{k}_std")));
        aggs.push(
            col(k)
                .count()
                .cast(DataType::UInt32)
                .alias(format!("{k}_count")),
        );
    }
    let summary = runs
        .clone()
        .lazy()
        .group_by([col("point")])
        .agg(aggs)
        .sort(["point"], SortMultipleOptions::default())
        .collect()
        .map_err(pe)?;
    let mut point_metrics = BTreeMap::new();
    let pts = u32_vals(&summary, "point");
    for k in metrics() {
        let m = f64_col(&summary, &format!("{k}_mean")).unwrap_or_default();
        let s = f64_col(&summary, &format!("{k}_std")).unwrap_or_default();
        let c = u32_vals(&summary, &format!("{k}_count"));
        for (i, &pt) in pts.iter().enumerate() {
            let cnt = c.get(i).copied().unwrap_or(0);
            point_metrics.insert(
                (pt as usize, k.to_string()),
                (
                    m.get(i).copied().flatten(),
                    if cnt >= 2 {
                        s.get(i).copied().flatten()
                    } else {
                        None
                    },
                    cnt,
                ),
            );
        }
    }
    Ok(Aggregates {
        long,
        series,
        runs,
        summary,
        bands,
        point_metrics,
        t_max,
    })
}

/// The identifying columns of a frame: run id, point, repetition, axis values.
fn id_columns<S: AsRef<str>>(
    run_id: Vec<S>,
    point: Vec<u32>,
    rep: Vec<u32>,
    axis_names: &[String],
    axis: Vec<Vec<String>>,
) -> Vec<Column> {
    let ids: Vec<&str> = run_id.iter().map(|s| s.as_ref()).collect();
    let mut cols = vec![
        Column::new("run_id".into(), ids),
        Column::new("point".into(), point),
        Column::new("repetition".into(), rep),
    ];
    for (k, c) in axis_names.iter().zip(axis) {
        cols.push(Column::new(k.as_str().into(), c));
    }
    cols
}

#[cfg(test)]
mod tests {
    use super::legend_value;

    #[test]
    fn a_legend_prints_a_written_value_as_written_and_a_computed_one_to_4_digits() {
        // As written: short decimals, integers, text, exponents.
        for v in [
            "0.9905",
            "150",
            "2e9",
            "2000000.0",
            "beeman",
            "0.0245437",
            "1e-5",
        ] {
            assert_eq!(legend_value(v), v);
        }
        // A logspace's values (convergence.toml's dt_limit_fraction).
        assert_eq!(legend_value("0.4361026750842235"), "0.4361");
        assert_eq!(legend_value("0.08292578398331537"), "0.08293");
        assert_eq!(legend_value("0.006879010880813614"), "0.006879");
        assert_eq!(legend_value("123.45678901234567"), "123.5");
        assert_eq!(legend_value("1.0000000000000002"), "1");
        assert_eq!(legend_value("3.3333333333333335e-7"), "3.333e-7");
        assert_eq!(legend_value("-0.33333333333333337"), "-0.3333");
    }
}
