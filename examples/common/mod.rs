//! Shared by the diagnostic examples: the feasible draws of a distribution, each with its
//! full-search optimum and the shipped models' prediction (`first_try`, `tf_gap`), the diverts
//! of the paper's sampler (`landing_reduced`, `landing_settings`), and the
//! `paper|box|flight SEED COUNT [STEP_S]` arguments of the landing-grid checks
//! (`certificate_check`, `landing_window`), the numeric arguments of the others, and the
//! `DIVERT_TOL` option of the divert examples, and the short in-flight re-plans with their
//! shortest feasible final time (`tf_edge`, `coarse_edge`), and the arguments of the
//! side-by-side examples (`model_ab`, `config_ab`), so each example says only what it does with
//! them.

// Each example reads the fields it needs, not all of them.
#![allow(dead_code)]

use clap::ValueEnum;
use tpdg::dataset::{Distribution, Draw, Drawer, ThetaSampler};
use tpdg::predict::OnnxPredictor;
use tpdg::problem::OnInfeasible;
use tpdg::solve::{
    Divert, FixedOutcome, SearchOutcome, Solution, Strategy, StrategyPredictor,
    solve_fixed_tf_kept, solve_free_tf,
};
use tpdg::{Config, Problem};

/// One feasible draw: its number, the draw, its problem, the full search's optimum, the
/// prediction.
pub struct Case {
    /// Draw number within the drawer's seed.
    pub index: u64,
    /// The draw (theta, current mass, previous plan).
    pub draw: Draw,
    /// Its problem under the config.
    pub problem: Problem,
    /// The full search's optimum (tf*, fuel).
    pub solution: Box<Solution>,
    /// The shipped models' strategy and tf.
    pub predicted: Strategy,
}

/// The feasible draws among `indices` whose prediction the models give.
pub fn feasible_cases<'a>(
    drawer: &'a Drawer,
    cfg: &'a Config,
    onnx: &'a OnnxPredictor,
    indices: impl Iterator<Item = u64> + 'a,
) -> impl Iterator<Item = Case> + 'a {
    indices.filter_map(move |index| {
        let draw = drawer.draw(index);
        let problem = draw.problem(cfg)?;
        let SearchOutcome::Optimal { solution, .. } = solve_free_tf(&problem, None).outcome else {
            return None;
        };
        let predicted = onnx.predict(&problem).ok()??;
        Some(Case {
            index,
            draw,
            problem,
            solution,
            predicted,
        })
    })
}

/// The in-flight re-plans among the first `count` flight draws of `drawer` whose tf* (the full
/// search's, with it) is at most `max_tf_s`: draw number, draw, problem, the previous plan's
/// time to go, optimum.
pub fn short_replans<'a>(
    drawer: &'a Drawer,
    cfg: &'a Config,
    count: u64,
    max_tf_s: f64,
) -> impl Iterator<Item = (u64, Draw, Problem, f64, Box<Solution>)> + 'a {
    (0..count).filter_map(move |i| {
        let draw = drawer.draw(i);
        let p = draw.problem(cfg)?;
        let (Some(hint), Some(_)) = (p.tf_hint_s, draw.m0_kg) else {
            return None;
        };
        let SearchOutcome::Optimal { solution, .. } = solve_free_tf(&p, None).outcome else {
            return None;
        };
        (solution.tf_s <= max_tf_s).then_some((i, draw, p, hint, solution))
    })
}

/// The shortest feasible final time of the full problem `p` in `[lo, hi]` (`hi` feasible), by
/// `halvings` bisections on its feasibility at the reduced solver settings (`lo` itself when
/// that is feasible).
pub fn shortest_feasible(p: &Problem, lo: f64, hi: f64, halvings: usize) -> f64 {
    let solver = p.config.reduced_solver();
    let feasible = |tf: f64| {
        matches!(
            solve_fixed_tf_kept(p, tf, None, &solver, 1.0),
            FixedOutcome::Optimal(_)
        )
    };
    let (mut lo, mut hi) = (lo, hi);
    if feasible(lo) {
        return lo;
    }
    for _ in 0..halvings {
        let mid = 0.5 * (lo + hi);
        if feasible(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    hi
}

/// Every command-line argument as a number (panics with `usage` on one that is not).
pub fn numbers(usage: &str) -> Vec<u64> {
    std::env::args()
        .skip(1)
        .map(|s| s.parse().expect(usage))
        .collect()
}

/// The optional arguments `SEED COUNT`, each `default`'s when left out (panics with `usage` on
/// one that is not a number).
pub fn seed_and_count(usage: &str, default: (u64, u64)) -> (u64, u64) {
    let a = numbers(usage);
    (
        a.first().copied().unwrap_or(default.0),
        a.get(1).copied().unwrap_or(default.1),
    )
}

/// The arguments of the side-by-side examples (`model_ab`, `config_ab`): the two things
/// compared, then `[DIST SEED COUNT REPEAT]`, DIST and SEED `default`'s when left out, COUNT
/// 300 and REPEAT 3 (exits with `usage` when the two are missing).
pub fn ab_args(usage: &str, default: (&str, u64)) -> ([String; 2], Distribution, u64, u64, usize) {
    let a: Vec<String> = std::env::args().skip(1).collect();
    if a.len() < 2 {
        eprintln!("usage: {usage}");
        std::process::exit(2);
    }
    let dist = Distribution::from_str(a.get(2).map_or(default.0, String::as_str), true)
        .expect("DIST: paper, box or flight");
    let seed = a.get(3).map_or(default.1, |s| s.parse().expect("SEED"));
    let count = a.get(4).map_or(300, |s| s.parse().expect("COUNT"));
    let repeat = a.get(5).map_or(3, |s| s.parse().expect("REPEAT"));
    ([a[0].clone(), a[1].clone()], dist, seed, count, repeat)
}

/// The shipped config with `TPDG__SECTION__KEY` environment overrides (as `tpdg serve` reads
/// them, e.g. `TPDG__DIVERT__EQUILIBRATE=true`), and `divert.solver_tol` from the `DIVERT_TOL`
/// environment variable when it is set (the older spelling of `TPDG__DIVERT__SOLVER_TOL`, which
/// earlier measurements' commands use).
pub fn divert_config() -> Config {
    let mut cfg = Config::load_layered(None).expect("the config with its environment overrides");
    if let Ok(t) = std::env::var("DIVERT_TOL") {
        cfg.divert.solver_tol = t.parse().expect("DIVERT_TOL");
    }
    cfg
}

/// Draw `i` of the paper's sampler as a problem that diverts when its target is out of reach
/// (`on_infeasible = divert`).
pub fn divert_problem(cfg: &Config, sampler: &ThetaSampler, i: u64) -> Problem {
    let theta = sampler.draw(i).validate(&cfg.limits).expect("valid draw");
    let mut p = Problem::new(cfg, &theta);
    p.on_infeasible = OnInfeasible::Divert;
    p
}

/// The draws among the first `count` of the paper's sampler (`seed`) whose target is out of
/// reach and whose full search (`on_infeasible = divert`) found a divert: each draw's number,
/// its problem (diverting) and the divert.
pub fn paper_diverts(
    cfg: &Config,
    seed: u64,
    count: u64,
) -> impl Iterator<Item = (u64, Problem, Box<Divert>)> + '_ {
    let sampler = ThetaSampler::paper(seed);
    (0..count).filter_map(move |i| {
        let p = divert_problem(cfg, &sampler, i);
        match solve_free_tf(&p, None).outcome {
            SearchOutcome::Infeasible {
                divert: Some(Ok(d)),
                ..
            } => Some((i, p, d)),
            _ => None,
        }
    })
}

/// The arguments `paper|box|flight SEED COUNT [STEP_S]` (STEP_S defaults to 1 s): the
/// distribution, its seed, how many draws, and the spacing of a grid of final times. Panics
/// with `usage` on anything else.
pub fn grid_check_args(usage: &str) -> (Distribution, u64, u64, f64) {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let dist = a
        .first()
        .and_then(|s| Distribution::from_str(s, false).ok())
        .expect(usage);
    let seed: u64 = a.get(1).and_then(|s| s.parse().ok()).expect(usage);
    let count: u64 = a.get(2).and_then(|s| s.parse().ok()).expect(usage);
    let step: f64 = a.get(3).map_or(1.0, |s| s.parse().expect(usage));
    (dist, seed, count, step)
}
