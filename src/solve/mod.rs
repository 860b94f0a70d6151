//! Solving the landing problem: one fixed-final-time SOCP ([`fixed`]; with Clarabel, or the
//! structured interior-point method of [`ipm`] when configured, cold or [`warm`]-started), the
//! free-final-time search ([`search`]), the T-PDG online pipeline ([`pipeline`]), the
//! full-problem checker ([`check`](mod@check)), the closest safe landing when the target is out
//! of reach ([`divert`]) and tightness extraction ([`tightness`]), the strategy a T-PDG solve is
//! told ([`strategy`]), plus the JSON response they share ([`response`]).

mod brent;
pub mod check;
pub mod divert;
mod divert_kinks;
mod divert_search;
pub mod fixed;
pub mod ipm;
pub mod pipeline;
pub mod response;
pub mod reuse;
pub mod search;
pub mod solution;
pub mod strategy;
pub mod tightness;
pub mod trajectory;
pub mod warm;

pub use check::{CheckReport, MaxViolation, check};
pub use divert::{Divert, reference_min_miss};
pub use fixed::{
    FixedOutcome, LosslessOutcome, make_reduced_lossless, solve_fixed_tf, solve_fixed_tf_kept,
    solve_fixed_tf_lossless, solve_fixed_tf_reduced,
};
pub use pipeline::{keep_configured_families, keep_mask, solve_tpdg};
pub use response::{Optimality, Path, PipelineReport, SolveResponse, Status, Timings, solve_full};
pub use search::{
    ScanStart, SearchOutcome, SearchResult, SearchStop, solve_free_tf, solve_free_tf_from,
};
pub use solution::{Solution, SolverStatus, StrategyReport};
pub use strategy::{FixedPredictor, NoPredictor, PredictError, Strategy, StrategyPredictor};
pub use trajectory::Trajectory;
