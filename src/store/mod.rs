//! The store: one folder per run, written atomically.
//!
//! A run is written into a hidden temporary folder next to its final place
//! and renamed into place last, so a folder named after a run id is always a
//! complete run. Two processes finishing the same run race on the rename; the
//! loser discards its copy. Nothing already stored is overwritten.

pub mod schema;
pub mod xyz;

pub use schema::{GitState, Meta, Metric, Observable, Status};

use std::path::{Path, PathBuf};

use polars::prelude::*;
use sha2::{Digest, Sha256};

use crate::engine::observe::BallObs;
use crate::engine::{Obs, Phase, Sample};
use crate::scenario::Params;

/// Errors of the store.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: {source}")]
    Polars { path: String, source: PolarsError },
    #[error("{0}")]
    Other(String),
}

pub(crate) fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> StoreError + '_ {
    move |source| StoreError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// Canonical JSON text: object keys sorted, floats in shortest round-trip
/// form, no spaces. serde_json's own compact text is that: its `Value` keeps
/// objects in a `BTreeMap` (sorted by key bytes) unless its `preserve_order`
/// feature is on, which nothing here enables (a unit test pins it, since a
/// dependency turning it on would change every run id).
pub fn canonical_json(v: &serde_json::Value) -> String {
    serde_json::to_string(v).expect("a JSON value serializes")
}

/// The physics part of a run's parameters: everything but output settings,
/// name and description.
pub fn identity_value(p: &Params) -> serde_json::Value {
    let mut v = serde_json::to_value(p).expect("params serialize");
    if let serde_json::Value::Object(m) = &mut v {
        m.remove("output");
        m.remove("name");
        m.remove("description");
    }
    v
}

/// Short hash of a JSON value's canonical text.
pub fn short_hash(v: &serde_json::Value) -> String {
    let d = Sha256::digest(canonical_json(v).as_bytes());
    d.iter().take(6).map(|b| format!("{b:02x}")).collect()
}

/// Run id: a short hash of the canonical resolved configuration.
pub fn run_id(p: &Params) -> String {
    short_hash(&identity_value(p))
}

/// The series of a run as a frame: one row per sample, both phases, ball
/// columns only when the scene has a ball (null in the settle phase).
pub fn series_frame(samples: &[Sample], has_ball: bool) -> PolarsResult<DataFrame> {
    let n = samples.len();
    let mut cols = vec![Column::new(
        "phase".into(),
        samples
            .iter()
            .map(|s| s.phase.name())
            .collect::<Vec<&str>>(),
    )];
    cols.push(Column::new(
        "t".into(),
        samples.iter().map(|s| s.obs.t).collect::<Vec<f64>>(),
    ));
    for o in Observable::BED {
        cols.push(Column::new(
            o.name().into(),
            samples
                .iter()
                .map(|s| o.of(&s.obs).expect("a bed observable"))
                .collect::<Vec<f64>>(),
        ));
    }
    cols.push(Column::new(
        "contacts".into(),
        samples.iter().map(|s| s.obs.contacts).collect::<Vec<u64>>(),
    ));
    if has_ball {
        for o in Observable::BALL {
            cols.push(Column::new(
                o.name().into(),
                samples
                    .iter()
                    .map(|s| o.of(&s.obs))
                    .collect::<Vec<Option<f64>>>(),
            ));
        }
    }
    DataFrame::new(n, cols)
}

/// The samples of a frame written by [`series_frame`], bit for bit. A frame
/// that lacks one of today's columns (written by an older version) or holds
/// a null where a value must be is an error naming the column, not a guess.
pub fn samples_from_frame(df: &DataFrame) -> PolarsResult<Vec<Sample>> {
    let missing = |c: &str| polars_err!(ColumnNotFound: "series has no value in column {c}");
    let n = df.height();
    let phase = df.column("phase")?.str()?.clone();
    let contacts = df.column("contacts")?.u64()?.clone();
    let t = df.column("t")?.f64()?.clone();
    let obs: Vec<(Observable, Float64Chunked)> = Observable::BED
        .iter()
        .map(|&o| Ok((o, df.column(o.name())?.f64()?.clone())))
        .collect::<PolarsResult<_>>()?;
    let [speed, z, depth] = Observable::BALL.map(Observable::name);
    let ball = match df.column(speed) {
        Ok(c) => Some((
            c.f64()?.clone(),
            df.column(z)?.f64()?.clone(),
            df.column(depth)?.f64()?.clone(),
        )),
        Err(_) => None,
    };
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let phase = match phase.get(i) {
            Some("settle") => Phase::Settle,
            Some("shot") => Phase::Shot,
            other => polars_bail!(ComputeError: "series row {i}: unknown phase {other:?}"),
        };
        let mut o = Obs {
            t: t.get(i).ok_or_else(|| missing("t"))?,
            kinetic_energy: 0.0,
            potential_energy: 0.0,
            elastic_energy: 0.0,
            dissipated_energy: 0.0,
            energy_residual: 0.0,
            max_overlap_ratio: 0.0,
            contacts: contacts.get(i).ok_or_else(|| missing("contacts"))?,
            ball: None,
        };
        for (ob, col) in &obs {
            ob.set(&mut o, col.get(i).ok_or_else(|| missing(ob.name()))?);
        }
        if let Some((speed, z, depth)) = &ball
            && let Some(speed) = speed.get(i)
        {
            o.ball = Some(BallObs {
                speed,
                z: z.get(i).ok_or_else(|| missing(Observable::BallZ.name()))?,
                depth: depth.get(i),
            });
        }
        out.push(Sample { phase, obs: o });
    }
    Ok(out)
}

/// Where [`write_atomic`] writes before the rename: beside `path`, named
/// by this host and process.
fn tmp_path(path: &Path) -> std::path::PathBuf {
    path.with_extension(format!(
        "{}.tmp-{}-{}",
        path.extension().and_then(|e| e.to_str()).unwrap_or(""),
        host(),
        std::process::id()
    ))
}

/// Write bytes to `path` through a temporary name (naming this host and
/// process, so writers on other nodes of a shared filesystem never collide)
/// and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), StoreError> {
    let tmp = tmp_path(path);
    std::fs::write(&tmp, bytes).map_err(io_err(&tmp))?;
    std::fs::rename(&tmp, path).map_err(io_err(path))
}

/// [`write_atomic`] of what `f` streams into a buffered writer of the
/// temporary file (no copy of the whole text in memory).
pub fn write_atomic_with(
    path: &Path,
    f: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> std::io::Result<()>,
) -> Result<(), StoreError> {
    let tmp = tmp_path(path);
    let file = std::fs::File::create(&tmp).map_err(io_err(&tmp))?;
    let mut w = std::io::BufWriter::with_capacity(1 << 16, file);
    f(&mut w)
        .and_then(|_| std::io::Write::flush(&mut w))
        .map_err(io_err(&tmp))?;
    drop(w);
    std::fs::rename(&tmp, path).map_err(io_err(path))
}

/// Run `f` where Polars' own thread pool cannot lend this thread out.
///
/// Polars runs its work on its own rayon pool. Called from a worker of
/// another pool (a sweep's runs), rayon lets the caller run queued jobs of
/// its own pool while it waits, so a run writing its series could start the
/// next run inside that wait and store nothing until it ends: runs nest and
/// are committed in bursts, and a killed sweep loses runs that had finished
/// computing. On a rayon worker, `f` runs on a plain scoped thread instead,
/// whose join blocks without taking work.
fn off_pool<T: Send>(f: impl FnOnce() -> T + Send) -> T {
    if rayon::current_thread_index().is_none() {
        return f();
    }
    std::thread::scope(|s| match s.spawn(f).join() {
        Ok(v) => v,
        Err(e) => std::panic::resume_unwind(e),
    })
}

/// Write a frame as Parquet.
pub fn write_parquet(path: &Path, df: &mut DataFrame) -> Result<(), StoreError> {
    let buf = off_pool(|| {
        let mut buf = Vec::new();
        ParquetWriter::new(&mut buf).finish(df).map(|_| buf)
    })
    .map_err(|source| StoreError::Polars {
        path: path.display().to_string(),
        source,
    })?;
    write_atomic(path, &buf)
}

/// Read a Parquet file.
pub fn read_parquet(path: &Path) -> Result<DataFrame, StoreError> {
    let f = std::fs::File::open(path).map_err(io_err(path))?;
    off_pool(|| ParquetReader::new(f).finish()).map_err(|source| StoreError::Polars {
        path: path.display().to_string(),
        source,
    })
}

/// A run folder being written: a hidden sibling of its final place,
/// `.<name>.partial-<host>-<pid>-<n>`. The name says who writes it, so on a
/// filesystem shared by several nodes only the writer's own host can tell
/// whether the writer is gone (see [`clean_partials`]).
pub struct RunWriter {
    pub tmp: PathBuf,
    pub dest: PathBuf,
}

impl RunWriter {
    /// Start writing the run that will live at `dest`. Fails when `dest`
    /// already holds a run.
    pub fn begin(dest: &Path) -> Result<Self, StoreError> {
        if dest.exists() {
            return Err(StoreError::Other(format!(
                "{} already holds a run; it is never overwritten",
                dest.display()
            )));
        }
        let parent = parent_dir(dest);
        std::fs::create_dir_all(parent).map_err(io_err(parent))?;
        let name = dest.file_name().and_then(|n| n.to_str()).unwrap_or("run");
        let tmp = parent.join(format!(
            ".{name}.partial-{}-{}-{}",
            host(),
            std::process::id(),
            unique()
        ));
        std::fs::create_dir_all(&tmp).map_err(io_err(&tmp))?;
        Ok(RunWriter {
            tmp,
            dest: dest.to_path_buf(),
        })
    }

    pub fn path(&self, file: &str) -> PathBuf {
        self.tmp.join(file)
    }

    /// Move the finished run into place. Returns false (and discards this
    /// copy) when another process stored the same run (or cache entry) first.
    pub fn commit(self) -> Result<bool, StoreError> {
        match std::fs::rename(&self.tmp, &self.dest) {
            Ok(()) => Ok(true),
            Err(_) if self.dest.exists() => {
                let _ = std::fs::remove_dir_all(&self.tmp);
                Ok(false)
            }
            Err(e) => Err(io_err(&self.dest)(e)),
        }
    }

    /// Drop a partial run.
    pub fn abort(self) {
        let _ = std::fs::remove_dir_all(&self.tmp);
    }
}

/// This machine's host name (`/proc/sys/kernel/hostname`), with anything but
/// letters, digits, `.` and `_` replaced by `_` so it can sit in a folder
/// name between dashes; `unknown-host` when it cannot be read.
pub fn host() -> &'static str {
    static HOST: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    HOST.get_or_init(|| {
        let h = std::fs::read_to_string("/proc/sys/kernel/hostname")
            .ok()
            .or_else(|| std::env::var("HOSTNAME").ok())
            .map(|h| h.trim().to_string())
            .filter(|h| !h.is_empty())
            .unwrap_or_else(|| "unknown_host".into());
        h.chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '.' || c == '_' {
                    c
                } else {
                    '_'
                }
            })
            .collect()
    })
}

/// A hidden partial folder found in a store folder.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Partial {
    /// The folder.
    pub path: PathBuf,
    /// The run id (or bed key) it will be stored as.
    pub name: String,
    /// Writer's host and pid; `None` for folders of older versions, whose
    /// names did not say the host.
    pub host: Option<String>,
    pub pid: u32,
}

impl Partial {
    /// Whether the writer is known to be gone: only its own host can say.
    pub fn is_stale(&self) -> bool {
        self.host.as_deref() == Some(host())
            && self.pid != std::process::id()
            && Path::new("/proc/self").exists()
            && !Path::new("/proc").join(self.pid.to_string()).exists()
    }
}

/// Parse `.<name>.partial-<host>-<pid>-<n>` (and the older
/// `.<name>.partial-<pid>-<n>`).
pub fn parse_partial(path: &Path) -> Option<Partial> {
    let file = path.file_name()?.to_str()?;
    let (name, rest) = file.strip_prefix('.')?.split_once(".partial-")?;
    let mut parts = rest.rsplitn(3, '-');
    let _n = parts.next()?;
    let pid = parts.next()?.parse().ok()?;
    Some(Partial {
        path: path.to_path_buf(),
        name: name.to_string(),
        host: parts.next().map(str::to_string),
        pid,
    })
}

/// The folder `path` lives in: its parent, or `.` for a bare name such as
/// `--out part` (whose parent is the empty path, which no directory call
/// accepts: partial folders and checkpoints beside it would go unseen).
pub fn parent_dir(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// The partial folders in `dir`.
pub fn partials(dir: &Path) -> Vec<Partial> {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut v: Vec<Partial> = rd
        .flatten()
        .filter_map(|e| parse_partial(&e.path()))
        .collect();
    v.sort_by(|a, b| a.path.cmp(&b.path));
    v
}

/// Remove the partial folders in `dir` (of `only` when given) whose writer
/// ran on this host and is gone. Another host's partial folders are never
/// touched: on a shared filesystem their writer may be running right now.
/// Returns the folders removed.
pub fn clean_partials(dir: &Path, only: Option<&str>) -> Vec<PathBuf> {
    let mut removed = Vec::new();
    for p in partials(dir) {
        if only.is_some_and(|o| o != p.name) || !p.is_stale() {
            continue;
        }
        if std::fs::remove_dir_all(&p.path).is_ok() {
            removed.push(p.path);
        }
    }
    removed
}

fn unique() -> u64 {
    use std::sync::atomic::{AtomicU64, Ordering};
    static N: AtomicU64 = AtomicU64::new(0);
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.subsec_nanos() as u64)
        .unwrap_or(0);
    (t << 16) ^ N.fetch_add(1, Ordering::Relaxed)
}

/// Seconds since the epoch.
/// A run's `meta.json`, when readable.
pub fn stored_meta(dir: &Path) -> Option<Meta> {
    schema::read_meta(dir).ok()
}

/// The clock, in seconds since the Unix epoch.
pub fn now_f64() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

pub fn now_unix() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0)
}

/// Human name of the phase of a sample.
pub fn phase_name(p: Phase) -> &'static str {
    p.name()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn canonical_json_sorts_keys_at_every_depth_and_writes_floats_short() {
        // Keys given out of order, nested; floats that print in both forms.
        let v: serde_json::Value = serde_json::from_str(
            r#"{"z": 0.1, "b": true, "a": [1, 2.5e-5, {"y": "q", "x": null}], "m": {"k": 1e300, "c": -0.0}}"#,
        )
        .unwrap();
        assert_eq!(
            canonical_json(&v),
            r#"{"a":[1,0.000025,{"x":null,"y":"q"}],"b":true,"m":{"c":-0.0,"k":1e+300},"z":0.1}"#
        );
    }
}
