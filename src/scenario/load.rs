//! Reading a scenario: the file, then `--set key=value`, then `CANNONBALL_…`
//! environment variables, layered over the built-in defaults with figment.
//! Every error names the file, the key and the line.

use std::collections::BTreeMap;
use std::ops::Range;
use std::path::{Path, PathBuf};

use figment::Figment;
use figment::providers::{Env, Serialized};
use serde::Deserialize;
use toml::de::{DeTable, DeValue};

use super::params::{DENSITY_KEYS, Params};
use super::validate::{Invalid, validate};

/// A loaded scenario: the resolved base parameters plus what the planner needs.
#[derive(Debug, Clone)]
pub struct Scenario {
    pub path: PathBuf,
    pub text: String,
    /// Base parameters, fully resolved (defaults ← file ← --set ← env).
    pub params: Params,
    /// `repetitions` (default 1).
    pub repetitions: u32,
    /// The raw `[sweep]` table, for the planner.
    pub sweep: Option<toml::Table>,
    /// Where each non-default value came from: dotted key → "file", "--set", "env CANNONBALL_…".
    pub provenance: BTreeMap<String, String>,
    /// Every key given on the command line or in the environment, whatever
    /// its value: dotted key → ("--set" or "env CANNONBALL_…", the value as
    /// written), from the layer that won.
    pub overrides: BTreeMap<String, (String, String)>,
}

/// An error in a scenario, with its place.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScenarioError {
    #[error("{path}: cannot read the scenario: {msg}")]
    Io { path: String, msg: String },
    #[error("{path}:{line}:{col}: {msg}\n  {line} | {snippet}")]
    Syntax {
        path: String,
        line: usize,
        col: usize,
        msg: String,
        snippet: String,
    },
    #[error("{origin}: {msg}")]
    Layer { origin: String, msg: String },
    #[error("{place}: {key} = {value} is invalid: {why}")]
    Invalid {
        place: String,
        key: String,
        value: String,
        why: String,
    },
}

/// The keys of the linear contact law (each pair's k_n, k_t, γ, μ), which
/// the Hertz law replaces by materials.
const LINEAR_KEYS: [&str; 16] = [
    "bead.kn",
    "bead.kt",
    "bead.gamma",
    "bead.mu",
    "wall.kn",
    "wall.kt",
    "wall.gamma",
    "wall.mu",
    "ball.kn",
    "ball.kt",
    "ball.gamma",
    "ball.mu",
    "ball.wall_kn",
    "ball.wall_kt",
    "ball.wall_gamma",
    "ball.wall_mu",
];

/// Line and column (1-based) of a byte offset.
pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let off = offset.min(text.len());
    let before = &text[..off];
    let line = before.matches('\n').count() + 1;
    let col = before.rfind('\n').map_or(off, |p| off - p - 1) + 1;
    (line, col)
}

fn syntax(path: &str, text: &str, span: Option<Range<usize>>, msg: &str) -> ScenarioError {
    let (line, col) = span.map_or((1, 1), |s| line_col(text, s.start));
    let snippet = text.lines().nth(line - 1).unwrap_or("").to_string();
    ScenarioError::Syntax {
        path: path.into(),
        line,
        col,
        msg: suggest(msg),
        snippet,
    }
}

/// Edit distance between a key written and a valid one, for "did you mean".
pub fn distance(a: &str, b: &str) -> usize {
    strsim::levenshtein(a, b)
}

/// Turn serde's "unknown field `x`, expected one of `a`, `b`" into a message
/// with the nearest valid key.
fn suggest(msg: &str) -> String {
    // serde: "unknown field `x`, expected one of `a`, `b`"; figment:
    // "unknown field: found `x`, expected `one of `a`, `b``".
    let Some(rest) = msg
        .strip_prefix("unknown field `")
        .or_else(|| msg.strip_prefix("unknown field: found `"))
    else {
        return msg.to_string();
    };
    let Some((bad, tail)) = rest.split_once('`') else {
        return msg.to_string();
    };
    let tail = tail.replace("`one of ", "one of `").replace("``", "`");
    let valid: Vec<&str> = tail.split('`').skip(1).step_by(2).collect();
    match valid.iter().min_by_key(|v| distance(bad, v)) {
        Some(best) if distance(bad, best) <= bad.len().max(2) / 2 + 1 => {
            format!(
                "unknown key `{bad}`; did you mean `{best}`? (valid: {})",
                valid.join(", ")
            )
        }
        _ => format!("unknown key `{bad}` (valid: {})", valid.join(", ")),
    }
}

/// Span of the value at a dotted key path, if the file sets it.
pub fn find_span(root: &DeTable<'_>, path: &str) -> Option<Range<usize>> {
    let mut table = root;
    let parts: Vec<&str> = path.split('.').collect();
    for (i, part) in parts.iter().enumerate() {
        let v = table.get(*part)?;
        if i + 1 == parts.len() {
            return Some(v.span());
        }
        match v.get_ref() {
            DeValue::Table(t) => table = t,
            _ => return Some(v.span()),
        }
    }
    None
}

/// Parse a `--set` value as TOML, falling back to a plain string.
pub fn parse_value(raw: &str) -> toml::Value {
    match toml::from_str::<toml::Table>(&format!("v = {raw}")) {
        Ok(mut t) => t.remove("v").unwrap_or(toml::Value::String(raw.into())),
        Err(_) => toml::Value::String(raw.into()),
    }
}

/// Split `key=value`.
pub fn split_set(arg: &str) -> Result<(String, toml::Value), ScenarioError> {
    let (k, v) = arg.split_once('=').ok_or_else(|| ScenarioError::Layer {
        origin: format!("--set {arg}"),
        msg: "expected key=value, e.g. --set bead.gamma=150".into(),
    })?;
    Ok((k.trim().to_string(), parse_value(v.trim())))
}

/// `TEST_…` after the `CANNONBALL_` prefix: the test suite's switches.
fn is_test_var(rest: &str) -> bool {
    rest.get(..5)
        .is_some_and(|p| p.eq_ignore_ascii_case("test_"))
}

/// Load and validate a scenario file with command-line overrides.
pub fn load(path: &Path, sets: &[String]) -> Result<Scenario, ScenarioError> {
    let p = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| ScenarioError::Io {
        path: p.clone(),
        msg: e.to_string(),
    })?;
    load_str(&text, path, sets)
}

/// [`load`] from text already read (`path` names it in messages and anchors
/// relative bed files).
pub fn load_str(text: &str, path: &Path, sets: &[String]) -> Result<Scenario, ScenarioError> {
    let p = path.display().to_string();
    let mut root = DeTable::parse(text).map_err(|e| syntax(&p, text, e.span(), e.message()))?;
    // Planner keys are not parameters.
    let table = root.get_mut();
    let sweep_raw = table.remove("sweep");
    let reps_raw = table.remove("repetitions");
    // Types and unknown keys, with the file's own spans.
    let file_params = Params::deserialize(toml::de::Deserializer::from(root.clone()))
        .map_err(|e| syntax(&p, text, e.span(), e.message()))?;
    let mut repetitions = match reps_raw.as_ref().map(|v| v.get_ref()) {
        None => 1,
        Some(DeValue::Integer(i)) => {
            let n: i64 = i.as_str().replace('_', "").parse().unwrap_or(0);
            if n < 1 || n > u32::MAX as i64 {
                let span = reps_raw.as_ref().map(|v| v.span());
                return Err(invalid(
                    &p,
                    text,
                    span,
                    "repetitions",
                    &n.to_string(),
                    "must be an integer ≥ 1",
                ));
            }
            n as u32
        }
        Some(_) => {
            let span = reps_raw.as_ref().map(|v| v.span());
            return Err(syntax(&p, text, span, "repetitions must be an integer ≥ 1"));
        }
    };
    let sweep = match &sweep_raw {
        None => None,
        Some(v) => {
            let full: toml::Table =
                toml::from_str(text).map_err(|e| syntax(&p, text, e.span(), e.message()))?;
            match full.get("sweep") {
                Some(toml::Value::Table(t)) => Some(t.clone()),
                _ => {
                    return Err(syntax(
                        &p,
                        text,
                        Some(v.span()),
                        "[sweep] must be a table of axes",
                    ));
                }
            }
        }
    };
    // Layering: defaults ← file ← --set ← environment.
    let mut fig = Figment::new()
        .merge(Serialized::defaults(Params::default()))
        .merge(Serialized::defaults(file_params).profile(figment::Profile::Default));
    let mut set_keys = Vec::new();
    let mut overrides = BTreeMap::new();
    for s in sets {
        let (k, v) = split_set(s)?;
        if k == "repetitions" {
            // A planner key, not a parameter: `--set repetitions=5` for the
            // larger version of a sweep.
            repetitions = match v {
                toml::Value::Integer(n) if (1..=u32::MAX as i64).contains(&n) => n as u32,
                _ => {
                    return Err(ScenarioError::Layer {
                        origin: format!("--set {s}"),
                        msg: "repetitions must be an integer ≥ 1".into(),
                    });
                }
            };
            let raw = s.split_once('=').map_or("", |x| x.1).trim().to_string();
            overrides.insert(k, ("--set".to_string(), raw));
            continue;
        }
        fig = fig.merge(Serialized::default(&k, v));
        let raw = s.split_once('=').map_or("", |x| x.1).trim().to_string();
        overrides.insert(k.clone(), ("--set".to_string(), raw));
        set_keys.push(k);
    }
    // `CANNONBALL_TEST_*` belongs to the test suite (`CANNONBALL_TEST_SLURM`),
    // not to the parameter tree.
    fig = fig.merge(
        Env::prefixed("CANNONBALL_")
            .filter(|k| !is_test_var(k.as_str()))
            .split("__"),
    );
    let mut params: Params = fig.extract().map_err(|e| {
        let key = e.path.join(".");
        let msg = suggest(&e.kind.to_string());
        // Name the layer the way the user wrote it.
        let name = e.metadata.as_ref().map(|m| m.name.to_string());
        let from_set = sets.iter().find(|s| {
            s.split('=')
                .next()
                .is_some_and(|k| k.trim() == key || key.starts_with(&format!("{}.", k.trim())))
        });
        let origin = match (from_set, name) {
            (Some(s), _) => format!("--set {s}"),
            (None, Some(n)) if n.contains("nvironment") => {
                format!(
                    "environment variable CANNONBALL_{}",
                    key.to_uppercase().replace('.', "__")
                )
            }
            (None, Some(n)) => format!("{n} (key {key})"),
            (None, None) => format!("configuration (key {key})"),
        };
        ScenarioError::Layer { origin, msg }
    })?;
    // The profile's own defaults (`Params::defaults_for`) replace the
    // built-in ones wherever no layer gave the key.
    let env_given: Vec<String> = std::env::vars()
        .filter_map(|(k, _)| {
            k.strip_prefix("CANNONBALL_")
                .filter(|r| !is_test_var(r))
                .map(|r| r.to_lowercase().replace("__", "."))
        })
        .collect();
    let given = |key: &str| {
        let under = |s: &String| key == s || key.starts_with(&format!("{s}."));
        find_span(root.get_ref(), key).is_some()
            || set_keys.iter().any(under)
            || env_given.iter().any(under)
    };
    let from_profile = apply_profile_defaults(&mut params, given);
    // Relative bed files are relative to the scenario's folder.
    if let Some(f) = &params.bed.file {
        let fp = Path::new(f);
        if fp.is_relative() {
            let base = path.parent().unwrap_or(Path::new("."));
            params.bed.file = Some(base.join(fp).display().to_string());
        }
    }
    // Provenance of every non-default leaf.
    let mut provenance = BTreeMap::new();
    let defaults = flatten(&serde_json::to_value(Params::default()).unwrap_or_default());
    let resolved = flatten(&serde_json::to_value(&params).unwrap_or_default());
    let env_prefix_keys: Vec<(String, String)> = std::env::vars()
        .filter_map(|(k, _)| {
            k.strip_prefix("CANNONBALL_")
                .filter(|r| !is_test_var(r))
                .map(|r| (r.to_lowercase().replace("__", "."), k.clone()))
        })
        .collect();
    for (k, var) in &env_prefix_keys {
        let raw = std::env::var(var).unwrap_or_default();
        overrides.insert(k.clone(), (format!("env {var}"), raw));
    }
    for (k, v) in &resolved {
        if defaults.get(k) == Some(v) {
            continue;
        }
        let from = if from_profile.contains(k) {
            format!("profile {}", params.profile.name())
        } else if let Some((_, var)) = env_prefix_keys
            .iter()
            .find(|(e, _)| k.starts_with(e.as_str()))
        {
            format!("env {var}")
        } else if set_keys.iter().any(|s| k.starts_with(s.as_str())) {
            "--set".to_string()
        } else {
            "file".to_string()
        };
        provenance.insert(k.clone(), from);
    }
    // The two styles of contact parameters are not mixed: under the Hertz
    // law a pair's stiffness, damping and friction come from its
    // materials, and a linear-law key given beside it is an error (its
    // value would be silently unused). A key at its built-in value is let
    // through: a run's resolved `config.toml` holds every key, and loads.
    // A key given beside what sets it: refused at its line, or at the
    // --set or environment variable that gave it.
    let refuse = |key: &str, why: &str| {
        let value = resolved.get(key).map_or(String::new(), |v| v.to_string());
        let span = find_span(root.get_ref(), key);
        if span.is_some() {
            return invalid(&p, text, span, key, &value, why);
        }
        let place = if set_keys.iter().any(|s| s == key) {
            format!("--set {key}")
        } else {
            format!(
                "environment variable CANNONBALL_{}",
                key.to_uppercase().replace('.', "__")
            )
        };
        ScenarioError::Invalid {
            place,
            key: key.to_string(),
            value,
            why: why.into(),
        }
    };
    if params.contact.normal == super::params::Normal::Hertz
        && let Some(key) = LINEAR_KEYS
            .iter()
            .find(|k| given(k) && resolved.get(**k) != defaults.get(**k))
    {
        return Err(refuse(
            key,
            "is a key of the linear law; under contact.normal = \"hertz\" each pair's stiffness, damping and friction come from [materials] (E, ν, e, μ) named by bed.material, ball.material and box.material: remove it",
        ));
    }
    // A material's density sets the masses of its bodies: a key it sets,
    // given a value of its own, is an error (at the value it sets it is
    // let through: a run's resolved config.toml loads back).
    let derived = params.clone().with_material_densities();
    let derived_leaves = flatten(&serde_json::to_value(&derived).unwrap_or_default());
    if let Some(key) = DENSITY_KEYS.iter().find(|k| {
        given(k)
            && params.density_setting(k).is_some()
            && resolved.get(**k) != derived_leaves.get(**k)
    }) {
        return Err(refuse(
            key,
            &format!(
                "is set by the density of material {:?} (the beads' mass rule and density, the ball's mass ρ π d³/6): remove it, or the material's density",
                params.density_setting(key).unwrap_or_default()
            ),
        ));
    }
    let params = derived;
    // Physical sense, with the place of the offending value.
    if let Some(Invalid { key, value, why }) = validate(&params).into_iter().next() {
        let place = match provenance.get(&key).map(String::as_str) {
            Some("--set") => format!("--set {key}"),
            Some(e) if e.starts_with("env") => e.to_string(),
            _ => {
                let span = find_span(root.get_ref(), &key);
                return Err(invalid(&p, text, span, &key, &value, &why));
            }
        };
        return Err(ScenarioError::Invalid {
            place,
            key,
            value,
            why,
        });
    }
    Ok(Scenario {
        path: path.to_path_buf(),
        text: text.to_string(),
        params,
        repetitions,
        sweep,
        provenance,
        overrides,
    })
}

/// Set every leaf where the defaults of `p.profile` differ from the
/// built-in ones to the profile's value, unless `given(key)` (a layer set
/// it). Returns the keys set.
fn apply_profile_defaults(p: &mut Params, given: impl Fn(&str) -> bool) -> Vec<String> {
    if p.profile.is_default() {
        return Vec::new();
    }
    let base = flatten(&serde_json::to_value(Params::default()).unwrap_or_default());
    let prof = flatten(&serde_json::to_value(Params::defaults_for(p.profile)).unwrap_or_default());
    let mut j = serde_json::to_value(&*p).unwrap_or_default();
    let mut set = Vec::new();
    for (k, v) in &prof {
        if base.get(k) == Some(v) || k == "profile" || given(k) {
            continue;
        }
        let mut at = &mut j;
        for part in k.split('.') {
            at = &mut at[part];
        }
        *at = v.clone();
        set.push(k.clone());
    }
    // Values of the same types as before: this cannot fail.
    *p = serde_json::from_value(j).expect("profile defaults deserialize");
    set
}

fn invalid(
    p: &str,
    text: &str,
    span: Option<Range<usize>>,
    key: &str,
    value: &str,
    why: &str,
) -> ScenarioError {
    let place = match span {
        Some(s) => {
            let (l, c) = line_col(text, s.start);
            format!("{p}:{l}:{c}")
        }
        None => format!("{p} (default value)"),
    };
    ScenarioError::Invalid {
        place,
        key: key.into(),
        value: value.into(),
        why: why.into(),
    }
}

/// Dotted leaf paths of a JSON value.
pub fn flatten(v: &serde_json::Value) -> BTreeMap<String, serde_json::Value> {
    fn go(prefix: &str, v: &serde_json::Value, out: &mut BTreeMap<String, serde_json::Value>) {
        match v {
            serde_json::Value::Object(m) => {
                for (k, x) in m {
                    let key = if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    go(&key, x, out);
                }
            }
            other => {
                out.insert(prefix.to_string(), other.clone());
            }
        }
    }
    let mut out = BTreeMap::new();
    go("", v, &mut out);
    out
}
