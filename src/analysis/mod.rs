//! Analyses of stored runs against published laws of impact into granular
//! beds. Pure functions of samples and parameters: nothing here
//! knows files or Polars. `drag` fits one run's penetration (Katsuragi &
//! Durian 2007) and is stored in its `meta.json`; `scaling` fits the final
//! depths of a sweep against the scaling law of Uehara et al. (2003);
//! `heap` fits the angle of repose of a bed settled without side walls.

pub mod drag;
pub mod heap;
pub mod scaling;
