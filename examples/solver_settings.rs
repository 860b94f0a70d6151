//! Clarabel setting ablation on the nominal problem at tf*:
//! `cargo run --release --example solver_settings`. Prints the median of 30 solves per setting.

use std::time::Instant;

use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver};
use tpdg::problem::assemble::assemble;
use tpdg::{Config, Problem, Theta};

fn main() {
    let cfg = Config::default();
    let p = Problem::new(
        &cfg,
        &Theta::nominal().validate(&cfg.limits).expect("nominal"),
    );
    let socp = assemble(&p, 46.585, None);
    println!(
        "variables {} rows {} nonzeros {}",
        socp.layout.len(),
        socp.rows(),
        socp.a.nnz()
    );
    let cases = [
        (
            "Clarabel defaults (tol 1e-8, refinement on)",
            1e-8,
            true,
            true,
        ),
        ("tol 1e-9, refinement on", 1e-9, true, true),
        ("tol 1e-9, refinement off (shipped)", 1e-9, false, true),
        (
            "tol 1e-9, refinement and equilibration off",
            1e-9,
            false,
            false,
        ),
    ];
    for (name, tol, refine, equilibrate) in cases {
        let mut times = Vec::new();
        let mut iterations = 0;
        for _ in 0..30 {
            let t = Instant::now();
            let settings = DefaultSettingsBuilder::default()
                .verbose(false)
                .tol_gap_abs(tol)
                .tol_gap_rel(tol)
                .tol_feas(tol)
                .iterative_refinement_enable(refine)
                .equilibrate_enable(equilibrate)
                .build()
                .expect("settings");
            let mut solver =
                DefaultSolver::new(&socp.p, &socp.q, &socp.a, &socp.b, &socp.cones, settings)
                    .expect("setup");
            solver.solve();
            times.push(t.elapsed().as_secs_f64() * 1e3);
            iterations = solver.solution.iterations;
        }
        times.sort_by(f64::total_cmp);
        println!(
            "{name:48} median {:.2} ms, {iterations} iterations",
            times[15]
        );
    }
}
