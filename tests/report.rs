//! The report: aggregation, figures, page, failures, Chromium, speed.

use std::path::{Path, PathBuf};
use std::time::Instant;

mod common;
use common::{file_url, require_chromium, screenshot};

use cannonball::engine::{BodyInit, Phase, PhaseOutcome, StopReason, V3};
use cannonball::report::{self, data};
use cannonball::scenario::Params;
use cannonball::scenario::params::Material;
use cannonball::store::schema::{PlanRow, PlanTable, SweepAxis, SweepRecord};
use cannonball::store::{GitState, Meta, Status, write_parquet, xyz::to_xyz};
use polars::prelude::*;

fn tmp_dir(tag: &str) -> common::Scratch {
    common::tmp_dir("report", tag)
}

/// A sweep folder made inside a test's scratch folder, which goes with it.
struct Sweep {
    path: PathBuf,
    _scratch: common::Scratch,
}

impl std::ops::Deref for Sweep {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.path
    }
}

impl AsRef<Path> for Sweep {
    fn as_ref(&self) -> &Path {
        &self.path
    }
}

impl AsRef<std::ffi::OsStr> for Sweep {
    fn as_ref(&self) -> &std::ffi::OsStr {
        self.path.as_os_str()
    }
}

const SIDE: f64 = 0.2;
/// Shot duration of the full-length repetitions [s].
const T_END: f64 = 0.1;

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

fn series(point: usize, rep: usize, n: usize, dt: f64) -> DataFrame {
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
        let ti = i as f64 * dt + if i % 2 == 0 { 1e-12 } else { -1e-12 };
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

/// Columns of beads at these x [m]: all within 0.03 m of the box's middle
/// plane (x = SIDE/2 = 0.1), none of them near a box side guessed from the
/// beads (max x + r = 0.125, middle 0.0625).
const BED_X: [f64; 4] = [0.08, 0.095, 0.105, 0.12];

fn bed_before() -> Vec<BodyInit> {
    let mut before = Vec::new();
    let mut id = 0;
    for x in BED_X {
        for iy in 0..20 {
            for iz in 0..6 {
                before.push(body(
                    id,
                    [x, 0.005 + 0.01 * iy as f64, 0.005 + 0.01 * iz as f64],
                    0.005,
                    Material::Bead,
                ));
                id += 1;
            }
        }
    }
    before
}

fn beds() -> (String, String) {
    let before = bed_before();
    let mut after = before.clone();
    for b in &mut after {
        let dy = b.pos.y - 0.1;
        if dy.abs() < 0.03 && b.pos.z > 0.03 {
            b.pos.z -= 0.01;
            b.pos.y += dy.signum() * 0.005;
        }
    }
    let id = after.len() as u32;
    after.push(body(id, [0.1, 0.1, 0.045], 0.02, Material::Ball));
    (to_xyz(&before, SIDE, 0.0), to_xyz(&after, SIDE, T_END))
}

/// Trajectory frames as `cannonball run` writes them: `settle` settle
/// frames, then `shot` shot frames every `every` seconds, in which the
/// ball falls and the beads near it move with speed 10^(k/10 − 3) m/s.
fn trajectory(settle: usize, shot: usize, every: f64) -> String {
    let mut s = String::new();
    let bed = bed_before();
    for (phase, n) in [("settle", settle), ("shot", shot)] {
        for k in 0..n {
            let t = k as f64 * every;
            let mut all = bed.clone();
            for b in &mut all {
                if (b.pos.y - 0.1).abs() < 0.02 {
                    b.vel = V3::new(0.0, 0.0, -(10f64.powf(k as f64 / 10.0 - 3.0)));
                }
            }
            let id = all.len() as u32;
            let mut ball = body(id, [0.1, 0.1, 0.15 - 0.5 * t], 0.02, Material::Ball);
            ball.vel = V3::new(0.0, 0.0, -0.5);
            all.push(ball);
            let text = to_xyz(&all, SIDE, t);
            s.push_str(&text.replacen(" pbc=", &format!(" phase={phase} pbc="), 1));
        }
    }
    s
}

/// How a synthetic sweep folder is laid out.
#[derive(Clone)]
struct Layout {
    /// output.sample_every of the runs [s].
    dt: f64,
    /// Repetition 0 of these points has a trajectory.xyz (shot frames).
    trajectory_points: Vec<usize>,
    /// The git checkout each run records, by repetition.
    git: fn(usize) -> Option<GitState>,
}

impl Default for Layout {
    fn default() -> Self {
        Layout {
            dt: 1e-3,
            trajectory_points: Vec::new(),
            git: |_| {
                Some(GitState {
                    commit: "0123456789abcdef0123456789abcdef01234567".into(),
                    dirty: false,
                })
            },
        }
    }
}

/// A stored run's meta.json, as the store writes it (the schema's struct).
fn meta(id: &str, status: Status, seed: u64, t_stop: f64, git: Option<GitState>) -> Meta {
    let done = status == Status::Done;
    let outcome = |phase, reason, time| PhaseOutcome {
        phase,
        reason,
        time,
        steps: 100,
        detail: String::new(),
        cause: None,
        energy: Default::default(),
    };
    Meta {
        run_id: id.into(),
        name: "gamma".into(),
        status,
        stop_reason: done.then_some(StopReason::Stagnant),
        detail: if done {
            String::new()
        } else {
            "bed generation failed: boom".into()
        },
        settle: done.then(|| outcome(Phase::Settle, StopReason::Settled, 0.004)),
        settled: done.then_some(true),
        shot: done.then(|| outcome(Phase::Shot, StopReason::Stagnant, t_stop)),
        seed,
        bodies: 481,
        steps: 1000,
        particle_steps: 481000,
        wall_time_s: 1.5,
        particle_steps_per_second: 1e6,
        threads: 1,
        model: "paper".into(),
        crate_version: "0.1.0".into(),
        created_unix: 1_800_000_000,
        bed_key: None,
        bed_cached: false,
        settle_wall_time_s: None,
        git,
        preflight: None,
        max_energy_residual: done.then_some(0.25 * seed as f64),
        max_energy_residual_ratio: done.then_some(1e-3 * seed as f64),
        wall_time_min_s: done.then_some(1.25),
        timing_repeats: 1,
        collision: None,
        drag: None,
        heap: None,
    }
}

fn base_params() -> Params {
    let mut p = Params {
        name: "gamma".into(),
        ..Params::default()
    };
    p.container.side = SIDE;
    p
}

/// A sweep folder over bead.gamma with `points × reps` runs, `n` shot samples
/// each; `failed`: one more run that failed (meta.json, no series) and one
/// listed in the plan without a folder. Every file through the store's schema.
fn make_sweep(tag: &str, points: usize, reps: usize, n: usize, failed: bool) -> Sweep {
    make_sweep_with(tag, points, reps, n, failed, &Layout::default())
}

fn make_sweep_with(
    tag: &str,
    points: usize,
    reps: usize,
    n: usize,
    failed: bool,
    lay: &Layout,
) -> Sweep {
    let scratch = tmp_dir(tag);
    let dir = scratch.join("gamma");
    std::fs::create_dir_all(dir.join("runs")).unwrap();
    let mut plan = PlanTable {
        axes: vec!["bead.gamma".into()],
        rows: Vec::new(),
    };
    let (bed, fin) = beds();
    let mut params = base_params();
    params.output.sample_every = lay.dt;
    for p in 0..points {
        for r in 0..reps {
            let id = format!("r{p}x{r}");
            plan.rows.push(PlanRow {
                run_id: id.clone(),
                point: p,
                repetition: r as u32,
                seed: 1 + r as u64,
                bed_key: Some(format!("bed{p}{r}")),
                values: vec![gamma(p).to_string()],
            });
            let rd = dir.join("runs").join(&id);
            std::fs::create_dir_all(&rd).unwrap();
            let len = shot_len(r, reps, n);
            let t_stop = (len - 1) as f64 * lay.dt;
            let m = meta(&id, Status::Done, 1 + r as u64, t_stop, (lay.git)(r));
            std::fs::write(rd.join("meta.json"), serde_json::to_string(&m).unwrap()).unwrap();
            let mut pr = params.clone();
            pr.bead.gamma = gamma(p);
            std::fs::write(rd.join("config.toml"), toml::to_string(&pr).unwrap()).unwrap();
            write_parquet(&rd.join("series.parquet"), &mut series(p, r, len, lay.dt)).unwrap();
            if r == 0 {
                std::fs::write(rd.join("bed.xyz"), &bed).unwrap();
                std::fs::write(rd.join("final.xyz"), &fin).unwrap();
                if lay.trajectory_points.contains(&p) {
                    std::fs::write(rd.join("trajectory.xyz"), trajectory(3, 60, 1e-3)).unwrap();
                }
            }
        }
    }
    if failed {
        for (id, p, seed) in [("zzfailed", 0, 99), ("zzmissing", 1, 98)] {
            plan.rows.push(PlanRow {
                run_id: id.into(),
                point: p,
                repetition: reps as u32,
                seed,
                bed_key: None,
                values: vec![gamma(p).to_string()],
            });
        }
        let rd = dir.join("runs").join("zzfailed");
        std::fs::create_dir_all(&rd).unwrap();
        let m = meta("zzfailed", Status::Failed, 99, 0.0, None);
        std::fs::write(rd.join("meta.json"), serde_json::to_string(&m).unwrap()).unwrap();
    }
    std::fs::write(dir.join("plan.csv"), plan.to_csv()).unwrap();
    let mut base = base_params();
    base.bead.mu = 0.4;
    let sweep = SweepRecord {
        name: "gamma".into(),
        description: "Bead damping sweep (synthetic test data).".into(),
        axes: vec![SweepAxis {
            key: "bead.gamma".into(),
            values: (0..points).map(|p| gamma(p).into()).collect(),
            zip_group: None,
        }],
        points,
        repetitions: reps as u32,
        runs: points * reps,
        beds: points * reps,
        base,
        provenance: [("bead.gamma".to_string(), "--set".to_string())].into(),
        crate_version: "0.1.0".into(),
        threads: 2,
        started_unix: 1_800_000_000,
        wall_time_s: Some(12.5),
    };
    std::fs::write(dir.join("sweep.json"), sweep.to_json()).unwrap();
    Sweep {
        path: dir,
        _scratch: scratch,
    }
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
        let doc = parse_svg(&svg, f);
        assert_eq!(doc.root_element().tag_name().name(), "svg", "{f}");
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
    // No drag fit stored (these metas have none): no drag columns.
    assert!(!html.contains("drag k [N/m]"));
    // A sweep of bead γ mirrors the study's γ figures, and those only:
    // per value Figs 4 and 6, overlays Figs 7 (energy) and 8 (speed), the
    // time to stabilisation Fig 9.
    for fig in ["Figs 4, 6.", "Fig 7.", "Fig 8.", "Fig 9."] {
        assert!(
            html.contains(&format!("Mirrors the study's {fig}")),
            "{fig}"
        );
    }
    for other in ["Fig 11", "Fig 15", "Fig 19", "Fig 10", "Fig 13"] {
        assert!(!html.contains(other), "a γ sweep names {other}");
    }
    assert!(
        html.contains("bead.gamma = 125"),
        "legend/table name the swept value"
    );
    // Non-default base parameters are marked.
    assert!(html.contains("class=\"nondef\""));
    // Captions say what is not in the study, and how log-axis bands are made.
    assert!(
        !html.contains("study's none"),
        "no 'Mirrors the study's none'"
    );
    assert!(html.contains("Not in the study (extension)."));
    assert!(html.contains("geometric mean ×/÷ geometric std"));
    // The page opens with the results and key figures; parameters,
    // provenance and the run table follow, folded.
    let at = |k: &str| html.find(k).unwrap_or_else(|| panic!("{k} on the page"));
    assert!(at("id=\"results\"") < at("fig/ke_overlay_g0.svg"));
    assert!(
        at("fig/sum_tstab_g0.svg") < at("fig/ke_p0.svg"),
        "key figures first"
    );
    for id in ["parameters", "provenance", "runs"] {
        let d = at(&format!("<details id=\"{id}\">"));
        assert!(d > at("fig/side_p0.svg"), "{id} comes after the figures");
    }
    assert!(at("<details id=\"parameters\">") < at("<code>bead.mu</code>"));
}

/// Parse an SVG as XML (roxmltree), panicking with the file name.
fn parse_svg<'a>(svg: &'a str, name: &str) -> roxmltree::Document<'a> {
    roxmltree::Document::parse(svg).unwrap_or_else(|e| panic!("{name} is not well-formed XML: {e}"))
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
    let scratch = tmp_dir("empty");
    let dir = scratch.join("s");
    std::fs::create_dir_all(dir.join("runs/a")).unwrap();
    std::fs::write(
        dir.join("plan.csv"),
        "run_id,point,repetition,seed,bed_key,ball.angle\na,0,0,1,,90\n",
    )
    .unwrap();
    let mut m = meta("a", Status::Unstable, 1, 0.0, None);
    m.stop_reason = Some(StopReason::Unstable);
    m.detail = "overlap".into();
    std::fs::write(
        dir.join("runs/a/meta.json"),
        serde_json::to_string(&m).unwrap(),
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

#[test]
fn page_renders_in_headless_chromium() {
    require_chromium();
    let lay = Layout {
        trajectory_points: vec![0],
        ..Layout::default()
    };
    let dir = make_sweep_with("chromium", 2, 2, 50, true, &lay);
    let page = report::build_report(&dir).unwrap();
    let html = std::fs::read_to_string(&page).unwrap();
    // Every SVG the page shows parses, the animation among them.
    let files = referenced_files(&html);
    assert!(
        files.iter().any(|f| f == "fig/anim_p0.svg"),
        "animation on the page"
    );
    for f in &files {
        let svg = std::fs::read_to_string(dir.join(f)).unwrap();
        parse_svg(&svg, f);
    }
    let blank = dir.join("blank.html");
    std::fs::write(&blank, "<!DOCTYPE html><html><body></body></html>").unwrap();
    let profile = dir.join("chromium-profile");
    let shot = dir.join("page.png");
    let shot_blank = dir.join("blank.png");
    let n_blank = screenshot(&file_url(&blank), &shot_blank, &profile, None);
    let n_page = screenshot(&file_url(&page), &shot, &profile, None);
    eprintln!("screenshot bytes: page {n_page}, blank {n_blank}");
    assert!(
        n_page > 10 * n_blank.max(1000),
        "page screenshot is not blank"
    );
    // The animation plays in the browser, offline: two moments differ.
    let anim = file_url(&dir.join("fig/anim_p0.svg"));
    let (early, late) = (dir.join("anim_early.png"), dir.join("anim_late.png"));
    screenshot(&anim, &early, &profile, Some(50));
    let a = std::fs::read(&early).unwrap();
    assert!(
        a.len() > 5000,
        "animation frame is not blank ({} bytes)",
        a.len()
    );
    // On a loaded machine Chromium's virtual time and the SMIL clock can
    // land on the same frame once (seen under a load of 8 on 2 cores); a
    // still image stays the same at every moment.
    let moved = [2000, 2650, 3700].iter().any(|&ms| {
        screenshot(&anim, &late, &profile, Some(ms));
        std::fs::read(&late).unwrap() != a
    });
    assert!(
        moved,
        "the animation shows the same frame 2, 2.65 and 3.7 s later"
    );
}

/// A report of a whole sweep builds every figure, animations included. Its
/// build time is printed, not asserted (a speed figure is a benchmark's,
/// never a timed test's, which a loaded machine could flip).
#[test]
fn report_of_45_runs_builds_every_figure_and_prints_its_time() {
    let lay = Layout {
        trajectory_points: (0..9).collect(),
        ..Layout::default()
    };
    let dir = make_sweep_with("speed", 9, 5, 1000, false, &lay);
    let t0 = Instant::now();
    let page = report::build_report(&dir).unwrap();
    let dt = t0.elapsed().as_secs_f64();
    eprintln!("report of 45 runs × 1000 samples, 9 animations, built in {dt:.3} s");
    assert!(dir.join("fig/anim_p8.svg").exists());
    assert!(page.exists());
    let html = std::fs::read_to_string(&page).unwrap();
    for p in 0..9 {
        assert!(
            html.contains(&format!("fig/anim_p{p}.svg")),
            "animation {p} not on the page"
        );
    }
}

// ---------------------------------------------------------------------------
// The typed schema: sample interval, box side, commits; the stabilisation
// measures; the animation.
// ---------------------------------------------------------------------------

#[test]
fn time_bins_follow_the_runs_sample_interval() {
    // Sampled every 0.5 ms: one bin per sample, not two samples per 1 ms bin.
    let (reps, n, dt) = (3, 81, 5e-4);
    let lay = Layout {
        dt,
        ..Layout::default()
    };
    let dir = make_sweep_with("dt", 1, reps, n, false, &lay);
    let d = data::load(&dir).unwrap();
    let a = data::aggregate(&d).unwrap();
    let b = &a.bands[&(0, "kinetic_energy".to_string())];
    assert_eq!(b.t.len(), n, "one bin per sample");
    for i in [0usize, 1, 7, 30] {
        let t = i as f64 * dt;
        assert!((b.t[i] - t).abs() < 1e-12, "bin {i} at {} not {t}", b.t[i]);
        assert_eq!(b.count[i], reps as u32, "bin {i}");
        let vals: Vec<f64> = (0..reps).map(|r| ke(0, r, t)).collect();
        assert!((b.mean[i] - vals.iter().sum::<f64>() / reps as f64).abs() < 1e-9);
    }
    // The stop-rule time is the stored one, in seconds of this interval.
    let (m, _, _) = a.point_metrics[&(0, "time_to_stabilisation".to_string())];
    let want: f64 = (0..reps)
        .map(|r| (shot_len(r, reps, n) - 1) as f64 * dt)
        .sum::<f64>()
        / reps as f64;
    assert!((m.unwrap() - want).abs() < 1e-12);
}

#[test]
fn geometric_bands_stay_positive_on_log_axes() {
    // KE of the repetitions: 1, 10, 100 at every time: arithmetic mean − std
    // is negative (37 − 54.1), the geometric band is 10 ×/÷ 10.
    let dir = make_sweep("geo", 1, 3, 20, false);
    for r in 0..3 {
        let rd = dir.join(format!("runs/r0x{r}"));
        let mut df = series(0, r, 20, 1e-3);
        let k: Vec<f64> = (0..df.height()).map(|_| 10f64.powi(r as i32)).collect();
        df.with_column(Column::new("kinetic_energy".into(), k))
            .unwrap();
        write_parquet(&rd.join("series.parquet"), &mut df).unwrap();
    }
    let d = data::load(&dir).unwrap();
    let a = data::aggregate(&d).unwrap();
    report::build_report(&dir).unwrap();
    let b = &a.bands[&(0, "kinetic_energy".to_string())];
    assert!(b.mean[5] - b.std[5].unwrap() < 0.0);
    assert!((b.gmean[5].unwrap() - 10.0).abs() < 1e-9);
    assert!((b.gsd[5].unwrap() - 10.0).abs() < 1e-9, "{:?}", b.gsd[5]);
    let s = cannonball::store::read_parquet(&dir.join("series.parquet")).unwrap();
    for c in [
        "kinetic_energy_gmean",
        "kinetic_energy_gsd",
        "ball_speed_gmean",
    ] {
        assert!(s.column(c).is_ok(), "series.parquet has {c}");
    }
}

#[test]
fn bed_settle_time_measures_the_bed_not_the_stop_rule() {
    // Closed form first: stays below 1e-4 of the peak after the second hump.
    let t: Vec<f64> = (0..=600).map(|i| i as f64 * 1e-3).collect();
    let ke = |t: f64| -> f64 {
        // 1000 J decaying with 20 ms, a hump of 1 J around 0.45 s.
        1000.0 * (-t / 0.02).exp() + if (0.44..0.46).contains(&t) { 1.0 } else { 0.0 }
    };
    let k: Vec<Option<f64>> = t.iter().map(|&x| Some(ke(x))).collect();
    // Below 0.1 J (1e-4 × 1000) from ln(1e4)·0.02 = 0.184 s, but the hump
    // comes back above: settled at the first sample after it.
    let st = data::settle_time(&t, &k, data::SETTLE_FRACTION).unwrap();
    assert!((st - 0.460).abs() < 1.5e-3, "{st}");
    // Still above at the end: not settled in the run.
    let mut k2 = k.clone();
    *k2.last_mut().unwrap() = Some(5.0);
    assert_eq!(data::settle_time(&t, &k2, data::SETTLE_FRACTION), None);

    // In a sweep whose stop rule fired at stop.min_time = 0.6 s for every
    // run, the bed measure tells the runs apart and is not min_time.
    let dir = make_sweep("settle", 1, 2, 601, false);
    for r in 0..2 {
        let rd = dir.join(format!("runs/r0x{r}"));
        let mut df = series(0, r, 601, 1e-3);
        let hump = 0.3 + 0.1 * r as f64;
        let kk: Vec<f64> = (0..df.height())
            .map(|i| {
                if i < 5 {
                    99.0 // settle samples
                } else {
                    let x = (i - 5) as f64 * 1e-3;
                    1000.0 * (-x / 0.02).exp()
                        + if (hump..hump + 0.02).contains(&x) {
                            1.0
                        } else {
                            0.0
                        }
                }
            })
            .collect();
        df.with_column(Column::new("kinetic_energy".into(), kk))
            .unwrap();
        write_parquet(&rd.join("series.parquet"), &mut df).unwrap();
        let m = meta(&format!("r0x{r}"), Status::Done, 1, 0.6, None);
        std::fs::write(rd.join("meta.json"), serde_json::to_string(&m).unwrap()).unwrap();
    }
    let d = data::load(&dir).unwrap();
    let a = data::aggregate(&d).unwrap();
    let (stop, stop_sd, _) = a.point_metrics[&(0, "time_to_stabilisation".to_string())];
    assert_eq!((stop, stop_sd), (Some(0.6), Some(0.0)));
    let (bed, bed_sd, n) = a.point_metrics[&(0, "bed_settle_time".to_string())];
    assert_eq!(n, 2);
    assert!((bed.unwrap() - 0.37).abs() < 2e-3, "{bed:?}");
    assert!(
        (bed_sd.unwrap() - 0.1 / 2f64.sqrt()).abs() < 2e-3,
        "{bed_sd:?}"
    );
    let page = report::build_report(&dir).unwrap();
    let html = std::fs::read_to_string(page).unwrap();
    assert!(html.contains("stays below 1e-4 of its peak"));
    let svg = std::fs::read_to_string(dir.join("fig/sum_tstab_g0.svg")).unwrap();
    let texts: Vec<String> = parse_svg(&svg, "sum_tstab_g0.svg")
        .descendants()
        .filter_map(|n| n.text().map(|t| t.trim().to_string()))
        .collect();
    assert!(
        texts.iter().any(|t| t.contains("the study's measure")),
        "{texts:?}"
    );
    assert!(texts.iter().any(|t| t.contains("bed settled")));
}

#[test]
fn the_box_side_is_the_runs_own() {
    let dir = make_sweep("side", 1, 1, 20, false);
    let d = data::load(&dir).unwrap();
    assert_eq!(d.runs[0].box_side(), SIDE);
    assert_eq!(d.info.base.container.side, SIDE);
    report::build_report(&dir).unwrap();
    let svg = std::fs::read_to_string(dir.join("fig/side_p0.svg")).unwrap();
    // Every bead column lies within 0.03 m of x = W/2 = 0.1: all drawn in
    // both panels, plus the ball. A side guessed from the beads (0.125)
    // would centre the slice at 0.0625 and keep one column.
    let beads = bed_before().len();
    let circles = parse_svg(&svg, "side_p0.svg")
        .descendants()
        .filter(|n| n.has_tag_name("circle"))
        .count();
    assert_eq!(circles, 2 * beads + 1);
    let html = std::fs::read_to_string(dir.join("index.html")).unwrap();
    assert!(html.contains("(W = 0.2 m, box.side of the run)"));
    // sweep.json with the side under a key the parameters do not have is an
    // error naming the file, not a guess.
    let p = dir.join("sweep.json");
    let text = std::fs::read_to_string(&p).unwrap();
    std::fs::write(&p, text.replacen("\"box\"", "\"container\"", 1)).unwrap();
    let e = report::build_report(&dir).unwrap_err().to_string();
    assert!(e.contains("sweep.json") && e.contains("container"), "{e}");
}

#[test]
fn colour_bar_labels_sit_beside_the_bar() {
    let dir = make_sweep("bar", 1, 1, 20, false);
    report::build_report(&dir).unwrap();
    let svg = std::fs::read_to_string(dir.join("fig/side_p0.svg")).unwrap();
    let doc = parse_svg(&svg, "side_p0.svg");
    let num = |n: &roxmltree::Node, a: &str| n.attribute(a).unwrap().parse::<f64>().unwrap();
    // The bar: the 16-px-wide strips.
    let strips: Vec<_> = doc
        .descendants()
        .filter(|n| n.has_tag_name("rect") && n.attribute("width") == Some("16"))
        .collect();
    assert!(strips.len() > 50, "colour bar drawn");
    let right = strips
        .iter()
        .map(|n| num(n, "x") + 16.0)
        .fold(0.0, f64::max);
    let left = strips.iter().map(|n| num(n, "x")).fold(f64::MAX, f64::min);
    let top = strips.iter().map(|n| num(n, "y")).fold(f64::MAX, f64::min);
    let text = |s: &str| {
        doc.descendants()
            .find(|n| n.has_tag_name("text") && n.text().map(str::trim) == Some(s))
            .unwrap_or_else(|| panic!("label {s:?}"))
    };
    let unit = text("|Δr| [m]");
    assert!(num(&unit, "y") < top, "unit above the bar");
    assert!(num(&unit, "x") >= left - 1.0);
    for lab in ["0".to_string(), format!("{:.1e}", 0.01f64.hypot(0.005))] {
        let n = text(&lab);
        assert!(num(&n, "x") >= right, "{lab} right of the bar");
    }
}

#[test]
fn commits_are_the_runs_own_not_the_page_builders() {
    let lay = Layout {
        git: |r| match r {
            0 => Some(GitState {
                commit: "aaaaaaaaaa1111111111aaaaaaaaaa1111111111".into(),
                dirty: false,
            }),
            1 => Some(GitState {
                commit: "bbbbbbbbbb2222222222bbbbbbbbbb2222222222".into(),
                dirty: true,
            }),
            _ => None,
        },
        ..Layout::default()
    };
    let dir = make_sweep_with("git", 2, 3, 20, false, &lay);
    // Build the page inside a git checkout of its own: its HEAD must not show.
    let root = dir.parent().unwrap();
    let git = |args: &[&str]| {
        let o = std::process::Command::new("git")
            .args(["-c", "user.name=t", "-c", "user.email=t@t"])
            .args(args)
            .current_dir(root)
            .output()
            .expect("git runs");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stdout).trim().to_string()
    };
    git(&["init", "-q"]);
    git(&["commit", "-q", "--allow-empty", "-m", "builder"]);
    let head = git(&["rev-parse", "HEAD"]);
    let page = report::build_report(&dir).unwrap();
    let html = std::fs::read_to_string(page).unwrap();
    assert!(
        html.contains("aaaaaaaaaa (2 runs)"),
        "commit of repetition 0"
    );
    assert!(html.contains("bbbbbbbbbb+dirty (2 runs)"));
    assert!(html.contains("none recorded (2 runs)"));
    assert!(
        !html.contains(&head[..10]),
        "the page builder's HEAD is not shown"
    );
}

#[test]
fn a_run_records_the_checkout_it_runs_in() {
    let root = tmp_dir("gitrun");
    let scen = root.join("tiny.toml");
    std::fs::write(
        &scen,
        "name = \"tiny\"\nseed = 3\n[box]\nside = 0.12\n[bed]\ncount = 30\n[ball]\ndiameter = 0.05\nmass = 0.5\ngap = 0.02\n[settle]\nmin_time = 0.01\nmax_time = 0.02\nke_threshold = 1e3\n[stop]\nmin_time = 0.01\nmax_time = 0.02\nke_threshold = 1e3\n",
    )
    .unwrap();
    let run = |cwd: &Path, out: &Path| -> Meta {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_cannonball"))
            .arg("run")
            .arg(&scen)
            .arg("--out")
            .arg(out)
            .current_dir(cwd)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        cannonball::store::schema::read_meta(out).unwrap()
    };
    // Outside any checkout: none recorded.
    let outside = root.join("plain");
    std::fs::create_dir_all(&outside).unwrap();
    assert_eq!(run(&outside, &root.join("o1")).git, None);
    // In a checkout: its HEAD, clean; then dirty once a tracked file changes.
    let repo = root.join("repo");
    std::fs::create_dir_all(&repo).unwrap();
    let git = |args: &[&str]| {
        let o = std::process::Command::new("git")
            .args(["-c", "user.name=t", "-c", "user.email=t@t"])
            .args(args)
            .current_dir(&repo)
            .output()
            .unwrap();
        assert!(o.status.success());
        String::from_utf8_lossy(&o.stdout).trim().to_string()
    };
    git(&["init", "-q"]);
    std::fs::write(repo.join("f"), "1").unwrap();
    git(&["add", "f"]);
    git(&["commit", "-q", "-m", "one"]);
    let head = git(&["rev-parse", "HEAD"]);
    let g = run(&repo, &root.join("o2")).git.expect("a commit recorded");
    assert_eq!((g.commit.as_str(), g.dirty), (head.as_str(), false));
    std::fs::write(repo.join("f"), "2").unwrap();
    let g = run(&repo, &root.join("o3")).git.unwrap();
    assert!(g.dirty);
}

#[test]
fn the_impact_is_animated_from_the_trajectory() {
    let lay = Layout {
        trajectory_points: vec![0],
        ..Layout::default()
    };
    let dir = make_sweep_with("anim", 2, 2, 40, false, &lay);
    let page = report::build_report(&dir).unwrap();
    let html = std::fs::read_to_string(page).unwrap();
    // Point 0 has a trajectory, point 1 none.
    assert!(html.contains("fig/anim_p0.svg"));
    assert!(!dir.join("fig/anim_p1.svg").exists());
    let svg = std::fs::read_to_string(dir.join("fig/anim_p0.svg")).unwrap();
    let doc = parse_svg(&svg, "anim_p0.svg");
    // 60 shot frames 1 ms apart, shown at least 2 ms apart: 30 frames, each
    // a group switched on in turn by one SMIL animate; settle frames skipped.
    let frames: Vec<_> = doc
        .descendants()
        .filter(|n| n.has_tag_name("g") && n.attribute("class") == Some("frame"))
        .collect();
    assert_eq!(frames.len(), 30);
    for (k, f) in frames.iter().enumerate() {
        let anim: Vec<_> = f.children().filter(|n| n.has_tag_name("animate")).collect();
        assert_eq!(anim.len(), 1, "frame {k}");
        assert_eq!(anim[0].attribute("attributeName"), Some("visibility"));
        assert_eq!(anim[0].attribute("repeatCount"), Some("indefinite"));
        let label = format!("t = {:.1} ms", 2.0 * k as f64);
        assert!(
            f.descendants().any(|n| n.text() == Some(label.as_str())),
            "frame {k} shows {label}"
        );
        // The slice holds every bead column (box side from the run).
        let beads = f
            .descendants()
            .filter(|n| n.has_tag_name("circle") && n.attribute("class") != Some("ball"))
            .count();
        assert_eq!(beads, bed_before().len(), "frame {k}");
    }
    // Beads coloured by speed: the moving beads change class over time.
    let classes = |k: usize| -> Vec<String> {
        frames[k]
            .descendants()
            .filter_map(|n| n.attribute("class").map(String::from))
            .collect()
    };
    assert_ne!(classes(0), classes(29));
    // No script, no network.
    assert!(!svg.contains("<script") && !svg.contains("href"));
    assert!(svg.len() < 2_000_000, "{} bytes", svg.len());
    // The key figures open the page in this order, before the parameters.
    let at = |k: &str| html.find(k).unwrap_or_else(|| panic!("{k}"));
    let order = [
        "fig/ke_overlay_g0.svg",
        "fig/speed_overlay_g0.svg",
        "fig/sum_tstab_g0.svg",
        "fig/anim_p0.svg",
        "fig/ke_p0.svg",
        "<details",
    ];
    for w in order.windows(2) {
        assert!(at(w[0]) < at(w[1]), "{} before {}", w[0], w[1]);
    }
}

#[test]
fn a_sweep_records_frames_only_when_asked_and_the_report_animates_them() {
    use cannonball::exec::{self, SweepOpts};
    let root = tmp_dir("e2e");
    let text = |extra: &str| {
        format!(
            "name = \"e\"\nseed = 5\nrepetitions = 2\n[box]\nside = 0.12\n[bed]\ncount = 40\n[ball]\ndiameter = 0.05\nmass = 0.5\ngap = 0.02\n[settle]\nmin_time = 0.02\nmax_time = 0.05\nke_threshold = 1e3\n[stop]\nmin_time = 0.03\nmax_time = 0.06\nke_threshold = 1e3\n[output]\nsample_every = 5e-4\n{extra}\n[sweep]\n\"bead.gamma\" = [100, 200]\n"
        )
    };
    let sweep = |name: &str, extra: &str| {
        let s = cannonball::scenario::load_str(
            &text(extra).replace("name = \"e\"", &format!("name = \"{name}\"")),
            Path::new("e.toml"),
            &[],
        )
        .unwrap();
        let plan = cannonball::plan::expand(&s).unwrap();
        exec::sweep(&plan, &root, &SweepOpts::default()).unwrap();
        report::build_report(&root.join(name)).unwrap();
        root.join(name)
    };
    // Not asked: no trajectory, no animation.
    let plain = sweep("plain", "");
    for e in std::fs::read_dir(plain.join("runs")).unwrap().flatten() {
        assert!(!e.path().join("trajectory.xyz").exists());
    }
    assert!(!plain.join("fig/anim_p0.svg").exists());
    // Asked: frames every 2 ms up to 20 ms of each phase, and an animation.
    let anim = sweep("anim", "trajectory_every = 2e-3\ntrajectory_until = 0.02");
    let d = data::load(&anim).unwrap();
    for r in &d.runs {
        let t = std::fs::read_to_string(r.trajectory.as_ref().expect("trajectory.xyz")).unwrap();
        let times: Vec<&str> = t
            .lines()
            .filter(|l| l.contains("phase=shot"))
            .map(|l| l.split("Time=").nth(1).unwrap().split(' ').next().unwrap())
            .collect();
        assert_eq!(times.len(), 11, "shot frames at 0, 2, …, 20 ms: {times:?}");
    }
    let svg = std::fs::read_to_string(anim.join("fig/anim_p0.svg")).unwrap();
    let doc = parse_svg(&svg, "anim_p0.svg");
    let n = doc
        .descendants()
        .filter(|n| n.has_tag_name("g") && n.attribute("class") == Some("frame"))
        .count();
    assert_eq!(n, 11);
    // The sweep sampled every 0.5 ms: the bins follow it.
    let a = data::aggregate(&d).unwrap();
    let b = &a.bands[&(0, "kinetic_energy".to_string())];
    assert!((b.t[1] - 5e-4).abs() < 1e-12 && (b.t[2] - 1e-3).abs() < 1e-12);
    assert_eq!(b.count[1], 2);
    // Every run recorded where it ran: this test runs in the crate's checkout.
    let in_checkout = cannonball::store::GitState::of_dir(Path::new(".")).is_some();
    for r in &d.runs {
        assert_eq!(r.meta.as_ref().unwrap().git.is_some(), in_checkout);
    }
    let _ = std::fs::remove_dir_all(&root);
}

/// A sweep whose scene has no ball (a collision probe) over a generated
/// axis: the page has no ball figures (no "no data" panels for a ball that
/// is not there), and its legends print the generated values to 4
/// significant digits, not the 16 they are stored with.
#[test]
fn a_scene_without_a_ball_gets_no_ball_figures_and_generated_values_print_short() {
    let scratch = tmp_dir("noball");
    let dir = scratch.join("s");
    let text = r#"
name = "noball"
repetitions = 1
[probe]
collision = true
speed = 1.0
[integrator]
scheme = "verlet"
[stop]
max_time = 0.005
[output]
sample_every = 5e-4
[sweep]
"integrator.dt_limit_fraction" = { logspace = [0.5, 0.05, 3] }
"#;
    let (_, s, sweep) = sweep_and_report(text, "n.toml", &dir.join("reports"), 1);
    assert!(s.ok(), "{s:?}");
    let figs: Vec<String> = std::fs::read_dir(sweep.join("fig"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .collect();
    assert!(figs.iter().any(|f| f.starts_with("ke_p")), "{figs:?}");
    assert!(figs.iter().any(|f| f.starts_with("ke_overlay")), "{figs:?}");
    for ball in ["speed_", "depth_", "sum_speed", "sum_depth"] {
        assert!(
            !figs.iter().any(|f| f.starts_with(ball)),
            "{ball}: {figs:?}"
        );
    }
    let html = std::fs::read_to_string(sweep.join("index.html")).unwrap();
    assert!(!html.contains("Ball speed"), "a ball figure on the page");
    // The middle value of the logspace, √(0.5 · 0.05) = 0.1581138830084...
    let mid = (0.5f64 * 0.05).sqrt();
    assert!(mid.to_string().len() > 12, "{mid}");
    let overlay = std::fs::read_to_string(sweep.join("fig/ke_overlay_g0.svg")).unwrap();
    assert!(
        overlay.contains("integrator.dt_limit_fraction = 0.1581"),
        "no short legend in the overlay"
    );
    for f in &figs {
        let svg = std::fs::read_to_string(sweep.join("fig").join(f)).unwrap();
        assert!(!svg.contains(&mid.to_string()), "{f} prints {mid}");
    }
}

/// Load `text` as the scenario file `file`, run its sweep for real under
/// `root` on `threads` threads and build the sweep's page: the runs it
/// planned, its summary and its folder.
fn sweep_and_report(
    text: &str,
    file: &str,
    root: &Path,
    threads: usize,
) -> (usize, cannonball::exec::SweepSummary, PathBuf) {
    let sc = cannonball::scenario::load_str(text, Path::new(file), &[]).unwrap();
    let plan = cannonball::plan::expand(&sc).unwrap();
    let s = cannonball::exec::sweep(
        &plan,
        root,
        &cannonball::exec::SweepOpts {
            threads,
            ..Default::default()
        },
    )
    .unwrap();
    let sweep = root.join(&plan.name);
    report::build_report(&sweep).unwrap();
    (plan.runs.len(), s, sweep)
}

/// The tables of a page section from `from` to the next `<h2`: each table
/// its data rows (`<tr><td>…`), each row its cells' text.
fn section_tables(html: &str, from: &str) -> Vec<Vec<Vec<String>>> {
    let at = html
        .find(from)
        .unwrap_or_else(|| panic!("no {from:?} on the page"));
    let rest = &html[at + from.len()..];
    let section = &rest[..rest.find("<h2").unwrap_or(rest.len())];
    section
        .split("<table>")
        .skip(1)
        .map(|t| {
            let t = &t[..t.find("</table>").expect("the table ends")];
            t.split("<tr>")
                .filter(|r| r.starts_with("<td>"))
                .map(|r| {
                    r.split("</td>")
                        .map(|c| c.trim().trim_start_matches("<td>").to_string())
                        .filter(|c| !c.starts_with("</tr>") && !c.is_empty())
                        .collect()
                })
                .collect()
        })
        .collect()
}

#[test]
fn the_work_precision_section_of_real_probe_runs_holds_their_errors_orders_and_cheapest() {
    // A probe sweep of two schemes over two decades of dt, two seeded
    // repetitions, run for real; the section's numbers are checked against
    // the runs' stored meta.json, its orders against a fit made here, and
    // its cheapest scheme against its own numbers. Physics: the contact
    // switches on inside a step, so the restitution is first order in dt
    // for every scheme (docs/numerics.md).
    let scratch = tmp_dir("wp");
    let text = r#"
name = "wp"
repetitions = 2
[probe]
collision = true
speed = 1.0
gap = 1e-4
[stop]
max_time = 0.01
[output]
sample_every = 1e-3
[sweep]
"integrator.scheme" = ["beeman", "verlet"]
"integrator.dt_limit_fraction" = { logspace = [0.3, 0.003, 5] }
"#;
    let (runs, s, sweep) = sweep_and_report(text, "wp.toml", &scratch.join("reports"), 2);
    assert_eq!(runs, 20);
    assert!(s.ok(), "{s:?}");
    // The stored errors, (scheme, dt) → restitution errors of the seeds.
    let mut stored: std::collections::BTreeMap<(String, u64), Vec<f64>> = Default::default();
    for e in std::fs::read_dir(sweep.join("runs")).unwrap() {
        let e = e.unwrap();
        let meta: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(e.path().join("meta.json")).unwrap())
                .unwrap();
        assert_eq!(meta["status"], "done", "{}", e.path().display());
        let c = &meta["collision"];
        let (got, exact) = (
            c["restitution"].as_f64().unwrap(),
            c["restitution_exact"].as_f64().unwrap(),
        );
        let p = cannonball::store::schema::read_config(&e.path()).unwrap();
        let dt = c["dt"].as_f64().unwrap();
        assert_eq!(dt, p.integrator.dt);
        stored
            .entry((p.integrator.scheme.name().to_string(), dt.to_bits()))
            .or_default()
            .push(((got - exact) / exact).abs());
    }
    assert_eq!(stored.len(), 10);
    let html = std::fs::read_to_string(sweep.join("index.html")).unwrap();
    let tables = section_tables(&html, "<h2 id=\"work-precision\">");
    // Orders, then per measure its numbers and its cheapest schemes.
    assert_eq!(tables.len(), 1 + 2 * 3, "{tables:?}");
    let (orders, numbers, cheapest) = (&tables[0], &tables[1], &tables[2]);
    // The restitution's numbers: a row per (scheme, dt), the mean of the
    // two stored errors.
    assert_eq!(numbers.len(), 10, "{numbers:?}");
    let mut fit: std::collections::BTreeMap<String, Vec<(f64, f64)>> = Default::default();
    for row in numbers {
        let (scheme, dt, err, n) = (&row[0], &row[1], &row[2], &row[4]);
        let dt: f64 = dt.parse().unwrap();
        let (_, errs) = stored
            .iter()
            .find(|((s, b), _)| s == scheme && common::rel(f64::from_bits(*b), dt) < 1e-3)
            .unwrap_or_else(|| panic!("no stored run of {row:?}"));
        assert_eq!(n, "2");
        let mean = errs.iter().sum::<f64>() / errs.len() as f64;
        assert_eq!(*err, format!("{mean:.3e}"), "{row:?}");
        fit.entry(scheme.clone())
            .or_default()
            .push((dt.log10(), mean.log10()));
    }
    for scheme in ["beeman", "verlet"] {
        // Least squares of log error on log dt, made here.
        let pts = &fit[scheme];
        let n = pts.len() as f64;
        let (mx, my) = (
            pts.iter().map(|p| p.0).sum::<f64>() / n,
            pts.iter().map(|p| p.1).sum::<f64>() / n,
        );
        let slope = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum::<f64>()
            / pts.iter().map(|p| (p.0 - mx).powi(2)).sum::<f64>();
        let row = orders
            .iter()
            .find(|r| r[0] == "restitution" && r[1] == scheme)
            .unwrap_or_else(|| panic!("no order of {scheme}: {orders:?}"));
        let page: f64 = row[2].parse().unwrap();
        println!("{scheme}: restitution order {page} (fit here {slope:.3})");
        assert!((page - slope).abs() < 0.006, "{row:?} against {slope}");
        assert_eq!(row[4], "5", "{row:?}");
        assert!((0.7..1.5).contains(&page), "{scheme}: order {page}");
    }
    // The cheapest scheme at each error level: the shortest wall time among
    // the numbers' points at or below it.
    assert!(!cheapest.is_empty());
    for row in cheapest {
        let level: f64 = row[0].parse().unwrap();
        let best = numbers
            .iter()
            .filter(|r| r[2].parse::<f64>().unwrap() <= level)
            .min_by(|a, b| {
                let w = |r: &Vec<String>| r[3].parse::<f64>().unwrap();
                w(a).total_cmp(&w(b))
            })
            .unwrap();
        assert_eq!(
            (&row[1], &row[2], &row[3]),
            (&best[0], &best[1], &best[3]),
            "{row:?}"
        );
    }
    // Each measure's figure is on the page and is an SVG.
    for k in 0..3 {
        let f = format!("fig/wp_{k}.svg");
        assert!(html.contains(&f), "{f}");
        let svg = std::fs::read_to_string(sweep.join(&f)).unwrap();
        assert!(svg.contains("<svg"), "{f}");
    }
}

/// The stability map built from real runs: a resting column of ten beads
/// (the one `tests/numerics.rs` holds at 0.9 of the predicted limit) swept
/// over dt from half the preflight's limit to three times it. Below the
/// limit the runs reach their time limit, far above it `unstable`; on the map each run
/// is one circle of its outcome's colour (plus one in the legend), and
/// every run that ran lies left of every run that was stopped, as their
/// dt / predicted limit says.
#[test]
fn the_stability_map_of_real_runs_places_each_run_by_its_outcome_and_limit() {
    let scratch = tmp_dir("smap");
    let mut text = String::from(
        r#"
name = "smap"
[box]
walls = false
[ball]
enabled = false
[settle]
enabled = false
[contact]
tangential = "none"
[wall]
gamma = 100
[integrator]
scheme = "verlet"
[stop]
max_time = 2.0
min_time = 2.0
ke_threshold = 0.0
delta_threshold = 0.0
[output]
sample_every = 1e-2
[sweep]
"integrator.dt_limit_fraction" = [0.5, 0.9, 2.0, 3.0]
"#,
    );
    for k in 0..10 {
        text.push_str(&format!(
            "[[bodies]]\npos = [0.2, 0.2, {}]\nvel = [0.0, 0.0, 0.0]\ndiameter = 0.02\nmass = 0.05\n",
            0.01 + 0.02 * k as f64
        ));
    }
    let (runs, s, sweep) = sweep_and_report(&text, "smap.toml", &scratch.join("reports"), 2);
    assert_eq!(runs, 4);
    println!("{s:?}");
    // Each run's status and dt / predicted limit, from its meta.json.
    let mut runs = Vec::new();
    for e in std::fs::read_dir(sweep.join("runs")).unwrap() {
        let dir = e.unwrap().path();
        let meta: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("meta.json")).unwrap()).unwrap();
        let p = cannonball::store::schema::read_config(&dir).unwrap();
        let limit = meta["preflight"]["rows"]
            .as_array()
            .unwrap()
            .iter()
            .filter_map(|r| r["limit_dt"].as_f64())
            .fold(f64::INFINITY, f64::min);
        let x = p.integrator.dt / limit;
        let status = meta["status"].as_str().unwrap().to_string();
        println!("dt / limit {x:.3}: {status}");
        runs.push((x, status));
    }
    runs.sort_by(|a, b| a.0.total_cmp(&b.0));
    for (x, status) in &runs {
        if *x < 1.0 {
            assert_eq!(status, "time_limit", "{x}");
        } else {
            assert_eq!(status, "unstable", "{x}");
        }
    }
    let html = std::fs::read_to_string(sweep.join("index.html")).unwrap();
    assert!(
        html.contains("fig/stability_map.svg"),
        "no stability map on the page"
    );
    let svg = std::fs::read_to_string(sweep.join("fig/stability_map.svg")).unwrap();
    // The circles of the outcome panel, by fill colour, in drawing order
    // (the legend's come last).
    let circles = |fill: &str| -> Vec<f64> {
        svg.split("<circle")
            .skip(1)
            .filter(|c| c.contains(&format!("fill=\"{fill}\"")))
            .map(|c| {
                let at = c.find("cx=\"").unwrap() + 4;
                c[at..at + c[at..].find('"').unwrap()].parse().unwrap()
            })
            .collect()
    };
    // A bounded run of this scene runs to its time limit: purple.
    let ran = circles("#9467BD");
    let made = circles("#D62728");
    let blew = circles("#8C1414");
    let stopped = made.len().saturating_sub(1) + blew.len().saturating_sub(1);
    let done = runs.iter().filter(|r| r.1 == "time_limit").count();
    assert_eq!(ran.len(), done + 1, "purple circles {ran:?}");
    assert_eq!(
        stopped,
        runs.len() - done,
        "red {made:?}, dark red {blew:?}"
    );
    let right_of_ran = ran[..done].iter().cloned().fold(0.0, f64::max);
    for x in made.iter().rev().skip(1).chain(blew.iter().rev().skip(1)) {
        assert!(
            *x > right_of_ran,
            "a stopped run at {x} left of a run that ran ({right_of_ran})"
        );
    }
}
