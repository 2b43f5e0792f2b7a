//! The study's contact laws that differ from SPEC §2.

use crate::engine::contact::{Normal, PairCoef};

/// The study's wall law (`calculateWallForce`): with n the wall's inward
/// normal, ξ = R − (r − p_w)·n and v_n = v·n, the normal force is
/// n (k_n ξ + γ v_n): the dashpot pushes less while the body arrives
/// (v_n < 0) and more while it leaves, the opposite of SPEC §2's
/// (k_n ξ − γ v_n). A linear oscillator with the sign of its damping
/// flipped: the contact lasts π/ω, ω = √(ω0² − β²), and the body leaves
/// faster than it came, e = exp(+β π/ω) (β = γ/2m; 2.19 for the smallest
/// bead at the paper's wall γ = 200). Its "dissipated" power γ v_n (−v_n)
/// is −γ v_n²: energy fed in.
pub struct StudyWall;

impl StudyWall {
    /// The sign the study's wall law puts on a pair's γ, as SPEC §2's law
    /// would see it: the study's walls are SPEC §2's with γ → −γ (what the
    /// preflight checks them as).
    pub const DAMPING_SIGN: f64 = -1.0;
}

impl Normal for StudyWall {
    #[inline(always)]
    fn elastic(c: &PairCoef, xi: f64) -> f64 {
        c.kn * xi
    }
    #[inline(always)]
    fn damping(c: &PairCoef, _: f64, vn: f64) -> f64 {
        // `contact` applies (elastic − damping) along n.
        -c.gamma * vn
    }
    #[inline(always)]
    fn energy(c: &PairCoef, xi: f64) -> f64 {
        0.5 * c.kn * xi * xi
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::V3;
    use crate::engine::contact::{Oscillator, PaperTangential, contact};

    /// The paper's bead–wall coefficients.
    fn paper_wall() -> PairCoef {
        PairCoef {
            kn: 2e6,
            kt: 4e6,
            gamma: 200.0,
            mu: 0.5,
            mu_r: 0.0,
        }
    }

    /// A body pressed into a wall at ξ, moving at v_n along the inward
    /// normal: the study's force is k_n ξ + γ v_n, SPEC §2's k_n ξ − γ v_n.
    #[test]
    fn the_dashpot_sign_is_flipped() {
        let c = paper_wall();
        let n = V3::z();
        let (xi, vn) = (1e-4, -0.5);
        let vc = n * vn;
        let mut s = V3::zeros();
        let (f, _, p) =
            contact::<StudyWall, PaperTangential, true, false>(&c, xi, &n, &vc, &mut s, 1e-5);
        assert_eq!(f.z, c.kn * xi + c.gamma * vn);
        // Arriving: the study's dashpot does positive work on the body.
        assert_eq!(p, -c.gamma * vn * vn);
        let (g, _, q) = contact::<crate::engine::contact::Hooke, PaperTangential, true, false>(
            &c, xi, &n, &vc, &mut s, 1e-5,
        );
        assert_eq!(g.z, c.kn * xi - c.gamma * vn);
        assert!(q > 0.0);
    }

    /// The study's wall law is SPEC §2's with γ times `DAMPING_SIGN`.
    #[test]
    fn the_wall_law_is_the_spec_law_with_the_damping_sign() {
        use crate::engine::contact::Hooke;
        let c = paper_wall();
        let signed = PairCoef {
            gamma: StudyWall::DAMPING_SIGN * c.gamma,
            ..c
        };
        for vn in [-1.3, 0.0, 0.7] {
            assert_eq!(
                StudyWall::damping(&c, 1e-4, vn),
                Hooke::damping(&signed, 1e-4, vn)
            );
            assert_eq!(StudyWall::elastic(&c, 1e-4), Hooke::elastic(&signed, 1e-4));
        }
    }

    /// The flipped oscillator's restitution is the inverse of the damped
    /// one's: e_study = exp(+β t_c) = 1 / e_SPEC.
    #[test]
    fn restitution_of_the_flipped_law_is_the_inverse() {
        let o = Oscillator::new(2e6, 200.0, 0.085);
        let flipped = Oscillator::new(2e6, -200.0, 0.085);
        assert!((flipped.restitution() * o.restitution() - 1.0).abs() < 1e-12);
        assert!(
            (flipped.restitution() - 2.193).abs() < 1e-3,
            "{}",
            flipped.restitution()
        );
    }
}
