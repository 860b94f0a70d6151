//! Re-plans from a young plan whose time to go is off tf* by a set fraction, answered with the
//! shipped config and with the correction's probe keys at their earlier values (fixed 0.5 %
//! steps below a verified time to go, bisection toward a failed one):
//! `cargo run --release --example young_replans -- SEED COUNT TTG_REL TF_MIN TF_MAX`.
//!
//! Among the first COUNT flight draws of SEED with tf* (the full search's) in [TF_MIN, TF_MAX]
//! s, each re-plan's previous plan is replaced by one flown for 2 s whose time to go is
//! (1 + TTG_REL) tf*: the closed loop's re-plans (`tpdg sim`, plans seconds old), whose errors
//! the flight draws' older plans do not show. Prints each draw's path, solves and fuel gap both
//! ways, then the solve totals. `TTG_REL` 0.08 over 25..200 s measures
//! `tpdg.probe_step_growth`; -0.0003 over 3..20 s measures `tpdg.probe_floor_frac` and
//! `tpdg.probe_floor_min_gain_rel` (BENCHMARKS.md, "Growing steps below a long re-plan's time
//! to go").

use tpdg::Config;
use tpdg::dataset::{Distribution, Drawer};
use tpdg::predict::OnnxPredictor;
use tpdg::solve::{SearchOutcome, solve_free_tf, solve_tpdg};

fn main() {
    let usage = "young_replans SEED COUNT TTG_REL TF_MIN TF_MAX";
    let a: Vec<f64> = std::env::args()
        .skip(1)
        .map(|s| s.parse().expect(usage))
        .collect();
    let [seed, count, rel, tf_min, tf_max] = a[..] else {
        panic!("usage: {usage}");
    };
    let shipped = Config::default();
    let onnx = OnnxPredictor::embedded(&shipped).expect("shipped models");
    let drawer = Drawer::new(Distribution::Flight, seed as u64, &shipped);
    let mut earlier = shipped.clone();
    earlier.tpdg.probe_step_growth = 1.0;
    earlier.tpdg.probe_floor_frac = 0.5;
    earlier.tpdg.probe_floor_min_gain_rel = shipped.tpdg.tf_correction_min_gain_rel;
    let (mut draws, mut solves_shipped, mut solves_earlier) = (0, 0, 0);
    for i in 0..count as u64 {
        let draw = drawer.draw(i);
        let Some(p) = draw.problem(&shipped) else {
            continue;
        };
        if p.tf_hint_s.is_none() {
            continue;
        }
        let SearchOutcome::Optimal { solution, .. } = solve_free_tf(&p, None).outcome else {
            continue;
        };
        let tf = solution.tf_s;
        if !(tf_min..=tf_max).contains(&tf) {
            continue;
        }
        let mut line = format!("draw {i:4} tf* {tf:7.3} s");
        for (name, cfg) in [("shipped", &shipped), ("earlier", &earlier)] {
            let mut q = draw.problem(cfg).expect("valid draw");
            q.tf_hint_s = Some(tf * (1.0 + rel));
            q.plan_age_s = Some(2.0);
            let r = solve_tpdg(&q, &onnx, None);
            let gap = r.solution.as_ref().map_or(f64::NAN, |s| {
                100.0 * (s.fuel_kg - solution.fuel_kg) / solution.fuel_kg
            });
            line += &format!(
                "  {name}: {:8} solves {:2} gap {gap:.4} %",
                format!("{:?}", r.path),
                r.solves
            );
            if name == "shipped" {
                solves_shipped += r.solves;
            } else {
                solves_earlier += r.solves;
            }
        }
        draws += 1;
        println!("{line}");
    }
    println!("{draws} draws: solves shipped {solves_shipped}, earlier {solves_earlier}");
}
