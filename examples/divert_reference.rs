//! The divert search against a dense tf grid, on the first COUNT diverts among fresh draws of
//! the paper's sampler: `cargo run --release --example divert_reference -- COUNT SEED`.
//!
//! Every draw gets the full search with `on_infeasible = divert` (in parallel); every draw the
//! target of which is out of reach must come back with a verified divert or `divert: null`.
//! For the first COUNT diverts the landing error is recomputed as the minimum over a grid of
//! final times (0.5 s over [tf_min, tf_max], then 0.05 s around its best,
//! `tpdg::solve::reference_min_miss`) and the divert's `miss_m` must be within 1 % (or 1 m)
//! of it. Prints one line per divert and a summary; exits 1 when any check fails.
//! `DIVERT_TOL=T` in the environment sets `divert.solver_tol` for the search (the dense grid
//! keeps the `[solver]` tolerances, see `reference_min_miss`).
//!
//! A third argument, `divert_reference COUNT SEED GRID_FROM`, names an earlier run's output of the
//! same seed: the grid minima of the draws it lists are read from its table instead of computed
//! again (the grid depends on the draw and the `[solver]` settings only, not on the divert
//! search), which makes checking a change of the search about three times faster. Draws it does
//! not list get their grid as without it.

use rayon::prelude::*;
use tpdg::dataset::ThetaSampler;
use tpdg::solve::{Status, check, reference_min_miss, solve_full};

mod common;

fn main() {
    let mut args = std::env::args().skip(1);
    let count: usize = args.next().map_or(50, |a| a.parse().expect("COUNT"));
    let seed: u64 = args.next().map_or(20261216, |a| a.parse().expect("SEED"));
    let earlier: std::collections::HashMap<u64, f64> =
        args.next().map_or_else(Default::default, |f| {
            let text = std::fs::read_to_string(&f).expect("GRID_FROM: an earlier run's output");
            text.lines()
                .filter_map(|l| {
                    let cells: Vec<&str> = l.split('|').map(str::trim).collect();
                    Some((cells.get(1)?.parse().ok()?, cells.get(4)?.parse().ok()?))
                })
                .collect()
        });
    let cfg = common::divert_config();
    let sampler = ThetaSampler::paper(seed);
    let t0 = std::time::Instant::now();
    let (mut diverts, mut nulls, mut feasible, mut drawn, mut bad) = (Vec::new(), 0, 0, 0u64, 0);
    let mut diverted = 0usize;
    // Batches of draws until COUNT diverts are found.
    while diverts.len() < count {
        let batch: Vec<_> = (drawn..drawn + 200)
            .into_par_iter()
            .map(|i| {
                let p = common::divert_problem(&cfg, &sampler, i);
                let r = solve_full(&p, None);
                (i, p, r)
            })
            .collect();
        drawn += 200;
        for (i, p, r) in batch {
            match (r.status, &r.divert) {
                (Status::Optimal, None) => feasible += 1,
                (Status::Infeasible, Some(Some(d))) => {
                    diverted += 1;
                    let mut at = p.clone();
                    at.target = nalgebra::Vector3::from(d.landing_m);
                    if !check(&at, &d.trajectory).is_ok_and(|c| c.passed) {
                        bad += 1;
                        println!("draw {i}: divert NOT verified");
                    }
                    if diverts.len() < count {
                        diverts.push((i, p, d.clone()));
                    }
                }
                (Status::Infeasible, Some(None)) => nulls += 1,
                (s, d) => {
                    bad += 1;
                    println!("draw {i}: {s:?} divert {:?}: {:?}", d.is_some(), r.reason);
                }
            }
        }
    }
    let searched_s = t0.elapsed().as_secs_f64();
    let rows: Vec<_> = diverts
        .par_iter()
        .map(|(i, p, d)| {
            let reference = earlier
                .get(i)
                .copied()
                .or_else(|| reference_min_miss(p, 0.5).map(|(_, r)| r));
            (*i, d.clone(), reference)
        })
        .collect();
    // The largest excess in metres and the largest in per cent, each with its draw (two
    // maxima, usually of different draws: a long miss has the larger metres).
    let (mut within, mut worst_m, mut worst_rel) = (0, (0.0f64, 0), (0.0f64, 0));
    println!("| draw | search min miss m | divert miss m | grid min miss m | excess m | ok |");
    println!("|---|---|---|---|---|---|");
    for (i, d, reference) in &rows {
        let Some(r) = reference else {
            bad += 1;
            println!(
                "| {i} | {:.3} | {:.3} | none | | NO |",
                d.min_miss_m, d.miss_m
            );
            continue;
        };
        let excess = d.miss_m - r;
        let ok = excess <= (0.01 * r).max(1.0);
        within += usize::from(ok);
        bad += usize::from(!ok);
        if excess > worst_m.0 {
            worst_m = (excess, *i);
        }
        if excess / r > worst_rel.0 {
            worst_rel = (excess / r, *i);
        }
        println!(
            "| {i} | {:.3} | {:.3} | {r:.3} | {excess:+.3} | {} |",
            d.min_miss_m,
            d.miss_m,
            if ok { "yes" } else { "NO" }
        );
    }
    println!(
        "\n{drawn} draws (seed {seed}): {feasible} feasible without a divert, {diverted} diverts \
         (all verified unless listed above), {nulls} no safe landing, {bad} failed checks; \
         {within} of the first {} diverts within max(1 %, 1 m) of the grid (largest excess \
         {:+.3} m, draw {}; in per cent {:+.3} %, draw {}); search {searched_s:.0} s, reference \
         {:.0} s",
        rows.len(),
        worst_m.0,
        worst_m.1,
        100.0 * worst_rel.0,
        worst_rel.1,
        t0.elapsed().as_secs_f64() - searched_s
    );
    std::process::exit(i32::from(bad > 0));
}
