//! Whether a coarse grid finds a short re-plan's feasible edge:
//! `cargo run --release --example coarse_edge -- SEED COUNT [NODES...]`.
//!
//! For every feasible in-flight re-plan with tf* under 25 s among the first COUNT flight draws
//! of SEED: tf* (the full search), the shortest feasible final time on the project's grid
//! (bisection on the full problem, 14 halvings) and on coarser grids of NODES nodes (default 8,
//! 12, 16), each relative to tf*, with the coarse bisection's solve time; then, per grid, how
//! far the coarse edge sits from the fine one and whether `max(time to go x 1.03, coarse edge x
//! (1 + m))` lies at or above tf* for a few margins m. A short re-plan whose time to go is short
//! of tf* fails its first try (the time to go is infeasible there); a cheap edge estimate could
//! lift it.

use std::time::Instant;

use tpdg::Config;
use tpdg::dataset::{Distribution, Drawer};

mod common;

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let seed: u64 = a.first().map_or(31337, |s| s.parse().expect("SEED"));
    let count: u64 = a.get(1).map_or(300, |s| s.parse().expect("COUNT"));
    let grids: Vec<usize> = if a.len() > 2 {
        a[2..].iter().map(|s| s.parse().expect("NODES")).collect()
    } else {
        vec![8, 12, 16]
    };
    let cfg = Config::default();
    let drawer = Drawer::new(Distribution::Flight, seed, &cfg);
    let margins = [0.0, 0.01, 0.02, 0.03];
    // per grid: (coarse edge - fine edge) / fine edge, ms, covered counts per margin
    let mut rel_err: Vec<Vec<f64>> = vec![Vec::new(); grids.len()];
    let mut times: Vec<Vec<f64>> = vec![Vec::new(); grids.len()];
    let mut covered = vec![vec![0usize; margins.len()]; grids.len()];
    let (mut n, mut ttg_covered) = (0usize, 0usize);
    for (i, draw, p, hint, solution) in common::short_replans(&drawer, &cfg, count, 25.0) {
        let ts = solution.tf_s;
        n += 1;
        let lo = p.tf_bounds().0;
        let fine = common::shortest_feasible(&p, lo, ts, 14);
        let rel = |t: f64| 100.0 * (t - ts) / ts;
        let first = hint * 1.03;
        ttg_covered += usize::from(first >= ts);
        let mut line = format!(
            "draw {i:4} tf* {ts:6.2} s  shortest {:+6.2} %  time to go {:+7.2} %",
            rel(fine),
            rel(hint)
        );
        for (g, &nodes) in grids.iter().enumerate() {
            let mut c = cfg.clone();
            c.discretisation.nodes = nodes;
            let Some(pc) = draw.problem(&c) else {
                continue;
            };
            // Bracket above: the longest a coarse edge is looked for (twice tf*, or longer).
            let t = Instant::now();
            let ce = common::shortest_feasible(&pc, lo, (2.0 * ts).max(2.0 * hint), 12);
            let ms = t.elapsed().as_secs_f64() * 1e3;
            rel_err[g].push((ce - fine) / fine);
            times[g].push(ms);
            for (k, m) in margins.iter().enumerate() {
                covered[g][k] += usize::from(first.max(ce * (1.0 + m)) >= ts);
            }
            line += &format!("  N{nodes} {:+6.2} % ({ms:.1} ms)", rel(ce));
        }
        println!("{line}");
    }
    println!("{n} re-plans under 25 s; time to go x 1.03 at or above tf*: {ttg_covered}");
    for (g, &nodes) in grids.iter().enumerate() {
        let e = &mut rel_err[g];
        e.sort_by(f64::total_cmp);
        let t = &mut times[g];
        t.sort_by(f64::total_cmp);
        let q = |v: &[f64], f: f64| v[((v.len() - 1) as f64 * f).round() as usize];
        println!(
            "N {nodes:3}: coarse edge - fine edge, rel %: min {:+.2} p10 {:+.2} p50 {:+.2} p90 {:+.2} max {:+.2}; bisection ms p50 {:.1}; max(ttg x 1.03, edge x (1+m)) >= tf* for m = {:?}: {:?}",
            100.0 * q(e, 0.0),
            100.0 * q(e, 0.1),
            100.0 * q(e, 0.5),
            100.0 * q(e, 0.9),
            100.0 * q(e, 1.0),
            q(t, 0.5),
            margins,
            covered[g]
        );
    }
}
