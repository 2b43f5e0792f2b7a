//! Bed generation by random sequential addition (SPEC §4 phase 1), seeded
//! with ChaCha8, by one of two rules (`bed.generator`):
//!
//! - "layers" (here): beads are drawn with uniform diameters and dropped at
//!   random (x, y) into horizontal layers one bead-diameter (`d_hi`) thick,
//!   layer by layer upward, never overlapping;
//! - "study" ([`super::study::bed`]): the study's own rule, the bead's
//!   bottom on a layer height that rises after a run of refusals.
//!
//! Bounded work: a bed that cannot be placed below `bed.max_height` is an error.

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;

use super::V3;
use super::bodies::BodyInit;
use crate::scenario::params::{BedGenerator, Material, Params};

pub use super::draw::{BedError, uniform};

/// Volume fraction of the fail-fast check, per generator: above what the
/// generator packs (so the check refuses only beds that cannot fit), below
/// a dense random packing. Below the top of the highest bead, the paper
/// scene's 2000 beads fill 0.18–0.20 of the box under "layers" and
/// 0.27–0.29 under "study" (30 seeds).
fn packing_bound(g: BedGenerator) -> f64 {
    match g {
        BedGenerator::Layers => 0.3,
        BedGenerator::Study => 0.4,
    }
}

/// Height a bed needs at a loose random packing (the volume fraction of
/// [`packing_bound`] for `p`'s generator), for the fail-fast check.
pub fn needed_height(p: &Params) -> f64 {
    let b = &p.bed;
    // E[d³] for d ~ U[lo, hi]
    let m3 = (b.d_hi.powi(4) - b.d_lo.powi(4)) / (4.0 * (b.d_hi - b.d_lo).max(1e-300));
    let m3 = if b.d_hi > b.d_lo { m3 } else { b.d_lo.powi(3) };
    let vol = b.count as f64 * std::f64::consts::PI / 6.0 * m3;
    vol / (packing_bound(p.bed_generator()) * p.container.side * p.container.side)
}

/// Generate the bed of `p` from `seed`, by `p`'s generator.
pub fn generate_bed(p: &Params, seed: u64) -> Result<Vec<BodyInit>, BedError> {
    let b = &p.bed;
    let side = p.container.side;
    if b.count == 0 {
        return Ok(Vec::new());
    }
    if b.d_hi >= side {
        return Err(BedError::TooWide { d_hi: b.d_hi, side });
    }
    let need = needed_height(p);
    if need > b.max_height {
        return Err(BedError::TooTall {
            count: b.count,
            d_lo: b.d_lo,
            d_hi: b.d_hi,
            need,
            max_height: b.max_height,
        });
    }
    match p.bed_generator() {
        BedGenerator::Layers => layers(p, seed),
        BedGenerator::Study => super::study::bed::generate(p, seed),
    }
}

/// The "layers" rule: layers `d_hi` thick, a 2-D test within the layer.
fn layers(p: &Params, seed: u64) -> Result<Vec<BodyInit>, BedError> {
    let b = &p.bed;
    let side = p.container.side;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let layer_h = b.d_hi;
    // 2D grid over the box for overlap checks inside one layer.
    let h = b.d_hi;
    let nc = ((side / h).floor() as usize).max(1);
    let cell = side / nc as f64;
    let mut grid: Vec<Vec<u32>> = vec![Vec::new(); nc * nc];
    let mut out: Vec<BodyInit> = Vec::with_capacity(b.count);
    let mut layer_start = 0usize;
    let mut z = layer_h * 0.5;
    let mut d = b.d_lo + (b.d_hi - b.d_lo) * uniform(&mut rng);
    'beads: while out.len() < b.count {
        if z + layer_h * 0.5 > b.max_height {
            return Err(BedError::Incomplete {
                placed: out.len(),
                count: b.count,
                max_height: b.max_height,
            });
        }
        let r = 0.5 * d;
        for _ in 0..b.attempts {
            let x = r + (side - 2.0 * r) * uniform(&mut rng);
            let y = r + (side - 2.0 * r) * uniform(&mut rng);
            let cx = ((x / cell) as usize).min(nc - 1);
            let cy = ((y / cell) as usize).min(nc - 1);
            let mut free = true;
            'check: for gy in cy.saturating_sub(1)..=(cy + 1).min(nc - 1) {
                for gx in cx.saturating_sub(1)..=(cx + 1).min(nc - 1) {
                    for &k in &grid[gy * nc + gx] {
                        let o = &out[k as usize];
                        let (dx, dy) = (o.pos.x - x, o.pos.y - y);
                        let rr = o.radius + r;
                        if dx * dx + dy * dy < rr * rr {
                            free = false;
                            break 'check;
                        }
                    }
                }
            }
            if free {
                let id = out.len() as u32 + 1;
                grid[cy * nc + cx].push(out.len() as u32);
                out.push(BodyInit {
                    id,
                    pos: V3::new(x, y, z),
                    vel: V3::zeros(),
                    omega: V3::zeros(),
                    radius: r,
                    mass: b.mass_of(d),
                    material: Material::Bead,
                });
                d = b.d_lo + (b.d_hi - b.d_lo) * uniform(&mut rng);
                continue 'beads;
            }
        }
        // The layer is full for this bead: open the next one.
        if out.len() == layer_start && layer_start > 0 {
            // Not even one bead fit in a fresh layer: impossible geometry.
            return Err(BedError::Incomplete {
                placed: out.len(),
                count: b.count,
                max_height: b.max_height,
            });
        }
        layer_start = out.len();
        z += layer_h;
        grid.iter_mut().for_each(|c| c.clear());
    }
    Ok(out)
}
