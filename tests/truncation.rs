//! A search cut short says so: its best verified trajectory is returned with `optimality`
//! `deadline` or `max_solves`, never as a plain converged optimum, in the library, over HTTP
//! (with the `tpdg_truncated_total` counter) and over gRPC.

mod common;

use std::time::{Duration, Instant};

use common::TestServer;
use serde_json::{Value, json};
use tpdg::solve::{Optimality, Status, solve_full};
use tpdg::{Config, Problem, Theta};

fn nominal(cfg: &Config) -> Problem {
    Problem::new(cfg, &Theta::nominal().validate(&cfg.limits).unwrap())
}

/// `search.max_solves` below what the nominal search needs: the answer is the best verified
/// probe, marked `max_solves`, with the solves it spent.
#[test]
fn a_search_cut_by_max_solves_is_marked() {
    let cfg = Config::default();
    let full = solve_full(&nominal(&cfg), None);
    assert_eq!(full.status, Status::Optimal);
    assert_eq!(full.optimality, Some(Optimality::Converged));
    let mut cut = cfg.clone();
    cut.search.max_solves = 8;
    assert!(full.solves > 8, "the nominal search needs {}", full.solves);
    let r = solve_full(&nominal(&cut), None);
    assert_eq!(r.status, Status::Optimal);
    assert_eq!(r.optimality, Some(Optimality::MaxSolves));
    assert!(r.solves <= 8, "{} solves", r.solves);
    let sol = r.solution.as_ref().unwrap();
    assert!(sol.guard.passed, "a truncated answer is still verified");
    // Not better than the optimum (to the solver's accuracy), and a fair bound below it.
    let best = full.solution.as_ref().unwrap().fuel_kg;
    assert!(
        sol.fuel_kg >= best - 1e-6 * best,
        "{} < {best}",
        sol.fuel_kg
    );
    assert!(r.fuel_bound_kg.unwrap() <= sol.fuel_kg + 1e-9);
}

/// Deadlines from 0 up to the full search's own time: every answer is either a verified
/// trajectory (marked `deadline` when the search did not converge) or `deadline_exceeded`
/// without one; at least one deadline lands after the first feasible probe and gives the
/// marked answer. Timing varies with the machine, so the sweep is fine (40 deadlines) and
/// only the invariants are asserted, plus that the window was hit at least once.
#[test]
fn a_deadline_after_the_first_feasible_probe_gives_a_verified_marked_answer() {
    let cfg = Config::default();
    let p = nominal(&cfg);
    let t = Instant::now();
    let full = solve_full(&p, None);
    let total = t.elapsed();
    let mut marked = 0;
    for k in 0..40 {
        let d = total.mul_f64(k as f64 / 40.0);
        let r = solve_full(&p, Some(Instant::now() + d));
        match r.status {
            Status::Optimal => {
                assert!(r.solution.as_ref().unwrap().guard.passed);
                match r.optimality {
                    Some(Optimality::Deadline) => marked += 1,
                    Some(Optimality::Converged) => assert_eq!(r.solves, full.solves),
                    o => panic!("unexpected optimality {o:?}"),
                }
            }
            Status::DeadlineExceeded => assert!(r.solution.is_none()),
            s => panic!("unexpected status {s:?} at deadline {d:?}"),
        }
    }
    assert!(
        marked > 0,
        "no deadline in the sweep fell after the first feasible probe"
    );
}

/// Over HTTP and gRPC the mark is in the answer, and Prometheus counts it.
#[test]
fn the_service_marks_and_counts_truncated_answers() {
    let mut cfg = Config::default();
    cfg.search.max_solves = 8;
    let s = TestServer::start_with_grpc(cfg);
    let body = json!({ "theta": Theta::nominal(), "mode": "full", "include_trajectory": false });
    let v: Value = ureq::post(s.url("/solve"))
        .send_json(&body)
        .unwrap()
        .into_body()
        .read_json()
        .unwrap();
    assert_eq!(v["status"], "optimal");
    assert_eq!(v["optimality"], "max_solves");
    let m = s.metrics();
    assert!(
        m.contains("tpdg_truncated_total{reason=\"max_solves\"} 1"),
        "{m}"
    );
    let target = s.grpc_addr.unwrap().to_string();
    let a = tokio::runtime::Runtime::new().unwrap().block_on(async {
        let c = tpdg::client::Client::new("http://unused", Some(&target), Duration::from_secs(10))
            .unwrap();
        c.solve(&tpdg::api::SolveRequest {
            theta: Theta::nominal(),
            mode: tpdg::api::Mode::Full,
            include_trajectory: false,
            m0_kg: None,
            previous_plan: None,
            on_infeasible: tpdg::api::OnInfeasible::Divert,
        })
        .await
        .unwrap()
    });
    assert_eq!(a.body["optimality"], "max_solves");
}
