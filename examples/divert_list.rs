//! Every divert among the first COUNT draws of the paper's sampler, one line each, for
//! comparing two builds of the divert search: `cargo run --release --example divert_list --
//! SEED COUNT` (`DIVERT_TOL=T` in the environment sets `divert.solver_tol`). Prints the draw,
//! the search's minimum landing error (m), the divert's own landing error (m, inside the
//! landing area's slack), its fuel (kg) and the full search's solves. Draws are solved in
//! parallel, so no times are printed.

use rayon::prelude::*;
use tpdg::solve::{SearchOutcome, solve_free_tf};

mod common;

fn main() {
    let usage = "usage: divert_list SEED COUNT";
    let a = common::numbers(usage);
    let [seed, count] = a[..] else {
        panic!("{usage}")
    };
    let cfg = common::divert_config();
    let sampler = tpdg::dataset::ThetaSampler::paper(seed);
    let rows: Vec<String> = (0..count)
        .into_par_iter()
        .filter_map(|i| {
            let p = common::divert_problem(&cfg, &sampler, i);
            let r = solve_free_tf(&p, None);
            match &r.outcome {
                SearchOutcome::Infeasible {
                    divert: Some(Ok(d)),
                    ..
                } => Some(format!(
                    "{i} {:.3} {:.3} {:.3} {}",
                    d.min_miss_m, d.miss_m, d.fuel_kg, r.solves
                )),
                _ => None,
            }
        })
        .collect();
    println!("draw min_miss_m miss_m fuel_kg solves");
    for r in rows {
        println!("{r}");
    }
}
