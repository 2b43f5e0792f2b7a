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

/// Half Verlet list in CSR form: the partners j > i of body i are
/// `nbr[start[i]..start[i+1]]`, ascending. `rev` lists, for each body j, the
/// pair slots k where j is the second body, in ascending k.
#[derive(Debug, Default, Clone)]
pub struct VerletList {
    pub start: Vec<u32>,
    pub nbr: Vec<u32>,
    pub rev_start: Vec<u32>,
    pub rev: Vec<u32>,
    /// Inverse of `rev`: pair k is entry `rev_slot[k]` of the reverse lists.
    pub rev_slot: Vec<u32>,
    /// Listed pairs of each body that touched at the build (a cost estimate).
    pub touching: Vec<u32>,
    /// Positions at the last build.
    pub x_ref: Vec<V3>,
    pub grid: CellGrid,
    pub skin: f64,
    pub builds: u64,
    // scratch for carrying history over a rebuild
    old_start: Vec<u32>,
    old_nbr: Vec<u32>,
    chunks: Vec<ChunkBuf>,
    hist_scratch: Vec<V3>,
}

/// Per-chunk scratch of a parallel list build.
#[derive(Debug, Default, Clone)]
struct ChunkBuf {
    nbr: Vec<u32>,
    counts: Vec<u32>,
    touching: Vec<u32>,
}

impl VerletList {
    pub fn new(skin: f64) -> Self {
        VerletList {
            skin,
            ..Default::default()
        }
    }

    pub fn pairs(&self) -> usize {
        self.nbr.len()
    }

    /// Rebuild from positions `x` with radii `r`. When `history` is given
    /// (its vectors, `width` per pair), each pair that survives keeps its
    /// values and new pairs start at zero.
    pub fn build(&mut self, x: &[V3], r: &[f64], history: Option<(&mut Vec<V3>, usize)>) {
        let n = x.len();
        let rmax = r.iter().cloned().fold(0.0, f64::max);
        let skin = self.skin;
        self.grid.build(x, 2.0 * rmax + skin);
        std::mem::swap(&mut self.start, &mut self.old_start);
        std::mem::swap(&mut self.nbr, &mut self.old_nbr);
        // Each chunk of bodies searches its cells in parallel into its own
        // reusable buffer; the buffers are then concatenated in order, so the
        // list is the same whatever the thread count.
        const CHUNK: usize = 256;
        let nchunks = n.div_ceil(CHUNK);
        if self.chunks.len() < nchunks {
            self.chunks.resize_with(nchunks, Default::default);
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
        if nchunks > 1 {
            self.chunks[..nchunks]
                .par_iter_mut()
                .enumerate()
                .for_each(|(c, buf)| search(c, buf));
        } else if nchunks == 1 {
            search(0, &mut self.chunks[0]);
        }
        self.start.clear();
        self.nbr.clear();
        self.touching.clear();
        self.start.push(0);
        for buf in &self.chunks[..nchunks] {
            self.touching.extend_from_slice(&buf.touching);
            for &k in &buf.counts {
                let last = *self.start.last().unwrap_or(&0);
                self.start.push(last + k);
            }
            self.nbr.extend_from_slice(&buf.nbr);
        }
        if let Some((h, hw)) = history {
            let mut new_h = std::mem::take(&mut self.hist_scratch);
            new_h.clear();
            new_h.resize(self.nbr.len() * hw, V3::zeros());
            if self.old_start.len() == n + 1 {
                for i in 0..n {
                    let (os, oe) = (self.old_start[i] as usize, self.old_start[i + 1] as usize);
                    let (ns, ne) = (self.start[i] as usize, self.start[i + 1] as usize);
                    let (mut a, mut b) = (os, ns);
                    while a < oe && b < ne {
                        match self.old_nbr[a].cmp(&self.nbr[b]) {
                            std::cmp::Ordering::Less => a += 1,
                            std::cmp::Ordering::Greater => b += 1,
                            std::cmp::Ordering::Equal => {
                                new_h[b * hw..(b + 1) * hw]
                                    .copy_from_slice(&h[a * hw..(a + 1) * hw]);
                                a += 1;
                                b += 1;
                            }
                        }
                    }
                }
            }
            self.hist_scratch = std::mem::replace(h, new_h);
        }
        // Reverse index: pair slots where each body is the second one.
        self.rev_start.clear();
        self.rev_start.resize(n + 1, 0);
        for &j in &self.nbr {
            self.rev_start[j as usize + 1] += 1;
        }
        for i in 0..n {
            self.rev_start[i + 1] += self.rev_start[i];
        }
        self.rev.clear();
        self.rev.resize(self.nbr.len(), 0);
        self.rev_slot.clear();
        self.rev_slot.resize(self.nbr.len(), 0);
        // Scan pairs in order; reuse old_start as the cursor buffer.
        self.old_start.clear();
        self.old_start
            .extend_from_slice(&self.rev_start[..n.max(1)]);
        for (k, &j) in self.nbr.iter().enumerate() {
            let slot = &mut self.old_start[j as usize];
            self.rev[*slot as usize] = k as u32;
            self.rev_slot[k] = *slot;
            *slot += 1;
        }
        self.old_start.clear();
        self.x_ref.clear();
        self.x_ref.extend_from_slice(x);
        self.builds += 1;
    }
}
