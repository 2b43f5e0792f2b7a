//! The sections of a sweep's page, one file each. A section reads the
//! loaded sweep (and its aggregates where it needs them), writes its
//! figures into the folder's `fig/`, and returns them with its HTML; it
//! says itself where each figure goes (a key figure, the gallery, or in
//! its own HTML). The page is [`render`]'s list, in page order.

pub mod animations;
pub mod impact;
pub mod numerics;
pub mod repose;
pub mod study;

use super::ReportError;
use super::chart::Figure;
use super::data::{Aggregates, SweepData};

/// What one section puts on the page.
#[derive(Debug, Default)]
pub struct Rendered {
    /// Its figures, each with its placement.
    pub figures: Vec<Figure>,
    /// Its own HTML, after the page's key figures (empty when the section
    /// is only figures, or has nothing to say about this sweep).
    pub html: String,
    /// HTML after the gallery.
    pub after_gallery: String,
}

impl Rendered {
    /// A section's figures and its HTML, nothing after the gallery.
    fn new(figures: Vec<Figure>, html: String) -> Rendered {
        Rendered {
            figures,
            html,
            after_gallery: String::new(),
        }
    }
}

/// Every section of a sweep's page, in page order.
pub fn render(d: &SweepData, a: &Aggregates) -> Result<Vec<Rendered>, ReportError> {
    Ok(vec![
        animations::render(d)?,
        study::render(d, a)?,
        numerics::render(d)?,
        impact::render(d)?,
        repose::render(d)?,
    ])
}

/// A figure of a sweep's page that has a counterpart in the study.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Shows {
    /// Kinetic energy against time at one swept value.
    KePoint,
    /// Ball speed against time at one swept value.
    SpeedPoint,
    /// Kinetic energy against time, one curve per swept value (and its
    /// time-mean against the swept value).
    KeOverlay,
    /// Ball speed against time, one curve per swept value (and its
    /// time-mean against the swept value).
    SpeedOverlay,
    /// Time to stabilisation against the swept value.
    Stabilisation,
}

/// The study's figure that `shows` mirrors in a sweep over `x_keys` (the
/// first axis group): the study swept bead γ, the diameter range, the
/// ball's angle and the bead count (SPEC §5), each with figures of its
/// own; a sweep over anything else, or a figure the study did not draw
/// for that sweep, mirrors none.
pub(super) fn study_figure(x_keys: &[String], shows: Shows) -> Option<&'static str> {
    let sweep = match x_keys.first().map(String::as_str)? {
        "bead.gamma" => 0,
        "bed.d_lo" | "bed.d_hi" => 1,
        "ball.angle" => 2,
        "bed.count" => 3,
        _ => return None,
    };
    // Per sweep: γ, diameters, angle, count (the study's figure captions).
    let figs: [Option<&'static str>; 4] = match shows {
        Shows::KePoint => [Some("Figs 4, 6"), Some("Fig 10"), Some("Fig 13"), None],
        Shows::SpeedPoint => [Some("Fig 5"), None, Some("Fig 14"), None],
        Shows::KeOverlay => [
            Some("Fig 7"),
            Some("Fig 11"),
            Some("Fig 15"),
            Some("Fig 19"),
        ],
        Shows::SpeedOverlay => [Some("Fig 8"), None, Some("Fig 16"), None],
        Shows::Stabilisation => [Some("Fig 9"), Some("Fig 12"), None, Some("Fig 20")],
    };
    figs[sweep]
}

/// The caption's last sentence: which of the study's figures this mirrors.
pub(super) fn mirrors(figs: Option<&str>) -> String {
    match figs {
        Some(f) => format!("Mirrors the study's {f}."),
        None => "Not in the study (extension).".to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn keys(k: &[&str]) -> Vec<String> {
        k.iter().map(|s| s.to_string()).collect()
    }

    /// The study's figures, by its captions: Figs 7, 11, 15, 19 are the
    /// kinetic-energy overlays of its four sweeps; a sweep it did not run
    /// mirrors nothing.
    #[test]
    fn each_study_sweep_names_its_own_figure() {
        let ke = |k: &[&str]| study_figure(&keys(k), Shows::KeOverlay);
        assert_eq!(ke(&["bead.gamma"]), Some("Fig 7"));
        assert_eq!(ke(&["bed.d_lo", "bed.d_hi"]), Some("Fig 11"));
        assert_eq!(ke(&["ball.angle", "bead.gamma"]), Some("Fig 15"));
        assert_eq!(ke(&["bed.count"]), Some("Fig 19"));
        assert_eq!(ke(&["integrator.dt"]), None);
        assert_eq!(ke(&[]), None);
        let g = keys(&["bead.gamma"]);
        assert_eq!(study_figure(&g, Shows::SpeedOverlay), Some("Fig 8"));
        assert_eq!(study_figure(&g, Shows::Stabilisation), Some("Fig 9"));
        assert_eq!(
            study_figure(&keys(&["bed.count"]), Shows::SpeedOverlay),
            None
        );
        assert_eq!(
            mirrors(study_figure(&keys(&["stop.max_time"]), Shows::KePoint)),
            "Not in the study (extension)."
        );
    }
}
