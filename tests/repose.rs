//! The angle of repose: a column settled in the box, its side walls taken
//! away (`box.release`), spreads on the floor into a heap whose angle the
//! run stores (`meta.json` `heap`, `analysis::heap`). What no closed form
//! gives, physics bounds: without friction nothing holds a slope, with
//! friction and rolling resistance the heap holds one; the heap is at rest
//! when the run ends; scenes with walls or a ball store no heap.

mod common;

use common::{cb, load_err, tmp_dir};

/// A column of 400 glass beads on a 3 cm footprint, Hertz–Mindlin with the
/// rolling couple, released after the settle. (Measured: with μ 0.6, μ_r
/// 0.3 on a floor of μ 1, μ_r 0.5 it stops at 18.3° ± 3.7 over 6 bins, 21
/// mm high; without friction it ends a single layer, no heap. At μ_r 0.1
/// on a floor of 0.2 it stood only 2.6 beads high, 6° over 4 bins: too
/// small a heap for a test.)
fn column(friction: f64, rolling: f64, floor_friction: f64, floor_rolling: f64) -> String {
    format!(
        r#"name = "column"
seed = 5
[box]
side = 0.03
release = true
material = "floor"
[bed]
count = 400
d_lo = 0.0045
d_hi = 0.0055
material = "glass"
[ball]
enabled = false
[materials.glass]
youngs_modulus = 5e7
poisson_ratio = 0.22
restitution = 0.5
friction = {friction}
rolling_friction = {rolling}
density = 2500.0
[materials.floor]
youngs_modulus = 5e7
poisson_ratio = 0.22
restitution = 0.5
friction = {floor_friction}
rolling_friction = {floor_rolling}
[contact]
normal = "hertz"
tangential = "mindlin"
rolling = "cdt"
[integrator]
scheme = "verlet"
dt = 5e-6
[settle]
min_time = 0.2
max_time = 0.6
ke_threshold = 1e-5
delta_threshold = 1e-6
[stop]
min_time = 0.4
max_time = 1.0
ke_threshold = 5e-5
delta_threshold = 0.0
[output]
sample_every = 1e-2
"#
    )
}

fn run(text: &str, tag: &str) -> serde_json::Value {
    let dir = tmp_dir("repose", tag);
    std::fs::write(dir.join("s.toml"), text).unwrap();
    let out = cb(&["run", "s.toml", "--out", "o", "-j", "1"], &dir);
    let meta = std::fs::read_to_string(dir.join("o/meta.json")).unwrap_or_else(|_| {
        panic!(
            "{tag}: no meta.json; exit {:?}\n{}",
            out.status.code(),
            String::from_utf8_lossy(&out.stderr)
        )
    });
    serde_json::from_str(&meta).unwrap()
}

#[test]
fn friction_holds_a_slope_that_a_frictionless_heap_cannot() {
    let rough = run(&column(0.6, 0.3, 1.0, 0.5), "rough");
    let heap = &rough["heap"];
    let angle = heap["angle_deg"]
        .as_f64()
        .unwrap_or_else(|| panic!("{rough}"));
    let (h, d) = (heap["height"].as_f64().unwrap(), 0.005);
    // A heap, several beads high, at rest at the end.
    assert_eq!(rough["status"], "done", "{rough}");
    assert!(h > 2.0 * d, "height {h}");
    assert!(angle > 10.0 && angle < 45.0, "rough: {heap}");
    assert!(heap["bins"].as_u64().unwrap() >= 3, "{heap}");
    // Nothing holds a slope without friction: the column spreads towards a
    // single layer (no heap to fit), and what is left of a slope when the
    // run ends is far below the rough heap's.
    let smooth = run(&column(0.0, 0.0, 0.0, 0.0), "smooth");
    let flat = smooth["heap"]["angle_deg"].as_f64().unwrap_or(0.0);
    assert!(
        flat < 0.5 * angle,
        "smooth {flat}° against rough {angle}°: {smooth}"
    );
}

#[test]
fn only_a_released_column_without_a_ball_stores_a_heap() {
    // quick.toml's scene: walls and a ball.
    let dir = tmp_dir("repose", "quick");
    let q = concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/quick.toml");
    let out = cb(&["run", q, "--out", "o", "-j", "1"], &dir);
    assert_eq!(out.status.code(), Some(0), "{out:?}");
    let meta = std::fs::read_to_string(dir.join("o/meta.json")).unwrap();
    assert!(!meta.contains("\"heap\""), "{meta}");
}

#[test]
fn release_needs_the_walls_it_takes_away() {
    let e = load_err("[box]\nwalls = false\nrelease = true\n", &[]);
    assert!(
        e.contains("s.toml:3:") && e.contains("box.release") && e.contains("box.walls"),
        "{e}"
    );
}
