#![allow(clippy::field_reassign_with_default)]
//! Beeman and velocity Verlet stay bit-identical to the engine before the
//! integrators became sub-model slots: SHA-256 digests of whole runs
//! (every sample's observables and the final state, as bit patterns), pinned
//! from the engine at commit ef8563e (the elastic energy of Coulomb runs is
//! left out: it now includes the tangential springs), and pinned again
//! when issue 21 summed each bead's pairs within its block of the list in
//! the pair pass: the same forces added in another order, so the runs
//! differ from the last bits on (a 20 000-bead shot's positions within
//! 4e-18 m of the old order's after 20 steps, a falling 1600-bead bed's
//! bit-identical until its first contacts; chaos grows the rest).

use cannonball::engine::run::Collect;
use cannonball::engine::simulate;
use cannonball::scenario::Params;
use cannonball::scenario::params::{Scheme, Tangential};
use sha2::{Digest, Sha256};

fn scene(scheme: Scheme, tangential: Tangential, beads: usize) -> Params {
    let mut p = Params::default();
    p.seed = 11;
    p.bed.count = beads;
    p.container.side = if beads >= 1000 { 0.3 } else { 0.2 };
    p.ball.diameter = 0.1;
    p.ball.mass = 3.0;
    p.contact.tangential = tangential;
    p.integrator.scheme = scheme;
    p.settle.min_time = 0.05;
    p.settle.max_time = 0.08;
    p.stop.min_time = 0.03;
    p.stop.max_time = 0.05;
    p
}

/// Digest of the observables the engine had before this change, and of the
/// final bodies.
fn digest(p: &Params) -> String {
    let mut c = Collect::default();
    let (_, _, w) = simulate(p, None, &mut c).expect("runs");
    let mut h = Sha256::new();
    let mut f = |x: f64| h.update(x.to_bits().to_le_bytes());
    for s in &c.samples {
        let o = &s.obs;
        f(o.t);
        f(o.kinetic_energy);
        f(o.potential_energy);
        // With Coulomb friction the elastic energy now holds the tangential
        // springs too (a change of definition, not of the trajectory).
        if p.contact.tangential != Tangential::Coulomb {
            f(o.elastic_energy);
        }
        f(o.max_overlap_ratio);
        f(o.contacts as f64);
        if let Some(b) = o.ball {
            f(b.speed);
            f(b.z);
            f(b.depth.unwrap_or(-1.0));
        }
    }
    for b in [&w.beads, &w.large] {
        for i in 0..b.len() {
            for k in 0..3 {
                f(b.x[i][k]);
                f(b.v[i][k]);
            }
            if b.rotates() {
                for k in 0..3 {
                    f(b.w[i][k]);
                }
            }
        }
    }
    let d = h.finalize();
    d.iter().take(12).map(|b| format!("{b:02x}")).collect()
}

const PINNED: [(Scheme, Tangential, usize, &str); 4] = [
    (
        Scheme::Beeman,
        Tangential::Paper,
        300,
        "e8570dcba1c6a75be64d5e82",
    ),
    (
        Scheme::Verlet,
        Tangential::Paper,
        300,
        "c171fd895715bd94e5662bcc",
    ),
    (
        Scheme::Beeman,
        Tangential::Coulomb,
        300,
        "04dc2ee9d2d5b103db235dac",
    ),
    (
        Scheme::Verlet,
        Tangential::Coulomb,
        1200,
        "8742843bb64ee5a8f04f7666",
    ),
];

#[test]
fn beeman_and_verlet_runs_match_their_pinned_digests() {
    let mut bad = Vec::new();
    for (scheme, tangential, beads, want) in PINNED {
        let got = digest(&scene(scheme, tangential, beads));
        println!("{scheme:?} {tangential:?} {beads}: {got}");
        if got != want {
            bad.push(format!(
                "{scheme:?} {tangential:?} {beads} beads: {got} (pinned {want})"
            ));
        }
    }
    assert!(bad.is_empty(), "digests changed:\n{}", bad.join("\n"));
}
