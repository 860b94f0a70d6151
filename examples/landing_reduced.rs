//! Reduced landing solves against full ones: `cargo run --release --example landing_reduced --
//! SEED COUNT`. For every divert among the first COUNT draws of the paper's sampler, the
//! landing problems (1) (closest landing) and (2) (least fuel within the divert's radius) are
//! solved at final times 0 to 3 s from the divert's both in full and as the relaxation with the
//! keep mask ([`landing_keep`]) of the closest-landing solve at the divert's tf
//! ([`solve_landing_kept`]). Per
//! problem kind: how often the relaxation was verified at once, the largest difference of its
//! landing error or fuel from the full solve's, and the median and mean times of both.
//!
//! The variants BENCHMARKS.md reports, by environment: `DTS=-5,5` the offsets, s; `DILATE=K`
//! the mask's dilation (default `tpdg.dilate_nodes`); `WEIGHT=W` the closest landing's fuel
//! tie-break (`divert.miss_fuel_weight`); `BASE=own` each kind masked by its own solve at the
//! divert's tf; `MASK=tight` the solved neighbour's tight set alone (no control constraint kept
//! whole), `MASK=no-speed` every entry but the speed limit's, `NEAR_TOL=T` also the state
//! entries whose slack there is at most T.

use std::time::Instant;

use tpdg::Config;
use tpdg::problem::Family;
use tpdg::problem::assemble::Landing;
use tpdg::solve::divert::{landing_keep, solve_landing, solve_landing_kept};
use tpdg::solve::strategy::keep_mask_of;

mod common;

/// One problem kind's tally.
#[derive(Clone, Default)]
struct Stats {
    problems: usize,
    at_once: usize,
    solves: usize,
    worst_rel: f64,
    full_ms: Vec<f64>,
    reduced_ms: Vec<f64>,
}

fn main() {
    let (seed, count) = common::seed_and_count("usage: landing_reduced SEED COUNT", (20261222, 60));
    let mut cfg = Config::default();
    if let Ok(w) = std::env::var("WEIGHT") {
        cfg.divert.miss_fuel_weight = w.parse().expect("WEIGHT");
    }
    let near_tol: Option<f64> = std::env::var("NEAR_TOL")
        .ok()
        .map(|t| t.parse().expect("NEAR_TOL"));
    let mask = std::env::var("MASK").unwrap_or_default();
    let dilate = std::env::var("DILATE").map_or(cfg.tpdg.dilate_nodes, |v| v.parse().unwrap());
    let mut stats = vec![Stats::default(); 2];
    for (i, p, d) in common::paper_diverts(&cfg, seed, count) {
        let radius = d.min_miss_m * (1.0 + cfg.divert.miss_tol_rel) + cfg.divert.miss_tol_m;
        for (kind, landing) in [Landing::Nearest, Landing::Within(radius)]
            .into_iter()
            .enumerate()
        {
            // The mask of the closest-landing solve at the divert's tf (the search's first
            // masks come from its closest-landing probes).
            let own = std::env::var("BASE").as_deref() == Ok("own");
            let base_kind = if own { landing } else { Landing::Nearest };
            let Ok(Some((_, base))) = solve_landing(&p, d.tf_s, base_kind, 10.0) else {
                continue;
            };
            let cat = p.catalogue();
            let state = |f: Family| matches!(f, Family::Glideslope | Family::Velocity);
            let mut keep = match mask.as_str() {
                "tight" => keep_mask_of(&cat, &base.tight_bits(), dilate),
                "no-speed" => cat
                    .entries()
                    .map(|e| e.family != Family::Velocity)
                    .collect(),
                _ => landing_keep(&p, &base, dilate),
            };
            for (i, e) in cat.entries().enumerate() {
                if state(e.family) && near_tol.is_some_and(|t| base.slacks[i] <= t) {
                    keep[i] = true;
                }
            }
            let value = |pt: nalgebra::Vector3<f64>, s: &tpdg::solve::Solution| match landing {
                Landing::Nearest => (pt - p.target).norm(),
                _ => s.fuel_kg,
            };
            for dt in std::env::var("DTS").map_or(vec![-3.0, -1.0, -0.3, 0.0, 0.3, 1.0, 3.0], |v| {
                v.split(",").map(|x| x.parse().unwrap()).collect()
            }) {
                let tf = d.tf_s + dt;
                let t = Instant::now();
                let full = solve_landing(&p, tf, landing, 10.0);
                let full_ms = t.elapsed().as_secs_f64() * 1e3;
                let t = Instant::now();
                let (red, solves) = solve_landing_kept(&p, tf, landing, 10.0, &keep);
                let red_ms = t.elapsed().as_secs_f64() * 1e3;
                let s = &mut stats[kind];
                s.problems += 1;
                s.solves += solves;
                s.at_once += usize::from(solves == 1);
                s.full_ms.push(full_ms);
                s.reduced_ms.push(red_ms);
                match (full, red) {
                    (Ok(Some((pf, sf))), Ok(Some((pr, sr)))) => {
                        let (vf, vr) = (value(pf, &sf), value(pr, &sr));
                        let rel = (vr - vf).abs() / vf.abs().max(1.0);
                        s.worst_rel = s.worst_rel.max(rel);
                    }
                    (Ok(None), Ok(None)) => {}
                    (f, r) => println!(
                        "draw {i} kind {kind} tf {tf:.2}: full {:?} reduced {:?}",
                        f.map(|o| o.is_some()),
                        r.map(|o| o.is_some())
                    ),
                }
            }
        }
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    for (kind, s) in stats.iter_mut().enumerate() {
        let med = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
        };
        println!(
            "{}: {} problems, verified at once {} ({} Clarabel solves), largest relative difference \
             {:.2e}, median full {:.2} ms, reduced {:.2} ms; mean full {:.2} ms, reduced {:.2} ms",
            ["closest landing (1)", "least fuel within the radius (2)"][kind],
            s.problems,
            s.at_once,
            s.solves,
            s.worst_rel,
            med(&mut s.full_ms),
            med(&mut s.reduced_ms),
            mean(&s.full_ms),
            mean(&s.reduced_ms)
        );
    }
}
