//! Where the time of one reduced solve goes, and how it moves with the formulation (sparse or
//! condensed) and Clarabel's settings (tolerance, equilibration, step fraction, presolve):
//! `cargo run --release --example reduced_profile -- DATA COUNT`. Uses the dataset's own
//! strategy (dilated as the pipeline does) at the dataset's tf*, so the prediction is not in
//! the measurement. A flight dataset's re-plans are solved at their stored mass.

use std::path::PathBuf;
use std::time::Instant;

use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver};
use tpdg::Config;
use tpdg::dataset::store;
use tpdg::predict::Strategy;
use tpdg::problem::assemble::{Formulation, assemble_as};
use tpdg::solve::pipeline::keep_mask;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let data = PathBuf::from(args.get(1).map(String::as_str).unwrap_or("data/train-61k"));
    let count: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(200);
    let cfg = Config::default();
    let (_, s) = store::load(&data).expect("dataset");
    for (form, tol, eq, step, presolve) in [
        (Formulation::Sparse, 1e-9, true, 0.99, true),
        (Formulation::Sparse, 1e-9, false, 0.99, true),
        (Formulation::Condensed, 1e-9, true, 0.99, true),
        (Formulation::Condensed, 1e-9, false, 0.99, true),
        (Formulation::Condensed, 1e-8, false, 0.99, true),
        (Formulation::Condensed, 1e-9, false, 0.999, true),
        (Formulation::Condensed, 1e-9, false, 0.99, false),
    ] {
        let mut rows = 0;
        let (mut ta, mut ts, mut ti, mut it) = (vec![], vec![], vec![], vec![]);
        for r in 0..count.min(s.len()) {
            let p = s
                .draw_of(r)
                .problem(&cfg)
                .expect("a stored draw is a valid request");
            let strat = Strategy {
                fingerprint: String::new(),
                tight: s.strategy_row(r).iter().map(|&b| b != 0).collect(),
                tf_s: s.tf_s[r],
                probabilities: None,
            };
            let keep = keep_mask(&p.catalogue(), &strat, 1);
            let t0 = Instant::now();
            let socp = assemble_as(&p, s.tf_s[r], Some(&keep), form);
            rows = socp.rows();
            let t1 = Instant::now();
            let settings = DefaultSettingsBuilder::default()
                .verbose(false)
                .tol_gap_abs(tol)
                .tol_gap_rel(tol)
                .tol_feas(tol)
                .iterative_refinement_enable(false)
                .equilibrate_enable(eq)
                .max_step_fraction(step)
                .presolve_enable(presolve)
                .build()
                .expect("settings");
            let mut solver =
                DefaultSolver::new(&socp.p, &socp.q, &socp.a, &socp.b, &socp.cones, settings)
                    .expect("setup");
            let t2 = Instant::now();
            solver.solve();
            let t3 = Instant::now();
            ta.push((t1 - t0).as_secs_f64() * 1e3);
            ts.push((t2 - t1).as_secs_f64() * 1e3);
            ti.push((t3 - t2).as_secs_f64() * 1e3);
            it.push(solver.solution.iterations as f64);
        }
        let med = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        println!(
            "{form:?} ({rows} rows) tol {tol:e} equilibrate {eq} step {step} presolve {presolve}: assemble {:.3} ms, setup {:.3} ms, iterate {:.3} ms, iterations {}",
            med(&mut ta),
            med(&mut ts),
            med(&mut ti),
            med(&mut it)
        );
    }
}
