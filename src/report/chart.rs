//! The chart toolkit of the report pages: the figure sizes, colours and
//! font, the [`Figure`] a page lists and the sink that writes it, and the
//! charts every section draws (bands against time, linear beside log y,
//! error bars against the swept parameter, per-run scatter, log-log
//! curves), drawn with plotters (SVG backend, text sized by plotters'
//! built-in estimate: no fonts needed). It knows nothing of the sections.

use std::collections::BTreeMap;
use std::path::Path;

use plotters::coord::combinators::IntoLogRange;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::data::{Band, Point, SweepData};
use super::{ReportError, esc};
use crate::store::write_atomic;

/// One figure of a page.
#[derive(Debug, Clone)]
pub struct Figure {
    /// Path relative to the sweep folder, e.g. `fig/ke_p0.svg`.
    pub file: String,
    /// The heading the figure is listed under in the gallery.
    pub section: String,
    pub caption: String,
    /// False when the figure only states that its data is missing.
    pub has_data: bool,
    /// Where the page shows it.
    pub placement: Placement,
}

/// Where a page shows a figure.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Placement {
    /// Among the key figures the page opens with, ranked (lowest first;
    /// figures of one rank in their sections' order).
    Key(u8),
    /// In the gallery, under its section's heading.
    Gallery,
    /// Shown by its section's own HTML: the page does not list it.
    Embedded,
}

/// A figure's width and height [px] (wide figures are multiples).
pub(super) const W: u32 = 640;
pub(super) const H: u32 = 420;
/// The figures' font family.
pub(super) const FONT: &str = "sans-serif";

/// Colour `i` of the figures' palette (matplotlib's tab10), cycling.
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

/// A chart drawn only when it has something to show; `None` (the sink's
/// "no data" panel) otherwise.
pub(super) fn drawn(
    has_data: bool,
    draw: impl FnOnce() -> Result<String, DE>,
) -> Result<Option<String>, DE> {
    if has_data { draw().map(Some) } else { Ok(None) }
}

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
        placement: Placement,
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
            placement,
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
pub(super) fn band_chart(curves: &[(String, RGBColor, &Band)], o: ChartOpts) -> Result<String, DE> {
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
pub(super) fn errorbar_chart(
    title: &str,
    x_desc: &str,
    y_desc: &str,
    series: &[ErrorSeries],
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

/// One curve of a log–log chart: legend, colour, (x, y) points.
pub(super) type LogLogSeries<'a> = (&'a str, RGBColor, Vec<(f64, f64)>);

/// Log–log chart of labelled curves (markers joined by lines) into `area`,
/// with an optional shaded floor (values below it are noise).
pub(super) fn loglog(
    area: &Area<'_>,
    title: &str,
    x_desc: &str,
    y_desc: &str,
    series: &[LogLogSeries],
    floor: Option<f64>,
    legend: SeriesLabelPosition,
) -> Result<(), DE> {
    let pts: Vec<(f64, f64)> = series
        .iter()
        .flat_map(|s| s.2.iter().copied())
        .filter(|(x, y)| *x > 0.0 && *y > 0.0 && x.is_finite() && y.is_finite())
        .collect();
    if pts.is_empty() {
        return Ok(());
    }
    let span = |v: &mut dyn Iterator<Item = f64>| {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for x in v {
            lo = lo.min(x);
            hi = hi.max(x);
        }
        (lo / 2.0, hi * 2.0)
    };
    let (x0, x1) = span(&mut pts.iter().map(|p| p.0));
    let (mut y0, y1) = span(&mut pts.iter().map(|p| p.1));
    if let Some(f) = floor {
        y0 = y0.min(f / 2.0);
    }
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FONT, 15))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .x_label_formatter(&|v| format!("{v:.0e}"))
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .label_style((FONT, 12))
        .draw()?;
    if let Some(f) = floor {
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(x0, y0), (x1, f)],
                RGBColor(200, 200, 200).mix(0.5).filled(),
            )))?
            .label("seed-to-seed spread (below: no gain)")
            .legend(|(x, y)| {
                Rectangle::new(
                    [(x, y - 5), (x + 15, y + 5)],
                    RGBColor(200, 200, 200).filled(),
                )
            });
    }
    for (label, c, v) in series {
        let c = *c;
        let v: Vec<(f64, f64)> = v
            .iter()
            .copied()
            .filter(|(x, y)| *x > 0.0 && *y > 0.0)
            .collect();
        chart
            .draw_series(LineSeries::new(v.clone(), c.stroke_width(2)))?
            .label(*label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 15, y)], c.stroke_width(2)));
        chart.draw_series(v.iter().map(|p| Circle::new(*p, 4, c.filled())))?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font((FONT, 12))
        .position(legend)
        .draw()?;
    Ok(())
}

/// Scatter of a per-run value against the run's position in the table.
pub(super) fn per_run_chart(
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

/// The statistic of log-axis curves, for captions.
pub(super) const GEO: &str = "geometric mean exp(mean ln x)";
/// The band of log-axis curves, for captions.
pub(super) const GEO_BAND: &str =
    "geometric mean ×/÷ geometric std, exp(±1 sample std of ln x, ddof = 1)";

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
