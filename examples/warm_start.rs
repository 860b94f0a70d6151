//! Warm starts for a request's follow-up reduced solves (`tpdg.reduced_warm_start`,
//! [`tpdg::solve::warm`]) on and off, on the same draws:
//! `cargo run --release --example warm_start -- SEED COUNT [paper|box|flight] [structured]`
//! (flight by default). Each draw the pipeline answers on its fast path is answered with the
//! option off and on, alternately, three times each; the fastest of each is kept, so that the
//! machine's drift falls on both alike. Prints one line per draw, then the quantiles and sums
//! of both, and whether any path, solve count or fuel differs (the answers must not, beyond
//! the tolerances). With `structured` the option is `tpdg.reduced_structured` instead (cold
//! reduced solves by the structured method first, shipped on); each differing draw is named.

use std::time::Instant;

use tpdg::Config;
use tpdg::dataset::{Distribution, Drawer};
use tpdg::predict::OnnxPredictor;
use tpdg::solve::solve_tpdg;

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let seed: u64 = a.first().map_or(777, |s| s.parse().expect("SEED"));
    let count: u64 = a.get(1).map_or(100, |s| s.parse().expect("COUNT"));
    let shipped = Config::load_layered(None).expect("config");
    assert!(
        shipped.tpdg.reduced_warm_start,
        "the shipped config has warm starts on"
    );
    let structured = a.get(3).is_some_and(|o| o == "structured");
    let mut off = shipped.clone();
    let off_label = if structured {
        assert!(
            shipped.tpdg.reduced_structured,
            "shipped with the method first"
        );
        off.tpdg.reduced_structured = false;
        "structured off"
    } else {
        off.tpdg.reduced_warm_start = false;
        "off"
    };
    let on = shipped;
    let onnx = OnnxPredictor::embedded(&off).expect("shipped models");
    let distribution = a.get(2).map_or(Distribution::Flight, |d| {
        clap::ValueEnum::from_str(d, true).expect("DIST: paper, box or flight")
    });
    let drawer = Drawer::new(distribution, seed, &off);
    let (mut t_off, mut t_on) = (Vec::new(), Vec::new());
    let (mut differ, mut worst) = (0usize, 0.0f64);
    let time = |p: &tpdg::problem::Problem| {
        let t = Instant::now();
        let r = solve_tpdg(p, &onnx, None);
        (t.elapsed().as_secs_f64() * 1e3, r)
    };
    for i in 0..count {
        let draw = drawer.draw(i);
        let (Some(p_off), Some(p_on)) = (draw.problem(&off), draw.problem(&on)) else {
            continue;
        };
        let (mut best_off, mut best_on) = (f64::MAX, f64::MAX);
        let mut answers = None;
        for _ in 0..3 {
            let (ms_off, r_off) = time(&p_off);
            let (ms_on, r_on) = time(&p_on);
            best_off = best_off.min(ms_off);
            best_on = best_on.min(ms_on);
            answers = Some((r_off, r_on));
        }
        let (r_off, r_on) = answers.expect("three runs");
        if !matches!(r_off.path.as_str(), "reduced" | "repaired") {
            continue;
        }
        if r_off.path != r_on.path || r_off.solves != r_on.solves {
            differ += 1;
            println!(
                "{i:4} differs: {} in {} solves, then {} in {}",
                r_off.path.as_str(),
                r_off.solves,
                r_on.path.as_str(),
                r_on.solves
            );
        }
        if let (Some(a), Some(b)) = (&r_off.solution, &r_on.solution) {
            worst = worst.max(((a.fuel_kg - b.fuel_kg) / a.fuel_kg).abs());
        }
        println!(
            "{i:4} solves {:2}  off {best_off:7.2} ms  on {best_on:7.2} ms",
            r_off.solves
        );
        t_off.push(best_off);
        t_on.push(best_on);
    }
    let q = |v: &[f64], f: f64| {
        let mut v = v.to_vec();
        v.sort_by(f64::total_cmp);
        v[((v.len() - 1) as f64 * f).round() as usize]
    };
    println!(
        "{} fast-path draws ({}, seed {seed}); paths or solve counts differ on {differ}; \
         largest relative fuel difference {worst:.2e}",
        t_off.len(),
        distribution.as_str()
    );
    for (name, v) in [(off_label, &t_off), ("on (shipped)", &t_on)] {
        println!(
            "{name:15} p50 {:7.2}  p90 {:7.2}  p99 {:7.2}  sum {:8.1} ms",
            q(v, 0.5),
            q(v, 0.9),
            q(v, 0.99),
            v.iter().sum::<f64>()
        );
    }
}
