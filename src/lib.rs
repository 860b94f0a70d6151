//! tpdg: transformer-accelerated powered descent guidance.
//!
//! Library first: the binary (`src/main.rs`) is a thin clap front end over these modules.
//! - [`config`]: mission configuration (planet, vehicle, discretisation, solver settings).
//! - [`problem`]: theta, the exact discretisation, the constraint catalogue, SOCP assembly.
//! - [`solve`]: the fixed-final-time solve, the free-final-time search, the T-PDG pipeline,
//!   the full-problem checker and tightness extraction.
//! - [`dataset`]: drawing theta around the nominal case.
//! - [`predict`]: the strategy type and the predictors the pipeline consults, including the
//!   trained ONNX models.
//! - [`eval`]: the paper's results table on the held-out test split.
//! - [`server`]: `tpdg serve`, the HTTP/JSON guidance service.
//! - [`client`]: a small async client of that service.
//! - [`loadgen`]: `tpdg loadgen`, open- and closed-loop load against a running service.
//! - [`sim`]: `tpdg sim`, a closed-loop 3-DoF simulator flying the service's guidance.

#![warn(missing_docs)]

pub mod client;
pub mod config;
pub mod dataset;
pub mod eval;
pub mod loadgen;
pub mod predict;
pub mod problem;
pub mod server;
pub mod sim;
pub mod solve;

pub use config::{Config, ConfigError};
pub use problem::{Problem, Theta, ThetaError, ThetaSi};
