//! The typed parameter tree of one run (SPEC §1–4). Every field carries its
//! unit, meaning, legal range and default; defaults are the study's values.
//!
//! Plain data only: nothing here knows about files. A scenario file holds any
//! subset of this tree; missing keys take the defaults below, unknown keys are
//! an error (`deny_unknown_fields`).

use serde::{Deserialize, Serialize};

/// Everything that defines one run. The fully resolved value is written as the
/// run's `config.toml`; everything but `output` (and `name`/`description`)
/// enters the run's identity hash.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    /// Scenario name; names the output folder `reports/<name>/`. Default "run".
    pub name: String,
    /// Free text shown in reports.
    pub description: String,
    /// Seed of every random number of the run (bed generation). Default 1.
    pub seed: u64,
    /// Which model runs: "default" (SPEC §2–4, the corrected model) or
    /// "study-code" (the study's code as it computed, defects included:
    /// see [`Profile`]). A profile is a set of sub-models and defaults
    /// chosen when the scene is assembled. Not written when "default", so
    /// the run ids of default runs are those they always had.
    #[serde(skip_serializing_if = "Profile::is_default")]
    pub profile: Profile,
    /// The container.
    #[serde(rename = "box")]
    pub container: BoxParams,
    /// Uniform body force field.
    pub gravity: Gravity,
    /// The granular bed: generated, read from a file, or given as `[[bodies]]`.
    pub bed: Bed,
    /// Bead–bead contact parameters (paper eq. 1–4).
    pub bead: BeadContact,
    /// Bead–wall contact parameters.
    pub wall: WallContact,
    /// The cannonball and its contact parameters.
    pub ball: Ball,
    /// Contact sub-models, chosen once for the whole scene.
    pub contact: ContactModel,
    /// Time integration.
    pub integrator: Integrator,
    /// Neighbour search.
    pub neighbor: Neighbor,
    /// Phase 1: settling of the bed before the shot.
    pub settle: Settle,
    /// Phase 2 (the shot) stop rules.
    pub stop: Stop,
    /// What is written and how often. Not part of the run identity.
    pub output: Output,
    /// Explicit bodies. When non-empty they replace the generated bed.
    pub bodies: Vec<BodySpec>,
    /// Numerical probes: scenes built to measure the integration against
    /// closed forms (SPEC §6).
    pub probe: Probe,
    /// Named materials (`[materials.glass]`), read by the Hertz law
    /// (`contact.normal = "hertz"`): the bed, the ball and the box name
    /// theirs. Not written when empty, so the run ids of scenes without
    /// materials are those they always had.
    #[serde(skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub materials: std::collections::BTreeMap<String, MaterialSpec>,
    /// Values of a pair of unlike materials given in place of their mixing
    /// rules (`[pairs.glass.steel]`, either order, once: [`PairSpec`]).
    /// Not written when empty, so the run ids of scenes without it stay.
    #[serde(skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub pairs: std::collections::BTreeMap<String, std::collections::BTreeMap<String, PairSpec>>,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            name: "run".into(),
            description: String::new(),
            seed: 1,
            profile: Profile::Default,
            container: BoxParams::default(),
            gravity: Gravity::default(),
            bed: Bed::default(),
            bead: BeadContact::default(),
            wall: WallContact::default(),
            ball: Ball::default(),
            contact: ContactModel::default(),
            integrator: Integrator::default(),
            neighbor: Neighbor::default(),
            settle: Settle::default(),
            stop: Stop::default(),
            output: Output::default(),
            bodies: Vec::new(),
            probe: Probe::default(),
            materials: Default::default(),
            pairs: Default::default(),
        }
    }
}

impl Params {
    /// The built-in defaults of a profile: those of the default profile,
    /// with what [`Profile::StudyCode`] changes (see there).
    pub fn defaults_for(profile: Profile) -> Self {
        let mut p = Params {
            profile,
            ..Params::default()
        };
        if profile == Profile::StudyCode {
            // The study's code (`Main.kt`, `CannonballSystem.kt`): dt =
            // 5e-5 s; settle capped at 0.7 s; the shot's stagnation window
            // 1000 steps.
            p.integrator.dt = 5e-5;
            p.settle.max_time = 0.7;
            p.stop.window_steps = 1000;
            // Its bed generator (`CannonballParticleGenerator.kt`).
            p.bed.generator = Some(BedGenerator::Study);
            // Its Beeman variant is not energy-consistent (the −1/3 a_prev
            // position term, the stale evaluation, the ball–bead forces
            // without a third law): the residual measures those defects,
            // not stability (−0.2 to +0.001 of the available energy in the
            // study's sweeps, up to +0.05 on a 300-bead bed), so its guard
            // is off; the gain guard, net of the walls' feed, stays on.
            p.stop.max_energy_residual = Limit::Off;
        }
        p
    }

    /// The generator that makes the bed: `bed.generator`, or the
    /// profile's when unset.
    pub fn bed_generator(&self) -> BedGenerator {
        self.bed.generator.unwrap_or(self.profile.bed_generator())
    }

    /// The defaults with every optional key set, so that serializing it
    /// lists every key a scenario may give (sweep axes are checked
    /// against it).
    pub fn with_every_key() -> Self {
        let mut p = Params::default();
        p.bed.file = Some(String::new());
        p.bed.generator = Some(BedGenerator::Layers);
        p.integrator.dt_limit_fraction = Some(1.0);
        p.settle.scheme = Some(p.integrator.scheme);
        p.settle.dt = Some(p.integrator.dt);
        p.output.trajectory_every = Some(1.0);
        p.output.trajectory_until = Some(1.0);
        p
    }
}

/// The model a run computes.
///
/// `study-code` is the study's own code as it ran (SPEC §7 lists what it got
/// wrong), so that its published figures can be reproduced and set beside
/// the corrected model's: walls whose dashpot has the wrong sign (it feeds
/// energy in); ball–bead forces from each body's own k_n, k_t, γ, with the
/// ball's k_n and k_t swapped (no third law); no rotation, the paper's sign
/// friction; the study's Beeman variant (−1/3 a_prev in the position, the
/// force on each body from its predicted state against its neighbours' old
/// states, the study's start-up of a_prev); its stop rules (stagnation
/// against the mean of the last `window_steps` kinetic energies, checked
/// every step; escape when |x| or |y| exceeds 3 W); its bed generator
/// ([`BedGenerator::Study`]); and its defaults ([`Params::defaults_for`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub enum Profile {
    /// The corrected model of SPEC §2–4.
    #[default]
    #[serde(rename = "default")]
    Default,
    /// The study's code as it computed (SPEC §7's defects included).
    #[serde(rename = "study-code")]
    StudyCode,
}

impl Profile {
    pub fn is_default(&self) -> bool {
        *self == Profile::Default
    }
    /// The bed generator of the profile: "layers" by default, the study's
    /// own under "study-code".
    pub fn bed_generator(self) -> BedGenerator {
        match self {
            Profile::Default => BedGenerator::Layers,
            Profile::StudyCode => BedGenerator::Study,
        }
    }
    /// The name used in scenario files.
    pub fn name(self) -> &'static str {
        match self {
            Profile::Default => "default",
            Profile::StudyCode => "study-code",
        }
    }
}

/// Square box, open at the top (SPEC §1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BoxParams {
    /// Side W of the square base [m], > 0. Default 0.4.
    pub side: f64,
    /// Side walls at x = 0, x = W, y = 0, y = W. Default true.
    pub walls: bool,
    /// Floor at z = 0. Default true.
    pub floor: bool,
    /// Take the side walls away when the settle ends: the settled column
    /// spreads on the floor in the shot phase (with or without a ball),
    /// and a run without a ball stores the heap's angle of repose. Needs
    /// `walls`. Default false.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub release: bool,
    /// A body whose centre rises above this height [m] counts as escaped
    /// (there is no ceiling). > 0. Default 2.0.
    pub escape_height: f64,
    /// The walls' and floor's material, a name in `[materials]` (the Hertz
    /// law only: `contact.normal = "hertz"`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub material: Option<String>,
}

impl Default for BoxParams {
    fn default() -> Self {
        BoxParams {
            side: 0.4,
            walls: true,
            floor: true,
            release: false,
            escape_height: 2.0,
            material: None,
        }
    }
}

/// Gravity as a vector; zero switches the component off.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Gravity {
    /// Acceleration [m/s²]. Default [0, 0, −9.81].
    pub vector: [f64; 3],
}

impl Default for Gravity {
    fn default() -> Self {
        Gravity {
            vector: [0.0, 0.0, -9.81],
        }
    }
}

/// How a bead's mass follows from its diameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MassRule {
    /// m = p_mass · d / d_lo (the paper's rule, used by its figures).
    Linear,
    /// m = ρ · π d³ / 6.
    Density,
}

/// How a bed is generated (SPEC §4 phase 1). Both are random sequential
/// addition seeded from `seed`; they differ in where a bead is tried and
/// against which beads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BedGenerator {
    /// Horizontal layers `d_hi` thick, each bead at its layer's mid-height:
    /// a bead (one diameter drawn) is tried up to `bed.attempts` times at
    /// uniform x, y in [r, W − r] against the beads of its own layer (a 2-D
    /// test); when none fits, the next layer opens. A loose column (the
    /// paper scene's 2000 beads reach about 0.43 m).
    Layers,
    /// The study's rule (`CannonballParticleGenerator.kt`): a new diameter
    /// on every attempt, the bead's bottom on the current layer height
    /// (z = z_layer + r) at uniform x, y in [r, W − r), refused on a 3-D
    /// overlap (centre distance < r + r') with any bead placed; after more
    /// than `bed.attempts` consecutive refusals z_layer rises by the radius
    /// of the bead just refused. Beads fill the hollows of the layers below,
    /// so the column is about half as tall.
    Study,
}

impl BedGenerator {
    /// The name used in scenario files.
    pub fn name(self) -> &'static str {
        match self {
            BedGenerator::Layers => "layers",
            BedGenerator::Study => "study",
        }
    }
}

/// The granular bed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Bed {
    /// Number of beads to generate, ≥ 0. Default 2000. 0 means no bed.
    pub count: usize,
    /// Smallest bead diameter [m], > 0. Default 0.015.
    pub d_lo: f64,
    /// Largest bead diameter [m], ≥ d_lo. Default 0.03.
    pub d_hi: f64,
    /// Mass rule: "linear" (default) or "density".
    pub mass_rule: MassRule,
    /// Mass of a bead of diameter d_lo under the linear rule [kg], > 0. Default 0.085.
    pub p_mass: f64,
    /// Bead density under the density rule [kg/m³], > 0. Default 2500.
    pub density: f64,
    /// Read the bed from this extended-XYZ file instead of generating it.
    /// Relative paths are taken from the scenario file's folder.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub file: Option<String>,
    /// Generation: beads are placed below this height [m], > 0. Default 2.0.
    pub max_height: f64,
    /// Generation: random tries per bead before a new layer is opened
    /// ("layers"), or consecutive refusals after which the layer height
    /// rises ("study": it rises after more than this many), ≥ 1. Default 100.
    pub attempts: u32,
    /// Generation rule: "layers" or "study" (see [`BedGenerator`]); unset =
    /// the profile's ("layers" by default, "study" under "study-code").
    /// Written and hashed only when set, so default run ids are unchanged
    /// (as with `settle.scheme`, a value equal to the profile's still
    /// names a run of its own).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub generator: Option<BedGenerator>,
    /// The beads' material, a name in `[materials]` (the Hertz law only:
    /// `contact.normal = "hertz"`). The beads' masses still follow
    /// `mass_rule`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub material: Option<String>,
}

impl Default for Bed {
    fn default() -> Self {
        Bed {
            count: 2000,
            d_lo: 0.015,
            d_hi: 0.03,
            mass_rule: MassRule::Linear,
            p_mass: 0.085,
            density: 2500.0,
            file: None,
            max_height: 2.0,
            attempts: 100,
            generator: None,
            material: None,
        }
    }
}

/// The keys a material's density sets ([`Params::with_material_densities`]).
pub const DENSITY_KEYS: [&str; 3] = ["bed.mass_rule", "bed.density", "ball.mass"];

impl Params {
    /// The masses the materials' densities set: where the bed's material
    /// gives a density ρ, the beads' rule is `density` at ρ; where the
    /// ball's does, its mass is ρ π d³ / 6. Applied where a scenario is
    /// resolved (the file with its overrides, and each sweep point after
    /// its axes), so that a sweep over a density or the ball's diameter
    /// derives each point's masses.
    pub fn with_material_densities(mut self) -> Self {
        let density = |name: &Option<String>| {
            name.as_ref()
                .and_then(|n| self.materials.get(n))
                .and_then(|m| m.density)
        };
        if let Some(rho) = density(&self.bed.material) {
            self.bed.mass_rule = MassRule::Density;
            self.bed.density = rho;
        }
        if let Some(rho) = density(&self.ball.material) {
            let d = self.ball.diameter;
            self.ball.mass = rho * std::f64::consts::PI * d * d * d / 6.0;
        }
        self
    }

    /// The material whose density sets `key` (one of [`DENSITY_KEYS`]).
    pub fn density_setting(&self, key: &str) -> Option<&str> {
        let name = match key {
            "bed.mass_rule" | "bed.density" => self.bed.material.as_deref(),
            "ball.mass" => self.ball.material.as_deref(),
            _ => None,
        }?;
        self.materials.get(name)?.density.map(|_| name)
    }
}

impl Bed {
    /// Mass of a bead of diameter `d` [kg] under the chosen rule.
    pub fn mass_of(&self, d: f64) -> f64 {
        match self.mass_rule {
            MassRule::Linear => self.p_mass * d / self.d_lo,
            MassRule::Density => self.density * std::f64::consts::PI * d * d * d / 6.0,
        }
    }
}

/// Linear spring–dashpot parameters of one material pair (SPEC §2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairParams {
    /// Normal stiffness k_n [N/m], > 0. Default 2e6.
    pub kn: f64,
    /// Tangential stiffness k_t [N/m], ≥ 0. Default 4e6 (= 2 k_n, the paper).
    pub kt: f64,
    /// Normal damping γ [kg/s], ≥ 0. Default 100 (bead–bead), 200 (walls), 50 (ball).
    pub gamma: f64,
    /// Coulomb friction coefficient μ (tangential model "coulomb" only), ≥ 0. Default 0.5.
    pub mu: f64,
}

impl PairParams {
    const fn with_gamma(gamma: f64) -> Self {
        PairParams {
            kn: 2e6,
            kt: 4e6,
            gamma,
            mu: 0.5,
        }
    }
    /// Paper bead–bead values.
    pub const fn bead_bead() -> Self {
        Self::with_gamma(100.0)
    }
    /// Paper bead–wall values.
    pub const fn bead_wall() -> Self {
        Self::with_gamma(200.0)
    }
    /// Paper ball–bead values.
    pub const fn ball_bead() -> Self {
        Self::with_gamma(50.0)
    }
}

// A pair table in a file may give any subset of its keys; the missing ones take
// that pair's own defaults, hence one table type per material pair.
macro_rules! pair_table {
    ($(#[$doc:meta])* $name:ident, $default:expr) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
        #[serde(deny_unknown_fields, default)]
        pub struct $name {
            /// Normal stiffness k_n [N/m], > 0. Default 2e6.
            pub kn: f64,
            /// Tangential stiffness k_t [N/m], ≥ 0. Default 4e6 (= 2 k_n).
            pub kt: f64,
            /// Normal damping γ [kg/s], ≥ 0.
            pub gamma: f64,
            /// Coulomb friction coefficient μ ("coulomb" only), ≥ 0. Default 0.5.
            pub mu: f64,
        }
        impl Default for $name {
            fn default() -> Self {
                let p: PairParams = $default;
                $name {
                    kn: p.kn,
                    kt: p.kt,
                    gamma: p.gamma,
                    mu: p.mu,
                }
            }
        }
        impl $name {
            /// The pair parameters of this table.
            pub fn pair(&self) -> PairParams {
                PairParams {
                    kn: self.kn,
                    kt: self.kt,
                    gamma: self.gamma,
                    mu: self.mu,
                }
            }
        }
    };
}
pair_table!(
    /// Bead–bead contact parameters; γ defaults to 100 kg/s.
    BeadContact,
    PairParams::bead_bead()
);
pair_table!(
    /// Bead–wall contact parameters; γ defaults to 200 kg/s.
    WallContact,
    PairParams::bead_wall()
);

/// The cannonball (SPEC §1) with its contact parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Ball {
    /// Fire the ball after settling. Default true.
    pub enabled: bool,
    /// Diameter D [m], > 0. Default 0.175.
    pub diameter: f64,
    /// Mass [kg], > 0. Default 17.5.
    pub mass: f64,
    /// Launch speed [m/s], ≥ 0. Default 20.
    pub speed: f64,
    /// Angle θ from the horizontal in the y–z plane [deg], in (0, 180);
    /// velocity v·(0, −cos θ, −sin θ). Default 90 (straight down).
    pub angle: f64,
    /// Gap between the highest bead centre and the ball's lowest point [m], ≥ 0. Default 0.1.
    pub gap: f64,
    /// Ball–bead normal stiffness [N/m], > 0. Default 2e6.
    pub kn: f64,
    /// Ball–bead tangential stiffness [N/m], ≥ 0. Default 4e6.
    pub kt: f64,
    /// Ball–bead normal damping [kg/s], ≥ 0. Default 50.
    pub gamma: f64,
    /// Ball–bead friction coefficient ("coulomb" only), ≥ 0. Default 0.5.
    pub mu: f64,
    /// Ball–wall normal stiffness [N/m], > 0. Default 2e6.
    pub wall_kn: f64,
    /// Ball–wall tangential stiffness [N/m], ≥ 0. Default 4e6.
    pub wall_kt: f64,
    /// Ball–wall normal damping [kg/s], ≥ 0. Default 200.
    pub wall_gamma: f64,
    /// Ball–wall friction coefficient ("coulomb" only), ≥ 0. Default 0.5.
    pub wall_mu: f64,
    /// The ball's material, a name in `[materials]` (the Hertz law only:
    /// `contact.normal = "hertz"`, which replaces the k_n, k_t, γ and μ
    /// keys above by the materials' E, ν, e and μ). Its mass is `mass`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub material: Option<String>,
}

impl Default for Ball {
    fn default() -> Self {
        let b = PairParams::ball_bead();
        let w = PairParams::bead_wall();
        Ball {
            enabled: true,
            diameter: 0.175,
            mass: 17.5,
            speed: 20.0,
            angle: 90.0,
            gap: 0.1,
            kn: b.kn,
            kt: b.kt,
            gamma: b.gamma,
            mu: b.mu,
            wall_kn: w.kn,
            wall_kt: w.kt,
            wall_gamma: w.gamma,
            wall_mu: w.mu,
            material: None,
        }
    }
}

impl Ball {
    /// Ball–bead pair parameters.
    pub fn bead_pair(&self) -> PairParams {
        PairParams {
            kn: self.kn,
            kt: self.kt,
            gamma: self.gamma,
            mu: self.mu,
        }
    }
    /// Ball–wall pair parameters.
    pub fn wall_pair(&self) -> PairParams {
        PairParams {
            kn: self.wall_kn,
            kt: self.wall_kt,
            gamma: self.wall_gamma,
            mu: self.wall_mu,
        }
    }
}

/// Tangential contact sub-model (SPEC §2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Tangential {
    /// F_t = −k_t ξ t̂, history-free, no rotation (the paper's model).
    Paper,
    /// No tangential force.
    None,
    /// Linear history spring capped at μ|F_n| (Cundall–Strack, LAMMPS
    /// `hooke/history` without tangential damping), with rotation.
    Coulomb,
    /// Mindlin's spring of a Hertz contact, k_t = 8 G* √(R* ξ), with a
    /// dashpot from the restitution, capped at μ|F_n|, its force rescaled
    /// as the contact unloads (LAMMPS `mindlin_rescale/force`;
    /// `engine::contact::MindlinTangential`), with rotation. Under
    /// `contact.normal = "hertz"` only.
    Mindlin,
}

/// Rolling-resistance sub-model (`engine::contact::Rolling`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Rolling {
    /// No rolling resistance (nothing computed).
    #[default]
    None,
    /// The constant directional torque −μ_r R* |F_n| ω̂_r against the
    /// relative rolling spin (LIGGGHTS `rolling_friction cdt`).
    Cdt,
    /// The elastic–plastic spring of Ai et al. (2011): a rolling spring
    /// k_r = 2.25 k_n μ_r² R*² capped at the CDT couple, which holds a body
    /// at rest (LIGGGHTS `rolling_friction epsd` without its dashpot;
    /// `engine::contact::Epsd`).
    Epsd,
}

impl Rolling {
    pub fn is_none(&self) -> bool {
        *self == Rolling::None
    }
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

/// Contact sub-models of the scene.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ContactModel {
    /// Normal law: "hooke" (default) or "hertz" (set by `[materials]`).
    pub normal: Normal,
    /// "paper" (default), "none", "coulomb" or (Hertz) "mindlin".
    pub tangential: Tangential,
    /// Rolling resistance: "none" (default: not computed), "cdt" or "epsd"
    /// (Hertz with Mindlin's spring; the materials' `rolling_friction`). Written
    /// into the config and the run id only when set.
    #[serde(skip_serializing_if = "Rolling::is_none")]
    pub rolling: Rolling,
    /// Clamp the normal force at F_n ≥ 0 (no attraction at the end of a damped
    /// contact). Default false (the paper's linear dashpot).
    pub clamp: bool,
}

impl Default for ContactModel {
    fn default() -> Self {
        ContactModel {
            normal: Normal::Hooke,
            tangential: Tangential::Paper,
            rolling: Rolling::None,
            clamp: false,
        }
    }
}

/// Normal contact law (SPEC §2; `engine::contact::Normal`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Normal {
    /// Linear spring k_n ξ with the linear dashpot −γ v_n (paper eq. 1),
    /// set by each pair's k_n, k_t, γ and μ keys.
    Hooke,
    /// Hertz: F_n = (4/3) E* √R* ξ^{3/2}, with the dashpot
    /// −ĉ √(K m*) ξ^{1/4} v_n (K = (4/3) E* √R*: the Tsuji form, whose
    /// restitution does not depend on the impact speed), ĉ solved so that
    /// the pair's restitution is the one its materials give. Set by
    /// `[materials]` (E, ν, e, μ) named by the bed, the ball and the box.
    Hertz,
}

/// One material (`[materials.<name>]`), read by the Hertz law.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialSpec {
    /// Young's modulus E [Pa], > 0.
    pub youngs_modulus: f64,
    /// Poisson's ratio ν, in (−1, 0.5).
    pub poisson_ratio: f64,
    /// Coefficient of restitution e of a head-on impact on the same
    /// material, in (0, 1]. For unlike materials the pair's e is the
    /// geometric mean √(e₁ e₂).
    pub restitution: f64,
    /// Friction coefficient μ, ≥ 0 (read by tangential laws that slide;
    /// unlike materials: the geometric mean). Default 0.
    #[serde(default)]
    pub friction: f64,
    /// Rolling friction coefficient μ_r, ≥ 0 (read by `contact.rolling`;
    /// unlike materials: the geometric mean). Default 0 (and then not
    /// written: the configs and run ids of scenes from before it stay).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub rolling_friction: f64,
    /// Density ρ [kg/m³], > 0, optional: when given, the masses of the
    /// bodies of this material follow from it ([`Params::with_material_densities`]:
    /// the beads by `bed.mass_rule = "density"` at ρ, the ball ρ π d³/6),
    /// and those keys may not be given values of their own.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub density: Option<f64>,
}

/// The values of one pair of unlike materials (`[pairs.<a>.<b>]`, read by
/// the Hertz law), each in place of the mixing rule of [`MaterialSpec`]:
/// the pair's restitution, friction and rolling friction as measured on
/// the pair itself (a steel ball dropped on glass), where the geometric
/// means of the two materials' own values are only a convention. A value
/// not given is mixed as before.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PairSpec {
    /// Restitution e of the pair's head-on impact, in (0, 1].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub restitution: Option<f64>,
    /// Friction coefficient μ of the pair, ≥ 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub friction: Option<f64>,
    /// Rolling friction coefficient μ_r of the pair, ≥ 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rolling_friction: Option<f64>,
}

impl Params {
    /// The explicit values of the pair of materials `a` and `b`
    /// (`[pairs.a.b]` or `[pairs.b.a]`), if given.
    pub fn pair_spec(&self, a: &str, b: &str) -> Option<&PairSpec> {
        let of = |x: &str, y: &str| self.pairs.get(x).and_then(|t| t.get(y));
        of(a, b).or_else(|| of(b, a))
    }
}

/// Time-integration scheme (see `engine::integrate` for order, force calls
/// per step and the velocity each evaluates the damping with).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Scheme {
    /// Beeman predictor–corrector (SPEC §3, the paper's).
    Beeman,
    /// Velocity Verlet (forces evaluated with the half-step velocity).
    Verlet,
    /// Symplectic Euler, positions first (first order; damping sees the
    /// velocity one step behind).
    #[serde(rename = "symplectic_euler")]
    Euler,
    /// Gear's 5th-order predictor–corrector.
    Gear,
}

impl Scheme {
    /// Every scheme, in a fixed order.
    pub const ALL: [Scheme; 4] = [Scheme::Beeman, Scheme::Verlet, Scheme::Euler, Scheme::Gear];

    /// The name used in scenario files.
    pub fn name(self) -> &'static str {
        match self {
            Scheme::Beeman => "beeman",
            Scheme::Verlet => "verlet",
            Scheme::Euler => "symplectic_euler",
            Scheme::Gear => "gear",
        }
    }
}

/// Time integration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Integrator {
    /// "beeman" (default), "verlet", "symplectic_euler" or "gear".
    pub scheme: Scheme,
    /// Time step [s], > 0. Default 1e-5.
    pub dt: f64,
    /// When set, the time step is this fraction of the scheme's stability
    /// limit for the scene's stiffest contact (dense-packing factor
    /// included; `cannonball check` prints it), in (0, 10]; `dt` is then
    /// replaced by that value when the scenario is loaded. Unset by default.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dt_limit_fraction: Option<f64>,
}

impl Default for Integrator {
    fn default() -> Self {
        Integrator {
            scheme: Scheme::Beeman,
            dt: 1e-5,
            dt_limit_fraction: None,
        }
    }
}

/// Neighbour search: cell lists feeding Verlet lists with a skin.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Neighbor {
    /// Verlet skin [m], > 0: lists are rebuilt when a body has moved skin/2.
    /// Default 0.003. Changes the cost, never the result beyond round-off.
    pub skin: f64,
}

impl Default for Neighbor {
    fn default() -> Self {
        Neighbor { skin: 0.003 }
    }
}

/// Phase 1 (SPEC §4): release the bed from rest until it settles.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Settle {
    /// Run the settle phase. Default true.
    pub enabled: bool,
    /// Stop rules are checked only after this time [s], ≥ 0. Default 0.4.
    pub min_time: f64,
    /// Hard cap [s], > min_time. A bed that hits it is used but flagged. Default 1.5.
    pub max_time: f64,
    /// Settled when the kinetic energy is below this [J], ≥ 0. Default 1e-3.
    pub ke_threshold: f64,
    /// Stagnant when the kinetic energy changed by less than this [J] over
    /// `window_steps`, ≥ 0. Default 1e-3.
    pub delta_threshold: f64,
    /// Steps between stop-rule checks, ≥ 1. Default 100.
    pub window_steps: u32,
    /// The settle's own integrator scheme; unset = `integrator.scheme`.
    /// Lets runs that differ only in the shot's integrator share one bed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scheme: Option<Scheme>,
    /// The settle's own time step [s], > 0; unset = `integrator.dt`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dt: Option<f64>,
}

impl Default for Settle {
    fn default() -> Self {
        Settle {
            enabled: true,
            min_time: 0.4,
            max_time: 1.5,
            ke_threshold: 1e-3,
            delta_threshold: 1e-3,
            window_steps: 100,
            scheme: None,
            dt: None,
        }
    }
}

/// Phase 2 (the shot) stop rules (SPEC §4) and the runtime guard.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Stop {
    /// Stop rules on the kinetic energy apply only after this time [s], ≥ 0. Default 0.6.
    pub min_time: f64,
    /// Hard cap [s], > 0; reaching it is flagged. Default 3.0.
    pub max_time: f64,
    /// Done when the kinetic energy is below this [J], ≥ 0. Default 1e-3.
    pub ke_threshold: f64,
    /// Done when the kinetic energy changed by less than this [J] over
    /// `window_steps`, ≥ 0. Default 1e-3.
    pub delta_threshold: f64,
    /// Steps between stop-rule checks, ≥ 1. Default 100.
    pub window_steps: u32,
    /// Runtime guard: a run whose largest overlap exceeds this fraction of the
    /// smaller diameter is stopped as unstable, in (0, 1]. Default 0.5.
    pub max_overlap_ratio: f64,
    /// Runtime guard: a run whose mechanical energy (kinetic + potential +
    /// elastic, less what a driven boundary fed in) rises above its value
    /// at the start of the phase by more than this fraction of the energy
    /// available to the phase (what physics could supply it: its kinetic
    /// and elastic energy at the start, the largest potential-energy drop
    /// its bodies can reach, the work of driven boundaries) is stopped as
    /// unstable: dissipation only lowers it, so the rise is energy the
    /// integration made. > 0 (`inf` turns it off); checked in both phases.
    /// Default 0.05 (see docs/numerics.md, the energy balance's margins).
    pub max_energy_gain: Limit,
    /// Runtime guard: a run that has dissipated more than this multiple of
    /// the energy available to the phase is stopped as unstable: it made
    /// energy and damped it. The same bound holds the pair dashpots'
    /// count from their power: past it, the velocity they see chatters
    /// from step to step. ≥ 1, or "off". Default 1.05.
    pub max_dissipation: Limit,
    /// Runtime guard on the energy residual, the kinetic, potential,
    /// elastic and dissipated energy less their sum at the start
    /// (`energy_residual` in the series; with the dissipation counted from
    /// the contacts' work it is the integrator's error): a run whose
    /// residual rises above this fraction of the energy available to the
    /// phase made energy (what it dissipated included) and is stopped as
    /// unstable. > 0, or "off". A residual below zero (energy the
    /// integrator lost) is inaccuracy, not instability, and is reported,
    /// not guarded. Default 0.05.
    pub max_energy_residual: Limit,
}

impl Default for Stop {
    fn default() -> Self {
        Stop {
            min_time: 0.6,
            max_time: 3.0,
            ke_threshold: 1e-3,
            delta_threshold: 1e-3,
            window_steps: 100,
            max_overlap_ratio: 0.5,
            max_energy_gain: Limit::At(0.05),
            max_dissipation: Limit::At(1.05),
            max_energy_residual: Limit::At(0.05),
        }
    }
}

/// The tolerance of a runtime guard: a number, or `"off"` (the guard never
/// fires). Written as the number or the string, in TOML and JSON alike.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Limit {
    At(f64),
    Off,
}

impl Limit {
    /// Whether `x` is past the limit (a NaN always is, unless off).
    pub fn exceeded(self, x: f64) -> bool {
        match self {
            Limit::At(l) => x.is_nan() || x > l,
            Limit::Off => false,
        }
    }
    /// The value, `None` when off.
    pub fn value(self) -> Option<f64> {
        match self {
            Limit::At(l) => Some(l),
            Limit::Off => None,
        }
    }
}

impl std::fmt::Display for Limit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Limit::At(l) => write!(f, "{l}"),
            Limit::Off => f.write_str("off"),
        }
    }
}

impl Serialize for Limit {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Limit::At(l) => s.serialize_f64(*l),
            Limit::Off => s.serialize_str("off"),
        }
    }
}

impl<'de> Deserialize<'de> for Limit {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl serde::de::Visitor<'_> for V {
            type Value = Limit;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a number or \"off\"")
            }
            fn visit_f64<E: serde::de::Error>(self, x: f64) -> Result<Limit, E> {
                Ok(Limit::At(x))
            }
            fn visit_i64<E: serde::de::Error>(self, x: i64) -> Result<Limit, E> {
                Ok(Limit::At(x as f64))
            }
            fn visit_u64<E: serde::de::Error>(self, x: u64) -> Result<Limit, E> {
                Ok(Limit::At(x as f64))
            }
            fn visit_str<E: serde::de::Error>(self, x: &str) -> Result<Limit, E> {
                if x == "off" {
                    Ok(Limit::Off)
                } else {
                    Err(E::invalid_value(serde::de::Unexpected::Str(x), &self))
                }
            }
        }
        d.deserialize_any(V)
    }
}

/// Output settings. They change what is written, never the physics.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Output {
    /// Sampling interval of the observables [s], > 0. Default 1e-3.
    pub sample_every: f64,
    /// Write a full trajectory frame every this many seconds [s]; unset = none.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trajectory_every: Option<f64>,
    /// Write trajectory frames only while the phase time is at most this
    /// [s], > 0 (each phase counts from its own t = 0); unset = the whole
    /// phase. Bounds the file when only the impact is wanted (an animation).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trajectory_until: Option<f64>,
    /// Time the run this many times and keep the shortest engine wall time
    /// (`wall_time_min_s` in meta.json; results are the first run's, and
    /// bit-identical anyway), ≥ 1. For work–precision studies. Default 1.
    pub timing_repeats: u32,
    /// Write a checkpoint (the full state to continue from) into the run's
    /// partial folder every this many wall-clock seconds [s], > 0; unset =
    /// none. A run that finds a checkpoint of its own id continues from it,
    /// bit-identically (see docs/sweeps.md, "Checkpoints").
    #[serde(skip_serializing_if = "Option::is_none")]
    pub checkpoint_every: Option<f64>,
}

impl Default for Output {
    fn default() -> Self {
        Output {
            sample_every: 1e-3,
            trajectory_every: None,
            trajectory_until: None,
            timing_repeats: 1,
            checkpoint_every: None,
        }
    }
}

/// Numerical probes: scenes made to measure the integration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Probe {
    /// Replace the scene by two beads of diameter `bed.d_lo` (masses by
    /// `bed.mass_rule`) meeting head-on in free space — no gravity, walls,
    /// ball or settle — with the bead–bead contact parameters. The run
    /// measures the restitution, contact duration and largest overlap of
    /// the collision against their closed forms (meta.json `collision`).
    /// Default false.
    pub collision: bool,
    /// Relative approach speed [m/s], > 0. Default 1.
    pub speed: f64,
    /// Gap between the surfaces at the start [m], ≥ 0, to which u·speed·dt
    /// is added with u uniform in [0, 1) drawn from the seed: where in a
    /// step the contact begins. Default 1e-4.
    pub gap: f64,
}

impl Default for Probe {
    fn default() -> Self {
        Probe {
            collision: false,
            speed: 1.0,
            gap: 1e-4,
        }
    }
}

/// Material of an explicit body.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Material {
    /// A bead: bead–bead and bead–wall parameters.
    Bead,
    /// A ball: ball–bead and ball–wall parameters, handled as a large body.
    Ball,
}

/// One explicit body (`[[bodies]]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodySpec {
    /// Centre [m].
    pub pos: [f64; 3],
    /// Velocity [m/s]. Default 0.
    #[serde(default)]
    pub vel: [f64; 3],
    /// Diameter [m], > 0.
    pub diameter: f64,
    /// Mass [kg], > 0.
    pub mass: f64,
    /// "bead" (default) or "ball".
    #[serde(default = "default_material")]
    pub material: Material,
}

fn default_material() -> Material {
    Material::Bead
}
