//! The world and its step: all state in plain sight, scratch buffers reused.
//!
//! One step (SPEC §3): predict every body, rebuild neighbour lists when a body
//! has moved half a skin, evaluate every force on the one predicted state,
//! then correct. Pair forces go to one slot per pair and are gathered per body
//! in a fixed order, so the result is bit-identical whatever the thread count.

use std::ops::Range;

use super::V3;
use super::bodies::{Bodies, BodyInit};
use super::contact::{
    CoulombTangential, NoTangential, PairCoef, PaperTangential, Tangential, contact,
};
use super::neighbor::VerletList;
use super::observe::{BallObs, Obs};
use super::schedule::Schedule;
use crate::scenario::params::{Material, Params, Scheme, Tangential as TangentialKind};

/// The box walls present in the scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Walls {
    /// Side walls at 0 and W in x and y, when present.
    pub side: Option<f64>,
    /// Floor at z = 0.
    pub floor: bool,
    /// The planes as (history slot, axis, position, inward sign), resolved once.
    planes: [(usize, usize, f64, f64); 5],
    count: usize,
}

impl Walls {
    pub fn new(side: Option<f64>, floor: bool) -> Self {
        let mut planes = [(0, 0, 0.0, 0.0); 5];
        let mut count = 0;
        if let Some(w) = side {
            for p in [
                (0, 0, 0.0, 1.0),
                (1, 0, w, -1.0),
                (2, 1, 0.0, 1.0),
                (3, 1, w, -1.0),
            ] {
                planes[count] = p;
                count += 1;
            }
        }
        if floor {
            planes[count] = (4, 2, 0.0, 1.0);
            count += 1;
        }
        Walls {
            side,
            floor,
            planes,
            count,
        }
    }
    /// Planes as (slot, axis, position, inward sign).
    #[inline(always)]
    pub fn planes(&self) -> &[(usize, usize, f64, f64)] {
        &self.planes[..self.count]
    }
    pub fn any(&self) -> bool {
        self.count > 0
    }
}

/// The sub-models and constants of a scene, resolved once.
#[derive(Debug, Clone, Copy)]
pub struct Model {
    pub tangential: TangentialKind,
    pub clamp: bool,
    /// Some pair has γ > 0 (otherwise the damping term is compiled out).
    pub damped: bool,
    pub scheme: Scheme,
    pub dt: f64,
    pub gravity: Option<V3>,
    pub walls: Walls,
    pub skin: f64,
    /// Use the AVX2 builds of the hot passes (detected at run time; results
    /// are bit-identical either way).
    pub simd: bool,
    pub bead_bead: PairCoef,
    pub bead_wall: PairCoef,
    pub ball_bead: PairCoef,
    pub ball_wall: PairCoef,
}

impl Model {
    pub fn from_params(p: &Params) -> Self {
        let g = V3::from(p.gravity.vector);
        let pairs = [
            p.bead.pair(),
            p.wall.pair(),
            p.ball.bead_pair(),
            p.ball.wall_pair(),
        ];
        Model {
            tangential: p.contact.tangential,
            clamp: p.contact.clamp,
            damped: pairs.iter().any(|c| c.gamma != 0.0),
            scheme: p.integrator.scheme,
            dt: p.integrator.dt,
            gravity: (g != V3::zeros()).then_some(g),
            walls: Walls::new(
                p.container.walls.then_some(p.container.side),
                p.container.floor,
            ),
            skin: p.neighbor.skin,
            simd: simd_available(),
            bead_bead: pairs[0].into(),
            bead_wall: pairs[1].into(),
            ball_bead: pairs[2].into(),
            ball_wall: pairs[3].into(),
        }
    }
    pub fn rotation(&self) -> bool {
        self.tangential == TangentialKind::Coulomb
    }
}

/// AVX2 and FMA present (x86-64 only).
pub fn simd_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Raw pointer for disjoint parallel writes: every index is written by
/// exactly one task.
#[derive(Clone, Copy)]
struct Ptr<T>(*mut T);
unsafe impl<T: Send> Send for Ptr<T> {}
unsafe impl<T: Send> Sync for Ptr<T> {}
impl<T> Ptr<T> {
    fn new(v: &mut [T]) -> Self {
        Ptr(v.as_mut_ptr())
    }
    /// # Safety
    /// `i` is in bounds and no other task touches it.
    #[allow(clippy::mut_from_ref)]
    #[inline(always)]
    unsafe fn at<'a>(self, i: usize) -> &'a mut T {
        unsafe { &mut *self.0.add(i) }
    }
    /// # Safety
    /// `i` is in bounds and no task writes it during this pass.
    #[inline(always)]
    unsafe fn get<'a>(self, i: usize) -> &'a T {
        unsafe { &*self.0.add(i) }
    }
}

/// Stage counters (wall-clock seconds are measured by the caller).
#[derive(Debug, Default, Clone, Copy)]
pub struct Counters {
    pub steps: u64,
    pub list_builds: u64,
    pub candidate_builds: u64,
}

// The two passes of a step, written once and compiled twice: for the
// baseline target and for AVX2 (chosen at run time, see `Model::simd`).
// Both run in one parallel region (see `schedule`): the pair pass on chunks
// of beads, a barrier, then the gather–correct–predict pass.
macro_rules! region_body {
    ($s:ident, $init:ident, $beeman:ident) => {{
        let dt = $s.model.dt;
        let g = $s.model.gravity.unwrap_or_else(V3::zeros);
        let walls = $s.model.walls;
        let (c, cw, cb) = ($s.model.bead_bead, $s.model.bead_wall, $s.model.ball_bead);
        let threads = $s.threads();
        let n = $s.beads.len();
        let nl = &$s.nl;
        let x_ref = &nl.x_ref;
        let (cand, cand_start) = (&$s.cand, &$s.cand_start);
        let lg = &$s.large;
        let b = &mut $s.beads;
        let (x, radius, inv_mass, inv_inertia) = (&b.x, &b.radius, &b.inv_mass, &b.inv_inertia);
        // Written by the pair pass (each slot by the chunk of its bead).
        let fp = Ptr::new(&mut $s.fpair);
        let tp = Ptr::new(&mut $s.tpair);
        let sp = Ptr::new(&mut $s.shear);
        let fo = Ptr::new(&mut $s.f_own);
        let to = Ptr::new(&mut $s.t_own);
        let cf = Ptr::new(&mut $s.cand_f);
        let ct = Ptr::new(&mut $s.cand_t);
        let lsh = Ptr::new(&mut $s.large_shear);
        // Read by the pair pass, written by the gather pass.
        let (vp, wp) = (Ptr::new(&mut b.vp), Ptr::new(&mut b.wp));
        // Written by the gather pass only.
        let (v, a, a_prev) = (
            Ptr::new(&mut b.v),
            Ptr::new(&mut b.a),
            Ptr::new(&mut b.a_prev),
        );
        let xn = Ptr::new(&mut b.xn);
        let (w, al, al_prev) = (
            Ptr::new(&mut b.w),
            Ptr::new(&mut b.alpha),
            Ptr::new(&mut b.alpha_prev),
        );
        let wsh = Ptr::new(&mut $s.wall_shear);
        // SAFETY (every Ptr use below): a chunk writes only the entries of
        // its own beads (pair slots are stored under their first bead's
        // reverse slot, candidate slots under their bead), entries written
        // in one pass are read only after the barrier, and `vp`/`wp` are
        // read in the pair pass and written in the gather pass only.
        let pair = |range: Range<usize>| {
            let mut dummy = V3::zeros();
            let (lo, hi) = (range.start, range.end);
            for i in range {
                let (xi, ri) = (x[i], radius[i]);
                let vi = unsafe { *vp.get(i) };
                let mut f_i = V3::zeros();
                let mut t_i = V3::zeros();
                for k in nl.start[i] as usize..nl.start[i + 1] as usize {
                    let j = nl.nbr[k] as usize;
                    let d = xi - x[j];
                    let r2 = d.norm_squared();
                    let rs = ri + radius[j];
                    let slot = nl.rev_slot[k] as usize;
                    let f = unsafe { fp.at(slot) };
                    if r2 >= rs * rs {
                        *f = V3::zeros();
                        if T::ROTATION {
                            unsafe { *tp.at(slot) = V3::zeros() };
                        }
                        if T::HISTORY {
                            unsafe { *sp.at(k) = V3::zeros() };
                        }
                        continue;
                    }
                    let r = r2.sqrt();
                    let nrm = d * (1.0 / r);
                    let mut vc = vi - unsafe { *vp.get(j) };
                    if T::ROTATION {
                        vc -= unsafe { *wp.get(i) * ri + *wp.get(j) * radius[j] }.cross(&nrm);
                    }
                    let shear = if T::HISTORY {
                        unsafe { sp.at(k) }
                    } else {
                        &mut dummy
                    };
                    let (fk, tq) = contact::<T, DAMP, CLAMP>(&c, rs - r, &nrm, &vc, shear, dt);
                    *f = fk;
                    f_i += fk;
                    if T::ROTATION {
                        unsafe { *tp.at(slot) = tq };
                        t_i += tq;
                    }
                }
                unsafe {
                    *fo.at(i) = f_i;
                    if T::ROTATION {
                        *to.at(i) = t_i;
                    }
                }
            }
            // Large bodies against the candidate beads of this chunk: the
            // force on the bead goes into its own-pair sum, the one on the
            // large body into the candidate's slot (summed in order later).
            for lb in 0..lg.len() {
                let (xb, vb, rb) = (lg.x[lb], lg.vp[lb], lg.radius[lb]);
                let list = &cand[cand_start[lb]..cand_start[lb + 1]];
                let first = list.partition_point(|&i| (i as usize) < lo);
                let last = list.partition_point(|&i| (i as usize) < hi);
                for m in first..last {
                    let i = list[m] as usize;
                    let slot = cand_start[lb] + m;
                    let d = x[i] - xb;
                    let r2 = d.norm_squared();
                    let rs = radius[i] + rb;
                    if r2 >= rs * rs {
                        unsafe {
                            *cf.at(slot) = V3::zeros();
                            if T::ROTATION {
                                *ct.at(slot) = V3::zeros();
                            }
                            if T::HISTORY {
                                *lsh.at(lb * n + i) = V3::zeros();
                            }
                        }
                        continue;
                    }
                    let r = r2.sqrt();
                    let nrm = d * (1.0 / r);
                    let mut vc = unsafe { *vp.get(i) } - vb;
                    if T::ROTATION {
                        vc -= (unsafe { *wp.get(i) } * radius[i] + lg.wp[lb] * rb).cross(&nrm);
                    }
                    let shear = if T::HISTORY {
                        unsafe { lsh.at(lb * n + i) }
                    } else {
                        &mut dummy
                    };
                    let (f, tq) = contact::<T, DAMP, CLAMP>(&cb, rs - r, &nrm, &vc, shear, dt);
                    unsafe {
                        *fo.at(i) += f;
                        *cf.at(slot) = f;
                        if T::ROTATION {
                            // n × F_t, like the pair slots; the gather scales by −R_i.
                            *to.at(i) += tq;
                            *ct.at(slot) = tq;
                        }
                    }
                }
            }
        };
        let gather = |range: Range<usize>| -> f64 {
            let mut dummy = [V3::zeros(); 5];
            let mut maxd2 = 0.0f64;
            for i in range {
                // Own pairs first (summed in the pair pass), then the
                // pairs where this bead is second, in ascending pair order.
                let mut f = unsafe { *fo.get(i) };
                let rev = nl.rev_start[i] as usize..nl.rev_start[i + 1] as usize;
                for m in rev.clone() {
                    f -= unsafe { *fp.get(m) };
                }
                let mut tq = V3::zeros();
                if T::ROTATION {
                    tq = unsafe { *to.get(i) };
                    for m in rev {
                        tq += unsafe { *tp.get(m) };
                    }
                    tq *= -radius[i];
                }
                let vpi = unsafe { vp.at(i) };
                let wpi = if T::ROTATION {
                    unsafe { *wp.at(i) }
                } else {
                    V3::zeros()
                };
                if walls.any() {
                    let shear = if T::HISTORY {
                        unsafe { wsh.at(i) }
                    } else {
                        &mut dummy
                    };
                    let (fw, tw) = wall_forces::<T, DAMP, CLAMP>(
                        &walls, &cw, &x[i], vpi, &wpi, radius[i], shear, dt,
                    );
                    f += fw;
                    tq += tw;
                }
                let a_new = f * inv_mass[i] + g;
                unsafe {
                    let (vi, ai, api) = (v.at(i), a.at(i), a_prev.at(i));
                    apply_at(vi, vpi, ai, api, a_new, $init, $beeman, dt);
                    let (xni, vpn) = predict_one(&x[i], vi, ai, api, dt, $beeman);
                    *xn.at(i) = xni;
                    *vpi = vpn;
                    if let Some(r) = x_ref.get(i) {
                        maxd2 = maxd2.max((xni - r).norm_squared());
                    }
                    if T::ROTATION {
                        let al_new = tq * inv_inertia[i];
                        let (wi, ali, alpi) = (w.at(i), al.at(i), al_prev.at(i));
                        apply_at(wi, &wpi, ali, alpi, al_new, $init, $beeman, dt);
                        *wp.at(i) = predict_spin(wi, ali, alpi, dt, $beeman);
                    }
                }
            }
            maxd2
        };
        $s.sched.region(threads, &pair, &gather)
    }};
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
    nl: VerletList,
    list_dirty: bool,
    /// Largest squared distance of a predicted bead position from `x_ref`.
    pending_maxd2: f64,
    /// Force on the second body of each listed pair, stored in reverse-list
    /// order (slot `rev_slot[k]`), so each bead reads its slots contiguously.
    fpair: Vec<V3>,
    tpair: Vec<V3>,
    /// Sum over each bead's own pairs (it is the first body), from the pair pass.
    f_own: Vec<V3>,
    t_own: Vec<V3>,
    shear: Vec<V3>,
    wall_shear: Vec<[V3; 5]>,
    large_wall_shear: Vec<[V3; 5]>,
    /// Candidate beads of every large body, ascending: large body `b` has
    /// `cand[cand_start[b]..cand_start[b + 1]]`, with one force (and torque)
    /// slot each.
    cand: Vec<u32>,
    cand_start: Vec<usize>,
    cand_f: Vec<V3>,
    cand_t: Vec<V3>,
    /// Positions of the large bodies when their candidates were drawn.
    cand_ref: Vec<V3>,
    /// Tangential history of large body `b` with bead `i` at `b * n + i`.
    large_shear: Vec<V3>,
    large_f: Vec<V3>,
    large_t: Vec<V3>,
    /// Chunks of the two parallel passes, balanced by the pairs each bead
    /// handles; re-planned when the lists or the thread count change. They
    /// change the schedule only, never a result.
    sched: Schedule,
}

impl World {
    /// Assemble a world from a model and bodies. Balls become large bodies.
    pub fn new(model: Model, bodies: &[BodyInit]) -> Self {
        let rot = model.rotation();
        let mut beads: Vec<BodyInit> = bodies
            .iter()
            .filter(|b| b.material == Material::Bead)
            .cloned()
            .collect();
        if beads.len() >= SERIAL_BELOW {
            spatial_order(&mut beads, &model);
        }
        let large: Vec<BodyInit> = bodies
            .iter()
            .filter(|b| b.material == Material::Ball)
            .cloned()
            .collect();
        let n = beads.len();
        let nl_ = large.len();
        let mut w = World {
            model,
            beads: Bodies::new(&beads, rot),
            large: Bodies::new(&large, rot),
            time: 0.0,
            counters: Counters::default(),
            nl: VerletList::new(model.skin),
            list_dirty: true,
            pending_maxd2: 0.0,
            fpair: Vec::new(),
            tpair: Vec::new(),
            f_own: vec![V3::zeros(); n],
            t_own: if rot {
                vec![V3::zeros(); n]
            } else {
                Vec::new()
            },
            shear: Vec::new(),
            wall_shear: if rot {
                vec![[V3::zeros(); 5]; n]
            } else {
                Vec::new()
            },
            large_wall_shear: if rot {
                vec![[V3::zeros(); 5]; nl_]
            } else {
                Vec::new()
            },
            cand: Vec::new(),
            cand_start: vec![0; nl_ + 1],
            cand_f: Vec::new(),
            cand_t: Vec::new(),
            cand_ref: vec![V3::zeros(); nl_],
            large_shear: if rot {
                vec![V3::zeros(); n * nl_]
            } else {
                Vec::new()
            },
            large_f: vec![V3::zeros(); nl_],
            large_t: vec![V3::zeros(); nl_],
            sched: Schedule::default(),
        };
        w.init_accelerations();
        w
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

    /// Integrator start-up: a = a_prev = F(x, v)/m on the current state.
    pub fn init_accelerations(&mut self) {
        self.beads.vp.clone_from(&self.beads.v);
        self.large.vp.clone_from(&self.large.v);
        if self.model.rotation() {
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

    fn dispatch(&mut self, init: bool) {
        macro_rules! go {
            ($t:ty) => {
                match (self.model.damped, self.model.clamp) {
                    (true, true) => self.step_impl::<$t, true, true>(init),
                    (true, false) => self.step_impl::<$t, true, false>(init),
                    (false, true) => self.step_impl::<$t, false, true>(init),
                    (false, false) => self.step_impl::<$t, false, false>(init),
                }
            };
        }
        match self.model.tangential {
            TangentialKind::Paper => go!(PaperTangential),
            TangentialKind::None => go!(NoTangential),
            TangentialKind::Coulomb => go!(CoulombTangential),
        }
    }

    fn step_impl<T: Tangential, const DAMP: bool, const CLAMP: bool>(&mut self, init: bool) {
        let dt = self.model.dt;
        let beeman = self.model.scheme == Scheme::Beeman;
        let half_skin2 = 0.25 * self.model.skin * self.model.skin;
        if !init {
            // The previous step predicted x(t + dt) into `xn`.
            std::mem::swap(&mut self.beads.x, &mut self.beads.xn);
            std::mem::swap(&mut self.large.x, &mut self.large.xn);
            if self.pending_maxd2 > half_skin2 {
                self.list_dirty = true;
            }
        }
        let mut cand_dirty = false;
        if self.list_dirty {
            let hist = if T::HISTORY {
                Some(&mut self.shear)
            } else {
                None
            };
            self.nl.build(&self.beads.x, &self.beads.radius, hist);
            let np = self.nl.pairs();
            self.fpair.resize(np, V3::zeros());
            if T::ROTATION {
                self.tpair.resize(np, V3::zeros());
            }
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
        self.pending_maxd2 = self.region::<T, DAMP, CLAMP>(init, beeman);
        if !self.large.is_empty() {
            self.large_forces::<T, DAMP, CLAMP>();
            let g = self.model.gravity.unwrap_or_else(V3::zeros);
            let rot = T::ROTATION;
            let b = &mut self.large;
            for i in 0..b.len() {
                let a_new = self.large_f[i] * b.inv_mass[i] + g;
                apply(
                    &mut b.v,
                    &b.vp,
                    &mut b.a,
                    &mut b.a_prev,
                    i,
                    a_new,
                    init,
                    beeman,
                    dt,
                );
                if rot {
                    let al = self.large_t[i] * b.inv_inertia[i];
                    apply(
                        &mut b.w,
                        &b.wp,
                        &mut b.alpha,
                        &mut b.alpha_prev,
                        i,
                        al,
                        init,
                        beeman,
                        dt,
                    );
                }
            }
            for i in 0..b.len() {
                let (xn, vp) = predict_one(&b.x[i], &b.v[i], &b.a[i], &b.a_prev[i], dt, beeman);
                b.xn[i] = xn;
                b.vp[i] = vp;
                if rot {
                    b.wp[i] = predict_spin(&b.w[i], &b.alpha[i], &b.alpha_prev[i], dt, beeman);
                }
            }
            self.large_f.iter_mut().for_each(|f| *f = V3::zeros());
            self.large_t.iter_mut().for_each(|f| *f = V3::zeros());
        }
    }

    /// Threads a step may use: the current rayon pool, or one below
    /// `SERIAL_BELOW` beads.
    fn threads(&self) -> usize {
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
    fn plan_chunks(&mut self) {
        let n = self.beads.len();
        let threads = self.threads();
        let key = (self.nl.builds, threads);
        if self.sched.planned_for(key) {
            return;
        }
        let nl = &self.nl;
        // A touching pair costs about four times a listed one that is apart.
        self.sched.plan(
            key,
            n,
            threads,
            |i| (nl.start[i + 1] - nl.start[i] + 3 * nl.touching[i]) as u64 + 1,
            |i| (nl.rev_start[i + 1] - nl.rev_start[i]) as u64 + 6,
        );
    }

    /// Draw the candidate beads of every large body from the grid: those
    /// within its radius + the largest bead radius + the skin at the last
    /// list build.
    fn build_candidates(&mut self) {
        let skin = self.model.skin;
        let rmax = self.beads.radius.iter().cloned().fold(0.0, f64::max);
        let x_ref = &self.nl.x_ref;
        let r = &self.beads.radius;
        self.cand.clear();
        self.cand_start.clear();
        self.cand_start.push(0);
        for b in 0..self.large.len() {
            let xb = self.large.x[b];
            let rb = self.large.radius[b];
            let reach = V3::repeat(rb + rmax + skin);
            let (lo, hi) = (xb - reach, xb + reach);
            let from = self.cand.len();
            let cand = &mut self.cand;
            self.nl.grid.for_each_in_box(&lo, &hi, |j| {
                let cut = rb + r[j as usize] + skin;
                if (x_ref[j as usize] - xb).norm_squared() < cut * cut {
                    cand.push(j);
                }
            });
            cand[from..].sort_unstable();
            self.cand_start.push(cand.len());
            self.cand_ref[b] = xb;
        }
        self.cand_f.resize(self.cand.len(), V3::zeros());
        if self.model.rotation() {
            self.cand_t.resize(self.cand.len(), V3::zeros());
        }
        self.counters.candidate_builds += 1;
    }

    /// The parallel part of a step (SPEC §2–3): bead–bead pair forces (one
    /// slot per listed pair) and large body–bead forces (one slot per
    /// candidate); then per bead, gather the slots in a fixed order, add walls
    /// and gravity, correct (or start up) the integrator and predict the next
    /// step into `xn`/`vp` (fused, so each bead's state is touched once per
    /// step). Returns the largest squared distance of a prediction from
    /// `x_ref`.
    fn region<T: Tangential, const DAMP: bool, const CLAMP: bool>(
        &mut self,
        init: bool,
        beeman: bool,
    ) -> f64 {
        if self.model.simd {
            // SAFETY: `simd` is set only when the CPU has AVX2 and FMA.
            unsafe { self.region_avx2::<T, DAMP, CLAMP>(init, beeman) }
        } else {
            self.region_base::<T, DAMP, CLAMP>(init, beeman)
        }
    }

    /// The region compiled for AVX2 (same arithmetic, same results: no
    /// contraction into fused multiply-adds is allowed).
    #[target_feature(enable = "avx2,fma")]
    unsafe fn region_avx2<T: Tangential, const DAMP: bool, const CLAMP: bool>(
        &mut self,
        init: bool,
        beeman: bool,
    ) -> f64 {
        region_body!(self, init, beeman)
    }

    fn region_base<T: Tangential, const DAMP: bool, const CLAMP: bool>(
        &mut self,
        init: bool,
        beeman: bool,
    ) -> f64 {
        region_body!(self, init, beeman)
    }

    /// The forces on the large bodies: the candidate slots of the region
    /// summed in order, then each other and the walls.
    fn large_forces<T: Tangential, const DAMP: bool, const CLAMP: bool>(&mut self) {
        let dt = self.model.dt;
        let c = self.model.ball_bead;
        let nlb = self.large.len();
        let lg = &self.large;
        for b in 0..nlb {
            let (xb, vb, rb) = (lg.x[b], lg.vp[b], lg.radius[b]);
            let mut fb = V3::zeros();
            let mut tb = V3::zeros();
            for k in self.cand_start[b]..self.cand_start[b + 1] {
                fb -= self.cand_f[k];
                if T::ROTATION {
                    tb -= self.cand_t[k] * rb;
                }
            }
            // Large–large contacts (ball–bead parameters).
            for b2 in b + 1..nlb {
                let d = xb - lg.x[b2];
                let r2 = d.norm_squared();
                let rs = rb + lg.radius[b2];
                if r2 >= rs * rs || r2 == 0.0 {
                    continue;
                }
                let r = r2.sqrt();
                let nrm = d * (1.0 / r);
                let mut vc = vb - lg.vp[b2];
                if T::ROTATION {
                    vc -= (lg.wp[b] * rb + lg.wp[b2] * lg.radius[b2]).cross(&nrm);
                }
                let mut s = V3::zeros();
                let (f, tq) = contact::<T, DAMP, CLAMP>(&c, rs - r, &nrm, &vc, &mut s, dt);
                fb += f;
                self.large_f[b2] -= f;
                if T::ROTATION {
                    tb -= tq * rb;
                    self.large_t[b2] -= tq * lg.radius[b2];
                }
            }
            let w = if T::ROTATION { lg.wp[b] } else { V3::zeros() };
            let shear = if T::HISTORY {
                &mut self.large_wall_shear[b]
            } else {
                &mut [V3::zeros(); 5]
            };
            let (fw, tw) = wall_forces::<T, DAMP, CLAMP>(
                &self.model.walls,
                &self.model.ball_wall,
                &xb,
                &vb,
                &w,
                rb,
                shear,
                dt,
            );
            self.large_f[b] += fb + fw;
            self.large_t[b] += tb + tw;
        }
    }

    /// Observables of the current state (SPEC §5), computed serially in a
    /// fixed order. `surface` is the bed surface height for the ball depth.
    pub fn observe(&self, surface: Option<f64>) -> Obs {
        let b = &self.beads;
        let mut contacts = 0u64;
        let mut max_ratio = 0.0f64;
        let mut elastic = 0.0;
        let c = &self.model;
        let mut note = |xi: f64, d: f64, kn: f64| {
            contacts += 1;
            max_ratio = max_ratio.max(xi / d);
            elastic += 0.5 * kn * xi * xi;
        };
        for i in 0..b.len() {
            for k in self.nl.start[i] as usize..self.nl.start.get(i + 1).map_or(0, |&e| e as usize)
            {
                let j = self.nl.nbr[k] as usize;
                let rs = b.radius[i] + b.radius[j];
                let r = (b.x[i] - b.x[j]).norm();
                if r < rs {
                    note(rs - r, 2.0 * b.radius[i].min(b.radius[j]), c.bead_bead.kn);
                }
            }
            for &(_, axis, pos, sign) in c.walls.planes() {
                let xi = b.radius[i] - sign * (b.x[i][axis] - pos);
                if xi > 0.0 {
                    note(xi, 2.0 * b.radius[i], c.bead_wall.kn);
                }
            }
        }
        let lg = &self.large;
        for k in 0..lg.len() {
            for &i in &self.cand[self.cand_start[k]..self.cand_start[k + 1]] {
                let i = i as usize;
                let rs = b.radius[i] + lg.radius[k];
                let r = (b.x[i] - lg.x[k]).norm();
                if r < rs {
                    note(rs - r, 2.0 * b.radius[i].min(lg.radius[k]), c.ball_bead.kn);
                }
            }
            for &(_, axis, pos, sign) in c.walls.planes() {
                let xi = lg.radius[k] - sign * (lg.x[k][axis] - pos);
                if xi > 0.0 {
                    note(xi, 2.0 * lg.radius[k], c.ball_wall.kn);
                }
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
        Obs {
            t: self.time,
            kinetic_energy: b.kinetic_energy() + lg.kinetic_energy(),
            potential_energy: potential,
            elastic_energy: elastic,
            max_overlap_ratio: max_ratio,
            contacts,
            ball,
        }
    }

    /// Highest bead centre, and highest bead top (centre + radius).
    pub fn bed_top(&self) -> Option<(f64, f64)> {
        let b = &self.beads;
        (0..b.len())
            .map(|i| (b.x[i].z, b.x[i].z + b.radius[i]))
            .reduce(|a, c| (a.0.max(c.0), a.1.max(c.1)))
    }

    /// The first body found outside the box, as a description.
    pub fn escaped(&self, escape_height: f64) -> Option<String> {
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

    /// Append a body as a large body (the ball), then restart the integrator.
    pub fn add_large(&mut self, body: BodyInit) {
        let mut all = self.beads.to_init(Material::Bead);
        all.extend(self.large.to_init(Material::Ball));
        all.push(BodyInit {
            material: Material::Ball,
            ..body
        });
        let (time, counters) = (self.time, self.counters);
        *self = World::new(self.model, &all);
        self.time = time;
        self.counters = counters;
    }
}

/// Scenes with fewer beads than this step serially, and keep their beads
/// in the order given.
const SERIAL_BELOW: usize = 1000;

/// Renumber the beads in space: slabs one cell wide across the widest
/// horizontal axis, within a slab layers one cell high, within a layer along
/// the other horizontal axis. Each thread's contiguous share of the beads is
/// then one block of the bed, so few pairs cross between threads and little
/// data travels between cores; and the beads touching the floor come in
/// runs, which the wall test predicts well. Ids are kept; the order depends
/// on the input alone, never on the thread count.
fn spatial_order(beads: &mut [BodyInit], model: &Model) {
    let (mut lo, mut hi) = (V3::repeat(f64::INFINITY), V3::repeat(f64::NEG_INFINITY));
    let mut rmax = 0.0f64;
    for b in beads.iter() {
        lo = lo.inf(&b.pos);
        hi = hi.sup(&b.pos);
        rmax = rmax.max(b.radius);
    }
    let ext = hi - lo;
    // The vertical is the axis of gravity when there is gravity.
    let up = model.gravity.map(|g| g.iamax());
    let mut axes = [0usize, 1, 2];
    axes.sort_by(|&a, &b| {
        (Some(a) == up)
            .cmp(&(Some(b) == up))
            .then(ext[b].total_cmp(&ext[a]))
            .then(a.cmp(&b))
    });
    let h = (2.0 * rmax + model.skin).max(1e-12);
    let cell = |p: &V3, k: usize| ((p[k] - lo[k]) / h).floor() as i64;
    beads.sort_by(|a, b| {
        cell(&a.pos, axes[0])
            .cmp(&cell(&b.pos, axes[0]))
            .then(cell(&a.pos, axes[2]).cmp(&cell(&b.pos, axes[2])))
            .then(a.pos[axes[1]].total_cmp(&b.pos[axes[1]]))
    });
}

/// Predictor of one body (SPEC §3). Beeman:
/// r(t+dt) = r + v dt + (2/3 a − 1/6 a_prev) dt², v_p = v + (3/2 a − 1/2 a_prev) dt.
/// Velocity Verlet: v_half = v + a dt/2, r(t+dt) = r + v_half dt.
#[inline(always)]
fn predict_one(x: &V3, v: &V3, a: &V3, a_prev: &V3, dt: f64, beeman: bool) -> (V3, V3) {
    if beeman {
        let xn = x + v * dt + (a * (2.0 / 3.0) - a_prev * (1.0 / 6.0)) * (dt * dt);
        (xn, v + (a * 1.5 - a_prev * 0.5) * dt)
    } else {
        let vh = v + a * (0.5 * dt);
        (x + vh * dt, vh)
    }
}

/// Predictor of an angular velocity (same scheme as the translation).
#[inline(always)]
fn predict_spin(w: &V3, al: &V3, al_prev: &V3, dt: f64, beeman: bool) -> V3 {
    if beeman {
        w + (al * 1.5 - al_prev * 0.5) * dt
    } else {
        w + al * (0.5 * dt)
    }
}

/// Corrector (or start-up) for one body and one vector quantity.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn apply_at(
    v: &mut V3,
    vp: &V3,
    a: &mut V3,
    a_prev: &mut V3,
    a_new: V3,
    init: bool,
    beeman: bool,
    dt: f64,
) {
    if init {
        *a = a_new;
        *a_prev = a_new;
    } else if beeman {
        // SPEC §3: v += (1/3 a(t+dt) + 5/6 a − 1/6 a_prev) dt
        *v += (a_new * (1.0 / 3.0) + *a * (5.0 / 6.0) - *a_prev * (1.0 / 6.0)) * dt;
        *a_prev = *a;
        *a = a_new;
    } else {
        *v = vp + a_new * (0.5 * dt);
        *a_prev = *a;
        *a = a_new;
    }
}

#[allow(clippy::too_many_arguments)]
fn apply(
    v: &mut [V3],
    vp: &[V3],
    a: &mut [V3],
    a_prev: &mut [V3],
    i: usize,
    a_new: V3,
    init: bool,
    beeman: bool,
    dt: f64,
) {
    apply_at(
        &mut v[i],
        &vp[i],
        &mut a[i],
        &mut a_prev[i],
        a_new,
        init,
        beeman,
        dt,
    );
}

/// Contacts of one body with the box walls: infinite-mass planes, same law
/// (SPEC §2), normal pointing into the box. Returns (force, torque).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn wall_forces<T: Tangential, const DAMP: bool, const CLAMP: bool>(
    walls: &Walls,
    c: &PairCoef,
    x: &V3,
    v: &V3,
    w: &V3,
    r: f64,
    shear: &mut [V3; 5],
    dt: f64,
) -> (V3, V3) {
    let mut f = V3::zeros();
    let mut t = V3::zeros();
    // Most bodies touch no wall: one cheap test before the plane loop.
    let near = walls
        .side
        .is_some_and(|w| x.x < r || x.x > w - r || x.y < r || x.y > w - r)
        || (walls.floor && x.z < r);
    if !near {
        if T::HISTORY {
            *shear = [V3::zeros(); 5];
        }
        return (f, t);
    }
    for &(slot, axis, pos, sign) in walls.planes() {
        let xi = r - sign * (x[axis] - pos);
        if xi <= 0.0 {
            if T::HISTORY {
                shear[slot] = V3::zeros();
            }
            continue;
        }
        let mut n = V3::zeros();
        n[axis] = sign;
        let mut vc = *v;
        if T::ROTATION {
            vc -= (w * r).cross(&n);
        }
        let (fk, tq) = contact::<T, DAMP, CLAMP>(c, xi, &n, &vc, &mut shear[slot], dt);
        f += fk;
        if T::ROTATION {
            t -= tq * r;
        }
    }
    (f, t)
}
