//! `cannonball bench`: the paper scene (2000 beads, a settled bed, the ball's
//! impact) for a fixed number of steps of each phase, on one thread and on
//! all threads. Prints particle-steps per second and peak memory.

use std::time::Instant;

use serde::Serialize;

use crate::engine::run::{Collect, ball_body};
use crate::engine::world::{Model, World};
use crate::engine::{generate::generate_bed, settle_phase};
use crate::scenario::Params;
use crate::scenario::params::Scheme;

/// Numbers printed by the benchmark.
#[derive(Debug, Clone, Serialize)]
pub struct BenchResult {
    pub settle_1t: f64,
    pub impact_1t: f64,
    pub settle_nt: f64,
    pub impact_nt: f64,
    pub threads: usize,
    pub peak_rss_bytes: u64,
    /// One-thread figures per CPU second of the worker (robust to other load
    /// on a shared machine; 10 ms resolution).
    pub settle_1t_cpu: f64,
    pub impact_1t_cpu: f64,
    pub beads: usize,
    pub settle_steps: u64,
    pub impact_steps: u64,
    /// The 1-thread and n-thread runs ended in bit-identical states: every
    /// buffer of the world's state (`exec::state_differences`).
    pub identical: bool,
    /// What differed, as `settle beads.w`, `impact large.v` (empty when
    /// identical).
    pub differences: Vec<String>,
    /// Neighbour-list rebuilds and listed pairs at the end, per phase.
    pub settle_list_builds: u64,
    pub impact_list_builds: u64,
    pub impact_pairs: usize,
    /// The scheme timed.
    pub scheme: String,
    /// Stages of an impact step on 1 thread [µs per step]: neighbour-list
    /// and candidate builds, the pair pass (to the barrier), the gather and
    /// integration pass, the ball (forces and integration). Measured in a
    /// separate run with the stage timers on, so the throughput figures
    /// above carry no timer reads.
    pub stage_list_us: f64,
    pub stage_pair_us: f64,
    pub stage_gather_us: f64,
    pub stage_large_us: f64,
}

/// What `cannonball bench` was asked.
#[derive(Debug, Clone)]
pub struct BenchRequest {
    /// Beads in the bed.
    pub beads: usize,
    pub settle_steps: u64,
    pub impact_steps: u64,
    /// Threads of the multi-thread figures (none: all cores).
    pub threads: Option<usize>,
    /// Verlet skin [m] (none: the parameter default).
    pub skin: Option<f64>,
    /// The scheme's name (`beeman`, `verlet`, `symplectic_euler`, `gear`).
    pub scheme: String,
}

/// [`run`] with the request's defaults resolved; an unknown scheme is an
/// error naming the ones there are.
pub fn run_request(req: &BenchRequest) -> Result<BenchResult, String> {
    let n = req
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let Some(scheme) = Scheme::ALL.into_iter().find(|s| s.name() == req.scheme) else {
        return Err(format!(
            "--scheme {}: expected one of {}",
            req.scheme,
            Scheme::ALL.map(|s| s.name()).join(", ")
        ));
    };
    Ok(run(
        req.beads,
        req.settle_steps,
        req.impact_steps,
        n,
        req.skin,
        scheme,
    ))
}

impl std::fmt::Display for BenchResult {
    /// The text `cannonball bench` prints.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let r = self;
        writeln!(
            f,
            "cannonball bench: {} beads, paper model, {}, dt = 1e-5 s",
            r.beads, r.scheme
        )?;
        writeln!(
            f,
            "  settle  1 thread : {:.3e} particle-steps/s ({} steps)",
            r.settle_1t, r.settle_steps
        )?;
        writeln!(
            f,
            "  impact  1 thread : {:.3e} particle-steps/s ({} steps)",
            r.impact_1t, r.impact_steps
        )?;
        writeln!(
            f,
            "  settle {:2} threads: {:.3e} particle-steps/s ({:.2}x)",
            r.threads,
            r.settle_nt,
            r.settle_nt / r.settle_1t
        )?;
        writeln!(
            f,
            "  impact {:2} threads: {:.3e} particle-steps/s ({:.2}x)",
            r.threads,
            r.impact_nt,
            r.impact_nt / r.impact_1t
        )?;
        writeln!(
            f,
            "  peak memory      : {:.1} MiB",
            r.peak_rss_bytes as f64 / 1048576.0
        )?;
        writeln!(
            f,
            "  1 vs {} threads bit-identical: {}{}",
            r.threads,
            r.identical,
            if r.identical {
                String::new()
            } else {
                format!(" ({} differ)", r.differences.join(", "))
            }
        )?;
        writeln!(
            f,
            "  per CPU second   : settle {:.3e}, impact {:.3e} (1 thread)",
            r.settle_1t_cpu, r.impact_1t_cpu
        )?;
        writeln!(
            f,
            "  list rebuilds    : settle {}, impact {} ({} pairs listed at the end)",
            r.settle_list_builds, r.impact_list_builds, r.impact_pairs
        )?;
        writeln!(
            f,
            "  impact stages    : list build {:.2} µs, pair pass {:.2} µs, gather + integrate {:.2} µs, ball {:.2} µs per step (1 thread, timed run)",
            r.stage_list_us, r.stage_pair_us, r.stage_gather_us, r.stage_large_us
        )
    }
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

/// CPU time of the calling thread [s] (utime + stime from /proc, 10 ms ticks).
fn thread_cpu_seconds() -> f64 {
    std::fs::read_to_string("/proc/thread-self/stat")
        .ok()
        .and_then(|s| {
            let rest = &s[s.rfind(')')? + 2..];
            let f: Vec<&str> = rest.split_whitespace().collect();
            Some((f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?) / 100.0)
        })
        .unwrap_or(f64::NAN)
}

/// Step `w` on `pool`; returns (particle-steps per wall second, per CPU
/// second of the calling worker thread, the world).
fn timed(pool: &rayon::ThreadPool, mut w: World, steps: u64) -> (f64, f64, World) {
    pool.install(|| {
        let c0 = thread_cpu_seconds();
        let t0 = Instant::now();
        for _ in 0..steps {
            w.step();
        }
        let s = t0.elapsed().as_secs_f64();
        let c = thread_cpu_seconds() - c0;
        let work = w.len() as f64 * steps as f64;
        (work / s, work / c, w)
    })
}

/// The parts of two worlds' states that are not bit-identical (every
/// buffer a snapshot keeps: positions, velocities, spins, the integrator's
/// history, shear springs, the ball's as the beads', …), named as
/// `exec::state_differences` names them. Call it between two steps.
pub fn differences(a: &World, b: &World) -> Vec<String> {
    crate::exec::state_differences(&a.snapshot(), &b.snapshot())
}

/// Run the benchmark.
pub fn run(
    beads: usize,
    settle_steps: u64,
    impact_steps: u64,
    threads: usize,
    skin: Option<f64>,
    scheme: Scheme,
) -> BenchResult {
    let mut p = Params::default();
    p.bed.count = beads;
    p.integrator.scheme = scheme;
    if let Some(s) = skin {
        p.neighbor.skin = s;
    }
    let bodies = generate_bed(&p, p.seed).expect("the paper bed fits its box");
    let model = Model::from_params(&p);
    let pool = |n| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .expect("thread pool")
    };
    let (p1, pn) = (pool(1), pool(threads));
    let (settle_1t, settle_1t_cpu, w1) = timed(&p1, World::new(model, &bodies), settle_steps);
    let (settle_nt, _, wn) = timed(&pn, World::new(model, &bodies), settle_steps);
    let mut differ: Vec<String> = differences(&w1, &wn)
        .into_iter()
        .map(|d| format!("settle {d}"))
        .collect();
    let settle_list_builds = wn.list_stats().1;
    // A settled bed for the impact (not timed).
    let prepared = pn.install(|| settle_phase(&p, bodies, &mut Collect::default()));
    let shot = || {
        let mut w = World::new(model, &prepared.bodies);
        let top = w.bed_top().map(|t| t.0);
        w.add_large(ball_body(&p, top, u32::MAX));
        w
    };
    let (impact_1t, impact_1t_cpu, w1) = timed(&p1, shot(), impact_steps);
    let (impact_nt, _, wn) = timed(&pn, shot(), impact_steps);
    differ.extend(
        differences(&w1, &wn)
            .into_iter()
            .map(|d| format!("impact {d}")),
    );
    let (impact_pairs, impact_list_builds) = wn.list_stats();
    // The stages, timed in a run of their own.
    let mut w = shot();
    w.timing = true;
    w.counters = Default::default();
    let (_, _, w) = timed(&p1, w, impact_steps);
    let per = |s: f64| s * 1e6 / w.counters.steps.max(1) as f64;
    BenchResult {
        scheme: scheme.name().into(),
        stage_list_us: per(w.counters.list_s),
        stage_pair_us: per(w.counters.pair_s),
        stage_gather_us: per(w.counters.gather_s),
        stage_large_us: per(w.counters.large_s),
        settle_1t,
        impact_1t,
        settle_nt,
        impact_nt,
        threads,
        peak_rss_bytes: peak_rss_bytes(),
        settle_1t_cpu,
        impact_1t_cpu,
        beads,
        settle_steps,
        impact_steps,
        identical: differ.is_empty(),
        differences: differ,
        settle_list_builds,
        impact_list_builds,
        impact_pairs,
    }
}

/// Where `bench` leaves this machine's measured throughput for `check`'s
/// run-time estimate: `$CANNONBALL_CACHE` or `~/.cache/cannonball`.
fn cache_file() -> Option<std::path::PathBuf> {
    let dir = match std::env::var_os("CANNONBALL_CACHE") {
        Some(d) => std::path::PathBuf::from(d),
        None => std::path::PathBuf::from(std::env::var_os("HOME")?).join(".cache/cannonball"),
    };
    Some(dir.join("throughput.json"))
}

/// The particle-steps per second measured here on the paper impact with
/// Beeman at 1 thread (what a sweep's run gets per core), kept for `check`.
/// Runs of other schemes or fewer steps are not kept. Failure to write is
/// not an error (the estimate falls back to the built-in figure).
pub fn remember(r: &BenchResult) {
    if r.scheme != Scheme::Beeman.name() || r.impact_steps < 1000 {
        return;
    }
    let Some(f) = cache_file() else { return };
    if let Some(d) = f.parent() {
        let _ = std::fs::create_dir_all(d);
    }
    let v = serde_json::json!({
        "impact_1t": r.impact_1t,
        "beads": r.beads,
        "measured_unix": crate::store::now_unix(),
    });
    let _ = std::fs::write(f, v.to_string());
}

/// This machine's throughput for run-time estimates: the last `bench`
/// figure when there is one, else docs/speed.md's (2026-12, 2-core EPYC).
pub fn machine_throughput() -> (f64, String) {
    let stored = cache_file()
        .and_then(|f| std::fs::read_to_string(f).ok())
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|v| v.get("impact_1t").and_then(|x| x.as_f64()))
        .filter(|x| x.is_finite() && *x > 0.0);
    match stored {
        Some(x) => (x, "measured here by `cannonball bench`".into()),
        None => (
            1.5e7,
            "the README's figure; run `cannonball bench` to measure this machine".into(),
        ),
    }
}
