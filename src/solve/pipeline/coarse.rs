//! A short re-plan's first final time from a coarse grid's feasible edge.
//!
//! A re-plan whose vehicle fell behind its plan has a time to go short of every feasible final
//! time, so its first reduced solve there is certified infeasible and the first try fails.
//! The same landing problem on a grid of a few nodes (`tpdg.coarse_edge_nodes`) is a much
//! smaller SOCP, and its feasible final times start a fraction of a per cent to a few per cent
//! above the project grid's: fewer nodes mean fewer thrust switches, a smaller set of
//! trajectories (`cargo run --release --example coarse_edge -- 31337 300 12`: on 123 re-plans
//! under 25 s, the 12-node edge lay 0.07 to 11.3 % above the 50-node one, never below). So when
//! the coarse problem is infeasible at the first final time, a few coarse solves stepping up
//! find a final time the full problem is feasible at, and the first reduced solve goes there.
//! Nothing here is trusted: the reduced solve and the guard still decide, and a coarse verdict
//! never enters the correction's floors.

use std::sync::Arc;
use std::time::Instant;

use super::{Run, ms, spec};
use crate::problem::Problem;
use crate::solve::fixed::{FixedOutcome, solve_fixed_tf_kept};

impl Run<'_> {
    /// A final time to try first instead of `first` (the first candidate of a re-plan whose
    /// previous plan has `time_to_go` left), when the coarse grid says `first` is too short: the
    /// shortest coarse-feasible final time found by steps of `tpdg.coarse_edge_step_rel` up from
    /// `first` plus `tpdg.coarse_edge_margin_rel` (at most `hi`; [`step_up_to_edge`]), narrowed
    /// by `tpdg.coarse_edge_bisections` halvings. `None` when the coarse grid is off, the time to
    /// go is not under `tpdg.coarse_edge_below_s`, the plan is younger than
    /// `tpdg.coarse_edge_min_elapsed_s` (the vehicle has not had time to drift far from it), or
    /// the coarse grid is feasible at `first` or nowhere it looked. Its solves count in the
    /// answer's solves and its time in the first reduced solve's phase.
    pub(super) fn coarse_first_tf(&mut self, time_to_go: f64, first: f64, hi: f64) -> Option<f64> {
        let cfg = &self.problem.config.tpdg;
        let nodes = cfg.coarse_edge_nodes;
        let young = self
            .problem
            .plan_age_s
            .is_some_and(|age| age < cfg.coarse_edge_min_elapsed_s);
        if nodes == 0 || !self.problem.is_replan() || time_to_go >= cfg.coarse_edge_below_s || young
        {
            return None;
        }
        let (step, halvings) = (cfg.coarse_edge_step_rel, cfg.coarse_edge_bisections);
        let steps = cfg.coarse_edge_max_steps;
        let margin = cfg.coarse_edge_margin_rel;
        let t = Instant::now();
        let coarse = Arc::new(coarse_problem(self.problem, nodes));
        let solver = coarse.config.reduced_solver();
        let (limit, deadline) = (self.time_limit(), self.deadline);
        let mut solves = 0;
        // The solve a refusal calls for next starts ahead on an idle core (`spec`).
        let speculate = cfg.speculate;
        let mut ahead = spec::Queue::default();
        let mut feasible = |tf: f64, next: Option<f64>| {
            if deadline.is_some_and(|d| Instant::now() >= d) {
                return None;
            }
            solves += 1;
            if let Some(next) = next.filter(|_| speculate) {
                let (problem, sc) = (coarse.clone(), solver.clone());
                let key = spec::Key {
                    tf: next,
                    keep: None,
                    nodes,
                    verdict_optional: false,
                };
                ahead.push(key, tf, move || {
                    solve_fixed_tf_kept(&problem, next, None, &sc, limit)
                });
            }
            let out = ahead
                .take(tf, None, nodes, false)
                .unwrap_or_else(|| solve_fixed_tf_kept(&coarse, tf, None, &solver, limit));
            Some(matches!(out, FixedOutcome::Optimal(_)))
        };
        let check = first * (1.0 + margin);
        let found = step_up_to_edge(&mut feasible, check, hi, step, steps, halvings);
        self.solves += solves;
        self.timings.reduced_solve += ms(t);
        found
    }
}

/// The shortest final time `feasible` accepts above `check`, when it refuses `check`: steps of
/// `step` (relative) up from `check`, at most `steps` of them and never past `hi`, then `halvings`
/// bisections of the last step; the result is a final time `feasible` accepted. `None` when it
/// accepts `check`, accepts none of the steps, or answers `None` (the deadline passed). Each call
/// of `feasible` also names the final time it asks next if this one is refused (none when a
/// refusal ends the search): the solve to speculate on.
fn step_up_to_edge(
    feasible: &mut impl FnMut(f64, Option<f64>) -> Option<bool>,
    check: f64,
    hi: f64,
    step: f64,
    steps: usize,
    halvings: usize,
) -> Option<f64> {
    // The step up from `below` with `left` steps left (none past `hi`).
    let up = |below: f64, left: usize| {
        let tf = (below * (1.0 + step)).min(hi);
        (left > 0 && tf > below).then_some(tf)
    };
    if feasible(check, up(check, steps))? {
        return None;
    }
    let mut below = check;
    for taken in 0..steps {
        let tf = up(below, steps - taken)?;
        if feasible(tf, up(tf, steps - taken - 1))? {
            let mut above = tf;
            for left in (0..halvings).rev() {
                let mid = 0.5 * (below + above);
                let refused = (left > 0).then_some(0.5 * (mid + above));
                match feasible(mid, refused) {
                    Some(true) => above = mid,
                    Some(false) => below = mid,
                    None => break,
                }
            }
            return Some(above);
        }
        below = tf;
    }
    None
}

/// `problem` on a grid of `nodes` nodes (the same vehicle, state, mass and constraints).
fn coarse_problem(problem: &Problem, nodes: usize) -> Problem {
    let mut p = problem.clone();
    p.n = nodes;
    p.config.discretisation.nodes = nodes;
    p
}

#[cfg(test)]
mod tests {
    use super::step_up_to_edge;

    /// A feasibility that accepts final times from `edge` on, counting its calls.
    fn from(edge: f64, calls: &mut usize) -> impl FnMut(f64, Option<f64>) -> Option<bool> + '_ {
        move |tf, _| {
            *calls += 1;
            Some(tf >= edge)
        }
    }

    #[test]
    fn the_steps_up_end_on_an_accepted_final_time_one_halved_step_above_the_edge() {
        let mut calls = 0;
        // Edge 12.3 above a check at 10: steps to 10.8, 11.664, 12.597 (accepted), then three
        // halvings of [11.664, 12.597].
        let tf = step_up_to_edge(&mut from(12.3, &mut calls), 10.0, 100.0, 0.08, 6, 3).unwrap();
        let last_step = 10.0 * 1.08f64.powi(3) - 10.0 * 1.08f64.powi(2);
        assert!(tf >= 12.3 && tf - 12.3 <= last_step / 8.0 + 1e-12, "{tf}");
        assert_eq!(calls, 1 + 3 + 3);
    }

    /// The final time each call names for after a refusal is the one asked next when the call
    /// was refused (the speculation's solve), to the bit; none where a refusal ends the search.
    #[test]
    fn each_call_names_the_final_time_a_refusal_asks_next() {
        for (edge, hi, steps) in [(12.3, 100.0, 6), (20.0, 100.0, 6), (10.9, 11.0, 6)] {
            let mut calls: Vec<(f64, Option<f64>, bool)> = Vec::new();
            let mut feasible = |tf: f64, next: Option<f64>| {
                calls.push((tf, next, tf >= edge));
                Some(tf >= edge)
            };
            step_up_to_edge(&mut feasible, 10.0, hi, 0.08, steps, 3);
            for pair in calls.windows(2) {
                let ((_, next, accepted), (asked, _, _)) = (pair[0], pair[1]);
                if !accepted {
                    assert_eq!(next.map(f64::to_bits), Some(asked.to_bits()), "{calls:?}");
                }
            }
            let &(_, next, accepted) = calls.last().expect("a call");
            if !accepted {
                assert_eq!(next, None, "the last refusal ended the search: {calls:?}");
            }
        }
    }

    #[test]
    fn an_accepted_check_or_an_edge_out_of_reach_moves_nothing() {
        let mut calls = 0;
        assert_eq!(
            step_up_to_edge(&mut from(9.0, &mut calls), 10.0, 100.0, 0.08, 6, 3),
            None
        );
        assert_eq!(calls, 1);
        // Six steps of 8 % reach 15.87: an edge at 20 is not found, nor past `hi`.
        assert_eq!(
            step_up_to_edge(&mut from(20.0, &mut 0), 10.0, 100.0, 0.08, 6, 3),
            None
        );
        assert_eq!(
            step_up_to_edge(&mut from(12.0, &mut 0), 10.0, 11.0, 0.08, 6, 3),
            None
        );
        // At `hi` itself it is accepted.
        let tf = step_up_to_edge(&mut from(10.9, &mut 0), 10.0, 11.0, 0.08, 6, 0);
        assert_eq!(tf, Some(11.0));
    }

    #[test]
    fn a_passed_deadline_stops_the_steps() {
        let mut left = 2;
        let mut feasible = |tf: f64, _: Option<f64>| {
            if left == 0 {
                return None;
            }
            left -= 1;
            Some(tf >= 12.3)
        };
        assert_eq!(
            step_up_to_edge(&mut feasible, 10.0, 100.0, 0.08, 6, 3),
            None
        );
    }
}
