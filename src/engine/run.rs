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
    /// Which runtime guard stopped the phase (`reason` = unstable).
    #[serde(default)]
    pub cause: Option<Instability>,
    /// The phase's energy book: what was available, made, dissipated.
    #[serde(default)]
    pub energy: EnergySummary,
}

/// Which runtime guard stopped a phase as unstable.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Instability {
    /// A non-finite state.
    NonFinite,
    /// An overlap above `stop.max_overlap_ratio`.
    Overlap,
    /// The mechanical energy rose above its start by more than
    /// `stop.max_energy_gain` of the available energy.
    EnergyGain,
    /// More than `stop.max_dissipation` times the available energy was
    /// dissipated: energy was made, then damped.
    Dissipation,
    /// The energy residual (energy made, net of what was dissipated)
    /// exceeded `stop.max_energy_residual` of the available energy.
    Residual,
    /// The pair dashpots, counted from their power at the velocity they
    /// see, took more than `stop.max_dissipation` times the available
    /// energy: that velocity chatters from step to step (the step resolves
    /// no contact; past a scheme's limit a resting bed does this, bounded,
    /// without making much energy).
    Chatter,
}

impl Instability {
    /// The guards that see energy made by the integration (the others see
    /// a state that has already blown up).
    pub fn made_energy(self) -> bool {
        matches!(
            self,
            Instability::EnergyGain | Instability::Dissipation | Instability::Residual
        )
    }
}

/// A phase's energy balance as stored (`meta.json`, per phase): each
/// quantity in J and as a fraction of the energy available to the phase.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EnergySummary {
    /// What physics could supply the phase [J] (see [`EnergyBook`]).
    pub available_j: f64,
    /// Largest rise of the mechanical energy above its start (less what a
    /// driven boundary fed in) [J], and over the available energy: energy
    /// the integration made.
    pub max_gain_j: f64,
    pub max_gain_ratio: f64,
    /// Energy dissipated by the end of the phase [J], and over the
    /// available energy.
    pub dissipated_j: f64,
    pub dissipated_ratio: f64,
    /// The dissipation by source [J]: the pair contacts' dashpots (and
    /// clamp), counted from their power; the pair contacts' friction (the
    /// pairs' share of the work, less the dashpots'); the walls (their
    /// work: negative when they feed energy in, as under `study-code`).
    pub dashpot_j: f64,
    pub friction_j: f64,
    pub walls_j: f64,
    /// Largest |energy residual| [J] and over the available energy: the
    /// integrator's error (see `World::observe_energy`).
    pub max_residual_j: f64,
    pub max_residual_ratio: f64,
}

/// The energy balance of a phase, measured against a yardstick that the
/// error it measures cannot inflate: the energy *available* to the phase,
/// what physics could supply it — its kinetic and elastic energy at the
/// start, the largest drop of potential energy the walls let its bodies
/// reach from where they start (`World::potential_drop_bound`; where no
/// wall bounds the drop, the largest drop seen so far) and, where a
/// boundary is driven (the study's walls, whose flipped dashpot feeds
/// energy in), the largest energy it has fed in. Never energy the bodies
/// were seen to have later.
///
/// Of every observed state it measures: the *residual* (kinetic +
/// potential + elastic + dissipated − the same at the start, with the
/// dissipation counted from the contacts' work: the integrator's error);
/// the *gain*, the rise of the mechanical energy (kinetic + potential +
/// elastic) above its start, less what a driven boundary fed in —
/// dissipation only lowers it, so a gain is energy the integration made —
/// and the dissipation itself, which cannot exceed the available energy by
/// more than the residual unless energy was made and then damped.
#[derive(Debug, Clone, Copy, serde::Serialize, serde::Deserialize)]
pub struct EnergyBook {
    /// Mechanical energy (kinetic + potential + elastic) at the start.
    e0: f64,
    ke0: f64,
    el0: f64,
    el_walls0: f64,
    pe0: f64,
    /// The potential drop the walls allow from the start (`None`:
    /// unbounded, then the largest drop seen stands in).
    drop_bound: Option<f64>,
    max_drop_seen: f64,
    /// The walls are driven (they may feed energy in): their net feed is a
    /// source of its own.
    driven_walls: bool,
    max_feed: f64,
    /// The last state's numbers, and the largest residual and gain seen.
    pub summary: EnergySummary,
}

/// What [`EnergyBook::note`] measured of one state.
#[derive(Debug, Clone, Copy)]
pub struct EnergyNote {
    pub available: f64,
    /// residual / available (positive: energy made).
    pub residual_ratio: f64,
    /// gain / available (≤ 0 unless energy was made).
    pub gain_ratio: f64,
    /// dissipated / available.
    pub dissipated_ratio: f64,
    /// The pair dashpots' count / available.
    pub dashpot_ratio: f64,
}

impl EnergyBook {
    /// The book of a phase that starts in the state `first` (with its raw
    /// sums `raw`), whose bodies can drop by at most `drop_bound` (see
    /// [`World::potential_drop_bound`]); `driven_walls` when the walls may
    /// feed energy in.
    pub fn new(first: &Obs, raw: &EnergyRaw, drop_bound: Option<f64>, driven_walls: bool) -> Self {
        EnergyBook {
            e0: first.kinetic_energy + first.potential_energy + first.elastic_energy,
            ke0: first.kinetic_energy,
            el0: first.elastic_energy,
            el_walls0: raw.elastic_walls,
            pe0: first.potential_energy,
            drop_bound,
            max_drop_seen: 0.0,
            driven_walls,
            max_feed: 0.0,
            summary: EnergySummary::default(),
        }
    }

    /// The book of a world at the start of a phase (its first state).
    pub fn start(w: &World, first: &Obs, raw: &EnergyRaw) -> Self {
        EnergyBook::new(
            first,
            raw,
            w.potential_drop_bound(),
            w.model.profile == Profile::StudyCode,
        )
    }

    /// Open the book of a phase on the current state of `w` (`surface`
    /// for the ball's depth): the book, and the first state's observables
    /// with their (zero) dissipation and residual.
    pub fn open(w: &World, surface: Option<f64>) -> (Self, Obs) {
        let (mut first, raw) = w.observe_energy(surface);
        let mut book = EnergyBook::start(w, &first, &raw);
        book.note(&mut first, &raw);
        (book, first)
    }

    /// The observables of the current state of `w` with their dissipation
    /// and residual, measured.
    pub fn read(&mut self, w: &World, surface: Option<f64>) -> (Obs, EnergyNote) {
        let (mut o, raw) = w.observe_energy(surface);
        let n = self.note(&mut o, &raw);
        (o, n)
    }

    /// The energy available so far [J].
    pub fn available(&self) -> f64 {
        self.ke0 + self.el0 + self.drop_bound.unwrap_or(self.max_drop_seen) + self.max_feed
    }

    /// Set `o.dissipated_energy` and `o.energy_residual` from the raw sums
    /// of the same state, and measure them.
    pub fn note(&mut self, o: &mut Obs, raw: &EnergyRaw) -> EnergyNote {
        let (diss, walls) = if raw.dissipates {
            (
                -raw.work - (o.elastic_energy - self.el0),
                -raw.wall_work - (raw.elastic_walls - self.el_walls0),
            )
        } else {
            (0.0, 0.0)
        };
        o.dissipated_energy = diss;
        let mech = o.kinetic_energy + o.potential_energy + o.elastic_energy;
        o.energy_residual = mech + diss - self.e0;
        self.max_drop_seen = self.max_drop_seen.max(self.pe0 - o.potential_energy);
        let feed = if self.driven_walls { -walls } else { 0.0 };
        self.max_feed = self.max_feed.max(feed);
        let available = self.available();
        let gain = mech - self.e0 - feed;
        // A yardstick of zero (nothing to move) makes any change infinite.
        let of = |x: f64| if x == 0.0 { 0.0 } else { x / available };
        let n = EnergyNote {
            available,
            residual_ratio: of(o.energy_residual),
            gain_ratio: of(gain),
            dissipated_ratio: of(diss),
            dashpot_ratio: of(raw.dashpot),
        };
        // The stored summary keeps finite states only (a blown-up state is
        // reported by the guards, never stored).
        let s = &mut self.summary;
        let r = o.energy_residual.abs();
        if ![available, gain, diss, walls, raw.dashpot, r]
            .iter()
            .all(|x| x.is_finite())
        {
            return n;
        }
        s.available_j = available;
        s.max_gain_j = s.max_gain_j.max(gain);
        s.max_gain_ratio = of(s.max_gain_j);
        s.dissipated_j = diss;
        s.dissipated_ratio = n.dissipated_ratio;
        s.dashpot_j = raw.dashpot;
        s.walls_j = walls;
        s.friction_j = diss - walls - raw.dashpot;
        s.max_residual_j = s.max_residual_j.max(r);
        s.max_residual_ratio = of(s.max_residual_j);
        n
    }
}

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
