//! Where an unreachable answer's time goes, draw by draw: `cargo run --release --example
//! divert_cost -- SEED COUNT [sequential]`. For every unreachable draw among the first COUNT of
//! the paper's sampler (SEED): how it ended (`divert`, `null` after solves, `cert`: ruled out
//! from the start without a solve), the full search's solves and time with the divert, the
//! T-PDG pipeline's path, solves and reduced-solve time (its attempts before the fallback), and
//! the search's probes by outcome; then p50 / p90 / max of both times. Wall times, one draw at
//! a time, the divert's independent probes on all cores (`sequential`: on one,
//! `divert.parallel_probes = false`; `full-landing`: every landing problem in full, no
//! relaxation, `divert.reduced_landing_solves = false`). `DIVERT_TOL=T` in the environment sets
//! `divert.solver_tol`; `TPDG__SECTION__KEY` overrides any other setting.

use std::time::Instant;

use tpdg::predict::OnnxPredictor;
use tpdg::solve::{SearchOutcome, solve_free_tf, solve_tpdg};

mod common;

fn main() {
    let usage = "usage: divert_cost SEED COUNT [sequential] [full-landing]";
    let args: Vec<String> = std::env::args().skip(1).collect();
    let flag = |f: &str| args.iter().skip(2).any(|a| a == f);
    let sequential = flag("sequential");
    let a: Vec<u64> = args
        .iter()
        .take(2)
        .map(|s| s.parse().expect(usage))
        .collect();
    let [seed, count] = a[..] else {
        panic!("{usage}")
    };
    let mut cfg = common::divert_config();
    cfg.divert.parallel_probes = !sequential;
    cfg.divert.reduced_landing_solves = !flag("full-landing");
    let sampler = tpdg::dataset::ThetaSampler::paper(seed);
    let predictor = OnnxPredictor::embedded(&cfg).expect("the embedded models");
    println!(
        "draw   end    | full: solves ms | T-PDG: path solves ms reduced_ms | probes: infeasible landing no_landing divert"
    );
    let (mut full_ms, mut tpdg_ms) = (Vec::new(), Vec::new());
    for i in 0..count {
        let p = common::divert_problem(&cfg, &sampler, i);
        let t = Instant::now();
        let r = solve_free_tf(&p, None);
        let ms = t.elapsed().as_secs_f64() * 1e3;
        let SearchOutcome::Infeasible { divert, .. } = &r.outcome else {
            continue;
        };
        let t = Instant::now();
        let tr = solve_tpdg(&p, &predictor, None);
        let tms = t.elapsed().as_secs_f64() * 1e3;
        let n = |o: &str| r.probes.iter().filter(|p| p.outcome == o).count();
        let end = match divert {
            Some(Ok(_)) => "divert",
            Some(Err(_)) if r.solves == 0 => "cert",
            Some(Err(_)) => "null",
            None => "undecided",
        };
        println!(
            "{i:5} {end:9} | {:3} {ms:8.1} | {:8} {:3} {tms:8.1} {:7.1} | {:2} {:2} {:2} {:2}",
            r.solves,
            tr.path.as_str(),
            tr.solves,
            tr.timings_ms.reduced_solve,
            n("infeasible"),
            n("landing"),
            n("no_landing"),
            n("divert")
        );
        full_ms.push(ms);
        tpdg_ms.push(tms);
    }
    let q = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        let s = tpdg::summary::Summary::of(v);
        format!("{:.1} / {:.1} / {:.1}", s.p50, s.p90, s.max)
    };
    println!(
        "{} unreachable, ms p50 / p90 / max: full search {}, T-PDG {}",
        full_ms.len(),
        q(&mut full_ms),
        q(&mut tpdg_ms)
    );
}
