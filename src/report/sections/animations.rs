//! The impact, animated: per point, the first done repetition that
//! recorded `trajectory.xyz` (a sweep asks for them with
//! `output.trajectory_every`), as an SVG that plays in the page.

use super::{Rendered, mirrors};
use crate::report::animate::{FRAME_SECONDS, SLICE_HALF, animation_svg, read_shot_frames};
use crate::report::chart::{Figure, Placement};
use crate::report::data::{Point, RunInfo, SweepData};
use crate::report::{ReportError, html};
use crate::store::write_atomic;

/// The animations of the impact, in the gallery (the first also among the
/// key figures); points without a trajectory get none. When no run
/// recorded one, a note after the gallery says how to ask for them.
pub fn render(d: &SweepData) -> Result<Rendered, ReportError> {
    let fig_dir = d.dir.join("fig");
    std::fs::create_dir_all(&fig_dir).map_err(ReportError::io(&fig_dir))?;
    let chosen: Vec<(&Point, &RunInfo)> = d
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
                        caption: html::caption(
                            "animations_captions.txt",
                            "animation",
                            minijinja::context! {
                                frames => frames.len(),
                                run => &r.run_id,
                                apart => format!("{:.1}", dt * 1e3),
                                t0 => format!("{:.1}", frames[0].time * 1e3),
                                t1 => format!("{:.1}", frames[frames.len() - 1].time * 1e3),
                                frame_seconds => FRAME_SECONDS.to_string(),
                                slice_half => SLICE_HALF.to_string(),
                                side => r.box_side().to_string(),
                                mirrors => mirrors(None),
                            },
                        )
                        .map_err(|e| e.to_string())?,
                        has_data: true,
                        placement: Placement::Gallery,
                    },
                    svg,
                )))
            })
            .collect()
    };
    let mut figs: Vec<Figure> = Vec::new();
    for res in rendered {
        match res {
            Ok(Some((mut f, svg))) => {
                write_atomic(&d.dir.join(&f.file), svg.as_bytes())?;
                if figs.is_empty() {
                    f.placement = Placement::Key(KEY_RANK);
                }
                figs.push(f);
            }
            Ok(None) => {}
            Err(e) => return Err(ReportError::Other(e)),
        }
    }
    let after_gallery = if figs.is_empty() {
        html::render("no_trajectory.html", minijinja::context! {})?
    } else {
        String::new()
    };
    Ok(Rendered {
        figures: figs,
        html: String::new(),
        after_gallery,
    })
}

/// The first animation's rank among the key figures: after the study's.
const KEY_RANK: u8 = 3;
