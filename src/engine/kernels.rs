//! The hot passes of a step: bead–bead and large body–bead pair forces, then
//! per bead the gather of its pair slots, walls and gravity, and the
//! integrator. Both run in one parallel region (see `schedule`): the pair
//! pass on chunks of beads, a barrier, then the gather–correct–predict pass.
//! Generic over every sub-model (normal law, tangential law, scheme,
//! damping, clamping), so what a scene does not use is compiled out.

use std::ops::Range;

use super::V3;
use super::contact::{Normal, Tangential, contact_parts_then};
use super::integrate::Scheme;
use super::neighbor::{IN_BLOCK, holds_any};
use super::walls::wall_contacts;
use super::world::{NO_SLOT, World};

/// Raw pointer for disjoint parallel writes: every index is written by
/// exactly one task. It carries its length; unit-test builds check every
/// index against it, so a buffer sized by one declaration and indexed under
/// another fails loudly there instead of writing out of bounds.
#[derive(Clone, Copy)]
pub(super) struct Ptr<T> {
    p: *mut T,
    len: usize,
}
// SAFETY: a `Ptr` is only a pointer and a length; the passes that share it
// between threads write disjoint indices (see the SAFETY note in
// `region_body`), and `T: Send` lets the values cross threads.
unsafe impl<T: Send> Send for Ptr<T> {}
// SAFETY: as above; shared use never creates two `&mut` to one index.
unsafe impl<T: Send> Sync for Ptr<T> {}

impl<T> Ptr<T> {
    pub(super) fn new(v: &mut [T]) -> Self {
        Ptr {
            p: v.as_mut_ptr(),
            len: v.len(),
        }
    }
    #[inline(always)]
    fn check(&self, i: usize, n: usize) {
        if cfg!(test) {
            assert!(
                i + n <= self.len,
                "index {i}..{} out of a buffer of {}",
                i + n,
                self.len
            );
        } else {
            debug_assert!(i + n <= self.len);
        }
    }
    /// # Safety
    /// `i` is in bounds and no other task touches it.
    #[allow(clippy::mut_from_ref)]
    #[inline(always)]
    pub(super) unsafe fn at<'a>(self, i: usize) -> &'a mut T {
        self.check(i, 1);
        // SAFETY: in bounds (checked in test builds) and exclusive (caller).
        unsafe { &mut *self.p.add(i) }
    }
    /// # Safety
    /// `i` is in bounds and no task writes it during this pass.
    #[inline(always)]
    pub(super) unsafe fn get<'a>(self, i: usize) -> &'a T {
        self.check(i, 1);
        // SAFETY: in bounds (checked in test builds), not written (caller).
        unsafe { &*self.p.add(i) }
    }
    /// `n` entries from `i`.
    ///
    /// # Safety
    /// `i..i + n` is in bounds and no other task touches it.
    #[allow(clippy::mut_from_ref)]
    #[inline(always)]
    pub(super) unsafe fn slice<'a>(self, i: usize, n: usize) -> &'a mut [T] {
        self.check(i, n);
        // SAFETY: in bounds (checked in test builds) and exclusive (caller);
        // n = 0 gives an empty slice at a valid (possibly dangling) pointer.
        unsafe { std::slice::from_raw_parts_mut(self.p.add(i), n) }
    }
}

/// The history of contact `at` in a buffer of `T::HW` vectors per contact:
/// its shear spring and its rolling spring (`no_roll` where the law keeps
/// none), or `dummy` and `no_roll` where it keeps no history at all.
///
/// # Safety
/// As [`Ptr::at`]: the contact's vectors are in bounds and no other task
/// touches them.
#[inline(always)]
unsafe fn springs<'a, T: Tangential, H: Copy>(
    h: Ptr<H>,
    at: usize,
    dummy: &'a mut H,
    no_roll: &'a mut H,
) -> (&'a mut H, &'a mut H) {
    if T::HISTORY && T::HW > 1 {
        // SAFETY: the caller's.
        unsafe { (h.at(at * T::HW), h.at(at * T::HW + 1)) }
    } else if T::HISTORY {
        // SAFETY: the caller's.
        (unsafe { h.at(at) }, no_roll)
    } else {
        (dummy, no_roll)
    }
}

// The two passes of a step, written once and compiled twice: for the
// baseline target and for AVX2 (chosen at run time, see `Model::simd`).
macro_rules! region_body {
    ($s:ident, $init:ident) => {{
        let dt = $s.model.dt;
        let g = $s.model.gravity.unwrap_or_else(V3::zeros);
        let walls = $s.model.walls;
        let (c, cw, cb) = ($s.model.bead_bead, $s.model.bead_wall, $s.model.ball_bead);
        // The energy book: every contact's work (gather pass), the pair
        // dashpots' count (pair pass), the walls' work apart.
        let diss = DAMP || T::DISSIPATES;
        let wall_book = diss && walls.any();
        let threads = $s.threads();
        let n = $s.beads.len();
        let nl = &$s.nl;
        let wall_near = &$s.wall_near[..];
        let wall_slot = &$s.wall_slot[..];
        let x_ref = &nl.x_ref;
        let (cand, cand_start) = (&$s.cand, &$s.cand_start);
        let lg = &$s.large;
        let b = &mut $s.beads;
        debug_assert_eq!(b.hist.len(), n * S::HIST);
        let (radius, mass, inv_mass, inv_inertia) =
            (&b.radius, &b.mass, &b.inv_mass, &b.inv_inertia);
        // Positions: read by the pair pass, corrected in place by schemes
        // that correct positions (gather pass, own beads only).
        let xs = Ptr::new(&mut b.x);
        // Written by the pair pass (each slot by the chunk of its bead).
        // A pair across blocks has a slot: its force, then (rotating
        // models) n × F_t, side by side, so a slot is one place in memory,
        // not two. `f_own`/`t_own` are each bead's sums so far: those of
        // the pairs within its block (the pair pass), then its large
        // bodies' (zeroed by the gather once read).
        let st = if T::ROTATION { 2 } else { 1 };
        let fp = Ptr::new(&mut $s.fpair);
        let sp = Ptr::new(&mut $s.shear);
        let tc = Ptr::new(&mut $s.touch);
        let fo = Ptr::new(&mut $s.f_own);
        let to = Ptr::new(&mut $s.t_own);
        let cf = Ptr::new(&mut $s.cand_f);
        let ct = Ptr::new(&mut $s.cand_t);
        let cp = Ptr::new(&mut $s.cand_p);
        let lsh = Ptr::new(&mut $s.large_shear);
        // The energy book per bead: the dashpots of its own pairs (pair
        // pass); its contacts' work, its walls' work (gather pass), and
        // by wall slot its last wall force and torque.
        let dash = Ptr::new(&mut b.dashpot);
        let work = Ptr::new(&mut b.work);
        let (wwork, wlast) = (Ptr::new(&mut b.wall_work), Ptr::new(&mut $s.wall_last));
        // Read by the pair pass, written by the gather pass.
        let (vp, wp) = (Ptr::new(&mut b.vp), Ptr::new(&mut b.wp));
        // Written by the gather pass only.
        let (v, a, hist) = (
            Ptr::new(&mut b.v),
            Ptr::new(&mut b.a),
            Ptr::new(&mut b.hist),
        );
        let xn = Ptr::new(&mut b.xn);
        let (w, al, shist) = (
            Ptr::new(&mut b.w),
            Ptr::new(&mut b.alpha),
            Ptr::new(&mut b.spin_hist),
        );
        let wsh = Ptr::new(&mut $s.wall_shear);
        // SAFETY (every Ptr use below): a chunk writes only the entries of
        // its own beads (pair slots are stored under their first bead's
        // reverse slot, candidate slots under their bead; a pair-pass chunk
        // is whole blocks, and a pair without a slot has both beads in one
        // block, so the sums of its second bead are the chunk's), entries written
        // in one pass are read only after the barrier, `vp`/`wp` are read in
        // the pair pass and written in the gather pass only, and `x` is
        // written (by schemes that correct positions) in the gather pass
        // only, each bead by its own chunk. Every buffer is sized in
        // `World::new` from the same sub-model declarations (T::HISTORY,
        // T::ROTATION, S::HIST, S::SPIN_HIST, dissipation) that guard its use
        // here.
        // History vectors per contact: the shear spring, then a rolling
        // spring's (`Tangential::HW`; a constant in the passes below, never
        // a captured value, so a scene without the spring computes no
        // index with it).
        let pair = move |range: Range<usize>| {
            let (mut dummy, mut no_roll) = (V3::zeros(), V3::zeros());
            let (lo, hi) = (range.start, range.end);
            // Bounds the compiler can see: no check per bead below. (A
            // partner j > i may lie past the chunk's beads: its radius is
            // read from the whole array.)
            let (all_radius, all_mass) = (&radius[..], &mass[..]);
            let radius = &radius[..hi];
            let start = if hi > lo { &nl.start[..hi + 1] } else { &[] };
            for i in range {
                let (xi, ri) = (unsafe { *xs.get(i) }, radius[i]);
                let vi = unsafe { *vp.get(i) };
                // Bead i's pairs with a slot: its partners from `cross`
                // on, their slots from `cross_slot[base]`.
                let (cross, base) = nl.cross_of(i);
                // SAFETY: a slot of bead i's (`VerletList::cross_of`).
                let slot_of = |k: usize| {
                    if k >= cross {
                        unsafe { ld(&nl.cross_slot, base + k - cross) }
                    } else {
                        IN_BLOCK
                    }
                };
                let mut f_i = V3::zeros();
                let mut t_i = V3::zeros();
                let mut p_i = 0.0;
                // The springs' quadrature error of the contacts that began
                // or ended this step (see `switching`).
                let mut e_i = 0.0;
                for k in start[i] as usize..start[i + 1] as usize {
                    // SAFETY: the list's slots of bead i are in bounds of
                    // its arrays, and its beads of the scene's (`VerletList::build`).
                    let j = unsafe { ld(&nl.nbr, k) } as usize;
                    let d = xi - unsafe { *xs.get(j) };
                    let r2 = d.norm_squared();
                    let rj = unsafe { ld(all_radius, j) };
                    let rs = ri + rj;
                    // Whether the slot holds the last step's force (the
                    // pair touched then): zero when it was apart (or the
                    // slot is fresh). Read in the list's order.
                    let held = unsafe { tc.at(k) };
                    let was = diss && !$init && *held & HELD_FORCE != 0;
                    // The contact's own coefficients (Hertz: of R* and m*).
                    let coef = || {
                        if N::PER_CONTACT {
                            let (mi, mj) = unsafe { (ld(all_mass, i), ld(all_mass, j)) };
                            N::of_contact(&c, ri * rj / rs, mi * mj / (mi + mj))
                        } else {
                            c
                        }
                    };
                    if r2 >= rs * rs {
                        // A pair apart now and then leaves its slots as
                        // they are: zero.
                        if *held != 0 {
                            if *held & HELD_FORCE != 0 {
                                if was {
                                    e_i += switching::<N>(&coef(), xn, i, j, rs, rs - r2.sqrt());
                                }
                                let slot = slot_of(k);
                                if slot != IN_BLOCK {
                                    let slot = slot as usize;
                                    unsafe { *fp.at(slot * st) = V3::zeros() };
                                    if T::ROTATION {
                                        unsafe { *fp.at(slot * st + 1) = V3::zeros() };
                                    }
                                }
                            }
                            if T::HISTORY && *held & HELD_SHEAR != 0 {
                                unsafe { sp.slice(k * T::HW, T::HW) }.fill(V3::zeros());
                            }
                            *held = 0;
                        }
                        continue;
                    }
                    *held = if T::HISTORY {
                        HELD_FORCE | HELD_SHEAR
                    } else {
                        HELD_FORCE
                    };
                    let r = r2.sqrt();
                    let nrm = d * (1.0 / r);
                    let mut vc = vi - unsafe { *vp.get(j) };
                    if T::ROTATION {
                        vc -= unsafe { *wp.get(i) * ri + *wp.get(j) * rj }.cross(&nrm);
                    }
                    let (shear, roll) = unsafe { springs::<T, _>(sp, k, &mut dummy, &mut no_roll) };
                    let cc = coef();
                    // The overlap of the last step, for a tangential law
                    // that reads it (at the first step: this one's).
                    let then = if T::THEN && !$init {
                        rs - unsafe { *xn.get(i) - *xn.get(j) }.norm()
                    } else {
                        rs - r
                    };
                    // The springs' quadrature error where the contact began
                    // (a nonlinear spring's at every step in touch).
                    if diss && !$init && (!was || !N::EXACT_TRAPEZOID) {
                        e_i += if T::THEN {
                            N::quadrature_error(&cc, then, rs - r)
                        } else {
                            switching::<N>(&cc, xn, i, j, rs, rs - r)
                        };
                    }
                    // A rolling law's relative spin.
                    let w_rel = if T::ROLLING {
                        unsafe { *wp.get(i) - *wp.get(j) }
                    } else {
                        V3::zeros()
                    };
                    let slot = slot_of(k);
                    let k = contact_parts_then::<N, T, DAMP, CLAMP>(
                        &cc,
                        rs - r,
                        then,
                        &nrm,
                        &vc,
                        shear,
                        roll,
                        dt,
                        &w_rel,
                        ri * rj / rs,
                    );
                    f_i += k.force;
                    if DAMP {
                        p_i += k.normal_power;
                    }
                    // The gather turns n × F_t into −R n × F_t: a rolling
                    // couple M on i (−M on j) rides in it as −M/R_i on i's
                    // side and M/R_j on j's.
                    let t_j = if T::ROLLING {
                        t_i += k.torque - k.rolling / ri;
                        k.torque + k.rolling / rj
                    } else {
                        t_i += k.torque;
                        k.torque
                    };
                    if slot == IN_BLOCK {
                        // Bead j's sums, in ascending order of i.
                        unsafe { *fo.at(j) -= k.force };
                        if T::ROTATION {
                            unsafe { *to.at(j) += t_j };
                        }
                    } else {
                        let slot = slot as usize;
                        unsafe { *fp.at(slot * st) = k.force };
                        if T::ROTATION {
                            unsafe { *fp.at(slot * st + 1) = t_j };
                        }
                    }
                }
                unsafe {
                    // After the pairs of the block's earlier beads with i.
                    *fo.at(i) += f_i;
                    if T::ROTATION {
                        *to.at(i) += t_i;
                    }
                    if DAMP && !$init {
                        *dash.at(i) += p_i * dt;
                    }
                    if diss && !$init && e_i != 0.0 {
                        *work.at(i) -= e_i;
                    }
                }
            }
            // Large bodies against the candidate beads of this chunk: the
            // force on the bead goes into its own-pair sum, the one on the
            // large body into the candidate's slot (summed in order later),
            // with the contact's dissipated power.
            for lb in 0..lg.len() {
                let (xb, vb, rb) = (lg.x[lb], lg.vp[lb], lg.radius[lb]);
                let list = &cand[cand_start[lb]..cand_start[lb + 1]];
                let first = list.partition_point(|&i| (i as usize) < lo);
                let last = list.partition_point(|&i| (i as usize) < hi);
                for m in first..last {
                    let i = list[m] as usize;
                    let slot = cand_start[lb] + m;
                    let d = unsafe { *xs.get(i) } - xb;
                    let r2 = d.norm_squared();
                    let rs = radius[i] + rb;
                    let was = diss && !$init && nonzero(unsafe { &*cf.get(slot) });
                    let cb = if N::PER_CONTACT {
                        let (mi, mb) = (mass[i], lg.mass[lb]);
                        N::of_contact(&cb, radius[i] * rb / rs, mi * mb / (mi + mb))
                    } else {
                        cb
                    };
                    // The ball's position of the last step (the large
                    // bodies keep theirs in `xn` until they are stepped).
                    let gap_then = || rs - (unsafe { *xn.get(i) } - lg.xn[lb]).norm();
                    if r2 >= rs * rs {
                        if was {
                            let e = N::quadrature_error(&cb, gap_then(), rs - r2.sqrt());
                            unsafe { *work.at(i) -= e };
                        }
                        unsafe {
                            *cf.at(slot) = V3::zeros();
                            if T::ROTATION {
                                *ct.at(slot) = V3::zeros();
                            }
                            if DAMP {
                                *cp.at(slot) = 0.0;
                            }
                            if T::HISTORY {
                                lsh.slice(slot * T::HW, T::HW).fill(V3::zeros());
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
                    let (shear, roll) =
                        unsafe { springs::<T, _>(lsh, slot, &mut dummy, &mut no_roll) };
                    let then = if T::THEN && !$init {
                        gap_then()
                    } else {
                        rs - r
                    };
                    if diss && !$init && (!was || !N::EXACT_TRAPEZOID) {
                        let e = N::quadrature_error(
                            &cb,
                            if T::THEN { then } else { gap_then() },
                            rs - r,
                        );
                        unsafe { *work.at(i) -= e };
                    }
                    let w_rel = if T::ROLLING {
                        (unsafe { *wp.get(i) }) - lg.wp[lb]
                    } else {
                        V3::zeros()
                    };
                    let k = contact_parts_then::<N, T, DAMP, CLAMP>(
                        &cb,
                        rs - r,
                        then,
                        &nrm,
                        &vc,
                        shear,
                        roll,
                        dt,
                        &w_rel,
                        radius[i] * rb / rs,
                    );
                    unsafe {
                        *fo.at(i) += k.force;
                        *cf.at(slot) = k.force;
                        if DAMP {
                            *cp.at(slot) = k.normal_power;
                        }
                        if T::ROTATION {
                            // n × F_t, like the pair slots; the gather scales
                            // by −R_i, the large body's sum by −R_b (a
                            // rolling couple as in the pair pass).
                            if T::ROLLING {
                                *to.at(i) += k.torque - k.rolling / radius[i];
                                *ct.at(slot) = k.torque + k.rolling / rb;
                            } else {
                                *to.at(i) += k.torque;
                                *ct.at(slot) = k.torque;
                            }
                        }
                    }
                }
            }
        };
        let gather = move |range: Range<usize>| -> f64 {
            let (mut dummy, mut no_roll) = ([V3::zeros(); 5], [V3::zeros(); 5]);
            let mut maxd2 = 0.0f64;
            // Bounds the compiler can see: no check per bead below.
            let e = range.end;
            let (radius, mass, inv_mass) = (&radius[..e], &mass[..e], &inv_mass[..e]);
            let rev_start = if e > range.start {
                &nl.rev_start[..e + 1]
            } else {
                &[]
            };
            for i in range {
                // The sums of the pair pass (the pairs within the block, the
                // large bodies), left zero for the next step; then the
                // pairs across blocks where this bead is second, in
                // ascending pair order.
                let mut f = std::mem::replace(unsafe { fo.at(i) }, V3::zeros());
                let mut tq = if T::ROTATION {
                    std::mem::replace(unsafe { to.at(i) }, V3::zeros())
                } else {
                    V3::zeros()
                };
                for m in rev_start[i] as usize..rev_start[i + 1] as usize {
                    f -= unsafe { *fp.get(m * st) };
                    if T::ROTATION {
                        tq += unsafe { *fp.get(m * st + 1) };
                    }
                }
                if T::ROTATION {
                    tq *= -radius[i];
                }
                let vpi = unsafe { vp.at(i) };
                let wpi = if T::ROTATION {
                    unsafe { *wp.at(i) }
                } else {
                    V3::zeros()
                };
                let pos = unsafe { xs.at(i) };
                // The trapezoid's older end: the force of the last step
                // (from its acceleration), where the body was.
                let (a_old, x_old) = unsafe { (*a.at(i), *xn.at(i)) };
                let (mut fw, mut tw) = (V3::zeros(), V3::zeros());
                // Whether a wall may push on the body at either end of the
                // step (near a plane now or then; always on the first).
                let mut touched = $init;
                // The bead's wall slot (read where it has one to read).
                let mut at = NO_SLOT;
                // SAFETY: `wall_near` has a flag per bead whenever there
                // are walls (marked at every list build).
                if walls.any() && ($init || unsafe { ld(wall_near, i) }) {
                    // The bead's wall springs: shear, then rolling
                    // (`Tangential::HW`); a bead with none stored (near no
                    // wall: only at a run's first step, which tests every
                    // bead) gets zero ones to write.
                    // SAFETY: `wall_slot` has a slot per bead whenever
                    // there are walls and the model keeps history or
                    // counts the walls' work (`wall_book`).
                    at = if T::HISTORY || wall_book {
                        unsafe { ld(wall_slot, i) }
                    } else {
                        0
                    };
                    let (shear, roll) = if T::HISTORY && at == NO_SLOT {
                        (dummy, no_roll) = ([V3::zeros(); 5], [V3::zeros(); 5]);
                        (&mut dummy, &mut no_roll)
                    } else {
                        unsafe { springs::<T, _>(wsh, at as usize, &mut dummy, &mut no_roll) }
                    };
                    if wall_book && !$init {
                        // The planes near now or then: one test for both
                        // ends (most bodies are near none at either).
                        touched = walls.near_either(pos, &x_old, radius[i]);
                        if touched {
                            let mask = walls.near_mask_either(pos, &x_old, radius[i]);
                            let e;
                            (fw, tw, e) = wall_contacts::<N, T, DAMP, CLAMP>(
                                &walls,
                                &cw,
                                mask,
                                pos,
                                Some(&x_old),
                                vpi,
                                &wpi,
                                radius[i],
                                mass[i],
                                shear,
                                roll,
                                dt,
                            );
                            f += fw;
                            tq += tw;
                            if e != 0.0 {
                                unsafe {
                                    *work.at(i) -= e;
                                    *wwork.at(i) -= e;
                                }
                            }
                        } else if T::HISTORY {
                            // What `wall_contacts` does for a body near none.
                            *shear = [V3::zeros(); 5];
                            if T::HW > 1 {
                                *roll = [V3::zeros(); 5];
                            }
                        }
                    } else {
                        let mask = if walls.near(pos, radius[i]) {
                            walls.near_mask(pos, radius[i])
                        } else {
                            0
                        };
                        (fw, tw, _) = wall_contacts::<N, T, DAMP, CLAMP>(
                            &walls, &cw, mask, pos, None, vpi, &wpi, radius[i], mass[i], shear,
                            roll, dt,
                        );
                        f += fw;
                        tq += tw;
                    }
                }
                let a_new = f * inv_mass[i] + g;
                unsafe {
                    let (w_old, al_old) = if T::ROTATION && diss {
                        (*w.at(i), *al.at(i))
                    } else {
                        (V3::zeros(), V3::zeros())
                    };
                    let h = hist.slice(i * S::HIST, S::HIST);
                    let xni = S::translate($init, pos, v.at(i), vpi, a.at(i), h, a_new, dt);
                    *xn.at(i) = xni;
                    if let Some(r) = x_ref.get(i) {
                        maxd2 = maxd2.max((xni - r).norm_squared());
                    }
                    if T::ROTATION {
                        let al_new = tq * inv_inertia[i];
                        let h = shist.slice(i * S::SPIN_HIST, S::SPIN_HIST);
                        S::spin($init, w.at(i), wp.at(i), al.at(i), h, al_new, dt);
                    }
                    if diss {
                        // The work of the contact forces over the step just
                        // taken, trapezoidal on the displacement (and, when
                        // rotating, on the mean spin): exact for the
                        // scheme's own discrete energy, sign friction
                        // included (see `World::observe_energy`). Where the
                        // scheme leaves x(t) as it is, the translation's
                        // part is summed telescoped, ½ F(t)·(x(t+dt) −
                        // x(t−dt)), its open end taken off where it is read
                        // (`World::bead_work`): no last-step force to rebuild.
                        let rot = if T::ROTATION {
                            (w_old + *w.at(i)) * (0.5 * dt)
                        } else {
                            V3::zeros()
                        };
                        let mut wk = 0.0;
                        if !S::CORRECTS_X {
                            let back = if $init { *pos } else { x_old };
                            wk = 0.5 * f.dot(&(xni - back));
                        } else if !$init {
                            let f_old = (a_old - g) * mass[i];
                            wk = 0.5 * (f_old + f).dot(&(*pos - x_old));
                        }
                        if T::ROTATION && !$init {
                            wk += 0.5 * (al_old / inv_inertia[i] + tq).dot(&rot);
                        }
                        *work.at(i) += wk;
                        // (A bead without a wall slot, at a run's first
                        // step only, is near no wall: its wall force is
                        // and stays zero.)
                        if wall_book && touched && at != NO_SLOT {
                            let dx = *pos - x_old;
                            let last = wlast.at(at as usize);
                            let [fo, to] = *last;
                            if !$init {
                                let mut ww = 0.5 * (fo + fw).dot(&dx);
                                if T::ROTATION {
                                    ww += 0.5 * (to + tw).dot(&rot);
                                }
                                *wwork.at(i) += ww;
                            }
                            *last = [fw, if T::ROTATION { tw } else { V3::zeros() }];
                        }
                    }
                }
            }
            maxd2
        };
        let (timing, t0) = ($s.timing, std::time::Instant::now());
        let barrier_ns = std::sync::atomic::AtomicU64::new(0);
        let mark = || {
            if timing {
                barrier_ns.store(
                    t0.elapsed().as_nanos() as u64,
                    std::sync::atomic::Ordering::Relaxed,
                );
            }
        };
        let maxd2 = $s.sched.region(threads, &pair, &gather, &mark);
        if timing {
            let total = t0.elapsed().as_secs_f64();
            let pair_s = barrier_ns.load(std::sync::atomic::Ordering::Relaxed) as f64 * 1e-9;
            $s.counters.pair_s += pair_s;
            $s.counters.gather_s += total - pair_s;
        }
        maxd2
    }};
}

impl World {
    /// Flag the pairs whose shear spring holds anything
    /// ([`holds_any`]), e.g. carried over a list build.
    pub(super) fn mark_held_shear(&mut self) {
        let hw = self.needs.history_width.max(1);
        for (t, h) in self.touch.iter_mut().zip(self.shear.chunks_exact(hw)) {
            if holds_any(h) {
                *t |= HELD_SHEAR;
            }
        }
    }

    /// The parallel part of a step (SPEC §2–3): bead–bead pair forces (one
    /// slot per listed pair) and large body–bead forces (one slot per
    /// candidate); then per bead, gather the slots in a fixed order, add walls
    /// and gravity, correct (or start up) the integrator and predict the next
    /// step into `xn`/`vp` (fused, so each bead's state is touched once per
    /// step). Returns the largest squared distance of a prediction from
    /// `x_ref`.
    pub(super) fn region<
        N: Normal,
        T: Tangential,
        S: Scheme,
        const DAMP: bool,
        const CLAMP: bool,
    >(
        &mut self,
        init: bool,
    ) -> f64 {
        if init {
            // One step of a run: the baseline build is enough (same
            // results as the AVX2 one), and every later step carries no
            // test of `init`.
            self.region_base::<N, T, S, DAMP, CLAMP, true>()
        } else if self.model.simd {
            // SAFETY: `simd` is set only when the CPU has AVX2 and FMA.
            unsafe { self.region_avx2::<N, T, S, DAMP, CLAMP>() }
        } else {
            self.region_base::<N, T, S, DAMP, CLAMP, false>()
        }
    }

    /// The region compiled for AVX2 (same arithmetic, same results: no
    /// contraction into fused multiply-adds is allowed), for every step but
    /// a run's first.
    #[target_feature(enable = "avx2,fma")]
    unsafe fn region_avx2<
        N: Normal,
        T: Tangential,
        S: Scheme,
        const DAMP: bool,
        const CLAMP: bool,
    >(
        &mut self,
    ) -> f64 {
        region_body!(self, false)
    }

    fn region_base<
        N: Normal,
        T: Tangential,
        S: Scheme,
        const DAMP: bool,
        const CLAMP: bool,
        const INIT: bool,
    >(
        &mut self,
    ) -> f64 {
        region_body!(self, INIT)
    }
}

/// Bits of `World::touch`: the pair's force slot holds the last step's
/// force (the pair touched then), and its shear spring may be non-zero
/// (it touched then, or its spring was carried over a list build).
pub(super) const HELD_FORCE: u8 = 1;
pub(super) const HELD_SHEAR: u8 = 2;

/// `s[i]` without the bounds check (checked in unit-test builds, as `Ptr`).
///
/// # Safety
/// `i < s.len()`.
#[inline(always)]
unsafe fn ld<T: Copy>(s: &[T], i: usize) -> T {
    if cfg!(test) {
        assert!(i < s.len(), "index {i} out of a list of {}", s.len());
    } else {
        debug_assert!(i < s.len());
    }
    // SAFETY: in bounds (caller; checked in test builds).
    unsafe { *s.get_unchecked(i) }
}

/// Whether any component of `v` is non-zero (`v != V3::zeros()`; ±0 are
/// zero): one test on the bits, no branch per component.
#[inline(always)]
fn nonzero(v: &V3) -> bool {
    (v.x.to_bits() | v.y.to_bits() | v.z.to_bits()) << 1 != 0
}

/// The springs' quadrature error of the pair (i, j) over the step just
/// taken, when the pair began or ended touching in it: the trapezoidal
/// work of the spring (summed per body in the gather pass) differs from the
/// change of its energy where the force switches on or off within the
/// step, by −½ k ξ_then ξ_now for a linear spring. That error is the
/// integrator's, so it is taken out of the work (and lands in the
/// residual, not in the dissipation). `xi_now` is the overlap now (≤ 0:
/// apart); the last step's comes from the positions then, in `xn` during
/// the pair pass. A pair in touch at both ends contributes nothing.
#[inline(always)]
fn switching<N: Normal>(
    c: &super::contact::PairCoef,
    xn: Ptr<V3>,
    i: usize,
    j: usize,
    rs: f64,
    xi_now: f64,
) -> f64 {
    // SAFETY: `xn` is only read during the pair pass (the gather pass
    // writes it after the barrier); i and j are beads of the list.
    let then = rs - unsafe { *xn.get(i) - *xn.get(j) }.norm();
    N::quadrature_error(c, then, xi_now)
}

#[cfg(test)]
mod tests {
    use super::Ptr;

    /// Unit-test builds check every index a pass takes through a `Ptr`
    /// against the buffer's length (the guard `World`'s buffer tests rely
    /// on): one past the end panics, the last entry does not.
    #[test]
    fn a_ptr_refuses_an_index_past_its_buffer_in_test_builds() {
        let mut v = vec![0u8; 4];
        let p = Ptr::new(&mut v);
        // SAFETY: in bounds.
        unsafe {
            *p.at(3) = 1;
            assert_eq!(p.slice(1, 3).len(), 3);
        }
        let past = |f: fn(Ptr<u8>)| std::panic::catch_unwind(|| f(p)).is_err();
        // SAFETY: the checks panic before any access out of bounds.
        assert!(past(|p| unsafe { *p.at(4) = 1 }));
        assert!(past(|p| unsafe { _ = *p.get(4) }));
        assert!(past(|p| unsafe { _ = p.slice(2, 3) }));
        assert_eq!(v, [0, 0, 0, 1]);
    }
}
