//! Penetration depth scaling (Uehara et al., PRL 90, 194301, 2003; Ambroso
//! et al., PRE 71, 051305, 2005): a ball dropped from rest into a loose bed
//! stops at
//!
//! d = (0.14/μ) (ρ_b/ρ_g)^{1/2} D_b^{2/3} H^{1/3},
//!
//! H = h + d the total drop distance, μ = tan(angle of repose). `fit` takes
//! the final depths of a sweep and fits ln d = c + a ln H + b ln D_b +
//! c' ln(ρ_b/ρ_g) by ordinary least squares, with 95% confidence intervals
//! from Student's t; `prefactor` fixes Uehara's exponents and gives the
//! prefactor, and μ_eff = 0.14 / prefactor.

use nalgebra::{DMatrix, DVector};
use serde::Serialize;
use statrs::distribution::{ContinuousCDF, StudentsT};

/// One run's point: final depth d [m], total drop H = h + d [m], ball
/// diameter D_b [m], density ratio ρ_b/ρ_g.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    pub depth: f64,
    pub drop: f64,
    pub diameter: f64,
    pub density_ratio: f64,
}

impl Point {
    /// Uehara's scaling variable (ρ_b/ρ_g)^{1/2} D_b^{2/3} H^{1/3} [m].
    pub fn scaling_variable(&self) -> f64 {
        self.density_ratio.sqrt() * self.diameter.powf(2.0 / 3.0) * self.drop.cbrt()
    }
}

/// Uehara's exponents of H, D_b and ρ_b/ρ_g.
pub const UEHARA: [f64; 3] = [1.0 / 3.0, 2.0 / 3.0, 1.0 / 2.0];
/// Uehara's constant: d = (0.14/μ) × the scaling variable.
pub const UEHARA_CONSTANT: f64 = 0.14;

/// A fitted exponent with its 95% confidence interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Estimate {
    pub value: f64,
    pub lo: f64,
    pub hi: f64,
}

impl Estimate {
    pub fn covers(&self, x: f64) -> bool {
        self.lo <= x && x <= self.hi
    }
}

/// The exponent fit. An axis the points do not vary (one diameter, say)
/// is held at Uehara's exponent and reported as `None`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScalingFit {
    pub points: usize,
    /// Exponents of H, D_b, ρ_b/ρ_g.
    pub exponents: [Option<Estimate>; 3],
    /// exp of the fitted intercept [m^(1 − a − b)].
    pub constant: f64,
    pub r2: f64,
}

/// Least squares of ln d on the logarithms of the axes that vary (and an
/// intercept). `None` with fewer points than unknowns + 2.
pub fn fit(points: &[Point]) -> Option<ScalingFit> {
    let logs: Vec<[f64; 3]> = points
        .iter()
        .map(|p| [p.drop.ln(), p.diameter.ln(), p.density_ratio.ln()])
        .collect();
    let varies = |j: usize| {
        let (lo, hi) = logs.iter().fold((f64::MAX, f64::MIN), |(lo, hi), l| {
            (lo.min(l[j]), hi.max(l[j]))
        });
        hi - lo > 1e-9
    };
    let free: Vec<usize> = (0..3).filter(|&j| varies(j)).collect();
    let n = points.len();
    let k = free.len() + 1;
    if n < k + 2 {
        return None;
    }
    // Held exponents move to the left-hand side.
    let y = DVector::from_iterator(
        n,
        points.iter().zip(&logs).map(|(p, l)| {
            let held: f64 = (0..3)
                .filter(|j| !free.contains(j))
                .map(|j| UEHARA[j] * l[j])
                .sum();
            p.depth.ln() - held
        }),
    );
    let x = DMatrix::from_fn(n, k, |i, c| if c == 0 { 1.0 } else { logs[i][free[c - 1]] });
    let xtx = x.transpose() * &x;
    let inv = xtx.try_inverse()?;
    let beta = &inv * x.transpose() * &y;
    let resid = &y - &x * &beta;
    let ss_res = resid.norm_squared();
    let ybar = y.mean();
    let ss_tot: f64 = y.iter().map(|v| (v - ybar).powi(2)).sum();
    let dof = (n - k) as f64;
    let s2 = ss_res / dof;
    let t = StudentsT::new(0.0, 1.0, dof).ok()?.inverse_cdf(0.975);
    let mut exponents = [None; 3];
    for (c, &j) in free.iter().enumerate() {
        let se = (s2 * inv[(c + 1, c + 1)]).sqrt();
        let v = beta[c + 1];
        exponents[j] = Some(Estimate {
            value: v,
            lo: v - t * se,
            hi: v + t * se,
        });
    }
    Some(ScalingFit {
        points: n,
        exponents,
        constant: beta[0].exp(),
        r2: if ss_tot > 0.0 {
            1.0 - ss_res / ss_tot
        } else {
            1.0
        },
    })
}

/// The prefactor C of d = C × scaling variable with Uehara's exponents
/// (the geometric mean of d / X), with its 95% interval, and the μ it
/// implies, 0.14 / C (a larger C, a shallower angle of repose).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Prefactor {
    pub constant: Estimate,
    pub mu: Estimate,
}

pub fn prefactor(points: &[Point]) -> Option<Prefactor> {
    let r: Vec<f64> = points
        .iter()
        .map(|p| (p.depth / p.scaling_variable()).ln())
        .collect();
    let n = r.len();
    if n < 2 {
        return None;
    }
    let mean = r.iter().sum::<f64>() / n as f64;
    let sd = (r.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt();
    let t = StudentsT::new(0.0, 1.0, (n - 1) as f64)
        .ok()?
        .inverse_cdf(0.975);
    let half = t * sd / (n as f64).sqrt();
    let c = Estimate {
        value: mean.exp(),
        lo: (mean - half).exp(),
        hi: (mean + half).exp(),
    };
    Some(Prefactor {
        constant: c,
        mu: Estimate {
            value: UEHARA_CONSTANT / c.value,
            lo: UEHARA_CONSTANT / c.hi,
            hi: UEHARA_CONSTANT / c.lo,
        },
    })
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;
    use rand_chacha::ChaCha8Rng;
    use rand_core::{RngCore, SeedableRng};

    fn gauss(rng: &mut ChaCha8Rng) -> f64 {
        let u1 = (rng.next_u64() as f64 + 1.0) / (u64::MAX as f64 + 2.0);
        let u2 = rng.next_u64() as f64 / u64::MAX as f64;
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// The uehara.toml design (3 diameters × 2 densities × 4 heights × 3
    /// repetitions) with depths from a law of known exponents, times
    /// log-normal noise of `noise`.
    fn synthetic(exps: [f64; 3], c: f64, noise: f64, seed: u64) -> Vec<Point> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut pts = Vec::new();
        for d in [0.025, 0.03, 0.0375] {
            for rho in [2.0, 8.0] {
                for h in [0.05, 0.15, 0.4, 0.8] {
                    for _ in 0..3 {
                        let x: f64 = h + 0.03;
                        let depth = c
                            * x.powf(exps[0])
                            * f64::powf(d, exps[1])
                            * f64::powf(rho, exps[2])
                            * (noise * gauss(&mut rng)).exp();
                        pts.push(Point {
                            depth,
                            drop: x,
                            diameter: d,
                            density_ratio: rho,
                        });
                    }
                }
            }
        }
        pts
    }

    #[test]
    fn recovers_known_exponents_and_covers_them() {
        // Uehara's, and a law that is not Uehara's.
        for exps in [UEHARA, [0.5, 0.4, 0.8]] {
            let pts = synthetic(exps, 0.3, 0.0, 1);
            let f = fit(&pts).unwrap();
            for j in 0..3 {
                let e = f.exponents[j].unwrap();
                assert!((e.value - exps[j]).abs() < 1e-9, "{j}: {e:?}");
            }
            assert!((f.constant - 0.3).abs() < 1e-9);
        }
        // With 5% noise the intervals cover the truth for most seeds (95%
        // each: out of 40 seeds × 3 exponents, about 6 misses expected).
        let mut misses = 0;
        for seed in 0..40 {
            let f = fit(&synthetic(UEHARA, 0.3, 0.05, seed)).unwrap();
            for j in 0..3 {
                let e = f.exponents[j].unwrap();
                assert!(e.lo < e.value && e.value < e.hi);
                if !e.covers(UEHARA[j]) {
                    misses += 1;
                }
            }
        }
        assert!(misses <= 14, "{misses} of 120 intervals missed the truth");
        assert!(misses >= 1, "intervals too wide to ever miss: {misses}");
    }

    #[test]
    fn few_points_get_students_t_not_the_normal_quantile() {
        // 7 runs for 4 unknowns: 3 degrees of freedom, t = 3.18 where the
        // normal quantile is 1.96. With t the intervals cover the truth
        // 95% of the time (about 45 misses in 900); with 1.96 about 86%
        // (about 125).
        let pick = [
            (0, 0, 0),
            (0, 1, 1),
            (1, 0, 2),
            (1, 1, 3),
            (2, 0, 1),
            (2, 1, 0),
            (0, 0, 3),
        ];
        let mut misses = 0;
        for seed in 0..300 {
            let all = synthetic(UEHARA, 0.3, 0.05, 1000 + seed);
            let pts: Vec<Point> = pick
                .iter()
                .map(|&(d, r, h)| all[((d * 2 + r) * 4 + h) * 3])
                .collect();
            let f = fit(&pts).unwrap();
            for j in 0..3 {
                if !f.exponents[j].unwrap().covers(UEHARA[j]) {
                    misses += 1;
                }
            }
        }
        assert!(
            (20..=75).contains(&misses),
            "{misses} of 900 intervals missed the truth (95% intervals: about 45)"
        );
    }

    #[test]
    fn wrong_exponents_are_outside_the_intervals() {
        let f = fit(&synthetic([0.5, 0.4, 0.8], 0.3, 0.02, 3)).unwrap();
        for j in 0..3 {
            assert!(!f.exponents[j].unwrap().covers(UEHARA[j]), "{j}: {f:?}");
        }
    }

    #[test]
    fn prefactor_gives_mu() {
        let mu = 0.6;
        let pts = synthetic(UEHARA, UEHARA_CONSTANT / mu, 0.03, 5);
        let p = prefactor(&pts).unwrap();
        assert!(p.mu.covers(mu), "{p:?}");
        assert!((p.mu.value / mu - 1.0).abs() < 0.02, "{p:?}");
    }

    #[test]
    fn an_axis_held_fixed_is_not_fitted() {
        let pts: Vec<Point> = synthetic(UEHARA, 0.3, 0.01, 2)
            .into_iter()
            .filter(|p| p.diameter == 0.03)
            .collect();
        let f = fit(&pts).unwrap();
        assert!(f.exponents[1].is_none());
        assert!(f.exponents[0].unwrap().covers(UEHARA[0]));
        // Two heights × two densities: 4 points for 3 unknowns and no
        // degree of freedom to spare for the intervals' t.
        let four: Vec<Point> = [0, 3, 12, 15].iter().map(|&i| pts[i]).collect();
        assert!(four[0].drop != four[1].drop && four[0].density_ratio != four[2].density_ratio);
        assert!(fit(&four).is_none(), "4 points, 3 unknowns");
        assert!(fit(&pts[..15]).is_some());
    }
}
