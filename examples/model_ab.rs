//! Two model sets inside real answers, side by side in time:
//! `cargo run --release --example model_ab -- DIR_A DIR_B [DIST SEED COUNT REPEAT]` (DIST paper,
//! box or flight; a directory `embedded` means the shipped models). Keeps the draws the
//! pipeline answers on its fast path with set A, then answers each one with A and with B in
//! turn (the order alternating), so both see the same machine minute and the caches a solve
//! leaves behind (this VM's speed swings by a third from one run to the next, which separate
//! runs cannot tell from a change); prints the prediction phase's and the whole answer's
//! quantiles for each set, the median of the per-draw prediction differences, and how many
//! draws took another path or number of solves with B.

use std::path::Path;
use std::time::Instant;

use tpdg::Config;
use tpdg::dataset::Drawer;
use tpdg::predict::OnnxPredictor;
use tpdg::solve::solve_tpdg;
use tpdg::summary::{Summary, percentile};

mod common;

fn load(dir: &str, cfg: &Config) -> OnnxPredictor {
    if dir == "embedded" {
        OnnxPredictor::embedded(cfg).expect("shipped models")
    } else {
        OnnxPredictor::load(Path::new(dir), cfg).expect("model set")
    }
}

fn main() {
    let usage = "model_ab DIR_A DIR_B [DIST SEED COUNT REPEAT]";
    let (a, dist, seed, count, repeat) = common::ab_args(usage, ("paper", 20261213));
    let cfg = Config::default();
    let sets = [load(&a[0], &cfg), load(&a[1], &cfg)];
    let drawer = Drawer::new(dist, seed, &cfg);
    let problems: Vec<_> = (0..count)
        .filter_map(|i| drawer.draw(i).problem(&cfg))
        .filter(|p| {
            let r = solve_tpdg(p, &sets[0], None);
            matches!(r.path.as_str(), "reduced" | "repaired")
        })
        .collect();
    println!("{} fast-path draws of {count}", problems.len());
    // [set] x [predict, total]
    let mut t: [[Vec<f64>; 2]; 2] = Default::default();
    let mut diff = Vec::new();
    let mut changed = 0;
    let start = Instant::now();
    for k in 0..repeat {
        for (i, p) in problems.iter().enumerate() {
            let order = if (i + k) % 2 == 0 { [0, 1] } else { [1, 0] };
            let mut pred = [0.0; 2];
            let mut what: [(String, usize); 2] = Default::default();
            for w in order {
                let r = solve_tpdg(p, &sets[w], None);
                t[w][0].push(r.timings_ms.predict);
                t[w][1].push(r.timings_ms.total);
                pred[w] = r.timings_ms.predict;
                what[w] = (r.path.as_str().to_string(), r.solves);
            }
            diff.push(pred[0] - pred[1]);
            if k == 0 && what[0] != what[1] {
                changed += 1;
            }
        }
    }
    for (w, name) in ["A", "B"].iter().enumerate() {
        let (pr, tot) = (Summary::of(&t[w][0]), Summary::of(&t[w][1]));
        println!(
            "{name} {:30} predict p50 / p90 / p99 {:.3} / {:.3} / {:.3} ms, answer p50 / p90 / p99 {:.3} / {:.3} / {:.3} ms",
            a[w], pr.p50, pr.p90, pr.p99, tot.p50, tot.p90, tot.p99
        );
    }
    diff.sort_by(f64::total_cmp);
    println!(
        "prediction A minus B per answer: median {:.3} ms, p10 / p90 {:.3} / {:.3} ms; {changed} of {} draws took another path or solve count with B; {:.1} s",
        percentile(&diff, 0.5),
        percentile(&diff, 0.1),
        percentile(&diff, 0.9),
        problems.len(),
        start.elapsed().as_secs_f64()
    );
}
