//! What reusing a Clarabel solver within a request saves (`tpdg::solve::reuse`):
//! `cargo run --release --example solver_reuse -- COUNT`. For COUNT flight draws (seed 777),
//! the reduced problem the pipeline would solve first (the model's strategy, the pipeline's
//! keep sets, at the time to go or the model's tf) is solved at tf, then at 0.995, 0.99 and
//! 1.01 x tf: each second solve once with a new solver (outside a reuse scope) and once reusing
//! the first solve's (inside one). Prints the medians of the second solves' times, how many
//! took the same iterations and the largest relative fuel difference between the two (0: the
//! reduced solves skip equilibration, so a reused solve is a new one's bit for bit).

use std::time::Instant;

use tpdg::Config;
use tpdg::dataset::{Distribution, Drawer};
use tpdg::solve::pipeline::{keep_configured_families, keep_mask};
use tpdg::solve::{FixedOutcome, StrategyPredictor, reuse, solve_fixed_tf_kept};

fn main() {
    let count: u64 = std::env::args()
        .nth(1)
        .map_or(40, |s| s.parse().expect("COUNT"));
    let cfg = Config::default();
    let onnx = tpdg::predict::OnnxPredictor::embedded(&cfg).expect("shipped models");
    let drawer = Drawer::new(Distribution::Flight, 777, &cfg);
    let reduced = cfg.reduced_solver();
    let (mut fresh, mut reused, mut it, mut diff) = (vec![], vec![], vec![], 0.0_f64);
    for i in 0..count {
        let Some(p) = drawer.draw(i).problem(&cfg) else {
            continue;
        };
        let Ok(Some(s)) = onnx.predict(&p) else {
            continue;
        };
        let cat = p.catalogue();
        let mut keep = keep_mask(&cat, &s, cfg.tpdg.dilate_nodes);
        let tf = p.tf_hint_s.unwrap_or(s.tf_s);
        keep_configured_families(&p, &cat, tf, &mut keep);
        let solve = |t: f64| solve_fixed_tf_kept(&p, t, Some(&keep[..]), &reduced, 10.0);
        for f in [0.995, 0.99, 1.01] {
            let t0 = Instant::now();
            let a = solve(tf * f);
            let t1 = Instant::now();
            let (b, t2, t3) = reuse::scoped(|| {
                solve(tf);
                let t2 = Instant::now();
                let b = solve(tf * f);
                (b, t2, Instant::now())
            });
            let (FixedOutcome::Optimal(a), FixedOutcome::Optimal(b)) = (a, b) else {
                continue;
            };
            fresh.push((t1 - t0).as_secs_f64() * 1e3);
            reused.push((t3 - t2).as_secs_f64() * 1e3);
            it.push((a.iterations, b.iterations));
            diff = diff.max(((a.fuel_kg - b.fuel_kg) / a.fuel_kg).abs());
        }
    }
    let med = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let same = it.iter().filter(|(a, b)| a == b).count();
    println!(
        "reduced problems ({} solves): new solver {:.2} ms, reused {:.2} ms (median); same iterations on {same}; largest relative fuel difference {diff:.1e}",
        fresh.len(),
        med(&mut fresh),
        med(&mut reused),
    );
}
