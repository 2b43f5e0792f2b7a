#![allow(clippy::field_reassign_with_default)]
//! The study's bed generator (`bed.generator = "study"`): its
//! rule attempt by attempt, the beds it makes, how scenarios and profiles
//! choose it, and the bed keys it gives.

use cannonball::engine::BodyInit;
use cannonball::engine::generate::{BedError, generate_bed, needed_height};
use cannonball::engine::study::bed::{Attempt, generate_watched};
use cannonball::plan;
use cannonball::scenario::params::{BedGenerator, Profile};
use cannonball::scenario::{Params, load_str};
use std::path::Path;

/// The paper scene (the gamma sweep's: 2000 beads of [0.015, 0.03] m in a
/// 0.4 m box) under the study's generator.
fn study_scene() -> Params {
    let mut p = Params::default();
    p.bed.generator = Some(BedGenerator::Study);
    p
}

fn top_centre(bed: &[BodyInit]) -> f64 {
    bed.iter().map(|b| b.pos.z).fold(0.0, f64::max)
}

#[test]
fn study_beds_never_overlap_and_keep_inside_the_box() {
    for seed in [1, 2, 3] {
        let p = study_scene();
        let bed = generate_bed(&p, seed).unwrap();
        assert_eq!(bed.len(), 2000);
        let w = p.container.side;
        for (k, b) in bed.iter().enumerate() {
            assert_eq!(b.id as usize, k + 1);
            let d = 2.0 * b.radius;
            assert!(d >= p.bed.d_lo && d < p.bed.d_hi, "diameter {d}");
            // x, y uniform in [r, W − r)
            assert!(b.pos.x >= b.radius && b.pos.x < w - b.radius, "{b:?}");
            assert!(b.pos.y >= b.radius && b.pos.y < w - b.radius, "{b:?}");
            assert!(b.pos.z >= b.radius);
            assert_eq!(b.mass, p.bed.p_mass * d / p.bed.d_lo);
        }
        // The 3-D test, every pair.
        for i in 0..bed.len() {
            for j in i + 1..bed.len() {
                let r = (bed[i].pos - bed[j].pos).norm();
                assert!(
                    r >= bed[i].radius + bed[j].radius,
                    "seed {seed}: beads {i} and {j} overlap"
                );
            }
        }
    }
}

#[test]
fn each_attempt_follows_the_studys_rule() {
    // Every attempt: the bottom on the current layer height, placed exactly
    // when it overlaps no bead placed before (checked against all of them,
    // not the generator's grid), and the layer rising only after more than
    // `bed.attempts` consecutive refusals, by the radius of the bead just
    // refused.
    for attempts in [100, 7] {
        let mut p = study_scene();
        p.bed.count = 1200;
        p.bed.attempts = attempts;
        let mut seen: Vec<Attempt> = Vec::new();
        let bed = generate_watched(&p, 4, &mut |a| seen.push(*a)).unwrap();
        assert_eq!(seen.iter().filter(|a| a.placed).count(), bed.len());
        let mut placed: Vec<&Attempt> = Vec::new();
        let mut refused_in_a_row = 0u32;
        let mut rises = 0;
        for (k, a) in seen.iter().enumerate() {
            assert_eq!(a.pos.z, a.z_layer + a.radius, "attempt {k}");
            let overlaps = placed
                .iter()
                .any(|o| (o.pos - a.pos).norm() < o.radius + a.radius);
            assert_eq!(a.placed, !overlaps, "attempt {k}");
            if k > 0 {
                let prev = &seen[k - 1];
                // A new diameter on every attempt, placed or refused.
                assert_ne!(
                    a.radius, prev.radius,
                    "attempt {k}: the diameter was not drawn anew"
                );
                if a.z_layer != prev.z_layer {
                    assert_eq!(
                        refused_in_a_row,
                        attempts + 1,
                        "attempt {k}: the layer rose after {refused_in_a_row} refusals"
                    );
                    assert!(!prev.placed);
                    assert_eq!(a.z_layer, prev.z_layer + prev.radius, "attempt {k}");
                    refused_in_a_row = 0;
                    rises += 1;
                } else {
                    assert!(
                        refused_in_a_row <= attempts,
                        "attempt {k}: {refused_in_a_row} refusals in a row and no rise"
                    );
                }
            }
            if a.placed {
                refused_in_a_row = 0;
                placed.push(a);
            } else {
                refused_in_a_row += 1;
            }
        }
        // The rule did rise, many times, and the beds are what was placed.
        assert!(rises > 5, "{rises} rises");
        for (b, a) in bed.iter().zip(&placed) {
            assert_eq!((b.pos, b.radius), (a.pos, a.radius));
        }
    }
}

#[test]
fn study_beds_are_reproducible_from_the_seed() {
    let p = study_scene();
    assert_eq!(generate_bed(&p, 5).unwrap(), generate_bed(&p, 5).unwrap());
    assert_ne!(generate_bed(&p, 5).unwrap(), generate_bed(&p, 6).unwrap());
    // Fewer attempts before the layer rises, a taller column.
    let mut q = study_scene();
    q.bed.attempts = 10;
    assert!(top_centre(&generate_bed(&q, 5).unwrap()) > top_centre(&generate_bed(&p, 5).unwrap()));
}

#[test]
fn the_gamma_scene_reaches_the_height_measured() {
    // The gamma sweep's scene before settling, measured over seeds 1-30:
    // the top bead centre at 0.203-0.230 m (mean 0.218) under the study's
    // rule against 0.405-0.435 m (mean 0.423) under "layers", about half
    // as tall; the beads fill 0.27-0.29 of the box below the highest
    // bead's top against 0.18-0.20.
    let tops = |g: BedGenerator| -> Vec<f64> {
        (1..=8)
            .map(|seed| {
                let mut p = Params::default();
                p.bed.generator = Some(g);
                top_centre(&generate_bed(&p, seed).unwrap())
            })
            .collect()
    };
    for t in tops(BedGenerator::Study) {
        assert!((0.195..0.24).contains(&t), "study top centre {t}");
    }
    for t in tops(BedGenerator::Layers) {
        assert!((0.395..0.445).contains(&t), "layers top centre {t}");
    }
}

#[test]
fn a_study_bed_that_cannot_fit_is_an_error_not_a_hang() {
    // Not a hang: both calls return (the placing is bounded by the
    // attempts and by bed.max_height); no wall-clock bound, which a loaded
    // machine could flip.
    // Refused up front from the volume.
    let mut p = study_scene();
    p.bed.count = 200_000;
    let e = generate_bed(&p, 1).unwrap_err();
    assert!(matches!(e, BedError::TooTall { .. }), "{e}");
    // Passes the volume check (a bound), then meets bed.max_height while
    // placing: the column needs about 0.23 m.
    let mut p = study_scene();
    p.bed.max_height = 0.215;
    assert!(needed_height(&p) < p.bed.max_height);
    let e = generate_bed(&p, 1).unwrap_err();
    assert!(matches!(e, BedError::Incomplete { .. }), "{e}");
    assert!(e.to_string().contains("bed.max_height = 0.215"), "{e}");
}

#[test]
fn the_study_code_profile_picks_it_and_any_scenario_can() {
    let path = Path::new("bed.toml");
    let load = |text: &str, sets: &[&str]| {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        load_str(text, path, &sets)
    };
    // The default profile: "layers", not written (run ids unchanged).
    let d = load("", &[]).unwrap();
    assert_eq!(d.params.bed_generator(), BedGenerator::Layers);
    assert_eq!(d.params.bed.generator, None);
    assert!(!toml::to_string(&d.params).unwrap().contains("generator"));
    // study-code: "study" by default, named as the profile's.
    let s = load("profile = \"study-code\"\n", &[]).unwrap();
    assert_eq!(s.params.bed.generator, Some(BedGenerator::Study));
    assert_eq!(
        s.provenance.get("bed.generator").map(String::as_str),
        Some("profile study-code")
    );
    assert!(
        toml::to_string(&s.params)
            .unwrap()
            .contains("generator = \"study\"")
    );
    // ... and its bed is the study rule's.
    assert_eq!(
        generate_bed(&s.params, 3).unwrap(),
        generate_bed(&study_scene(), 3).unwrap()
    );
    // A file or --set chooses either under either profile.
    let s = load(
        "profile = \"study-code\"\n[bed]\ngenerator = \"layers\"\n",
        &[],
    )
    .unwrap();
    assert_eq!(s.params.bed_generator(), BedGenerator::Layers);
    assert_eq!(
        generate_bed(&s.params, 3).unwrap(),
        generate_bed(&Params::default(), 3).unwrap()
    );
    let s = load("[bed]\ngenerator = \"study\"\n", &[]).unwrap();
    assert_eq!(s.params.bed_generator(), BedGenerator::Study);
    assert_eq!(s.params.profile, Profile::Default);
    let s = load("", &["bed.generator=study"]).unwrap();
    assert_eq!(s.params.bed_generator(), BedGenerator::Study);
    // A resolved config reads back as the same generator.
    let back: Params = toml::from_str(&toml::to_string(&s.params).unwrap()).unwrap();
    assert_eq!(back.bed_generator(), BedGenerator::Study);
    // A name it does not know: file, line, the key and the choices.
    let e = load("[bed]\ncount = 100\ngenerator = \"pour\"\n", &[])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("bed.toml:3") && e.contains("layers") && e.contains("study"),
        "{e}"
    );
    let e = load("", &["bed.generator=pour"]).unwrap_err().to_string();
    assert!(e.contains("--set bed.generator=pour"), "{e}");
}

#[test]
fn the_bed_key_and_the_run_id_name_the_generator() {
    let load = |text: &str| load_str(text, Path::new("k.toml"), &[]).unwrap().params;
    let key = |text: &str| plan::bed_key(&load(text)).unwrap();
    let id = |text: &str| cannonball::store::run_id(&load(text));
    let study = "[bed]\ngenerator = \"study\"\n";
    assert_ne!(key(""), key(study));
    assert_ne!(id(""), id(study));
    let prof = "profile = \"study-code\"\n";
    let prof_layers = "profile = \"study-code\"\n[bed]\ngenerator = \"layers\"\n";
    let prof_study = "profile = \"study-code\"\n[bed]\ngenerator = \"study\"\n";
    assert_ne!(key(prof), key(prof_layers));
    assert_eq!(key(prof), key(prof_study));
    assert_eq!(id(prof), id(prof_study));
    // Parameters built in code with the generator left to the profile:
    // the key still names the generator that runs.
    let mut p = Params::defaults_for(Profile::StudyCode);
    p.bed.generator = None;
    assert_eq!(p.bed_generator(), BedGenerator::Study);
    let mut q = p.clone();
    q.bed.generator = Some(BedGenerator::Layers);
    assert_ne!(plan::bed_key(&p), plan::bed_key(&q));
    // A sweep over the generator: one bed per generator and repetition.
    let s = load_str(
        "name = 'g'\nrepetitions = 2\n[bed]\ncount = 50\n[sweep]\n\"bed.generator\" = [\"layers\", \"study\"]\n",
        Path::new("g.toml"),
        &[],
    )
    .unwrap();
    let plan = plan::expand(&s).unwrap();
    assert_eq!(plan.runs.len(), 4);
    assert_eq!(plan.beds(), 4);
    let gens: Vec<BedGenerator> = plan.runs.iter().map(|r| r.params.bed_generator()).collect();
    assert_eq!(
        gens,
        [
            BedGenerator::Layers,
            BedGenerator::Layers,
            BedGenerator::Study,
            BedGenerator::Study
        ]
    );
}
