//! Bodies as structure-of-arrays.

use std::borrow::Borrow;

use super::V3;
use crate::scenario::params::Material;

/// The initial state of one body, as generated, read from a file or given in
/// a scenario.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyInit {
    /// Stable identifier, written to bed files.
    pub id: u32,
    pub pos: V3,
    pub vel: V3,
    /// Angular velocity [rad/s] (used by the "coulomb" model only).
    pub omega: V3,
    pub radius: f64,
    pub mass: f64,
    pub material: Material,
}

/// What the chosen sub-models need stored per body; the buffers of
/// [`Bodies`] are sized from it and nothing else.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Layout {
    /// The contact model rotates: angular velocities, accelerations, inertia.
    pub rotation: bool,
    /// History vectors per body of the integrator (translation).
    pub hist: usize,
    /// History vectors per body of the integrator (spin, when rotating).
    pub spin_hist: usize,
    /// Some contact dissipates: the per-body work of the contact forces
    /// (the energy book's exact dissipation, see `World::energy_raw`).
    pub dissipation: bool,
    /// Some pair has a dashpot: the per-body dashpot count.
    pub damped: bool,
    /// Dissipating with walls: the per-body wall work and last wall force
    /// (and torque, when rotating).
    pub walls: bool,
    /// With `walls`: the last wall force (and torque) stored per body. The
    /// world keeps the beads' with their wall slots instead (beads near a
    /// wall only), except under the study's kernels, which test every bead.
    pub wall_last: bool,
    /// The last step's displacement (the study's scheme, whose corrector
    /// overwrites the position the work needs).
    pub last_step: bool,
}

/// A set of bodies of one kind (the beads, or the large bodies), one array per
/// field. Buffers a scene does not need are empty (see [`Layout`]).
#[derive(Debug, Clone, Default)]
pub struct Bodies {
    pub id: Vec<u32>,
    /// Position at the current time.
    pub x: Vec<V3>,
    /// Predicted position for the next step (double buffer of `x`: the fused
    /// corrector of one step writes the predictor of the next here).
    pub xn: Vec<V3>,
    /// Velocity at the current time.
    pub v: Vec<V3>,
    /// Velocity the forces are evaluated with (the scheme's predicted
    /// velocity: see `engine::integrate`).
    pub vp: Vec<V3>,
    /// Acceleration at the current time.
    pub a: Vec<V3>,
    /// The integrator's own history, `layout.hist` vectors per body.
    pub hist: Vec<V3>,
    pub radius: Vec<f64>,
    pub mass: Vec<f64>,
    pub inv_mass: Vec<f64>,
    /// Angular velocity, its force-evaluation copy, angular acceleration.
    pub w: Vec<V3>,
    pub wp: Vec<V3>,
    pub alpha: Vec<V3>,
    /// The integrator's spin history, `layout.spin_hist` vectors per body.
    pub spin_hist: Vec<V3>,
    /// 1 / (2/5 m R²).
    pub inv_inertia: Vec<f64>,
    /// Work done on this body by every contact force since the world was
    /// made [J], translation and spin, summed step by step with the
    /// trapezoidal rule on the displacement the scheme took: ½ (F(t − dt) +
    /// F(t))·(x(t) − x(t − dt)) (see `World::energy_raw`). Empty when
    /// nothing dissipates.
    pub work: Vec<f64>,
    /// Energy the dashpots (and a clamp) of the pair contacts this body
    /// owns have taken, counted from their power [J]; empty when no pair
    /// is damped.
    pub dashpot: Vec<f64>,
    /// Work of the walls' forces alone on this body [J], and the last
    /// wall force and torque (the trapezoid's older end). Empty unless the
    /// scene dissipates and has walls (the last force and torque: unless
    /// `layout.wall_last`).
    pub wall_work: Vec<f64>,
    pub wall_f: Vec<V3>,
    pub wall_t: Vec<V3>,
    /// The last step's displacement x(t) − x(t − dt) (`layout.last_step`).
    pub last_step: Vec<V3>,
    pub layout: Layout,
}

impl Bodies {
    /// The bodies of `init` (the bodies themselves or references to them:
    /// a world made in another order than the given one sorts references,
    /// not copies of the bed), in its order.
    pub fn new<B: Borrow<BodyInit>>(init: &[B], layout: Layout) -> Self {
        let n = init.len();
        let init = || init.iter().map(|b| b.borrow());
        let mut b = Bodies {
            id: init().map(|b| b.id).collect(),
            x: init().map(|b| b.pos).collect(),
            xn: init().map(|b| b.pos).collect(),
            v: init().map(|b| b.vel).collect(),
            vp: init().map(|b| b.vel).collect(),
            a: vec![V3::zeros(); n],
            hist: vec![V3::zeros(); n * layout.hist],
            radius: init().map(|b| b.radius).collect(),
            mass: init().map(|b| b.mass).collect(),
            inv_mass: init().map(|b| 1.0 / b.mass).collect(),
            layout,
            ..Default::default()
        };
        if layout.rotation {
            b.w = init().map(|b| b.omega).collect();
            b.wp = b.w.clone();
            b.alpha = vec![V3::zeros(); n];
            b.spin_hist = vec![V3::zeros(); n * layout.spin_hist];
            b.inv_inertia = init()
                .map(|b| 1.0 / (0.4 * b.mass * b.radius * b.radius))
                .collect();
        }
        if layout.dissipation {
            b.work = vec![0.0; n];
            if layout.walls {
                b.wall_work = vec![0.0; n];
                if layout.wall_last {
                    b.wall_f = vec![V3::zeros(); n];
                    if layout.rotation {
                        b.wall_t = vec![V3::zeros(); n];
                    }
                }
            }
        }
        if layout.damped {
            b.dashpot = vec![0.0; n];
        }
        if layout.last_step {
            b.last_step = vec![V3::zeros(); n];
        }
        b
    }

    pub fn len(&self) -> usize {
        self.x.len()
    }

    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    pub fn rotates(&self) -> bool {
        !self.w.is_empty()
    }

    /// Back to plain initial states (positions, velocities, spins).
    pub fn to_init(&self, material: Material) -> Vec<BodyInit> {
        self.inits(material).collect()
    }

    /// [`Bodies::to_init`] made one at a time.
    pub fn inits(&self, material: Material) -> impl Iterator<Item = BodyInit> + Clone + '_ {
        (0..self.len()).map(move |i| BodyInit {
            id: self.id[i],
            pos: self.x[i],
            vel: self.v[i],
            omega: if self.rotates() {
                self.w[i]
            } else {
                V3::zeros()
            },
            radius: self.radius[i],
            mass: self.mass[i],
            material,
        })
    }

    /// Σ of one per-body energy buffer, in index order.
    pub fn total(v: &[f64]) -> f64 {
        v.iter().sum()
    }

    /// Kinetic energy, translational plus rotational [J], summed in index order.
    pub fn kinetic_energy(&self) -> f64 {
        let mut e = 0.0;
        for i in 0..self.len() {
            e += 0.5 * self.mass[i] * self.v[i].norm_squared();
        }
        if self.rotates() {
            for i in 0..self.len() {
                e += 0.5 / self.inv_inertia[i] * self.w[i].norm_squared();
            }
        }
        e
    }
}
