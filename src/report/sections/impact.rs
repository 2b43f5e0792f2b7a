//! The impact-law sections of a report. For every sweep whose
//! runs have a ball: the drag law of Katsuragi & Durian (2007) fitted to each
//! run's penetration (`meta.json` `drag`, fitted when the run was stored):
//! k and d₁ per point and against the swept parameter, and the law's curve
//! over the measured depth. When the sweep varies the drop height (the
//! impact speed), and the diameter or density of the ball: the final depths
//! against Uehara's scaling variable, the fitted exponents with 95%
//! intervals next to Uehara's, and the μ the prefactor implies.

use plotters::prelude::*;

use super::Rendered;
use crate::analysis::drag::{self, DragMetrics, DragStatus};
use crate::analysis::scaling::{self, Estimate, UEHARA};
use crate::report::chart::{DE, FONT, FigureSink, H, Placement, W, color};
use crate::report::data::{RunInfo, SweepData};
use crate::report::stats::mean_sd;
use crate::report::{ReportError, html};
use crate::scenario::params::{MassRule, Params};
use crate::store::Observable;
use serde::Serialize;

fn drag_of(r: &RunInfo) -> Option<&DragMetrics> {
    r.meta.as_ref()?.drag.as_ref()
}

/// Downward gravity of a run [m/s²].
fn g_of(p: &Params) -> f64 {
    -p.gravity.vector[2]
}

/// The grains' density ρ_g [kg/m³]: `bed.density`, or with the paper's
/// linear mass rule, the smallest bead's mass over its volume.
fn grain_density(p: &Params) -> f64 {
    match p.bed.mass_rule {
        MassRule::Density => p.bed.density,
        MassRule::Linear => p.bed.p_mass / (std::f64::consts::PI / 6.0 * p.bed.d_lo.powi(3)),
    }
}

/// A run's point for Uehara's law: d the final depth, H = h + d with h
/// the free-fall height of its impact speed (v²/2g).
pub fn uehara_point(r: &RunInfo) -> Option<scaling::Point> {
    let m = drag_of(r)?;
    if m.status != DragStatus::Fitted {
        return None;
    }
    let p = &r.params;
    let (v, depth) = (m.impact_speed?, m.final_depth?);
    if depth <= 0.0 {
        return None;
    }
    let h = v * v / (2.0 * g_of(p));
    let dia = p.ball.diameter;
    let rho_b = p.ball.mass / (std::f64::consts::PI / 6.0 * dia.powi(3));
    Some(scaling::Point {
        depth,
        drop: h + depth,
        diameter: dia,
        density_ratio: rho_b / grain_density(p),
    })
}

/// Per point: the fitted runs' k, d₁, R², impact speed and final depth.
struct PointFit {
    label: String,
    runs: usize,
    fitted: Vec<DragMetrics>,
    floor: usize,
    left: usize,
    too_few: usize,
}

fn point_fits(d: &SweepData) -> Vec<PointFit> {
    d.points
        .iter()
        .map(|pt| {
            let runs: Vec<&RunInfo> = d.runs.iter().filter(|r| r.point == pt.point).collect();
            let with: Vec<&DragMetrics> = runs.iter().filter_map(|r| drag_of(r)).collect();
            let count = |s| with.iter().filter(|m| m.status == s).count();
            PointFit {
                label: pt.label(),
                runs: runs.len(),
                fitted: with
                    .iter()
                    .filter(|m| m.status == DragStatus::Fitted && m.k.is_some() && m.d1.is_some())
                    .map(|m| **m)
                    .collect(),
                floor: count(DragStatus::Floor),
                left: count(DragStatus::Left),
                too_few: count(DragStatus::TooFew),
            }
        })
        .collect()
}

fn fmt_ms(v: Option<(f64, f64)>, prec: usize) -> String {
    v.map_or("—".into(), |(m, s)| format!("{m:.prec$e} ± {s:.1e}"))
}

/// The per-point depth figure of the study's section ("Per swept value"): each
/// repetition's ball depth below the highest bead's top against shot time
/// (grey) and, for every fitted repetition, the drag law integrated from
/// its own k/m, d₁ and surface speed, started at its first contact and its
/// local surface (red). `None` when no run of the point has a depth.
pub(super) fn depth_law_svg(
    d: &SweepData,
    point: usize,
    title: &str,
    t_max: f64,
) -> Result<Option<String>, DE> {
    let mut measured: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut laws: Vec<Vec<(f64, f64)>> = Vec::new();
    for (ri, r) in d.runs.iter().enumerate() {
        if r.point != point {
            continue;
        }
        let Some(z) = d
            .series
            .get(&ri)
            .and_then(|s| Some((&s.t, s.cols.get(Observable::BallDepth.name())?)))
        else {
            continue;
        };
        measured.push(
            z.0.iter()
                .zip(z.1)
                .filter_map(|(&t, z)| Some((t, (*z)?)))
                .collect(),
        );
        let Some(m) = drag_of(r).filter(|m| m.status == DragStatus::Fitted) else {
            continue;
        };
        let (Some(k), Some(d1), Some(v0), Some(tc)) = (m.k, m.d1, m.surface_speed, m.t_contact)
        else {
            continue;
        };
        let offset = m.surface_offset.unwrap_or(0.0);
        let law = drag::integrate(
            k / r.params.ball.mass,
            d1,
            g_of(&r.params),
            v0,
            1e-5,
            1_000_000,
        );
        laws.push(law.into_iter().map(|(t, z)| (tc + t, offset + z)).collect());
    }
    if measured.iter().all(Vec::is_empty) {
        return Ok(None);
    }
    // The penetration is over long before a shot's end: show three times
    // the longest fitted one when there are fits.
    let t_end = laws
        .iter()
        .filter_map(|l| l.last().map(|p| p.0))
        .fold(None, |a: Option<f64>, t| Some(a.map_or(t, |a| a.max(t))))
        .map_or(t_max, |t| (3.0 * t).min(t_max))
        .max(1e-6);
    let shown = || {
        measured
            .iter()
            .chain(&laws)
            .flatten()
            .filter(|p| p.0 <= t_end)
            .map(|p| p.1)
    };
    let zmax = shown().fold(0.0, f64::max).max(1e-6);
    let zmin = shown().fold(0.0, f64::min).max(-zmax);
    let mut s = String::new();
    {
        let root = SVGBackend::with_string(&mut s, (W, H)).into_drawing_area();
        root.fill(&WHITE)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, (FONT, 15))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..t_end, (zmax * 1.1)..(zmin - 0.1 * zmax))?;
        chart
            .configure_mesh()
            .x_desc("time [s]")
            .y_desc("ball depth [m] (below the highest bead's top, down)")
            .label_style((FONT, 12))
            .draw()?;
        let grey = RGBColor(120, 120, 120);
        for (i, c) in measured.iter().enumerate() {
            let e = chart.draw_series(LineSeries::new(
                c.iter().copied().filter(|p| p.0 <= t_end),
                grey.stroke_width(1),
            ))?;
            if i == 0 {
                e.label("measured, each repetition").legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 15, y)], grey.stroke_width(1))
                });
            }
        }
        let red = color(3);
        for (i, l) in laws.iter().enumerate() {
            let e = chart.draw_series(DashedLineSeries::new(
                l.iter().copied().filter(|p| p.0 <= t_end),
                6,
                4,
                red.stroke_width(2),
            ))?;
            if i == 0 {
                e.label("m z̈ = m g − k z − (m/d₁) ż², fitted to each repetition")
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 15, y)], red.stroke_width(2))
                    });
            }
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font((FONT, 11))
            .position(SeriesLabelPosition::UpperRight)
            .draw()?;
        root.present()?;
    }
    Ok(Some(s))
}

/// Final depth against Uehara's scaling variable, log–log, every point.
fn uehara_svg(
    pts: &[scaling::Point],
    pre: Option<&scaling::Prefactor>,
) -> Result<Option<String>, DE> {
    if pts.is_empty() {
        return Ok(None);
    }
    // log10 of both on linear axes, labelled with the values: every tick
    // gets a label even when the points span less than a decade.
    let xy: Vec<(f64, f64)> = pts
        .iter()
        .map(|p| (p.scaling_variable().log10(), p.depth.log10()))
        .collect();
    let span = |it: &mut dyn Iterator<Item = f64>| {
        let (lo, hi) = it.fold((f64::MAX, f64::MIN), |a, v| (a.0.min(v), a.1.max(v)));
        let pad = ((hi - lo) * 0.1).max(0.05);
        (lo - pad, hi + pad)
    };
    let (x0, x1) = span(&mut xy.iter().map(|p| p.0));
    let (y0, y1) = span(&mut xy.iter().map(|p| p.1));
    let mut s = String::new();
    {
        let root = SVGBackend::with_string(&mut s, (W, H)).into_drawing_area();
        root.fill(&WHITE)?;
        let mut chart = ChartBuilder::on(&root)
            .caption("Final depth against Uehara's scaling variable", (FONT, 15))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        chart
            .configure_mesh()
            .x_desc("X = (ρ_b/ρ_g)^1/2 D_b^2/3 H^1/3 [m] (log scale)")
            .y_desc("final depth d [m] (log scale)")
            .x_label_formatter(&|v| format!("{:.3}", 10f64.powf(*v)))
            .y_label_formatter(&|v| format!("{:.4}", 10f64.powf(*v)))
            .label_style((FONT, 12))
            .draw()?;
        let c = color(0);
        chart
            .draw_series(xy.iter().map(|p| Circle::new(*p, 4, c.filled())))?
            .label("runs")
            .legend(move |(x, y)| Circle::new((x + 7, y), 4, c.filled()));
        if let Some(p) = pre {
            let k = p.constant.value;
            let red = color(3);
            chart
                .draw_series(LineSeries::new(
                    [(x0, k.log10() + x0), (x1, k.log10() + x1)],
                    red.stroke_width(2),
                ))?
                .label(format!(
                    "d = (0.14/μ) X, μ = {:.3} [{:.3}, {:.3}]",
                    p.mu.value, p.mu.lo, p.mu.hi
                ))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 15, y)], red.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font((FONT, 12))
            .position(SeriesLabelPosition::UpperLeft)
            .draw()?;
        root.present()?;
    }
    Ok(Some(s))
}

fn est(e: &Option<Estimate>) -> String {
    e.as_ref().map_or("held (not varied)".into(), |e| {
        format!("{:.3} [{:.3}, {:.3}]", e.value, e.lo, e.hi)
    })
}

/// The figures and the HTML of the impact-law sections, the figures in
/// its HTML; empty when no run has a drag fit.
pub fn render(d: &SweepData) -> Result<Rendered, ReportError> {
    if !d.runs.iter().any(|r| drag_of(r).is_some()) {
        return Ok(Rendered::default());
    }
    let mut sink = FigureSink::new(&d.dir, "no stored run has a fit")?;
    let points: Vec<FitRow> = point_fits(d)
        .iter()
        .map(|p| {
            let col = |f: &dyn Fn(&DragMetrics) -> Option<f64>| {
                mean_sd(&p.fitted.iter().filter_map(f).collect::<Vec<_>>())
            };
            let out = [
                ("floor", p.floor),
                ("left the bed", p.left),
                ("too few samples", p.too_few),
            ]
            .iter()
            .filter(|x| x.1 > 0)
            .map(|x| format!("{} {}", x.1, x.0))
            .collect::<Vec<_>>()
            .join(", ");
            FitRow {
                label: p.label.clone(),
                fitted: p.fitted.len(),
                runs: p.runs,
                k: fmt_ms(col(&|m| m.k), 3),
                d1: fmt_ms(col(&|m| m.d1), 3),
                r2: col(&|m| m.r2).map_or("—".into(), |(m, _)| format!("{m:.3}")),
                impact_speed: fmt_ms(col(&|m| m.impact_speed), 3),
                surface: fmt_ms(col(&|m| m.surface_offset), 2),
                final_depth: fmt_ms(col(&|m| m.final_depth), 3),
                left_out: if out.is_empty() { "—".into() } else { out },
            }
        })
        .collect();
    let uehara = uehara_view(d, &mut sink)?;
    let html = html::render("impact_laws.html", minijinja::context! { points, uehara })?;
    Ok(Rendered::new(sink.figs, html))
}

/// Uehara's scaling, when the sweep varies the drop and the ball: the fit
/// and its figure (written into `sink`).
fn uehara_view(d: &SweepData, sink: &mut FigureSink) -> Result<Option<UeharaView>, ReportError> {
    let pts: Vec<scaling::Point> = d.runs.iter().filter_map(uehara_point).collect();
    let Some(fit) = scaling::fit(&pts) else {
        return Ok(None);
    };
    if fit.exponents[0].is_none() || fit.exponents[1..].iter().all(Option::is_none) {
        return Ok(None);
    }
    let pre = scaling::prefactor(&pts);
    let exponents = ["H = h + d", "D_b", "ρ_b/ρ_g"]
        .iter()
        .enumerate()
        .map(|(j, name)| ExponentRow {
            name,
            fitted: est(&fit.exponents[j]),
            uehara: format!("{:.3}", UEHARA[j]),
            covered: fit.exponents[j]
                .map_or("—", |e| if e.covers(UEHARA[j]) { "yes" } else { "no" }),
        })
        .collect();
    let figure = sink.emit(
        "uehara",
        "Penetration depth scaling",
        Placement::Embedded,
        "Final depth of every fitted run against Uehara's scaling variable, log–log, with d = (0.14/μ) X at the μ of the prefactor. Extension.".into(),
        uehara_svg(&pts, pre.as_ref()),
        "Penetration depth scaling",
    )?;
    Ok(Some(UeharaView {
        runs: fit.points,
        r2: format!("{:.3}", fit.r2),
        exponents,
        mu: pre.map_or(String::new(), |p| {
            format!("{:.3} [{:.3}, {:.3}]", p.mu.value, p.mu.lo, p.mu.hi)
        }),
        figure,
    }))
}

/// A point's row of the drag-law table.
#[derive(Serialize)]
struct FitRow {
    label: String,
    fitted: usize,
    runs: usize,
    k: String,
    d1: String,
    r2: String,
    impact_speed: String,
    surface: String,
    final_depth: String,
    left_out: String,
}

/// Uehara's scaling as the section shows it.
#[derive(Serialize)]
struct UeharaView {
    runs: usize,
    r2: String,
    exponents: Vec<ExponentRow>,
    /// The effective μ of the prefactor ("" when there is none).
    mu: String,
    figure: String,
}

#[derive(Serialize)]
struct ExponentRow {
    name: &'static str,
    fitted: String,
    uehara: String,
    covered: &'static str,
}
