//! One run into one folder: a resolved parameter set is simulated and
//! stored (`config.toml`, `series.parquet`, `bed.xyz`, `final.xyz`,
//! `meta.json` last), through a hidden partial folder renamed into place.

use std::borrow::Cow;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::engine::run::PreparedBed;
use crate::engine::{self, BodyInit, Phase, Sample, Sink, Snapshot, World};
use crate::scenario::Params;
use crate::scenario::params::Material;
use crate::store::{self, Meta, RunWriter, Status, StoreError, xyz};

use super::ExecError;
use super::checkpoint::{self, Checkpointer};

/// Default folder of a run: `reports/<name>/runs/<run-id>/`.
pub fn default_run_dir(root: &Path, p: &Params) -> PathBuf {
    root.join(&p.name).join("runs").join(store::run_id(p))
}

/// The bed a run starts from when it is read from a file.
pub fn bed_from_file(p: &Params) -> Result<Option<Vec<BodyInit>>, xyz::XyzError> {
    match (&p.bed.file, p.bodies.is_empty()) {
        (Some(f), true) => Ok(Some(xyz::read_xyz(Path::new(f), |d| p.bed.mass_of(d))?)),
        _ => Ok(None),
    }
}

/// A sink that keeps samples, writes trajectory frames and checkpoints, and
/// forwards progress.
struct RunSink<'a> {
    samples: Vec<Sample>,
    trajectory: Option<std::io::BufWriter<std::fs::File>>,
    /// Bytes written to `trajectory` so far.
    trajectory_len: u64,
    checkpointer: Option<Checkpointer>,
    /// Checkpoint write errors (the run goes on without them).
    checkpoint_error: Option<String>,
    /// No frames after this phase time (`output.trajectory_until`).
    trajectory_until: Option<f64>,
    side: f64,
    progress: &'a mut dyn FnMut(Phase, f64),
    params: &'a Params,
    /// Where the settled bed goes (`bed.xyz`), written as the shot starts
    /// so that the engine need not keep the bed's bodies through the shot.
    bed_file: PathBuf,
    /// Once that file is written: what the drag fit needs of the settled
    /// bed (see [`surface_offset`]).
    bed_offset: Option<Option<f64>>,
}

impl Sink for RunSink<'_> {
    fn sample(&mut self, s: &Sample) {
        self.samples.push(*s);
    }
    fn frame(&mut self, phase: Phase, w: &World) {
        if self
            .trajectory_until
            .is_some_and(|u| w.time > u * (1.0 + 1e-12))
        {
            return;
        }
        if let Some(f) = &mut self.trajectory {
            let all = w.bodies();
            let text = xyz::to_xyz(&all, self.side, w.time);
            let text = text.replacen(" pbc=", &format!(" phase={} pbc=", phase.name()), 1);
            if f.write_all(text.as_bytes()).is_ok() {
                self.trajectory_len += text.len() as u64;
            }
        }
    }
    fn progress(&mut self, phase: Phase, t: f64) {
        (self.progress)(phase, t);
    }
    fn checkpoints(&self) -> bool {
        self.checkpointer.is_some()
    }
    fn checkpoint_due(&mut self, phase: Phase, steps: u64) -> bool {
        self.checkpointer
            .as_mut()
            .is_some_and(|c| c.due(phase, steps))
    }
    fn settled(&mut self, bed: &PreparedBed) -> bool {
        // (A failed write is written again, and reported, at the run's end,
        // from the bodies the engine then keeps.)
        if write_bed(&self.bed_file, bed, self.side).is_ok() {
            self.bed_offset = Some(surface_offset(self.params, &bed.bodies));
        }
        self.bed_offset.is_some()
    }
    fn checkpoint(&mut self, snap: &Snapshot) {
        let Some(c) = &mut self.checkpointer else {
            return;
        };
        let flushed = self.trajectory.as_mut().is_none_or(|f| f.flush().is_ok());
        let res = if flushed {
            c.write(snap, &self.samples, self.trajectory_len)
        } else {
            Err(StoreError::Other(
                "trajectory.xyz could not be flushed".into(),
            ))
        };
        if let Err(e) = res {
            self.checkpoint_error = Some(e.to_string());
            // Checkpoints of this run are off from now on.
            self.checkpointer = None;
            return;
        }
        if checkpoint::stop_requested() {
            // A signal asked for this checkpoint (Slurm's --signal before
            // the time limit, or a preemption): the partial folder stays,
            // and the next attempt continues from it.
            checkpoint::stop_now(&format!(
                "checkpoint written at {} t = {:.6} s (step {}); stopping on the signal, to be continued",
                snap.phase.name(),
                snap.world.time,
                snap.world.steps
            ));
        }
    }
}

fn model_name(p: &Params) -> String {
    let m = format!(
        "tangential={:?} clamp={} integrator={:?} dt={}",
        p.contact.tangential, p.contact.clamp, p.integrator.scheme, p.integrator.dt
    )
    .to_lowercase();
    // The normal law is named when it is not the linear one (the strings
    // of Hooke runs are those they always were).
    let m = match p.contact.normal {
        crate::scenario::params::Normal::Hooke => m,
        crate::scenario::params::Normal::Hertz => format!("normal=hertz {m}"),
    };
    if p.profile.is_default() {
        m
    } else {
        format!("profile={} {m}", p.profile.name())
    }
}

/// The preflight of `p` as stored with its run (the bed read when it comes
/// from a file; this machine's throughput for the estimate).
pub fn preflight_of(p: &Params) -> crate::engine::preflight::Preflight {
    let bed = bed_from_file(p).ok().flatten();
    let (rate, source) = crate::bench::machine_throughput();
    crate::engine::preflight::preflight(p, bed.as_deref(), (rate, &source))
}

/// Store a run that the preflight refused: its `config.toml` and a
/// `meta.json` with status `refused`, the reasons and the table. A folder
/// already at `dest` (a run stored earlier, refused or not) is left as it is.
pub fn store_refused(
    p: &Params,
    dest: &Path,
    pf: &crate::engine::preflight::Preflight,
    why: &[String],
) -> Result<(), ExecError> {
    if dest.exists() {
        return Ok(());
    }
    let w = RunWriter::begin(dest)?;
    let res = (|| -> Result<(), ExecError> {
        let config = toml::to_string(p).map_err(|e| StoreError::Other(e.to_string()))?;
        store::write_atomic(&w.path("config.toml"), config.as_bytes())?;
        let meta = Meta {
            run_id: store::run_id(p),
            name: p.name.clone(),
            status: Status::Refused,
            stop_reason: None,
            detail: why.join("; "),
            settle: None,
            settled: None,
            shot: None,
            seed: p.seed,
            bodies: pf.bodies,
            steps: 0,
            particle_steps: 0,
            wall_time_s: 0.0,
            particle_steps_per_second: 0.0,
            threads: 0,
            model: model_name(p),
            crate_version: env!("CARGO_PKG_VERSION").into(),
            created_unix: store::now_unix(),
            bed_key: crate::plan::bed_key(p),
            bed_cached: false,
            settle_wall_time_s: None,
            git: store::GitState::current(),
            preflight: Some(pf.clone()),
            max_energy_residual: None,
            max_energy_residual_ratio: None,
            wall_time_min_s: None,
            timing_repeats: p.output.timing_repeats,
            collision: None,
            drag: None,
            heap: None,
        };
        let json =
            serde_json::to_string_pretty(&meta).map_err(|e| StoreError::Other(e.to_string()))?;
        store::write_atomic(&w.path("meta.json"), json.as_bytes())?;
        Ok(())
    })();
    match res {
        Ok(()) => {
            w.commit()?;
            Ok(())
        }
        Err(e) => {
            w.abort();
            Err(e)
        }
    }
}

/// Run `p` and store it at `dest` (which must not hold a run yet). Engine
/// failures are stored as runs with status `failed`; only storage errors
/// are returned as errors.
pub fn run_to_dir(
    p: &Params,
    dest: &Path,
    progress: &mut dyn FnMut(Phase, f64),
) -> Result<Meta, ExecError> {
    run_to_dir_with(p, dest, BedSource::Compute, progress)
}

/// Where a run's settled bed comes from.
#[derive(Clone, Copy)]
pub enum BedSource<'a> {
    /// Generate (or read) and settle it in the run.
    Compute,
    /// A bed shared by the runs of a sweep (`beds/<key>/`).
    Shared {
        bed: &'a PreparedBed,
        key: &'a str,
        origin: BedOrigin,
    },
}

/// How a shared bed reached the run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BedOrigin {
    /// Settled by this sweep invocation (and stored in the cache).
    Settled,
    /// Loaded from the bed cache, settled by an earlier invocation or task.
    Loaded,
}

impl BedSource<'_> {
    /// The word of the sweep log: `settled` (a shared bed settled by this
    /// sweep), `cache` (loaded from the bed cache) or `own` (the run settled
    /// its own bed).
    pub fn log_word(&self) -> &'static str {
        match self {
            BedSource::Compute => "own",
            BedSource::Shared {
                origin: BedOrigin::Settled,
                ..
            } => "settled",
            BedSource::Shared {
                origin: BedOrigin::Loaded,
                ..
            } => "cache",
        }
    }
}

/// [`run_to_dir`] with the bed taken from `bed`.
pub fn run_to_dir_with(
    p: &Params,
    dest: &Path,
    bed: BedSource<'_>,
    progress: &mut dyn FnMut(Phase, f64),
) -> Result<Meta, ExecError> {
    let writer = RunWriter::begin(dest)?;
    let resume = match adopt_checkpoint(p, dest, &writer) {
        Ok(r) => r,
        Err(e) => {
            writer.abort();
            return Err(e);
        }
    };
    let result = run_into(p, &writer, bed, progress, resume);
    match result {
        Ok(meta) => {
            let _ = std::fs::remove_file(writer.path(checkpoint::FILE));
            writer.commit()?;
            // Partial folders of this run left on this host by writers now
            // gone (with the checkpoints this run may have started from).
            let name = dest.file_name().and_then(|n| n.to_str());
            super::clean_stale(store::parent_dir(dest), name);
            Ok(meta)
        }
        Err(e) => {
            writer.abort();
            Err(e)
        }
    }
}

/// A checkpoint this run continues from: the snapshot and the series so far.
struct Resume {
    snapshot: Snapshot,
    samples: Vec<Sample>,
    trajectory_len: u64,
}

/// Find the most advanced checkpoint of the run at `dest` and take it over
/// into `writer`'s own partial folder (the checkpoint and the trajectory up
/// to it), so the folder it came from can go (see `checkpoint`'s module
/// doc for what is safe on a shared filesystem).
fn adopt_checkpoint(
    p: &Params,
    dest: &Path,
    writer: &RunWriter,
) -> Result<Option<Resume>, ExecError> {
    let mut say = |m: String| eprintln!("{m}");
    let Some(found) = checkpoint::find(p, dest, &mut say) else {
        return Ok(None);
    };
    let file = found.file;
    let from = &found.folder.path;
    if p.output.trajectory_every.is_some() {
        let src = from.join("trajectory.xyz");
        let bytes = std::fs::read(&src).unwrap_or_default();
        let n = file.trajectory_len as usize;
        if bytes.len() < n {
            eprintln!(
                "passed over {}: its trajectory.xyz is shorter than at the checkpoint; the run starts over",
                from.display()
            );
            return Ok(None);
        }
        store::write_atomic(&writer.path("trajectory.xyz"), &bytes[..n])?;
    }
    store::write_atomic(&writer.path(checkpoint::FILE), &found.bytes)?;
    eprintln!(
        "run {} continues from its checkpoint at {} t = {:.6} s (step {}) in {}",
        file.run_id,
        file.snapshot.phase.name(),
        file.snapshot.world.time,
        file.snapshot.world.steps,
        from.display()
    );
    if found.folder.is_stale() {
        let _ = std::fs::remove_dir_all(from);
    }
    Ok(Some(Resume {
        snapshot: file.snapshot,
        samples: file.samples,
        trajectory_len: file.trajectory_len,
    }))
}

fn run_into(
    p: &Params,
    w: &RunWriter,
    source: BedSource<'_>,
    progress: &mut dyn FnMut(Phase, f64),
    resume: Option<Resume>,
) -> Result<Meta, ExecError> {
    let t0 = Instant::now();
    let config = toml::to_string(p).map_err(|e| StoreError::Other(e.to_string()))?;
    store::write_atomic(&w.path("config.toml"), config.as_bytes())?;
    let trajectory = match p.output.trajectory_every {
        Some(_) => {
            let path = w.path("trajectory.xyz");
            // A resumed run appends to the trajectory up to its checkpoint.
            let file = std::fs::OpenOptions::new()
                .create(true)
                .append(resume.is_some())
                .write(true)
                .truncate(resume.is_none())
                .open(&path)
                .map_err(store::io_err(&path))?;
            Some(std::io::BufWriter::new(file))
        }
        None => None,
    };
    let (resumed, samples, trajectory_len) = match resume {
        Some(r) => (Some(r.snapshot), r.samples, r.trajectory_len),
        None => (None, Vec::new(), 0),
    };
    let _active = p
        .output
        .checkpoint_every
        .is_some()
        .then(checkpoint::Active::start);
    let mut sink = RunSink {
        samples,
        trajectory,
        trajectory_len,
        checkpointer: p
            .output
            .checkpoint_every
            .map(|every| Checkpointer::new(p, every, &w.tmp)),
        checkpoint_error: None,
        trajectory_until: p.output.trajectory_until,
        side: p.container.side,
        progress,
        params: p,
        bed_file: w.path("bed.xyz"),
        bed_offset: None,
    };
    let mut file_bed = match source {
        BedSource::Compute => bed_from_file(p)?,
        BedSource::Shared { .. } => None,
    };
    let resumed_at = resumed.as_ref().map(|s| s.progress());
    let mut resumed = resumed;
    // The engine's part of the run, on a sink of its own; timed.
    let mut engine_part = |p: &Params, sink: &mut dyn Sink| {
        let t = Instant::now();
        if let Some(snap) = resumed.take() {
            let r = engine::resume(p, snap, sink).map(|(o, b, w)| (o, Cow::Owned(b), w));
            return (r, t.elapsed().as_secs_f64());
        }
        let r = match source {
            BedSource::Compute => {
                // The first run takes the bed read from its file (no copy
                // of it kept through the run); a timing repeat reads the
                // file again (one gone since makes the repeat differ, and
                // it is reported so).
                let bed = file_bed.take().or_else(|| bed_from_file(p).ok().flatten());
                engine::simulate(p, bed, sink).map(|(o, b, w)| (o, Cow::Owned(b), w))
            }
            BedSource::Shared { bed: b, .. } => {
                let (o, w) = engine::shoot(p, b, sink);
                Ok((o, Cow::Borrowed(b), w))
            }
        };
        (r, t.elapsed().as_secs_f64())
    };
    if let (BedSource::Shared { bed: b, .. }, None) = (source, resumed_at) {
        sink.samples.extend_from_slice(&b.samples);
    }
    let (result, mut engine_s) = engine_part(p, &mut sink);
    if let Some(e) = &sink.checkpoint_error {
        eprintln!("run {}: checkpoints stopped: {e}", store::run_id(p));
    }
    // `output.timing_repeats`: the same run again, for its shortest time
    // (a work–precision figure's x). The engine is deterministic, so every
    // repeat must end with the first run's results bit for bit: its
    // series, its outcome and its final state. One that does not makes the
    // run `failed`, its detail naming the repeat and what differed (the
    // files stored are the first run's). (A resumed run has no whole time
    // to repeat.)
    let mut unrepeatable = None;
    if let (Ok((outcome, _, world)), None) = (&result, resumed_at) {
        let first = (p.output.timing_repeats > 1).then(|| world.snapshot());
        let has_ball = !world.large.is_empty();
        for k in 2..=p.output.timing_repeats {
            let nudged = (test_repeat_differs() == Some(k)).then(|| {
                let mut q = p.clone();
                q.ball.speed *= 1.0 + 1e-9;
                q
            });
            let mut again = engine::run::Collect::default();
            if let BedSource::Shared { bed: b, .. } = source {
                again.samples.extend_from_slice(&b.samples);
            }
            let (r, s) = engine_part(nudged.as_ref().unwrap_or(p), &mut again);
            engine_s = engine_s.min(s);
            if unrepeatable.is_some() {
                continue;
            }
            let mut what = Vec::new();
            match r {
                Err(e) => what.push(format!("it failed: {e}")),
                Ok((o, _, w)) => {
                    // Debug text: every float in shortest round-trip form.
                    if format!("{o:?}") != format!("{outcome:?}") {
                        what.push("its outcome".to_string());
                    }
                    let frame = |s: &[Sample]| store::series_frame(s, has_ball);
                    match (frame(&sink.samples), frame(&again.samples)) {
                        (Ok(a), Ok(b)) => {
                            let d = super::frame_differences(&a, &b);
                            if !d.is_empty() {
                                what.push(format!("series {}", d.join(", ")));
                            }
                        }
                        _ => what.push("its series (not framed)".to_string()),
                    }
                    if let Some(first) = &first {
                        let d = super::state_differences(first, &w.snapshot());
                        if !d.is_empty() {
                            what.push(format!("final state {}", d.join(", ")));
                        }
                    }
                }
            }
            if !what.is_empty() {
                unrepeatable = Some(format!(
                    "output.timing_repeats: repeat {k} of {} differs from the first run ({}): the run does not reproduce; its files are the first run's",
                    p.output.timing_repeats,
                    what.join("; ")
                ));
            }
        }
    }
    if let Some(mut f) = sink.trajectory.take() {
        let _ = f.flush();
    }
    let wall = t0.elapsed().as_secs_f64();
    let mut meta = Meta {
        run_id: store::run_id(p),
        name: p.name.clone(),
        status: Status::Failed,
        stop_reason: None,
        detail: String::new(),
        settle: None,
        settled: None,
        shot: None,
        seed: p.seed,
        bodies: 0,
        steps: 0,
        particle_steps: 0,
        wall_time_s: wall,
        particle_steps_per_second: 0.0,
        threads: rayon::current_num_threads(),
        model: model_name(p),
        crate_version: env!("CARGO_PKG_VERSION").into(),
        created_unix: store::now_unix(),
        bed_key: match source {
            BedSource::Shared { key, .. } => Some(key.to_string()),
            BedSource::Compute => crate::plan::bed_key(p),
        },
        bed_cached: matches!(source, BedSource::Shared { .. }),
        settle_wall_time_s: match source {
            BedSource::Shared { bed, .. } => Some(bed.wall_time_s),
            BedSource::Compute => None,
        },
        git: store::GitState::current(),
        // (Filled in below, once the world is gone: it reads the bed file
        // again.)
        preflight: None,
        max_energy_residual: None,
        max_energy_residual_ratio: None,
        wall_time_min_s: Some(engine_s),
        timing_repeats: p.output.timing_repeats,
        collision: None,
        drag: None,
        heap: None,
    };
    match result {
        Err(e) => {
            meta.detail = e.to_string();
        }
        Ok((outcome, prepared, world)) => {
            let last = outcome.shot.as_ref().or(outcome.settle.as_ref());
            meta.status = last.map_or(Status::Done, Status::from_outcome);
            meta.stop_reason = last.map(|o| o.reason);
            meta.detail = last.map(|o| o.detail.clone()).unwrap_or_default();
            meta.collision = outcome.collision;
            let offset = match sink.bed_offset {
                Some(o) => o,
                None => surface_offset(p, &prepared.bodies),
            };
            meta.drag = drag_metrics(p, &sink.samples, outcome.shot.as_ref(), offset);
            // A column left to spread on the floor: its angle of repose.
            let spread = !p.container.walls || p.container.release;
            if spread && p.container.floor && !p.ball.enabled {
                meta.heap = crate::analysis::heap::fit(
                    world
                        .beads
                        .inits(Material::Bead)
                        .map(|b| ([b.pos.x, b.pos.y, b.pos.z], b.radius)),
                );
            }
            let phases = || outcome.settle.iter().chain(outcome.shot.iter());
            meta.max_energy_residual = phases().map(|o| o.energy.max_residual_j).reduce(f64::max);
            meta.max_energy_residual_ratio = phases()
                .map(|o| o.energy.max_residual_ratio)
                .reduce(f64::max);
            // Settled: a stop rule ended the settle (not its cap, a guard
            // or an escape).
            meta.settled = outcome.settle.as_ref().map(|o| {
                matches!(
                    o.reason,
                    engine::StopReason::Settled | engine::StopReason::Stagnant
                )
            });
            meta.settle = outcome.settle.clone();
            meta.shot = outcome.shot.clone();
            meta.bodies = world.len();
            meta.steps = outcome.settle.as_ref().map_or(0, |o| o.steps)
                + outcome.shot.as_ref().map_or(0, |o| o.steps);
            meta.particle_steps = outcome.particle_steps;
            meta.particle_steps_per_second = outcome.particle_steps as f64 / wall.max(1e-9);
            // Both bed files streamed from the bodies as they are: no copy
            // of the bodies or of the text (at the run's end these copies
            // were its peak of memory).
            let side = p.container.side;
            if sink.bed_offset.is_none() {
                write_bed(&w.path("bed.xyz"), &prepared, side)?;
            }
            let fin = world
                .beads
                .inits(Material::Bead)
                .chain(world.large.inits(Material::Ball));
            store::write_atomic_with(&w.path("final.xyz"), |out| {
                xyz::write_xyz(out, fin, side, world.time)
            })?;
            // The world (its neighbour list, springs and pair slots: most
            // of the run's memory) goes before Polars frames and encodes
            // the series, so the run's peak is the stepping's, not the
            // stepping's plus Parquet's.
            let has_ball = !world.large.is_empty();
            drop(world);
            drop(prepared);
            crate::memory::release_freed();
            let mut df = store::series_frame(&sink.samples, has_ball).map_err(|source| {
                StoreError::Polars {
                    path: w.path("series.parquet").display().to_string(),
                    source,
                }
            })?;
            store::write_parquet(&w.path("series.parquet"), &mut df)?;
            drop(df);
        }
    }
    meta.preflight = Some(preflight_of(p));
    if let Some(why) = unrepeatable {
        meta.status = Status::Failed;
        meta.detail = why;
    }
    let json = serde_json::to_string_pretty(&meta).map_err(|e| StoreError::Other(e.to_string()))?;
    store::write_atomic(&w.path("meta.json"), json.as_bytes())?;
    Ok(meta)
}

/// The tests' repeat that differs: `CANNONBALL_TEST_REPEAT_DIFFERS=<k>`
/// runs timing repeat `k` (2: the first repeat) with the ball launched
/// 1e-9 faster, as an engine that did not reproduce would differ. Unset in
/// normal use.
fn test_repeat_differs() -> Option<u32> {
    std::env::var("CANNONBALL_TEST_REPEAT_DIFFERS")
        .ok()?
        .parse()
        .ok()
}

/// `bed.xyz`: the prepared bed's beads, streamed from its bodies as they
/// are, at the time its settle ended.
fn write_bed(path: &Path, bed: &PreparedBed, side: f64) -> Result<(), StoreError> {
    let beads = bed
        .bodies
        .iter()
        .filter(|b| b.material == Material::Bead)
        .copied();
    let at = bed.outcome.as_ref().map_or(0.0, |o| o.time);
    store::write_atomic_with(path, |out| xyz::write_xyz(out, beads, side, at))
}

/// How far the settled bed's highest top stands above its surface under
/// the ball (the drag fit's depth is measured from that surface); none for
/// a bed without beads or a surface there.
fn surface_offset(p: &Params, bed: &[BodyInit]) -> Option<f64> {
    use crate::analysis::drag;
    if !p.ball.enabled {
        return None;
    }
    let beads = || {
        bed.iter()
            .filter(|b| b.material == Material::Bead)
            .map(|b| ([b.pos.x, b.pos.y, b.pos.z], b.radius))
    };
    let highest = beads().map(|(x, r)| x[2] + r).reduce(f64::max)?;
    let w = p.container.side;
    let surface = drag::local_surface(beads(), (0.5 * w, 0.5 * w), p.ball.diameter, p.bed.d_hi)?;
    Some(highest - surface)
}

/// The drag-law fit of a run's shot (`analysis::drag`), with depths from
/// the local surface under the ball rather than the highest bead.
fn drag_metrics(
    p: &Params,
    samples: &[engine::Sample],
    shot: Option<&engine::PhaseOutcome>,
    offset: Option<f64>,
) -> Option<crate::analysis::drag::DragMetrics> {
    use crate::analysis::drag;
    let shot = shot?;
    let g = -p.gravity.vector[2];
    if !p.ball.enabled || g <= 0.0 {
        return None;
    }
    let offset = offset?;
    let r = 0.5 * p.ball.diameter;
    let (mut t, mut depth, mut bottom) = (Vec::new(), Vec::new(), Vec::new());
    for s in samples.iter().filter(|s| s.phase == engine::Phase::Shot) {
        let Some(b) = s.obs.ball else { continue };
        let Some(d) = b.depth else { continue };
        t.push(s.obs.t);
        depth.push(d - offset);
        bottom.push(b.z - r);
    }
    let mut m = drag::fit(&drag::Trajectory {
        t: &t,
        depth: &depth,
        bottom: p.container.floor.then_some(&bottom[..]),
        mass: p.ball.mass,
        g,
        floor_margin: p.bed.d_hi,
        escaped: shot.reason == engine::StopReason::Escaped,
    })?;
    m.surface_offset = Some(offset);
    Some(m)
}
