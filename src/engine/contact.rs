//! Contact laws (SPEC §2, paper eqs. 1–4). The sub-models are chosen once
//! when the scene is assembled; the force passes are generic over them, so a
//! model that is not used costs nothing in the step loop.

use std::f64::consts::PI;

use super::V3;
use crate::scenario::params::{MaterialSpec, PairParams, PairSpec};

/// Coefficients of one material pair, as used by the kernels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairCoef {
    pub kn: f64,
    pub kt: f64,
    pub gamma: f64,
    pub mu: f64,
    /// Rolling friction μ_r (read by a rolling law only; [`Cdt`]).
    pub mu_r: f64,
}

impl From<PairParams> for PairCoef {
    fn from(p: PairParams) -> Self {
        PairCoef {
            kn: p.kn,
            kt: p.kt,
            gamma: p.gamma,
            mu: p.mu,
            mu_r: 0.0,
        }
    }
}

/// A normal-force sub-model (SPEC §2): the elastic part and the dashpot.
pub trait Normal: Send + Sync + 'static {
    /// The coefficients depend on the contact's reduced radius and mass,
    /// not on its material pair alone ([`Normal::of_contact`]).
    const PER_CONTACT: bool = false;
    /// The trapezoidal rule is exact for this spring's work over a step in
    /// touch at both ends (a linear spring): the energy book corrects the
    /// springs' quadrature only where a contact begins or ends. A
    /// nonlinear spring's is corrected at every step in touch.
    const EXACT_TRAPEZOID: bool = true;
    /// The coefficients of one contact from its material pair's `c`, its
    /// reduced radius R* = R_i R_j / (R_i + R_j) (a body's own radius
    /// against a wall) and reduced mass m* (the body's own against a wall).
    /// Called only when [`Normal::PER_CONTACT`].
    #[inline(always)]
    fn of_contact(c: &PairCoef, _r_eff: f64, _m_eff: f64) -> PairCoef {
        *c
    }
    /// Elastic force magnitude at overlap ξ > 0 (repulsive positive).
    fn elastic(c: &PairCoef, xi: f64) -> f64;
    /// Dashpot force magnitude at overlap ξ and normal speed v_n (the force
    /// on i is −this along n).
    fn damping(c: &PairCoef, xi: f64, vn: f64) -> f64;
    /// Elastic energy stored at overlap ξ.
    fn energy(c: &PairCoef, xi: f64) -> f64;
    /// The trapezoidal rule's error on this spring's work over a step from
    /// overlap ξ_then to ξ_now (≤ 0: apart, no force): the work
    /// −½ (F(ξ_then) + F(ξ_now)) (ξ_now − ξ_then) plus the change of the
    /// energy. The energy book takes it out of the contacts' work, so that
    /// the dissipation holds the dashpots' and friction's work only and
    /// the springs' error stays in the residual. Called where a contact
    /// begins or ends within a step.
    fn quadrature_error(c: &PairCoef, xi_then: f64, xi_now: f64) -> f64 {
        let f = |x: f64| if x > 0.0 { Self::elastic(c, x) } else { 0.0 };
        let u = |x: f64| if x > 0.0 { Self::energy(c, x) } else { 0.0 };
        -0.5 * (f(xi_then) + f(xi_now)) * (xi_now - xi_then) + u(xi_now) - u(xi_then)
    }
}

/// Linear spring k_n ξ and linear dashpot γ v_n (paper eq. 1).
pub struct Hooke;
impl Normal for Hooke {
    #[inline(always)]
    fn elastic(c: &PairCoef, xi: f64) -> f64 {
        c.kn * xi
    }
    #[inline(always)]
    fn damping(c: &PairCoef, _: f64, vn: f64) -> f64 {
        c.gamma * vn
    }
    #[inline(always)]
    fn energy(c: &PairCoef, xi: f64) -> f64 {
        0.5 * c.kn * xi * xi
    }
    /// Exactly zero when in touch at both ends: the trapezoid is exact for
    /// a linear spring. Where the contact began, ½ k ξ_then ξ_now (≤ 0:
    /// the trapezoid charges the spring work for the gap it closed); where
    /// it ended, −½ k ξ_then ξ_now (≥ 0).
    #[inline(always)]
    fn quadrature_error(c: &PairCoef, xi_then: f64, xi_now: f64) -> f64 {
        match (xi_then > 0.0, xi_now > 0.0) {
            (true, true) | (false, false) => 0.0,
            (false, true) => 0.5 * c.kn * xi_then * xi_now,
            (true, false) => -0.5 * c.kn * xi_then * xi_now,
        }
    }
}

/// Hertz's elastic force F = K ξ^{3/2} with K = (4/3) E* √R*, and the
/// Tsuji dashpot G ξ^{1/4} v_n with G = ĉ √(K m*): its restitution is the
/// same at every impact speed and is set by ĉ alone ([`hertz_damping`]).
/// A pair's `PairCoef` holds (4/3) E* in `kn`, ĉ in `gamma` and 8 G* in
/// `kt` (read by [`MindlinTangential`]); [`Normal::of_contact`] makes them
/// K, G and 8 G* √R* for the contact.
pub struct Hertz;
impl Normal for Hertz {
    const PER_CONTACT: bool = true;
    const EXACT_TRAPEZOID: bool = false;
    #[inline(always)]
    fn of_contact(c: &PairCoef, r_eff: f64, m_eff: f64) -> PairCoef {
        let sr = r_eff.sqrt();
        let k = c.kn * sr;
        PairCoef {
            kn: k,
            kt: c.kt * sr,
            gamma: c.gamma * (k * m_eff).sqrt(),
            mu: c.mu,
            mu_r: c.mu_r,
        }
    }
    #[inline(always)]
    fn elastic(c: &PairCoef, xi: f64) -> f64 {
        c.kn * xi * xi.sqrt()
    }
    #[inline(always)]
    fn damping(c: &PairCoef, xi: f64, vn: f64) -> f64 {
        c.gamma * xi.sqrt().sqrt() * vn
    }
    #[inline(always)]
    fn energy(c: &PairCoef, xi: f64) -> f64 {
        0.4 * c.kn * xi * xi * xi.sqrt()
    }
    /// The default's −½ (F_then + F_now)(ξ_now − ξ_then) + U_now − U_then
    /// without its branches, K taken out (called at every step in touch).
    #[inline(always)]
    fn quadrature_error(c: &PairCoef, xi_then: f64, xi_now: f64) -> f64 {
        let (t, n) = (xi_then.max(0.0), xi_now.max(0.0));
        let (st, sn) = (t.sqrt(), n.sqrt());
        c.kn * (0.4 * (n * n * sn - t * t * st) - 0.5 * (t * st + n * sn) * (xi_now - xi_then))
    }
}

/// E* of two materials: 1 / ((1 − ν₁²)/E₁ + (1 − ν₂²)/E₂).
pub fn reduced_modulus(a: &MaterialSpec, b: &MaterialSpec) -> f64 {
    1.0 / ((1.0 - a.poisson_ratio.powi(2)) / a.youngs_modulus
        + (1.0 - b.poisson_ratio.powi(2)) / b.youngs_modulus)
}

/// G* of two materials: 1 / ((2 − ν₁)/G₁ + (2 − ν₂)/G₂), G = E / (2 (1 + ν)).
pub fn reduced_shear_modulus(a: &MaterialSpec, b: &MaterialSpec) -> f64 {
    let g = |m: &MaterialSpec| m.youngs_modulus / (2.0 * (1.0 + m.poisson_ratio));
    1.0 / ((2.0 - a.poisson_ratio) / g(a) + (2.0 - b.poisson_ratio) / g(b))
}

/// The Hertz coefficients of a material pair: (4/3) E*, the dashpot's ĉ
/// for the pair's restitution (the clamp changes it: the contact then ends
/// where the force does), 8 G* (Mindlin's k_t = 8 G* √(R* ξ)), μ and μ_r.
/// The restitution, μ and μ_r are those `given` for the pair
/// (`[pairs.a.b]`), else mixed: √(e₁ e₂), √(μ₁ μ₂), √(μ_r1 μ_r2).
pub fn hertz_pair(
    a: &MaterialSpec,
    b: &MaterialSpec,
    given: Option<&PairSpec>,
    clamp: bool,
) -> PairCoef {
    let g = given.copied().unwrap_or_default();
    let mix = |x: f64, y: f64| (x * y).sqrt();
    let e = g.restitution.unwrap_or(mix(a.restitution, b.restitution));
    PairCoef {
        kn: 4.0 / 3.0 * reduced_modulus(a, b),
        kt: 8.0 * reduced_shear_modulus(a, b),
        gamma: hertz_damping(e, clamp),
        mu: g.friction.unwrap_or(mix(a.friction, b.friction)),
        mu_r: g
            .rolling_friction
            .unwrap_or(mix(a.rolling_friction, b.rolling_friction)),
    }
}

/// A head-on Hertz impact with the Tsuji dashpot of coefficient ĉ, in
/// units where K = m* = v₀ = 1 (length L = (m* v₀² / K)^{2/5}, time L / v₀):
/// the overlap obeys s'' = −(s^{3/2} + ĉ s^{1/4} s'), s(0) = 0, s'(0) = 1,
/// whatever the impact speed, mass and stiffness, so the restitution is
/// the same at every speed. Integrated with RK4 at 1/16 000 of the
/// undamped contact time; the contact ends where s is back at 0 (with
/// `clamp`, where the force is).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HertzShape {
    /// −s' where the contact ends; 0 when it has not ended within 12
    /// undamped contact times (over-damped).
    pub restitution: f64,
    /// The contact's duration, in units of L / v₀.
    pub duration: f64,
    /// The largest overlap, in units of L.
    pub max_overlap: f64,
}

impl HertzShape {
    pub fn of(c_hat: f64, clamp: bool) -> Self {
        let force = |s: f64, u: f64| {
            let s = s.max(0.0);
            s * s.sqrt() + c_hat * s.sqrt().sqrt() * u
        };
        let acc = |s: f64, u: f64| {
            let f = force(s, u);
            -(if clamp { f.max(0.0) } else { f })
        };
        let h = 2e-4;
        let (mut s, mut u, mut t, mut top) = (0.0f64, 1.0f64, 0.0f64, 0.0f64);
        for _ in 0..200_000 {
            let (k1s, k1u) = (u, acc(s, u));
            let (k2s, k2u) = (u + 0.5 * h * k1u, acc(s + 0.5 * h * k1s, u + 0.5 * h * k1u));
            let (k3s, k3u) = (u + 0.5 * h * k2u, acc(s + 0.5 * h * k2s, u + 0.5 * h * k2u));
            let (k4s, k4u) = (u + h * k3u, acc(s + h * k3s, u + h * k3u));
            let s1 = s + h / 6.0 * (k1s + 2.0 * k2s + 2.0 * k3s + k4s);
            let u1 = u + h / 6.0 * (k1u + 2.0 * k2u + 2.0 * k3u + k4u);
            if u > 0.0 && u1 <= 0.0 {
                // The peak, where the velocity (linear between the
                // steps) crosses zero.
                let w = u / (u - u1);
                top = top.max(s + h * w * (u + 0.5 * w * (u1 - u)));
            }
            let end = |w: f64| HertzShape {
                restitution: -(u + w * (u1 - u)),
                duration: t + w * h,
                max_overlap: top,
            };
            if clamp && u1 < 0.0 && force(s1, u1) <= 0.0 {
                // Where the force crossed zero, linearly between the steps.
                let (f0, f1) = (force(s, u), force(s1, u1));
                return end(if f0 > f1 { f0 / (f0 - f1) } else { 1.0 });
            }
            if s1 <= 0.0 && u1 < 0.0 {
                return end(s / (s - s1));
            }
            (s, u, t) = (s1, u1, t + h);
        }
        HertzShape {
            restitution: 0.0,
            duration: f64::INFINITY,
            max_overlap: top,
        }
    }
}

/// The restitution of a Hertz impact with the Tsuji dashpot's ĉ
/// ([`HertzShape`]).
pub fn hertz_restitution(c_hat: f64, clamp: bool) -> f64 {
    HertzShape::of(c_hat, clamp).restitution
}

/// The Tsuji dashpot's ĉ whose Hertz impact has restitution `e` (in
/// (0, 1]). Unclamped, the closed form that LIGGGHTS uses,
/// ĉ = −√5 ln e / √(ln² e + π²) (its 2 √(5/6) β √(S_n m*) with
/// S_n = (3/2) K ξ^{1/2}): [`HertzShape`] finds e again to 1e-6 at every e
/// (tested). With the clamp the contact ends where the force does, earlier
/// and faster, so that form would give more than e (0.55 for 0.5, 0.21
/// for 0.05): ĉ is then solved on [`HertzShape`] (Illinois false
/// position to 1e-12 in e).
pub fn hertz_damping(e: f64, clamp: bool) -> f64 {
    if e >= 1.0 {
        return 0.0;
    }
    let l = e.ln();
    let closed = -5f64.sqrt() * l / (l * l + PI * PI).sqrt();
    if !clamp {
        return closed;
    }
    let f = |c: f64| hertz_restitution(c, clamp) - e;
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    let (mut flo, mut fhi) = (1.0 - e, f(hi));
    while fhi > 0.0 {
        (lo, flo) = (hi, fhi);
        hi *= 2.0;
        fhi = f(hi);
        if hi > 1e6 {
            return hi;
        }
    }
    let mut side = 0;
    for _ in 0..200 {
        let c = (lo * fhi - hi * flo) / (fhi - flo);
        let fc = f(c);
        if fc.abs() < 1e-12 || hi - lo < 1e-14 * hi {
            return c;
        }
        if fc > 0.0 {
            (lo, flo) = (c, fc);
            if side == 1 {
                fhi *= 0.5;
            }
            side = 1;
        } else {
            (hi, fhi) = (c, fc);
            if side == -1 {
                flo *= 0.5;
            }
            side = -1;
        }
    }
    0.5 * (lo + hi)
}

/// Closed forms of the undamped Hertz impact of reduced mass m* at speed
/// v with K = (4/3) E* √R*: the largest overlap ξ_max = (5 m* v² / 4K)^{2/5}
/// = (15 m* v² / (16 E* √R*))^{2/5}, and the contact time 2 I ξ_max / v,
/// I = ∫₀¹ (1 − u^{5/2})^{−1/2} du = (2/5) Γ(2/5) Γ(1/2) / Γ(9/10)
/// (= 2.868 (m*² / (R* E*² v))^{1/5}).
#[derive(Debug, Clone, Copy)]
pub struct HertzImpact {
    pub k: f64,
    pub m_eff: f64,
}

impl HertzImpact {
    /// ∫₀¹ (1 − u^{5/2})^{−1/2} du.
    pub const I: f64 = 1.471_637_592_162_352;
    pub fn max_overlap(&self, v: f64) -> f64 {
        (1.25 * self.m_eff * v * v / self.k).powf(0.4)
    }
    pub fn contact_time(&self, v: f64) -> f64 {
        2.0 * Self::I * self.max_overlap(v) / v
    }
    /// dF/dξ at the largest overlap: the stiffest the contact gets.
    pub fn peak_stiffness(&self, v: f64) -> f64 {
        1.5 * self.k * self.max_overlap(v).sqrt()
    }
    /// The length L = (m* v² / K)^{2/5} of [`HertzShape`]'s units.
    pub fn length(&self, v: f64) -> f64 {
        (self.m_eff * v * v / self.k).powf(0.4)
    }
    /// (duration [s], largest overlap [m], restitution) of the damped
    /// impact at speed v, from its shape.
    pub fn damped(&self, shape: &HertzShape, v: f64) -> (f64, f64, f64) {
        let l = self.length(v);
        (
            shape.duration * l / v,
            shape.max_overlap * l,
            shape.restitution,
        )
    }
}

/// A tangential sub-model.
#[allow(clippy::too_many_arguments)]
pub trait Tangential: Send + Sync + 'static {
    /// The model needs per-contact history (shear displacement).
    const HISTORY: bool;
    /// The model applies torques and needs angular velocities.
    const ROTATION: bool;
    /// The model dissipates energy (its force does negative work).
    const DISSIPATES: bool;
    /// The model reads the contact's overlap of the last step (`xi_then`);
    /// the kernels compute it only for such a model (others get ξ).
    const THEN: bool = false;
    /// A rolling law rides with the model ([`Rolled`]): the kernels pass
    /// the relative spin and add its couple ([`Tangential::rolling`]).
    const ROLLING: bool = false;
    /// History vectors per contact where [`Tangential::HISTORY`]: the
    /// shear spring, and a rolling law's spring ([`Rolling::SPRING`]) as
    /// the second. The world sizes every history buffer by it, so a scene
    /// without a rolling spring carries none.
    const HW: usize = 1;
    /// The rolling couple on body i (−it on j) of a contact and the power
    /// it dissipates: reduced radius `r_eff`, normal force `fn_mag`, the
    /// normal spring's secant stiffness F_el/ξ now and at the last step
    /// (`kn_now`, `kn_then`; read by a rolling spring only), normal `n`,
    /// relative spin `w_rel` = ω_i − ω_j, and the contact's rolling spring
    /// `spring` (its second history vector, [`Tangential::HW`]). Called
    /// only when [`Tangential::ROLLING`].
    #[inline(always)]
    fn rolling(_c: &PairCoef, _k: &RollingContact, _spring: &mut V3, _dt: f64) -> (V3, f64) {
        (V3::zeros(), 0.0)
    }
    /// Tangential force on body i, and the power it dissipates [W] (energy
    /// stored in a history spring is not dissipated). `vc` is the relative
    /// velocity of the contact points (i minus j), `vn` its normal
    /// component, `fn_mag` the normal force (positive = repulsive), `shear`
    /// the contact's history, `xi_then` the overlap where its history was
    /// last written ([`Tangential::THEN`]).
    fn force(
        c: &PairCoef,
        xi: f64,
        xi_then: f64,
        fn_mag: f64,
        n: &V3,
        vc: &V3,
        vn: f64,
        shear: &mut V3,
        dt: f64,
    ) -> (V3, f64);
}

/// No tangential force.
pub struct NoTangential;
impl Tangential for NoTangential {
    const HISTORY: bool = false;
    const ROTATION: bool = false;
    const DISSIPATES: bool = false;
    #[inline(always)]
    fn force(
        _: &PairCoef,
        _: f64,
        _: f64,
        _: f64,
        _: &V3,
        _: &V3,
        _: f64,
        _: &mut V3,
        _: f64,
    ) -> (V3, f64) {
        (V3::zeros(), 0.0)
    }
}

/// The paper's history-free sign friction: F_t = −k_t ξ t̂ (SPEC §2). All
/// its work is dissipated: k_t ξ |v_t|.
pub struct PaperTangential;
impl Tangential for PaperTangential {
    const HISTORY: bool = false;
    const ROTATION: bool = false;
    const DISSIPATES: bool = true;
    #[inline(always)]
    fn force(
        c: &PairCoef,
        xi: f64,
        _: f64,
        _: f64,
        n: &V3,
        vc: &V3,
        vn: f64,
        _: &mut V3,
        _: f64,
    ) -> (V3, f64) {
        let vt = vc - n * vn;
        let s = vt.norm_squared();
        // t̂ is undefined at v_t = 0; a v_t at round-off level (|v_t| below
        // 1e-12 |v|, e.g. a head-on impact) must not pick a direction and
        // apply the full k_t ξ along it.
        if s > 1e-24 * vc.norm_squared() {
            let vt_mag = s.sqrt();
            let f = c.kt * xi;
            (vt * (-f / vt_mag), f * vt_mag)
        } else {
            (V3::zeros(), 0.0)
        }
    }
}

/// Linear history spring capped at μ|F_n| (Cundall–Strack; LAMMPS
/// `hooke/history` without tangential damping). The spring's energy
/// ½ k_t |s|² is stored (counted as elastic); the dissipated power is the
/// work rate of the force against the sliding, −F_t·v_t, less the rate at
/// which the spring's energy grows (zero while it slides at the cap).
pub struct CoulombTangential;
impl Tangential for CoulombTangential {
    const HISTORY: bool = true;
    const ROTATION: bool = true;
    const DISSIPATES: bool = true;
    #[inline(always)]
    fn force(
        c: &PairCoef,
        _: f64,
        _: f64,
        fn_mag: f64,
        n: &V3,
        vc: &V3,
        vn: f64,
        shear: &mut V3,
        dt: f64,
    ) -> (V3, f64) {
        let vt = vc - n * vn;
        let s_old2 = shear.norm_squared();
        // Keep the spring in the current tangent plane, then stretch it.
        let mut s = *shear - n * shear.dot(n) + vt * dt;
        let mut ft = s * (-c.kt);
        let cap = c.mu * fn_mag.abs();
        let f2 = ft.norm_squared();
        if f2 > cap * cap {
            ft *= cap / f2.sqrt();
            s = if c.kt > 0.0 {
                ft * (-1.0 / c.kt)
            } else {
                V3::zeros()
            };
        }
        let p = -ft.dot(&vt) - 0.5 * c.kt * (s.norm_squared() - s_old2) / dt;
        *shear = s;
        (ft, p)
    }
}

/// Mindlin's tangential spring of a Hertz contact, k_t = 8 G* √(R* ξ)
/// (`kt` of the contact's coefficients is 8 G* √R*), with a dashpot
/// γ_t = G ξ^{1/4} √(k_t / S_n), S_n = dF_n/dξ = 2 E* √(R* ξ): the normal
/// dashpot's ratio to its stiffness (LIGGGHTS' rule, one β from e for
/// both), capped at μ|F_n| (Coulomb; the spring then holds the capped force
/// less the dashpot's, as LAMMPS does).
///
/// The history is the spring's force, stepped by ΔF = −k_t(ξ) v_t dt, and
/// scaled by a/a_then = √(ξ/ξ_then) where the contact unloads (LAMMPS's
/// `mindlin_rescale/force`; Walton and Braun's unloading rule). Of the
/// rules LAMMPS and LIGGGHTS offer this is the one whose stored energy
/// |F|²/(2 k_t) never grows by the normal motion alone: loading at a held
/// force stiffens the spring (its energy falls), unloading scales the
/// force with the contact radius (its energy falls with a); and the force
/// goes to zero with the contact. A spring stored as a displacement
/// (LIGGGHTS' `tangential history`, LAMMPS's `mindlin`) has the force
/// k_t(ξ) s: loading at a held s makes energy from nothing, which the
/// energy book would read as an unstable step. What the spring's energy
/// loses to the normal motion, and to the projection into the new tangent
/// plane, is counted as dissipated.
pub struct MindlinTangential;
impl Tangential for MindlinTangential {
    const HISTORY: bool = true;
    const ROTATION: bool = true;
    const DISSIPATES: bool = true;
    const THEN: bool = true;
    #[inline(always)]
    fn force(
        c: &PairCoef,
        xi: f64,
        xi_then: f64,
        fn_mag: f64,
        n: &V3,
        vc: &V3,
        vn: f64,
        shear: &mut V3,
        dt: f64,
    ) -> (V3, f64) {
        let vt = vc - n * vn;
        let a = xi.sqrt();
        let kt = c.kt * a;
        let f_old = *shear;
        // The energy the spring held where it was written (none at the
        // contact's first step: its history is zero).
        let u_old = if xi_then > 0.0 {
            0.5 * f_old.norm_squared() / (c.kt * xi_then.sqrt())
        } else {
            0.0
        };
        let mut fs = f_old - n * f_old.dot(n);
        if xi < xi_then {
            fs *= (xi / xi_then).sqrt();
        }
        fs -= vt * (kt * dt);
        // γ_t = G ξ^{1/4} √(k_t / S_n), k_t / S_n = c.kt / (1.5 c.kn).
        let gt = c.gamma * a.sqrt() * (c.kt / (1.5 * c.kn)).sqrt();
        let mut ft = fs - vt * gt;
        let cap = c.mu * fn_mag.abs();
        let f2 = ft.norm_squared();
        if f2 > cap * cap {
            ft *= cap / f2.sqrt();
            fs = ft + vt * gt;
        }
        let u_new = 0.5 * fs.norm_squared() / kt;
        *shear = fs;
        (ft, -ft.dot(&vt) - (u_new - u_old) / dt)
    }
}

/// The energy held by a Mindlin spring of force `f` at overlap ξ of a
/// contact of coefficients `c` ([`MindlinTangential`]): |F|² / (2 k_t).
#[inline(always)]
pub fn mindlin_energy(c: &PairCoef, xi: f64, f: &V3) -> f64 {
    if xi > 0.0 {
        0.5 * f.norm_squared() / (c.kt * xi.sqrt())
    } else {
        0.0
    }
}

/// What a rolling law reads of one contact ([`Tangential::rolling`]).
#[derive(Debug, Clone, Copy)]
pub struct RollingContact {
    /// R* of the contact (a body's own radius against a wall).
    pub r_eff: f64,
    /// The normal force (positive = repulsive).
    pub fn_mag: f64,
    /// The normal spring's secant stiffness F_el / ξ now, and where the
    /// contact's history was last written (0 at its first step): read by
    /// a rolling spring ([`Rolling::SPRING`]) only.
    pub kn_now: f64,
    pub kn_then: f64,
    /// The contact normal (from j to i).
    pub n: V3,
    /// ω_i − ω_j.
    pub w_rel: V3,
}

/// A rolling-resistance law (`contact.rolling`), its own slot: chosen once
/// and carried by the tangential law it rides with ([`Rolled`]), so that a
/// scene without one compiles to the code it ran before.
pub trait Rolling: Send + Sync + 'static {
    /// The law keeps a spring per contact (the contact's second history
    /// vector, [`Tangential::HW`]).
    const SPRING: bool = false;
    /// The couple on body i and its dissipated power (see
    /// [`Tangential::rolling`]).
    fn couple(c: &PairCoef, k: &RollingContact, spring: &mut V3, dt: f64) -> (V3, f64);
}

/// The relative rolling spin: ω_i − ω_j less its twist about n.
#[inline(always)]
fn rolling_spin(k: &RollingContact) -> V3 {
    k.w_rel - k.n * k.w_rel.dot(&k.n)
}

/// The constant directional torque (CDT, LIGGGHTS's `rolling_friction
/// cdt`): M_i = −μ_r R* |F_n| ω̂_r, ω_r the relative spin in the tangent
/// plane (ω_i − ω_j less its twist about n). It does not depend on how fast
/// the bodies roll, so a sphere rolling on a plane decelerates at
/// (5/7) μ_r g and stops; at rest the couple flips with the spin's
/// round-off sign step by step (the known chatter of the model, of
/// amplitude μ_r R* |F_n| dt / I in spin), which the elastic–plastic
/// spring ([`Epsd`]) holds instead.
pub struct Cdt;
impl Rolling for Cdt {
    #[inline(always)]
    fn couple(c: &PairCoef, k: &RollingContact, _: &mut V3, _: f64) -> (V3, f64) {
        let w = rolling_spin(k);
        let s = w.norm_squared();
        // No direction at a spin of round-off size.
        let m = if s > 1e-300 {
            w * (-c.mu_r * k.r_eff * k.fn_mag.abs() / s.sqrt())
        } else {
            V3::zeros()
        };
        (m, -m.dot(&k.w_rel))
    }
}

/// The rolling spring's stiffness of the elastic–plastic model ([`Epsd`])
/// at a normal secant stiffness `kn` (F_el / ξ): k_r = 2.25 k_n μ_r² R*²
/// (Ai et al. 2011, after Iwashita and Oda; LIGGGHTS `epsd`).
#[inline(always)]
pub fn epsd_stiffness(c: &PairCoef, r_eff: f64, kn: f64) -> f64 {
    2.25 * kn * c.mu_r * c.mu_r * r_eff * r_eff
}

/// The energy held by an EPSD rolling spring of couple `m` at rolling
/// stiffness `kr` ([`epsd_stiffness`]): |M|² / (2 k_r).
#[inline(always)]
pub fn epsd_energy(kr: f64, m: &V3) -> f64 {
    if kr > 0.0 {
        0.5 * m.norm_squared() / kr
    } else {
        0.0
    }
}

/// The elastic–plastic spring of Ai et al. (2011, their model C; LIGGGHTS
/// `rolling_friction epsd`), without its rolling dashpot: a spring of
/// stiffness k_r = 2.25 k_n μ_r² R*² ([`epsd_stiffness`]) against the
/// relative rolling rotation, its couple stepped by ΔM = −k_r ω_r dt and
/// capped at the CDT couple μ_r R* |F_n| (full mobilisation: there it
/// rolls against the constant torque, as [`Cdt`]). Below the cap a body
/// at rest holds still where the CDT couple chatters.
///
/// The history is the couple, as for Mindlin's spring
/// ([`MindlinTangential`]) and for the same reason: k_r grows with the
/// overlap under Hertz (k_n = K √ξ), so a spring stored as an angle would
/// make energy as the contact loads. Where the contact unloads the couple
/// is scaled by k_r / k_r,then, so that its energy |M|²/(2 k_r) falls with
/// k_r and the couple goes to zero with the contact; it is kept in the
/// current tangent plane. What the spring's energy loses to the normal
/// motion and the projection is counted as dissipated, with the slider's
/// work. Ai's viscous rolling dashpot is left out (LIGGGHTS' `epsd2`
/// leaves it out too): the contact's normal and tangential dashpots damp
/// a rocking body.
pub struct Epsd;
impl Rolling for Epsd {
    const SPRING: bool = true;
    #[inline(always)]
    fn couple(c: &PairCoef, k: &RollingContact, spring: &mut V3, dt: f64) -> (V3, f64) {
        let w = rolling_spin(k);
        let kr = epsd_stiffness(c, k.r_eff, k.kn_now);
        let kr_then = epsd_stiffness(c, k.r_eff, k.kn_then);
        let m_old = *spring;
        let u_old = epsd_energy(kr_then, &m_old);
        let mut m = m_old - k.n * m_old.dot(&k.n);
        if kr < kr_then {
            m *= kr / kr_then;
        }
        m -= w * (kr * dt);
        let cap = c.mu_r * k.r_eff * k.fn_mag.abs();
        let m2 = m.norm_squared();
        if m2 > cap * cap {
            m *= cap / m2.sqrt();
        }
        *spring = m;
        let u_new = epsd_energy(kr, &m);
        (m, -m.dot(&k.w_rel) - (u_new - u_old) / dt)
    }
}

/// The tangential law `T` with the rolling law `R` (`contact.rolling`).
pub struct Rolled<T, R>(std::marker::PhantomData<(T, R)>);
impl<T: Tangential, R: Rolling> Tangential for Rolled<T, R> {
    const HISTORY: bool = T::HISTORY;
    // Rolling needs spin.
    const ROTATION: bool = true;
    const DISSIPATES: bool = true;
    const THEN: bool = T::THEN || R::SPRING;
    const ROLLING: bool = true;
    // A rolling spring rides as the second history vector (validated:
    // with Mindlin's spring, which keeps history).
    const HW: usize = if R::SPRING { 2 } else { T::HW };
    #[inline(always)]
    fn force(
        c: &PairCoef,
        xi: f64,
        xi_then: f64,
        fn_mag: f64,
        n: &V3,
        vc: &V3,
        vn: f64,
        shear: &mut V3,
        dt: f64,
    ) -> (V3, f64) {
        T::force(c, xi, xi_then, fn_mag, n, vc, vn, shear, dt)
    }
    #[inline(always)]
    fn rolling(c: &PairCoef, k: &RollingContact, spring: &mut V3, dt: f64) -> (V3, f64) {
        R::couple(c, k, spring, dt)
    }
}

/// One contact: force on body i, for rotating models n × F_t (the torque on
/// a body of radius R at this contact is −R n × F_t), and the power the
/// contact dissipates [W], counted from the forces and the velocity they
/// see (compiled out when neither the dashpot nor the tangential model
/// dissipates). `n` points from j to i, `xi` > 0 is the overlap, `vc` the
/// relative velocity of the contact points. Normal force (k_n ξ − γ v_n) n
/// (SPEC §2, eq. 1); what the dashpot and a clamp take from the normal
/// force, −(F_n − k_n ξ) v_n, is dissipated.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn contact<N: Normal, T: Tangential, const DAMP: bool, const CLAMP: bool>(
    c: &PairCoef,
    xi: f64,
    n: &V3,
    vc: &V3,
    shear: &mut V3,
    dt: f64,
) -> (V3, V3, f64) {
    let k = contact_parts::<N, T, DAMP, CLAMP>(c, xi, n, vc, shear, dt);
    // Each power is zero where its model is absent.
    (k.force, k.torque, k.normal_power + k.tangential_power)
}

/// What one contact does (see [`contact`]), its normal and tangential
/// powers apart.
#[derive(Debug, Clone, Copy)]
pub struct ContactForce {
    pub force: V3,
    /// n × F_t (rotating models; zero otherwise).
    pub torque: V3,
    /// The dashpot's power γ v_n², or with the clamp on k_n ξ v_n (what the
    /// clamp takes from the elastic force): −(F_n − k_n ξ) v_n either way;
    /// zero without a dashpot.
    pub normal_power: f64,
    /// The tangential model's power (its own count, at the velocity the
    /// force sees), with a rolling law's −M·ω_rel.
    pub tangential_power: f64,
    /// A rolling law's couple on body i (−it on j); zero without one.
    pub rolling: V3,
}

/// [`contact`] with the normal and tangential powers apart: the kernels
/// count the dashpot on its own and the rest from the contacts' work.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn contact_parts<N: Normal, T: Tangential, const DAMP: bool, const CLAMP: bool>(
    c: &PairCoef,
    xi: f64,
    n: &V3,
    vc: &V3,
    shear: &mut V3,
    dt: f64,
) -> ContactForce {
    let mut roll = V3::zeros();
    contact_parts_then::<N, T, DAMP, CLAMP>(
        c,
        xi,
        xi,
        n,
        vc,
        shear,
        &mut roll,
        dt,
        &V3::zeros(),
        0.0,
    )
}

/// [`contact_parts`] with the overlap of the last step, `xi_then`, for
/// tangential laws that read it ([`Tangential::THEN`]), and the relative
/// spin ω_i − ω_j, reduced radius and rolling spring `roll` (the second
/// history vector, [`Tangential::HW`]) of the contact for a rolling law
/// ([`Tangential::ROLLING`]; its couple in [`ContactForce::rolling`]).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn contact_parts_then<N: Normal, T: Tangential, const DAMP: bool, const CLAMP: bool>(
    c: &PairCoef,
    xi: f64,
    xi_then: f64,
    n: &V3,
    vc: &V3,
    shear: &mut V3,
    roll: &mut V3,
    dt: f64,
    w_rel: &V3,
    r_eff: f64,
) -> ContactForce {
    let vn = vc.dot(n);
    let el = N::elastic(c, xi);
    let mut fn_mag = el;
    let damp = if DAMP { N::damping(c, xi, vn) } else { 0.0 };
    if DAMP {
        fn_mag -= damp;
    }
    let mut clamped = false;
    if CLAMP && fn_mag < 0.0 {
        fn_mag = 0.0;
        clamped = true;
    }
    let (ft, pt) = T::force(c, xi, xi_then, fn_mag, n, vc, vn, shear, dt);
    let f = n * fn_mag + ft;
    let tq = if T::ROTATION {
        n.cross(&ft)
    } else {
        V3::zeros()
    };
    let pn = if !DAMP {
        0.0
    } else if CLAMP && clamped {
        el * vn
    } else {
        damp * vn
    };
    let (rolling, pr) = if T::ROLLING {
        // A spring's stiffness follows the normal spring's (a secant, as
        // LIGGGHTS' k_n); none at a contact's first step.
        let secant = |x: f64| if x > 0.0 { N::elastic(c, x) / x } else { 0.0 };
        let (kn_now, kn_then) = if T::HW > 1 {
            (el / xi, secant(xi_then))
        } else {
            (0.0, 0.0)
        };
        let k = RollingContact {
            r_eff,
            fn_mag,
            kn_now,
            kn_then,
            n: *n,
            w_rel: *w_rel,
        };
        T::rolling(c, &k, roll, dt)
    } else {
        (V3::zeros(), 0.0)
    };
    ContactForce {
        force: f,
        torque: tq,
        normal_power: pn,
        tangential_power: if T::DISSIPATES { pt + pr } else { 0.0 },
        rolling,
    }
}

/// Closed forms of the linear spring–dashpot (SPEC §6), for tests and for
/// the preflight stability table.
#[derive(Debug, Clone, Copy)]
pub struct Oscillator {
    pub omega0: f64,
    pub beta: f64,
}

impl Oscillator {
    pub fn new(kn: f64, gamma: f64, m_eff: f64) -> Self {
        Oscillator {
            omega0: (kn / m_eff).sqrt(),
            beta: gamma / (2.0 * m_eff),
        }
    }
    pub fn zeta(&self) -> f64 {
        self.beta / self.omega0
    }
    pub fn omega(&self) -> f64 {
        (self.omega0 * self.omega0 - self.beta * self.beta).sqrt()
    }
    /// Contact duration, unclamped (ends at ξ = 0).
    pub fn contact_time(&self) -> f64 {
        std::f64::consts::PI / self.omega()
    }
    /// Restitution coefficient, unclamped.
    pub fn restitution(&self) -> f64 {
        (-self.beta * self.contact_time()).exp()
    }
    /// Clamped contact (F_n ≥ 0): ends when k ξ = γ ξ' with ξ' < 0, i.e. when
    /// ξ'/ξ = −ω0²/(2β). Returns (duration, restitution).
    pub fn clamped(&self) -> (f64, f64) {
        // ξ(t) = A e^{−βt} sin ωt ; ξ' = A e^{−βt}(ω cos ωt − β sin ωt).
        // Force zero: ω0² sin ωt + 2β(ω cos ωt − β sin ωt) = 0
        //  ⇒ tan ωt = −2βω / (ω0² − 2β²), with ωt in (π/2, π] when ω0² > 2β².
        let (w, b, w0) = (self.omega(), self.beta, self.omega0);
        let mut phase = (-2.0 * b * w).atan2(w0 * w0 - 2.0 * b * b);
        if phase <= 0.0 {
            phase += std::f64::consts::PI;
        }
        let t = phase / w;
        // velocity ratio |ξ'(t)| / ξ'(0)
        let e = ((-b * t).exp() * (w * (w * t).cos() - b * (w * t).sin()) / w).abs();
        (t, e)
    }
    /// Largest overlap for an impact at speed v0.
    pub fn max_overlap(&self, v0: f64) -> f64 {
        let z = self.zeta();
        let s = (1.0 - z * z).sqrt();
        v0 / self.omega0 * (-z / s * (s / z).atan()).exp()
    }
}
