//! Large bodies (the ball): not binned in the cell grid, each with its own
//! candidate list of beads drawn from the grid; their forces are summed from
//! the candidate slots of the parallel region, in a fixed order, and they are
//! integrated serially.

use super::V3;
use super::contact::{Normal, Tangential, contact_parts_then};
use super::integrate::Scheme;
use super::walls::wall_forces;
use super::world::World;

impl World {
    /// Draw the candidate beads of every large body from the grid: those
    /// within its radius + the largest bead radius + the skin at the last
    /// list build.
    pub(super) fn build_candidates(&mut self) {
        let skin = self.model.skin;
        let rmax = self.beads.radius.iter().cloned().fold(0.0, f64::max);
        let x_ref = &self.nl.x_ref;
        let r = &self.beads.radius;
        // The last draw's lists stay beside the new ones until its springs
        // are carried over.
        std::mem::swap(&mut self.cand, &mut self.cand_old);
        std::mem::swap(&mut self.cand_start, &mut self.cand_start_old);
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
        let nc = self.cand.len();
        if self.needs.history {
            self.carry_large_springs();
        }
        // Zeroed: the slots are new (the energy book reads the last step's
        // force of a slot).
        self.cand_f.clear();
        self.cand_f.resize(nc, V3::zeros());
        if self.needs.rotation {
            self.cand_t.resize(nc, V3::zeros());
        }
        if self.needs.damped {
            self.cand_p.resize(nc, 0.0);
        }
        self.counters.candidate_builds += 1;
    }

    /// The springs of the last draw's candidates that are candidates again,
    /// into their new slots (both lists ascending: one merge per large
    /// body); new candidates start at zero. A bead that is no candidate any
    /// more is apart from the body by more than the skin's half at the
    /// least (a candidate is within the skin of touching at the list's
    /// positions, which no bead has left by half the skin), so its spring,
    /// zeroed when the contact ended, is zero: nothing is lost.
    fn carry_large_springs(&mut self) {
        let hw = self.needs.history_width;
        let mut springs = std::mem::take(&mut self.large_shear_old);
        springs.clear();
        springs.resize(self.cand.len() * hw, V3::zeros());
        let (old, new, held) = (&self.cand_old, &self.cand, &self.large_shear);
        // (A dropped candidate's spring is zero: checked in the unit
        // tests' build, whose scenes run every model with a ball.)
        let dropped = |k: usize| {
            if cfg!(test) {
                let s = &held[k * hw..(k + 1) * hw];
                assert!(
                    s.iter().all(|v| *v == V3::zeros()),
                    "a candidate dropped: {s:?}"
                );
            }
        };
        for b in 0..self.large.len() {
            let (mut k, k_end) = (self.cand_start_old[b], self.cand_start_old[b + 1]);
            for m in self.cand_start[b]..self.cand_start[b + 1] {
                while k < k_end && old[k] < new[m] {
                    dropped(k);
                    k += 1;
                }
                if k < k_end && old[k] == new[m] {
                    springs[m * hw..(m + 1) * hw].copy_from_slice(&held[k * hw..(k + 1) * hw]);
                    k += 1;
                }
            }
            (k..k_end).for_each(dropped);
        }
        self.large_shear_old = std::mem::replace(&mut self.large_shear, springs);
    }

    /// The springs of every large body with every bead, `history_width`
    /// per bead (`b * n + i`; zero for a bead that is not a candidate of
    /// `b`): the form a snapshot keeps. Empty unless the model keeps history.
    pub(super) fn large_springs_per_bead(&self) -> Vec<V3> {
        if !self.needs.history {
            return Vec::new();
        }
        let (n, hw) = (self.beads.len(), self.needs.history_width);
        let mut all = vec![V3::zeros(); self.large.len() * n * hw];
        for b in 0..self.large.len() {
            for m in self.cand_start[b]..self.cand_start[b + 1] {
                let at = (b * n + self.cand[m] as usize) * hw;
                all[at..at + hw].copy_from_slice(&self.large_shear[m * hw..(m + 1) * hw]);
            }
        }
        all
    }

    /// The candidates' springs from their per-bead form (a snapshot's),
    /// once the candidate lists are in place.
    pub(super) fn set_large_springs_per_bead(&mut self, all: &[V3]) {
        if !self.needs.history {
            return;
        }
        let (n, hw) = (self.beads.len(), self.needs.history_width);
        self.large_shear.clear();
        for b in 0..self.large.len() {
            for m in self.cand_start[b]..self.cand_start[b + 1] {
                let at = (b * n + self.cand[m] as usize) * hw;
                self.large_shear.extend_from_slice(&all[at..at + hw]);
            }
        }
    }

    /// The forces on the large bodies: the candidate slots of the region
    /// summed in order, then each other and the walls; then their
    /// integration step.
    pub(super) fn large_step<
        N: Normal,
        T: Tangential,
        S: Scheme,
        const DAMP: bool,
        const CLAMP: bool,
    >(
        &mut self,
        init: bool,
    ) {
        let dt = self.model.dt;
        let c = self.model.ball_bead;
        let diss = DAMP || T::DISSIPATES;
        let wall_book = diss && self.model.walls.any();
        let nlb = self.large.len();
        let lg = &mut self.large;
        for b in 0..nlb {
            let (xb, vb, rb) = (lg.x[b], lg.vp[b], lg.radius[b]);
            let mut fb = V3::zeros();
            let mut tb = V3::zeros();
            let mut pb = 0.0;
            for k in self.cand_start[b]..self.cand_start[b + 1] {
                fb -= self.cand_f[k];
                if T::ROTATION {
                    tb -= self.cand_t[k] * rb;
                }
                if DAMP {
                    pb += self.cand_p[k];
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
                let (mut s, mut roll) = (V3::zeros(), V3::zeros());
                let c = if N::PER_CONTACT {
                    let (m1, m2) = (lg.mass[b], lg.mass[b2]);
                    N::of_contact(&c, rb * lg.radius[b2] / rs, m1 * m2 / (m1 + m2))
                } else {
                    c
                };
                let w_rel = if T::ROLLING {
                    lg.wp[b] - lg.wp[b2]
                } else {
                    V3::zeros()
                };
                let k = contact_parts_then::<N, T, DAMP, CLAMP>(
                    &c,
                    rs - r,
                    rs - r,
                    &nrm,
                    &vc,
                    &mut s,
                    &mut roll,
                    dt,
                    &w_rel,
                    rb * lg.radius[b2] / rs,
                );
                fb += k.force;
                pb += k.normal_power;
                self.large_f[b2] -= k.force;
                if T::ROTATION {
                    tb -= k.torque * rb;
                    self.large_t[b2] -= k.torque * lg.radius[b2];
                }
                if T::ROLLING {
                    tb += k.rolling;
                    self.large_t[b2] -= k.rolling;
                }
            }
            let w = if T::ROTATION { lg.wp[b] } else { V3::zeros() };
            let (mut none, mut no_roll) = ([V3::zeros(); 5], [V3::zeros(); 5]);
            let (shear, roll) = match &mut self.large_wall_shear[..] {
                h if T::HISTORY && T::HW > 1 => {
                    let (a, b2) = h[b * T::HW..b * T::HW + 2].split_at_mut(1);
                    (&mut a[0], &mut b2[0])
                }
                h if T::HISTORY => (&mut h[b], &mut no_roll),
                _ => (&mut none, &mut no_roll),
            };
            let (fw, tw) = wall_forces::<N, T, DAMP, CLAMP>(
                &self.model.walls,
                &self.model.ball_wall,
                &xb,
                (!init).then_some(&lg.xn[b]),
                &vb,
                &w,
                rb,
                lg.mass[b],
                shear,
                roll,
                dt,
            );
            self.large_f[b] += fb + fw;
            self.large_t[b] += tb + tw;
            if DAMP && !init {
                lg.dashpot[b] += pb * dt;
            }
            self.large_wall[b] = (fw, tw);
        }
        let g = self.model.gravity.unwrap_or_else(V3::zeros);
        for i in 0..nlb {
            let f = self.large_f[i];
            let a_new = f * lg.inv_mass[i] + g;
            let (a_old, x_old) = (lg.a[i], lg.xn[i]);
            let (w_old, al_old) = if T::ROTATION {
                (lg.w[i], lg.alpha[i])
            } else {
                (V3::zeros(), V3::zeros())
            };
            let h = &mut lg.hist[i * S::HIST..(i + 1) * S::HIST];
            lg.xn[i] = S::translate(
                init,
                &mut lg.x[i],
                &mut lg.v[i],
                &mut lg.vp[i],
                &mut lg.a[i],
                h,
                a_new,
                dt,
            );
            let tq = self.large_t[i];
            if T::ROTATION {
                let al = tq * lg.inv_inertia[i];
                let h = &mut lg.spin_hist[i * S::SPIN_HIST..(i + 1) * S::SPIN_HIST];
                S::spin(
                    init,
                    &mut lg.w[i],
                    &mut lg.wp[i],
                    &mut lg.alpha[i],
                    h,
                    al,
                    dt,
                );
            }
            if diss {
                // The contacts' work over the step, as for the beads
                // (`kernels`): trapezoidal on the displacement and spin.
                let dx = lg.x[i] - x_old;
                let rot = if T::ROTATION {
                    (w_old + lg.w[i]) * (0.5 * dt)
                } else {
                    V3::zeros()
                };
                if !init {
                    let f_old = (a_old - g) * lg.mass[i];
                    let mut wk = 0.5 * (f_old + f).dot(&dx);
                    if T::ROTATION {
                        wk += 0.5 * (al_old / lg.inv_inertia[i] + tq).dot(&rot);
                    }
                    lg.work[i] += wk;
                }
                if wall_book {
                    let (fw, tw) = self.large_wall[i];
                    if !init {
                        let mut ww = 0.5 * (lg.wall_f[i] + fw).dot(&dx);
                        if T::ROTATION {
                            ww += 0.5 * (lg.wall_t[i] + tw).dot(&rot);
                        }
                        lg.wall_work[i] += ww;
                    }
                    lg.wall_f[i] = fw;
                    if T::ROTATION {
                        lg.wall_t[i] = tw;
                    }
                }
            }
        }
        self.large_f.iter_mut().for_each(|f| *f = V3::zeros());
        self.large_t.iter_mut().for_each(|f| *f = V3::zeros());
    }
}
