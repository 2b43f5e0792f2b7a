//! The angle-of-repose section of a report: for sweeps whose runs stored a
//! heap (`meta.json` `heap`, `analysis::heap`), the angle per point with
//! its spread over the repetitions, and over two swept parameters (e.g.
//! friction and rolling friction) the map of the angles. On the page only
//! when a run has a heap.

use plotters::prelude::*;

use super::Rendered;
use crate::analysis::heap::HeapMetrics;
use crate::report::chart::{DE, FONT, FigureSink, H, Placement, W};
use crate::report::data::{RunInfo, SweepData};
use crate::report::stats::mean_sd;
use crate::report::{ReportError, html};
use serde::Serialize;

fn heap_of(r: &RunInfo) -> Option<&HeapMetrics> {
    r.meta.as_ref()?.heap.as_ref()
}

/// One sweep point's heaps.
pub struct PointAngle {
    pub label: String,
    pub axis_values: Vec<(String, String)>,
    pub runs: usize,
    pub heaps: Vec<HeapMetrics>,
}

impl PointAngle {
    /// The angle's mean and spread over the repetitions [degrees].
    pub fn angle(&self) -> Option<(f64, f64)> {
        mean_sd(&self.heaps.iter().map(|h| h.angle_deg).collect::<Vec<_>>())
    }
}

/// The heaps of every point, in plan order.
pub fn point_angles(d: &SweepData) -> Vec<PointAngle> {
    d.points
        .iter()
        .map(|pt| {
            let runs: Vec<&RunInfo> = d.runs.iter().filter(|r| r.point == pt.point).collect();
            PointAngle {
                label: pt.label(),
                axis_values: pt.axis_values.clone(),
                runs: runs.len(),
                heaps: runs.iter().filter_map(|r| heap_of(r)).copied().collect(),
            }
        })
        .collect()
}

/// The section's table and map (in its HTML); empty when no run has a heap.
pub fn render(d: &SweepData) -> Result<Rendered, ReportError> {
    if !d.runs.iter().any(|r| heap_of(r).is_some()) {
        return Ok(Rendered::default());
    }
    let mut sink = FigureSink::new(&d.dir, "no stored run has a heap")?;
    let pts = point_angles(d);
    let points: Vec<AngleRow> = pts
        .iter()
        .map(|p| {
            let col = |f: &dyn Fn(&HeapMetrics) -> f64| {
                mean_sd(&p.heaps.iter().map(f).collect::<Vec<_>>())
            };
            let ms = |v: Option<(f64, f64)>, prec: usize| {
                v.map_or("—".into(), |(m, s)| format!("{m:.prec$} ± {s:.prec$}"))
            };
            AngleRow {
                label: p.label.clone(),
                heaps: p.heaps.len(),
                runs: p.runs,
                angle: ms(p.angle(), 1),
                tan: ms(col(&|h| h.angle_deg.to_radians().tan()), 3),
                se: col(&|h| h.angle_se_deg).map_or("—".into(), |(m, _)| format!("{m:.2}")),
                r2: col(&|h| h.r2).map_or("—".into(), |(m, _)| format!("{m:.3}")),
                height: ms(col(&|h| h.height), 4),
                runout: ms(col(&|h| h.runout), 3),
            }
        })
        .collect();
    let angle_map = match two_axes(&pts) {
        Some((x, y)) => Some(MapView {
            file: sink.emit(
                "repose_map",
                "Angle of repose",
                Placement::Embedded,
                format!("The angle of repose over {x} and {y}: each cell's mean over its repetitions. Extension."),
                map_svg(&pts, &x, &y),
                "Angle of repose",
            )?,
            x,
            y,
        }),
        None => None,
    };
    let html = html::render("repose.html", minijinja::context! { points, angle_map })?;
    Ok(Rendered::new(sink.figs, html))
}

/// A point's row of the section's table.
#[derive(Serialize)]
struct AngleRow {
    label: String,
    heaps: usize,
    runs: usize,
    angle: String,
    tan: String,
    se: String,
    r2: String,
    height: String,
    runout: String,
}

/// The map of the angles over two swept axes.
#[derive(Serialize)]
struct MapView {
    file: String,
    x: String,
    y: String,
}

/// The first two swept axes, when every point has a number on both.
fn two_axes(pts: &[PointAngle]) -> Option<(String, String)> {
    let first = pts.first()?;
    if first.axis_values.len() < 2 {
        return None;
    }
    let (ax, ay) = (
        first.axis_values[0].0.clone(),
        first.axis_values[1].0.clone(),
    );
    pts.iter()
        .all(|p| value(p, &ax).is_some() && value(p, &ay).is_some())
        .then_some((ax, ay))
}

fn value(p: &PointAngle, axis: &str) -> Option<f64> {
    p.axis_values
        .iter()
        .find(|(k, _)| k == axis)
        .and_then(|(_, v)| v.parse().ok())
}

/// Distinct values of an axis, ascending.
fn levels(pts: &[PointAngle], axis: &str) -> Vec<f64> {
    let mut v: Vec<f64> = pts.iter().filter_map(|p| value(p, axis)).collect();
    v.sort_by(f64::total_cmp);
    v.dedup();
    v
}

/// The map: one cell per point on the grid of the two axes' values,
/// shaded by its angle, with the angle written in it.
fn map_svg(pts: &[PointAngle], ax: &str, ay: &str) -> Result<Option<String>, DE> {
    let (xs, ys) = (levels(pts, ax), levels(pts, ay));
    let cells: Vec<(usize, usize, f64, f64)> = pts
        .iter()
        .filter_map(|p| {
            let (m, s) = p.angle()?;
            let i = xs.iter().position(|&v| Some(v) == value(p, ax))?;
            let j = ys.iter().position(|&v| Some(v) == value(p, ay))?;
            Some((i, j, m, s))
        })
        .collect();
    if cells.is_empty() {
        return Ok(None);
    }
    // The points whose runs left no heap to fit (a single layer).
    let bare: Vec<(usize, usize)> = pts
        .iter()
        .filter(|p| p.heaps.is_empty())
        .filter_map(|p| {
            let i = xs.iter().position(|&v| Some(v) == value(p, ax))?;
            let j = ys.iter().position(|&v| Some(v) == value(p, ay))?;
            Some((i, j))
        })
        .collect();
    let (lo, hi) = cells
        .iter()
        .fold((f64::MAX, f64::MIN), |a, c| (a.0.min(c.2), a.1.max(c.2)));
    let mut s = String::new();
    {
        let root = SVGBackend::with_string(&mut s, (W, H)).into_drawing_area();
        root.fill(&WHITE)?;
        let mut chart = ChartBuilder::on(&root)
            .caption("Angle of repose [°]", (FONT, 15))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(-0.5..xs.len() as f64 - 0.5, -0.5..ys.len() as f64 - 0.5)?;
        let (xl, yl) = (xs.clone(), ys.clone());
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(ax)
            .y_desc(ay)
            .x_labels(xs.len())
            .y_labels(ys.len())
            .x_label_formatter(&move |v| {
                let k = v.round();
                xl.get(k as usize)
                    .filter(|_| (v - k).abs() < 1e-6 && k >= 0.0)
                    .map_or(String::new(), |x| format!("{x}"))
            })
            .y_label_formatter(&move |v| {
                let k = v.round();
                yl.get(k as usize)
                    .filter(|_| (v - k).abs() < 1e-6 && k >= 0.0)
                    .map_or(String::new(), |y| format!("{y}"))
            })
            .label_style((FONT, 12))
            .draw()?;
        let shade = |a: f64| {
            let t = if hi > lo { (a - lo) / (hi - lo) } else { 0.5 };
            // White (the lowest angle) to a deep blue (the highest).
            let c = |w: f64, b: f64| (w + (b - w) * t).round() as u8;
            RGBColor(c(240.0, 31.0), c(244.0, 80.0), c(250.0, 160.0))
        };
        chart.draw_series(cells.iter().map(|&(i, j, m, _)| {
            let (x, y) = (i as f64, j as f64);
            Rectangle::new([(x - 0.5, y - 0.5), (x + 0.5, y + 0.5)], shade(m).filled())
        }))?;
        chart.draw_series(cells.iter().map(|&(i, j, m, sd)| {
            let c = if hi > lo && (m - lo) / (hi - lo) > 0.5 {
                WHITE
            } else {
                BLACK
            };
            Text::new(
                format!("{m:.1} ± {sd:.1}"),
                (i as f64 - 0.3, j as f64 + 0.05),
                (FONT, 13).into_font().color(&c),
            )
        }))?;
        chart.draw_series(bare.iter().map(|&(i, j)| {
            Text::new(
                "no heap",
                (i as f64 - 0.3, j as f64 + 0.05),
                (FONT, 13).into_font().color(&BLACK),
            )
        }))?;
        root.present()?;
    }
    Ok(Some(s))
}
