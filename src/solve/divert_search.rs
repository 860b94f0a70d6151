//! The divert phases of the free-final-time search (see [`super::divert`] for the method):
//! the landing-error scan that replaces the fuel scan's grid once the golden-section probes
//! failed, Brent on the landing error (the kink search, [`super::divert_kinks`], for close
//! landings held off by the glideslope), and the fuel minimisation to the divert's landing area.
//! Methods of the search state, in their own file so that the search module stays readable and
//! `divert` (the problems and the answer) does not depend on the search.

use rayon::prelude::*;

use super::brent::Brent;
use super::divert::{
    Divert, Landed, LandingAt, REACHED_M, landing_keep, landing_window, solve_landing,
    solve_landing_kept,
};
use super::divert_kinks::{contact_of, local_minima};
use super::search::{SearchOutcome, SearchStop, Searcher, dyadic_level};
use crate::problem::assemble::Landing;

/// Dyadic levels of [tf_min, tf_max] the landing error is probed on before Brent refines the
/// best point: 15 probes, fewer once probes have found the ends of the final times with a
/// landing ([`landing_window`]: 11 of 15 on draw 78 of seed 20261216). The landing error is
/// not unimodal in tf (discrete glideslope and thrust limits switch between nodes as tf
/// moves): with 3 levels (7 probes) 1 of 50 diverts of the paper's sampler landed 1.3 % further
/// than a dense grid's minimum, a separate basin between two probes
/// (`examples/divert_reference`, draw 404 of seed 20261216).
const MISS_GRID_LEVELS: u32 = 4;

/// Local minima of that grid Brent starts from, best first, in lockstep: with one start 4 of
/// 50 diverts landed 1.3 to 11 % further than the dense grid's minimum (a neighbouring
/// basin). Two and three starts are as accurate (`examples/divert_reference`-style check on
/// the first 50 diverts of seed 20261216 and 52 of seed 20261217: 49 of 50 and 52 of 52 within
/// max(1 %, 1 m) with either), and two are one round of parallel solves on two cores where
/// three are two.
const MISS_STARTS: usize = 2;

/// Landing areas (runs of probes within the divert's radius, see [`Searcher::divert_finish`])
/// whose best probe gets a fuel solve before Brent refines the cheapest.
const LANDING_RUNS: usize = 3;

/// Brent on the landing error stops once its three best points agree within this fraction:
/// the divert's own slack is 0.25 %, and across the paper's sampler the landing error of a
/// basin often varies by well under 1 % over tens of seconds of tf (draw 13 of seed 20261216:
/// 768.9 to 775.7 m), where a tighter criterion spent 8 solves per basin on centimetres.
const MISS_FLAT_REL: f64 = 1e-3;

/// The same for the fuel minimisation to the divert's landing area: 0.05 % of fuel.
const FUEL_FLAT_REL: f64 = 5e-4;

/// Landing problems at most this far in tf from one already solved are solved as relaxations
/// with its keep mask (`divert.reduced_landing_solves`), s: the distances
/// `examples/landing_reduced` measured (0 to 3 s: 65 and 73 of 84 verified at once on
/// 2026-12-18; of the closest landings 5, 8 and 12 s away, 14, 11 and 9 of 24 before
/// `divert.solver_tol`).
const REDUCED_NEAR_S: f64 = 3.0;

/// What a landing solve gives (see [`solve_landing`]).
type Solved = Result<Option<LandingAt>, String>;

impl Searcher<'_> {
    /// The problems (1) or (2) at each of `tfs`, solved at once when `divert.parallel_probes`
    /// says so (in order either way; each with the time the deadline leaves when it starts,
    /// None where it would start past the deadline), each with the solves it took. With
    /// `divert.reduced_landing_solves`, one within [`REDUCED_NEAR_S`] of a landing already
    /// solved is solved as the relaxation with the nearest one's keep mask
    /// ([`solve_landing_kept`]: one solve more when it does not verify).
    fn solve_batch(&self, tfs: &[f64], landing: Landing) -> Vec<Option<(Solved, usize)>> {
        let reduced = self.problem.config.divert.reduced_landing_solves;
        let nearest_mask = |tf: f64| {
            self.divert
                .masks
                .iter()
                .filter(|m| reduced && (m.0 - tf).abs() <= REDUCED_NEAR_S)
                .min_by(|a, b| (a.0 - tf).abs().total_cmp(&(b.0 - tf).abs()))
                .map(|m| m.1.as_slice())
        };
        let solve = |&tf: &f64| {
            (!self.past_deadline()).then(|| {
                let limit = self.time_limit();
                match nearest_mask(tf) {
                    Some(keep) => solve_landing_kept(self.problem, tf, landing, limit, keep),
                    None => (solve_landing(self.problem, tf, landing, limit), 1),
                }
            })
        };
        if self.problem.config.divert.parallel_probes && tfs.len() > 1 {
            let cache = super::reuse::handle();
            tfs.par_iter()
                .map(|tf| super::reuse::within(&cache, || solve(tf)))
                .collect()
        } else {
            tfs.iter().map(solve).collect()
        }
    }

    /// One probe of [`Self::solve_batch`] as the search records it: its solve, with a full
    /// re-solve after a relaxation that did not verify counted in `search.max_solves` (None:
    /// not solved, the deadline).
    fn counted(&mut self, probe: Option<(Solved, usize)>) -> Option<Solved> {
        let (solved, solves) = probe?;
        self.extra_solves += solves.saturating_sub(1);
        Some(solved)
    }

    /// Solves the miss probes at `tfs` ([`Self::solve_batch`]) and records them in order, as
    /// one probe after another would be, until one finds the target reachable,
    /// the probes reach `stop_at`, or one was not solved (the deadline, then recorded as the
    /// search's stop): their landing errors, fewer than `tfs` when it stopped early.
    pub(super) fn eval_misses(&mut self, tfs: &[f64], stop_at: usize) -> Vec<f64> {
        let solved = self.solve_batch(tfs, Landing::Nearest);
        let stop_at = stop_at.min(self.max_solves());
        let mut out = Vec::with_capacity(tfs.len());
        for (&tf, s) in tfs.iter().zip(solved) {
            if self.divert.reachable_at.is_some()
                || self.probes.len() + self.extra_solves >= stop_at
            {
                break;
            }
            let Some(s) = self.counted(s) else {
                self.out_of_budget();
                break;
            };
            out.push(self.record_miss(tf, s));
        }
        out
    }

    /// Brent on the landing error ends once its three best points agree within this (at best
    /// value `fx`): [`MISS_FLAT_REL`] of it, at least a hundredth of the divert's slack.
    fn miss_flat_tol(&self, fx: f64) -> f64 {
        (0.01 * self.problem.config.divert.miss_tol_m).max(MISS_FLAT_REL * fx)
    }

    /// Solves left before `search.max_solves` and what the kink search was granted past it.
    pub(super) fn solves_left(&self) -> usize {
        let used = self.probes.len() + self.extra_solves;
        self.max_solves().saturating_sub(used)
    }

    /// Records the miss probe at `tf` (problem (1)) from its solve: the landing error,
    /// +infinity without a landing. A zero sends the search to the fuel problem at `tf` and,
    /// when that is feasible, marks it reachable.
    fn record_miss(&mut self, tf: f64, solved: Solved) -> f64 {
        let (miss, outcome) = match solved {
            Ok(Some((landing, solution))) => {
                self.record_mask(tf, &solution);
                let miss_m = (landing - self.problem.target).norm();
                self.divert
                    .contacts
                    .extend(contact_of(self.problem, tf, miss_m, &solution));
                let landed = Landed {
                    tf,
                    miss_m,
                    landing,
                    solution,
                };
                let closer = |c: &Option<Landed>| c.as_ref().is_none_or(|c| miss_m < c.miss_m);
                if landed.solution.guard.passed && closer(&self.divert.closest_verified) {
                    self.divert.closest_verified = Some(landed.clone());
                }
                if closer(&self.divert.closest) {
                    self.divert.closest = Some(landed);
                }
                (Some(miss_m), "landing")
            }
            Ok(None) => {
                self.divert.no_landing_at.push(tf);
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

    /// Keeps the keep mask of a landing solved at `tf` for the relaxations of the landing
    /// problems solved near it later (when `divert.reduced_landing_solves` is on).
    fn record_mask(&mut self, tf: f64, solution: &super::solution::Solution) {
        if self.problem.config.divert.reduced_landing_solves {
            let dilate = self.problem.config.tpdg.dilate_nodes;
            let mask = landing_keep(self.problem, solution, dilate);
            self.divert.masks.push((tf, mask));
        }
    }

    /// Records the fuel probe (problem (2), a landing point within the divert's radius) at `tf`
    /// from its solve: the fuel, +infinity without a verified trajectory.
    fn record_within(&mut self, tf: f64, solved: Solved) -> f64 {
        let (fuel, outcome) = match solved {
            Ok(Some((landing, solution))) if solution.guard.passed => {
                self.record_mask(tf, &solution);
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

    /// Every miss probe as (tf, landing error, +infinity without a landing), in tf order.
    pub(super) fn misses_by_tf(&self) -> Vec<(f64, f64)> {
        let mut grid = self.divert.misses.clone();
        grid.sort_by(|a, b| a.0.total_cmp(&b.0));
        grid
    }

    /// Whether a miss probe lies within `eps` of `tf`.
    pub(super) fn miss_probed_near(&self, tf: f64, eps: f64) -> bool {
        self.divert.misses.iter().any(|(t, _)| (t - tf).abs() < eps)
    }

    /// The scan after the two golden-section fuel probes failed (or instead of them): miss
    /// probes on the dyadic grid (to level [`MISS_GRID_LEVELS`], deeper while no tf has a
    /// landing, none outside the [`landing_window`] of the probes so far, within
    /// `search.max_scan_solves` probes, the fuel probes counted; each level's points solved at
    /// once), one probe at each end of the landing window where a free node's slack line
    /// reaches zero ([`Searcher::probe_window_ends`]), then Brent on the landing error from the
    /// grid's best local minima in lockstep, the last one left two points a round (for a close
    /// landing held off by the glideslope, the kink search of [`super::divert_kinks`] and Brent
    /// from one smooth basin at most instead).
    /// True when the target turned out reachable (the fuel search continues from
    /// [`DivertState::reachable_at`]).
    pub(super) fn divert_scan(&mut self, lo: f64, hi: f64) -> bool {
        let budget = self.problem.config.search.max_scan_solves;
        let w = hi - lo;
        let mut level = 1u32;
        while self.probes.len() < budget {
            let (spacing, points) = dyadic_level(lo, w, level);
            let (below, above) = landing_window(&self.divert.misses, &self.divert.no_landing_at);
            let mut points: Vec<f64> = points
                .filter(|&tf| tf > below && tf < above)
                .filter(|&tf| !self.miss_probed_near(tf, 0.1 * spacing))
                .collect();
            if !points.is_empty() && self.out_of_budget() {
                break;
            }
            // As one probe after another would stop: at the scan's budget silently, at the
            // solve cap or the deadline with its stop.
            let wanted = points.len();
            points.truncate(self.solves_left());
            let recorded = self.eval_misses(&points, budget).len();
            if self.divert.reachable_at.is_some() {
                return true;
            }
            if recorded < wanted {
                if self.probes.len() < budget {
                    self.out_of_budget();
                }
                break;
            }
            if level >= MISS_GRID_LEVELS && self.divert.closest.is_some() {
                break;
            }
            level += 1;
        }
        self.divert.grid_done = self.stop.is_none();
        if self.divert.closest.is_none() {
            return false;
        }
        // The ends of the landing window, where neither minimiser looks (see
        // `divert_kinks::window_end_kink`): a target reachable there changes the verdict.
        if self.probe_window_ends() {
            return true;
        }
        // Brent from each of the best local minima of the grid (the landing error has several
        // basins), each in the bracket of its grid neighbours, all in lockstep: each round
        // solves every unfinished minimisation's next point at once. A close landing held off
        // by the glideslope has its minima at kinks instead, which the kink search finds and
        // Brent does not; Brent then starts only from a smooth basin it leaves.
        let starts = if self.kinks_apply() {
            let mut kinks = Vec::new();
            if self.divert_kinks(&mut kinks) {
                return true;
            }
            if self.stop.is_some() {
                // Cut by the deadline or `search.max_solves`: not a converged minimum.
                return false;
            }
            self.smooth_start(&kinks).into_iter().collect()
        } else {
            let grid = self.misses_by_tf();
            let mut starts: Vec<(f64, f64)> = local_minima(&grid).map(|i| grid[i]).collect();
            starts.sort_by(|a, b| a.1.total_cmp(&b.1));
            starts.truncate(MISS_STARTS);
            starts
        };
        let tol = self.problem.config.divert.tf_tol_s;
        let mut runs: Vec<Option<Brent>> = starts
            .iter()
            .map(|&(x0, f0)| Some(Brent::new(self.miss_bracket(x0, x0, lo, hi), (x0, f0), tol)))
            .collect();
        loop {
            let mut batch = Vec::new();
            for (i, run) in runs.iter_mut().enumerate() {
                let Some(m) = run else { continue };
                match m.propose(self.miss_flat_tol(m.best().1)) {
                    Some(u) => batch.push((i, u)),
                    None => *run = None,
                }
            }
            if batch.is_empty() {
                self.stop = Some(SearchStop::Converged);
                return false;
            }
            if self.out_of_budget() {
                return false;
            }
            // One minimisation left: with its proposal, the point it would propose next were
            // that one worse (as the fuel minimisation's rounds, see `brent_fuel_within`).
            let extra = match batch[..] {
                [(i, u)] if self.solves_left() >= 2 => runs[i]
                    .as_ref()
                    .and_then(|m| m.proposal_if_worse(u, self.miss_flat_tol(m.best().1))),
                _ => None,
            };
            let tfs: Vec<f64> = batch.iter().map(|&(_, u)| u).chain(extra).collect();
            let misses = self.eval_misses(&tfs, usize::MAX);
            if self.divert.reachable_at.is_some() {
                return true;
            }
            let extra = extra.zip(misses.get(batch.len()).copied());
            for (&(i, u), &fu) in batch.iter().zip(&misses) {
                if let Some(m) = &mut runs[i] {
                    m.observe_with((u, fu), extra);
                }
            }
        }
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

    /// What [`Self::divert_scan`] decided once it found the target unreachable, the ground of
    /// both modes' verdicts ([`Self::divert_finish`], [`Self::landing_verdict`]): `None` when
    /// it could not decide (the deadline or `search.max_solves` cut its grid, or numerical
    /// failures before any landing was found), `Some(None)` when no probed final time has a
    /// safe landing, else the closest landing found.
    fn scan_decision(&self) -> Option<Option<&Landed>> {
        if !self.divert.grid_done {
            return None;
        }
        match &self.divert.closest {
            None if self.divert.failed > 0 || self.stop.is_some() => None,
            closest => Some(closest.as_ref()),
        }
    }

    /// After [`Self::divert_scan`] found the target unreachable: None when the scan could not
    /// decide ([`Self::scan_decision`]); else the divert, or why there is no safe landing.
    pub(super) fn divert_finish(
        &mut self,
        lo: f64,
        hi: f64,
    ) -> Option<Result<Box<Divert>, String>> {
        let Some(closest) = self.scan_decision()?.cloned() else {
            return Some(Err(format!(
                "no safe landing: the minimum-landing-error problem is infeasible at every one of \
                 {} probed final times in [{lo:.3}, {hi:.3}] s (the vehicle cannot stop on the \
                 ground within its thrust, speed, glideslope and propellant limits)",
                self.divert.no_landing_at.len()
            )));
        };
        let target = self.problem.target;
        let q = &self.problem.config.divert;
        let radius = closest.miss_m * (1.0 + q.miss_tol_rel) + q.miss_tol_m;
        // The landing-error minimiser converged (or was cut: then no more solves).
        if self.stop == Some(SearchStop::Converged) {
            self.stop = None;
        }
        // The landing areas: runs of miss probes (in tf order) within the radius with no probe
        // outside it between them. The landing error has separate basins (a window spanning two
        // of them is mostly tf with no landing that close), so each run is its own window: its
        // best probe gets one fuel solve, and Brent minimises fuel in the bracket of the
        // cheapest run (the probes just outside it). Each run: that bracket (taken while the
        // run is in tf order) and its probes, best first.
        let grid = self.misses_by_tf();
        let mut runs: Vec<_> = grid
            .split(|&(_, m)| m > radius)
            .filter(|inside| !inside.is_empty())
            .map(|inside| {
                let bracket = self.miss_bracket(inside[0].0, inside[inside.len() - 1].0, lo, hi);
                let mut probes = inside.to_vec();
                probes.sort_by(|a, b| a.1.total_cmp(&b.1));
                (bracket, probes)
            })
            .collect();
        runs.sort_by(|a, b| a.1[0].1.total_cmp(&b.1[0].1));
        // Each run's best probe, solved at once, then (that trajectory not verified) its next.
        let mut cheapest: Option<(f64, f64, (f64, f64))> = None;
        let runs: Vec<_> = runs.into_iter().take(LANDING_RUNS).collect();
        let mut pending: Vec<usize> = (0..runs.len()).collect();
        for rank in 0..2 {
            pending.retain(|&j| rank < runs[j].1.len());
            if pending.is_empty() || self.out_of_budget() {
                break;
            }
            pending.truncate(self.solves_left());
            let tfs: Vec<f64> = pending.iter().map(|&j| runs[j].1[rank].0).collect();
            let solved = self.solve_batch(&tfs, Landing::Within(radius));
            let mut failed = Vec::new();
            for ((&j, &start), s) in pending.iter().zip(&tfs).zip(solved) {
                let Some(s) = self.counted(s) else {
                    self.out_of_budget();
                    break;
                };
                let f0 = self.record_within(start, s);
                if !f0.is_finite() {
                    failed.push(j);
                } else if cheapest.is_none_or(|c| f0 < c.0) {
                    cheapest = Some((f0, start, runs[j].0));
                }
            }
            pending = failed;
        }
        if let Some((f0, start, bracket)) = cheapest
            && !self.out_of_budget()
        {
            self.brent_fuel_within(radius, bracket, (start, f0), q.tf_tol_s);
        }
        // The least-fuel verified trajectory, else the closest landing's own trajectory, else
        // the closest landing whose own trajectory verified (then the closest safe one).
        let pick = self
            .divert
            .cheapest
            .clone()
            .or_else(|| closest.solution.guard.passed.then_some(closest.clone()))
            .map(|l| (l, closest.miss_m));
        let verified = self.divert.closest_verified.as_ref();
        let pick = pick.or_else(|| verified.map(|v| (v.clone(), v.miss_m)));
        Some(match pick {
            Some((l, min_miss_m)) => Ok(Box::new(Divert::new(
                &l.solution,
                l.landing,
                min_miss_m,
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

    /// Brent on the fuel to a landing point within `radius` (problem (2)), two points a round:
    /// its proposal and, solved at once with it, the point it would propose next were that one
    /// infeasible (a golden step, mostly); both are observed (the second when it is still inside
    /// the bracket, as an extra point: Brent's step history follows its own proposals only).
    /// Brent takes about six sequential steps here, on a window often only a few seconds wide
    /// whose least fuel sits at its edge, where parabolic steps seldom apply.
    fn brent_fuel_within(&mut self, radius: f64, bracket: (f64, f64), start: (f64, f64), tol: f64) {
        let mut m = Brent::new(bracket, start, tol);
        loop {
            let ftol = FUEL_FLAT_REL * m.best().1;
            let Some(u) = m.propose(ftol) else {
                self.stop = Some(SearchStop::Converged);
                return;
            };
            if self.out_of_budget() {
                return;
            }
            let next = m
                .proposal_if_worse(u, ftol)
                .filter(|_| self.solves_left() >= 2);
            let tfs: Vec<f64> = std::iter::once(u).chain(next).collect();
            let solved = self.solve_batch(&tfs, Landing::Within(radius));
            let mut fuels = Vec::with_capacity(tfs.len());
            for (&tf, s) in tfs.iter().zip(solved) {
                let Some(s) = self.counted(s) else {
                    self.out_of_budget();
                    return;
                };
                fuels.push(self.record_within(tf, s));
            }
            m.observe_with((u, fuels[0]), next.zip(fuels.get(1).copied()));
        }
    }

    /// The verdict without a divert (`on_infeasible = report`) once the landing-error scan
    /// ([`Self::divert_scan`]) found no final time reaching the target: the same probes
    /// [`Self::divert_finish`] decides on, without its fuel solves toward the closest landing,
    /// so that both modes give the same verdict on every start. `None` when the scan decided
    /// nothing ([`Self::scan_decision`]): the caller says why it is not certified.
    pub(super) fn landing_verdict(&self, lo: f64, hi: f64) -> Option<SearchOutcome> {
        let n = self.probes.len() + self.extra_solves;
        let reason = match self.scan_decision()? {
            None => format!(
                "no final time in [{lo:.3}, {hi:.3}] s reaches the target: no safe landing, the \
                 minimum-landing-error problem is infeasible at every one of {} probed final \
                 times (the vehicle cannot stop on the ground within its thrust, speed, \
                 glideslope and propellant limits)",
                self.divert.no_landing_at.len()
            ),
            Some(c) => format!(
                "no final time in [{lo:.3}, {hi:.3}] s reaches the target: the closest landing \
                 is {:.2} m away, at tf = {:.3} s (minimum landing error over {n} solves{}; \
                 on_infeasible = \"divert\" answers with a trajectory there)",
                c.miss_m,
                c.tf,
                match self.stop {
                    None | Some(SearchStop::Converged) => "",
                    Some(_) => ", cut short: not known to be the closest",
                }
            ),
        };
        Some(SearchOutcome::Infeasible {
            reason,
            divert: None,
            stop: None,
        })
    }

    /// The answer of a finished divert search: the verdict with the divert (or why there is no
    /// safe landing), saying whether the deadline or `search.max_solves` cut it after the grid.
    pub(super) fn divert_outcome(
        &self,
        divert: Result<Box<Divert>, String>,
        lo: f64,
        hi: f64,
    ) -> SearchOutcome {
        let n = self.probes.len() + self.extra_solves;
        let stop = self.stop.unwrap_or(SearchStop::Converged);
        let reason = match &divert {
            Ok(d) if stop == SearchStop::Converged => format!(
                "no final time in [{lo:.3}, {hi:.3}] s reaches the target: the closest safe landing \
                 is {:.2} m away (minimum landing error over {n} solves); divert attached",
                d.min_miss_m
            ),
            Ok(d) => format!(
                "no final time in [{lo:.3}, {hi:.3}] s reaches the target; the {} cut the divert \
                 search after {n} solves: the closest safe landing found is {:.2} m away, not \
                 known to be the closest; divert attached",
                match stop {
                    SearchStop::Deadline => "deadline".to_string(),
                    // The cap: `search.max_solves`, plus what the kink search was granted.
                    _ if self.granted > 0 => format!(
                        "solve limit (search.max_solves and {} of divert.extend_solves)",
                        self.granted
                    ),
                    _ => "solve limit (search.max_solves)".to_string(),
                },
                d.min_miss_m
            ),
            Err(why) => format!("no final time in [{lo:.3}, {hi:.3}] s reaches the target; {why}"),
        };
        SearchOutcome::Infeasible {
            reason,
            stop: divert.is_ok().then_some(stop),
            divert: Some(divert),
        }
    }
}
