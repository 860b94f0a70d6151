//! Warm starts for a request's follow-up reduced solves: a reduced problem whose pattern was
//! solved earlier in the same request at a nearby final time (the final-time correction's
//! steps, the tries around a re-plan's time to go) starts the structured interior-point method
//! ([`super::ipm`]) from that solution instead of from scratch. On by default
//! (`tpdg.reduced_warm_start`).
//!
//! Why it exists: Clarabel has no warm start, and each of its reduced solves runs about 16
//! iterations. From a neighbour's primal-dual point the structured method needs about 13, each
//! cheaper than Clarabel's since its kernels were written for these sizes: a warm follow-up
//! takes about half of a Clarabel solve, and flight answers' summed time falls 7 to 10 % with
//! the same paths and solve counts (`cargo run --release --example warm_start`; BENCHMARKS.md
//! "A cheaper structured iteration"). A request's first solve of a pattern runs the method cold
//! (`tpdg.reduced_structured`, on by default) or Clarabel.
//!
//! Verdicts: the structured method's infeasibility verdict is a certificate checked on its
//! iterate (a dual ray, [`super::ipm::INFEASIBLE_RATIO`]), the kind Clarabel's
//! `PrimalInfeasible` rests on. Any other end short of a solution (the iteration cap, here
//! [`WARM_MAX_ITER`] for a warm start, or a stall) hands the problem to Clarabel, whose verdict
//! stands, and every answer is checked against the full problem as before. A caller that needs
//! no verdict (`SolverConfig::warm_verdict_optional`: the final-time correction's steps, for
//! which an infeasible final time and one without an answer bound the next step alike) gets
//! `FixedOutcome::Failed` for an unsettled structured solve instead, warm or cold: of 115
//! unsettled warm solves in 900 flight answers (three seeds) Clarabel answered one, and each
//! cost a Clarabel solve of about 1.7 ms (BENCHMARKS.md, "No Clarabel verdict for a correction
//! step's unsettled warm solve"). Cold ones come from steps whose keep mask the correction
//! narrowed (`tpdg.follow_up_keep`: the first step of a new pattern has no warm point); an
//! infeasible one ran the method's 40 iterations and then Clarabel's, up to 12 ms.
//! The warm points live in the request's solver-reuse scope ([`super::reuse`]).
//!
//! Early answers (`tpdg.reduced_accept_verified`, on by default): the method's first iterate
//! within its almost-solved tolerances (residuals 1e-7, fuel within a millionth of the dual
//! bound) is checked against the full problem, and a point the checker passes is the answer
//! ([`structured_answer`]): one to five iterations (two at the median) before the reduced
//! tolerance of 1e-9 would end the solve, the same paths and solve counts (BENCHMARKS.md,
//! "Verified early answers").

use super::fixed::{FixedOutcome, RawSolution, build_solution, extract};
use super::ipm::{Accept, IpmSettings, IpmStatus, solve_socp_from};
use super::reuse;
use super::solution::{Solution, SolverStatus};
use crate::config::SolverConfig;
use crate::problem::Problem;
use crate::problem::assemble::Socp;

/// Iterations a warm solve may take before Clarabel takes over. Warm solves of feasible
/// neighbours converge in 12 at the median and 18 at the 99th percentile (BENCHMARKS.md, "A
/// structured interior-point method"); an infeasible problem never converges, and this bounds
/// what it wastes.
pub const WARM_MAX_ITER: u32 = 20;

/// The structured method's answer to `socp` before Clarabel's: its solution, its certified
/// infeasibility verdict (`Err`, a [`FixedOutcome::Infeasible`]), or `None` (Clarabel decides).
/// It starts from this request's last solution of the pattern when `sc.warm_start` and there
/// is one, else from scratch when `sc.structured`. `accept` is the caller's test of the first
/// almost-solved iterate ([`super::ipm::Accept`]).
fn structured_first(
    socp: &Socp,
    sc: &SolverConfig,
    accept: Option<Accept<'_>>,
) -> Option<Result<RawSolution, FixedOutcome>> {
    let warm = sc.warm_start.then(|| reuse::warm_point(socp)).flatten();
    let mut settings = IpmSettings::for_solver(sc);
    if warm.is_some() {
        settings.max_iter = settings.max_iter.min(WARM_MAX_ITER);
    } else if !sc.structured {
        return None;
    }
    let sol = solve_socp_from(socp, &settings, warm.as_ref(), accept);
    let status = match sol.status {
        IpmStatus::Solved => SolverStatus::Solved,
        IpmStatus::AlmostSolved => SolverStatus::AlmostSolved,
        IpmStatus::Infeasible => {
            return Some(Err(FixedOutcome::Infeasible {
                reason: format!(
                    "fixed-tf problem at tf = {:.3} s is primal infeasible (structured \
                     method's certificate)",
                    socp.tf
                ),
                iterations: sol.iterations,
            }));
        }
        IpmStatus::MaxIterations | IpmStatus::Stalled if sc.warm_verdict_optional => {
            return Some(Err(FixedOutcome::Failed {
                reason: format!(
                    "{} structured solve at tf = {:.3} s neither converged nor certified \
                     infeasibility in {} iterations (no verdict asked)",
                    if warm.is_some() { "warm" } else { "cold" },
                    socp.tf,
                    sol.iterations
                ),
            }));
        }
        _ => return None,
    };
    Some(Ok(RawSolution {
        status,
        x: sol.x,
        z: sol.z,
        s: sol.s,
        iterations: sol.iterations,
    }))
}

/// The structured method's accepted answer to `socp` with its checked solution: `Ok(None)`
/// when Clarabel is to solve it (the method did not run, or stopped short of its tolerances at
/// a point the full-problem checker rejects), `Err` for its certified verdict. With
/// `sc.accept_verified` its first almost-solved iterate is the answer when the checker passes
/// on it ([`super::ipm::Accept`]); that check's solution is kept, not rebuilt.
pub(crate) fn structured_answer(
    problem: &Problem,
    socp: &Socp,
    sc: &SolverConfig,
) -> Result<Option<(RawSolution, Solution)>, FixedOutcome> {
    let mut verified: Option<Solution> = None;
    let mut test = |x: &[f64]| {
        let solution = build_solution(problem, &extract(socp, x), SolverStatus::AlmostSolved);
        let passed = solution.guard.passed;
        if passed {
            verified = Some(solution);
        }
        passed
    };
    let accept = sc
        .accept_verified
        .then_some(&mut test as &mut dyn FnMut(&[f64]) -> bool);
    let Some(raw) = structured_first(socp, sc, accept).transpose()? else {
        return Ok(None);
    };
    // An accepted iterate is the one returned (the method stops at once), checked already.
    let solution =
        verified.unwrap_or_else(|| build_solution(problem, &extract(socp, &raw.x), raw.status));
    Ok((raw.status == SolverStatus::Solved || solution.guard.passed).then_some((raw, solution)))
}
