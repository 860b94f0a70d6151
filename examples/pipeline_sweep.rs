//! T-PDG pipeline under corrupted strategies, with and without tf refinement:
//! `cargo run --release --example pipeline_sweep -- COUNT SEED [MAX_SHIFT] [FLIPS,...] [DILATE]`.
//!
//! For COUNT feasible draws of the paper's sampler, the oracle strategy (from the full search)
//! is corrupted by flipping 0, 1, 5, 20 and 100 bits (or FLIPS) and shifting tf by a
//! deterministic amount in -MAX_SHIFT .. +MAX_SHIFT (default 0.10); prints how often each path was taken, the fuel gap to the full optimum
//! and the mean pipeline time per case, refinement off and on.

use std::collections::BTreeMap;
use std::time::Instant;

use tpdg::dataset::ThetaSampler;
use tpdg::predict::{FixedPredictor, PerturbPredictor, Strategy};
use tpdg::solve::{SearchOutcome, Status, solve_free_tf, solve_tpdg};
use tpdg::{Config, Problem};

fn main() {
    let mut args = std::env::args().skip(1);
    let count: usize = args.next().map_or(50, |s| s.parse().expect("COUNT"));
    let seed: u64 = args.next().map_or(47, |s| s.parse().expect("SEED"));
    let max_shift: f64 = args.next().map_or(0.10, |s| s.parse().expect("MAX_SHIFT"));
    let flip_levels: Vec<usize> = args.next().map_or(vec![0, 1, 5, 20, 100], |s| {
        s.split(',').map(|x| x.parse().expect("FLIPS")).collect()
    });
    let sampler = ThetaSampler::paper(seed);
    let dilate: usize = args.next().map_or(0, |s| s.parse().expect("DILATE"));
    let mut base = Config::default();
    base.tpdg.dilate_nodes = dilate;
    let mut cases = Vec::new();
    let mut full_ms = 0.0;
    let mut i = 0;
    while cases.len() < count {
        let theta = sampler.draw(i);
        i += 1;
        let p = Problem::new(&base, &theta.validate(&base.limits).expect("valid"));
        let t = Instant::now();
        if let SearchOutcome::Optimal { solution, .. } = solve_free_tf(&p, None).outcome {
            full_ms += t.elapsed().as_secs_f64() * 1e3;
            let s = Strategy::of_solution(&p, &solution);
            cases.push((theta, solution.fuel_kg, s));
        }
    }
    println!(
        "{count} feasible cases; full search mean {:.1} ms",
        full_ms / count as f64
    );
    for refine in [false, true] {
        let mut cfg = base.clone();
        cfg.tpdg.refine = refine;
        println!("\nrefine = {refine}");
        for &flips in &flip_levels {
            let mut paths = BTreeMap::<String, usize>::new();
            let (mut gaps, mut total_ms, mut solves) = (Vec::new(), 0.0, 0);
            for (ci, (theta, fuel, s)) in cases.iter().enumerate() {
                let p = Problem::new(&cfg, &theta.validate(&cfg.limits).expect("valid"));
                let shift = max_shift * (-1.0 + 2.0 * ((ci * 37) % 101) as f64 / 100.0);
                let pred = PerturbPredictor {
                    inner: FixedPredictor(s.clone()),
                    flips,
                    tf_shift_rel: shift,
                    seed: ci as u64,
                };
                let r = solve_tpdg(&p, &pred, None);
                *paths.entry(r.path.as_str().to_string()).or_default() += 1;
                total_ms += r.timings_ms.total;
                solves += r.solves;
                if r.status == Status::Optimal {
                    gaps.push((r.solution.as_ref().expect("optimal").fuel_kg - fuel) / fuel);
                }
            }
            gaps.sort_by(f64::total_cmp);
            let n = cases.len() as f64;
            println!(
                "  {flips:3} flips: paths {paths:?}; fuel gap median {:.3} % max {:.3} %; mean {:.2} ms, {:.2} solves",
                100.0 * gaps[gaps.len() / 2],
                100.0 * gaps.last().copied().unwrap_or(f64::NAN),
                total_ms / n,
                solves as f64 / n
            );
        }
    }
}
