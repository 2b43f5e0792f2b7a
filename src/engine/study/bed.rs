//! The study's bed generator (`bed.generator = "study"`, the default under
//! `profile = "study-code"`), as `CannonballParticleGenerator.kt` of
//! github.com/tdorado/ss-final (commit 49c80d0) places its beads:
//!
//! - every attempt draws a new diameter d uniform in [d_lo, d_hi), then x
//!   and y uniform in [r, W − r), in that order; the bead's bottom sits on
//!   the current layer height: z = z_layer + r;
//! - it is refused when its centre is closer than r + r' to the centre of
//!   any bead already placed (a 3-D test, strict <), else placed;
//! - a placement resets the count of consecutive refusals; when that count
//!   exceeds `bed.attempts` (the study's 100), z_layer rises by the radius
//!   of the bead just refused and the count restarts.
//!
//! Beads therefore fill the hollows between the beads below them before the
//! layer rises, and the column is about half as tall as the "layers"
//! generator's. The study drew its numbers unseeded; here they come from
//! ChaCha8 seeded with the run's seed, so its rule, not its draws, is
//! replayed. The study had no cap on attempts; here a bead that would reach
//! above `bed.max_height` is an error, so generation always ends.
//!
//! The overlap test reads a grid of columns at least `d_hi` wide: the beads
//! of each column in the order placed, their bottoms never decreasing, so
//! only the last few of the 3 × 3 columns around a candidate are read.

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;

use crate::engine::V3;
use crate::engine::bodies::BodyInit;
use crate::engine::draw::{BedError, uniform};
use crate::scenario::params::{Material, Params};

/// One attempt of the rule, as [`generate_watched`] reports it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Attempt {
    /// The candidate's centre [m].
    pub pos: V3,
    /// Its radius [m].
    pub radius: f64,
    /// The layer height its bottom sat on [m].
    pub z_layer: f64,
    /// Placed (true) or refused on an overlap (false).
    pub placed: bool,
}

/// Generate the bed of `p` from `seed` by the study's rule. The caller
/// (`generate_bed`) has checked that the bed can fit.
pub fn generate(p: &Params, seed: u64) -> Result<Vec<BodyInit>, BedError> {
    generate_watched(p, seed, &mut |_| {})
}

/// [`generate`], telling `watch` of every attempt in order.
pub fn generate_watched(
    p: &Params,
    seed: u64,
    watch: &mut dyn FnMut(&Attempt),
) -> Result<Vec<BodyInit>, BedError> {
    let b = &p.bed;
    let side = p.container.side;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let nc = ((side / b.d_hi).floor() as usize).max(1);
    let cell = side / nc as f64;
    // Per column: (index into `out`, bottom height) in placing order.
    let mut grid: Vec<Vec<(u32, f64)>> = vec![Vec::new(); nc * nc];
    let mut out: Vec<BodyInit> = Vec::with_capacity(b.count);
    let mut z_layer = 0.0;
    let mut refused = 0u32;
    while out.len() < b.count {
        let d = b.d_lo + (b.d_hi - b.d_lo) * uniform(&mut rng);
        let r = 0.5 * d;
        if z_layer + d > b.max_height {
            return Err(BedError::Incomplete {
                placed: out.len(),
                count: b.count,
                max_height: b.max_height,
            });
        }
        let x = r + (side - 2.0 * r) * uniform(&mut rng);
        let y = r + (side - 2.0 * r) * uniform(&mut rng);
        let pos = V3::new(x, y, z_layer + r);
        let cx = ((x / cell) as usize).min(nc - 1);
        let cy = ((y / cell) as usize).min(nc - 1);
        // A bead whose bottom is d_hi or more below this one's cannot reach
        // it (its top is at most d_hi above its bottom).
        let reach = z_layer - b.d_hi;
        let mut free = true;
        'check: for gy in cy.saturating_sub(1)..=(cy + 1).min(nc - 1) {
            for gx in cx.saturating_sub(1)..=(cx + 1).min(nc - 1) {
                for &(k, bottom) in grid[gy * nc + gx].iter().rev() {
                    if bottom <= reach {
                        break;
                    }
                    let o = &out[k as usize];
                    if (o.pos - pos).norm() < o.radius + r {
                        free = false;
                        break 'check;
                    }
                }
            }
        }
        watch(&Attempt {
            pos,
            radius: r,
            z_layer,
            placed: free,
        });
        if free {
            grid[cy * nc + cx].push((out.len() as u32, z_layer));
            out.push(BodyInit {
                id: out.len() as u32 + 1,
                pos,
                vel: V3::zeros(),
                omega: V3::zeros(),
                radius: r,
                mass: b.mass_of(d),
                material: Material::Bead,
            });
            refused = 0;
        } else {
            refused += 1;
            if refused > b.attempts {
                z_layer += r;
                refused = 0;
            }
        }
    }
    Ok(out)
}
