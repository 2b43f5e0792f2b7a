//! The order of the beads in memory: beds of `SERIAL_BELOW` beads or more are
//! renumbered in space so that each thread's share is one block of the bed.

use std::borrow::Borrow;

use super::V3;
use super::bodies::BodyInit;

/// Scenes with fewer beads than this step serially, and keep their beads
/// in the order given.
pub const SERIAL_BELOW: usize = 1000;

/// Renumber the beads in space: slabs one cell wide across the widest
/// horizontal axis, within a slab layers one cell high, within a layer along
/// the other horizontal axis. Each thread's contiguous share of the beads is
/// then one block of the bed, so few pairs cross between threads and little
/// data travels between cores; and the beads touching the floor come in
/// runs, which the wall test predicts well. Ids are kept; the order depends
/// on the input alone, never on the thread count. `gravity` names the
/// vertical (the model's, when there is gravity); the cells are a bead
/// diameter plus the list's `skin` wide.
pub fn spatial_order<B: Borrow<BodyInit>>(beads: &mut [B], gravity: Option<V3>, skin: f64) {
    let (mut lo, mut hi) = (V3::repeat(f64::INFINITY), V3::repeat(f64::NEG_INFINITY));
    let mut rmax = 0.0f64;
    for b in beads.iter() {
        let b = b.borrow();
        lo = lo.inf(&b.pos);
        hi = hi.sup(&b.pos);
        rmax = rmax.max(b.radius);
    }
    let ext = hi - lo;
    // The vertical is the axis of gravity when there is gravity.
    let up = gravity.map(|g| g.iamax());
    let mut axes = [0usize, 1, 2];
    axes.sort_by(|&a, &b| {
        (Some(a) == up)
            .cmp(&(Some(b) == up))
            .then(ext[b].total_cmp(&ext[a]))
            .then(a.cmp(&b))
    });
    let h = (2.0 * rmax + skin).max(1e-12);
    let cell = |p: &V3, k: usize| ((p[k] - lo[k]) / h).floor() as i64;
    beads.sort_by(|a, b| {
        let (a, b) = (a.borrow(), b.borrow());
        cell(&a.pos, axes[0])
            .cmp(&cell(&b.pos, axes[0]))
            .then(cell(&a.pos, axes[2]).cmp(&cell(&b.pos, axes[2])))
            .then(a.pos[axes[1]].total_cmp(&b.pos[axes[1]]))
    });
}
