//! The two models side by side against one after the other, inside real answers:
//! `cargo run --release --example parallel_models -- DIST SEED COUNT [REPEAT]` (DIST paper, box
//! or flight). Keeps the draws the pipeline answers on its fast path, then answers each one
//! with `models.parallel` on and off in turn (the order alternating), so both see the same
//! machine minute and the caches a solve leaves behind; prints the prediction phase's and the
//! whole answer's quantiles for each, and the median of the per-draw differences.

use std::time::Instant;

use tpdg::Config;
use tpdg::dataset::{Distribution, Drawer};
use tpdg::predict::OnnxPredictor;
use tpdg::solve::solve_tpdg;

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let dist: Distribution =
        clap::ValueEnum::from_str(a.first().map_or("paper", String::as_str), true)
            .expect("DIST: paper, box or flight");
    let seed: u64 = a.get(1).map_or(20261213, |s| s.parse().expect("SEED"));
    let count: u64 = a.get(2).map_or(150, |s| s.parse().expect("COUNT"));
    let repeat: usize = a.get(3).map_or(3, |s| s.parse().expect("REPEAT"));
    let cfg = Config::default();
    let mut serial_cfg = cfg.clone();
    serial_cfg.models.parallel = false;
    let side = OnnxPredictor::embedded(&cfg).expect("shipped models");
    let serial = OnnxPredictor::embedded(&serial_cfg).expect("shipped models");
    let drawer = Drawer::new(dist, seed, &cfg);
    let problems: Vec<_> = (0..count)
        .filter_map(|i| drawer.draw(i).problem(&cfg))
        .filter(|p| {
            let r = solve_tpdg(p, &side, None);
            matches!(r.path.as_str(), "reduced" | "repaired")
        })
        .collect();
    println!("{} fast-path draws of {count}", problems.len());
    // [side by side, one after the other] x [predict, total]
    let mut t: [[Vec<f64>; 2]; 2] = Default::default();
    let mut diff = Vec::new();
    let start = Instant::now();
    for k in 0..repeat {
        for (i, p) in problems.iter().enumerate() {
            let order = if (i + k) % 2 == 0 { [0, 1] } else { [1, 0] };
            let mut pred = [0.0; 2];
            for w in order {
                let r = solve_tpdg(p, if w == 0 { &side } else { &serial }, None);
                t[w][0].push(r.timings_ms.predict);
                t[w][1].push(r.timings_ms.total);
                pred[w] = r.timings_ms.predict;
            }
            diff.push(pred[1] - pred[0]);
        }
    }
    let q = |v: &mut Vec<f64>, f: f64| {
        v.sort_by(f64::total_cmp);
        v[((v.len() - 1) as f64 * f).round() as usize]
    };
    for (w, name) in ["side by side", "one after the other"].iter().enumerate() {
        let [pr, tot] = &mut t[w];
        println!(
            "{name:20} predict p50 / p90 {:.3} / {:.3} ms, answer p50 / p90 / p99 {:.3} / {:.3} / {:.3} ms",
            q(pr, 0.5),
            q(pr, 0.9),
            q(tot, 0.5),
            q(tot, 0.9),
            q(tot, 0.99)
        );
    }
    println!(
        "prediction saved per answer (one after the other minus side by side): median {:.3} ms, \
         p10 / p90 {:.3} / {:.3} ms; {:.1} s",
        q(&mut diff, 0.5),
        q(&mut diff, 0.1),
        q(&mut diff, 0.9),
        start.elapsed().as_secs_f64()
    );
}
