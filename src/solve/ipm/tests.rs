//! Cross-checks against Clarabel on the landing problem's own SOCPs.

use super::band::by_width;
use super::kkt::{MAX_BORDER, add_rows, sub_products};
use super::*;
use crate::config::Config;
use crate::problem::assemble::{Formulation, assemble, assemble_as};
use crate::problem::{Problem, Theta};
use crate::solve::fixed::{build_solution, extract, run_clarabel};
use crate::solve::search::{SearchOutcome, solve_free_tf};

fn nominal() -> (Config, Problem) {
    let cfg = Config::default();
    let theta = Theta::nominal()
        .validate(&cfg.limits)
        .expect("nominal theta");
    let p = Problem::new(&cfg, &theta);
    (cfg, p)
}

fn objective(socp: &crate::problem::assemble::Socp, x: &[f64]) -> f64 {
    socp.q.iter().zip(x).map(|(q, x)| q * x).sum()
}

/// The same optimum as Clarabel: the objective to 1e-7 relative (both stop at gaps of ~1e-8
/// relative), and the trajectory passes the full-problem checker exactly when Clarabel's does.
/// The decision vectors are not compared: where the relaxation is degenerate (xi_k above |u_k|
/// at nodes the objective does not separate) the optimum is not unique.
fn assert_agrees(p: &Problem, socp: &crate::problem::assemble::Socp, cfg: &Config) -> u32 {
    let ours = solve_socp(socp, &IpmSettings::default());
    assert!(
        matches!(ours.status, IpmStatus::Solved | IpmStatus::AlmostSolved),
        "{:?} after {} iterations",
        ours.status,
        ours.iterations
    );
    let Ok(theirs) = run_clarabel(socp, &cfg.solver, 10.0) else {
        panic!("Clarabel solves it");
    };
    let (a, b) = (objective(socp, &ours.x), objective(socp, &theirs.x));
    assert!(
        (a - b).abs() <= 1e-7 * b.abs(),
        "objective {a} vs Clarabel {b}"
    );
    let status = crate::solve::SolverStatus::Solved;
    let mine = build_solution(p, &extract(socp, &ours.x), status);
    let clarabel = build_solution(p, &extract(socp, &theirs.x), status);
    assert_eq!(
        mine.guard.passed, clarabel.guard.passed,
        "{:?}",
        mine.guard.failed
    );
    assert!((mine.fuel_kg - clarabel.fuel_kg).abs() <= 1e-6 * clarabel.fuel_kg);
    ours.iterations
}

/// The nominal problem's full-search optimum and its strategy's keep mask, dilated by one node
/// as the pipeline does.
fn optimum_and_keep(p: &Problem) -> (crate::solve::Solution, Vec<bool>) {
    let SearchOutcome::Optimal { solution, .. } = solve_free_tf(p, None).outcome else {
        panic!("nominal is feasible");
    };
    let keep = crate::solve::keep_mask(
        &crate::problem::Catalogue::new(p.n),
        &crate::solve::Strategy {
            fingerprint: String::new(),
            tight: solution.tight_bits(),
            tf_s: solution.tf_s,
            probabilities: None,
        },
        1,
    );
    (*solution, keep)
}

/// A keep mask of every entry but the state constraints (glideslope, speed): condensed, with
/// a small border, and the thrust bounds that make short final times infeasible.
fn controls_kept(p: &Problem) -> Vec<bool> {
    crate::problem::Catalogue::new(p.n)
        .entries()
        .map(|e| {
            !matches!(
                e.family,
                crate::problem::Family::Glideslope | crate::problem::Family::Velocity
            )
        })
        .collect()
}

#[test]
fn reduced_condensed_problem_matches_clarabel() {
    let (cfg, p) = nominal();
    let (solution, keep) = optimum_and_keep(&p);
    for tf in [solution.tf_s, 0.97 * solution.tf_s, 1.05 * solution.tf_s] {
        let socp = assemble(&p, tf, Some(&keep));
        assert_eq!(socp.formulation, Formulation::Condensed);
        assert_agrees(&p, &socp, &cfg);
        // The sparse formulation is left to Clarabel.
        let sparse = assemble_as(&p, tf, Some(&keep), Formulation::Sparse);
        assert_eq!(
            solve_socp(&sparse, &IpmSettings::default()).status,
            IpmStatus::Unstructured
        );
    }
}

#[test]
fn reduced_solves_through_the_structured_method_give_clarabels_answers() {
    let (cfg, p) = nominal();
    let (solution, keep) = optimum_and_keep(&p);
    // To the full tolerances (the early answer of a verified iterate is the next test's).
    let on = crate::config::SolverConfig {
        structured: true,
        accept_verified: false,
        ..cfg.reduced_solver()
    };
    let off = crate::config::SolverConfig {
        structured: false,
        ..on.clone()
    };
    for tf in [solution.tf_s, 1.02 * solution.tf_s] {
        let socp = assemble(&p, tf, Some(&keep));
        assert_eq!(socp.formulation, Formulation::Condensed);
        // The structured method converges here at the reduced solves' tolerances, so `a` is
        // its answer, not Clarabel's after a fallback.
        let st = IpmSettings::for_solver(&on);
        assert_eq!(solve_socp(&socp, &st).status, IpmStatus::Solved);
        let a = crate::solve::solve_fixed_tf_reduced(&p, tf, &keep, &on, 10.0);
        let b = crate::solve::solve_fixed_tf_reduced(&p, tf, &keep, &off, 10.0);
        let (a, b) = (
            a.solution().expect("structured"),
            b.solution().expect("Clarabel"),
        );
        assert!(a.guard.passed && b.guard.passed, "{:?}", b.guard.failed);
        assert!((a.fuel_kg - b.fuel_kg).abs() <= 1e-6 * b.fuel_kg);
        // The fuel slope comes from the duals: the two solvers' agree to the finite
        // difference's truncation (1e-6 of tf) and the tolerances.
        let (sa, sb) = (
            a.fuel_slope_kg_per_s.unwrap(),
            b.fuel_slope_kg_per_s.unwrap(),
        );
        assert!(
            (sa - sb).abs() <= 1e-3 * sb.abs().max(0.1),
            "slope {sa} vs {sb}"
        );
    }
}

#[test]
fn a_stage_out_of_range_is_refused_not_allocated() {
    let (_, p) = nominal();
    // Every entry but the state constraints: a small border, so only the stage check refuses.
    let keep = controls_kept(&p);
    let socp = assemble_as(&p, 40.0, Some(&keep), Formulation::Condensed);
    let mut stage = stages_of(&socp).expect("condensed");
    let good = ConeProgram {
        a: &socp.a,
        b: &socp.b,
        q: &socp.q,
        cones: &socp.cones,
        stage: &stage,
    };
    assert_ne!(
        solve(&good, &IpmSettings::default()).status,
        IpmStatus::Unstructured
    );
    stage[0] = usize::MAX;
    let prog = ConeProgram {
        a: &socp.a,
        b: &socp.b,
        q: &socp.q,
        cones: &socp.cones,
        stage: &stage,
    };
    assert_eq!(
        solve(&prog, &IpmSettings::default()).status,
        IpmStatus::Unstructured
    );
}

/// A reduced solve warm-started from the same request's solve of its pattern at a final time
/// 1 % away (`tpdg.reduced_warm_start`) is the structured method's from that point: fewer
/// iterations than Clarabel's solve of it, the same fuel (both stop at gaps of ~1e-9, the
/// checker's mass tolerance is coarser) and a verified trajectory. Outside a request's scope
/// there is no warm point, and the answer is Clarabel's, iteration for iteration.
#[test]
fn a_warm_started_follow_up_solve_gives_clarabels_answer_in_fewer_iterations() {
    let (cfg, p) = nominal();
    let (solution, keep) = optimum_and_keep(&p);
    let on = crate::config::SolverConfig {
        warm_start: true,
        structured: false,
        ..cfg.reduced_solver()
    };
    let off = crate::config::SolverConfig {
        warm_start: false,
        ..on.clone()
    };
    let solve = |sc: &crate::config::SolverConfig, tf: f64| {
        crate::solve::solve_fixed_tf_reduced(&p, tf, &keep, sc, 10.0)
            .solution()
            .cloned()
            .expect("optimal")
    };
    let (tf, next) = (solution.tf_s, 1.01 * solution.tf_s);
    let clarabel = solve(&off, next);
    let alone = solve(&on, next);
    assert_eq!(
        (alone.iterations, alone.fuel_kg),
        (clarabel.iterations, clarabel.fuel_kg),
        "no warm point outside a scope"
    );
    let warm = crate::solve::reuse::scoped(|| {
        solve(&on, tf);
        solve(&on, next)
    });
    assert!(warm.guard.passed, "{:?}", warm.guard.failed);
    assert!(
        warm.iterations < clarabel.iterations,
        "warm {} against Clarabel's {} iterations",
        warm.iterations,
        clarabel.iterations
    );
    assert!((warm.fuel_kg - clarabel.fuel_kg).abs() <= 1e-6 * clarabel.fuel_kg);
}

/// A reduced problem at too short a final time: the structured method returns a certificate of
/// primal infeasibility, as Clarabel finds it infeasible, and the duals it returns are one
/// checked here from scratch (z in the dual cones, |A'z|_inf at most [`INFEASIBLE_RATIO`] of
/// -b'z, so no x with |x|_1 below 1e6 is feasible). Through the fixed-tf solve with the method
/// first the verdict is the same as Clarabel's. Feasible problems never end so (the tests
/// above; the ratio stays above 1 / |x*|_1 there).
#[test]
fn an_infeasible_reduced_problem_gets_a_checked_certificate() {
    let (cfg, p) = nominal();
    let (solution, _) = optimum_and_keep(&p);
    // Every control constraint (the thrust bounds make short final times infeasible), no state
    // constraint: condensed.
    let keep = controls_kept(&p);
    let on = crate::config::SolverConfig {
        structured: true,
        warm_start: false,
        ..cfg.reduced_solver()
    };
    let off = crate::config::SolverConfig {
        structured: false,
        ..on.clone()
    };
    for tf in [0.5 * solution.tf_s, 0.8 * solution.tf_s] {
        let socp = assemble(&p, tf, Some(&keep));
        assert!(
            matches!(
                run_clarabel(&socp, &off, 10.0),
                Err(crate::solve::FixedOutcome::Infeasible { .. })
            ),
            "Clarabel finds tf = {tf} infeasible"
        );
        let ours = solve_socp(&socp, &IpmSettings::for_solver(&on));
        assert_eq!(ours.status, IpmStatus::Infeasible, "tf = {tf}");
        // The certificate, from the returned duals alone.
        let z = &ours.z;
        let mut atz = vec![0.0; socp.columns()];
        for (j, out) in atz.iter_mut().enumerate() {
            for k in socp.a.colptr[j]..socp.a.colptr[j + 1] {
                *out += socp.a.nzval[k] * z[socp.a.rowval[k]];
            }
        }
        let cert = -socp.b.iter().zip(z).map(|(b, z)| b * z).sum::<f64>();
        assert!(cert > 0.0, "-b'z = {cert}");
        assert!(norm_inf(&atz) <= INFEASIBLE_RATIO * cert);
        let mut row = 0;
        for cone in &socp.cones {
            match *cone {
                SupportedConeT::ZeroConeT(d) => row += d,
                SupportedConeT::NonnegativeConeT(d) => {
                    assert!(z[row..row + d].iter().all(|&v| v >= 0.0));
                    row += d;
                }
                SupportedConeT::SecondOrderConeT(d) => {
                    let tail = z[row + 1..row + d].iter().map(|v| v * v).sum::<f64>();
                    assert!(z[row] >= tail.sqrt(), "second-order dual at row {row}");
                    row += d;
                }
                _ => panic!("the reduced problems have no other cones"),
            }
        }
        let verdict = crate::solve::solve_fixed_tf_reduced(&p, tf, &keep, &on, 10.0);
        let crate::solve::FixedOutcome::Infeasible { reason, iterations } = verdict else {
            panic!("{verdict:?}");
        };
        assert!(
            reason.contains("structured method's certificate"),
            "{reason}"
        );
        assert_eq!(iterations, ours.iterations);
    }
}

/// A warm follow-up solve that neither converges nor certifies infeasibility (here cut off by a
/// three-iteration cap) goes to Clarabel for its verdict, unless the caller said it needs none
/// (`warm_verdict_optional`, the final-time correction's steps, which treat every final time
/// without a verified answer alike): then it ends as `Failed` at once, naming why, and so does
/// a cold one. A warm solve that converges is unaffected by the flag.
#[test]
fn an_unsettled_warm_solve_asks_clarabel_only_when_a_verdict_is_needed() {
    let (cfg, p) = nominal();
    let (solution, keep) = optimum_and_keep(&p);
    let on = crate::config::SolverConfig {
        warm_start: true,
        structured: true,
        ..cfg.reduced_solver()
    };
    let (tf, next) = (solution.tf_s, 1.01 * solution.tf_s);
    let follow_up = |sc: crate::config::SolverConfig| {
        crate::solve::reuse::scoped(|| {
            let first = crate::solve::solve_fixed_tf_reduced(&p, tf, &keep, &on, 10.0);
            assert!(first.solution().is_some(), "{first:?}");
            crate::solve::solve_fixed_tf_reduced(&p, next, &keep, &sc, 10.0)
        })
    };
    let capped = |optional: bool| crate::config::SolverConfig {
        max_iter: 3,
        warm_verdict_optional: optional,
        ..on.clone()
    };
    let crate::solve::FixedOutcome::Failed { reason } = follow_up(capped(true)) else {
        panic!("a capped warm solve with no verdict asked fails");
    };
    assert!(reason.contains("no verdict asked"), "{reason}");
    // Clarabel's own verdict under the same cap, whatever it is, is not the method's.
    if let crate::solve::FixedOutcome::Failed { reason } = follow_up(capped(false)) {
        assert!(!reason.contains("no verdict asked"), "{reason}");
    }
    // A cold solve (no warm point: the first of a pattern) under the same cap, likewise.
    let cold = crate::solve::reuse::scoped(|| {
        crate::solve::solve_fixed_tf_reduced(&p, next, &keep, &capped(true), 10.0)
    });
    let crate::solve::FixedOutcome::Failed { reason } = cold else {
        panic!("a capped cold solve with no verdict asked fails: {cold:?}");
    };
    assert!(
        reason.contains("cold") && reason.contains("no verdict asked"),
        "{reason}"
    );
    let settled = follow_up(crate::config::SolverConfig {
        warm_verdict_optional: true,
        ..on.clone()
    });
    let settled = settled
        .solution()
        .expect("a converging warm solve still answers");
    assert!(settled.guard.passed, "{:?}", settled.guard.failed);
}

#[test]
fn a_verified_almost_solved_iterate_ends_the_solve_early_and_a_rejected_one_does_not() {
    // The pipeline's test is the full-problem checker: the first iterate within the
    // almost-solved tolerances that it passes is the answer, fuel within a millionth of the
    // full-tolerance optimum (the tolerance's gap); one it rejects changes nothing.
    let (cfg, p) = nominal();
    let (solution, keep) = optimum_and_keep(&p);
    let st = IpmSettings::for_solver(&cfg.reduced_solver());
    for tf in [solution.tf_s, 1.02 * solution.tf_s] {
        let socp = assemble(&p, tf, Some(&keep));
        let full = solve_socp(&socp, &st);
        assert_eq!(full.status, IpmStatus::Solved);
        let mut asked = 0;
        let mut reject = |_: &[f64]| {
            asked += 1;
            false
        };
        let rejected = solve_socp_from(&socp, &st, None, Some(&mut reject));
        assert_eq!(asked, 1, "asked once per solve");
        assert_eq!(rejected.status, IpmStatus::Solved);
        assert_eq!(rejected.iterations, full.iterations);
        assert_eq!(rejected.x, full.x);
        let mut check = |x: &[f64]| {
            build_solution(
                &p,
                &extract(&socp, x),
                crate::solve::SolverStatus::AlmostSolved,
            )
            .guard
            .passed
        };
        let early = solve_socp_from(&socp, &st, None, Some(&mut check));
        assert_eq!(early.status, IpmStatus::AlmostSolved);
        assert!(
            early.iterations < full.iterations,
            "{} iterations against {}",
            early.iterations,
            full.iterations
        );
        let status = crate::solve::SolverStatus::AlmostSolved;
        let (a, b) = (
            build_solution(&p, &extract(&socp, &early.x), status),
            build_solution(&p, &extract(&socp, &full.x), status),
        );
        assert!(a.guard.passed);
        assert!(
            (a.fuel_kg - b.fuel_kg).abs() <= 1e-6 * b.fuel_kg,
            "fuel {} against {}",
            a.fuel_kg,
            b.fuel_kg
        );
        // Through the fixed-tf solve as the pipeline runs it: the early answer, and its fuel
        // slope from the less converged duals within 1e-3 kg/s of the full solve's. The
        // correction's Newton step divides the slope by the fuel's curvature in tf (0.33
        // kg/s^2 here: fixed-tf fuels 211.010 / 210.238 / 210.782 kg at tf* - 2, tf*, tf* + 2
        // s), so such an error moves its final time by 3 ms and its fuel by e^2 / (2 c) =
        // 1.5e-6 kg.
        let pipeline = cfg.reduced_solver();
        assert!(pipeline.accept_verified);
        let full_cfg = crate::config::SolverConfig {
            accept_verified: false,
            ..pipeline.clone()
        };
        let a = crate::solve::solve_fixed_tf_reduced(&p, tf, &keep, &pipeline, 10.0);
        let b = crate::solve::solve_fixed_tf_reduced(&p, tf, &keep, &full_cfg, 10.0);
        let (a, b) = (a.solution().expect("early"), b.solution().expect("full"));
        assert_eq!(a.solver_status, crate::solve::SolverStatus::AlmostSolved);
        assert_eq!(b.solver_status, crate::solve::SolverStatus::Solved);
        assert!(a.iterations < b.iterations);
        assert!((a.fuel_kg - b.fuel_kg).abs() <= 1e-6 * b.fuel_kg);
        let (sa, sb) = (
            a.fuel_slope_kg_per_s.unwrap(),
            b.fuel_slope_kg_per_s.unwrap(),
        );
        assert!((sa - sb).abs() <= 1e-3, "slope {sa} vs {sb}");
    }
}

/// Each fixed-width kernel of the border (padded to its width with zero columns) gives the
/// plain loops' values for a border of every size up to `MAX_BORDER`: the Schur
/// complement's row (`add_rows`) and the correction of the band's solution
/// (`sub_products`).
#[test]
fn the_border_kernels_give_the_plain_loops_values_at_every_width() {
    let positions = 25;
    for d in 1..=MAX_BORDER {
        let dp = d.div_ceil(8) * 8;
        let mut y = vec![0.0; positions * dp];
        for p in 0..positions {
            for r in 0..d {
                y[p * dp + r] = (((p * 13 + r * 7) % 17) as f64 - 8.0) / 9.0;
            }
        }
        let row: Vec<(usize, f64)> = (0..positions)
            .step_by(3)
            .map(|p| (p, 0.5 - (p % 4) as f64 * 0.3))
            .collect();
        let g: Vec<f64> = (0..d).map(|r| (r as f64 * 0.7).cos()).collect();
        let (mut out, mut plain) = (vec![0.25; d], vec![0.25; d]);
        let mut u: Vec<f64> = (0..positions).map(|p| p as f64 * 0.1).collect();
        let mut u_plain = u.clone();
        by_width!(dp, K => {
            add_rows::<K>(&row, &y, &mut out);
            sub_products::<K>(&y, &g, &mut u);
        }, _ => unreachable!("width {dp}"));
        for &(p, v) in &row {
            for r in 0..d {
                plain[r] += v * y[p * dp + r];
            }
        }
        for (p, u) in u_plain.iter_mut().enumerate() {
            *u -= (0..d).map(|r| y[p * dp + r] * g[r]).sum::<f64>();
        }
        // Sums in another order: equal to rounding (the terms are O(1), a few dozen each).
        for r in 0..d {
            assert!((out[r] - plain[r]).abs() <= 1e-13, "d {d} column {r}");
        }
        for p in 0..positions {
            assert!((u[p] - u_plain[p]).abs() <= 1e-13, "d {d} position {p}");
        }
    }
}
