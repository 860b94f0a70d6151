//! Per-draw T-PDG answers against the full search:
//! `cargo run --release --example tf_gap -- SEED COUNT` (flight draws, or `TF_GAP_DIST=paper|box`;
//! `TF_GAP_CONFIG=FILE` layers a config over the defaults (its `[models] dir` loads those
//! models instead of the shipped ones), `TF_GAP_ONLY=I,J,..` runs only those
//! draws).
//!
//! One line per feasible draw: path, tf*, the previous plan's time to go and the model's tf
//! relative to tf*, the answer's tf, attempts, repair rounds, solves, fuel gap and time; then
//! the first-try rate and the gap quantiles. `tpdg eval` gives the same aggregate table; this
//! says which draws make its tail (how `tpdg.previous_plan_tf_rel` and the correction's
//! settings were chosen).

use tpdg::Config;
use tpdg::dataset::{Distribution, Drawer};
use tpdg::predict::OnnxPredictor;
use tpdg::solve::solve_tpdg;

mod common;

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let seed: u64 = a.first().map_or(2024, |s| s.parse().expect("SEED"));
    let count: u64 = a.get(1).map_or(300, |s| s.parse().expect("COUNT"));
    let path = std::env::var("TF_GAP_CONFIG").ok();
    let cfg = Config::load_layered(path.as_deref().map(std::path::Path::new)).expect("config");
    let only: Option<Vec<u64>> = std::env::var("TF_GAP_ONLY").ok().map(|o| {
        o.split(',')
            .map(|x| x.parse().expect("draw number"))
            .collect()
    });
    // `[models] dir` in TF_GAP_CONFIG compares another model set with the shipped one.
    let source = tpdg::predict::ModelSource::from_dir_setting(&cfg.models.dir);
    let onnx = OnnxPredictor::from_source(&source, &cfg).expect("models");
    let distribution = std::env::var("TF_GAP_DIST").map_or(Distribution::Flight, |d| {
        clap::ValueEnum::from_str(&d, true).expect("TF_GAP_DIST: paper, box or flight")
    });
    let drawer = Drawer::new(distribution, seed, &cfg);
    let (mut first, mut gaps, mut ms) = (0, Vec::new(), Vec::new());
    let indices = (0..count).filter(|i| only.as_ref().is_none_or(|o| o.contains(i)));
    for case in common::feasible_cases(&drawer, &cfg, &onnx, indices) {
        let (i, p, solution, pred) = (case.index, &case.problem, &case.solution, &case.predicted);
        let r = solve_tpdg(p, &onnx, None);
        let (Some(sol), Some(rep)) = (r.solution.as_ref(), r.pipeline.as_ref()) else {
            continue;
        };
        let ts = solution.tf_s;
        let rel = |t: f64| 100.0 * (t - ts) / ts;
        let gap = 100.0 * (sol.fuel_kg - solution.fuel_kg) / solution.fuel_kg;
        first += usize::from(r.path.as_str() == "reduced");
        gaps.push(gap);
        ms.push(r.timings_ms.total);
        println!(
            "draw {i:4} {:9} tf* {ts:6.2} s  time to go {:+7.2} %  model {:+7.2} %  answer {:+7.3} %  \
             attempts {} repairs {} solves {:2}  gap {gap:.4} %  {:.1} ms",
            r.path.as_str(),
            p.tf_hint_s.map_or(f64::NAN, rel),
            rel(pred.tf_s),
            rel(sol.tf_s),
            rep.tf_attempts,
            rep.repair_rounds,
            r.solves,
            r.timings_ms.total
        );
    }
    if gaps.is_empty() {
        return;
    }
    gaps.sort_by(f64::total_cmp);
    ms.sort_by(f64::total_cmp);
    let q = |v: &[f64], f: f64| v[((v.len() - 1) as f64 * f).round() as usize];
    println!(
        "{} answered, first try {:.2} %; fuel gap p50 {:.4} p90 {:.4} p99 {:.4} max {:.4} %; \
         total ms p50 {:.1} p90 {:.1} p99 {:.1}",
        gaps.len(),
        100.0 * first as f64 / gaps.len() as f64,
        q(&gaps, 0.5),
        q(&gaps, 0.9),
        q(&gaps, 0.99),
        q(&gaps, 1.0),
        q(&ms, 0.5),
        q(&ms, 0.9),
        q(&ms, 0.99)
    );
}
