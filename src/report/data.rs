//! Loading a sweep folder and aggregating its runs with polars.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use polars::prelude::*;
use serde_json::Value;

use super::ReportError;
use crate::store::read_parquet;

/// Sample interval of the stored series [s].
pub const SAMPLE_DT: f64 = 1e-3;

/// Observables aggregated per point and time.
pub const OBSERVABLES: [&str; 6] = [
    "kinetic_energy",
    "potential_energy",
    "elastic_energy",
    "max_overlap_ratio",
    "ball_speed",
    "ball_depth",
];

/// Per-run metrics summarised per point.
pub const METRICS: [&str; 7] = [
    "time_to_stabilisation",
    "max_depth",
    "final_kinetic_energy",
    "energy_dissipated",
    "max_overlap_ratio",
    "mean_kinetic_energy",
    "mean_ball_speed",
];

/// One sweep axis from `sweep.json`.
#[derive(Debug, Clone, Default)]
pub struct Axis {
    pub key: String,
    pub values: Vec<Value>,
    /// The keys zipped with this one (itself included); empty when alone.
    pub zip_group: Vec<String>,
}

/// The contents of `sweep.json`, with defaults for missing fields.
#[derive(Debug, Clone, Default)]
pub struct SweepInfo {
    pub name: String,
    pub description: String,
    pub axes: Vec<Axis>,
    pub repetitions: usize,
    pub base: Value,
    pub provenance: BTreeMap<String, String>,
    pub crate_version: String,
    pub git_commit: Option<String>,
    pub threads: Option<u64>,
    pub started_unix: Option<u64>,
    pub wall_time_s: Option<f64>,
}

/// One row of `plan.csv` joined with what is on disk for it.
#[derive(Debug, Clone)]
pub struct RunInfo {
    pub run_id: String,
    pub point: usize,
    pub repetition: usize,
    pub seed: String,
    /// (axis column, value text) in plan.csv order.
    pub axis_values: Vec<(String, String)>,
    /// done | escaped | time_limit | unstable | failed | missing
    pub status: String,
    pub stop_reason: String,
    pub detail: String,
    pub wall_time_s: Option<f64>,
    /// Shot outcome time [s] and its rule.
    pub shot_time: Option<f64>,
    pub shot_reason: Option<String>,
    pub folder: PathBuf,
    pub has_series: bool,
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
            .map(|(k, v)| format!("{k} = {v}"))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// Shot-phase series of one run, extracted to plain vectors.
#[derive(Debug, Clone, Default)]
pub struct RunSeries {
    pub idx: Vec<i64>,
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

fn s_field(v: &Value, k: &str) -> String {
    match v.get(k) {
        Some(Value::String(s)) => s.clone(),
        Some(Value::Null) | None => String::new(),
        Some(o) => o.to_string(),
    }
}

/// Text of a JSON value for tables and legends.
pub fn value_text(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        o => o.to_string(),
    }
}

/// Read `sweep.json` tolerantly.
pub fn read_sweep_info(dir: &Path) -> SweepInfo {
    let p = dir.join("sweep.json");
    let v: Value = std::fs::read_to_string(&p)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(Value::Null);
    let dir_name = dir
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or("sweep")
        .to_string();
    let base = v.get("base").cloned().unwrap_or(Value::Null);
    let mut name = s_field(&v, "name");
    if name.is_empty() {
        name = base
            .get("name")
            .and_then(Value::as_str)
            .map(str::to_string)
            .unwrap_or(dir_name);
    }
    let mut description = s_field(&v, "description");
    if description.is_empty() {
        description = base
            .get("description")
            .and_then(Value::as_str)
            .unwrap_or("")
            .to_string();
    }
    let axes = v
        .get("axes")
        .and_then(Value::as_array)
        .map(|a| {
            a.iter()
                .map(|x| Axis {
                    key: s_field(x, "key"),
                    values: x
                        .get("values")
                        .and_then(Value::as_array)
                        .cloned()
                        .unwrap_or_default(),
                    zip_group: x
                        .get("zip_group")
                        .and_then(Value::as_array)
                        .map(|g| {
                            g.iter()
                                .filter_map(Value::as_str)
                                .map(String::from)
                                .collect()
                        })
                        .unwrap_or_default(),
                })
                .collect()
        })
        .unwrap_or_default();
    let provenance = v
        .get("provenance")
        .and_then(Value::as_object)
        .map(|m| m.iter().map(|(k, x)| (k.clone(), value_text(x))).collect())
        .unwrap_or_default();
    let git = s_field(&v, "git_commit");
    SweepInfo {
        name,
        description,
        axes,
        repetitions: v.get("repetitions").and_then(Value::as_u64).unwrap_or(0) as usize,
        base,
        provenance,
        crate_version: s_field(&v, "crate_version"),
        git_commit: (!git.is_empty()).then_some(git),
        threads: v.get("threads").and_then(Value::as_u64),
        started_unix: v.get("started_unix").and_then(Value::as_u64),
        wall_time_s: v.get("wall_time_s").and_then(Value::as_f64),
    }
}

/// Split one CSV line (plan.csv: quoted fields allowed, `""` escapes).
fn split_csv(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut q = false;
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '"' if q && chars.peek() == Some(&'"') => {
                cur.push('"');
                chars.next();
            }
            '"' => q = !q,
            ',' if !q => out.push(std::mem::take(&mut cur)),
            c => cur.push(c),
        }
    }
    out.push(cur);
    out
}

fn f64_col(df: &DataFrame, name: &str) -> Option<Vec<Option<f64>>> {
    let c = df.column(name).ok()?;
    let c = c.cast(&DataType::Float64).ok()?;
    let a = c.f64().ok()?;
    Some((0..a.len()).map(|i| a.get(i)).collect())
}

/// Load the series of one run: shot phase only, aligned on the sample index.
pub fn load_run_series(path: &Path) -> Result<RunSeries, ReportError> {
    let df = read_parquet(path)?;
    let phase: Vec<Option<String>> = df
        .column("phase")
        .map_err(ReportError::polars(path))?
        .str()
        .map(|a| (0..a.len()).map(|i| a.get(i).map(str::to_string)).collect())
        .map_err(ReportError::polars(path))?;
    let t = f64_col(&df, "t")
        .ok_or_else(|| ReportError::Other(format!("{}: no column t", path.display())))?;
    let all: BTreeMap<&'static str, Vec<Option<f64>>> = OBSERVABLES
        .iter()
        .filter_map(|&n| f64_col(&df, n).map(|v| (n, v)))
        .collect();
    let max_overlap_all = all
        .get("max_overlap_ratio")
        .and_then(|v| v.iter().flatten().copied().reduce(f64::max));
    let mut rs = RunSeries {
        max_overlap_all,
        ..Default::default()
    };
    for &n in OBSERVABLES.iter() {
        rs.cols.insert(n, Vec::new());
    }
    for i in 0..phase.len() {
        if phase[i].as_deref() != Some("shot") {
            continue;
        }
        let Some(ti) = t[i] else { continue };
        rs.idx.push((ti / SAMPLE_DT).round() as i64);
        rs.t.push(ti);
        for &n in OBSERVABLES.iter() {
            let v = all.get(n).and_then(|c| c[i]).filter(|x| x.is_finite());
            rs.cols.get_mut(n).unwrap().push(v);
        }
    }
    Ok(rs)
}

/// Load a sweep folder: sweep.json, plan.csv, each run's meta.json and series.
pub fn load(dir: &Path) -> Result<SweepData, ReportError> {
    let info = read_sweep_info(dir);
    let plan_path = dir.join("plan.csv");
    let plan = std::fs::read_to_string(&plan_path).map_err(|e| {
        ReportError::Other(format!(
            "{}: {e} (not a sweep folder?)",
            plan_path.display()
        ))
    })?;
    let mut lines = plan.lines().filter(|l| !l.trim().is_empty());
    let header = split_csv(lines.next().unwrap_or(""));
    let find = |n: &str| header.iter().position(|h| h.trim() == n);
    let (Some(ci), Some(cp)) = (find("run_id"), find("point")) else {
        return Err(ReportError::Other(format!(
            "{}: header needs run_id and point columns",
            plan_path.display()
        )));
    };
    let cr = find("repetition");
    let cs = find("seed");
    let axis_idx: Vec<usize> = (0..header.len())
        .filter(|&i| {
            !["run_id", "point", "repetition", "seed", "bed_key"].contains(&header[i].trim())
        })
        .collect();
    let axis_columns: Vec<String> = axis_idx
        .iter()
        .map(|&i| header[i].trim().to_string())
        .collect();
    let mut runs = Vec::new();
    let mut warnings = Vec::new();
    let mut series = BTreeMap::new();
    for line in lines {
        let f = split_csv(line);
        let get = |i: usize| f.get(i).map(|s| s.trim().to_string()).unwrap_or_default();
        let run_id = get(ci);
        let folder = dir.join("runs").join(&run_id);
        let meta: Option<Value> = std::fs::read_to_string(folder.join("meta.json"))
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok());
        let (status, stop_reason, detail, wall, shot_time, shot_reason) = match &meta {
            None => (
                "missing".to_string(),
                String::new(),
                String::new(),
                None,
                None,
                None,
            ),
            Some(m) => {
                let shot = m.get("shot").filter(|s| !s.is_null());
                let mut st = s_field(m, "status");
                if st.is_empty() {
                    st = "failed".into();
                }
                (
                    st,
                    s_field(m, "stop_reason"),
                    s_field(m, "detail"),
                    m.get("wall_time_s").and_then(Value::as_f64),
                    shot.and_then(|s| s.get("time")).and_then(Value::as_f64),
                    shot.map(|s| s_field(s, "reason")).filter(|s| !s.is_empty()),
                )
            }
        };
        let sp = folder.join("series.parquet");
        let has_series = sp.exists();
        let r = RunInfo {
            run_id,
            point: get(cp).parse().unwrap_or(0),
            repetition: cr.map(|i| get(i).parse().unwrap_or(0)).unwrap_or(0),
            seed: cs.map(get).unwrap_or_default(),
            axis_values: axis_idx
                .iter()
                .map(|&i| (header[i].trim().to_string(), get(i)))
                .collect(),
            status,
            stop_reason,
            detail,
            wall_time_s: wall,
            shot_time,
            shot_reason,
            folder,
            has_series,
        };
        if r.status == "done" && has_series {
            match load_run_series(&sp) {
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

/// Per-point, per-time statistics of one observable.
#[derive(Debug, Clone, Default)]
pub struct Band {
    pub t: Vec<f64>,
    pub mean: Vec<f64>,
    /// Sample std (ddof = 1); None where count < 2.
    pub std: Vec<Option<f64>>,
    pub count: Vec<u32>,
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
    let mut obs: BTreeMap<&'static str, Vec<Option<f64>>> =
        OBSERVABLES.iter().map(|&n| (n, Vec::new())).collect();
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
    for (&k, v) in &obs {
        cols.push(Column::new(k.into(), v.clone()));
    }
    let long = DataFrame::new(h, cols).map_err(pe)?;

    // Per point and time.
    let mut aggs = vec![
        (col("idx").cast(DataType::Float64) * lit(SAMPLE_DT))
            .first()
            .alias("t"),
    ];
    for &k in OBSERVABLES.iter() {
        aggs.push(col(k).mean().alias(format!("{k}_mean")));
        aggs.push(col(k).std(1).alias(format!("{k}_std")));
        aggs.push(
            col(k)
                .count()
                .cast(DataType::UInt32)
                .alias(format!("{k}_count")),
        );
    }
    let series = long
        .clone()
        .lazy()
        .group_by([col("point"), col("idx")])
        .agg(aggs)
        .sort(["point", "idx"], SortMultipleOptions::default())
        .collect()
        .map_err(pe)?;
    let mut bands = BTreeMap::new();
    if series.height() > 0 {
        let pts = u32_vals(&series, "point");
        let ts = f64_col(&series, "t").unwrap_or_default();
        for &k in OBSERVABLES.iter() {
            let m = f64_col(&series, &format!("{k}_mean")).unwrap_or_default();
            let s = f64_col(&series, &format!("{k}_std")).unwrap_or_default();
            let c = u32_vals(&series, &format!("{k}_count"));
            for i in 0..pts.len() {
                let (Some(mi), Some(ti)) = (m[i], ts[i]) else {
                    continue;
                };
                let b: &mut Band = bands.entry((pts[i] as usize, k.to_string())).or_default();
                b.t.push(ti);
                b.mean.push(mi);
                b.std.push(if c[i] >= 2 { s[i] } else { None });
                b.count.push(c[i]);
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
        METRICS.iter().map(|&n| (n, Vec::new())).collect();
    for (ri, r) in d.runs.iter().enumerate() {
        m_run.push(r.run_id.clone());
        m_point.push(r.point as u32);
        m_rep.push(r.repetition as u32);
        m_status.push(r.status.clone());
        m_reason.push(
            r.shot_reason
                .clone()
                .unwrap_or_else(|| r.stop_reason.clone()),
        );
        for (k, col) in m_axis.iter_mut().enumerate() {
            col.push(
                r.axis_values
                    .get(k)
                    .map(|x| x.1.clone())
                    .unwrap_or_default(),
            );
        }
        let s = d.series.get(&ri);
        let get = |n: &str| s.and_then(|s| s.cols.get(n));
        let total: Option<Vec<Option<f64>>> = s.map(|s| {
            (0..s.idx.len())
                .map(|i| {
                    let a = s.cols["kinetic_energy"][i]?;
                    let b = s.cols["potential_energy"][i].unwrap_or(0.0);
                    let c = s.cols["elastic_energy"][i].unwrap_or(0.0);
                    Some(a + b + c)
                })
                .collect()
        });
        let maxv = |n: &str| get(n).and_then(|v| v.iter().flatten().copied().reduce(f64::max));
        let meanv = |n: &str| {
            get(n).and_then(|v| {
                let x: Vec<f64> = v.iter().flatten().copied().collect();
                (!x.is_empty()).then(|| x.iter().sum::<f64>() / x.len() as f64)
            })
        };
        let done = s.is_some();
        mv.get_mut("time_to_stabilisation")
            .unwrap()
            .push(if done { r.shot_time } else { None });
        mv.get_mut("max_depth").unwrap().push(maxv("ball_depth"));
        mv.get_mut("final_kinetic_energy")
            .unwrap()
            .push(get("kinetic_energy").and_then(|v| v.iter().rev().flatten().next().copied()));
        mv.get_mut("energy_dissipated")
            .unwrap()
            .push(total.and_then(|e| {
                let a = e.iter().flatten().next()?;
                let b = e.iter().rev().flatten().next()?;
                Some(a - b)
            }));
        mv.get_mut("max_overlap_ratio")
            .unwrap()
            .push(s.and_then(|s| s.max_overlap_all));
        mv.get_mut("mean_kinetic_energy")
            .unwrap()
            .push(meanv("kinetic_energy"));
        mv.get_mut("mean_ball_speed")
            .unwrap()
            .push(meanv("ball_speed"));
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
    for &k in METRICS.iter() {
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
    for &k in METRICS.iter() {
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
