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

use std::time::Instant;

use super::{Run, ms};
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
        let coarse = coarse_problem(self.problem, nodes);
        let solver = coarse.config.reduced_solver();
        let (limit, deadline) = (self.time_limit(), self.deadline);
        let mut solves = 0;
        let mut feasible = |tf: f64| {
            if deadline.is_some_and(|d| Instant::now() >= d) {
                return None;
            }
            solves += 1;
            Some(matches!(
                solve_fixed_tf_kept(&coarse, tf, None, &solver, limit),
                FixedOutcome::Optimal(_)
            ))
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
/// accepts `check`, accepts none of the steps, or answers `None` (the deadline passed).
fn step_up_to_edge(
    feasible: &mut impl FnMut(f64) -> Option<bool>,
    check: f64,
    hi: f64,
    step: f64,
    steps: usize,
    halvings: usize,
) -> Option<f64> {
    if feasible(check)? {
        return None;
    }
    let mut below = check;
    for _ in 0..steps {
        let tf = (below * (1.0 + step)).min(hi);
        if tf <= below {
            return None;
        }
        if feasible(tf)? {
            let mut above = tf;
            for _ in 0..halvings {
                let mid = 0.5 * (below + above);
                match feasible(mid) {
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
    fn from(edge: f64, calls: &mut usize) -> impl FnMut(f64) -> Option<bool> + '_ {
        move |tf| {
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
        let mut feasible = |tf: f64| {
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
