//! What a scene's sub-models declare they need stored, read from their
//! traits: the world sizes every buffer from it, and a scene that does not
//! use a feature carries none of its state.

use super::bodies::Layout;
use super::contact::Tangential;
use super::integrate::Scheme;

/// What the chosen sub-models declare they need, read from their traits
/// (the same constants the kernels test before touching a buffer).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Needs {
    /// Per-contact tangential history (`Tangential::HISTORY`).
    pub history: bool,
    /// History vectors per contact (`Tangential::HW`: the shear spring,
    /// and a rolling spring's); 0 without history.
    pub history_width: usize,
    /// Angular velocities and torques (`Tangential::ROTATION`).
    pub rotation: bool,
    /// Some contact dissipates (a dashpot, or `Tangential::DISSIPATES`):
    /// the energy book counts the contacts' work.
    pub dissipation: bool,
    /// Some pair has a dashpot: its count of its own.
    pub damped: bool,
    /// The scene has walls (their work is counted apart when dissipating).
    pub walls: bool,
    /// Integrator history per body (`Scheme::HIST`, `Scheme::SPIN_HIST`).
    pub hist: usize,
    pub spin_hist: usize,
    /// The scheme overwrites the position the work needs before the work
    /// is counted: keep the last step's displacement (the study's scheme).
    pub last_step: bool,
    /// The beads' contact work is summed telescoped, ½ F(t)·(x(t+dt) −
    /// x(t−dt)) per step, and its open end taken off where it is read
    /// (schemes that do not correct positions; see the gather pass).
    pub telescoped: bool,
}

impl Needs {
    pub fn of<T: Tangential, S: Scheme>(damped: bool, walls: bool) -> Self {
        Needs {
            history: T::HISTORY,
            history_width: if T::HISTORY { T::HW } else { 0 },
            rotation: T::ROTATION,
            dissipation: damped || T::DISSIPATES,
            damped,
            walls,
            hist: S::HIST,
            spin_hist: if T::ROTATION { S::SPIN_HIST } else { 0 },
            last_step: false,
            telescoped: (damped || T::DISSIPATES) && !S::CORRECTS_X,
        }
    }
    pub(super) fn layout(&self) -> Layout {
        Layout {
            rotation: self.rotation,
            hist: self.hist,
            spin_hist: self.spin_hist,
            dissipation: self.dissipation,
            damped: self.damped,
            walls: self.walls,
            wall_last: self.walls,
            last_step: self.last_step,
        }
    }
}
