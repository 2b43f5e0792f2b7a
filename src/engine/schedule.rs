//! The parallel schedule of a step: one parallel region per step, with two
//! passes over the beads (pair forces, then gather and integrate) and a
//! barrier between them.
//!
//! The beads of each pass are cut into chunks with fixed boundaries. Each
//! thread owns a territory of contiguous chunks, sized for equal estimated
//! work and walked from its front; a thread that finishes early takes chunks
//! from the back of the others' territories, where they are smallest. A chunk
//! writes only its own beads' slots, so who runs it never changes a result:
//! the results are the same bits for any thread count and any timing.
//!
//! Taking work, not waiting for a given thread, is what makes the barrier
//! safe inside a shared rayon pool: a thread only waits for chunks that a
//! running thread has claimed and is computing. When all pool threads are
//! busy with other runs of a sweep, the calling thread runs every chunk
//! itself and the region never blocks.

use std::ops::Range;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// Chunks per territory. Sizes halve towards the back of a territory (1/2,
/// 1/4, …, 1/32, 1/32 of it), so work taken at the end is fine-grained while
/// a thread claims only a few chunks in all.
const PER_TERRITORY: usize = 6;

/// Chunk boundaries of one pass: chunk `c` is `bounds[c]..bounds[c + 1]`;
/// territory `t` is chunks `t * per .. (t + 1) * per`.
#[derive(Debug, Default, Clone)]
pub struct Chunks {
    bounds: Vec<usize>,
    territories: usize,
    per: usize,
}

impl Chunks {
    /// Cut `0..n` into `territories` territories of about equal total weight,
    /// each into chunks of halving weight (one chunk when serial).
    pub fn plan(&mut self, n: usize, territories: usize, weight: impl Fn(usize) -> u64) {
        let territories = territories.max(1);
        let per = if territories == 1 { 1 } else { PER_TERRITORY };
        self.territories = territories;
        self.per = per;
        self.bounds.clear();
        self.bounds.push(0);
        let total: u64 = (0..n).map(&weight).sum();
        // Cumulative weight at which each chunk ends, as a fraction of the total.
        let mut ends = Vec::with_capacity(territories * per);
        for t in 0..territories {
            let (a, b) = (
                t as f64 / territories as f64,
                (t + 1) as f64 / territories as f64,
            );
            let mut left = 1.0;
            for k in 0..per {
                if k + 1 < per {
                    left *= 0.5;
                } else {
                    left = 0.0;
                }
                ends.push(a + (b - a) * (1.0 - left));
            }
        }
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

/// Claims and the barrier of one region; reset before each region starts.
#[derive(Debug, Default)]
pub struct Claims {
    first: Vec<AtomicBool>,
    second: Vec<AtomicBool>,
    first_done: AtomicUsize,
}

impl Claims {
    fn reset(&mut self, a: usize, b: usize) {
        for (v, n) in [(&mut self.first, a), (&mut self.second, b)] {
            if v.len() != n {
                v.clear();
                v.resize_with(n, || AtomicBool::new(false));
            }
            for c in v.iter_mut() {
                *c.get_mut() = false;
            }
        }
        *self.first_done.get_mut() = 0;
    }
}

impl Clone for Claims {
    fn clone(&self) -> Self {
        Claims::default()
    }
}

/// Run one region on up to `threads` threads: `first` on every chunk of
/// `a`, then (after all of them are done) `second` on every chunk of `b`.
/// Returns the largest value `second` returned (0 when there is none).
pub fn region(
    claims: &mut Claims,
    a: &Chunks,
    b: &Chunks,
    threads: usize,
    first: &(impl Fn(Range<usize>) + Sync),
    second: &(impl Fn(Range<usize>) -> f64 + Sync),
) -> f64 {
    claims.reset(a.len(), b.len());
    let claims = &*claims;
    let territories = a.territories().max(b.territories());
    let work = |t: usize| -> f64 {
        take(a, &claims.first, t, |r| {
            first(r);
            claims.first_done.fetch_add(1, Ordering::Release);
            0.0
        });
        let mut spins = 0u32;
        while claims.first_done.load(Ordering::Acquire) < a.len() {
            spins += 1;
            if spins < 4096 {
                std::hint::spin_loop();
            } else {
                // Oversubscribed: let the thread computing the chunk run.
                std::thread::yield_now();
            }
        }
        take(b, &claims.second, t, second)
    };
    if territories <= 1 || threads <= 1 {
        work(0)
    } else {
        fan(0, territories.min(threads.max(1)), &work)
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

/// Claim and run chunks as worker `t`: its own territory front to back, then
/// the others' from the back. Every chunk is run exactly once in all.
fn take(chunks: &Chunks, claimed: &[AtomicBool], t: usize, f: impl Fn(Range<usize>) -> f64) -> f64 {
    let (nt, per) = (chunks.territories, chunks.per);
    let mut m = 0.0f64;
    let mut run = |c: usize| {
        if !claimed[c].swap(true, Ordering::Relaxed) {
            m = m.max(f(chunks.range(c)));
        }
    };
    let t = t % nt;
    for c in t * per..(t + 1) * per {
        run(c);
    }
    for k in 1..nt {
        let u = (t + k) % nt;
        for c in (u * per..(u + 1) * per).rev() {
            run(c);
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
    fn territories_have_equal_weight_and_halving_chunks() {
        let mut c = Chunks::default();
        c.plan(10_000, 2, |_| 1);
        let size = |k: usize| c.bounds[k + 1] - c.bounds[k];
        assert_eq!(c.bounds[PER_TERRITORY], 5000);
        assert_eq!(size(0), 2500);
        assert_eq!(size(1), 1250);
        assert!(size(PER_TERRITORY - 1) < 200);
    }

    #[test]
    fn every_chunk_runs_once_whatever_the_threads() {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(3)
            .build()
            .unwrap();
        let n = 5000;
        let mut a = Chunks::default();
        let mut b = Chunks::default();
        a.plan(n, 3, |i| (i % 5) as u64);
        b.plan(n, 3, |_| 1);
        let hits: Vec<AtomicUsize> = (0..n).map(|_| AtomicUsize::new(0)).collect();
        let seen: Vec<AtomicUsize> = (0..n).map(|_| AtomicUsize::new(0)).collect();
        let mut claims = Claims::default();
        for _ in 0..50 {
            let m = pool.install(|| {
                region(
                    &mut claims,
                    &a,
                    &b,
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
