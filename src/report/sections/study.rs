//! The study's section of the page: per swept value the kinetic energy,
//! the ball's speed and depth against time; the overlays of every value;
//! the summaries against the swept parameter (the study's Figs 4–20), the
//! overlaps per run and the side views of the bed.

use std::collections::BTreeMap;
use std::path::Path;

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::{Rendered, Shows, impact, mirrors, study_figure};
use crate::report::animate::SLICE_HALF;
use crate::report::chart::{
    ChartOpts, DE, ErrorSeries, FONT, FigureSink, Placement, Stat, band_chart, color, drawn,
    errorbar_chart, lin_log_chart, per_run_chart, x_desc, x_group, x_positions,
};
use crate::report::data::{Aggregates, Band, Point, SETTLE_FRACTION, SweepData, legend_value};
use crate::report::{ReportError, html};
use crate::scenario::params::Material;
use crate::store::{Metric, Observable};
use minijinja::context;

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

/// The caption `name` of `study_captions.txt`.
fn caption(name: &str, args: minijinja::Value) -> Result<String, ReportError> {
    html::caption("study_captions.txt", name, args)
}

/// Panels: the points grouped by the values of the axes after the first.
fn panels(d: &SweepData) -> Vec<(String, Vec<&Point>)> {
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

/// The study's figures, written into `<dir>/fig/`, in page order: the
/// overlays of kinetic energy and ball speed and the stabilisation summary
/// among the key figures, the others in the gallery.
pub fn render(d: &SweepData, a: &Aggregates) -> Result<Rendered, ReportError> {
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
            Placement::Gallery,
            caption(
                "ke_point",
                context! { label, n, mirrors => mirrors(study_figure(&x_keys, Shows::KePoint)) },
            )?,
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
            Placement::Gallery,
            caption(
                "speed_point",
                context! { label, n, mirrors => mirrors(study_figure(&x_keys, Shows::SpeedPoint)) },
            )?,
            svg,
            &title,
        )?;
        if band(Observable::BallDepth).is_some() {
            let title = format!("Ball depth vs time — {label}");
            sink.emit(
                &format!("depth_p{}", p.point),
                "Per swept value",
                Placement::Gallery,
                caption(
                    "depth_point",
                    context! { label, n, mirrors => mirrors(None) },
                )?,
                impact::depth_law_svg(d, p.point, &title, t_max),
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
        let svg = drawn(!curves.is_empty(), || {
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
        });
        sink.emit(
            &format!("ke_overlay_g{g}"),
            "Overlays",
            Placement::Key(0),
            caption(
                "ke_overlay",
                context! { x_key, suffix, mirrors => mirrors(study_figure(&x_keys, Shows::KeOverlay)) },
            )?,
            svg,
            &title,
        )?;
        let title = format!("Ball speed vs time{suffix}");
        let curves = curves_of(Observable::BallSpeed);
        if ball {
            let svg = drawn(!curves.is_empty(), || {
                lin_log_chart(&title, "ball speed [m/s]", &curves, false, t_max)
            });
            sink.emit(
                &format!("speed_overlay_g{g}"),
                "Overlays",
                Placement::Key(1),
                caption(
                    "speed_overlay",
                    context! { x_key, suffix, mirrors => mirrors(study_figure(&x_keys, Shows::SpeedOverlay)) },
                )?,
                svg,
                &title,
            )?;
        }
        let title = format!("Mean ball depth (penetration below the bed surface) vs time{suffix}");
        let curves = curves_of(Observable::BallDepth);
        if ball {
            let svg = drawn(!curves.is_empty(), || {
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
            });
            sink.emit(
                &format!("depth_overlay_g{g}"),
                "Overlays",
                Placement::Gallery,
                caption(
                    "depth_overlay",
                    context! { x_key, suffix, mirrors => mirrors(None) },
                )?,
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
        let svg = drawn(!both.is_empty(), || {
            errorbar_chart(&title, &x_desc(&x_keys), "time [s]", &both, xl.as_deref())
        });
        sink.emit(
            &format!("sum_tstab_g{g}"),
            "Summaries against the swept parameter",
            Placement::Key(2),
            caption(
                "stabilisation",
                context! {
                    x_key,
                    suffix,
                    settle_fraction => format!("{SETTLE_FRACTION:.0e}"),
                    mirrors => mirrors(study_figure(&x_keys, Shows::Stabilisation)),
                },
            )?,
            svg,
            &title,
        )?;
        for (metric, short, ylab, what, mirror) in [
            (
                Metric::MeanKineticEnergy,
                "sum_ke",
                "time-mean kinetic energy [J]",
                "Mean kinetic energy over the shot",
                study_figure(&x_keys, Shows::KeOverlay),
            ),
            (
                Metric::MeanBallSpeed,
                "sum_speed",
                "time-mean ball speed [m/s]",
                "Mean ball speed over the shot",
                study_figure(&x_keys, Shows::SpeedOverlay),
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
            let svg = drawn(!pts_e.is_empty(), || {
                errorbar_chart(
                    &title,
                    &x_desc(&x_keys),
                    ylab,
                    &[(String::new(), color(0), pts_e)],
                    xl.as_deref(),
                )
            });
            sink.emit(
                &format!("{short}_g{g}"),
                "Summaries against the swept parameter",
                Placement::Gallery,
                caption(
                    "summary",
                    context! { what, x_key, suffix, mirrors => mirrors(mirror) },
                )?,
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
    let svg = drawn(!pts.is_empty(), || {
        per_run_chart(title, "max overlap ratio [-]", &pts, &legend)
    });
    sink.emit(
        "overlap_runs",
        "Contacts",
        Placement::Gallery,
        caption("overlaps", context! {})?,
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
            Placement::Gallery,
            caption(
                "side_view",
                context! {
                    slice_half => SLICE_HALF.to_string(),
                    side => first.map_or("–".to_string(), |r| format!("{}", r.box_side())),
                    label => p.label(),
                    repetition => first
                        .map(|r| r.repetition.to_string())
                        .unwrap_or_else(|| "–".into()),
                    mirrors => mirrors(None),
                },
            )?,
            svg,
            &title,
        )?;
    }
    Ok(Rendered::new(sink.figs, String::new()))
}
