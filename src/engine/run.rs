//! Phases and stop rules (SPEC §4): settle the bed, fire the ball, stop on the
//! first rule that fires, and say which one did.

use super::V3;
use super::bodies::BodyInit;
use super::generate::{BedError, generate_bed};
use super::observe::{Obs, Phase, Sample};
use super::snapshot::{Cursor, ShotStart, Snapshot, SnapshotError};
use super::study::{self, stop::StudyEnd, stop::StudyStop};
use super::world::{EnergyRaw, Model, World, bed_top_of};
use crate::scenario::params::{Material, Params, Profile};

pub use super::outcome::{
    EnergyBook, EnergyNote, EnergySummary, Instability, PhaseOutcome, PreparedBed, StopReason,
};
pub use super::sink::{Collect, Sink};

/// The energy guards of `p.stop` on one measured state (`book` has noted
/// it): the guard that fires and why, if any. Every reason ends with the
/// largest gain the phase has made.
fn energy_guard(
    p: &Params,
    n: &EnergyNote,
    o: &Obs,
    book: &EnergyBook,
) -> Option<(Instability, String)> {
    let st = &p.stop;
    let avail = n.available;
    let (cause, why) = if st.max_energy_gain.exceeded(n.gain_ratio) {
        (
            Instability::EnergyGain,
            format!(
                "the mechanical energy rose {:.4e} J above its start, {:.3} of the {avail:.4e} J available (stop.max_energy_gain = {}): energy made by the integration",
                n.gain_ratio * avail,
                n.gain_ratio,
                st.max_energy_gain
            ),
        )
    } else if st.max_dissipation.exceeded(n.dissipated_ratio) {
        (
            Instability::Dissipation,
            format!(
                "{:.4e} J dissipated, {:.3} times the {avail:.4e} J available (stop.max_dissipation = {}): energy made by the integration, then damped",
                o.dissipated_energy, n.dissipated_ratio, st.max_dissipation
            ),
        )
    } else if st.max_dissipation.exceeded(n.dashpot_ratio) {
        (
            Instability::Chatter,
            format!(
                "the pair dashpots, counted from their power, took {:.4e} J, {:.3} times the {avail:.4e} J available, while the contacts' work dissipated {:.4e} J (stop.max_dissipation = {}): the velocity they see chatters from step to step, a step past the contacts' stability limit",
                n.dashpot_ratio * avail,
                n.dashpot_ratio,
                o.dissipated_energy,
                st.max_dissipation
            ),
        )
    } else if st.max_energy_residual.exceeded(n.residual_ratio) {
        (
            Instability::Residual,
            format!(
                "energy residual {:.4e} J, {:.3} of the {avail:.4e} J available (stop.max_energy_residual = {}): energy made by the integration",
                o.energy_residual, n.residual_ratio, st.max_energy_residual
            ),
        )
    } else {
        return None;
    };
    let s = &book.summary;
    Some((
        cause,
        format!(
            "{why}; largest gain of the phase {:.4e} J, {:.3} of the available",
            s.max_gain_j, s.max_gain_ratio
        ),
    ))
}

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

fn steps_for(interval: f64, dt: f64) -> u64 {
    ((interval / dt).round() as u64).max(1)
}

/// Stop-rule constants of one phase.
struct Rules {
    min_time: f64,
    max_time: f64,
    ke_threshold: f64,
    delta_threshold: f64,
    window: u64,
    /// The study's stop rules, checked every step, replace the energy
    /// rules and the escape test (profile `study-code`).
    study: Option<StudyStop>,
}

impl Rules {
    fn of(
        min_time: f64,
        max_time: f64,
        ke_threshold: f64,
        delta_threshold: f64,
        window: u32,
    ) -> Self {
        Rules {
            min_time,
            max_time,
            ke_threshold,
            delta_threshold,
            window: window as u64,
            study: None,
        }
    }

    /// The rules of `profile`.
    fn under(mut self, profile: Profile) -> Self {
        if profile == Profile::StudyCode {
            self.study = Some(StudyStop::new(
                self.min_time,
                self.max_time,
                self.ke_threshold,
                self.window as u32,
            ));
        }
        self
    }
}

/// Run `w` until a stop rule fires; from `resume` (a snapshot's cursor,
/// with `w` restored from the same snapshot) instead of the phase's start
/// when given. `shot` is what a shot started from, for its snapshots.
#[allow(clippy::too_many_arguments)]
fn run_phase(
    w: &mut World,
    p: &Params,
    phase: Phase,
    mut rules: Rules,
    surface: Option<f64>,
    sink: &mut dyn Sink,
    resume: Option<Cursor>,
    shot: Option<&ShotStart>,
) -> PhaseOutcome {
    let dt = w.model.dt;
    let sample_every = steps_for(p.output.sample_every, dt);
    let frame_every = p.output.trajectory_every.map(|t| steps_for(t, dt));
    let max_steps = (rules.max_time / dt).round() as u64;
    let (mut book, mut ke_prev) = match resume {
        Some(c) => {
            // The study's window as it stood (its first check ran before
            // the snapshot).
            if let (Some(_), Some(st)) = (&rules.study, c.study) {
                rules.study = Some(st);
            }
            (c.book, c.ke_prev)
        }
        None => {
            let (book, first) = EnergyBook::open(w, surface);
            sink.sample(&Sample { phase, obs: first });
            if frame_every.is_some() {
                sink.frame(phase, w);
            }
            if let Some(r) = &mut rules.study {
                // The study checks before every step, the first state included.
                let _ = r.check(w.time, dt, study::kinetic_energy(w), false);
            }
            (book, first.kinetic_energy)
        }
    };
    let checkpoints = sink.checkpoints();
    let end = |w: &World, book: &EnergyBook, reason, detail: String| PhaseOutcome {
        phase,
        reason,
        time: w.time,
        steps: w.counters.steps,
        detail,
        cause: None,
        energy: book.summary,
    };
    let unstable =
        |w: &World, book: &EnergyBook, (cause, detail): (Instability, String)| PhaseOutcome {
            cause: Some(cause),
            ..end(w, book, StopReason::Unstable, detail)
        };
    // The runtime guards on the current state, which every other verdict
    // waits for: a non-finite state, an overlap too deep, energy made. A
    // phase that made energy ends unstable whatever else happened after
    // (a body thrown out of the box by it has not escaped).
    let guards = |book: &mut EnergyBook, o: &mut Obs, raw: &EnergyRaw| {
        if !o.kinetic_energy.is_finite() {
            return Some((Instability::NonFinite, "non-finite kinetic energy".into()));
        }
        if o.max_overlap_ratio > p.stop.max_overlap_ratio {
            return Some((
                Instability::Overlap,
                format!(
                    "overlap reached {:.3} of a diameter (stop.max_overlap_ratio = {})",
                    o.max_overlap_ratio, p.stop.max_overlap_ratio
                ),
            ));
        }
        let note = book.note(o, raw);
        if !o.energy_residual.is_finite() {
            return Some((Instability::NonFinite, "non-finite energy".into()));
        }
        energy_guard(p, &note, o, book)
    };
    loop {
        w.step();
        let s = w.counters.steps;
        // This step's observation, when it was sampled: the window's check
        // below reads the same state (a pass over every pair and body).
        let mut sampled = None;
        if s.is_multiple_of(sample_every) {
            // Runtime guards: a blowing-up state is flagged, never stored.
            let (mut o, raw) = w.observe_energy(surface);
            sampled = Some((o, raw));
            if !o.kinetic_energy.is_finite() {
                return unstable(
                    w,
                    &book,
                    (Instability::NonFinite, "non-finite kinetic energy".into()),
                );
            }
            let note = book.note(&mut o, &raw);
            if !o.energy_residual.is_finite() {
                return unstable(
                    w,
                    &book,
                    (Instability::NonFinite, "non-finite energy".into()),
                );
            }
            sink.sample(&Sample { phase, obs: o });
            if let Some(why) = energy_guard(p, &note, &o, &book) {
                return unstable(w, &book, why);
            }
        }
        if frame_every.is_some_and(|f| s.is_multiple_of(f)) {
            sink.frame(phase, w);
        }
        if let Some(r) = &mut rules.study {
            let ke = study::kinetic_energy(w);
            let out = w.escaped(p.container.escape_height);
            if let Some(why) = r.check(w.time, dt, ke, out.is_some()) {
                // The study's verdict stands only on a state the guards pass.
                let (mut o, raw) = w.observe_energy(surface);
                if let Some(g) = guards(&mut book, &mut o, &raw) {
                    return unstable(w, &book, g);
                }
                let (reason, detail) = match why {
                    StudyEnd::TimeLimit => (
                        StopReason::TimeLimit,
                        format!("reached {} s", rules.max_time),
                    ),
                    StudyEnd::Escaped => (StopReason::Escaped, out.unwrap_or_default()),
                    StudyEnd::Stagnant => (
                        StopReason::Stagnant,
                        format!(
                            "kinetic energy {ke:.3e} J within {} of the mean of the last {} steps' ({:.3e} J; the study's rule)",
                            rules.ke_threshold, rules.window, r.last_mean
                        ),
                    ),
                    StudyEnd::Settled => (
                        StopReason::Settled,
                        format!("kinetic energy {ke:.3e} J ≤ {}", rules.ke_threshold),
                    ),
                };
                if ke.is_finite() {
                    return end(w, &book, reason, detail);
                }
            }
        }
        let at_end = s >= max_steps;
        if s.is_multiple_of(rules.window) || at_end {
            sink.progress(phase, w.time);
            let (mut o, raw) = sampled.unwrap_or_else(|| w.observe_energy(surface));
            let ke = o.kinetic_energy;
            if let Some(g) = guards(&mut book, &mut o, &raw) {
                return unstable(w, &book, g);
            }
            // Under study-code its rules ran above, every step.
            if rules.study.is_none() {
                if let Some(what) = w.escaped(p.container.escape_height) {
                    return end(w, &book, StopReason::Escaped, what);
                }
                if w.time >= rules.min_time - 0.5 * dt {
                    if ke < rules.ke_threshold {
                        return end(
                            w,
                            &book,
                            StopReason::Settled,
                            format!("kinetic energy {ke:.3e} J < {}", rules.ke_threshold),
                        );
                    }
                    if (ke - ke_prev).abs() < rules.delta_threshold {
                        return end(
                            w,
                            &book,
                            StopReason::Stagnant,
                            format!(
                                "kinetic energy changed by {:.3e} J over {} steps",
                                (ke - ke_prev).abs(),
                                rules.window
                            ),
                        );
                    }
                }
                ke_prev = ke;
                if at_end {
                    return end(
                        w,
                        &book,
                        StopReason::TimeLimit,
                        format!("reached {} s", rules.max_time),
                    );
                }
            }
        }
        if checkpoints && sink.checkpoint_due(phase, w.counters.steps) {
            sink.checkpoint(&Snapshot {
                phase,
                world: w.snapshot(),
                cursor: Cursor {
                    ke_prev,
                    book,
                    study: rules.study.clone(),
                },
                shot: shot.cloned(),
            });
        }
    }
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
    let mut w = World::new(model, &bodies);
    let mut tee = Tee {
        inner: sink,
        kept: Vec::new(),
    };
    let s = &p.settle;
    let out = run_phase(
        &mut w,
        p,
        Phase::Settle,
        Rules::of(
            s.min_time,
            s.max_time,
            s.ke_threshold,
            s.delta_threshold,
            s.window_steps,
        )
        .under(p.profile),
        None,
        &mut tee,
        None,
        None,
    );
    let mut all = w.beads.to_init(Material::Bead);
    all.extend(w.large.to_init(Material::Ball));
    PreparedBed {
        bodies: all,
        samples: tee.kept,
        particle_steps: out.steps * w.len() as u64,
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
    let tops = bed_top_of(&bed.bodies);
    let mut w = if p.ball.enabled {
        let id = bed.bodies.iter().map(|b| b.id).max().unwrap_or(0) + 1;
        let mut all = bed.bodies.clone();
        all.push(ball_body(p, tops.map(|t| t.0), id));
        World::new(model, &all)
    } else {
        World::new(model, &bed.bodies)
    };
    let surface = tops.map(|t| t.1);
    let start = sink.checkpoints().then(|| ShotStart::of(bed, surface));
    let out = run_phase(
        &mut w,
        p,
        Phase::Shot,
        shot_rules(p),
        surface,
        sink,
        None,
        start.as_ref(),
    );
    (out, w)
}

fn shot_rules(p: &Params) -> Rules {
    let s = &p.stop;
    Rules::of(
        s.min_time,
        s.max_time,
        s.ke_threshold,
        s.delta_threshold,
        s.window_steps,
    )
    .under(p.profile)
}

fn settle_rules(p: &Params) -> Rules {
    let s = &p.settle;
    Rules::of(
        s.min_time,
        s.max_time,
        s.ke_threshold,
        s.delta_threshold,
        s.window_steps,
    )
    .under(p.profile)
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
            let out = run_phase(
                &mut w,
                p,
                Phase::Settle,
                settle_rules(p),
                None,
                sink,
                Some(snap.cursor),
                None,
            );
            let mut all = w.beads.to_init(Material::Bead);
            all.extend(w.large.to_init(Material::Ball));
            let prepared = PreparedBed {
                bodies: all,
                samples: Vec::new(),
                particle_steps: out.steps * w.len() as u64,
                outcome: Some(out),
                wall_time_s: t0.elapsed().as_secs_f64(),
            };
            let (outcome, w) = shoot(p, &prepared, sink);
            Ok((outcome, prepared, w))
        }
        Phase::Shot => {
            let start = snap
                .shot
                .ok_or_else(|| SnapshotError("a shot snapshot without the shot's start".into()))?;
            let mut w = World::restore(Model::from_params(p), &snap.world)?;
            let shot = run_phase(
                &mut w,
                p,
                Phase::Shot,
                shot_rules(p),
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
    let settle_failed = prepared
        .outcome
        .as_ref()
        .is_some_and(|o| matches!(o.reason, StopReason::Unstable | StopReason::Escaped));
    if settle_failed {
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
    let prepared = prepare_bed(p, bed, sink)?;
    let (outcome, w) = shoot(p, &prepared, sink);
    Ok((outcome, prepared, w))
}
