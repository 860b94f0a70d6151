//! Where a short re-plan's tf* sits: `cargo run --release --example tf_edge -- SEED COUNT`.
//!
//! For every feasible in-flight re-plan with tf* under 25 s among the first COUNT flight draws
//! of SEED, prints tf* (the full search), the shortest feasible final time (bisection on the
//! full problem's feasibility, 14 halvings), the previous plan's time to go and the model's tf
//! (each relative to tf*), and the fuel 2 % and 5 % past tf*. Near touchdown tf* is the
//! shortest feasible tf to 0.1 % on most states, so a first final time a fraction short is
//! infeasible: what `tpdg.previous_plan_tf_rel` and the correction's failed-tf floor rest on.

use tpdg::Config;
use tpdg::dataset::{Distribution, Drawer};
use tpdg::predict::OnnxPredictor;
use tpdg::solve::{FixedOutcome, StrategyPredictor, solve_fixed_tf_kept};

mod common;

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let seed: u64 = a.first().map_or(777001, |s| s.parse().expect("SEED"));
    let count: u64 = a.get(1).map_or(400, |s| s.parse().expect("COUNT"));
    let cfg = Config::default();
    let onnx = OnnxPredictor::embedded(&cfg).expect("shipped models");
    let drawer = Drawer::new(Distribution::Flight, seed, &cfg);
    let (mut n, mut at_edge) = (0, 0);
    for (i, _, p, hint, solution) in common::short_replans(&drawer, &cfg, count, 25.0) {
        let ts = solution.tf_s;
        let Ok(Some(pred)) = onnx.predict(&p) else {
            continue;
        };
        let solver = p.config.reduced_solver();
        let solve = |tf: f64| match solve_fixed_tf_kept(&p, tf, None, &solver, 1.0) {
            FixedOutcome::Optimal(s) => Some(s.fuel_kg),
            _ => None,
        };
        let hi = common::shortest_feasible(&p, p.tf_bounds().0, ts, 14);
        let rel = |t: f64| 100.0 * (t - ts) / ts;
        let f0 = solution.fuel_kg;
        let more = |x: f64| solve(x * ts).map_or(f64::NAN, |f| 100.0 * (f - f0) / f0);
        n += 1;
        at_edge += usize::from(rel(hi) > -0.1);
        println!(
            "draw {i:4} tf* {ts:6.2} s  shortest {:+6.2} %  time to go {:+7.2} %  model {:+7.2} %  \
             fuel at 1.02 tf* {:+.3} %, 1.05 tf* {:+.3} %",
            rel(hi),
            rel(hint),
            rel(pred.tf_s),
            more(1.02),
            more(1.05)
        );
    }
    println!(
        "{at_edge} of {n} re-plans under 25 s to go have tf* within 0.1 % of the shortest feasible tf"
    );
}
