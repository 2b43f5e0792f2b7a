//! The world and its step: all state in plain sight, scratch buffers reused.
//!
//! One step (SPEC §3): predict every body, rebuild neighbour lists when a body
//! has moved half a skin, evaluate every force on the one predicted state,
//! then correct. Pair forces go to one slot per pair and are gathered per body
//! in a fixed order, so the result is bit-identical whatever the thread count.
//!
//! The sub-models (normal law, tangential law, integrator, damping,
//! clamping) are chosen once from the [`Model`] and the step is compiled for
//! that combination (`dispatch`); every buffer is sized from what the chosen
//! sub-models declare ([`Needs`]). The passes live in `kernels`, the walls in
//! `walls`, the large bodies in `large`, the bead order in `order`.

use std::borrow::Borrow;
use std::time::Instant;

use super::V3;
use super::bodies::{Bodies, BodyInit, Layout};
use super::contact::{
    Cdt, CoulombTangential, Epsd, Hertz, Hooke, MindlinTangential, NoTangential, Normal, PairCoef,
    PaperTangential, Rolled, Tangential, epsd_energy, epsd_stiffness, mindlin_energy,
};
use super::integrate::{Beeman, Gear, Scheme, SymplecticEuler, Verlet};
pub use super::model::{Model, simd_available};
pub use super::needs::Needs;
use super::neighbor::VerletList;
use super::observe::{BallObs, Obs};
use super::order::{SERIAL_BELOW, spatial_order};
use super::schedule::Schedule;

/// `World::wall_slot` of a bead without wall springs stored.
pub(super) const NO_SLOT: u32 = u32::MAX;
pub use super::walls::Walls;
use crate::scenario::params::{
    Material, Normal as NormalKind, Profile, Rolling as RollingKind, Scheme as SchemeKind,
    Tangential as TangentialKind,
};

/// Highest bead centre, and highest bead top (centre + radius), of a list of
/// bodies (its beads): [`World::bed_top`] before there is a world.
pub fn bed_top_of(bodies: &[BodyInit]) -> Option<(f64, f64)> {
    highest(
        bodies
            .iter()
            .filter(|b| b.material == Material::Bead)
            .map(|b| (b.pos.z, b.radius)),
    )
}

/// Highest centre and highest top of (centre height, radius) pairs.
fn highest(beads: impl Iterator<Item = (f64, f64)>) -> Option<(f64, f64)> {
    beads
        .map(|(z, r)| (z, z + r))
        .reduce(|a, c| (a.0.max(c.0), a.1.max(c.1)))
}

/// The energy book's raw sums over every body, in index order (see
/// [`World::observe_energy`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct EnergyRaw {
    /// The scene dissipates (otherwise nothing below is counted).
    pub dissipates: bool,
    /// Work of every contact force on the bodies since the world was made [J].
    pub work: f64,
    /// The walls' share of it [J].
    pub wall_work: f64,
    /// The pair dashpots' (and clamp's) count from their power [J].
    pub dashpot: f64,
    /// The walls' share of the elastic energy [J].
    pub elastic_walls: f64,
}

/// Step counters, and the time spent in each stage of a step when
/// `World::timing` is on (seconds, summed over steps).
#[derive(Debug, Default, Clone, Copy)]
pub struct Counters {
    pub steps: u64,
    pub list_builds: u64,
    pub candidate_builds: u64,
    /// Neighbour-list and candidate builds.
    pub list_s: f64,
    /// The pair pass, up to the barrier (as seen by the calling thread).
    pub pair_s: f64,
    /// The gather–correct–predict pass.
    pub gather_s: f64,
    /// Large bodies: their forces and integration (serial).
    pub large_s: f64,
}

/// All state of a simulation.
#[derive(Debug, Clone)]
pub struct World {
    pub model: Model,
    /// The beads: binned in cells, paired through Verlet lists.
    pub beads: Bodies,
    /// Large bodies (the ball): not binned, each with a candidate list.
    pub large: Bodies,
    /// Time since the start of the current phase [s].
    pub time: f64,
    pub counters: Counters,
    /// Time the stages of each step into `counters` (off by default: two
    /// clock reads per step).
    pub timing: bool,
    pub(super) needs: Needs,
    pub(super) nl: VerletList,
    pub(super) list_dirty: bool,
    /// Largest squared distance of a predicted bead position from `x_ref`.
    pub(super) pending_maxd2: f64,
    /// Force on the second body of each listed pair across the list's
    /// blocks (under the study's kernels, of every pair), stored in
    /// reverse-list order (slot `VerletList::slot`), so each bead reads its
    /// slots contiguously. With a rotating model, each slot is two vectors,
    /// the force and n × F_t (`2 k`, `2 k + 1`; see [`World::slot_width`]).
    /// A pair within a block has none: the pair pass adds it to both
    /// beads' sums in `f_own`/`t_own` (see `VerletList`).
    pub(super) fpair: Vec<V3>,
    /// Per listed pair (by list slot `k`, in the list's order): whether its
    /// force slot holds the last step's force (`HELD_FORCE`; else the slot
    /// is zero: the pair was apart, or the slot is fresh) and whether its
    /// shear spring may be non-zero (`HELD_SHEAR`). The pair pass reads it
    /// in order instead of the force slot itself (scattered, by
    /// `VerletList::slot`), and touches nothing of a pair that is and was
    /// apart.
    pub(super) touch: Vec<u8>,
    /// Each bead's sums from the pair pass: its pairs within its block
    /// (as first body and as second), then its large bodies'. The gather
    /// reads them and leaves them zero. (The study's kernels: its own
    /// pairs' sum, written whole.)
    pub(super) f_own: Vec<V3>,
    pub(super) t_own: Vec<V3>,
    /// Tangential history per listed pair, per bead and wall, per large body
    /// and wall (empty unless the tangential model keeps history).
    pub(super) shear: Vec<V3>,
    /// The wall springs of the beads that may touch a wall before the next
    /// list build, `history_width` per bead, in bead order (see
    /// [`World::mark_wall_near`]): bead `i`'s at `wall_slot[i]`. A bead
    /// near no wall has none (its springs are zero), so a bed carries
    /// springs for its beads along the walls, not for all of them.
    pub(super) wall_shear: Vec<[V3; 5]>,
    /// Per bead, where its wall springs are in `wall_shear` and its last
    /// wall force in `wall_last` (`NO_SLOT`: none); empty unless there are
    /// walls and the model keeps history or counts the walls' work (and
    /// under the study's kernels).
    pub(super) wall_slot: Vec<u32>,
    /// The last build's `wall_shear`, kept for its capacity.
    wall_shear_old: Vec<[V3; 5]>,
    /// The last wall force and torque (zero unless rotating) of the beads
    /// near a wall, by wall slot: the wall book's trapezoid's older end
    /// (empty unless dissipating with walls). A bead near no wall touched
    /// none at the last step: its last wall force is zero.
    pub(super) wall_last: Vec<[V3; 2]>,
    wall_last_old: Vec<[V3; 2]>,
    pub(super) large_wall_shear: Vec<[V3; 5]>,
    /// Candidate beads of every large body, ascending: large body `b` has
    /// `cand[cand_start[b]..cand_start[b + 1]]`, with one force (torque,
    /// dissipated power) slot each.
    pub(super) cand: Vec<u32>,
    pub(super) cand_start: Vec<usize>,
    pub(super) cand_f: Vec<V3>,
    pub(super) cand_t: Vec<V3>,
    pub(super) cand_p: Vec<f64>,
    /// Positions of the large bodies when their candidates were drawn.
    pub(super) cand_ref: Vec<V3>,
    /// The last draw's candidates and their starts, kept to carry the
    /// springs over to the next draw (and for their capacity).
    pub(super) cand_old: Vec<u32>,
    pub(super) cand_start_old: Vec<usize>,
    /// Tangential history of each candidate slot (`history_width` per
    /// slot, in `cand`'s order): a large body keeps springs with its
    /// candidates only, not with every bead.
    pub(super) large_shear: Vec<V3>,
    /// The last draw's `large_shear`, kept for its capacity.
    pub(super) large_shear_old: Vec<V3>,
    pub(super) large_f: Vec<V3>,
    pub(super) large_t: Vec<V3>,
    /// Each large body's wall force and torque of the current step.
    pub(super) large_wall: Vec<(V3, V3)>,
    /// Per bead, whether it may touch a wall before the next list build
    /// (see [`World::mark_wall_near`]): the gather tests the planes for
    /// these only. Empty in a scene without walls (and under the study's
    /// kernels, which test every bead).
    pub(super) wall_near: Vec<bool>,
    /// Chunks of the two parallel passes, balanced by the pairs each bead
    /// handles; re-planned when the lists or the thread count change. They
    /// change the schedule only, never a result.
    pub(super) sched: Schedule,
}

/// The contacts' sums of a part of the bodies (see `World::observe_energy`).
#[derive(Debug, Default, Clone, Copy)]
struct Contacts {
    contacts: u64,
    max_ratio: f64,
    elastic: f64,
    elastic_walls: f64,
}

impl World {
    /// Assemble a world from a model and bodies. Balls become large bodies.
    pub fn new(model: Model, bodies: &[BodyInit]) -> Self {
        World::with(model, bodies, None)
    }

    /// [`World::new`] of `bodies` and one more body after them (the ball
    /// added to a bed), without a copy of the whole bed to append it to.
    pub fn with(model: Model, bodies: &[BodyInit], more: Option<&BodyInit>) -> Self {
        let mut w = World::arranged(model, bodies, more);
        w.init_accelerations();
        w
    }

    /// [`World::with`] of bodies it owns: they go once the world holds
    /// them, before its neighbour list and springs are made (a bed's
    /// bodies and a whole world are never held at once).
    pub fn with_owned(model: Model, bodies: Vec<BodyInit>, more: Option<&BodyInit>) -> Self {
        let mut w = World::arranged(model, &bodies, more);
        drop(bodies);
        w.init_accelerations();
        w
    }

    /// The bodies of [`World::with`] in the world's order, its integrator
    /// not started.
    fn arranged(model: Model, bodies: &[BodyInit], more: Option<&BodyInit>) -> Self {
        // References to the bodies, sorted: no copy of the bed.
        let all = || bodies.iter().chain(more);
        let of = |m: Material| -> Vec<&BodyInit> {
            let mut v = Vec::with_capacity(all().filter(|b| b.material == m).count());
            v.extend(all().filter(|b| b.material == m));
            v
        };
        let mut beads = of(Material::Bead);
        if beads.len() >= SERIAL_BELOW {
            spatial_order(&mut beads, model.gravity, model.skin);
        }
        let large = of(Material::Ball);
        World::assemble(model, &beads, &large)
    }

    /// A world of these beads and large bodies in this order, its buffers
    /// sized, its integrator not started (see [`World::new`]; a snapshot's
    /// restore fills in the rest).
    pub(super) fn assemble<B: Borrow<BodyInit>, L: Borrow<BodyInit>>(
        model: Model,
        beads: &[B],
        large: &[L],
    ) -> Self {
        let needs = model.needs();
        let (rot, hist, hw) = (needs.rotation, needs.history, needs.history_width);
        let n = beads.len();
        let nl_ = large.len();
        let sized = |on: bool, len: usize| if on { len } else { 0 };
        let study = model.profile == Profile::StudyCode;
        // The beads' last wall forces go with their wall slots (the study's
        // kernels keep them per bead: they test every bead).
        let wall_book = needs.layout().dissipation && needs.walls && !study;
        let bead_layout = Layout {
            wall_last: study,
            ..needs.layout()
        };
        World {
            model,
            beads: Bodies::new(beads, bead_layout),
            large: Bodies::new(large, needs.layout()),
            time: 0.0,
            counters: Counters::default(),
            timing: false,
            needs,
            // The study's kernels sum every pair in the gather.
            nl: VerletList::new(model.skin, model.profile != Profile::StudyCode),
            list_dirty: true,
            pending_maxd2: 0.0,
            fpair: Vec::new(),
            touch: Vec::new(),
            f_own: vec![V3::zeros(); n],
            t_own: vec![V3::zeros(); sized(rot, n)],
            shear: Vec::new(),
            wall_shear: Vec::new(),
            wall_slot: vec![NO_SLOT; sized((hist || wall_book) && model.walls.any() && !study, n)],
            wall_shear_old: Vec::new(),
            wall_last: Vec::new(),
            wall_last_old: Vec::new(),
            large_wall_shear: vec![[V3::zeros(); 5]; sized(hist, nl_ * hw)],
            cand: Vec::new(),
            cand_start: vec![0; nl_ + 1],
            cand_f: Vec::new(),
            cand_t: Vec::new(),
            cand_p: Vec::new(),
            cand_ref: vec![V3::zeros(); nl_],
            cand_old: Vec::new(),
            cand_start_old: vec![0; nl_ + 1],
            large_shear: Vec::new(),
            large_shear_old: Vec::new(),
            large_f: vec![V3::zeros(); nl_],
            large_t: vec![V3::zeros(); nl_],
            large_wall: vec![(V3::zeros(), V3::zeros()); nl_],
            wall_near: Vec::new(),
            sched: Schedule::default(),
        }
    }

    /// Number of bodies.
    pub fn len(&self) -> usize {
        self.beads.len() + self.large.len()
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Neighbour-list statistics: (pairs in the list, builds so far).
    pub fn list_stats(&self) -> (usize, u64) {
        (self.nl.pairs(), self.nl.builds)
    }

    /// Integrator start-up on the current state: the forces F(x, v) fill
    /// the scheme's history and predict the first step.
    pub fn init_accelerations(&mut self) {
        self.beads.vp.clone_from(&self.beads.v);
        self.large.vp.clone_from(&self.large.v);
        if self.needs.rotation {
            self.beads.wp.clone_from(&self.beads.w);
            self.large.wp.clone_from(&self.large.w);
        }
        self.dispatch(true);
    }

    /// Advance one time step.
    pub fn step(&mut self) {
        self.dispatch(false);
        self.counters.steps += 1;
        self.time = self.counters.steps as f64 * self.model.dt;
    }

    /// Restart the phase clock (the state is kept).
    pub fn reset_clock(&mut self) {
        self.counters.steps = 0;
        self.time = 0.0;
    }

    /// The step compiled for the chosen sub-models.
    fn dispatch(&mut self, init: bool) {
        if self.model.profile == Profile::StudyCode {
            return self.study_step(init);
        }
        macro_rules! go_dc {
            ($n:ty, $t:ty, $s:ty) => {
                match (self.model.damped, self.model.clamp) {
                    (true, true) => self.step_impl::<$n, $t, $s, true, true>(init),
                    (true, false) => self.step_impl::<$n, $t, $s, true, false>(init),
                    (false, true) => self.step_impl::<$n, $t, $s, false, true>(init),
                    (false, false) => self.step_impl::<$n, $t, $s, false, false>(init),
                }
            };
        }
        macro_rules! go_s {
            ($n:ty, $t:ty) => {
                match self.model.scheme {
                    SchemeKind::Beeman => go_dc!($n, $t, Beeman),
                    SchemeKind::Verlet => go_dc!($n, $t, Verlet),
                    SchemeKind::Euler => go_dc!($n, $t, SymplecticEuler),
                    SchemeKind::Gear => go_dc!($n, $t, Gear),
                }
            };
        }
        macro_rules! go_t {
            ($n:ty) => {
                match self.model.tangential {
                    TangentialKind::Paper => go_s!($n, PaperTangential),
                    TangentialKind::None => go_s!($n, NoTangential),
                    TangentialKind::Coulomb => go_s!($n, CoulombTangential),
                    TangentialKind::Mindlin => {
                        unreachable!("validated: Mindlin's spring is the Hertz law's")
                    }
                }
            };
        }
        match self.model.normal {
            NormalKind::Hooke => go_t!(Hooke),
            // Validated: the Hertz law takes Mindlin's spring or none.
            NormalKind::Hertz => match self.model.tangential {
                TangentialKind::Mindlin => match self.model.rolling {
                    RollingKind::None => go_s!(Hertz, MindlinTangential),
                    RollingKind::Cdt => go_s!(Hertz, Rolled<MindlinTangential, Cdt>),
                    RollingKind::Epsd => go_s!(Hertz, Rolled<MindlinTangential, Epsd>),
                },
                TangentialKind::None => go_s!(Hertz, NoTangential),
                t => unreachable!("validated: the Hertz law with the {t:?} tangential law"),
            },
        }
    }

    fn step_impl<N: Normal, T: Tangential, S: Scheme, const DAMP: bool, const CLAMP: bool>(
        &mut self,
        init: bool,
    ) {
        debug_assert_eq!(
            self.needs,
            Needs::of::<T, S>(self.model.damped, self.model.walls.any())
        );
        let half_skin2 = 0.25 * self.model.skin * self.model.skin;
        if !init {
            // The previous step predicted x(t + dt) into `xn`.
            std::mem::swap(&mut self.beads.x, &mut self.beads.xn);
            std::mem::swap(&mut self.large.x, &mut self.large.xn);
            if self.pending_maxd2 > half_skin2 {
                self.list_dirty = true;
            }
        }
        let t_list = self.timing.then(Instant::now);
        let mut cand_dirty = false;
        if self.list_dirty {
            let hist = if T::HISTORY {
                Some((&mut self.shear, T::HW))
            } else {
                None
            };
            self.nl.build(&self.beads.x, &self.beads.radius, hist);
            let np = self.nl.pairs();
            // Zeroed: a slot's value from before the rebuild belongs to
            // another pair (the energy book reads the last step's force).
            self.fpair.clear();
            self.fpair
                .resize(self.nl.slots() * self.slot_width(), V3::zeros());
            self.touch.clear();
            self.touch.resize(np, 0);
            if T::HISTORY {
                self.mark_held_shear();
            }
            self.mark_wall_near();
            self.list_dirty = false;
            self.counters.list_builds += 1;
            cand_dirty = true;
        }
        let moved = (0..self.large.len())
            .any(|b| (self.large.x[b] - self.cand_ref[b]).norm_squared() > half_skin2);
        if !self.large.is_empty() && (cand_dirty || moved) {
            self.build_candidates();
        }
        self.plan_chunks();
        if let Some(t) = t_list {
            self.counters.list_s += t.elapsed().as_secs_f64();
        }
        self.pending_maxd2 = self.region::<N, T, S, DAMP, CLAMP>(init);
        if !self.large.is_empty() {
            let t = self.timing.then(Instant::now);
            self.large_step::<N, T, S, DAMP, CLAMP>(init);
            if let Some(t) = t {
                self.counters.large_s += t.elapsed().as_secs_f64();
            }
        }
    }

    /// Vectors per pair slot of `fpair`: the force, and n × F_t when the
    /// model rotates.
    pub(super) fn slot_width(&self) -> usize {
        if self.needs.rotation { 2 } else { 1 }
    }

    /// Mark the beads that may touch a wall before the next list build:
    /// a plane within R + skin of the bead at the build (`x_ref`), now
    /// (`x`) or at its last position (`xn`, the older end of the next
    /// step). Until the next build every position a step uses is within
    /// skin/2 of `x_ref` (the list's own guarantee, which its pairs rely
    /// on), so an unmarked bead is near no plane at either end of any
    /// step: the gather skips its plane test, the result unchanged.
    pub(super) fn mark_wall_near(&mut self) {
        let walls = self.model.walls;
        if !walls.any() {
            return;
        }
        let (b, skin) = (&self.beads, self.model.skin);
        self.wall_near.clear();
        self.wall_near.extend((0..b.len()).map(|i| {
            let (x, xn, r) = (&self.nl.x_ref[i], &b.xn[i], b.radius[i] + skin);
            walls.near_either(x, &b.x[i], r) || walls.near_either(x, xn, r)
        }));
        // The wall springs of the beads near no wall are dropped here (set
        // to zero): they touch none until the next list build, so the
        // gather never reads them (a contact's spring is zero once it has
        // ended). The others keep theirs, or start at zero, in bead order.
        // So are their last wall forces: they touched none at the last
        // step (a bead within its radius of a wall, where it was or where
        // it will be, is near it).
        if self.wall_slot.is_empty() {
            return;
        }
        let (springs, book) = (self.needs.history, self.wall_book());
        let hw = self.needs.history_width.max(1);
        let mut pool = std::mem::take(&mut self.wall_shear_old);
        let mut last = std::mem::take(&mut self.wall_last_old);
        pool.clear();
        last.clear();
        let mut next = 0;
        for (slot, &near) in self.wall_slot.iter_mut().zip(&self.wall_near) {
            let old = (*slot != NO_SLOT).then_some(*slot as usize);
            *slot = NO_SLOT;
            if near {
                *slot = next;
                next += 1;
                if springs {
                    match old {
                        Some(at) => {
                            pool.extend_from_slice(&self.wall_shear[at * hw..(at + 1) * hw])
                        }
                        None => pool.resize(pool.len() + hw, [V3::zeros(); 5]),
                    }
                }
                if book {
                    last.push(old.map_or([V3::zeros(); 2], |at| self.wall_last[at]));
                }
            } else if let (Some(at), true, true) = (old, book, cfg!(test)) {
                // (Checked in the unit tests' build, whose scenes run every
                // model with walls.)
                assert_eq!(
                    self.wall_last[at],
                    [V3::zeros(); 2],
                    "a bead leaving a wall"
                );
            }
        }
        self.wall_shear_old = std::mem::replace(&mut self.wall_shear, pool);
        self.wall_last_old = std::mem::replace(&mut self.wall_last, last);
    }

    /// The beads' last wall forces are kept by wall slot (dissipating with
    /// walls, under the engine's own kernels).
    pub(super) fn wall_book(&self) -> bool {
        !self.beads.wall_work.is_empty() && !self.beads.layout.wall_last
    }

    /// The beads' last wall force and torque, per bead (zero for a bead
    /// with none stored; the torque empty unless rotating): the form a
    /// snapshot keeps.
    pub(super) fn wall_last_per_bead(&self) -> (Vec<V3>, Vec<V3>) {
        if !self.wall_book() {
            return (self.beads.wall_f.clone(), self.beads.wall_t.clone());
        }
        let n = self.beads.len();
        let last = |i: usize| {
            self.wall_slot_of(i)
                .map_or([V3::zeros(); 2], |at| self.wall_last[at])
        };
        let f = (0..n).map(|i| last(i)[0]).collect();
        let t = if self.needs.rotation {
            (0..n).map(|i| last(i)[1]).collect()
        } else {
            Vec::new()
        };
        (f, t)
    }

    /// Every bead's last wall force and torque from their per-bead form
    /// (a snapshot's, of its layout's lengths), before the next
    /// [`World::mark_wall_near`] keeps those of the beads near a wall;
    /// after [`World::set_wall_springs_per_bead`].
    pub(super) fn set_wall_last_per_bead(&mut self, f: &[V3], t: &[V3]) {
        if self.wall_book() {
            for (i, slot) in self.wall_slot.iter_mut().enumerate() {
                *slot = i as u32;
            }
            self.wall_last = (0..f.len())
                .map(|i| [f[i], t.get(i).copied().unwrap_or_else(V3::zeros)])
                .collect();
        } else {
            self.beads.wall_f = f.to_vec();
            self.beads.wall_t = t.to_vec();
        }
    }

    /// The wall springs of every bead, `history_width` per bead (zero for
    /// a bead that has none stored): the form a snapshot keeps.
    pub(super) fn wall_springs_per_bead(&self) -> Vec<[V3; 5]> {
        if !self.needs.history {
            return Vec::new();
        }
        let hw = self.needs.history_width.max(1);
        let mut all = vec![[V3::zeros(); 5]; self.wall_slot.len() * hw];
        for (i, s) in all.chunks_exact_mut(hw).enumerate() {
            if let Some(at) = self.wall_slot_of(i) {
                s.copy_from_slice(&self.wall_shear[at * hw..(at + 1) * hw]);
            }
        }
        all
    }

    /// Where bead `i`'s wall springs are in `wall_shear` (in units of
    /// `history_width`), if it has any stored.
    fn wall_slot_of(&self, i: usize) -> Option<usize> {
        self.wall_slot
            .get(i)
            .filter(|&&s| s != NO_SLOT)
            .map(|&s| s as usize)
    }

    /// Every bead's wall springs from their per-bead form (a snapshot's);
    /// the next [`World::mark_wall_near`] keeps those of the beads near a
    /// wall.
    pub(super) fn set_wall_springs_per_bead(&mut self, all: Vec<[V3; 5]>) {
        if !self.needs.history {
            return;
        }
        for (i, slot) in self.wall_slot.iter_mut().enumerate() {
            *slot = i as u32;
        }
        self.wall_shear = all;
    }

    /// Threads a step may use: the current rayon pool, or one below
    /// `SERIAL_BELOW` beads.
    pub(super) fn threads(&self) -> usize {
        if self.beads.len() < SERIAL_BELOW {
            1
        } else {
            rayon::current_num_threads()
        }
    }

    /// Cut the beads into chunks for each parallel pass, with about equal
    /// work per thread: the pair pass costs per listed pair, the gather pass
    /// mostly per bead (one cut cannot balance both: in a bed the lower beads
    /// hold most pairs).
    pub(super) fn plan_chunks(&mut self) {
        let n = self.beads.len();
        let threads = self.threads();
        let key = (self.nl.builds, threads);
        if self.sched.planned_for(key) {
            return;
        }
        let nl = &self.nl;
        // The pair pass runs the list's blocks (a pair within one is summed
        // by whoever runs it); the gather is cut by its own work.
        self.sched.plan(key, n, threads, &nl.blocks, |i| {
            (nl.rev_start[i + 1] - nl.rev_start[i]) as u64 + 6
        });
    }

    /// Observables of the current state (SPEC §5), computed serially in a
    /// fixed order. `surface` is the bed surface height for the ball depth.
    /// The elastic energy holds the normal springs and, for models with
    /// history, the tangential springs ½ k_t |s|². The dissipated energy
    /// and the residual are the energy book's (`run::EnergyBook::note`,
    /// from [`World::observe_energy`]); here they are zero.
    pub fn observe(&self, surface: Option<f64>) -> Obs {
        self.observe_energy(surface).0
    }

    /// [`World::observe`] and what the energy book needs besides: the
    /// contacts' work on every body since the world was made, the walls'
    /// alone, the pair dashpots' count, and the walls' share of the elastic
    /// energy.
    ///
    /// Why the work: the dissipated energy is what the contact forces took
    /// from the bodies less what their springs hold, D = −W − ΔE_el, with W
    /// summed per body and step by the trapezoidal rule on the displacement
    /// (and mean spin) the scheme took. For velocity Verlet that W is the
    /// scheme's own: Δ(½ m v²) = W + Δ(dt² |F|² / 8m) exactly, so the
    /// paper's sign friction, whose direction flips with the predicted
    /// velocity in a resting contact, is charged what it really did, not
    /// k_t ξ |v_t| at a velocity that chatters. The trapezoid is exact for
    /// a linear spring in touch over the whole step; where a contact began
    /// or ended within the step it is not, and that error (the springs'
    /// own, −½ k ξ_then ξ_now, `Normal::quadrature_error`) is taken out of
    /// W: so D holds the dashpots', clamp's and friction's work alone, and
    /// the residual ΔKE + ΔPE + ΔE_el + D all of the integrator's error
    /// (the springs' switching, the bounded term above, the other schemes'
    /// departures from it). What is left in D of the integration: the
    /// springs' work as the normal turns within a step, second order.
    pub fn observe_energy(&self, surface: Option<f64>) -> (Obs, EnergyRaw) {
        let b = &self.beads;
        let c = &self.model;
        // A contact's spring energy; `r_eff` its reduced radius (Hertz).
        let energy = |xi: f64, pc: &PairCoef, r_eff: f64| match c.normal {
            NormalKind::Hooke => Hooke::energy(pc, xi),
            NormalKind::Hertz => Hertz::energy(&Hertz::of_contact(pc, r_eff, 1.0), xi),
        };
        // Two spheres of radii ri, rj whose centres are r apart: their
        // overlap, the smaller diameter and the reduced radius, if touching.
        let spheres = |ri: f64, rj: f64, r: f64| {
            let rs = ri + rj;
            (r < rs).then(|| (rs - r, 2.0 * ri.min(rj), ri * rj / rs))
        };
        // Mindlin's springs hold |F|² / (2 k_t(ξ)): each read with its
        // contact's overlap (the others' ½ k_t |s|² below).
        let mindlin = c.tangential == TangentialKind::Mindlin;
        // History vectors per contact: the shear spring's at `h * hw`, a
        // rolling spring's after it (|M|² / (2 k_r(ξ)), `Epsd`).
        let hw = self.needs.history_width.max(1);
        let secant = |xi: f64, pc: &PairCoef, r_eff: f64| match c.normal {
            NormalKind::Hooke => pc.kn,
            NormalKind::Hertz => Hertz::of_contact(pc, r_eff, 1.0).kn * xi.sqrt(),
        };
        type Springs<'a> = Option<(&'a V3, Option<&'a V3>)>;
        let note = |acc: &mut Contacts, xi: f64, d: f64, pc: &PairCoef, r_eff: f64, h: Springs| {
            acc.contacts += 1;
            acc.max_ratio = acc.max_ratio.max(xi / d);
            let mut e = energy(xi, pc, r_eff);
            if let Some((s, roll)) = h.filter(|_| mindlin) {
                e += mindlin_energy(&Hertz::of_contact(pc, r_eff, 1.0), xi, s);
                if let Some(m) = roll {
                    e += epsd_energy(epsd_stiffness(pc, r_eff, secant(xi, pc, r_eff)), m);
                }
            }
            acc.elastic += e;
            e
        };
        // A contact's springs: its shear spring and, with a rolling spring,
        // that one.
        fn hist(v: &[V3], at: usize, hw: usize) -> Option<(&V3, Option<&V3>)> {
            let roll = if hw > 1 { v.get(at * hw + 1) } else { None };
            v.get(at * hw).map(|s| (s, roll))
        }
        // The springs of a bead that has none stored (near no wall), where
        // the model keeps any.
        let (zero, hist_kept) = ([V3::zeros(); 5], self.needs.history);
        fn walls_of(
            v: &[[V3; 5]],
            at: usize,
            slot: usize,
            hw: usize,
        ) -> Option<(&V3, Option<&V3>)> {
            let roll = if hw > 1 { v.get(at * hw + 1) } else { None };
            v.get(at * hw).map(|s| (&s[slot], roll.map(|r| &r[slot])))
        }
        // The beads' contacts, block by block of the list (in parallel),
        // each block's sums from zero, added in block order: the same bits
        // whatever the thread count (and, a bed of one block, the serial
        // sum's).
        let bead_block = |range: std::ops::Range<usize>| {
            let mut acc = Contacts::default();
            for i in range {
                for k in
                    self.nl.start[i] as usize..self.nl.start.get(i + 1).map_or(0, |&e| e as usize)
                {
                    let j = self.nl.nbr[k] as usize;
                    let r = (b.x[i] - b.x[j]).norm();
                    if let Some((xi, d, r_eff)) = spheres(b.radius[i], b.radius[j], r) {
                        note(
                            &mut acc,
                            xi,
                            d,
                            &c.bead_bead,
                            r_eff,
                            hist(&self.shear, k, hw),
                        );
                    }
                }
                for &(slot, axis, pos, sign) in c.walls.planes() {
                    let xi = b.radius[i] - sign * (b.x[i][axis] - pos);
                    if xi > 0.0 {
                        let s = match self.wall_slot_of(i) {
                            Some(at) => walls_of(&self.wall_shear, at, slot, hw),
                            None => {
                                hist_kept.then_some((&zero[slot], (hw > 1).then_some(&zero[slot])))
                            }
                        };
                        acc.elastic_walls += note(
                            &mut acc,
                            xi,
                            2.0 * b.radius[i],
                            &c.bead_wall,
                            b.radius[i],
                            s,
                        );
                    }
                }
            }
            acc
        };
        let blocks = &self.nl.blocks;
        let parts: Vec<Contacts> =
            if blocks.len() < 2 || blocks[blocks.len() - 1] as usize != b.len() {
                // No list yet (or not of these beads): one block.
                vec![bead_block(0..b.len())]
            } else if self.threads() > 1 {
                use rayon::prelude::*;
                blocks
                    .par_windows(2)
                    .map(|w| bead_block(w[0] as usize..w[1] as usize))
                    .collect()
            } else {
                blocks
                    .windows(2)
                    .map(|w| bead_block(w[0] as usize..w[1] as usize))
                    .collect()
            };
        let mut all = Contacts::default();
        for p in &parts {
            all.contacts += p.contacts;
            all.max_ratio = all.max_ratio.max(p.max_ratio);
            all.elastic += p.elastic;
            all.elastic_walls += p.elastic_walls;
        }
        // Then the large bodies' contacts, after the beads'.
        let lg = &self.large;
        for k in 0..lg.len() {
            for slot in self.cand_start[k]..self.cand_start[k + 1] {
                let i = self.cand[slot] as usize;
                let r = (b.x[i] - lg.x[k]).norm();
                if let Some((xi, d, r_eff)) = spheres(b.radius[i], lg.radius[k], r) {
                    note(
                        &mut all,
                        xi,
                        d,
                        &c.ball_bead,
                        r_eff,
                        hist(&self.large_shear, slot, hw),
                    );
                }
            }
            for &(slot, axis, pos, sign) in c.walls.planes() {
                let xi = lg.radius[k] - sign * (lg.x[k][axis] - pos);
                if xi > 0.0 {
                    let s = walls_of(&self.large_wall_shear, k, slot, hw);
                    all.elastic_walls += note(
                        &mut all,
                        xi,
                        2.0 * lg.radius[k],
                        &c.ball_wall,
                        lg.radius[k],
                        s,
                    );
                }
            }
        }
        let Contacts {
            contacts,
            max_ratio,
            mut elastic,
            mut elastic_walls,
        } = all;
        if self.needs.history && !mindlin {
            let spring = |kt: f64, s: &V3| 0.5 * kt * s.norm_squared();
            elastic += self
                .shear
                .iter()
                .map(|s| spring(c.bead_bead.kt, s))
                .sum::<f64>();
            for ws in &self.wall_shear {
                let e = ws.iter().map(|s| spring(c.bead_wall.kt, s)).sum::<f64>();
                elastic += e;
                elastic_walls += e;
            }
            elastic += self
                .large_shear
                .iter()
                .map(|s| spring(c.ball_bead.kt, s))
                .sum::<f64>();
            for ws in &self.large_wall_shear {
                let e = ws.iter().map(|s| spring(c.ball_wall.kt, s)).sum::<f64>();
                elastic += e;
                elastic_walls += e;
            }
        }
        let mut potential = 0.0;
        if let Some(g) = c.gravity {
            for i in 0..b.len() {
                potential -= b.mass[i] * g.dot(&b.x[i]);
            }
            for i in 0..lg.len() {
                potential -= lg.mass[i] * g.dot(&lg.x[i]);
            }
        }
        let ball = (!lg.is_empty()).then(|| BallObs {
            speed: lg.v[0].norm(),
            z: lg.x[0].z,
            depth: surface.map(|s| s - (lg.x[0].z - lg.radius[0])),
        });
        let obs = Obs {
            t: self.time,
            kinetic_energy: b.kinetic_energy() + lg.kinetic_energy(),
            potential_energy: potential,
            elastic_energy: elastic,
            dissipated_energy: 0.0,
            energy_residual: 0.0,
            max_overlap_ratio: max_ratio,
            contacts,
            ball,
        };
        let raw = EnergyRaw {
            dissipates: self.needs.dissipation,
            work: self.bead_work() + Bodies::total(&lg.work),
            wall_work: Bodies::total(&b.wall_work) + Bodies::total(&lg.wall_work),
            dashpot: Bodies::total(&b.dashpot) + Bodies::total(&lg.dashpot),
            elastic_walls,
        };
        (obs, raw)
    }

    /// The contacts' work on the beads since the world was made [J]. Where
    /// it is summed telescoped (`Needs::telescoped`), each step adds
    /// ½ F(t)·(x(t+dt) − x(t−dt)), the start ½ F(0)·(x(dt) − x(0)): that is
    /// the trapezoid ½ (F(t−dt) + F(t))·(x(t) − x(t−dt)) summed up to now,
    /// plus the open end ½ F(t)·(x(t+dt) − x(t)), taken off here (F from
    /// the stored acceleration, x(t+dt) the prediction in `xn`). So the hot
    /// loop no longer rebuilds the last step's force (a_old − g)·m.
    fn bead_work(&self) -> f64 {
        let b = &self.beads;
        let mut w = Bodies::total(&b.work);
        if self.needs.telescoped {
            let g = self.model.gravity.unwrap_or_else(V3::zeros);
            for i in 0..b.len() {
                w -= 0.5 * ((b.a[i] - g) * b.mass[i]).dot(&(b.xn[i] - b.x[i]));
            }
        }
        w
    }

    /// The largest drop of potential energy the bodies can make from where
    /// they are [J]: each body down to the lowest place the walls leave it
    /// (resting on the floor, against the side walls gravity points to), a
    /// body already lower counting zero, and below that, into the walls'
    /// springs. `None` when gravity points where no wall bounds the drop
    /// (no floor, or gravity up: the drop is then unbounded); zero without
    /// gravity.
    ///
    /// Into the springs: a body sinks ξᵢ into a wall, releasing mᵢ g ξᵢ,
    /// and the springs can hold no more than all the energy there is, A =
    /// D + Σ mᵢ g ξᵢ (D the drop down to the walls), so ½ kᵢ ξᵢ² summed is
    /// at most A. By Cauchy–Schwarz Σ mᵢ g ξᵢ ≤ √(c A) with c =
    /// 2 Σ (mᵢ g)²/kᵢ, whence A ≤ D + (c + √(c² + 4 c D))/2. Tight for a
    /// body released at rest just touching the floor, undamped: it sinks to
    /// 2 m g/k, a drop of 2 (m g)²/k = c.
    pub fn potential_drop_bound(&self) -> Option<f64> {
        let Some(g) = self.model.gravity else {
            return Some(0.0);
        };
        let walls = self.model.walls;
        let mut drop = 0.0;
        // Σ (m g)²/k over the bodies and the walls that stop them.
        let mut c = 0.0;
        for (b, k) in [
            (&self.beads, self.model.bead_wall.kn),
            (&self.large, self.model.ball_wall.kn),
        ] {
            for i in 0..b.len() {
                let (x, r) = (b.x[i], b.radius[i]);
                let mut d = 0.0;
                for axis in 0..3 {
                    let ga = g[axis];
                    if ga == 0.0 {
                        continue;
                    }
                    // The lowest reachable coordinate along gravity's pull.
                    let low = match (axis, ga < 0.0) {
                        (2, true) if walls.floor => r,
                        (0 | 1, true) => walls.side.map(|_| r)?,
                        (0 | 1, false) => walls.side.map(|w| w - r)?,
                        _ => return None,
                    };
                    d += b.mass[i] * ga * (low - x[axis]);
                    if k > 0.0 {
                        c += (b.mass[i] * ga).powi(2) / k;
                    }
                }
                drop += d.max(0.0);
            }
        }
        let c = 2.0 * c;
        Some(drop + 0.5 * (c + (c * c + 4.0 * c * drop).sqrt()))
    }

    /// Highest bead centre, and highest bead top (centre + radius).
    pub fn bed_top(&self) -> Option<(f64, f64)> {
        let b = &self.beads;
        highest(b.x.iter().zip(&b.radius).map(|(x, &r)| (x.z, r)))
    }

    /// The first body found outside the box, as a description.
    pub fn escaped(&self, escape_height: f64) -> Option<String> {
        if self.model.profile == Profile::StudyCode {
            return super::study::escaped(&self.beads, &self.large, self.model.walls.side);
        }
        let walls = self.model.walls;
        if !walls.any() {
            return None;
        }
        let check = |kind: &str, bodies: &Bodies| {
            for i in 0..bodies.len() {
                let p = bodies.x[i];
                let out_side = walls
                    .side
                    .is_some_and(|w| p.x < 0.0 || p.x > w || p.y < 0.0 || p.y > w);
                let out_floor = walls.floor && p.z < 0.0;
                if out_side || out_floor || p.z > escape_height || !p.iter().all(|c| c.is_finite())
                {
                    return Some(format!(
                        "{kind} {} left the box at ({:.4}, {:.4}, {:.4}) m",
                        bodies.id[i], p.x, p.y, p.z
                    ));
                }
            }
            None
        };
        check("bead", &self.beads).or_else(|| check("ball", &self.large))
    }

    /// Every body as it stands: the beads, then the large bodies.
    pub fn bodies(&self) -> Vec<BodyInit> {
        let mut all = self.beads.to_init(Material::Bead);
        all.extend(self.large.to_init(Material::Ball));
        all
    }

    /// [`World::bodies`] of a world that is done with: its neighbour list,
    /// springs and slots go first, so the bodies' plain copy is made
    /// beside the bodies' arrays only, not beside the whole world.
    pub fn into_bodies(self) -> Vec<BodyInit> {
        let (beads, large) = self.into_arrays();
        let mut all = beads.to_init(Material::Bead);
        all.extend(large.inits(Material::Ball));
        all
    }

    /// The bodies' arrays; the rest of the world is dropped on return.
    fn into_arrays(self) -> (Bodies, Bodies) {
        (self.beads, self.large)
    }

    /// Append a body as a large body (the ball), then restart the integrator.
    pub fn add_large(&mut self, body: BodyInit) {
        let mut all = self.bodies();
        all.push(BodyInit {
            material: Material::Ball,
            ..body
        });
        let (time, counters, timing) = (self.time, self.counters, self.timing);
        *self = World::new(self.model, &all);
        self.time = time;
        self.counters = counters;
        self.timing = timing;
    }
}

#[cfg(test)]
mod tests {
    //! Every combination of sub-models runs a scene with walls, a floor, a
    //! ball and a bed, in this unit-test build where every raw-pointer index
    //! is checked against its buffer (see `kernels::Ptr`): a buffer sized
    //! under one declaration and indexed under another panics here.
    use super::*;
    use crate::engine::generate::generate_bed;
    use crate::engine::run::ball_body;
    use crate::scenario::Params;

    fn scene(tangential: TangentialKind, scheme: SchemeKind, gamma: f64, clamp: bool) -> World {
        let mut p = Params::default();
        p.bed.count = 120;
        p.container.side = 0.15;
        p.bead.gamma = gamma;
        p.wall.gamma = gamma;
        p.ball.gamma = gamma;
        p.ball.wall_gamma = gamma;
        p.ball.diameter = 0.05;
        p.ball.mass = 1.0;
        p.contact.tangential = tangential;
        p.contact.clamp = clamp;
        p.integrator.scheme = scheme;
        let bodies = generate_bed(&p, 3).unwrap();
        let mut w = World::new(Model::from_params(&p), &bodies);
        let top = w.bed_top().map(|t| t.0);
        let mut ball = ball_body(&p, top, 999);
        ball.pos.z -= p.ball.gap + 0.01;
        w.add_large(ball);
        w
    }

    /// Only the beads near a wall carry wall springs, and a bead's springs
    /// survive a list build while it stays near: a bead sliding on the
    /// floor steps alike with and without a rebuild in between, and a bead
    /// in mid-air, far from every wall, has none stored.
    #[test]
    fn wall_springs_are_stored_for_beads_near_a_wall_and_kept_over_a_build() {
        use crate::scenario::params::Material;
        let mut p = Params::default();
        p.contact.tangential = TangentialKind::Coulomb;
        let r = 0.0075;
        let bead = |id: u32, pos: V3, vel: V3| BodyInit {
            id,
            pos,
            vel,
            omega: V3::zeros(),
            radius: r,
            mass: 0.085,
            material: Material::Bead,
        };
        let beads = [
            bead(0, V3::new(0.2, 0.2, r - 1e-5), V3::new(0.02, 0.0, 0.0)),
            bead(1, V3::new(0.2, 0.2, 0.2), V3::zeros()),
        ];
        let mut w = World::new(Model::from_params(&p), &beads);
        for _ in 0..20 {
            w.step();
        }
        let hw = w.needs.history_width.max(1);
        assert_eq!(w.wall_slot[1], NO_SLOT, "the bead in mid-air");
        assert_eq!(w.wall_shear.len(), hw, "one bead's springs");
        let at = w.wall_slot[0] as usize * hw;
        let floor = w.wall_shear[at];
        assert!(floor.iter().any(|s| s.norm() > 0.0), "{floor:?}");
        let mut rebuilt = w.clone();
        rebuilt.list_dirty = true;
        let builds = rebuilt.counters.list_builds;
        for _ in 0..5 {
            w.step();
            rebuilt.step();
        }
        assert_eq!(rebuilt.counters.list_builds, builds + 1);
        assert_eq!(w.counters.list_builds, builds);
        let (a, b) = (
            w.wall_slot[0] as usize * hw,
            rebuilt.wall_slot[0] as usize * hw,
        );
        assert_eq!(w.wall_shear[a], rebuilt.wall_shear[b]);
        assert_eq!(w.beads.x, rebuilt.beads.x);
        assert_ne!(w.wall_shear[a], floor, "the spring moved on");
        // A snapshot keeps every bead's springs, zero for the bead in the air.
        let all = w.wall_springs_per_bead();
        assert_eq!(all.len(), 2 * hw);
        assert_eq!(all[0], w.wall_shear[a]);
        assert_eq!(all[hw], [V3::zeros(); 5]);
        // So with the last wall force (the wall book's): by wall slot, none
        // stored per bead, kept over the build; a snapshot's per-bead form
        // has the bead in the air's zero.
        assert!(w.beads.wall_f.is_empty() && w.beads.wall_t.is_empty());
        assert_eq!(w.wall_last.len(), 1, "one bead's last wall force");
        let (a, b) = (w.wall_slot[0] as usize, rebuilt.wall_slot[0] as usize);
        assert!(w.wall_last[a][0].z > 0.0, "{:?}", w.wall_last[a]);
        assert!(w.wall_last[a][1].norm() > 0.0, "the floor's torque");
        assert_eq!(w.wall_last[a], rebuilt.wall_last[b]);
        assert_eq!(w.beads.wall_work, rebuilt.beads.wall_work);
        let (f, t) = w.wall_last_per_bead();
        assert_eq!((f[0], t[0]), (w.wall_last[a][0], w.wall_last[a][1]));
        assert_eq!((f[1], t[1]), (V3::zeros(), V3::zeros()));
    }

    /// The ball keeps springs with its candidates only, and carries them
    /// over a new draw of its candidates: a ball sliding on a bead steps
    /// alike with and without a draw in between.
    #[test]
    fn the_balls_springs_are_kept_with_its_candidates_over_a_draw() {
        use crate::scenario::params::Material;
        let mut p = Params::default();
        p.contact.tangential = TangentialKind::Coulomb;
        let (r, rb) = (0.0075, 0.02);
        let body = |id: u32, pos: V3, vel: V3, radius: f64, material: Material| BodyInit {
            id,
            pos,
            vel,
            omega: V3::zeros(),
            radius,
            mass: if material == Material::Ball {
                0.3
            } else {
                0.085
            },
            material,
        };
        let bodies = [
            body(0, V3::new(0.2, 0.2, r), V3::zeros(), r, Material::Bead),
            body(1, V3::new(0.05, 0.05, 0.3), V3::zeros(), r, Material::Bead),
            body(2, V3::new(0.1, 0.3, r), V3::zeros(), r, Material::Bead),
            body(
                3,
                V3::new(0.2, 0.2, 2.0 * r + rb - 1e-5),
                V3::new(0.03, 0.0, 0.0),
                rb,
                Material::Ball,
            ),
        ];
        let mut w = World::new(Model::from_params(&p), &bodies);
        for _ in 0..20 {
            w.step();
        }
        let hw = w.needs.history_width;
        assert_eq!(w.cand, [0], "the bead under the ball, no other");
        assert_eq!(w.large_shear.len(), hw, "springs for the candidate only");
        let spring = w.large_shear[0];
        assert!(spring.norm() > 0.0, "{spring:?}");
        let mut drawn = w.clone();
        drawn.cand_ref[0] = V3::repeat(1.0);
        let draws = drawn.counters.candidate_builds;
        for _ in 0..5 {
            w.step();
            drawn.step();
        }
        assert_eq!(drawn.counters.candidate_builds, draws + 1);
        assert_eq!(w.counters.candidate_builds, draws);
        assert_eq!(w.large_shear, drawn.large_shear);
        assert_ne!(w.large_shear[0], spring, "the spring moved on");
        assert_eq!(w.large.x, drawn.large.x);
        assert_eq!(w.beads.x, drawn.beads.x);
        // A snapshot's form: every bead's spring with the ball, zero for
        // the beads that are no candidates.
        let all = w.large_springs_per_bead();
        assert_eq!(all.len(), 3 * hw);
        assert_eq!(all[0], w.large_shear[0]);
        assert!(all[hw..].iter().all(|s| *s == V3::zeros()));
    }

    #[test]
    fn every_sub_model_combination_stays_in_its_buffers() {
        for t in [
            TangentialKind::Paper,
            TangentialKind::None,
            TangentialKind::Coulomb,
        ] {
            for s in SchemeKind::ALL {
                for (gamma, clamp) in [(0.0, false), (100.0, true), (100.0, false)] {
                    let mut w = scene(t, s, gamma, clamp);
                    for _ in 0..400 {
                        w.step();
                    }
                    let o = w.observe(None);
                    assert!(o.kinetic_energy.is_finite(), "{t:?} {s:?}");
                    assert!(o.contacts > 0, "{t:?} {s:?}: no contact");
                }
            }
        }
    }

    /// A bead released at rest just touching the floor, undamped, sinks to
    /// 2 m g/k and back: its largest drop of potential energy, 2 (m g)²/k,
    /// is the bound, which is then tight; a bead higher up adds its fall.
    #[test]
    fn the_drop_bound_counts_the_sinking_into_the_floor_and_is_tight() {
        use crate::scenario::params::Material;
        let mut p = Params::default();
        p.wall.gamma = 0.0;
        p.bead.gamma = 0.0;
        let (r, m) = (0.0075, 0.085);
        let bead = |z: f64| BodyInit {
            id: 0,
            pos: V3::new(0.2, 0.2, z),
            vel: V3::zeros(),
            omega: V3::zeros(),
            radius: r,
            mass: m,
            material: Material::Bead,
        };
        let mut w = World::new(Model::from_params(&p), &[bead(r)]);
        let g = -p.gravity.vector[2];
        let bound = w.potential_drop_bound().unwrap();
        let closed = 2.0 * (m * g).powi(2) / p.wall.kn;
        assert!(
            (bound - closed).abs() <= 1e-12 * closed,
            "{bound} against {closed}"
        );
        let pe0 = w.observe(None).potential_energy;
        let mut most = 0.0f64;
        for _ in 0..2000 {
            w.step();
            most = most.max(pe0 - w.observe(None).potential_energy);
        }
        // The integration's own error (ω dt = 0.05 here) may pass it by a hair.
        assert!(most <= 1.001 * bound, "dropped {most} J, bound {bound} J");
        assert!(
            most > 0.99 * bound,
            "dropped {most} J, bound {bound} J: not tight"
        );
        // 1 cm higher: the fall on top, and the sinking it then allows.
        let fall = m * g * 0.01;
        let w = World::new(Model::from_params(&p), &[bead(r + 0.01)]);
        let b = w.potential_drop_bound().unwrap();
        assert!(b > fall + closed && b < fall + closed + 2.0 * (closed * fall).sqrt() + closed);
    }

    /// A bed large enough to be stepped in parallel chunks (`SERIAL_BELOW`
    /// beads or more), on two threads, in this build where every unchecked
    /// read is checked: a chunk's pairs reach partners past its own beads.
    #[test]
    fn a_bed_stepped_in_parallel_chunks_stays_in_its_buffers() {
        let mut p = Params::default();
        p.bed.count = SERIAL_BELOW + 200;
        p.container.side = 0.3;
        p.contact.tangential = TangentialKind::Coulomb;
        let bodies = generate_bed(&p, 5).unwrap();
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        pool.install(|| {
            let mut w = World::new(Model::from_params(&p), &bodies);
            assert_eq!(w.threads(), 2);
            for _ in 0..50 {
                w.step();
            }
            assert!(w.observe(None).kinetic_energy.is_finite());
        });
    }

    /// A pair whose list is rebuilt while it touches carries its shear
    /// spring over the build; if it parts on that very step, the spring
    /// must still be cleared (the pair pass leaves pairs that were apart
    /// untouched, so the build flags the carried spring), and a later
    /// contact starts from zero.
    #[test]
    fn a_pair_parting_as_its_list_is_rebuilt_leaves_no_spring() {
        use crate::scenario::params::Material;
        let mut p = Params::default();
        p.contact.tangential = TangentialKind::Coulomb;
        let r = 0.0075;
        let bead = |x: f64, vy: f64| BodyInit {
            id: 0,
            pos: V3::new(x, 0.2, 0.2),
            vel: V3::new(0.0, vy, 0.0),
            omega: V3::zeros(),
            radius: r,
            mass: 0.085,
            material: Material::Bead,
        };
        // Overlapping by 1e-4 m and sliding past each other at 0.1 m/s.
        let mut w = World::new(
            Model::from_params(&p),
            &[bead(0.2, 0.0), bead(0.2 + 2.0 * r - 1e-4, 0.1)],
        );
        for _ in 0..3 {
            w.step();
        }
        assert_eq!(w.nl.pairs(), 1);
        assert!(w.shear[0].norm() > 0.0, "no spring built up");
        // Next step: the second bead 1 mm clear of the first (still listed)
        // and the list rebuilt.
        w.beads.xn[1] = w.beads.xn[0] + V3::new(2.0 * r + 1e-3, 0.0, 0.0);
        w.list_dirty = true;
        w.step();
        assert_eq!(w.nl.pairs(), 1, "the pair is still listed");
        assert_eq!(w.shear[0], V3::zeros(), "the parted pair kept its spring");
    }

    /// A bead headed for a side wall from a gap smaller than half the skin
    /// touches it before the list is rebuilt: the gather tests the walls
    /// only for beads marked at the build (`mark_wall_near`), so this one
    /// must be marked, and bounce as off any wall (its overlap about
    /// v₀/ω₀ = 1e-4 m, its speed back no more than it came in with).
    #[test]
    fn a_bead_reaching_a_wall_between_list_builds_bounces_off_it() {
        use crate::scenario::params::Material;
        let p = Params::default();
        let (r, m, v0) = (0.0075, 0.085, 0.5);
        let bead = BodyInit {
            id: 0,
            pos: V3::new(r + p.neighbor.skin / 4.0, 0.2, 0.2),
            vel: V3::new(-v0, 0.0, 0.0),
            omega: V3::zeros(),
            radius: r,
            mass: m,
            material: Material::Bead,
        };
        let mut w = World::new(Model::from_params(&p), &[bead]);
        let (mut min_x, mut builds_at_touch) = (f64::MAX, None);
        for _ in 0..400 {
            w.step();
            min_x = min_x.min(w.beads.x[0].x);
            if min_x < r && builds_at_touch.is_none() {
                builds_at_touch = Some(w.list_stats().1);
            }
        }
        assert_eq!(
            builds_at_touch,
            Some(1),
            "touched after the first build only"
        );
        let omega0 = (p.wall.kn / m).sqrt();
        assert!(
            r - min_x < 2.0 * v0 / omega0,
            "overlap {:.3e} m, closed form {:.3e} m",
            r - min_x,
            v0 / omega0
        );
        let vx = w.beads.v[0].x;
        assert!(vx > 0.0 && vx <= v0, "speed back {vx} m/s (in: {v0})");
    }
}
