//! What the reduced attempts before an unreachable first plan's verdict cost: `cargo run
//! --release --example unreachable_attempts -- paper|box|flight SEED COUNT [K]`. Every draw
//! among the first COUNT of the distribution (SEED) is answered by the T-PDG pipeline twice, with
//! `tpdg.first_plan_max_infeasible_tfs` = 0 (every final time of the schedule tried) and = K
//! (default: the shipped value), back to back in an order that flips every draw, so that both
//! see the same machine. Prints how many answers differ (status, path, divert landing point),
//! then, over the unreachable draws, both sides' solves and wall times (p50 / p90 / p99 / max)
//! and the paired saving per draw.

use std::time::Instant;

use clap::ValueEnum;

use tpdg::dataset::{Distribution, Drawer};
use tpdg::predict::OnnxPredictor;
use tpdg::problem::OnInfeasible;
use tpdg::solve::{SolveResponse, solve_tpdg};
use tpdg::summary::Summary;

mod common;

fn main() {
    let usage = "usage: unreachable_attempts paper|box|flight SEED COUNT [K]";
    let args: Vec<String> = std::env::args().skip(1).collect();
    let distribution = args
        .first()
        .and_then(|s| Distribution::from_str(s, false).ok())
        .expect(usage);
    let a: Vec<u64> = args[1..].iter().map(|s| s.parse().expect(usage)).collect();
    let (seed, count) = match a[..] {
        [s, c] | [s, c, _] => (s, c),
        _ => panic!("{usage}"),
    };
    let shipped = common::divert_config();
    let k = a
        .get(2)
        .map_or(shipped.tpdg.first_plan_max_infeasible_tfs, |&k| k as usize);
    let mut all = shipped.clone();
    all.tpdg.first_plan_max_infeasible_tfs = 0;
    let mut cut = shipped;
    cut.tpdg.first_plan_max_infeasible_tfs = k;
    let predictor = OnnxPredictor::embedded(&all).expect("the embedded models");
    let drawer = Drawer::new(distribution, seed, &all);
    let timed = |cfg: &tpdg::Config, i: u64| -> Option<(SolveResponse, f64)> {
        let mut p = drawer.draw(i).problem(cfg)?;
        p.on_infeasible = OnInfeasible::Divert;
        let t = Instant::now();
        let r = solve_tpdg(&p, &predictor, None);
        Some((r, t.elapsed().as_secs_f64() * 1e3))
    };
    let (mut differ, mut ms_all, mut ms_cut, mut saved) = (0, Vec::new(), Vec::new(), Vec::new());
    let (mut solves_all, mut solves_cut) = (0, 0);
    for i in 0..count {
        let pair = if i % 2 == 0 {
            let a = timed(&all, i);
            a.zip(timed(&cut, i))
        } else {
            let c = timed(&cut, i);
            timed(&all, i).zip(c)
        };
        let Some(((ra, ta), (rc, tc))) = pair else {
            continue;
        };
        let landing =
            |r: &SolveResponse| r.divert.as_ref().map(|d| d.as_ref().map(|d| d.landing_m));
        if ra.status != rc.status || ra.path != rc.path || landing(&ra) != landing(&rc) {
            differ += 1;
            println!(
                "draw {i}: K=0 {:?} {} / K={k} {:?} {}",
                ra.status,
                ra.path.as_str(),
                rc.status,
                rc.path.as_str()
            );
        }
        if ra.solution.is_none() {
            ms_all.push(ta);
            ms_cut.push(tc);
            saved.push(ta - tc);
            solves_all += ra.solves;
            solves_cut += rc.solves;
        }
    }
    let q = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        let s = Summary::of(v);
        format!("{:.1} / {:.1} / {:.1} / {:.1}", s.p50, s.p90, s.p99, s.max)
    };
    let n = ms_all.len();
    println!("{count} draws, {differ} answers differ; {n} unreachable (ms p50 / p90 / p99 / max):");
    println!(
        "  K=0: {} ms, {:.1} solves per answer",
        q(&mut ms_all),
        solves_all as f64 / n as f64
    );
    println!(
        "  K={k}: {} ms, {:.1} solves per answer",
        q(&mut ms_cut),
        solves_cut as f64 / n as f64
    );
    println!("  saved per answer: {} ms", q(&mut saved));
}
