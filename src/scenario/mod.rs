//! The scenario language: the parameter tree, files, layering, validation.

pub mod load;
pub mod params;
pub mod validate;

pub use load::{Scenario, ScenarioError, load, load_str};
pub use params::Params;
