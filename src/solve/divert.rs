//! Divert guidance: when no final time reaches the target, the closest safe landing.
//!
//! Blackmore, Acikmese and Scharf (JGCD 2010) split minimum-landing-error guidance in two convex
//! problems per final time: (1) the landing point L free on the ground plane, the glideslope's
//! apex at L, minimising |L - target|; (2) minimum fuel with |L - target| no larger than the
//! landing error found. Both keep every constraint of the landing problem, so (2)'s trajectory
//! is checked by the same full-problem checker, with L as the target.
//!
//! **One search for the verdict and the divert.** A miss probe (problem (1) at one tf) is also
//! the feasibility verdict at that tf: a landing error of zero means the target is reachable
//! there, a positive one certifies it is not, and an infeasible (1) means no safe landing at
//! all at that tf. So after the full search's two golden-section fuel probes fail, the scan
//! probes (1) instead of the fuel problem: on the dyadic grid of [tf_min, tf_max] to its third
//! level (7 probes; deeper while no tf has a landing), then Brent's minimisation of the landing
//! error in the bracket of the best grid point to `search.divert_tf_tol_s`. The landing error
//! is continuous in tf and guides the scan toward a feasible window, where the dyadic fuel scan
//! only samples; a zero anywhere sends the search back to the fuel problem at that tf (the
//! ordinary answer). Otherwise (2) is minimised over tf by Brent in the same bracket, with the
//! radius d* + `divert_miss_tol_m` + `divert_miss_tol_rel` d* (at exactly d* the closest point
//! is reachable at a single tf only, so the fuel minimisation needs that slack).

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::check::CheckReport;
use super::fixed::{build_solution, extract, run_clarabel};
use super::search::{Objective, SearchStop, Searcher};
use super::solution::{Solution, Trajectory};
use crate::problem::Problem;
use crate::problem::assemble::{Landing, assemble_landing, landing_columns};

/// A landing error at or below this, m, counts as reaching the target (the checker accepts
/// 1e-3 m on the terminal position; the solver's own accuracy is ~1e-5 m).
pub const REACHED_M: f64 = 1e-3;

/// The closest safe landing when the target cannot be reached: a verified trajectory to it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Divert {
    /// Where the trajectory lands, m (landing frame, on the ground plane z = 0).
    pub landing_m: [f64; 3],
    /// Distance of the landing point to the target, m.
    pub miss_m: f64,
    /// The smallest landing error the search found, m (`miss_m` is within
    /// `search.divert_miss_tol_m` + `search.divert_miss_tol_rel` of it).
    pub min_miss_m: f64,
    /// Final time, s.
    pub tf_s: f64,
    /// Propellant used, kg.
    pub fuel_kg: f64,
    /// Mass at touchdown, kg.
    pub final_mass_kg: f64,
    /// The trajectory (left out of the answer when the request leaves trajectories out).
    pub trajectory: Trajectory,
    /// Full-problem check with the landing point as the target (glideslope apex included).
    pub guard: CheckReport,
}

impl Divert {
    fn new(sol: &Solution, landing: Vector3<f64>, min_miss_m: f64, target: Vector3<f64>) -> Self {
        Divert {
            landing_m: [landing.x, landing.y, landing.z],
            miss_m: (landing - target).norm(),
            min_miss_m,
            tf_s: sol.tf_s,
            fuel_kg: sol.fuel_kg,
            final_mass_kg: sol.final_mass_kg,
            trajectory: sol.trajectory.clone(),
            guard: sol.guard.clone(),
        }
    }
}

/// A landing found by a probe: the landing point, its error, and the trajectory checked with
/// that point as the target.
#[derive(Debug, Clone)]
struct Landed {
    tf: f64,
    miss_m: f64,
    landing: Vector3<f64>,
    solution: Box<Solution>,
}

/// What the divert phases have found so far (part of the search state).
#[derive(Debug, Default)]
pub(super) struct DivertState {
    /// A final time at which a miss probe found the target reachable and the fuel problem
    /// there was feasible: the ordinary search takes over from it.
    pub(super) reachable_at: Option<f64>,
    /// Final time and landing error (+infinity: none) of every miss probe.
    misses: Vec<(f64, f64)>,
    /// The smallest landing error so far.
    closest: Option<Landed>,
    /// The least-fuel verified trajectory of the fuel minimisation (problem (2)).
    cheapest: Option<Landed>,
    /// Miss probes that found no safe landing, and that failed numerically.
    no_landing: usize,
    failed: usize,
}

/// A landing point and the solution that lands there (checked with it as the target).
type LandingAt = (Vector3<f64>, Box<Solution>);

/// Solves `problem` at `tf` with a free landing point, and rebuilds the solution with that
/// point as the target (so the checker judges it against it). None: no landing (certified),
/// Err: the solver failed.
fn solve_landing(
    problem: &Problem,
    tf: f64,
    landing: Landing,
    limit: f64,
) -> Result<Option<LandingAt>, String> {
    let (_, tf_max) = problem.tf_bounds();
    if !(tf.is_finite() && tf > 0.0 && tf <= tf_max) {
        return Ok(None);
    }
    let start = std::time::Instant::now();
    let socp = assemble_landing(problem, tf, landing);
    let raw = match run_clarabel(&socp, &problem.config.solver, limit) {
        Ok(raw) => raw,
        Err(super::fixed::FixedOutcome::Infeasible { .. }) => return Ok(None),
        Err(super::fixed::FixedOutcome::Failed { reason }) => return Err(reason),
        Err(super::fixed::FixedOutcome::Optimal(_)) => unreachable!("run_clarabel never"),
    };
    let cols = landing_columns(&socp.layout, landing);
    let r_s = socp.layout.r_s;
    let point = Vector3::new(
        raw.x[cols.start] * r_s,
        raw.x[cols.start + 1] * r_s,
        problem.target.z,
    );
    let mut at = problem.clone();
    at.target = point;
    let mut sol = build_solution(&at, &extract(&socp, &raw.x), raw.status);
    sol.iterations = raw.iterations;
    sol.solve_time_ms = start.elapsed().as_secs_f64() * 1e3;
    Ok(Some((point, Box::new(sol))))
}

impl Searcher<'_> {
    /// Landing error at `tf` (problem (1)), +infinity without a landing. A zero sends the
    /// search to the fuel problem at `tf` and, when that is feasible, marks it reachable.
    pub(super) fn eval_miss(&mut self, tf: f64) -> f64 {
        let limit = self.time_limit();
        let (miss, outcome) = match solve_landing(self.problem, tf, Landing::Nearest, limit) {
            Ok(Some((landing, solution))) => {
                let miss_m = (landing - self.problem.target).norm();
                if self
                    .divert
                    .closest
                    .as_ref()
                    .is_none_or(|c| miss_m < c.miss_m)
                {
                    self.divert.closest = Some(Landed {
                        tf,
                        miss_m,
                        landing,
                        solution,
                    });
                }
                (Some(miss_m), "landing")
            }
            Ok(None) => {
                self.divert.no_landing += 1;
                (None, "no_landing")
            }
            Err(_) => {
                // Undecided at this tf, like a failed fuel probe: infeasibility is not
                // certified there.
                self.divert.failed += 1;
                self.failures += 1;
                (None, "failed")
            }
        };
        self.record(tf, None, outcome);
        if let Some(p) = self.probes.last_mut() {
            p.miss_m = miss;
        }
        self.divert.misses.push((tf, miss.unwrap_or(f64::INFINITY)));
        match miss {
            Some(m) if m <= REACHED_M => {
                if self.eval(tf).is_finite() {
                    self.divert.reachable_at = Some(tf);
                }
                m
            }
            Some(m) => m,
            None => f64::INFINITY,
        }
    }

    /// Fuel at `tf` to a landing point within `radius` of the target (problem (2)), +infinity
    /// without a verified trajectory.
    pub(super) fn eval_within(&mut self, tf: f64, radius: f64) -> f64 {
        let limit = self.time_limit();
        let (fuel, outcome) = match solve_landing(self.problem, tf, Landing::Within(radius), limit)
        {
            Ok(Some((landing, solution))) if solution.guard.passed => {
                let fuel = solution.fuel_kg;
                if self
                    .divert
                    .cheapest
                    .as_ref()
                    .is_none_or(|c| fuel < c.solution.fuel_kg)
                {
                    self.divert.cheapest = Some(Landed {
                        tf,
                        miss_m: (landing - self.problem.target).norm(),
                        landing,
                        solution,
                    });
                }
                (Some(fuel), "divert")
            }
            Ok(Some(_)) | Err(_) => (None, "failed"),
            Ok(None) => (None, "no_landing"),
        };
        self.record(tf, fuel, outcome)
    }

    fn miss_probed_near(&self, tf: f64, eps: f64) -> bool {
        self.divert.misses.iter().any(|(t, _)| (t - tf).abs() < eps)
    }

    /// The scan after the two golden-section fuel probes failed: miss probes on the dyadic
    /// grid (to level 3, deeper while no tf has a landing, within `search.max_scan_solves`
    /// probes), then Brent on the landing error. True when the target turned out reachable
    /// (the fuel search continues from [`DivertState::reachable_at`]).
    pub(super) fn divert_scan(&mut self, lo: f64, hi: f64) -> bool {
        let budget = self.problem.config.search.max_scan_solves;
        let w = hi - lo;
        let mut level = 1u32;
        'grid: while self.probes.len() < budget {
            let parts = 1u64 << level;
            let spacing = w / parts as f64;
            for j in (1..parts).step_by(2) {
                let tf = lo + w * j as f64 / parts as f64;
                if self.miss_probed_near(tf, 0.1 * spacing) {
                    continue;
                }
                if self.probes.len() >= budget || self.out_of_budget() {
                    break 'grid;
                }
                self.eval_miss(tf);
                if self.divert.reachable_at.is_some() {
                    return true;
                }
            }
            if level >= 3 && self.divert.closest.is_some() {
                break;
            }
            level += 1;
        }
        let Some(c) = &self.divert.closest else {
            return false;
        };
        let (x0, f0) = (c.tf, c.miss_m);
        let bracket = self.miss_bracket(x0, x0, lo, hi);
        let tol = self.problem.config.search.divert_tf_tol_s;
        self.brent(Objective::Miss, bracket, (x0, f0), tol);
        self.divert.reachable_at.is_some()
    }

    /// The miss probes just outside [x0, x1] (the interval's ends when none): by continuity of
    /// the landing error and the minimiser's unimodality assumption, what is sought lies
    /// between them.
    fn miss_bracket(&self, x0: f64, x1: f64, lo: f64, hi: f64) -> (f64, f64) {
        let t = self.divert.misses.iter().map(|&(t, _)| t);
        let a = t.clone().filter(|&t| t < x0).fold(lo, f64::max);
        let b = t.filter(|&t| t > x1).fold(hi, f64::min);
        (a, b)
    }

    /// After [`Self::divert_scan`] found the target unreachable: None when the scan could not
    /// decide (a deadline or numerical failures before any landing was found); else the divert,
    /// or why there is no safe landing.
    pub(super) fn divert_finish(
        &mut self,
        lo: f64,
        hi: f64,
    ) -> Option<Result<Box<Divert>, String>> {
        let target = self.problem.target;
        let Some(closest) = self.divert.closest.clone() else {
            if self.divert.failed > 0 || self.stop.is_some() {
                return None;
            }
            return Some(Err(format!(
                "no safe landing: the minimum-landing-error problem is infeasible at every one of \
                 {} probed final times in [{lo:.3}, {hi:.3}] s (the vehicle cannot stop on the \
                 ground within its thrust, speed, glideslope and propellant limits)",
                self.divert.no_landing
            )));
        };
        let q = &self.problem.config.search;
        let radius = closest.miss_m * (1.0 + q.divert_miss_tol_rel) + q.divert_miss_tol_m;
        // The landing-error minimiser converged (or was cut: then no more solves).
        if self.stop == Some(SearchStop::Converged) {
            self.stop = None;
        }
        if !self.out_of_budget() {
            let f0 = self.eval_within(closest.tf, radius);
            if f0.is_finite() {
                // The window: every probed tf whose landing error is within the radius (the
                // error is often flat over a wide range), bounded by the probes outside it.
                let inside = self.divert.misses.iter().filter(|&&(_, m)| m <= radius);
                let x0 = inside.clone().map(|&(t, _)| t).fold(closest.tf, f64::min);
                let x1 = inside.map(|&(t, _)| t).fold(closest.tf, f64::max);
                let bracket = self.miss_bracket(x0, x1, lo, hi);
                self.brent(
                    Objective::FuelWithin(radius),
                    bracket,
                    (closest.tf, f0),
                    q.divert_tf_tol_s,
                );
            }
        }
        // The least-fuel verified trajectory, else the closest landing's own trajectory.
        let pick = self
            .divert
            .cheapest
            .clone()
            .or_else(|| closest.solution.guard.passed.then_some(closest.clone()));
        Some(match pick {
            Some(l) => Ok(Box::new(Divert::new(
                &l.solution,
                l.landing,
                closest.miss_m,
                target,
            ))),
            None => Err(format!(
                "the closest safe landing is {:.2} m from the target (tf = {:.3} s), but no \
                 trajectory to it passed the full-problem check ({})",
                closest.miss_m,
                closest.tf,
                closest.solution.guard.failed.join(", ")
            )),
        })
    }
}

/// The smallest landing error over a dense grid of final times (spacing `step_s` over
/// [tf_min, tf_max], then a grid 10x finer around the best point), with its tf: the reference
/// the divert search is measured against (`tpdg eval --divert-reference`, the tests). None when
/// no grid point has a landing.
pub fn reference_min_miss(problem: &Problem, step_s: f64) -> Option<(f64, f64)> {
    let (lo, hi) = problem.tf_bounds();
    let limit = problem.config.solver.time_limit_s;
    let miss_at = |tf: f64| match solve_landing(problem, tf, Landing::Nearest, limit) {
        Ok(Some((l, _))) => Some((tf, (l - problem.target).norm())),
        _ => None,
    };
    let grid = |a: f64, b: f64, h: f64| {
        let steps = ((b - a) / h).ceil().max(1.0) as usize;
        (0..=steps)
            .filter_map(|i| miss_at(a + (b - a) * i as f64 / steps as f64))
            .min_by(|x, y| x.1.total_cmp(&y.1))
    };
    let coarse = grid(lo, hi, step_s)?;
    let fine = grid(
        (coarse.0 - step_s).max(lo),
        (coarse.0 + step_s).min(hi),
        step_s / 10.0,
    );
    Some(fine.map_or(coarse, |f| if f.1 < coarse.1 { f } else { coarse }))
}
