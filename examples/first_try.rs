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
    use Family::{Glideslope, MassLower, MassUpper, Pointing, ThrustLower, ThrustUpper, Velocity};
    const ALL: [Family; 7] = [
        Glideslope,
        MassLower,
        MassUpper,
        Pointing,
        ThrustLower,
        ThrustUpper,
        Velocity,
    ];
    // (name, tf: 0 predicted / 1 tf* / 2 the previous plan's time to go (predicted for first
    // plans), tf factor, tight-probability threshold (None: the model's), dilation, families
    // kept whole (a `replan` flag adds `tpdg.replan_keep` and `tpdg.short_replan_keep` for
    // re-plans, as the pipeline does)).
    type V = (
        &'static str,
        u8,
        f64,
        Option<f32>,
        usize,
        &'static [Family],
        bool,
    );
    let variants: Vec<V> = vec![
        (
            "predicted strategy at predicted tf",
            0,
            1.0,
            None,
            dilate,
            &[],
            false,
        ),
        ("pred strategy at tf*", 1, 1.0, None, dilate, &[], false),
        ("+thrust_lower", 0, 1.0, None, dilate, &[ThrustLower], false),
        (
            "+thrust_lower, tf x 1.03",
            0,
            1.03,
            None,
            dilate,
            &[ThrustLower],
            false,
        ),
        ("+pointing", 0, 1.0, None, dilate, &[Pointing], false),
        (
            "+thrust_lower, pointing",
            0,
            1.0,
            None,
            dilate,
            &[ThrustLower, Pointing],
            false,
        ),
        ("tight prob > 0.2", 0, 1.0, Some(0.2), dilate, &[], false),
        ("tight prob > 0.05", 0, 1.0, Some(0.05), dilate, &[], false),
        ("dilate 2", 0, 1.0, None, 2, &[], false),
        ("dilate 3", 0, 1.0, None, 3, &[], false),
        (
            "pipeline (replan_keep) at time to go",
            2,
            1.0,
            None,
            dilate,
            &[],
            true,
        ),
        (
            "pipeline at time to go x 1.01",
            2,
            1.01,
            None,
            dilate,
            &[],
            true,
        ),
        (
            "pipeline at time to go x 1.03",
            2,
            1.03,
            None,
            dilate,
            &[],
            true,
        ),
        (
            "pipeline +thrust_upper at time to go",
            2,
            1.0,
            None,
            dilate,
            &[ThrustUpper],
            true,
        ),
        (
            "pipeline +glideslope at time to go",
            2,
            1.0,
            None,
            dilate,
            &[Glideslope],
            true,
        ),
        (
            "pipeline +velocity, mass at time to go",
            2,
            1.0,
            None,
            dilate,
            &[Velocity, MassLower, MassUpper],
            true,
        ),
        (
            "pipeline, prob > 0.05, at time to go",
            2,
            1.0,
            Some(0.05),
            dilate,
            &[],
            true,
        ),
        ("full problem at pred tf", 0, 1.0, None, dilate, &ALL, false),
        (
            "full problem at pred tf x 1.03",
            0,
            1.03,
            None,
            dilate,
            &ALL,
            false,
        ),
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
        let replan = p.m_wet < cfg.vehicle.wet_mass_kg;
        let runs: Vec<(String, f64)> = variants
            .iter()
            .map(|&(_, which, factor, thr, dil, fams, rk)| {
                let tf = match which {
                    0 => pred.tf_s,
                    1 => tf_star,
                    _ => p.tf_hint_s.unwrap_or(pred.tf_s),
                } * factor;
                let mut s = pred.clone();
                if let (Some(t), Some(prob)) = (thr, pred.probabilities.as_ref()) {
                    s.tight = prob.iter().map(|&q| q > t).collect();
                }
                let mut fams = fams.to_vec();
                let to_go = p.tf_hint_s.unwrap_or(pred.tf_s);
                if rk && replan {
                    let t = &cfg.tpdg;
                    fams.extend(Family::ORDER.into_iter().filter(|f| {
                        f.in_set(&t.replan_keep)
                            || (to_go < t.short_replan_s && f.in_set(&t.short_replan_keep))
                    }));
                }
                first_solve(p, &s, tf, dil, &fams)
            })
            .collect();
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
            variants[*v].0,
            bin,
            100.0 * pass as f64 / n as f64,
            rest.join(", ")
        );
    }
    for (v, t) in &mut times {
        t.sort_by(f64::total_cmp);
        println!(
            "{:44} solve ms p50 {:.2}  mean {:.2}",
            variants[*v].0,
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
