//! One fixed-final-time LCvx solve with Clarabel, with explicit status handling.
//!
//! `Solved` is accepted; `AlmostSolved` (reduced accuracy) only when the full-problem checker
//! passes on the extracted trajectory; (almost) primal infeasible is a certified
//! [`FixedOutcome::Infeasible`]; everything else (iteration or time limit, numerical trouble)
//! is [`FixedOutcome::Failed`], which callers must not mistake for infeasibility.

use std::time::Instant;

use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, SolverStatus as Cs,
};
use nalgebra::Vector3;

use super::check::check;
use super::reuse;
use super::solution::{Solution, SolverStatus, StrategyReport, Trajectory};
use super::tightness::{Primal, slacks, tight_indices};
use crate::config::{LOSSLESS_MAX_ROUNDS, SolverConfig};
use crate::problem::Problem;
use crate::problem::assemble::{Formulation, NodeDirection, Socp, assemble, assemble_with};

/// Result of one fixed-tf solve.
#[derive(Debug, Clone)]
pub enum FixedOutcome {
    /// An accepted optimum.
    Optimal(Box<Solution>),
    /// Certified infeasible (or rejected before solving by a rigorous bound).
    Infeasible {
        /// Why, in words.
        reason: String,
        /// Iterations spent (0 when no solve ran).
        iterations: u32,
    },
    /// The solver stopped without a verdict (limits, numerical error, or an AlmostSolved
    /// answer that failed the checker).
    Failed {
        /// Why, in words.
        reason: String,
    },
}

impl FixedOutcome {
    /// The solution, if optimal.
    pub fn solution(&self) -> Option<&Solution> {
        match self {
            FixedOutcome::Optimal(s) => Some(s),
            _ => None,
        }
    }
}

/// Solves the full fixed-tf problem at `tf` seconds within `time_limit_s`.
pub fn solve_fixed_tf(problem: &Problem, tf: f64, time_limit_s: f64) -> FixedOutcome {
    solve_fixed_tf_kept(problem, tf, None, &problem.config.solver, time_limit_s)
}

/// Relative relaxation gap (xi_k - |u_k|) / xi_k above which a node counts as not lossless.
/// The checker accepts thrust `checker.thrust_rel` (1e-5) below rho_min; nodes of a lossless
/// optimum sit at about 1e-9.
pub const LOSSLESS_GAP_TOL: f64 = 1e-6;

/// Relative fuel improvement below which [`solve_fixed_tf_lossless`] stops iterating (1e-5 of
/// ~200 kg is 2 g; the rounds after the first gain 0.05 %, 0.01 %, ...).
pub const LOSSLESS_IMPROVEMENT: f64 = 1e-5;

/// The full fixed-tf problem at `tf`, made lossless where the relaxation is not.
///
/// Solves the LCvx relaxation; if its optimum fails the full-problem check because
/// |u_k| < xi_k at some nodes (thrust below rho_min), re-solves with the thrust lower bound
/// imposed along the relaxed thrust direction at every node
/// ([`crate::problem::assemble::assemble_with`]), updating the directions from each new
/// solution, for at most [`LOSSLESS_MAX_ROUNDS`] rounds and while fuel still improves by more
/// than [`LOSSLESS_IMPROVEMENT`]. Returns the best verified round, or the relaxation's own
/// outcome when no round verifies; also the relaxation's outcome and the solves spent.
///
/// Why: the free-final-time search otherwise sees a tf whose relaxation is not lossless as
/// unusable, and near such tf the best *verified* probe can be far from the fuel optimum (23 %
/// more fuel on draw 30894 of the training run). The restricted problems are convex and their
/// solutions pass the same checker as any other answer.
pub fn solve_fixed_tf_lossless(problem: &Problem, tf: f64, time_limit_s: f64) -> LosslessOutcome {
    let start = Instant::now();
    let relaxation = solve_fixed_tf(problem, tf, time_limit_s);
    let mut solves = 1;
    let current = match &relaxation {
        FixedOutcome::Optimal(s) if !s.guard.passed && s.relaxation_gap > LOSSLESS_GAP_TOL => s,
        // Verified, infeasible or failed: nothing to make lossless.
        _ => {
            return LosslessOutcome {
                outcome: relaxation.clone(),
                relaxation,
                solves,
            };
        }
    };
    let (best, rounds) = lossless_rounds(
        problem,
        current,
        None,
        &problem.config.solver,
        time_limit_s,
        start,
        LOSSLESS_MAX_ROUNDS,
    );
    solves += rounds;
    let outcome = match best {
        Some(mut sol) => {
            sol.solve_time_ms = start.elapsed().as_secs_f64() * 1e3;
            FixedOutcome::Optimal(sol)
        }
        None => relaxation.clone(),
    };
    LosslessOutcome {
        outcome,
        relaxation,
        solves,
    }
}

/// The successive-convexification rounds of [`solve_fixed_tf_lossless`] from `relaxed`, a
/// relaxation optimum at its tf that is not lossless, on the problem with the catalogue entries
/// `keep` (all when `None`, in the formulation [`assemble`] picks for them), solved with
/// `solver` within `time_limit_s` of `start`, at most `max_rounds`: the best verified round
/// (with its fuel slope when `keep` is given: a reduced T-PDG solve) and the solves spent.
fn lossless_rounds(
    problem: &Problem,
    relaxed: &Solution,
    keep: Option<&[bool]>,
    solver: &SolverConfig,
    time_limit_s: f64,
    start: Instant,
    max_rounds: usize,
) -> (Option<Box<Solution>>, usize) {
    let mut best: Option<Box<Solution>> = None;
    let mut solves = 0;
    let (tf, formulation) = (relaxed.tf_s, Formulation::for_keep(problem.n, keep));
    // Each round's directions come from the previous round's solution (the first from `relaxed`).
    let mut dirs = lossless_directions(relaxed);
    for _ in 0..max_rounds {
        let left = time_limit_s - start.elapsed().as_secs_f64();
        if left <= 0.0 {
            break;
        }
        let socp = assemble_with(problem, tf, keep, formulation, &dirs);
        solves += 1;
        let FixedOutcome::Optimal(sol) =
            solve_socp_inner(problem, &socp, solver, left, Instant::now(), keep.is_some())
        else {
            break;
        };
        dirs = lossless_directions(&sol);
        let improved = best
            .as_ref()
            .is_none_or(|b| sol.fuel_kg < b.fuel_kg * (1.0 - LOSSLESS_IMPROVEMENT));
        if sol.guard.passed && improved {
            best = Some(sol);
        } else if best.is_some() {
            break;
        }
    }
    (best, solves)
}

/// A reduced T-PDG solution `relaxed` (catalogue entries `keep`, Clarabel settings `solver`)
/// that failed the full-problem check only because the relaxation is not lossless at its tf
/// (thrust below rho_min at some nodes, no dropped constraint violated), made lossless by the
/// rounds of [`solve_fixed_tf_lossless`] on the same reduced problem, at most `rounds`: the best
/// verified round, with its fuel slope, and the solves spent. `None` when `relaxed` is not such
/// a solution or no round verifies.
///
/// Why: near some final times the relaxation's optimum thrusts below rho_min (a degenerate
/// optimal face); the full search already answers there through the rounds, and without them a
/// T-PDG answer sees those final times as unusable and stops short of tf* (0.29-0.38 % more
/// fuel on three of 282 flight draws of seed 777, `examples/tf_gap.rs`).
pub fn make_reduced_lossless(
    problem: &Problem,
    relaxed: &Solution,
    keep: &[bool],
    solver: &SolverConfig,
    time_limit_s: f64,
    rounds: usize,
) -> (Option<Box<Solution>>, usize) {
    if rounds == 0 || relaxed.guard.passed || relaxed.relaxation_gap <= LOSSLESS_GAP_TOL {
        return (None, 0);
    }
    lossless_rounds(
        problem,
        relaxed,
        Some(keep),
        solver,
        time_limit_s,
        Instant::now(),
        rounds,
    )
}

/// What [`solve_fixed_tf_lossless`] found.
#[derive(Debug, Clone)]
pub struct LosslessOutcome {
    /// The verified lossless solution when one was found, else the relaxation's outcome.
    pub outcome: FixedOutcome,
    /// The plain relaxation's outcome (its fuel is a lower bound at this tf).
    pub relaxation: FixedOutcome,
    /// Clarabel solves spent (1 when the relaxation was already lossless).
    pub solves: usize,
}

/// A unit thrust direction for every node of `sol`: the node's own thrust direction, or where
/// that thrust is negligible the mean direction of the other nodes' thrust, or straight up.
///
/// Every node, not only those where the relaxation lost: imposing the bound at the lossy nodes
/// alone moves the loss to their neighbours on the same minimum-thrust arc (draw 30894 at
/// tf = 60 s: 1, 23, 24, 30 lossy nodes in four rounds, never verified), while all nodes at
/// once verify within two rounds on every case tried (six final times of two such draws),
/// within 0.1 % of the relaxation's fuel.
fn lossless_directions(sol: &Solution) -> Vec<NodeDirection> {
    let tr = &sol.trajectory;
    let u: Vec<Vector3<f64>> = tr
        .thrust_n
        .iter()
        .zip(&tr.mass_kg)
        .map(|(t, m)| Vector3::from(*t) / *m)
        .collect();
    let mean: Vector3<f64> = u
        .iter()
        .filter(|v| v.norm() > 0.0)
        .map(|v| v.normalize())
        .sum();
    let fallback = if mean.norm() > 1e-9 {
        mean.normalize()
    } else {
        Vector3::z()
    };
    (0..u.len())
        .map(|k| {
            let xi = sol.xi_mps2[k].abs().max(f64::MIN_POSITIVE);
            let d = if u[k].norm() > 1e-3 * xi {
                u[k].normalize()
            } else {
                fallback
            };
            (k, d)
        })
        .collect()
}

/// Solves the fixed-tf problem at `tf` keeping only the catalogue entries flagged in `keep`
/// (all when `None`) with Clarabel settings `solver` (the pipeline passes
/// [`crate::Config::reduced_solver`]).
pub fn solve_fixed_tf_kept(
    problem: &Problem,
    tf: f64,
    keep: Option<&[bool]>,
    solver: &SolverConfig,
    time_limit_s: f64,
) -> FixedOutcome {
    solve_kept(problem, tf, keep, solver, time_limit_s, false)
}

/// [`solve_fixed_tf_kept`], computing the fuel slope of a verified solution when `slope` is set.
fn solve_kept(
    problem: &Problem,
    tf: f64,
    keep: Option<&[bool]>,
    solver: &SolverConfig,
    time_limit_s: f64,
    slope: bool,
) -> FixedOutcome {
    let (_, tf_max) = problem.tf_bounds();
    if !(tf.is_finite() && tf > 0.0) {
        return FixedOutcome::Infeasible {
            reason: format!("final time must be finite and > 0 s (got {tf})"),
            iterations: 0,
        };
    }
    if tf > tf_max {
        return FixedOutcome::Infeasible {
            reason: format!(
                "tf = {tf:.3} s exceeds tf_max = {tf_max:.3} s: burning at least rho_min that long \
                 uses more than the available propellant"
            ),
            iterations: 0,
        };
    }
    let start = Instant::now();
    let socp = assemble(problem, tf, keep);
    solve_socp_inner(problem, &socp, solver, time_limit_s, start, slope)
}

/// [`solve_fixed_tf_kept`] for a reduced T-PDG solve: a verified solution also carries its
/// fuel slope d(fuel)/d(tf) ([`Solution::fuel_slope_kg_per_s`], see [`fuel_slope`]), which the
/// pipeline uses to decide whether moving tf pays.
pub fn solve_fixed_tf_reduced(
    problem: &Problem,
    tf: f64,
    keep: &[bool],
    solver: &SolverConfig,
    time_limit_s: f64,
) -> FixedOutcome {
    solve_kept(problem, tf, Some(keep), solver, time_limit_s, true)
}

/// Relative step of the final time in [`fuel_slope`]'s finite difference of the constraint
/// data (1e-6 of tf: the data are smooth in tf, so the truncation error is ~1e-6 relative, far
/// above f64 rounding of the differences).
const SLOPE_STEP_REL: f64 = 1e-6;

/// d(fuel)/d(tf) of the optimum of the fixed-tf problem `socp` at its solution (`x`, `z`),
/// kg/s, by the envelope theorem: the optimal value J(tf) of min q'x s.t. A(tf) x + s = b(tf),
/// s in K has dJ/dtf = z' (dA/dtf x - db/dtf) at the primal-dual optimum (Clarabel's dual `z`
/// satisfies q + A'z = 0); dA and db are a finite difference of the assembled data, so nothing
/// is re-solved (one assembly, about 0.1 ms). The solver objective is the mean xi_k in units of
/// a_s, so the integral of xi is Phi = tf a_s J, ln(m0 / m_f) = alpha Phi and
/// d(fuel)/d(tf) = alpha m_f a_s (J + tf dJ/dtf).
///
/// Why: at the predicted tf the answer is optimal for that tf but not necessarily for the free
/// final time; the slope says, for the price of an assembly, which way and roughly how far the
/// fuel optimum lies. At a reduced solution that passed the guard, the dropped constraints are
/// inactive, so the slope is the full problem's. `None` when the perturbed data do not match
/// in shape (never expected: the rows depend on the keep mask only).
pub fn fuel_slope(
    problem: &Problem,
    socp: &Socp,
    x: &[f64],
    z: &[f64],
    final_mass_kg: f64,
) -> Option<f64> {
    let h = SLOPE_STEP_REL * socp.tf;
    let other = assemble_with(
        problem,
        socp.tf + h,
        Some(&socp.kept),
        socp.formulation,
        &socp.lossless,
    );
    let rows = socp.rows();
    if other.rows() != rows || other.columns() != socp.columns() || z.len() != rows {
        return None;
    }
    let (ax0, ax1) = (csc_times(&socp.a, x, rows), csc_times(&other.a, x, rows));
    let dl: f64 = (0..rows)
        .map(|i| z[i] * ((ax1[i] - ax0[i]) - (other.b[i] - socp.b[i])))
        .sum();
    let j: f64 = socp.q.iter().zip(x).map(|(q, x)| q * x).sum();
    let dphi = socp.layout.a_s * (j + socp.tf * dl / h);
    Some(problem.alpha * final_mass_kg * dphi)
}

/// A x for a CSC matrix with `rows` rows.
fn csc_times(a: &clarabel::algebra::CscMatrix<f64>, x: &[f64], rows: usize) -> Vec<f64> {
    let mut y = vec![0.0; rows];
    for (j, xj) in x.iter().enumerate().take(a.n) {
        for p in a.colptr[j]..a.colptr[j + 1] {
            y[a.rowval[p]] += a.nzval[p] * xj;
        }
    }
    y
}

/// Solves an assembled problem and interprets its status: with the structured method first
/// when `sc.structured` (see [`super::ipm`]; its certified infeasibility is the verdict;
/// Clarabel when it neither converges nor certifies, within what is left of `time_limit_s`, and
/// the iterations reported are then Clarabel's), else with Clarabel.
/// `start` is when the caller began (so setup counts in the reported solve time).
pub fn solve_socp(
    problem: &Problem,
    socp: &Socp,
    sc: &SolverConfig,
    time_limit_s: f64,
    start: Instant,
) -> FixedOutcome {
    solve_socp_inner(problem, socp, sc, time_limit_s, start, false)
}

/// [`solve_socp`], computing the fuel slope of a verified solution when `slope` is set.
fn solve_socp_inner(
    problem: &Problem,
    socp: &Socp,
    sc: &SolverConfig,
    time_limit_s: f64,
    start: Instant,
    slope: bool,
) -> FixedOutcome {
    // The structured method's answer (cold when configured, warm from this request's last
    // point of the pattern), unless it stopped short of its tolerances and that point fails the
    // checker: then Clarabel solves the problem as if it had not been tried.
    let structured = match super::warm::structured_answer(problem, socp, sc) {
        Ok(answer) => answer,
        Err(verdict) => return verdict,
    };
    let (raw, mut solution) = match structured {
        Some(answer) => answer,
        None => match run_clarabel(socp, sc, clarabel_limit(sc, time_limit_s, start)) {
            Ok(raw) => {
                let solution = build_solution(problem, &extract(socp, &raw.x), raw.status);
                (raw, solution)
            }
            Err(verdict) => return verdict,
        },
    };
    let status = raw.status;
    if sc.warm_start && (status == SolverStatus::Solved || solution.guard.passed) {
        reuse::keep_warm(socp, &raw.x, &raw.z, &raw.s);
    }
    if slope && solution.guard.passed {
        solution.fuel_slope_kg_per_s =
            fuel_slope(problem, socp, &raw.x, &raw.z, solution.final_mass_kg);
    }
    solution.iterations = raw.iterations;
    solution.solve_time_ms = start.elapsed().as_secs_f64() * 1e3;
    if status == SolverStatus::AlmostSolved && !solution.guard.passed {
        return FixedOutcome::Failed {
            reason: format!(
                "AlmostSolved at tf = {:.3} s but the full-problem check failed: {}",
                socp.tf,
                solution.guard.failed.join(", ")
            ),
        };
    }
    FixedOutcome::Optimal(Box::new(solution))
}

/// Clarabel's accepted answer to an assembled problem, before any physical interpretation.
pub(crate) struct RawSolution {
    /// Primal solution (scaled decision vector).
    pub x: Vec<f64>,
    /// Dual solution.
    pub z: Vec<f64>,
    /// Primal slacks (`A x + s = b`); empty from Clarabel unless the settings warm-start (only
    /// the warm points use them).
    pub s: Vec<f64>,
    /// `Solved` or `AlmostSolved`.
    pub status: SolverStatus,
    /// Interior-point iterations.
    pub iterations: u32,
}

/// Clarabel's time limit in [`solve_socp`]: what the structured method left of `time_limit_s`
/// when it may have run first, else all of it (the default path exactly as without the method).
fn clarabel_limit(sc: &SolverConfig, time_limit_s: f64, start: Instant) -> f64 {
    if sc.structured || sc.warm_start {
        time_limit_s - start.elapsed().as_secs_f64()
    } else {
        time_limit_s
    }
}

/// Clarabel's settings from a `[solver]`-style section, stopping at `time_limit_s` (at least
/// 1 ms): quiet, with the section's iteration cap, tolerances, equilibration and iterative
/// refinement. Public for the examples that time Clarabel settings on the project's problems.
pub fn clarabel_settings(sc: &SolverConfig, time_limit_s: f64) -> DefaultSettings<f64> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .time_limit(time_limit_s.max(1e-3))
        .max_iter(sc.max_iter)
        .tol_gap_abs(sc.tol_gap_abs)
        .tol_gap_rel(sc.tol_gap_rel)
        .tol_feas(sc.tol_feas)
        .equilibrate_enable(sc.equilibrate)
        .iterative_refinement_enable(sc.iterative_refinement)
        .build()
        .expect("validated solver settings")
}

/// Runs Clarabel on `socp`: its primal-dual answer when (almost) solved, else the verdict
/// (certified infeasible or failed) as the [`FixedOutcome`] to return.
pub(crate) fn run_clarabel(
    socp: &Socp,
    sc: &SolverConfig,
    time_limit_s: f64,
) -> Result<RawSolution, FixedOutcome> {
    let settings = clarabel_settings(sc, time_limit_s);
    let read = |solver: &DefaultSolver<f64>| {
        let sol = &solver.solution;
        // The slacks only seed warm starts: not copied on the default path.
        let s = if sc.warm_start {
            sol.s.clone()
        } else {
            Vec::new()
        };
        (sol.status, sol.iterations, sol.x.clone(), sol.z.clone(), s)
    };
    let (cs, iterations, x, z, s) = match reuse::solve(socp, settings, read) {
        Ok(out) => out,
        Err(e) => {
            return Err(FixedOutcome::Failed {
                reason: format!("solver setup: {e}"),
            });
        }
    };
    let status = match cs {
        Cs::Solved => SolverStatus::Solved,
        Cs::AlmostSolved => SolverStatus::AlmostSolved,
        Cs::PrimalInfeasible | Cs::AlmostPrimalInfeasible => {
            return Err(FixedOutcome::Infeasible {
                reason: format!(
                    "fixed-tf problem at tf = {:.3} s is primal infeasible ({:?})",
                    socp.tf, cs
                ),
                iterations,
            });
        }
        other => {
            return Err(FixedOutcome::Failed {
                reason: format!(
                    "solver stopped at tf = {:.3} s with status {other:?}",
                    socp.tf
                ),
            });
        }
    };
    Ok(RawSolution {
        x,
        z,
        s,
        status,
        iterations,
    })
}

/// Converts the scaled decision vector back to physical values.
pub fn extract(socp: &Socp, x: &[f64]) -> Primal {
    let full = socp.full_x(x);
    let x: &[f64] = &full;
    let l = &socp.layout;
    let n = l.n;
    let r = (0..n)
        .map(|k| Vector3::new(x[l.r(k, 0)], x[l.r(k, 1)], x[l.r(k, 2)]) * l.r_s)
        .collect();
    let v = (0..n)
        .map(|k| Vector3::new(x[l.v(k, 0)], x[l.v(k, 1)], x[l.v(k, 2)]) * l.v_s)
        .collect();
    let z = (0..n).map(|k| socp.z0[k] + l.z_s * x[l.dz(k)]).collect();
    let u = (0..n - 1)
        .map(|k| Vector3::new(x[l.u(k, 0)], x[l.u(k, 1)], x[l.u(k, 2)]) * l.a_s)
        .collect();
    let xi = (0..n - 1).map(|k| x[l.xi(k)] * l.a_s).collect();
    Primal {
        tf: socp.tf,
        r,
        v,
        z,
        u,
        xi,
    }
}

/// Builds the reported solution (trajectory, strategy, check) from physical values.
pub fn build_solution(problem: &Problem, x: &Primal, status: SolverStatus) -> Solution {
    let n = problem.n;
    let mass: Vec<f64> = x.z.iter().map(|z| z.exp()).collect();
    let trajectory = Trajectory {
        t_s: problem.node_times(x.tf),
        r_m: x.r.iter().map(|r| [r.x, r.y, r.z]).collect(),
        v_mps: x.v.iter().map(|v| [v.x, v.y, v.z]).collect(),
        mass_kg: mass.clone(),
        thrust_n: (0..n - 1)
            .map(|k| {
                let t = x.u[k] * mass[k];
                [t.x, t.y, t.z]
            })
            .collect(),
    };
    let s = slacks(problem, x);
    let tight = tight_indices(&s, problem.config.tightness.slack_tol);
    let relaxation_gap =
        x.u.iter()
            .zip(&x.xi)
            .map(|(u, xi)| ((xi - u.norm()) / xi.abs().max(f64::MIN_POSITIVE)).abs())
            .fold(0.0, f64::max);
    let t_check = Instant::now();
    let guard = check(problem, &trajectory).expect("trajectory built with the problem's shape");
    let check_time_ms = t_check.elapsed().as_secs_f64() * 1e3;
    Solution {
        solver_status: status,
        tf_s: x.tf,
        fuel_kg: problem.m_wet - mass[n - 1],
        final_mass_kg: mass[n - 1],
        trajectory,
        strategy: StrategyReport {
            tight,
            predicted_tight: None,
            predicted_tf_s: None,
        },
        relaxation_gap,
        iterations: 0,
        solve_time_ms: 0.0,
        guard,
        check_time_ms,
        slacks: s,
        xi_mps2: x.xi.clone(),
        fuel_slope_kg_per_s: None,
    }
}
