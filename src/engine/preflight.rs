//! Preflight (`cannonball check`): before anything runs, for every material
//! pair present in the scene, the contact's frequency, damping ratio,
//! restitution, duration and steps per contact (SPEC §6 closed forms of the
//! linear spring–dashpot), the overlap predicted at the scene's top approach
//! speed, and the chosen scheme's stability limit at that damping ratio,
//! derived from the scheme as implemented (`integrate::stability_limit`).
//! A dense packing raises a bead's top frequency: a bead held between two
//! others (a chain) vibrates at √2 times the pair frequency, and its damping
//! ratio rises with it (ζ ∝ ω for a dashpot in every contact), so the limit
//! is taken at (√2 ω0, √2 ζ) — the factor Yade's time-step estimate uses.

use std::f64::consts::{PI, SQRT_2};
use std::fmt;

use serde::{Deserialize, Serialize};

use super::bodies::BodyInit;
use super::contact::{HertzImpact, Oscillator, PairCoef, hertz_restitution};
use super::generate::needed_height;
use super::integrate;
use super::model::Model;
use crate::scenario::params::{Material, MaterialSpec, Normal, Params, Profile, Scheme};

/// The dense-packing factor on ω0 (and ζ).
pub const DENSE_FACTOR: f64 = SQRT_2;
/// Fewer steps per contact than this: inaccurate.
pub const MIN_STEPS_PER_CONTACT: f64 = 20.0;
/// The slowest approach a Hertz contact is checked at [m/s] (its stiffness
/// at the largest overlap vanishes with the speed).
const MIN_HERTZ_SPEED: f64 = 1e-3;
/// A predicted overlap above this fraction of the smaller radius: inaccurate.
pub const MAX_OVERLAP_FRACTION: f64 = 0.1;
/// Runs of more steps than this are refused unless allowed.
pub const MAX_STEPS: f64 = 1e10;
/// A stable time step is suggested at this fraction of the limit.
pub const SAFE_FRACTION: f64 = 0.8;

/// How a row, or the scene, is judged.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    Ok,
    /// Runs, but the numbers are coarse (few steps per contact, or large
    /// overlaps).
    Inaccurate,
    /// Would blow up (past the stability limit) or make bodies pass through
    /// each other.
    Unstable,
}

impl Verdict {
    pub fn name(self) -> &'static str {
        match self {
            Verdict::Ok => "ok",
            Verdict::Inaccurate => "inaccurate",
            Verdict::Unstable => "unstable",
        }
    }
}

/// One finding of the preflight, with the verdict it implies.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Finding {
    pub verdict: Verdict,
    pub text: String,
}

/// One material pair of the scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairRow {
    /// Which pair, e.g. "bead-bead (lightest: d 0.015 m)".
    pub pair: String,
    /// Effective mass m_i m_j / (m_i + m_j) (a wall: the body's mass) [kg].
    pub m_eff: f64,
    pub kn: f64,
    pub gamma: f64,
    /// √(k_n / m_eff) [1/s].
    pub omega0: f64,
    /// γ / (2 √(k_n m_eff)).
    pub zeta: f64,
    /// Restitution (clamped or not, as the scene runs); 0 when overdamped.
    pub restitution: f64,
    /// Contact duration [s]: π/ω, or π/ω0 when overdamped (as a time scale).
    pub contact_time: f64,
    pub steps_per_contact: f64,
    /// Top approach speed used for the overlap [m/s].
    pub approach_speed: f64,
    /// Largest overlap of a binary impact at that speed [m], and as a
    /// fraction of the smaller radius.
    pub max_overlap: f64,
    pub overlap_fraction: f64,
    /// The dense-packing ω·dt and the scheme's limit on it at the dense ζ.
    pub omega_dt: f64,
    pub limit_omega_dt: Option<f64>,
    /// The largest stable dt for this pair [s] (none found up to ω·dt = 20).
    pub limit_dt: Option<f64>,
    pub verdict: Verdict,
    pub findings: Vec<Finding>,
    /// Under the Hertz law, the Rayleigh time of the pair's smaller body
    /// [s] (`kn` and `gamma` are then the contact's stiffness dF/dξ and
    /// dashpot at its largest overlap, `contact_time` and `max_overlap`
    /// Hertz's undamped closed forms at the approach speed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rayleigh_time: Option<f64>,
    /// Under Mindlin's spring, √(3.5 k_t / m*) of its tangential mode at
    /// the largest overlap [1/s] (`limit_dt` is then the lower of the two
    /// modes').
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tangential_omega0: Option<f64>,
}

/// The preflight of one scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Preflight {
    /// The model checked: under `study-code` the study's Beeman variant
    /// and contact laws (`engine::study`).
    #[serde(default, skip_serializing_if = "Profile::is_default")]
    pub profile: Profile,
    pub scheme: Scheme,
    pub dt: f64,
    pub dense_factor: f64,
    pub rows: Vec<PairRow>,
    /// Largest distance a body may travel in one step, as a fraction of its
    /// radius (ball and fastest bead).
    pub step_travel_fraction: f64,
    /// Steps at most (settle cap + shot cap) and the bodies stepped.
    pub max_steps: f64,
    pub bodies: usize,
    /// Estimated wall time at most [s], from `throughput` particle-steps/s.
    pub est_seconds: f64,
    pub throughput: f64,
    pub throughput_source: String,
    /// The largest time step stable for every row (with the safety
    /// fraction), when one is found.
    pub stable_dt: Option<f64>,
    /// More steps than `MAX_STEPS`: why (refused unless allowed).
    pub too_long: Option<String>,
    /// The worst verdict of the rows and of the step travel.
    pub verdict: Verdict,
    /// Every finding of the rows, then the scene's own.
    pub findings: Vec<Finding>,
}

/// Largest overlap of a binary impact at speed `v0`, any damping ratio (the
/// closed form of SPEC §6 continued past ζ = 1).
pub fn max_overlap(o: &Oscillator, v0: f64) -> f64 {
    let z = o.zeta();
    let f = if z < 0.0 {
        // A dashpot that feeds energy in (the study's walls): the overlap
        // peaks past a quarter period, at ω t = atan2(√(1−ζ²), ζ).
        let s = (1.0 - z * z).sqrt();
        (-z / s * s.atan2(z)).exp()
    } else if z < 1.0 - 1e-9 {
        let s = (1.0 - z * z).sqrt();
        (-z / s * (s / z).atan()).exp()
    } else if z <= 1.0 + 1e-9 {
        (-1.0f64).exp()
    } else {
        let s = (z * z - 1.0).sqrt();
        (-z / s * (s / z).atanh()).exp()
    };
    v0 / o.omega0 * f
}

/// The largest ω·dt stable for `scheme` at damping ratio `zeta`.
pub fn limit_omega_dt(scheme: Scheme, zeta: f64) -> Option<f64> {
    integrate::limit_of(scheme, zeta)
}

/// The largest time step stable for one contact (k_n, γ, m_eff) under
/// `scheme`, dense-packing factor included.
pub fn limit_dt(scheme: Scheme, kn: f64, gamma: f64, m_eff: f64) -> Option<f64> {
    let o = Oscillator::new(kn, gamma, m_eff);
    let f = DENSE_FACTOR;
    limit_omega_dt(scheme, f * o.zeta()).map(|h| h / (f * o.omega0))
}

/// The largest ω·dt stable for contact `c` at the dense damping ratio
/// `zeta`, for the model of `p`: the scheme's limit (`integrate`), or under
/// `study-code` the study's Beeman variant with the stale evaluation
/// weighted as the contact's bodies see it (`study::integrate`). A dashpot
/// that feeds energy in (ζ < 0, the study's walls) grows the motion by
/// itself, by e^{|ζ| ω0 t}, and the scheme's spectral radius follows that
/// growth smoothly (1.09 per step against the exact 1.087 at ζ = −0.243,
/// ω0·dt = 0.34): there is no sharp limit to find, so the one at |ζ| is
/// taken, where the scheme's own amplification would set in.
fn limit_of(p: &Params, c: &Contact, zeta: f64) -> Option<f64> {
    match p.profile {
        Profile::Default => limit_omega_dt(p.integrator.scheme, zeta),
        Profile::StudyCode => super::study::integrate::stability_limit(zeta.abs(), c.weight),
    }
}

/// The name of the scheme that runs, for messages.
fn scheme_name(p: &Params) -> &'static str {
    match p.profile {
        Profile::Default => p.integrator.scheme.name(),
        Profile::StudyCode => "study's beeman",
    }
}

/// The bead masses and radii that bound the scene: (lightest, heaviest) as
/// (mass, radius), from the bodies when known, else from the bed's rule.
fn bead_extremes(p: &Params, bodies: Option<&[BodyInit]>) -> Option<[(f64, f64); 2]> {
    let beads: Vec<(f64, f64)> = match bodies {
        Some(b) => b
            .iter()
            .filter(|b| b.material == Material::Bead)
            .map(|b| (b.mass, b.radius))
            .collect(),
        None if !p.bodies.is_empty() => p
            .bodies
            .iter()
            .filter(|b| b.material == Material::Bead)
            .map(|b| (b.mass, 0.5 * b.diameter))
            .collect(),
        None if p.bed.count > 0 => [p.bed.d_lo, p.bed.d_hi]
            .iter()
            .map(|&d| (p.bed.mass_of(d), 0.5 * d))
            .collect(),
        None => Vec::new(),
    };
    let lo = beads.iter().cloned().min_by(|a, b| a.0.total_cmp(&b.0))?;
    let hi = beads.iter().cloned().max_by(|a, b| a.0.total_cmp(&b.0))?;
    Some([lo, hi])
}

/// The highest point a bead starts from (for its free-fall speed).
fn bed_top(p: &Params, bodies: Option<&[BodyInit]>) -> f64 {
    let top = |b: &[BodyInit]| {
        b.iter()
            .filter(|b| b.material == Material::Bead)
            .map(|b| b.pos.z)
            .fold(0.0, f64::max)
    };
    match bodies {
        Some(b) => top(b),
        None if !p.bodies.is_empty() => p
            .bodies
            .iter()
            .filter(|b| b.material == Material::Bead)
            .map(|b| b.pos[2])
            .fold(0.0, f64::max),
        None => needed_height(p),
    }
}

/// The explicit ball, if the scene has one: (mass, radius, speed).
fn ball_of(p: &Params) -> Option<(f64, f64, f64)> {
    if p.probe.collision {
        return None;
    }
    if let Some(b) = p.bodies.iter().find(|b| b.material == Material::Ball) {
        let v = (b.vel[0].powi(2) + b.vel[1].powi(2) + b.vel[2].powi(2)).sqrt();
        return Some((b.mass, 0.5 * b.diameter, v));
    }
    if p.ball.enabled && p.bodies.is_empty() {
        let g = gravity(p);
        let v = (p.ball.speed.powi(2) + 2.0 * g * p.ball.gap).sqrt();
        return Some((p.ball.mass, 0.5 * p.ball.diameter, v));
    }
    None
}

fn gravity(p: &Params) -> f64 {
    let g = p.gravity.vector;
    (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt()
}

/// Fastest explicit bead.
fn explicit_bead_speed(p: &Params) -> f64 {
    p.bodies
        .iter()
        .filter(|b| b.material == Material::Bead)
        .map(|b| (b.vel[0].powi(2) + b.vel[1].powi(2) + b.vel[2].powi(2)).sqrt())
        .fold(0.0, f64::max)
}

struct Contact {
    pair: String,
    kn: f64,
    gamma: f64,
    m_eff: f64,
    /// The smaller radius of the two bodies.
    r_small: f64,
    speed: f64,
    /// How much of a step's predicted relative motion the study's stale
    /// evaluation sees: (m_i² + m_j²)/(m_i + m_j)², 1 at a wall.
    weight: f64,
    /// Under the Hertz law: the contact's own law, of which `kn` and
    /// `gamma` are the linearisation at its largest overlap.
    hertz: Option<HertzContact>,
}

/// A Hertz contact of the preflight: K = (4/3) E* √R*, the dashpot's ĉ,
/// and the Rayleigh time of its smaller body.
#[derive(Clone, Copy)]
struct HertzContact {
    k: f64,
    c_hat: f64,
    rayleigh: f64,
    /// Under Mindlin's spring: the tangential mode's stiffness and dashpot
    /// at the largest overlap, as an oscillator of the contact's m*: a
    /// tangential force F moves the contact points apart at
    /// F (1/m_i + 1/m_j)(1 + R²m/I) = 3.5 F / m* for solid spheres, so
    /// 3.5 k_t and 3.5 γ_t. With k_t / S_n = 4 G*/E* (0.86 for glass) the
    /// mode is √3 as fast as the normal one: it sets the limit.
    tangential: Option<(f64, f64)>,
}

/// A Hertz contact of pair coefficients `pc` (`contact::hertz_pair`) and
/// reduced radius `r_eff`, linearised where it is stiffest: k_n = dF/dξ
/// and the dashpot at the largest overlap of an undamped impact at the
/// contact's top speed.
fn linearise(c: &mut Contact, pc: &PairCoef, r_eff: f64, rayleigh: f64, mindlin: bool) {
    let k = pc.kn * r_eff.sqrt();
    let hi = HertzImpact { k, m_eff: c.m_eff };
    let v = c.speed.max(MIN_HERTZ_SPEED);
    let xi = hi.max_overlap(v);
    c.kn = hi.peak_stiffness(v);
    c.gamma = pc.gamma * (k * c.m_eff).sqrt() * xi.sqrt().sqrt();
    // Mindlin's k_t = 8 G* √(R* ξ) and γ_t = γ_n √(k_t / S_n), S_n = dF/dξ.
    let tangential = mindlin.then(|| {
        let kt = pc.kt * (r_eff * xi).sqrt();
        (3.5 * kt, 3.5 * c.gamma * (kt / c.kn).sqrt())
    });
    c.hertz = Some(HertzContact {
        k,
        c_hat: pc.gamma,
        rayleigh,
        tangential,
    });
}

/// The scene's tangential law is Mindlin's.
fn mindlin(p: &Params) -> bool {
    p.contact.tangential == crate::scenario::params::Tangential::Mindlin
}

/// The probe's two beads under the Hertz law (see [`linearise`]).
fn hertz_probe(p: &Params, mut c: Contact) -> Contact {
    if p.contact.normal == Normal::Hertz {
        let pc = Model::from_params(p).bead_bead;
        let r = c.r_small;
        let ray = body_rayleigh(p, &p.bed.material, 2.0 * c.m_eff, r);
        linearise(&mut c, &pc, 0.5 * r, ray, mindlin(p));
    }
    c
}

/// The Rayleigh time of a body of mass m and radius r of the material
/// `name` of `p` (infinite without one: no note).
fn body_rayleigh(p: &Params, name: &Option<String>, m: f64, r: f64) -> f64 {
    let mat = name.as_ref().and_then(|n| p.materials.get(n));
    mat.map_or(f64::INFINITY, |mat| {
        rayleigh_time(mat, r, m / (4.0 / 3.0 * PI * r * r * r))
    })
}

/// Rayleigh time of a sphere of radius r and density ρ of a material:
/// π r √(ρ/G) / (0.1631 ν + 0.8766), G = E / (2 (1 + ν)), the time a
/// shear wave takes over it (LIGGGHTS and EDEM quote dt as a fraction).
pub fn rayleigh_time(m: &MaterialSpec, r: f64, density: f64) -> f64 {
    let g = m.youngs_modulus / (2.0 * (1.0 + m.poisson_ratio));
    PI * r * (density / g).sqrt() / (0.1631 * m.poisson_ratio + 0.8766)
}

fn row(c: Contact, p: &Params, dt: f64, clamp: bool) -> PairRow {
    let o = Oscillator::new(c.kn, c.gamma, c.m_eff);
    let zeta = o.zeta();
    let (mut contact_time, mut restitution) = if zeta < 1.0 {
        if clamp {
            o.clamped()
        } else {
            (o.contact_time(), o.restitution())
        }
    } else {
        (PI / o.omega0, 0.0)
    };
    let mut max_ov = max_overlap(&o, c.speed);
    if let Some(h) = c.hertz {
        // Hertz's own closed forms at the top speed (undamped: the
        // damped contact is a little shorter and shallower), the
        // restitution its dashpot was solved for. The stability limit
        // stays the linearisation's, at the stiffest point.
        let hi = HertzImpact {
            k: h.k,
            m_eff: c.m_eff,
        };
        let v = c.speed.max(MIN_HERTZ_SPEED);
        contact_time = hi.contact_time(v);
        max_ov = hi.max_overlap(v);
        restitution = hertz_restitution(h.c_hat, clamp);
    }
    let steps_per_contact = contact_time / dt;
    let overlap_fraction = max_ov / c.r_small;
    let f = DENSE_FACTOR;
    let omega_dt = f * o.omega0 * dt;
    let limit = limit_of(p, &c, f * zeta);
    let mut limit_dt = limit.map(|h| h / (f * o.omega0));
    // Mindlin's tangential mode, the same test; the row's limit the lower.
    let tangential = c.hertz.and_then(|h| h.tangential).map(|(kt, gt)| {
        let ot = Oscillator::new(kt, gt, c.m_eff);
        let lim = limit_of(p, &c, f * ot.zeta());
        (ot, lim, lim.map(|h| h / (f * ot.omega0)))
    });
    if let Some((_, _, Some(t))) = tangential {
        limit_dt = Some(limit_dt.map_or(t, |n| n.min(t)));
    }
    let mut findings = Vec::new();
    let mut verdict = Verdict::Ok;
    let mut flag = |v: Verdict, text: String| {
        verdict = verdict.max(v);
        findings.push(Finding { verdict: v, text });
    };
    match limit {
        Some(h) if omega_dt > h => flag(
            Verdict::Unstable,
            format!(
                "{}: ω·dt = {omega_dt:.3} (dense, ζ = {:.3}) is past the {} limit {h:.3}; dt ≤ {:.3e} s would be stable",
                c.pair,
                f * zeta,
                scheme_name(p),
                limit_dt.unwrap_or(0.0)
            ),
        ),
        _ => {}
    }
    if let Some((ot, Some(h), t_dt)) = tangential
        && f * ot.omega0 * dt > h
    {
        flag(
            Verdict::Unstable,
            format!(
                "{}: Mindlin's tangential mode (3.5 k_t / m*, k_t = 8 G* sqrt(R* xi) at the largest overlap): ω·dt = {:.3} (dense, ζ = {:.3}) is past the {} limit {h:.3}; dt ≤ {:.3e} s would be stable",
                c.pair,
                f * ot.omega0 * dt,
                f * ot.zeta(),
                scheme_name(p),
                t_dt.unwrap_or(0.0)
            ),
        );
    }
    if zeta < 0.0 {
        flag(
            Verdict::Ok,
            format!(
                "{}: the dashpot feeds energy in (the study's wall law): e = {restitution:.3} > 1; the stability limit is taken at |ζ|",
                c.pair
            ),
        );
    }
    if overlap_fraction > 1.0 {
        flag(
            Verdict::Unstable,
            format!(
                "{}: a {:.3} m/s impact overlaps by {:.3e} m, {:.2} of the smaller radius: the bodies would pass through each other",
                c.pair, c.speed, max_ov, overlap_fraction
            ),
        );
    } else if overlap_fraction > MAX_OVERLAP_FRACTION {
        flag(
            Verdict::Inaccurate,
            format!(
                "{}: a {:.3} m/s impact overlaps by {:.2} of the smaller radius (more than {MAX_OVERLAP_FRACTION})",
                c.pair, c.speed, overlap_fraction
            ),
        );
    }
    if steps_per_contact < MIN_STEPS_PER_CONTACT {
        flag(
            Verdict::Inaccurate,
            format!(
                "{}: {steps_per_contact:.1} steps per contact (fewer than {MIN_STEPS_PER_CONTACT})",
                c.pair
            ),
        );
    }
    if let Some(h) = c.hertz
        && dt > 0.2 * h.rayleigh
    {
        // A rule of thumb for a body's own elastic waves; the verdict is
        // the contact's (its steps and stability at its stiffest), which a
        // stiff body against a soft one does not reach.
        flag(
            Verdict::Ok,
            format!(
                "{}: dt is {:.2} of the Rayleigh time {:.3e} s (LIGGGHTS and EDEM advise at most 0.2; the verdict here is the contact's own: its steps per contact and its stability at the largest overlap)",
                c.pair,
                dt / h.rayleigh,
                h.rayleigh
            ),
        );
    }
    PairRow {
        rayleigh_time: c.hertz.map(|h| h.rayleigh),
        tangential_omega0: tangential.map(|(ot, _, _)| ot.omega0),
        pair: c.pair,
        m_eff: c.m_eff,
        kn: c.kn,
        gamma: c.gamma,
        omega0: o.omega0,
        zeta,
        restitution,
        contact_time,
        steps_per_contact,
        approach_speed: c.speed,
        max_overlap: max_ov,
        overlap_fraction,
        omega_dt,
        limit_omega_dt: limit,
        limit_dt,
        verdict,
        findings,
    }
}

/// The contacts the scene can have, with their top approach speeds.
fn contacts(p: &Params, bodies: Option<&[BodyInit]>) -> Vec<Contact> {
    if p.probe.collision {
        // Two beads of d_lo in free space (engine::probe).
        let (m, r) = (p.bed.mass_of(p.bed.d_lo), 0.5 * p.bed.d_lo);
        return vec![Contact {
            pair: format!("bead-bead (probe, d {:.4} m)", p.bed.d_lo),
            kn: p.bead.kn,
            gamma: p.bead.gamma,
            m_eff: 0.5 * m,
            r_small: r,
            speed: p.probe.speed,
            // Two equal beads: the study's stale evaluation sees half.
            weight: 0.5,
            hertz: None,
        }]
        .into_iter()
        .map(|c| hertz_probe(p, c))
        .collect();
    }
    let g = gravity(p);
    let walls = p.container.walls || p.container.floor;
    let ball = ball_of(p);
    let beads = bead_extremes(p, bodies);
    let fall = (2.0 * g * bed_top(p, bodies)).sqrt();
    let bead_speed = fall
        .max(explicit_bead_speed(p))
        .max(ball.map_or(0.0, |b| b.2));
    let mut out = Vec::new();
    let study = p.profile == Profile::StudyCode;
    // `m`: the two bodies' masses (a wall: infinite), and the effective
    // mass when it is not m_i m_j / (m_i + m_j).
    // Under the Hertz law, each pair's coefficients as the engine takes
    // them (`Model`), and the Rayleigh time of a body of a material.
    let model = (p.contact.normal == Normal::Hertz).then(|| Model::from_params(p));
    let rayleigh = |name: &Option<String>, m: f64, r: f64| body_rayleigh(p, name, m, r);
    let hz = |pc: fn(&Model) -> PairCoef, r_eff: f64, rayleigh: f64| {
        model.as_ref().map(|m| (pc(m), r_eff, rayleigh))
    };
    #[allow(clippy::type_complexity)]
    let mut push = |pair: String,
                    c: (f64, f64),
                    m: (f64, f64, Option<f64>),
                    r_small: f64,
                    speed: f64,
                    hz: Option<(PairCoef, f64, f64)>| {
        let (mi, mj, m_row) = m;
        let m_eff = m_row.unwrap_or(if mj.is_infinite() {
            mi
        } else if mi == mj {
            0.5 * mi
        } else {
            mi * mj / (mi + mj)
        });
        let weight = if mj.is_infinite() {
            1.0
        } else {
            (mi * mi + mj * mj) / ((mi + mj) * (mi + mj))
        };
        let mut contact = Contact {
            pair,
            kn: c.0,
            gamma: c.1,
            m_eff,
            r_small,
            speed,
            weight,
            hertz: None,
        };
        if let Some((pc, r_eff, rayleigh)) = hz {
            linearise(&mut contact, &pc, r_eff, rayleigh, mindlin(p));
        }
        out.push(contact)
    };
    let bb = (p.bead.kn, p.bead.gamma);
    // The study's walls: SPEC §2's law with the dashpot's sign flipped.
    let wall_sign = if study {
        super::study::laws::StudyWall::DAMPING_SIGN
    } else {
        1.0
    };
    // The study's ball–bead contact: each body its own law (the ball's
    // as the study's code resolves it, k_n and k_t swapped).
    let (_, ball_own) = super::study::ball_bead_sides(p);
    let bw = (p.wall.kn, wall_sign * p.wall.gamma);
    let lb = (p.ball.kn, p.ball.gamma);
    let lw = (p.ball.wall_kn, wall_sign * p.ball.wall_gamma);
    if let Some(ext) = beads {
        let same = ext[0] == ext[1];
        for (k, (m, r)) in ext.iter().enumerate() {
            if k == 1 && same {
                break;
            }
            let tag = if same {
                format!("d {:.4} m", 2.0 * r)
            } else if k == 0 {
                format!("lightest, d {:.4} m", 2.0 * r)
            } else {
                format!("heaviest, d {:.4} m", 2.0 * r)
            };
            let ray = rayleigh(&p.bed.material, *m, *r);
            push(
                format!("bead-bead ({tag})"),
                bb,
                (*m, *m, None),
                *r,
                bead_speed,
                hz(|m| m.bead_bead, 0.5 * r, ray),
            );
            if walls {
                push(
                    format!("bead-wall ({tag})"),
                    bw,
                    (*m, f64::INFINITY, None),
                    *r,
                    bead_speed,
                    hz(|m| m.bead_wall, *r, ray),
                );
            }
            if let Some((mb, rb, vb)) = ball {
                if study {
                    // Each body its own law: ω0² = k_bead/m + k_ball/M and
                    // 2β = γ_bead/m + γ_ball/M, shown as the bead's k_n
                    // with the mass that gives ω0.
                    let w2 = p.bead.kn / m + ball_own.kn / mb;
                    let beta2 = p.bead.gamma / m + ball_own.gamma / mb;
                    let m_row = p.bead.kn / w2;
                    push(
                        format!("ball-bead ({tag}; each its own k_n, γ)"),
                        (p.bead.kn, beta2 * m_row),
                        (*m, mb, Some(m_row)),
                        r.min(rb),
                        vb,
                        None,
                    );
                } else {
                    push(
                        format!("ball-bead ({tag})"),
                        lb,
                        (*m, mb, None),
                        r.min(rb),
                        vb,
                        hz(|m| m.ball_bead, r * rb / (r + rb), ray),
                    );
                }
            }
        }
    }
    if let Some((mb, rb, vb)) = ball
        && walls
    {
        let ray = rayleigh(&p.ball.material, mb, rb);
        push(
            "ball-wall".into(),
            lw,
            (mb, f64::INFINITY, None),
            rb,
            vb,
            hz(|m| m.ball_wall, rb, ray),
        );
    }
    out
}

/// The preflight of `p`. `bodies` are the initial bodies when the caller has
/// them (a generated or read bed); otherwise they are estimated from the
/// parameters. `throughput` is this machine's particle-steps per second and
/// where that figure comes from.
pub fn preflight(p: &Params, bodies: Option<&[BodyInit]>, throughput: (f64, &str)) -> Preflight {
    let scheme = p.integrator.scheme;
    let dt = p.integrator.dt;
    let rows: Vec<PairRow> = contacts(p, bodies)
        .into_iter()
        .map(|c| row(c, p, dt, p.contact.clamp))
        .collect();
    let mut findings: Vec<Finding> = rows.iter().flat_map(|r| r.findings.clone()).collect();
    let mut verdict = rows.iter().map(|r| r.verdict).max().unwrap_or(Verdict::Ok);
    // A body moving more than its radius in one step.
    let mut travel = 0.0f64;
    if let Some((_, rb, vb)) = ball_of(p) {
        travel = travel.max(vb * dt / rb);
    }
    if let Some(ext) = bead_extremes(p, bodies) {
        let speed = rows
            .iter()
            .filter(|r| r.pair.starts_with("bead-"))
            .map(|r| r.approach_speed)
            .fold(0.0, f64::max);
        travel = travel.max(speed * dt / ext[0].1.min(ext[1].1));
    }
    if travel > 1.0 {
        verdict = Verdict::Unstable;
        findings.push(Finding {
            verdict: Verdict::Unstable,
            text: format!(
                "a body moves {travel:.2} of its radius in one step (dt = {dt:e} s): contacts would be skipped"
            ),
        });
    }
    let n_beads = match bodies {
        _ if p.probe.collision => 2,
        Some(b) => b.iter().filter(|b| b.material == Material::Bead).count(),
        None if !p.bodies.is_empty() => p.bodies.len(),
        None => p.bed.count,
    };
    let n = n_beads + usize::from(ball_of(p).is_some() && p.bodies.is_empty());
    let settle_dt = p.settle.dt.unwrap_or(dt);
    let settle_steps = if p.settle.enabled && n_beads > 0 && !p.probe.collision {
        p.settle.max_time / settle_dt
    } else {
        0.0
    };
    let max_steps = settle_steps + p.stop.max_time / dt;
    let too_long = (max_steps.is_nan() || max_steps > MAX_STEPS).then(|| {
        format!(
            "{max_steps:.3e} steps at most (integrator.dt = {dt:e} s, stop.max_time = {} s{}): more than {MAX_STEPS:e}",
            p.stop.max_time,
            if settle_steps > 0.0 {
                format!(", settle.max_time = {} s", p.settle.max_time)
            } else {
                String::new()
            }
        )
    });
    let stable_dt = rows
        .iter()
        .map(|r| r.limit_dt)
        .try_fold(f64::INFINITY, |m, l| l.map(|l| m.min(l)))
        .filter(|m| m.is_finite())
        .map(|m| round_down(SAFE_FRACTION * m));
    Preflight {
        profile: p.profile,
        scheme,
        dt,
        dense_factor: DENSE_FACTOR,
        rows,
        step_travel_fraction: travel,
        max_steps,
        bodies: n,
        est_seconds: max_steps * n as f64 / throughput.0,
        throughput: throughput.0,
        throughput_source: throughput.1.to_string(),
        stable_dt,
        too_long,
        verdict,
        findings,
    }
}

/// The time step that `integrator.dt_limit_fraction` asks for: that
/// fraction of the smallest stable dt over the scene's contacts.
pub fn dt_from_limit(p: &Params, fraction: f64) -> Option<f64> {
    contacts(p, None)
        .iter()
        .map(|c| {
            let o = Oscillator::new(c.kn, c.gamma, c.m_eff);
            let f = DENSE_FACTOR;
            limit_of(p, c, f * o.zeta()).map(|h| h / (f * o.omega0))
        })
        .try_fold(f64::INFINITY, |m, l| l.map(|l| m.min(l)))
        .filter(|m| m.is_finite())
        .map(|m| fraction * m)
}

/// Apply `integrator.dt_limit_fraction` (when set): the time step becomes
/// that fraction of the smallest stable dt of the scene's contacts; when
/// that is 20 or more steps per sample, it is rounded down to
/// `output.sample_every / k` for a whole k (a change of under 5%), so that
/// every sample falls on a step and runs at different steps share sample
/// times.
pub fn resolve_dt(p: &mut Params) -> Result<(), String> {
    let Some(f) = p.integrator.dt_limit_fraction else {
        return Ok(());
    };
    match dt_from_limit(p, f) {
        Some(dt) => {
            let every = p.output.sample_every;
            p.integrator.dt = if every / dt >= 20.0 {
                every / (every / dt).ceil()
            } else {
                dt
            };
            Ok(())
        }
        None => Err(format!(
            "the {} scheme has no stability limit for any contact of this scene, so no dt can be derived from it: set integrator.dt",
            scheme_name(p)
        )),
    }
}

/// Two significant digits, rounded down.
fn round_down(x: f64) -> f64 {
    if x <= 0.0 || !x.is_finite() {
        return x;
    }
    let e = x.log10().floor() - 1.0;
    let s = 10f64.powf(e);
    (x / s).floor() * s
}

impl fmt::Display for Preflight {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.profile == Profile::StudyCode {
            writeln!(
                f,
                "profile study-code: the study's Beeman variant (−1/3 a_prev, neighbours' old states), its walls and ball–bead law"
            )?;
        }
        writeln!(
            f,
            "scheme {} at dt = {:e} s; dense-packing factor {:.3} on ω0 and ζ",
            self.scheme.name(),
            self.dt,
            self.dense_factor
        )?;
        writeln!(
            f,
            "{:<34} {:>9} {:>9} {:>7} {:>6} {:>9} {:>7} {:>8} {:>8} {:>7} {:>7} {:>10}  verdict",
            "pair",
            "m_eff kg",
            "ω0 1/s",
            "ζ",
            "e",
            "t_c s",
            "steps",
            "v m/s",
            "ξmax/r",
            "ω·dt",
            "limit",
            "dt_max s"
        )?;
        for r in &self.rows {
            writeln!(
                f,
                "{:<34} {:>9.3e} {:>9.3e} {:>7.3} {:>6.3} {:>9.3e} {:>7.1} {:>8.2} {:>8.3} {:>7.3} {:>7} {:>10}  {}",
                r.pair,
                r.m_eff,
                r.omega0,
                r.zeta,
                r.restitution,
                r.contact_time,
                r.steps_per_contact,
                r.approach_speed,
                r.overlap_fraction,
                r.omega_dt,
                r.limit_omega_dt
                    .map_or("none".into(), |h| format!("{h:.3}")),
                r.limit_dt.map_or("-".into(), |d| format!("{d:.3e}")),
                r.verdict.name()
            )?;
        }
        if self.rows.iter().any(|r| r.rayleigh_time.is_some()) {
            writeln!(
                f,
                "Hertz: ω0, ζ and the limit at each contact's largest overlap (its stiffest); t_c and ξmax Hertz's at v, e the pair's ([pairs], else the materials' mixed)"
            )?;
            for r in &self.rows {
                if let Some(t) = r.rayleigh_time {
                    writeln!(
                        f,
                        "  {:<32} Rayleigh time {t:.3e} s: dt = {:.3} of it",
                        r.pair,
                        self.dt / t
                    )?;
                }
            }
        }
        if self.rows.iter().any(|r| r.tangential_omega0.is_some()) {
            writeln!(
                f,
                "Mindlin: the tangential mode √(3.5 k_t / m*) at the largest overlap; dt_max is the lower of the two modes' limits"
            )?;
            for r in &self.rows {
                if let Some(w) = r.tangential_omega0 {
                    writeln!(
                        f,
                        "  {:<32} ω_t {w:.3e} 1/s ({:.2} ω0), ω_t·dt = {:.3}",
                        r.pair,
                        w / r.omega0,
                        self.dense_factor * w * self.dt
                    )?;
                }
            }
        }
        writeln!(
            f,
            "largest travel per step: {:.3} of a radius; steps at most {:.3e} ({} bodies); estimated at most {} at {:.2e} particle-steps/s ({})",
            self.step_travel_fraction,
            self.max_steps,
            self.bodies,
            human_seconds(self.est_seconds),
            self.throughput,
            self.throughput_source
        )?;
        if let Some(d) = self.stable_dt {
            writeln!(
                f,
                "stable for every pair up to dt ≈ {d:.2e} s ({SAFE_FRACTION} of the smallest limit)"
            )?;
        }
        write!(f, "verdict: {}", self.verdict.name())?;
        for r in &self.findings {
            write!(f, "\n  - {}: {}", r.verdict.name(), r.text)?;
        }
        if let Some(t) = &self.too_long {
            write!(f, "\n  - too long: {t}")?;
        }
        Ok(())
    }
}

/// Seconds as a short human text.
pub fn human_seconds(s: f64) -> String {
    if !s.is_finite() {
        "forever".into()
    } else if s < 60.0 {
        format!("{s:.1} s")
    } else if s < 3600.0 {
        format!("{:.1} min", s / 60.0)
    } else if s < 86400.0 * 2.0 {
        format!("{:.1} h", s / 3600.0)
    } else if s < 86400.0 * 365.0 * 2.0 {
        format!("{:.0} days", s / 86400.0)
    } else {
        format!("{:.1e} years", s / (86400.0 * 365.25))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overlap_form_is_continuous_through_critical_damping() {
        let v = 1.0;
        let at = |z: f64| {
            // kn = 1, m = 1: γ = 2ζ
            max_overlap(&Oscillator::new(1.0, 2.0 * z, 1.0), v)
        };
        let (a, b, c) = (at(1.0 - 1e-6), at(1.0), at(1.0 + 1e-6));
        assert!((a - b).abs() < 1e-5 && (c - b).abs() < 1e-5, "{a} {b} {c}");
        // Undamped: v0 / ω0.
        assert!((at(1e-12) - 1.0).abs() < 1e-9);
    }

    #[test]
    fn the_paper_scene_is_stable_but_inaccurate_at_the_ball() {
        let p = Params::default();
        let f = preflight(&p, None, (1.5e7, "test"));
        assert_eq!(f.verdict, Verdict::Inaccurate, "{f}");
        assert!(f.rows.iter().all(|r| r.verdict != Verdict::Unstable), "{f}");
        assert!(
            f.rows
                .iter()
                .any(|r| r.pair.starts_with("ball-bead") && r.overlap_fraction > 0.1),
            "{f}"
        );
    }

    #[test]
    fn stiff_springs_at_the_paper_step_are_refused() {
        let mut p = Params::default();
        p.bead.kn = 5e9;
        let f = preflight(&p, None, (1.5e7, "test"));
        assert_eq!(f.verdict, Verdict::Unstable);
        let d = f.stable_dt.unwrap();
        p.integrator.dt = d;
        assert!(
            preflight(&p, None, (1.5e7, "test"))
                .rows
                .iter()
                .all(|r| r.omega_dt <= r.limit_omega_dt.unwrap()),
            "the suggested dt {d} is stable"
        );
    }

    #[test]
    fn a_tiny_step_is_too_long() {
        let mut p = Params::default();
        p.integrator.dt = 1e-30;
        let f = preflight(&p, None, (1.5e7, "test"));
        assert!(f.too_long.is_some());
    }
}
