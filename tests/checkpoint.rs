#![allow(clippy::field_reassign_with_default)]
//! Checkpoints (`output.checkpoint_every`): a run continued from a snapshot
//! takes exactly the steps of the uninterrupted run, in the engine (every
//! scheme, with and without shear history, from the settle and from the
//! shot) and through `cannonball run` killed with SIGKILL after a
//! checkpoint and started again.

use std::path::{Path, PathBuf};

use cannonball::engine::run::Collect;
use cannonball::engine::{self, Phase, Sample, Sink, Snapshot};
use cannonball::exec::checkpoint::{self, CheckpointFile};
use cannonball::scenario::Params;
use cannonball::scenario::params::{Limit, Profile, Scheme, Tangential};
use cannonball::store;

mod common;
use common::bin;

fn tmp(tag: &str) -> common::Scratch {
    common::tmp_dir("ckpt", tag)
}

/// A small bed with a ball, short phases: enough contacts and list
/// rebuilds (the ball drops through the skin) in a few thousand steps.
fn scene(scheme: Scheme, tangential: Tangential) -> Params {
    let mut p = Params::default();
    p.bed.count = 120;
    p.container.side = 0.12;
    p.ball.diameter = 0.04;
    p.ball.mass = 0.3;
    p.ball.speed = 3.0;
    p.ball.gap = 0.005;
    p.settle.max_time = 0.06;
    p.settle.min_time = 0.06;
    p.stop.max_time = 0.05;
    p.stop.min_time = 0.05;
    p.output.sample_every = 2e-4;
    p.integrator.scheme = scheme;
    p.contact.tangential = tangential;
    p
}

/// Keeps samples; takes one snapshot after step `at` of phase `phase`.
struct Taker {
    samples: Vec<Sample>,
    phase: Phase,
    at: u64,
    polls: u64,
    current: Phase,
    taken: Option<(Snapshot, usize)>,
}

impl Sink for Taker {
    fn sample(&mut self, s: &Sample) {
        if s.phase != self.current {
            self.current = s.phase;
            self.polls = 0;
        }
        self.samples.push(*s);
    }
    fn checkpoints(&self) -> bool {
        true
    }
    fn checkpoint_due(&mut self, _: Phase, _: u64) -> bool {
        self.polls += 1;
        self.current == self.phase && self.polls == self.at && self.taken.is_none()
    }
    fn checkpoint(&mut self, snap: &Snapshot) {
        assert_eq!(snap.world.steps, self.at);
        self.taken = Some((snap.clone(), self.samples.len()));
    }
}

/// Bit-exact text of samples (Debug prints every f64 so it reads back to
/// the same bits).
fn bits(s: &[Sample]) -> String {
    format!("{s:?}")
}

/// Uninterrupted against snapshot at step `at` of `phase`, through the
/// checkpoint file's bytes, and resumed.
fn check_resume(p: &Params, phase: Phase, at: u64) {
    let what = format!(
        "{:?} {:?} from {} step {at}",
        p.integrator.scheme,
        p.contact.tangential,
        phase.name()
    );
    let mut plain = Collect::default();
    let (o_ref, bed_ref, w_ref) = engine::simulate(p, None, &mut plain).unwrap();
    let mut taker = Taker {
        samples: Vec::new(),
        phase,
        at,
        polls: 0,
        current: Phase::Settle,
        taken: None,
    };
    let (o_on, _, _) = engine::simulate(p, None, &mut taker).unwrap();
    // Taking a snapshot changes nothing in the run that takes it.
    assert_eq!(bits(&taker.samples), bits(&plain.samples), "{what}");
    assert_eq!(format!("{o_on:?}"), format!("{o_ref:?}"), "{what}");
    let (snap, n) = taker.taken.expect("no snapshot taken");
    let file = CheckpointFile {
        run_id: store::run_id(p),
        config: checkpoint::config_hash(p),
        crate_version: env!("CARGO_PKG_VERSION").into(),
        snapshot: snap,
        samples: taker.samples[..n].to_vec(),
        trajectory_len: 0,
    };
    let back = checkpoint::decode(&checkpoint::encode(&file).unwrap()).unwrap();
    let mut rest = Collect::default();
    let (o, bed, w) = engine::resume(p, back.snapshot, &mut rest).unwrap();
    let mut all = back.samples;
    all.extend(rest.samples);
    assert_eq!(all.len(), plain.samples.len(), "{what}");
    assert_eq!(bits(&all), bits(&plain.samples), "{what}: series differ");
    assert_eq!(format!("{o:?}"), format!("{o_ref:?}"), "{what}: outcome");
    assert_eq!(
        format!("{:?}", bed.bodies),
        format!("{:?}", bed_ref.bodies),
        "{what}: bed"
    );
    assert_eq!(format!("{:?}", w.beads.x), format!("{:?}", w_ref.beads.x));
    assert_eq!(format!("{:?}", w.large.v), format!("{:?}", w_ref.large.v));
    // The same neighbour-list and candidate builds, at the same steps (a
    // rebuild one step late leaves these scenes' forces as they are, but
    // not the counts).
    let c = |w: &engine::World| {
        (
            w.counters.steps,
            w.counters.list_builds,
            w.counters.candidate_builds,
        )
    };
    assert_eq!(c(&w), c(&w_ref), "{what}: counters");
}

#[test]
fn resumed_runs_are_bit_identical_for_every_scheme_and_history() {
    for scheme in Scheme::ALL {
        for t in [Tangential::Coulomb, Tangential::Paper] {
            let p = scene(scheme, t);
            // Late in the settle (beads resting on each other), and mid-shot
            // while the ball is in the bed.
            check_resume(&p, Phase::Settle, 4500);
            check_resume(&p, Phase::Shot, 3000);
        }
    }
}

/// Hertz–Mindlin with the EPSD rolling spring: two history vectors per
/// contact (the shear spring's and the rolling spring's), each carried
/// through the snapshot, a list rebuild and the walls, and the run resumed
/// bit-identically from the settle and the shot.
#[test]
fn resumed_hertz_runs_with_rolling_springs_are_bit_identical() {
    use cannonball::scenario::params::{MaterialSpec, Normal, Rolling};
    let mut p = scene(Scheme::Verlet, Tangential::Mindlin);
    p.contact.normal = Normal::Hertz;
    p.contact.rolling = Rolling::Epsd;
    p.materials.insert(
        "glass".into(),
        MaterialSpec {
            youngs_modulus: 5e7,
            poisson_ratio: 0.22,
            restitution: 0.5,
            friction: 0.3,
            rolling_friction: 0.1,
            density: None,
        },
    );
    p.bed.material = Some("glass".into());
    p.container.material = Some("glass".into());
    p.ball.material = Some("glass".into());
    let needs = engine::world::Model::from_params(&p).needs();
    assert_eq!(needs.history_width, 2);
    check_resume(&p, Phase::Settle, 4500);
    check_resume(&p, Phase::Shot, 3000);
}

#[test]
fn study_code_runs_resume_with_their_stop_window() {
    // The study's stop rule keeps the last `window` kinetic energies. With
    // a threshold no energy change reaches, the window freezes once full
    // (the study's rule keeps no energy while the condition holds) and the
    // phase ends at the first check after min_time, its detail quoting the
    // window's mean: a resumed run that lost the window would refill it
    // with later energies and quote another mean.
    // The scene above with the study's defaults (Beeman and paper friction
    // are the defaults; the profile brings its dt).
    let mut p = scene(Scheme::Beeman, Tangential::Paper);
    p.profile = Profile::StudyCode;
    p.integrator.dt = Params::defaults_for(Profile::StudyCode).integrator.dt;
    p.output.sample_every = 5e-4;
    p.settle.window_steps = 100;
    p.settle.min_time = 0.04;
    p.settle.max_time = 0.06;
    p.settle.ke_threshold = 1e3;
    p.stop.window_steps = 100;
    p.stop.min_time = 0.03;
    p.stop.max_time = 0.05;
    p.stop.ke_threshold = 1e3;
    // A bed settled for 0.04 s only, still moving, shot under the study's
    // scheme makes 5–7% of its available energy in the shot's first steps
    // (gain and residual): the default energy guards would stop it, and
    // this test is about the window, not the guards.
    p.stop.max_energy_gain = Limit::Off;
    p.stop.max_energy_residual = Limit::Off;
    let mut plain = Collect::default();
    let (o, _, _) = engine::simulate(&p, None, &mut plain).unwrap();
    for phase in [o.settle.as_ref().unwrap(), o.shot.as_ref().unwrap()] {
        assert!(
            phase.detail.contains("the study's rule"),
            "ends by the window: {phase:?}"
        );
    }
    // At dt = 5e-5 s: 800 settle steps and 600 shot steps before min_time.
    check_resume(&p, Phase::Settle, 700);
    check_resume(&p, Phase::Shot, 450);
}

/// Snapshots at every step of the shot; keeps the last one before the
/// first neighbour-list rebuild and the last before the first candidate
/// rebuild of the ball.
#[derive(Default)]
struct BeforeRebuild {
    steps: u64,
    in_shot: bool,
    prev: Option<Snapshot>,
    before_list: Option<Snapshot>,
    before_cand: Option<Snapshot>,
}

impl Sink for BeforeRebuild {
    fn sample(&mut self, s: &Sample) {
        self.in_shot = s.phase == Phase::Shot;
    }
    fn checkpoints(&self) -> bool {
        true
    }
    fn checkpoint_due(&mut self, _: Phase, _: u64) -> bool {
        self.in_shot
    }
    fn checkpoint(&mut self, snap: &Snapshot) {
        if let Some(prev) = &self.prev {
            if self.before_list.is_none() && snap.world.list_builds > prev.world.list_builds {
                self.before_list = Some(prev.clone());
            }
            if self.before_cand.is_none()
                && snap.world.candidate_builds > prev.world.candidate_builds
                && snap.world.list_builds == prev.world.list_builds
            {
                self.before_cand = Some(prev.clone());
            }
        }
        self.steps = snap.world.steps;
        self.prev = Some(snap.clone());
    }
}

#[test]
fn resuming_right_before_a_list_rebuild_is_bit_identical() {
    // The step after the snapshot rebuilds the list: that decision rests on
    // the distance moved since the last build, part of the snapshot.
    let p = scene(Scheme::Gear, Tangential::Coulomb);
    let mut t = BeforeRebuild::default();
    engine::simulate(&p, None, &mut t).unwrap();
    for snap in [t.before_list, t.before_cand] {
        let snap = snap.expect("no rebuild in the shot");
        check_resume(&p, Phase::Shot, snap.world.steps);
    }
}

#[test]
fn a_snapshot_restored_into_another_model_is_refused() {
    let p = scene(Scheme::Gear, Tangential::Coulomb);
    let mut taker = Taker {
        samples: Vec::new(),
        phase: Phase::Shot,
        at: 50,
        polls: 0,
        current: Phase::Settle,
        taken: None,
    };
    engine::simulate(&p, None, &mut taker).unwrap();
    let (snap, _) = taker.taken.unwrap();
    // Beeman keeps one history vector per body, Gear more: the layout
    // does not fit, and resume says so instead of running on garbage.
    let q = scene(Scheme::Beeman, Tangential::Coulomb);
    let e = engine::resume(&q, snap.clone(), &mut Collect::default()).unwrap_err();
    assert!(e.to_string().contains("hist"), "{e}");
    // No shear history in the frictionless paper model.
    let q = scene(Scheme::Gear, Tangential::Paper);
    let e = engine::resume(&q, snap, &mut Collect::default()).unwrap_err();
    assert!(e.to_string().contains("does not fit"), "{e}");
}

/// The partial folders of `out` (a run folder not there yet).
fn partials(out: &Path) -> Vec<PathBuf> {
    store::partials(out.parent().unwrap())
        .into_iter()
        .filter(|p| Some(p.name.as_str()) == out.file_name().and_then(|n| n.to_str()))
        .map(|p| p.path)
        .collect()
}

/// meta.json without what differs between any two runs (times, the
/// machine's throughput in the preflight's estimate).
fn meta_of(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("meta.json")).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let m = v.as_object_mut().unwrap();
    for k in [
        "wall_time_s",
        "particle_steps_per_second",
        "created_unix",
        "wall_time_min_s",
        "preflight",
        "git",
    ] {
        m.remove(k);
    }
    v
}

fn series_bits(dir: &Path) -> String {
    let df = store::read_parquet(&dir.join("series.parquet")).unwrap();
    bits(&store::samples_from_frame(&df).unwrap())
}

/// How the checkpointed run's `--out` folder is typed: as an absolute
/// path, or relative to the folder the run is started in.
#[derive(Clone, Copy, Debug)]
enum Out {
    Absolute,
    /// `ckpt`, from the folder it is in.
    Bare,
    /// `./ckpt`.
    DotSlash,
    /// `../ckpt`, from a folder beside it.
    DotDot,
}

/// Run `quick.toml` with `sets`, SIGKILL it once it has written a
/// checkpoint in the shot, run it again the same way (`--out` typed as
/// `form` says): it continues from the checkpoint, and its series, meta and
/// files equal the uninterrupted run's.
fn kill_and_continue(tag: &str, sets: &[&str], form: Out) {
    let d = tmp(tag);
    let scenario = concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/quick.toml");
    let beside = d.join("beside");
    std::fs::create_dir_all(&beside).unwrap();
    let args = |out: &Path, ckpt: bool| {
        let mut c = bin();
        c.arg("run").arg(scenario).arg("--out");
        match (ckpt, form) {
            (false, _) | (true, Out::Absolute) => c.arg(out),
            (true, Out::Bare) => c.current_dir(&d).arg("ckpt"),
            (true, Out::DotSlash) => c.current_dir(&d).arg("./ckpt"),
            (true, Out::DotDot) => c.current_dir(&beside).arg("../ckpt"),
        };
        c.args(["-j", "1"]);
        for s in sets {
            c.args(["--set", s]);
        }
        if ckpt {
            // Checkpoints only where the test's kill asks for one (below),
            // none by the clock.
            c.args(["--set", "output.checkpoint_every=1e6"]);
        }
        c
    };
    let plain = d.join("plain");
    let o = args(&plain, false).output().unwrap();
    assert!(plain.join("meta.json").exists(), "{o:?}");
    let out = d.join("ckpt");
    // Killed at a step this test chooses, not by a race with the clock
    // (`CANNONBALL_TEST_DIE_AT`): a checkpoint of the shot at 0.1 s (a
    // settle checkpoint would do as well; the shot's is the harder case: it
    // carries the bed), then death at 0.15 s, after trajectory frames the
    // continued run must not keep (it writes them again). Well before the
    // run's end: the Beeman run's 20 m/s impact throws a bead out of the
    // box near shot t = 0.25 s (when exactly moves with the last bits of
    // the force sums: 0.251 s before the in-block sums, 0.246 s since).
    let o = args(&out, true)
        .env("CANNONBALL_TEST_DIE_AT", "shot:10000:15000")
        .output()
        .unwrap();
    {
        use std::os::unix::process::ExitStatusExt;
        assert_eq!(
            o.status.signal(),
            Some(9),
            "the run was to die by SIGKILL: {o:?}"
        );
    }
    let traj = sets
        .iter()
        .any(|s| s.starts_with("output.trajectory_every"));
    let ckpt: Vec<_> = partials(&out)
        .iter()
        .filter_map(|p| {
            let f = checkpoint::decode(&std::fs::read(p.join(checkpoint::FILE)).ok()?).ok()?;
            let len = std::fs::metadata(p.join("trajectory.xyz")).map_or(0, |m| m.len());
            Some((
                f.snapshot.phase,
                f.snapshot.world.steps,
                len > f.trajectory_len,
            ))
        })
        .collect();
    assert_eq!(
        ckpt,
        [(Phase::Shot, 10000, traj)],
        "one checkpoint, at the shot's step 10000 (frames after it: {traj})"
    );
    assert!(!out.exists(), "the killed run was stored");
    let left = partials(&out);
    assert_eq!(left.len(), 1, "{left:?}");
    // A second killed writer's leftover (this host, a pid that no process
    // can have): the continued run must clear it too.
    let name = left[0].file_name().unwrap().to_str().unwrap();
    let host = name.rsplitn(3, '-').nth(2).unwrap();
    std::fs::create_dir(left[0].with_file_name(format!("{host}-4194399-0"))).unwrap();
    assert_eq!(partials(&out).len(), 2);
    let o = args(&out, true).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success() || o.status.code() == Some(1), "{err}");
    assert!(
        err.contains("continues from its checkpoint at shot"),
        "{err}"
    );
    assert!(out.join("meta.json").exists(), "{err}");
    // The folder it continued from and the other leftover were this
    // host's, their writers dead: gone.
    assert!(partials(&out).is_empty(), "{:?}", partials(&out));
    assert!(!out.join(checkpoint::FILE).exists());
    assert_eq!(series_bits(&out), series_bits(&plain), "series differ");
    assert_eq!(meta_of(&out), meta_of(&plain), "meta differs");
    for f in ["bed.xyz", "final.xyz", "trajectory.xyz"] {
        let (a, b) = (plain.join(f), out.join(f));
        assert_eq!(a.exists(), b.exists(), "{f}");
        if a.exists() {
            assert!(
                std::fs::read(&a).unwrap() == std::fs::read(&b).unwrap(),
                "{f} differs"
            );
        }
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_killed_beeman_run_with_friction_continues_bit_identically() {
    kill_and_continue(
        "beeman",
        &[
            "integrator.scheme=\"beeman\"",
            "contact.tangential=\"coulomb\"",
            "output.trajectory_every=0.01",
        ],
        Out::Absolute,
    );
}

#[test]
fn a_killed_gear_run_with_friction_continues_bit_identically() {
    kill_and_continue(
        "gear",
        &[
            "integrator.scheme=\"gear\"",
            "contact.tangential=\"coulomb\"",
        ],
        Out::Absolute,
    );
}

/// The forms a user types: `--out part` once started over and left the
/// killed run's partial folder behind (the parent of a bare name is the
/// empty path, where no partial folder was looked for).
#[test]
fn a_killed_run_continues_whatever_form_its_out_folder_is_typed_in() {
    for (tag, form) in [
        ("bare", Out::Bare),
        ("dotslash", Out::DotSlash),
        ("dotdot", Out::DotDot),
    ] {
        kill_and_continue(tag, &[], form);
    }
}

/// A tiny scene run by `cannonball run` (4000 shot steps), for the
/// choice among checkpoints.
const TINY: &str = r#"
name = "choice"
seed = 3
[box]
side = 0.12
[bed]
count = 80
[ball]
diameter = 0.05
mass = 0.5
[contact]
tangential = "coulomb"
[settle]
min_time = 0.02
max_time = 0.05
[stop]
min_time = 0.02
max_time = 0.04
"#;

/// `cannonball run t.toml --out <out>` in `d` with checkpoints on (none by
/// the clock) and `sets`; killed after shot step `die` when given, with a
/// checkpoint there.
fn tiny_run(d: &Path, out: &str, sets: &[&str], die: Option<u64>) -> std::process::Output {
    let mut c = bin();
    c.current_dir(d)
        .args(["run", "t.toml", "--out", out, "-j", "1"])
        .args(["--set", "output.checkpoint_every=1e6"]);
    for s in sets {
        c.args(["--set", s]);
    }
    if let Some(at) = die {
        c.env("CANNONBALL_TEST_DIE_AT", format!("shot:{at}"));
    }
    let o = c.output().unwrap();
    if die.is_some() {
        use std::os::unix::process::ExitStatusExt;
        assert_eq!(o.status.signal(), Some(9), "to die by SIGKILL: {o:?}");
    } else {
        assert!(d.join(out).join("meta.json").exists(), "{o:?}");
    }
    o
}

/// The shot step of the checkpoint in partial folder `p`.
fn step_of(p: &Path) -> u64 {
    let f = checkpoint::decode(&std::fs::read(p.join(checkpoint::FILE)).unwrap()).unwrap();
    assert_eq!(f.snapshot.phase, Phase::Shot);
    f.snapshot.world.steps
}

/// `p` renamed to the partial folder of its run written by `host`, `pid`.
fn as_writer(p: &Path, host: &str, pid: u64) -> PathBuf {
    let name = p.file_name().unwrap().to_str().unwrap();
    let run = name.split(".partial-").next().unwrap();
    let to = p.with_file_name(format!("{run}.partial-{host}-{pid}-0"));
    std::fs::rename(p, &to).unwrap();
    to
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
    }
}

#[test]
fn a_checkpoint_of_another_configuration_or_version_is_passed_over() {
    let d = tmp("otherconfig");
    std::fs::write(d.join("t.toml"), TINY).unwrap();
    tiny_run(&d, "plain", &[], None);
    // Into the same folder name: a run of other physics (another run id),
    // and one of this run's id whose output differs (another
    // configuration: the checkpoint's series is sampled otherwise).
    for (out, set, why) in [
        ("c", "bead.gamma=150", "it is of run "),
        (
            "s",
            "output.sample_every=2e-3",
            "it was written for another configuration",
        ),
    ] {
        tiny_run(&d, out, &[set], Some(2000));
        let left = partials(&d.join(out));
        assert_eq!(left.len(), 1);
        let name = left[0].file_name().unwrap().to_str().unwrap().to_string();
        let o = tiny_run(&d, out, &[], None);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.lines().any(|l| l.starts_with("passed over ")
                && l.contains(&format!("{name}/checkpoint.bin: {why}")))
                && !err.contains("continues from its checkpoint"),
            "{set}: {err}"
        );
        assert_eq!(
            series_bits(&d.join(out)),
            series_bits(&d.join("plain")),
            "{set}"
        );
    }
    // This run's own checkpoint, written by another version.
    tiny_run(&d, "v", &[], Some(2000));
    let left = partials(&d.join("v"));
    let path = left[0].join(checkpoint::FILE);
    let mut f = checkpoint::decode(&std::fs::read(&path).unwrap()).unwrap();
    f.crate_version = "0.0.1-other".into();
    std::fs::write(&path, checkpoint::encode(&f).unwrap()).unwrap();
    let name = left[0].file_name().unwrap().to_str().unwrap().to_string();
    let o = tiny_run(&d, "v", &[], None);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.lines().any(|l| l.starts_with("passed over ")
            && l.contains(&format!(
                "{name}/checkpoint.bin: it was written by version 0.0.1-other"
            )))
            && !err.contains("continues from its checkpoint"),
        "{err}"
    );
    assert_eq!(series_bits(&d.join("v")), series_bits(&d.join("plain")));
    // The passed-over folders were this host's, their writers dead: gone
    // once the run is stored.
    for out in ["c", "s", "v"] {
        assert!(
            partials(&d.join(out)).is_empty(),
            "{out}: {:?}",
            partials(&d.join(out))
        );
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn of_several_checkpoints_the_most_advanced_is_continued_from() {
    let d = tmp("advanced");
    std::fs::write(d.join("t.toml"), TINY).unwrap();
    tiny_run(&d, "plain", &[], None);
    let out = d.join("m");
    let host = store::host();
    // A checkpoint at shot step 1000, kept as two dead writers' folders
    // (pids no process can have) that sort before and after any other.
    tiny_run(&d, "m", &[], Some(1000));
    let first = partials(&out);
    assert_eq!(first.len(), 1);
    let early = as_writer(&first[0], host, 100_000_000);
    let late = early.with_file_name(format!(".m.partial-{host}-999999999-0"));
    copy_dir(&early, &late);
    // A run that continues from one of them and dies at step 3000, with
    // its checkpoint there.
    tiny_run(&d, "m", &[], Some(3000));
    let mut steps: Vec<u64> = partials(&out).iter().map(|p| step_of(p)).collect();
    steps.sort();
    assert_eq!(steps, [1000, 3000], "{:?}", partials(&out));
    // Step 1000 again as the first and the last folder listed.
    copy_dir(&late, &early);
    let listed: Vec<u64> = partials(&out).iter().map(|p| step_of(p)).collect();
    assert_eq!(
        (listed.len(), listed[0], listed[2]),
        (3, 1000, 1000),
        "{listed:?}"
    );
    // The next run takes step 3000, whichever folder sorts first.
    let o = tiny_run(&d, "m", &[], None);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("continues from its checkpoint at shot t = 0.030000 s (step 3000)"),
        "{err}"
    );
    assert_eq!(series_bits(&out), series_bits(&d.join("plain")));
    assert_eq!(meta_of(&out), meta_of(&d.join("plain")));
    assert!(partials(&out).is_empty(), "{:?}", partials(&out));
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn another_hosts_checkpoint_is_continued_from_and_never_deleted() {
    let d = tmp("otherhost");
    std::fs::write(d.join("t.toml"), TINY).unwrap();
    tiny_run(&d, "plain", &[], None);
    let out = d.join("h");
    tiny_run(&d, "h", &[], Some(2000));
    // As if a node of the cluster wrote it (its writer may be alive).
    let theirs = as_writer(&partials(&out)[0], "elsewhere_node", 1);
    let bytes = std::fs::read(theirs.join(checkpoint::FILE)).unwrap();
    let o = tiny_run(&d, "h", &[], None);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("continues from its checkpoint at shot t = 0.020000 s (step 2000)")
            && err.contains(".h.partial-elsewhere_node-1-0"),
        "{err}"
    );
    assert_eq!(series_bits(&out), series_bits(&d.join("plain")));
    assert_eq!(meta_of(&out), meta_of(&d.join("plain")));
    // Read, copied, never written, renamed or removed.
    assert_eq!(partials(&out), std::slice::from_ref(&theirs));
    assert!(std::fs::read(theirs.join(checkpoint::FILE)).unwrap() == bytes);
    let _ = std::fs::remove_dir_all(&d);
}
