//! Helpers shared by the integration tests.
#![allow(dead_code)]

use cannonball::engine::world::{Model, World};
use cannonball::engine::{BodyInit, V3};
use cannonball::scenario::Params;
use cannonball::scenario::params::{BodySpec, Material, Scheme};

/// A small deterministic generator of numbers uniform in [-0.5, 0.5)
/// (a 64-bit linear congruential step, the top 53 bits), from `seed`.
pub fn centred_rng(mut seed: u64) -> impl FnMut() -> f64 {
    move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    }
}

/// Parameters of a bare scene: no gravity, no box, no ball, no settle.
pub fn bare() -> Params {
    let mut p = Params::default();
    p.gravity.vector = [0.0; 3];
    p.container.walls = false;
    p.container.floor = false;
    p.ball.enabled = false;
    p.settle.enabled = false;
    p.bed.count = 0;
    p
}

pub fn bead(id: u32, pos: [f64; 3], vel: [f64; 3], d: f64, m: f64) -> BodyInit {
    BodyInit {
        id,
        pos: V3::from(pos),
        vel: V3::from(vel),
        omega: V3::zeros(),
        radius: 0.5 * d,
        mass: m,
        material: Material::Bead,
    }
}

/// A bead of a scenario's `bodies` list (diameter `d`, mass `m`).
pub fn bead_spec(pos: [f64; 3], vel: [f64; 3], d: f64, m: f64) -> BodySpec {
    BodySpec {
        pos,
        vel,
        diameter: d,
        mass: m,
        material: Material::Bead,
    }
}

pub fn ball(id: u32, pos: [f64; 3], vel: [f64; 3], d: f64, m: f64) -> BodyInit {
    BodyInit {
        material: Material::Ball,
        ..bead(id, pos, vel, d, m)
    }
}

pub fn world(p: &Params, bodies: &[BodyInit]) -> World {
    World::new(Model::from_params(p), bodies)
}

/// All bodies' momentum.
pub fn momentum(w: &World) -> V3 {
    let mut m = V3::zeros();
    for b in [&w.beads, &w.large] {
        for i in 0..b.len() {
            m += b.v[i] * b.mass[i];
        }
    }
    m
}

/// Step through one collision. Returns (steps with geometric overlap, steps
/// with a non-zero force): they differ for clamped contacts, whose force
/// vanishes before the overlap does.
pub fn collide(w: &mut World, max_steps: usize) -> (usize, usize) {
    let (mut overlap, mut force) = (0usize, 0usize);
    let mut started = false;
    for _ in 0..max_steps {
        w.step();
        let c = w.observe(None).contacts;
        if c > 0 {
            started = true;
            overlap += 1;
            if w.beads.a.iter().any(|a| a.norm() > 0.0) {
                force += 1;
            }
        } else if started {
            return (overlap, force);
        }
    }
    panic!("collision did not finish in {max_steps} steps");
}

/// Every integrator scheme: the closed-form tests run for each.
pub fn schemes() -> [Scheme; 4] {
    Scheme::ALL
}

pub fn rel(a: f64, b: f64) -> f64 {
    ((a - b) / b).abs()
}

/// Why a test that needs Chromium cannot run.
pub const NO_CHROMIUM: &str =
    "chromium is not installed: run `apt-get install chromium` (CI does it in .ci/install)";

/// Panic (never skip) when Chromium is not there: the report tests need it.
pub fn require_chromium() {
    if std::process::Command::new("chromium")
        .arg("--version")
        .output()
        .is_err()
    {
        panic!("{NO_CHROMIUM}");
    }
}

/// Screenshot `url` (1200 × 2000) with headless Chromium into `png`, with
/// its profile in `profile`; `virtual_ms`: let that much virtual time pass
/// first. Returns the screenshot's size in bytes.
pub fn screenshot(
    url: &str,
    png: &std::path::Path,
    profile: &std::path::Path,
    virtual_ms: Option<u32>,
) -> u64 {
    let out = std::process::Command::new("chromium")
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--no-first-run",
            "--hide-scrollbars",
            "--window-size=1200,2000",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg(format!("--screenshot={}", png.display()))
        .args(virtual_ms.map(|ms| format!("--virtual-time-budget={ms}")))
        .arg(url)
        .output()
        .expect(NO_CHROMIUM);
    assert!(
        png.exists(),
        "chromium wrote no screenshot: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    std::fs::metadata(png).unwrap().len()
}

/// The `file://` address of a file that exists.
pub fn file_url(p: &std::path::Path) -> String {
    format!("file://{}", p.canonicalize().unwrap().display())
}

/// A fresh, empty folder in the system's temp dir for one test,
/// `cannonball-<suite>-<tag>-<random>`, removed when the test ends, passed
/// or failed (a `tempfile::TempDir`; with `CANNONBALL_KEEP_TMP=1` a failed
/// test's folder is kept, and its path printed, to look into).
pub fn tmp_dir(suite: &str, tag: &str) -> Scratch {
    let dir = tempfile::Builder::new()
        .prefix(&format!("cannonball-{suite}-{tag}-"))
        .tempdir()
        .expect("makes a scratch folder in the temp dir");
    Scratch(Some(dir))
}

/// A test's scratch folder: a path (it derefs to one) that removes itself.
pub struct Scratch(Option<tempfile::TempDir>);

impl std::ops::Deref for Scratch {
    type Target = std::path::Path;
    fn deref(&self) -> &std::path::Path {
        self.0.as_ref().expect("present until dropped").path()
    }
}

impl AsRef<std::path::Path> for Scratch {
    fn as_ref(&self) -> &std::path::Path {
        self
    }
}

impl AsRef<std::ffi::OsStr> for Scratch {
    fn as_ref(&self) -> &std::ffi::OsStr {
        self.as_os_str()
    }
}

impl Scratch {
    /// The folder, no longer removed when this goes: for a test that
    /// cleans up after itself (and leaves the folder when it fails).
    pub fn keep(mut self) -> std::path::PathBuf {
        self.0.take().expect("present until dropped").keep()
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let keep =
            std::thread::panicking() && std::env::var("CANNONBALL_KEEP_TMP").as_deref() == Ok("1");
        if let (true, Some(d)) = (keep, self.0.take()) {
            eprintln!("kept the failed test's folder {}", d.keep().display());
        }
    }
}

/// The `cannonball` binary of this build.
pub fn bin() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_cannonball"))
}

/// `cannonball <args>` run in `dir`: its output.
pub fn cb(args: &[&str], dir: &std::path::Path) -> std::process::Output {
    bin()
        .args(args)
        .current_dir(dir)
        .output()
        .expect("runs the binary")
}

/// The cells of the first table row of `html`, after the first `after`,
/// whose first cell is exactly `first` (`<tr><td>first</td>…`): the text
/// of every `<td>` (or `<th>`), the first included. Panics when none is.
pub fn table_row(html: &str, after: &str, first: &str) -> Vec<String> {
    let from = html
        .find(after)
        .unwrap_or_else(|| panic!("no {after:?} on the page"));
    let html = &html[from..];
    let head = format!("<tr><td>{first}</td>");
    let start = html
        .find(&head)
        .unwrap_or_else(|| panic!("no row {first:?} after {after:?}"));
    let row = &html[start + "<tr>".len()..];
    let row = &row[..row.find("</tr>").expect("the row ends")];
    row.split("</td>")
        .map(str::trim)
        .filter(|c| !c.is_empty())
        .map(|c| {
            let c = c.trim_start_matches("<td>");
            c.trim_start_matches("<th>").to_string()
        })
        .collect()
}

/// The samples of a whole run of `p` (bed generated) on a pool of
/// `threads` threads: the bit-identity tests compare these.
pub fn series(p: &Params, threads: usize) -> Vec<cannonball::engine::Sample> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut c = cannonball::engine::run::Collect::default();
        cannonball::engine::simulate(p, None, &mut c).unwrap();
        c.samples
    })
}

/// The edge in (lo, hi) where `bad` turns true, bisected until the bracket
/// is no wider than `width(lo)` (`bad(hi)` must hold): the measured
/// stability limits' search. Returns (last good, first bad).
pub fn bisect_bad(
    mut lo: f64,
    mut hi: f64,
    width: impl Fn(f64) -> f64,
    bad: impl Fn(f64) -> bool,
) -> (f64, f64) {
    while hi - lo > width(lo) {
        let mid = 0.5 * (lo + hi);
        if bad(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    (lo, hi)
}

/// The error of loading scenario `text` (as `s.toml`) with `sets`
/// (`key=value`); panics if it loads.
pub fn load_err(text: &str, sets: &[&str]) -> String {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    match cannonball::scenario::load_str(text, std::path::Path::new("s.toml"), &sets) {
        Ok(_) => panic!("loaded:\n{text}"),
        Err(e) => e.to_string(),
    }
}
