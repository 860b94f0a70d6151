//! The T-PDG pipeline: an oracle strategy takes the reduced path at full-search fuel; corrupted
//! strategies are repaired or fall back, and never produce an unverified trajectory.

use tpdg::dataset::{Distribution, Drawer, ThetaSampler};
use tpdg::predict::{
    FixedPredictor, NoPredictor, OnnxPredictor, OraclePredictor, PerturbPredictor, Strategy,
};
use tpdg::problem::assemble::Formulation;
use tpdg::solve::{Path, SearchOutcome, SolveResponse, Status, solve_free_tf, solve_tpdg};
use tpdg::{Config, Problem, Theta};

fn problem(theta: &Theta) -> Problem {
    let cfg = Config::default();
    Problem::new(&cfg, &theta.validate(&cfg.limits).expect("valid theta"))
}

/// The default config, the shipped models and the flight distribution's drawer for `seed`.
fn flight_draws(seed: u64) -> (Config, OnnxPredictor, Drawer) {
    let cfg = Config::default();
    let onnx = OnnxPredictor::embedded(&cfg).expect("shipped models");
    let drawer = Drawer::new(Distribution::Flight, seed, &cfg);
    (cfg, onnx, drawer)
}

/// [`flight_draws`] with the coarse grid's check of short re-plans off
/// (`tpdg.coarse_edge_nodes = 0`): for the tests of what answers a re-plan when that check
/// does not (it gives up, or the coarse grid is feasible where the full one is not), and of the
/// correction's own solves (the check adds one coarse solve or more to a re-plan under
/// `tpdg.coarse_edge_below_s`).
fn flight_draws_without_coarse_check(seed: u64) -> (Config, OnnxPredictor, Drawer) {
    let (mut cfg, onnx, drawer) = flight_draws(seed);
    cfg.tpdg.coarse_edge_nodes = 0;
    (cfg, onnx, drawer)
}

/// Draw `i` of `drawer` answered under each of two configurations (a feature on and off), for
/// the tests that a feature changes no answer; `None` when the draw is no valid request.
fn answers_under(
    drawer: &Drawer,
    onnx: &OnnxPredictor,
    i: u64,
    configs: [&Config; 2],
) -> Option<[SolveResponse; 2]> {
    let answer = |cfg: &Config| Some(solve_tpdg(&drawer.draw(i).problem(cfg)?, onnx, None));
    Some([answer(configs[0])?, answer(configs[1])?])
}

/// The full search's optimum of `p`, which must be feasible (`what` names it in the panic).
fn full_optimum(p: &Problem, what: &str) -> tpdg::solve::Solution {
    let SearchOutcome::Optimal { solution, .. } = solve_free_tf(p, None).outcome else {
        panic!("{what}: feasible");
    };
    *solution
}

/// T-PDG's answer to `p`, asserted verified and on the fast path (`reduced` only when
/// `first_try`, else `reduced` or `repaired`; `what` names it in the messages): its fuel gap to
/// `fuel` (the full search's), relative, and its solves.
fn fast_path_gap(
    p: &Problem,
    onnx: &OnnxPredictor,
    fuel: f64,
    first_try: bool,
    what: &str,
) -> (f64, usize) {
    let r = solve_tpdg(p, onnx, None);
    if first_try {
        assert_eq!(r.path, Path::Reduced, "{what}");
    } else {
        assert!(matches!(r.path, Path::Reduced | Path::Repaired), "{what}");
    }
    let sol = r.solution.as_ref().expect("an answer");
    assert!(sol.guard.passed, "{what}");
    ((sol.fuel_kg - fuel) / fuel, r.solves)
}

/// A re-plan far off its plan, `p` (its time to go asserted under 75 % of tf*): the full
/// search's optimum and T-PDG's answer, asserted repaired (on the fast path, after more than
/// one final time) and verified (`what` names it in the messages).
fn far_off_answer(
    p: &Problem,
    onnx: &OnnxPredictor,
    what: &str,
) -> (tpdg::solve::Solution, SolveResponse) {
    let hint = p.tf_hint_s.expect("a re-plan with its previous plan");
    let best = full_optimum(p, what);
    assert!(
        hint < 0.75 * best.tf_s,
        "{what}: {hint} s to go, tf* {}",
        best.tf_s
    );
    let r = solve_tpdg(p, onnx, None);
    assert_eq!(r.path, Path::Repaired, "{what}");
    let sol = r.solution.as_ref().expect("an answer");
    assert!(sol.guard.passed, "{what}");
    (best, r)
}

/// Feasible draws of the paper's sampler with their full-search optimum (fuel) and strategy.
fn feasible_cases(seed: u64, count: usize) -> Vec<(Problem, f64, Strategy)> {
    let sampler = ThetaSampler::paper(seed);
    let mut out = Vec::new();
    let mut i = 0;
    while out.len() < count {
        let p = problem(&sampler.draw(i));
        i += 1;
        if let SearchOutcome::Optimal {
            solution,
            fuel_bound_kg,
            ..
        } = solve_free_tf(&p, None).outcome
        {
            // Skip the rare draws whose relaxation is not lossless at tf*: their answer comes
            // from the lossless rounds (extra constraints), not the relaxation optimum an
            // oracle strategy encodes.
            if solution.fuel_kg > fuel_bound_kg + 1e-9 {
                continue;
            }
            let s = Strategy::of_solution(&p, &solution);
            out.push((p, solution.fuel_kg, s));
        }
    }
    out
}

#[test]
fn oracle_strategy_takes_the_reduced_path_at_full_fuel() {
    for (p, fuel, strategy) in feasible_cases(31, 24) {
        let r = solve_tpdg(&p, &FixedPredictor(strategy.clone()), None);
        assert_eq!(r.status, Status::Optimal);
        assert_eq!(r.path, Path::Reduced, "{:?}", p.theta);
        let pipe = r.pipeline.as_ref().unwrap();
        assert_eq!(pipe.repair_rounds, 0);
        assert_eq!(r.solves, 1);
        let sol = r.solution.as_ref().unwrap();
        assert!(
            ((sol.fuel_kg - fuel) / fuel).abs() <= 1e-6,
            "fuel {} vs full {fuel}",
            sol.fuel_kg
        );
        assert!(sol.guard.passed);
        assert_eq!(sol.strategy.predicted_tf_s, Some(strategy.tf_s));
        // The reduced problem is genuinely smaller than the full one.
        let (red, full) = (pipe.reduced_size.unwrap(), pipe.full_size);
        assert!(
            red.rows < full.rows && red.cones < full.cones,
            "{red:?} vs {full:?}"
        );
    }
}

#[test]
fn corrupted_strategies_never_return_unverified_trajectories() {
    let cases = feasible_cases(47, 50);
    let mut paths = std::collections::BTreeMap::<String, usize>::new();
    for (ci, (p, fuel, strategy)) in cases.iter().enumerate() {
        for (j, flips) in [1usize, 5, 20, 100].into_iter().enumerate() {
            // tf shifted deterministically across -10 % .. +10 %.
            let shift = -0.10 + 0.20 * (((ci * 4 + j) * 37) % 101) as f64 / 100.0;
            let pred = PerturbPredictor {
                inner: FixedPredictor(strategy.clone()),
                flips,
                tf_shift_rel: shift,
                seed: (ci * 4 + j) as u64,
            };
            let r = solve_tpdg(p, &pred, None);
            *paths
                .entry(format!("{flips} flips: {:?}", r.path))
                .or_default() += 1;
            // Every case is feasible (the full search found an optimum), so the answer must be
            // a verified trajectory, never infeasible.
            assert_eq!(
                r.status,
                Status::Optimal,
                "{:?} flips {flips} shift {shift}: {:?}",
                p.theta,
                r.reason
            );
            let sol = r.solution.as_ref().unwrap();
            assert!(sol.guard.passed);
            let check = tpdg::solve::check(p, &sol.trajectory).unwrap();
            assert!(check.passed, "independent re-check failed: {check:?}");
            // A relaxation of the same problem cannot beat the full optimum by more than
            // solver accuracy, and the tf error costs fuel only in one direction.
            assert!(
                sol.fuel_kg >= fuel * (1.0 - 1e-6),
                "fuel {} below the optimum {fuel}",
                sol.fuel_kg
            );
        }
    }
    eprintln!("paths taken: {paths:#?}");
    let count = |path: &str| {
        paths
            .iter()
            .filter(|(k, _)| k.ends_with(path))
            .map(|(_, v)| v)
            .sum::<usize>()
    };
    // Corruption must actually exercise repair and fallback, not only the easy path.
    assert!(count("Repaired") > 0, "{paths:?}");
}

#[test]
fn infeasible_theta_is_reported_infeasible_by_the_fallback() {
    let theta = Theta {
        r0: vec![100.0, 100.0, 300.0],
        v0: vec![0.0, 0.0, -130.0],
        ..Theta::nominal()
    };
    let p = problem(&theta);
    for r in [
        solve_tpdg(&p, &OraclePredictor, None),
        solve_tpdg(&p, &NoPredictor, None),
    ] {
        assert_eq!(r.status, Status::Infeasible);
        assert_eq!(
            r.path,
            Path::Full,
            "no strategy to read off: the full search answers"
        );
        // Certified from the start: the full search answers without a solve.
        assert!(
            r.reason
                .as_deref()
                .unwrap_or("")
                .contains("no safe landing")
        );
        assert!(r.solution.is_none());
    }
    // A strategy (e.g. from a model) for an infeasible theta: reduced solves fail, the full
    // search confirms infeasibility.
    let nominal = problem(&Theta::nominal());
    let s = OraclePredictor::strategy(&nominal).unwrap();
    let r = solve_tpdg(&p, &FixedPredictor(s), None);
    assert_eq!(r.status, Status::Infeasible);
    assert_eq!(r.path, Path::Fallback);
    assert!(r.timings_ms.fallback > 0.0);
}

#[test]
fn wrong_layout_strategy_falls_back_with_a_reason() {
    let p = problem(&Theta::nominal());
    let mut s = OraclePredictor::strategy(&p).unwrap();
    s.fingerprint = "0123456789abcdef".into();
    let r = solve_tpdg(&p, &FixedPredictor(s), None);
    assert_eq!(r.status, Status::Optimal);
    assert_eq!(r.path, Path::Fallback);
    assert!(r.reason.unwrap().contains("layout"));
}

#[test]
fn no_predictor_is_the_full_search() {
    let p = problem(&Theta::nominal());
    let r = solve_tpdg(&p, &NoPredictor, None);
    assert_eq!(r.path, Path::Full);
    assert!((r.solution.unwrap().tf_s - 46.585).abs() < 0.01);
}

/// The fuel slope a reduced solve reports (duals and one re-assembly, no solve) is the
/// derivative of the fixed-tf optimum's fuel: it matches a central difference of two re-solves
/// 0.05 s either side. Tolerance: the solver's 1e-9 objective tolerance puts ~1e-6 kg of noise
/// on each fuel, 2e-5 kg/s on the difference quotient; its truncation error (F''' h^2 / 6) is
/// far below that; 2 % relative plus 2e-3 kg/s absolute leaves room for both.
#[test]
fn fuel_slope_from_the_duals_matches_the_derivative_of_the_fuel() {
    use tpdg::solve::solve_fixed_tf_reduced;
    let mut checked = 0;
    for ((p, _, strategy), reduced) in feasible_cases(61, 6)
        .into_iter()
        .zip([false, true].into_iter().cycle())
    {
        // Both formulations: the full problem (sparse) and the strategy's reduced one
        // (condensed).
        let keep = if reduced {
            tpdg::solve::keep_mask(&p.catalogue(), &strategy, 1)
        } else {
            vec![true; p.catalogue().len()]
        };
        let solver = p.config.reduced_solver();
        let fuel_at = |tf: f64| {
            solve_fixed_tf_reduced(&p, tf, &keep, &solver, 5.0)
                .solution()
                .cloned()
        };
        for rel in [0.93, 1.06] {
            let tf = strategy.tf_s * rel;
            let (Some(mid), Some(a), Some(b)) =
                (fuel_at(tf), fuel_at(tf - 0.05), fuel_at(tf + 0.05))
            else {
                continue;
            };
            if !(mid.guard.passed && a.guard.passed && b.guard.passed) {
                // The strategy of tf* need not hold this far from it (the pipeline would
                // repair); only verified solutions carry a slope.
                assert!(mid.guard.passed || mid.fuel_slope_kg_per_s.is_none());
                continue;
            }
            let slope = mid
                .fuel_slope_kg_per_s
                .expect("a verified reduced solve has a slope");
            let fd = (b.fuel_kg - a.fuel_kg) / 0.1;
            eprintln!(
                "reduced {reduced} tf {tf:.3} (tf* {:.3}): slope {slope:.6} fd {fd:.6}",
                strategy.tf_s
            );
            checked += 1;
            assert!(
                (slope - fd).abs() <= 0.02 * fd.abs() + 2e-3,
                "tf {tf}: slope {slope} kg/s, finite difference {fd} kg/s"
            );
        }
    }
    assert!(
        checked >= 2,
        "only {checked} final times feasible on both sides"
    );
}

/// A predicted tf off the optimum by 4 % (several times the models' typical error, 0.2 to
/// 0.8 % of the fuel lost): the correction's few extra reduced solves bring the fuel to within
/// 0.01 % of the full search's on most draws (21 of these 24 when written; the others start
/// from a tf the schedule moved, or a steep fuel curve, and still gain), and never make it worse;
/// at the exact tf* (the oracle test above) it spends nothing.
#[test]
fn a_final_time_off_the_optimum_is_corrected_by_the_fuel_slope() {
    let (mut worse, mut n) = (0, 0);
    for (p, fuel, strategy) in feasible_cases(67, 12) {
        for rel in [0.96, 1.04] {
            let off = Strategy {
                tf_s: strategy.tf_s * rel,
                ..strategy.clone()
            };
            let r = solve_tpdg(&p, &FixedPredictor(off.clone()), None);
            let mut plain = p.clone();
            plain.config.tpdg.tf_correction = false;
            let r0 = solve_tpdg(&plain, &FixedPredictor(off), None);
            let (Some(sol), Some(sol0)) = (r.solution.as_ref(), r0.solution.as_ref()) else {
                continue;
            };
            assert!(sol.guard.passed);
            let (gap, gap0) = ((sol.fuel_kg - fuel) / fuel, (sol0.fuel_kg - fuel) / fuel);
            n += 1;
            worse += usize::from(gap > 1e-4);
            assert!(gap <= gap0 + 1e-9, "corrected {gap} vs uncorrected {gap0}");
            assert!(r.solves <= r0.solves + p.config.tpdg.tf_correction_max_solves);
        }
    }
    assert!(n >= 20, "{n} cases");
    assert!(
        worse * 6 <= n,
        "{worse} of {n} corrected answers more than 0.01 % off the optimum"
    );
}

/// A first final time half again as long as tf* (paper draw 113 of seed 20261213 had its model
/// tf 55 % long): the correction's steps grow while the curvature asks for more than the cap and
/// every step verifies, so the answer comes within 0.1 % of the optimum's fuel in the
/// correction's solves. With steps held at the cap (3 % of tf) the six solves stopped about 25 %
/// long (draw 113: 7.4 % more fuel).
#[test]
fn a_final_time_far_long_of_the_optimum_is_corrected_in_growing_steps() {
    let mut n = 0;
    for (p, fuel, strategy) in feasible_cases(67, 6) {
        let off = Strategy {
            tf_s: strategy.tf_s * 1.5,
            ..strategy.clone()
        };
        let r = solve_tpdg(&p, &FixedPredictor(off), None);
        let Some(sol) = r.solution.as_ref() else {
            continue;
        };
        assert!(sol.guard.passed);
        n += 1;
        let gap = (sol.fuel_kg - fuel) / fuel;
        assert!(
            gap < 1e-3,
            "tf* {:.2} s, answered at {:.2} s: {:.3} % over the optimum in {} solves",
            strategy.tf_s,
            sol.tf_s,
            100.0 * gap,
            r.solves
        );
    }
    assert!(n >= 5, "{n} answered");
}

/// Re-plans a few seconds before touchdown (draws of the flight distribution, seed 2024, tf* 3.3
/// to 7.8 s), where tf* is most often the shortest feasible final time: the previous plan's time
/// to go is 0.3 to 2.6 % short of it on draws 211, 214, 226, 55 (infeasible there) and 0.01 to
/// 0.05 % long on draws 20, 89. Under `tpdg.near_touchdown_s` the first final time tried is 3 %
/// above the time to go (`tpdg.near_touchdown_tf_rel`), on the feasible side in both cases, so
/// the first reduced solve is feasible; the correction then tries the time to go itself (its
/// probe) and bisects toward the edge. Before, the short ones needed 2 to 3 final times (and
/// before that cost 0.6 to 49.9 % more fuel); now each is answered from its first final time,
/// all but 226 (one repair round) at the first try, within 0.1 % of the full search's fuel (the
/// issue's p99 bound; measured 0.001 to 0.029 %, `examples/tf_gap.rs`).
#[test]
fn a_replan_near_touchdown_is_answered_from_its_first_final_time_near_the_optimum() {
    let (cfg, onnx, drawer) = flight_draws(2024);
    for (i, short, first_try) in [
        (211, true, true),
        (214, true, true),
        (55, true, true),
        (226, true, false),
        (20, false, true),
        (89, false, true),
    ] {
        let p = drawer.draw(i).problem(&cfg).expect("valid draw");
        let hint = p.tf_hint_s.expect("a re-plan with its previous plan");
        assert!(hint < cfg.tpdg.near_touchdown_s, "draw {i}: {hint} s to go");
        let solution = full_optimum(&p, &format!("draw {i}"));
        assert_eq!(
            hint < solution.tf_s,
            short,
            "draw {i}: time to go {hint} vs tf* {}",
            solution.tf_s
        );
        let r = solve_tpdg(&p, &onnx, None);
        let sol = r.solution.as_ref().expect("an answer");
        assert!(sol.guard.passed, "draw {i}");
        let expected = if first_try {
            Path::Reduced
        } else {
            Path::Repaired
        };
        assert_eq!(r.path, expected, "draw {i}");
        assert_eq!(r.pipeline.as_ref().unwrap().tf_attempts, 1, "draw {i}");
        let gap = (sol.fuel_kg - solution.fuel_kg) / solution.fuel_kg;
        assert!(gap <= 1e-3, "draw {i}: fuel gap {:.4} %", 100.0 * gap);
    }
}

/// Re-plans far off their plan (flight draws 181 and 218 of seed 20261218: after seconds of
/// disturbance and execution error the previous plan's time to go is 29 and 39 % short of
/// tf*, the model's tf 22 and 21 %): every final time of the first tries, the longest
/// included (time to go + 30 %, model tf + 10 %), is infeasible. `tpdg.replan_expand_rel` then
/// tries longer ones before the full search, and the correction walks the answer back toward
/// tf* (bounded below by the failed tries): on the fast path (not the full search), above
/// every first try, within 0.1 % of the full search's fuel (measured 0.0006 and 0.0013 %,
/// `examples/tf_gap.rs`). Without the expansion both fall back to the full search. With the
/// coarse grid's check off: with it, the first reduced solve already goes to a feasible final
/// time (218 answered at the first try, 181 after one repair), and the expansion is what
/// answers when the check gives up.
#[test]
fn a_replan_far_off_its_plan_is_answered_from_longer_final_times_on_the_fast_path() {
    let (cfg, onnx, drawer) = flight_draws_without_coarse_check(20261218);
    let mut no_expand = cfg.clone();
    no_expand.tpdg.replan_expand_rel.clear();
    for i in [181, 218] {
        let p = drawer.draw(i).problem(&cfg).expect("valid draw");
        let hint = p.tf_hint_s.expect("a re-plan with its previous plan");
        let (solution, r) = far_off_answer(&p, &onnx, &format!("draw {i}"));
        let sol = r.solution.as_ref().expect("an answer");
        let model_tf = sol.strategy.predicted_tf_s.expect("the model's tf");
        let t = &cfg.tpdg;
        let rels = if hint < t.near_touchdown_s {
            &t.near_touchdown_tf_rel
        } else {
            &t.previous_plan_tf_rel
        };
        let most = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
        let longest_first =
            (hint * (1.0 + most(rels))).max(model_tf * (1.0 + most(&t.tf_schedule_rel)));
        assert!(
            longest_first < solution.tf_s,
            "draw {i}: {longest_first} s tried first"
        );
        assert!(
            sol.tf_s > longest_first,
            "draw {i}: answered at {} s",
            sol.tf_s
        );
        let gap = (sol.fuel_kg - solution.fuel_kg) / solution.fuel_kg;
        assert!(gap <= 1e-3, "draw {i}: fuel gap {:.4} %", 100.0 * gap);

        let q = drawer.draw(i).problem(&no_expand).expect("valid draw");
        let r = solve_tpdg(&q, &onnx, None);
        assert_eq!(r.path, Path::Fallback, "draw {i} without the expansion");
    }
}

/// Two faults of the final-time correction on flight draws of seed 777 (`examples/tf_gap.rs`),
/// each fixed and each shown broken with its fix turned off:
///
/// - draws 59 and 226 (tf* 15.8 and 19.9 s, answered first at the time to go, 0.8 and 0.6 %
///   long): every step toward tf* meets final times where the relaxation is not lossless (the
///   checker finds thrust below rho_min, no dropped constraint violated). The reduced problem
///   there gets the full search's lossless round (`tpdg.reduced_lossless_rounds`), so the steps
///   verify and reach tf*; without it the answer stays at its first tf, 0.29 and 0.36 % over
///   the full search's fuel. (Both now reach tf* without the round too: the steps below a time
///   to go that verified at once are capped at `tpdg.probe_step_rel`, and the capped steps
///   pass clear of their lossy final times; the contrast is with both off, on draw 226 only:
///   with the cubic steps inside the correction's bracket, draw 59 ends 0.011 % over with
///   both off, against 0.29 % before them.)
/// - draws 154 and 245 (tf* 7.2 and 6.2 s, near touchdown, the time to go 0.36 and 1.25 % long
///   of tf*, which is the feasible edge): once the time to go verified, the steps below it are
///   capped at `tpdg.probe_step_rel` of tf (0.5 %); with the old 0.5 s cap (7 and 8 % of tf)
///   the first step lands far below the edge and the bisection back never reaches
///   it within the correction's solves (0.13 % over on draw 154). Since the correction
///   bisects toward the full-thrust bound on the feasible edge instead
///   (`the_full_thrust_bound_keeps_the_correction_near_the_feasible_edge`), draw 154 ends
///   0.0044 % over with the old cap as well, so no contrast is asserted there; the capped
///   steps' fewer solves are asserted in
///   `a_replan_answered_at_its_time_to_go_steps_below_it_in_small_steps`.
///
/// The bound: 0.05 %, half the p99 gap (measured with both on: 0.0014, 0.0034, 0.0067,
/// 0.0061 %; the correction stops once it bounds the remaining gain below 0.01 %).
#[test]
fn the_correction_reaches_tf_across_lossy_final_times_and_down_to_the_feasible_edge() {
    let (cfg, onnx, drawer) = flight_draws(777);
    let mut no_rounds = cfg.clone();
    no_rounds.tpdg.reduced_lossless_rounds = 0;
    let mut neither = no_rounds.clone();
    neither.tpdg.probe_step_rel = 0.99;
    let gap = |c: &Config, i: u64, fuel: f64| {
        let p = drawer.draw(i).problem(c).expect("valid draw");
        fast_path_gap(&p, &onnx, fuel, false, &format!("draw {i}")).0
    };
    // Draw 245 is within 0.1 % without the fix too (0.084 %), and draws 59 and 154 now
    // (above): no contrast asserted there.
    let cases = [(59, None), (226, Some(&neither)), (154, None), (245, None)];
    for (i, off) in cases {
        let p = drawer.draw(i).problem(&cfg).expect("valid draw");
        let fuel = full_optimum(&p, &format!("draw {i}")).fuel_kg;
        let on = gap(&cfg, i, fuel);
        assert!(on <= 5e-4, "draw {i}: fuel gap {:.4} %", 100.0 * on);
        if let Some(off) = off {
            let without = gap(off, i, fuel);
            assert!(
                without > 1e-3,
                "draw {i} without the fix: fuel gap {:.4} %",
                100.0 * without
            );
        }
    }
}

/// Re-plans answered at once at their time to go, 0.18 and 0.19 % above tf* (flight draws 11
/// and 43 of seed 31337, tf* 14.42 and 14.78 s). Toward shorter final times the fuel falls at
/// about 1.5 kg/s down to tf*, where it meets the feasible edge's steep wall (slopes of -30 to
/// -70 kg/s a few hundredths of a second below). The time to go verified, so the correction's
/// steps below it are capped at `tpdg.probe_step_rel` (0.5 % of tf): 4 and 3 solves in all
/// (6 and 5 before the cubic steps inside the correction's bracket). With the prior curvature's
/// Newton step instead (0.22 s, past the edge) and the way back (`probe_step_rel = 0.99`, the
/// behaviour before), 5 and 5 (7 and 7 before the cubic steps). Both end within 0.01 % of the
/// full search's fuel (measured 0.0014 and 0.0003 % capped, 0.0021 and 0.0000 % wide;
/// `examples/tf_gap.rs`).
#[test]
fn a_replan_answered_at_its_time_to_go_steps_below_it_in_small_steps() {
    let (cfg, onnx, drawer) = flight_draws(31337);
    let mut wide_steps = cfg.clone();
    wide_steps.tpdg.probe_step_rel = 0.99;
    for i in [11, 43] {
        let p = drawer.draw(i).problem(&cfg).expect("valid draw");
        let hint = p.tf_hint_s.expect("a re-plan with its previous plan");
        let solution = full_optimum(&p, &format!("draw {i}"));
        let (tf, fuel) = (solution.tf_s, solution.fuel_kg);
        assert!(
            hint > tf && hint < 1.005 * tf,
            "draw {i}: {hint} s to go, tf* {tf}"
        );
        let answer = |c: &Config| {
            let p = drawer.draw(i).problem(c).expect("valid");
            fast_path_gap(&p, &onnx, fuel, true, &format!("draw {i}"))
        };
        let (gap, solves) = answer(&cfg);
        let (gap_wide, solves_wide) = answer(&wide_steps);
        for (g, how) in [(gap, "capped"), (gap_wide, "wide")] {
            assert!(g <= 1e-4, "draw {i}, {how}: fuel gap {:.4} %", 100.0 * g);
        }
        assert!(
            solves < solves_wide,
            "draw {i}: {solves} solves capped, {solves_wide} with wide steps"
        );
    }
}

/// Re-plans whose tf* is the foot of the feasible edge's steep fuel wall, a fraction of a per
/// cent below their time to go: once a step lands on the wall, the next goes to the cubic
/// through the bracket's ends (nearer the tangents' meeting point on so steep a bracket) and
/// stops when the cubic leaves less than the minimum gain. Stepping to the tangents' meeting
/// point crept up the wall: draws 11, 43, 77 and 104 of seed 31337 took 6, 5, 5 and 5 solves
/// (`cargo run --release --example tf_gap -- 31337 300`, before the cubic steps); now at most 4,
/// each within 0.01 % of the full search's fuel. Counted with the coarse grid's check off (it
/// adds its own coarse solve to each of these re-plans under 25 s to go).
#[test]
fn the_correction_finds_the_foot_of_the_feasible_edges_wall_in_few_solves() {
    let (cfg, onnx, drawer) = flight_draws_without_coarse_check(31337);
    for i in [11, 43, 77, 104] {
        let p = drawer.draw(i).problem(&cfg).expect("valid draw");
        let what = format!("draw {i}");
        let fuel = full_optimum(&p, &what).fuel_kg;
        let (gap, solves) = fast_path_gap(&p, &onnx, fuel, true, &what);
        assert!(gap <= 1e-4, "draw {i}: fuel gap {:.4} %", 100.0 * gap);
        assert!(solves <= 4, "draw {i}: {solves} solves");
    }
}

/// Re-plans answered at once at their time to go, 0.31 and 0.04 % above tf* (flight draws 290
/// and 297 of seed 31337, tf* 10.90 and 18.60 s), whose fuel falls along a straight line (1.9
/// and 1.6 kg/s) down to the feasible edge, tf*. No landing burns more than full thrust all
/// the way, and the fuel curve lies above its tangent: below where the two lines cross no final
/// time is feasible, so the correction bisects toward that bound instead of stepping 0.5 % of
/// tf past the edge and back. 3 solves each (5 and 6 without the bound, `examples/tf_gap.rs`),
/// within 0.01 % of the full search's fuel (measured 0.0003 and 0.0006 %). Counted with the
/// coarse grid's check off (it adds its own coarse solves to these re-plans under 25 s to go).
#[test]
fn the_full_thrust_bound_keeps_the_correction_near_the_feasible_edge() {
    let (cfg, onnx, drawer) = flight_draws_without_coarse_check(31337);
    for i in [290, 297] {
        let p = drawer.draw(i).problem(&cfg).expect("valid draw");
        let what = format!("draw {i}");
        let best = full_optimum(&p, &what);
        let hint = p.tf_hint_s.expect("a re-plan with its previous plan");
        assert!(
            hint > best.tf_s && hint < 1.005 * best.tf_s,
            "{what}: {hint} s to go, tf* {}",
            best.tf_s
        );
        let (gap, solves) = fast_path_gap(&p, &onnx, best.fuel_kg, true, &what);
        assert!(gap <= 1e-4, "{what}: fuel gap {:.4} %", 100.0 * gap);
        assert!(solves <= 3, "{what}: {solves} solves");
    }
}

/// Re-plans far off their plan (flight draws 145, 155, 212 and 237 of seed 31337: the time to
/// go 30 to 38 % short of tf*, the model's tf 19 to 27 %): after the time to go and its longer
/// offsets are certified infeasible, the model's final times between them are left for later
/// and the expansion above the longest goes first. 4, 6, 6 and 7 final times tried (11 each when
/// every candidate went in order), within 0.01 % of the full search's fuel (measured 0.0006 to
/// 0.0061 %). With the coarse grid's check off, which answers them otherwise (at the first try
/// on 155 and 237).
#[test]
fn a_replan_far_off_its_plan_tries_longer_final_times_before_those_between_failed_ones() {
    let (cfg, onnx, drawer) = flight_draws_without_coarse_check(31337);
    for i in [145, 155, 212, 237] {
        let p = drawer.draw(i).problem(&cfg).expect("valid draw");
        let what = format!("draw {i}");
        let (best, r) = far_off_answer(&p, &onnx, &what);
        let attempts = r
            .pipeline
            .as_ref()
            .expect("the pipeline's report")
            .tf_attempts;
        assert!(attempts <= 7, "{what}: {attempts} final times tried");
        let sol = r.solution.as_ref().expect("an answer");
        let gap = (sol.fuel_kg - best.fuel_kg) / best.fuel_kg;
        assert!(gap <= 1e-4, "{what}: fuel gap {:.4} %", 100.0 * gap);
    }
}

/// An unreachable first plan stops trying final times after `tpdg.first_plan_max_infeasible_tfs`
/// certified-infeasible ones (the reduced problems are relaxations, so the full problem is
/// infeasible there too) and gets the same answer as with the whole schedule: the verdict and
/// the divert come from the full search either way. The same state as a re-plan (a kilogram
/// under the wet mass) tries the whole schedule, as a re-plan near touchdown needs.
#[test]
fn an_unreachable_first_plan_stops_after_a_few_certified_infeasible_final_times() {
    use tpdg::problem::OnInfeasible;
    let mut all = Config::default();
    all.tpdg.first_plan_max_infeasible_tfs = 0;
    let cut = Config::default();
    let most = cut.tpdg.first_plan_max_infeasible_tfs;
    assert!(most > 0, "the shipped config stops early");
    let tries = 1 + cut.tpdg.tf_schedule_rel.len();
    let onnx = OnnxPredictor::embedded(&cut).expect("shipped models");
    let sampler = ThetaSampler::paper(20261228);
    let attempts = |r: &tpdg::solve::SolveResponse| r.pipeline.as_ref().unwrap().tf_attempts;
    let mut stopped = 0;
    for i in 0..60 {
        let theta = sampler.draw(i).validate(&cut.limits).expect("valid draw");
        let mut p = Problem::new(&cut, &theta);
        p.on_infeasible = OnInfeasible::Divert;
        let r = solve_tpdg(&p, &onnx, None);
        if r.status != Status::Infeasible || attempts(&r) == 0 {
            continue;
        }
        let mut q = Problem::new(&all, &theta);
        q.on_infeasible = OnInfeasible::Divert;
        let whole = solve_tpdg(&q, &onnx, None);
        assert_eq!(attempts(&whole), tries, "draw {i}: the whole schedule");
        assert!(
            attempts(&r) == most || attempts(&r) == tries,
            "draw {i}: {}",
            attempts(&r)
        );
        let landing = |r: &tpdg::solve::SolveResponse| {
            r.divert.as_ref().map(|d| d.as_ref().map(|d| d.landing_m))
        };
        assert_eq!((r.status, r.path), (whole.status, whole.path), "draw {i}");
        assert_eq!(landing(&r), landing(&whole), "draw {i}: the same divert");
        if attempts(&r) == most {
            stopped += 1;
            let m0 = cut.vehicle.wet_mass_kg - 1.0;
            let mut replan = Problem::with_initial_mass(&cut, &theta, m0).expect("a mass");
            replan.on_infeasible = OnInfeasible::Report;
            let rr = solve_tpdg(&replan, &onnx, None);
            assert_eq!(rr.status, Status::Infeasible, "draw {i} as a re-plan");
            assert!(
                attempts(&rr) > most,
                "draw {i} as a re-plan: {}",
                attempts(&rr)
            );
        }
    }
    assert!(stopped >= 3, "only {stopped} first plans stopped early");
}

/// Re-plans behind their plan (flight draws 80, 94, 174, 240 and 255 of seed 31337: the time to
/// go 9.5 to 26 % short of tf*, so every final time near it is infeasible): the coarse grid
/// (`tpdg.coarse_edge_nodes`) is infeasible at the first final time too, steps up to where it
/// turns feasible, and the first reduced solve there passes, a first try. With the check off
/// the first try is certified infeasible and the answer comes later (`repaired`). Both answers
/// within 0.01 % of the full search's fuel (measured with the check: 0.0045, 0.0000, 0.0048,
/// 0.0013, -0.0009 %). The same states reported from a plan younger than
/// `tpdg.coarse_edge_min_elapsed_s` skip the check and get the answer of the check off.
#[test]
fn a_replan_behind_its_plan_is_tried_first_where_a_coarse_grid_turns_feasible() {
    let (cfg, onnx, drawer) = flight_draws(31337);
    assert!(cfg.tpdg.coarse_edge_nodes > 0, "the check is on by default");
    let mut off = cfg.clone();
    off.tpdg.coarse_edge_nodes = 0;
    for i in [80, 94, 174, 240, 255] {
        let what = format!("draw {i}");
        let p = drawer.draw(i).problem(&cfg).expect("valid draw");
        let best = full_optimum(&p, &what);
        let hint = p.tf_hint_s.expect("a re-plan with its previous plan");
        assert!(
            hint < 0.91 * best.tf_s && best.tf_s < cfg.tpdg.coarse_edge_below_s,
            "{what}: {hint} s to go, tf* {}",
            best.tf_s
        );
        let (gap, _) = fast_path_gap(&p, &onnx, best.fuel_kg, true, &what);
        assert!(gap <= 1e-4, "{what}: fuel gap {:.4} %", 100.0 * gap);

        let q = drawer.draw(i).problem(&off).expect("valid draw");
        let r = solve_tpdg(&q, &onnx, None);
        assert_eq!(r.path, Path::Repaired, "{what} without the coarse check");

        // The same state from a plan only 2 s old (a closed loop re-planning every 2 s): no
        // check, the answer of the check off, solve for solve.
        let age = p.plan_age_s.expect("a re-plan reports its plan's age");
        assert!(
            age >= cfg.tpdg.coarse_edge_min_elapsed_s,
            "{what}: plan {age} s old"
        );
        let mut young = p.clone();
        young.plan_age_s = Some(2.0);
        let y = solve_tpdg(&young, &onnx, None);
        assert_eq!(y.path, Path::Repaired, "{what} from a young plan");
        assert_eq!(y.solves, r.solves, "{what} from a young plan");
    }
}

/// Flight draw `i` of `drawer` as a re-plan whose previous plan, flown for `age_s`, has a time
/// to go of `ttg_rel` times tf* (the full search's optimum, returned with it): the closed
/// loop's re-plans, whose plans are seconds old, in place of the draw's own older plan.
fn young_replan(
    drawer: &Drawer,
    cfg: &Config,
    i: u64,
    ttg_rel: f64,
    age_s: f64,
) -> (Problem, tpdg::solve::Solution) {
    let mut p = drawer.draw(i).problem(cfg).expect("valid draw");
    let solution = full_optimum(&p, &format!("draw {i}"));
    p.tf_hint_s = Some(ttg_rel * solution.tf_s);
    p.plan_age_s = Some(age_s);
    (p, solution)
}

/// A long re-plan whose previous plan's time to go is 8 % past tf* (flight draws 35 and 48 of
/// seed 777, tf* 52.1 and 41.0 s; a plan flown after a divert, or one the vehicle got ahead
/// of). The time to go verifies at once, and the steps below it start at `tpdg.probe_step_rel`
/// (0.5 %). Growing by `tpdg.probe_step_growth` (2) after each verified step, they reach tf*:
/// 5 solves, 0.0004 and 0.0001 % over the full search's fuel (`examples/tf_gap.rs`-style
/// measurement). Fixed 0.5 % steps run out of the correction's solves 3 % down: 7 solves, 1.02
/// and 0.39 % over. Bounds: 0.01 % (the correction's minimum gain) and 0.1 % (the p99).
#[test]
fn growing_steps_bring_a_long_replan_down_to_tf_from_a_late_time_to_go() {
    let (cfg, onnx, drawer) = flight_draws(777);
    let mut fixed = cfg.clone();
    fixed.tpdg.probe_step_growth = 1.0;
    for i in [35, 48] {
        let (p, solution) = young_replan(&drawer, &cfg, i, 1.08, 2.0);
        assert!(solution.tf_s >= cfg.tpdg.short_replan_s, "draw {i}");
        let what = format!("draw {i}");
        let (gap, solves) = fast_path_gap(&p, &onnx, solution.fuel_kg, true, &what);
        let mut q = p.clone();
        q.config = fixed.clone();
        let (gap_fixed, solves_fixed) = fast_path_gap(&q, &onnx, solution.fuel_kg, true, &what);
        assert!(gap <= 1e-4, "draw {i}: fuel gap {:.4} %", 100.0 * gap);
        assert!(
            gap_fixed > 1e-3,
            "draw {i} with fixed steps: fuel gap {:.4} %",
            100.0 * gap_fixed
        );
        assert!(
            solves <= solves_fixed,
            "draw {i}: {solves} solves growing, {solves_fixed} fixed"
        );
    }
}

/// Short re-plans whose 2 s old plan's time to go is 0.03 % short of tf*, so infeasible (tf*
/// is the foot of the feasible edge's wall there; flight draws 41, 116 and 120 of seed 777, tf*
/// 3.8, 5.7 and 12.3 s). A step toward that failed time to go goes `tpdg.probe_floor_frac`
/// (0.15) of the way, where the edge most often is, and stops once slope x distance is under
/// `tpdg.probe_floor_min_gain_rel` (0.03 %): 4, 5 and 4 solves, gaps 0.0090, 0.0087 and 0.0004 %.
/// Bisecting to the 0.01 % bound instead took 7, 8 and 7 solves (gaps 0.0153, 0.0148, 0.0000
/// %). A plan 10 s old keeps the bisection (`tpdg.probe_floor_max_age_s`, 6 s): its time to go
/// may be short by more. Bound: the 0.03 % the stop rule leaves, as a fuel gap.
#[test]
fn a_young_plans_failed_time_to_go_is_approached_from_just_above() {
    let (cfg, onnx, drawer) = flight_draws(777);
    let mut bisect = cfg.clone();
    bisect.tpdg.probe_floor_frac = 0.5;
    bisect.tpdg.probe_floor_min_gain_rel = cfg.tpdg.tf_correction_min_gain_rel;
    for i in [41, 116, 120] {
        let what = format!("draw {i}");
        let answer = |c: &Config, age_s: f64| {
            let (p, solution) = young_replan(&drawer, c, i, 1.0 - 3e-4, age_s);
            fast_path_gap(&p, &onnx, solution.fuel_kg, false, &what)
        };
        let (gap, solves) = answer(&cfg, 2.0);
        let (gap_bisect, solves_bisect) = answer(&bisect, 2.0);
        assert!(gap <= 3e-4, "draw {i}: fuel gap {:.4} %", 100.0 * gap);
        assert!(
            gap_bisect <= 3e-4,
            "draw {i} bisecting: {:.4} %",
            100.0 * gap_bisect
        );
        assert!(
            solves < solves_bisect,
            "draw {i}: {solves} solves from just above, {solves_bisect} bisecting"
        );
        let old = answer(&cfg, 10.0);
        let old_bisect = answer(&bisect, 10.0);
        assert_eq!(old.1, old_bisect.1, "draw {i}: a 10 s old plan bisects");
    }
}

/// The structured method (`tpdg.reduced_structured`, cold first solves, and
/// `tpdg.reduced_warm_start`, warm follow-ups; both on by default) is an implementation detail:
/// on flight draws whose answers take follow-up solves, the answer with it is Clarabel's alone
/// (same path, same solve count, fuel to 1e-6 relative: both solvers stop at the 1e-9
/// tolerances), verified against the full problem, and on some draw the accepted solve is the
/// structured method's (its iteration count differs from Clarabel's).
#[test]
fn warm_started_follow_up_solves_give_the_answers_of_clarabel_alone() {
    let (cfg, onnx, drawer) = flight_draws(777);
    assert!(cfg.tpdg.reduced_warm_start, "warm starts are on by default");
    let mut off = cfg.clone();
    off.tpdg.reduced_warm_start = false;
    off.tpdg.reduced_structured = false;
    let (mut follow_ups, mut warm_answers) = (0, 0);
    for i in 0..24 {
        let what = format!("draw {i}");
        let Some([on, without]) = answers_under(&drawer, &onnx, i, [&cfg, &off]) else {
            continue;
        };
        assert_eq!(on.status, without.status, "{what}");
        assert_eq!(on.path, without.path, "{what}");
        assert_eq!(on.solves, without.solves, "{what}");
        let (Some(a), Some(b)) = (&on.solution, &without.solution) else {
            assert!(
                on.solution.is_none() && without.solution.is_none(),
                "{what}"
            );
            continue;
        };
        assert!(a.guard.passed, "{what}: the warm answer is verified");
        // Verified early answers (`tpdg.reduced_accept_verified`) stop within the almost-solved
        // gap of their problem's optimum (a millionth), and the correction's slope from their
        // duals then moves its final time by milliseconds: twice that gap covers both (draw 4:
        // 1.07e-6).
        let rel = (a.fuel_kg - b.fuel_kg).abs() / b.fuel_kg;
        assert!(
            rel <= 2.0 * tpdg::solve::ipm::ALMOST_GAP_REL,
            "{what}: fuel {} against {}",
            a.fuel_kg,
            b.fuel_kg
        );
        if matches!(on.path, Path::Reduced | Path::Repaired) && on.solves > 1 {
            follow_ups += 1;
            warm_answers += usize::from(a.iterations != b.iterations);
        }
    }
    // 14 answers take follow-up solves on these draws, and 10 of them end on a solve of the
    // structured method (9 with warm starts alone, before it went first on cold solves).
    assert!(
        follow_ups >= 10,
        "{follow_ups} answers with follow-up solves"
    );
    assert!(
        warm_answers >= 5,
        "{warm_answers} answers came from a warm-started solve"
    );
}

/// Short re-plans whose strategy keeps more than eight glideslope and speed entries (the
/// model spreads a few per cent over the last half of the descent and the threshold is 0.03):
/// with `tpdg.follow_up_keep` the correction's steps keep only those near a binding one, and
/// the answers are those of the full mask: the same path, verified, the fuel within the
/// correction's minimum gain (`tpdg.tf_correction_min_gain_rel`, 1e-4 of the fuel: the two
/// masks' steps may stop one step apart, each short of a saving that size), and on these draws
/// within 1e-5.
#[test]
fn the_corrections_narrower_masks_give_the_answers_of_the_strategys_mask() {
    let (cfg, onnx, drawer) = flight_draws(20261215);
    assert!(cfg.tpdg.follow_up_keep, "on by default");
    let mut off = cfg.clone();
    off.tpdg.follow_up_keep = false;
    let cat = tpdg::problem::Catalogue::new(cfg.discretisation.nodes);
    for i in [28, 169, 202, 222] {
        let what = format!("flight draw {i} of seed 20261215");
        let p = drawer.draw(i).problem(&cfg).expect("a valid draw");
        let strategy = tpdg::solve::StrategyPredictor::predict(&onnx, &p)
            .expect("a prediction")
            .expect("in the models' domain");
        let keep = tpdg::solve::keep_mask(&cat, &strategy, cfg.tpdg.dilate_nodes);
        // More than CONDENSE_MAX_STATE_ENTRIES kept glideslope and speed entries.
        assert_eq!(
            Formulation::for_keep(p.n, Some(&keep)),
            Formulation::Sparse,
            "{what}: the strategy's mask is in the sparse form (the case this test is for)"
        );
        let [narrow, full] = answers_under(&drawer, &onnx, i, [&cfg, &off]).expect("valid");
        assert_eq!(narrow.path, full.path, "{what}");
        assert!(
            matches!(narrow.path, Path::Reduced | Path::Repaired),
            "{what}"
        );
        let (a, b) = (
            narrow.solution.as_ref().expect("an answer"),
            full.solution.as_ref().expect("an answer"),
        );
        assert!(a.guard.passed && b.guard.passed, "{what}: verified");
        let rel = (a.fuel_kg - b.fuel_kg).abs() / b.fuel_kg;
        assert!(
            rel <= 1e-5,
            "{what}: fuel {} against {}",
            a.fuel_kg,
            b.fuel_kg
        );
    }
}

/// Speculative solves on an idle core (`tpdg.speculate`, on by default) change when a solve
/// runs, never what it answers: on the flight draws whose answers chain failed solves (draw 73:
/// nine candidate final times; 24 and 169: the coarse check's steps up; 169 and 287: correction
/// steps toward a failed final time), the answer with speculation is the answer without it, to
/// the bit, with the same path and solves. A speculation counts only when it is the very solve
/// the pipeline asks for from the same warm points, so nothing may move at all. (Under the
/// test harness's other threads a speculation may not start: then both sides solve alike.)
#[test]
fn speculation_changes_the_time_only() {
    let (cfg, onnx, drawer) = flight_draws(20261215);
    assert!(cfg.tpdg.speculate, "on by default");
    let mut off = cfg.clone();
    off.tpdg.speculate = false;
    for i in [24, 73, 169, 287] {
        let what = format!("flight draw {i} of seed 20261215");
        let [on, plain] = answers_under(&drawer, &onnx, i, [&cfg, &off]).expect("valid");
        assert_eq!(on.path, plain.path, "{what}");
        assert_eq!(on.solves, plain.solves, "{what}");
        let (a, b) = (
            on.solution.as_ref().expect("an answer"),
            plain.solution.as_ref().expect("an answer"),
        );
        assert!(a.guard.passed, "{what}: verified");
        assert_eq!(a.tf_s.to_bits(), b.tf_s.to_bits(), "{what}: tf");
        assert_eq!(a.fuel_kg.to_bits(), b.fuel_kg.to_bits(), "{what}: fuel");
    }
}
