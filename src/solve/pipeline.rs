//! The T-PDG online algorithm (the paper's Algorithm 1, done better): predicted strategy ->
//! one reduced solve -> guard -> bounded repair -> nearby final times -> full-search fallback.
//!
//! **Why the guard is enough.** The reduced problem keeps the dynamics, the boundary
//! conditions and a subset of the inequalities of the full fixed-tf SOCP, so it is a
//! relaxation: its optimum x_r costs no more than the full optimum. If x_r also satisfies
//! every *dropped* inequality, it is feasible for the full problem, hence optimal for it at
//! that tf. The guard checks exactly that on the primal solution (normalised slacks of the
//! dropped entries, [`super::tightness`]) and then runs the full-problem checker
//! ([`super::check()`]) on the trajectory, so the answer is also verified against the original
//! non-convex constraints. Both are microseconds; nothing is re-solved to check.
//!
//! **Always kept.** The LCvx thrust-norm cones ‖u_k‖ <= xi_k are kept whatever the strategy
//! says: without them u_k is unconstrained and xi_k, the only thing the objective sees, is
//! bounded below by nothing but the (droppable) thrust lower bound, so a corrupted strategy
//! could make the reduced problem unbounded. They are tight at every lossless optimum, so a
//! correct strategy flags them anyway.
//!
//! **Infeasible reduced problems.** Because the reduced problem is a relaxation, its certified
//! infeasibility at some tf proves the full problem infeasible there too; the pipeline then
//! moves tf along `tpdg.tf_schedule_rel` before giving up and falling back.
//!
//! The answer is always either verified by the guard or comes from the full search, which
//! itself only returns verified trajectories.

mod coarse;
mod spec;
mod tf_step;

use std::sync::Arc;
use std::time::Instant;

use super::divert::{no_landing_certificate, starts_outside_glideslope};
use super::fixed::{FixedOutcome, make_reduced_lossless};
use super::response::{Optimality, Path, PipelineReport, SolveResponse, Timings};
use super::search::{ScanStart, solve_free_tf_from};
use super::solution::Solution;
pub use super::strategy::keep_mask;
use super::strategy::{PredictError, Strategy, StrategyPredictor};
use crate::config::SolverConfig;
use crate::problem::assemble::problem_size;
use crate::problem::{Catalogue, Family, OnInfeasible, Problem};

fn ms(since: Instant) -> f64 {
    since.elapsed().as_secs_f64() * 1e3
}

/// Marks kept every entry of the families the configuration keeps whole for `problem`:
/// `tpdg.keep` always, `tpdg.replan_keep` too for an in-flight re-plan (initial mass below the
/// vehicle's wet mass), and `tpdg.short_replan_keep` for a re-plan whose time to go `tf_s` (the
/// previous plan's, else the model's tf) is below `tpdg.short_replan_s`.
pub fn keep_configured_families(problem: &Problem, cat: &Catalogue, tf_s: f64, keep: &mut [bool]) {
    let cfg = &problem.config.tpdg;
    let replan = problem.is_replan();
    let short = replan && tf_s < cfg.short_replan_s;
    for family in Family::ORDER {
        if family.in_set(&cfg.keep)
            || (replan && family.in_set(&cfg.replan_keep))
            || (short && family.in_set(&cfg.short_replan_keep))
        {
            for (i, _) in cat.family_entries(family) {
                keep[i] = true;
            }
        }
    }
}

struct Run<'a> {
    problem: &'a Problem,
    deadline: Option<Instant>,
    timings: Timings,
    solves: usize,
    /// Final times tried whose reduced problem was certified infeasible.
    infeasible_at: Vec<f64>,
    /// Reduced solves started ahead on an idle core (`tpdg.speculate`, [`spec`]).
    ahead: spec::Queue,
    /// The problem, shared with speculative solves (made at the first).
    shared: Option<Arc<Problem>>,
}

impl Run<'_> {
    fn time_limit(&self) -> f64 {
        let limit = self.problem.config.solver.time_limit_s;
        match self.deadline {
            Some(d) => limit.min(d.saturating_duration_since(Instant::now()).as_secs_f64()),
            None => limit,
        }
    }

    fn expired(&self) -> bool {
        self.deadline.is_some_and(|d| Instant::now() >= d)
    }

    /// Charges `ms` of reduced solving to the first solve's phase or to the repairs'.
    fn charge(&mut self, first: bool, ms: f64) {
        if first {
            self.timings.reduced_solve += ms;
        } else {
            self.timings.repair += ms;
        }
    }

    /// One reduced solve plus guard. Returns the solution when it passed, or the outcome.
    fn reduced(&mut self, tf: f64, keep: &[bool], first: bool) -> Reduced {
        self.reduced_with(tf, keep, first, false)
    }

    /// [`Run::reduced`] for a final-time correction step, which treats every final time without
    /// a verified answer alike (it only bounds the next steps): a structured solve that
    /// neither converges nor certifies ends there, without Clarabel's verdict
    /// (`SolverConfig::warm_verdict_optional`).
    fn step(&mut self, tf: f64, keep: &[bool]) -> Reduced {
        self.reduced_with(tf, keep, false, true)
    }

    fn reduced_with(
        &mut self,
        tf: f64,
        keep: &[bool],
        first: bool,
        verdict_optional: bool,
    ) -> Reduced {
        let t = Instant::now();
        let solver = SolverConfig {
            warm_verdict_optional: verdict_optional,
            ..self.problem.config.reduced_solver()
        };
        let n = self.problem.n;
        let out = match self.ahead.take(tf, Some(keep), n, verdict_optional) {
            Some(out) => out,
            None => spec::solve_reduced(self.problem, tf, keep, &solver, self.time_limit()),
        };
        self.solves += 1;
        let elapsed = ms(t);
        match out {
            FixedOutcome::Optimal(sol) => {
                let tg = Instant::now();
                let violated = sol.violated_dropped(keep, self.problem.config.tpdg.guard_slack_tol);
                let passed = sol.guard.passed;
                let guard_ms = ms(tg) + sol.check_time_ms;
                self.timings.guard += guard_ms;
                self.charge(first, elapsed - sol.check_time_ms);
                if violated.is_empty() && passed {
                    return Reduced::Passed(sol);
                }
                if !violated.is_empty() {
                    return Reduced::Violated(violated);
                }
                self.lossless(&sol, keep, first)
            }
            FixedOutcome::Infeasible { .. } => {
                self.charge(first, elapsed);
                Reduced::Infeasible
            }
            FixedOutcome::Failed { .. } => {
                self.charge(first, elapsed);
                Reduced::NoSolution
            }
        }
    }

    /// A reduced solution that failed the checker with no dropped entry violated, made
    /// lossless by [`make_reduced_lossless`] when that is why it failed: `MadeLossless` with the
    /// verified round, else `Violated` with nothing named (a failed tf to the callers).
    fn lossless(&mut self, relaxed: &Solution, keep: &[bool], first: bool) -> Reduced {
        let t = Instant::now();
        let solver = self.problem.config.reduced_solver();
        let rounds = self.problem.config.tpdg.reduced_lossless_rounds;
        let (made, solves) = make_reduced_lossless(
            self.problem,
            relaxed,
            keep,
            &solver,
            self.time_limit(),
            rounds,
        );
        self.solves += solves;
        self.charge(first, ms(t));
        match made {
            Some(sol)
                if sol
                    .violated_dropped(keep, self.problem.config.tpdg.guard_slack_tol)
                    .is_empty() =>
            {
                Reduced::MadeLossless(sol)
            }
            _ => Reduced::Violated(Vec::new()),
        }
    }

    /// Tries the final times `candidates` in order, each with up to `tpdg.max_repair_rounds`
    /// repairs (violated dropped entries added to `keep`, the same tf re-solved): the first
    /// verified answer, or `None`. Final times where no verified answer was found go to
    /// `failed`. A first plan stops after `tpdg.first_plan_max_infeasible_tfs` final times, from
    /// the first, all certified infeasible. With `defer`, a candidate that lies between two final
    /// times already certified infeasible goes there untried: the feasible final times of a
    /// landing form a window, and it can be feasible only in one narrower than their gap, so the
    /// caller tries longer final times first and the deferred ones after them.
    fn try_candidates(
        &mut self,
        candidates: &[f64],
        keep: &mut [bool],
        failed: &mut Vec<f64>,
        mut defer: Option<&mut Vec<f64>>,
        report: &mut PipelineReport,
    ) -> Option<Box<Solution>> {
        let max_rounds = self.problem.config.tpdg.max_repair_rounds;
        // A first plan stops after this many final times, all certified infeasible, from the first.
        let most = self.problem.config.tpdg.first_plan_max_infeasible_tfs;
        let stop_after = (most > 0 && !self.problem.is_replan()).then_some(most);
        // Speculation on the next candidate only where this one often fails: after a failed
        // one, or first on a re-plan near touchdown (the feasible edge close above its time to
        // go). Elsewhere the first passes 96 to 99 % of the time, and a solve on the other
        // core slows this one's by about a tenth.
        let tcfg = &self.problem.config.tpdg;
        let near_touchdown = tcfg.use_previous_plan
            && self
                .problem
                .tf_hint_s
                .is_some_and(|h| h < tcfg.near_touchdown_s);
        'tf: for (i, &tf) in candidates.iter().enumerate() {
            if self.expired() {
                break;
            }
            if let Some(deferred) = defer.as_deref_mut()
                && self.infeasible_at.iter().any(|&f| f < tf)
                && self.infeasible_at.iter().any(|&f| f > tf)
            {
                deferred.push(tf);
                continue;
            }
            report.tf_attempts += 1;
            for round in 0..=max_rounds {
                if self.expired() {
                    break 'tf;
                }
                if round == 0 && (i > 0 || near_touchdown) {
                    let attempts = report.tf_attempts;
                    let defers = defer.is_some();
                    if let Some(next) =
                        self.next_candidate(candidates, i, defers, stop_after, attempts)
                    {
                        self.speculate(next, keep, false, tf);
                    }
                }
                match self.reduced(tf, keep, round == 0) {
                    Reduced::Passed(sol) => return Some(sol),
                    // A lossless round is a solve beyond the strategy's: a repair, not a first try.
                    Reduced::MadeLossless(sol) => {
                        report.repair_rounds += 1;
                        return Some(sol);
                    }
                    // Certified infeasible (so is the full problem at this tf), or no verdict.
                    r @ (Reduced::Infeasible | Reduced::NoSolution) => {
                        if matches!(r, Reduced::Infeasible) {
                            self.infeasible_at.push(tf);
                        }
                        failed.push(tf);
                        let infeasible = self.infeasible_at.len();
                        if stop_after.is_some_and(|most| infeasible >= most)
                            && infeasible == report.tf_attempts
                        {
                            break 'tf;
                        }
                        continue 'tf;
                    }
                    // Convex constraints all hold but the checker failed: the relaxation is
                    // not lossless at this tf; another tf (or the full search) may be.
                    Reduced::Violated(v) if v.is_empty() => {
                        failed.push(tf);
                        continue 'tf;
                    }
                    Reduced::Violated(v) => {
                        if round == max_rounds {
                            continue 'tf;
                        }
                        for i in v {
                            keep[i] = true;
                        }
                        report.repair_rounds += 1;
                    }
                }
            }
        }
        None
    }
}

/// What one reduced solve (and its guard) gave.
enum Reduced {
    /// Verified as solved.
    Passed(Box<Solution>),
    /// Verified after a lossless round on the same reduced problem ([`Run::lossless`]): one
    /// solve more, a repair on a first try.
    MadeLossless(Box<Solution>),
    /// Dropped entries it violates (none named: the checker failed otherwise).
    Violated(Vec<usize>),
    /// Certified infeasible: a relaxation of the full problem at this tf, so that is too.
    Infeasible,
    /// No verdict (the solver failed).
    NoSolution,
}

/// Runs the T-PDG pipeline on `problem` with `predictor`, within `deadline` if given.
pub fn solve_tpdg(
    problem: &Problem,
    predictor: &dyn StrategyPredictor,
    deadline: Option<Instant>,
) -> SolveResponse {
    let _busy = spec::Busy::enter();
    super::reuse::scoped(|| pipeline(problem, predictor, deadline))
}

/// [`solve_tpdg`] inside its solver-reuse scope.
fn pipeline(
    problem: &Problem,
    predictor: &dyn StrategyPredictor,
    deadline: Option<Instant>,
) -> SolveResponse {
    let start = Instant::now();
    let cat = problem.catalogue();
    let mut run = Run {
        problem,
        deadline,
        timings: Timings::default(),
        solves: 0,
        infeasible_at: Vec::new(),
        ahead: spec::Queue::default(),
        shared: None,
    };
    let full_size = problem_size(problem.n, None);
    let mut report = PipelineReport {
        predictor: predictor.name().to_string(),
        repair_rounds: 0,
        tf_attempts: 0,
        reduced_size: None,
        full_size,
    };
    // A start that already rules the target out (outside its glideslope, too fast, falling too
    // fast to stop): no reduced solve can pass, the divert search answers at once.
    if problem.on_infeasible == OnInfeasible::Divert
        && (starts_outside_glideslope(problem) || no_landing_certificate(problem).is_some())
    {
        let note = "the start rules the target out; divert search used".to_string();
        return fallback(run, report, start, Path::Fallback, Some(note), None);
    }

    let tp = Instant::now();
    let predicted = predictor.predict(problem).and_then(|s| match s {
        Some(s) if s.fingerprint != cat.fingerprint(&problem.config) => Err(PredictError::Layout {
            expected: cat.fingerprint(&problem.config),
            got: s.fingerprint,
        }),
        Some(s) if s.tight.len() != cat.len() => Err(PredictError::Failed(format!(
            "strategy has {} bits, the catalogue {}",
            s.tight.len(),
            cat.len()
        ))),
        Some(s) if !(s.tf_s.is_finite() && s.tf_s > 0.0) => Err(PredictError::Failed(format!(
            "predicted tf {} is not a positive time",
            s.tf_s
        ))),
        other => Ok(other),
    });
    run.timings.predict = ms(tp);

    let strategy = match predicted {
        Ok(Some(s)) => s,
        Ok(None) => return fallback(run, report, start, Path::Full, None, None),
        Err(e) => {
            let note = format!("prediction unusable ({e}); full search used");
            return fallback(run, report, start, Path::Fallback, Some(note), None);
        }
    };

    let cfg = &problem.config.tpdg;
    let (lo, hi) = problem.tf_bounds();
    let mut keep = keep_mask(&cat, &strategy, cfg.dilate_nodes);
    // The previous plan's time to go, when the request reported one and the config uses it.
    let hint = problem.tf_hint_s.filter(|_| cfg.use_previous_plan);
    keep_configured_families(problem, &cat, hint.unwrap_or(strategy.tf_s), &mut keep);
    // The previous plan's time to go first when the request reported one (closer to a
    // re-plan's tf* than the model's tf at the median; under `near_touchdown_s` a few per cent
    // above it, the feasible side of the edge tf* sits on there), then the model's tf and its
    // schedule.
    let mut candidates: Vec<f64> = Vec::with_capacity(2 + cfg.tf_schedule_rel.len());
    let model_tfs = std::iter::once(0.0)
        .chain(cfg.tf_schedule_rel.iter().copied())
        .map(|rel| strategy.tf_s * (1.0 + rel));
    let hint_tfs = hint.into_iter().flat_map(|h| {
        let rels = if h < cfg.near_touchdown_s {
            &cfg.near_touchdown_tf_rel
        } else {
            &cfg.previous_plan_tf_rel
        };
        rels.iter().map(move |rel| h * (1.0 + rel))
    });
    for tf in hint_tfs.chain(model_tfs) {
        let tf = tf.clamp(lo, hi);
        if !candidates.iter().any(|&c| (c - tf).abs() < 1e-9) {
            candidates.push(tf);
        }
    }

    // A short re-plan whose first final time the coarse grid finds too short tries first
    // where that grid turned feasible (`coarse.rs`).
    if let (Some(h), Some(&first)) = (hint, candidates.first())
        && let Some(tf) = run.coarse_first_tf(h, first, hi)
    {
        candidates.retain(|&c| (c - tf).abs() >= 1e-9);
        candidates.insert(0, tf);
    }
    // Final times where the reduced problem found no verified answer (the correction stays
    // clear of them).
    let mut failed: Vec<f64> = Vec::new();
    // A re-plan's candidates between two certified-infeasible final times wait for the longer
    // ones (the vehicle fell far behind its plan: time to go and model tf both short of tf*).
    let mut deferred: Vec<f64> = Vec::new();
    let defer = hint.is_some().then_some(&mut deferred);
    let mut accepted = run.try_candidates(&candidates, &mut keep, &mut failed, defer, &mut report);
    // A re-plan far off its plan: every final time tried, the longest included, found no
    // answer, so tf* lies above them all; longer ones before the full search.
    if accepted.is_none() && hint.is_some() {
        let longest = candidates.iter().copied().fold(f64::NAN, f64::max);
        if failed.contains(&longest) {
            let longer: Vec<f64> = cfg
                .replan_expand_rel
                .iter()
                .map(|rel| longest * (1.0 + rel))
                .filter(|&tf| tf <= hi)
                .collect();
            accepted = run.try_candidates(&longer, &mut keep, &mut failed, None, &mut report);
        }
    }
    if accepted.is_none() && !deferred.is_empty() {
        accepted = run.try_candidates(&deferred, &mut keep, &mut failed, None, &mut report);
    }
    report.reduced_size = Some(problem_size(problem.n, Some(&keep)));

    let predicted_tight = strategy.tight_indices();
    match accepted {
        Some(mut sol) => {
            let path = if report.tf_attempts == 1 && report.repair_rounds == 0 {
                Path::Reduced
            } else {
                Path::Repaired
            };
            if cfg.tf_correction && !run.expired() {
                let probe = hint.map(|h| h.clamp(lo, hi));
                sol = run.correct_tf(sol, &keep, &failed, probe);
            }
            if cfg.refine && !run.expired() {
                sol = run.refine(sol, &keep);
            }
            sol.strategy.predicted_tf_s = Some(strategy.tf_s);
            sol.strategy.predicted_tight = Some(predicted_tight);
            let mut r =
                SolveResponse::from_solution(sol, path, Optimality::PredictedTf, run.solves);
            r.timings_ms = run.timings;
            r.pipeline = Some(report);
            r.finish(start)
        }
        None => {
            let note = "reduced solves did not pass the guard; full search used".to_string();
            fallback(
                run,
                report,
                start,
                Path::Fallback,
                Some(note),
                Some(&strategy),
            )
        }
    }
}

/// Answers with the full search, keeping the pipeline's accounting.
fn fallback(
    mut run: Run<'_>,
    report: PipelineReport,
    start: Instant,
    path: Path,
    note: Option<String>,
    strategy: Option<&Strategy>,
) -> SolveResponse {
    // Every final time tried certified infeasible (the reduced problems are relaxations): the
    // target is most likely out of reach, so a divert search skips the fuel probes.
    let scan = if report.tf_attempts > 0 && run.infeasible_at.len() == report.tf_attempts {
        ScanStart::LandingGrid
    } else {
        ScanStart::Fuel
    };
    let t = Instant::now();
    let res = solve_free_tf_from(run.problem, run.deadline, scan);
    run.timings.fallback = ms(t);
    let mut r = SolveResponse::from_search(res, path);
    r.solves += run.solves;
    if let (Some(sol), Some(s)) = (r.solution.as_mut(), strategy) {
        sol.strategy.predicted_tf_s = Some(s.tf_s);
        sol.strategy.predicted_tight = Some(s.tight_indices());
    }
    if r.reason.is_none() {
        r.reason = note;
    }
    r.timings_ms = run.timings;
    r.pipeline = Some(report);
    r.finish(start)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keep_mask_dilates_but_never_keeps_the_last_nodes_state_constraints() {
        let cat = Catalogue::new(50);
        let mut tight = vec![false; cat.len()];
        for f in [Family::Glideslope, Family::Velocity] {
            tight[cat.index(f, 49)] = true;
        }
        tight[cat.index(Family::Glideslope, 20)] = true;
        tight[cat.index(Family::ThrustUpper, 0)] = true;
        let strategy = Strategy {
            fingerprint: String::new(),
            tight,
            tf_s: 50.0,
            probabilities: None,
        };
        let keep = keep_mask(&cat, &strategy, 1);
        let kept = |f: Family, k: usize| keep[cat.index(f, k)];
        // Implied by r_N = v_N = 0: dropped, and not dilated to node 48 either.
        for f in [Family::Glideslope, Family::Velocity] {
            assert!(!kept(f, 49) && !kept(f, 48), "{f:?}");
        }
        // Ordinary entries are kept with their neighbours.
        assert!(kept(Family::Glideslope, 19) && kept(Family::Glideslope, 20));
        assert!(kept(Family::Glideslope, 21) && !kept(Family::Glideslope, 22));
        assert!(kept(Family::ThrustUpper, 0) && kept(Family::ThrustUpper, 1));
        // Thrust-norm cones always.
        assert!((0..49).all(|k| kept(Family::ThrustNorm, k)));
        let n_kept = keep.iter().filter(|&&b| b).count();
        assert_eq!(n_kept, 3 + 2 + 49);
    }

    /// `tpdg.replan_keep` applies to re-plans only (initial mass below the wet mass),
    /// `tpdg.short_replan_keep` to re-plans under `tpdg.short_replan_s` to go, `tpdg.keep` to
    /// every request, each family whole.
    #[test]
    fn configured_families_are_kept_whole_for_the_requests_they_name() {
        let mut cfg = crate::Config::default();
        cfg.tpdg.keep = Default::default();
        cfg.tpdg.replan_keep = crate::config::FamilySet {
            thrust_lower: true,
            ..Default::default()
        };
        cfg.tpdg.short_replan_s = 25.0;
        cfg.tpdg.short_replan_keep = crate::config::FamilySet {
            thrust_upper: true,
            ..Default::default()
        };
        let theta = crate::Theta::nominal().validate(&cfg.limits).unwrap();
        let first = Problem::new(&cfg, &theta);
        let replan = Problem::with_initial_mass(&cfg, &theta, 1800.0).unwrap();
        let cat = first.catalogue();
        let count = |p: &Problem, tf_s: f64| {
            let mut keep = vec![false; cat.len()];
            keep_configured_families(p, &cat, tf_s, &mut keep);
            keep
        };
        let entries = |f: Family| -> Vec<usize> { cat.family_entries(f).map(|(i, _)| i).collect() };
        assert!(count(&first, 30.0).iter().all(|&b| !b));
        // A first plan is never a short re-plan, however short its tf.
        assert!(count(&first, 10.0).iter().all(|&b| !b));
        let k = count(&replan, 30.0);
        let lower = entries(Family::ThrustLower);
        assert_eq!(lower.len(), 49);
        assert!(lower.iter().all(|&i| k[i]));
        assert_eq!(k.iter().filter(|&&b| b).count(), lower.len());
        let k = count(&replan, 20.0);
        let upper = entries(Family::ThrustUpper);
        assert!(lower.iter().chain(&upper).all(|&i| k[i]));
        assert_eq!(k.iter().filter(|&&b| b).count(), lower.len() + upper.len());
        cfg.tpdg.keep.pointing = true;
        let first = Problem::new(&cfg, &theta);
        let k = count(&first, 30.0);
        assert!(cat.family_entries(Family::Pointing).all(|(i, _)| k[i]));
        assert_eq!(k.iter().filter(|&&b| b).count(), 49);
    }
}
