#![allow(clippy::field_reassign_with_default)]
//! `validate()` on the keys the numerics work added (integrator
//! `dt_limit_fraction`, `settle.dt`, the energy guards, `[probe]`, output
//! timing and trajectory limits) and `name_problem` on its own: each bad
//! value refused naming its key, each value at the edge of the legal range
//! accepted. The older keys' table is `validate_refuses_each_bad_value_and_accepts_its_boundary`
//! in tests/sweep.rs.

use cannonball::scenario::Params;
use cannonball::scenario::params::Limit;
use cannonball::scenario::validate::{name_problem, validate};

type Edit = fn(&mut Params);

fn keys(e: Edit) -> Vec<String> {
    let mut p = Params::default();
    e(&mut p);
    validate(&p).into_iter().map(|i| i.key).collect()
}

const NAN: f64 = f64::NAN;
const INF: f64 = f64::INFINITY;

/// (key, edits that must be refused naming the key, edits at the edge of
/// the legal range that must pass)
fn check(rows: Vec<(&str, Vec<Edit>, Vec<Edit>)>) {
    assert_eq!(keys(|_| {}), Vec::<String>::new(), "the defaults are sound");
    for (key, bad, good) in rows {
        for (k, e) in bad.into_iter().enumerate() {
            let found = keys(e);
            assert!(
                found.iter().any(|f| f == key),
                "{key}: bad value {k} not refused (found {found:?})"
            );
        }
        for (k, e) in good.into_iter().enumerate() {
            assert_eq!(
                keys(e),
                Vec::<String>::new(),
                "{key}: legal value {k} refused"
            );
        }
    }
}

#[test]
fn the_numerics_keys_refuse_each_bad_value_and_accept_their_edge() {
    check(vec![
        (
            "integrator.dt_limit_fraction",
            vec![
                |p| p.integrator.dt_limit_fraction = Some(0.0),
                |p| p.integrator.dt_limit_fraction = Some(-0.5),
                |p| p.integrator.dt_limit_fraction = Some(10.000001),
                |p| p.integrator.dt_limit_fraction = Some(NAN),
                |p| p.integrator.dt_limit_fraction = Some(INF),
            ],
            vec![
                |p| p.integrator.dt_limit_fraction = Some(10.0),
                |p| p.integrator.dt_limit_fraction = Some(1e-9),
                |p| p.integrator.dt_limit_fraction = None,
            ],
        ),
        (
            "settle.dt",
            vec![|p| p.settle.dt = Some(0.0), |p| p.settle.dt = Some(NAN)],
            vec![|p| p.settle.dt = Some(1e-9)],
        ),
        (
            "output.timing_repeats",
            vec![|p| p.output.timing_repeats = 0],
            vec![|p| p.output.timing_repeats = 1],
        ),
        (
            "output.trajectory_until",
            vec![|p| p.output.trajectory_until = Some(0.0), |p| {
                p.output.trajectory_until = Some(INF)
            }],
            vec![|p| p.output.trajectory_until = Some(1e-9)],
        ),
        (
            "stop.max_energy_gain",
            vec![
                |p| p.stop.max_energy_gain = Limit::At(0.0),
                |p| p.stop.max_energy_gain = Limit::At(-1.0),
                |p| p.stop.max_energy_gain = Limit::At(NAN),
                |p| p.stop.max_energy_gain = Limit::At(INF),
            ],
            vec![
                |p| p.stop.max_energy_gain = Limit::At(1e-9),
                |p| p.stop.max_energy_gain = Limit::At(10.0),
                |p| p.stop.max_energy_gain = Limit::Off,
            ],
        ),
        (
            "stop.max_dissipation",
            vec![
                |p| p.stop.max_dissipation = Limit::At(0.999_999),
                |p| p.stop.max_dissipation = Limit::At(0.0),
                |p| p.stop.max_dissipation = Limit::At(NAN),
            ],
            vec![|p| p.stop.max_dissipation = Limit::At(1.0), |p| {
                p.stop.max_dissipation = Limit::Off
            }],
        ),
        (
            "stop.max_energy_residual",
            vec![
                |p| p.stop.max_energy_residual = Limit::At(0.0),
                |p| p.stop.max_energy_residual = Limit::At(-1.0),
                |p| p.stop.max_energy_residual = Limit::At(NAN),
                |p| p.stop.max_energy_residual = Limit::At(INF),
            ],
            vec![
                |p| p.stop.max_energy_residual = Limit::At(1e-9),
                |p| p.stop.max_energy_residual = Limit::At(1e300),
                |p| p.stop.max_energy_residual = Limit::Off,
            ],
        ),
        (
            "probe.speed",
            vec![
                |p| {
                    p.probe.collision = true;
                    p.probe.speed = 0.0
                },
                |p| {
                    p.probe.collision = true;
                    p.probe.speed = NAN
                },
            ],
            vec![
                |p| {
                    p.probe.collision = true;
                    p.probe.speed = 1e-9
                },
                // not checked when the probe is off
                |p| p.probe.speed = 0.0,
            ],
        ),
        (
            "probe.gap",
            vec![|p| {
                p.probe.collision = true;
                p.probe.gap = -1e-9
            }],
            vec![
                |p| {
                    p.probe.collision = true;
                    p.probe.gap = 0.0
                },
                |p| p.probe.gap = -1.0,
            ],
        ),
    ]);
}

#[test]
fn the_probe_refuses_an_overdamped_pair_at_zeta_one() {
    // ζ = γ / (2 √(k_n m/2)) for two beads of diameter d_lo (masses by the
    // mass rule): the critical γ is 2 √(k_n m / 2) = √(2 k_n m).
    for (kn, d_lo, p_mass) in [(2e6, 0.017, 0.085), (5e4, 0.01, 0.3)] {
        let set = |p: &mut Params, gamma: f64, on: bool| {
            p.bead.kn = kn;
            p.bed.d_lo = d_lo;
            p.bed.p_mass = p_mass;
            p.bead.gamma = gamma;
            p.probe.collision = on;
        };
        // linear mass rule: m(d_lo) = p_mass
        let critical = (2.0 * kn * p_mass).sqrt();
        let found = |gamma: f64, on: bool| {
            let mut p = Params::default();
            set(&mut p, gamma, on);
            validate(&p).into_iter().map(|i| i.key).collect::<Vec<_>>()
        };
        assert_eq!(found(critical * 0.999_999, true), Vec::<String>::new());
        assert_eq!(found(critical * 1.000_001, true), ["bead.gamma"]);
        assert_eq!(
            found(critical * 3.0, false),
            Vec::<String>::new(),
            "probe off"
        );
        // and the message says ζ
        let mut p = Params::default();
        set(&mut p, critical * 2.0, true);
        let why = &validate(&p)[0].why;
        assert!(why.contains("ζ = 2.000"), "{why}");
    }
}

#[test]
fn a_name_is_one_plain_folder_name() {
    for good in [
        "a",
        "gamma-2_b.v1",
        "ángulo",
        "N=2000,mu=0.5",
        "x+y@z",
        &"n".repeat(100),
    ] {
        assert_eq!(name_problem(good), None, "{good:?}");
    }
    for (bad, why) in [
        ("", "empty"),
        (".", "'.'"),
        ("..", "'.'"),
        (".hidden", "'.'"),
        ("a/b", "'/'"),
        ("a b", "' '"),
        ("a\\b", "'\\\\'"),
        ("tab\there", "'\\t'"),
        ("ok:no", "':'"),
    ] {
        let got = name_problem(bad).unwrap_or_else(|| panic!("{bad:?} passed"));
        assert!(got.contains(why), "{bad:?}: {got}");
    }
    let long = "é".repeat(101);
    assert!(name_problem(&long).unwrap().contains("at most 100"));
    // 100 characters of two bytes each are 100 characters
    assert_eq!(name_problem(&"é".repeat(100)), None);
}
