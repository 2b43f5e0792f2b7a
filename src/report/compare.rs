//! `cannonball compare A B`: two sweeps of the same swept values (the same
//! sweep under two profiles, typically `study-code` and the corrected
//! model) on one page, both sets of curves on shared axes. Reads both
//! folders through the report's loader (`data::load`, the store's schema);
//! simulates nothing and writes only into its own output folder.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use plotters::prelude::*;
use serde_json::Value;

use super::chart::{
    Area, ChartOpts, DE, ErrorSeries, FONT, Figure, FigureSink, H, Placement, Stat, band_at, color,
    drawn, errorbar_chart, lin_log_chart, lin_log_panels, log_decades, time_chart, x_desc, x_group,
    x_positions,
};
use super::data::{self, Aggregates, Band, Point, SETTLE_FRACTION, SweepData, value_text};
use super::page::flatten;
use super::stats::mean_sd;
use super::{ReportError, html};
use crate::store::write_atomic;
use crate::store::{Metric, Observable};
use serde::Serialize;

/// The instants the side-by-side table reads the curves at [s] (the study's
/// Figs 7–8 are read there in the README).
pub const KE_AT: f64 = 0.01;
pub const SPEED_AT: f64 = 0.02;
pub const KE_LATE_AT: f64 = 0.6;
/// A later kinetic-energy hump is looked for after this time [s].
pub const HUMP_AFTER: f64 = 0.1;

/// One of the two sweeps.
pub struct Side {
    pub dir: PathBuf,
    pub data: SweepData,
    pub agg: Aggregates,
    /// `<name> (<profile>)`, the legend's name of the side.
    pub label: String,
}

impl Side {
    pub fn load(dir: &Path) -> Result<Side, ReportError> {
        let data = data::load(dir)?;
        let agg = data::aggregate(&data)?;
        let label = format!("{} ({})", data.info.name, data.info.base.profile.name());
        Ok(Side {
            dir: dir.to_path_buf(),
            data,
            agg,
            label,
        })
    }

    fn band(&self, p: &Point, obs: Observable) -> Option<&Band> {
        self.agg
            .bands
            .get(&(p.point, obs.name().to_string()))
            .filter(|b| !b.t.is_empty())
    }

    /// Per done run of point `p`: `obs` at the sample nearest `t` (within
    /// half the run's sample interval).
    fn values_at(&self, p: &Point, obs: Observable, t: f64) -> Vec<f64> {
        let d = &self.data;
        d.series
            .iter()
            .filter(|(ri, _)| d.runs[**ri].point == p.point)
            .filter_map(|(ri, s)| {
                let half = 0.5 * d.runs[*ri].sample_every();
                let i = (0..s.t_bin.len())
                    .min_by(|&a, &b| (s.t_bin[a] - t).abs().total_cmp(&(s.t_bin[b] - t).abs()))?;
                if (s.t_bin[i] - t).abs() > half {
                    return None;
                }
                s.cols.get(obs.name())?[i]
            })
            .collect()
    }

    /// (mean, sample std (ddof = 1; 0 for one run), n) of `obs` at `t`.
    pub fn stat_at(&self, p: &Point, obs: Observable, t: f64) -> Option<(f64, f64, usize)> {
        mean_std(&self.values_at(p, obs, t))
    }

    /// (mean, std, n) of a per-run metric of the report.
    pub fn metric(&self, p: &Point, m: Metric) -> Option<(f64, f64, usize)> {
        let (mu, s, n) = self
            .agg
            .point_metrics
            .get(&(p.point, m.name().to_string()))?;
        Some(((*mu)?, s.unwrap_or(0.0), *n as usize))
    }

    /// The later kinetic-energy hump of point `p` on its arithmetic-mean
    /// curve ([`later_hump`]); `None` when it only decays.
    pub fn later_hump(&self, p: &Point) -> Option<(f64, f64)> {
        let b = self.band(p, Observable::KineticEnergy)?;
        later_hump(&b.t, &b.mean)
    }
}

/// The later hump of a kinetic-energy curve `ke` sampled at `t`: the time
/// and value of its largest rise above its own lowest value since
/// [`HUMP_AFTER`] (the rise KE(t) − min KE over [HUMP_AFTER, t]), when the
/// curve there stands more than 1.5× above that lowest value and the rise
/// is at least a tenth of the curve's value at HUMP_AFTER (so the buzz of
/// a settled bed is no hump), and it is not the last sample. A hump lower
/// than the impact's tail at HUMP_AFTER counts (the study's code, Fig 7).
pub fn later_hump(t: &[f64], ke: &[f64]) -> Option<(f64, f64)> {
    let from = t.iter().position(|&t| t >= HUMP_AFTER)?;
    let start = *ke.get(from)?;
    let mut low = f64::INFINITY;
    let mut best: Option<(usize, f64)> = None;
    for (i, &v) in ke.iter().enumerate().skip(from) {
        low = low.min(v);
        let rise = v - low;
        let is_hump = v > 1.5 * low && rise >= 0.1 * start && i + 1 < ke.len();
        if is_hump && best.is_none_or(|(_, r)| rise > r) {
            best = Some((i, rise));
        }
    }
    best.map(|(i, _)| (t[i], ke[i]))
}

/// Mean, sample std (0 for one value) and count.
fn mean_std(x: &[f64]) -> Option<(f64, f64, usize)> {
    mean_sd(x).map(|(m, s)| (m, s, x.len()))
}

/// A point's values as a key that does not care how a number was written
/// (`100` and `100.0` are the same swept value).
fn point_key(p: &Point) -> Vec<(String, String)> {
    p.axis_values
        .iter()
        .map(|(k, v)| {
            let v = v
                .parse::<f64>()
                .map_or_else(|_| v.clone(), |x| x.to_string());
            (k.clone(), v)
        })
        .collect()
}

/// The points of A and B matched by their swept values: A's in order, then
/// those only B has.
pub fn pair_points<'a>(
    a: &'a SweepData,
    b: &'a SweepData,
) -> Vec<(Option<&'a Point>, Option<&'a Point>)> {
    let mut out: Vec<(Option<&Point>, Option<&Point>)> = a
        .points
        .iter()
        .map(|p| {
            let k = point_key(p);
            (Some(p), b.points.iter().find(|q| point_key(q) == k))
        })
        .collect();
    for q in &b.points {
        let k = point_key(q);
        if !a.points.iter().any(|p| point_key(p) == k) {
            out.push((None, Some(q)));
        }
    }
    out
}

/// One curve of an overlay: legend (None: not in the legend), colour,
/// dashed, band.
type Curve<'a> = (Option<String>, RGBColor, bool, &'a Band);

/// Centre curves of both sides on one panel (no bands: too many curves),
/// A solid, B dashed, coloured by swept value; the two line styles get
/// their own legend entries.
fn overlay_panel(
    root: &Area<'_>,
    curves: &[Curve<'_>],
    styles: (&str, &str),
    o: ChartOpts,
) -> Result<(), DE> {
    let tf = |v: f64| -> f64 { if o.log_y { v.max(1e-30).log10() } else { v } };
    let (mut lo, mut hi, mut pos_min) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY);
    for (_, _, _, b) in curves {
        for i in 0..b.t.len() {
            if let Some((v, _, _)) = band_at(b, i, o.stat, false) {
                lo = lo.min(v);
                hi = hi.max(v);
                if v > 0.0 {
                    pos_min = pos_min.min(v);
                }
            }
        }
    }
    let (ylo, yhi) = if o.log_y {
        log_decades(hi, pos_min)
    } else if lo.is_finite() && hi > lo {
        (lo.min(0.0), hi + 0.05 * (hi - lo))
    } else {
        (0.0, 1.0)
    };
    let mut ch = time_chart(root, &o, ylo, yhi)?;
    for (label, c, dashed, b) in curves {
        let c = *c;
        let pts: Vec<(f64, f64)> = (0..b.t.len())
            .filter_map(|i| band_at(b, i, o.stat, false).map(|v| (b.t[i], tf(v.0).clamp(ylo, yhi))))
            .collect();
        let style = c.stroke_width(2);
        let anno = if *dashed {
            ch.draw_series(DashedLineSeries::new(pts, 6, 4, style))?
        } else {
            ch.draw_series(LineSeries::new(pts, style))?
        };
        if let Some(l) = label {
            anno.label(l.as_str()).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2))
            });
        }
    }
    for (name, dashed) in [(styles.0, false), (styles.1, true)] {
        ch.draw_series(std::iter::empty::<PathElement<(f64, f64)>>())?
            .label(name)
            .legend(move |(x, y)| {
                // Two segments: with a gap between them when dashed.
                let gap = if dashed { 4 } else { 0 };
                EmptyElement::at((x, y))
                    + PathElement::new(vec![(0, 0), (7, 0)], BLACK.stroke_width(2))
                    + PathElement::new(vec![(7 + gap, 0), (18, 0)], BLACK.stroke_width(2))
            });
    }
    ch.configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT, 11))
        .position(SeriesLabelPosition::UpperRight)
        .draw()?;
    Ok(())
}

/// Both sides' curves of `obs` for every swept value, linear (arithmetic
/// mean) beside log y (geometric mean).
fn overlay_chart(
    title: &str,
    y_desc: &str,
    curves: &[Curve<'_>],
    styles: (&str, &str),
    t_max: f64,
) -> Result<String, DE> {
    let base = ChartOpts {
        title: "linear (the study's view): arithmetic mean",
        y_desc,
        bands: false,
        log_y: false,
        stat: Stat::Mean,
        t_max,
        title_size: 14,
    };
    lin_log_panels(
        title,
        H + 140,
        base,
        "log y (after the impact): geometric mean",
        |area, o| overlay_panel(area, curves, styles, o),
    )
}

/// The default output folder: `compare-<A>-<B>` next to A.
pub fn default_out(a: &Path, b: &Path) -> PathBuf {
    let name = |p: &Path| {
        p.file_name()
            .and_then(|n| n.to_str())
            .unwrap_or("sweep")
            .to_string()
    };
    a.parent()
        .unwrap_or(Path::new("."))
        .join(format!("compare-{}-{}", name(a), name(b)))
}

/// Write `<out>/index.html` and `<out>/fig/*.svg` setting sweep `a` beside
/// sweep `b`. Both must sweep the same keys; points are matched by their
/// swept values. Returns the page's path.
pub fn build_compare(a: &Path, b: &Path, out: &Path) -> Result<PathBuf, ReportError> {
    let sa = Side::load(a)?;
    let sb = Side::load(b)?;
    let (ka, kb) = (&sa.data.axis_columns, &sb.data.axis_columns);
    let mut sorted = (ka.clone(), kb.clone());
    sorted.0.sort();
    sorted.1.sort();
    if sorted.0 != sorted.1 {
        return Err(ReportError::Other(format!(
            "{} sweeps [{}] and {} sweeps [{}]: compare needs the same swept keys",
            a.display(),
            ka.join(", "),
            b.display(),
            kb.join(", ")
        )));
    }
    let (la, lb) = if sa.label == sb.label {
        (
            format!("A: {} ({})", sa.label, a.display()),
            format!("B: {} ({})", sb.label, b.display()),
        )
    } else {
        (sa.label.clone(), sb.label.clone())
    };
    let pairs = pair_points(&sa.data, &sb.data);
    let t_max = sa.agg.t_max.max(sb.agg.t_max).max(1e-9);
    let group = x_group(&sa.data);
    let x_key = if group.is_empty() {
        "point".to_string()
    } else {
        group.join(" / ")
    };
    let value_of = |pa: Option<&Point>, pb: Option<&Point>| -> String {
        let p = pa.or(pb).expect("a pair has a point");
        let v: Vec<&str> = p
            .axis_values
            .iter()
            .filter(|(k, _)| group.is_empty() || group.contains(k))
            .map(|(_, v)| v.as_str())
            .collect();
        if v.is_empty() {
            p.label()
        } else {
            v.join(" / ")
        }
    };

    let mut sink = FigureSink::new(out, "neither sweep has this data")?;
    let styles = (format!("solid: {la}"), format!("dashed: {lb}"));

    // Overlays: every swept value, both sides.
    for (obs, short, what, ylab, mirror) in [
        (
            Observable::KineticEnergy,
            "ke",
            "Kinetic energy",
            "kinetic energy [J]",
            "Figs 7, 11, 15, 19",
        ),
        (
            Observable::BallSpeed,
            "speed",
            "Ball speed",
            "ball speed [m/s]",
            "Figs 8, 16",
        ),
    ] {
        let mut curves: Vec<Curve> = Vec::new();
        for (i, (pa, pb)) in pairs.iter().enumerate() {
            let v = value_of(*pa, *pb);
            if let Some(band) = pa.and_then(|p| sa.band(p, obs)) {
                curves.push((Some(v.clone()), color(i), false, band));
            }
            if let Some(band) = pb.and_then(|p| sb.band(p, obs)) {
                let l = pa.and_then(|p| sa.band(p, obs)).is_none().then_some(v);
                curves.push((l, color(i), true, band));
            }
        }
        let title = format!("{what} vs time: {la} and {lb}");
        let svg = drawn(!curves.is_empty(), || {
            overlay_chart(&title, ylab, &curves, (&styles.0, &styles.1), t_max)
        });
        sink.emit(
            &format!("{short}_overlay"),
            "Both sweeps on shared axes",
            Placement::Gallery,
            caption(
                "overlay",
                minijinja::context! { what, x_key, a => la, b => lb, mirror },
            )?,
            svg,
            &title,
        )?;
    }

    // Per swept value: both sides with their bands.
    for (i, (pa, pb)) in pairs.iter().enumerate() {
        let v = value_of(*pa, *pb);
        for (obs, short, what, ylab) in [
            (
                Observable::KineticEnergy,
                "ke",
                "Kinetic energy",
                "kinetic energy [J]",
            ),
            (
                Observable::BallSpeed,
                "speed",
                "Ball speed",
                "ball speed [m/s]",
            ),
        ] {
            let mut curves: Vec<(String, RGBColor, &Band)> = Vec::new();
            if let Some(b) = pa.and_then(|p| sa.band(p, obs)) {
                curves.push((la.clone(), color(0), b));
            }
            if let Some(b) = pb.and_then(|p| sb.band(p, obs)) {
                curves.push((lb.clone(), color(3), b));
            }
            let title = format!("{what} vs time — {x_key} = {v}");
            let svg = drawn(!curves.is_empty(), || {
                lin_log_chart(&title, ylab, &curves, true, t_max)
            });
            sink.emit(
                &format!("{short}_p{i}"),
                "Per swept value",
                Placement::Gallery,
                caption(
                    "per_value",
                    minijinja::context! { what, x_key, value => v, a => la, b => lb },
                )?,
                svg,
                &title,
            )?;
        }
    }

    // Summaries against the swept value, one series per side.
    let union: Vec<&Point> = pairs.iter().map(|(pa, pb)| pa.or(*pb).unwrap()).collect();
    let (xs, xl) = x_positions(&union, &group);
    type Getter<'g> = &'g dyn Fn(&Side, &Point) -> Option<(f64, f64, usize)>;
    let summaries: [(&str, &str, &str, Getter); 6] = [
        (
            "tstab",
            "Time to stabilisation (the stop rule)",
            "time [s]",
            &|s: &Side, p: &Point| s.metric(p, Metric::TimeToStabilisation),
        ),
        (
            "settled",
            "Bed settled (KE below 1e-4 of its peak for good)",
            "time [s]",
            &|s: &Side, p: &Point| s.metric(p, Metric::BedSettleTime),
        ),
        (
            "ke_early",
            "Kinetic energy at t = 0.01 s",
            "kinetic energy [J]",
            &|s: &Side, p: &Point| s.stat_at(p, Observable::KineticEnergy, KE_AT),
        ),
        (
            "speed_early",
            "Ball speed at t = 0.02 s",
            "ball speed [m/s]",
            &|s: &Side, p: &Point| s.stat_at(p, Observable::BallSpeed, SPEED_AT),
        ),
        (
            "ke_late",
            "Kinetic energy at t = 0.6 s",
            "kinetic energy [J]",
            &|s: &Side, p: &Point| s.stat_at(p, Observable::KineticEnergy, KE_LATE_AT),
        ),
        (
            "depth",
            "Maximum penetration depth",
            "max depth [m]",
            &|s: &Side, p: &Point| s.metric(p, Metric::MaxDepth),
        ),
    ];
    for (short, what, ylab, get) in summaries {
        let series: Vec<ErrorSeries> = [(&sa, &la, 0usize, 0usize), (&sb, &lb, 1, 3)]
            .into_iter()
            .map(|(side, label, which, c)| {
                let pts = pairs
                    .iter()
                    .zip(&xs)
                    .filter_map(|(pp, &x)| {
                        let p = if which == 0 { pp.0 } else { pp.1 }?;
                        let (m, s, _) = get(side, p)?;
                        Some((x, m, s))
                    })
                    .collect::<Vec<_>>();
                (label.clone(), color(c), pts)
            })
            .filter(|s| !s.2.is_empty())
            .collect();
        let title = format!("{what} against {x_key}");
        let svg = drawn(!series.is_empty(), || {
            errorbar_chart(&title, &x_desc(&group), ylab, &series, xl.as_deref())
        });
        sink.emit(
            &format!("sum_{short}"),
            "Summaries against the swept value",
            Placement::Gallery,
            caption(
                "summary",
                minijinja::context! { what, x_key, a => la, b => lb },
            )?,
            svg,
            &title,
        )?;
    }

    let html = page(
        &sa,
        &sb,
        (&la, &lb),
        &pairs,
        &value_of,
        &x_key,
        &sink.figs,
        out,
    )?;
    let path = out.join("index.html");
    write_atomic(&path, html.as_bytes())?;
    Ok(path)
}

/// The caption `name` of `compare_captions.txt`.
fn caption(name: &str, args: minijinja::Value) -> Result<String, ReportError> {
    html::caption("compare_captions.txt", name, args)
}

/// A relative link from `out` to `target` (both folders), for the page.
fn relative(out: &Path, target: &Path) -> String {
    let abs = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
    let (o, t) = (abs(out), abs(target));
    let oc: Vec<_> = o.components().collect();
    let tc: Vec<_> = t.components().collect();
    let common = oc.iter().zip(&tc).take_while(|(a, b)| a == b).count();
    let mut s = String::new();
    for _ in common..oc.len() {
        s.push_str("../");
    }
    for c in &tc[common..] {
        s.push_str(&c.as_os_str().to_string_lossy());
        s.push('/');
    }
    s
}

fn cell(v: Option<(f64, f64, usize)>, digits: usize) -> String {
    match v {
        Some((m, s, n)) if n > 1 => format!("{m:.digits$} ± {s:.digits$}"),
        Some((m, _, _)) => format!("{m:.digits$}"),
        None => "–".into(),
    }
}

/// One side's row of the page's first table.
#[derive(Serialize)]
struct SideRow<'a> {
    tag: &'static str,
    dir: String,
    profile: &'static str,
    description: &'a str,
    done: usize,
    runs: usize,
    link: String,
    name: &'a str,
}

/// A swept value's row of the side-by-side table: its value, then A's and
/// B's cell of each column.
#[derive(Serialize)]
struct PairRow {
    value: String,
    cells: Vec<(String, String)>,
}

/// A figure as the page lists it.
#[derive(Serialize)]
struct FigureView<'a> {
    file: &'a str,
    caption: &'a str,
    wide: bool,
    /// The section heading before it ("" for none).
    heading: &'a str,
}

/// A base parameter that differs: its key, A's value, B's.
#[derive(Serialize)]
struct DifferRow<'a> {
    key: &'a str,
    a: String,
    b: String,
}

#[allow(clippy::too_many_arguments)]
fn page(
    sa: &Side,
    sb: &Side,
    (la, lb): (&str, &str),
    pairs: &[(Option<&Point>, Option<&Point>)],
    value_of: &dyn Fn(Option<&Point>, Option<&Point>) -> String,
    x_key: &str,
    figs: &[Figure],
    out: &Path,
) -> Result<String, ReportError> {
    let sides: Vec<SideRow> = [("A (solid, blue)", sa), ("B (dashed, red)", sb)]
        .into_iter()
        .map(|(tag, s)| SideRow {
            tag,
            dir: s.dir.display().to_string(),
            profile: s.data.info.base.profile.name(),
            description: &s.data.info.description,
            done: s.data.runs.iter().filter(|r| r.done()).count(),
            runs: s.data.runs.len(),
            link: relative(out, &s.dir),
            name: &s.data.info.name,
        })
        .collect();
    let warnings: Vec<&String> = sa.data.warnings.iter().chain(&sb.data.warnings).collect();
    let only: Vec<String> = pairs
        .iter()
        .filter(|(a, b)| a.is_none() || b.is_none())
        .map(|(a, b)| {
            format!(
                "{} = {} (only in {})",
                x_key,
                value_of(*a, *b),
                if a.is_some() { la } else { lb }
            )
        })
        .collect();

    // The side-by-side table.
    let rows: Vec<PairRow> = pairs
        .iter()
        .map(|(pa, pb)| {
            let both = |f: &dyn Fn(&Side, &Point) -> String| -> (String, String) {
                (
                    pa.map_or("–".into(), |p| f(sa, p)),
                    pb.map_or("–".into(), |p| f(sb, p)),
                )
            };
            let cells = vec![
                both(&|s, p| {
                    s.data
                        .runs
                        .iter()
                        .filter(|r| r.point == p.point && r.done())
                        .count()
                        .to_string()
                }),
                both(&|s, p| cell(s.stat_at(p, Observable::KineticEnergy, KE_AT), 1)),
                both(&|s, p| cell(s.stat_at(p, Observable::BallSpeed, SPEED_AT), 2)),
                both(&|s, p| {
                    s.later_hump(p)
                        .map_or("–".into(), |(t, e)| format!("{t:.3} ({e:.2} J)"))
                }),
                both(&|s, p| cell(s.metric(p, Metric::TimeToStabilisation), 3)),
                both(&|s, p| cell(s.metric(p, Metric::BedSettleTime), 3)),
                both(&|s, p| cell(s.stat_at(p, Observable::KineticEnergy, KE_LATE_AT), 2)),
            ];
            PairRow {
                value: value_of(*pa, *pb),
                cells,
            }
        })
        .collect();

    // Figures by section.
    let mut section = "";
    let figures: Vec<FigureView> = figs
        .iter()
        .map(|f| {
            let heading = if f.section != section {
                section = &f.section;
                section
            } else {
                ""
            };
            FigureView {
                file: &f.file,
                caption: &f.caption,
                wide: ["_overlay", "/ke_p", "/speed_p"]
                    .iter()
                    .any(|k| f.file.contains(k)),
                heading,
            }
        })
        .collect();

    // What differs between the two sweeps' base parameters.
    let flat = |s: &Side| {
        let mut m = BTreeMap::new();
        if let Ok(v) = serde_json::to_value(&s.data.info.base) {
            flatten(&v, "", &mut m);
        }
        m
    };
    let (fa, fb) = (flat(sa), flat(sb));
    let keys: std::collections::BTreeSet<&String> = fa.keys().chain(fb.keys()).collect();
    let text = |v: Option<&Value>| v.map_or("–".to_string(), value_text);
    let differ: Vec<DifferRow> = keys
        .into_iter()
        .filter(|k| fa.get(*k) != fb.get(*k) && !["name", "description"].contains(&k.as_str()))
        .map(|k| DifferRow {
            key: k,
            a: text(fa.get(k)),
            b: text(fb.get(k)),
        })
        .collect();

    html::render(
        "compare.html",
        minijinja::context! {
            title => format!("{la} beside {lb}"),
            css => html::safe(super::page::CSS),
            sides,
            warnings,
            only => only.join("; "),
            hump_after => HUMP_AFTER.to_string(),
            settle_fraction => format!("{SETTLE_FRACTION:.0e}"),
            x_key,
            ke_at => KE_AT.to_string(),
            speed_at => SPEED_AT.to_string(),
            ke_late_at => KE_LATE_AT.to_string(),
            rows,
            figures,
            differ,
            label_a => la,
            label_b => lb,
            dir_a => sa.dir.display().to_string(),
            dir_b => sb.dir.display().to_string(),
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A curve sampled every 1 ms to 0.7 s: `f(t)`.
    fn curve(f: impl Fn(f64) -> f64) -> (Vec<f64>, Vec<f64>) {
        let t: Vec<f64> = (0..=700).map(|k| k as f64 * 1e-3).collect();
        let ke = t.iter().map(|&t| f(t)).collect();
        (t, ke)
    }

    fn bump(t: f64, at: f64, height: f64) -> f64 {
        height * (-((t - at) / 0.04).powi(2)).exp()
    }

    #[test]
    fn a_hump_below_the_impact_tail_is_found() {
        // The study-code shape: 20 J at 0.1 s decaying, a 15 J hump at 0.45 s.
        let (t, ke) = curve(|t| 60.0 * (-t / 0.09).exp() + bump(t, 0.45, 15.0) + 0.5);
        let (at, v) = later_hump(&t, &ke).unwrap();
        assert!((at - 0.45).abs() < 0.005, "{at}");
        assert!(v > 15.0 && v < ke[100], "{v}");
    }

    #[test]
    fn a_hump_above_the_impact_tail_is_found_at_its_top() {
        let (t, ke) = curve(|t| 30.0 * (-t / 0.05).exp() + bump(t, 0.3, 40.0) + 0.1);
        let (at, _) = later_hump(&t, &ke).unwrap();
        assert!((at - 0.3).abs() < 0.002, "{at}");
    }

    #[test]
    fn a_decay_with_a_buzzing_tail_has_no_hump() {
        // 0.5 J of buzz, ± 60 %, under a decay from 20 J: rises of 1.5x its
        // low value, far below a tenth of the curve at 0.1 s.
        let (t, ke) = curve(|t| 60.0 * (-t / 0.09).exp() + 0.5 * (1.0 + 0.6 * (t * 700.0).sin()));
        assert_eq!(later_hump(&t, &ke), None);
        // Monotone: none; a rise at the very last sample: none.
        let (t, ke) = curve(|t| 60.0 * (-t / 0.09).exp());
        assert_eq!(later_hump(&t, &ke), None);
        let (t, mut ke) = curve(|t| 60.0 * (-t / 0.09).exp());
        *ke.last_mut().unwrap() = 50.0;
        assert_eq!(later_hump(&t, &ke), None);
    }
}
