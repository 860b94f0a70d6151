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
//! "A cheaper structured iteration"). The first solve of a request stays Clarabel's, since an
//! infeasible first try must be certified.
//!
//! What it never changes is a verdict. The structured method certifies no infeasibility, so a
//! warm solve that does not converge within [`WARM_MAX_ITER`] iterations hands the problem to
//! Clarabel, whose verdict stands, and every answer is checked against the full problem as
//! before. The warm points live in the request's solver-reuse scope ([`super::reuse`]).

use super::fixed::RawSolution;
use super::ipm::{IpmSettings, IpmStatus, solve_socp_from};
use super::reuse;
use super::solution::SolverStatus;
use crate::config::SolverConfig;
use crate::problem::assemble::Socp;

/// Iterations a warm solve may take before Clarabel takes over. Warm solves of feasible
/// neighbours converge in 12 at the median and 18 at the 99th percentile (BENCHMARKS.md, "A
/// structured interior-point method"); an infeasible problem never converges, and this bounds
/// what it wastes.
pub const WARM_MAX_ITER: u32 = 20;

/// The structured method's answer to `socp` before Clarabel's, or `None` (Clarabel decides).
/// It starts from this request's last solution of the pattern when `sc.warm_start` and there
/// is one, else from scratch when `sc.structured`.
pub(crate) fn structured_first(socp: &Socp, sc: &SolverConfig) -> Option<RawSolution> {
    let warm = sc.warm_start.then(|| reuse::warm_point(socp)).flatten();
    let mut settings = IpmSettings::for_solver(sc);
    if warm.is_some() {
        settings.max_iter = settings.max_iter.min(WARM_MAX_ITER);
    } else if !sc.structured {
        return None;
    }
    let sol = solve_socp_from(socp, &settings, warm.as_ref());
    let status = match sol.status {
        IpmStatus::Solved => SolverStatus::Solved,
        IpmStatus::AlmostSolved => SolverStatus::AlmostSolved,
        _ => return None,
    };
    Some(RawSolution {
        status,
        x: sol.x,
        z: sol.z,
        s: sol.s,
        iterations: sol.iterations,
    })
}
