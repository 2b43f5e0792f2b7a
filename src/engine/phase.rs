//! The phase runner: one step loop for every phase, with a stop-rule slot.
//!
//! The loop steps the world, samples it, checks the runtime guards (a
//! non-finite state, an overlap too deep, energy made by the integration),
//! writes frames and checkpoints; what ends the phase otherwise is the
//! rule's: the default rules of SPEC §4 ([`DefaultRules`]), the study's
//! ([`StudyRules`], profile `study-code`), or a probe's watch
//! (`probe::CollisionWatch`). The rule is a type parameter, so each
//! combination is compiled on its own and a rule's empty hooks cost nothing.

use super::observe::{Obs, Phase, Sample};
use super::outcome::{EnergyBook, EnergyNote, Instability, PhaseOutcome, StopReason};
use super::sink::Sink;
use super::snapshot::{Cursor, ShotStart, Snapshot};
use super::study::{self, stop::StudyEnd, stop::StudyStop};
use super::world::{EnergyRaw, World};
use crate::scenario::params::{Params, Profile};

/// What a rule says when it ends a phase: why, and what it saw.
pub type Verdict = (StopReason, String);

/// What ends a phase besides the runtime guards. The loop calls, per step:
/// [`watch`](StopRule::watch) on the new state, then (after the sample and
/// the frame) [`every_step`](StopRule::every_step), and on every
/// `window_steps`-th step and the last one [`window`](StopRule::window).
/// A verdict stands only on a state the guards pass (when the rule is
/// [`guarded`](StopRule::guarded)).
pub trait StopRule {
    /// The latest the phase runs [s] (its last step is the one nearest).
    fn max_time(&self) -> f64;
    /// Steps between the window's checks (guards, progress, `window`).
    fn window_steps(&self) -> u64;
    /// Whether the runtime guards judge the phase. A probe measures the
    /// integration past them: it is stopped by a non-finite state only.
    fn guarded(&self) -> bool {
        true
    }
    /// Whether the phase may be checkpointed (its state is the cursor's).
    fn checkpointed(&self) -> bool {
        true
    }
    /// The phase's first state, with its kinetic energy (from the phase's
    /// start only, not on a resume).
    fn first(&mut self, _w: &World, _ke: f64) {}
    /// Continue from a checkpoint's cursor.
    fn resume(&mut self, _c: &Cursor) {}
    /// What a checkpoint's cursor keeps of the rule: the kinetic energy at
    /// the last window, and the study's window of energies.
    fn cursor(&self) -> (f64, Option<StudyStop>);
    /// The state a step made, before it is sampled: whether to sample it
    /// off the sampling grid (a probe samples the step its event ends on).
    fn watch(&mut self, _w: &World) -> bool {
        false
    }
    /// Checked after every step.
    fn every_step(&mut self, _w: &World) -> Option<Verdict> {
        None
    }
    /// Checked on the window's steps and on the last step (`at_end`), with
    /// the state's kinetic energy (measured when the rule is guarded).
    fn window(&mut self, w: &World, ke: f64, at_end: bool) -> Option<Verdict>;
}

/// The stop-rule constants of one phase (`[settle]` or `[stop]`).
#[derive(Debug, Clone, Copy)]
pub struct Limits {
    pub min_time: f64,
    pub max_time: f64,
    pub ke_threshold: f64,
    pub delta_threshold: f64,
    pub window: u64,
}

impl Limits {
    /// The settle's.
    pub fn settle(p: &Params) -> Self {
        let s = &p.settle;
        Limits {
            min_time: s.min_time,
            max_time: s.max_time,
            ke_threshold: s.ke_threshold,
            delta_threshold: s.delta_threshold,
            window: s.window_steps as u64,
        }
    }
    /// The shot's.
    pub fn shot(p: &Params) -> Self {
        let s = &p.stop;
        Limits {
            min_time: s.min_time,
            max_time: s.max_time,
            ke_threshold: s.ke_threshold,
            delta_threshold: s.delta_threshold,
            window: s.window_steps as u64,
        }
    }
}

/// The default rules (SPEC §4), on the window's steps: a body out of the
/// box ends the phase `escaped`; after `min_time`, kinetic energy below
/// the threshold (`settled`) or changed less than `delta_threshold` since
/// the last window (`stagnant`); `max_time` (`time_limit`).
#[derive(Debug, Clone)]
pub struct DefaultRules {
    lim: Limits,
    escape_height: f64,
    /// Kinetic energy at the last window.
    ke_prev: f64,
}

impl DefaultRules {
    pub fn new(lim: Limits, escape_height: f64) -> Self {
        DefaultRules {
            lim,
            escape_height,
            ke_prev: f64::NAN,
        }
    }
}

impl StopRule for DefaultRules {
    fn max_time(&self) -> f64 {
        self.lim.max_time
    }
    fn window_steps(&self) -> u64 {
        self.lim.window
    }
    fn first(&mut self, _w: &World, ke: f64) {
        self.ke_prev = ke;
    }
    fn resume(&mut self, c: &Cursor) {
        self.ke_prev = c.ke_prev;
    }
    fn cursor(&self) -> (f64, Option<StudyStop>) {
        (self.ke_prev, None)
    }
    fn window(&mut self, w: &World, ke: f64, at_end: bool) -> Option<Verdict> {
        let lim = &self.lim;
        if let Some(what) = w.escaped(self.escape_height) {
            return Some((StopReason::Escaped, what));
        }
        if w.time >= lim.min_time - 0.5 * w.model.dt {
            if ke < lim.ke_threshold {
                return Some((
                    StopReason::Settled,
                    format!("kinetic energy {ke:.3e} J < {}", lim.ke_threshold),
                ));
            }
            if (ke - self.ke_prev).abs() < lim.delta_threshold {
                return Some((
                    StopReason::Stagnant,
                    format!(
                        "kinetic energy changed by {:.3e} J over {} steps",
                        (ke - self.ke_prev).abs(),
                        lim.window
                    ),
                ));
            }
        }
        self.ke_prev = ke;
        at_end.then(|| (StopReason::TimeLimit, format!("reached {} s", lim.max_time)))
    }
}

/// The study's rules (`study::stop`), checked before every step on the
/// state's kinetic energy; they replace the default rules and the escape
/// test. The window's steps still run the guards.
#[derive(Debug, Clone)]
pub struct StudyRules {
    lim: Limits,
    escape_height: f64,
    stop: StudyStop,
    /// The phase's first kinetic energy (or the cursor's), kept in the
    /// checkpoint as the default rules keep theirs.
    ke_prev: f64,
}

impl StudyRules {
    pub fn new(lim: Limits, escape_height: f64) -> Self {
        StudyRules {
            stop: StudyStop::new(
                lim.min_time,
                lim.max_time,
                lim.ke_threshold,
                lim.window as u32,
            ),
            lim,
            escape_height,
            ke_prev: f64::NAN,
        }
    }
}

impl StopRule for StudyRules {
    fn max_time(&self) -> f64 {
        self.lim.max_time
    }
    fn window_steps(&self) -> u64 {
        self.lim.window
    }
    fn first(&mut self, w: &World, ke: f64) {
        self.ke_prev = ke;
        // The study checks before every step, the first state included.
        let _ = self.stop.check(
            w.time,
            w.model.dt,
            study::kinetic_energy(&w.beads, &w.large),
            false,
        );
    }
    fn resume(&mut self, c: &Cursor) {
        self.ke_prev = c.ke_prev;
        // The window as it stood (its first check ran before the snapshot).
        if let Some(st) = &c.study {
            self.stop = st.clone();
        }
    }
    fn cursor(&self) -> (f64, Option<StudyStop>) {
        (self.ke_prev, Some(self.stop.clone()))
    }
    fn every_step(&mut self, w: &World) -> Option<Verdict> {
        let ke = study::kinetic_energy(&w.beads, &w.large);
        let out = w.escaped(self.escape_height);
        let why = self.stop.check(w.time, w.model.dt, ke, out.is_some())?;
        let lim = &self.lim;
        Some(match why {
            StudyEnd::TimeLimit => (StopReason::TimeLimit, format!("reached {} s", lim.max_time)),
            StudyEnd::Escaped => (StopReason::Escaped, out.unwrap_or_default()),
            StudyEnd::Stagnant => (
                StopReason::Stagnant,
                format!(
                    "kinetic energy {ke:.3e} J within {} of the mean of the last {} steps' ({:.3e} J; the study's rule)",
                    lim.ke_threshold, lim.window, self.stop.last_mean
                ),
            ),
            StudyEnd::Settled => (
                StopReason::Settled,
                format!("kinetic energy {ke:.3e} J ≤ {}", lim.ke_threshold),
            ),
        })
    }
    fn window(&mut self, _w: &World, _ke: f64, _at_end: bool) -> Option<Verdict> {
        // Its rules ran every step; its time limit among them.
        None
    }
}

/// Run phase `phase` of `p` on `w` under `p`'s profile's rules, with the
/// phase's constants (`[settle]` or `[stop]`; see [`run_phase`]).
pub fn run_profile(
    w: &mut World,
    p: &Params,
    phase: Phase,
    surface: Option<f64>,
    sink: &mut dyn Sink,
    resume: Option<Cursor>,
    shot: Option<&ShotStart>,
) -> PhaseOutcome {
    let esc = p.container.escape_height;
    let lim = match phase {
        Phase::Settle => Limits::settle(p),
        Phase::Shot => Limits::shot(p),
    };
    match p.profile {
        Profile::Default => run_phase(
            w,
            p,
            phase,
            &mut DefaultRules::new(lim, esc),
            surface,
            sink,
            resume,
            shot,
        ),
        Profile::StudyCode => run_phase(
            w,
            p,
            phase,
            &mut StudyRules::new(lim, esc),
            surface,
            sink,
            resume,
            shot,
        ),
    }
}

fn steps_for(interval: f64, dt: f64) -> u64 {
    ((interval / dt).round() as u64).max(1)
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

/// Run `w` until the runtime guards or `rule` stop it; from `resume` (a
/// snapshot's cursor, with `w` restored from the same snapshot) instead of
/// the phase's start when given. `shot` is what a shot started from, for
/// its snapshots.
#[allow(clippy::too_many_arguments)]
pub fn run_phase<R: StopRule>(
    w: &mut World,
    p: &Params,
    phase: Phase,
    rule: &mut R,
    surface: Option<f64>,
    sink: &mut dyn Sink,
    resume: Option<Cursor>,
    shot: Option<&ShotStart>,
) -> PhaseOutcome {
    // What was freed before the phase (a bed file's text, the preflight's
    // tables) goes back to the system before the world is stepped.
    crate::memory::release_freed();
    let dt = w.model.dt;
    let sample_every = steps_for(p.output.sample_every, dt);
    let frame_every = p.output.trajectory_every.map(|t| steps_for(t, dt));
    let max_steps = (rule.max_time() / dt).round() as u64;
    let window = rule.window_steps();
    let guarded = rule.guarded();
    let mut book = match resume {
        Some(c) => {
            rule.resume(&c);
            c.book
        }
        None => {
            let (book, first) = EnergyBook::open(w, surface);
            sink.sample(&Sample { phase, obs: first });
            if frame_every.is_some() {
                sink.frame(phase, w);
            }
            rule.first(w, first.kinetic_energy);
            book
        }
    };
    let checkpoints = rule.checkpointed() && sink.checkpoints();
    let end = |w: &World, book: &EnergyBook, (reason, detail): Verdict| PhaseOutcome {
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
            ..end(w, book, (StopReason::Unstable, detail))
        };
    let non_finite = |what: &str| (Instability::NonFinite, format!("non-finite {what}"));
    // The runtime guards on the current state, which every other verdict
    // waits for: a non-finite state, an overlap too deep, energy made. A
    // phase that made energy ends unstable whatever else happened after
    // (a body thrown out of the box by it has not escaped).
    let guards = |book: &mut EnergyBook, o: &mut Obs, raw: &EnergyRaw| {
        if !o.kinetic_energy.is_finite() {
            return Some(non_finite("kinetic energy"));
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
            return Some(non_finite("energy"));
        }
        energy_guard(p, &note, o, book)
    };
    loop {
        w.step();
        let s = w.counters.steps;
        let forced = rule.watch(w);
        // This step's observation, when it was sampled: the window's check
        // below reads the same state (a pass over every pair and body).
        let mut sampled = None;
        if s.is_multiple_of(sample_every) || forced {
            if guarded {
                // Runtime guards: a blowing-up state is flagged, never stored.
                let (mut o, raw) = w.observe_energy(surface);
                sampled = Some((o, raw));
                if !o.kinetic_energy.is_finite() {
                    return unstable(w, &book, non_finite("kinetic energy"));
                }
                let note = book.note(&mut o, &raw);
                if !o.energy_residual.is_finite() {
                    return unstable(w, &book, non_finite("energy"));
                }
                sink.sample(&Sample { phase, obs: o });
                if let Some(why) = energy_guard(p, &note, &o, &book) {
                    return unstable(w, &book, why);
                }
            } else {
                let (o, _) = book.read(w, surface);
                if !o.kinetic_energy.is_finite() {
                    return unstable(w, &book, non_finite("kinetic energy"));
                }
                sink.sample(&Sample { phase, obs: o });
            }
        }
        if frame_every.is_some_and(|f| s.is_multiple_of(f)) {
            sink.frame(phase, w);
        }
        if let Some(v) = rule.every_step(w) {
            if guarded {
                let (mut o, raw) = w.observe_energy(surface);
                if let Some(g) = guards(&mut book, &mut o, &raw) {
                    return unstable(w, &book, g);
                }
            }
            return end(w, &book, v);
        }
        let at_end = s >= max_steps;
        if s.is_multiple_of(window) || at_end {
            sink.progress(phase, w.time);
            let ke = if guarded {
                let (mut o, raw) = sampled.unwrap_or_else(|| w.observe_energy(surface));
                if let Some(g) = guards(&mut book, &mut o, &raw) {
                    return unstable(w, &book, g);
                }
                o.kinetic_energy
            } else {
                f64::NAN
            };
            if let Some(v) = rule.window(w, ke, at_end) {
                return end(w, &book, v);
            }
        }
        if checkpoints && sink.checkpoint_due(phase, w.counters.steps) {
            let (ke_prev, study) = rule.cursor();
            sink.checkpoint(&Snapshot {
                phase,
                world: w.snapshot(),
                cursor: Cursor {
                    ke_prev,
                    book,
                    study,
                },
                shot: shot.cloned(),
            });
        }
    }
}
