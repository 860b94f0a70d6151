//! Clarabel's tolerances on the divert's closest-landing problems in full (what the landing
//! error grid solves): `cargo run --release --example landing_settings -- SEED COUNT`. For every
//! divert among the first COUNT draws of the paper's sampler, problem (1) at the divert's tf and
//! 3 and 10 s either side is assembled once; each setting then solves all of them, one after the
//! other on one thread. Prints per setting the total time, the mean iteration count and the
//! largest relative difference of the objective from the `[solver]` settings' (1e-9). The first
//! setting is run again at the end, so the spread of the two says what the machine's noise is.

use std::time::Instant;

use clarabel::solver::{DefaultSolver, IPSolver};
use tpdg::Config;
use tpdg::problem::assemble::{Landing, assemble_landing};
use tpdg::solve::fixed::clarabel_settings;

mod common;

fn main() {
    let (seed, count) =
        common::seed_and_count("usage: landing_settings SEED COUNT", (20261223, 120));
    let cfg = Config::default();
    let mut socps = Vec::new();
    for (_, p, d) in common::paper_diverts(&cfg, seed, count) {
        for dt in [-10.0, -3.0, 0.0, 3.0, 10.0] {
            socps.push(assemble_landing(&p, d.tf_s + dt, Landing::Nearest));
        }
    }
    println!("{} closest-landing problems", socps.len());
    let s = &cfg.solver;
    let tols = [1e-9, 1e-8, 1e-7, 1e-6, 1e-5, 1e-9];
    let mut reference: Vec<f64> = Vec::new();
    for (case, tol) in tols.into_iter().enumerate() {
        let (mut ms, mut iterations, mut worst) = (0.0, 0u32, 0.0f64);
        for (j, socp) in socps.iter().enumerate() {
            let settings = clarabel_settings(&s.with_tol(tol), s.time_limit_s);
            let t = Instant::now();
            let mut solver =
                DefaultSolver::new(&socp.p, &socp.q, &socp.a, &socp.b, &socp.cones, settings)
                    .expect("a well-formed problem");
            solver.solve();
            ms += t.elapsed().as_secs_f64() * 1e3;
            iterations += solver.solution.iterations;
            let obj = solver.solution.obj_val;
            if case == 0 {
                reference.push(obj);
            } else if obj.is_finite() && reference[j].is_finite() {
                worst = worst.max((obj - reference[j]).abs() / reference[j].abs().max(1e-12));
            }
        }
        println!(
            "tolerance {tol:.0e}: total {ms:8.1} ms, mean iterations {:.2}, largest relative \
             objective difference {worst:.1e}",
            iterations as f64 / socps.len() as f64
        );
    }
}
