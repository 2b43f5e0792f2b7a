//! The drag law of one impact (Katsuragi & Durian, Nat. Phys. 3, 420, 2007):
//!
//! m z̈ = m g − k z − (m/d₁) ż²,
//!
//! z the depth of the ball's lowest point below the bed's surface (positive
//! down, zero at first contact): depth-proportional friction plus inertial
//! drag. Given z(t) the equation is linear in k/m and 1/d₁. Rather than
//! differentiating the sampled depth twice (which turns the collisional
//! noise of a DEM trajectory into a z̈ far noisier than g), the fit uses the
//! equation integrated once from the first contact t₀:
//!
//! ż₀ + g (t − t₀) − ż(t) = (k/m) ∫z dt + (1/d₁) ∫ż² dt,
//!
//! with ż from central differences of z and the integrals by the trapezoid
//! rule: a linear least-squares problem in (k/m, 1/d₁) whose R² is stored.
//! The fit runs over the penetration: from the first sample at or below the
//! surface to the first where the ball stops going down.

use serde::{Deserialize, Serialize};

/// Why a run has no fit, or that it has one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DragStatus {
    /// Fitted over the penetration.
    Fitted,
    /// The ball came within one bead diameter of the floor: the bed's
    /// depth, not the drag, stopped it. Left out.
    Floor,
    /// The ball left the bed (it ended above the surface, or escaped).
    /// Left out.
    Left,
    /// Too few samples over the penetration (sample finer:
    /// `output.sample_every`).
    TooFew,
}

/// What the fit of one run found (`meta.json` `drag`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DragMetrics {
    pub status: DragStatus,
    /// k [N/m] (depth-proportional friction).
    pub k: Option<f64>,
    /// d₁ [m] (inertial drag length).
    pub d1: Option<f64>,
    /// R² of the integrated equation over the fit's samples.
    pub r2: Option<f64>,
    /// Samples in the fit.
    pub points: usize,
    /// Shot time at which the ball's lowest point crosses the surface, and
    /// of the end of the penetration [s] (the fit's window).
    pub t_contact: Option<f64>,
    pub t_stop: Option<f64>,
    /// The largest downward speed before the surface, the speed of the
    /// free fall when the ball meets the first grains [m/s] (Uehara's
    /// h = v²/2g).
    pub impact_speed: Option<f64>,
    /// The downward speed where the fit starts (the surface) [m/s]: the
    /// initial condition of the fitted curve.
    #[serde(default)]
    pub surface_speed: Option<f64>,
    /// The ball's depth at the end of the shot [m] (Uehara's d).
    pub final_depth: Option<f64>,
    /// The deepest the ball went [m].
    pub max_depth: Option<f64>,
    /// How far the highest bead's top (the surface of the series'
    /// `ball_depth`) lies above the local surface the depths here are
    /// measured from [m] (see [`local_surface`]).
    #[serde(default)]
    pub surface_offset: Option<f64>,
}

/// The bed's surface under the ball [m]: the mean top (z + r) of the beads
/// whose centres lie within `radius` of the vertical line through `axis`
/// and whose tops are within `layer` of the highest of them (the top
/// layer). A single bead perched on the bed would otherwise set the surface
/// (the series' `ball_depth` counts from the highest top of all).
pub fn local_surface(
    beads: impl Iterator<Item = ([f64; 3], f64)>,
    axis: (f64, f64),
    radius: f64,
    layer: f64,
) -> Option<f64> {
    let tops: Vec<f64> = beads
        .filter(|(x, _)| (x[0] - axis.0).hypot(x[1] - axis.1) < radius)
        .map(|(x, r)| x[2] + r)
        .collect();
    let top = tops.iter().copied().reduce(f64::max)?;
    let layer: Vec<f64> = tops.into_iter().filter(|&t| t >= top - layer).collect();
    Some(layer.iter().sum::<f64>() / layer.len() as f64)
}

/// The inputs of a fit: one shot's samples of the ball.
pub struct Trajectory<'a> {
    /// Shot time of each sample [s], increasing.
    pub t: &'a [f64],
    /// Depth of the ball's lowest point below the bed's surface [m]
    /// (positive down).
    pub depth: &'a [f64],
    /// Height of the ball's lowest point above the floor [m], when there
    /// is a floor.
    pub bottom: Option<&'a [f64]>,
    /// Ball mass [kg], gravity's downward component [m/s²], and the
    /// distance to the floor that counts as reaching it [m].
    pub mass: f64,
    pub g: f64,
    pub floor_margin: f64,
    /// The run escaped the box.
    pub escaped: bool,
}

/// Fewest samples over the penetration for a fit.
pub const MIN_POINTS: usize = 8;
/// The penetration ends when the downward speed falls below this fraction
/// of the speed at the surface.
pub const STOP_FRACTION: f64 = 0.03;

/// Fit the drag law to one shot. `None` when the ball never reached the bed.
pub fn fit(tr: &Trajectory) -> Option<DragMetrics> {
    let n = tr.t.len().min(tr.depth.len());
    let (t, z) = (&tr.t[..n], &tr.depth[..n]);
    let i0 = z.iter().position(|&x| x >= 0.0)?;
    let max_depth = z[i0..].iter().copied().fold(f64::MIN, f64::max);
    let final_depth = z[n - 1];
    let mut m = DragMetrics {
        status: DragStatus::Fitted,
        k: None,
        d1: None,
        r2: None,
        points: 0,
        t_contact: None,
        t_stop: None,
        impact_speed: None,
        surface_speed: None,
        final_depth: Some(final_depth),
        max_depth: Some(max_depth),
        surface_offset: None,
    };
    // Velocity by central differences (one-sided at the ends).
    let v: Vec<f64> = (0..n)
        .map(|i| {
            let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
            if b == a {
                0.0
            } else {
                (z[b] - z[a]) / (t[b] - t[a])
            }
        })
        .collect();
    // The contact: interpolate where z crosses zero, with the speed there.
    let tc = if i0 > 0 && z[i0] > z[i0 - 1] {
        let f = -z[i0 - 1] / (z[i0] - z[i0 - 1]);
        t[i0 - 1] + f * (t[i0] - t[i0 - 1])
    } else {
        t[i0]
    };
    m.t_contact = Some(tc);
    // End of the penetration: the first sample after contact whose
    // downward speed has fallen below STOP_FRACTION of the speed at the
    // surface (a ball in a bed creeps on for a long time after).
    let stop = STOP_FRACTION * v[i0].max(0.0);
    let i1 = (i0 + 1..n).find(|&i| v[i] <= stop).unwrap_or(n - 1);
    m.t_stop = Some(t[i1]);
    if tr.escaped || final_depth < 0.0 {
        m.status = DragStatus::Left;
        return Some(m);
    }
    if let Some(b) = tr.bottom
        && b[..n].iter().any(|&h| h < tr.floor_margin)
    {
        m.status = DragStatus::Floor;
        return Some(m);
    }
    if i1 < i0 + MIN_POINTS {
        m.status = DragStatus::TooFew;
        return Some(m);
    }
    // The integrated equation from i0 (the first sample in the bed).
    let (t0, v0) = (t[i0], v[i0]);
    m.surface_speed = Some(v0);
    m.impact_speed = v[..=i0].iter().copied().reduce(f64::max);
    let (mut iz, mut iv2) = (0.0, 0.0);
    let mut rows = Vec::with_capacity(i1 - i0);
    for i in i0 + 1..=i1 {
        let h = t[i] - t[i - 1];
        iz += 0.5 * h * (z[i] + z[i - 1]);
        iv2 += 0.5 * h * (v[i] * v[i] + v[i - 1] * v[i - 1]);
        let y = v0 + tr.g * (t[i] - t0) - v[i];
        rows.push((iz, iv2, y));
    }
    let (p, q, r2) = least_squares_2(&rows)?;
    m.points = rows.len();
    m.k = Some(p * tr.mass);
    m.d1 = (q > 0.0).then(|| 1.0 / q);
    m.r2 = Some(r2);
    Some(m)
}

/// Least squares of y = p a + q b through the origin: (p, q, R²).
fn least_squares_2(rows: &[(f64, f64, f64)]) -> Option<(f64, f64, f64)> {
    let (mut saa, mut sab, mut sbb, mut say, mut sby) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for &(a, b, y) in rows {
        saa += a * a;
        sab += a * b;
        sbb += b * b;
        say += a * y;
        sby += b * y;
    }
    let det = saa * sbb - sab * sab;
    if det.abs() <= 1e-300 || det.is_nan() {
        return None;
    }
    let p = (say * sbb - sby * sab) / det;
    let q = (saa * sby - sab * say) / det;
    let ybar = rows.iter().map(|r| r.2).sum::<f64>() / rows.len() as f64;
    let (mut ss_res, mut ss_tot) = (0.0, 0.0);
    for &(a, b, y) in rows {
        ss_res += (y - p * a - q * b).powi(2);
        ss_tot += (y - ybar).powi(2);
    }
    let r2 = if ss_tot > 0.0 {
        1.0 - ss_res / ss_tot
    } else {
        1.0
    };
    Some((p, q, r2))
}

/// The law's depth against time from the contact (z = 0, ż = v0), by RK4
/// with `steps` steps of `dt`: the fitted curve the report draws.
pub fn integrate(
    k_over_m: f64,
    d1: f64,
    g: f64,
    v0: f64,
    dt: f64,
    steps: usize,
) -> Vec<(f64, f64)> {
    let acc = |z: f64, v: f64| g - k_over_m * z - v * v / d1;
    let (mut z, mut v) = (0.0f64, v0);
    let mut out = Vec::with_capacity(steps + 1);
    out.push((0.0, 0.0));
    for s in 1..=steps {
        let (k1z, k1v) = (v, acc(z, v));
        let (k2z, k2v) = (
            v + 0.5 * dt * k1v,
            acc(z + 0.5 * dt * k1z, v + 0.5 * dt * k1v),
        );
        let (k3z, k3v) = (
            v + 0.5 * dt * k2v,
            acc(z + 0.5 * dt * k2z, v + 0.5 * dt * k2v),
        );
        let (k4z, k4v) = (v + dt * k3v, acc(z + dt * k3z, v + dt * k3v));
        z += dt / 6.0 * (k1z + 2.0 * k2z + 2.0 * k3z + k4z);
        v += dt / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
        out.push((s as f64 * dt, z));
        if v <= 0.0 {
            break;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_chacha::ChaCha8Rng;
    use rand_core::{RngCore, SeedableRng};

    /// A ball of the study's mass entering at v0, integrated from the law
    /// with a fine RK4, sampled every `every`, before and after the
    /// penetration as a DEM series would be (in flight above the bed, then
    /// at rest at the final depth), with Gaussian noise of `noise` m on z.
    fn synthetic(k: f64, d1: f64, v0: f64, every: f64, noise: f64) -> (Vec<f64>, Vec<f64>) {
        let (m, g) = (17.5, 9.81);
        let fine = 1e-6;
        let curve = integrate(k / m, d1, g, v0, fine, 10_000_000);
        let stop = curve.last().unwrap().0;
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut gauss = || {
            // Box–Muller from two uniforms.
            let u1 = (rng.next_u64() as f64 + 1.0) / (u64::MAX as f64 + 2.0);
            let u2 = rng.next_u64() as f64 / u64::MAX as f64;
            (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
        };
        let (mut t, mut z) = (Vec::new(), Vec::new());
        let t_before = 0.01;
        let mut s = -t_before;
        while s < stop + 0.05 {
            let depth = if s < 0.0 {
                // Falling freely towards the surface at about v0.
                v0 * s
            } else if s >= stop {
                curve.last().unwrap().1
            } else {
                let j = ((s / fine) as usize).min(curve.len() - 2);
                let f = (s - curve[j].0) / fine;
                curve[j].1 + f * (curve[j + 1].1 - curve[j].1)
            };
            t.push(s + 0.5);
            z.push(depth + noise * gauss());
            s += every;
        }
        (t, z)
    }

    fn run(t: &[f64], z: &[f64]) -> DragMetrics {
        fit(&Trajectory {
            t,
            depth: z,
            bottom: None,
            mass: 17.5,
            g: 9.81,
            floor_margin: 0.0,
            escaped: false,
        })
        .unwrap()
    }

    #[test]
    fn recovers_k_and_d1_from_the_law_with_noise() {
        for (k, d1, v0) in [(2000.0, 0.05, 4.0), (500.0, 0.02, 2.0), (8000.0, 0.2, 6.0)] {
            let (t, z) = synthetic(k, d1, v0, 1e-4, 1e-7);
            let m = run(&t, &z);
            assert_eq!(m.status, DragStatus::Fitted, "{m:?}");
            let (kf, df) = (m.k.unwrap(), m.d1.unwrap());
            assert!((kf / k - 1.0).abs() < 0.02, "k = {kf} for {k} ({m:?})");
            assert!((df / d1 - 1.0).abs() < 0.02, "d1 = {df} for {d1} ({m:?})");
            assert!(m.r2.unwrap() > 0.99, "{m:?}");
            assert!((m.impact_speed.unwrap() / v0 - 1.0).abs() < 0.02, "{m:?}");
            assert!(m.points > 50, "{m:?}");
        }
    }

    #[test]
    fn noise_lowers_r2() {
        let (t, z) = synthetic(2000.0, 0.05, 4.0, 1e-4, 1e-7);
        let clean = run(&t, &z).r2.unwrap();
        assert!(clean > 0.999, "{clean}");
        let (t, zn) = synthetic(2000.0, 0.05, 4.0, 1e-4, 1e-4);
        let noisy = run(&t, &zn).r2.unwrap();
        assert!(noisy < clean, "{noisy} vs {clean}");
    }

    #[test]
    fn the_local_surface_is_the_top_layer_under_the_ball() {
        // A flat layer of tops at 0.1 m under the axis, one bead perched
        // 4 mm higher, and a taller pile outside the radius.
        let mut beads: Vec<([f64; 3], f64)> = (0..100)
            .map(|i| {
                (
                    [
                        0.1 + 0.003 * (i % 10) as f64,
                        0.1 + 0.003 * (i / 10) as f64,
                        0.0975,
                    ],
                    0.0025,
                )
            })
            .collect();
        beads.push(([0.11, 0.11, 0.1015], 0.0025));
        beads.push(([0.3, 0.3, 0.5], 0.0025));
        beads.extend((0..50).map(|i| ([0.1 + 0.003 * (i % 10) as f64, 0.1, 0.0925], 0.0025)));
        let s = local_surface(beads.iter().copied(), (0.115, 0.115), 0.05, 0.005).unwrap();
        // 100 tops at 0.1 and one at 0.104 (within the layer), none of the
        // lower layer's.
        assert!((s - (100.0 * 0.1 + 0.104) / 101.0).abs() < 1e-12, "{s}");
        assert!(local_surface(beads.iter().copied(), (5.0, 5.0), 0.05, 0.005).is_none());
    }

    #[test]
    fn floor_left_and_too_few_are_marked() {
        let (t, z) = synthetic(2000.0, 0.05, 4.0, 1e-4, 0.0);
        let deepest = z.iter().copied().fold(f64::MIN, f64::max);
        let bottom: Vec<f64> = z.iter().map(|d| deepest + 0.1 - d).collect();
        let mut tr = Trajectory {
            t: &t,
            depth: &z,
            bottom: Some(&bottom),
            mass: 17.5,
            g: 9.81,
            floor_margin: 0.03,
            escaped: false,
        };
        assert_eq!(fit(&tr).unwrap().status, DragStatus::Fitted);
        let deep: Vec<f64> = z.iter().map(|d| deepest + 0.01 - d).collect();
        tr.bottom = Some(&deep);
        assert_eq!(fit(&tr).unwrap().status, DragStatus::Floor);
        tr.bottom = None;
        tr.escaped = true;
        assert_eq!(fit(&tr).unwrap().status, DragStatus::Left);
        tr.escaped = false;
        let up: Vec<f64> = z.iter().map(|d| d - 1.0).collect();
        tr.depth = &up;
        assert!(fit(&tr).is_none(), "never reached the bed");
        let (t2, z2) = synthetic(2000.0, 0.05, 4.0, 3e-2, 0.0);
        let m = run(&t2, &z2);
        assert_eq!(m.status, DragStatus::TooFew, "{m:?}");
    }
}
