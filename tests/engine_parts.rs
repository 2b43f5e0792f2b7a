//! The engine's parts against their own definitions, one part at a time:
//! the neighbour grid and Verlet list against a brute-force search of every
//! pair, the box walls' near tests against the planes they name. The whole
//! engine's tests (physics, numerics, runs) reach these parts only through
//! a run, where a list that is a superset of the right one, or a near test
//! that says yes too often, changes no result.

use cannonball::engine::V3;
use cannonball::engine::neighbor::{CellGrid, IN_BLOCK, VerletList, block_count};
use cannonball::engine::walls::Walls;

/// A small deterministic generator (uniform in [0, 1)).
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn in_box(&mut self, lo: f64, hi: f64) -> V3 {
        V3::new(
            lo + (hi - lo) * self.next(),
            lo + (hi - lo) * self.next(),
            lo + (hi - lo) * self.next(),
        )
    }
}

/// `n` beads of radius 4-6 mm in a cube of side `side`.
fn beads(n: usize, side: f64, seed: u64) -> (Vec<V3>, Vec<f64>) {
    let mut g = Lcg(seed);
    let x = (0..n).map(|_| g.in_box(0.0, side)).collect();
    let r = (0..n).map(|_| 0.004 + 0.002 * g.next()).collect();
    (x, r)
}

/// Every pair i < j closer than r_i + r_j + skin, by brute force, as
/// partners of each i in ascending order.
fn brute_pairs(x: &[V3], r: &[f64], skin: f64) -> Vec<Vec<u32>> {
    (0..x.len())
        .map(|i| {
            (i + 1..x.len())
                .filter(|&j| {
                    let cut = r[i] + r[j] + skin;
                    (x[i] - x[j]).norm_squared() < cut * cut
                })
                .map(|j| j as u32)
                .collect()
        })
        .collect()
}

/// The list's every array against its definition.
fn check_list(l: &VerletList, x: &[V3], r: &[f64], skin: f64, what: &str) {
    let n = x.len();
    let want = brute_pairs(x, r, skin);
    assert_eq!(l.start.len(), n + 1, "{what}: start");
    assert_eq!(l.start[0], 0, "{what}");
    for i in 0..n {
        let got = &l.nbr[l.start[i] as usize..l.start[i + 1] as usize];
        assert_eq!(got, &want[i][..], "{what}: partners of {i}");
        // Touching: listed partners within r_i + r_j.
        let touching = want[i]
            .iter()
            .filter(|&&j| {
                let rs = r[i] + r[j as usize];
                (x[i] - x[j as usize]).norm_squared() < rs * rs
            })
            .count();
        assert_eq!(l.touching[i] as usize, touching, "{what}: touching of {i}");
    }
    let total: usize = want.iter().map(Vec::len).sum();
    assert_eq!((l.nbr.len(), l.pairs()), (total, total), "{what}");
    // The blocks: contiguous, covering every body, their count the bed's
    // alone, each about an equal share of the pair work.
    let nb = block_count(n);
    assert_eq!(l.blocks.len(), nb + 1, "{what}: blocks");
    assert_eq!((l.blocks[0], l.blocks[nb]), (0, n as u32), "{what}: blocks");
    assert!(
        l.blocks.windows(2).all(|w| w[0] <= w[1]),
        "{what}: {:?}",
        l.blocks
    );
    let total: u64 = (0..n).map(|i| l.weight(i)).sum();
    let heaviest = (0..n).map(|i| l.weight(i)).max().unwrap_or(0);
    for b in 0..nb {
        let w: u64 = (l.blocks[b]..l.blocks[b + 1])
            .map(|i| l.weight(i as usize))
            .sum();
        assert!(
            w <= total / nb as u64 + heaviest,
            "{what}: block {b} holds {w} of {total}"
        );
    }
    let block = |i: usize| l.blocks.partition_point(|&s| s as usize <= i) - 1;
    // The slots: a pair across blocks (every pair, without in-block sums)
    // has one, in the reverse list of its second body, in ascending pair
    // order; a pair within a block has none.
    assert_eq!(l.rev_start.len(), n + 1, "{what}: rev_start");
    assert_eq!(l.rev_start[0], 0, "{what}");
    // Slots are kept for the pairs across blocks only, the tail of each
    // body's partners.
    assert_eq!(l.cross_start.len(), n + 1, "{what}: cross_start");
    assert_eq!(l.cross_slot.len(), l.slots(), "{what}: cross_slot");
    let mut slot_of = vec![usize::MAX; l.slots()];
    for i in 0..n {
        for k in l.start[i] as usize..l.start[i + 1] as usize {
            let j = l.nbr[k] as usize;
            let apart = !l.in_block || block(j) != block(i);
            if !apart {
                assert_eq!(l.slot(i, k), IN_BLOCK, "{what}: pair {i}-{j}");
                continue;
            }
            let s = l.slot(i, k) as usize;
            assert!(
                (l.rev_start[j] as usize..l.rev_start[j + 1] as usize).contains(&s),
                "{what}: slot of pair {i}-{j}"
            );
            assert_eq!(slot_of[s], usize::MAX, "{what}: slot {s} twice");
            slot_of[s] = k;
        }
    }
    for j in 0..n {
        let got = &slot_of[l.rev_start[j] as usize..l.rev_start[j + 1] as usize];
        assert!(
            got.windows(2).all(|w| w[0] < w[1]),
            "{what}: reverse list of {j}"
        );
        assert!(
            got.iter().all(|&k| k != usize::MAX),
            "{what}: reverse list of {j}"
        );
    }
    assert_eq!(l.x_ref, x, "{what}: reference positions");
}

#[test]
fn the_verlet_list_is_every_pair_within_the_cut_once_with_its_reverse_index() {
    let skin = 0.002;
    // 700 beads: three chunks of the parallel search (256 each); 100 and
    // 1 and 0: one chunk, and the degenerate lists; 2500 beads: eight
    // blocks. Pairs within a block summed where computed, and not.
    for (n, side, in_block) in [
        (700, 0.12, true),
        (100, 0.06, true),
        (2, 0.01, true),
        (1, 0.05, true),
        (0, 0.05, true),
        (2500, 0.16, true),
        (2500, 0.16, false),
        (700, 0.12, false),
    ] {
        let (x, r) = beads(n, side, 7 + n as u64);
        let mut l = VerletList::new(skin, in_block);
        l.build(&x, &r, None);
        check_list(&l, &x, &r, skin, &format!("{n} beads"));
        assert_eq!(l.builds, 1);
        // Cells of one cut of the largest pair, 2 r_max + skin (few enough
        // here not to be coarsened): the 27 cells around a bead hold every
        // partner, and no more than they must (a list is the same with
        // cells of a metre, only slower).
        let rmax = r.iter().cloned().fold(0.0, f64::max);
        assert_eq!(
            l.grid.h,
            (2.0 * rmax + skin).max(1e-12),
            "{n} beads: cell side"
        );
        // Moved and rebuilt in the same buffers: the new positions' list,
        // nothing of the old one left.
        let mut g = Lcg(99);
        let y: Vec<V3> = x.iter().map(|p| p + g.in_box(-0.004, 0.004)).collect();
        l.build(&y, &r, None);
        check_list(&l, &y, &r, skin, &format!("{n} beads, moved"));
        assert_eq!(l.builds, 2);
    }
    // Pairs at the cut: inside by a hair listed, at it not.
    let r = [0.005, 0.005];
    let cut = 0.01 + skin;
    for (d, listed) in [
        (cut * (1.0 - 1e-12), true),
        (cut, false),
        (cut * 1.01, false),
    ] {
        let x = [V3::zeros(), V3::new(d, 0.0, 0.0)];
        let mut l = VerletList::new(skin, true);
        l.build(&x, &r, None);
        assert_eq!(l.pairs(), listed as usize, "d = {d}");
    }
    // One body far away: the grid coarsens (at most max(8 n, 64) cells)
    // and the list is still every pair.
    let (mut x, r) = beads(300, 0.08, 3);
    x[17] = V3::new(50.0, -20.0, 7.0);
    let mut l = VerletList::new(skin, true);
    l.build(&x, &r, None);
    check_list(&l, &x, &r, skin, "one far body");
    let g = &l.grid;
    assert!(g.dims.iter().product::<usize>() <= 8 * 300, "{:?}", g.dims);
}

/// A rebuild carries each surviving pair's history, `hw` vectors of it
/// (the shear spring, and a rolling spring's: `Tangential::HW`), and
/// starts new pairs at zero. The largest bed has more bodies than one
/// round of the build's search (64 chunks of 256): its list is searched
/// in two rounds, written over the old one.
#[test]
fn a_rebuild_keeps_the_history_of_pairs_that_stay_and_zeroes_new_ones() {
    let skin = 0.002;
    for (n, hw) in [(400, 1), (60, 1), (400, 2), (60, 2), (17_000, 1)] {
        // The same density of bodies at every n.
        let side = 0.08 * (n as f64 / 400.0).cbrt().max(1.0);
        let (x, r) = beads(n, side, 5);
        let mut l = VerletList::new(skin, true);
        let mut h = Vec::new();
        l.build(&x, &r, Some((&mut h, hw)));
        // A first build has no old pairs: every value zero.
        assert_eq!(h.len(), l.pairs() * hw);
        assert!(h.iter().all(|v| *v == V3::zeros()));
        // Mark the values of two pairs in three with their two bodies and
        // their place; the others hold nothing (zero), as a pair apart does,
        // so the marked ones have to move to be carried.
        let pair_of = |l: &VerletList, k: usize| {
            let i = l.start.partition_point(|&s| s as usize <= k) - 1;
            (i, l.nbr[k] as usize)
        };
        let holds = |i: usize, j: usize| !(i + j).is_multiple_of(3);
        let mark = |i: usize, j: usize, m: usize| {
            if holds(i, j) {
                V3::new(i as f64, j as f64, 1.0 + m as f64)
            } else {
                V3::zeros()
            }
        };
        for (k, v) in h.iter_mut().enumerate() {
            let (i, j) = pair_of(&l, k / hw);
            *v = mark(i, j, k % hw);
        }
        let old: std::collections::HashSet<(usize, usize)> =
            (0..l.pairs()).map(|k| pair_of(&l, k)).collect();
        let mut g = Lcg(11);
        let y: Vec<V3> = x.iter().map(|p| p + g.in_box(-0.003, 0.003)).collect();
        l.build(&y, &r, Some((&mut h, hw)));
        check_list(&l, &y, &r, skin, "moved");
        assert_eq!(h.len(), l.pairs() * hw);
        let (mut kept, mut fresh) = (0, 0);
        for (k, v) in h.iter().enumerate() {
            let (i, j) = pair_of(&l, k / hw);
            if old.contains(&(i, j)) {
                assert_eq!(*v, mark(i, j, k % hw), "pair {i}-{j}, vector {}", k % hw);
                kept += holds(i, j) as usize;
            } else {
                assert_eq!(*v, V3::zeros(), "new pair {i}-{j}");
                fresh += 1;
            }
        }
        assert!(kept > 0 && fresh > 0, "kept {kept}, new {fresh}");
        // Another number of bodies: nothing carries over.
        let (z, rz) = beads(n + 1, side, 5);
        l.build(&z, &rz, Some((&mut h, hw)));
        assert_eq!(h.len(), l.pairs() * hw);
        assert!(h.iter().all(|v| *v == V3::zeros()));
    }
}

#[test]
fn the_cell_grid_bins_every_body_once_in_its_cell_and_finds_the_box() {
    for (n, side, h) in [(500, 0.1, 0.012), (40, 0.05, 0.02), (1, 0.05, 0.01)] {
        let (x, _) = beads(n, side, 21 + n as u64);
        let mut g = CellGrid::default();
        g.build(&x, h);
        let lo = x.iter().fold(V3::repeat(f64::INFINITY), |a, p| a.inf(p));
        let hi = x
            .iter()
            .fold(V3::repeat(f64::NEG_INFINITY), |a, p| a.sup(p));
        assert_eq!(g.origin, lo);
        // Cells of the side asked for (few enough here), covering the
        // bodies' bounding box.
        assert_eq!(g.h, h, "{n} beads");
        for a in 0..3 {
            assert_eq!(g.dims[a], ((hi[a] - lo[a]) / h).floor() as usize + 1);
        }
        let nc = g.dims.iter().product::<usize>();
        assert_eq!(g.cell_start.len(), nc + 1);
        assert_eq!(g.cell_start[0], 0);
        assert_eq!(g.cell_start[nc] as usize, n);
        assert_eq!(g.items.len(), n);
        let mut seen = vec![0; n];
        for c in 0..nc {
            let cell = &g.items[g.cell_start[c] as usize..g.cell_start[c + 1] as usize];
            assert!(cell.windows(2).all(|w| w[0] < w[1]), "cell {c} ascending");
            for &i in cell {
                seen[i as usize] += 1;
                assert_eq!(g.cell_index(g.coords(&x[i as usize])), c);
            }
        }
        assert!(seen.iter().all(|&s| s == 1), "every body once");
        // The cell of a point is where it lies (clamped to the grid).
        for (i, p) in x.iter().enumerate() {
            let c = g.coords(p);
            for a in 0..3 {
                let f = ((p[a] - lo[a]) / h).floor() as usize;
                assert_eq!(c[a], f.min(g.dims[a] - 1), "body {i} axis {a}");
            }
        }
        assert_eq!(g.coords(&(lo - V3::repeat(1.0))), [0, 0, 0]);
        assert_eq!(
            g.coords(&(hi + V3::repeat(1.0))),
            [g.dims[0] - 1, g.dims[1] - 1, g.dims[2] - 1]
        );
        // A box's bodies: every body inside it, each once, and only
        // bodies of the cells it overlaps.
        let (blo, bhi) = (V3::repeat(0.3 * side), V3::repeat(0.7 * side));
        let mut found = Vec::new();
        g.for_each_in_box(&blo, &bhi, |j| found.push(j));
        let mut sorted = found.clone();
        sorted.sort_unstable();
        sorted.dedup();
        assert_eq!(sorted.len(), found.len(), "each once");
        let (ca, cb) = (g.coords(&blo), g.coords(&bhi));
        for (i, p) in x.iter().enumerate() {
            let inside = (0..3).all(|a| p[a] >= blo[a] && p[a] <= bhi[a]);
            let c = g.coords(p);
            let in_cells = (0..3).all(|a| c[a] >= ca[a] && c[a] <= cb[a]);
            assert_eq!(found.contains(&(i as u32)), in_cells, "body {i}");
            if inside {
                assert!(in_cells, "body {i} inside the box");
            }
        }
    }
    // An empty grid finds nothing.
    let mut g = CellGrid::default();
    g.build(&[], 0.01);
    let mut any = false;
    g.for_each_in_box(&V3::repeat(-1.0), &V3::repeat(1.0), |_| any = true);
    assert!(!any);
    // Cells a few per body at most: one far body makes them coarser than
    // asked (by factors of 1.25), never more than max(8 n, 64).
    let (mut x, _) = beads(50, 0.05, 8);
    x[0] = V3::new(30.0, 30.0, 30.0);
    g.build(&x, 0.01);
    let nc: usize = g.dims.iter().product();
    assert!(nc <= 400 && g.h > 0.01, "{:?} h {}", g.dims, g.h);
    // The coarsening stops at the first factor that fits: one 1.25 less
    // would not.
    let ext = V3::repeat(30.0)
        - x.iter()
            .skip(1)
            .fold(V3::repeat(f64::INFINITY), |a, p| a.inf(p));
    let cells = |h: f64| (0..3).map(|a| (ext[a] / h).floor() + 1.0).product::<f64>();
    assert!(
        cells(g.h) <= 400.0 && cells(g.h / 1.25) > 400.0,
        "h {}",
        g.h
    );
}

/// (slot, axis, position, inward sign) of the five planes of a box of side
/// `w`, in slot order.
fn planes_of(w: f64) -> [(usize, usize, f64, f64); 5] {
    [
        (0, 0, 0.0, 1.0),
        (1, 0, w, -1.0),
        (2, 1, 0.0, 1.0),
        (3, 1, w, -1.0),
        (4, 2, 0.0, 1.0),
    ]
}

#[test]
fn the_walls_near_tests_name_the_planes_within_a_radius() {
    let w = 0.1;
    let all = planes_of(w);
    for (side, floor) in [
        (Some(w), true),
        (Some(w), false),
        (None, true),
        (None, false),
    ] {
        let walls = Walls::new(side, floor);
        let present: Vec<_> = all
            .iter()
            .filter(|p| if p.0 == 4 { floor } else { side.is_some() })
            .copied()
            .collect();
        assert_eq!(walls.planes(), &present[..], "{side:?} {floor}");
        assert_eq!(walls.any(), !present.is_empty());
        // The mask of a body: bit s set when the plane of slot s is closer
        // than r to its centre (r − sign (x − pos) > 0).
        let mask_of = |x: &V3, r: f64| -> u8 {
            present
                .iter()
                .filter(|&&(_, axis, pos, sign)| r - sign * (x[axis] - pos) > 0.0)
                .map(|&(slot, ..)| 1u8 << slot)
                .fold(0, |a, b| a | b)
        };
        let mut g = Lcg(4);
        let mut near = 0;
        for _ in 0..4000 {
            let a = g.in_box(-0.01, w + 0.01);
            let b = a + g.in_box(-0.01, 0.01);
            let r = 0.002 + 0.01 * g.next();
            let (ma, mb) = (mask_of(&a, r), mask_of(&b, r));
            assert_eq!(walls.near_mask(&a, r), ma, "{side:?} {floor} {a:?} r {r}");
            assert_eq!(walls.near(&a, r), ma != 0, "{side:?} {floor} {a:?} r {r}");
            assert_eq!(walls.near_mask_either(&a, &b, r), ma | mb);
            assert_eq!(walls.near_either(&a, &b, r), (ma | mb) != 0);
            near += (ma != 0) as usize;
        }
        assert!(!walls.any() || near > 100, "{near} near");
        // At exactly r from a plane: not near (the overlap is 0).
        if let Some(w) = side {
            let r = 0.01;
            for x in [
                V3::new(r, 0.5 * w, 0.5),
                V3::new(w - r, 0.5 * w, 0.5),
                V3::new(0.5 * w, r, 0.5),
                V3::new(0.5 * w, w - r, 0.5),
            ] {
                assert_eq!(walls.near_mask(&x, r), 0, "{x:?}");
                assert!(!walls.near(&x, r), "{x:?}");
            }
        }
        let on_floor = V3::new(0.05, 0.05, 0.01);
        assert!(!walls.near(&on_floor, 0.01));
        assert_eq!(walls.near(&on_floor, 0.0100001), floor);
    }
}
