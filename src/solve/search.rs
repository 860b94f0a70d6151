//! Free-final-time search: the full LCvx baseline.
//!
//! Fuel as a function of tf is unimodal on its feasible interval (problem.md) and +infinity
//! outside it. A pure golden-section search over [tf_min, tf_max] breaks when both of its
//! first interior probes are infeasible (a narrow feasible window), and reports a feasible
//! theta as infeasible. This search works in two phases:
//!
//! 1. **Bracket.** Probe the two golden-section points first (a feasible one is the start
//!    golden section would have used anyway), then the landing error (the distance from the
//!    target of the closest safe landing, [`super::divert`]) on ever finer dyadic grids of
//!    [tf_min, tf_max] and by Brent from their best local minima, at most
//!    `search.max_scan_solves` probes for the grid: it is zero exactly where the target is
//!    reachable and grows away from such final times, so it leads to a narrow window a grid of
//!    fuel probes steps over (paper draw 138 of seed 1, reachable only from 100.38 to 100.72
//!    s, was reported infeasible by 24 dyadic fuel probes 6.5 s apart), and a zero sends the
//!    search back to the fuel problem there. The best probe and its probed neighbours (or the
//!    ends of the interval) bracket the minimum: by unimodality it lies between them.
//! 2. **Minimise.** Brent's bounded minimisation (parabolic steps with golden-section
//!    safeguards, as in `scipy.optimize.fminbound`) inside that bracket to `search.tf_tol_s`.
//!    Infeasible and failed probes count as +infinity; a parabolic step is only tried when the
//!    three points it interpolates are finite, so a failed probe costs a golden step, not the
//!    search.
//!
//! Infeasible is reported only where every probe certified its final time out of reach (no
//! fuel problem feasible, a positive landing error or no landing at all), whether the caller
//! asked for a divert or the verdict alone (`on_infeasible`: the same probes, the divert's
//! fuel solves only with a divert); a scan whose probes failed numerically is reported as a
//! failure. A start outside the target's glideslope, or one that alone proves there is no safe
//! landing ([`super::divert::no_landing_certificate`]), is answered without a solve when no
//! divert is asked.
//!
//! **Losslessness.** The search minimises the relaxation's fuel, which is unimodal in tf.
//! On the discretised problem the relaxation is occasionally not lossless (|u_k| < xi_k at a
//! node, about 1 theta in 250 across the paper's box; the thrust there is below rho_min), and
//! such a trajectory fails the full-problem checker. The search therefore also keeps the best
//! *verified* probe, and when the relaxation's optimum is not verified it runs
//!
//! 3. **Make it lossless.** The relaxation's optimum tf is re-solved by
//!    [`solve_fixed_tf_lossless`] (the thrust lower bound imposed along the relaxed thrust
//!    direction at every node, a few successive-convexification rounds). Its fuel g exceeds the
//!    relaxation's best fuel f* by a gap that is reported, and every trajectory at any tf has
//!    fuel >= f*, so g is within that gap of the optimum (0.002 % on draw 30894). Only if that
//!    fails, Brent's minimisation of verified fuel runs in a bracket of +-5 % around it.
//!    Without this phase the best verified probe sat wherever the minimiser happened to probe
//!    a lossless tf, up to 24 % more fuel (draw 30894 of the training run: 242.6 kg at
//!    78.9 s, where the lossless trajectory at 53.24 s needs 197.37 kg).
//!
//! It returns the best verified trajectory, with `fuel_bound_kg` (the relaxation's best fuel, a
//! lower bound on any trajectory of the discretised problem) so any suboptimality is explicit.
//! Phase 3 only runs when the relaxation's optimum fails the check (about 1 theta in 550 of the
//! training box), so every other search, and its labels, is unchanged by it.

use std::time::Instant;

use serde::Serialize;

use super::brent::Brent;
use super::divert::{Divert, DivertState, no_landing_certificate, starts_outside_glideslope};
use super::fixed::{FixedOutcome, solve_fixed_tf, solve_fixed_tf_lossless};
use super::solution::Solution;
use crate::problem::{OnInfeasible, Problem};

/// Half-width of phase 3's bracket around the relaxation's optimum, relative to its tf, when
/// the optimum itself cannot be made lossless.
const LOSSLESS_BRACKET_REL: f64 = 0.05;

/// One probed final time.
#[derive(Debug, Clone, Serialize)]
pub struct Probe {
    /// Final time, s.
    pub tf_s: f64,
    /// Fuel at this tf, kg (None when infeasible or failed).
    pub fuel_kg: Option<f64>,
    /// `optimal`, `lossless` (verified after lossless rounds, phase 3), `infeasible` or
    /// `failed`; a divert's probes are `landing` (a safe landing `miss_m` from the target),
    /// `no_landing` (none at this tf) and `divert` (fuel to the divert's landing area).
    pub outcome: &'static str,
    /// Distance of the closest safe landing at this tf to the target, m (`landing` probes).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub miss_m: Option<f64>,
}

/// Why the search ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SearchStop {
    /// The minimiser bracket shrank to the tolerance.
    Converged,
    /// `search.max_solves` was reached; the best probe is returned.
    MaxSolves,
    /// The caller's deadline passed.
    Deadline,
}

/// Outcome of a free-final-time search.
#[derive(Debug, Clone)]
pub enum SearchOutcome {
    /// The fuel-optimal final time and its solution.
    Optimal {
        /// Best verified solution found.
        solution: Box<Solution>,
        /// The relaxation's best fuel over all probes, kg: a lower bound on the fuel of any
        /// trajectory of the discretised problem. Equals `solution.fuel_kg` when the
        /// relaxation is lossless at its optimum.
        fuel_bound_kg: f64,
        /// Why the search stopped.
        stop: SearchStop,
    },
    /// No feasible final time exists in the searched range.
    Infeasible {
        /// Why, in words.
        reason: String,
        /// With `on_infeasible = divert`: the closest safe landing, or why there is none.
        divert: Option<Result<Box<Divert>, String>>,
        /// With a divert: why its search ended. `Converged`, or cut by the deadline or
        /// `search.max_solves` after the verdict (its grid was complete): then the divert is the
        /// closest landing found so far, not the minimum. None without a divert search.
        stop: Option<SearchStop>,
    },
    /// The search could not decide (solver failures).
    Failed {
        /// Why, in words.
        reason: String,
    },
    /// The caller's deadline passed before any feasible final time was found.
    Deadline {
        /// Why, in words.
        reason: String,
    },
}

/// A finished search: outcome plus what it cost.
#[derive(Debug, Clone)]
pub struct SearchResult {
    /// The outcome.
    pub outcome: SearchOutcome,
    /// Number of fixed-tf solves (every probe, including infeasible ones, and every lossless
    /// round).
    pub solves: usize,
    /// Every probe, in order.
    pub probes: Vec<Probe>,
}

pub(super) struct Searcher<'a> {
    pub(super) problem: &'a Problem,
    deadline: Option<Instant>,
    pub(super) probes: Vec<Probe>,
    /// Best probe of the relaxation (drives the minimiser).
    pub(super) best: Option<Box<Solution>>,
    /// Best probe that passed the full-problem checker (what is returned).
    best_verified: Option<Box<Solution>>,
    pub(super) failures: usize,
    pub(super) stop: Option<SearchStop>,
    /// Phase 3: probes are made lossless and minimised on verified fuel.
    lossless: bool,
    /// Solves beyond one per probe (lossless rounds).
    pub(super) extra_solves: usize,
    /// Solves granted beyond `search.max_solves` to a divert's kink search that is still
    /// closing in on a deeper dip when the budget binds (`divert_kinks`' `KINK_EXTEND`).
    pub(super) granted: usize,
    /// What the divert phases found (see [`super::divert`]).
    pub(super) divert: DivertState,
}

impl Searcher<'_> {
    /// Clarabel's time limit for the next solve: the configured one, cut to the deadline.
    pub(super) fn time_limit(&self) -> f64 {
        let mut limit = self.problem.config.solver.time_limit_s;
        if let Some(d) = self.deadline {
            limit = limit.min(d.saturating_duration_since(Instant::now()).as_secs_f64());
        }
        limit
    }

    /// Whether the caller's deadline has passed.
    pub(super) fn past_deadline(&self) -> bool {
        self.deadline.is_some_and(|d| Instant::now() >= d)
    }

    /// `search.max_solves`, plus what a divert's kink search was granted.
    pub(super) fn max_solves(&self) -> usize {
        self.problem.config.search.max_solves + self.granted
    }

    pub(super) fn out_of_budget(&mut self) -> bool {
        if self.probes.len() + self.extra_solves >= self.max_solves() {
            self.stop = Some(SearchStop::MaxSolves);
        }
        if self.past_deadline() {
            self.stop = Some(SearchStop::Deadline);
        }
        self.stop.is_some()
    }

    /// Fuel at `tf`, +infinity when infeasible or failed.
    pub(super) fn eval(&mut self, tf: f64) -> f64 {
        let limit = self.time_limit();
        if self.lossless {
            return self.eval_lossless(tf, limit);
        }
        let outcome = solve_fixed_tf(self.problem, tf, limit);
        let (fuel, label) = match outcome {
            FixedOutcome::Optimal(sol) => {
                let f = sol.fuel_kg;
                if sol.guard.passed && self.best_verified.as_ref().is_none_or(|b| f < b.fuel_kg) {
                    self.best_verified = Some(sol.clone());
                }
                if self.best.as_ref().is_none_or(|b| f < b.fuel_kg) {
                    self.best = Some(sol);
                }
                (Some(f), "optimal")
            }
            FixedOutcome::Infeasible { .. } => (None, "infeasible"),
            FixedOutcome::Failed { .. } => {
                self.failures += 1;
                (None, "failed")
            }
        };
        self.record(tf, fuel, label)
    }

    /// Phase 3's objective: fuel of the verified (lossless) trajectory at `tf`, +infinity when
    /// there is none.
    fn eval_lossless(&mut self, tf: f64, limit: f64) -> f64 {
        let lo = solve_fixed_tf_lossless(self.problem, tf, limit);
        self.extra_solves += lo.solves - 1;
        if let FixedOutcome::Optimal(r) = &lo.relaxation
            && self.best.as_ref().is_none_or(|b| r.fuel_kg < b.fuel_kg)
        {
            self.best = Some(r.clone());
        }
        let (fuel, label) = match lo.outcome {
            FixedOutcome::Optimal(sol) if sol.guard.passed => {
                let f = sol.fuel_kg;
                if self.best_verified.as_ref().is_none_or(|b| f < b.fuel_kg) {
                    self.best_verified = Some(sol);
                }
                (Some(f), if lo.solves > 1 { "lossless" } else { "optimal" })
            }
            FixedOutcome::Optimal(_) => (None, "failed"),
            FixedOutcome::Infeasible { .. } => (None, "infeasible"),
            FixedOutcome::Failed { .. } => {
                self.failures += 1;
                (None, "failed")
            }
        };
        self.record(tf, fuel, label)
    }

    /// Appends a probe and returns its objective value (+infinity without a fuel).
    pub(super) fn record(&mut self, tf: f64, fuel: Option<f64>, outcome: &'static str) -> f64 {
        self.probes.push(Probe {
            tf_s: tf,
            fuel_kg: fuel,
            outcome,
            miss_m: None,
        });
        fuel.unwrap_or(f64::INFINITY)
    }

    /// Phase 1: find a feasible tf. Returns false when none was found. After the two
    /// golden-section points the grid probes the landing error ([`Searcher::divert_scan`]),
    /// whatever `on_infeasible` says: a zero there sends the search back to the fuel problem,
    /// and where none is found the same probes are the verdict ([`Searcher::divert_finish`]
    /// with a divert, [`Searcher::landing_verdict`] without). No golden-section point is probed
    /// for a start outside its glideslope or a [`ScanStart::LandingGrid`] caller.
    fn scan(&mut self, lo: f64, hi: f64, start: ScanStart) -> bool {
        const INV_PHI: f64 = 0.618_033_988_749_894_8;
        let w = hi - lo;
        if start == ScanStart::LandingGrid || starts_outside_glideslope(self.problem) {
            return self.divert_scan(lo, hi);
        }
        for tf in [hi - INV_PHI * w, lo + INV_PHI * w] {
            if self.out_of_budget() {
                return false;
            }
            if self.eval(tf).is_finite() {
                return true;
            }
        }
        self.divert_scan(lo, hi)
    }

    /// Phase 2: Brent's bounded minimisation of fuel on (a, b) from the feasible point x0
    /// (value f0), to `tol` on tf (the divert phases run their own, see `divert_search`).
    fn brent(&mut self, bracket: (f64, f64), start: (f64, f64), tol: f64) {
        let mut m = Brent::new(bracket, start, tol);
        loop {
            let Some(u) = m.propose(-1.0) else {
                self.stop = Some(SearchStop::Converged);
                return;
            };
            if self.out_of_budget() {
                return;
            }
            let fu = self.eval(u);
            m.observe(u, fu);
        }
    }
}

/// The new points of dyadic level `level` of [lo, lo + w] (the odd multiples of w / 2^level),
/// with their spacing: the scans' grids, each level filling the gaps of the one before.
pub(super) fn dyadic_level(lo: f64, w: f64, level: u32) -> (f64, impl Iterator<Item = f64>) {
    let parts = 1u64 << level;
    let points = (1..parts)
        .step_by(2)
        .map(move |j| lo + w * j as f64 / parts as f64);
    (w / parts as f64, points)
}

/// Searches the fuel-optimal final time of `problem` over [tf_min, tf_max], stopping early
/// at `deadline` if one is given.
pub fn solve_free_tf(problem: &Problem, deadline: Option<Instant>) -> SearchResult {
    solve_free_tf_from(problem, deadline, ScanStart::Fuel)
}

/// How the search's scan for a first feasible final time begins (see [`solve_free_tf_from`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScanStart {
    /// Two golden-section fuel probes, then the landing-error grid: what [`solve_free_tf`]
    /// does.
    Fuel,
    /// Straight to the landing-error grid: for a caller that already holds evidence the target is out of reach (the T-PDG
    /// pipeline's reduced problems, relaxations of the full one, certified infeasible at every
    /// final time it tried), so the fuel probes would most likely fail too. A landing probe
    /// that reaches the target hands over to the fuel search as it does after them. The scan's
    /// probe budget (`search.max_scan_solves`) counts the fuel probes, so this start has two
    /// more landing probes; and a narrow feasible window a fuel probe would have hit but the
    /// landing-error grid and Brent miss would make the answer a divert (or, with
    /// `on_infeasible = report`, an infeasible verdict), not the optimum (no such draw is
    /// known).
    ///
    /// [`Fuel`]: ScanStart::Fuel
    LandingGrid,
}

/// [`solve_free_tf`] with the scan's start chosen by the caller.
pub fn solve_free_tf_from(
    problem: &Problem,
    deadline: Option<Instant>,
    start: ScanStart,
) -> SearchResult {
    super::reuse::scoped(|| search(problem, deadline, start))
}

/// An infeasible verdict the start alone proves, with no solve: `reason`, and with a divert asked
/// `Some(Err(why there is no safe landing))`.
fn answered_at_once(reason: String, divert: Option<Result<Box<Divert>, String>>) -> SearchResult {
    SearchResult {
        outcome: SearchOutcome::Infeasible {
            reason,
            divert,
            stop: None,
        },
        solves: 0,
        probes: Vec::new(),
    }
}

/// [`solve_free_tf_from`] inside its solver-reuse scope.
fn search(problem: &Problem, deadline: Option<Instant>, start: ScanStart) -> SearchResult {
    let (lo, hi) = problem.tf_bounds();
    let mut s = Searcher {
        problem,
        deadline,
        probes: Vec::new(),
        best: None,
        best_verified: None,
        failures: 0,
        stop: None,
        lossless: false,
        extra_solves: 0,
        granted: 0,
        divert: DivertState::default(),
    };
    let divert = problem.on_infeasible == OnInfeasible::Divert;
    if lo.partial_cmp(&hi).is_none_or(|o| o.is_ge()) {
        let reason = format!(
            "tf_min = {lo:.3} s (stopping |v0| at full thrust) is not below tf_max = {hi:.3} s \
             (propellant at minimum throttle)"
        );
        let why = format!("no safe landing: {reason}");
        return answered_at_once(reason, divert.then_some(Err(why)));
    }
    if let Some(why) = no_landing_certificate(problem) {
        let reason = format!("no final time reaches the target (certified from the start); {why}");
        return answered_at_once(reason, divert.then_some(Err(why)));
    }
    if !divert && starts_outside_glideslope(problem) {
        // The verdict alone needs no solve: node 0 breaks a glideslope row of every fuel
        // problem (with a divert, the landing error is still minimised for its trajectory).
        let reason = "no final time reaches the target (certified from the start): the start is \
                      outside the target's glideslope, so every trajectory breaks it at its first \
                      node";
        return answered_at_once(reason.to_string(), None);
    }
    let found = s.scan(lo, hi, start);
    let verdict = match (found, divert) {
        (true, _) => None,
        (false, true) => s.divert_finish(lo, hi).map(|d| s.divert_outcome(d, lo, hi)),
        (false, false) => s.landing_verdict(lo, hi),
    };
    if let Some(outcome) = verdict {
        return SearchResult {
            outcome,
            solves: s.probes.len() + s.extra_solves,
            probes: s.probes,
        };
    }
    if !found {
        let n = s.probes.len();
        let outcome = if s.stop == Some(SearchStop::Deadline) {
            SearchOutcome::Deadline {
                reason: format!("deadline passed after {n} probes without a feasible tf"),
            }
        } else if s.failures > 0 {
            SearchOutcome::Failed {
                reason: format!(
                    "no feasible tf among {n} probes of [{lo:.3}, {hi:.3}] s, but {} probes failed \
                     numerically, so infeasibility is not certified",
                    s.failures
                ),
            }
        } else if !s.divert.grid_done {
            SearchOutcome::Failed {
                reason: format!(
                    "no feasible tf among {n} probes of [{lo:.3}, {hi:.3}] s, but search.max_solves \
                     cut the landing-error grid, so infeasibility is not certified"
                ),
            }
        } else {
            let finest = s
                .probes
                .iter()
                .map(|p| p.tf_s)
                .chain([lo, hi])
                .collect::<Vec<_>>();
            let mut sorted = finest;
            sorted.sort_by(f64::total_cmp);
            let gap = sorted.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max);
            SearchOutcome::Infeasible {
                reason: format!(
                    "every one of {n} probed final times in [{lo:.3}, {hi:.3}] s is certified \
                     infeasible (largest unprobed gap {gap:.2} s)"
                ),
                divert: None,
                stop: None,
            }
        };
        return SearchResult {
            outcome,
            solves: n,
            probes: s.probes,
        };
    }
    // Bracket: neighbours of the best probe.
    let best_tf = s.best.as_ref().expect("scan found a feasible probe").tf_s;
    let best_f = s
        .best
        .as_ref()
        .expect("scan found a feasible probe")
        .fuel_kg;
    let a = s
        .probes
        .iter()
        .map(|p| p.tf_s)
        .filter(|&t| t < best_tf)
        .fold(lo, f64::max);
    let b = s
        .probes
        .iter()
        .map(|p| p.tf_s)
        .filter(|&t| t > best_tf)
        .fold(hi, f64::min);
    s.brent((a, b), (best_tf, best_f), problem.config.search.tf_tol_s);
    // Why the minimiser stopped: phase 3 below resets the flag, and an answer whose bracket was
    // cut short must still say so.
    let minimiser_stop = s.stop;
    let relaxed_optimum_verified = s.best.as_ref().is_some_and(|b| b.guard.passed);
    if !relaxed_optimum_verified && s.stop != Some(SearchStop::Deadline) {
        // Phase 3. The relaxation's optimum made lossless: its fuel g exceeds the relaxation's
        // best f* by the reported gap, and every verified trajectory has fuel >= f*, so it is
        // within that gap of the best verified trajectory at any tf.
        s.lossless = true;
        s.stop = None;
        let x_relax = s.best.as_ref().expect("a feasible probe exists").tf_s;
        if !s.eval(x_relax).is_finite() {
            // Not verifiable there: minimise verified fuel near it (the relaxation's fuel is
            // continuous in tf, so its lossless neighbours are as good).
            let w = LOSSLESS_BRACKET_REL * x_relax;
            let (a3, b3) = ((x_relax - w).max(a), (x_relax + w).min(b));
            let x0 = x_relax + 0.25 * w.min(b3 - x_relax);
            let f0 = s.eval(x0);
            if f0.is_finite() {
                s.brent((a3, b3), (x0, f0), problem.config.search.tf_tol_s);
            }
        }
    }
    let stop = minimiser_stop.or(s.stop).unwrap_or(SearchStop::Converged);
    let solves = s.probes.len() + s.extra_solves;
    let best = s.best.expect("a feasible probe exists");
    let outcome = match s.best_verified {
        Some(solution) => SearchOutcome::Optimal {
            fuel_bound_kg: best.fuel_kg,
            solution,
            stop,
        },
        None => SearchOutcome::Failed {
            reason: format!(
                "the relaxation is not lossless at any probed tf (at tf = {:.3} s: relaxation gap {:.3}, \
                 checker failed on {}); no verified trajectory",
                best.tf_s,
                best.relaxation_gap,
                best.guard.failed.join(", ")
            ),
        },
    };
    SearchResult {
        outcome,
        solves,
        probes: s.probes,
    }
}
