//! The planner: a scenario's `[sweep]` axes × repetitions → a table of runs.
//!
//! # Axis syntax
//!
//! Every key of `[sweep]` is a dotted parameter path (quoted, or written as
//! nested tables). Its value is one of:
//!
//! ```toml
//! [sweep]
//! "ball.angle" = [75, 80, 85, 90]                    # a list
//! "bead.gamma" = { from = 100, to = 300, step = 25 }  # a range, `to` included
//! "bead.kn"    = { linspace = [1e5, 2e5, 3] }         # n values, a to b, evenly spaced
//! "bead.mu"    = { logspace = [0.1, 1.0, 3] }         # n values, a to b, evenly spaced in log
//!
//! # Zipped group: its axes advance together (all the same length).
//! [[sweep.zip]]
//! "bed.d_lo" = [0.015, 0.02, 0.025]
//! "bed.d_hi" = [0.03, 0.025, 0.03]
//! ```
//!
//! Axes (a zipped group counts as one axis) combine as a cartesian product,
//! ordered by key (the first axis varies slowest). Points outside the
//! product (a reference run, say) are listed after it, each giving a value
//! for every axis key:
//!
//! ```toml
//! [[sweep.extra]]
//! "integrator.scheme" = "verlet"
//! "integrator.dt_limit_fraction" = 0.000375
//! ```
//! Each point is run
//! `repetitions` times; repetition `k` (0-based) gets the seed
//! [`repetition_seed`]`(seed, k)`, the same for every point (common random
//! numbers).

use std::collections::BTreeMap;
use std::ops::Range;

use rand_chacha::ChaCha8Rng;
use rand_core::{RngCore, SeedableRng};
use serde_json::Value as J;
use toml::de::{DeTable, DeValue};

use crate::scenario::load::{find_span, flatten, line_col};
use crate::scenario::params::{BedGenerator, Material};
use crate::scenario::validate::validate;
use crate::scenario::{Params, Scenario, ScenarioError};
use crate::store;

/// One axis of a sweep: one key, or several zipped keys advancing together.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    pub keys: Vec<String>,
    /// `values[i][k]`: the i-th value of key `keys[k]`.
    pub values: Vec<Vec<J>>,
}

/// One run of the plan: a (sweep point, repetition) pair.
#[derive(Debug, Clone)]
pub struct PlannedRun {
    pub run_id: String,
    /// Index of the sweep point (0-based).
    pub point: usize,
    /// Repetition (0-based).
    pub repetition: u32,
    pub seed: u64,
    /// The axis values of the point, `(key, value)` in axis order.
    pub values: Vec<(String, J)>,
    pub params: Params,
    /// Key of the settled bed this run starts from (`None`: not cacheable).
    pub bed_key: Option<String>,
}

/// The expanded sweep.
#[derive(Debug, Clone)]
pub struct Plan {
    pub name: String,
    pub description: String,
    pub axes: Vec<Axis>,
    pub points: usize,
    pub repetitions: u32,
    pub runs: Vec<PlannedRun>,
    pub base: Params,
    pub provenance: BTreeMap<String, String>,
}

impl Plan {
    /// Every axis key, in column order.
    pub fn columns(&self) -> Vec<String> {
        self.axes.iter().flat_map(|a| a.keys.clone()).collect()
    }

    /// `plan.csv` as the store's schema table (one row per run).
    pub fn table(&self) -> store::schema::PlanTable {
        store::schema::PlanTable {
            axes: self.columns(),
            rows: self
                .runs
                .iter()
                .map(|r| store::schema::PlanRow {
                    run_id: r.run_id.clone(),
                    point: r.point,
                    repetition: r.repetition,
                    seed: r.seed,
                    bed_key: r.bed_key.clone(),
                    values: r.values.iter().map(|(_, v)| value_text(v)).collect(),
                })
                .collect(),
        }
    }

    /// `plan.csv`: `run_id,point,repetition,seed,bed_key,<axis keys…>`.
    pub fn csv(&self) -> String {
        self.table().to_csv()
    }

    /// `sweep.json` of this plan run on `threads` threads from `started_unix`.
    pub fn record(
        &self,
        threads: usize,
        started_unix: u64,
        wall_time_s: Option<f64>,
    ) -> store::schema::SweepRecord {
        store::schema::SweepRecord {
            name: self.name.clone(),
            description: self.description.clone(),
            axes: self
                .axes
                .iter()
                .flat_map(|a| {
                    a.keys
                        .iter()
                        .enumerate()
                        .map(move |(k, key)| store::schema::SweepAxis {
                            key: key.clone(),
                            values: a.values.iter().map(|v| v[k].clone()).collect(),
                            zip_group: (a.keys.len() > 1).then(|| a.keys.clone()),
                        })
                })
                .collect(),
            points: self.points,
            repetitions: self.repetitions,
            runs: self.runs.len(),
            beds: self.beds(),
            base: self.base.clone(),
            provenance: self.provenance.clone(),
            crate_version: env!("CARGO_PKG_VERSION").into(),
            threads,
            started_unix,
            wall_time_s,
        }
    }

    /// Distinct settled beds of the plan.
    pub fn beds(&self) -> usize {
        let mut k: Vec<&str> = self
            .runs
            .iter()
            .filter_map(|r| r.bed_key.as_deref())
            .collect();
        k.sort();
        k.dedup();
        k.len()
    }
}

/// A value as plain text (strings unquoted).
pub fn value_text(v: &J) -> String {
    match v {
        J::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// Seed of repetition `k` (0-based): the k-th `u64` of ChaCha8 seeded with
/// the scenario seed.
pub fn repetition_seed(seed: u64, k: u32) -> u64 {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for _ in 0..k {
        rng.next_u64();
    }
    rng.next_u64()
}

/// Key of the settled bed of `p`: a hash of exactly what generation and
/// settling read (seed, box, gravity, bed, the bed generator, bead, wall,
/// contact, the settle's integrator, neighbor, settle, bodies, the runtime
/// guards and the sample interval).
/// `None` when the run cannot share a bed (it writes a trajectory).
pub fn bed_key(p: &Params) -> Option<String> {
    bed_identity(p).map(|k| store::short_hash(&k))
}

/// What [`bed_key`] hashes: a JSON object of exactly what generation and
/// settling read, each key named as in a scenario. Keys that only a
/// non-default choice adds (`profile`, `bed.generator`, `ball`,
/// `materials`, `pairs`) are absent otherwise, so the keys of beds that
/// make no such choice stay as they were.
pub fn bed_identity(p: &Params) -> Option<J> {
    // A trajectory records the settle too; a probe has no bed to settle.
    if p.output.trajectory_every.is_some() || p.probe.collision {
        return None;
    }
    let v = serde_json::to_value(p).ok()?;
    let m = v.as_object()?;
    let mut k = serde_json::Map::new();
    for key in [
        "seed", "box", "gravity", "bed", "bead", "wall", "contact", "neighbor", "settle", "bodies",
    ] {
        k.insert(key.into(), m.get(key).cloned().unwrap_or(J::Null));
    }
    // The integrator the settle runs with (its own, when set).
    k.insert(
        "integrator".into(),
        serde_json::json!({
            "scheme": p.settle.scheme.unwrap_or(p.integrator.scheme),
            "dt": p.settle.dt.unwrap_or(p.integrator.dt),
        }),
    );
    // The profile picks the settle's model (only a non-default one is
    // named, so the keys of default beds stay as they were).
    if !p.profile.is_default() {
        k.insert("profile".into(), J::String(p.profile.name().into()));
    }
    // The generator that made the bed, as it resolves (`bed.generator` or
    // the profile's; only a non-default one is named, as above), and not
    // as written: `bed.generator = "layers"` written out is the default's
    // bed, and shares its key.
    if let Some(J::Object(bed)) = k.get_mut("bed") {
        bed.remove("generator");
    }
    let generator = p.bed_generator();
    if generator != BedGenerator::Layers {
        k.insert("bed.generator".into(), J::String(generator.name().into()));
    }
    // The runtime guards also stop a settle.
    k.insert(
        "stop.max_overlap_ratio".into(),
        serde_json::to_value(p.stop.max_overlap_ratio).ok()?,
    );
    for (key, v) in [
        ("stop.max_energy_gain", p.stop.max_energy_gain),
        ("stop.max_dissipation", p.stop.max_dissipation),
        ("stop.max_energy_residual", p.stop.max_energy_residual),
    ] {
        k.insert(key.into(), serde_json::to_value(v).ok()?);
    }
    k.insert(
        "output.sample_every".into(),
        serde_json::to_value(p.output.sample_every).ok()?,
    );
    k.insert("ball.enabled".into(), J::Bool(p.ball.enabled));
    let settled_ball = p.bodies.iter().any(|b| b.material == Material::Ball);
    if settled_ball {
        k.insert("ball".into(), m.get("ball").cloned().unwrap_or(J::Null));
    }
    // The materials the settle's contacts read (the beads', the box's, and
    // a ball's that settles with them): a sweep of the ball's material
    // alone shares its beds. Only named when there are materials, so the
    // keys of other beds stay as they were.
    if !p.materials.is_empty() {
        let mut names = vec![&p.bed.material, &p.container.material];
        if settled_ball {
            names.push(&p.ball.material);
        }
        let used: BTreeMap<&str, J> = names
            .iter()
            .copied()
            .flatten()
            .filter_map(|n| {
                let v = serde_json::to_value(p.materials.get(n)?).ok()?;
                Some((n.as_str(), v))
            })
            .collect();
        // And the explicit values of the pairs among them ([pairs.a.b]),
        // named only where there are some.
        let mut given = BTreeMap::new();
        for a in used.keys() {
            for b in used.keys().filter(|b| a < *b) {
                if let Some(g) = p.pair_spec(a, b) {
                    given.insert(format!("{a}+{b}"), serde_json::to_value(g).ok()?);
                }
            }
        }
        k.insert("materials".into(), serde_json::to_value(used).ok()?);
        if !given.is_empty() {
            k.insert("pairs".into(), serde_json::to_value(given).ok()?);
        }
    }
    Some(J::Object(k))
}

struct Ctx<'a> {
    path: String,
    text: &'a str,
    root: Option<DeTable<'a>>,
}

impl Ctx<'_> {
    fn span_of(&self, key: &str) -> Option<Range<usize>> {
        let root = self.root.as_ref()?;
        let sweep = root.get("sweep")?;
        if let DeValue::Table(t) = sweep.get_ref() {
            if let Some(v) = t.get(key) {
                return Some(v.span());
            }
            if let Some(z) = t.get("zip")
                && let DeValue::Array(a) = z.get_ref()
            {
                for g in a {
                    if let DeValue::Table(gt) = g.get_ref()
                        && let Some(v) = gt.get(key)
                    {
                        return Some(v.span());
                    }
                }
            }
        }
        find_span(root, &format!("sweep.{key}")).or(Some(sweep.span()))
    }

    fn err(&self, key: &str, msg: String) -> ScenarioError {
        let span = self.span_of(key);
        let (line, col) = span.map_or((1, 1), |s| line_col(self.text, s.start));
        ScenarioError::Syntax {
            path: self.path.clone(),
            line,
            col,
            msg,
            snippet: self.text.lines().nth(line - 1).unwrap_or("").to_string(),
        }
    }

    fn place(&self, key: &str) -> String {
        match self.span_of(key) {
            Some(s) => {
                let (l, c) = line_col(self.text, s.start);
                format!("{}:{l}:{c}", self.path)
            }
            None => self.path.clone(),
        }
    }
}

fn num(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Integer(i) => Some(*i as f64),
        toml::Value::Float(f) => Some(*f),
        _ => None,
    }
}

fn to_json(v: &toml::Value) -> J {
    serde_json::to_value(v).unwrap_or(J::Null)
}

fn float(x: f64) -> J {
    serde_json::Number::from_f64(x).map_or(J::Null, J::Number)
}

/// The values of one axis spec.
fn axis_values(ctx: &Ctx, key: &str, v: &toml::Value) -> Result<Vec<J>, ScenarioError> {
    let vals: Vec<J> = match v {
        toml::Value::Array(a) => a.iter().map(to_json).collect(),
        toml::Value::Table(t) => {
            let spec = |name: &str| -> Result<(f64, f64, usize), ScenarioError> {
                let a = t
                    .get(name)
                    .and_then(|x| x.as_array())
                    .filter(|a| a.len() == 3);
                let bad = || {
                    ctx.err(
                        key,
                        format!("axis {key}: {name} must be [a, b, n] with numbers a, b and an integer n ≥ 1"),
                    )
                };
                let a = a.ok_or_else(bad)?;
                let (x, y) = (num(&a[0]).ok_or_else(bad)?, num(&a[1]).ok_or_else(bad)?);
                let n = a[2].as_integer().filter(|n| *n >= 0).ok_or_else(bad)? as usize;
                Ok((x, y, n))
            };
            if t.contains_key("linspace") {
                let (a, b, n) = spec("linspace")?;
                (0..n)
                    .map(|i| {
                        if i + 1 == n && n > 1 {
                            float(b)
                        } else if n == 1 {
                            float(a)
                        } else {
                            float(a + (b - a) * i as f64 / (n - 1) as f64)
                        }
                    })
                    .collect()
            } else if t.contains_key("logspace") {
                let (a, b, n) = spec("logspace")?;
                if !(a > 0.0 && b > 0.0) {
                    return Err(ctx.err(key, format!("axis {key}: logspace bounds must be > 0")));
                }
                let (la, lb) = (a.ln(), b.ln());
                (0..n)
                    .map(|i| {
                        if i == 0 {
                            float(a)
                        } else if i + 1 == n {
                            float(b)
                        } else {
                            float((la + (lb - la) * i as f64 / (n - 1) as f64).exp())
                        }
                    })
                    .collect()
            } else if t.contains_key("from") || t.contains_key("to") || t.contains_key("step") {
                let get = |n: &str| t.get(n).and_then(num);
                let (Some(from), Some(to), Some(step)) = (get("from"), get("to"), get("step"))
                else {
                    return Err(ctx.err(
                        key,
                        format!("axis {key}: a range needs numbers from, to and step"),
                    ));
                };
                if step.is_nan() || step <= 0.0 || !from.is_finite() || !to.is_finite() {
                    return Err(
                        ctx.err(key, format!("axis {key}: step must be > 0 (found {step})"))
                    );
                }
                let ints = ["from", "to", "step"]
                    .iter()
                    .all(|n| t.get(*n).is_some_and(|x| x.is_integer()));
                let n = ((to - from) / step + 1e-9).floor();
                if n < 0.0 {
                    Vec::new()
                } else {
                    (0..=(n as usize))
                        .map(|i| {
                            if ints {
                                J::from(from as i64 + i as i64 * step as i64)
                            } else {
                                float(from + step * i as f64)
                            }
                        })
                        .collect()
                }
            } else {
                return Err(ctx.err(
                    key,
                    format!(
                        "axis {key}: expected a list, {{ from, to, step }}, {{ linspace = [a, b, n] }} or {{ logspace = [a, b, n] }}"
                    ),
                ));
            }
        }
        other => {
            return Err(ctx.err(
                key,
                format!(
                    "axis {key}: expected a list of values or a range table, found {}",
                    other.type_str()
                ),
            ));
        }
    };
    if vals.is_empty() {
        return Err(ctx.err(
            key,
            format!("axis {key} is empty: give it at least one value"),
        ));
    }
    Ok(vals)
}

fn is_spec(t: &toml::Table) -> bool {
    ["from", "to", "step", "linspace", "logspace"]
        .iter()
        .any(|k| t.contains_key(*k))
}

/// `(key, spec)` pairs of a (possibly nested) sweep table.
fn collect(prefix: &str, t: &toml::Table, out: &mut Vec<(String, toml::Value)>) {
    for (k, v) in t {
        let key = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match v {
            toml::Value::Table(sub) if !is_spec(sub) => collect(&key, sub, out),
            other => out.push((key, other.clone())),
        }
    }
}

fn check_key(ctx: &Ctx, key: &str, leaves: &BTreeMap<String, J>) -> Result<(), ScenarioError> {
    if key == "profile" {
        return Err(ctx.err(
            key,
            "`profile` cannot be a sweep axis: it sets the defaults of other keys; \
             run one sweep per profile and set them side by side with `cannonball compare`"
                .into(),
        ));
    }
    if leaves.contains_key(key) {
        return Ok(());
    }
    let best = leaves
        .keys()
        .min_by_key(|k| crate::scenario::load::distance(key, k));
    let hint = match best {
        Some(b) if crate::scenario::load::distance(key, b) <= key.len() / 3 + 2 => {
            format!("; did you mean `{b}`?")
        }
        _ => String::new(),
    };
    Err(ctx.err(
        key,
        format!("unknown sweep axis `{key}`: not a parameter{hint}"),
    ))
}

/// The `[[sweep.extra]]` points: each gives a value for every axis key,
/// returned in the axes' key order.
pub fn extra_points(sc: &Scenario, axes: &[Axis]) -> Result<Vec<Vec<(String, J)>>, ScenarioError> {
    let ctx = Ctx {
        path: sc.path.display().to_string(),
        text: &sc.text,
        root: DeTable::parse(&sc.text).ok().map(|s| s.into_inner()),
    };
    let Some(extra) = sc.sweep.as_ref().and_then(|s| s.get("extra")) else {
        return Ok(Vec::new());
    };
    let tables = match extra {
        toml::Value::Array(a) => a.clone(),
        toml::Value::Table(t) => vec![toml::Value::Table(t.clone())],
        _ => return Err(ctx.err("extra", "sweep.extra must be [[sweep.extra]] tables".into())),
    };
    let keys: Vec<&String> = axes.iter().flat_map(|a| &a.keys).collect();
    let mut out = Vec::new();
    for (n, tv) in tables.iter().enumerate() {
        let toml::Value::Table(t) = tv else {
            return Err(ctx.err("extra", "sweep.extra must be [[sweep.extra]] tables".into()));
        };
        let mut specs = Vec::new();
        collect("", t, &mut specs);
        let mut point = Vec::new();
        for k in &keys {
            let Some((_, v)) = specs.iter().find(|(s, _)| s == *k) else {
                return Err(ctx.err(
                    "extra",
                    format!(
                        "extra point {n} gives no value for the axis {k}: every axis key needs one"
                    ),
                ));
            };
            let vals = axis_values(&ctx, k, &toml::Value::Array(vec![v.clone()]))?;
            point.push(((*k).clone(), vals[0].clone()));
        }
        if let Some((s, _)) = specs.iter().find(|(s, _)| !keys.contains(&s)) {
            return Err(ctx.err(
                "extra",
                format!("extra point {n} sets {s}, which is not a sweep axis"),
            ));
        }
        out.push(point);
    }
    Ok(out)
}

/// Parse the `[sweep]` table into axes.
pub fn axes(sc: &Scenario) -> Result<Vec<Axis>, ScenarioError> {
    let ctx = Ctx {
        path: sc.path.display().to_string(),
        text: &sc.text,
        root: DeTable::parse(&sc.text).ok().map(|s| s.into_inner()),
    };
    let Some(sweep) = &sc.sweep else {
        return Ok(Vec::new());
    };
    // Every key of the tree, and the scenario's own (its materials and the
    // names that pick them: `materials.glass.restitution` is an axis only
    // where the scenario has a glass).
    let mut leaves = flatten(&serde_json::to_value(Params::with_every_key()).unwrap_or_default());
    leaves.extend(flatten(
        &serde_json::to_value(&sc.params).unwrap_or_default(),
    ));
    let mut out = Vec::new();
    let mut t = sweep.clone();
    let zip = t.remove("zip");
    t.remove("extra");
    let mut specs = Vec::new();
    collect("", &t, &mut specs);
    for (key, v) in specs {
        check_key(&ctx, &key, &leaves)?;
        let vals = axis_values(&ctx, &key, &v)?;
        out.push(Axis {
            keys: vec![key],
            values: vals.into_iter().map(|x| vec![x]).collect(),
        });
    }
    if let Some(z) = zip {
        let groups = match z {
            toml::Value::Array(a) => a,
            toml::Value::Table(t) => vec![toml::Value::Table(t)],
            _ => return Err(ctx.err("zip", "sweep.zip must be [[sweep.zip]] tables".into())),
        };
        for g in groups {
            let toml::Value::Table(gt) = g else {
                return Err(ctx.err("zip", "sweep.zip must be [[sweep.zip]] tables".into()));
            };
            let mut specs = Vec::new();
            collect("", &gt, &mut specs);
            if specs.is_empty() {
                return Err(ctx.err("zip", "a [[sweep.zip]] group is empty".into()));
            }
            let mut keys = Vec::new();
            let mut cols = Vec::new();
            for (key, v) in specs {
                check_key(&ctx, &key, &leaves)?;
                cols.push(axis_values(&ctx, &key, &v)?);
                keys.push(key);
            }
            let n = cols[0].len();
            if let Some(k) = cols.iter().position(|c| c.len() != n) {
                return Err(ctx.err(
                    &keys[k],
                    format!(
                        "zipped axes must have the same length: {} has {n} values, {} has {}",
                        keys[0],
                        keys[k],
                        cols[k].len()
                    ),
                ));
            }
            out.push(Axis {
                keys,
                values: (0..n)
                    .map(|i| cols.iter().map(|c| c[i].clone()).collect())
                    .collect(),
            });
        }
    }
    let mut seen = std::collections::BTreeSet::new();
    for a in &out {
        for k in &a.keys {
            if !seen.insert(k.clone()) {
                return Err(ctx.err(k, format!("axis {k} is given twice")));
            }
        }
    }
    Ok(out)
}

/// Set the value at a dotted path of a JSON tree (integers stay integers).
fn set_path(root: &mut J, key: &str, v: &J) {
    let mut cur = root;
    for part in key.split('.') {
        cur = match cur {
            J::Object(m) => m.entry(part.to_string()).or_insert(J::Null),
            _ => return,
        };
    }
    let v = match (&*cur, v) {
        (J::Number(old), J::Number(new)) if (old.is_u64() || old.is_i64()) && new.is_f64() => {
            let f = new.as_f64().unwrap_or(f64::NAN);
            if f.fract() == 0.0 && f.abs() < 9e15 {
                J::from(f as i64)
            } else {
                v.clone()
            }
        }
        _ => v.clone(),
    };
    *cur = v;
}

/// Expand a scenario into its plan: every point × repetition, validated.
pub fn expand(sc: &Scenario) -> Result<Plan, ScenarioError> {
    let path = sc.path.display().to_string();
    let axes = axes(sc)?;
    let ctx = Ctx {
        path: path.clone(),
        text: &sc.text,
        root: DeTable::parse(&sc.text).ok().map(|s| s.into_inner()),
    };
    // A base value given on the command line or in the environment for a
    // key the sweep varies would be silently replaced by the axis values.
    for key in axes.iter().flat_map(|a| &a.keys) {
        if let Some((origin, raw)) = sc.overrides.get(key) {
            let place = if origin == "--set" {
                format!("--set {key}")
            } else {
                origin.clone()
            };
            return Err(ScenarioError::Invalid {
                place,
                key: key.clone(),
                value: raw.clone(),
                why: format!(
                    "{key} is a sweep axis ({}), so every run takes the axis values; \
                     drop the override or change the axis in the file",
                    ctx.place(key)
                ),
            });
        }
    }
    // Cartesian product, the first axis slowest.
    let mut points: Vec<Vec<(String, J)>> = vec![Vec::new()];
    for a in &axes {
        let mut next = Vec::with_capacity(points.len() * a.values.len());
        for p in &points {
            for vals in &a.values {
                let mut q = p.clone();
                for (k, v) in a.keys.iter().zip(vals) {
                    q.push((k.clone(), v.clone()));
                }
                next.push(q);
            }
        }
        points = next;
    }
    points.extend(extra_points(sc, &axes)?);
    let base_json = serde_json::to_value(&sc.params).expect("params serialize");
    let mut runs = Vec::new();
    for (i, point) in points.iter().enumerate() {
        let mut j = base_json.clone();
        for (k, v) in point {
            set_path(&mut j, k, v);
        }
        let params: Params = serde_json::from_value(j).map_err(|e| {
            let key = point.first().map_or("sweep", |(k, _)| k.as_str());
            let key = point
                .iter()
                .find(|(k, _)| e.to_string().contains(k.rsplit('.').next().unwrap_or(k)))
                .map_or(key, |(k, _)| k.as_str());
            ctx.err(key, format!("sweep point {i}: {e}"))
        })?;
        // A sweep may not vary a mass a material's density sets; the
        // point's masses follow its densities and diameters.
        if let Some((k, v)) = point.iter().find(|(k, _)| {
            crate::scenario::params::DENSITY_KEYS.contains(&k.as_str())
                && params.density_setting(k).is_some()
        }) {
            return Err(ScenarioError::Invalid {
                place: format!("{} (sweep axis {k}, point {i})", ctx.place(k)),
                key: k.clone(),
                value: v.to_string(),
                why: format!(
                    "is set by the density of material {:?}: sweep the material's density instead",
                    params.density_setting(k).unwrap_or_default()
                ),
            });
        }
        let mut params = params.with_material_densities();
        if let Err(why) = crate::engine::preflight::resolve_dt(&mut params) {
            let key = "integrator.dt_limit_fraction";
            let place = match point.iter().find(|(k, _)| k == key) {
                Some(_) => format!("{} (sweep axis {key}, point {i})", ctx.place(key)),
                None => ctx.place(key),
            };
            return Err(ScenarioError::Invalid {
                place,
                key: key.into(),
                value: format!("{:?}", params.integrator.dt_limit_fraction),
                why,
            });
        }
        if let Some(inv) = validate(&params).into_iter().next() {
            let axis = point
                .iter()
                .find(|(k, _)| *k == inv.key)
                .or(point.first())
                .map(|(k, _)| k.clone());
            let place = match &axis {
                Some(k) => format!("{} (sweep axis {k}, point {i})", ctx.place(k)),
                None => path.clone(),
            };
            return Err(ScenarioError::Invalid {
                place,
                key: inv.key,
                value: inv.value,
                why: inv.why,
            });
        }
        for k in 0..sc.repetitions {
            let mut p = params.clone();
            p.seed = repetition_seed(params.seed, k);
            runs.push(PlannedRun {
                run_id: store::run_id(&p),
                point: i,
                repetition: k,
                seed: p.seed,
                values: point.clone(),
                bed_key: bed_key(&p),
                params: p,
            });
        }
    }
    Ok(Plan {
        name: sc.params.name.clone(),
        description: sc.params.description.clone(),
        axes,
        points: points.len(),
        repetitions: sc.repetitions,
        runs,
        base: sc.params.clone(),
        provenance: sc.provenance.clone(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sc(text: &str) -> Result<Scenario, ScenarioError> {
        crate::scenario::load_str(text, std::path::Path::new("t.toml"), &[])
    }

    #[test]
    fn seeds_are_pinned() {
        // Golden values: changing the derivation changes every stored run.
        let s: Vec<u64> = (0..3).map(|k| repetition_seed(7, k)).collect();
        assert_eq!(s, GOLDEN_7);
        assert_ne!(repetition_seed(8, 0), repetition_seed(7, 0));
    }

    const GOLDEN_7: [u64; 3] = [
        2910824217569608635,
        3098856782162503994,
        12991601491111613745,
    ];

    #[test]
    fn range_and_spaces() {
        let s = sc("name='a'\n[sweep]\n\"bead.gamma\" = { from = 100, to = 300, step = 25 }\n")
            .unwrap();
        let a = axes(&s).unwrap();
        assert_eq!(a.len(), 1);
        let v: Vec<i64> = a[0].values.iter().map(|v| v[0].as_i64().unwrap()).collect();
        assert_eq!(v, vec![100, 125, 150, 175, 200, 225, 250, 275, 300]);
        let s = sc("name='a'\n[sweep]\n\"bead.mu\" = { linspace = [0.1, 0.5, 5] }\n\"bead.kn\" = { logspace = [1e4, 1e6, 3] }\n").unwrap();
        let a = axes(&s).unwrap();
        let kn: Vec<f64> = a[0].values.iter().map(|v| v[0].as_f64().unwrap()).collect();
        assert_eq!(kn.len(), 3);
        assert_eq!(kn[0], 1e4);
        assert!((kn[1] - 1e5).abs() < 1e-6);
        assert_eq!(kn[2], 1e6);
        let mu: Vec<f64> = a[1].values.iter().map(|v| v[0].as_f64().unwrap()).collect();
        assert_eq!(mu.len(), 5);
        assert_eq!(mu[4], 0.5);
        assert!((mu[1] - 0.2).abs() < 1e-15);
    }
}
