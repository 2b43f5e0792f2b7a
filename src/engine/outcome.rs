//! What a phase and a run end with: why a phase stopped, its energy book,
//! the settled bed a shot starts from. Types only (and the book's
//! arithmetic), shared by the phase loop, snapshots, the probe and the
//! store; it imports no phase code.

use super::bodies::BodyInit;
use super::observe::{Obs, Phase, Sample};
use super::world::{EnergyRaw, World};
use crate::scenario::params::Profile;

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
