//! Numerical probes (`[probe]`): scenes built to measure the integration
//! against closed forms. `probe.collision` is the binary bead–bead collision
//! of SPEC §6: two beads meeting head-on in free space. Every step is
//! watched: the contact's start and end (linear interpolation of the gap
//! between steps), the end of the force when it is clamped (interpolation
//! of k_n ξ − γ v_n), and the largest overlap (a parabola through the three
//! steps around it), so that the measurement's own error is well below the
//! integration's.

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use serde::{Deserialize, Serialize};

use super::V3;
use super::bodies::BodyInit;
use super::contact::{Hertz, HertzImpact, HertzShape, Normal, Oscillator};
use super::generate::uniform;
use super::observe::{Phase, Sample};
use super::outcome::{EnergyBook, Instability, PhaseOutcome, StopReason};
use super::sink::Sink;
use super::world::{Model, Walls, World};
use crate::scenario::params::{Material, Normal as NormalKind, Params};

/// What a collision probe measured, next to the closed forms (SPEC §6).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CollisionMetrics {
    /// Where in a step the contact began: the seeded u of the initial gap.
    pub offset: f64,
    pub dt: f64,
    pub speed: f64,
    pub clamped: bool,
    /// Restitution |v_n after / v_n before| (none: the beads never parted).
    pub restitution: Option<f64>,
    pub restitution_exact: f64,
    /// Duration of the contact (unclamped: while the beads overlap; clamped:
    /// while the normal force pushes) [s].
    pub contact_time: Option<f64>,
    pub contact_time_exact: f64,
    /// Largest overlap [m] (a parabola through the three steps around the
    /// largest, or the largest step when the contact took fewer).
    pub max_overlap: Option<f64>,
    pub max_overlap_exact: f64,
}

impl CollisionMetrics {
    /// Relative errors: (restitution, contact time, largest overlap).
    pub fn errors(&self) -> (Option<f64>, Option<f64>, Option<f64>) {
        let rel = |a: Option<f64>, b: f64| a.map(|a| ((a - b) / b).abs());
        (
            rel(self.restitution, self.restitution_exact),
            rel(self.contact_time, self.contact_time_exact),
            rel(self.max_overlap, self.max_overlap_exact),
        )
    }
}

/// The two beads of the probe: diameter `bed.d_lo`, centred on the x axis,
/// surfaces `gap + u·speed·dt` apart, approaching at `speed`.
pub fn collision_bodies(p: &Params) -> (Vec<BodyInit>, f64) {
    let d = p.bed.d_lo;
    let m = p.bed.mass_of(d);
    let mut rng = ChaCha8Rng::seed_from_u64(p.seed);
    let u = uniform(&mut rng);
    let gap = p.probe.gap + u * p.probe.speed * p.integrator.dt;
    let half = 0.5 * (d + gap);
    let bead = |id, x: f64, v: f64| BodyInit {
        id,
        pos: V3::new(x, 0.0, 0.0),
        vel: V3::new(v, 0.0, 0.0),
        omega: V3::zeros(),
        radius: 0.5 * d,
        mass: m,
        material: Material::Bead,
    };
    let v = 0.5 * p.probe.speed;
    (vec![bead(1, -half, v), bead(2, half, -v)], u)
}

/// The probe's model: the scene's sub-models and bead–bead pair, in free
/// space (no gravity, no walls).
pub fn collision_model(p: &Params) -> Model {
    let mut m = Model::from_params(p);
    m.gravity = None;
    m.walls = Walls::new(None, false);
    m
}

/// Run the collision probe: step until the beads have separated (or
/// `stop.max_time`), emitting samples every `output.sample_every`.
pub fn collision(p: &Params, sink: &mut dyn Sink) -> (PhaseOutcome, CollisionMetrics, World) {
    let (bodies, u) = collision_bodies(p);
    let mut w = World::new(collision_model(p), &bodies);
    let dt = w.model.dt;
    let c = w.model.bead_bead;
    let clamp = w.model.clamp;
    let m_eff = 0.5 * bodies[0].mass;
    let o = Oscillator::new(c.kn, c.gamma, m_eff);
    let hertz = w.model.normal == NormalKind::Hertz;
    // Hertz: the contact's own K and G (R* = r/2, m* = m/2).
    let hc = Hertz::of_contact(&c, 0.5 * bodies[0].radius, m_eff);
    let (tc_exact, e_exact, ov_exact) = if hertz {
        let hi = HertzImpact { k: hc.kn, m_eff };
        let v = p.probe.speed;
        if c.gamma == 0.0 {
            // Undamped: the closed forms.
            (hi.contact_time(v), 1.0, hi.max_overlap(v))
        } else {
            // Damped: the reference solution of its dimensionless shape
            // (RK4 at 16 000 steps per contact), e the one requested.
            let (t, ov, e) = hi.damped(&HertzShape::of(c.gamma, clamp), v);
            (t, e, ov)
        }
    } else {
        let (t, e) = if clamp {
            o.clamped()
        } else {
            (o.contact_time(), o.restitution())
        };
        (t, e, super::preflight::max_overlap(&o, p.probe.speed))
    };
    let sample_every = ((p.output.sample_every / dt).round() as u64).max(1);
    let max_steps = (p.stop.max_time / dt).round() as u64;
    let (mut book, first) = EnergyBook::open(&w, None);
    sink.sample(&Sample {
        phase: Phase::Shot,
        obs: first,
    });
    // Gap between the surfaces, normal speed (positive apart) and the
    // normal force of the current state.
    let state = |w: &World| {
        let b = &w.beads;
        let d = b.x[1] - b.x[0];
        let r = d.norm();
        let n = d / r;
        let gap = r - b.radius[0] - b.radius[1];
        let vn = (b.v[1] - b.v[0]).dot(&n);
        // The normal force on bead 1 (n from bead 0 to 1): k_n ξ − γ v_n,
        // or Hertz's K ξ^{3/2} − G ξ^{1/4} v_n.
        let force = if hertz {
            let xi = (-gap).max(0.0);
            Hertz::elastic(&hc, xi) - Hertz::damping(&hc, xi, vn)
        } else {
            c.kn * (-gap) - c.gamma * vn
        };
        (gap, vn, force)
    };
    let (mut g_prev, _, mut f_prev) = state(&w);
    let mut t_start = None;
    let mut t_force_end = None;
    let mut t_end = None;
    // Overlaps of the last three steps, for the parabola at the peak.
    let mut last3 = [f64::NEG_INFINITY; 3];
    let mut peak = (0.0f64, false);
    let mut max_step = None::<f64>;
    let mut vn_after = 0.0;
    let mut reason = (
        StopReason::TimeLimit,
        format!("reached {} s", p.stop.max_time),
    );
    while w.counters.steps < max_steps {
        w.step();
        let s = w.counters.steps;
        let t = w.time;
        let (g, vn, f) = state(&w);
        let frac = |a: f64, b: f64| a / (a - b);
        if t_start.is_none() && g_prev > 0.0 && g <= 0.0 {
            t_start = Some(t - dt + dt * frac(g_prev, g));
        }
        if t_start.is_some() && t_end.is_none() {
            last3 = [last3[1], last3[2], -g];
            if g < 0.0 {
                max_step = Some(max_step.map_or(-g, |m: f64| m.max(-g)));
            }
            // The overlap peaked one step ago: fit a parabola.
            if !peak.1 && last3[0] < last3[1] && last3[1] >= last3[2] && last3[0] > 0.0 {
                let (a, b0, cc) = (last3[0], last3[1], last3[2]);
                let den = a - 2.0 * b0 + cc;
                peak = (
                    if den != 0.0 {
                        b0 - (a - cc) * (a - cc) / (8.0 * den)
                    } else {
                        b0
                    },
                    true,
                );
            }
            if clamp && t_force_end.is_none() && g < 0.0 && f_prev > 0.0 && f <= 0.0 {
                t_force_end = Some(t - dt + dt * frac(f_prev, f));
            }
            if g_prev <= 0.0 && g > 0.0 {
                t_end = Some(t - dt + dt * frac(g_prev, g));
                vn_after = vn;
            }
        }
        if s.is_multiple_of(sample_every) || t_end.is_some() {
            let (ob, _) = book.read(&w, None);
            if !ob.kinetic_energy.is_finite() {
                reason = (StopReason::Unstable, "non-finite kinetic energy".into());
                break;
            }
            sink.sample(&Sample {
                phase: Phase::Shot,
                obs: ob,
            });
        }
        if let Some(te) = t_end {
            reason = (
                StopReason::Settled,
                format!("the collision ended at t = {te:.6e} s"),
            );
            break;
        }
        g_prev = g;
        f_prev = f;
    }
    let end = if clamp { t_force_end } else { t_end };
    let metrics = CollisionMetrics {
        offset: u,
        dt,
        speed: p.probe.speed,
        clamped: clamp,
        restitution: t_end.map(|_| (vn_after / p.probe.speed).abs()),
        restitution_exact: e_exact,
        contact_time: t_start.zip(end).map(|(s, e)| e - s),
        contact_time_exact: tc_exact,
        max_overlap: if peak.1 { Some(peak.0) } else { max_step },
        max_overlap_exact: ov_exact,
    };
    let out = PhaseOutcome {
        phase: Phase::Shot,
        reason: reason.0,
        time: w.time,
        steps: w.counters.steps,
        cause: (reason.0 == StopReason::Unstable).then_some(Instability::NonFinite),
        detail: reason.1,
        energy: book.summary,
    };
    (out, metrics, w)
}
