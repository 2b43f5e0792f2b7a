//! Bit-for-bit comparison of a world's whole state: every buffer a
//! snapshot keeps ([`WorldState`]: positions, predicted positions,
//! velocities and their evaluation copies, accelerations, the integrator's
//! history, angular velocities, accelerations and spin history, the energy
//! book's per-body sums, the walls' last forces and torques, every
//! tangential spring of pairs, walls and large bodies, the neighbour list's
//! reference positions, the candidate lists, the last step's pair forces
//! and the counters), for the ball as for the beads. `bench`'s 1-vs-n-thread
//! check and `output.timing_repeats` use it.

use crate::engine::snapshot::{BodiesState, WorldState};

/// Equal bit for bit: a float by its bits (so −0 differs from 0 and a NaN
/// equals itself), a list by its length and every element.
trait Same {
    fn same(&self, other: &Self) -> bool;
}

impl Same for f64 {
    fn same(&self, other: &Self) -> bool {
        self.to_bits() == other.to_bits()
    }
}

macro_rules! same_by_eq {
    ($($t:ty),*) => {$(
        impl Same for $t {
            fn same(&self, other: &Self) -> bool {
                self == other
            }
        }
    )*};
}
same_by_eq!(u32, u64, usize, bool);

impl<T: Same, const N: usize> Same for [T; N] {
    fn same(&self, other: &Self) -> bool {
        self.iter().zip(other).all(|(a, b)| a.same(b))
    }
}

impl<T: Same> Same for Vec<T> {
    fn same(&self, other: &Self) -> bool {
        self.len() == other.len() && self.iter().zip(other).all(|(a, b)| a.same(b))
    }
}

/// The fields of two world states that are not bit-identical, named as
/// the snapshot names them (`beads.w`, `large.v`, `shear`, …); empty when
/// the states are the same. Every field is named below: a field added to
/// the snapshot does not compile here until it is compared.
pub fn state_differences(a: &WorldState, b: &WorldState) -> Vec<String> {
    let mut out = Vec::new();
    bodies("beads", &a.beads, &b.beads, &mut out);
    bodies("large", &a.large, &b.large, &mut out);
    let WorldState {
        beads: _,
        large: _,
        time,
        steps,
        list_builds,
        candidate_builds,
        list_dirty,
        pending_maxd2,
        x_ref,
        nl_builds,
        shear,
        wall_shear,
        large_wall_shear,
        large_shear,
        cand,
        cand_start,
        cand_ref,
        touched,
        cand_f,
    } = a;
    let mut field = |name: &str, same: bool| {
        if !same {
            out.push(name.to_string());
        }
    };
    field("time", time.same(&b.time));
    field("steps", steps.same(&b.steps));
    field("list_builds", list_builds.same(&b.list_builds));
    field(
        "candidate_builds",
        candidate_builds.same(&b.candidate_builds),
    );
    field("list_dirty", list_dirty.same(&b.list_dirty));
    field("pending_maxd2", pending_maxd2.same(&b.pending_maxd2));
    field("x_ref", x_ref.same(&b.x_ref));
    field("nl_builds", nl_builds.same(&b.nl_builds));
    field("shear", shear.same(&b.shear));
    field("wall_shear", wall_shear.same(&b.wall_shear));
    field(
        "large_wall_shear",
        large_wall_shear.same(&b.large_wall_shear),
    );
    field("large_shear", large_shear.same(&b.large_shear));
    field("cand", cand.same(&b.cand));
    field("cand_start", cand_start.same(&b.cand_start));
    field("cand_ref", cand_ref.same(&b.cand_ref));
    field("touched", touched.same(&b.touched));
    field("cand_f", cand_f.same(&b.cand_f));
    out
}

fn bodies(what: &str, a: &BodiesState, b: &BodiesState, out: &mut Vec<String>) {
    let BodiesState {
        id,
        radius,
        mass,
        x,
        xn,
        v,
        vp,
        a: acc,
        hist,
        w,
        wp,
        alpha,
        spin_hist,
        work,
        dashpot,
        wall_work,
        wall_f,
        wall_t,
        last_step,
    } = a;
    let mut field = |name: &str, same: bool| {
        if !same {
            out.push(format!("{what}.{name}"));
        }
    };
    field("id", id.same(&b.id));
    field("radius", radius.same(&b.radius));
    field("mass", mass.same(&b.mass));
    field("x", x.same(&b.x));
    field("xn", xn.same(&b.xn));
    field("v", v.same(&b.v));
    field("vp", vp.same(&b.vp));
    field("a", acc.same(&b.a));
    field("hist", hist.same(&b.hist));
    field("w", w.same(&b.w));
    field("wp", wp.same(&b.wp));
    field("alpha", alpha.same(&b.alpha));
    field("spin_hist", spin_hist.same(&b.spin_hist));
    field("work", work.same(&b.work));
    field("dashpot", dashpot.same(&b.dashpot));
    field("wall_work", wall_work.same(&b.wall_work));
    field("wall_f", wall_f.same(&b.wall_f));
    field("wall_t", wall_t.same(&b.wall_t));
    field("last_step", last_step.same(&b.last_step));
}
