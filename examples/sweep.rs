//! Search cost across the parameter box: `cargo run --release --example sweep -- COUNT SEED`.
//! Draws theta with the paper's sampler (three box widths mixed, `ThetaSampler::paper`), runs the
//! full free-tf search on each and prints outcome counts, mean solves and mean time.

use std::time::Instant;

use tpdg::dataset::ThetaSampler;
use tpdg::solve::{SearchOutcome, solve_free_tf};
use tpdg::{Config, Problem};

fn main() {
    let mut args = std::env::args().skip(1);
    let count: usize = args.next().map_or(100, |s| s.parse().expect("COUNT"));
    let seed: u64 = args.next().map_or(7, |s| s.parse().expect("SEED"));
    let cfg = Config::default();
    let sampler = ThetaSampler::paper(seed);
    let mut stats = [(0usize, 0usize, 0.0f64); 3]; // optimal, infeasible, failed
    let mut max_gap: f64 = 0.0;
    let mut suboptimal = 0;
    for i in 0..count as u64 {
        let theta = sampler.draw(i);
        let p = Problem::new(
            &cfg,
            &theta.validate(&cfg.limits).expect("box theta is valid"),
        );
        let t = Instant::now();
        let res = solve_free_tf(&p, None);
        let ms = t.elapsed().as_secs_f64() * 1e3;
        let slot = match &res.outcome {
            SearchOutcome::Optimal {
                solution,
                fuel_bound_kg,
                ..
            } => {
                max_gap = max_gap.max(solution.relaxation_gap);
                if solution.fuel_kg > fuel_bound_kg + 1e-9 {
                    suboptimal += 1;
                }
                0
            }
            SearchOutcome::Infeasible { .. } => 1,
            SearchOutcome::Failed { reason } | SearchOutcome::Deadline { reason } => {
                eprintln!("failed: {theta:?}: {reason}");
                2
            }
        };
        stats[slot].0 += 1;
        stats[slot].1 += res.solves;
        stats[slot].2 += ms;
    }
    for (name, (n, solves, ms)) in ["optimal", "infeasible", "failed"].iter().zip(stats) {
        let d = n.max(1) as f64;
        println!(
            "{name:10} {n:6}  mean solves {:5.1}  mean time {:6.1} ms",
            solves as f64 / d,
            ms / d
        );
    }
    println!(
        "returned relaxation gap max {max_gap:.2e}; answers above the relaxation bound: {suboptimal}"
    );
}
