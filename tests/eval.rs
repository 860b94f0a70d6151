//! `tpdg eval` on fresh draws with the shipped models: the report is consistent with itself,
//! every answer is verified, and the output directory holds the JSON, the table and the plots.

use tpdg::Config;
use tpdg::eval::{EvalError, EvalInput, evaluate, write_outputs};

#[test]
fn fresh_draws_evaluate_and_write_results_and_plots() {
    let cfg = Config::default();
    let (r, cases) = evaluate(
        &cfg,
        std::path::Path::new("models"),
        &EvalInput::Fresh { n: 16, seed: 77 },
        // Blocks of 5: three full blocks and a partial one, both orders.
        5,
        // One divert against the dense tf grid (about 300 solves).
        1,
    )
    .expect("evaluation runs");
    assert_eq!(r.samples, 16);
    assert_eq!(r.interleave_block, 5);
    assert_eq!(cases.len(), 16);
    assert!(r.feasible >= 10, "{} feasible", r.feasible);
    assert!(r.all_verified, "{r}");
    assert_eq!(r.infeasible_agreed, r.samples - r.feasible);
    let fractions = r.first_try_pass + r.repaired + r.fallback;
    assert!((fractions - 1.0).abs() < 1e-12, "{fractions}");
    assert!(r.fuel_gap_pct_median >= -1e-6, "never below the optimum");
    assert_eq!(r.full_search_ms.count, r.feasible);
    assert_eq!(r.infeasible_full_search_ms.count, 16 - r.feasible);
    assert_eq!(r.accuracy.per_family.len(), 9);
    assert_eq!(r.accuracy.per_bit_accuracy.len(), 8 * 50 - 3);
    assert!(r.speedup_p50 > 1.0);
    // Unreachable targets: a verified divert or a null one, never anything else; feasible
    // answers never carry one.
    let d = &r.divert;
    assert_eq!(d.infeasible, 16 - r.feasible);
    assert_eq!(d.diverted + d.no_safe_landing, d.infeasible, "{r}");
    assert_eq!((d.other, d.on_feasible), (0, 0), "{r}");
    assert_eq!(d.verified, d.diverted, "{r}");
    if let Some(rc) = &d.reference {
        assert_eq!(rc.within, rc.checked, "{r}");
    }

    let dir = std::env::temp_dir().join(format!("tpdg-eval-{}", std::process::id()));
    write_outputs(&r, &cases, &dir).unwrap();
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("results.json")).unwrap()).unwrap();
    assert_eq!(json["samples"], 16);
    let table = std::fs::read_to_string(dir.join("table.md")).unwrap();
    assert!(table.contains("| **T-PDG total** |"), "{table}");
    for svg in ["latency.svg", "trajectories.svg", "thrust.svg", "tight.svg"] {
        let text = std::fs::read_to_string(dir.join(svg)).unwrap();
        assert!(text.starts_with("<svg") && text.len() > 2000, "{svg}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn fresh_draws_with_the_training_seed_are_refused() {
    let e = evaluate(
        &Config::default(),
        std::path::Path::new("models"),
        &EvalInput::Fresh { n: 1, seed: 1 },
        1,
        0,
    )
    .unwrap_err();
    assert!(matches!(e, EvalError::TrainingSeed(1)), "{e}");
}

/// `tpdg eval --distribution box|flight`: fresh requests of the other distributions, each
/// answered and verified like the paper's; flight requests are mostly re-plans at their current
/// mass, which the models (trained over the flight envelope) answer on the fast path.
#[test]
fn other_distributions_evaluate_with_every_answer_verified() {
    use tpdg::dataset::Distribution;
    for (distribution, n) in [(Distribution::Box, 8), (Distribution::Flight, 10)] {
        let (r, cases) = evaluate(
            &Config::default(),
            std::path::Path::new(""),
            &EvalInput::Drawn {
                distribution,
                n,
                seed: 33,
            },
            4,
            0,
        )
        .expect("evaluation runs");
        assert_eq!(r.samples, n as usize);
        assert_eq!(cases.len(), n as usize);
        assert!(r.all_verified, "{r}");
        assert_eq!(r.infeasible_agreed, r.samples - r.feasible, "{r}");
        let text = r.to_string();
        assert!(
            text.contains(&format!("the {} distribution", distribution.as_str())),
            "{text}"
        );
        // 10 draws: at the measured 3 % fallback rate on flight (BENCHMARKS.md) more than 2
        // fallbacks would be a regression, not chance.
        assert!(r.fallback <= 0.2, "{r}");
    }
}
