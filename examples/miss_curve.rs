//! The landing error of one draw on a grid of final times: `cargo run --release --example
//! miss_curve -- SEED INDEX TF_FROM TF_TO STEP`. Shows the shape the divert search minimises
//! (and which constraints bind along it): glideslope nodes, thrust at its upper / lower bound,
//! and the three smallest normalised glideslope slacks of the interior nodes (`node:slack`),
//! whose lines in tf place the steps where the binding node changes (BENCHMARKS, "Dips of the
//! landing error").

use tpdg::problem::Family;
use tpdg::problem::assemble::Landing;
use tpdg::problem::catalogue::Entry;
use tpdg::solve::divert::solve_landing;
use tpdg::{Config, Problem};

fn main() {
    let a: Vec<f64> = std::env::args()
        .skip(1)
        .map(|s| s.parse().expect("number"))
        .collect();
    let [seed, index, from, to, step] = a[..] else {
        panic!("usage: miss_curve SEED INDEX TF_FROM TF_TO STEP")
    };
    let cfg = Config::default();
    let theta = tpdg::dataset::ThetaSampler::paper(seed as u64).draw(index as u64);
    let theta = theta.validate(&cfg.limits).expect("valid theta");
    let p = Problem::new(&cfg, &theta);
    let cat = p.catalogue();
    let mut tf = from;
    while tf <= to + 1e-9 {
        match solve_landing(&p, tf, Landing::Nearest, 10.0) {
            Ok(Some((l, sol))) => {
                let entries: Vec<Entry> = sol
                    .strategy
                    .tight
                    .iter()
                    .filter_map(|&i| cat.entry(i))
                    .collect();
                let count = |f: Family| entries.iter().filter(|e| e.family == f).count();
                let off = cat.offset(Family::Glideslope);
                let mut slacks: Vec<(usize, f64)> =
                    (1..p.n - 1).map(|k| (k, sol.slacks[off + k])).collect();
                slacks.sort_by(|a, b| a.1.total_cmp(&b.1));
                let smallest: Vec<String> = slacks
                    .iter()
                    .take(3)
                    .map(|(k, s)| format!("{k}:{s:.2e}"))
                    .collect();
                let gs: Vec<usize> = entries
                    .iter()
                    .filter(|e| e.family == Family::Glideslope)
                    .map(|e| e.node)
                    .collect();
                println!(
                    "{tf:8.3} miss {:9.3} fuel {:8.2} it {:2} upper {:2} lower {:2} point {:2} gs {:?} slack {}",
                    (l - p.target).norm(),
                    sol.fuel_kg,
                    sol.iterations,
                    count(Family::ThrustUpper),
                    count(Family::ThrustLower),
                    count(Family::Pointing),
                    gs,
                    smallest.join(" ")
                );
            }
            Ok(None) => println!("{tf:8.3} no landing"),
            Err(e) => println!("{tf:8.3} failed {e}"),
        }
        tf += step;
    }
}
