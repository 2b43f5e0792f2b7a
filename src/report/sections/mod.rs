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

/// The caption's last sentence: which of the study's figures this mirrors.
pub(super) fn mirrors(figs: Option<&str>) -> String {
    match figs {
        Some(f) => format!("Mirrors the study's {f}."),
        None => "Not in the study (extension).".to_string(),
    }
}
