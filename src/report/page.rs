//! The HTML page: self-contained, relative links only, no scripts, no
//! network. It opens with the results and the key figures; parameters,
//! provenance and the run table come last, folded (`<details>`). The
//! markup and prose are `templates/page.html`; this module gathers what it
//! shows, the numbers formatted.

use std::collections::BTreeMap;

use serde::Serialize;
use serde_json::Value;

use super::chart::{Figure, Placement};
use super::data::{Aggregates, SETTLE_FRACTION, SweepData, value_text};
use super::sections::Rendered;
use super::{ReportError, html};
use crate::engine::StopReason;
use crate::scenario::Params;
use crate::store::Metric;

/// Flatten a JSON object into dotted keys.
pub fn flatten(v: &Value, prefix: &str, out: &mut BTreeMap<String, Value>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(x, &key, out);
            }
        }
        other => {
            out.insert(prefix.to_string(), other.clone());
        }
    }
}

/// UTC date and time of a Unix time.
pub fn utc(unix: u64) -> String {
    let days = (unix / 86400) as i64;
    let s = unix % 86400;
    // Howard Hinnant's civil_from_days.
    let z = days + 719468;
    let era = z.div_euclid(146097);
    let doe = z - era * 146097;
    let yoe = (doe - doe / 1460 + doe / 36524 - doe / 146096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = if m <= 2 { y + 1 } else { y };
    format!(
        "{y:04}-{m:02}-{d:02} {:02}:{:02}:{:02} UTC",
        s / 3600,
        (s / 60) % 60,
        s % 60
    )
}

fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    v.map(|x| format!("{x:.digits$}"))
        .unwrap_or_else(|| "–".into())
}

pub(super) const CSS: &str = "body{font-family:sans-serif;max-width:1320px;margin:1em auto;padding:0 1em;color:#222}\
table{border-collapse:collapse;margin:0.5em 0 1.5em 0;font-size:13px}\
td,th{border:1px solid #ccc;padding:2px 6px;text-align:left}th{background:#eee}\
tr.bad td{background:#fde2e2}tr.nondef td{background:#fff7d6}\
figure{display:inline-block;width:620px;margin:6px;vertical-align:top}\
figure.wide{width:1100px}figure img{width:100%;border:1px solid #ddd}\
figure.anim{width:auto;max-width:1100px}figure.anim img{width:auto;max-width:100%;max-height:720px}\
figcaption{font-size:12px;color:#444}.warn{color:#a00}code{background:#f3f3f3}\
details{margin:0.6em 0}summary{font-size:1.25em;font-weight:bold;cursor:pointer;margin:0.4em 0}";

/// A figure as the page lists it.
#[derive(Serialize)]
pub(super) struct FigureView<'a> {
    file: &'a str,
    caption: &'a str,
    has_data: bool,
    /// The figure's CSS class ("" for none).
    class: &'static str,
    /// The gallery heading before it ("" for none).
    heading: &'a str,
}

impl<'a> FigureView<'a> {
    fn new(f: &'a Figure) -> Self {
        let class = if f.file.contains("/anim_") {
            "anim"
        } else if ["/side_", "/speed_"].iter().any(|k| f.file.contains(k)) {
            "wide"
        } else {
            ""
        };
        FigureView {
            file: &f.file,
            caption: &f.caption,
            has_data: f.has_data,
            class,
            heading: "",
        }
    }
}

#[derive(Serialize)]
struct Failure<'a> {
    id: &'a str,
    point: usize,
    repetition: usize,
    status: &'a str,
    reason: &'a str,
    detail: &'a str,
}

/// A point's row of the results table.
#[derive(Serialize)]
struct ResultRow {
    point: usize,
    label: String,
    n: u32,
    bed_settled: String,
    n_bed: u32,
    stop_rule: String,
    max_depth: String,
    final_ke: String,
    dissipated: String,
    max_overlap: String,
    drag_k: String,
    drag_d1: String,
}

#[derive(Serialize)]
struct KeyValue {
    key: String,
    value: String,
}

#[derive(Serialize)]
struct BaseRow {
    key: String,
    value: String,
    source: String,
    nondefault: bool,
}

#[derive(Serialize)]
struct RunRow<'a> {
    id: &'a str,
    bad: bool,
    point: usize,
    repetition: usize,
    seed: String,
    values: String,
    status: &'a str,
    reason: &'a str,
    shot_time: String,
    wall_time: String,
    /// The energy book's cells, each its lines (one per phase).
    energy: Vec<Vec<String>>,
    git: String,
}

/// Render the page: the sweep's results, then the sections' key figures,
/// their HTML and their gallery, then the parameters, provenance and runs.
pub fn render(d: &SweepData, a: &Aggregates, sections: &[Rendered]) -> Result<String, ReportError> {
    let i = &d.info;
    let figs = || sections.iter().flat_map(|s| &s.figures);

    // Failures first.
    let mut order: Vec<usize> = (0..d.runs.len()).collect();
    order.sort_by_key(|&k| (d.runs[k].done(), d.runs[k].point, d.runs[k].repetition));
    let failures: Vec<Failure> = order
        .iter()
        .map(|&k| &d.runs[k])
        .filter(|r| !r.done())
        .map(|r| Failure {
            id: &r.run_id,
            point: r.point,
            repetition: r.repetition,
            status: r.status_name(),
            reason: r.stop_reason.map_or("", StopReason::name),
            detail: &r.detail,
        })
        .collect();

    // Key results: the short table. Sweeps with a drag-law fit (a ball)
    // also show its k and d₁ per point.
    let has_drag = a
        .point_metrics
        .iter()
        .any(|((_, k), v)| k == Metric::DragK.name() && v.0.is_some());
    let results: Vec<ResultRow> = d
        .points
        .iter()
        .map(|p| {
            let get = |m: Metric| a.point_metrics.get(&(p.point, m.name().to_string()));
            // mean ± std, as `fmt` writes them; "–" without a mean.
            let stat = |m: Metric, fmt: fn(f64, Option<f64>) -> String| match get(m) {
                Some((Some(mu), s, _)) => fmt(*mu, *s),
                _ => "–".into(),
            };
            let cell = |m: Metric| {
                stat(m, |mu, s| match s {
                    Some(s) => format!("{mu:.4} ± {s:.2}"),
                    None => format!("{mu:.4}"),
                })
            };
            let sci = |m: Metric| {
                stat(m, |mu, s| match s {
                    Some(s) => format!("{mu:.3e} ± {s:.1e}"),
                    None => format!("{mu:.3e}"),
                })
            };
            ResultRow {
                point: p.point,
                label: p.label(),
                n: get(Metric::FinalKineticEnergy).map_or(0, |x| x.2),
                bed_settled: cell(Metric::BedSettleTime),
                n_bed: get(Metric::BedSettleTime).map_or(0, |x| x.2),
                stop_rule: cell(Metric::TimeToStabilisation),
                max_depth: cell(Metric::MaxDepth),
                final_ke: sci(Metric::FinalKineticEnergy),
                dissipated: sci(Metric::EnergyDissipated),
                max_overlap: sci(Metric::MaxOverlapRatio),
                drag_k: sci(Metric::DragK),
                drag_d1: sci(Metric::DragD1),
            }
        })
        .collect();

    // The key figures by rank, then the gallery: the other figures, under
    // their sections' headings.
    let mut key: Vec<(u8, FigureView)> = figs()
        .filter_map(|f| match f.placement {
            Placement::Key(rank) => Some((rank, FigureView::new(f))),
            _ => None,
        })
        .collect();
    key.sort_by_key(|(rank, _)| *rank);
    let key: Vec<FigureView> = key.into_iter().map(|(_, f)| f).collect();
    let mut section = "";
    let gallery: Vec<FigureView> = figs()
        .filter(|f| f.placement == Placement::Gallery)
        .map(|f| {
            let mut v = FigureView::new(f);
            if f.section != section {
                section = &f.section;
                v.heading = section;
            }
            v
        })
        .collect();

    // Parameters.
    let mut axes: Vec<KeyValue> = Vec::new();
    if i.axes.is_empty() {
        for c in &d.axis_columns {
            let vals: Vec<String> = d
                .points
                .iter()
                .filter_map(|p| {
                    p.axis_values
                        .iter()
                        .find(|a| &a.0 == c)
                        .map(|a| a.1.clone())
                })
                .collect();
            axes.push(KeyValue {
                key: c.clone(),
                value: vals.join(", "),
            });
        }
    }
    for ax in &i.axes {
        let vals: Vec<String> = ax.values.iter().map(value_text).collect();
        axes.push(KeyValue {
            key: ax.key.clone(),
            value: vals.join(", "),
        });
    }
    let mut base = BTreeMap::new();
    let base_v = serde_json::to_value(&i.base).unwrap_or(Value::Null);
    flatten(&base_v, "", &mut base);
    let mut def = BTreeMap::new();
    if let Ok(v) = serde_json::to_value(Params::default()) {
        flatten(&v, "", &mut def);
    }
    let base: Vec<BaseRow> =
        base.iter()
            .map(|(k, v)| {
                let nondefault = i.provenance.contains_key(k) || def.get(k) != Some(v);
                let source =
                    i.provenance.get(k).cloned().unwrap_or_else(|| {
                        if nondefault { "non-default" } else { "default" }.into()
                    });
                BaseRow {
                    key: k.clone(),
                    value: value_text(v),
                    source,
                    nondefault,
                }
            })
            .collect();

    // Provenance: what the runs recorded when they ran.
    let commits = d.commits();
    let commit_text = if commits.is_empty() {
        "no stored run".to_string()
    } else {
        commits
            .iter()
            .map(|(c, n)| format!("{c} ({n} run{})", if *n == 1 { "" } else { "s" }))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut versions: BTreeMap<String, usize> = BTreeMap::new();
    for m in d.runs.iter().filter_map(|r| r.meta.as_ref()) {
        *versions.entry(m.crate_version.clone()).or_default() += 1;
    }
    let rec = i.record.as_ref();
    let provenance = [
        (
            "crate version (runs)",
            if versions.is_empty() {
                "unknown".to_string()
            } else {
                versions
                    .iter()
                    .map(|(v, n)| format!("{v} ({n})"))
                    .collect::<Vec<_>>()
                    .join(", ")
            },
        ),
        (
            "git commit (recorded by each run when it ran)",
            commit_text.clone(),
        ),
        (
            "sweep started",
            rec.map(|r| utc(r.started_unix))
                .unwrap_or_else(|| "unknown".into()),
        ),
        (
            "total wall time",
            rec.and_then(|r| r.wall_time_s)
                .map(|w| format!("{w:.1} s"))
                .unwrap_or_else(|| {
                    let s: f64 = d.runs.iter().filter_map(|r| r.wall_time_s).sum();
                    format!("unknown (sum over runs: {s:.1} s)")
                }),
        ),
        (
            "threads",
            rec.map(|r| r.threads.to_string())
                .unwrap_or_else(|| "unknown".into()),
        ),
        (
            "report built",
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|t| utc(t.as_secs()))
                .unwrap_or_default(),
        ),
    ]
    .map(|(key, value)| KeyValue {
        key: key.to_string(),
        value,
    });

    // The run table.
    let run_rows: Vec<RunRow> = order
        .iter()
        .map(|&k| {
            let r = &d.runs[k];
            let vals: Vec<String> = r
                .axis_values
                .iter()
                .map(|(k, v)| format!("{k} = {v}"))
                .collect();
            RunRow {
                id: &r.run_id,
                bad: !r.done(),
                point: r.point,
                repetition: r.repetition,
                seed: r.seed.to_string(),
                values: vals.join(", "),
                status: r.status_name(),
                reason: r.reason_name(),
                shot_time: fmt_opt(r.shot_time, 4),
                wall_time: fmt_opt(r.wall_time_s, 1),
                energy: energy_cells(r.meta.as_ref()),
                git: r
                    .meta
                    .as_ref()
                    .map(|m| m.git.as_ref().map_or("none".to_string(), |g| g.short()))
                    .unwrap_or_default(),
            }
        })
        .collect();

    html::render(
        "page.html",
        minijinja::context! {
            name => &i.name,
            description => &i.description,
            css => html::safe(CSS),
            runs => d.runs.len(),
            done => d.runs.iter().filter(|r| r.done()).count(),
            points => d.points.len(),
            repetitions => if i.repetitions > 0 { i.repetitions.to_string() } else { "?".into() },
            warnings => &d.warnings,
            failures,
            settle_fraction => format!("{SETTLE_FRACTION:.0e}"),
            has_drag,
            results,
            key_figures => key,
            sections => sections.iter().map(|s| html::safe(&s.html)).collect::<Vec<_>>(),
            gallery,
            after_gallery => sections.iter().map(|s| html::safe(&s.after_gallery)).collect::<Vec<_>>(),
            axes_count => i.axes.len().max(d.axis_columns.len()),
            axes,
            nondefault => base.iter().filter(|b| b.nondefault).count(),
            base,
            recorded => i.record.is_some(),
            commits => commit_text,
            provenance,
            run_rows,
            dir => d.dir.display().to_string(),
        },
    )
}

/// The energy book's cells of a run in the run table: each phase's
/// available energy, largest gain, dissipation (and its sources) and
/// largest residual, the shot's first, the settle's below it; "–" when the
/// run stored none.
fn energy_cells(meta: Option<&crate::store::Meta>) -> Vec<Vec<String>> {
    use crate::engine::run::EnergySummary;
    let phases: Vec<(&str, &EnergySummary)> = meta
        .map(|m| {
            [("shot", &m.shot), ("settle", &m.settle)]
                .into_iter()
                .filter_map(|(n, o)| o.as_ref().map(|o| (n, &o.energy)))
                .collect()
        })
        .unwrap_or_default();
    let cell = |f: &dyn Fn(&EnergySummary) -> String| -> Vec<String> {
        if phases.is_empty() {
            return vec!["–".to_string()];
        }
        phases
            .iter()
            .map(|(n, e)| format!("{n}: {}", f(e)))
            .collect()
    };
    vec![
        cell(&|e| format!("{:.3e}", e.available_j)),
        cell(&|e| format!("{:.3e} ({:.2e})", e.max_gain_j, e.max_gain_ratio)),
        cell(&|e| format!("{:.3e} ({:.3})", e.dissipated_j, e.dissipated_ratio)),
        cell(&|e| {
            format!(
                "{:.3e} / {:.3e} / {:.3e}",
                e.dashpot_j, e.friction_j, e.walls_j
            )
        }),
        cell(&|e| format!("{:.3e} ({:.2e})", e.max_residual_j, e.max_residual_ratio)),
    ]
}
