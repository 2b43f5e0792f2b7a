//! Physical sense of a parameter set, checked before anything runs. Each
//! finding names the key, the value and the legal range.

use super::params::{Limit, Material, Normal, Params, Profile, Rolling, Scheme, Tangential};

/// Characters a scenario name may hold besides letters and digits.
const NAME_PUNCT: &str = "-_.+=@,";
/// Longest scenario name, in characters.
const NAME_MAX: usize = 100;

/// Why `name` cannot name the folder `reports/<name>/`, if it cannot. A name
/// is one plain path component: not empty, at most [`NAME_MAX`] characters,
/// letters, digits and [`NAME_PUNCT`] only (no separator, no space, no
/// control character), and not starting with '.' (no `.`, `..` or hidden
/// folder, which is how runs in progress are written).
pub fn name_problem(name: &str) -> Option<String> {
    if name.is_empty() {
        return Some("must not be empty: it names the folder reports/<name>/".into());
    }
    if name.starts_with('.') {
        return Some(
            "must not start with '.': it names the folder reports/<name>/ ('.', '..' and hidden folders are refused)"
                .into(),
        );
    }
    if name.chars().count() > NAME_MAX {
        return Some(format!("must be at most {NAME_MAX} characters long"));
    }
    if let Some(c) = name
        .chars()
        .find(|c| !(c.is_alphanumeric() || NAME_PUNCT.contains(*c)))
    {
        return Some(format!(
            "must be one plain folder name, but holds {c:?}: use letters, digits and {NAME_PUNCT:?} only"
        ));
    }
    None
}

/// One invalid value.
#[derive(Debug, Clone, PartialEq)]
pub struct Invalid {
    pub key: String,
    pub value: String,
    pub why: String,
}

/// Every problem of `p`, in a fixed order (empty when it is sound).
pub fn validate(p: &Params) -> Vec<Invalid> {
    let mut out = Vec::new();
    let mut check = |ok: bool, key: &str, value: String, why: &str| {
        if !ok {
            out.push(Invalid {
                key: key.into(),
                value,
                why: why.into(),
            });
        }
    };
    if let Some(why) = name_problem(&p.name) {
        check(false, "name", format!("{:?}", p.name), &why);
    }
    let pos = |x: f64| x.is_finite() && x > 0.0;
    let nonneg = |x: f64| x.is_finite() && x >= 0.0;
    macro_rules! f {
        ($key:literal, $v:expr, $test:expr, $why:literal) => {
            check($test($v), $key, format!("{}", $v), $why)
        };
    }
    f!("box.side", p.container.side, pos, "must be > 0 m");
    f!(
        "box.escape_height",
        p.container.escape_height,
        pos,
        "must be > 0 m"
    );
    check(
        p.gravity.vector.iter().all(|g| g.is_finite()),
        "gravity.vector",
        format!("{:?}", p.gravity.vector),
        "must be finite",
    );
    f!("bed.d_lo", p.bed.d_lo, pos, "must be > 0 m");
    f!("bed.d_hi", p.bed.d_hi, pos, "must be > 0 m");
    check(
        p.bed.d_lo <= p.bed.d_hi,
        "bed.d_lo",
        format!("{}", p.bed.d_lo),
        &format!("must be ≤ bed.d_hi = {}", p.bed.d_hi),
    );
    check(
        p.bed.count == 0 || p.bed.d_hi < p.container.side,
        "bed.d_hi",
        format!("{}", p.bed.d_hi),
        &format!(
            "must be < box.side = {} m (beads must fit the box)",
            p.container.side
        ),
    );
    f!("bed.p_mass", p.bed.p_mass, pos, "must be > 0 kg");
    f!("bed.density", p.bed.density, pos, "must be > 0 kg/m³");
    f!("bed.max_height", p.bed.max_height, pos, "must be > 0 m");
    check(
        p.bed.attempts >= 1,
        "bed.attempts",
        p.bed.attempts.to_string(),
        "must be ≥ 1",
    );
    for (t, c) in [
        ("bead", p.bead.pair()),
        ("wall", p.wall.pair()),
        ("ball", p.ball.bead_pair()),
    ] {
        check(
            pos(c.kn),
            &format!("{t}.kn"),
            c.kn.to_string(),
            "must be > 0 N/m",
        );
        check(
            nonneg(c.kt),
            &format!("{t}.kt"),
            c.kt.to_string(),
            "must be ≥ 0 N/m",
        );
        check(
            nonneg(c.gamma),
            &format!("{t}.gamma"),
            c.gamma.to_string(),
            "must be ≥ 0 kg/s",
        );
        check(
            nonneg(c.mu),
            &format!("{t}.mu"),
            c.mu.to_string(),
            "must be ≥ 0",
        );
    }
    let bw = p.ball.wall_pair();
    f!("ball.wall_kn", bw.kn, pos, "must be > 0 N/m");
    f!("ball.wall_kt", bw.kt, nonneg, "must be ≥ 0 N/m");
    f!("ball.wall_gamma", bw.gamma, nonneg, "must be ≥ 0 kg/s");
    f!("ball.wall_mu", bw.mu, nonneg, "must be ≥ 0");
    f!("ball.diameter", p.ball.diameter, pos, "must be > 0 m");
    f!("ball.mass", p.ball.mass, pos, "must be > 0 kg");
    f!("ball.speed", p.ball.speed, nonneg, "must be ≥ 0 m/s");
    f!("ball.gap", p.ball.gap, nonneg, "must be ≥ 0 m");
    check(
        p.ball.angle > 0.0 && p.ball.angle < 180.0,
        "ball.angle",
        p.ball.angle.to_string(),
        "must be in (0, 180) degrees from the horizontal",
    );
    check(
        !p.ball.enabled || !p.container.walls || p.ball.diameter < p.container.side,
        "ball.diameter",
        p.ball.diameter.to_string(),
        &format!("must be < box.side = {} m", p.container.side),
    );
    check(
        !p.container.release || p.container.walls,
        "box.release",
        "true".into(),
        "needs box.walls = true (the walls it takes away after the settle)",
    );
    f!("integrator.dt", p.integrator.dt, pos, "must be > 0 s");
    if let Some(f) = p.integrator.dt_limit_fraction {
        check(
            f.is_finite() && f > 0.0 && f <= 10.0,
            "integrator.dt_limit_fraction",
            f.to_string(),
            "must be in (0, 10] (a fraction of the stability limit)",
        );
    }
    if let Some(dt) = p.settle.dt {
        check(pos(dt), "settle.dt", dt.to_string(), "must be > 0 s");
    }
    f!("neighbor.skin", p.neighbor.skin, pos, "must be > 0 m");
    f!(
        "settle.min_time",
        p.settle.min_time,
        nonneg,
        "must be ≥ 0 s"
    );
    check(
        p.settle.max_time.is_finite() && p.settle.max_time > p.settle.min_time,
        "settle.max_time",
        p.settle.max_time.to_string(),
        &format!("must be > settle.min_time = {} s", p.settle.min_time),
    );
    f!(
        "settle.ke_threshold",
        p.settle.ke_threshold,
        nonneg,
        "must be ≥ 0 J"
    );
    f!(
        "settle.delta_threshold",
        p.settle.delta_threshold,
        nonneg,
        "must be ≥ 0 J"
    );
    check(
        p.settle.window_steps >= 1,
        "settle.window_steps",
        p.settle.window_steps.to_string(),
        "must be ≥ 1",
    );
    f!("stop.min_time", p.stop.min_time, nonneg, "must be ≥ 0 s");
    f!("stop.max_time", p.stop.max_time, pos, "must be > 0 s");
    f!(
        "stop.ke_threshold",
        p.stop.ke_threshold,
        nonneg,
        "must be ≥ 0 J"
    );
    f!(
        "stop.delta_threshold",
        p.stop.delta_threshold,
        nonneg,
        "must be ≥ 0 J"
    );
    check(
        p.stop.window_steps >= 1,
        "stop.window_steps",
        p.stop.window_steps.to_string(),
        "must be ≥ 1",
    );
    check(
        p.stop.max_overlap_ratio > 0.0 && p.stop.max_overlap_ratio <= 1.0,
        "stop.max_overlap_ratio",
        p.stop.max_overlap_ratio.to_string(),
        "must be in (0, 1]",
    );
    check(
        p.output.timing_repeats >= 1,
        "output.timing_repeats",
        p.output.timing_repeats.to_string(),
        "must be ≥ 1",
    );
    if p.probe.collision {
        check(
            pos(p.probe.speed),
            "probe.speed",
            p.probe.speed.to_string(),
            "must be > 0 m/s",
        );
        check(
            nonneg(p.probe.gap),
            "probe.gap",
            p.probe.gap.to_string(),
            "must be ≥ 0 m",
        );
        let m = p.bed.mass_of(p.bed.d_lo);
        let z = p.bead.gamma / (2.0 * (p.bead.kn * 0.5 * m).sqrt());
        check(
            z < 1.0 || p.contact.normal == Normal::Hertz,
            "bead.gamma",
            p.bead.gamma.to_string(),
            &format!(
                "must leave the probe's collision underdamped (ζ = {z:.3} ≥ 1: no rebound to measure)"
            ),
        );
    }
    let limit = |l: Limit, ok: fn(f64) -> bool| l.value().is_none_or(ok);
    check(
        limit(p.stop.max_energy_gain, |x| x > 0.0 && x.is_finite()),
        "stop.max_energy_gain",
        p.stop.max_energy_gain.to_string(),
        "must be > 0 (a fraction of the available energy), or \"off\"",
    );
    check(
        limit(p.stop.max_dissipation, |x| x >= 1.0 && x.is_finite()),
        "stop.max_dissipation",
        p.stop.max_dissipation.to_string(),
        "must be ≥ 1 (a multiple of the available energy: no stable run dissipates more than it had), or \"off\"",
    );
    if p.profile == Profile::StudyCode {
        // The study's code had one model: these keys have no other value there.
        let why = "must be the study's under profile = \"study-code\"";
        check(
            p.contact.tangential == Tangential::Paper,
            "contact.tangential",
            format!("{:?}", p.contact.tangential).to_lowercase(),
            &format!("{why}: \"paper\" (sign friction, no rotation)"),
        );
        check(
            !p.contact.clamp,
            "contact.clamp",
            p.contact.clamp.to_string(),
            &format!("{why}: false (the linear dashpot, unclamped)"),
        );
        check(
            p.integrator.scheme == Scheme::Beeman,
            "integrator.scheme",
            p.integrator.scheme.name().into(),
            &format!("{why}: \"beeman\" (its Beeman variant runs)"),
        );
        if let Some(s) = p.settle.scheme {
            check(
                s == Scheme::Beeman,
                "settle.scheme",
                s.name().into(),
                &format!("{why}: \"beeman\" or unset"),
            );
        }
    }
    check(
        limit(p.stop.max_energy_residual, |x| x > 0.0 && x.is_finite()),
        "stop.max_energy_residual",
        p.stop.max_energy_residual.to_string(),
        "must be > 0 (a fraction of the available energy), or \"off\"",
    );
    f!(
        "output.sample_every",
        p.output.sample_every,
        pos,
        "must be > 0 s"
    );
    if let Some(t) = p.output.trajectory_every {
        check(
            pos(t),
            "output.trajectory_every",
            t.to_string(),
            "must be > 0 s",
        );
    }
    if let Some(t) = p.output.checkpoint_every {
        check(
            pos(t) && t.is_finite(),
            "output.checkpoint_every",
            t.to_string(),
            "must be > 0 s (wall-clock seconds between checkpoints)",
        );
    }
    if let Some(t) = p.output.trajectory_until {
        check(
            pos(t),
            "output.trajectory_until",
            t.to_string(),
            "must be > 0 s",
        );
    }
    for (name, m) in &p.materials {
        let key = |k: &str| format!("materials.{name}.{k}");
        check(
            pos(m.youngs_modulus) && m.youngs_modulus.is_finite(),
            &key("youngs_modulus"),
            m.youngs_modulus.to_string(),
            "must be > 0 Pa and finite",
        );
        check(
            m.poisson_ratio > -1.0 && m.poisson_ratio < 0.5,
            &key("poisson_ratio"),
            m.poisson_ratio.to_string(),
            "must be in (-1, 0.5)",
        );
        check(
            m.restitution > 0.0 && m.restitution <= 1.0,
            &key("restitution"),
            m.restitution.to_string(),
            "must be in (0, 1]",
        );
        check(
            m.friction >= 0.0 && m.friction.is_finite(),
            &key("friction"),
            m.friction.to_string(),
            "must be ≥ 0 and finite",
        );
        if let Some(rho) = m.density {
            check(
                pos(rho),
                &key("density"),
                rho.to_string(),
                "must be > 0 kg/m³ and finite",
            );
        }
        check(
            m.rolling_friction >= 0.0 && m.rolling_friction.is_finite(),
            &key("rolling_friction"),
            m.rolling_friction.to_string(),
            "must be ≥ 0 and finite",
        );
    }
    let hertz = p.contact.normal == Normal::Hertz;
    for (a, inner) in &p.pairs {
        for (b, g) in inner {
            let key = |k: &str| format!("pairs.{a}.{b}{k}");
            let known: Vec<&str> = p.materials.keys().map(String::as_str).collect();
            for n in [a, b] {
                check(
                    p.materials.contains_key(n),
                    &key(""),
                    format!("{n:?}"),
                    &format!("names no material of [materials] (there: {known:?})"),
                );
            }
            check(
                a != b,
                &key(""),
                format!("{a:?}"),
                &format!(
                    "is a pair of one material: its values are those of [materials.{a}] itself; a [pairs] table gives a pair of unlike materials"
                ),
            );
            check(
                a >= b || p.pairs.get(b).is_none_or(|t| !t.contains_key(a)),
                &key(""),
                format!("{a:?} and {b:?}"),
                &format!("is given twice, as pairs.{a}.{b} and pairs.{b}.{a}: give the pair once"),
            );
            check(
                hertz,
                &key(""),
                format!("{a:?} and {b:?}"),
                "gives a pair of materials, which only the Hertz law reads: set contact.normal = \"hertz\"",
            );
            if let Some(e) = g.restitution {
                check(
                    e > 0.0 && e <= 1.0,
                    &key(".restitution"),
                    e.to_string(),
                    "must be in (0, 1]",
                );
            }
            for (k, v) in [
                ("friction", g.friction),
                ("rolling_friction", g.rolling_friction),
            ] {
                if let Some(v) = v {
                    check(
                        v >= 0.0 && v.is_finite(),
                        &key(&format!(".{k}")),
                        v.to_string(),
                        "must be ≥ 0 and finite",
                    );
                }
            }
        }
    }
    // Which bodies the scene has, and so which materials it must name.
    let named = [
        ("bed.material", &p.bed.material, true, "the beads"),
        (
            "box.material",
            &p.container.material,
            p.container.walls || p.container.floor,
            "the walls and floor",
        ),
        (
            "ball.material",
            &p.ball.material,
            p.ball.enabled || p.bodies.iter().any(|b| b.material == Material::Ball),
            "the ball",
        ),
    ];
    for (key, name, present, what) in named {
        match name {
            Some(n) if !hertz => check(
                false,
                key,
                format!("{n:?}"),
                "names a material, which only the Hertz law reads: set contact.normal = \"hertz\" (the linear law takes each pair's kn, kt, gamma and mu)",
            ),
            Some(n) => {
                let known: Vec<&str> = p.materials.keys().map(String::as_str).collect();
                check(
                    p.materials.contains_key(n),
                    key,
                    format!("{n:?}"),
                    &format!("names no material of [materials] (there: {known:?})"),
                );
            }
            None => check(
                !(hertz && present),
                key,
                "unset".into(),
                &format!(
                    "must name the material of {what} in [materials]: contact.normal = \"hertz\" takes each pair's stiffness and damping from its materials"
                ),
            ),
        }
    }
    if hertz {
        check(
            matches!(p.contact.tangential, Tangential::None | Tangential::Mindlin),
            "contact.tangential",
            format!("{:?}", p.contact.tangential).to_lowercase(),
            "must be \"mindlin\" or \"none\" under contact.normal = \"hertz\" (\"coulomb\" and \"paper\" take a linear k_t)",
        );
        check(
            p.profile == Profile::Default,
            "contact.normal",
            "\"hertz\"".into(),
            "must be \"hooke\" under profile = \"study-code\" (the study's linear law)",
        );
    }
    check(
        p.contact.rolling == Rolling::None
            || (hertz && p.contact.tangential == Tangential::Mindlin),
        "contact.rolling",
        format!("{:?}", p.contact.rolling).to_lowercase(),
        "needs contact.normal = \"hertz\" with contact.tangential = \"mindlin\" (the rolling couple's mu_r is the materials' rolling_friction, and rolling needs the spin a rotating tangential law carries)",
    );
    check(
        hertz || p.contact.tangential != Tangential::Mindlin,
        "contact.tangential",
        "\"mindlin\"".into(),
        "needs contact.normal = \"hertz\" (Mindlin's k_t = 8 G* sqrt(R* xi) comes from the materials' E and nu; the linear law's history spring is \"coulomb\")",
    );
    for (k, b) in p.bodies.iter().enumerate() {
        check(
            pos(b.diameter),
            &format!("bodies.{k}.diameter"),
            b.diameter.to_string(),
            "must be > 0 m",
        );
        check(
            pos(b.mass),
            &format!("bodies.{k}.mass"),
            b.mass.to_string(),
            "must be > 0 kg",
        );
        check(
            b.pos.iter().chain(b.vel.iter()).all(|x| x.is_finite()),
            &format!("bodies.{k}.pos"),
            format!("{:?}", b.pos),
            "must be finite",
        );
    }
    out
}
