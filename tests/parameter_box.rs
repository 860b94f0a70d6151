//! Robustness across the paper's parameter box: the scaled assembly and the search never
//! fail, every answer passes the full-problem checker, and the relaxation's bound is honest.

use tpdg::dataset::ThetaSampler;
use tpdg::solve::{SearchOutcome, solve_free_tf};
use tpdg::{Config, Problem};

#[test]
fn searches_across_the_box_never_fail() {
    let cfg = Config::default();
    let sampler = ThetaSampler::paper(2026);
    let (mut optimal, mut infeasible) = (0, 0);
    for i in 0..60 {
        let theta = sampler.draw(i);
        let p = Problem::new(&cfg, &theta.validate(&cfg.limits).expect("box is valid"));
        let res = solve_free_tf(&p, None);
        match res.outcome {
            SearchOutcome::Optimal {
                solution,
                fuel_bound_kg,
                ..
            } => {
                optimal += 1;
                assert!(solution.guard.passed, "{theta:?}: {:?}", solution.guard);
                assert!(
                    solution.relaxation_gap <= 1e-6,
                    "{theta:?}: gap {}",
                    solution.relaxation_gap
                );
                // The bound is the relaxation's minimum: never above the returned fuel.
                assert!(fuel_bound_kg <= solution.fuel_kg + 1e-9);
                let (lo, hi) = p.tf_bounds();
                assert!(solution.tf_s >= lo && solution.tf_s <= hi);
                assert!(res.solves <= cfg.search.max_solves);
            }
            SearchOutcome::Infeasible { reason, .. } => {
                infeasible += 1;
                // The verdict rests on fuel probes certified infeasible and landing-error
                // probes (a landing some distance away, or none at that tf); a failed probe
                // would leave it uncertified, a feasible one would contradict it.
                assert!(
                    res.probes.iter().all(|p| match p.outcome {
                        "infeasible" | "no_landing" => true,
                        "landing" => p.miss_m.is_some(),
                        _ => false,
                    }),
                    "{reason}: {:?}",
                    res.probes
                );
            }
            SearchOutcome::Failed { reason } | SearchOutcome::Deadline { reason } => {
                panic!("{theta:?}: search failed: {reason}")
            }
        }
    }
    // About 85 % of draws are feasible (measured over 600 draws: 506).
    assert!(
        optimal >= 40 && infeasible >= 1,
        "optimal {optimal}, infeasible {infeasible}"
    );
}
