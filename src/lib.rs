//! cannonball: DEM simulation of a cannonball fired into a granular bed,
//! inside a declarative experiment framework.
//!
//! Data flows one way: [`scenario`] → [`plan`] → [`engine`] → [`exec`] →
//! [`store`] → [`report`]; [`command`] is one function per command of the
//! binary on top of them, writing to a [`console::Console`].

pub mod analysis;
pub mod bench;
pub mod command;
pub mod console;
pub mod engine;
pub mod exec;
pub mod memory;
pub mod plan;
pub mod report;
pub mod scenario;
pub mod store;
