//! The shared settled beds of a sweep: `beds/<key>/`.
//!
//! A cache entry holds what the shot of a run needs from the settle phase,
//! written with the store's own formats, both bit-exact on reload:
//!
//! - `bed.xyz`: the settled bodies (the extended-XYZ writer and reader);
//! - `settle.parquet`: the settle samples ([`store::series_frame`], read back
//!   by [`store::samples_from_frame`]), so a new observable column needs no
//!   change here;
//! - `outcome.json`: the settle outcome, its time as exact text, the
//!   particle-steps and wall time, and `format` = [`FORMAT`]. Written last:
//!   an entry is complete when it holds a readable `outcome.json`.
//!
//! An entry that cannot be used as it is (an older version's text format,
//! a series without one of today's columns, a damaged file) is a miss. It is
//! never overwritten or deleted: the bed is settled again and stored next to
//! it, under the first free name of `<key>`, `<key>.2`, `<key>.3`, …; lookups
//! take the first usable entry in that order.

use std::path::{Path, PathBuf};

use crate::engine::run::PreparedBed;
use crate::engine::{self, Phase, Sink};
use crate::scenario::Params;
use crate::store::{self, RunWriter, StoreError, xyz};

use super::ExecError;
use super::run::bed_from_file;

/// Version of the cache entry layout. 1 (no `format` field) was a
/// hand-written text codec (`bed.txt`, `settle.txt`); such entries are misses.
pub const FORMAT: u32 = 2;

#[derive(serde::Serialize, serde::Deserialize)]
struct BedOutcome {
    /// Layout version; absent (1) in the text-codec entries.
    #[serde(default = "one")]
    format: u32,
    outcome: Option<engine::PhaseOutcome>,
    /// Exact text of `outcome.time` (JSON floats are not trusted to round-trip).
    time: Option<String>,
    particle_steps: u64,
    /// Wall time of the settle that made the bed [s].
    #[serde(default)]
    wall_time_s: f64,
}

fn one() -> u32 {
    1
}

fn bad(path: &Path, msg: impl std::fmt::Display) -> ExecError {
    ExecError::Store(StoreError::Other(format!(
        "{}: unusable bed cache entry: {msg}",
        path.display()
    )))
}

/// The folders that may hold the entry of `key`, in lookup order: every
/// existing one, then the first free name (where a new entry goes).
fn candidates(beds: &Path, key: &str) -> (Vec<PathBuf>, PathBuf) {
    let mut found = Vec::new();
    for n in 1.. {
        let name = if n == 1 {
            key.to_string()
        } else {
            format!("{key}.{n}")
        };
        let dir = beds.join(name);
        if !dir.exists() {
            return (found, dir);
        }
        found.push(dir);
    }
    unreachable!()
}

/// Read one cache entry folder. `Ok(None)`: the folder holds no complete
/// entry of this layout (absent, being written, an older layout).
pub fn read_entry(dir: &Path) -> Result<Option<PreparedBed>, ExecError> {
    let meta = dir.join("outcome.json");
    let Ok(text) = std::fs::read_to_string(&meta) else {
        return Ok(None);
    };
    let o: BedOutcome = serde_json::from_str(&text).map_err(|e| bad(&meta, e))?;
    if o.format != FORMAT {
        return Ok(None);
    }
    let mut outcome = o.outcome;
    if let (Some(oc), Some(t)) = (&mut outcome, &o.time) {
        oc.time = t.parse().map_err(|_| bad(&meta, "bad time"))?;
    }
    // The masses are in the file; a missing one is an error, not a default.
    let bodies = xyz::read_xyz(&dir.join("bed.xyz"), |_| f64::NAN)?;
    if let Some(b) = bodies.iter().find(|b| !b.mass.is_finite()) {
        return Err(bad(
            &dir.join("bed.xyz"),
            format!("body {} has no mass", b.id),
        ));
    }
    let series = dir.join("settle.parquet");
    let df = store::read_parquet(&series)?;
    let samples = store::samples_from_frame(&df).map_err(|e| bad(&series, e))?;
    // Columns the writer no longer writes, or new ones it would: a miss.
    let has_ball = df
        .column(crate::store::Observable::BallSpeed.name())
        .is_ok();
    let want = store::series_frame(&[], has_ball).map_err(|e| bad(&series, e))?;
    if want.get_column_names() != df.get_column_names() {
        return Err(bad(
            &series,
            format!(
                "columns {:?}, this version writes {:?}",
                df.get_column_names(),
                want.get_column_names()
            ),
        ));
    }
    Ok(Some(PreparedBed {
        bodies,
        samples,
        outcome,
        particle_steps: o.particle_steps,
        wall_time_s: o.wall_time_s,
    }))
}

/// The settled bed `key` from the cache in `beds`: the first usable entry,
/// with its folder, and the reasons other entries were passed over.
pub fn read_bed(beds: &Path, key: &str) -> (Option<(PreparedBed, PathBuf)>, Vec<String>) {
    let mut passed = Vec::new();
    for dir in candidates(beds, key).0 {
        match read_entry(&dir) {
            Ok(Some(b)) => return (Some((b, dir)), passed),
            Ok(None) => passed.push(format!(
                "{}: no entry of bed cache format {FORMAT}",
                dir.display()
            )),
            Err(e) => passed.push(e.to_string()),
        }
    }
    (None, passed)
}

/// Store the settled bed `key` in the cache: a new entry under the first
/// free name (atomically: a hidden folder renamed into place; when another
/// writer takes the name first, its copy stays and this one is dropped).
/// Returns the entry's folder.
pub fn write_bed(
    beds: &Path,
    key: &str,
    p: &Params,
    b: &PreparedBed,
) -> Result<PathBuf, ExecError> {
    let dir = candidates(beds, key).1;
    let w = RunWriter::begin(&dir)?;
    let o = BedOutcome {
        format: FORMAT,
        outcome: b.outcome.clone(),
        time: b.outcome.as_ref().map(|o| format!("{:?}", o.time)),
        particle_steps: b.particle_steps,
        wall_time_s: b.wall_time_s,
    };
    let res = (|| -> Result<(), ExecError> {
        store::write_atomic(
            &w.path("bed.xyz"),
            xyz::to_xyz(
                &b.bodies,
                p.container.side,
                b.outcome.as_ref().map_or(0.0, |o| o.time),
            )
            .as_bytes(),
        )?;
        let has_ball = b.samples.iter().any(|s| s.obs.ball.is_some());
        let path = w.path("settle.parquet");
        let mut df =
            store::series_frame(&b.samples, has_ball).map_err(|source| StoreError::Polars {
                path: path.display().to_string(),
                source,
            })?;
        store::write_parquet(&path, &mut df)?;
        let json =
            serde_json::to_string_pretty(&o).map_err(|e| StoreError::Other(e.to_string()))?;
        store::write_atomic(&w.path("outcome.json"), json.as_bytes())?;
        Ok(())
    })();
    match res {
        Ok(()) => {
            w.commit()?;
            Ok(dir)
        }
        Err(e) => {
            w.abort();
            Err(e)
        }
    }
}

/// The settled bed of `p` from the cache in `beds`, settling and storing it
/// on a miss. Returns the bed and whether it was a hit; `None` when the bed
/// cannot be prepared (the run then reports the error itself). `note` hears
/// why entries were passed over.
pub fn cached_bed(
    beds: &Path,
    key: &str,
    p: &Params,
    progress: &mut dyn FnMut(Phase, f64),
    note: &mut dyn FnMut(String),
) -> Result<Option<(PreparedBed, bool)>, ExecError> {
    let (hit, passed) = read_bed(beds, key);
    for n in passed {
        note(n);
    }
    if let Some((b, _)) = hit {
        return Ok(Some((b, true)));
    }
    match settle(p, progress)? {
        Some(b) => {
            write_bed(beds, key, p, &b)?;
            Ok(Some((b, false)))
        }
        None => Ok(None),
    }
}

/// Generate (or read) and settle the bed of `p`; `None` when the engine
/// cannot make it (an impossible bed, an empty scene).
pub fn settle(
    p: &Params,
    progress: &mut dyn FnMut(Phase, f64),
) -> Result<Option<PreparedBed>, ExecError> {
    struct P<'a>(&'a mut dyn FnMut(Phase, f64));
    impl Sink for P<'_> {
        fn progress(&mut self, phase: Phase, t: f64) {
            (self.0)(phase, t);
        }
    }
    let bed = bed_from_file(p)?;
    Ok(engine::prepare_bed(p, bed, &mut P(progress)).ok())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::{BodyInit, Obs, Sample, V3};
    use crate::scenario::params::Material;

    /// A scratch folder, removed when the test ends.
    fn tmp(tag: &str) -> tempfile::TempDir {
        tempfile::Builder::new()
            .prefix(&format!("cannonball-bedcache-{tag}-"))
            .tempdir()
            .unwrap()
    }

    /// A bed with awkward floats (subnormal, −0, many digits) and a ball.
    fn bed() -> PreparedBed {
        let body = |id, m| BodyInit {
            id,
            pos: V3::new(0.1 + 1e-17, -0.0, 1.0 / 3.0),
            vel: V3::new(5e-324, 2.5e-7, -1.0 / 7.0),
            omega: V3::new(1e300, -3.0, 0.1),
            radius: 0.0075 + f64::EPSILON,
            mass: 0.085 * 1.3,
            material: m,
        };
        let obs = |t: f64, ball| Obs {
            t,
            kinetic_energy: t / 3.0,
            potential_energy: 1.0 / 9.0,
            elastic_energy: 0.0,
            dissipated_energy: t * 7.0,
            energy_residual: -1e-300,
            max_overlap_ratio: 1e-9,
            contacts: 42,
            ball,
        };
        let ball = crate::engine::observe::BallObs {
            speed: 0.7,
            z: 0.2,
            depth: None,
        };
        PreparedBed {
            bodies: vec![body(1, Material::Bead), body(7, Material::Ball)],
            samples: vec![
                Sample {
                    phase: Phase::Settle,
                    obs: obs(0.0, None),
                },
                Sample {
                    phase: Phase::Settle,
                    obs: obs(1e-3 / 3.0, Some(ball)),
                },
            ],
            outcome: Some(engine::PhaseOutcome {
                phase: Phase::Settle,
                reason: engine::StopReason::Stagnant,
                time: 0.1 + 0.2,
                steps: 30000,
                detail: "d".into(),
                cause: None,
                energy: engine::run::EnergySummary {
                    available_j: 0.1 + 0.2,
                    max_gain_j: -0.0,
                    max_residual_ratio: 1.0 / 3.0,
                    friction_j: 1e-300,
                    ..Default::default()
                },
            }),
            particle_steps: 123,
            wall_time_s: 0.5,
        }
    }

    /// Bit for bit: `{:?}` of a float is its shortest round-trip text and
    /// tells −0 from 0.
    fn same(a: &PreparedBed, b: &PreparedBed) {
        assert_eq!(format!("{:?}", a.bodies), format!("{:?}", b.bodies));
        assert_eq!(format!("{:?}", a.samples), format!("{:?}", b.samples));
        assert_eq!(format!("{:?}", a.outcome), format!("{:?}", b.outcome));
        assert_eq!(a.particle_steps, b.particle_steps);
        assert_eq!(a.wall_time_s.to_bits(), b.wall_time_s.to_bits());
    }

    #[test]
    fn entries_round_trip_bit_for_bit() {
        let t = tmp("roundtrip");
        let d = t.path();
        let b = bed();
        let dir = write_bed(d, "k", &Params::default(), &b).unwrap();
        assert_eq!(dir, d.join("k"));
        let (got, passed) = read_bed(d, "k");
        assert!(passed.is_empty(), "{passed:?}");
        same(&got.unwrap().0, &b);
        let (none, _) = read_bed(d, "other");
        assert!(none.is_none());
    }

    #[test]
    fn old_and_damaged_entries_are_misses_and_kept() {
        let t = tmp("old");
        let d = t.path();
        // The text-codec layout of earlier versions: no `format`.
        let old = d.join("k");
        std::fs::create_dir_all(&old).unwrap();
        let files = [
            (
                "outcome.json",
                r#"{"outcome":null,"time":null,"particle_steps":0}"#,
            ),
            (
                "bed.txt",
                "1 bead 0.1 0.1 0.1 0.0 0.0 0.0 0.0 0.0 0.0 0.01 0.1\n",
            ),
            ("settle.txt", ""),
        ];
        for (f, t) in files {
            std::fs::write(old.join(f), t).unwrap();
        }
        let (got, passed) = read_bed(d, "k");
        assert!(got.is_none());
        assert_eq!(passed.len(), 1, "{passed:?}");
        // A miss writes next to the old entry, never over it.
        let b = bed();
        assert_eq!(
            write_bed(d, "k", &Params::default(), &b).unwrap(),
            d.join("k.2")
        );
        for (f, t) in files {
            assert_eq!(std::fs::read_to_string(old.join(f)).unwrap(), t);
        }
        same(&read_bed(d, "k").0.unwrap().0, &b);
        // An entry whose series lacks one of today's columns (an observable
        // added since it was written) is passed over, and kept.
        let lacking = d.join("k.2");
        let mut df = store::read_parquet(&lacking.join("settle.parquet")).unwrap();
        let _ = df.drop_in_place("elastic_energy").unwrap();
        store::write_parquet(&lacking.join("settle.parquet"), &mut df).unwrap();
        let (got, passed) = read_bed(d, "k");
        assert!(got.is_none());
        assert!(passed[1].contains("elastic_energy"), "{passed:?}");
        assert_eq!(
            write_bed(d, "k", &Params::default(), &b).unwrap(),
            d.join("k.3")
        );
        let (got, _) = read_bed(d, "k");
        assert_eq!(got.unwrap().1, d.join("k.3"));
        // So is an extra column the writer does not know.
        let mut df = store::read_parquet(&d.join("k.3/settle.parquet")).unwrap();
        df.with_column(polars::prelude::Column::new("new_obs".into(), vec![1.0; 2]))
            .unwrap();
        store::write_parquet(&d.join("k.3/settle.parquet"), &mut df).unwrap();
        assert!(read_bed(d, "k").0.is_none());
    }
}
