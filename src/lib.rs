//! tpdg: transformer-accelerated powered descent guidance.
//!
//! Library first: the binary (`src/main.rs`, commands in `src/cli/`) is a thin clap front end
//! over these modules. They form layers that only import downward (`tests/layers.rs` enforces
//! it; modules on one line do not import each other):
//!
//! ```text
//! config -> summary -> problem -> solve -> predict -> dataset -> {eval, api} -> server
//!        -> client -> {sim, loadgen}
//! ```
//!
//! - [`config`]: mission configuration (planet, vehicle, discretisation, solver settings).
//! - [`summary`]: percentiles and summaries of samples, for reports.
//! - [`problem`]: theta and its feature row, the exact discretisation, the constraint
//!   catalogue, SOCP assembly.
//! - [`solve`]: the fixed-final-time solve, the free-final-time search, the T-PDG pipeline and
//!   the strategy it is told, the full-problem checker, tightness extraction, the response.
//! - [`predict`]: the predictors the pipeline consults, including the trained ONNX models
//!   (embedded in the binary, or from a directory).
//! - [`dataset`]: drawing theta, labelling it with full solves, storing and merging datasets.
//! - [`eval`]: the paper's results table on held-out theta.
//! - [`api`]: the wire types of the service (JSON and protobuf) and their conversions.
//! - [`server`]: `tpdg serve`, the HTTP/JSON and gRPC guidance service.
//! - [`client`]: a small async client of that service.
//! - [`sim`]: `tpdg sim`, a closed-loop 3-DoF simulator flying the service's guidance.
//! - [`loadgen`]: `tpdg loadgen`, open- and closed-loop load against a running service.

#![warn(missing_docs)]

pub mod api;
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
pub mod summary;

pub use config::{Config, ConfigError};
pub use problem::{Problem, Theta, ThetaError, ThetaSi};
