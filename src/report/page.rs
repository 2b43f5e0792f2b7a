//! The HTML page: self-contained, relative links only, no scripts, no
//! network. It opens with the results and the key figures; parameters,
//! provenance and the run table come last, folded (`<details>`).

use std::collections::BTreeMap;
use std::fmt::Write as _;

use serde_json::Value;

use super::chart::{Figure, Placement};
use super::data::{Aggregates, SETTLE_FRACTION, SweepData, value_text};
use super::esc;
use super::sections::Rendered;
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

fn figure_html(h: &mut String, f: &Figure) {
    let class = if f.file.contains("/anim_") {
        " class=\"anim\""
    } else if ["/side_", "/speed_"].iter().any(|k| f.file.contains(k)) {
        " class=\"wide\""
    } else {
        ""
    };
    let _ = writeln!(
        h,
        "<figure{}><img src=\"{}\" alt=\"{}\"><figcaption>{}{}</figcaption></figure>",
        class,
        esc(&f.file),
        esc(&f.caption),
        esc(&f.caption),
        if f.has_data { "" } else { " (data missing)" }
    );
}

/// Render the page: the sweep's results, then each section's key figures,
/// its HTML and its gallery, then the parameters, provenance and runs.
pub fn render(d: &SweepData, a: &Aggregates, sections: &[Rendered]) -> String {
    let figs = || sections.iter().flat_map(|s| &s.figures);
    let mut h = String::new();
    let i = &d.info;
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>{} — cannonball report</title>\n<style>{CSS}</style>\n</head>\n<body>\n",
        esc(&i.name)
    );
    let _ = writeln!(h, "<h1>{}</h1>", esc(&i.name));
    if !i.description.is_empty() {
        let _ = writeln!(h, "<p>{}</p>", esc(&i.description));
    }
    let n_done = d.runs.iter().filter(|r| r.done()).count();
    let _ = writeln!(
        h,
        "<p>{} runs in the plan, {} done, {} points, {} repetitions per point. Data: <a href=\"summary.csv\">summary.csv</a>, <a href=\"summary.parquet\">summary.parquet</a> (per point), <a href=\"runs.csv\">runs.csv</a> (per run), <a href=\"series.parquet\">series.parquet</a> (per point and time), <a href=\"series_runs.parquet\">series_runs.parquet</a> (every shot sample of every run). Parameters, provenance and every run are at the end.</p>",
        d.runs.len(),
        n_done,
        d.points.len(),
        if i.repetitions > 0 {
            i.repetitions.to_string()
        } else {
            "?".into()
        }
    );
    for w in &d.warnings {
        let _ = writeln!(h, "<p class=\"warn\">warning: {}</p>", esc(w));
    }

    // Failures first.
    let mut order: Vec<usize> = (0..d.runs.len()).collect();
    order.sort_by_key(|&k| (d.runs[k].done(), d.runs[k].point, d.runs[k].repetition));
    let bad: Vec<usize> = order
        .iter()
        .copied()
        .filter(|&k| !d.runs[k].done())
        .collect();
    if !bad.is_empty() {
        let _ = writeln!(
            h,
            "<h2 id=\"failures\">Failed, unstable and incomplete runs ({})</h2>\n<table><tr><th>run</th><th>point</th><th>repetition</th><th>status</th><th>stop reason</th><th>detail</th></tr>",
            bad.len()
        );
        for &k in &bad {
            let r = &d.runs[k];
            let _ = writeln!(
                h,
                "<tr class=\"bad\"><td><a href=\"runs/{0}/\">{0}</a></td><td>{1}</td><td>{2}</td><td>{3}</td><td>{4}</td><td>{5}</td></tr>",
                esc(&r.run_id),
                r.point,
                r.repetition,
                esc(r.status_name()),
                esc(&r.stop_reason),
                esc(&r.detail)
            );
        }
        let _ = writeln!(
            h,
            "</table>\n<p>These runs are left out of the statistics below.</p>"
        );
    }

    // Key results: the short table, then the key figures. Sweeps with a
    // drag-law fit (a ball) also show its k and d₁ per point.
    let has_drag = a
        .point_metrics
        .iter()
        .any(|((_, k), v)| k == Metric::DragK.name() && v.0.is_some());
    let _ = writeln!(
        h,
        "<h2 id=\"results\">Results</h2>\n<p>Per point: mean ± 1 sample std (ddof = 1) over the done repetitions (n). <em>Bed settled</em>: the time after which the total kinetic energy stays below {SETTLE_FRACTION:.0e} of its peak in the shot (n counts the runs that got there before they stopped). <em>Stop rule</em>: when the shot's stop rule fired, the study's \"time to stabilisation\" (never before <code>stop.min_time</code>).</p>\n<table><tr><th>point</th><th>values</th><th>n</th><th>bed settled [s] (n)</th><th>stop rule [s]</th><th>max depth [m]</th><th>final KE [J]</th><th>energy dissipated [J]</th><th>max overlap ratio [-]</th>{}</tr>",
        if has_drag {
            "<th>drag k [N/m]</th><th>drag d₁ [m]</th>"
        } else {
            ""
        }
    );
    for p in &d.points {
        let get = |m: Metric| a.point_metrics.get(&(p.point, m.name().to_string()));
        let cell = |m: Metric| -> String {
            match get(m) {
                Some((Some(mu), s, _)) => match s {
                    Some(s) => format!("{mu:.4} ± {s:.2}"),
                    None => format!("{mu:.4}"),
                },
                _ => "–".into(),
            }
        };
        let sci = |m: Metric| -> String {
            match get(m) {
                Some((Some(mu), s, _)) => match s {
                    Some(s) => format!("{mu:.3e} ± {s:.1e}"),
                    None => format!("{mu:.3e}"),
                },
                _ => "–".into(),
            }
        };
        let n = get(Metric::FinalKineticEnergy).map_or(0, |x| x.2);
        let n_bed = get(Metric::BedSettleTime).map_or(0, |x| x.2);
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{n}</td><td>{} ({n_bed})</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td>{}</tr>",
            p.point,
            esc(&p.label()),
            cell(Metric::BedSettleTime),
            cell(Metric::TimeToStabilisation),
            cell(Metric::MaxDepth),
            sci(Metric::FinalKineticEnergy),
            sci(Metric::EnergyDissipated),
            sci(Metric::MaxOverlapRatio),
            if has_drag {
                format!(
                    "<td>{}</td><td>{}</td>",
                    sci(Metric::DragK),
                    sci(Metric::DragD1)
                )
            } else {
                String::new()
            }
        );
    }
    let _ = writeln!(h, "</table>");
    // The key figures, by rank.
    let mut key: Vec<(u8, &Figure)> = figs()
        .filter_map(|f| match f.placement {
            Placement::Key(rank) => Some((rank, f)),
            _ => None,
        })
        .collect();
    key.sort_by_key(|(rank, _)| *rank);
    for (_, f) in key {
        figure_html(&mut h, f);
    }
    // The sections' own HTML (the work–precision study, the impact laws …).
    for s in sections {
        h.push_str(&s.html);
    }

    // The gallery: the other figures, by section.
    let mut section = "";
    for f in figs().filter(|f| f.placement == Placement::Gallery) {
        if f.section != section {
            section = &f.section;
            let _ = writeln!(h, "<h2>{}</h2>", esc(section));
        }
        figure_html(&mut h, f);
    }
    for s in sections {
        h.push_str(&s.after_gallery);
    }

    // Parameters, folded.
    let mut base = BTreeMap::new();
    let base_v = serde_json::to_value(&i.base).unwrap_or(Value::Null);
    flatten(&base_v, "", &mut base);
    let mut def = BTreeMap::new();
    if let Ok(v) = serde_json::to_value(Params::default()) {
        flatten(&v, "", &mut def);
    }
    let nondef = |k: &String, v: &Value| i.provenance.contains_key(k) || def.get(k) != Some(v);
    let n_nondef = base.iter().filter(|(k, v)| nondef(k, v)).count();
    let _ = writeln!(
        h,
        "<details id=\"parameters\"><summary>Parameters: {} sweep axes, {} base parameters ({n_nondef} not default)</summary>",
        i.axes.len().max(d.axis_columns.len()),
        base.len()
    );
    let _ = writeln!(h, "<h3>Sweep axes</h3>");
    if i.axes.is_empty() && d.axis_columns.is_empty() {
        let _ = writeln!(h, "<p>No axes: a single point.</p>");
    } else {
        let _ = writeln!(h, "<table><tr><th>parameter</th><th>values</th></tr>");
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
                let _ = writeln!(
                    h,
                    "<tr><td><code>{}</code></td><td>{}</td></tr>",
                    esc(c),
                    esc(&vals.join(", "))
                );
            }
        }
        for ax in &i.axes {
            let vals: Vec<String> = ax.values.iter().map(value_text).collect();
            let _ = writeln!(
                h,
                "<tr><td><code>{}</code></td><td>{}</td></tr>",
                esc(&ax.key),
                esc(&vals.join(", "))
            );
        }
        let _ = writeln!(h, "</table>");
    }
    let _ = writeln!(h, "<h3>Base parameters</h3>");
    if i.record.is_none() {
        let _ = writeln!(
            h,
            "<p>Not recorded (no <code>sweep.json</code>): the built-in defaults are shown.</p>"
        );
    }
    let _ = writeln!(
        h,
        "<p>Rows marked ★ (highlighted) differ from the built-in defaults; the source column says where the value came from.</p>\n<table><tr><th></th><th>parameter</th><th>value</th><th>source</th></tr>"
    );
    for (k, v) in &base {
        let nd = nondef(k, v);
        let src = i.provenance.get(k).cloned().unwrap_or_else(|| {
            if nd {
                "non-default".into()
            } else {
                "default".into()
            }
        });
        let _ = writeln!(
            h,
            "<tr{}><td>{}</td><td><code>{}</code></td><td>{}</td><td>{}</td></tr>",
            if nd { " class=\"nondef\"" } else { "" },
            if nd { "★" } else { "" },
            esc(k),
            esc(&value_text(v)),
            esc(&src)
        );
    }
    let _ = writeln!(h, "</table>\n</details>");

    // Provenance, folded: what the runs recorded when they ran.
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
    let prov = [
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
        ("git commit (recorded by each run when it ran)", commit_text),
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
    ];
    let _ = writeln!(
        h,
        "<details id=\"provenance\"><summary>Provenance: {}</summary>\n<table>",
        esc(&prov[1].1)
    );
    for (k, v) in prov {
        let _ = writeln!(h, "<tr><th>{k}</th><td>{}</td></tr>", esc(&v));
    }
    let _ = writeln!(h, "</table>\n</details>");

    // Run table, folded.
    let _ = writeln!(
        h,
        "<details id=\"runs\"><summary>Runs ({})</summary>\n<table><tr><th>run</th><th>point</th><th>repetition</th><th>seed</th><th>values</th><th>status</th><th>stop reason</th><th>shot stop time [s]</th><th>wall time [s]</th><th>available energy [J]</th><th>largest gain [J] (/ available)</th><th>dissipated [J] (/ available)</th><th>of which dashpots / friction / walls [J]</th><th>largest residual [J] (/ available)</th><th>git commit</th></tr>",
        d.runs.len()
    );
    for &k in &order {
        let r = &d.runs[k];
        let vals: Vec<String> = r
            .axis_values
            .iter()
            .map(|(k, v)| format!("{k} = {v}"))
            .collect();
        let git = r
            .meta
            .as_ref()
            .map(|m| m.git.as_ref().map_or("none".to_string(), |g| g.short()))
            .unwrap_or_default();
        let _ = writeln!(
            h,
            "<tr{}><td><a href=\"runs/{1}/\">{1}</a></td><td>{2}</td><td>{3}</td><td>{4}</td><td>{5}</td><td>{6}</td><td>{7}</td><td>{8}</td><td>{9}</td>{10}<td>{11}</td></tr>",
            if r.done() { "" } else { " class=\"bad\"" },
            esc(&r.run_id),
            r.point,
            r.repetition,
            r.seed,
            esc(&vals.join(", ")),
            esc(r.status_name()),
            esc(r.shot_reason.as_deref().unwrap_or(&r.stop_reason)),
            fmt_opt(r.shot_time, 4),
            fmt_opt(r.wall_time_s, 1),
            energy_cells(r.meta.as_ref()),
            esc(&git)
        );
    }
    let _ = writeln!(
        h,
        "</table>\n</details>\n<p>Built by <code>cannonball report</code>; rebuild with <code>cannonball report {}</code>.</p>\n</body>\n</html>",
        esc(&d.dir.display().to_string())
    );
    h
}

/// The energy book's cells of a run in the run table: each phase's
/// available energy, largest gain, dissipation (and its sources) and
/// largest residual, the shot's first, the settle's below it.
fn energy_cells(meta: Option<&crate::store::Meta>) -> String {
    use crate::engine::run::EnergySummary;
    let phases: Vec<(&str, &EnergySummary)> = meta
        .map(|m| {
            [("shot", &m.shot), ("settle", &m.settle)]
                .into_iter()
                .filter_map(|(n, o)| o.as_ref().map(|o| (n, &o.energy)))
                .collect()
        })
        .unwrap_or_default();
    let cell = |f: &dyn Fn(&EnergySummary) -> String| {
        if phases.is_empty() {
            return "<td>–</td>".to_string();
        }
        let lines: Vec<String> = phases
            .iter()
            .map(|(n, e)| format!("{n}: {}", f(e)))
            .collect();
        format!("<td>{}</td>", lines.join("<br>"))
    };
    [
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
    .concat()
}
