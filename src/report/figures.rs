//! The figures, as SVG files under `<sweep>/fig/`, drawn with plotters
//! (SVG backend, text sized by plotters' built-in estimate: no fonts needed).

use std::collections::BTreeMap;
use std::path::Path;

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::animate::{FRAME_SECONDS, SLICE_HALF, animation_svg, read_shot_frames};
use super::data::{Aggregates, Band, Point, SETTLE_FRACTION, SweepData, legend_value, value_text};
use super::{ReportError, esc};
use crate::scenario::params::Material;
use crate::store::write_atomic;
use crate::store::{Metric, Observable};

/// One figure of the page.
#[derive(Debug, Clone)]
pub struct Figure {
    /// Path relative to the sweep folder, e.g. `fig/ke_p0.svg`.
    pub file: String,
    pub section: String,
    pub caption: String,
    /// False when the figure only states that its data is missing.
    pub has_data: bool,
}

pub(super) const W: u32 = 640;
pub(super) const H: u32 = 420;
pub(super) const FONT: &str = "sans-serif";

pub(super) fn color(i: usize) -> RGBColor {
    const C: [RGBColor; 10] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(127, 127, 127),
        RGBColor(188, 189, 34),
        RGBColor(23, 190, 207),
    ];
    C[i % C.len()]
}

/// An SVG that states its data is missing instead of an empty frame.
pub fn no_data_svg(title: &str, why: &str) -> String {
    format!(
        "<svg width=\"{W}\" height=\"{H}\" viewBox=\"0 0 {W} {H}\" xmlns=\"http://www.w3.org/2000/svg\">\n\
         <rect x=\"0\" y=\"0\" width=\"{W}\" height=\"{H}\" fill=\"#FFFFFF\" stroke=\"#999999\"/>\n\
         <text x=\"{}\" y=\"40\" text-anchor=\"middle\" font-family=\"sans-serif\" font-size=\"18\">{}</text>\n\
         <text x=\"{}\" y=\"{}\" text-anchor=\"middle\" font-family=\"sans-serif\" font-size=\"16\" fill=\"#AA0000\">No data: {}</text>\n</svg>\n",
        W / 2,
        esc(title),
        W / 2,
        H / 2,
        esc(why)
    )
}

pub(super) type DE = Box<dyn std::error::Error>;

/// Writes each figure's SVG, or an SVG saying why it has no data, into a
/// folder's `fig/`, and keeps the figures in page order.
pub(super) struct FigureSink<'a> {
    dir: &'a Path,
    /// Why a figure whose data is absent has none (the sweep's words).
    no_data: &'static str,
    pub figs: Vec<Figure>,
}

impl<'a> FigureSink<'a> {
    pub fn new(dir: &'a Path, no_data: &'static str) -> Result<Self, ReportError> {
        let fig_dir = dir.join("fig");
        std::fs::create_dir_all(&fig_dir).map_err(ReportError::io(&fig_dir))?;
        Ok(FigureSink {
            dir,
            no_data,
            figs: Vec::new(),
        })
    }

    /// Write `fig/<name>.svg` and record it; returns its path relative to
    /// the folder.
    pub fn emit(
        &mut self,
        name: &str,
        section: &str,
        caption: String,
        svg: Result<Option<String>, DE>,
        title: &str,
    ) -> Result<String, ReportError> {
        let (text, has_data) = match svg {
            Ok(Some(s)) => (s, true),
            Ok(None) => (no_data_svg(title, self.no_data), false),
            Err(e) => (no_data_svg(title, &format!("plot failed: {e}")), false),
        };
        let file = format!("fig/{name}.svg");
        write_atomic(&self.dir.join(&file), text.as_bytes())?;
        self.figs.push(Figure {
            file: file.clone(),
            section: section.to_string(),
            caption,
            has_data,
        });
        Ok(file)
    }
}

fn pad_range(lo: f64, hi: f64, frac: f64) -> (f64, f64) {
    if !lo.is_finite() || !hi.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo <= 1e-300_f64.max(hi.abs() * 1e-12) {
        let d = if hi.abs() > 0.0 { hi.abs() * 0.1 } else { 1.0 };
        return (lo - d, hi + d);
    }
    let d = (hi - lo) * frac;
    (lo - d, hi + d)
}

/// What a band chart draws per curve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Stat {
    /// Arithmetic mean, band ±1 sample std.
    Mean,
    /// Geometric mean, band ×/÷ the geometric std (log axes).
    Geometric,
}

/// How one band chart is drawn.
#[derive(Debug, Clone, Copy)]
pub(super) struct ChartOpts<'a> {
    pub(super) title: &'a str,
    pub(super) y_desc: &'a str,
    pub(super) bands: bool,
    pub(super) log_y: bool,
    pub(super) stat: Stat,
    pub(super) t_max: f64,
    pub(super) title_size: u32,
}

/// (centre, low, high) of a band at sample `i`; None when no centre.
pub(super) fn band_at(b: &Band, i: usize, stat: Stat, bands: bool) -> Option<(f64, f64, f64)> {
    match stat {
        Stat::Mean => {
            let m = b.mean[i];
            let s = if bands { b.std[i].unwrap_or(0.0) } else { 0.0 };
            Some((m, m - s, m + s))
        }
        Stat::Geometric => {
            let g = b.gmean.get(i).copied().flatten()?;
            let f = if bands {
                b.gsd.get(i).copied().flatten().unwrap_or(1.0)
            } else {
                1.0
            };
            Some((g, g / f, g * f))
        }
    }
}

pub(super) type Area<'a> = DrawingArea<SVGBackend<'a>, plotters::coord::Shift>;
/// A chart of values against time.
pub(super) type TimeChart<'a, 'b> = ChartContext<
    'a,
    SVGBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// The log10 y range of curves whose largest value is `hi` and smallest
/// positive one `pos_min`: whole decades, at most 12 below the top (values
/// near zero must not stretch the axis).
pub(super) fn log_decades(hi: f64, pos_min: f64) -> (f64, f64) {
    let hi = hi.max(1e-30).log10();
    let lo = pos_min.max(1e-30).log10().max(hi - 12.0);
    (lo.floor(), hi.ceil().max(lo.floor() + 1.0))
}

/// The axes of a chart against time in `root` (y from `ylo` to `yhi`,
/// log10 values when `o.log_y`, labelled 10^k with ticks between decades
/// when it spans few), its mesh drawn.
pub(super) fn time_chart<'a, 'b>(
    root: &'a Area<'b>,
    o: &ChartOpts,
    ylo: f64,
    yhi: f64,
) -> Result<TimeChart<'a, 'b>, DE> {
    let mut ch = ChartBuilder::on(root)
        .caption(o.title, (FONT, o.title_size))
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(72)
        .build_cartesian_2d(0.0..o.t_max.max(1e-9), ylo..yhi)?;
    let fmt = |v: &f64| log_label(*v);
    let mut mesh = ch.configure_mesh();
    mesh.x_desc("time [s]")
        .y_desc(o.y_desc)
        .light_line_style(WHITE.mix(0.0));
    if o.log_y {
        let decades = (yhi - ylo).round() as usize;
        let per = if decades <= 3 { 4 } else { 1 };
        mesh.y_label_formatter(&fmt).y_labels(decades * per + 1);
    }
    mesh.draw()?;
    Ok(ch)
}

/// Line chart of centre curves with optional bands into `root`. `log_y`
/// plots log10 of the values (non-positive values clamped) with labels in
/// 10^k.
fn band_panel(
    root: &Area<'_>,
    curves: &[(String, RGBColor, &Band)],
    o: ChartOpts,
) -> Result<(), DE> {
    let log_y = o.log_y;
    let tf = |v: f64| -> f64 { if log_y { v.max(1e-30).log10() } else { v } };
    let mut ylo = f64::INFINITY;
    let mut yhi = f64::NEG_INFINITY;
    let mut pos_min = f64::INFINITY;
    for (_, _, b) in curves {
        for i in 0..b.t.len() {
            let Some((_, lo, hi)) = band_at(b, i, o.stat, o.bands) else {
                continue;
            };
            for v in [lo, hi] {
                if v > 0.0 {
                    pos_min = pos_min.min(v);
                }
                ylo = ylo.min(v);
                yhi = yhi.max(v);
            }
        }
    }
    let (ylo, yhi) = if log_y {
        log_decades(yhi, pos_min)
    } else {
        pad_range(ylo, yhi, 0.05)
    };
    let clamp = |v: f64| tf(v).clamp(ylo, yhi);
    let mut ch = time_chart(root, &o, ylo, yhi)?;
    for (label, c, b) in curves {
        let c = *c;
        let pts: Vec<(f64, (f64, f64, f64))> = (0..b.t.len())
            .filter_map(|i| band_at(b, i, o.stat, o.bands).map(|v| (b.t[i], v)))
            .collect();
        let has_band = match o.stat {
            Stat::Mean => b.std.iter().any(Option::is_some),
            Stat::Geometric => b.gsd.iter().any(Option::is_some),
        };
        if o.bands && has_band {
            let mut poly: Vec<(f64, f64)> = pts.iter().map(|(t, v)| (*t, clamp(v.2))).collect();
            poly.extend(pts.iter().rev().map(|(t, v)| (*t, clamp(v.1))));
            ch.draw_series(std::iter::once(Polygon::new(poly, c.mix(0.22).filled())))?;
        }
        ch.draw_series(LineSeries::new(
            pts.iter().map(|(t, v)| (*t, clamp(v.0))),
            c.stroke_width(2),
        ))?
        .label(label.as_str())
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
    }
    ch.configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT, 13))
        .position(SeriesLabelPosition::UpperRight)
        .draw()?;
    Ok(())
}

/// One band chart as an SVG.
fn band_chart(curves: &[(String, RGBColor, &Band)], o: ChartOpts) -> Result<String, DE> {
    let mut s = String::new();
    {
        let root = SVGBackend::with_string(&mut s, (W, H)).into_drawing_area();
        root.fill(&WHITE)?;
        band_panel(&root, curves, o)?;
        root.present()?;
    }
    Ok(s)
}

/// Two band charts side by side under one title: the study's linear view
/// (arithmetic mean ± std) and log y (geometric), so the range after the
/// impact shows.
pub(super) fn lin_log_chart(
    title: &str,
    y_desc: &str,
    curves: &[(String, RGBColor, &Band)],
    bands: bool,
    t_max: f64,
) -> Result<String, DE> {
    let base = ChartOpts {
        title: "linear (the study's view): mean ± 1 std",
        y_desc,
        bands,
        log_y: false,
        stat: Stat::Mean,
        t_max,
        title_size: 14,
    };
    lin_log_panels(
        title,
        H,
        base,
        "log y (after the impact): geometric mean ×/÷ geometric std",
        |area, o| band_panel(area, curves, o),
    )
}

/// Two panels under one title, `2W × height`: `panel` draws `base`
/// (linear, arithmetic mean) on the left and the same with log y and the
/// geometric mean, titled `log_title`, on the right.
pub(super) fn lin_log_panels(
    title: &str,
    height: u32,
    base: ChartOpts,
    log_title: &str,
    panel: impl Fn(&Area<'_>, ChartOpts) -> Result<(), DE>,
) -> Result<String, DE> {
    let mut s = String::new();
    {
        let root = SVGBackend::with_string(&mut s, (2 * W, height)).into_drawing_area();
        root.fill(&WHITE)?;
        let root = root.titled(title, (FONT, 18))?;
        let halves = root.split_evenly((1, 2));
        panel(&halves[0], base)?;
        panel(
            &halves[1],
            ChartOpts {
                title: log_title,
                log_y: true,
                stat: Stat::Geometric,
                ..base
            },
        )?;
        root.present()?;
    }
    Ok(s)
}

/// The label of a log10 tick at `v`: `1e{k}` on a decade, else the value
/// itself to two digits (never a decade label on a tick between decades).
pub(super) fn log_label(v: f64) -> String {
    if (v - v.round()).abs() < 1e-9 {
        format!("1e{}", v.round() as i64)
    } else {
        format!("{:.1e}", 10f64.powf(v))
    }
}

/// An axis name with its SI unit, from the parameter's last path segment.
fn with_unit(key: &str) -> String {
    let leaf = key.rsplit('.').next().unwrap_or(key);
    let unit = match leaf {
        "gamma" | "wall_gamma" => "kg/s",
        "kn" | "kt" | "wall_kn" | "wall_kt" => "N/m",
        "angle" => "deg",
        "speed" => "m/s",
        "mass" | "p_mass" => "kg",
        "density" => "kg/m³",
        "d_lo" | "d_hi" | "diameter" | "gap" | "side" | "skin" | "max_height" => "m",
        "dt" | "min_time" | "max_time" | "sample_every" => "s",
        _ => "-",
    };
    format!("{key} [{unit}]")
}

/// One series of an error-bar chart: legend, colour, (x, mean, error).
pub(super) type ErrorSeries = (String, RGBColor, Vec<(f64, f64, f64)>);

/// Points with error bars against the swept parameter (one series per curve).
/// `xs` are numeric positions; `xlabels` label them when categorical.
#[allow(clippy::type_complexity)]
pub(super) fn errorbar_chart(
    title: &str,
    x_desc: &str,
    y_desc: &str,
    series: &[(String, RGBColor, Vec<(f64, f64, f64)>)],
    xlabels: Option<&[(f64, String)]>,
) -> Result<String, DE> {
    let all: Vec<&(f64, f64, f64)> = series.iter().flat_map(|s| s.2.iter()).collect();
    let (xlo, xhi) = pad_range(
        all.iter().map(|p| p.0).fold(f64::INFINITY, f64::min),
        all.iter().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max),
        0.08,
    );
    let (ylo, yhi) = pad_range(
        all.iter().map(|p| p.1 - p.2).fold(f64::INFINITY, f64::min),
        all.iter()
            .map(|p| p.1 + p.2)
            .fold(f64::NEG_INFINITY, f64::max),
        0.08,
    );
    let ylo = if all.iter().all(|p| p.1 - p.2 >= 0.0) {
        ylo.max(0.0)
    } else {
        ylo
    };
    let mut s = String::new();
    {
        let root = SVGBackend::with_string(&mut s, (W, H)).into_drawing_area();
        root.fill(&WHITE)?;
        let mut ch = ChartBuilder::on(&root)
            .caption(title, (FONT, 18))
            .margin(12)
            .x_label_area_size(42)
            .y_label_area_size(72)
            .build_cartesian_2d(xlo..xhi, ylo..yhi)?;
        let mut mesh = ch.configure_mesh();
        mesh.x_desc(x_desc)
            .y_desc(y_desc)
            .light_line_style(WHITE.mix(0.0));
        if xlabels.is_some() {
            // Categories get their own tick and label each, below.
            mesh.x_labels(0);
        }
        mesh.draw()?;
        // Every category labelled at its own position (the mesh's "nice"
        // ticks would miss some of them).
        for (x, label) in xlabels.unwrap_or_default() {
            let (px, py) = ch.backend_coord(&(*x, ylo));
            root.draw(&PathElement::new(vec![(px, py), (px, py + 5)], BLACK))?;
            root.draw(&Text::new(
                label.clone(),
                (px, py + 8),
                TextStyle::from((FONT, 13).into_font()).pos(Pos::new(HPos::Center, VPos::Top)),
            ))?;
        }
        let cap = (xhi - xlo) * 0.01;
        for (k, (label, c, pts)) in series.iter().enumerate() {
            let c = *c;
            // Several series at the same x: dodge them a little apart.
            let dx = (k as f64 - (series.len() as f64 - 1.0) / 2.0) * (xhi - xlo) * 0.012;
            let pts: Vec<(f64, f64, f64)> = pts.iter().map(|&(x, m, e)| (x + dx, m, e)).collect();
            ch.draw_series(pts.iter().map(|&(x, m, e)| {
                PathElement::new(vec![(x, m - e), (x, m + e)], c.stroke_width(2))
            }))?;
            ch.draw_series(pts.iter().flat_map(|&(x, m, e)| {
                [
                    PathElement::new(vec![(x - cap, m - e), (x + cap, m - e)], c.stroke_width(2)),
                    PathElement::new(vec![(x - cap, m + e), (x + cap, m + e)], c.stroke_width(2)),
                ]
            }))?;
            ch.draw_series(LineSeries::new(pts.iter().map(|p| (p.0, p.1)), c.mix(0.5)))?;
            ch.draw_series(
                pts.iter()
                    .map(|&(x, m, _)| Circle::new((x, m), 4, c.filled())),
            )?
            .label(label.as_str())
            .legend(move |(x, y)| Circle::new((x + 9, y), 4, c.filled()));
        }
        if series.len() > 1 || !series.first().is_some_and(|s| s.0.is_empty()) {
            ch.configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font((FONT, 13))
                .draw()?;
        }
        root.present()?;
    }
    Ok(s)
}

/// Scatter of a per-run value against the run's position in the table.
fn per_run_chart(
    title: &str,
    y_desc: &str,
    pts: &[(usize, f64, usize)],
    legend: &BTreeMap<usize, String>,
) -> Result<String, DE> {
    let n = pts.len();
    let ymax = pts.iter().map(|p| p.1).fold(0.0, f64::max);
    let mut s = String::new();
    {
        let root = SVGBackend::with_string(&mut s, (W, H)).into_drawing_area();
        root.fill(&WHITE)?;
        let mut ch = ChartBuilder::on(&root)
            .caption(title, (FONT, 18))
            .margin(12)
            .x_label_area_size(42)
            .y_label_area_size(72)
            .build_cartesian_2d(-0.5..(n as f64 - 0.5), 0.0..(ymax * 1.15).max(1e-12))?;
        ch.configure_mesh()
            .x_desc("run (table order) [-]")
            .y_desc(y_desc)
            .light_line_style(WHITE.mix(0.0))
            .draw()?;
        for (&g, label) in legend {
            let c = color(g);
            ch.draw_series(
                pts.iter()
                    .filter(|p| p.2 == g)
                    .map(|p| Circle::new((p.0 as f64, p.1), 4, c.filled())),
            )?
            .label(label.as_str())
            .legend(move |(x, y)| Circle::new((x + 9, y), 4, c.filled()));
        }
        ch.configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((FONT, 12))
            .draw()?;
        root.present()?;
    }
    Ok(s)
}

/// Bed slice through the ball's path (|x − W/2| < half_width) in the y–z
/// plane, before (left) and after (right) the shot, coloured by displacement.
fn side_view(title: &str, bed: &Path, fin: &Path, side: f64) -> Result<Option<String>, DE> {
    let (Ok(before), Ok(after)) = (
        crate::store::xyz::read_xyz(bed, |_| 1.0),
        crate::store::xyz::read_xyz(fin, |_| 1.0),
    ) else {
        return Ok(None);
    };
    if before.is_empty() || after.is_empty() {
        return Ok(None);
    }
    let xc = side / 2.0;
    let half = SLICE_HALF;
    let init: BTreeMap<usize, (f64, f64, f64)> = before
        .iter()
        .map(|b| (b.id as usize, (b.pos.x, b.pos.y, b.pos.z)))
        .collect();
    let disp = |b: &crate::engine::BodyInit| -> f64 {
        init.get(&(b.id as usize))
            .map(|p| {
                ((b.pos.x - p.0).powi(2) + (b.pos.y - p.1).powi(2) + (b.pos.z - p.2).powi(2)).sqrt()
            })
            .unwrap_or(0.0)
    };
    let dmax = after
        .iter()
        .filter(|b| b.material == Material::Bead)
        .map(disp)
        .fold(0.0, f64::max)
        .max(1e-12);
    let ztop = before
        .iter()
        .chain(after.iter())
        .filter(|b| b.pos.x.is_finite() && b.pos.z.is_finite())
        .map(|b| b.pos.z + b.radius)
        .fold(0.0, f64::max)
        .min(side * 3.0)
        .max(side * 0.3);
    let cmap = |f: f64| -> RGBColor {
        // blue (0) → yellow → red (1)
        let f = f.clamp(0.0, 1.0);
        let (r, g, b) = if f < 0.5 {
            let u = f * 2.0;
            (40.0 + 215.0 * u, 90.0 + 150.0 * u, 200.0 - 160.0 * u)
        } else {
            let u = (f - 0.5) * 2.0;
            (255.0, 240.0 - 200.0 * u, 40.0)
        };
        RGBColor(r as u8, g as u8, b as u8)
    };
    let pw = 1100u32;
    let ph = 560u32;
    let mut s = String::new();
    {
        let root = SVGBackend::with_string(&mut s, (pw, ph)).into_drawing_area();
        root.fill(&WHITE)?;
        let root = root.titled(title, (FONT, 18))?;
        let (main, bar) = root.split_horizontally(pw - 90);
        let panels = main.split_evenly((1, 2));
        for (k, area) in panels.iter().enumerate() {
            let bodies = if k == 0 { &before } else { &after };
            let mut ch = ChartBuilder::on(area)
                .caption(
                    if k == 0 {
                        "before impact (bed.xyz)"
                    } else {
                        "after impact (final.xyz)"
                    },
                    (FONT, 15),
                )
                .margin(8)
                .x_label_area_size(40)
                .y_label_area_size(56)
                .build_cartesian_2d(0.0..side, 0.0..ztop)?;
            ch.configure_mesh()
                .x_desc("y [m]")
                .y_desc("z [m]")
                .light_line_style(WHITE.mix(0.0))
                .draw()?;
            let (px, _) = ch.plotting_area().dim_in_pixel();
            let scale = px as f64 / side;
            ch.draw_series(
                bodies
                    .iter()
                    .filter(|b| b.material == Material::Bead && (b.pos.x - xc).abs() < half)
                    .map(|b| {
                        let c = if k == 0 {
                            cmap(0.0)
                        } else {
                            cmap(disp(b) / dmax)
                        };
                        Circle::new(
                            (b.pos.y, b.pos.z),
                            ((b.radius * scale).round() as i32).max(1),
                            c.mix(0.85).filled(),
                        )
                    }),
            )?;
            ch.draw_series(
                bodies
                    .iter()
                    .filter(|b| b.material == Material::Ball && b.pos.z < ztop)
                    .map(|b| {
                        Circle::new(
                            (b.pos.y, b.pos.z),
                            ((b.radius * scale).round() as i32).max(2),
                            BLACK.mix(0.7).filled(),
                        )
                    }),
            )?;
        }
        // Colour bar: the unit above it, the two end values right of it
        // (plotters clamps text into its area, so all of it sits inside).
        let bar = bar.margin(46, 60, 6, 0);
        let (_, bh) = bar.dim_in_pixel();
        let off = 24i32;
        let len = bh as i32 - off;
        for i in 0..len {
            let f = 1.0 - i as f64 / len as f64;
            bar.draw(&Rectangle::new(
                [(0, off + i), (16, off + i + 1)],
                cmap(f).filled(),
            ))?;
        }
        let left = |v: VPos| TextStyle::from((FONT, 11).into_font()).pos(Pos::new(HPos::Left, v));
        bar.draw(&Text::new("|Δr| [m]", (0, 0), left(VPos::Top)))?;
        bar.draw(&Text::new(
            format!("{dmax:.1e}"),
            (20, off),
            left(VPos::Top),
        ))?;
        bar.draw(&Text::new("0", (20, off + len), left(VPos::Bottom)))?;
        root.present()?;
    }
    Ok(Some(s))
}

/// The keys the summaries put on the x axis: the first axis column, with
/// the keys zipped with it (they advance together: one x value per point).
pub fn x_group(d: &SweepData) -> Vec<String> {
    let Some(first) = d.axis_columns.first() else {
        return Vec::new();
    };
    let zipped = d
        .info
        .axes
        .iter()
        .find(|a| &a.key == first)
        .map(|a| a.zip_group.clone())
        .unwrap_or_default();
    d.axis_columns
        .iter()
        .filter(|c| *c == first || zipped.contains(c))
        .cloned()
        .collect()
}

/// The x-axis name of `group`: the keys, and their unit when they share one.
pub(super) fn x_desc(group: &[String]) -> String {
    match group {
        [] => "point".to_string(),
        [k] => with_unit(k),
        _ => {
            let unit = |k: &String| with_unit(k).trim_start_matches(k.as_str()).to_string();
            let u = unit(&group[0]);
            if group.iter().all(|k| unit(k) == u) {
                format!("{}{u}", group.join(" / "))
            } else {
                group
                    .iter()
                    .map(|k| with_unit(k))
                    .collect::<Vec<_>>()
                    .join(" / ")
            }
        }
    }
}

/// x positions of points against the x group: numbers when it is one key
/// and every value parses, else evenly spaced categories (zipped keys are
/// labelled with all their values, e.g. `0.015 / 0.03`).
pub(super) fn x_positions(
    points: &[&Point],
    group: &[String],
) -> (Vec<f64>, Option<Vec<(f64, String)>>) {
    let vals: Vec<String> = points
        .iter()
        .map(|p| {
            let v: Vec<&str> = p
                .axis_values
                .iter()
                .filter(|(k, _)| group.contains(k))
                .map(|(_, v)| v.as_str())
                .collect();
            if v.is_empty() {
                p.point.to_string()
            } else {
                v.join(" / ")
            }
        })
        .collect();
    let nums: Vec<Option<f64>> = vals.iter().map(|v| v.parse::<f64>().ok()).collect();
    if group.len() <= 1 && !vals.is_empty() && nums.iter().all(Option::is_some) {
        (nums.into_iter().map(Option::unwrap).collect(), None)
    } else {
        let xs: Vec<f64> = (0..vals.len()).map(|i| i as f64).collect();
        let labels = xs.iter().copied().zip(vals).collect();
        (xs, Some(labels))
    }
}

/// Panels: the points grouped by the values of the axes after the first.
pub fn panels(d: &SweepData) -> Vec<(String, Vec<&Point>)> {
    let x = x_group(d);
    let keys: Vec<&str> = d.info.axes.iter().skip(1).map(|a| a.key.as_str()).collect();
    let cols: Vec<usize> = d
        .axis_columns
        .iter()
        .enumerate()
        .filter(|(_, c)| keys.contains(&c.as_str()) && !x.contains(c))
        .map(|(i, _)| i)
        .filter(|&i| i > 0)
        .collect();
    let mut groups: Vec<(String, Vec<&Point>)> = Vec::new();
    for p in &d.points {
        let label = cols
            .iter()
            .filter_map(|&i| p.axis_values.get(i))
            .map(|(k, v)| format!("{k} = {}", legend_value(v)))
            .collect::<Vec<_>>()
            .join(", ");
        match groups.iter_mut().find(|g| g.0 == label) {
            Some(g) => g.1.push(p),
            None => groups.push((label, vec![p])),
        }
    }
    groups
}

fn legend_of(p: &Point, panel: &str) -> String {
    let l: Vec<String> = p
        .axis_values
        .iter()
        .map(|(k, v)| format!("{k} = {}", legend_value(v)))
        .filter(|kv| !panel.contains(kv.as_str()))
        .collect();
    if l.is_empty() {
        p.label()
    } else {
        l.join(", ")
    }
}

/// Render every figure into `<dir>/fig/` and return them in page order.
pub fn render_all(d: &SweepData, a: &Aggregates) -> Result<Vec<Figure>, ReportError> {
    let mut sink = FigureSink::new(&d.dir, "no stored run has this data")?;
    let t_max = a.t_max.max(1e-9);
    // The ball's figures only for a sweep whose scene has a ball (a
    // collision probe or a heap has none): a run with a ball that stored no
    // data still gets its "no data" panel.
    let ball = d
        .runs
        .iter()
        .any(|r| r.params.ball.enabled && !r.params.probe.collision);
    let reps = |p: usize| -> usize {
        a.bands
            .get(&(p, Observable::KineticEnergy.name().to_string()))
            .and_then(|b| b.count.iter().max().copied())
            .unwrap_or(0) as usize
    };
    let few = |n: usize| {
        if n < 2 {
            " (no band: fewer than 2 repetitions)"
        } else {
            ""
        }
    };
    let x_keys = x_group(d);
    let x_key = if x_keys.is_empty() {
        "point".to_string()
    } else {
        x_keys.join(" / ")
    };

    // Per point: kinetic energy (log y, geometric) and ball speed (linear
    // and log y side by side).
    for p in &d.points {
        let label = p.label();
        let n = reps(p.point);
        let band = |obs: Observable| {
            a.bands
                .get(&(p.point, obs.name().to_string()))
                .filter(|b| !b.t.is_empty())
        };
        let title = format!("Kinetic energy vs time — {label}");
        let svg = band(Observable::KineticEnergy)
            .map(|b| {
                band_chart(
                    &[(label.clone(), color(0), b)],
                    ChartOpts {
                        title: &title,
                        y_desc: "kinetic energy [J]",
                        bands: true,
                        log_y: true,
                        stat: Stat::Geometric,
                        t_max,
                        title_size: 18,
                    },
                )
                .map(Some)
            })
            .unwrap_or(Ok(None));
        sink.emit(
            &format!("ke_p{}", p.point),
            "Per swept value",
            format!(
                "Total kinetic energy vs time during the shot for {label} (log y): curve = {GEO} over N = {n} repetitions; band = {GEO_BAND}{}. {}",
                few(n),
                mirrors(Some("Figs 4–6, 10, 13"))
            ),
            svg,
            &title,
        )?;
        if !ball {
            continue;
        }
        let title = format!("Ball speed vs time — {label}");
        let svg = band(Observable::BallSpeed)
            .map(|b| {
                lin_log_chart(
                    &title,
                    "ball speed [m/s]",
                    &[(label.clone(), color(0), b)],
                    true,
                    t_max,
                )
                .map(Some)
            })
            .unwrap_or(Ok(None));
        sink.emit(
            &format!("speed_p{}", p.point),
            "Per swept value",
            format!(
                "Ball speed |v| vs time during the shot for {label}, N = {n} repetitions. Left, linear as in the study: mean ± 1 sample std (ddof = 1). Right, log y, so the speed after the impact shows: {GEO}, band = {GEO_BAND}{}. {}",
                few(n),
                mirrors(Some("Figs 4–6, 14"))
            ),
            svg,
            &title,
        )?;
        if band(Observable::BallDepth).is_some() {
            let title = format!("Ball depth vs time — {label}");
            sink.emit(
                &format!("depth_p{}", p.point),
                "Per swept value",
                format!(
                    "Ball depth (its lowest point below the highest bead's top) vs time for {label}, each of the N = {n} repetitions (grey), and for each fitted repetition the drag law m z̈ = m g − k z − (m/d₁) ż² of Katsuragi & Durian (2007) with its own fitted k and d₁, integrated from its first contact, its speed there and its local surface (red, dashed). Runs left out of the fit (ball near the floor, ball left the bed) have no red curve; the time axis ends at three times the longest fitted penetration. {}",
                    mirrors(None)
                ),
                super::impact::depth_law_svg(d, p.point, &title, t_max),
                &title,
            )?;
        }
    }

    let has_drag = d.runs.iter().any(|r| {
        r.meta
            .as_ref()
            .and_then(|m| m.drag.as_ref())
            .is_some_and(|m| m.k.is_some())
    });

    // Overlays and summaries, one panel per value of the later axes.
    for (g, (panel, pts)) in panels(d).into_iter().enumerate() {
        let suffix = if panel.is_empty() {
            String::new()
        } else {
            format!(" — {panel}")
        };
        let curves_of = |obs: Observable| -> Vec<(String, RGBColor, &Band)> {
            pts.iter()
                .enumerate()
                .filter_map(|(i, p)| {
                    a.bands
                        .get(&(p.point, obs.name().to_string()))
                        .filter(|b| !b.t.is_empty())
                        .map(|b| (legend_of(p, &panel), color(i), b))
                })
                .collect()
        };
        // Kinetic energy: geometric means on log y.
        let title = format!("Kinetic energy vs time{suffix}");
        let curves = curves_of(Observable::KineticEnergy);
        let svg = if curves.is_empty() {
            Ok(None)
        } else {
            band_chart(
                &curves,
                ChartOpts {
                    title: &title,
                    y_desc: "kinetic energy [J]",
                    bands: false,
                    log_y: true,
                    stat: Stat::Geometric,
                    t_max,
                    title_size: 18,
                },
            )
            .map(Some)
        };
        sink.emit(
            &format!("ke_overlay_g{g}"),
            "Overlays",
            format!(
                "Kinetic energy vs time (log y), one curve per value of {x_key}{suffix}; each curve is the {GEO} over the repetitions of its point. {}",
                mirrors(Some("Figs 11, 15, 19"))
            ),
            svg,
            &title,
        )?;
        let title = format!("Ball speed vs time{suffix}");
        let curves = curves_of(Observable::BallSpeed);
        let svg = if curves.is_empty() {
            Ok(None)
        } else {
            lin_log_chart(&title, "ball speed [m/s]", &curves, false, t_max).map(Some)
        };
        if ball {
            sink.emit(
            &format!("speed_overlay_g{g}"),
            "Overlays",
            format!(
                "Ball speed vs time, one curve per value of {x_key}{suffix}: left linear (arithmetic mean over the repetitions, as in the study), right log y ({GEO}), where the speeds after the impact separate. {}",
                mirrors(Some("Figs 11, 16"))
            ),
            svg,
            &title,
        )?;
        }
        let title = format!("Mean ball depth (penetration below the bed surface) vs time{suffix}");
        let curves = curves_of(Observable::BallDepth);
        let svg = if curves.is_empty() {
            Ok(None)
        } else {
            band_chart(
                &curves,
                ChartOpts {
                    title: &title,
                    y_desc: "ball depth [m]",
                    bands: true,
                    log_y: false,
                    stat: Stat::Mean,
                    t_max,
                    title_size: 16,
                },
            )
            .map(Some)
        };
        if ball {
            sink.emit(
            &format!("depth_overlay_g{g}"),
            "Overlays",
            format!(
                "Ball depth below the bed surface vs time, one curve per value of {x_key}{suffix}: mean ± 1 sample std (ddof = 1) over the repetitions of its point. {}",
                mirrors(None)
            ),
            svg,
            &title,
        )?;
        }

        let (xs, xl) = x_positions(&pts, &x_keys);
        let series_of = |metric: Metric| -> Vec<(f64, f64, f64)> {
            pts.iter()
                .zip(&xs)
                .filter_map(|(p, &x)| {
                    let (m, s, _) = a.point_metrics.get(&(p.point, metric.name().to_string()))?;
                    Some((x, (*m)?, s.unwrap_or(0.0)))
                })
                .collect()
        };
        let stats = "per run, then mean ± 1 sample std (ddof = 1) over the repetitions of each point (error bars)";
        // Time to stabilisation: the study's measure and the bed's.
        let title = format!("Time to stabilisation{suffix}");
        let both: Vec<ErrorSeries> = [
            (
                "stop rule fired (the study's measure)".to_string(),
                color(0),
                series_of(Metric::TimeToStabilisation),
            ),
            (
                format!("bed settled: KE < {SETTLE_FRACTION:.0e} × peak for good"),
                color(3),
                series_of(Metric::BedSettleTime),
            ),
        ]
        .into_iter()
        .filter(|s| !s.2.is_empty())
        .collect();
        let svg = if both.is_empty() {
            Ok(None)
        } else {
            errorbar_chart(&title, &x_desc(&x_keys), "time [s]", &both, xl.as_deref()).map(Some)
        };
        sink.emit(
            &format!("sum_tstab_g{g}"),
            "Summaries against the swept parameter",
            format!(
                "Time to stabilisation against {x_key}{suffix}, two measures: when the shot's stop rule fired (the study's \"time to stabilisation\"; it cannot come before stop.min_time, so it mostly measures the rule), and when the bed settled: the time after which the total kinetic energy stays below {SETTLE_FRACTION:.0e} of its peak in the shot (runs still above it when they stopped have no value and are left out). {stats}. {}",
                mirrors(Some("Figs 9, 12, 20"))
            ),
            svg,
            &title,
        )?;
        for (metric, short, ylab, what, mirror) in [
            (
                Metric::MeanKineticEnergy,
                "sum_ke",
                "time-mean kinetic energy [J]",
                "Mean kinetic energy over the shot",
                Some("Figs 7, 12, 20"),
            ),
            (
                Metric::MeanBallSpeed,
                "sum_speed",
                "time-mean ball speed [m/s]",
                "Mean ball speed over the shot",
                Some("Figs 8, 12, 20"),
            ),
            (
                Metric::MaxDepth,
                "sum_depth",
                "max penetration depth [m]",
                "Maximum penetration depth",
                None,
            ),
            (
                Metric::EnergyDissipated,
                "sum_dissipated",
                "energy dissipated [J]",
                "Energy dissipated in the shot",
                None,
            ),
            (
                Metric::DragK,
                "sum_drag_k",
                "k [N/m]",
                "Drag-law k (Katsuragi–Durian, fitted runs)",
                None,
            ),
            (
                Metric::DragD1,
                "sum_drag_d1",
                "d₁ [m]",
                "Drag-law d₁ (Katsuragi–Durian, fitted runs)",
                None,
            ),
        ] {
            // The drag law's summaries only for sweeps with a fitted run.
            if matches!(metric, Metric::DragK | Metric::DragD1) && !has_drag
                || matches!(metric, Metric::MeanBallSpeed | Metric::MaxDepth) && !ball
            {
                continue;
            }
            let pts_e = series_of(metric);
            let title = format!("{what}{suffix}");
            let svg = if pts_e.is_empty() {
                Ok(None)
            } else {
                errorbar_chart(
                    &title,
                    &x_desc(&x_keys),
                    ylab,
                    &[(String::new(), color(0), pts_e)],
                    xl.as_deref(),
                )
                .map(Some)
            };
            sink.emit(
                &format!("{short}_g{g}"),
                "Summaries against the swept parameter",
                format!(
                    "{what} against {x_key}{suffix}: {stats}. {}",
                    mirrors(mirror)
                ),
                svg,
                &title,
            )?;
        }
    }

    // Maximum overlap ratio per run.
    let mut pts = Vec::new();
    let mut legend = BTreeMap::new();
    let mut order: Vec<usize> = (0..d.runs.len()).collect();
    order.sort_by_key(|&i| (d.runs[i].point, d.runs[i].repetition));
    for (k, &ri) in order.iter().enumerate() {
        let r = &d.runs[ri];
        if let Some(v) = d.series.get(&ri).and_then(|s| s.max_overlap_all) {
            let pi = d
                .points
                .iter()
                .position(|p| p.point == r.point)
                .unwrap_or(0);
            pts.push((k, v, pi));
            legend.entry(pi).or_insert_with(|| d.points[pi].label());
        }
    }
    let title = "Maximum overlap ratio per run";
    let svg = if pts.is_empty() {
        Ok(None)
    } else {
        per_run_chart(title, "max overlap ratio [-]", &pts, &legend).map(Some)
    };
    sink.emit(
        "overlap_runs",
        "Contacts",
        "Maximum overlap ratio (overlap over bead size, as stored in series.parquet) of each run over both phases, runs in table order, coloured by point. Small values (well below 0.1) mean the contacts stayed physical. Not in the study (extension).".to_string(),
        svg,
        title,
    )?;

    // Side views: each from its run's own box side (config.toml).
    for p in &d.points {
        let first = d
            .runs
            .iter()
            .filter(|r| {
                r.point == p.point
                    && r.folder.join("final.xyz").exists()
                    && r.folder.join("bed.xyz").exists()
            })
            .min_by_key(|r| (!r.done(), r.repetition));
        let title = format!("Side view of the bed — {}", p.label());
        let svg = match first {
            Some(r) => side_view(
                &title,
                &r.folder.join("bed.xyz"),
                &r.folder.join("final.xyz"),
                r.box_side(),
            ),
            None => Ok(None),
        };
        sink.emit(
            &format!("side_p{}", p.point),
            "Side views",
            format!(
                "Slice |x − W/2| < {SLICE_HALF} m through the ball's path (W = {} m, box.side of the run), y–z plane, {} (repetition {}): beads as circles, after-impact beads coloured by displacement |r_final − r_bed| (colour bar), ball in grey-black. {}",
                first.map_or("–".to_string(), |r| format!("{}", r.box_side())),
                p.label(),
                first
                    .map(|r| r.repetition.to_string())
                    .unwrap_or_else(|| "–".into()),
                mirrors(None)
            ),
            svg,
            &title,
        )?;
    }
    let _ = value_text;
    Ok(sink.figs)
}

/// The animations of the impact: per point, the first done repetition that
/// recorded `trajectory.xyz` (a sweep asks for them with
/// `output.trajectory_every`). Points without one get no figure.
pub fn render_animations(d: &SweepData) -> Result<Vec<Figure>, ReportError> {
    let fig_dir = d.dir.join("fig");
    std::fs::create_dir_all(&fig_dir).map_err(ReportError::io(&fig_dir))?;
    let chosen: Vec<(&Point, &super::data::RunInfo)> = d
        .points
        .iter()
        .filter_map(|p| {
            d.runs
                .iter()
                .filter(|r| r.point == p.point && r.done() && r.trajectory.is_some())
                .min_by_key(|r| r.repetition)
                .map(|r| (p, r))
        })
        .collect();
    // One point's frames at a time in each thread: parsing dominates.
    let rendered: Vec<Result<Option<(Figure, String)>, String>> = {
        use rayon::prelude::*;
        chosen
            .par_iter()
            .map(|(p, r)| {
                let path = r.trajectory.as_ref().expect("filtered");
                let frames = read_shot_frames(path)?;
                let title = format!("The impact — {}, repetition {}", p.label(), r.repetition);
                let Some(svg) = animation_svg(&title, &frames, r.box_side()) else {
                    return Ok(None);
                };
                let dt = if frames.len() > 1 {
                    (frames[frames.len() - 1].time - frames[0].time) / (frames.len() - 1) as f64
                } else {
                    0.0
                };
                let file = format!("fig/anim_p{}.svg", p.point);
                Ok(Some((
                    Figure {
                        file,
                        section: "The impact, animated".into(),
                        caption: format!(
                            "The impact, animated ({} frames of run {}, {:.1} ms apart, t = {:.1}–{:.1} ms of the shot, shown {FRAME_SECONDS} s each, looping): the slice |x − W/2| < {SLICE_HALF} m through the ball's path (W = {} m), y–z plane, beads coloured by speed |v| on a log scale (colour bar), ball in grey. Drawn from the run's trajectory.xyz. {}",
                            frames.len(),
                            r.run_id,
                            dt * 1e3,
                            frames[0].time * 1e3,
                            frames[frames.len() - 1].time * 1e3,
                            r.box_side(),
                            mirrors(None)
                        ),
                        has_data: true,
                    },
                    svg,
                )))
            })
            .collect()
    };
    let mut figs = Vec::new();
    for res in rendered {
        match res {
            Ok(Some((f, svg))) => {
                write_atomic(&d.dir.join(&f.file), svg.as_bytes())?;
                figs.push(f);
            }
            Ok(None) => {}
            Err(e) => return Err(ReportError::Other(e)),
        }
    }
    Ok(figs)
}

/// The statistic of log-axis curves, for captions.
pub(super) const GEO: &str = "geometric mean exp(mean ln x)";
/// The band of log-axis curves, for captions.
pub(super) const GEO_BAND: &str =
    "geometric mean ×/÷ geometric std, exp(±1 sample std of ln x, ddof = 1)";

/// The caption's last sentence: which of the study's figures this mirrors.
fn mirrors(figs: Option<&str>) -> String {
    match figs {
        Some(f) => format!("Mirrors the study's {f}."),
        None => "Not in the study (extension).".to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_ticks_are_labelled_with_their_own_value() {
        assert_eq!(log_label(-3.0), "1e-3");
        assert_eq!(log_label(2.0), "1e2");
        assert_eq!(log_label(-2.5), "3.2e-3");
        assert_eq!(log_label(std::f64::consts::LOG10_2), "2.0e0");
    }

    #[test]
    fn every_category_is_labelled() {
        let cats: Vec<(f64, String)> = (0..7).map(|i| (i as f64, format!("cat-{i}"))).collect();
        let pts: Vec<(f64, f64, f64)> = (0..7).map(|i| (i as f64, 1.0 + i as f64, 0.1)).collect();
        let svg = errorbar_chart(
            "t",
            "range",
            "y [-]",
            &[(String::new(), color(0), pts)],
            Some(&cats),
        )
        .unwrap();
        for (_, c) in &cats {
            assert_eq!(svg.matches(c.as_str()).count(), 1, "{c}");
        }
    }
}
