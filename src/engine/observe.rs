//! Observables (SPEC §5): one sample per `output.sample_every`.

/// Simulation phase.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Phase {
    Settle,
    Shot,
}

impl Phase {
    pub fn name(self) -> &'static str {
        match self {
            Phase::Settle => "settle",
            Phase::Shot => "shot",
        }
    }
}

/// Ball observables; present only when the scene has a ball.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BallObs {
    /// |v| [m/s].
    pub speed: f64,
    /// Centre height [m].
    pub z: f64,
    /// Bed surface before impact minus the ball's lowest point [m].
    pub depth: Option<f64>,
}

/// The observables of one state.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Obs {
    /// Time of the state since the phase started [s].
    pub t: f64,
    /// Beads + ball, translational + rotational [J].
    pub kinetic_energy: f64,
    /// Gravitational, relative to z = 0 [J].
    pub potential_energy: f64,
    /// Σ ½ k_n ξ² over contacts, plus ½ k_t |s|² of tangential springs [J].
    pub elastic_energy: f64,
    /// Energy the contacts have dissipated since the phase began [J]: the
    /// work the contact forces did on the bodies along the stepped
    /// trajectory, less what their springs hold (see
    /// `World::observe_energy`); zero in a scene where nothing dissipates.
    pub dissipated_energy: f64,
    /// kinetic + potential + elastic + dissipated − the same at the start of
    /// the phase [J]: the integrator's error (no external work is done on
    /// these scenes: walls are fixed, the ball is in the initial energy of
    /// the shot; under `study-code` the walls' feed is in the dissipation,
    /// negative).
    pub energy_residual: f64,
    /// Largest ξ / smaller diameter over all contacts.
    pub max_overlap_ratio: f64,
    /// Contacts, walls included.
    pub contacts: u64,
    pub ball: Option<BallObs>,
}

impl Obs {
    /// Kinetic + potential + elastic + dissipated [J].
    pub fn total_energy(&self) -> f64 {
        self.kinetic_energy + self.potential_energy + self.elastic_energy + self.dissipated_energy
    }
}

/// One row of a run's series.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Sample {
    pub phase: Phase,
    pub obs: Obs,
}
