#![allow(clippy::field_reassign_with_default)]
//! The Hertz normal law with the Tsuji dashpot, against closed
//! forms computed here from E, ν, R and m (not from the engine's own): the
//! undamped collision's contact time and largest overlap for every scheme,
//! the restitution that the materials ask for over two decades of impact
//! speed, the energy balance of a bed, and the scenario errors of the
//! material style.

mod common;

use cannonball::engine::contact::{HertzShape, hertz_damping};
use cannonball::engine::run::Collect;
use cannonball::engine::simulate;
use cannonball::scenario::Params;
use cannonball::scenario::params::{MassRule, MaterialSpec, Normal, Scheme, Tangential};
use common::*;

const GLASS: MaterialSpec = MaterialSpec {
    youngs_modulus: 5e7,
    poisson_ratio: 0.22,
    restitution: 1.0,
    friction: 0.0,
    rolling_friction: 0.0,
    density: None,
};

/// A scene under the Hertz law, every body of material `m`.
fn hertz(mut p: Params, m: MaterialSpec) -> Params {
    p.contact.normal = Normal::Hertz;
    p.contact.tangential = Tangential::None;
    p.materials.insert("glass".into(), m);
    p.bed.material = Some("glass".into());
    p.container.material = Some("glass".into());
    p.ball.material = Some("glass".into());
    p
}

/// The two-bead probe of 5 mm glass beads meeting at `v`, `steps` steps per
/// undamped contact time.
fn probe(scheme: Scheme, m: MaterialSpec, v: f64, clamp: bool, steps: f64, seed: u64) -> Params {
    let mut p = hertz(Params::default(), m);
    p.probe.collision = true;
    p.probe.speed = v;
    p.bed.d_lo = 0.005;
    p.bed.d_hi = 0.005;
    p.bed.mass_rule = MassRule::Density;
    p.bed.density = 2500.0;
    p.contact.clamp = clamp;
    p.integrator.scheme = scheme;
    p.integrator.dt = closed_forms(&p, v).0 / steps;
    p.stop.max_time = 100.0 * closed_forms(&p, v).0;
    p.seed = seed;
    p
}

/// ∫₀¹ (1 − u^{5/2})^{−1/2} du, by the midpoint rule in w (u = 1 − w²,
/// which takes the singularity at u = 1 away).
fn hertz_integral() -> f64 {
    let n = 200_000;
    let h = 1.0 / n as f64;
    (0..n)
        .map(|k| {
            let w = (k as f64 + 0.5) * h;
            let u: f64 = 1.0 - w * w;
            2.0 * w / (1.0 - u.powf(2.5)).sqrt() * h
        })
        .sum()
}

/// (contact time, largest overlap) of the undamped collision of the
/// probe's two beads at speed `v`: E* = E / (2 (1 − ν²)), R* = R/2,
/// m* = m/2, ξ_max = (15 m* v² / (16 E* √R*))^{2/5}, t_c = 2 I ξ_max / v.
fn closed_forms(p: &Params, v: f64) -> (f64, f64) {
    let m = &p.materials["glass"];
    let e_star = m.youngs_modulus / (2.0 * (1.0 - m.poisson_ratio * m.poisson_ratio));
    let r_star = 0.25 * p.bed.d_lo;
    let m_star = 0.5 * p.bed.mass_of(p.bed.d_lo);
    let xi = (15.0 * m_star * v * v / (16.0 * e_star * r_star.sqrt())).powf(0.4);
    (2.0 * hertz_integral() * xi / v, xi)
}

#[test]
fn the_hertz_integral_is_the_one_of_the_textbook_contact_time() {
    // t_c = 2.87 (m*² / (R* E*² v))^{1/5} (Johnson, Contact Mechanics §11.4):
    // 2 I (15/16)^{2/5} = 2.868.
    let c = 2.0 * hertz_integral() * (15.0f64 / 16.0).powf(0.4);
    assert!((c - 2.868).abs() < 1e-3, "{c}");
}

#[test]
fn the_undamped_hertz_collision_has_its_closed_form_time_and_overlap_for_every_scheme() {
    for scheme in schemes() {
        for seed in 1..=3 {
            let v = 0.5;
            let p = probe(scheme, GLASS, v, false, 200.0, seed);
            let (tc, xi) = closed_forms(&p, v);
            let (o, _, _) = simulate(&p, None, &mut Collect::default()).unwrap();
            let m = o.collision.expect("a probe measures the collision");
            let (t, x, e) = (
                m.contact_time.unwrap(),
                m.max_overlap.unwrap(),
                m.restitution.unwrap(),
            );
            println!(
                "{scheme:?} seed {seed}: t_c {t:.6e} (closed form {tc:.6e}), ξ_max {x:.6e} ({xi:.6e}), e {e:.6}"
            );
            assert!(rel(t, tc) < 0.01, "{scheme:?}: t_c {t} against {tc}");
            assert!(rel(x, xi) < 0.01, "{scheme:?}: ξ_max {x} against {xi}");
            assert!((e - 1.0).abs() < 0.01, "{scheme:?}: e {e}");
            // The engine's own closed forms are these.
            assert!(rel(m.contact_time_exact, tc) < 1e-6);
            assert!(rel(m.max_overlap_exact, xi) < 1e-9);
        }
    }
}

#[test]
fn the_hertz_restitution_is_the_requested_one_over_two_decades_of_impact_speed() {
    for clamp in [false, true] {
        for e in [0.9, 0.5, 0.2] {
            let m = MaterialSpec {
                restitution: e,
                ..GLASS
            };
            for scheme in schemes() {
                for v in [0.01, 0.1, 1.0] {
                    let p = probe(scheme, m, v, clamp, 200.0, 7);
                    let (o, _, _) = simulate(&p, None, &mut Collect::default()).unwrap();
                    let got = o.collision.unwrap().restitution.unwrap();
                    println!("clamp {clamp} e {e} {scheme:?} v {v}: {got:.5}");
                    assert!(
                        rel(got, e) < 0.02,
                        "clamp {clamp}, {scheme:?} at {v} m/s: e = {got}, asked {e}"
                    );
                }
            }
        }
    }
}

#[test]
fn the_tsuji_closed_form_gives_e_unclamped_and_the_clamp_takes_its_own_coefficient() {
    // The shape of the impact (RK4 at 16 000 steps per contact) against e.
    for e in [0.95, 0.8, 0.5, 0.2, 0.05] {
        let free = HertzShape::of(hertz_damping(e, false), false);
        assert!((free.restitution - e).abs() < 1e-5, "{e}: {free:?}");
        let clamped = HertzShape::of(hertz_damping(e, true), true);
        assert!((clamped.restitution - e).abs() < 1e-6, "{e}: {clamped:?}");
        // The unclamped coefficient under the clamp bounces higher.
        let wrong = HertzShape::of(hertz_damping(e, false), true).restitution;
        // (0.9505 for 0.95; 0.55 for 0.5, 0.21 for 0.05.)
        let more = if e <= 0.5 { 0.04 } else { 0.0 };
        assert!(wrong > e + more, "{e}: {wrong}");
    }
    // No dashpot at e = 1; the undamped shape's own closed forms.
    assert_eq!(hertz_damping(1.0, true), 0.0);
    let s = HertzShape::of(0.0, false);
    let xi = 1.25f64.powf(0.4);
    assert!((s.max_overlap - xi).abs() < 1e-9, "{s:?}");
    assert!(
        (s.duration - 2.0 * hertz_integral() * xi).abs() < 1e-6,
        "{s:?}"
    );
    assert!((s.restitution - 1.0).abs() < 1e-9, "{s:?}");
}

/// 64 glass beads dropped into a box under gravity (e = 0.5, no
/// friction): the pairs' dissipation is their dashpots' alone (the
/// remainder the book calls friction stays at the integrator's error: the
/// Hertz springs' trapezoid error is corrected at every step in touch, not
/// only where a contact begins or ends), and the energy balance closes.
#[test]
fn a_frictionless_hertz_bed_dissipates_by_its_dashpots_alone_and_closes_its_energy() {
    let mut p = hertz(
        Params::default(),
        MaterialSpec {
            restitution: 0.5,
            ..GLASS
        },
    );
    p.container.side = 0.04;
    p.bed.count = 64;
    p.bed.d_lo = 0.004;
    p.bed.d_hi = 0.006;
    p.bed.mass_rule = MassRule::Density;
    p.bed.density = 2500.0;
    p.ball.enabled = false;
    p.settle.enabled = false;
    p.integrator.scheme = Scheme::Verlet;
    p.integrator.dt = 5e-6;
    p.stop.min_time = 0.1;
    p.stop.max_time = 0.1;
    let mut c = Collect::default();
    let (o, _, _) = simulate(&p, None, &mut c).unwrap();
    let e = o.shot.unwrap().energy;
    let last = c.samples.last().unwrap().obs;
    println!("{e:?}, {} contacts at the end", last.contacts);
    assert!(
        last.contacts > 50,
        "the beads must be in contact: {}",
        last.contacts
    );
    assert!(e.dashpot_j > 0.1 * e.available_j, "{e:?}");
    // The remainder (−0.9% here, −0.5% for the linear law on the same
    // bed) is the dashpots' count by their power at the step's velocity
    // against the work's trapezoid, and the normal turning within a step.
    assert!(
        e.friction_j.abs() < 0.02 * e.dashpot_j,
        "frictionless pairs booked {:.3e} J beside their dashpots' {:.3e} J",
        e.friction_j,
        e.dashpot_j
    );
    assert!(e.max_residual_ratio < 1e-3, "{e:?}");
}

/// The book of one near-elastic collision (e = 0.999, head on: the normal
/// does not turn, so nothing but the dashpot dissipates): at 20 steps per
/// contact the pairs' remainder beside the dashpot's count stays under 3%
/// of it for every scheme. Were the Hertz springs' trapezoid error
/// corrected only where the contact begins and ends (as a linear spring's
/// needs), it would be booked as dissipation: 21% under velocity Verlet.
#[test]
fn a_hertz_collision_books_its_dashpot_and_nothing_else() {
    let m = MaterialSpec {
        restitution: 0.999,
        ..GLASS
    };
    for scheme in schemes() {
        for seed in 1..=3 {
            let p = probe(scheme, m, 0.5, false, 20.0, seed);
            let (o, _, _) = simulate(&p, None, &mut Collect::default()).unwrap();
            let e = o.shot.unwrap().energy;
            println!(
                "{scheme:?} seed {seed}: remainder {:.3e} J, dashpot {:.3e} J, residual {:.2e}",
                e.friction_j, e.dashpot_j, e.max_residual_ratio
            );
            assert!(e.dashpot_j > 0.0);
            assert!(
                e.friction_j.abs() < 0.03 * e.dashpot_j,
                "{scheme:?} seed {seed}: {e:?}"
            );
        }
    }
}

/// A Hertz scenario of glass beads and a steel ball in a glass-lined box,
/// with `extra` appended.
fn scenario(extra: &str) -> String {
    format!(
        r#"[bed]
count = 10
material = "glass"
[ball]
material = "steel"
[box]
material = "glass"
[contact]
normal = "hertz"
tangential = "none"
[materials.glass]
youngs_modulus = 5e7
poisson_ratio = 0.22
restitution = 0.8
[materials.steel]
youngs_modulus = 2e11
poisson_ratio = 0.3
restitution = 0.9
{extra}"#
    )
}

#[test]
fn the_material_style_takes_no_linear_key_and_names_what_is_wrong_with_its_line() {
    // The scenario as written loads, and its pairs are the materials'.
    let s =
        cannonball::scenario::load_str(&scenario(""), std::path::Path::new("s.toml"), &[]).unwrap();
    let m = cannonball::engine::world::Model::from_params(&s.params);
    let e_star = 1.0 / (2.0 * (1.0 - 0.22f64.powi(2)) / 5e7);
    assert!(rel(m.bead_bead.kn, 4.0 / 3.0 * e_star) < 1e-12);
    let e_lb = 1.0 / ((1.0 - 0.22f64.powi(2)) / 5e7 + (1.0 - 0.3f64.powi(2)) / 2e11);
    assert!(rel(m.ball_bead.kn, 4.0 / 3.0 * e_lb) < 1e-12);
    assert_eq!(
        m.ball_bead.gamma,
        hertz_damping((0.8f64 * 0.9).sqrt(), false)
    );
    // A linear-law key in the file: its line.
    let e = load_err(&scenario("[bead]\nkn = 1e5\n"), &[]);
    assert!(e.contains("s.toml:20:") && e.contains("bead.kn"), "{e}");
    assert!(e.contains("[materials]"), "{e}");
    // ... or on the command line.
    let e = load_err(&scenario(""), &["ball.wall_gamma=300"]);
    assert!(e.starts_with("--set ball.wall_gamma"), "{e}");
    // At its built-in value it is let through: a run's resolved
    // config.toml, which holds every key, loads back.
    cannonball::scenario::load_str(
        &scenario(""),
        std::path::Path::new("s.toml"),
        &["ball.wall_gamma=200".into()],
    )
    .unwrap();
    let resolved = toml::to_string(&s.params).unwrap();
    let again = cannonball::scenario::load_str(&resolved, std::path::Path::new("config.toml"), &[])
        .unwrap();
    assert_eq!(again.params, s.params);
    // A material no table defines, with the ones there are.
    let e = load_err(
        &scenario("").replace("material = \"steel\"", "material = \"stel\""),
        &[],
    );
    assert!(
        e.contains("s.toml:5:") && e.contains("ball.material") && e.contains("\"steel\""),
        "{e}"
    );
    // A body the scene has without a material.
    let e = load_err(
        &scenario("").replace("[box]\nmaterial = \"glass\"\n", ""),
        &[],
    );
    assert!(
        e.contains("box.material") && e.contains("walls and floor"),
        "{e}"
    );
    // ... which a scene without walls does not need.
    let t = scenario("").replace(
        "[box]\nmaterial = \"glass\"\n",
        "[box]\nwalls = false\nfloor = false\n",
    );
    cannonball::scenario::load_str(&t, std::path::Path::new("s.toml"), &[]).unwrap();
    // Materials under the linear law.
    let e = load_err(
        &scenario("").replace("normal = \"hertz\"", "normal = \"hooke\""),
        &[],
    );
    assert!(
        e.contains("bed.material") && e.contains("only the Hertz law"),
        "{e}"
    );
    // A tangential law that takes a linear k_t.
    let e = load_err(
        &scenario("").replace("tangential = \"none\"", "tangential = \"coulomb\""),
        &[],
    );
    assert!(e.contains("contact.tangential"), "{e}");
    // Out-of-range material values, each with its key.
    for (from, to, key) in [
        (
            "poisson_ratio = 0.3",
            "poisson_ratio = 0.5",
            "materials.steel.poisson_ratio",
        ),
        (
            "restitution = 0.8",
            "restitution = 0.0",
            "materials.glass.restitution",
        ),
        (
            "restitution = 0.8",
            "restitution = 1.01",
            "materials.glass.restitution",
        ),
        (
            "youngs_modulus = 5e7",
            "youngs_modulus = -5e7",
            "materials.glass.youngs_modulus",
        ),
    ] {
        let e = load_err(&scenario("").replace(from, to), &[]);
        assert!(e.contains(key) && e.contains("s.toml:"), "{e}");
    }
    // An unknown key of a material: the typo's line.
    let e = load_err(
        &scenario("").replace("poisson_ratio = 0.22", "poisson = 0.22"),
        &[],
    );
    assert!(e.contains("s.toml:13:") && e.contains("poisson"), "{e}");
}

/// A resting column of ten beads on the floor (as `tests/numerics.rs`'s,
/// side walls off, no friction), every body glass (e = 0.5), at `fraction`
/// of the preflight's predicted limit for `steps` steps.
fn column(scheme: Scheme, fraction: f64, steps: u64) -> (cannonball::engine::StopReason, f64) {
    let mut p = hertz(
        Params::default(),
        MaterialSpec {
            restitution: 0.5,
            ..GLASS
        },
    );
    let (d, m) = (0.02, 0.05);
    p.container.walls = false;
    p.ball.enabled = false;
    p.ball.material = None;
    p.settle.enabled = false;
    p.integrator.scheme = scheme;
    p.integrator.dt_limit_fraction = Some(fraction);
    p.output.sample_every = 1e-4;
    p.bodies = (0..10)
        .map(|k| bead_spec([0.2, 0.2, 0.5 * d + k as f64 * d], [0.0; 3], d, m))
        .collect();
    cannonball::engine::preflight::resolve_dt(&mut p).unwrap();
    let dt = p.integrator.dt;
    p.stop.max_time = steps as f64 * dt;
    p.stop.min_time = p.stop.max_time;
    p.stop.ke_threshold = 0.0;
    p.stop.delta_threshold = 0.0;
    let (o, _, _) = simulate(&p, None, &mut Collect::default()).unwrap();
    (o.shot.unwrap().reason, dt)
}

/// The preflight takes a Hertz pair's stiffness at the largest overlap of
/// the scene's fastest impact (here a free fall from the column's top,
/// 2 m/s): a resting column, whose contacts sit at the static overlap
/// (ω ∝ ξ^{1/4}), is stable past it, up to the limit of its static
/// overlaps, 1.81 times the predicted one (measured: 1.76-1.80, below).
/// Below the predicted limit it must never blow up, nor at 1.6 times it;
/// at 2.0 times it must (a window that pins the linearisation's ξ^{1/4}).
#[test]
fn a_hertz_column_is_stable_up_to_its_static_limit_and_unstable_past_it() {
    use cannonball::engine::StopReason;
    for s in schemes() {
        for f in [0.9, 1.6] {
            let (r, dt) = column(s, f, 50_000);
            assert_eq!(
                r,
                StopReason::TimeLimit,
                "{s:?} at {f} of the limit (dt = {dt:e})"
            );
        }
        let (r, dt) = column(s, 2.0, 50_000);
        assert_eq!(
            r,
            StopReason::Unstable,
            "{s:?} at 2.0 of the limit (dt = {dt:e})"
        );
    }
}

/// Where the Hertz column really goes unstable, against the predicted limit
/// and against the limit its static overlaps give (`cargo test --release
/// --test hertz measured_hertz_column_limits -- --ignored --nocapture`).
#[test]
#[ignore]
fn measured_hertz_column_limits() {
    use cannonball::engine::StopReason;
    // The bottom contact carries the weight of 9.5 beads (the floor's: 10);
    // its dF/dξ = (3/2) K √ξ_s with ξ_s = (F/K)^{2/3}, against the
    // preflight's (3/2) K √ξ_max at the 2 m/s of a fall from the top.
    let m = GLASS;
    let e_wall = 1.0 / (2.0 * (1.0 - m.poisson_ratio.powi(2)) / m.youngs_modulus);
    let k_wall = 4.0 / 3.0 * e_wall * 0.01f64.sqrt();
    let xi_s = (10.0 * 0.05 * 9.81 / k_wall).powf(2.0 / 3.0);
    let v = (2.0 * 9.81 * 0.19f64).sqrt();
    let xi_max = (1.25 * 0.05 * v * v / k_wall).powf(0.4);
    let expected = (xi_max / xi_s).powf(0.25);
    for s in schemes() {
        let bad = |f: f64| {
            matches!(
                column(s, f, 50_000).0,
                StopReason::Unstable | StopReason::Escaped
            )
        };
        assert!(bad(8.0), "{s:?} still stable at 8.0");
        let (lo, hi) = bisect_bad(0.9, 8.0, |lo| 0.01 * lo, bad);
        println!(
            "{s:?}: the Hertz column goes unstable between {lo:.3} and {hi:.3} of the predicted limit; its static overlaps give {expected:.3}"
        );
    }
}

#[test]
fn check_of_glass_steel_prints_each_pairs_rayleigh_time_and_passes() {
    let d = tmp_dir("hertz", "check");
    let scen = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/glass-steel.toml");
    let out = cb(&["check", scen.to_str().unwrap()], &d);
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // The beads' Rayleigh time, π R √(ρ/G) / (0.1631 ν + 0.8766), by hand
    // for the lightest (d = 4.5 mm, 2500 kg/m³, E = 50 MPa, ν = 0.22).
    let g: f64 = 5e7 / (2.0 * 1.22);
    let t = std::f64::consts::PI * 0.00225 * (2500.0 / g).sqrt() / (0.1631 * 0.22 + 0.8766);
    let line = text
        .lines()
        .find(|l| l.contains("bead-bead (lightest") && l.contains("Rayleigh time"))
        .unwrap_or_else(|| panic!("{text}"));
    assert!(
        line.contains(&format!("{t:.3e}")),
        "{line} (expected {t:.3e})"
    );
    assert!(text.contains("verdict: ok"), "{text}");
    // The steel ball's own Rayleigh time is a note, not a verdict.
    assert!(text.contains("ok: ball-wall: dt is"), "{text}");
}
/// A glass bed above the serial threshold (1500 beads: the parallel region,
/// its chunks and the spatial renumbering all run) under the Hertz law,
/// settled and shot: every sample bit-identical on 1, 2 and 3 threads.
#[test]
fn hertz_runs_are_bit_identical_at_one_two_and_three_threads() {
    for (clamp, scheme) in [(false, Scheme::Beeman), (true, Scheme::Verlet)] {
        let mut p = hertz(
            Params::default(),
            MaterialSpec {
                restitution: 0.5,
                ..GLASS
            },
        );
        p.seed = 4;
        p.bed.count = 1500;
        p.container.side = 0.2;
        p.bed.d_lo = 0.008;
        p.bed.d_hi = 0.012;
        p.bed.mass_rule = MassRule::Density;
        p.bed.density = 2500.0;
        p.ball.diameter = 0.05;
        p.ball.mass = 0.5;
        p.ball.speed = 5.0;
        p.contact.clamp = clamp;
        p.integrator.scheme = scheme;
        p.settle.min_time = 0.1;
        p.settle.max_time = 0.1;
        p.stop.min_time = 0.03;
        p.stop.max_time = 0.03;
        let a = series(&p, 1);
        assert!(a.iter().any(|s| s.obs.contacts > 1000), "too few contacts");
        assert!(a.iter().any(|s| s.obs.ball.is_some_and(|b| b.speed > 0.0)));
        assert_eq!(a, series(&p, 2), "clamp {clamp}, {scheme:?}");
        assert_eq!(a, series(&p, 3), "clamp {clamp}, {scheme:?}");
    }
}

/// A sweep over a material's values: the axis is the scenario's own key,
/// each point's pair takes its value, and a bed is settled again only when
/// the beads' or the box's material changes (the ball's alone shares beds).
#[test]
fn a_sweep_over_materials_settles_a_bed_per_bead_material_and_shares_it_across_the_balls() {
    let plan = |axis: &str| {
        let text = scenario(&format!("[sweep]\n\"{axis}\" = [0.5, 0.9]\n"));
        let sc =
            cannonball::scenario::load_str(&text, std::path::Path::new("s.toml"), &[]).unwrap();
        cannonball::plan::expand(&sc).unwrap()
    };
    let beads = plan("materials.glass.restitution");
    assert_eq!(beads.runs.len(), 2);
    let e: Vec<f64> = beads
        .runs
        .iter()
        .map(|r| r.params.materials["glass"].restitution)
        .collect();
    assert_eq!(e, [0.5, 0.9]);
    let m: Vec<_> = beads
        .runs
        .iter()
        .map(|r| {
            cannonball::engine::world::Model::from_params(&r.params)
                .bead_bead
                .gamma
        })
        .collect();
    assert_eq!(m[0], hertz_damping(0.5, false));
    assert_eq!(m[1], hertz_damping(0.9, false));
    assert_ne!(beads.runs[0].bed_key, beads.runs[1].bed_key);
    assert_eq!(beads.beds(), 2);
    let ball = plan("materials.steel.restitution");
    assert_eq!(ball.runs[0].bed_key, ball.runs[1].bed_key);
    assert_eq!(ball.beds(), 1);
    // An axis over a material the scenario does not have is unknown.
    let text = scenario("[sweep]\n\"materials.brass.restitution\" = [0.5]\n");
    let sc = cannonball::scenario::load_str(&text, std::path::Path::new("s.toml"), &[]).unwrap();
    let e = cannonball::plan::expand(&sc).unwrap_err().to_string();
    assert!(
        e.contains("unknown sweep axis") && e.contains("s.toml:"),
        "{e}"
    );
}

/// A Hertz scenario whose materials give densities.
fn dense(extra_ball: &str) -> String {
    format!(
        "[bed]\ncount = 10\nmaterial = \"glass\"\nd_lo = 0.004\nd_hi = 0.006\n[ball]\nmaterial = \"steel\"\ndiameter = 0.02\n{extra_ball}[box]\nmaterial = \"glass\"\n[contact]\nnormal = \"hertz\"\ntangential = \"none\"\n[materials.glass]\nyoungs_modulus = 5e7\npoisson_ratio = 0.22\nrestitution = 0.8\ndensity = 2500.0\n[materials.steel]\nyoungs_modulus = 2e11\npoisson_ratio = 0.3\nrestitution = 0.9\ndensity = 7800.0\n"
    )
}

/// A material's density sets the masses of its bodies: the beads by the
/// density rule at ρ, the ball ρ π d³/6 (by hand here); a mass key given a
/// value of its own beside it is an error with its line (or --set), at the
/// value it sets it loads (a run's resolved config.toml); a sweep over a
/// density or the ball's diameter derives each point's masses (and a bed
/// per bead density), and a sweep over a mass it sets is refused.
#[test]
fn a_materials_density_sets_the_masses_of_its_bodies() {
    use cannonball::scenario::params::MassRule;
    let load = |t: &str, sets: &[&str]| {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        cannonball::scenario::load_str(t, std::path::Path::new("s.toml"), &sets)
    };
    let vol = |d: f64| std::f64::consts::PI / 6.0 * d * d * d;
    let p = load(&dense(""), &[]).unwrap().params;
    assert_eq!(p.bed.mass_rule, MassRule::Density);
    assert!(rel(p.bed.mass_of(0.005), 2500.0 * vol(0.005)) < 1e-12);
    assert!(
        rel(p.ball.mass, 7800.0 * vol(0.02)) < 1e-12,
        "{}",
        p.ball.mass
    );
    // Its own value beside the density: refused, with the line.
    let e = load(&dense("mass = 1.0\n"), &[]).unwrap_err().to_string();
    assert!(
        e.contains("s.toml:9:") && e.contains("ball.mass") && e.contains("steel"),
        "{e}"
    );
    let e = load(&dense(""), &["bed.density=3000"])
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("--set bed.density") && e.contains("glass"),
        "{e}"
    );
    // The resolved configuration (every derived value written) loads back.
    let back = toml::to_string(&p).unwrap();
    let q = load(&back, &[]).unwrap().params;
    assert_eq!((q.bed.density, q.ball.mass), (p.bed.density, p.ball.mass));
    // Sweeps derive each point's masses.
    let plan = |sweep: &str| {
        let sc = load(&format!("{}[sweep]\n{sweep}\n", dense("")), &[]).unwrap();
        cannonball::plan::expand(&sc)
    };
    let pl = plan("\"materials.glass.density\" = [2000.0, 3000.0]").unwrap();
    let rho: Vec<f64> = pl.runs.iter().map(|r| r.params.bed.density).collect();
    assert_eq!(rho, [2000.0, 3000.0]);
    assert_eq!(pl.beds(), 2);
    let pl = plan("\"ball.diameter\" = [0.01, 0.02]").unwrap();
    for r in &pl.runs {
        let d = r.params.ball.diameter;
        assert!(
            rel(r.params.ball.mass, 7800.0 * vol(d)) < 1e-12,
            "d {d}: {}",
            r.params.ball.mass
        );
    }
    let e = plan("\"ball.mass\" = [0.1, 0.2]").unwrap_err().to_string();
    assert!(
        e.contains("ball.mass") && e.contains("density of material \"steel\""),
        "{e}"
    );
}

/// The restitution of a steel ball meeting a glass bead head-on at 1 m/s
/// (no gravity, no walls) under `scheme`, the scenario `text` giving the
/// materials: measured from the two velocities once they part.
fn ball_on_bead_restitution(text: &str, scheme: Scheme) -> f64 {
    let sc = cannonball::scenario::load_str(text, std::path::Path::new("s.toml"), &[]).unwrap();
    let mut p = sc.params;
    p.gravity.vector = [0.0; 3];
    p.container.walls = false;
    p.container.floor = false;
    p.integrator.scheme = scheme;
    let (d_ball, d_bead, v) = (0.02, 0.005, 1.0);
    let m_ball = 7800.0 * std::f64::consts::PI / 6.0 * d_ball * d_ball * d_ball;
    let m_bead = 2500.0 * std::f64::consts::PI / 6.0 * d_bead * d_bead * d_bead;
    // The undamped Hertz contact time 2.87 (m*²/(R* E*² v))^{1/5}, E* of
    // glass (E 5e7, ν 0.22) against steel (2e11, 0.3): 200 steps in it.
    let e_star = 1.0 / ((1.0 - 0.22f64.powi(2)) / 5e7 + (1.0 - 0.3f64.powi(2)) / 2e11);
    let m_star = m_ball * m_bead / (m_ball + m_bead);
    let r_star = 0.25 * d_ball * d_bead / (d_ball + d_bead);
    let tc = 2.87 * (m_star * m_star / (r_star * e_star * e_star * v)).powf(0.2);
    p.integrator.dt = tc / 200.0;
    let gap = 1e-6;
    let mut w = world(
        &p,
        &[
            ball(0, [0.0, 0.0, 0.0], [0.0, 0.0, -v], d_ball, m_ball),
            bead(
                1,
                [0.0, 0.0, -0.5 * (d_ball + d_bead) - gap],
                [0.0; 3],
                d_bead,
                m_bead,
            ),
        ],
    );
    collide(&mut w, 100_000);
    (w.large.v[0].z - w.beads.v[0].z) / v
}

#[test]
fn a_pair_table_sets_the_restitution_of_the_pair_it_names_and_only_of_it() {
    // Mixed, the steel–glass impact bounces at √(0.8 · 0.9); with the pair
    // given, at its own e; the glass–glass pair keeps glass's.
    let given = scenario("[pairs.steel.glass]\nrestitution = 0.5\nfriction = 0.25\n");
    for scheme in schemes() {
        let mixed = ball_on_bead_restitution(&scenario(""), scheme);
        let own = ball_on_bead_restitution(&given, scheme);
        println!("{scheme:?}: mixed e {mixed:.5}, given 0.5: {own:.5}");
        assert!(
            rel(mixed, (0.8f64 * 0.9).sqrt()) < 0.02,
            "{scheme:?}: {mixed}"
        );
        assert!(rel(own, 0.5) < 0.02, "{scheme:?}: {own}");
    }
    let s = cannonball::scenario::load_str(&given, std::path::Path::new("s.toml"), &[]).unwrap();
    let m = cannonball::engine::world::Model::from_params(&s.params);
    assert_eq!(m.ball_bead.gamma, hertz_damping(0.5, false));
    assert_eq!(m.ball_bead.mu, 0.25);
    assert_eq!(m.bead_bead.gamma, hertz_damping(0.8, false));
    assert_eq!(m.bead_bead.mu, 0.0);
    // A value the table does not give is mixed: μ_r here, and μ, e of the
    // ball against the box (steel–glass too: the box is glass).
    assert_eq!(m.ball_bead.mu_r, 0.0);
    assert_eq!(m.ball_wall.gamma, hertz_damping(0.5, false));
    let only_e = scenario("[pairs.glass.steel]\nrestitution = 0.5\n");
    let s = cannonball::scenario::load_str(&only_e, std::path::Path::new("s.toml"), &[]).unwrap();
    let m = cannonball::engine::world::Model::from_params(&s.params);
    assert_eq!(m.ball_bead.mu, 0.0);
    assert_eq!(m.ball_bead.gamma, hertz_damping(0.5, false));
    // The check table prints the pair's restitution.
    let dir = tmp_dir("hertz", "pairs");
    std::fs::write(dir.join("s.toml"), &given).unwrap();
    let out = cb(&["check", "s.toml"], &dir);
    let text = String::from_utf8_lossy(&out.stdout);
    let row = text
        .lines()
        .find(|l| l.contains("ball-bead"))
        .unwrap_or_else(|| panic!("no ball-bead row:\n{text}"));
    assert!(row.contains("0.500"), "{row}");
}

#[test]
fn a_pair_table_is_refused_where_it_names_no_unlike_pair_of_the_scenes_materials() {
    for (extra, key, why, line) in [
        (
            "[pairs.glass.brass]\nrestitution = 0.5\n",
            "pairs.glass.brass",
            "names no material",
            "s.toml:19:",
        ),
        (
            "[pairs.glass.glass]\nrestitution = 0.5\n",
            "pairs.glass.glass",
            "one material",
            "s.toml:19:",
        ),
        (
            "[pairs.glass.steel]\nrestitution = 0.5\n[pairs.steel.glass]\nfriction = 0.1\n",
            "pairs.glass.steel",
            "given twice",
            "s.toml:19:",
        ),
        (
            "[pairs.glass.steel]\nrestitution = 0.0\n",
            "pairs.glass.steel.restitution",
            "(0, 1]",
            "s.toml:20:",
        ),
        (
            "[pairs.glass.steel]\nrestitution = 1.5\n",
            "pairs.glass.steel.restitution",
            "(0, 1]",
            "s.toml:20:",
        ),
        (
            "[pairs.glass.steel]\nfriction = -0.1\n",
            "pairs.glass.steel.friction",
            "≥ 0",
            "s.toml:20:",
        ),
        (
            "[pairs.glass.steel]\nrolling_friction = nan\n",
            "pairs.glass.steel.rolling_friction",
            "≥ 0",
            "s.toml:20:",
        ),
        (
            "[pairs.glass.steel]\nrestitutoin = 0.5\n",
            "restitutoin",
            "unknown",
            "s.toml:20:",
        ),
    ] {
        let e = load_err(&scenario(extra), &[]);
        assert!(
            e.contains(key) && e.contains(why) && e.contains(line),
            "{extra}: {e}"
        );
    }
    // At the edges of their ranges they load.
    for extra in [
        "[pairs.glass.steel]\nrestitution = 1.0\nfriction = 0.0\nrolling_friction = 0.0\n",
        "[pairs.glass.steel]\n",
    ] {
        cannonball::scenario::load_str(&scenario(extra), std::path::Path::new("s.toml"), &[])
            .unwrap();
    }
    // Under the linear law, which reads no materials.
    let e = load_err(
        &scenario("[pairs.glass.steel]\nrestitution = 0.5\n")
            .replace("normal = \"hertz\"", "normal = \"hooke\""),
        &[],
    );
    assert!(
        e.contains("pairs.glass.steel") && e.contains("only the Hertz law"),
        "{e}"
    );
}

#[test]
fn a_sweep_over_a_pairs_value_settles_again_only_where_the_settle_has_that_pair() {
    // Glass beads, a glass box, a steel ball: the steel–glass pair is the
    // ball's alone, so its sweep shares one bed; in a steel box the beads
    // settle against it, one bed per value.
    for (box_material, beds) in [("glass", 1), ("steel", 2)] {
        let text = scenario(
            "[pairs.glass.steel]\nrestitution = 0.5\n[sweep]\n\"pairs.glass.steel.restitution\" = [0.4, 0.6]\n",
        )
        .replace(
            "[box]\nmaterial = \"glass\"",
            &format!("[box]\nmaterial = \"{box_material}\""),
        );
        let sc =
            cannonball::scenario::load_str(&text, std::path::Path::new("s.toml"), &[]).unwrap();
        let plan = cannonball::plan::expand(&sc).unwrap();
        let e: Vec<_> = plan
            .runs
            .iter()
            .map(|r| {
                cannonball::engine::world::Model::from_params(&r.params)
                    .ball_bead
                    .gamma
            })
            .collect();
        assert_eq!(e, [hertz_damping(0.4, false), hertz_damping(0.6, false)]);
        assert_eq!(plan.beds(), beds, "box of {box_material}");
    }
}
