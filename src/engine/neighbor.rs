//! Neighbour search in O(N): a cell grid feeding half Verlet lists with a
//! skin. Large bodies (the ball) are not binned: cells stay sized for beads,
//! and each large body keeps its own candidate list drawn from the grid.
//! All buffers are reused; a rebuild allocates only when a list outgrows its
//! capacity.

use rayon::prelude::*;

use super::V3;

/// A uniform grid over the bounding box of the binned positions.
#[derive(Debug, Default, Clone)]
pub struct CellGrid {
    pub origin: V3,
    pub h: f64,
    pub dims: [usize; 3],
    /// cell_start[c]..cell_start[c+1] indexes `items`.
    pub cell_start: Vec<u32>,
    pub items: Vec<u32>,
    cell_of: Vec<u32>,
    cursor: Vec<u32>,
}

impl CellGrid {
    /// Bin `x` into cells of side ≥ `h`. The number of cells is capped at a
    /// few per body, so one far-away body cannot blow up memory.
    pub fn build(&mut self, x: &[V3], h: f64) {
        let n = x.len();
        let (mut lo, mut hi) = (V3::repeat(f64::INFINITY), V3::repeat(f64::NEG_INFINITY));
        for p in x {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        if n == 0 {
            lo = V3::zeros();
            hi = V3::zeros();
        }
        let ext = hi - lo;
        let max_cells = (8 * n).max(64) as f64;
        let mut h = h.max(1e-12);
        loop {
            let cells: f64 = (0..3).map(|a| (ext[a] / h).floor() + 1.0).product();
            if cells <= max_cells {
                break;
            }
            h *= 1.25;
        }
        self.origin = lo;
        self.h = h;
        for a in 0..3 {
            self.dims[a] = (ext[a] / h).floor() as usize + 1;
        }
        let nc = self.dims[0] * self.dims[1] * self.dims[2];
        self.cell_start.clear();
        self.cell_start.resize(nc + 1, 0);
        self.cell_of.clear();
        for p in x {
            let c = self.cell_index(self.coords(p));
            self.cell_of.push(c as u32);
            self.cell_start[c + 1] += 1;
        }
        for c in 0..nc {
            self.cell_start[c + 1] += self.cell_start[c];
        }
        self.items.clear();
        self.items.resize(n, 0);
        // Fill in index order, so each cell lists its bodies ascending.
        let mut cursor = std::mem::take(&mut self.cursor);
        cursor.clear();
        cursor.extend_from_slice(&self.cell_start[..nc]);
        for (i, &c) in self.cell_of.iter().enumerate() {
            let slot = &mut cursor[c as usize];
            self.items[*slot as usize] = i as u32;
            *slot += 1;
        }
        self.cursor = cursor;
    }

    #[inline]
    pub fn coords(&self, p: &V3) -> [usize; 3] {
        let mut c = [0usize; 3];
        for a in 0..3 {
            let f = ((p[a] - self.origin[a]) / self.h).floor();
            c[a] = if f <= 0.0 {
                0
            } else {
                (f as usize).min(self.dims[a] - 1)
            };
        }
        c
    }

    #[inline]
    pub fn cell_index(&self, c: [usize; 3]) -> usize {
        (c[2] * self.dims[1] + c[1]) * self.dims[0] + c[0]
    }

    /// Bodies in the cells overlapping the box [lo, hi], cell by cell.
    pub fn for_each_in_box(&self, lo: &V3, hi: &V3, mut f: impl FnMut(u32)) {
        if self.items.is_empty() {
            return;
        }
        let (a, b) = (self.coords(lo), self.coords(hi));
        for cz in a[2]..=b[2] {
            for cy in a[1]..=b[1] {
                for cx in a[0]..=b[0] {
                    let c = self.cell_index([cx, cy, cz]);
                    for &j in
                        &self.items[self.cell_start[c] as usize..self.cell_start[c + 1] as usize]
                    {
                        f(j);
                    }
                }
            }
        }
    }
}

/// The slot ([`VerletList::slot`]) of a pair summed where it is computed:
/// both bodies in one block of a list that sums them so (see
/// [`VerletList::blocks`]).
pub const IN_BLOCK: u32 = u32::MAX;

/// Whether a pair's springs hold anything: any bit set, a signed zero too
/// (the pair pass writes them back to +0 when the pair parts, so a −0 is a
/// spring it computed). What a list build carries over, and what the
/// world flags as held.
pub fn holds_any(s: &[V3]) -> bool {
    s.iter()
        .any(|v| (v.x.to_bits() | v.y.to_bits() | v.z.to_bits()) != 0)
}

/// Blocks of the beads a list cuts for a bed of `n`: one below
/// `order::SERIAL_BELOW` beads (they step serially), else at least 8 (up
/// to 8 threads share the pair pass) and one per 65 536 beads beyond. It
/// depends on the bed alone, never on the thread count.
pub fn block_count(n: usize) -> usize {
    if n < super::order::SERIAL_BELOW {
        1
    } else {
        (n / 65_536).clamp(8, 255)
    }
}

/// Half Verlet list in CSR form: the partners j > i of body i are
/// `nbr[start[i]..start[i+1]]`, ascending.
///
/// The bodies are cut into `blocks` of contiguous bodies with about equal
/// pair work, fixed by the list alone (never by the thread count). A pair
/// of two bodies in one block is summed into both bodies' totals where it
/// is computed, by whoever runs the block (its slot is `IN_BLOCK`); a
/// pair across blocks (or every pair, when `in_block` is off) has a slot of
/// its own, in the reverse lists: for each body j, `rev_start[j]..
/// rev_start[j + 1]` are the slots of the pairs where j is the second body,
/// in ascending pair order, and pair k has slot [`VerletList::slot`]. A
/// body's pairs across blocks are the tail of its ascending partners (those
/// past its block's end), so their slots are kept for those pairs only:
/// body i's are `cross_slot[cross_start[i]..cross_start[i + 1]]`, for its
/// last `cross_start[i + 1] - cross_start[i]` partners.
#[derive(Debug, Default, Clone)]
pub struct VerletList {
    pub start: Vec<u32>,
    pub nbr: Vec<u32>,
    pub rev_start: Vec<u32>,
    pub cross_start: Vec<u32>,
    pub cross_slot: Vec<u32>,
    /// Block boundaries: block `b` is bodies `blocks[b]..blocks[b + 1]`.
    pub blocks: Vec<u32>,
    /// Whether pairs within a block are summed where computed (no slot).
    pub in_block: bool,
    /// Listed pairs of each body that touched at the build (a cost estimate).
    pub touching: Vec<u32>,
    /// Positions at the last build.
    pub x_ref: Vec<V3>,
    pub grid: CellGrid,
    pub skin: f64,
    pub builds: u64,
    /// Scratch: the reverse slots' cursors of a build.
    cursor: Vec<u32>,
    /// The chunk buffers of one round of a build's search (a round's
    /// worth of the list, not the whole list's).
    chunks: Vec<ChunkBuf>,
    /// The pairs whose springs a rebuild carries over (those that hold
    /// anything): the partner of each, `carry_start` per body. The springs
    /// themselves wait at the front of the springs' own buffer (see
    /// [`VerletList::build`]); both are emptied once the build is done.
    carry_j: Vec<u32>,
    carry_start: Vec<u32>,
}

/// Per-chunk scratch of a parallel list build.
#[derive(Debug, Default, Clone)]
struct ChunkBuf {
    nbr: Vec<u32>,
    counts: Vec<u32>,
    touching: Vec<u32>,
}

impl VerletList {
    /// A list with this skin; `in_block` as [`VerletList::in_block`].
    pub fn new(skin: f64, in_block: bool) -> Self {
        VerletList {
            skin,
            in_block,
            ..Default::default()
        }
    }

    pub fn pairs(&self) -> usize {
        self.nbr.len()
    }

    /// Pairs with a slot of their own (across blocks, or all of them).
    pub fn slots(&self) -> usize {
        self.rev_start.last().copied().unwrap_or(0) as usize
    }

    /// Body i's first list slot whose pair has a slot of its own, and where
    /// its slots begin in `cross_slot`: pair k of i has slot
    /// `cross_slot[base + k - first]` when `k >= first`, else none.
    #[inline(always)]
    pub fn cross_of(&self, i: usize) -> (usize, usize) {
        let (a, b) = (
            self.cross_start[i] as usize,
            self.cross_start[i + 1] as usize,
        );
        (self.start[i + 1] as usize - (b - a), a)
    }

    /// The slot of pair k, a pair of body i: `IN_BLOCK` for one summed
    /// where it is computed.
    pub fn slot(&self, i: usize, k: usize) -> u32 {
        let (first, base) = self.cross_of(i);
        if k >= first {
            self.cross_slot[base + k - first]
        } else {
            IN_BLOCK
        }
    }

    /// The pair pass's estimate of bead `i`'s work: a touching pair costs
    /// about four times a listed one that is apart.
    pub fn weight(&self, i: usize) -> u64 {
        (self.start[i + 1] - self.start[i] + 3 * self.touching[i]) as u64 + 1
    }

    /// Rebuild from positions `x` with radii `r`. When `history` is given
    /// (its vectors, `width` per pair), each pair that survives keeps its
    /// values and new pairs start at zero.
    pub fn build(&mut self, x: &[V3], r: &[f64], mut history: Option<(&mut Vec<V3>, usize)>) {
        let n = x.len();
        let rmax = r.iter().cloned().fold(0.0, f64::max);
        let skin = self.skin;
        self.grid.build(x, 2.0 * rmax + skin);
        if let Some((h, hw)) = &mut history {
            // The springs that hold anything (any bit set, a signed zero
            // too), moved in order to the front of their buffer, with their
            // pairs set aside from the list they belong to (the one about to
            // be replaced); the others are zero, as every new pair's starts.
            // A copy of them would be a touching pair's springs per bead
            // more at every build (some 60 B per bead in a dense bed).
            let hw = *hw;
            self.carry_j.clear();
            self.carry_start.clear();
            if self.start.len() == n + 1 {
                self.carry_start.push(0);
                for i in 0..n {
                    for a in self.start[i] as usize..self.start[i + 1] as usize {
                        if holds_any(&h[a * hw..(a + 1) * hw]) {
                            let m = self.carry_j.len();
                            if m < a {
                                h.copy_within(a * hw..(a + 1) * hw, m * hw);
                            }
                            self.carry_j.push(self.nbr[a]);
                        }
                    }
                    self.carry_start.push(self.carry_j.len() as u32);
                }
            }
        }
        // Chunks of bodies search their cells in parallel, a round of
        // chunks at a time, each into its own reusable buffer; each round's
        // buffers are then appended in order, so the list is the same
        // whatever the thread count (and the round's size), and the
        // buffers hold a round's pairs, not a second copy of the list.
        const CHUNK: usize = 256;
        const ROUND: usize = 64;
        let nchunks = n.div_ceil(CHUNK);
        if self.chunks.len() < nchunks.min(ROUND) {
            self.chunks
                .resize_with(nchunks.min(ROUND), Default::default);
        }
        let grid = &self.grid;
        let dims = grid.dims;
        let search = |c: usize, buf: &mut ChunkBuf| {
            buf.nbr.clear();
            buf.counts.clear();
            buf.touching.clear();
            for i in c * CHUNK..((c + 1) * CHUNK).min(n) {
                let xi = x[i];
                let ri = r[i];
                let cc = grid.coords(&xi);
                let seg = buf.nbr.len();
                let mut touching = 0u32;
                for cz in cc[2].saturating_sub(1)..=(cc[2] + 1).min(dims[2] - 1) {
                    for cy in cc[1].saturating_sub(1)..=(cc[1] + 1).min(dims[1] - 1) {
                        for cx in cc[0].saturating_sub(1)..=(cc[0] + 1).min(dims[0] - 1) {
                            let cell = grid.cell_index([cx, cy, cz]);
                            let (s, e) = (
                                grid.cell_start[cell] as usize,
                                grid.cell_start[cell + 1] as usize,
                            );
                            // Each cell lists its bodies ascending: only
                            // the tail past i can pair with it (half list).
                            for &j in grid.items[s..e].iter().rev() {
                                if (j as usize) <= i {
                                    break;
                                }
                                let rs = ri + r[j as usize];
                                let cut = rs + skin;
                                let d2 = (xi - x[j as usize]).norm_squared();
                                if d2 < cut * cut {
                                    buf.nbr.push(j);
                                    touching += (d2 < rs * rs) as u32;
                                }
                            }
                        }
                    }
                }
                buf.nbr[seg..].sort_unstable();
                buf.counts.push((buf.nbr.len() - seg) as u32);
                buf.touching.push(touching);
            }
        };
        self.start.clear();
        self.nbr.clear();
        self.touching.clear();
        self.start.push(0);
        for first in (0..nchunks).step_by(ROUND) {
            let m = ROUND.min(nchunks - first);
            if m > 1 {
                self.chunks[..m]
                    .par_iter_mut()
                    .enumerate()
                    .for_each(|(c, buf)| search(first + c, buf));
            } else {
                search(first, &mut self.chunks[0]);
            }
            for buf in &self.chunks[..m] {
                self.touching.extend_from_slice(&buf.touching);
                for &k in &buf.counts {
                    let last = *self.start.last().unwrap_or(&0);
                    self.start.push(last + k);
                }
                self.nbr.extend_from_slice(&buf.nbr);
            }
        }
        if let Some((h, hw)) = history {
            // Each carried pair's slot in the new list (reusing `carry_j`);
            // the pairs the new list no longer has (none in a run: a pair
            // holding anything touched a step ago, well within the skin)
            // are dropped, the rest moved up in order.
            let mut m = 0;
            if !self.carry_start.is_empty() {
                for i in 0..n {
                    let (mut a, oe) = (
                        self.carry_start[i] as usize,
                        self.carry_start[i + 1] as usize,
                    );
                    let (mut b, ne) = (self.start[i] as usize, self.start[i + 1] as usize);
                    while a < oe && b < ne {
                        match self.carry_j[a].cmp(&self.nbr[b]) {
                            std::cmp::Ordering::Less => a += 1,
                            std::cmp::Ordering::Greater => b += 1,
                            std::cmp::Ordering::Equal => {
                                if m < a {
                                    h.copy_within(a * hw..(a + 1) * hw, m * hw);
                                }
                                self.carry_j[m] = b as u32;
                                (m, a, b) = (m + 1, a + 1, b + 1);
                            }
                        }
                    }
                }
            }
            // The new list's springs in the same buffer, filled from its end:
            // the carried springs wait at its front in the pairs' order, and
            // each one's new slot is at or past its place there (every
            // carried pair before it is listed again), so no spring is
            // written over before it is read.
            let len = self.nbr.len() * hw;
            if h.len() < len {
                h.resize(len, V3::zeros());
            }
            let mut done = self.nbr.len();
            for c in (0..m).rev() {
                let b = self.carry_j[c] as usize;
                assert!(c <= b, "a carried spring would be overwritten");
                h[(b + 1) * hw..done * hw].fill(V3::zeros());
                if c < b {
                    h.copy_within(c * hw..(c + 1) * hw, b * hw);
                }
                done = b;
            }
            h[..done * hw].fill(V3::zeros());
            h.truncate(len);
            self.carry_j = Vec::new();
            self.carry_start = Vec::new();
        }
        // Blocks of about equal pair work.
        let nb = block_count(n);
        let total: u64 = (0..n).map(|i| self.weight(i)).sum();
        self.blocks.clear();
        self.blocks.push(0);
        let mut acc = 0u64;
        for i in 0..n {
            acc += self.weight(i);
            let b = self.blocks.len() as u64;
            if b < nb as u64 && acc * nb as u64 >= b * total {
                self.blocks.push(i as u32 + 1);
            }
        }
        while self.blocks.len() <= nb {
            self.blocks.push(n as u32);
        }
        // Slots of the pairs summed apart, where each body is the second one.
        self.rev_start.clear();
        self.rev_start.resize(n + 1, 0);
        self.cross_start.clear();
        self.cross_start.resize(n + 1, 0);
        for b in 0..nb {
            let end = if self.in_block { self.blocks[b + 1] } else { 0 };
            let (lo, hi) = (self.blocks[b] as usize, self.blocks[b + 1] as usize);
            for i in lo..hi {
                for k in self.start[i] as usize..self.start[i + 1] as usize {
                    let j = self.nbr[k];
                    if j >= end {
                        self.rev_start[j as usize + 1] += 1;
                        self.cross_start[i + 1] += 1;
                    }
                }
            }
        }
        for i in 0..n {
            self.rev_start[i + 1] += self.rev_start[i];
            self.cross_start[i + 1] += self.cross_start[i];
        }
        // Scan pairs in order, a cursor per body; a body's pairs across
        // blocks are the tail of its ascending partners.
        self.cursor.clear();
        self.cursor.extend_from_slice(&self.rev_start[..n.max(1)]);
        self.cross_slot.clear();
        for i in 0..n {
            let (first, _) = self.cross_of(i);
            for k in first..self.start[i + 1] as usize {
                let slot = &mut self.cursor[self.nbr[k] as usize];
                self.cross_slot.push(*slot);
                *slot += 1;
            }
        }
        self.cursor.clear();
        self.x_ref.clear();
        self.x_ref.extend_from_slice(x);
        self.builds += 1;
    }
}
