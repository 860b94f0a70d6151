//! A short re-plan's first final time from a coarse grid's feasible edge.
//!
//! A re-plan whose vehicle fell behind its plan has a time to go short of every feasible final
//! time, so its first reduced solve there is certified infeasible and the first try fails.
//! The same landing problem on a grid of a few nodes (`tpdg.coarse_edge_nodes`) is a much
//! smaller SOCP, and its feasible final times start a fraction of a per cent to a few per cent
//! above the project grid's: fewer nodes mean fewer thrust switches, a smaller set of
//! trajectories (`cargo run --release --example coarse_edge -- 31337 300`: on 123 re-plans
//! under 25 s, the 8-node edge lay 0.10 to 20.9 % above the 50-node one, never below). So when
//! the coarse problem is infeasible at the first final time, a few coarse solves stepping up
//! find a final time the full problem is feasible at, and the first reduced solve goes there.
//! Nothing here is trusted: the reduced solve and the guard still decide, and a coarse verdict
//! never enters the correction's floors.

use std::time::Instant;

use super::{Run, ms};
use crate::problem::Problem;
use crate::solve::fixed::{FixedOutcome, solve_fixed_tf_kept};

impl Run<'_> {
    /// A final time to try first instead of `first` (a short re-plan's first candidate), when
    /// the coarse grid says `first` is too short: the shortest coarse-feasible final time found
    /// by steps of `tpdg.coarse_edge_step_rel` up from `first` (at most `hi`), narrowed by
    /// `tpdg.coarse_edge_bisections` halvings. `None` when the coarse grid is off, feasible at
    /// `first`, or feasible nowhere it looked. Its solves count in the answer's solves and
    /// its time in the first reduced solve's phase.
    pub(super) fn coarse_first_tf(&mut self, first: f64, hi: f64) -> Option<f64> {
        let cfg = &self.problem.config.tpdg;
        let nodes = cfg.coarse_edge_nodes;
        if nodes == 0 {
            return None;
        }
        let (step, halvings) = (cfg.coarse_edge_step_rel, cfg.coarse_edge_bisections);
        let steps = cfg.coarse_edge_max_steps;
        let cfg_margin = cfg.coarse_edge_margin_rel;
        let t = Instant::now();
        let coarse = coarse_problem(self.problem, nodes);
        let solver = coarse.config.reduced_solver();
        let limit = self.time_limit();
        let mut feasible = |tf: f64| {
            self.solves += 1;
            matches!(
                solve_fixed_tf_kept(&coarse, tf, None, &solver, limit),
                FixedOutcome::Optimal(_)
            )
        };
        let mut found = None;
        let check = first * (1.0 + cfg_margin);
        if !feasible(check) {
            let mut below = check;
            for _ in 0..steps {
                let tf = (below * (1.0 + step)).min(hi);
                if tf <= below {
                    break;
                }
                if feasible(tf) {
                    let mut above = tf;
                    for _ in 0..halvings {
                        let mid = 0.5 * (below + above);
                        if feasible(mid) {
                            above = mid;
                        } else {
                            below = mid;
                        }
                    }
                    found = Some(above);
                    break;
                }
                below = tf;
            }
        }
        self.timings.reduced_solve += ms(t);
        found
    }
}

/// `problem` on a grid of `nodes` nodes (the same vehicle, state, mass and constraints).
fn coarse_problem(problem: &Problem, nodes: usize) -> Problem {
    let mut p = problem.clone();
    p.n = nodes;
    p.config.discretisation.nodes = nodes;
    p
}
