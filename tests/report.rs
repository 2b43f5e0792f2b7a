//! The report: aggregation, figures, page, failures, Chromium, speed.

use std::path::{Path, PathBuf};
use std::time::Instant;

use cannonball::engine::{BodyInit, V3};
use cannonball::report::{self, data};
use cannonball::scenario::params::Material;
use cannonball::store::{write_parquet, xyz::to_xyz};
use polars::prelude::*;

const SIDE: f64 = 0.2;
/// Shot duration of the full-length repetitions [s].
const T_END: f64 = 0.1;

fn tmp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!(
        "cannonball-report-{tag}-{}-{}",
        std::process::id(),
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_nanos()
    ));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn gamma(point: usize) -> f64 {
    100.0 + 25.0 * point as f64
}

/// Shot samples of repetition `rep`: the last repetition stops early.
fn shot_len(rep: usize, reps: usize, n: usize) -> usize {
    if rep + 1 == reps && reps > 1 {
        n / 2
    } else {
        n
    }
}

/// kinetic_energy = a + b (T − t) with a = 1 + point, b = rep + 1.
fn ke(point: usize, rep: usize, t: f64) -> f64 {
    (1 + point) as f64 + (rep + 1) as f64 * (T_END - t)
}

fn series(point: usize, rep: usize, n: usize) -> DataFrame {
    let settle = 5;
    let mut phase = Vec::new();
    let mut t = Vec::new();
    let mut k = Vec::new();
    let mut speed: Vec<Option<f64>> = Vec::new();
    let mut depth: Vec<Option<f64>> = Vec::new();
    for i in 0..settle {
        phase.push("settle");
        t.push(i as f64 * 1e-3);
        k.push(99.0); // must not leak into the shot statistics
        speed.push(None);
        depth.push(None);
    }
    for i in 0..n {
        // A little float noise on t: alignment rounds to the sample index.
        let ti = i as f64 * 1e-3 + if i % 2 == 0 { 1e-12 } else { -1e-12 };
        phase.push("shot");
        t.push(ti);
        k.push(ke(point, rep, ti));
        speed.push(Some(10.0 - rep as f64 - ti));
        depth.push(Some(0.01 * (rep + 1) as f64 * ti));
    }
    let h = phase.len();
    let zeros = vec![0.0f64; h];
    let overlap: Vec<f64> = (0..h)
        .map(|i| 0.001 * (rep + 1) as f64 + 1e-6 * i as f64)
        .collect();
    DataFrame::new(
        h,
        vec![
            Column::new("phase".into(), phase),
            Column::new("t".into(), t),
            Column::new("kinetic_energy".into(), k),
            Column::new("potential_energy".into(), zeros.clone()),
            Column::new("elastic_energy".into(), zeros),
            Column::new("max_overlap_ratio".into(), overlap),
            Column::new("contacts".into(), vec![3u64; h]),
            Column::new("ball_speed".into(), speed),
            Column::new("ball_z".into(), depth.clone()),
            Column::new("ball_depth".into(), depth),
        ],
    )
    .unwrap()
}

fn body(id: u32, p: [f64; 3], r: f64, m: Material) -> BodyInit {
    BodyInit {
        id,
        pos: V3::from(p),
        vel: V3::zeros(),
        omega: V3::zeros(),
        radius: r,
        mass: 1.0,
        material: m,
    }
}

fn beds() -> (String, String) {
    let mut before = Vec::new();
    let mut id = 0;
    for ix in 0..4 {
        for iy in 0..20 {
            for iz in 0..6 {
                before.push(body(
                    id,
                    [
                        0.07 + 0.02 * ix as f64,
                        0.005 + 0.01 * iy as f64,
                        0.005 + 0.01 * iz as f64,
                    ],
                    0.005,
                    Material::Bead,
                ));
                id += 1;
            }
        }
    }
    let mut after = before.clone();
    for b in &mut after {
        let dy = b.pos.y - 0.1;
        if dy.abs() < 0.03 && b.pos.z > 0.03 {
            b.pos.z -= 0.01;
            b.pos.y += dy.signum() * 0.005;
        }
    }
    after.push(body(id, [0.1, 0.1, 0.045], 0.02, Material::Ball));
    (to_xyz(&before, SIDE, 0.0), to_xyz(&after, SIDE, T_END))
}

/// A sweep folder over bead.gamma with `points × reps` runs, `n` shot samples
/// each; `failed`: one more run that failed (meta.json, no series) and one
/// listed in the plan without a folder.
fn make_sweep(tag: &str, points: usize, reps: usize, n: usize, failed: bool) -> PathBuf {
    let dir = tmp_dir(tag).join("gamma");
    std::fs::create_dir_all(dir.join("runs")).unwrap();
    // The layout `cannonball sweep` writes: bed_key is not an axis.
    let mut plan = String::from("run_id,point,repetition,seed,bed_key,bead.gamma\n");
    let (bed, fin) = beds();
    for p in 0..points {
        for r in 0..reps {
            let id = format!("r{p}x{r}");
            plan.push_str(&format!("{id},{p},{r},{},bed{p}{r},{}\n", 1 + r, gamma(p)));
            let rd = dir.join("runs").join(&id);
            std::fs::create_dir_all(&rd).unwrap();
            let len = shot_len(r, reps, n);
            let t_stop = (len - 1) as f64 * 1e-3;
            let meta = serde_json::json!({
                "run_id": id, "name": "gamma", "status": "done", "stop_reason": "stagnant",
                "detail": "", "settled": true, "seed": 1 + r, "bodies": 481, "steps": 1000,
                "particle_steps": 481000, "wall_time_s": 1.5, "particle_steps_per_second": 1e6,
                "threads": 1, "model": "paper", "crate_version": "0.1.0", "created_unix": 1_800_000_000u64,
                "settle": {"phase": "settle", "reason": "settled", "time": 0.004, "steps": 400, "detail": ""},
                "shot": {"phase": "shot", "reason": "stagnant", "time": t_stop, "steps": len * 100, "detail": ""},
            });
            std::fs::write(rd.join("meta.json"), meta.to_string()).unwrap();
            write_parquet(&rd.join("series.parquet"), &mut series(p, r, len)).unwrap();
            if r == 0 {
                std::fs::write(rd.join("bed.xyz"), &bed).unwrap();
                std::fs::write(rd.join("final.xyz"), &fin).unwrap();
            }
        }
    }
    if failed {
        plan.push_str(&format!("zzfailed,0,{reps},99,bedf,{}\n", gamma(0)));
        plan.push_str(&format!("zzmissing,1,{reps},98,bedm,{}\n", gamma(1)));
        let rd = dir.join("runs").join("zzfailed");
        std::fs::create_dir_all(&rd).unwrap();
        let meta = serde_json::json!({
            "run_id": "zzfailed", "name": "gamma", "status": "failed", "stop_reason": null,
            "detail": "bed generation failed: boom", "settle": null, "settled": null, "shot": null,
            "seed": 99, "bodies": 0, "steps": 0, "particle_steps": 0, "wall_time_s": 0.1,
            "particle_steps_per_second": 0.0, "threads": 1, "model": "paper",
            "crate_version": "0.1.0", "created_unix": 1_800_000_000u64,
        });
        std::fs::write(rd.join("meta.json"), meta.to_string()).unwrap();
    }
    std::fs::write(dir.join("plan.csv"), plan).unwrap();
    let values: Vec<f64> = (0..points).map(gamma).collect();
    let sweep = serde_json::json!({
        "name": "gamma",
        "description": "Bead damping sweep (synthetic test data).",
        "axes": [{"key": "bead.gamma", "values": values}],
        "repetitions": reps,
        "base": {"name": "gamma", "seed": 1, "container": {"side": SIDE}, "bead": {"gamma": 100.0, "mu": 0.5}},
        "provenance": {"bead.gamma": "--set"},
        "crate_version": "0.1.0",
        "threads": 2,
        "started_unix": 1_800_000_000u64,
        "wall_time_s": 12.5,
    });
    std::fs::write(dir.join("sweep.json"), sweep.to_string()).unwrap();
    dir
}

fn sample_std(x: &[f64]) -> f64 {
    let m = x.iter().sum::<f64>() / x.len() as f64;
    (x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (x.len() - 1) as f64).sqrt()
}

#[test]
fn aggregation_matches_hand_values() {
    let (points, reps, n) = (2, 3, 101);
    let dir = make_sweep("agg", points, reps, n, false);
    let d = data::load(&dir).unwrap();
    assert_eq!(
        d.axis_columns,
        vec!["bead.gamma".to_string()],
        "bed_key is not an axis"
    );
    assert_eq!(d.runs.len(), 6);
    assert_eq!(d.series.len(), 6);
    let a = data::aggregate(&d).unwrap();
    for p in 0..points {
        let b = &a.bands[&(p, "kinetic_energy".to_string())];
        assert_eq!(b.t.len(), n, "one grid point per sample index");
        for &i in &[0usize, 10, 40] {
            let t = i as f64 * 1e-3;
            assert!((b.t[i] - t).abs() < 1e-12);
            // b = 1, 2, 3: mean a + 2 (T − t), std = (T − t)·std(1, 2, 3) = T − t.
            let vals: Vec<f64> = (0..reps).map(|r| ke(p, r, t)).collect();
            let mean = vals.iter().sum::<f64>() / 3.0;
            assert!((b.mean[i] - mean).abs() < 1e-9, "mean at {t}");
            assert!((b.mean[i] - ((1 + p) as f64 + 2.0 * (T_END - t))).abs() < 1e-9);
            assert!((b.std[i].unwrap() - sample_std(&vals)).abs() < 1e-9);
            assert!((b.std[i].unwrap() - (T_END - t)).abs() < 1e-9);
            assert_eq!(b.count[i], 3);
        }
        // The last repetition stopped at half time: two repetitions remain.
        let i = 80;
        let t = i as f64 * 1e-3;
        let vals: Vec<f64> = (0..2).map(|r| ke(p, r, t)).collect();
        assert_eq!(b.count[i], 2);
        assert!((b.mean[i] - (vals[0] + vals[1]) / 2.0).abs() < 1e-9);
        assert!((b.std[i].unwrap() - sample_std(&vals)).abs() < 1e-9);
        // Ball speed 10 − rep − t: mean 9 − t, std 1.
        let s = &a.bands[&(p, "ball_speed".to_string())];
        assert!((s.mean[10] - (9.0 - 0.01)).abs() < 1e-9);
        assert!((s.std[10].unwrap() - 1.0).abs() < 1e-9);

        // Per run metrics, then per point.
        let t_stop: Vec<f64> = (0..reps)
            .map(|r| (shot_len(r, reps, n) - 1) as f64 * 1e-3)
            .collect();
        let (m, sd, c) = a.point_metrics[&(p, "time_to_stabilisation".to_string())];
        assert_eq!(c, 3);
        assert!((m.unwrap() - t_stop.iter().sum::<f64>() / 3.0).abs() < 1e-12);
        assert!((sd.unwrap() - sample_std(&t_stop)).abs() < 1e-12);
        let depth: Vec<f64> = (0..reps)
            .map(|r| 0.01 * (r + 1) as f64 * t_stop[r])
            .collect();
        let (m, sd, _) = a.point_metrics[&(p, "max_depth".to_string())];
        assert!((m.unwrap() - depth.iter().sum::<f64>() / 3.0).abs() < 1e-9);
        assert!((sd.unwrap() - sample_std(&depth)).abs() < 1e-9);
        // Energy dissipated: KE(0) − KE(end) = b · t_end (PE = elastic = 0).
        let diss: Vec<f64> = (0..reps).map(|r| (r + 1) as f64 * t_stop[r]).collect();
        let (m, sd, _) = a.point_metrics[&(p, "energy_dissipated".to_string())];
        assert!((m.unwrap() - diss.iter().sum::<f64>() / 3.0).abs() < 1e-6);
        assert!((sd.unwrap() - sample_std(&diss)).abs() < 1e-6);
        let fin: Vec<f64> = (0..reps).map(|r| ke(p, r, t_stop[r])).collect();
        let (m, _, _) = a.point_metrics[&(p, "final_kinetic_energy".to_string())];
        assert!((m.unwrap() - fin.iter().sum::<f64>() / 3.0).abs() < 1e-6);
    }

    // The files for users.
    let page = report::build_report(&dir).unwrap();
    assert!(page.ends_with("index.html"));
    for f in [
        "series.parquet",
        "summary.parquet",
        "summary.csv",
        "runs.csv",
    ] {
        assert!(dir.join(f).exists(), "{f} written");
    }
    let s = cannonball::store::read_parquet(&dir.join("series.parquet")).unwrap();
    for c in [
        "point",
        "t",
        "kinetic_energy_mean",
        "kinetic_energy_std",
        "kinetic_energy_count",
    ] {
        assert!(s.column(c).is_ok(), "series.parquet has {c}");
    }
    assert_eq!(s.height(), points * n);
    let csv = std::fs::read_to_string(dir.join("summary.csv")).unwrap();
    assert!(
        csv.lines()
            .next()
            .unwrap()
            .contains("time_to_stabilisation_mean")
    );
    assert_eq!(csv.lines().count(), 1 + points);
}

fn referenced_files(html: &str) -> Vec<String> {
    html.split("src=\"")
        .skip(1)
        .map(|s| s.split('"').next().unwrap().to_string())
        .collect()
}

#[test]
fn every_figure_exists_and_is_well_formed_svg() {
    let dir = make_sweep("figs", 3, 2, 60, false);
    let page = report::build_report(&dir).unwrap();
    let html = std::fs::read_to_string(&page).unwrap();
    assert!(
        !html.contains("http://") && !html.contains("https://"),
        "no network links"
    );
    let files = referenced_files(&html);
    assert!(
        files.len() > 3 * 3 + 8,
        "figures referenced: {}",
        files.len()
    );
    for f in &files {
        assert!(!f.starts_with('/') && !f.contains("://"), "relative: {f}");
        let p = dir.join(f);
        let svg = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{f}: {e}"));
        let t = svg.trim_start();
        assert!(t.starts_with("<svg"), "{f} starts with <svg");
        assert!(svg.trim_end().ends_with("</svg>"), "{f} ends with </svg>");
        assert_eq!(
            svg.matches("<svg").count(),
            svg.matches("</svg>").count(),
            "{f} balanced"
        );
        assert!(!svg.contains("No data"), "{f} has data");
        let name = Path::new(f).file_name().unwrap().to_str().unwrap();
        let want: &[&str] = if name.starts_with("ke_") {
            &["time [s]", "kinetic energy [J]"]
        } else if name.starts_with("speed_") {
            &["time [s]", "ball speed [m/s]"]
        } else if name.starts_with("depth_") {
            &["time [s]", "ball depth [m]"]
        } else if name.starts_with("sum_") {
            &["bead.gamma [kg/s]"]
        } else if name.starts_with("side_") {
            &["y [m]", "z [m]", "before impact", "after impact"]
        } else if name.starts_with("overlap") {
            &["max overlap ratio [-]"]
        } else {
            &[]
        };
        for w in want {
            assert!(svg.contains(w), "{f} contains axis label {w:?}");
        }
    }
    assert!(files.iter().any(|f| f.contains("side_p0")));
    assert!(files.iter().any(|f| f.contains("sum_tstab")));
    // Captions name the statistics and the study's figures.
    assert!(html.contains("ddof = 1"));
    assert!(html.contains("Figs 4–6"));
    assert!(
        html.contains("bead.gamma = 125"),
        "legend/table name the swept value"
    );
    // Non-default base parameters are marked.
    assert!(html.contains("class=\"nondef\""));
}

#[test]
fn report_with_failed_run_still_writes_page_and_lists_failure_first() {
    let dir = make_sweep("failed", 2, 2, 30, true);
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_cannonball"))
        .arg("report")
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let printed = String::from_utf8_lossy(&out.stdout).trim().to_string();
    assert!(printed.ends_with("index.html"), "{printed}");
    let html = std::fs::read_to_string(dir.join("index.html")).unwrap();
    let fail = html.find("zzfailed").expect("failed run listed");
    let first_done = html.find("r0x0").expect("done run listed");
    assert!(fail < first_done, "failures come first");
    assert!(html.contains("bed generation failed: boom"));
    assert!(html.contains("zzmissing") && html.contains("missing"));
    // A folder that is not a sweep: error, exit 1.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_cannonball"))
        .arg("report")
        .arg(dir.join("nope"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).starts_with("error: "));
}

#[test]
fn missing_data_figures_say_so() {
    // All runs failed: the page is written and its figures say data is missing.
    let dir = tmp_dir("empty").join("s");
    std::fs::create_dir_all(dir.join("runs/a")).unwrap();
    std::fs::write(
        dir.join("plan.csv"),
        "run_id,point,repetition,seed,ball.angle\na,0,0,1,90\n",
    )
    .unwrap();
    std::fs::write(
        dir.join("runs/a/meta.json"),
        r#"{"status":"unstable","stop_reason":"unstable","detail":"overlap"}"#,
    )
    .unwrap();
    let page = report::build_report(&dir).unwrap();
    let html = std::fs::read_to_string(page).unwrap();
    let files = referenced_files(&html);
    assert!(!files.is_empty());
    for f in files {
        let svg = std::fs::read_to_string(dir.join(&f)).unwrap();
        assert!(svg.contains("No data"), "{f}");
    }
    assert!(html.contains("unstable"));
}

fn screenshot(url: &str, png: &Path, profile: &Path) {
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
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg(format!("--screenshot={}", png.display()))
        .arg("--window-size=1200,2000")
        .arg(url)
        .output()
        .expect(
            "chromium is not installed: run `apt-get install chromium` (CI does it in .ci/install)",
        );
    assert!(
        png.exists(),
        "chromium wrote no screenshot: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn page_renders_in_headless_chromium() {
    if std::process::Command::new("chromium")
        .arg("--version")
        .output()
        .is_err()
    {
        panic!(
            "chromium is not installed: run `apt-get install chromium` (CI does it in .ci/install)"
        );
    }
    let dir = make_sweep("chromium", 2, 2, 50, true);
    let page = report::build_report(&dir).unwrap();
    let blank = dir.join("blank.html");
    std::fs::write(&blank, "<!DOCTYPE html><html><body></body></html>").unwrap();
    let profile = dir.join("chromium-profile");
    let shot = dir.join("page.png");
    let shot_blank = dir.join("blank.png");
    screenshot(
        &format!("file://{}", blank.canonicalize().unwrap().display()),
        &shot_blank,
        &profile,
    );
    screenshot(
        &format!("file://{}", page.canonicalize().unwrap().display()),
        &shot,
        &profile,
    );
    let n_page = std::fs::metadata(&shot).unwrap().len();
    let n_blank = std::fs::metadata(&shot_blank).unwrap().len();
    eprintln!("screenshot bytes: page {n_page}, blank {n_blank}");
    assert!(
        n_page > 10 * n_blank.max(1000),
        "page screenshot is not blank"
    );
}

#[test]
fn report_of_45_runs_under_10_seconds() {
    let dir = make_sweep("speed", 9, 5, 1000, false);
    let t0 = Instant::now();
    let page = report::build_report(&dir).unwrap();
    let dt = t0.elapsed().as_secs_f64();
    eprintln!("report of 45 runs × 1000 samples built in {dt:.3} s");
    assert!(page.exists());
    assert!(dt < 10.0, "took {dt} s");
}
