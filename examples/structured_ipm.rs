//! The structured interior-point method ([`tpdg::solve::ipm`]) against Clarabel on the same
//! reduced problems: `cargo run --release --example structured_ipm -- DATA COUNT`. Each stored
//! draw's own strategy (dilated as the pipeline does) at its tf* and 3 % either side, in the
//! condensed formulation, solved by both at the reduced solves' settings; prints statuses,
//! iterations and median times of each (the structured one's including the trajectory and
//! checker, as Clarabel's through `solve::fixed::solve_socp` does), and the largest relative
//! fuel difference; then warm starts: from the structured method's own solution at tf* (at 1 and
//! 3 % longer) and from Clarabel's (at 1 % shorter, 1 and 3 % longer), against Clarabel's solve
//! there. The keep mask is the pipeline's (the configured families kept whole included).

use std::path::PathBuf;
use std::time::Instant;

use tpdg::Config;
use tpdg::dataset::store;
use tpdg::predict::Strategy;
use tpdg::problem::assemble::{Formulation, assemble};
use tpdg::solve::FixedOutcome;
use tpdg::solve::fixed::{build_solution, extract, solve_socp as solve_socp_clarabel};
use tpdg::solve::ipm::{IpmSettings, IpmStatus, solve_socp, solve_socp_from};
use tpdg::solve::pipeline::{keep_configured_families, keep_mask};
use tpdg::solve::solution::SolverStatus;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let data = PathBuf::from(args.get(1).map(String::as_str).unwrap_or("data/flight-20k"));
    let count: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(200);
    let cfg = Config::default();
    let sc = cfg.reduced_solver();
    let clarabel = tpdg::config::SolverConfig {
        structured: false,
        ..sc.clone()
    };
    let settings = IpmSettings::for_solver(&sc);
    let (_, s) = store::load(&data).expect("dataset");
    let (mut t_ipm, mut t_cl, mut it_ipm, mut it_cl) = (vec![], vec![], vec![], vec![]);
    let mut statuses = std::collections::BTreeMap::new();
    let (mut worst, mut both) = (0.0f64, 0usize);
    let mut clarabel_only = 0;
    let (mut warm_it, mut cold_it, mut warm_t, mut cold_t) = (vec![], vec![], vec![], vec![]);
    // Warm starts from Clarabel's solution at tf*, and Clarabel's own solve at the new tf.
    let (mut cw_it, mut cw_t, mut cl_t, mut cw_fail) = (vec![], vec![], vec![], 0usize);
    for r in 0..count.min(s.len()) {
        let Some(p) = s.draw_of(r).problem(&cfg) else {
            continue;
        };
        if !s.tf_s[r].is_finite() {
            continue;
        }
        let strat = Strategy {
            fingerprint: String::new(),
            tight: s.strategy_row(r).iter().map(|&b| b != 0).collect(),
            tf_s: s.tf_s[r],
            probabilities: None,
        };
        // The pipeline's keep mask: the strategy dilated, and the families the configuration
        // keeps whole for this request (pointing always; thrust bounds on re-plans).
        let mut keep = keep_mask(&p.catalogue(), &strat, cfg.tpdg.dilate_nodes);
        keep_configured_families(&p, &p.catalogue(), s.tf_s[r], &mut keep);
        // Warm start: the solution at tf* starts the solve at 1 % and 3 % longer.
        let base = assemble(&p, s.tf_s[r], Some(&keep));
        let first = solve_socp(&base, &settings);
        // The nearby final times both warm-start measurements solve, assembled once.
        let nearby: Vec<(f64, _)> = [1.01, 1.03, 0.99]
            .into_iter()
            .map(|f| (f, assemble(&p, f * s.tf_s[r], Some(&keep))))
            .collect();
        if let Some(seed) = clarabel_iterate(&base, &clarabel) {
            for (_, next) in &nearby {
                let t0 = Instant::now();
                let warm = solve_socp_from(next, &settings, Some(&seed), None);
                let t1 = Instant::now();
                let cl = solve_socp_clarabel(&p, next, &clarabel, 10.0, t1);
                let t2 = Instant::now();
                if matches!(cl, FixedOutcome::Optimal(_)) {
                    cl_t.push((t2 - t1).as_secs_f64() * 1e3);
                    cw_t.push((t1 - t0).as_secs_f64() * 1e3);
                    if warm.status == IpmStatus::Solved {
                        cw_it.push(warm.iterations as f64);
                    } else {
                        cw_fail += 1;
                    }
                }
            }
        }
        if first.status == IpmStatus::Solved {
            for (_, next) in nearby.iter().filter(|(f, _)| *f > 1.0) {
                let t0 = Instant::now();
                let cold = solve_socp(next, &settings);
                let t1 = Instant::now();
                let warm = solve_socp_from(next, &settings, Some(&first), None);
                let t2 = Instant::now();
                if cold.status == IpmStatus::Solved {
                    cold_it.push(cold.iterations as f64);
                    warm_it.push(if warm.status == IpmStatus::Solved {
                        warm.iterations as f64
                    } else {
                        f64::NAN
                    });
                    cold_t.push((t1 - t0).as_secs_f64() * 1e3);
                    warm_t.push((t2 - t1).as_secs_f64() * 1e3);
                }
            }
        }
        for f in [0.97, 1.0, 1.03] {
            let socp = assemble(&p, f * s.tf_s[r], Some(&keep));
            if socp.formulation != Formulation::Condensed {
                continue;
            }
            let t0 = Instant::now();
            let ours = solve_socp(&socp, &settings);
            let mine =
                matches!(ours.status, IpmStatus::Solved | IpmStatus::AlmostSolved).then(|| {
                    build_solution(&p, &extract(&socp, &ours.x), SolverStatus::Solved).fuel_kg
                });
            let t1 = Instant::now();
            let theirs = match solve_socp_clarabel(&p, &socp, &clarabel, 10.0, t1) {
                FixedOutcome::Optimal(sol) => Some((sol.fuel_kg, sol.iterations)),
                _ => None,
            };
            let t2 = Instant::now();
            *statuses.entry(format!("{:?}", ours.status)).or_insert(0) += 1;
            t_ipm.push((t1 - t0).as_secs_f64() * 1e3);
            t_cl.push((t2 - t1).as_secs_f64() * 1e3);
            it_ipm.push(ours.iterations as f64);
            match theirs {
                Some((fuel, iters)) => {
                    it_cl.push(iters as f64);
                    if let Some(mine) = mine {
                        worst = worst.max((mine - fuel).abs() / fuel);
                        both += 1;
                    } else {
                        clarabel_only += 1;
                    }
                }
                None => it_cl.push(f64::NAN),
            }
        }
    }
    let med = |v: &mut Vec<f64>| {
        v.retain(|x| x.is_finite());
        v.sort_by(f64::total_cmp);
        (v[v.len() / 2], v[(v.len() * 99) / 100])
    };
    println!("problems {}: structured statuses {statuses:?}", t_ipm.len());
    println!(
        "solved by both {both}: largest relative fuel difference {worst:.2e}; solved by Clarabel only {clarabel_only}"
    );
    let wfail = warm_it.iter().filter(|v| v.is_nan()).count();
    let (wi, wi99) = med(&mut warm_it);
    let (ci, ci99) = med(&mut cold_it);
    let (wt, _) = med(&mut warm_t);
    let (ct, _) = med(&mut cold_t);
    println!(
        "warm start at +1 %, +3 %: iterations p50 / p99 {wi} / {wi99} (cold {ci} / {ci99}), {wfail} warm not solved; time p50 {wt:.3} ms (cold {ct:.3})"
    );
    let (wi, wi99) = med(&mut cw_it);
    let (wt, wt99) = med(&mut cw_t);
    let (ct, ct99) = med(&mut cl_t);
    println!(
        "from Clarabel's solution at tf*, at 0.99, 1.01, 1.03 tf*: {} solved by Clarabel, warm structured not solved {cw_fail}; iterations p50 / p99 {wi} / {wi99}; time p50 / p99 warm structured {wt:.3} / {wt99:.3} ms, Clarabel {ct:.3} / {ct99:.3} ms",
        cl_t.len()
    );
    let (a, a99) = med(&mut t_ipm);
    let (b, b99) = med(&mut t_cl);
    let (ia, _) = med(&mut it_ipm);
    let (ib, _) = med(&mut it_cl);
    println!("structured: p50 {a:.3} ms, p99 {a99:.3} ms, iterations p50 {ia}");
    println!("Clarabel:   p50 {b:.3} ms, p99 {b99:.3} ms, iterations p50 {ib}");
}

/// Clarabel's primal-dual solution of `socp` (x, z, s), to warm-start the structured method.
fn clarabel_iterate(
    socp: &tpdg::problem::assemble::Socp,
    sc: &tpdg::config::SolverConfig,
) -> Option<tpdg::solve::ipm::IpmSolution> {
    use clarabel::solver::SolverStatus as Cs;
    let settings = tpdg::solve::fixed::clarabel_settings(sc, 10.0);
    tpdg::solve::reuse::solve(socp, settings, |solver| {
        let sol = &solver.solution;
        (sol.status == Cs::Solved).then(|| tpdg::solve::ipm::IpmSolution {
            status: IpmStatus::Solved,
            x: sol.x.clone(),
            z: sol.z.clone(),
            s: sol.s.clone(),
            iterations: sol.iterations,
        })
    })
    .ok()
    .flatten()
}
