//! What every bed generator shares (the layers rule in `generate`, the
//! study's in `study::bed`): the uniform draw and the reasons a bed cannot
//! be made. A leaf, so that the generators need not import each other.

use rand_chacha::rand_core::RngCore;

/// Uniform in [0, 1) from 53 random bits.
pub fn uniform(rng: &mut impl RngCore) -> f64 {
    (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// Why a bed could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BedError {
    #[error(
        "bed.d_hi = {d_hi} m does not fit in a box of side {side} m: beads must be smaller than the box"
    )]
    TooWide { d_hi: f64, side: f64 },
    #[error(
        "{count} beads of diameter [{d_lo}, {d_hi}] m need about {need:.3} m of height at random packing, \
         more than bed.max_height = {max_height} m"
    )]
    TooTall {
        count: usize,
        d_lo: f64,
        d_hi: f64,
        need: f64,
        max_height: f64,
    },
    #[error("placed only {placed} of {count} beads below bed.max_height = {max_height} m")]
    Incomplete {
        placed: usize,
        count: usize,
        max_height: f64,
    },
}
