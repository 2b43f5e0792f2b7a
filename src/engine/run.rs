//! Phases and stop rules (SPEC §4): settle the bed, fire the ball, stop on the
//! first rule that fires, and say which one did.

use super::V3;
use super::bodies::BodyInit;
use super::generate::{BedError, generate_bed};
use super::observe::{Obs, Phase, Sample};
use super::snapshot::{Cursor, ShotStart, Snapshot, SnapshotError};
use super::study::{self, stop::StudyEnd, stop::StudyStop};
use super::world::{Model, World};
use crate::scenario::params::{Material, Params, Profile};

/// Why a phase ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// Kinetic energy below the threshold.
    Settled,
    /// Kinetic energy changed less than the threshold over one window.
    Stagnant,
    /// A body left the box.
    Escaped,
    /// The phase hit its maximum time.
    TimeLimit,
    /// The runtime guard fired (non-finite state or overlap too large).
    Unstable,
}

impl StopReason {
    pub fn name(self) -> &'static str {
        match self {
            StopReason::Settled => "settled",
            StopReason::Stagnant => "stagnant",
            StopReason::Escaped => "escaped",
            StopReason::TimeLimit => "time_limit",
            StopReason::Unstable => "unstable",
        }
    }
}

/// How one phase ended.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PhaseOutcome {
    pub phase: Phase,
    pub reason: StopReason,
    /// Phase time when the rule fired [s].
    pub time: f64,
    pub steps: u64,
    /// Human-readable detail (which body escaped, which guard fired).
    pub detail: String,
    /// Largest |energy residual| seen in the phase [J], and as a fraction
    /// of the energy in play (see [`EnergyBook`]).
    #[serde(default)]
    pub max_energy_residual: f64,
    #[serde(default)]
    pub max_energy_residual_ratio: f64,
    /// Largest rise of the mechanical energy above its start, as a
    /// fraction of the energy in play (see [`EnergyBook`]).
    #[serde(default)]
    pub max_energy_gain_ratio: f64,
}

/// The energy balance of a phase: the residual of every observed state
/// against the first (kinetic + potential + elastic + dissipated − the
/// same at the start), and the energy in play it is measured against: the
/// largest kinetic + elastic energy seen plus the largest change of
/// potential energy seen (what physically moved, independent of how the
/// dissipation is counted; the ratio can exceed 1 when the count is off).
///
/// The residual is the run's a-posteriori error measure; it holds the
/// integration error and the error of the dissipation's quadrature (the
/// dashpot's and friction's power, counted at the velocity the forces see).
/// The second quantity, the *gain*, is by how much the mechanical energy
/// (kinetic + potential + elastic) has risen above its start: dissipation
/// only ever lowers it, so a gain is energy the integration has made from
/// nothing, whatever the dissipation's quadrature. A blow-up drives it up.
#[derive(Debug, Clone, Copy, serde::Serialize, serde::Deserialize)]
pub struct EnergyBook {
    e0: f64,
    pe0: f64,
    max_ke_el: f64,
    max_dpe: f64,
    /// Largest |residual| [J] and as a fraction of the energy in play.
    pub max_abs: f64,
    pub max_ratio: f64,
    /// Largest gain as a fraction of the energy in play.
    pub max_gain_ratio: f64,
}

/// What [`EnergyBook::note`] measured of one state.
#[derive(Debug, Clone, Copy)]
pub struct EnergyNote {
    /// |residual| / energy in play.
    pub residual_ratio: f64,
    /// (mechanical energy − its start) / energy in play (≤ 0 unless energy
    /// was made).
    pub gain_ratio: f64,
}

impl EnergyBook {
    pub fn new(first: &Obs) -> Self {
        EnergyBook {
            e0: first.total_energy(),
            pe0: first.potential_energy,
            max_ke_el: 0.0,
            max_dpe: 0.0,
            max_abs: 0.0,
            max_ratio: 0.0,
            max_gain_ratio: 0.0,
        }
    }
    /// Set `o.energy_residual` and measure it.
    pub fn note(&mut self, o: &mut Obs) -> EnergyNote {
        o.energy_residual = o.total_energy() - self.e0;
        self.max_ke_el = self.max_ke_el.max(o.kinetic_energy + o.elastic_energy);
        self.max_dpe = self.max_dpe.max((o.potential_energy - self.pe0).abs());
        let scale = self.max_ke_el + self.max_dpe;
        let of = |x: f64| if x == 0.0 { 0.0 } else { x / scale };
        let r = o.energy_residual.abs();
        let n = EnergyNote {
            residual_ratio: of(r),
            gain_ratio: of(o.energy_residual - o.dissipated_energy),
        };
        self.max_abs = self.max_abs.max(r);
        self.max_ratio = self.max_ratio.max(n.residual_ratio);
        self.max_gain_ratio = self.max_gain_ratio.max(n.gain_ratio);
        n
    }
}

/// The energy guards of `p.stop` on one measured state: the reason to stop
/// the run as unstable, if any.
fn energy_guard(p: &Params, n: &EnergyNote, o: &Obs) -> Option<String> {
    if let Some(gain) = p.stop.max_energy_gain
        && (n.gain_ratio.is_nan() || n.gain_ratio > gain)
    {
        return Some(format!(
            "the mechanical energy rose by {:.3} of the energy in play above its start (stop.max_energy_gain = {gain}): energy made by the integration",
            n.gain_ratio
        ));
    }
    let tol = p.stop.max_energy_residual;
    if n.residual_ratio.is_nan() || n.residual_ratio > tol {
        return Some(format!(
            "energy residual {:.3e} J, {:.3} of the energy in play (stop.max_energy_residual = {tol})",
            o.energy_residual, n.residual_ratio
        ));
    }
    None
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
    fn checkpoint_due(&mut self) -> bool {
        false
    }
    /// A snapshot to keep: the run continues from it with [`resume`].
    fn checkpoint(&mut self, _snap: &Snapshot) {}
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
            let mut first = w.observe(surface);
            let mut book = EnergyBook::new(&first);
            book.note(&mut first);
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
        max_energy_residual: book.max_abs,
        max_energy_residual_ratio: book.max_ratio,
        max_energy_gain_ratio: book.max_gain_ratio,
    };
    loop {
        w.step();
        let s = w.counters.steps;
        if s.is_multiple_of(sample_every) {
            // Runtime guards: a blowing-up state is flagged, never stored.
            let mut o = w.observe(surface);
            if !o.kinetic_energy.is_finite() {
                return end(
                    w,
                    &book,
                    StopReason::Unstable,
                    "non-finite kinetic energy".into(),
                );
            }
            let note = book.note(&mut o);
            if !o.energy_residual.is_finite() {
                return end(w, &book, StopReason::Unstable, "non-finite energy".into());
            }
            sink.sample(&Sample { phase, obs: o });
            if let Some(why) = energy_guard(p, &note, &o) {
                return end(w, &book, StopReason::Unstable, why);
            }
        }
        if frame_every.is_some_and(|f| s.is_multiple_of(f)) {
            sink.frame(phase, w);
        }
        if let Some(r) = &mut rules.study {
            let ke = study::kinetic_energy(w);
            let out = w.escaped(p.container.escape_height);
            if let Some(why) = r.check(w.time, dt, ke, out.is_some()) {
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
            let mut o = w.observe(surface);
            let ke = o.kinetic_energy;
            if !ke.is_finite() {
                return end(
                    w,
                    &book,
                    StopReason::Unstable,
                    "non-finite kinetic energy".into(),
                );
            }
            if o.max_overlap_ratio > p.stop.max_overlap_ratio {
                return end(
                    w,
                    &book,
                    StopReason::Unstable,
                    format!(
                        "overlap reached {:.3} of a diameter (stop.max_overlap_ratio = {})",
                        o.max_overlap_ratio, p.stop.max_overlap_ratio
                    ),
                );
            }
            let note = book.note(&mut o);
            if let Some(why) = energy_guard(p, &note, &o) {
                return end(w, &book, StopReason::Unstable, why);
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
        if checkpoints && sink.checkpoint_due() {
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

/// A bed ready for the shot: its bodies after settling, with the settle
/// samples and outcome (none when the settle phase is off).
#[derive(Debug, Clone)]
pub struct PreparedBed {
    pub bodies: Vec<BodyInit>,
    pub samples: Vec<Sample>,
    pub outcome: Option<PhaseOutcome>,
    pub particle_steps: u64,
    /// Wall-clock time the settle took [s] (0 when it did not run).
    pub wall_time_s: f64,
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
    fn checkpoint_due(&mut self) -> bool {
        self.inner.checkpoint_due()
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
    let mut w = World::new(model, &bed.bodies);
    let tops = w.bed_top();
    if p.ball.enabled {
        let id = bed.bodies.iter().map(|b| b.id).max().unwrap_or(0) + 1;
        w.add_large(ball_body(p, tops.map(|t| t.0), id));
    }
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
