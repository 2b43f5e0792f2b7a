//! The step of the study's code: two parallel regions per step, each a pair
//! pass and a per-bead pass (`schedule`), compiled once (baseline target;
//! this path is not on the default model's hot path).
//!
//! 1. *Now*: every force on the state at t (x, v), pair slots as in the
//!    default kernels (the pairs see one consistent state, so each pair is
//!    evaluated once); per bead, a = F/m + g and the predictor (or the
//!    start-up's backward state) into `xn`, `vp`. The ball the same, then.
//! 2. *Predicted*: the stale evaluation. Each listed pair (i, j) is seen
//!    twice with different states: the force on i from i's predicted state
//!    against j at t, and the force on j from j's predicted state against i
//!    at t; the first goes into i's own sum, the second into the pair's
//!    slot, so each bead still sums its slots in a fixed order and the
//!    result does not depend on the thread count. Ball and beads likewise,
//!    each side with its own coefficients. Per bead, the corrector (or the
//!    start-up's a_prev), and `x` takes the prediction.
//!
//! Between the regions the neighbour lists are rebuilt from x(t) when a
//! predicted position has moved half a skin from where they were built
//! (every position a pass reads stays within half a skin of the list's).

use std::ops::Range;

use super::integrate::StudyBeeman;
use super::laws::StudyWall;
use crate::engine::V3;
use crate::engine::contact::{Hooke, PaperTangential, contact_parts};
use crate::engine::kernels::Ptr;
use crate::engine::walls::wall_forces;
use crate::engine::world::World;

/// The contact law of bead–bead and ball–bead pairs: Hooke with the
/// dashpot, the paper's friction, unclamped. Returns the force and the
/// dashpot's power.
#[inline(always)]
fn pair_force(
    c: &crate::engine::contact::PairCoef,
    d: V3,
    rs: f64,
    vc: V3,
    dt: f64,
) -> Option<(V3, f64)> {
    let r2 = d.norm_squared();
    if r2 >= rs * rs {
        return None;
    }
    let r = r2.sqrt();
    let n = d * (1.0 / r);
    let mut none = V3::zeros();
    let k = contact_parts::<Hooke, PaperTangential, true, false>(c, rs - r, &n, &vc, &mut none, dt);
    Some((k.force, k.normal_power))
}

impl World {
    /// One step (or, with `init`, the start-up) of the study's code.
    pub(in crate::engine) fn study_step(&mut self, init: bool) {
        let half_skin2 = 0.25 * self.model.skin * self.model.skin;
        if self.list_dirty || self.pending_maxd2 > half_skin2 {
            self.study_rebuild();
        }
        self.study_candidates(false, half_skin2);
        self.plan_chunks();
        self.pending_maxd2 = self.study_region(false, init);
        self.study_large(false, init);
        if self.pending_maxd2 > half_skin2 {
            // Rebuilt from x(t): the predictions are one step's travel away.
            self.study_rebuild();
            let (x, xn) = (&self.beads.x, &self.beads.xn);
            self.pending_maxd2 = (0..x.len())
                .map(|i| (xn[i] - x[i]).norm_squared())
                .fold(0.0, f64::max);
        }
        self.study_candidates(true, half_skin2);
        self.plan_chunks();
        self.study_region(true, init);
        self.study_large(true, init);
    }

    fn study_rebuild(&mut self) {
        self.nl.build(&self.beads.x, &self.beads.radius, None);
        self.fpair.resize(self.nl.pairs(), V3::zeros());
        self.list_dirty = false;
        self.counters.list_builds += 1;
        // Candidates are drawn from the list's grid: redraw them too.
        if !self.large.is_empty() {
            self.build_candidates();
        }
    }

    /// Redraw the large bodies' candidates when one has moved (at t, or
    /// `predicted`) half a skin from where they were drawn.
    fn study_candidates(&mut self, predicted: bool, half_skin2: f64) {
        let lg = &self.large;
        let moved = (0..lg.len()).any(|b| {
            let p = if predicted { lg.xn[b] } else { lg.x[b] };
            (p - self.cand_ref[b]).norm_squared() > half_skin2
        });
        if moved {
            self.build_candidates();
        }
    }

    /// One region: `predicted = false` evaluates the state at t and
    /// predicts, `true` evaluates the stale forces and corrects. Returns the
    /// largest squared distance of a predicted bead position from the
    /// list's reference positions (region 1).
    fn study_region(&mut self, predicted: bool, init: bool) -> f64 {
        let dt = self.model.dt;
        let g = self.model.gravity.unwrap_or_else(V3::zeros);
        let walls = self.model.walls;
        let (c, cw) = (self.model.bead_bead, self.model.bead_wall);
        // Ball–bead: the bead's side and the ball's side.
        let (cb, cl) = (self.model.ball_bead, self.model.study_coef().ball_own);
        let threads = self.threads();
        let nl = &self.nl;
        let x_ref = &nl.x_ref;
        let (cand, cand_start) = (&self.cand, &self.cand_start);
        let lg = &self.large;
        let b = &mut self.beads;
        debug_assert_eq!(b.hist.len(), b.len());
        let (radius, mass, inv_mass) = (&b.radius, &b.mass, &b.inv_mass);
        // Read by both pair passes; written by the second per-bead pass.
        let (x, v) = (Ptr::new(&mut b.x), Ptr::new(&mut b.v));
        // Written by the first per-bead pass, read by the second pair pass.
        let (xn, vp) = (Ptr::new(&mut b.xn), Ptr::new(&mut b.vp));
        // Per-bead pass only (and the dashpot count, by each bead's own
        // pairs in the pair pass).
        let (a, hist) = (Ptr::new(&mut b.a), Ptr::new(&mut b.hist));
        let (dash, work, step) = (
            Ptr::new(&mut b.dashpot),
            Ptr::new(&mut b.work),
            Ptr::new(&mut b.last_step),
        );
        let (wwork, wf) = (Ptr::new(&mut b.wall_work), Ptr::new(&mut b.wall_f));
        let wall_book = walls.any();
        // Pair passes write, per-bead passes read.
        let fp = Ptr::new(&mut self.fpair);
        let fo = Ptr::new(&mut self.f_own);
        let cf = Ptr::new(&mut self.cand_f);
        let cp = Ptr::new(&mut self.cand_p);
        // SAFETY (every Ptr use below): a chunk writes only its own beads'
        // entries (pair slots under their first bead's reverse slot,
        // candidate slots under their bead, own sums and states by index);
        // what one pass writes is read only after the barrier or after the
        // region; `x`, `v` are written only in the per-bead pass of the
        // second region, each bead by its own chunk, after both pair passes
        // that read them. Buffers are sized from `NEEDS` (one history
        // vector, dissipation) in `World::new`.
        let pair = |range: Range<usize>| {
            let (lo, hi) = (range.start, range.end);
            for i in range {
                let ri = radius[i];
                let (xi, vi) = unsafe { (*x.get(i), *v.get(i)) };
                // The state of i that its own force is evaluated on.
                let (si, ui) = if predicted {
                    unsafe { (*xn.get(i), *vp.get(i)) }
                } else {
                    (xi, vi)
                };
                let mut f_i = V3::zeros();
                let mut p_i = 0.0;
                // Every pair has a slot here (no sums within blocks): bead
                // i's from `cross_slot[base]` on.
                let (cross, base) = nl.cross_of(i);
                debug_assert_eq!(cross, nl.start[i] as usize);
                for k in nl.start[i] as usize..nl.start[i + 1] as usize {
                    let j = nl.nbr[k] as usize;
                    let rs = ri + radius[j];
                    let (xj, vj) = unsafe { (*x.get(j), *v.get(j)) };
                    let on_i = pair_force(&c, si - xj, rs, ui - vj, dt);
                    if let Some((f, p)) = on_i {
                        f_i += f;
                        p_i += p;
                    }
                    let fj = if predicted {
                        // The force on j: j's predicted state against i's old one.
                        let (sj, uj) = unsafe { (*xn.get(j), *vp.get(j)) };
                        pair_force(&c, sj - xi, rs, uj - vi, dt).map_or(V3::zeros(), |(f, _)| -f)
                    } else {
                        // One consistent state: the third law holds.
                        on_i.map_or(V3::zeros(), |(f, _)| f)
                    };
                    // The gather subtracts the slot.
                    unsafe { *fp.at(nl.cross_slot[base + k - cross] as usize) = fj };
                }
                unsafe {
                    *fo.at(i) = f_i;
                    if !predicted && !init {
                        *dash.at(i) += p_i * dt;
                    }
                }
            }
            // Ball–bead: the force on the bead from its own coefficients
            // (into its own sum), the force on the ball from the ball's
            // (into the candidate slot; `study_large` sums them in order).
            for l in 0..lg.len() {
                let rl = lg.radius[l];
                let (xl, vl) = (lg.x[l], lg.v[l]);
                let (sl, ul) = if predicted {
                    (lg.xn[l], lg.vp[l])
                } else {
                    (xl, vl)
                };
                let list = &cand[cand_start[l]..cand_start[l + 1]];
                let first = list.partition_point(|&i| (i as usize) < lo);
                let last = list.partition_point(|&i| (i as usize) < hi);
                for (m, &i) in list.iter().enumerate().take(last).skip(first) {
                    let i = i as usize;
                    let slot = cand_start[l] + m;
                    let rs = radius[i] + rl;
                    let (xi, vi) = unsafe { (*x.get(i), *v.get(i)) };
                    let (si, ui) = if predicted {
                        unsafe { (*xn.get(i), *vp.get(i)) }
                    } else {
                        (xi, vi)
                    };
                    let on_bead = pair_force(&cb, si - xl, rs, ui - vl, dt);
                    let on_ball = pair_force(&cl, xi - sl, rs, vi - ul, dt);
                    unsafe {
                        if let Some((f, _)) = on_bead {
                            *fo.at(i) += f;
                        }
                        *cf.at(slot) = on_ball.map_or(V3::zeros(), |(f, _)| -f);
                        *cp.at(slot) = match (predicted, on_bead) {
                            (false, Some((_, p))) => p,
                            _ => 0.0,
                        };
                    }
                }
            }
        };
        let gather = |range: Range<usize>| -> f64 {
            let (mut none, mut no_roll) = ([V3::zeros(); 5], [V3::zeros(); 5]);
            let mut maxd2 = 0.0f64;
            for i in range {
                let mut f = unsafe { *fo.get(i) };
                for m in nl.rev_start[i] as usize..nl.rev_start[i + 1] as usize {
                    f -= unsafe { *fp.get(m) };
                }
                let (xi, vi) = unsafe { (*x.get(i), *v.get(i)) };
                let (si, ui) = if predicted {
                    unsafe { (*xn.get(i), *vp.get(i)) }
                } else {
                    (xi, vi)
                };
                let mut fw = V3::zeros();
                if walls.any() {
                    (fw, _) = wall_forces::<StudyWall, PaperTangential, true, false>(
                        &walls,
                        &cw,
                        &si,
                        None,
                        &ui,
                        &V3::zeros(),
                        radius[i],
                        0.0,
                        &mut none,
                        &mut no_roll,
                        dt,
                    );
                    f += fw;
                }
                let acc = f * inv_mass[i] + g;
                unsafe {
                    if !predicted {
                        // The energy book, on the consistent forces at t:
                        // the last step's displacement between the force
                        // of its start (this pass's last one, from `a`)
                        // and of its end (this one).
                        let dx = *step.at(i);
                        if !init {
                            let f_old = (*a.at(i) - g) * mass[i];
                            *work.at(i) += 0.5 * (f_old + f).dot(&dx);
                        }
                        if wall_book {
                            if !init {
                                *wwork.at(i) += 0.5 * (*wf.at(i) + fw).dot(&dx);
                            }
                            *wf.at(i) = fw;
                        }
                    }
                    let (ai, api) = (a.at(i), hist.at(i));
                    let (xni, vpi) = (xn.at(i), vp.at(i));
                    match (predicted, init) {
                        (false, false) => {
                            *ai = acc;
                            (*xni, *vpi) = StudyBeeman::predict(&xi, &vi, &acc, api, dt);
                        }
                        (false, true) => {
                            *ai = acc;
                            (*xni, *vpi) = if vi == V3::zeros() {
                                (xi, vi)
                            } else {
                                let total = f + g * mass[i];
                                StudyBeeman::backward(&xi, &vi, &total, mass[i], dt)
                            };
                        }
                        (true, false) => {
                            let vn = StudyBeeman::correct(&vi, ai, api, &acc, dt);
                            *api = *ai;
                            *step.at(i) = *xni - xi;
                            *x.at(i) = *xni;
                            *v.at(i) = vn;
                            *vpi = vn;
                        }
                        (true, true) => {
                            *api = if vi == V3::zeros() { V3::zeros() } else { acc };
                            *xni = xi;
                            *vpi = vi;
                        }
                    }
                    if !predicted && let Some(r) = x_ref.get(i) {
                        maxd2 = maxd2.max((*xni - r).norm_squared());
                    }
                }
            }
            maxd2
        };
        self.sched.region(threads, &pair, &gather, &|| {})
    }

    /// The large bodies in region 1 (`predicted = false`: forces at t,
    /// predictor or start-up) or 2 (stale forces, corrector or a_prev):
    /// their candidate slots summed in order, each other, the walls.
    fn study_large(&mut self, predicted: bool, init: bool) {
        let dt = self.model.dt;
        let g = self.model.gravity.unwrap_or_else(V3::zeros);
        let cl = self.model.study_coef().ball_own;
        let nl = self.large.len();
        for l in 0..nl {
            let lg = &self.large;
            let (xl, vl, rl) = (lg.x[l], lg.v[l], lg.radius[l]);
            let (sl, ul) = if predicted {
                (lg.xn[l], lg.vp[l])
            } else {
                (xl, vl)
            };
            let mut f = V3::zeros();
            let mut p = 0.0;
            for k in self.cand_start[l]..self.cand_start[l + 1] {
                f += self.cand_f[k];
                p += self.cand_p[k];
            }
            // Other large bodies (the ball's own coefficients), own state
            // against theirs at t.
            for l2 in 0..nl {
                if l2 == l {
                    continue;
                }
                let d = sl - lg.x[l2];
                if d.norm_squared() == 0.0 {
                    continue;
                }
                if let Some((fk, pk)) = pair_force(&cl, d, rl + lg.radius[l2], ul - lg.v[l2], dt) {
                    f += fk;
                    // Each pair's power once, on the first of the two.
                    if l < l2 {
                        p += pk;
                    }
                }
            }
            let (mut none, mut no_roll) = ([V3::zeros(); 5], [V3::zeros(); 5]);
            let (fw, _) = wall_forces::<StudyWall, PaperTangential, true, false>(
                &self.model.walls,
                &self.model.ball_wall,
                &sl,
                None,
                &ul,
                &V3::zeros(),
                rl,
                0.0,
                &mut none,
                &mut no_roll,
                dt,
            );
            f += fw;
            let walls = self.model.walls.any();
            let lg = &mut self.large;
            let acc = f * lg.inv_mass[l] + g;
            if !predicted {
                // The energy book, as for the beads (`study_region`).
                let dx = lg.last_step[l];
                if !init {
                    let f_old = (lg.a[l] - g) * lg.mass[l];
                    lg.work[l] += 0.5 * (f_old + f).dot(&dx);
                    lg.dashpot[l] += p * dt;
                }
                if walls {
                    if !init {
                        lg.wall_work[l] += 0.5 * (lg.wall_f[l] + fw).dot(&dx);
                    }
                    lg.wall_f[l] = fw;
                }
            }
            match (predicted, init) {
                (false, false) => {
                    lg.a[l] = acc;
                    (lg.xn[l], lg.vp[l]) = StudyBeeman::predict(&xl, &vl, &acc, &lg.hist[l], dt);
                }
                (false, true) => {
                    lg.a[l] = acc;
                    (lg.xn[l], lg.vp[l]) = if vl == V3::zeros() {
                        (xl, vl)
                    } else {
                        let total = f + g * lg.mass[l];
                        StudyBeeman::backward(&xl, &vl, &total, lg.mass[l], dt)
                    };
                }
                (true, false) => {
                    let vn = StudyBeeman::correct(&vl, &lg.a[l], &lg.hist[l], &acc, dt);
                    lg.hist[l] = lg.a[l];
                    lg.last_step[l] = lg.xn[l] - xl;
                    lg.x[l] = lg.xn[l];
                    lg.v[l] = vn;
                    lg.vp[l] = vn;
                }
                (true, true) => {
                    lg.hist[l] = if vl == V3::zeros() { V3::zeros() } else { acc };
                    lg.xn[l] = xl;
                    lg.vp[l] = vl;
                }
            }
        }
    }
}
