//! The box walls: infinite-mass planes with the contact law of SPEC §2
//! (m_eff = m), normals pointing into the box.

use super::V3;
use super::contact::{Normal, PairCoef, Tangential, contact_parts_then};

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
    /// (axis, position, inward sign) by history slot (the bits of a near
    /// mask); unused slots are never in a mask.
    by_slot: [(usize, f64, f64); 5],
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
        let mut by_slot = [(0, 0.0, 0.0); 5];
        for &(slot, axis, pos, sign) in &planes[..count] {
            by_slot[slot] = (axis, pos, sign);
        }
        Walls {
            side,
            floor,
            planes,
            count,
            by_slot,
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
    /// The planes a body of radius `r` at `x` may touch, as a mask of
    /// their history slots (bit s: the plane of slot s): one cheap test per
    /// plane, no branches, before the plane loop (most bodies touch none).
    #[inline(always)]
    pub fn near_mask(&self, x: &V3, r: f64) -> u8 {
        self.mask_between(x, x, r)
    }

    /// The planes a body may touch at either end of its step, at `a` or at
    /// `b` ([`Walls::near_mask`] of both, or-ed), in one test on the least
    /// and greatest coordinates of the two (the energy book asks for both
    /// ends).
    #[inline(always)]
    pub fn near_mask_either(&self, a: &V3, b: &V3, r: f64) -> u8 {
        self.mask_between(&a.inf(b), &a.sup(b), r)
    }

    /// `near_mask_either(a, b, r) != 0`, cheaper: most bodies are near no
    /// plane at either end, and this test rules them out before any mask
    /// is built. On the least and greatest coordinates of the two (fewer
    /// instructions under callgrind than two tests of one position).
    #[inline(always)]
    pub fn near_either(&self, a: &V3, b: &V3, r: f64) -> bool {
        let (lo, hi) = (a.inf(b), a.sup(b));
        let side = match self.side {
            Some(w) => (lo.x < r) | (hi.x > w - r) | (lo.y < r) | (hi.y > w - r),
            None => false,
        };
        side | (self.floor & (lo.z < r))
    }

    /// `near_mask(x, r) != 0`, cheaper (see [`Walls::near_either`]).
    #[inline(always)]
    pub fn near(&self, x: &V3, r: f64) -> bool {
        self.near_either(x, x, r)
    }

    #[inline(always)]
    fn mask_between(&self, lo: &V3, hi: &V3, r: f64) -> u8 {
        let side = match self.side {
            Some(w) => {
                (lo.x < r) as u8
                    | ((hi.x > w - r) as u8) << 1
                    | ((lo.y < r) as u8) << 2
                    | ((hi.y > w - r) as u8) << 3
            }
            None => 0,
        };
        side | ((self.floor & (lo.z < r)) as u8) << 4
    }
}

/// Contacts of one body with the box walls (SPEC §2). Returns (force,
/// torque). `shear` is the body's history, one slot per plane (unused
/// unless the tangential model keeps history), `roll` its rolling springs
/// (unused unless the rolling law keeps one, `Tangential::HW` = 2);
/// `x_then` the body's
/// position of the last step, read by tangential laws that read the last
/// overlap (`Tangential::THEN`; none: this step's). What the walls
/// dissipate is counted from their work (`World::energy_raw`), not from a
/// power here.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn wall_forces<N: Normal, T: Tangential, const DAMP: bool, const CLAMP: bool>(
    walls: &Walls,
    c: &PairCoef,
    x: &V3,
    x_then: Option<&V3>,
    v: &V3,
    w: &V3,
    r: f64,
    m: f64,
    shear: &mut [V3; 5],
    roll: &mut [V3; 5],
    dt: f64,
) -> (V3, V3) {
    let mask = if walls.near(x, r) {
        walls.near_mask(x, r)
    } else {
        0
    };
    // (Where the law reads the last overlap, the quadrature error that
    // comes with it is not wanted here.)
    let then = if T::THEN { x_then } else { None };
    let (f, t, _) =
        wall_contacts::<N, T, DAMP, CLAMP>(walls, c, mask, x, then, v, w, r, m, shear, roll, dt);
    (f, t)
}

/// [`wall_forces`] (`m` the body's mass) on the planes of `mask` ([`Walls::near_mask`]; the
/// history of every other plane is zeroed), and with `book` = the body's
/// position of the last step the walls' springs' quadrature error over the
/// step (see `kernels::switching`) for every plane it began or ended
/// touching, in the same plane loop: `mask` then holds the planes near at
/// either end ([`Walls::near_mask_either`]). A tangential law that reads
/// the last overlap (`Tangential::THEN`) reads it from `book` too (none:
/// this step's).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn wall_contacts<N: Normal, T: Tangential, const DAMP: bool, const CLAMP: bool>(
    walls: &Walls,
    c: &PairCoef,
    mask: u8,
    x: &V3,
    book: Option<&V3>,
    v: &V3,
    w: &V3,
    r: f64,
    m: f64,
    shear: &mut [V3; 5],
    roll: &mut [V3; 5],
    dt: f64,
) -> (V3, V3, f64) {
    // A plane is a sphere of infinite radius and mass: R* = r, m* = m.
    // (No copy of the pair's coefficients where they are the contact's.)
    let own;
    let c = if N::PER_CONTACT {
        own = N::of_contact(c, r, m);
        &own
    } else {
        c
    };
    let mut f = V3::zeros();
    let mut t = V3::zeros();
    if T::HISTORY {
        for slot in 0..5 {
            if mask & (1 << slot) == 0 {
                shear[slot] = V3::zeros();
                if T::HW > 1 {
                    roll[slot] = V3::zeros();
                }
            }
        }
    }
    let mut e = 0.0;
    // The near planes in slot order (the order of `Walls::planes`).
    let mut m = mask;
    while m != 0 {
        let slot = m.trailing_zeros() as usize;
        m &= m - 1;
        let (axis, pos, sign) = walls.by_slot[slot];
        let xi = r - sign * (x[axis] - pos);
        let mut xi_then = xi;
        if let Some(then) = book {
            let then = r - sign * (then[axis] - pos);
            if (then > 0.0) != (xi > 0.0) || (!N::EXACT_TRAPEZOID && then > 0.0) {
                e += N::quadrature_error(c, then, xi);
            }
            xi_then = then;
        }
        if xi <= 0.0 {
            if T::HISTORY {
                shear[slot] = V3::zeros();
                if T::HW > 1 {
                    roll[slot] = V3::zeros();
                }
            }
            continue;
        }
        let mut n = V3::zeros();
        n[axis] = sign;
        let mut vc = *v;
        if T::ROTATION {
            vc -= (w * r).cross(&n);
        }
        let k = contact_parts_then::<N, T, DAMP, CLAMP>(
            c,
            xi,
            xi_then,
            &n,
            &vc,
            &mut shear[slot],
            &mut roll[slot],
            dt,
            w,
            r,
        );
        f += k.force;
        if T::ROTATION {
            t -= k.torque * r;
        }
        if T::ROLLING {
            t += k.rolling;
        }
    }
    (f, t, e)
}
