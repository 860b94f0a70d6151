//! Robustness across the paper's parameter box: the scaled assembly and the search never
//! fail, every answer passes the full-problem checker, and the relaxation's bound is honest.

use rand::{Rng, SeedableRng};
use tpdg::solve::{SearchOutcome, solve_free_tf};
use tpdg::{Config, Problem, Theta};

#[test]
fn searches_across_the_box_never_fail() {
    let cfg = Config::default();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2026);
    // The three box widths of problem.md (full widths: deg / m / m/s), mixed.
    let boxes = [
        (20.0, 500.0, 200.0),
        (20.0, 1000.0, 100.0),
        (10.0, 100.0, 10.0),
    ];
    let (mut optimal, mut infeasible) = (0, 0);
    for i in 0..60 {
        let (wa, wr, wv) = boxes[i % 3];
        let nom = Theta::nominal();
        let mut draw = |c: f64, w: f64| c + w * (rng.random::<f64>() - 0.5);
        let theta = Theta {
            engine_angle_deg: draw(10.0, wa),
            glideslope_deg: draw(80.0, wa).min(90.0),
            pointing_deg: draw(60.0, wa),
            r0: nom.r0.iter().map(|&c| draw(c, wr)).collect(),
            v0: nom.v0.iter().map(|&c| draw(c, wv)).collect(),
        };
        let p = Problem::new(&cfg, &theta.validate(&cfg.limits).expect("box is valid"));
        let res = solve_free_tf(&p, None);
        match res.outcome {
            SearchOutcome::Optimal {
                solution,
                fuel_bound_kg,
                ..
            } => {
                optimal += 1;
                assert!(solution.check.passed, "{theta:?}: {:?}", solution.check);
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
            SearchOutcome::Infeasible { reason } => {
                infeasible += 1;
                assert!(
                    res.probes.iter().all(|p| p.outcome == "infeasible"),
                    "{reason}"
                );
            }
            SearchOutcome::Failed { reason } => panic!("{theta:?}: search failed: {reason}"),
        }
    }
    // About 85 % of draws are feasible (measured over 600 draws: 506).
    assert!(
        optimal >= 40 && infeasible >= 1,
        "optimal {optimal}, infeasible {infeasible}"
    );
}
