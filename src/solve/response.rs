//! The verdict of a request as the API returns it: status, path, solution, timings.
//!
//! Built from the outcome of a search ([`SolveResponse::from_search`]), of one fixed-tf solve
//! ([`SolveResponse::from_fixed`]) or of the pipeline; every constructor refuses a solution
//! the full-problem checker did not pass, so no unverified trajectory can reach a client.

use serde::Serialize;

use super::divert::Divert;
use super::fixed::{FixedOutcome, LosslessOutcome};
use super::search::{SearchOutcome, SearchResult, SearchStop, solve_free_tf};
use super::solution::Solution;
use crate::problem::Problem;
use crate::problem::assemble::ProblemSize;

/// Top-level verdict of a request.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// A verified optimal trajectory is attached.
    Optimal,
    /// The problem has no feasible trajectory (certified); `reason` says why.
    Infeasible,
    /// The solver could not decide; `reason` says why. No trajectory is attached.
    Failed,
    /// The caller's deadline passed before a verified answer was ready. No trajectory.
    DeadlineExceeded,
}

impl Status {
    /// The JSON name (`optimal`, `infeasible`, ...), for metric labels and reports.
    pub fn as_str(self) -> &'static str {
        match self {
            Status::Optimal => "optimal",
            Status::Infeasible => "infeasible",
            Status::Failed => "failed",
            Status::DeadlineExceeded => "deadline_exceeded",
        }
    }
}

/// How far an `optimal` answer is known to be the fuel optimum over the final time: a search cut
/// short returns its best verified trajectory, safe to fly but not known to be the optimum, and
/// says so here rather than as a plain optimum.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Optimality {
    /// The full search's bracket shrank to `search.tf_tol_s`: the fuel-optimal final time.
    Converged,
    /// The request's deadline cut the full search after a feasible final time was found: the
    /// best verified probe so far (`fuel_bound_kg` bounds the probed final times only).
    Deadline,
    /// `search.max_solves` cut the full search: the best verified probe so far.
    MaxSolves,
    /// The fast path: the optimum at the models' final time (after the final-time correction);
    /// its distance to the full search's optimum is measured by `tpdg eval`, not certified.
    PredictedTf,
    /// One fixed-final-time solve at the final time the caller gave (`tpdg solve --tf`).
    FixedTf,
}

impl Optimality {
    /// The JSON name (`converged`, `deadline`, ...), for metric labels and reports.
    pub fn as_str(self) -> &'static str {
        match self {
            Optimality::Converged => "converged",
            Optimality::Deadline => "deadline",
            Optimality::MaxSolves => "max_solves",
            Optimality::PredictedTf => "predicted_tf",
            Optimality::FixedTf => "fixed_tf",
        }
    }

    /// True for a search cut short (`deadline`, `max_solves`).
    pub fn truncated(self) -> bool {
        matches!(self, Optimality::Deadline | Optimality::MaxSolves)
    }
}

impl From<SearchStop> for Optimality {
    fn from(s: SearchStop) -> Self {
        match s {
            SearchStop::Converged => Optimality::Converged,
            SearchStop::Deadline => Optimality::Deadline,
            SearchStop::MaxSolves => Optimality::MaxSolves,
        }
    }
}

/// Which algorithm produced the answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Path {
    /// T-PDG: the first reduced solve at the predicted tf passed the guard.
    Reduced,
    /// T-PDG: passed after repair rounds or at a tf from the schedule.
    Repaired,
    /// T-PDG: the reduced solves did not pass, or the prediction was unusable (e.g. theta
    /// outside the models' training domain); the full search answered (`reason` says why).
    Fallback,
    /// The full LCvx search (or one full fixed-tf solve) was asked for directly.
    Full,
    /// The target was out of reach: the answer is `infeasible` with a verified `divert` to the
    /// closest safe landing (from either mode's full search).
    Divert,
}

impl Path {
    /// The JSON name (`reduced`, `repaired`, `fallback`, `full`, `divert`), for labels and
    /// reports.
    pub fn as_str(self) -> &'static str {
        match self {
            Path::Reduced => "reduced",
            Path::Repaired => "repaired",
            Path::Fallback => "fallback",
            Path::Full => "full",
            Path::Divert => "divert",
        }
    }
}

/// Phase timings, ms. Phases that did not run are 0.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, utoipa::ToSchema)]
pub struct Timings {
    /// Strategy prediction.
    pub predict: f64,
    /// First reduced solve at each tried tf (assembly + Clarabel + extraction).
    pub reduced_solve: f64,
    /// Guard: dropped-constraint slacks and the full-problem checker.
    pub guard: f64,
    /// Repair rounds (re-solves with violated constraints added).
    pub repair: f64,
    /// Optional tf refinement.
    pub refine: f64,
    /// The full search (fallback or `full` mode).
    pub fallback: f64,
    /// Wall time of the whole request.
    pub total: f64,
}

/// What the pipeline did, for the response.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct PipelineReport {
    /// Predictor name.
    pub predictor: String,
    /// Repair rounds spent (over all tried final times).
    pub repair_rounds: usize,
    /// Final times tried with reduced solves (1 when the predicted tf worked).
    pub tf_attempts: usize,
    /// Size of the last reduced problem solved.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reduced_size: Option<ProblemSize>,
    /// Size of the full fixed-tf problem.
    pub full_size: ProblemSize,
}

/// What `tpdg solve` prints: the verdict, how it was reached, and the solution fields.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct SolveResponse {
    /// Verdict.
    pub status: Status,
    /// Which algorithm produced it.
    pub path: Path,
    /// How far the trajectory is known to be optimal (when `status` is `optimal`):
    /// `converged`, `deadline` or `max_solves` (a truncated search), `predicted_tf` (fast
    /// path), `fixed_tf`. With a divert: `converged`, or `deadline` / `max_solves` when the
    /// divert search was cut after the verdict (the closest landing found so far).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub optimality: Option<Optimality>,
    /// Why the problem is infeasible or the solve failed, or a note on the path taken.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// Number of fixed-tf SOCP solves spent (reduced and full).
    pub solves: usize,
    /// Lower bound on the fuel of any trajectory (the relaxation's optimum over the searched
    /// final times), kg; equals `fuel_kg` when the relaxation is lossless there. Full search, and
    /// fixed-tf solves that needed lossless rounds, only.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fuel_bound_kg: Option<f64>,
    /// The solution (only when `status` is `optimal`).
    #[serde(flatten, skip_serializing_if = "Option::is_none")]
    pub solution: Option<Box<Solution>>,
    /// Only when `status` is `infeasible` and the request asked for a divert (the default):
    /// the closest safe landing with its verified trajectory, or null when there is none
    /// anywhere (`reason` says why).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<Divert>, nullable)]
    pub divert: Option<Option<Box<Divert>>>,
    /// T-PDG pipeline details (T-PDG mode only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pipeline: Option<PipelineReport>,
    /// Timings.
    pub timings_ms: Timings,
}

impl SolveResponse {
    /// Turns an accepted solution into a response, refusing it when the full-problem checker
    /// did not pass: the service never returns an unverified trajectory.
    pub fn from_solution(
        sol: Box<Solution>,
        path: Path,
        optimality: Optimality,
        solves: usize,
    ) -> Self {
        if sol.guard.passed {
            SolveResponse {
                status: Status::Optimal,
                path,
                optimality: Some(optimality),
                reason: None,
                solves,
                fuel_bound_kg: None,
                solution: Some(sol),
                divert: None,
                pipeline: None,
                timings_ms: Timings::default(),
            }
        } else {
            let reason = format!(
                "solution at tf = {:.3} s failed the full-problem check: {}",
                sol.tf_s,
                sol.guard.failed.join(", ")
            );
            Self::without_solution(Status::Failed, path, reason, solves)
        }
    }

    /// A response with no trajectory.
    pub fn without_solution(status: Status, path: Path, reason: String, solves: usize) -> Self {
        SolveResponse {
            status,
            path,
            optimality: None,
            reason: Some(reason),
            solves,
            fuel_bound_kg: None,
            solution: None,
            divert: None,
            pipeline: None,
            timings_ms: Timings::default(),
        }
    }

    /// Response of a free-final-time search taken on `path`.
    pub fn from_search(res: SearchResult, path: Path) -> Self {
        match res.outcome {
            SearchOutcome::Optimal {
                solution,
                fuel_bound_kg,
                stop,
            } => {
                let mut r = Self::from_solution(solution, path, stop.into(), res.solves);
                if r.status == Status::Optimal {
                    r.fuel_bound_kg = Some(fuel_bound_kg);
                }
                r
            }
            SearchOutcome::Infeasible {
                reason,
                divert,
                stop,
            } => {
                let mut r = Self::without_solution(Status::Infeasible, path, reason, res.solves);
                if let Some(d) = divert {
                    // Every divert trajectory passed the checker with its landing point as the
                    // target; a guard that did not pass is never attached.
                    let d = d.ok().filter(|d| d.guard.passed);
                    if d.is_some() {
                        r.path = Path::Divert;
                        r.optimality = stop.map(Optimality::from);
                    }
                    r.divert = Some(d);
                }
                r
            }
            SearchOutcome::Deadline { reason } => {
                Self::without_solution(Status::DeadlineExceeded, path, reason, res.solves)
            }
            SearchOutcome::Failed { reason } => {
                Self::without_solution(Status::Failed, path, reason, res.solves)
            }
        }
    }

    /// Response of one full fixed-tf solve ([`super::fixed::solve_fixed_tf_lossless`]): its solution, with the
    /// relaxation's fuel as `fuel_bound_kg` when lossless rounds were needed.
    pub fn from_fixed(lo: LosslessOutcome) -> Self {
        let bound = match (&lo.outcome, &lo.relaxation) {
            (FixedOutcome::Optimal(s), FixedOutcome::Optimal(r))
                if lo.solves > 1 && s.guard.passed =>
            {
                Some(r.fuel_kg)
            }
            _ => None,
        };
        let solves = lo.solves;
        let mut r = match lo.outcome {
            FixedOutcome::Optimal(sol) => {
                Self::from_solution(sol, Path::Full, Optimality::FixedTf, solves)
            }
            FixedOutcome::Infeasible { reason, iterations } => Self::without_solution(
                Status::Infeasible,
                Path::Full,
                reason,
                usize::from(iterations > 0),
            ),
            FixedOutcome::Failed { reason } => {
                Self::without_solution(Status::Failed, Path::Full, reason, solves)
            }
        };
        if r.status == Status::Optimal {
            r.fuel_bound_kg = bound;
        }
        r
    }

    /// Sets the total wall time from `start` and returns self.
    pub fn finish(mut self, start: std::time::Instant) -> Self {
        self.timings_ms.total = start.elapsed().as_secs_f64() * 1e3;
        self
    }
}

/// The full free-final-time search as a response (`full` mode).
pub fn solve_full(problem: &Problem, deadline: Option<std::time::Instant>) -> SolveResponse {
    let start = std::time::Instant::now();
    let mut r = SolveResponse::from_search(solve_free_tf(problem, deadline), Path::Full);
    r.timings_ms.fallback = start.elapsed().as_secs_f64() * 1e3;
    r.finish(start)
}
