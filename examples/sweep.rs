//! Search cost across the parameter box: `cargo run --release --example sweep -- COUNT SEED`.
//! Draws theta uniformly in the paper's three box widths (mixed) around the nominal, runs the
//! full free-tf search on each and prints outcome counts, mean solves and mean time.

use std::time::Instant;

use rand::{Rng, SeedableRng};
use tpdg::solve::{SearchOutcome, solve_free_tf};
use tpdg::{Config, Problem, Theta};

fn main() {
    let mut args = std::env::args().skip(1);
    let count: usize = args.next().map_or(100, |s| s.parse().expect("COUNT"));
    let seed: u64 = args.next().map_or(7, |s| s.parse().expect("SEED"));
    let cfg = Config::default();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let boxes = [
        (20.0, 500.0, 200.0),
        (20.0, 1000.0, 100.0),
        (10.0, 100.0, 10.0),
    ];
    let mut stats = [(0usize, 0usize, 0.0f64); 3]; // optimal, infeasible, failed
    let mut max_gap: f64 = 0.0;
    let mut suboptimal = 0;
    for i in 0..count {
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
            SearchOutcome::Failed { reason } => {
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
