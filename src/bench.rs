//! `cannonball bench`: the paper scene (2000 beads, a settled bed, the ball's
//! impact) for a fixed number of steps of each phase, on one thread and on
//! all threads. Prints particle-steps per second and peak memory.

use std::time::Instant;

use serde::Serialize;

use crate::engine::run::{Collect, ball_body};
use crate::engine::world::{Model, World};
use crate::engine::{generate::generate_bed, settle_phase};
use crate::scenario::Params;

/// Numbers printed by the benchmark.
#[derive(Debug, Clone, Serialize)]
pub struct BenchResult {
    pub settle_1t: f64,
    pub impact_1t: f64,
    pub settle_nt: f64,
    pub impact_nt: f64,
    pub threads: usize,
    pub peak_rss_bytes: u64,
    pub beads: usize,
    pub settle_steps: u64,
    pub impact_steps: u64,
    /// The 1-thread and n-thread runs ended in bit-identical states.
    pub identical: bool,
}

/// Peak resident memory of this process (VmHWM), bytes.
pub fn peak_rss_bytes() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines().find(|l| l.starts_with("VmHWM:")).and_then(|l| {
                l.split_whitespace()
                    .nth(1)
                    .and_then(|v| v.parse::<u64>().ok())
            })
        })
        .map_or(0, |kb| kb * 1024)
}

fn timed(pool: &rayon::ThreadPool, mut w: World, steps: u64) -> (f64, World) {
    pool.install(|| {
        let t0 = Instant::now();
        for _ in 0..steps {
            w.step();
        }
        let s = t0.elapsed().as_secs_f64();
        (w.len() as f64 * steps as f64 / s, w)
    })
}

fn same(a: &World, b: &World) -> bool {
    a.beads.x == b.beads.x && a.beads.v == b.beads.v && a.large.x == b.large.x
}

/// Run the benchmark.
pub fn run(beads: usize, settle_steps: u64, impact_steps: u64, threads: usize) -> BenchResult {
    let mut p = Params::default();
    p.bed.count = beads;
    let bodies = generate_bed(&p, p.seed).expect("the paper bed fits its box");
    let model = Model::from_params(&p);
    let pool = |n| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .expect("thread pool")
    };
    let (p1, pn) = (pool(1), pool(threads));
    let (settle_1t, w1) = timed(&p1, World::new(model, &bodies), settle_steps);
    let (settle_nt, wn) = timed(&pn, World::new(model, &bodies), settle_steps);
    let mut identical = same(&w1, &wn);
    // A settled bed for the impact (not timed).
    let prepared = pn.install(|| settle_phase(&p, bodies, &mut Collect::default()));
    let shot = || {
        let mut w = World::new(model, &prepared.bodies);
        let top = w.bed_top().map(|t| t.0);
        w.add_large(ball_body(&p, top, u32::MAX));
        w
    };
    let (impact_1t, w1) = timed(&p1, shot(), impact_steps);
    let (impact_nt, wn) = timed(&pn, shot(), impact_steps);
    identical &= same(&w1, &wn);
    BenchResult {
        settle_1t,
        impact_1t,
        settle_nt,
        impact_nt,
        threads,
        peak_rss_bytes: peak_rss_bytes(),
        beads,
        settle_steps,
        impact_steps,
        identical,
    }
}
