//! Why a first try fails: `cargo run --release --example first_try -- DISTRIBUTION SEED COUNT`.
//!
//! For every feasible draw among the first COUNT of DISTRIBUTION (paper, box, flight) with
//! SEED, the first reduced solve of the pipeline (the shipped models' strategy, dilated by
//! `tpdg.dilate_nodes`, at the predicted tf; no family kept whole) is run under variants: at the
//! full search's tf* (or a fraction off it) instead, with whole constraint families kept, at a
//! tf biased upward, and the full problem at the predicted tf (what no strategy can beat there).
//! Prints per variant how often the first solve passes the guard and why it fails otherwise
//! (certified infeasible / no verdict / dropped constraints violated, by family / the checker
//! alone), split by first plans and time to go of re-plans; then each variant's solve time and
//! the tf model's relative error per split. This is what `tpdg.replan_keep` rests on.

use std::collections::BTreeMap;

use tpdg::dataset::{Distribution, Drawer};
use tpdg::predict::OnnxPredictor;
use tpdg::problem::Family;
use tpdg::solve::{FixedOutcome, Strategy, keep_mask, solve_fixed_tf_kept};
use tpdg::{Config, Problem};

mod common;

/// The outcome of one first reduced solve, in words.
fn first_solve(
    p: &Problem,
    strategy: &Strategy,
    tf: f64,
    dilate: usize,
    all: &[Family],
) -> (String, f64) {
    let cat = p.catalogue();
    let mut keep = keep_mask(&cat, strategy, dilate);
    for &f in all {
        for (i, _) in cat.family_entries(f) {
            keep[i] = true;
        }
    }
    let solver = p.config.reduced_solver();
    let (lo, hi) = p.tf_bounds();
    let t = std::time::Instant::now();
    let out = solve_fixed_tf_kept(p, tf.clamp(lo, hi), Some(&keep), &solver, 1.0);
    let ms = t.elapsed().as_secs_f64() * 1e3;
    let tag = match out {
        FixedOutcome::Optimal(sol) => {
            let tol = p.config.tpdg.guard_slack_tol;
            let mut fams: Vec<&str> = sol
                .slacks
                .iter()
                .enumerate()
                .filter(|&(i, &s)| !keep[i] && s < -tol)
                .filter_map(|(i, _)| cat.entry(i).map(|e| e.family.name()))
                .collect();
            fams.sort_unstable();
            fams.dedup();
            match (fams.is_empty(), sol.guard.passed) {
                (true, true) => "pass".into(),
                (true, false) => "checker".into(),
                _ => format!("violated {}", fams.join("+")),
            }
        }
        FixedOutcome::Infeasible { .. } => "infeasible".into(),
        FixedOutcome::Failed { .. } => "failed".into(),
    };
    (tag, ms)
}

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let distribution = match a.first().map(String::as_str) {
        Some("paper") => Distribution::Paper,
        Some("box") => Distribution::Box,
        _ => Distribution::Flight,
    };
    let seed: u64 = a.get(1).map_or(777001, |s| s.parse().expect("SEED"));
    let count: u64 = a.get(2).map_or(100, |s| s.parse().expect("COUNT"));
    let cfg = Config::default();
    let onnx = OnnxPredictor::embedded(&cfg).expect("shipped models");
    let drawer = Drawer::new(distribution, seed, &cfg);
    let dilate = cfg.tpdg.dilate_nodes;
    let variants = [
        "predicted strategy at predicted tf",
        "pred strategy at tf*",
        "+thrust_lower",
        "+thrust_lower, tf x 1.01",
        "+thrust_lower, tf x 1.03",
        "+thrust_lower, pointing",
        "+thrust_lower/upper, pointing, glideslope",
        "full problem at pred tf",
        "full problem at pred tf x 1.03",
    ];
    // (variant, time-to-go bin) -> outcome -> count
    let mut table: BTreeMap<(usize, &str), BTreeMap<String, usize>> = BTreeMap::new();
    let mut times: BTreeMap<usize, Vec<f64>> = BTreeMap::new();
    let mut tf_err: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
    for case in common::feasible_cases(&drawer, &cfg, &onnx, 0..count) {
        let (draw, p, solution, pred) =
            (&case.draw, &case.problem, &case.solution, &case.predicted);
        let tf_star = solution.tf_s;
        let bin = match (draw.m0_kg.is_none(), tf_star) {
            (true, _) => "first plan",
            (false, t) if t < 10.0 => "re-plan tf*<10s",
            (false, t) if t < 25.0 => "re-plan tf* 10-25s",
            _ => "re-plan tf*>=25s",
        };
        tf_err
            .entry(bin)
            .or_default()
            .push((pred.tf_s - tf_star) / tf_star);
        use Family::{
            Glideslope, MassLower, MassUpper, Pointing, ThrustLower, ThrustUpper, Velocity,
        };
        let all = [
            Glideslope,
            MassLower,
            MassUpper,
            Pointing,
            ThrustLower,
            ThrustUpper,
            Velocity,
        ];
        let tf = pred.tf_s;
        let runs = [
            first_solve(p, pred, tf, dilate, &[]),
            first_solve(p, pred, tf_star, dilate, &[]),
            first_solve(p, pred, tf, dilate, &[ThrustLower]),
            first_solve(p, pred, tf * 1.01, dilate, &[ThrustLower]),
            first_solve(p, pred, tf * 1.03, dilate, &[ThrustLower]),
            first_solve(p, pred, tf, dilate, &[ThrustLower, Pointing]),
            first_solve(
                p,
                pred,
                tf,
                dilate,
                &[ThrustLower, ThrustUpper, Pointing, Glideslope],
            ),
            first_solve(p, pred, tf, dilate, &all),
            first_solve(p, pred, tf * 1.03, dilate, &all),
        ];
        for (v, (out, ms)) in runs.into_iter().enumerate() {
            times.entry(v).or_default().push(ms);
            for b in [bin, "all"] {
                *table
                    .entry((v, b))
                    .or_default()
                    .entry(out.clone())
                    .or_default() += 1;
            }
        }
    }
    for ((v, bin), outs) in &table {
        let n: usize = outs.values().sum();
        let pass = outs.get("pass").copied().unwrap_or(0);
        let mut rest: Vec<_> = outs.iter().filter(|(k, _)| *k != "pass").collect();
        rest.sort_by(|a, b| b.1.cmp(a.1));
        let rest: Vec<String> = rest.iter().map(|(k, c)| format!("{k} {c}")).collect();
        println!(
            "{:44} {:20} n {n:4}  pass {:6.2} %  | {}",
            variants[*v],
            bin,
            100.0 * pass as f64 / n as f64,
            rest.join(", ")
        );
    }
    for (v, t) in &mut times {
        t.sort_by(f64::total_cmp);
        println!(
            "{:44} solve ms p50 {:.2}  mean {:.2}",
            variants[*v],
            t[t.len() / 2],
            t.iter().sum::<f64>() / t.len() as f64
        );
    }
    for (bin, e) in &tf_err {
        let mut abs: Vec<f64> = e.iter().map(|x| x.abs()).collect();
        abs.sort_by(f64::total_cmp);
        println!(
            "tf error {bin:20} n {:4}  |rel| p50 {:.3} %  p90 {:.3} %  max {:.3} %",
            abs.len(),
            100.0 * abs[abs.len() / 2],
            100.0 * abs[abs.len() * 9 / 10],
            100.0 * abs[abs.len() - 1]
        );
    }
}
