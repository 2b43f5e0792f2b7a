//! The model of a scene: its sub-models (normal and tangential laws,
//! rolling, integrator, damping, clamp) and per-pair coefficients, resolved
//! once from the parameters before a world is made. The study's own
//! coefficients are resolved here too (`Model::study`, from `study`), so the
//! kernels and the preflight read them instead of re-deriving them.

use super::V3;
use super::contact::{
    Cdt, CoulombTangential, Epsd, MindlinTangential, NoTangential, PairCoef, PaperTangential,
    Rolled, hertz_pair,
};
use super::integrate::{Beeman, Gear, SymplecticEuler, Verlet};
use super::needs::Needs;
use super::walls::Walls;
use crate::scenario::params::{
    Material, Normal as NormalKind, Params, Profile, Rolling as RollingKind, Scheme as SchemeKind,
    Tangential as TangentialKind,
};

/// The sub-models and constants of a scene, resolved once.
#[derive(Debug, Clone, Copy)]
pub struct Model {
    /// The default model, or the study's code (`super::study`): chosen
    /// here once, it picks the step that `dispatch` runs.
    pub profile: Profile,
    pub normal: NormalKind,
    pub tangential: TangentialKind,
    /// The rolling law (validated: with Mindlin's spring only).
    pub rolling: RollingKind,
    pub clamp: bool,
    /// Some pair the scene can have has γ ≠ 0 (otherwise the damping term
    /// is compiled out).
    pub damped: bool,
    pub scheme: SchemeKind,
    pub dt: f64,
    pub gravity: Option<V3>,
    pub walls: Walls,
    pub skin: f64,
    /// Use the AVX2 builds of the hot passes (detected at run time; results
    /// are bit-identical either way).
    pub simd: bool,
    pub bead_bead: PairCoef,
    pub bead_wall: PairCoef,
    /// Ball–bead coefficients: those of the pair (under `study-code`, of
    /// the force on the bead: the bead's own; the ball's side is in `study`).
    pub ball_bead: PairCoef,
    pub ball_wall: PairCoef,
    /// The study's own coefficients (`study-code` only).
    pub study: Option<super::study::StudyCoef>,
}

impl Model {
    /// The study's own coefficients; only the study's kernels ask, and they
    /// run only under `study-code`.
    pub fn study_coef(&self) -> super::study::StudyCoef {
        self.study
            .expect("the study's kernels run on a study-code model")
    }

    pub fn from_params(p: &Params) -> Self {
        let g = V3::from(p.gravity.vector);
        let pairs = [
            p.bead.pair(),
            p.wall.pair(),
            p.ball.bead_pair(),
            p.ball.wall_pair(),
        ];
        // The pairs the scene can have: a pair that cannot occur does not
        // switch the dashpot on.
        let walls_any = p.container.walls || p.container.floor;
        let ball = p.ball.enabled || p.bodies.iter().any(|b| b.material == Material::Ball);
        let mut coef: [PairCoef; 4] = pairs.map(Into::into);
        if p.contact.normal == NormalKind::Hertz {
            // Each pair from its two materials (validated: every body the
            // scene has names one; a pair that cannot occur takes the
            // bed's, unused).
            let name = |n: &Option<String>| n.as_ref().or(p.bed.material.as_ref()).cloned();
            let spec = |n: &Option<String>| {
                n.as_ref()
                    .and_then(|n| p.materials.get(n))
                    .copied()
                    .unwrap_or(crate::scenario::params::MaterialSpec {
                        youngs_modulus: 1.0,
                        poisson_ratio: 0.0,
                        restitution: 1.0,
                        friction: 0.0,
                        rolling_friction: 0.0,
                        density: None,
                    })
            };
            let (bed, wall, lb) = (
                name(&p.bed.material),
                name(&p.container.material),
                name(&p.ball.material),
            );
            // A pair's explicit values ([pairs.a.b]), where given.
            let pair = |a: &Option<String>, b: &Option<String>| {
                hertz_pair(
                    &spec(a),
                    &spec(b),
                    a.as_ref()
                        .zip(b.as_ref())
                        .and_then(|(a, b)| p.pair_spec(a, b)),
                    p.contact.clamp,
                )
            };
            coef = [
                pair(&bed, &bed),
                pair(&bed, &wall),
                pair(&lb, &bed),
                pair(&lb, &wall),
            ];
        }
        let (ball_bead, study) = match p.profile {
            Profile::Default => (coef[2], None),
            Profile::StudyCode => {
                let (bead, ball) = super::study::ball_bead_sides(p);
                (bead, Some(super::study::StudyCoef { ball_own: ball }))
            }
        };
        Model {
            profile: p.profile,
            normal: p.contact.normal,
            tangential: p.contact.tangential,
            rolling: p.contact.rolling,
            clamp: p.contact.clamp,
            damped: coef
                .iter()
                .zip([true, walls_any, ball, ball && walls_any])
                .any(|(c, present)| present && c.gamma != 0.0),
            scheme: p.integrator.scheme,
            dt: p.integrator.dt,
            gravity: (g != V3::zeros()).then_some(g),
            // The shot's walls: the side walls are gone when released.
            walls: Walls::new(
                (p.container.walls && !p.container.release).then_some(p.container.side),
                p.container.floor,
            ),
            skin: p.neighbor.skin,
            simd: simd_available(),
            bead_bead: coef[0],
            bead_wall: coef[1],
            ball_bead,
            study,
            ball_wall: coef[3],
        }
    }

    /// The model of the settle phase: the scene's, with the settle's own
    /// scheme and time step when `settle.scheme` / `settle.dt` are set.
    pub fn for_settle(p: &Params) -> Self {
        let mut m = Model::from_params(p);
        m.scheme = p.settle.scheme.unwrap_or(m.scheme);
        m.dt = p.settle.dt.unwrap_or(m.dt);
        if p.container.release {
            m.walls = Walls::new(Some(p.container.side), p.container.floor);
        }
        m
    }

    /// What the chosen sub-models need stored.
    pub fn needs(&self) -> Needs {
        let walls = self.walls.any();
        if self.profile == Profile::StudyCode {
            return Needs {
                walls,
                ..super::study::NEEDS
            };
        }
        macro_rules! of_s {
            ($t:ty) => {
                match self.scheme {
                    SchemeKind::Beeman => Needs::of::<$t, Beeman>(self.damped, walls),
                    SchemeKind::Verlet => Needs::of::<$t, Verlet>(self.damped, walls),
                    SchemeKind::Euler => Needs::of::<$t, SymplecticEuler>(self.damped, walls),
                    SchemeKind::Gear => Needs::of::<$t, Gear>(self.damped, walls),
                }
            };
        }
        match self.tangential {
            TangentialKind::Paper => of_s!(PaperTangential),
            TangentialKind::None => of_s!(NoTangential),
            TangentialKind::Coulomb => of_s!(CoulombTangential),
            TangentialKind::Mindlin => match self.rolling {
                RollingKind::None => of_s!(MindlinTangential),
                RollingKind::Cdt => of_s!(Rolled<MindlinTangential, Cdt>),
                RollingKind::Epsd => of_s!(Rolled<MindlinTangential, Epsd>),
            },
        }
    }

    pub fn rotation(&self) -> bool {
        self.needs().rotation
    }
}

/// AVX2 and FMA present (x86-64 only).
pub fn simd_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}
