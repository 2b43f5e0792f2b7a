//! Impact laws (issue 12): a tiny version of `scenarios/uehara.toml` end
//! to end — settle, shots, the drag fit stored per run, the report's drag
//! table and Uehara's exponent table, the page in headless Chromium. The
//! fits themselves are tested against synthetic data with known answers in
//! the unit tests of `src/analysis/` (drag law within 2%, exponents inside
//! their intervals).

use std::path::PathBuf;

mod common;
use common::{cb, file_url, screenshot};

fn tmp(tag: &str) -> PathBuf {
    common::tmp_dir("impact", tag)
}

/// `scenarios/uehara.toml` cut down: 1600 beads in a 7 cm box, two
/// diameters and two densities zipped into three balls, two heights, one
/// repetition (6 runs, one bed).
const TINY: &str = r#"
name = "uehara-tiny"
seed = 12
[box]
side = 0.07
[bed]
count = 1600
d_lo = 0.0045
d_hi = 0.0055
mass_rule = "density"
density = 2500.0
[bead]
kn = 2e4
kt = 1e4
gamma = 0.6
mu = 0.5
[wall]
kn = 2e4
kt = 1e4
gamma = 0.85
mu = 0.5
[ball]
diameter = 0.02
mass = 0.008378
speed = 1.0
kn = 2e4
kt = 1e4
gamma = 0.85
mu = 0.5
wall_kn = 2e6
wall_kt = 1e6
gap = 0.006
[contact]
tangential = "coulomb"
[integrator]
scheme = "verlet"
dt = 1e-5
[settle]
min_time = 0.2
max_time = 0.4
ke_threshold = 1e-4
delta_threshold = 1e-5
[stop]
min_time = 0.1
max_time = 0.11
ke_threshold = 1e30
[output]
sample_every = 2e-4
[sweep]
"ball.speed" = [0.7, 1.2]
[[sweep.zip]]
"ball.diameter" = [0.02, 0.02, 0.025]
"ball.mass" = [0.008378, 0.016755, 0.016362]
"#;

#[test]
fn a_tiny_uehara_sweep_fits_both_laws_and_its_page_renders() {
    let d = tmp("tiny");
    std::fs::write(d.join("u.toml"), TINY).unwrap();
    let out = cb(&["sweep", "u.toml", "--root", "reports"], &d);
    assert!(out.status.success(), "{out:?}");
    let sweep = d.join("reports/uehara-tiny");
    // Every run stored its drag fit, from the series it stored.
    let mut fitted = 0;
    for e in std::fs::read_dir(sweep.join("runs")).unwrap() {
        let e = e.unwrap();
        if e.file_name().to_string_lossy().starts_with('.') {
            continue;
        }
        let meta: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(e.path().join("meta.json")).unwrap())
                .unwrap();
        let drag = &meta["drag"];
        assert!(drag.is_object(), "no drag fit in {}", e.path().display());
        if drag["status"] == "fitted" {
            fitted += 1;
            let (k, d1, r2) = (
                drag["k"].as_f64().unwrap(),
                drag["d1"].as_f64().unwrap(),
                drag["r2"].as_f64().unwrap(),
            );
            assert!(k.is_finite() && d1 > 0.0 && r2 <= 1.0, "{drag}");
            // The ball went in and stopped above the floor.
            let depth = drag["final_depth"].as_f64().unwrap();
            assert!(depth > 0.0 && depth < 0.05, "{drag}");
            // Its impact speed is the shot's speed plus the short fall.
            let v0 = drag["impact_speed"].as_f64().unwrap();
            assert!(v0 > 0.6 && v0 < 1.4, "{drag}");
        }
    }
    assert!(fitted >= 6, "{fitted} of 6 runs fitted");
    let html = std::fs::read_to_string(sweep.join("index.html")).unwrap();
    for needle in [
        "Drag law (Katsuragi",
        "fitted / runs",
        "Penetration depth scaling (Uehara",
        "exponent of",
        "effective μ",
        "<th>drag k [N/m]</th><th>drag d₁ [m]</th>",
        "fig/uehara.svg",
    ] {
        assert!(html.contains(needle), "no {needle:?} on the page");
    }
    // The figures: Uehara's log-log, k and d1 in the summaries, and the
    // fitted law over the measured depth of every point.
    let mut figs = vec![
        "fig/uehara.svg".to_string(),
        "fig/sum_drag_k_g0.svg".to_string(),
        "fig/sum_drag_d1_g0.svg".to_string(),
    ];
    figs.extend((0..6).map(|p| format!("fig/depth_p{p}.svg")));
    for f in &figs {
        assert!(html.contains(f.as_str()), "{f} not on the page");
        let svg = std::fs::read_to_string(sweep.join(f)).unwrap();
        roxmltree::Document::parse(&svg).unwrap_or_else(|e| panic!("{f}: {e}"));
        assert!(!svg.contains("No data"), "{f} has no data");
        if f.contains("depth_p") {
            assert!(
                svg.contains("fitted to each repetition"),
                "{f}: no fitted law"
            );
        }
    }
    // k and d1 per point in the summary table (polars, as every metric).
    let csv = std::fs::read_to_string(sweep.join("summary.csv")).unwrap();
    let head = csv.lines().next().unwrap();
    for c in ["drag_k_mean", "drag_d1_mean", "drag_k_count"] {
        assert!(
            head.split(',').any(|h| h == c),
            "summary.csv has no {c}: {head}"
        );
    }
    // The page in headless Chromium: not blank.
    let n = screenshot(
        &file_url(&sweep.join("index.html")),
        &d.join("page.png"),
        &d.join("profile"),
        None,
    );
    assert!(n > 20_000, "a blank page ({n} bytes)");
    let _ = std::fs::remove_dir_all(&d);
}
