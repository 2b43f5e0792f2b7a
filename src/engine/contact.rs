//! Contact laws (SPEC §2, paper eqs. 1–4). The sub-models are chosen once
//! when the scene is assembled; the force passes are generic over them, so a
//! model that is not used costs nothing in the step loop.

use super::V3;
use crate::scenario::params::PairParams;

/// Coefficients of one material pair, as used by the kernels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairCoef {
    pub kn: f64,
    pub kt: f64,
    pub gamma: f64,
    pub mu: f64,
}

impl From<PairParams> for PairCoef {
    fn from(p: PairParams) -> Self {
        PairCoef {
            kn: p.kn,
            kt: p.kt,
            gamma: p.gamma,
            mu: p.mu,
        }
    }
}

/// A normal-force sub-model (SPEC §2): the elastic part and the dashpot.
/// Hooke is the only law today; a Hertz law is another impl of this trait
/// (its elastic force and energy, and a damping that may depend on ξ).
pub trait Normal: Send + Sync + 'static {
    /// Elastic force magnitude at overlap ξ > 0 (repulsive positive).
    fn elastic(c: &PairCoef, xi: f64) -> f64;
    /// Dashpot force magnitude at overlap ξ and normal speed v_n (the force
    /// on i is −this along n).
    fn damping(c: &PairCoef, xi: f64, vn: f64) -> f64;
    /// Elastic energy stored at overlap ξ.
    fn energy(c: &PairCoef, xi: f64) -> f64;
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
    /// Tangential force on body i, and the power it dissipates [W] (energy
    /// stored in a history spring is not dissipated). `vc` is the relative
    /// velocity of the contact points (i minus j), `vn` its normal
    /// component, `fn_mag` the normal force (positive = repulsive), `shear`
    /// the contact's history.
    fn force(
        c: &PairCoef,
        xi: f64,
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

/// One contact: force on body i, for rotating models n × F_t (the torque on
/// a body of radius R at this contact is −R n × F_t), and the power the
/// contact dissipates [W] (compiled out when neither the dashpot nor the
/// tangential model dissipates). `n` points from j to i, `xi` > 0
/// is the overlap, `vc` the relative velocity of the contact points. Normal
/// force (k_n ξ − γ v_n) n (SPEC §2, eq. 1); what the dashpot and a clamp
/// take from the normal force, −(F_n − k_n ξ) v_n, is dissipated.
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
    let (ft, pt) = T::force(c, xi, fn_mag, n, vc, vn, shear, dt);
    let f = n * fn_mag + ft;
    let tq = if T::ROTATION {
        n.cross(&ft)
    } else {
        V3::zeros()
    };
    // The dashpot's power γ v_n², or with the clamp on k_n ξ v_n (what the
    // clamp takes from the elastic force): −(F_n − k_n ξ) v_n either way.
    let p = match (DAMP, T::DISSIPATES) {
        (false, false) => 0.0,
        (false, true) => pt,
        (true, _) => {
            let pn = if CLAMP && clamped { el * vn } else { damp * vn };
            pn + pt
        }
    };
    (f, tq, p)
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
