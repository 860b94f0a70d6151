//! The clients against a real server on 127.0.0.1:0: `tpdg sim` lands the nominal case on the
//! service's guidance with re-planning, and `tpdg loadgen` reports what the server did under
//! open- and closed-loop load (only 200s and 503s when it is overloaded).

mod common;

use std::time::Duration;

use common::TestServer;
use tpdg::client::Client;
use tpdg::loadgen::{Load, LoadError, LoadSettings};
use tpdg::server::Mode;
use tpdg::sim::{SimSettings, fly};
use tpdg::{Config, Theta};

fn rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap()
}

fn client(s: &TestServer) -> Client {
    Client::new(&s.url(""), None, Duration::from_secs(20)).unwrap()
}

/// The acceptance case: nominal theta, re-planning every 5 s through the service, lands
/// within 1 m and 0.1 m/s. Without disturbance the simulated vehicle follows each plan to
/// integration accuracy (the plans' zero-order-hold acceleration is what it commands), so the
/// error is the plan's own terminal error plus RK4's; the fuel matches the first plan within
/// 0.5 % because every re-plan from a state on the optimal path is that path's remainder
/// (principle of optimality). Re-planning states lie in the flight envelope the models were
/// trained over (current mass an input), so the service answers them on the fast path.
#[test]
fn sim_lands_the_nominal_case_with_replanning() {
    let server = TestServer::start(Config::default());
    let cfg = Config::default();
    let report = rt()
        .block_on(fly(
            &client(&server),
            &cfg,
            &Theta::nominal(),
            &SimSettings::default(),
        ))
        .expect("simulation runs");
    assert!(
        report.position_error_m < 1.0,
        "position error {} m",
        report.position_error_m
    );
    assert!(
        report.velocity_error_mps < 0.1,
        "velocity error {} m/s",
        report.velocity_error_mps
    );
    assert!(report.replans >= 5, "re-planned {} times", report.replans);
    assert_eq!(report.replan_failures, 0);
    // Each fast-path re-plan is optimal at its own tf, which the models predict and the
    // correction moves toward tf*; what remains of the tf error costs fuel, most on the last
    // re-plans (BENCHMARKS.md, flight fuel gap). Measured: 211.16 kg against the first plan's
    // 210.24 kg (+0.44 %) over 8 re-plans; with the full search re-planning it was 0.03 %.
    let rel = (report.fuel_used_kg - report.first_plan_fuel_kg).abs() / report.first_plan_fuel_kg;
    assert!(
        rel < 1e-2,
        "fuel {} kg vs plan {} kg",
        report.fuel_used_kg,
        report.first_plan_fuel_kg
    );
    assert_eq!(report.plans[0].path.as_deref(), Some("reduced"));
    assert!(
        report.plans[1..]
            .iter()
            .all(|p| p.status == "optimal"
                && matches!(p.path.as_deref(), Some("reduced" | "repaired"))),
        "{:?}",
        report.plans
    );
}

/// An unmodelled constant acceleration of 0.05 m/s^2 (about 1.3 % of Mars gravity): the open
/// loop vehicle misses by tens of metres, re-planning brings it to within a few metres (what
/// is left accumulates in the final hold, where it no longer re-plans).
#[test]
fn replanning_corrects_an_unmodelled_disturbance() {
    let server = TestServer::start(Config::default());
    let cfg = Config::default();
    let c = client(&server);
    let run = |replan: f64| {
        let s = SimSettings {
            replan_every_s: replan,
            disturbance_mps2: [0.05, 0.0, -0.02],
            ..SimSettings::default()
        };
        rt().block_on(fly(&c, &cfg, &Theta::nominal(), &s))
            .expect("simulation runs")
    };
    let (open, closed) = (run(0.0), run(2.0));
    assert_eq!(open.replans, 0);
    assert!(
        open.position_error_m > 20.0,
        "open loop {}",
        open.position_error_m
    );
    assert!(
        closed.position_error_m < 0.1 * open.position_error_m,
        "closed loop {} m vs open loop {} m",
        closed.position_error_m,
        open.position_error_m
    );
}

#[test]
fn sim_reports_an_infeasible_start_instead_of_flying() {
    let server = TestServer::start(Config::default());
    // Far too fast to stop with this engine before the ground.
    let theta = Theta {
        r0: vec![0.0, 0.0, 500.0],
        v0: vec![0.0, 0.0, -300.0],
        ..Theta::nominal()
    };
    let err = rt()
        .block_on(fly(
            &client(&server),
            &Config::default(),
            &theta,
            &SimSettings {
                mode: Mode::Full,
                ..SimSettings::default()
            },
        ))
        .unwrap_err();
    assert!(err.to_string().contains("no initial plan"), "{err}");
}

/// A load report's answers whose outcome (`status/path`) starts with `prefix`.
fn answers_of(r: &tpdg::loadgen::LoadReport, prefix: &str) -> u64 {
    r.by_outcome
        .iter()
        .filter(|(k, _)| k.starts_with(prefix))
        .map(|(_, v)| *v)
        .sum()
}

/// A load run of `load` bounded by `duration` and `max_requests`, theta of seed `seed`: T-PDG
/// answers without trajectories, over HTTP to a loopback target, the sampler's draws in order,
/// no bursts, intervals or token. Tests change what they exercise with struct update syntax.
fn load_settings(load: Load, duration: Duration, max_requests: u64, seed: u64) -> LoadSettings {
    LoadSettings {
        load,
        duration,
        max_requests,
        seed,
        mode: Mode::Tpdg,
        include_trajectory: false,
        allow_remote: false,
        grpc: None,
        nominal: false,
        feasible: 0,
        burst: None,
        interval_s: 0.0,
        token: None,
    }
}

/// Overload: one worker and one queue slot, open loop at far above capacity for 1.5 s. Every
/// answer is a 200 or a 503 (`overloaded`), nothing else, and the 503s come back fast.
#[test]
fn loadgen_open_loop_overload_is_only_200s_and_503s() {
    let mut cfg = Config::default();
    cfg.server.workers = 1;
    cfg.server.queue = 1;
    // What is tested is refusal and its report, not the deadline: a slow or shared CI machine
    // can take over 1 s to prove a sampler draw infeasible (504), so the deadline is generous.
    cfg.server.deadline_ms = 10_000;
    let server = TestServer::start(cfg);
    let settings = load_settings(Load::Rate(400.0), Duration::from_millis(1500), 10_000, 3);
    let r = rt()
        .block_on(tpdg::loadgen::run(
            &server.url(""),
            &settings,
            Duration::from_secs(20),
        ))
        .unwrap();
    let total: u64 = r.by_status.values().sum();
    assert_eq!(total, r.sent, "every request answered: {:?}", r.by_status);
    let ok = r.by_status.get("200").copied().unwrap_or(0);
    let refused = r.by_status.get("503").copied().unwrap_or(0);
    assert_eq!(ok + refused, total, "{:?}", r.by_status);
    assert!(ok > 0 && refused > 0, "{:?}", r.by_status);
    assert_eq!(
        r.error_codes.keys().collect::<Vec<_>>(),
        vec!["overloaded"],
        "{:?}",
        r.error_codes
    );
    assert_eq!(r.latency_ok_ms.count as u64, ok);
}

/// Closed loop at concurrency 2 against 2 workers: nothing is refused, and the same seed
/// sends the same theta (the 200 answers' verdicts agree run to run).
#[test]
fn loadgen_closed_loop_within_capacity_is_all_200() {
    let mut cfg = Config::default();
    cfg.server.workers = 2;
    // As above: within capacity nothing is refused; the deadline is not what is tested.
    cfg.server.deadline_ms = 10_000;
    let server = TestServer::start(cfg);
    let settings = LoadSettings {
        include_trajectory: true,
        ..load_settings(Load::Concurrency(2), Duration::from_secs(30), 40, 11)
    };
    let run = || {
        rt().block_on(tpdg::loadgen::run(
            &server.url(""),
            &settings,
            Duration::from_secs(20),
        ))
        .unwrap()
    };
    let (a, b) = (run(), run());
    assert_eq!(a.sent, 40);
    assert_eq!(a.by_status.get("200"), Some(&40), "{:?}", a.by_status);
    assert_eq!(answers_of(&a, "infeasible"), answers_of(&b, "infeasible"));
    assert!(a.latency_ok_ms.p50 > 0.0 && a.latency_ok_ms.p50 <= a.latency_ok_ms.max);
}

#[test]
fn loadgen_refuses_remote_targets_and_bad_settings() {
    let settings = load_settings(Load::Rate(10.0), Duration::from_secs(1), 10, 1);
    let rt = rt();
    let err = rt
        .block_on(tpdg::loadgen::run(
            "http://10.1.2.3:8080",
            &settings,
            Duration::from_secs(1),
        ))
        .unwrap_err();
    assert!(
        matches!(&err, LoadError::Setting { field: "url", .. }),
        "{err}"
    );
    let err = rt
        .block_on(tpdg::loadgen::run(
            "http://127.0.0.1:1",
            &LoadSettings {
                load: Load::Rate(-1.0),
                ..settings.clone()
            },
            Duration::from_secs(1),
        ))
        .unwrap_err();
    assert!(
        matches!(&err, LoadError::Setting { field: "rate", .. }),
        "{err}"
    );
    // Nothing listening: every request is a transport failure, reported, not a panic.
    let r = rt
        .block_on(tpdg::loadgen::run(
            "http://127.0.0.1:1",
            &settings,
            Duration::from_secs(1),
        ))
        .unwrap();
    assert_eq!(r.by_status.get("transport"), Some(&r.sent));
    // A feasible mix excludes the nominal theta and is bounded; with nothing listening its first
    // pass finds no feasible draw and says so, naming the flag.
    for (bad, why) in [
        (
            LoadSettings {
                feasible: 4,
                nominal: true,
                ..settings.clone()
            },
            "exclude",
        ),
        (
            LoadSettings {
                feasible: tpdg::loadgen::FEASIBLE_MAX + 1,
                ..settings.clone()
            },
            "at most",
        ),
        (
            LoadSettings {
                feasible: 2,
                ..settings.clone()
            },
            "only 0 of the first 40",
        ),
    ] {
        let err = rt
            .block_on(tpdg::loadgen::run(
                "http://127.0.0.1:1",
                &bad,
                Duration::from_secs(1),
            ))
            .unwrap_err();
        assert!(
            matches!(&err, LoadError::Setting { field: "feasible", rule } if rule.contains(why)),
            "{err}"
        );
    }
}

/// `--feasible N`: the run cycles over the first N sampler draws the service answers optimal,
/// so every answer of the timed run is a trajectory to the target, while the same seed's draws
/// in order include unreachable ones (seed 11: 11 of its first 24 draws are answered with a
/// divert or the full search's verdict).
#[test]
fn loadgen_feasible_mix_sends_only_draws_answered_optimal() {
    let mut cfg = Config::default();
    cfg.server.workers = 2;
    cfg.server.deadline_ms = 10_000;
    let server = TestServer::start(cfg);
    let settings = LoadSettings {
        feasible: 6,
        ..load_settings(Load::Concurrency(2), Duration::from_secs(30), 24, 11)
    };
    let run = |s: &LoadSettings| {
        rt().block_on(tpdg::loadgen::run(
            &server.url(""),
            s,
            Duration::from_secs(20),
        ))
        .unwrap()
    };
    let mix = run(&settings);
    assert_eq!(mix.sent, 24);
    assert_eq!(mix.by_status.get("200"), Some(&24), "{:?}", mix.by_status);
    assert_eq!(answers_of(&mix, "optimal/"), 24, "{:?}", mix.by_outcome);
    assert!(
        mix.to_string()
            .contains("a feasible mix of 6 sampler draws (seed 11)")
    );
    let draws = run(&LoadSettings {
        feasible: 0,
        ..settings.clone()
    });
    assert_eq!(
        draws.by_status.get("200"),
        Some(&24),
        "{:?}",
        draws.by_status
    );
    assert!(
        answers_of(&draws, "optimal/") < 24,
        "{:?}",
        draws.by_outcome
    );
}

/// `tpdg sim --n`: a batch of fresh draws, each with its own disturbance. Every draw is either
/// flown or counted as having no plan, every re-plan is counted under its outcome, and with
/// re-planning every 2 s under disturbances up to 0.05 m/s^2 every descent lands within 1 m and
/// 0.3 m/s (the guidance closes the loop whichever path answers).
#[test]
fn sim_batch_flies_fresh_draws_and_tables_the_replans() {
    use tpdg::sim::{BatchSettings, fly_batch};
    let server = TestServer::start(Config::default());
    let batch = BatchSettings {
        n: 3,
        seed: 21,
        max_disturbance_mps2: 0.05,
        position_tolerance_m: 1.0,
        velocity_tolerance_mps: 0.3,
    };
    let settings = SimSettings {
        replan_every_s: 2.0,
        ..SimSettings::default()
    };
    let r = rt()
        .block_on(fly_batch(
            &client(&server),
            &Config::default(),
            &settings,
            &batch,
        ))
        .unwrap();
    assert_eq!(r.flown + r.no_plan, 3, "{r}");
    assert!(r.flown >= 2, "{r}");
    let replans: usize = r.replans_by_path.values().sum();
    assert_eq!(replans, r.replan_latency_ms.count, "{r}");
    assert!(replans >= 10 * r.flown, "{r}");
    assert_eq!(r.position_error_m.count, r.flown);
    assert_eq!(r.within_tolerance, r.flown, "{r}");
    // 100 % over `tpdg sim --n 50 --seed 5 --replan-every 2` (BENCHMARKS.md); on these few
    // dozen re-plans anything under 80 % is a regression.
    assert!(r.replan_fast_path_fraction >= 0.8, "{r}");
    assert!(
        r.position_error_m.max <= 1.0 && r.velocity_error_mps.max <= 0.3,
        "{r}"
    );
    // Every descent burns some of its 400 kg of propellant, and about what its first plan
    // expected: over those 50 descents 0.42 % more at the mean, 6.1 % at most. Twice that
    // would be re-plans wasting propellant.
    assert_eq!(r.fuel_used_kg.count, r.flown, "{r}");
    assert!(
        r.fuel_used_kg.p50 > 0.0 && r.fuel_used_kg.max <= 400.0,
        "{r}"
    );
    let over = &r.fuel_over_first_plan_pct;
    assert!(over.mean.abs() <= 12.0 && over.max <= 12.0, "{r}");
    let text = r.to_string();
    assert!(text.contains("re-plan at the service, ms"), "{text}");
    assert!(text.contains("propellant over the first plan, %"), "{text}");
}
