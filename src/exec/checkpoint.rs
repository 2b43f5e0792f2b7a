//! Checkpoints of a run (`output.checkpoint_every`): the engine's
//! [`Snapshot`] plus the series so far, in the run's partial folder as
//! `checkpoint.bin`, written through a temporary name and a rename.
//!
//! The file: a magic line, the SHA-256 of the payload, the payload. The
//! payload is the [`CheckpointFile`] struct in MessagePack (`rmp-serde`,
//! already in the build through Polars): binary, so every `f64` comes back
//! with its exact bits (NaN and infinities included, which JSON cannot
//! carry), and serde-derived, so a new field of the engine's state is one
//! line in its struct rather than a hand-written codec to keep in step.
//!
//! Resume. A run looks in its store folder for partial folders of its own
//! id holding a checkpoint, whichever host wrote them, and continues from
//! the most advanced one that decodes, checks and was written for the same
//! configuration (everything but `output.checkpoint_every`) by the same
//! version. It never writes into or renames a folder it did not create:
//! it copies the checkpoint (and the trajectory up to it) into a partial
//! folder of its own and continues there; the old folder is removed only
//! when its writer ran on this host and is gone. On a shared filesystem a
//! folder of another host may belong to a writer still running (a requeued
//! task whose first incarnation is alive on a node Slurm lost contact
//! with): reading it is safe, because its checkpoint is only ever replaced
//! whole by a rename, and the two writers then race to the final rename,
//! which the first wins and the other discards (as for any run written
//! twice). Folders left by other hosts stay until their own host cleans
//! them (`status` lists them).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::engine::{Phase, Sample, Snapshot};
use crate::scenario::Params;
use crate::store::{self, StoreError};

/// Name of the checkpoint file in a partial folder.
pub const FILE: &str = "checkpoint.bin";
const MAGIC: &[u8] = b"cannonball checkpoint 1\n";

/// Exit status of a task that stopped on a signal after writing its
/// checkpoint (EX_TEMPFAIL): the batch script requeues it.
pub const EXIT_REQUEUE: i32 = 75;

/// What a checkpoint holds.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CheckpointFile {
    pub run_id: String,
    /// [`config_hash`] of the run's parameters.
    pub config: String,
    pub crate_version: String,
    pub snapshot: Snapshot,
    /// The series up to the snapshot.
    pub samples: Vec<Sample>,
    /// Bytes of `trajectory.xyz` up to the snapshot.
    pub trajectory_len: u64,
}

/// What a checkpoint must match: the resolved parameters without
/// `output.checkpoint_every` (how often to checkpoint does not change the
/// run).
pub fn config_hash(p: &Params) -> String {
    let mut q = p.clone();
    q.output.checkpoint_every = None;
    let text = toml::to_string(&q).unwrap_or_default();
    Sha256::digest(text.as_bytes())
        .iter()
        .take(12)
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// Encode a checkpoint file's bytes.
pub fn encode(c: &CheckpointFile) -> Result<Vec<u8>, String> {
    let payload = rmp_serde::to_vec(c).map_err(|e| e.to_string())?;
    let mut out = Vec::with_capacity(MAGIC.len() + 32 + payload.len());
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&Sha256::digest(&payload));
    out.extend_from_slice(&payload);
    Ok(out)
}

/// Decode a checkpoint file's bytes (checked against its digest).
pub fn decode(bytes: &[u8]) -> Result<CheckpointFile, String> {
    let rest = bytes
        .strip_prefix(MAGIC)
        .ok_or("not a checkpoint of this format")?;
    if rest.len() < 32 {
        return Err("truncated".into());
    }
    let (digest, payload) = rest.split_at(32);
    if Sha256::digest(payload).as_slice() != digest {
        return Err("its digest does not match its content".into());
    }
    rmp_serde::from_slice(payload).map_err(|e| e.to_string())
}

/// A checkpoint found for a run.
pub struct Found {
    pub file: CheckpointFile,
    pub bytes: Vec<u8>,
    /// The partial folder it is in.
    pub folder: store::Partial,
}

/// The most advanced usable checkpoint of the run of `p` that will live at
/// `dest`, in any partial folder of its id; `say` hears why others were
/// passed over.
pub fn find(p: &Params, dest: &Path, say: &mut dyn FnMut(String)) -> Option<Found> {
    let parent = store::parent_dir(dest);
    let name = dest.file_name()?.to_str()?;
    let (id, config) = (store::run_id(p), config_hash(p));
    let mut best: Option<Found> = None;
    for part in store::partials(parent) {
        if part.name != name {
            continue;
        }
        let path = part.path.join(FILE);
        let Ok(bytes) = std::fs::read(&path) else {
            continue;
        };
        let file = match decode(&bytes) {
            Ok(f) => f,
            Err(e) => {
                say(format!("passed over {}: {e}", path.display()));
                continue;
            }
        };
        let why = if file.run_id != id {
            Some(format!("it is of run {}", file.run_id))
        } else if file.config != config {
            Some("it was written for another configuration".into())
        } else if file.crate_version != env!("CARGO_PKG_VERSION") {
            Some(format!("it was written by version {}", file.crate_version))
        } else {
            None
        };
        if let Some(why) = why {
            say(format!("passed over {}: {why}", path.display()));
            continue;
        }
        if best
            .as_ref()
            .is_none_or(|b| file.snapshot.progress() > b.file.snapshot.progress())
        {
            best = Some(Found {
                file,
                bytes,
                folder: part,
            });
        }
    }
    best
}

static STOP: AtomicBool = AtomicBool::new(false);
static REQUEUE: AtomicBool = AtomicBool::new(false);
/// A run that writes checkpoints is under way in this process.
static ACTIVE: AtomicBool = AtomicBool::new(false);

/// From now on, a signal asks a checkpointing run to write its checkpoint
/// at the next step boundary and exit with [`EXIT_REQUEUE`] (`cannonball
/// task` under Slurm): SIGUSR1 (the shot scripts' `--signal=B:USR1@…`,
/// sent before the time limit) also requeues the task, SIGTERM (a
/// preemption, `scancel`) does not. A signal while no checkpointing run is
/// under way, or a second one, ends the process at once as it would
/// without the handler (exit 128 + the signal).
pub fn stop_on_signals() -> std::io::Result<()> {
    use signal_hook::consts::{SIGTERM, SIGUSR1};
    for sig in [SIGUSR1, SIGTERM] {
        let handler = move || {
            if ACTIVE.load(Ordering::SeqCst) && !STOP.swap(true, Ordering::SeqCst) {
                if sig == SIGUSR1 {
                    REQUEUE.store(true, Ordering::SeqCst);
                }
                return;
            }
            signal_hook::low_level::exit(128 + sig);
        };
        // SAFETY: the handler only touches atomics and calls `_exit`, both
        // async-signal-safe.
        unsafe { signal_hook::low_level::register(sig, handler) }?;
    }
    Ok(())
}

/// Whether a stop was asked for.
pub fn stop_requested() -> bool {
    STOP.load(Ordering::Relaxed)
}

/// The tests' deterministic kill: `CANNONBALL_TEST_DIE_AT=<phase>:<c>[:<d>]`
/// (e.g. `shot:20000:25000`) makes a checkpointing run write a checkpoint
/// after step `c` of that phase and abort after step `d` (default `c`:
/// right after the checkpoint), as a SIGKILL would leave it, whatever the
/// clock says (a kill timed by polling a wall-clock checkpoint races with
/// the run). Unset in normal use; read once.
pub fn test_death_at() -> Option<(Phase, u64, u64)> {
    static AT: std::sync::OnceLock<Option<(Phase, u64, u64)>> = std::sync::OnceLock::new();
    *AT.get_or_init(|| {
        let v = std::env::var("CANNONBALL_TEST_DIE_AT").ok()?;
        let mut it = v.split(':');
        let ph = it.next()?;
        let phase = [Phase::Settle, Phase::Shot]
            .into_iter()
            .find(|p| p.name() == ph)?;
        let c: u64 = it.next()?.parse().ok()?;
        let d: u64 = it.next().map_or(Some(c), |d| d.parse().ok())?;
        Some((phase, c, d.max(c)))
    })
}

/// Gone at once, as under SIGKILL (no core file, nothing cleaned up).
pub fn test_die() -> ! {
    let _ = signal_hook::low_level::raise(signal_hook::consts::SIGKILL);
    std::process::abort()
}

/// Marks a checkpointing run as under way while it lives.
pub struct Active;

impl Active {
    pub fn start() -> Self {
        ACTIVE.store(true, Ordering::SeqCst);
        Active
    }
}

impl Drop for Active {
    fn drop(&mut self) {
        ACTIVE.store(false, Ordering::SeqCst);
    }
}

/// Called once the checkpoint a signal asked for is written: requeue this
/// Slurm task when SIGUSR1 asked (`scontrol requeue`; Slurm does not
/// requeue a task that merely exits non-zero), then exit with
/// [`EXIT_REQUEUE`].
pub fn stop_now(say: &str) -> ! {
    eprintln!("{say}");
    if REQUEUE.load(Ordering::SeqCst)
        && let Some(id) = slurm_task_id()
    {
        match std::process::Command::new("scontrol")
            .args(["requeue", &id])
            .output()
        {
            Ok(o) if o.status.success() => eprintln!("requeued Slurm task {id}"),
            Ok(o) => eprintln!(
                "scontrol requeue {id} failed: {}",
                String::from_utf8_lossy(&o.stderr).trim()
            ),
            Err(e) => eprintln!("cannot run scontrol requeue {id}: {e}"),
        }
    }
    std::process::exit(EXIT_REQUEUE)
}

/// This Slurm task's id for scontrol: `<array job>_<task>` or the job id.
fn slurm_task_id() -> Option<String> {
    let var = |k: &str| std::env::var(k).ok().filter(|v| !v.is_empty());
    match (var("SLURM_ARRAY_JOB_ID"), var("SLURM_ARRAY_TASK_ID")) {
        (Some(j), Some(t)) => Some(format!("{j}_{t}")),
        _ => var("SLURM_JOB_ID"),
    }
}

/// The clock and destination of one run's checkpoints.
pub struct Checkpointer {
    pub every: Duration,
    pub last: Instant,
    /// Steps since the clock was last read.
    polls: u32,
    pub path: PathBuf,
    pub run_id: String,
    pub config: String,
    pub written: u32,
}

/// Read the clock once per this many steps (a step is microseconds or
/// more; a clock read some tens of nanoseconds).
const POLL: u32 = 16;

impl Checkpointer {
    pub fn new(p: &Params, every: f64, folder: &Path) -> Self {
        Checkpointer {
            every: Duration::from_secs_f64(every),
            last: Instant::now(),
            polls: 0,
            path: folder.join(FILE),
            run_id: store::run_id(p),
            config: config_hash(p),
            written: 0,
        }
    }

    /// Time for a checkpoint (or a stop was asked for, or the tests' kill
    /// is at this step: `test_death_at`).
    pub fn due(&mut self, phase: Phase, steps: u64) -> bool {
        if stop_requested() {
            return true;
        }
        if let Some((ph, c, d)) = test_death_at()
            && ph == phase
        {
            if steps == c {
                return true;
            }
            if steps == d && d > c {
                test_die();
            }
        }
        self.polls += 1;
        if self.polls < POLL {
            return false;
        }
        self.polls = 0;
        self.last.elapsed() >= self.every
    }

    /// Write one.
    pub fn write(
        &mut self,
        snap: &Snapshot,
        samples: &[Sample],
        trajectory_len: u64,
    ) -> Result<(), StoreError> {
        #[derive(Serialize)]
        struct Out<'a> {
            run_id: &'a str,
            config: &'a str,
            crate_version: &'a str,
            snapshot: &'a Snapshot,
            samples: &'a [Sample],
            trajectory_len: u64,
        }
        let payload = rmp_serde::to_vec(&Out {
            run_id: &self.run_id,
            config: &self.config,
            crate_version: env!("CARGO_PKG_VERSION"),
            snapshot: snap,
            samples,
            trajectory_len,
        })
        .map_err(|e| StoreError::Other(format!("{}: {e}", self.path.display())))?;
        let mut out = Vec::with_capacity(MAGIC.len() + 32 + payload.len());
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&Sha256::digest(&payload));
        out.extend_from_slice(&payload);
        store::write_atomic(&self.path, &out)?;
        self.written += 1;
        self.last = Instant::now();
        if test_death_at() == Some((snap.phase, snap.world.steps, snap.world.steps)) {
            // The tests' kill right after this checkpoint (see
            // `test_death_at`): gone with no cleanup, as under SIGKILL.
            test_die();
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_damaged_checkpoint_is_refused() {
        let p = Params::default();
        let w = crate::engine::World::new(
            crate::engine::world::Model::from_params(&p),
            &crate::engine::generate::generate_bed(&p, 1).unwrap()[..20],
        );
        let mut w = w;
        w.step();
        let (o, raw) = w.observe_energy(None);
        let file = CheckpointFile {
            run_id: "x".into(),
            config: "y".into(),
            crate_version: "z".into(),
            snapshot: Snapshot {
                phase: crate::engine::Phase::Settle,
                world: w.snapshot(),
                cursor: crate::engine::snapshot::Cursor {
                    ke_prev: 1.0,
                    book: crate::engine::run::EnergyBook::start(&w, &o, &raw),
                    study: None,
                },
                shot: None,
            },
            samples: vec![],
            trajectory_len: 0,
        };
        let bytes = encode(&file).unwrap();
        assert!(decode(&bytes).is_ok());
        let mut bad = bytes.clone();
        let k = bad.len() - 9;
        bad[k] ^= 1;
        assert!(decode(&bad).unwrap_err().contains("digest"));
        assert!(decode(&bytes[..bytes.len() - 3]).is_err());
        assert!(decode(b"hello").is_err());
    }
}
