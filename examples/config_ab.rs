//! Two configurations inside real answers, side by side in time:
//! `cargo run --release --example config_ab -- FILE_A FILE_B [DIST SEED COUNT REPEAT]` (DIST
//! paper, box or flight; each FILE layered over the defaults as `--config` would, `default` for
//! the defaults alone). Keeps the draws the pipeline answers on its fast path with A, then
//! answers each one with A and with B in turn (the order alternating) REPEAT times, and
//! reports, for each configuration, the solves of the first pass and the quantiles and sum of
//! each draw's fastest answer: the fastest of a few repeats is the least disturbed by this
//! VM's swings (a third of its speed from one minute to the next, which separate runs cannot
//! tell from a change of a few per cent), and alternating draw by draw puts both sides in the
//! same minute. Also counts the draws whose path, solves or fuel (beyond a millionth) differ.

use std::path::Path;
use std::time::Instant;

use tpdg::Config;
use tpdg::dataset::Drawer;
use tpdg::predict::OnnxPredictor;
use tpdg::solve::solve_tpdg;
use tpdg::summary::Summary;

mod common;

fn load(file: &str) -> Config {
    let path = (file != "default").then(|| Path::new(file));
    Config::load_layered(path).expect("configuration")
}

fn main() {
    let usage = "config_ab FILE_A FILE_B [DIST SEED COUNT REPEAT]";
    let (a, dist, seed, count, repeat) = common::ab_args(usage, ("flight", 20261215));
    let cfgs = [load(&a[0]), load(&a[1])];
    let onnx = OnnxPredictor::embedded(&cfgs[0]).expect("shipped models");
    let drawer = Drawer::new(dist, seed, &cfgs[0]);
    // Each draw's problem under both configurations.
    let problems: Vec<_> = (0..count)
        .filter_map(|i| {
            let pa = drawer.draw(i).problem(&cfgs[0])?;
            let r = solve_tpdg(&pa, &onnx, None);
            matches!(r.path.as_str(), "reduced" | "repaired")
                .then(|| Some([pa, drawer.draw(i).problem(&cfgs[1])?]))?
        })
        .collect();
    println!("{} fast-path draws of {count}", problems.len());
    let mut best = [
        vec![f64::INFINITY; problems.len()],
        vec![f64::INFINITY; problems.len()],
    ];
    let mut solves = [0usize; 2];
    let mut changed = 0;
    let start = Instant::now();
    for k in 0..repeat {
        for (i, pair) in problems.iter().enumerate() {
            let order = if (i + k) % 2 == 0 { [0, 1] } else { [1, 0] };
            let mut what: [(String, usize, f64); 2] = Default::default();
            for w in order {
                let t = Instant::now();
                let r = solve_tpdg(&pair[w], &onnx, None);
                best[w][i] = best[w][i].min(t.elapsed().as_secs_f64() * 1e3);
                let fuel = r.solution.as_ref().map_or(f64::NAN, |s| s.fuel_kg);
                what[w] = (r.path.as_str().to_string(), r.solves, fuel);
            }
            if k == 0 {
                solves[0] += what[0].1;
                solves[1] += what[1].1;
                let (x, y) = (&what[0], &what[1]);
                if x.0 != y.0 || x.1 != y.1 || (x.2 - y.2).abs() > 1e-6 * y.2 {
                    changed += 1;
                }
            }
        }
    }
    for (w, name) in ["A", "B"].iter().enumerate() {
        let s = Summary::of(&best[w]);
        println!(
            "{name} {:24} solves {:5}, fastest answer per draw: sum {:.0} ms, p50 / p90 / p99 / max {:.2} / {:.2} / {:.2} / {:.1} ms",
            a[w],
            solves[w],
            best[w].iter().sum::<f64>(),
            s.p50,
            s.p90,
            s.p99,
            s.max
        );
    }
    println!(
        "{changed} of {} draws took another path, solve count or fuel with B; {:.1} s",
        problems.len(),
        start.elapsed().as_secs_f64()
    );
}
