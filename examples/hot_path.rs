//! The T-PDG answer alone, repeated, for profiling and per-phase timing:
//! `cargo run --release --example hot_path -- DIST SEED COUNT [REPEAT]` (DIST paper, box or
//! flight). A first pass keeps the draws the pipeline answers on its fast path (reduced or
//! repaired; no full search, no divert); then REPEAT passes time only `solve_tpdg` on them and
//! print the per-phase medians, the solves per answer and the answers per second on one core.
//! `HOT_PATH_ONLY=I,J,..` keeps only those draws (the slow ones `examples/tf_gap.rs` lists).
//! Run it under `perf record -g` to see where the hot path spends its time (BENCHMARKS.md,
//! "Profile").

use std::time::Instant;

use tpdg::Config;
use tpdg::dataset::{Distribution, Drawer};
use tpdg::predict::OnnxPredictor;
use tpdg::solve::solve_tpdg;

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let dist: Distribution =
        clap::ValueEnum::from_str(a.first().map_or("flight", String::as_str), true)
            .expect("DIST: paper, box or flight");
    let seed: u64 = a.get(1).map_or(777, |s| s.parse().expect("SEED"));
    let count: u64 = a.get(2).map_or(100, |s| s.parse().expect("COUNT"));
    let repeat: usize = a.get(3).map_or(3, |s| s.parse().expect("REPEAT"));
    let path = std::env::var("HOT_PATH_CONFIG").ok();
    let cfg = Config::load_layered(path.as_deref().map(std::path::Path::new)).expect("config");
    let onnx = OnnxPredictor::embedded(&cfg).expect("shipped models");
    let drawer = Drawer::new(dist, seed, &cfg);
    // `HOT_PATH_ONLY=I,J,..` keeps only those draws (e.g. the slow ones `tf_gap` lists).
    let only: Option<Vec<u64>> = std::env::var("HOT_PATH_ONLY").ok().map(|o| {
        o.split(',')
            .map(|i| i.trim().parse().expect("HOT_PATH_ONLY: draw indices"))
            .collect()
    });
    let problems: Vec<_> = (0..count)
        .filter(|i| only.as_ref().is_none_or(|o| o.contains(i)))
        .filter_map(|i| drawer.draw(i).problem(&cfg))
        .filter(|p| {
            let r = solve_tpdg(p, &onnx, None);
            matches!(r.path.as_str(), "reduced" | "repaired")
        })
        .collect();
    println!("{} fast-path draws of {count}", problems.len());
    let mut phases: [Vec<f64>; 5] = Default::default();
    let mut solves = Vec::new();
    let t = Instant::now();
    for _ in 0..repeat {
        for p in &problems {
            let r = solve_tpdg(p, &onnx, None);
            let tm = &r.timings_ms;
            for (v, x) in phases.iter_mut().zip([
                tm.predict,
                tm.reduced_solve + tm.repair,
                tm.refine,
                tm.guard,
                tm.total,
            ]) {
                v.push(x);
            }
            solves.push(r.solves as f64);
        }
    }
    let wall = t.elapsed().as_secs_f64();
    let q = |v: &mut Vec<f64>, f: f64| {
        v.sort_by(f64::total_cmp);
        v[((v.len() - 1) as f64 * f).round() as usize]
    };
    for (name, v) in ["predict", "reduced+repair", "correction", "guard", "total"]
        .iter()
        .zip(phases.iter_mut())
    {
        println!(
            "{name:15} p50 {:8.3} ms  p90 {:8.3} ms  p99 {:8.3} ms",
            q(v, 0.5),
            q(v, 0.9),
            q(v, 0.99)
        );
    }
    let mean_solves = solves.iter().sum::<f64>() / solves.len() as f64;
    println!(
        "solves per answer mean {mean_solves:.2}, median {}; {:.1} answers/s on one thread",
        q(&mut solves, 0.5),
        solves.len() as f64 / wall
    );
}
