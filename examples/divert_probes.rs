//! Every probe of one draw's divert search, in the order solved: `cargo run --release --example
//! divert_probes -- SEED DRAW` (the paper's sampler; `DIVERT_TOL=T` sets `divert.solver_tol`).
//! Prints the probe's index, final time (s), outcome (`landing`, `no_landing`, `divert`: a fuel
//! solve to the landing area, `infeasible`: a fuel probe of the target), landing error (m) and
//! fuel (kg), then the divert. Sort by the second column to see what the search sampled of the
//! landing error (`miss_curve` draws the curve itself).

use tpdg::solve::{SearchOutcome, solve_free_tf};

mod common;

fn main() {
    let usage = "usage: divert_probes SEED DRAW";
    let a = common::numbers(usage);
    let [seed, draw] = a[..] else {
        panic!("{usage}")
    };
    let cfg = common::divert_config();
    let sampler = tpdg::dataset::ThetaSampler::paper(seed);
    let p = common::divert_problem(&cfg, &sampler, draw);
    let r = solve_free_tf(&p, None);
    let show = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{v:.3}"));
    for (i, q) in r.probes.iter().enumerate() {
        println!(
            "{i:3} {:9.3} {:10} {:>10} {:>9}",
            q.tf_s,
            q.outcome,
            show(q.miss_m),
            show(q.fuel_kg)
        );
    }
    match &r.outcome {
        SearchOutcome::Infeasible {
            divert: Some(Ok(d)),
            ..
        } => println!(
            "divert: {:.3} m (closest {:.3} m), tf {:.3} s, fuel {:.3} kg, {} solves",
            d.miss_m, d.min_miss_m, d.tf_s, d.fuel_kg, r.solves
        ),
        other => println!("no divert: {other:?}"),
    }
}
