//! Snapshots: the whole state a run needs to continue, taken between two
//! steps and restored into a world that then takes exactly the steps the
//! uninterrupted run takes (bit-identical series).
//!
//! What is saved, and why it is enough:
//! - every body buffer that carries state from one step to the next:
//!   position, the predicted position of the next step (`xn`), velocity and
//!   its force-evaluation copy, acceleration, the integrator's history
//!   (each [`Scheme`](super::integrate::Scheme) declares how many vectors
//!   per body: Beeman's a_prev, Gear's higher derivatives, their spin
//!   history), angular velocity and acceleration, the energy book's
//!   per-body sums (the contacts' work, the walls' work and last force and
//!   torque, the dashpots' count, the study's last displacement);
//! - the tangential springs of every listed pair, of every bead and wall,
//!   of every large body with every bead and with the walls;
//! - the neighbour list as the positions it was built from (`x_ref`): the
//!   list is a pure function of them (and the radii and skin), so restoring
//!   rebuilds the very same list, pair order included, and the pair springs
//!   above go back into its slots unchanged; the candidate lists of the
//!   large bodies and the positions they were drawn at are saved as they
//!   are. Nothing else is rebuilt, so both paths take the same arithmetic
//!   and a run with checkpoints on steps exactly as one with them off;
//! - the step counters, the distance moved since the last list build, and
//!   the phase's stop-rule window (the kinetic energy at the last check) and
//!   energy book.
//!
//! The pair and candidate force slots are saved too: the energy book reads
//! each slot's force of the last step before the step overwrites it (a
//! contact that began or ended). Scratch buffers (torque slots, chunk
//! plans) are written before they are read in every step and are not saved. A snapshot is plain data with
//! serde derives: the caller chooses the encoding and where it goes (the
//! engine knows no files).

use serde::{Deserialize, Serialize};

use super::V3;
use super::bodies::{Bodies, BodyInit};
use super::kernels::HELD_FORCE;
use super::observe::Phase;
use super::outcome::{EnergyBook, PhaseOutcome, PreparedBed};
use super::study::stop::StudyStop;
use super::world::{Counters, Model, World};
use crate::scenario::params::Material;

type P3 = [f64; 3];

fn p3s(v: &[V3]) -> Vec<P3> {
    v.iter().map(|x| [x.x, x.y, x.z]).collect()
}
fn v3s(v: &[P3]) -> Vec<V3> {
    v.iter().map(|x| V3::new(x[0], x[1], x[2])).collect()
}

/// Where a phase's step loop stands, besides the world.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Cursor {
    /// Kinetic energy at the last stop-rule check (the stagnation window).
    pub ke_prev: f64,
    pub book: EnergyBook,
    /// The study's stop rule and its window of energies (profile
    /// `study-code`; `None` otherwise).
    #[serde(default)]
    pub study: Option<StudyStop>,
}

/// What a shot started from, kept so a resumed shot stores the same bed,
/// settle outcome and counts.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ShotStart {
    pub bed: Vec<BodyRow>,
    pub settle: Option<PhaseOutcome>,
    pub particle_steps: u64,
    /// Bed surface height for the ball's depth.
    pub surface: Option<f64>,
}

impl ShotStart {
    pub fn of(bed: &PreparedBed, surface: Option<f64>) -> Self {
        ShotStart {
            bed: bed.bodies.iter().map(BodyRow::from).collect(),
            settle: bed.outcome.clone(),
            particle_steps: bed.particle_steps,
            surface,
        }
    }
    /// The prepared bed again (without its settle samples: those are in
    /// the series the caller saved).
    pub fn prepared(&self) -> PreparedBed {
        PreparedBed {
            bodies: self.bed.iter().map(BodyInit::from).collect(),
            samples: Vec::new(),
            outcome: self.settle.clone(),
            particle_steps: self.particle_steps,
            wall_time_s: 0.0,
        }
    }
}

/// A [`BodyInit`] as plain data.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct BodyRow {
    pub id: u32,
    pub pos: P3,
    pub vel: P3,
    pub omega: P3,
    pub radius: f64,
    pub mass: f64,
    pub material: Material,
}

impl From<&BodyInit> for BodyRow {
    fn from(b: &BodyInit) -> Self {
        BodyRow {
            id: b.id,
            pos: [b.pos.x, b.pos.y, b.pos.z],
            vel: [b.vel.x, b.vel.y, b.vel.z],
            omega: [b.omega.x, b.omega.y, b.omega.z],
            radius: b.radius,
            mass: b.mass,
            material: b.material,
        }
    }
}

impl From<&BodyRow> for BodyInit {
    fn from(b: &BodyRow) -> Self {
        BodyInit {
            id: b.id,
            pos: V3::from(b.pos),
            vel: V3::from(b.vel),
            omega: V3::from(b.omega),
            radius: b.radius,
            mass: b.mass,
            material: b.material,
        }
    }
}

/// The state buffers of one [`Bodies`].
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct BodiesState {
    pub id: Vec<u32>,
    pub radius: Vec<f64>,
    pub mass: Vec<f64>,
    pub x: Vec<P3>,
    pub xn: Vec<P3>,
    pub v: Vec<P3>,
    pub vp: Vec<P3>,
    pub a: Vec<P3>,
    pub hist: Vec<P3>,
    pub w: Vec<P3>,
    pub wp: Vec<P3>,
    pub alpha: Vec<P3>,
    pub spin_hist: Vec<P3>,
    #[serde(default)]
    pub work: Vec<f64>,
    #[serde(default)]
    pub dashpot: Vec<f64>,
    #[serde(default)]
    pub wall_work: Vec<f64>,
    #[serde(default)]
    pub wall_f: Vec<P3>,
    #[serde(default)]
    pub wall_t: Vec<P3>,
    #[serde(default)]
    pub last_step: Vec<P3>,
}

impl BodiesState {
    fn of(b: &Bodies) -> Self {
        BodiesState {
            id: b.id.clone(),
            radius: b.radius.clone(),
            mass: b.mass.clone(),
            x: p3s(&b.x),
            xn: p3s(&b.xn),
            v: p3s(&b.v),
            vp: p3s(&b.vp),
            a: p3s(&b.a),
            hist: p3s(&b.hist),
            w: p3s(&b.w),
            wp: p3s(&b.wp),
            alpha: p3s(&b.alpha),
            spin_hist: p3s(&b.spin_hist),
            work: b.work.clone(),
            dashpot: b.dashpot.clone(),
            wall_work: b.wall_work.clone(),
            wall_f: p3s(&b.wall_f),
            wall_t: p3s(&b.wall_t),
            last_step: p3s(&b.last_step),
        }
    }

    fn init(&self, material: Material) -> Result<Vec<BodyInit>, SnapshotError> {
        let n = self.id.len();
        if self.radius.len() != n || self.mass.len() != n || self.x.len() != n {
            return Err(SnapshotError("body arrays of different lengths".into()));
        }
        Ok((0..n)
            .map(|i| BodyInit {
                id: self.id[i],
                pos: V3::from(self.x[i]),
                vel: V3::zeros(),
                omega: V3::zeros(),
                radius: self.radius[i],
                mass: self.mass[i],
                material,
            })
            .collect())
    }

    /// Put the state into `b` (made from [`BodiesState::init`] under the
    /// scene's layout), checking every buffer has the layout's size.
    fn apply(&self, b: &mut Bodies, what: &str) -> Result<(), SnapshotError> {
        fn put<T: Clone>(
            dst: &mut Vec<T>,
            src: Vec<T>,
            what: &str,
            field: &str,
        ) -> Result<(), SnapshotError> {
            if dst.len() != src.len() {
                return Err(SnapshotError(format!(
                    "{what}.{field} holds {} values where this scene's model needs {}",
                    src.len(),
                    dst.len()
                )));
            }
            *dst = src;
            Ok(())
        }
        put(&mut b.x, v3s(&self.x), what, "x")?;
        put(&mut b.xn, v3s(&self.xn), what, "xn")?;
        put(&mut b.v, v3s(&self.v), what, "v")?;
        put(&mut b.vp, v3s(&self.vp), what, "vp")?;
        put(&mut b.a, v3s(&self.a), what, "a")?;
        put(&mut b.hist, v3s(&self.hist), what, "hist")?;
        put(&mut b.w, v3s(&self.w), what, "w")?;
        put(&mut b.wp, v3s(&self.wp), what, "wp")?;
        put(&mut b.alpha, v3s(&self.alpha), what, "alpha")?;
        put(&mut b.spin_hist, v3s(&self.spin_hist), what, "spin_hist")?;
        put(&mut b.work, self.work.clone(), what, "work")?;
        put(&mut b.dashpot, self.dashpot.clone(), what, "dashpot")?;
        put(&mut b.wall_work, self.wall_work.clone(), what, "wall_work")?;
        if b.layout.wall_last {
            put(&mut b.wall_f, v3s(&self.wall_f), what, "wall_f")?;
            put(&mut b.wall_t, v3s(&self.wall_t), what, "wall_t")?;
        }
        put(&mut b.last_step, v3s(&self.last_step), what, "last_step")?;
        Ok(())
    }
}

/// Everything of a [`World`] that carries from one step to the next.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct WorldState {
    pub beads: BodiesState,
    pub large: BodiesState,
    pub time: f64,
    pub steps: u64,
    pub list_builds: u64,
    pub candidate_builds: u64,
    pub list_dirty: bool,
    pub pending_maxd2: f64,
    /// Positions of the beads at the last list build, and its count.
    pub x_ref: Vec<P3>,
    pub nl_builds: u64,
    pub shear: Vec<P3>,
    pub wall_shear: Vec<[P3; 5]>,
    pub large_wall_shear: Vec<[P3; 5]>,
    pub large_shear: Vec<P3>,
    pub cand: Vec<u32>,
    pub cand_start: Vec<usize>,
    pub cand_ref: Vec<P3>,
    /// Per listed pair, in the list's order: whether it touched at the last
    /// step (the energy book's switching term reads it).
    #[serde(default)]
    pub touched: Vec<bool>,
    /// The last step's candidate forces, slot by slot.
    #[serde(default)]
    pub cand_f: Vec<P3>,
}

/// A snapshot that does not fit the scene it is restored into.
#[derive(Debug, Clone, thiserror::Error)]
#[error("snapshot does not fit this scene: {0}")]
pub struct SnapshotError(pub String);

impl World {
    /// The state of this world, to continue from with [`World::restore`].
    /// Call it between two steps (never before the first).
    pub fn snapshot(&self) -> WorldState {
        let five = |v: &[[V3; 5]]| -> Vec<[P3; 5]> {
            v.iter()
                .map(|s| std::array::from_fn(|k| [s[k].x, s[k].y, s[k].z]))
                .collect()
        };
        // The beads' last wall forces in their per-bead form (the world
        // keeps those of the beads near a wall only).
        let mut beads = BodiesState::of(&self.beads);
        let (wall_f, wall_t) = self.wall_last_per_bead();
        (beads.wall_f, beads.wall_t) = (p3s(&wall_f), p3s(&wall_t));
        WorldState {
            beads,
            large: BodiesState::of(&self.large),
            time: self.time,
            steps: self.counters.steps,
            list_builds: self.counters.list_builds,
            candidate_builds: self.counters.candidate_builds,
            list_dirty: self.list_dirty,
            pending_maxd2: self.pending_maxd2,
            x_ref: p3s(&self.nl.x_ref),
            nl_builds: self.nl.builds,
            shear: p3s(&self.shear),
            wall_shear: five(&self.wall_springs_per_bead()),
            large_wall_shear: five(&self.large_wall_shear),
            large_shear: p3s(&self.large_springs_per_bead()),
            cand: self.cand.clone(),
            cand_start: self.cand_start.clone(),
            cand_ref: p3s(&self.cand_ref),
            // (The study's kernels keep no flags: none touched, for them.)
            touched: (0..self.nl.pairs())
                .map(|k| self.touch.get(k).is_some_and(|&t| t & HELD_FORCE != 0))
                .collect(),
            cand_f: p3s(&self.cand_f),
        }
    }

    /// The world of `s` under `model` (the scene's, or its settle's): its
    /// next step is the step the snapshotted world would have taken.
    pub fn restore(model: Model, s: &WorldState) -> Result<World, SnapshotError> {
        let beads = s.beads.init(Material::Bead)?;
        let large = s.large.init(Material::Ball)?;
        let mut w = World::assemble(model, &beads, &large);
        s.beads.apply(&mut w.beads, "beads")?;
        s.large.apply(&mut w.large, "large")?;
        let n = w.beads.len();
        if s.x_ref.len() != n {
            return Err(SnapshotError(format!(
                "{} list positions for {n} beads",
                s.x_ref.len()
            )));
        }
        // The list of the last build, from the positions it was built from.
        let x_ref = v3s(&s.x_ref);
        w.nl.build(&x_ref, &w.beads.radius, None);
        w.nl.builds = s.nl_builds;
        let np = w.nl.pairs();
        let check = |what: &str, got: usize, want: usize| {
            if got == want {
                Ok(())
            } else {
                Err(SnapshotError(format!(
                    "{what}: {got} values where this scene needs {want}"
                )))
            }
        };
        check("shear", s.shear.len(), np * w.needs.history_width)?;
        check(
            "wall_shear",
            s.wall_shear.len(),
            if w.needs.history {
                w.wall_slot.len() * w.needs.history_width.max(1)
            } else {
                0
            },
        )?;
        // The beads' last wall forces, as the layout would store them per
        // bead.
        let book = w.needs.layout().dissipation && w.needs.walls;
        let rot = w.needs.rotation;
        check(
            "beads.wall_f",
            s.beads.wall_f.len(),
            if book { n } else { 0 },
        )?;
        check(
            "beads.wall_t",
            s.beads.wall_t.len(),
            if book && rot { n } else { 0 },
        )?;
        check(
            "large_wall_shear",
            s.large_wall_shear.len(),
            w.large_wall_shear.len(),
        )?;
        let per_bead = if w.needs.history {
            n * w.large.len() * w.needs.history_width
        } else {
            0
        };
        check("large_shear", s.large_shear.len(), per_bead)?;
        check("cand_start", s.cand_start.len(), w.cand_start.len())?;
        check("cand_ref", s.cand_ref.len(), w.cand_ref.len())?;
        let nc = s.cand_start.last().copied().unwrap_or(0);
        check("cand", s.cand.len(), nc)?;
        check("touched", s.touched.len(), np)?;
        check("cand_f", s.cand_f.len(), nc)?;
        if s.cand.iter().any(|&j| j as usize >= n) || s.cand_start.windows(2).any(|p| p[0] > p[1]) {
            return Err(SnapshotError("candidate lists out of range".into()));
        }
        let five = |v: &[[P3; 5]]| -> Vec<[V3; 5]> {
            v.iter()
                .map(|s| std::array::from_fn(|k| V3::from(s[k])))
                .collect()
        };
        w.shear = v3s(&s.shear);
        w.set_wall_springs_per_bead(five(&s.wall_shear));
        w.set_wall_last_per_bead(&v3s(&s.beads.wall_f), &v3s(&s.beads.wall_t));
        // (After the wall springs: the marking clears those of the beads
        // near no wall.)
        w.mark_wall_near();
        w.large_wall_shear = five(&s.large_wall_shear);
        w.cand = s.cand.clone();
        w.cand_start = s.cand_start.clone();
        w.set_large_springs_per_bead(&v3s(&s.large_shear));
        w.cand_ref = v3s(&s.cand_ref);
        w.cand_f = v3s(&s.cand_f);
        // The slots are zero (the pair pass writes each before the gather
        // reads it, or zeroes it where its pair has come apart).
        w.fpair = vec![V3::zeros(); w.nl.slots() * w.slot_width()];
        w.touch = s
            .touched
            .iter()
            .map(|&t| if t { HELD_FORCE } else { 0 })
            .collect();
        w.mark_held_shear();
        if w.needs.rotation {
            w.cand_t.resize(nc, V3::zeros());
        }
        if w.needs.damped {
            w.cand_p.resize(nc, 0.0);
        }
        w.time = s.time;
        w.counters = Counters {
            steps: s.steps,
            list_builds: s.list_builds,
            candidate_builds: s.candidate_builds,
            ..Counters::default()
        };
        w.list_dirty = s.list_dirty;
        w.pending_maxd2 = s.pending_maxd2;
        Ok(w)
    }
}

/// The state of a run between two steps of one of its phases: what the
/// engine hands a [`Sink`](super::Sink) to keep, and takes back in
/// [`resume`](super::run::resume).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Snapshot {
    pub phase: Phase,
    pub world: WorldState,
    pub cursor: Cursor,
    /// The shot's start (shot phase only).
    pub shot: Option<ShotStart>,
}

impl Snapshot {
    /// Phase order and step: a later snapshot of the same run is larger.
    pub fn progress(&self) -> (u8, u64) {
        (
            match self.phase {
                Phase::Settle => 0,
                Phase::Shot => 1,
            },
            self.world.steps,
        )
    }
}
