//! The one definition of what the store writes and the report reads:
//! `sweep.json` ([`SweepRecord`]), the rows of `plan.csv` ([`PlanTable`],
//! [`PlanRow`]), a run's `meta.json` ([`Meta`]) and its [`Status`].
//!
//! Writers build these structs and serialise them; readers deserialise the
//! same structs, so a field renamed or moved breaks the build, not the page.
//! Errors name the file and, where the format has lines, the line.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::engine::{PhaseOutcome, StopReason};
use crate::scenario::Params;

/// Errors reading a stored file against the schema.
#[derive(Debug, thiserror::Error)]
pub enum SchemaError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    /// serde_json's message carries the line and column.
    #[error("{path}: {source}")]
    Json {
        path: String,
        source: serde_json::Error,
    },
    /// A CSV or TOML file, at a line (1-based; 0 when unknown).
    #[error("{path}:{line}: {msg}")]
    Parse {
        path: String,
        line: u64,
        msg: String,
    },
}

/// An observable of a run's series: the one list the engine's observer
/// fills ([`Obs`](crate::engine::Obs)), the store writes as a column of
/// `series.parquet` and the report aggregates and draws. A name is written
/// once, here; elsewhere a misspelt observable is a compile error, not an
/// empty figure.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Observable {
    KineticEnergy,
    PotentialEnergy,
    ElasticEnergy,
    DissipatedEnergy,
    EnergyResidual,
    MaxOverlapRatio,
    BallSpeed,
    BallZ,
    BallDepth,
}

impl Observable {
    /// Every observable, in the report's order.
    pub const ALL: [Observable; 9] = [
        Observable::KineticEnergy,
        Observable::PotentialEnergy,
        Observable::ElasticEnergy,
        Observable::DissipatedEnergy,
        Observable::EnergyResidual,
        Observable::MaxOverlapRatio,
        Observable::BallSpeed,
        Observable::BallZ,
        Observable::BallDepth,
    ];
    /// The observables of every scene, in `series.parquet`'s column order
    /// (after `phase` and `t`; `contacts` follows them).
    pub const BED: [Observable; 6] = [
        Observable::KineticEnergy,
        Observable::PotentialEnergy,
        Observable::ElasticEnergy,
        Observable::MaxOverlapRatio,
        Observable::DissipatedEnergy,
        Observable::EnergyResidual,
    ];
    /// The ball's, written last and only in a scene with a ball (null in
    /// the settle).
    pub const BALL: [Observable; 3] = [
        Observable::BallSpeed,
        Observable::BallZ,
        Observable::BallDepth,
    ];

    /// The column's name.
    pub const fn name(self) -> &'static str {
        match self {
            Observable::KineticEnergy => "kinetic_energy",
            Observable::PotentialEnergy => "potential_energy",
            Observable::ElasticEnergy => "elastic_energy",
            Observable::DissipatedEnergy => "dissipated_energy",
            Observable::EnergyResidual => "energy_residual",
            Observable::MaxOverlapRatio => "max_overlap_ratio",
            Observable::BallSpeed => "ball_speed",
            Observable::BallZ => "ball_z",
            Observable::BallDepth => "ball_depth",
        }
    }

    /// Drawn on a log axis, so aggregated also as the geometric mean and
    /// std (the statistics of ln x), which stay positive.
    pub const fn log_axis(self) -> bool {
        matches!(self, Observable::KineticEnergy | Observable::BallSpeed)
    }

    /// Its value in a sample (none: a ball's observable with no ball, or a
    /// depth before the ball reaches the bed).
    pub fn of(self, o: &crate::engine::Obs) -> Option<f64> {
        Some(match self {
            Observable::KineticEnergy => o.kinetic_energy,
            Observable::PotentialEnergy => o.potential_energy,
            Observable::ElasticEnergy => o.elastic_energy,
            Observable::DissipatedEnergy => o.dissipated_energy,
            Observable::EnergyResidual => o.energy_residual,
            Observable::MaxOverlapRatio => o.max_overlap_ratio,
            Observable::BallSpeed => o.ball?.speed,
            Observable::BallZ => o.ball?.z,
            Observable::BallDepth => o.ball?.depth?,
        })
    }

    /// Set a [`BED`](Observable::BED) observable of a sample (the ball's
    /// are set together, as [`BallObs`](crate::engine::observe::BallObs)).
    pub fn set(self, o: &mut crate::engine::Obs, x: f64) {
        match self {
            Observable::KineticEnergy => o.kinetic_energy = x,
            Observable::PotentialEnergy => o.potential_energy = x,
            Observable::ElasticEnergy => o.elastic_energy = x,
            Observable::DissipatedEnergy => o.dissipated_energy = x,
            Observable::EnergyResidual => o.energy_residual = x,
            Observable::MaxOverlapRatio => o.max_overlap_ratio = x,
            Observable::BallSpeed | Observable::BallZ | Observable::BallDepth => {
                unreachable!("{}: a ball observable is set with the ball's", self.name())
            }
        }
    }
}

/// A per-run metric the report derives from a run's series and
/// `meta.json`, summarised per point (the results table, the metric
/// figures, compare).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Metric {
    /// When the shot's stop rule held [s].
    TimeToStabilisation,
    /// When the shot's kinetic energy stayed below 1e-4 of its peak [s].
    BedSettleTime,
    /// The ball's deepest point below the surface [m].
    MaxDepth,
    FinalKineticEnergy,
    /// The shot's dissipated energy [J].
    EnergyDissipated,
    MaxOverlapRatio,
    MeanKineticEnergy,
    MeanBallSpeed,
    /// The fitted drag law's k and d₁ (`meta.json` `drag`).
    DragK,
    DragD1,
}

impl Metric {
    /// Every metric, in the report's order.
    pub const ALL: [Metric; 10] = [
        Metric::TimeToStabilisation,
        Metric::BedSettleTime,
        Metric::MaxDepth,
        Metric::FinalKineticEnergy,
        Metric::EnergyDissipated,
        Metric::MaxOverlapRatio,
        Metric::MeanKineticEnergy,
        Metric::MeanBallSpeed,
        Metric::DragK,
        Metric::DragD1,
    ];

    pub const fn name(self) -> &'static str {
        match self {
            Metric::TimeToStabilisation => "time_to_stabilisation",
            Metric::BedSettleTime => "bed_settle_time",
            Metric::MaxDepth => "max_depth",
            Metric::FinalKineticEnergy => "final_kinetic_energy",
            Metric::EnergyDissipated => "energy_dissipated",
            Metric::MaxOverlapRatio => "max_overlap_ratio",
            Metric::MeanKineticEnergy => "mean_kinetic_energy",
            Metric::MeanBallSpeed => "mean_ball_speed",
            Metric::DragK => "drag_k",
            Metric::DragD1 => "drag_d1",
        }
    }
}

/// Status of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// The shot ended by a kinetic-energy rule.
    Done,
    /// A body left the box.
    Escaped,
    /// A phase hit its time limit before any other rule fired (the shot's).
    TimeLimit,
    /// The runtime guard stopped the run.
    Unstable,
    /// The run raised an error.
    Failed,
    /// The preflight refused the run before it ran (`sweep --skip-unstable`).
    Refused,
}

impl Status {
    pub fn from_outcome(o: &PhaseOutcome) -> Self {
        match o.reason {
            StopReason::Settled | StopReason::Stagnant => Status::Done,
            StopReason::Escaped => Status::Escaped,
            StopReason::TimeLimit => Status::TimeLimit,
            StopReason::Unstable => Status::Unstable,
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Status::Done => "done",
            Status::Escaped => "escaped",
            Status::TimeLimit => "time_limit",
            Status::Unstable => "unstable",
            Status::Failed => "failed",
            Status::Refused => "refused",
        }
    }
}

impl std::fmt::Display for Status {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// `meta.json` of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Meta {
    pub run_id: String,
    pub name: String,
    pub status: Status,
    /// The rule that ended the run (the last phase run).
    pub stop_reason: Option<StopReason>,
    pub detail: String,
    /// The settle phase, when it ran; `settled` is false when it hit its cap.
    pub settle: Option<PhaseOutcome>,
    pub settled: Option<bool>,
    pub shot: Option<PhaseOutcome>,
    pub seed: u64,
    pub bodies: usize,
    pub steps: u64,
    pub particle_steps: u64,
    pub wall_time_s: f64,
    pub particle_steps_per_second: f64,
    pub threads: usize,
    /// Which variant ran: tangential model, clamping, integrator, dt.
    pub model: String,
    pub crate_version: String,
    pub created_unix: u64,
    /// Key of the settled bed (sweeps), and whether it came from the cache.
    #[serde(default)]
    pub bed_key: Option<String>,
    #[serde(default)]
    pub bed_cached: bool,
    /// When the bed came from a sweep's shared bed: the wall time of the
    /// settle that made it [s], which `wall_time_s` (the shot only) excludes.
    #[serde(default)]
    pub settle_wall_time_s: Option<f64>,
    /// The git checkout the run ran in (its working directory), read when the
    /// run ran; `None` outside a git checkout.
    #[serde(default)]
    pub git: Option<GitState>,
    /// `cannonball check`'s table of the run, computed before it ran.
    #[serde(default)]
    pub preflight: Option<crate::engine::preflight::Preflight>,
    /// Largest |energy residual| over the phases [J], and as a fraction of
    /// the energy in play (see `engine::run::EnergyBook`).
    #[serde(default)]
    pub max_energy_residual: Option<f64>,
    #[serde(default)]
    pub max_energy_residual_ratio: Option<f64>,
    /// The engine's wall time (simulation only, no file writing), the
    /// shortest of `timing_repeats` runs [s]: the x of work–precision plots.
    #[serde(default)]
    pub wall_time_min_s: Option<f64>,
    #[serde(default = "one")]
    pub timing_repeats: u32,
    /// What a collision probe measured (`probe.collision`).
    #[serde(default)]
    pub collision: Option<crate::engine::probe::CollisionMetrics>,
    /// The drag law fitted to the ball's penetration (Katsuragi & Durian;
    /// `analysis::drag`), for runs with a ball that reached the bed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drag: Option<crate::analysis::drag::DragMetrics>,
    /// The angle of repose of the final bed (`analysis::heap`), for runs
    /// without side walls and without a ball: a column left to spread.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heap: Option<crate::analysis::heap::HeapMetrics>,
}

fn one() -> u32 {
    1
}

/// The commit of a git checkout, and whether tracked files differed from it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct GitState {
    /// Full hash of HEAD.
    pub commit: String,
    /// Tracked files had uncommitted changes.
    pub dirty: bool,
}

impl GitState {
    /// Short form for tables: 10 hex digits, `+dirty` when dirty.
    pub fn short(&self) -> String {
        let c: String = self.commit.chars().take(10).collect();
        if self.dirty { format!("{c}+dirty") } else { c }
    }

    /// The checkout the current process runs in (read once per process).
    pub fn current() -> Option<GitState> {
        static CUR: std::sync::OnceLock<Option<GitState>> = std::sync::OnceLock::new();
        CUR.get_or_init(|| Self::of_dir(Path::new("."))).clone()
    }

    /// The checkout holding `dir`, if any (asks `git`; none when git is absent).
    pub fn of_dir(dir: &Path) -> Option<GitState> {
        let git = |args: &[&str]| {
            std::process::Command::new("git")
                .args(args)
                .current_dir(dir)
                .stdin(std::process::Stdio::null())
                .stderr(std::process::Stdio::null())
                .output()
                .ok()
                .filter(|o| o.status.success())
                .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        };
        let commit = git(&["rev-parse", "--verify", "--quiet", "HEAD"])?;
        if commit.is_empty() {
            return None;
        }
        let dirty =
            git(&["status", "--porcelain", "--untracked-files=no"]).is_some_and(|s| !s.is_empty());
        Some(GitState { commit, dirty })
    }
}

/// One sweep axis in `sweep.json`: a key, its values, and the keys zipped
/// with it (itself included; `None` when it advances alone).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepAxis {
    pub key: String,
    pub values: Vec<serde_json::Value>,
    #[serde(default)]
    pub zip_group: Option<Vec<String>>,
}

/// `sweep.json`: what the sweep is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepRecord {
    pub name: String,
    #[serde(default)]
    pub description: String,
    pub axes: Vec<SweepAxis>,
    pub points: usize,
    pub repetitions: u32,
    pub runs: usize,
    pub beds: usize,
    /// The base parameters every run starts from (axes then override).
    pub base: Params,
    /// Where each non-default base value came from (file, --set, env).
    #[serde(default)]
    pub provenance: BTreeMap<String, String>,
    pub crate_version: String,
    pub threads: usize,
    pub started_unix: u64,
    /// Total wall time; `None` while the sweep runs.
    #[serde(default)]
    pub wall_time_s: Option<f64>,
}

impl SweepRecord {
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("sweep.json serialises")
    }
}

/// Columns of `plan.csv` before the axis columns.
pub const PLAN_FIXED: [&str; 5] = ["run_id", "point", "repetition", "seed", "bed_key"];

/// One row of `plan.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanRow {
    pub run_id: String,
    pub point: usize,
    pub repetition: u32,
    pub seed: u64,
    /// `None`: the run's bed is not shared (empty field).
    pub bed_key: Option<String>,
    /// One text per axis column, in [`PlanTable::axes`] order.
    pub values: Vec<String>,
}

/// `plan.csv`: `run_id,point,repetition,seed,bed_key,<axis keys…>`; a field
/// holding a comma, a quote or a line break is quoted (RFC 4180: `"` doubled).
/// (Not the `csv` crate: it turns on serde's default feature, which rebuilds
/// all of Polars; these two functions are the whole format.)
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PlanTable {
    /// The axis keys, in column order.
    pub axes: Vec<String>,
    pub rows: Vec<PlanRow>,
}

/// One CSV field, quoted when it must be.
fn csv_field(s: &str) -> std::borrow::Cow<'_, str> {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\"")).into()
    } else {
        s.into()
    }
}

/// A CSV record and the line it starts on (1-based).
type Record = (u64, Vec<String>);

/// The records of CSV text; an error is (line, message).
fn csv_records(text: &str) -> Result<Vec<Record>, (u64, String)> {
    let mut out = Vec::new();
    let mut rec = Vec::new();
    let mut cur = String::new();
    let (mut line, mut start) = (1u64, 1u64);
    let (mut quoted, mut any) = (false, false);
    let mut chars = text.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '"' if quoted && chars.peek() == Some(&'"') => {
                cur.push('"');
                chars.next();
            }
            '"' if quoted => quoted = false,
            '"' if cur.is_empty() => (quoted, any) = (true, true),
            '\n' if quoted => {
                cur.push('\n');
                line += 1;
            }
            ',' if !quoted => {
                rec.push(std::mem::take(&mut cur));
                any = true;
            }
            '\r' if !quoted && chars.peek() == Some(&'\n') => {}
            '\n' => {
                rec.push(std::mem::take(&mut cur));
                if any || rec.iter().any(|f| !f.trim().is_empty()) {
                    out.push((start, std::mem::take(&mut rec)));
                }
                rec.clear();
                any = false;
                line += 1;
                start = line;
            }
            c => {
                cur.push(c);
                any = true;
            }
        }
    }
    if quoted {
        return Err((start, "a quoted field is not closed".into()));
    }
    if any {
        rec.push(cur);
        out.push((start, rec));
    }
    Ok(out)
}

impl PlanTable {
    pub fn to_csv(&self) -> String {
        let mut s = String::new();
        let header = PLAN_FIXED
            .iter()
            .copied()
            .chain(self.axes.iter().map(String::as_str));
        s.push_str(&header.map(csv_field).collect::<Vec<_>>().join(","));
        s.push('\n');
        for r in &self.rows {
            let fixed = [
                r.run_id.clone(),
                r.point.to_string(),
                r.repetition.to_string(),
                r.seed.to_string(),
                r.bed_key.clone().unwrap_or_default(),
            ];
            let f: Vec<_> = fixed
                .iter()
                .chain(&r.values)
                .map(|v| csv_field(v))
                .collect();
            s.push_str(&f.join(","));
            s.push('\n');
        }
        s
    }

    /// Parse `plan.csv` text; `path` names the file in errors.
    pub fn parse(text: &str, path: &str) -> Result<Self, SchemaError> {
        let err = |line: u64, msg: String| SchemaError::Parse {
            path: path.to_string(),
            line,
            msg,
        };
        let recs = csv_records(text).map_err(|(l, m)| err(l, m))?;
        let mut recs = recs.into_iter();
        let (_, header) = recs.next().ok_or_else(|| err(1, "empty file".into()))?;
        let header: Vec<String> = header.iter().map(|h| h.trim().to_string()).collect();
        for (i, want) in PLAN_FIXED.iter().enumerate() {
            if header.get(i).map(String::as_str) != Some(*want) {
                return Err(err(
                    1,
                    format!(
                        "the header must start with {}; column {} is {:?}",
                        PLAN_FIXED.join(","),
                        i + 1,
                        header.get(i).map(String::as_str).unwrap_or("")
                    ),
                ));
            }
        }
        let axes: Vec<String> = header[PLAN_FIXED.len()..].to_vec();
        let mut rows = Vec::new();
        for (line, f) in recs {
            if f.len() != header.len() {
                return Err(err(
                    line,
                    format!("{} fields, the header has {}", f.len(), header.len()),
                ));
            }
            let field = |i: usize| f[i].trim();
            let num = |i: usize| -> Result<u64, SchemaError> {
                field(i).parse().map_err(|_| {
                    err(
                        line,
                        format!("{}: not a whole number: {:?}", PLAN_FIXED[i], field(i)),
                    )
                })
            };
            rows.push(PlanRow {
                run_id: field(0).to_string(),
                point: num(1)? as usize,
                repetition: num(2)? as u32,
                seed: num(3)?,
                bed_key: Some(field(4).to_string()).filter(|k| !k.is_empty()),
                values: (PLAN_FIXED.len()..f.len())
                    .map(|i| field(i).to_string())
                    .collect(),
            });
        }
        Ok(PlanTable { axes, rows })
    }
}

fn read_text(path: &Path) -> Result<String, SchemaError> {
    std::fs::read_to_string(path).map_err(|source| SchemaError::Io {
        path: path.display().to_string(),
        source,
    })
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, SchemaError> {
    serde_json::from_str(&read_text(path)?).map_err(|source| SchemaError::Json {
        path: path.display().to_string(),
        source,
    })
}

/// `<run>/meta.json`.
pub fn read_meta(run_dir: &Path) -> Result<Meta, SchemaError> {
    read_json(&run_dir.join("meta.json"))
}

/// `<sweep>/sweep.json`.
pub fn read_sweep(sweep_dir: &Path) -> Result<SweepRecord, SchemaError> {
    read_json(&sweep_dir.join("sweep.json"))
}

/// `<sweep>/plan.csv`.
pub fn read_plan(sweep_dir: &Path) -> Result<PlanTable, SchemaError> {
    let p = sweep_dir.join("plan.csv");
    PlanTable::parse(&read_text(&p)?, &p.display().to_string())
}

/// `<run>/config.toml`: the run's fully resolved parameters.
pub fn read_config(run_dir: &Path) -> Result<Params, SchemaError> {
    let p = run_dir.join("config.toml");
    let text = read_text(&p)?;
    toml::from_str(&text).map_err(|e| SchemaError::Parse {
        path: p.display().to_string(),
        line: e
            .span()
            .map_or(0, |s| 1 + text[..s.start].matches('\n').count() as u64),
        msg: e.message().to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_observable_reads_and_writes_its_own_field_and_its_name_once() {
        use crate::engine::Obs;
        use crate::engine::observe::BallObs;
        let mut o = Obs {
            t: 0.5,
            kinetic_energy: 0.0,
            potential_energy: 0.0,
            elastic_energy: 0.0,
            dissipated_energy: 0.0,
            energy_residual: 0.0,
            max_overlap_ratio: 0.0,
            contacts: 3,
            ball: Some(BallObs {
                speed: 7.0,
                z: 8.0,
                depth: Some(9.0),
            }),
        };
        for (k, ob) in Observable::BED.iter().enumerate() {
            ob.set(&mut o, k as f64 + 1.0);
        }
        // Each field got its own value: the fields by name.
        assert_eq!(
            [
                o.kinetic_energy,
                o.potential_energy,
                o.elastic_energy,
                o.max_overlap_ratio,
                o.dissipated_energy,
                o.energy_residual
            ],
            [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
        );
        for (k, ob) in Observable::BED.iter().enumerate() {
            assert_eq!(ob.of(&o), Some(k as f64 + 1.0), "{}", ob.name());
        }
        let ball: Vec<Option<f64>> = Observable::BALL.iter().map(|b| b.of(&o)).collect();
        assert_eq!(ball, [Some(7.0), Some(8.0), Some(9.0)]);
        o.ball = None;
        assert!(Observable::BALL.iter().all(|b| b.of(&o).is_none()));
        // BED and BALL are ALL, each once; names distinct, and the names
        // are the Obs fields' (the series' columns).
        let mut parts: Vec<Observable> = Observable::BED
            .into_iter()
            .chain(Observable::BALL)
            .collect();
        parts.sort();
        let mut all = Observable::ALL.to_vec();
        all.sort();
        assert_eq!(parts, all);
        let names: std::collections::BTreeSet<&str> =
            Observable::ALL.iter().map(|o| o.name()).collect();
        assert_eq!(names.len(), Observable::ALL.len());
        let json = serde_json::to_value(o).unwrap();
        for ob in Observable::BED {
            assert!(
                json.get(ob.name()).is_some(),
                "{} is not a field of Obs",
                ob.name()
            );
        }
        let metrics: std::collections::BTreeSet<&str> =
            Metric::ALL.iter().map(|m| m.name()).collect();
        assert_eq!(metrics.len(), Metric::ALL.len());
    }
    use crate::engine::Phase;

    fn meta(git: Option<GitState>) -> Meta {
        Meta {
            run_id: "0123456789ab".into(),
            name: "gamma".into(),
            status: Status::TimeLimit,
            stop_reason: Some(StopReason::TimeLimit),
            detail: "reached 3 s".into(),
            settle: Some(PhaseOutcome {
                phase: Phase::Settle,
                reason: StopReason::Stagnant,
                time: 0.4123,
                steps: 41230,
                detail: "x".into(),
                cause: None,
                energy: crate::engine::run::EnergySummary {
                    available_j: 0.125,
                    max_residual_ratio: 1.0 / 3.0,
                    ..Default::default()
                },
            }),
            settled: Some(true),
            shot: None,
            seed: 7,
            bodies: 2001,
            steps: 1,
            particle_steps: 2,
            wall_time_s: 1.25,
            particle_steps_per_second: 3.5e7,
            threads: 2,
            model: "tangential=paper".into(),
            crate_version: "0.1.0".into(),
            created_unix: 1_800_000_000,
            bed_key: Some("abc".into()),
            bed_cached: true,
            settle_wall_time_s: Some(0.5),
            git,
            preflight: None,
            max_energy_residual: Some(0.1 + 0.2),
            max_energy_residual_ratio: Some(0.01),
            wall_time_min_s: Some(0.75),
            timing_repeats: 3,
            collision: None,
            drag: None,
            heap: None,
        }
    }

    #[test]
    fn meta_round_trips_and_keeps_the_commit() {
        for git in [
            None,
            Some(GitState {
                commit: "ef8563e0123456789abcdef0123456789abcdef0".into(),
                dirty: true,
            }),
        ] {
            let m = meta(git);
            let text = serde_json::to_string_pretty(&m).unwrap();
            let back: Meta = serde_json::from_str(&text).unwrap();
            assert_eq!(back, m);
        }
        // With the preflight table: serde_json's float parsing is not
        // guaranteed to the last bit, so the table is compared as it reads
        // back (its text is stable after one round trip) and by its verdicts.
        let mut m = meta(None);
        m.preflight = Some(crate::engine::preflight::preflight(
            &crate::scenario::Params::default(),
            None,
            (1.5e7, "test"),
        ));
        let once: Meta = serde_json::from_str(&serde_json::to_string(&m).unwrap()).unwrap();
        let twice: Meta = serde_json::from_str(&serde_json::to_string(&once).unwrap()).unwrap();
        assert_eq!(once, twice);
        let (a, b) = (m.preflight.unwrap(), once.preflight.unwrap());
        assert_eq!(a.verdict, b.verdict);
        assert_eq!(a.rows.len(), b.rows.len());
        assert!(a.rows.iter().zip(&b.rows).all(|(x, y)| x.pair == y.pair
            && x.verdict == y.verdict
            && (x.omega0 - y.omega0).abs() <= 1e-12 * x.omega0));
        // A meta.json written before the commit was recorded still reads.
        let mut v = serde_json::to_value(meta(None)).unwrap();
        v.as_object_mut().unwrap().remove("git");
        let back: Meta = serde_json::from_value(v).unwrap();
        assert_eq!(back.git, None);
    }

    #[test]
    fn status_is_an_enum_with_the_stored_names() {
        for s in [
            Status::Done,
            Status::Escaped,
            Status::TimeLimit,
            Status::Unstable,
            Status::Failed,
        ] {
            assert_eq!(
                serde_json::to_string(&s).unwrap(),
                format!("\"{}\"", s.name())
            );
        }
        assert!(serde_json::from_str::<Status>("\"finished\"").is_err());
    }

    #[test]
    fn sweep_record_round_trips_with_typed_base() {
        let mut base = Params::default();
        base.container.side = 0.3;
        base.output.sample_every = 5e-4;
        let r = SweepRecord {
            name: "g".into(),
            description: "d".into(),
            axes: vec![
                SweepAxis {
                    key: "bed.d_lo".into(),
                    values: vec![0.015.into(), 0.02.into()],
                    zip_group: Some(vec!["bed.d_lo".into(), "bed.d_hi".into()]),
                },
                SweepAxis {
                    key: "bead.gamma".into(),
                    values: vec![100.into()],
                    zip_group: None,
                },
            ],
            points: 2,
            repetitions: 5,
            runs: 10,
            beds: 5,
            base,
            provenance: [("box.side".to_string(), "file".to_string())].into(),
            crate_version: "0.1.0".into(),
            threads: 2,
            started_unix: 1,
            wall_time_s: None,
        };
        let back: SweepRecord = serde_json::from_str(&r.to_json()).unwrap();
        assert_eq!(back, r);
        // The box side is stored under the key the parameters use.
        let v: serde_json::Value = serde_json::from_str(&r.to_json()).unwrap();
        assert_eq!(v["base"]["box"]["side"], 0.3);
        // A base under a key the parameters do not have is refused, not guessed.
        let bad = r.to_json().replace("\"box\"", "\"container\"");
        let e = serde_json::from_str::<SweepRecord>(&bad).unwrap_err();
        assert!(e.to_string().contains("container"), "{e}");
    }

    #[test]
    fn plan_table_round_trips_awkward_values() {
        let t = PlanTable {
            axes: vec!["gravity.vector".into(), "name".into()],
            rows: vec![
                PlanRow {
                    run_id: "aa".into(),
                    point: 0,
                    repetition: 1,
                    seed: u64::MAX,
                    bed_key: None,
                    values: vec!["[0.0,0.0,-9.81]".into(), "say \"hi\"\nthere".into()],
                },
                PlanRow {
                    run_id: "bb".into(),
                    point: 1,
                    repetition: 0,
                    seed: 3,
                    bed_key: Some("k1".into()),
                    values: vec!["1".into(), "".into()],
                },
            ],
        };
        let text = t.to_csv();
        assert!(text.starts_with("run_id,point,repetition,seed,bed_key,gravity.vector,name\n"));
        assert_eq!(PlanTable::parse(&text, "plan.csv").unwrap(), t);
        // Errors name the file and the line (the third record starts on line 5:
        // the first row's quoted field spans two lines).
        let bad = format!("{text}cc,x,0,1,,2,3\n");
        let e = PlanTable::parse(&bad, "plan.csv").unwrap_err().to_string();
        assert!(e.starts_with("plan.csv:5: point"), "{e}");
        let e = PlanTable::parse("run_id,pt\n", "p.csv")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("p.csv:1: "), "{e}");
    }
}
