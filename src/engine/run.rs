//! A run's phases (SPEC §4): make or take the bed, settle it, fire the
//! ball, each phase run by `phase::run_phase` under the profile's rules;
//! continue a run from a checkpoint.

use super::V3;
use super::bodies::BodyInit;
use super::generate::{BedError, generate_bed};
use super::observe::{Phase, Sample};
use super::phase::run_profile;
use super::snapshot::{ShotStart, Snapshot, SnapshotError};
use super::world::{Model, World, bed_top_of};
use crate::scenario::params::{Material, Params};

pub use super::outcome::{
    EnergyBook, EnergyNote, EnergySummary, Instability, PhaseOutcome, PreparedBed, StopReason,
};
pub use super::sink::{Collect, Sink};

/// The outcome of a whole run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunOutcome {
    pub settle: Option<PhaseOutcome>,
    pub shot: Option<PhaseOutcome>,
    /// Body-steps advanced, all phases.
    pub particle_steps: u64,
    /// What a collision probe measured (`probe.collision`).
    pub collision: Option<super::probe::CollisionMetrics>,
}

/// Errors of the engine.
#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    #[error(transparent)]
    Bed(#[from] BedError),
    #[error("the scene has no bodies")]
    Empty,
    #[error(transparent)]
    Snapshot(#[from] SnapshotError),
}

/// The initial bodies of a run: explicit `[[bodies]]`, a bed given by the
/// caller (read from a file), or a generated bed.
pub fn initial_bodies(
    p: &Params,
    bed: Option<Vec<BodyInit>>,
) -> Result<Vec<BodyInit>, EngineError> {
    if !p.bodies.is_empty() {
        return Ok(p
            .bodies
            .iter()
            .enumerate()
            .map(|(k, b)| BodyInit {
                id: k as u32 + 1,
                pos: V3::from(b.pos),
                vel: V3::from(b.vel),
                omega: V3::zeros(),
                radius: 0.5 * b.diameter,
                mass: b.mass,
                material: b.material,
            })
            .collect());
    }
    match bed {
        Some(b) => Ok(b),
        None => Ok(generate_bed(p, p.seed)?),
    }
}

/// Phase 1: settle the bed of `p` (SPEC §4).
pub fn settle_phase(p: &Params, bodies: Vec<BodyInit>, sink: &mut dyn Sink) -> PreparedBed {
    let t0 = std::time::Instant::now();
    let model = Model::for_settle(p);
    let beads = bodies
        .iter()
        .filter(|b| b.material == Material::Bead)
        .count();
    if !p.settle.enabled || beads == 0 {
        return PreparedBed {
            bodies,
            samples: Vec::new(),
            outcome: None,
            particle_steps: 0,
            wall_time_s: 0.0,
        };
    }
    // The world takes the bodies (a copy per bead of ~100 B, alive through
    // the whole settle otherwise, or beside the world as it is made).
    let mut w = World::with_owned(model, bodies, None);
    let mut tee = Tee {
        inner: sink,
        kept: Vec::new(),
    };
    let out = run_profile(&mut w, p, Phase::Settle, None, &mut tee, None, None);
    let particle_steps = out.steps * w.len() as u64;
    PreparedBed {
        bodies: w.into_bodies(),
        samples: tee.kept,
        particle_steps,
        outcome: Some(out),
        wall_time_s: t0.elapsed().as_secs_f64(),
    }
}

struct Tee<'a> {
    inner: &'a mut dyn Sink,
    kept: Vec<Sample>,
}

impl Sink for Tee<'_> {
    fn sample(&mut self, s: &Sample) {
        self.kept.push(*s);
        self.inner.sample(s);
    }
    fn frame(&mut self, phase: Phase, w: &World) {
        self.inner.frame(phase, w);
    }
    fn progress(&mut self, phase: Phase, t: f64) {
        self.inner.progress(phase, t);
    }
    fn checkpoints(&self) -> bool {
        self.inner.checkpoints()
    }
    fn checkpoint_due(&mut self, phase: Phase, steps: u64) -> bool {
        self.inner.checkpoint_due(phase, steps)
    }
    fn checkpoint(&mut self, snap: &Snapshot) {
        self.inner.checkpoint(snap);
    }
}

/// Generate (or take) and settle the bed of `p`.
pub fn prepare_bed(
    p: &Params,
    bed: Option<Vec<BodyInit>>,
    sink: &mut dyn Sink,
) -> Result<PreparedBed, EngineError> {
    let bodies = initial_bodies(p, bed)?;
    if bodies.is_empty() && !p.ball.enabled {
        return Err(EngineError::Empty);
    }
    Ok(settle_phase(p, bodies, sink))
}

/// Where the ball starts and how it moves (SPEC §1).
pub fn ball_body(p: &Params, bed_top_centre: Option<f64>, id: u32) -> BodyInit {
    let b = &p.ball;
    let r = 0.5 * b.diameter;
    let ztop = bed_top_centre.unwrap_or(0.0);
    let th = b.angle.to_radians();
    let w = p.container.side;
    BodyInit {
        id,
        pos: V3::new(0.5 * w, 0.5 * w, ztop + b.gap + r),
        vel: V3::new(0.0, -th.cos(), -th.sin()) * b.speed,
        omega: V3::zeros(),
        radius: r,
        mass: b.mass,
        material: Material::Ball,
    }
}

/// Phase 2: add the ball to the prepared bed and run until a stop rule fires.
/// Returns the final world too (for the final bed file).
pub fn shot_phase(p: &Params, bed: &PreparedBed, sink: &mut dyn Sink) -> (PhaseOutcome, World) {
    let model = Model::from_params(p);
    // One world, made with the ball in it (a world of the bed alone, then
    // remade with the ball, held two worlds at once and built its list
    // twice).
    let (ball, surface) = ball_of(p, &bed.bodies);
    let mut w = World::with(model, &bed.bodies, ball.as_ref());
    let start = sink.checkpoints().then(|| ShotStart::of(bed, surface));
    let out = run_profile(&mut w, p, Phase::Shot, surface, sink, None, start.as_ref());
    (out, w)
}

/// [`shot_phase`] of a bed whose bodies go once the shot's world holds
/// them (`bed.bodies` is left empty).
fn shot_phase_owned(
    p: &Params,
    bed: &mut PreparedBed,
    sink: &mut dyn Sink,
) -> (PhaseOutcome, World) {
    let model = Model::from_params(p);
    let (ball, surface) = ball_of(p, &bed.bodies);
    let start = sink.checkpoints().then(|| ShotStart::of(bed, surface));
    let bodies = std::mem::take(&mut bed.bodies);
    let mut w = World::with_owned(model, bodies, ball.as_ref());
    let out = run_profile(&mut w, p, Phase::Shot, surface, sink, None, start.as_ref());
    (out, w)
}

/// The ball of the shot on `bed` (none when it is off), and the bed's
/// surface (its highest bead's top).
fn ball_of(p: &Params, bed: &[BodyInit]) -> (Option<BodyInit>, Option<f64>) {
    let tops = bed_top_of(bed);
    let ball = p.ball.enabled.then(|| {
        let id = bed.iter().map(|b| b.id).max().unwrap_or(0) + 1;
        ball_body(p, tops.map(|t| t.0), id)
    });
    (ball, tops.map(|t| t.1))
}

/// Continue a run of `p` from a snapshot its sink was given: the rest of
/// the phase the snapshot is of, then the shot when that was the settle.
/// The samples and frames the sink hears are those the uninterrupted run
/// would have sent after the snapshot, bit for bit. The prepared bed
/// returned has no settle samples (they came before the snapshot).
pub fn resume(
    p: &Params,
    snap: Snapshot,
    sink: &mut dyn Sink,
) -> Result<(RunOutcome, PreparedBed, World), EngineError> {
    match snap.phase {
        Phase::Settle => {
            let t0 = std::time::Instant::now();
            let mut w = World::restore(Model::for_settle(p), &snap.world)?;
            let out = run_profile(
                &mut w,
                p,
                Phase::Settle,
                None,
                sink,
                Some(snap.cursor),
                None,
            );
            let particle_steps = out.steps * w.len() as u64;
            let mut prepared = PreparedBed {
                bodies: w.into_bodies(),
                samples: Vec::new(),
                particle_steps,
                outcome: Some(out),
                wall_time_s: t0.elapsed().as_secs_f64(),
            };
            let (outcome, w) = shoot_own(p, &mut prepared, sink);
            Ok((outcome, prepared, w))
        }
        Phase::Shot => {
            let start = snap
                .shot
                .ok_or_else(|| SnapshotError("a shot snapshot without the shot's start".into()))?;
            let mut w = World::restore(Model::from_params(p), &snap.world)?;
            let shot = run_profile(
                &mut w,
                p,
                Phase::Shot,
                start.surface,
                sink,
                Some(snap.cursor),
                Some(&start),
            );
            let prepared = start.prepared();
            let particle_steps = prepared.particle_steps + shot.steps * w.len() as u64;
            Ok((
                RunOutcome {
                    settle: prepared.outcome.clone(),
                    shot: Some(shot),
                    particle_steps,
                    collision: None,
                },
                prepared,
                w,
            ))
        }
    }
}

/// The shot of an already prepared bed (skipped when the settle phase
/// itself ended unstable or escaped). Returns the outcome and the final world.
pub fn shoot(p: &Params, prepared: &PreparedBed, sink: &mut dyn Sink) -> (RunOutcome, World) {
    if settle_failed(prepared) {
        let w = World::new(Model::from_params(p), &prepared.bodies);
        return (
            RunOutcome {
                settle: prepared.outcome.clone(),
                shot: None,
                particle_steps: prepared.particle_steps,
                collision: None,
            },
            w,
        );
    }
    let (shot, w) = shot_phase(p, prepared, sink);
    shot_outcome(prepared, shot, w)
}

/// The run's outcome: the settle's, then the shot on `w`.
fn shot_outcome(prepared: &PreparedBed, shot: PhaseOutcome, w: World) -> (RunOutcome, World) {
    let ps = prepared.particle_steps + shot.steps * w.len() as u64;
    (
        RunOutcome {
            settle: prepared.outcome.clone(),
            shot: Some(shot),
            particle_steps: ps,
            collision: None,
        },
        w,
    )
}

/// A settle that went unstable or lost a bead: no shot follows.
fn settle_failed(prepared: &PreparedBed) -> bool {
    prepared
        .outcome
        .as_ref()
        .is_some_and(|o| matches!(o.reason, StopReason::Unstable | StopReason::Escaped))
}

/// [`shoot`] of a bed this run made: the sink hears of it first
/// ([`Sink::settled`]), and where it has kept what it needs, the bed's
/// bodies go once the shot's world holds them (`prepared.bodies` is then
/// empty): a bed and its shot's world are never held at once.
fn shoot_own(p: &Params, prepared: &mut PreparedBed, sink: &mut dyn Sink) -> (RunOutcome, World) {
    if !sink.settled(prepared) || settle_failed(prepared) {
        return shoot(p, prepared, sink);
    }
    let (shot, w) = shot_phase_owned(p, prepared, sink);
    shot_outcome(prepared, shot, w)
}

/// A whole run: bed, settle, shot. Returns the outcome, the prepared bed and
/// the final world.
pub fn simulate(
    p: &Params,
    bed: Option<Vec<BodyInit>>,
    sink: &mut dyn Sink,
) -> Result<(RunOutcome, PreparedBed, World), EngineError> {
    if p.probe.collision {
        let (shot, m, w) = super::probe::collision(p, sink);
        let prepared = PreparedBed {
            bodies: super::probe::collision_bodies(p).0,
            samples: Vec::new(),
            outcome: None,
            particle_steps: 0,
            wall_time_s: 0.0,
        };
        let outcome = RunOutcome {
            settle: None,
            particle_steps: shot.steps * w.len() as u64,
            shot: Some(shot),
            collision: Some(m),
        };
        return Ok((outcome, prepared, w));
    }
    let mut prepared = prepare_bed(p, bed, sink)?;
    let (outcome, w) = shoot_own(p, &mut prepared, sink);
    Ok((outcome, prepared, w))
}
