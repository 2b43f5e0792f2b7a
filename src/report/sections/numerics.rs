//! The numerics sections of a report: error against run time for
//! every sweep (the energy residual of each run against its wall time), the
//! work–precision study of a sweep over `integrator.scheme` × the time step
//! (errors against wall time and against dt, fitted orders, the cheapest
//! scheme at each error), and the stability map of a sweep whose runs were
//! checked against their predicted limits.
//!
//! Errors come from what the runs stored: a collision probe's measured
//! restitution, contact time and largest overlap against their closed forms
//! (`meta.json` `collision`), or for scenes with a ball, the ball's
//! trajectory against the run at the smallest time step of the same seed
//! (the reference; `[[sweep.extra]]` adds it to a sweep).

use std::collections::BTreeMap;

use plotters::coord::combinators::IntoLogRange;
use plotters::prelude::*;

use super::Rendered;
use crate::engine::run::Instability;
use crate::report::chart::{
    Area, DE, FONT, FigureSink, H, LogLogSeries, Placement, W, color, loglog,
};
use crate::report::data::{RunInfo, RunSeries, SweepData};
use crate::report::stats::mean_sd;
use crate::report::{ReportError, html};
use crate::scenario::params::Scheme;
use crate::store::Observable;
use crate::store::Status;
use serde::Serialize;

/// The window after the first contact over which problem (b) compares the
/// ball's trajectory [s].
pub const IMPACT_WINDOW: f64 = 0.03;

/// A scheme's colour: the toolkit's first four, in the schemes' order.
fn scheme_color(s: Scheme) -> RGBColor {
    color(match s {
        Scheme::Beeman => 0,
        Scheme::Verlet => 1,
        Scheme::Euler => 2,
        Scheme::Gear => 3,
    })
}

/// One point of a work–precision curve: a (scheme, dt) averaged over its
/// done repetitions.
#[derive(Debug, Clone, Copy)]
pub struct WpPoint {
    pub dt: f64,
    pub wall: f64,
    pub error: f64,
    pub n: usize,
}

/// One error measure of a work–precision study.
#[derive(Debug, Clone)]
pub struct Metric {
    pub name: &'static str,
    pub unit: &'static str,
    pub curves: BTreeMap<Scheme, Vec<WpPoint>>,
    /// Below this error a smaller dt buys nothing (seed-to-seed spread).
    pub floor: Option<f64>,
}

/// A least-squares slope of log error against log dt, and its range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Order {
    pub slope: f64,
    pub dt_lo: f64,
    pub dt_hi: f64,
    pub points: usize,
}

/// The fitted order of a curve over the points whose error lies above
/// `floor` (and is > 0): least squares of log10 error on log10 dt. None with
/// fewer than 3 such points.
pub fn fit_order(points: &[WpPoint], floor: Option<f64>) -> Option<Order> {
    let f = floor.unwrap_or(0.0);
    let pts: Vec<(f64, f64)> = points
        .iter()
        .filter(|p| p.error > 0.0 && p.error.is_finite() && p.error > 2.0 * f && p.dt > 0.0)
        .map(|p| (p.dt.log10(), p.error.log10()))
        .collect();
    if pts.len() < 3 {
        return None;
    }
    let n = pts.len() as f64;
    let (sx, sy) = pts.iter().fold((0.0, 0.0), |(a, b), (x, y)| (a + x, b + y));
    let (mx, my) = (sx / n, sy / n);
    let (mut sxx, mut sxy) = (0.0, 0.0);
    for (x, y) in &pts {
        sxx += (x - mx) * (x - mx);
        sxy += (x - mx) * (y - my);
    }
    let lo = pts.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
    let hi = pts.iter().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max);
    Some(Order {
        slope: sxy / sxx,
        dt_lo: 10f64.powf(lo),
        dt_hi: 10f64.powf(hi),
        points: pts.len(),
    })
}

/// The cheapest scheme at each error level (decades): the scheme with the
/// shortest wall time among the points at or below the level.
pub fn cheapest(m: &Metric) -> Vec<(f64, Scheme, WpPoint)> {
    let all: Vec<f64> = m
        .curves
        .values()
        .flatten()
        .map(|p| p.error)
        .filter(|e| *e > 0.0 && e.is_finite())
        .collect();
    let (Some(lo), Some(hi)) = (
        all.iter().cloned().reduce(f64::min),
        all.iter().cloned().reduce(f64::max),
    ) else {
        return Vec::new();
    };
    let mut out = Vec::new();
    let mut k = hi.log10().floor() as i32;
    while 10f64.powi(k) >= lo {
        let level = 10f64.powi(k);
        let best = m
            .curves
            .iter()
            .flat_map(|(s, pts)| pts.iter().map(move |p| (*s, *p)))
            .filter(|(_, p)| p.error <= level)
            .min_by(|a, b| a.1.wall.total_cmp(&b.1.wall));
        if let Some((s, p)) = best {
            out.push((level, s, p));
        }
        k -= 1;
    }
    out
}

/// The mean of `v`; None when empty.
fn mean(v: &[f64]) -> Option<f64> {
    mean_sd(v).map(|(m, _)| m)
}

fn wall_of(r: &RunInfo) -> Option<f64> {
    r.meta
        .as_ref()
        .and_then(|m| m.wall_time_min_s.or(Some(m.wall_time_s)))
}

/// Average per-run errors into curves: (scheme, dt) → mean error and wall.
fn curves(rows: &[(Scheme, f64, f64, f64)]) -> BTreeMap<Scheme, Vec<WpPoint>> {
    // (scheme, dt bits) → (errors, wall times, dt)
    type Acc = (Vec<f64>, Vec<f64>, f64);
    let mut by: BTreeMap<(Scheme, u64), Acc> = BTreeMap::new();
    for &(s, dt, wall, err) in rows {
        let e = by
            .entry((s, dt.to_bits()))
            .or_insert((Vec::new(), Vec::new(), dt));
        e.0.push(err);
        e.1.push(wall);
    }
    let mut out: BTreeMap<Scheme, Vec<WpPoint>> = BTreeMap::new();
    for ((s, _), (errs, walls, dt)) in by {
        if let (Some(error), Some(wall)) = (mean(&errs), mean(&walls)) {
            out.entry(s).or_default().push(WpPoint {
                dt,
                wall,
                error,
                n: errs.len(),
            });
        }
    }
    for v in out.values_mut() {
        v.sort_by(|a, b| a.dt.total_cmp(&b.dt));
    }
    out
}

/// The collision probe's three errors.
fn collision_metrics(d: &SweepData) -> Vec<Metric> {
    let mut rows: [Vec<(Scheme, f64, f64, f64)>; 3] = Default::default();
    for r in d.runs.iter().filter(|r| r.done()) {
        let (Some(m), Some(wall)) = (r.meta.as_ref().and_then(|m| m.collision), wall_of(r)) else {
            continue;
        };
        let s = r.params.integrator.scheme;
        let (e1, e2, e3) = m.errors();
        for (k, e) in [e1, e2, e3].into_iter().enumerate() {
            if let Some(e) = e.filter(|e| e.is_finite()) {
                rows[k].push((s, m.dt, wall, e));
            }
        }
    }
    let names = ["restitution", "contact duration", "largest overlap"];
    rows.iter()
        .zip(names)
        .filter(|(r, _)| !r.is_empty())
        .map(|(r, name)| Metric {
            name,
            unit: "relative error",
            curves: curves(r),
            floor: None,
        })
        .collect()
}

/// A run's ball trajectory: (t, z, speed) in time order, its largest
/// penetration depth and its first contact (depth > 0).
struct Ball {
    t: Vec<f64>,
    z: Vec<f64>,
    v: Vec<f64>,
    max_depth: Option<f64>,
    first_contact: Option<f64>,
}

fn ball_of(s: &RunSeries) -> Option<Ball> {
    let z = s.cols.get(Observable::BallZ.name())?;
    let v = s.cols.get(Observable::BallSpeed.name())?;
    let depth = s.cols.get(Observable::BallDepth.name())?;
    let mut b = Ball {
        t: Vec::new(),
        z: Vec::new(),
        v: Vec::new(),
        max_depth: None,
        first_contact: None,
    };
    for i in 0..s.t.len() {
        if let (Some(zi), Some(vi)) = (z[i], v[i]) {
            b.t.push(s.t[i]);
            b.z.push(zi);
            b.v.push(vi);
        }
        if let Some(x) = depth[i] {
            b.max_depth = Some(b.max_depth.map_or(x, |m: f64| m.max(x)));
            if x > 0.0 && b.first_contact.is_none() {
                b.first_contact = Some(s.t[i]);
            }
        }
    }
    (b.t.len() > 1).then_some(b)
}

/// `y` of a run at time `t`, linearly between its samples (exact when the
/// run has a sample at `t`); None outside its samples.
fn at(t_run: &[f64], y: &[f64], t: f64) -> Option<f64> {
    let k = t_run.partition_point(|&x| x < t);
    if k < t_run.len() && (t_run[k] - t).abs() <= 1e-12 * t.abs().max(1.0) {
        return Some(y[k]);
    }
    if k == 0 || k >= t_run.len() {
        return None;
    }
    let (t0, t1) = (t_run[k - 1], t_run[k]);
    Some(y[k - 1] + (y[k] - y[k - 1]) * (t - t0) / (t1 - t0))
}

/// Largest |run − reference| of `pick` (z or speed) over the reference's
/// sample times in [from, to].
fn max_diff(run: &Ball, reference: &Ball, speed: bool, from: f64, to: f64) -> Option<f64> {
    let (yr, yo) = if speed {
        (&reference.v, &run.v)
    } else {
        (&reference.z, &run.z)
    };
    reference
        .t
        .iter()
        .zip(yr)
        .filter(|(t, _)| **t >= from && **t <= to)
        .filter_map(|(&t, &y)| at(&run.t, yo, t).map(|x| (x - y).abs()))
        .reduce(f64::max)
}

/// The impact problems (b) and (c): the ball against the reference run of
/// its seed (the smallest dt among the done runs of that seed).
fn impact_metrics(d: &SweepData) -> Vec<Metric> {
    // Done runs with ball series, by seed.
    let mut by_seed: BTreeMap<u64, Vec<(usize, f64)>> = BTreeMap::new();
    for (k, r) in d.runs.iter().enumerate() {
        if d.series.contains_key(&k) && r.done() {
            by_seed
                .entry(r.seed)
                .or_default()
                .push((k, r.params.integrator.dt));
        }
    }
    let mut rows: [Vec<(Scheme, f64, f64, f64)>; 4] = Default::default();
    let mut refs: Vec<Ball> = Vec::new();
    for runs in by_seed.values() {
        let Some(&(kref, _)) = runs.iter().min_by(|a, b| a.1.total_cmp(&b.1)) else {
            continue;
        };
        let Some(reference) = ball_of(&d.series[&kref]) else {
            continue;
        };
        let Some(c0) = reference.first_contact else {
            continue;
        };
        let (w0, w1) = (c0, c0 + IMPACT_WINDOW);
        for &(k, dt) in runs {
            if k == kref {
                continue;
            }
            let (Some(b), Some(wall)) = (ball_of(&d.series[&k]), wall_of(&d.runs[k])) else {
                continue;
            };
            let s = d.runs[k].params.integrator.scheme;
            let errs = [
                max_diff(&b, &reference, false, w0, w1),
                max_diff(&b, &reference, true, w0, w1),
                b.max_depth
                    .zip(reference.max_depth)
                    .map(|(a, r)| (a - r).abs()),
                max_diff(&b, &reference, false, f64::NEG_INFINITY, f64::INFINITY),
            ];
            for (i, e) in errs.into_iter().enumerate() {
                if let Some(e) = e {
                    rows[i].push((s, dt, wall, e));
                }
            }
        }
        refs.push(reference);
    }
    // The seed-to-seed spread of the whole-shot metric: the same distance
    // between the references of two seeds, averaged over pairs.
    let mut spread = Vec::new();
    for i in 0..refs.len() {
        for j in i + 1..refs.len() {
            if let Some(x) = max_diff(&refs[i], &refs[j], false, f64::NEG_INFINITY, f64::INFINITY) {
                spread.push(x);
            }
        }
    }
    let names: [(&str, &str); 4] = [
        ("ball height, first 30 ms after contact", "m"),
        ("ball speed, first 30 ms after contact", "m/s"),
        ("largest penetration depth", "m"),
        ("ball height, whole shot", "m"),
    ];
    rows.iter()
        .zip(names)
        .enumerate()
        .filter(|(_, (r, _))| !r.is_empty())
        .map(|(i, (r, (name, unit)))| Metric {
            name,
            unit,
            curves: curves(r),
            floor: if i == 3 { mean(&spread) } else { None },
        })
        .collect()
}

fn wp_svg(m: &Metric) -> Result<String, DE> {
    let mut s = String::new();
    {
        let root = SVGBackend::with_string(&mut s, (2 * W, H)).into_drawing_area();
        root.fill(&WHITE)?;
        let root = root.titled(&format!("Error of the {}", m.name), (FONT, 18))?;
        let halves = root.split_evenly((1, 2));
        let by = |f: &dyn Fn(&WpPoint) -> f64| -> Vec<LogLogSeries> {
            m.curves
                .iter()
                .map(|(s, pts)| {
                    let xy = pts.iter().map(|p| (f(p), p.error)).collect();
                    (s.name(), scheme_color(*s), xy)
                })
                .collect()
        };
        let y = format!("{} [{}]", m.name, m.unit);
        loglog(
            &halves[0],
            "against wall time (shortest of the timed repeats)",
            "wall time [s]",
            &y,
            &by(&|p| p.wall),
            m.floor,
            SeriesLabelPosition::UpperRight,
        )?;
        loglog(
            &halves[1],
            "against the time step",
            "dt [s]",
            &y,
            &by(&|p| p.dt),
            m.floor,
            SeriesLabelPosition::LowerRight,
        )?;
        root.present()?;
    }
    Ok(s)
}

/// Every run's energy residual against its wall time (all sweeps).
fn residual_svg(d: &SweepData) -> Result<Option<String>, DE> {
    let mut by: BTreeMap<Scheme, Vec<(f64, f64)>> = BTreeMap::new();
    for r in &d.runs {
        let Some(m) = &r.meta else { continue };
        if let (Some(res), Some(wall)) = (m.max_energy_residual_ratio, wall_of(r))
            && res > 0.0
            && wall > 0.0
        {
            by.entry(r.params.integrator.scheme)
                .or_default()
                .push((wall, res));
        }
    }
    if by.is_empty() {
        return Ok(None);
    }
    let mut s = String::new();
    {
        let root = SVGBackend::with_string(&mut s, (W, H)).into_drawing_area();
        root.fill(&WHITE)?;
        let pts: Vec<(f64, f64)> = by.values().flatten().copied().collect();
        let lo = |f: fn(&(f64, f64)) -> f64| pts.iter().map(f).fold(f64::INFINITY, f64::min) / 2.0;
        let hi = |f: fn(&(f64, f64)) -> f64| pts.iter().map(f).fold(0.0, f64::max) * 2.0;
        let mut chart = ChartBuilder::on(&root)
            .caption("Energy residual against wall time, per run", (FONT, 16))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(
                (lo(|p| p.0)..hi(|p| p.0)).log_scale(),
                (lo(|p| p.1)..hi(|p| p.1)).log_scale(),
            )?;
        chart
            .configure_mesh()
            .x_desc("wall time [s]")
            .y_desc("largest |residual| / available energy")
            .x_label_formatter(&|v| format!("{v:.0e}"))
            .y_label_formatter(&|v| format!("{v:.0e}"))
            .label_style((FONT, 12))
            .draw()?;
        for (sch, v) in &by {
            let c = scheme_color(*sch);
            chart
                .draw_series(v.iter().map(|p| Circle::new(*p, 4, c.filled())))?
                .label(sch.name())
                .legend(move |(x, y)| Circle::new((x + 7, y), 4, c.filled()));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font((FONT, 12))
            .draw()?;
        root.present()?;
    }
    Ok(Some(s))
}

/// The outcome of a run for the stability map: a run stopped because it
/// made energy is told apart from one that blew up (non-finite state,
/// overlap too deep).
fn outcome(r: &RunInfo) -> Option<(&'static str, RGBColor)> {
    let m = r.meta.as_ref()?;
    Some(match m.status {
        Status::Done => ("ran", RGBColor(44, 160, 44)),
        Status::Unstable => {
            let cause = [&m.settle, &m.shot]
                .into_iter()
                .flatten()
                .find_map(|o| o.cause);
            match cause {
                Some(c) if c.made_energy() => ("stopped: made energy", RGBColor(214, 39, 40)),
                Some(Instability::Chatter) => ("stopped: chattered", RGBColor(227, 119, 194)),
                _ => ("stopped: blew up", RGBColor(140, 20, 20)),
            }
        }
        Status::Refused => ("refused at preflight", RGBColor(127, 127, 127)),
        Status::Escaped => ("escaped", RGBColor(255, 127, 14)),
        Status::TimeLimit => ("time limit", RGBColor(148, 103, 189)),
        Status::Failed => ("failed", RGBColor(0, 0, 0)),
    })
}

/// A run's largest energy gain over its phases, as a fraction of the
/// available energy.
fn gain_of(r: &RunInfo) -> Option<f64> {
    let m = r.meta.as_ref()?;
    [&m.settle, &m.shot]
        .into_iter()
        .flatten()
        .map(|o| o.energy.max_gain_ratio)
        .reduce(f64::max)
}

/// The predicted stability limit of a run's scene [s] (the smallest over
/// its contacts, dense-packing factor included).
fn predicted_limit(r: &RunInfo) -> Option<f64> {
    let pf = r.meta.as_ref()?.preflight.as_ref()?;
    pf.rows
        .iter()
        .filter_map(|row| row.limit_dt)
        .reduce(f64::min)
}

/// One run on the stability map.
struct MapPoint {
    /// dt / predicted limit.
    x: f64,
    scheme: Scheme,
    what: &'static str,
    color: RGBColor,
    overlap: Option<f64>,
    gain: Option<f64>,
}

/// Stability map, overlaps and energy gains against dt / predicted limit.
fn stability_svg(d: &SweepData) -> Result<Option<String>, DE> {
    let mut pts: Vec<MapPoint> = Vec::new();
    for (k, r) in d.runs.iter().enumerate() {
        let (Some(lim), Some((what, c))) = (predicted_limit(r), outcome(r)) else {
            continue;
        };
        let x = r.params.integrator.dt / lim;
        let ov = d.series.get(&k).and_then(|s| s.max_overlap_all);
        pts.push(MapPoint {
            x,
            scheme: r.params.integrator.scheme,
            what,
            color: c,
            overlap: ov,
            gain: gain_of(r),
        });
    }
    if pts.len() < 2 {
        return Ok(None);
    }
    let mut s = String::new();
    {
        let root = SVGBackend::with_string(&mut s, (3 * W, H)).into_drawing_area();
        root.fill(&WHITE)?;
        let root = root.titled(
            "Stability: dt against the preflight's predicted limit",
            (FONT, 18),
        )?;
        let thirds = root.split_evenly((1, 3));
        let x0 = pts.iter().map(|p| p.x).fold(f64::INFINITY, f64::min) / 1.5;
        let x1 = pts.iter().map(|p| p.x).fold(0.0, f64::max) * 1.5;
        let schemes: Vec<Scheme> = {
            let mut v: Vec<Scheme> = pts.iter().map(|p| p.scheme).collect();
            v.sort();
            v.dedup();
            v
        };
        let row = |s: Scheme| schemes.iter().position(|x| *x == s).unwrap_or(0) as f64;
        let mut chart = ChartBuilder::on(&thirds[0])
            .caption("outcome per run", (FONT, 15))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(110)
            .build_cartesian_2d((x0..x1).log_scale(), -0.6..(schemes.len() as f64 - 0.4))?;
        let names: Vec<&str> = schemes.iter().map(|s| s.name()).collect();
        chart
            .configure_mesh()
            .x_desc("dt / predicted limit")
            .y_labels(schemes.len().max(2))
            .y_label_formatter(&|v| {
                let i = v.round();
                if (v - i).abs() < 1e-6 && i >= 0.0 {
                    names
                        .get(i as usize)
                        .map_or(String::new(), |s| s.to_string())
                } else {
                    String::new()
                }
            })
            .x_label_formatter(&|v| format!("{v:.2}"))
            .label_style((FONT, 12))
            .draw()?;
        chart.draw_series(std::iter::once(PathElement::new(
            vec![(1.0, -0.6), (1.0, schemes.len() as f64 - 0.4)],
            BLACK.stroke_width(1),
        )))?;
        let mut seen = std::collections::BTreeSet::new();
        let mut jitter: BTreeMap<(Scheme, u64), usize> = BTreeMap::new();
        for p in &pts {
            let (x, sch, what, c) = (p.x, p.scheme, p.what, p.color);
            let n = jitter.entry((sch, x.to_bits())).or_default();
            let y = row(sch) + 0.08 * (*n as f64) - 0.2;
            *n += 1;
            let series = chart.draw_series(std::iter::once(Circle::new((x, y), 5, c.filled())))?;
            if seen.insert(what) {
                series
                    .label(what)
                    .legend(move |(x, y)| Circle::new((x + 7, y), 5, c.filled()));
            }
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font((FONT, 12))
            .draw()?;
        let panel = |area: &Area<'_>,
                     title: &str,
                     y_desc: &str,
                     get: &dyn Fn(&MapPoint) -> Option<f64>|
         -> Result<(), DE> {
            let mut by: BTreeMap<Scheme, Vec<(f64, f64)>> = BTreeMap::new();
            for p in &pts {
                if let Some(y) = get(p).filter(|y| *y > 0.0 && y.is_finite()) {
                    by.entry(p.scheme).or_default().push((p.x, y));
                }
            }
            let series: Vec<LogLogSeries> = by
                .into_iter()
                .map(|(s, mut v)| {
                    v.sort_by(|a, b| a.0.total_cmp(&b.0));
                    (s.name(), scheme_color(s), v)
                })
                .collect();
            loglog(
                area,
                title,
                "dt / predicted limit",
                y_desc,
                &series,
                None,
                SeriesLabelPosition::UpperLeft,
            )
        };
        panel(
            &thirds[1],
            "largest overlap (runs that ran)",
            "overlap / smaller diameter",
            &|p| p.overlap,
        )?;
        panel(
            &thirds[2],
            "energy made (every run that stepped)",
            "largest gain / available energy",
            &|p| p.gain,
        )?;
        root.present()?;
    }
    Ok(Some(s))
}

/// The figures and the HTML of the numerics sections, written into the
/// sweep folder's `fig/`: the work–precision figures are in its HTML, the
/// others in the gallery.
pub fn render(d: &SweepData) -> Result<Rendered, ReportError> {
    let mut sink = FigureSink::new(&d.dir, "no stored run has this data")?;
    sink.emit(
        "residual_wall",
        "Error against run time",
        Placement::Gallery,
        caption("residual", minijinja::context! {})?,
        residual_svg(d),
        "Error against run time",
    )?;
    let stability = stability_svg(d);
    if matches!(&stability, Ok(Some(_))) && has_fraction_axis(d) {
        sink.emit(
            "stability_map",
            "Stability",
            Placement::Gallery,
            caption("stability", minijinja::context! {})?,
            stability,
            "Stability",
        )?;
    }
    let mut metrics = collision_metrics(d);
    let probe = !metrics.is_empty();
    metrics.extend(impact_metrics(d));
    let schemes_axis = d
        .axis_columns
        .iter()
        .any(|c| c == "integrator.scheme" || c.starts_with("integrator.dt"));
    if metrics.is_empty() || !schemes_axis {
        return Ok(Rendered::new(sink.figs, String::new()));
    }
    let orders: Vec<OrderRow> = metrics
        .iter()
        .flat_map(|m| {
            m.curves.iter().map(|(s, pts)| {
                let o = fit_order(pts, m.floor);
                OrderRow {
                    metric: m.name,
                    scheme: s.name(),
                    order: o.map_or("–".into(), |o| format!("{:.2}", o.slope)),
                    range: o.map_or("–".into(), |o| {
                        format!("{:.2e} – {:.2e}", o.dt_lo, o.dt_hi)
                    }),
                    points: o.map_or(0, |o| o.points),
                }
            })
        })
        .collect();
    let mut views = Vec::new();
    for (i, m) in metrics.iter().enumerate() {
        let file = sink.emit(
            &format!("wp_{i}"),
            "Work and precision",
            Placement::Embedded,
            caption("work_precision", minijinja::context! { metric => m.name })?,
            wp_svg(m).map(Some),
            "Work and precision",
        )?;
        views.push(MetricView {
            file,
            name: m.name,
            unit: m.unit,
            points: m
                .curves
                .iter()
                .flat_map(|(s, pts)| {
                    pts.iter().map(|p| PointRow {
                        scheme: s.name(),
                        dt: format!("{:.3e}", p.dt),
                        error: format!("{:.3e}", p.error),
                        wall: format!("{:.3e}", p.wall),
                        n: p.n,
                    })
                })
                .collect(),
            cheapest: cheapest(m)
                .into_iter()
                .map(|(level, s, p)| CheapestRow {
                    level: format!("{level:.0e}"),
                    scheme: s.name(),
                    dt: format!("{:.3e}", p.dt),
                    wall: format!("{:.3e}", p.wall),
                })
                .collect(),
        });
    }
    let html = html::render(
        "work_precision.html",
        minijinja::context! { probe, orders, metrics => views },
    )?;
    Ok(Rendered::new(sink.figs, html))
}

/// A row of the fitted orders.
#[derive(Serialize)]
struct OrderRow {
    metric: &'static str,
    scheme: &'static str,
    order: String,
    range: String,
    points: usize,
}

/// An error measure as its section shows it: figure, numbers, cheapest
/// scheme per error level.
#[derive(Serialize)]
struct MetricView {
    file: String,
    name: &'static str,
    unit: &'static str,
    points: Vec<PointRow>,
    cheapest: Vec<CheapestRow>,
}

#[derive(Serialize)]
struct PointRow {
    scheme: &'static str,
    dt: String,
    error: String,
    wall: String,
    n: usize,
}

#[derive(Serialize)]
struct CheapestRow {
    level: String,
    scheme: &'static str,
    dt: String,
    wall: String,
}

/// The caption `name` of `numerics_captions.txt`.
fn caption(name: &str, args: minijinja::Value) -> Result<String, ReportError> {
    html::caption("numerics_captions.txt", name, args)
}

fn has_fraction_axis(d: &SweepData) -> bool {
    d.axis_columns
        .iter()
        .any(|c| c == "integrator.dt_limit_fraction" || c == "integrator.dt")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pts(order: f64) -> Vec<WpPoint> {
        [1e-6, 2e-6, 4e-6, 8e-6, 1.6e-5]
            .iter()
            .map(|&dt: &f64| WpPoint {
                dt,
                wall: 1e-3 / dt,
                error: 3.0 * dt.powf(order),
                n: 1,
            })
            .collect()
    }

    #[test]
    fn fitted_order_recovers_a_power_law() {
        for k in [1.0, 2.0, 4.5] {
            let o = fit_order(&pts(k), None).unwrap();
            assert!((o.slope - k).abs() < 1e-9, "{o:?}");
            assert_eq!(o.points, 5);
        }
        // Points at the floor (the two finest, saturated) are left out.
        let mut p = pts(2.0);
        p[0].error = 1e-11;
        p[1].error = 1e-11;
        let o = fit_order(&p, Some(1e-11)).unwrap();
        assert_eq!(o.points, 3);
        assert!((o.slope - 2.0).abs() < 1e-9);
    }

    #[test]
    fn the_cheapest_scheme_wins_each_level() {
        let mut curves = BTreeMap::new();
        // Verlet reaches every error in half the time of Beeman.
        curves.insert(Scheme::Beeman, pts(1.0));
        curves.insert(
            Scheme::Verlet,
            pts(1.0)
                .into_iter()
                .map(|p| WpPoint {
                    wall: p.wall / 2.0,
                    ..p
                })
                .collect(),
        );
        let m = Metric {
            name: "x",
            unit: "-",
            curves,
            floor: None,
        };
        let c = cheapest(&m);
        assert!(!c.is_empty());
        assert!(c.iter().all(|(_, s, _)| *s == Scheme::Verlet), "{c:?}");
    }
}
