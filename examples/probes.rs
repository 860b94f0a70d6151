//! Every probe of one free-final-time search, in order: `cargo run --release --example probes
//! -- THETA.json|paper:SEED:INDEX [divert]`. Shows where the search spends its solves (scan, minimiser, lossless
//! phase; with `divert`, the landing-error probes and the fuel minimisation to the divert).

use tpdg::solve::solve_free_tf;
use tpdg::{Config, Problem, problem::Theta};

fn main() {
    let path = std::env::args().nth(1).expect("usage: probes THETA.json");
    let cfg = Config::default();
    // `paper:SEED:INDEX`: draw INDEX of the paper's sampler with SEED (e.g. a draw that
    // `examples/divert_reference` lists).
    let theta: Theta = match path.strip_prefix("paper:") {
        Some(rest) => {
            let (seed, index) = rest.split_once(':').expect("paper:SEED:INDEX");
            tpdg::dataset::ThetaSampler::paper(seed.parse().expect("seed"))
                .draw(index.parse().expect("index"))
        }
        None => serde_json::from_str(&std::fs::read_to_string(path).expect("read theta"))
            .expect("theta JSON"),
    };
    let theta = theta.validate(&cfg.limits).expect("valid theta");
    let mut p = Problem::new(&cfg, &theta);
    if std::env::args().nth(2).as_deref() == Some("divert") {
        p.on_infeasible = tpdg::problem::OnInfeasible::Divert;
    }
    let res = solve_free_tf(&p, None);
    for (i, pr) in res.probes.iter().enumerate() {
        println!(
            "{i:3} tf {:9.4} s  {:10}  fuel {:?}  miss {:?}",
            pr.tf_s, pr.outcome, pr.fuel_kg, pr.miss_m
        );
    }
    println!("solves {}", res.solves);
    if let tpdg::solve::SearchOutcome::Infeasible { reason, divert, .. } = &res.outcome {
        println!("{reason}");
        if let Some(Ok(d)) = divert {
            if let Some((tf, miss)) = tpdg::solve::reference_min_miss(&p, 0.5) {
                println!("dense-grid reference: miss {miss:.3} m at tf {tf:.3} s");
            }
            println!(
                "divert: landing {:?} miss {:.3} (min {:.3}) tf {:.3} fuel {:.2} guard {:?}",
                d.landing_m, d.miss_m, d.min_miss_m, d.tf_s, d.fuel_kg, d.guard.failed
            );
        }
    }
}
