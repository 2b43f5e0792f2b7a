//! Where a run reports what it sees: samples, frames, progress and
//! checkpoints.

use super::World;
use super::observe::{Phase, Sample};
use super::outcome::PreparedBed;
use super::snapshot::Snapshot;

/// Where a run reports what it sees. Every method has a default that ignores it.
pub trait Sink {
    fn sample(&mut self, _s: &Sample) {}
    /// A full-state frame (only when `output.trajectory_every` is set).
    fn frame(&mut self, _phase: Phase, _w: &World) {}
    /// Called at every stop-rule check.
    fn progress(&mut self, _phase: Phase, _t: f64) {}
    /// Whether this sink keeps checkpoints. Asked once per phase: when
    /// false (the default), the step loop never asks anything more.
    fn checkpoints(&self) -> bool {
        false
    }
    /// Asked after every step when [`Sink::checkpoints`]: take one now?
    /// (`steps`: the world's steps so far, in `phase`.)
    fn checkpoint_due(&mut self, _phase: Phase, _steps: u64) -> bool {
        false
    }
    /// A snapshot to keep: the run continues from it with [`resume`](super::run::resume).
    fn checkpoint(&mut self, _snap: &Snapshot) {}
    /// The bed a run settled (or was given, unsettled), once, before its
    /// shot (also when none follows). A sink that has kept what it needs
    /// of the bed's bodies returns true: the engine lets them go as soon as
    /// the shot's world holds them, and the prepared bed it returns has
    /// none. (False, the default: they are returned.)
    fn settled(&mut self, _bed: &PreparedBed) -> bool {
        false
    }
}

/// A sink that keeps samples in memory.
#[derive(Debug, Default)]
pub struct Collect {
    pub samples: Vec<Sample>,
}

impl Sink for Collect {
    fn sample(&mut self, s: &Sample) {
        self.samples.push(*s);
    }
}
