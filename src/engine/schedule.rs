//! The parallel schedule of a step: one parallel region per step, with two
//! passes over the beads (pair forces, then gather and integrate) and a
//! barrier between them.
//!
//! The beads of each pass are cut into chunks with fixed boundaries. Each
//! worker owns a territory of contiguous chunks and walks it from the front;
//! a worker that finishes early takes chunks from the back of the others'
//! territories, where they are smallest. A chunk writes only its own beads'
//! slots, so who runs it never changes a result: the results are the same
//! bits for any thread count and any timing.
//!
//! Taking work, not waiting for a given thread, is what makes the barrier
//! safe inside a shared rayon pool: a worker only waits for chunks that a
//! running worker has claimed and is computing. When all pool threads are
//! busy with other runs of a sweep, the calling thread runs every chunk
//! itself and the region never blocks.
//!
//! Every word that workers share sits on its own cache line, and claims
//! carry the region number instead of being reset, so a worker walking its
//! own territory touches only lines it already holds.

use std::ops::Range;
use std::sync::atomic::{AtomicU64, Ordering};

/// Chunks per territory. Sizes halve towards the back of a territory (1/2,
/// 1/4, 1/4 of it): a worker claims only a few chunks, and what others take
/// is the end of it. (3 measured best of 1, 2, 3, 4, 6 and 10 chunks; the
/// differences are within 2%.)
const PER_TERRITORY: usize = 3;

/// Chunk boundaries of one pass: chunk `c` is `bounds[c]..bounds[c + 1]`;
/// territory `t` is chunks `t * per .. (t + 1) * per`.
#[derive(Debug, Default, Clone)]
pub struct Chunks {
    bounds: Vec<usize>,
    territories: usize,
    per: usize,
}

impl Chunks {
    /// Cut `0..n` into territories of about equal total weight, each into
    /// chunks of halving weight (one chunk when serial).
    pub fn plan(&mut self, n: usize, territories: usize, weight: impl Fn(usize) -> u64) {
        let territories = territories.max(1);
        let per = if territories == 1 { 1 } else { PER_TERRITORY };
        self.territories = territories;
        self.per = per;
        // Cumulative weight at which each chunk ends, as a fraction of the total.
        let mut ends = Vec::with_capacity(territories * per);
        for t in 0..territories {
            let (a, b) = (
                t as f64 / territories as f64,
                (t + 1) as f64 / territories as f64,
            );
            let mut left = 1.0;
            for k in 0..per {
                left = if k + 1 < per { left * 0.5 } else { 0.0 };
                ends.push(a + (b - a) * (1.0 - left));
            }
        }
        let total: u64 = (0..n).map(&weight).sum();
        self.bounds.clear();
        self.bounds.push(0);
        let mut acc = 0u64;
        let mut e = 0;
        for i in 0..n {
            acc += weight(i);
            while e + 1 < ends.len() && acc as f64 >= ends[e] * total as f64 {
                self.bounds.push(i + 1);
                e += 1;
            }
        }
        while self.bounds.len() < ends.len() {
            self.bounds.push(n);
        }
        self.bounds.push(n);
    }

    /// Deal the given blocks (`bounds[b]..bounds[b + 1]`) out as chunks to
    /// `territories` of about equal count, contiguous, the front ones one
    /// more where they do not divide; a territory short of its share ends
    /// in empty chunks.
    pub fn deal(&mut self, bounds: &[u32], territories: usize) {
        let nb = bounds.len().saturating_sub(1);
        let t = territories.max(1);
        let per = nb.div_ceil(t).max(1);
        self.territories = t;
        self.per = per;
        let end = bounds.last().copied().unwrap_or(0) as usize;
        self.bounds.clear();
        self.bounds.push(0);
        let (base, extra) = (nb / t, nb % t);
        let mut b = 0;
        for u in 0..t {
            let own = base + usize::from(u < extra);
            for k in 0..per {
                if k < own {
                    b += 1;
                }
                self.bounds
                    .push(bounds.get(b).copied().unwrap_or(0) as usize);
            }
        }
        debug_assert_eq!(*self.bounds.last().unwrap(), end);
    }

    pub fn len(&self) -> usize {
        self.bounds.len().saturating_sub(1)
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn territories(&self) -> usize {
        self.territories
    }

    fn range(&self, c: usize) -> Range<usize> {
        self.bounds[c]..self.bounds[c + 1]
    }
}

/// One cache line (two, against adjacent-line prefetch) per shared word, so
/// workers never contend on a line they do not both need.
#[derive(Debug, Default)]
#[repr(align(128))]
struct Line<T>(T);

/// The claim state of one territory in one region, packed in one word:
/// region number (48 bits: 2.8e14 steps before it wraps), next chunk from the
/// front, one past the last unclaimed chunk from the back (8 bits each). A
/// word from an earlier region reads as "nothing claimed yet", so nothing is
/// reset between regions.
fn pack(region: u64, front: u64, back: u64) -> u64 {
    (region << 16) | (front << 8) | back
}

/// Claim one chunk of territory `u` in `region`: from the front (its owner)
/// or from the back (anyone else). Returns the chunk's index in the territory.
fn claim(word: &AtomicU64, region: u64, per: u64, front: bool) -> Option<u64> {
    let mut cur = word.load(Ordering::Relaxed);
    loop {
        let (f, b) = if cur >> 16 == region {
            ((cur >> 8) & 0xff, cur & 0xff)
        } else {
            (0, per)
        };
        if f >= b {
            return None;
        }
        let (next, got) = if front {
            (pack(region, f + 1, b), f)
        } else {
            (pack(region, f, b - 1), b - 1)
        };
        match word.compare_exchange_weak(cur, next, Ordering::Relaxed, Ordering::Relaxed) {
            Ok(_) => return Some(got),
            Err(now) => cur = now,
        }
    }
}

/// The two passes' chunks, and the claims and barrier of a region.
#[derive(Debug, Default)]
pub struct Schedule {
    pub first: Chunks,
    pub second: Chunks,
    /// Claim words, one per territory and pass.
    claims: [Vec<Line<AtomicU64>>; 2],
    /// First-pass chunks each worker has completed, ever (the barrier
    /// counts these).
    completed: Vec<Line<AtomicU64>>,
    /// Regions run so far (numbers start at 1).
    region: u64,
    /// Plan key (list build, threads) of the current chunks.
    key: Option<(u64, usize)>,
}

impl Clone for Schedule {
    /// A copy starts without a plan (it is re-planned at its first step).
    fn clone(&self) -> Self {
        Schedule::default()
    }
}

impl Schedule {
    /// Whether the chunks were planned for this key.
    pub fn planned_for(&self, key: (u64, usize)) -> bool {
        self.key == Some(key)
    }

    /// Cut the beads for `threads` workers: the first pass by the given
    /// blocks (dealt out whole), the second by its per-bead work estimate.
    pub fn plan(
        &mut self,
        key: (u64, usize),
        n: usize,
        threads: usize,
        first_blocks: &[u32],
        w_second: impl Fn(usize) -> u64,
    ) {
        let t = threads.max(1);
        self.first.deal(first_blocks, t);
        self.second.plan(n, t, w_second);
        for c in &mut self.claims {
            c.clear();
            c.resize_with(t, Default::default);
        }
        self.completed.clear();
        self.completed.resize_with(t, Default::default);
        self.key = Some(key);
    }

    /// Run one region on up to `threads` threads: `first` on every chunk of
    /// the first pass, then (after all of them are done) `second` on every
    /// chunk of the second. `barrier` is called by the calling thread once
    /// it has passed the barrier (the stage timers use it). Returns the
    /// largest value `second` returned (0 when there is none).
    pub fn region(
        &mut self,
        threads: usize,
        first: &(impl Fn(Range<usize>) + Sync),
        second: &(impl Fn(Range<usize>) -> f64 + Sync),
        barrier: &(impl Fn() + Sync),
    ) -> f64 {
        self.region += 1;
        let s = &*self;
        let nt = s.first.territories().max(1);
        let region = s.region;
        // No worker runs now: the counts are stable.
        let base: u64 = s
            .completed
            .iter()
            .map(|c| c.0.load(Ordering::Relaxed))
            .sum();
        let target = base + s.first.len() as u64;
        let work = |t: usize| -> f64 {
            let mine = &s.completed[t].0;
            take(&s.first, &s.claims[0], region, t, |r| {
                first(r);
                mine.fetch_add(1, Ordering::Release);
                0.0
            });
            let mut spins = 0u32;
            loop {
                let done: u64 = s
                    .completed
                    .iter()
                    .map(|c| c.0.load(Ordering::Acquire))
                    .sum();
                if done >= target {
                    break;
                }
                spins += 1;
                if spins < 4096 {
                    std::hint::spin_loop();
                } else {
                    // Oversubscribed: let the thread computing the chunk run.
                    std::thread::yield_now();
                }
            }
            if t == 0 {
                barrier();
            }
            take(&s.second, &s.claims[1], region, t, second)
        };
        if nt <= 1 || threads <= 1 {
            work(0)
        } else {
            fan(0, nt.min(threads), &work)
        }
    }
}

/// `work(t)` for t in lo..hi through nested joins (no allocation).
fn fan(lo: usize, hi: usize, work: &(impl Fn(usize) -> f64 + Sync)) -> f64 {
    if hi - lo <= 1 {
        return work(lo);
    }
    let mid = lo + (hi - lo) / 2;
    let (x, y) = rayon::join(|| fan(lo, mid, work), || fan(mid, hi, work));
    x.max(y)
}

/// Claim and run chunks as worker `t`: its own territory from the front,
/// then the others' from the back. Every chunk is run exactly once in all.
/// Returns the largest value `f` returned.
fn take(
    chunks: &Chunks,
    claims: &[Line<AtomicU64>],
    region: u64,
    t: usize,
    f: impl Fn(Range<usize>) -> f64,
) -> f64 {
    let (nt, per) = (chunks.territories.max(1), chunks.per);
    let mut m = 0.0f64;
    let t = t % nt;
    for k in 0..nt {
        let u = (t + k) % nt;
        while let Some(i) = claim(&claims[u].0, region, per as u64, k == 0) {
            let c = u * per + i as usize;
            m = m.max(f(chunks.range(c)));
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chunks_cover_every_bead_once_in_order() {
        let mut c = Chunks::default();
        for (n, t) in [
            (0, 2),
            (1, 2),
            (7, 2),
            (2000, 2),
            (2000, 3),
            (50, 1),
            (5, 4),
        ] {
            c.plan(n, t, |i| (i % 7) as u64 + 1);
            assert_eq!(c.len(), if t == 1 { 1 } else { t * PER_TERRITORY });
            assert_eq!(c.bounds[0], 0);
            assert_eq!(*c.bounds.last().unwrap(), n);
            assert!(c.bounds.windows(2).all(|w| w[0] <= w[1]), "{:?}", c.bounds);
        }
    }

    #[test]
    fn territories_have_equal_weight_and_chunks_halve() {
        let mut c = Chunks::default();
        c.plan(10_000, 2, |_| 1);
        let size = |c: &Chunks, k: usize| c.bounds[k + 1] - c.bounds[k];
        assert_eq!(c.bounds[PER_TERRITORY], 5000);
        // 1/2, 1/4, …, and the last two chunks equal.
        for k in 0..PER_TERRITORY - 1 {
            assert_eq!(size(&c, k), 5000 >> (k + 1), "{:?}", c.bounds);
        }
        assert_eq!(size(&c, PER_TERRITORY - 1), size(&c, PER_TERRITORY - 2));
        // Weighted: the heavy first half is cut finer.
        c.plan(10_000, 2, |i| if i < 5000 { 3 } else { 1 });
        assert_eq!(c.bounds[PER_TERRITORY], 3334);
    }

    #[test]
    fn blocks_are_dealt_whole_and_in_order() {
        let mut c = Chunks::default();
        let blocks = [0u32, 10, 30, 35, 60, 61, 90, 100, 130];
        for t in 1..=10 {
            c.deal(&blocks, t);
            assert_eq!(c.territories(), t);
            assert_eq!(c.len(), t * 8usize.div_ceil(t));
            // Every chunk is a run of whole blocks (empty at a short
            // territory's end), in order, covering all of them.
            let mut seen: Vec<usize> = c.bounds.clone();
            seen.dedup();
            let want: Vec<usize> = blocks.iter().map(|&b| b as usize).collect();
            assert!(
                c.bounds.windows(2).all(|w| w[0] <= w[1]),
                "{t}: {:?}",
                c.bounds
            );
            assert!(seen.iter().all(|b| want.contains(b)), "{t}: {:?}", c.bounds);
            assert_eq!(*c.bounds.last().unwrap(), 130);
            // Territories hold 8 / t blocks, the front ones one more.
            let per = c.per;
            let counts: Vec<usize> = (0..t)
                .map(|u| {
                    (u * per..(u + 1) * per)
                        .filter(|&k| c.bounds[k + 1] > c.bounds[k])
                        .count()
                })
                .collect();
            let want: Vec<usize> = (0..t).map(|u| 8 / t + usize::from(u < 8 % t)).collect();
            assert_eq!(counts, want, "{t}");
        }
        // One block per territory when they match.
        c.deal(&blocks, 8);
        assert_eq!(c.bounds, want_bounds(&blocks));
        fn want_bounds(b: &[u32]) -> Vec<usize> {
            b.iter().map(|&x| x as usize).collect()
        }
    }

    #[test]
    fn a_lone_worker_runs_every_chunk() {
        // Worker 1 never gets a thread: worker 0 takes its territory too.
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let mut s = Schedule::default();
        s.plan((0, 2), 1000, 2, &[0, 100, 600, 1000], |_| 1);
        let hits = std::sync::atomic::AtomicUsize::new(0);
        let m = one.install(|| {
            s.region(
                2,
                &|r| {
                    hits.fetch_add(r.len(), Ordering::Relaxed);
                },
                &|r| r.end as f64,
                &|| {},
            )
        });
        assert_eq!(hits.load(Ordering::Relaxed), 1000);
        assert_eq!(m, 1000.0);
    }

    #[test]
    fn claims_split_a_territory_between_front_and_back() {
        let w = AtomicU64::new(0);
        assert_eq!(claim(&w, 1, 3, true), Some(0));
        assert_eq!(claim(&w, 1, 3, false), Some(2));
        assert_eq!(claim(&w, 1, 3, false), Some(1));
        assert_eq!(claim(&w, 1, 3, true), None);
        // The next region starts afresh without a reset.
        assert_eq!(claim(&w, 2, 3, false), Some(2));
    }

    #[test]
    fn every_chunk_runs_once_whatever_the_threads() {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(3)
            .build()
            .unwrap();
        let n = 5000;
        use std::sync::atomic::AtomicUsize;
        let hits: Vec<AtomicUsize> = (0..n).map(|_| AtomicUsize::new(0)).collect();
        let seen: Vec<AtomicUsize> = (0..n).map(|_| AtomicUsize::new(0)).collect();
        let mut s = Schedule::default();
        let blocks: Vec<u32> = (0..=8).map(|b| b * n as u32 / 8).collect();
        for round in 0..50u64 {
            if round % 10 == 0 {
                s.plan((round, 3), n, 3, &blocks, |_| 1);
            }
            let m = pool.install(|| {
                s.region(
                    3,
                    &|r| {
                        for i in r {
                            hits[i].fetch_add(1, Ordering::Relaxed);
                        }
                    },
                    &|r| {
                        // Every first-pass chunk is done before any second one.
                        let total: usize = hits.iter().map(|h| h.load(Ordering::Relaxed)).sum();
                        let mut m = 0.0f64;
                        for i in r {
                            seen[i].store(total, Ordering::Relaxed);
                            m = m.max(i as f64);
                        }
                        m
                    },
                    &|| {},
                )
            });
            assert_eq!(m, (n - 1) as f64);
        }
        for i in 0..n {
            assert_eq!(hits[i].load(Ordering::Relaxed), 50);
            assert_eq!(seen[i].load(Ordering::Relaxed), 50 * n);
        }
    }
}
