//! Every probe of one free-final-time search, in order: `cargo run --release --example probes
//! -- THETA.json`. Shows where the search spends its solves (scan, minimiser, lossless phase).

use tpdg::solve::solve_free_tf;
use tpdg::{Config, Problem, problem::Theta};

fn main() {
    let path = std::env::args().nth(1).expect("usage: probes THETA.json");
    let cfg = Config::default();
    let theta: Theta = serde_json::from_str(&std::fs::read_to_string(path).expect("read theta"))
        .expect("theta JSON");
    let theta = theta.validate(&cfg.limits).expect("valid theta");
    let p = Problem::new(&cfg, &theta);
    let res = solve_free_tf(&p, None);
    for (i, pr) in res.probes.iter().enumerate() {
        println!(
            "{i:3} tf {:9.4} s  {:10}  fuel {:?}",
            pr.tf_s, pr.outcome, pr.fuel_kg
        );
    }
    println!("solves {}", res.solves);
}
