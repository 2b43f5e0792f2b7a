//! The box walls: infinite-mass planes with the contact law of SPEC §2
//! (m_eff = m), normals pointing into the box.

use super::V3;
use super::contact::{Normal, PairCoef, Tangential, contact_parts};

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
    /// Whether a body of radius `r` at `x` may touch a plane: one cheap
    /// test before the plane loop (a body it passes over touches none).
    #[inline(always)]
    pub fn near(&self, x: &V3, r: f64) -> bool {
        self.side
            .is_some_and(|w| x.x < r || x.x > w - r || x.y < r || x.y > w - r)
            || (self.floor && x.z < r)
    }

    /// `near(a, r) || near(b, r)` in one test without branches: on the
    /// least and greatest coordinates of the two (the energy book asks
    /// whether a body was near a plane at either end of its step).
    #[inline(always)]
    pub fn near_either(&self, a: &V3, b: &V3, r: f64) -> bool {
        let (lo, hi) = (a.inf(b), a.sup(b));
        let side = match self.side {
            Some(w) => (lo.x < r) | (hi.x > w - r) | (lo.y < r) | (hi.y > w - r),
            None => false,
        };
        side | (self.floor & (lo.z < r))
    }
}

/// Contacts of one body with the box walls (SPEC §2). Returns (force,
/// torque). `shear` is the body's history, one slot per plane (unused
/// unless the tangential model keeps history). What the walls dissipate is
/// counted from their work (`World::energy_raw`), not from a power here.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn wall_forces<N: Normal, T: Tangential, const DAMP: bool, const CLAMP: bool>(
    walls: &Walls,
    c: &PairCoef,
    x: &V3,
    v: &V3,
    w: &V3,
    r: f64,
    shear: &mut [V3; 5],
    dt: f64,
) -> (V3, V3) {
    let (f, t, _, _) = wall_contacts::<N, T, DAMP, CLAMP>(walls, c, x, None, v, w, r, shear, dt);
    (f, t)
}

/// [`wall_forces`], and with `book` = the body's position of the last step
/// the walls' springs' quadrature error over the step (see
/// `kernels::wall_switching`) for every plane it began or ended touching,
/// in the same plane loop; last, whether the body is near a plane
/// ([`Walls::near`]). A body near none returns at once: the caller
/// accounts for the contacts it ended.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn wall_contacts<N: Normal, T: Tangential, const DAMP: bool, const CLAMP: bool>(
    walls: &Walls,
    c: &PairCoef,
    x: &V3,
    book: Option<&V3>,
    v: &V3,
    w: &V3,
    r: f64,
    shear: &mut [V3; 5],
    dt: f64,
) -> (V3, V3, f64, bool) {
    let mut f = V3::zeros();
    let mut t = V3::zeros();
    // Most bodies touch no wall: one cheap test before the plane loop.
    if !walls.near(x, r) {
        if T::HISTORY {
            *shear = [V3::zeros(); 5];
        }
        return (f, t, 0.0, false);
    }
    let mut e = 0.0;
    for &(slot, axis, pos, sign) in walls.planes() {
        let xi = r - sign * (x[axis] - pos);
        if let Some(then) = book {
            let then = r - sign * (then[axis] - pos);
            if (then > 0.0) != (xi > 0.0) {
                e += N::quadrature_error(c, then, xi);
            }
        }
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
        let k = contact_parts::<N, T, DAMP, CLAMP>(c, xi, &n, &vc, &mut shear[slot], dt);
        f += k.force;
        if T::ROTATION {
            t -= k.torque * r;
        }
    }
    (f, t, e, true)
}
