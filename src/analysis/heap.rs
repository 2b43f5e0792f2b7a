//! The angle of repose of a heap: the beads of a column settled in the box
//! whose side walls are then taken away (`box.release`), or that settles
//! with none (`box.walls = false`), and no ball: they spread on the floor
//! until friction and rolling resistance hold them.
//!
//! The free surface is read as a radial profile about the heap's axis (the
//! beads' mean horizontal position): the beads are binned by their
//! horizontal distance ρ from it, one bin per mean bead diameter, and each
//! bin's surface is its highest bead top (z + R), at that bead's own ρ. The
//! bins out to the first empty one make the profile. The flank is the part
//! of the profile from its peak outwards with tops between 20% and 80% of
//! the peak's height and above one and a half mean diameters, up to where
//! it first falls below that floor: the crest and the runout's single
//! layer of beads (whose tops sit one diameter up however far they rolled)
//! are left out. A straight line fitted to it by least squares,
//! h = a − ρ tan θ, gives θ, with the slope's standard error carried to the
//! angle.

use serde::{Deserialize, Serialize};

/// What the fit of one heap found (`meta.json` `heap`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HeapMetrics {
    /// The angle of repose θ [degrees], atan of the fitted flank's slope.
    pub angle_deg: f64,
    /// The slope's standard error carried to θ [degrees].
    pub angle_se_deg: f64,
    /// R² of the flank's straight line.
    pub r2: f64,
    /// Surface bins in the fit.
    pub bins: usize,
    /// Highest bead top [m] and the profile's reach from the axis (the
    /// outer edge of its last bin) [m].
    pub height: f64,
    pub runout: f64,
}

/// Fractions of the profile's peak that bound the flank.
const FLANK: (f64, f64) = (0.2, 0.8);

/// Fit the heap of `beads` (centre, radius). `None` when there are no
/// beads or the flank holds fewer than three bins (a heap a few beads
/// high, or none: a monolayer).
pub fn fit(beads: impl Iterator<Item = ([f64; 3], f64)> + Clone) -> Option<HeapMetrics> {
    let (mut n, mut cx, mut cy, mut d) = (0usize, 0.0, 0.0, 0.0);
    for (x, r) in beads.clone() {
        n += 1;
        cx += x[0];
        cy += x[1];
        d += 2.0 * r;
    }
    if n == 0 {
        return None;
    }
    let nf = n as f64;
    let (cx, cy, bin) = (cx / nf, cy / nf, d / nf);
    // Per bin: the highest top and the distance of the bead that has it.
    let mut top: Vec<Option<(f64, f64)>> = Vec::new();
    for (x, r) in beads {
        let rho = ((x[0] - cx).powi(2) + (x[1] - cy).powi(2)).sqrt();
        let k = (rho / bin) as usize;
        if k >= top.len() {
            top.resize(k + 1, None);
        }
        let h = x[2] + r;
        if top[k].is_none_or(|(t, _)| h > t) {
            top[k] = Some((h, rho));
        }
    }
    let profile: Vec<(f64, f64)> = top.iter().map_while(|b| *b).collect();
    let height = profile
        .iter()
        .map(|p| p.0)
        .fold(f64::NEG_INFINITY, f64::max);
    let (lo, hi) = ((FLANK.0 * height).max(1.5 * bin), FLANK.1 * height);
    // From the peak outwards to where the profile first drops below lo.
    let peak = profile.iter().position(|p| p.0 == height)?;
    let flank: Vec<(f64, f64)> = profile[peak..]
        .iter()
        .take_while(|p| p.0 >= lo)
        .filter(|p| p.0 <= hi)
        .map(|&(h, rho)| (rho, h))
        .collect();
    let m = flank.len();
    if m < 3 {
        return None;
    }
    let mf = m as f64;
    let (mx, my) = (
        flank.iter().map(|p| p.0).sum::<f64>() / mf,
        flank.iter().map(|p| p.1).sum::<f64>() / mf,
    );
    let sxx: f64 = flank.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = flank.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let syy: f64 = flank.iter().map(|p| (p.1 - my).powi(2)).sum();
    if sxx <= 0.0 {
        return None;
    }
    let slope = sxy / sxx;
    let ssr: f64 = flank
        .iter()
        .map(|p| (p.1 - my - slope * (p.0 - mx)).powi(2))
        .sum();
    let se = (ssr / (mf - 2.0) / sxx).sqrt();
    Some(HeapMetrics {
        angle_deg: (-slope).atan().to_degrees(),
        angle_se_deg: (se / (1.0 + slope * slope)).to_degrees(),
        r2: if syy > 0.0 { 1.0 - ssr / syy } else { 1.0 },
        bins: m,
        height,
        runout: profile.len() as f64 * bin,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Beads packed on a square lattice under a cone of half-angle
    /// 90° − θ about (0.3, 0.2): the surface beads' tops lie on the cone.
    fn cone(theta_deg: f64, h0: f64, r: f64) -> Vec<([f64; 3], f64)> {
        let t = theta_deg.to_radians().tan();
        let reach = h0 / t;
        let step = 2.0 * r;
        let mut v = Vec::new();
        let k = (reach / step).ceil() as i64;
        for i in -k..=k {
            for j in -k..=k {
                let (x, y) = (i as f64 * step, j as f64 * step);
                let surf = h0 - (x * x + y * y).sqrt() * t;
                let mut z = r;
                while z + r <= surf {
                    v.push(([0.3 + x, 0.2 + y, z], r));
                    z += step;
                }
                // The top bead of the column touches the surface.
                if surf > 2.0 * r {
                    v.push(([0.3 + x, 0.2 + y, surf - r], r));
                }
            }
        }
        v
    }

    #[test]
    fn a_cone_gives_its_angle_back() {
        for theta in [15.0, 25.0, 35.0] {
            let beads = cone(theta, 0.05, 0.001);
            let m = fit(beads.iter().copied()).unwrap();
            assert!(
                (m.angle_deg - theta).abs() < 0.5,
                "cone of {theta}°: fitted {:.2}° ± {:.2}",
                m.angle_deg,
                m.angle_se_deg
            );
            assert!(m.bins >= 3 && m.r2 > 0.99, "{m:?}");
            assert!((m.height - 0.05).abs() < 0.002, "{m:?}");
        }
    }

    #[test]
    fn a_runout_layer_is_left_out() {
        // The cone, and a single layer of beads spread around it out to
        // three times its reach: fitted with the tail, 25° would fall.
        let mut beads = cone(25.0, 0.03, 0.001);
        let reach = 0.03 / 25f64.to_radians().tan();
        for i in 0..2000 {
            let (a, rho) = (
                i as f64 * 2.399_963,
                reach * (1.0 + 2.0 * (i as f64 / 2000.0)),
            );
            beads.push(([0.3 + rho * a.cos(), 0.2 + rho * a.sin(), 0.001], 0.001));
        }
        let m = fit(beads.iter().copied()).unwrap();
        assert!((m.angle_deg - 25.0).abs() < 0.5, "{m:?}");
    }

    #[test]
    fn a_monolayer_has_no_angle() {
        let beads: Vec<_> = (0..400)
            .map(|i| {
                (
                    [(i % 20) as f64 * 0.002, (i / 20) as f64 * 0.002, 0.001],
                    0.001,
                )
            })
            .collect();
        assert_eq!(fit(beads.iter().copied()), None);
        assert_eq!(fit(std::iter::empty()), None);
    }
}
