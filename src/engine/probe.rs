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
use super::contact::{Hertz, HertzImpact, HertzShape, Normal, Oscillator, PairCoef};
use super::draw::uniform;
use super::observe::Phase;
use super::outcome::{PhaseOutcome, StopReason};
use super::phase::{StopRule, Verdict, run_phase};
use super::sink::Sink;
use super::study::stop::StudyStop;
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

/// The probe's watch on the two beads, every step: the contact's start
/// and end (the gap interpolated linearly between steps), the end of the
/// force when clamped, and the largest overlap. It ends the phase when the
/// beads part, on that step (sampled); `stop.max_time` otherwise. The
/// runtime guards do not judge it: it measures the integration's error
/// wherever the step takes it.
struct CollisionWatch {
    c: PairCoef,
    hc: PairCoef,
    hertz: bool,
    clamp: bool,
    dt: f64,
    max_time: f64,
    g_prev: f64,
    f_prev: f64,
    t_start: Option<f64>,
    t_force_end: Option<f64>,
    t_end: Option<f64>,
    /// Overlaps of the last three steps, for the parabola at the peak.
    last3: [f64; 3],
    peak: (f64, bool),
    max_step: Option<f64>,
    vn_after: f64,
}

impl CollisionWatch {
    /// Gap between the surfaces, normal speed (positive apart) and the
    /// normal force of the current state.
    fn state(&self, w: &World) -> (f64, f64, f64) {
        let b = &w.beads;
        let d = b.x[1] - b.x[0];
        let r = d.norm();
        let n = d / r;
        let gap = r - b.radius[0] - b.radius[1];
        let vn = (b.v[1] - b.v[0]).dot(&n);
        // The normal force on bead 1 (n from bead 0 to 1): k_n ξ − γ v_n,
        // or Hertz's K ξ^{3/2} − G ξ^{1/4} v_n.
        let force = if self.hertz {
            let xi = (-gap).max(0.0);
            Hertz::elastic(&self.hc, xi) - Hertz::damping(&self.hc, xi, vn)
        } else {
            self.c.kn * (-gap) - self.c.gamma * vn
        };
        (gap, vn, force)
    }
}

impl StopRule for CollisionWatch {
    fn max_time(&self) -> f64 {
        self.max_time
    }
    fn window_steps(&self) -> u64 {
        u64::MAX
    }
    fn guarded(&self) -> bool {
        false
    }
    fn checkpointed(&self) -> bool {
        false
    }
    fn cursor(&self) -> (f64, Option<StudyStop>) {
        (f64::NAN, None)
    }
    fn first(&mut self, w: &World, _ke: f64) {
        let (g, _, f) = self.state(w);
        (self.g_prev, self.f_prev) = (g, f);
    }
    fn watch(&mut self, w: &World) -> bool {
        let (dt, t) = (self.dt, w.time);
        let (g, vn, f) = self.state(w);
        let (g_prev, f_prev) = (self.g_prev, self.f_prev);
        let frac = |a: f64, b: f64| a / (a - b);
        if self.t_start.is_none() && g_prev > 0.0 && g <= 0.0 {
            self.t_start = Some(t - dt + dt * frac(g_prev, g));
        }
        if self.t_start.is_some() && self.t_end.is_none() {
            let l = &mut self.last3;
            *l = [l[1], l[2], -g];
            if g < 0.0 {
                self.max_step = Some(self.max_step.map_or(-g, |m: f64| m.max(-g)));
            }
            // The overlap peaked one step ago: fit a parabola.
            if !self.peak.1 && l[0] < l[1] && l[1] >= l[2] && l[0] > 0.0 {
                let (a, b0, cc) = (l[0], l[1], l[2]);
                let den = a - 2.0 * b0 + cc;
                self.peak = (
                    if den != 0.0 {
                        b0 - (a - cc) * (a - cc) / (8.0 * den)
                    } else {
                        b0
                    },
                    true,
                );
            }
            if self.clamp && self.t_force_end.is_none() && g < 0.0 && f_prev > 0.0 && f <= 0.0 {
                self.t_force_end = Some(t - dt + dt * frac(f_prev, f));
            }
            if g_prev <= 0.0 && g > 0.0 {
                self.t_end = Some(t - dt + dt * frac(g_prev, g));
                self.vn_after = vn;
            }
        }
        (self.g_prev, self.f_prev) = (g, f);
        self.t_end.is_some()
    }
    fn every_step(&mut self, _w: &World) -> Option<Verdict> {
        self.t_end.map(|te| {
            (
                StopReason::Settled,
                format!("the collision ended at t = {te:.6e} s"),
            )
        })
    }
    fn window(&mut self, _w: &World, _ke: f64, at_end: bool) -> Option<Verdict> {
        at_end.then(|| {
            (
                StopReason::TimeLimit,
                format!("reached {} s", self.max_time),
            )
        })
    }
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
    let mut watch = CollisionWatch {
        c,
        hc,
        hertz,
        clamp,
        dt,
        max_time: p.stop.max_time,
        g_prev: f64::NAN,
        f_prev: f64::NAN,
        t_start: None,
        t_force_end: None,
        t_end: None,
        last3: [f64::NEG_INFINITY; 3],
        peak: (0.0, false),
        max_step: None,
        vn_after: 0.0,
    };
    let out = run_phase(&mut w, p, Phase::Shot, &mut watch, None, sink, None, None);
    let cw = &watch;
    let end = if clamp { cw.t_force_end } else { cw.t_end };
    let metrics = CollisionMetrics {
        offset: u,
        dt,
        speed: p.probe.speed,
        clamped: clamp,
        restitution: cw.t_end.map(|_| (cw.vn_after / p.probe.speed).abs()),
        restitution_exact: e_exact,
        contact_time: cw.t_start.zip(end).map(|(s, e)| e - s),
        contact_time_exact: tc_exact,
        max_overlap: if cw.peak.1 {
            Some(cw.peak.0)
        } else {
            cw.max_step
        },
        max_overlap_exact: ov_exact,
    };
    (out, metrics, w)
}
