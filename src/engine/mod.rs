//! The DEM engine: bodies, contact laws, neighbour search, integrators, stop
//! rules and observables. Nothing here knows about TOML, Polars or files: it
//! takes a resolved [`Params`](crate::scenario::Params) and initial bodies, and
//! reports samples to a [`Sink`].

pub mod bodies;
pub mod contact;
mod draw;
pub mod generate;
pub mod integrate;
mod kernels;
mod large;
pub mod model;
pub mod needs;
pub mod neighbor;
pub mod observe;
pub mod order;
pub mod outcome;
pub mod phase;
pub mod preflight;
pub mod probe;
pub mod run;
pub mod schedule;
pub mod sink;
pub mod snapshot;
pub mod study;
pub mod walls;
pub mod world;

pub use bodies::{Bodies, BodyInit};
pub use observe::{Obs, Phase, Sample};
pub use run::{
    EngineError, PhaseOutcome, RunOutcome, Sink, StopReason, prepare_bed, resume, settle_phase,
    shoot, shot_phase, simulate,
};
pub use snapshot::{Snapshot, SnapshotError};
pub use world::World;

/// The vector type of the engine.
pub type V3 = nalgebra::Vector3<f64>;
