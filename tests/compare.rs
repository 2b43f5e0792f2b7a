//! `cannonball compare A B`: one tiny sweep run under each profile, set side
//! by side; the page, its SVGs, its numbers against the stored series, and
//! the page in headless Chromium.

use std::path::{Path, PathBuf};

mod common;
use common::{bin, file_url, require_chromium, screenshot, table_row};

use cannonball::report::compare::{self, KE_AT};
use cannonball::store::read_parquet;

fn tmp(tag: &str) -> common::Scratch {
    common::tmp_dir("compare", tag)
}

/// A tiny scene, two values of bead.gamma, two repetitions. Both sides
/// take the `layers` bed: on the study's (the profile's default) one of the
/// four study-code runs here escapes, and the sweep then fails; this file
/// tests the page, not the bed.
fn scenario(name: &str, profile: &str, axis: &str) -> String {
    format!(
        r#"name = "{name}"
description = "tiny, {profile}"
profile = "{profile}"
seed = 11
repetitions = 2
[sweep]
{axis}
[box]
side = 0.12
[bed]
count = 60
generator = "layers"
[ball]
diameter = 0.05
mass = 0.5
gap = 0.02
[settle]
min_time = 0.02
max_time = 0.05
[stop]
min_time = 0.02
max_time = 0.2
window_steps = 200
"#
    )
}

const GAMMA: &str = "\"bead.gamma\" = [100, 200]";

/// Run the sweep into `root`; its folder.
fn sweep(root: &Path, name: &str, profile: &str, axis: &str) -> PathBuf {
    let file = root.join(format!("{name}.toml"));
    std::fs::write(&file, scenario(name, profile, axis)).unwrap();
    let out = bin()
        .args(["sweep", "--allow-unstable", "-j", "2", "--root"])
        .arg(root)
        .arg(&file)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "sweep {name}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    root.join(name)
}

fn referenced(html: &str) -> Vec<String> {
    html.split("src=\"")
        .skip(1)
        .map(|s| s.split('"').next().unwrap().to_string())
        .collect()
}

/// A point's runs' `obs` at the shot sample nearest `t`, read straight
/// from the runs' series.parquet (not through the report).
fn values_at(dir: &Path, gamma: &str, obs: &str, t: f64) -> Vec<f64> {
    let plan = std::fs::read_to_string(dir.join("plan.csv")).unwrap();
    let mut head = plan.lines().next().unwrap().split(',');
    let col = head
        .position(|c| c.trim_matches('"') == "bead.gamma")
        .unwrap();
    let mut vals = Vec::new();
    for line in plan.lines().skip(1) {
        let f: Vec<&str> = line.split(',').map(|c| c.trim_matches('"')).collect();
        if f[col] != gamma {
            continue;
        }
        let df = read_parquet(&dir.join("runs").join(f[0]).join("series.parquet")).unwrap();
        let phase = df.column("phase").unwrap().str().unwrap().clone();
        let ts = df.column("t").unwrap().f64().unwrap().clone();
        let ys = df.column(obs).unwrap().f64().unwrap().clone();
        let best = (0..df.height())
            .filter(|&i| phase.get(i) == Some("shot"))
            .min_by(|&a, &b| {
                (ts.get(a).unwrap() - t)
                    .abs()
                    .total_cmp(&(ts.get(b).unwrap() - t).abs())
            })
            .unwrap();
        vals.push(ys.get(best).unwrap());
    }
    assert_eq!(vals.len(), 2, "two repetitions of gamma {gamma}");
    vals
}

#[test]
fn compare_sets_both_profiles_side_by_side() {
    let root = tmp("both");
    let a = sweep(&root, "tiny-study", "study-code", GAMMA);
    let b = sweep(&root, "tiny-default", "default", GAMMA);
    let out = root.join("cmp");
    let o = bin()
        .arg("compare")
        .arg(&a)
        .arg(&b)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let page = out.join("index.html");
    assert_eq!(
        String::from_utf8_lossy(&o.stdout).trim(),
        page.display().to_string()
    );
    let html = std::fs::read_to_string(&page).unwrap();
    assert!(!html.contains("://"), "no network, no absolute links");
    let (la, lb) = ("tiny-study (study-code)", "tiny-default (default)");
    assert!(html.contains(la) && html.contains(lb));
    // Every figure exists, parses, and has data.
    let files = referenced(&html);
    for want in [
        "fig/ke_overlay.svg",
        "fig/speed_overlay.svg",
        "fig/ke_p0.svg",
        "fig/ke_p1.svg",
        "fig/sum_ke_early.svg",
        "fig/sum_tstab.svg",
    ] {
        assert!(files.iter().any(|f| f == want), "{want} on the page");
    }
    for f in &files {
        let svg = std::fs::read_to_string(out.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
        let doc = roxmltree::Document::parse(&svg).unwrap_or_else(|e| panic!("{f}: {e}"));
        assert_eq!(doc.root_element().tag_name().name(), "svg");
        // The tiny runs end at 0.2 s with the bed still moving: nothing at
        // 0.6 s and no settled bed; every other figure has data.
        let late = f.ends_with("sum_ke_late.svg") || f.ends_with("sum_settled.svg");
        assert_eq!(svg.contains("No data"), late, "{f}: data or not");
    }
    // The overlay draws both sides: the two line styles in the legend, a
    // curve per swept value and side (dashed curves are many short lines).
    let ov = std::fs::read_to_string(out.join("fig/ke_overlay.svg")).unwrap();
    let doc = roxmltree::Document::parse(&ov).unwrap();
    let texts: Vec<&str> = doc
        .descendants()
        .filter_map(|n| n.text())
        .map(str::trim)
        .collect();
    for want in [
        format!("solid: {la}"),
        format!("dashed: {lb}"),
        "100".into(),
        "200".into(),
    ] {
        assert!(texts.contains(&want.as_str()), "legend has {want:?}");
    }
    // In the first swept value's colour: A's solid curve is one polyline
    // per panel (and its legend sample), B's dashed curve many short ones.
    let first = doc
        .descendants()
        .filter(|n| n.has_tag_name("polyline") && n.attribute("stroke") == Some("#1F77B4"))
        .count();
    assert!(
        first > 2 * 10,
        "A solid and B dashed drawn: {first} polylines"
    );
    // The per-point figures name both sides.
    let p0 = std::fs::read_to_string(out.join("fig/ke_p0.svg")).unwrap();
    assert!(p0.contains(la) && p0.contains(lb));
    // The side-by-side table: per swept value one row, its cells
    // [value, n A, n B, KE A, KE B, …]; both sides' KE at 0.01 s in their
    // own cells, mean ± sample std of the stored series' values, n the two
    // repetitions.
    for gamma in ["100", "200"] {
        let row = table_row(&html, "id=\"results\"", gamma);
        assert_eq!(row.len(), 1 + 2 * 7, "{row:?}");
        assert_eq!((row[1].as_str(), row[2].as_str()), ("2", "2"), "{row:?}");
        for (dir, cell) in [(&a, &row[3]), (&b, &row[4])] {
            let v = values_at(dir, gamma, "kinetic_energy", KE_AT);
            let m = (v[0] + v[1]) / 2.0;
            let sd = ((v[0] - m).powi(2) + (v[1] - m).powi(2)).sqrt();
            assert!(m > 0.0 && sd > 0.0, "{v:?}");
            assert_eq!(
                cell,
                &format!("{m:.1} ± {sd:.1}"),
                "{} γ = {gamma}: {row:?}",
                dir.display()
            );
        }
    }
    // The base parameters that differ: the profile and its defaults.
    for k in ["<code>profile</code>", "<code>integrator.dt</code>"] {
        assert!(html.contains(k), "{k} listed as differing");
    }
    // Headless Chromium draws it (not blank).
    require_chromium();
    let profile = root.join("chromium-profile");
    let blank = root.join("blank.html");
    std::fs::write(&blank, "<!DOCTYPE html><html><body></body></html>").unwrap();
    let n_blank = screenshot(&file_url(&blank), &root.join("blank.png"), &profile, None);
    let n_page = screenshot(&file_url(&page), &root.join("page.png"), &profile, None);
    assert!(
        n_page > 10 * n_blank.max(1000),
        "page {n_page} bytes, blank {n_blank}"
    );
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn compare_refuses_sweeps_of_different_keys_and_writes_nothing() {
    let root = tmp("keys");
    let a = sweep(&root, "tiny-gamma", "study-code", GAMMA);
    let b = sweep(&root, "tiny-angle", "default", "\"ball.angle\" = [80, 90]");
    let out = root.join("cmp");
    let e = match compare::build_compare(&a, &b, &out) {
        Ok(_) => panic!("compare of different keys"),
        Err(e) => e.to_string(),
    };
    assert!(
        e.contains("bead.gamma") && e.contains("ball.angle") && e.contains("tiny-angle"),
        "{e}"
    );
    assert!(!out.exists(), "nothing written");
    let _ = std::fs::remove_dir_all(&root);
}
