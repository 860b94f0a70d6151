//! Solving the landing problem: one fixed-final-time SOCP ([`fixed`]), the free-final-time
//! search ([`search`]), the full-problem checker ([`check`]) and tightness extraction
//! ([`tightness`]), plus the JSON response the CLI prints.

pub mod check;
pub mod fixed;
pub mod search;
pub mod solution;
pub mod tightness;

pub use check::{CheckReport, MaxViolation, check};
pub use fixed::{FixedOutcome, solve_fixed_tf, solve_fixed_tf_kept};
pub use search::{SearchOutcome, SearchResult, SearchStop, solve_free_tf};
pub use solution::{Solution, SolverStatus, StrategyReport, Trajectory};

use serde::Serialize;

/// Top-level verdict of a request.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// A verified optimal trajectory is attached.
    Optimal,
    /// The problem has no feasible trajectory (certified); `reason` says why.
    Infeasible,
    /// The solver could not decide; `reason` says why. No trajectory is attached.
    Failed,
}

/// Phase timings, ms.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Timings {
    /// Wall time of the whole request.
    pub total: f64,
}

/// What `tpdg solve` prints: the verdict, how it was reached, and the solution fields.
#[derive(Debug, Clone, Serialize)]
pub struct SolveResponse {
    /// Verdict.
    pub status: Status,
    /// Which algorithm produced it (`full` for the LCvx search or a fixed-tf solve).
    pub path: &'static str,
    /// Why the problem is infeasible or the solve failed (absent when optimal).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// Number of fixed-tf SOCP solves spent.
    pub solves: usize,
    /// Lower bound on the fuel of any trajectory (the relaxation's optimum over the searched
    /// final times), kg; equals `fuel_kg` when the relaxation is lossless there. Full search only.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fuel_bound_kg: Option<f64>,
    /// The solution (only when `status` is `optimal`).
    #[serde(flatten, skip_serializing_if = "Option::is_none")]
    pub solution: Option<Box<Solution>>,
    /// Timings.
    pub timings_ms: Timings,
}

impl SolveResponse {
    /// Turns an accepted solution into a response, refusing it when the full-problem checker
    /// did not pass: the service never returns an unverified trajectory.
    pub fn from_solution(sol: Box<Solution>, solves: usize, total_ms: f64) -> Self {
        if sol.check.passed {
            SolveResponse {
                status: Status::Optimal,
                path: "full",
                reason: None,
                solves,
                fuel_bound_kg: None,
                solution: Some(sol),
                timings_ms: Timings { total: total_ms },
            }
        } else {
            Self::without_solution(
                Status::Failed,
                format!(
                    "solution at tf = {:.3} s failed the full-problem check: {}",
                    sol.tf_s,
                    sol.check.failed.join(", ")
                ),
                solves,
                total_ms,
            )
        }
    }

    /// A response with no trajectory.
    pub fn without_solution(status: Status, reason: String, solves: usize, total_ms: f64) -> Self {
        SolveResponse {
            status,
            path: "full",
            reason: Some(reason),
            solves,
            fuel_bound_kg: None,
            solution: None,
            timings_ms: Timings { total: total_ms },
        }
    }

    /// Response of a free-final-time search.
    pub fn from_search(res: SearchResult, total_ms: f64) -> Self {
        match res.outcome {
            SearchOutcome::Optimal {
                solution,
                fuel_bound_kg,
                ..
            } => {
                let mut r = Self::from_solution(solution, res.solves, total_ms);
                if r.status == Status::Optimal {
                    r.fuel_bound_kg = Some(fuel_bound_kg);
                }
                r
            }
            SearchOutcome::Infeasible { reason } => {
                Self::without_solution(Status::Infeasible, reason, res.solves, total_ms)
            }
            SearchOutcome::Failed { reason } => {
                Self::without_solution(Status::Failed, reason, res.solves, total_ms)
            }
        }
    }

    /// Response of one fixed-tf solve.
    pub fn from_fixed(out: FixedOutcome, total_ms: f64) -> Self {
        match out {
            FixedOutcome::Optimal(sol) => Self::from_solution(sol, 1, total_ms),
            FixedOutcome::Infeasible { reason, iterations } => Self::without_solution(
                Status::Infeasible,
                reason,
                usize::from(iterations > 0),
                total_ms,
            ),
            FixedOutcome::Failed { reason } => {
                Self::without_solution(Status::Failed, reason, 1, total_ms)
            }
        }
    }
}
