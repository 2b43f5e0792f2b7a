//! The `study-code` profile: the model as the study's own code computed it
//! (github.com/tdorado/ss-final, `CannonballForcesCalculator.kt`,
//! `BeemanIntegrator.kt`, `KineticEnergyAndTimeCutCondition.kt`), so that its
//! published figures can be reproduced and set beside the corrected model's.
//! SPEC §7 lists what it got wrong; each defect is a sub-model of its own,
//! chosen when the scene is assembled (`Model::from_params`,
//! `World::dispatch`), never a branch in the correct kernels:
//!
//! - walls ([`laws::StudyWall`]): F = n (k_n ξ + γ v_n) − k_t ξ t̂ with
//!   v_n = v·n: the dashpot's sign is flipped, so a wall feeds energy in
//!   (restitution exp(+β t_c) > 1);
//! - ball–bead: each body takes its own k_n, k_t, γ, and the ball's k_n and
//!   k_t are swapped (its `Particle` constructor took them in the other
//!   order): the force on the bead and the one on the ball differ
//!   ([`ball_bead_sides`]), no third law;
//! - no rotation; the paper's sign friction −k_t ξ t̂ (zero when v_t = 0);
//! - the study's Beeman variant ([`integrate::StudyBeeman`]): the position
//!   with −1/3 a_prev, and the force of the corrector evaluated on each
//!   body's predicted state against its neighbours' *old* states
//!   (`kernels`: a stale pass with both sides of every pair), two force
//!   evaluations per step; the start-up of a_prev: 0 for a body at rest,
//!   a backward estimate for a moving one;
//! - its stop rules ([`stop::StudyStop`]): stagnation when the kinetic
//!   energy is within the threshold of the mean of the last `window_steps`
//!   values, checked every step; escape when |x| or |y| exceeds 3 W;
//! - its bed generator ([`bed`]): the bead's bottom on a layer height that
//!   rises by a radius after more than 100 consecutive refusals of a 3-D
//!   overlap test (selectable in any scenario as `bed.generator = "study"`);
//! - its defaults (`Params::defaults_for`): dt = 5e-5 s, settle capped at
//!   0.7 s, the shot's window 1000 steps.
//!
//! Energy bookkeeping: the wall dashpot's power −γ v_n² is counted (as
//! negative dissipation: energy fed in); the elastic energy and the
//! dissipation of a ball–bead contact are the bead's side's (½ k_n ξ² and
//! its dashpot and friction), so `energy_residual` holds the work of the
//! unbalanced ball–bead forces and of the stale evaluation, besides the
//! integration error.

pub mod bed;
pub mod integrate;
mod kernels;
pub mod laws;
pub mod stop;

use super::bodies::Bodies;
use super::contact::PairCoef;
use super::needs::Needs;
use crate::scenario::Params;

/// What the profile stores: a_prev per body (its one history vector), the
/// contacts' work and dashpot count, the last step's displacement (its
/// corrector moves the position before the next step's work is counted);
/// no contact history, no rotation. Walls are the scene's.
pub const NEEDS: Needs = Needs {
    history: false,
    history_width: 0,
    rotation: false,
    dissipation: true,
    damped: true,
    walls: false,
    hist: 1,
    spin_hist: 0,
    last_step: true,
    telescoped: false,
};

/// Escape beyond this many box sides in x or y (the study's bounds check).
pub const ESCAPE_SIDES: f64 = 3.0;

/// What the study's code needs of the model beyond the shared one,
/// resolved once when the model is made (`Model::study`, `Some` under
/// `study-code` only).
#[derive(Debug, Clone, Copy)]
pub struct StudyCoef {
    /// The force on the ball of a ball–bead contact: the ball's own law
    /// (see [`ball_bead_sides`]).
    pub ball_own: PairCoef,
}

/// The coefficients of the two sides of a ball–bead contact under the
/// study's code: the force on the bead from the bead's own k_n, k_t, γ
/// (`bead.*`), the force on the ball from the ball's, with its k_n and k_t
/// swapped (k_n = `ball.kt`, k_t = `ball.kn`).
pub fn ball_bead_sides(p: &Params) -> (PairCoef, PairCoef) {
    let bead = PairCoef::from(p.bead.pair());
    let ball = PairCoef {
        kn: p.ball.kt,
        kt: p.ball.kn,
        gamma: p.ball.gamma,
        mu: p.ball.mu,
        mu_r: 0.0,
    };
    (bead, ball)
}

/// The study's bounds check of a box of side `side` (none without side
/// walls): the first bead or large body with |x| or |y| above 3 W (no check
/// in z, none at the floor), as a description.
pub fn escaped(beads: &Bodies, large: &Bodies, side: Option<f64>) -> Option<String> {
    let limit = ESCAPE_SIDES * side?;
    for (kind, b) in [("bead", beads), ("ball", large)] {
        for i in 0..b.len() {
            let p = b.x[i];
            if p.x.abs() > limit || p.y.abs() > limit || !p.iter().all(|c| c.is_finite()) {
                return Some(format!(
                    "{kind} {} left the bounds |x|, |y| ≤ {ESCAPE_SIDES} W = {limit} m at ({:.4}, {:.4}, {:.4}) m",
                    b.id[i], p.x, p.y, p.z
                ));
            }
        }
    }
    None
}

/// Total kinetic energy, beads then large bodies (the stop rule's reading).
pub fn kinetic_energy(beads: &Bodies, large: &Bodies) -> f64 {
    beads.kinetic_energy() + large.kinetic_energy()
}
