//! Validation of the full LCvx solve against the published figures of
//! `shared/reference/problem.md` (nominal case, the authors' dataset rows, and the SCP
//! Toolbox case), including losslessness of the relaxation and the checker verdict.

use tpdg::solve::{FixedOutcome, SearchOutcome, Solution, solve_fixed_tf, solve_free_tf};
use tpdg::{Config, Problem, Theta, ThetaSi};

fn problem(theta: &Theta) -> Problem {
    let cfg = Config::default();
    Problem::new(&cfg, &theta.validate(&cfg.limits).expect("valid theta"))
}

fn scp_theta() -> Theta {
    Theta {
        engine_angle_deg: 27.0,
        glideslope_deg: 86.0,
        pointing_deg: 40.0,
        r0: vec![2000.0, 0.0, 1500.0],
        v0: vec![80.0, 30.0, -75.0],
    }
}

fn optimal(p: &Problem) -> (Box<Solution>, usize) {
    let res = solve_free_tf(p, None);
    match res.outcome {
        SearchOutcome::Optimal { solution, .. } => (solution, res.solves),
        other => panic!("expected optimal, got {other:?}"),
    }
}

/// |u_k| = xi_k to 1e-6 relative (the relaxation is lossless) and the checker passes.
fn assert_lossless_and_checked(sol: &Solution) {
    assert!(
        sol.relaxation_gap <= 1e-6,
        "relaxation gap {}",
        sol.relaxation_gap
    );
    let n = sol.trajectory.mass_kg.len();
    for k in 0..n - 1 {
        let t = sol.trajectory.thrust_n[k];
        let u = (t[0] * t[0] + t[1] * t[1] + t[2] * t[2]).sqrt() / sol.trajectory.mass_kg[k];
        let rel = (u - sol.xi_mps2[k]).abs() / sol.xi_mps2[k];
        assert!(rel <= 1e-6, "node {k}: |u| = {u}, xi = {}", sol.xi_mps2[k]);
    }
    assert!(sol.guard.passed, "checker failed: {:?}", sol.guard);
}

#[test]
fn nominal_matches_reference() {
    let p = problem(&Theta::nominal());
    let (lo, hi) = p.tf_bounds();
    // problem.md: tf in [3.774, 158.177] s.
    assert!(
        (lo - 3.774).abs() < 1e-3 && (hi - 158.177).abs() < 1e-3,
        "bounds {lo} {hi}"
    );
    let (sol, solves) = optimal(&p);
    assert!((sol.tf_s - 46.585).abs() <= 0.01, "tf* = {}", sol.tf_s);
    assert!(
        (sol.fuel_kg - 210.24).abs() <= 0.05,
        "fuel = {}",
        sol.fuel_kg
    );
    assert!((sol.final_mass_kg - 1694.76).abs() <= 0.05);
    // dt * sum xi = 254.12 (problem.md), in m/s.
    let dt = sol.tf_s / 49.0;
    let sum_xi: f64 = sol.xi_mps2.iter().sum::<f64>() * dt;
    assert!((sum_xi - 254.12).abs() <= 0.05, "dt sum xi = {sum_xi}");
    assert!(
        solves < 28,
        "search used {solves} solves, golden section needs about 28"
    );
    assert_lossless_and_checked(&sol);
}

#[test]
fn nominal_fixed_tf_feasibility_window() {
    // problem.md: fixed-tf problems at tf <= 35 s or >= 140 s are infeasible.
    let p = problem(&Theta::nominal());
    for tf in [20.0, 35.0, 140.0, 150.0] {
        let out = solve_fixed_tf(&p, tf, 1.0);
        assert!(
            matches!(out, FixedOutcome::Infeasible { .. }),
            "tf {tf}: {out:?}"
        );
    }
    for tf in [40.0, 46.585, 100.0, 125.0] {
        let out = solve_fixed_tf(&p, tf, 1.0);
        let sol = out
            .solution()
            .unwrap_or_else(|| panic!("tf {tf} should be feasible: {out:?}"));
        assert_lossless_and_checked(sol);
    }
}

#[test]
fn reference_dataset_rows_reproduce_tf() {
    #[derive(serde::Deserialize)]
    struct Row {
        engine_angle: f64,
        glideslope: f64,
        pointing: f64,
        r0: [f64; 3],
        v0: [f64; 3],
        tf_s: f64,
    }
    #[derive(serde::Deserialize)]
    struct Rows {
        rows: Vec<Row>,
    }
    let rows: Rows =
        serde_json::from_str(include_str!("data/reference-dataset-rows.json")).expect("rows json");
    assert_eq!(rows.rows.len(), 10);
    for (i, r) in rows.rows.iter().enumerate() {
        let theta = Theta::from_si(&ThetaSi {
            engine_angle: r.engine_angle,
            glideslope: r.glideslope,
            pointing: r.pointing,
            r0: r.r0,
            v0: r.v0,
        });
        let (sol, _) = optimal(&problem(&theta));
        assert!(
            (sol.tf_s - r.tf_s).abs() <= 0.01,
            "row {i}: tf* {} vs published {}",
            sol.tf_s,
            r.tf_s
        );
        assert_lossless_and_checked(&sol);
    }
}

#[test]
fn scp_toolbox_case_fixed_tf_fuels() {
    let p = problem(&scp_theta());
    for (tf, fuel) in [
        (73.0, 378.33),
        (75.0, 374.04),
        (80.0, 378.80),
        (90.0, 397.76),
    ] {
        let out = solve_fixed_tf(&p, tf, 1.0);
        let sol = out.solution().unwrap_or_else(|| panic!("tf {tf}: {out:?}"));
        assert!(
            (sol.fuel_kg - fuel).abs() <= 0.05,
            "tf {tf}: fuel {} vs {fuel}",
            sol.fuel_kg
        );
        assert_lossless_and_checked(sol);
    }
    for tf in [100.0, 120.0] {
        let out = solve_fixed_tf(&p, tf, 1.0);
        assert!(
            matches!(out, FixedOutcome::Infeasible { .. }),
            "tf {tf}: {out:?}"
        );
    }
}

#[test]
fn scp_toolbox_case_free_tf_survives_infeasible_golden_probes() {
    let p = problem(&scp_theta());
    let res = solve_free_tf(&p, None);
    // Both golden-section points of [tf_min, tf_max] fall outside the narrow feasible window
    // (about 72.8..91.1 s): a pure golden search would give up here.
    assert_eq!(res.probes[0].outcome, "infeasible");
    assert_eq!(res.probes[1].outcome, "infeasible");
    let SearchOutcome::Optimal { solution, .. } = res.outcome else {
        panic!("expected optimal: {:?}", res.outcome)
    };
    assert!(
        (solution.tf_s - 75.18).abs() <= 0.3,
        "tf* = {}",
        solution.tf_s
    );
    assert!(
        (solution.fuel_kg - 374.04).abs() <= 0.1,
        "fuel = {}",
        solution.fuel_kg
    );
    assert_lossless_and_checked(&solution);
    // Shape (problem.md): full thrust early, minimum thrust mid-course, pointing binds.
    let traj = &solution.trajectory;
    let mag = |k: usize| {
        let t = traj.thrust_n[k];
        (t[0] * t[0] + t[1] * t[1] + t[2] * t[2]).sqrt()
    };
    let at = |t: f64| {
        traj.t_s
            .iter()
            .position(|&x| x >= t)
            .expect("time in range")
    };
    assert!((mag(at(10.0)) - p.rho_max).abs() < 1e-3 * p.rho_max);
    assert!((mag(at(50.0)) - p.rho_min).abs() < 1e-3 * p.rho_min);
    let cat = p.catalogue();
    assert!(
        solution
            .strategy
            .tight
            .iter()
            .any(|&i| cat.entry(i).unwrap().family == tpdg::problem::Family::Pointing),
        "pointing should bind"
    );
}

#[test]
fn far_infeasible_theta_is_reported_with_reason() {
    // Falling at 130 m/s from 300 m: no final time can stop it.
    let theta = Theta {
        r0: vec![100.0, 100.0, 300.0],
        v0: vec![0.0, 0.0, -130.0],
        ..Theta::nominal()
    };
    let res = solve_free_tf(&problem(&theta), None);
    match res.outcome {
        SearchOutcome::Infeasible { reason, divert, .. } => {
            // Certified from the start (no solve), and the verdict alone: no divert asked.
            assert!(reason.contains("no safe landing"), "{reason}");
            assert!(divert.is_none());
        }
        other => panic!("expected infeasible, got {other:?}"),
    }
    assert!(res.solves <= Config::default().search.max_scan_solves);
}

/// Draw 30894 of the training run (`sample --seed 1`): the relaxation is not lossless at its
/// own optimum (about 53.2 s) nor anywhere in roughly 57..77 s.
fn nonlossless_theta() -> Theta {
    Theta {
        engine_angle_deg: 17.176857079009512,
        glideslope_deg: 75.41294745328604,
        pointing_deg: 69.09900138505375,
        r0: vec![2195.6003741452973, 1740.8774006461622, 1493.6090102405453],
        v0: vec![-56.69329576784677, -44.70371729925719, 19.683217535659097],
    }
}

#[test]
fn fixed_tf_where_the_relaxation_is_not_lossless_is_made_lossless() {
    let p = problem(&nonlossless_theta());
    let lo = tpdg::solve::solve_fixed_tf_lossless(&p, 60.0, 1.0);
    // The plain relaxation thrusts below rho_min somewhere and fails the checker...
    let FixedOutcome::Optimal(relaxed) = &lo.relaxation else {
        panic!("relaxation should solve: {:?}", lo.relaxation)
    };
    assert!(!relaxed.guard.passed, "expected a lossy relaxation at 60 s");
    assert!(
        relaxed.relaxation_gap > 1e-3,
        "gap {}",
        relaxed.relaxation_gap
    );
    // ...the lossless rounds give a verified trajectory whose fuel is bounded below by the
    // relaxation's (it is a restriction of it) and, on this case, within 0.1 % of it.
    let FixedOutcome::Optimal(sol) = &lo.outcome else {
        panic!("expected a verified solution: {:?}", lo.outcome)
    };
    assert!(lo.solves >= 2);
    assert_lossless_and_checked(sol);
    assert!(sol.fuel_kg >= relaxed.fuel_kg - 1e-6 * relaxed.fuel_kg);
    assert!(
        sol.fuel_kg <= relaxed.fuel_kg * 1.001,
        "lossless {} kg vs relaxation {} kg",
        sol.fuel_kg,
        relaxed.fuel_kg
    );
}

#[test]
fn free_tf_search_finds_the_lossless_optimum_next_to_a_lossy_relaxation() {
    let p = problem(&nonlossless_theta());
    let res = solve_free_tf(&p, None);
    let SearchOutcome::Optimal {
        solution,
        fuel_bound_kg,
        ..
    } = res.outcome
    else {
        panic!("expected optimal: {:?}", res.outcome)
    };
    assert_lossless_and_checked(&solution);
    // The search without its lossless phase returned its best verified probe: 242.63 kg at
    // 78.86 s. The relaxation's best fuel (197.37 kg) bounds every trajectory from below.
    assert!(
        (solution.tf_s - 53.24).abs() < 0.5,
        "tf* = {}",
        solution.tf_s
    );
    assert!(fuel_bound_kg <= solution.fuel_kg + 1e-9);
    assert!(
        solution.fuel_kg <= fuel_bound_kg * 1.0001,
        "fuel {} kg vs bound {} kg",
        solution.fuel_kg,
        fuel_bound_kg
    );
    assert!(res.probes.iter().any(|pr| pr.outcome == "lossless"));
    assert!(res.solves <= p.config.search.max_solves);
}
