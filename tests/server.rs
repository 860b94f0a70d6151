//! The real service on 127.0.0.1:0, over HTTP: solves, batch, every error case, overload,
//! deadline, metrics, degraded mode, the OpenAPI snapshot, random bodies, and SIGTERM drain.

use rand::{Rng, SeedableRng};
use serde_json::{Value, json};
use tpdg::server::AppState;
use tpdg::solve::{Trajectory, check};
use tpdg::{Config, Problem, Theta};

mod common;
use common::TestServer;

fn agent() -> ureq::Agent {
    ureq::Agent::config_builder()
        .http_status_as_error(false)
        .build()
        .into()
}

/// POST with a content type; returns (status, body text, retry-after).
fn post(url: &str, ctype: &str, body: &[u8]) -> (u16, String, Option<String>) {
    let mut r = agent()
        .post(url)
        .header("Content-Type", ctype)
        .send(body)
        .expect("http");
    let ra = r
        .headers()
        .get("retry-after")
        .map(|v| v.to_str().unwrap().to_string());
    (
        r.status().as_u16(),
        r.body_mut().read_to_string().unwrap_or_default(),
        ra,
    )
}

fn post_json(url: &str, v: &Value) -> (u16, Value) {
    let (s, text, _) = post(url, "application/json", v.to_string().as_bytes());
    (s, serde_json::from_str(&text).unwrap_or(Value::Null))
}

fn get(url: &str) -> (u16, String) {
    let mut r = agent().get(url).call().expect("http");
    (
        r.status().as_u16(),
        r.body_mut().read_to_string().unwrap_or_default(),
    )
}

fn nominal_json() -> Value {
    serde_json::to_value(Theta::nominal()).unwrap()
}

fn assert_verified(v: &Value) {
    assert_eq!(v["status"], "optimal", "{v}");
    let traj: Trajectory = serde_json::from_value(v["trajectory"].clone()).unwrap();
    let cfg = Config::default();
    let p = Problem::new(&cfg, &Theta::nominal().validate(&cfg.limits).unwrap());
    assert!(check(&p, &traj).unwrap().passed);
}

#[test]
fn nominal_solve_and_batch() {
    let s = TestServer::start(Config::default());
    let (code, v) = post_json(&s.url("/solve"), &json!({ "theta": nominal_json() }));
    assert_eq!(code, 200, "{v}");
    assert_ne!(v["path"], "fallback", "{v}");
    assert!((v["tf_s"].as_f64().unwrap() - 46.585).abs() < 1.0);
    assert_verified(&v);
    let (code, v) = post_json(
        &s.url("/solve"),
        &json!({ "theta": nominal_json(), "mode": "full", "include_trajectory": false }),
    );
    assert_eq!(code, 200);
    assert_eq!(v["path"], "full");
    assert!(v.get("trajectory").is_none());

    let mut bad = nominal_json();
    bad["engine_angle_deg"] = json!(95);
    let (code, v) = post_json(
        &s.url("/solve/batch"),
        &json!({ "thetas": [nominal_json(), bad, nominal_json()] }),
    );
    assert_eq!(code, 200, "{v}");
    let r = v["results"].as_array().unwrap();
    assert_eq!(r.len(), 3);
    assert_verified(&r[0]);
    assert_verified(&r[2]);
    assert_eq!(r[1]["error"]["code"], "invalid_theta");
    assert_eq!(r[1]["error"]["field"], "thetas[1].engine_angle_deg");
    let many: Vec<Value> = (0..Config::default().server.batch_max + 1)
        .map(|_| nominal_json())
        .collect();
    let (code, v) = post_json(&s.url("/solve/batch"), &json!({ "thetas": many }));
    assert_eq!(code, 422);
    assert_eq!(v["error"]["field"], "thetas");
}

#[test]
fn every_error_case_has_its_status_and_code() {
    let s = TestServer::start(Config::default());
    let err = |code: u16, text: &str| -> Value {
        let v: Value = serde_json::from_str(text).unwrap_or_else(|_| panic!("not JSON: {text}"));
        assert!(v["error"]["message"].is_string(), "{v}");
        assert!(code >= 400);
        v
    };
    let (c, t, _) = post(&s.url("/solve"), "application/json", b"{\"theta\": ");
    assert_eq!(c, 400);
    assert_eq!(err(c, &t)["error"]["code"], "malformed_json");

    let big = vec![b' '; Config::default().server.max_body_bytes + 10];
    let (c, t, _) = post(&s.url("/solve"), "application/json", &big);
    assert_eq!(c, 413);
    assert_eq!(err(c, &t)["error"]["code"], "payload_too_large");

    let (c, t, _) = post(
        &s.url("/solve"),
        "text/plain",
        json!({ "theta": nominal_json() }).to_string().as_bytes(),
    );
    assert_eq!(c, 415);
    assert_eq!(err(c, &t)["error"]["code"], "unsupported_media_type");

    let mut bad = nominal_json();
    bad["r0"] = json!([1, 2]);
    let (c, v) = post_json(&s.url("/solve"), &json!({ "theta": bad }));
    assert_eq!(c, 422);
    assert_eq!(v["error"]["code"], "invalid_theta");
    assert_eq!(v["error"]["field"], "theta.r0");

    let (c, v) = post_json(
        &s.url("/solve"),
        &json!({ "theta": nominal_json(), "turbo": true }),
    );
    assert_eq!(c, 422);
    assert_eq!(v["error"]["code"], "invalid_request");
    assert_eq!(v["error"]["field"], "turbo");

    let (c, v) = post_json(
        &s.url("/solve"),
        &json!({ "theta": nominal_json(), "mode": "fast" }),
    );
    assert_eq!(c, 422, "{v}");

    let (c, t) = get(&s.url("/nowhere"));
    assert_eq!(c, 404);
    assert_eq!(err(c, &t)["error"]["code"], "not_found");
    let (c, t) = get(&s.url("/solve"));
    assert_eq!(c, 405);
    assert_eq!(err(c, &t)["error"]["code"], "method_not_allowed");

    // An infeasible theta is an answer, not an error.
    let mut inf = nominal_json();
    inf["r0"] = json!([100, 100, 300]);
    inf["v0"] = json!([0, 0, -130]);
    let (c, v) = post_json(&s.url("/solve"), &json!({ "theta": inf }));
    assert_eq!(c, 200);
    assert_eq!(v["status"], "infeasible");
    assert!(v["reason"].is_string());
}

#[test]
fn overload_gives_503_with_retry_after_and_no_crash() {
    let mut cfg = Config::default();
    cfg.server.workers = 1;
    cfg.server.queue = 1;
    let s = TestServer::start(cfg);
    let url = s.url("/solve");
    let body =
        json!({ "theta": nominal_json(), "mode": "full", "include_trajectory": false }).to_string();
    let handles: Vec<_> = (0..8)
        .map(|_| {
            let (url, body) = (url.clone(), body.clone());
            std::thread::spawn(move || post(&url, "application/json", body.as_bytes()))
        })
        .collect();
    let results: Vec<_> = handles.into_iter().map(|h| h.join().unwrap()).collect();
    let ok = results.iter().filter(|r| r.0 == 200).count();
    let busy: Vec<_> = results.iter().filter(|r| r.0 == 503).collect();
    assert!(
        ok >= 1 && !busy.is_empty(),
        "{:?}",
        results.iter().map(|r| r.0).collect::<Vec<_>>()
    );
    assert_eq!(ok + busy.len(), 8, "only 200 and 503 expected");
    for b in busy {
        assert_eq!(b.2.as_deref(), Some("1"));
        assert!(b.1.contains("overloaded"));
    }
    let (c, _) = get(&s.url("/livez"));
    assert_eq!(c, 200);
    let (c, v) = post_json(&url, &json!({ "theta": nominal_json(), "mode": "full" }));
    assert_eq!(c, 200, "{v}");
}

/// A deadline no full search can meet (3 ms) is refused at admission, at once, instead of
/// spending a worker on an answer that would come too late (issue 16); the 504 of a search the
/// deadline cuts before any feasible probe is `tests/truncation.rs`'s sweep.
#[test]
fn a_deadline_no_search_can_meet_is_refused_at_admission() {
    let mut cfg = Config::default();
    cfg.server.deadline_ms = 3;
    let s = TestServer::start(cfg);
    let t = std::time::Instant::now();
    let (c, v) = post_json(
        &s.url("/solve"),
        &json!({ "theta": nominal_json(), "mode": "full" }),
    );
    assert_eq!(c, 503, "{v}");
    assert_eq!(v["error"]["code"], "overloaded");
    assert!(v["error"]["message"].as_str().unwrap().contains("deadline"));
    assert!(t.elapsed() < std::time::Duration::from_millis(500));
}

fn metric(text: &str, name: &str) -> f64 {
    text.lines()
        .filter(|l| l.starts_with(name))
        .filter_map(|l| l.rsplit(' ').next()?.parse::<f64>().ok())
        .sum()
}

#[test]
fn metrics_parse_and_move_with_requests() {
    let s = TestServer::start(Config::default());
    let (c, before) = get(&s.url("/metrics"));
    assert_eq!(c, 200);
    let (c, _) = post_json(&s.url("/solve"), &json!({ "theta": nominal_json() }));
    assert_eq!(c, 200);
    let _ = get(&s.url("/nowhere"));
    let (_, after) = get(&s.url("/metrics"));
    // Text exposition format: comments or `name{labels} value`.
    for line in after
        .lines()
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
    {
        let (name, value) = line
            .rsplit_once(' ')
            .unwrap_or_else(|| panic!("bad line {line}"));
        assert!(name.starts_with("tpdg_"), "{line}");
        assert!(value.parse::<f64>().is_ok(), "{line}");
    }
    assert_eq!(
        metric(&after, "tpdg_requests_total") - metric(&before, "tpdg_requests_total"),
        1.0
    );
    assert!(metric(&after, "tpdg_phase_seconds_count{phase=\"total\"}") >= 1.0);
    assert_eq!(
        metric(&after, "tpdg_http_errors_total{code=\"not_found\"}"),
        1.0
    );
    assert!(
        after.contains("tpdg_in_flight")
            && after.contains("tpdg_queue_depth")
            && after.contains("tpdg_over_budget_total")
    );
    assert_eq!(metric(&after, "tpdg_degraded"), 0.0);
    assert!(s.state.predictor.is_some());
}

#[test]
fn degraded_mode_serves_the_full_search_and_says_so() {
    let mut cfg = Config::default();
    cfg.models.dir = "/nonexistent/models".into();
    let e = AppState::new(cfg.clone())
        .err()
        .expect("refuses to start without models");
    assert!(e.to_string().contains("degraded_ok"), "{e}");
    cfg.server.degraded_ok = true;
    let s = TestServer::start(cfg);
    let (c, t) = get(&s.url("/readyz"));
    assert_eq!(c, 200);
    let v: Value = serde_json::from_str(&t).unwrap();
    assert_eq!(v["status"], "degraded");
    assert_eq!(v["models_loaded"], false);
    let (_, t) = get(&s.url("/v1/model"));
    assert!(t.contains("\"degraded\":true"), "{t}");
    let (_, m) = get(&s.url("/metrics"));
    assert_eq!(metric(&m, "tpdg_degraded"), 1.0);
    let (c, v) = post_json(&s.url("/solve"), &json!({ "theta": nominal_json() }));
    assert_eq!(c, 200);
    assert_eq!(v["path"], "full");
    assert_verified(&v);
}

#[test]
fn openapi_matches_snapshot() {
    let doc = serde_json::to_string_pretty(&tpdg::server::openapi()).unwrap() + "\n";
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/openapi.json");
    if std::env::var_os("UPDATE_SNAPSHOTS").is_some() {
        std::fs::write(&path, &doc).unwrap();
    }
    let want = std::fs::read_to_string(&path).expect("snapshot (UPDATE_SNAPSHOTS=1 writes it)");
    assert_eq!(
        doc, want,
        "OpenAPI changed: review, then UPDATE_SNAPSHOTS=1 cargo test --test server"
    );
    let v: Value = serde_json::from_str(&doc).unwrap();
    for route in [
        "/solve",
        "/solve/batch",
        "/livez",
        "/readyz",
        "/v1/model",
        "/metrics",
    ] {
        assert!(v["paths"][route].is_object(), "{route} missing");
    }
    let s = TestServer::start(Config::default());
    let (c, served) = get(&s.url("/openapi.json"));
    assert_eq!(c, 200);
    assert_eq!(serde_json::from_str::<Value>(&served).unwrap(), v);
}

#[test]
fn random_and_malformed_bodies_never_500() {
    let s = TestServer::start(Config::default());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(99);
    let valid = json!({ "theta": nominal_json(), "include_trajectory": false })
        .to_string()
        .into_bytes();
    let samples: [&[u8]; 6] = [
        b"null",
        b"[]",
        b"{}",
        b"{\"theta\": null}",
        b"\"x\"",
        b"{\"theta\": {\"r0\": \"a\"}}",
    ];
    for i in 0..200 {
        let body: Vec<u8> = match i % 4 {
            0 => (0..rng.random_range(0..64)).map(|_| rng.random()).collect(),
            1 => samples[i % samples.len()].to_vec(),
            // Mutate one byte of a valid body.
            2 => {
                let mut b = valid.clone();
                let k = rng.random_range(0..b.len());
                b[k] = rng.random_range(32..127);
                b
            }
            _ => {
                let mut b = valid.clone();
                b.truncate(rng.random_range(0..b.len()));
                b
            }
        };
        let (c, t, _) = post(&s.url("/solve"), "application/json", &body);
        assert!(
            c < 500 || c == 503 || c == 504,
            "status {c} for {:?}: {t}",
            String::from_utf8_lossy(&body)
        );
    }
    assert_eq!(get(&s.url("/livez")).0, 200);
}

#[test]
fn sigterm_drains_in_flight_requests_and_exits_0() {
    // A batch of full searches takes a few hundred ms on this machine; the deadline is generous
    // so that admission (one worker for full searches) takes all six.
    let (mut child, addr) = common::spawn_serve(&[
        ("TPDG__SERVER__GRPC_LISTEN", "127.0.0.1:0"),
        ("TPDG__SERVER__DEADLINE_MS", "10000"),
    ]);
    let body =
        json!({ "thetas": vec![nominal_json(); 6], "mode": "full", "include_trajectory": false })
            .to_string();
    let url = format!("http://{addr}/solve/batch");
    let inflight = std::thread::spawn(move || post(&url, "application/json", body.as_bytes()));
    std::thread::sleep(std::time::Duration::from_millis(60));
    unsafe {
        libc::kill(child.id() as i32, libc::SIGTERM);
    }
    let (code, text, _) = inflight.join().unwrap();
    assert_eq!(code, 200, "{text}");
    let v: Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v["results"].as_array().unwrap().len(), 6);
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(0));
}

/// A re-planning vehicle sends its current mass: accepted in (dry, wet], predicted (the mass
/// is a model input) and answered on the fast path with a trajectory starting at that mass;
/// anything else is a 422 naming `m0_kg`.
#[test]
fn current_mass_is_validated_and_used() {
    let s = TestServer::start(Config::default());
    let (code, v) = post_json(
        &s.url("/solve"),
        &json!({ "theta": nominal_json(), "m0_kg": 1850.0 }),
    );
    assert_eq!(code, 200, "{v}");
    assert_eq!(v["status"], "optimal");
    assert!(
        matches!(v["path"].as_str(), Some("reduced" | "repaired")),
        "{v}"
    );
    let m0 = v["trajectory"]["mass_kg"][0].as_f64().unwrap();
    assert!((m0 - 1850.0).abs() < 1e-6, "{m0}");
    for bad in [json!(1400.0), json!(2000.0), json!("heavy")] {
        let (code, v) = post_json(
            &s.url("/solve"),
            &json!({ "theta": nominal_json(), "m0_kg": bad }),
        );
        assert_eq!(code, 422, "{v}");
        assert_eq!(v["error"]["field"], "m0_kg", "{v}");
    }
}

/// A re-plan that reports the plan it was flying has that plan's time to go tried first: at
/// tf* itself (from a full search) the first reduced solve is the full problem's optimum there;
/// a time to go no final time can meet is certified infeasible and the model's tf answers
/// next; a plan that has ended, or a non-positive tf, is a 422 naming the field.
#[test]
fn previous_plan_time_to_go_is_tried_first_and_validated() {
    let s = TestServer::start(Config::default());
    let solve = |extra: Value| {
        let mut body = json!({ "theta": nominal_json(), "m0_kg": 1850.0 });
        for (k, v) in extra.as_object().unwrap() {
            body[k] = v.clone();
        }
        post_json(&s.url("/solve"), &body)
    };
    let (code, full) = solve(json!({ "mode": "full" }));
    assert_eq!(code, 200, "{full}");
    let tf_star = full["tf_s"].as_f64().unwrap();
    let fuel_star = full["fuel_kg"].as_f64().unwrap();

    let (code, v) =
        solve(json!({ "previous_plan": { "tf_s": tf_star + 10.0, "elapsed_s": 10.0 } }));
    assert_eq!(code, 200, "{v}");
    assert_eq!(v["status"], "optimal", "{v}");
    assert_eq!(v["pipeline"]["tf_attempts"], 1, "{v}");
    // The full search finds tf* to 1e-3 s; the fuel is flat there (quadratic in the tf
    // error), so the answer at tf* matches its fuel to far better than 1e-4.
    let fuel = v["fuel_kg"].as_f64().unwrap();
    assert!(
        (fuel - fuel_star).abs() <= 1e-4 * fuel_star,
        "{fuel} vs {fuel_star}"
    );

    // One second to go: below the shortest feasible tf, certified infeasible; the model's tf
    // is the second attempt and its answer is verified like any other.
    let (code, v) = solve(json!({ "previous_plan": { "tf_s": 11.0, "elapsed_s": 10.0 } }));
    assert_eq!(code, 200, "{v}");
    assert_eq!(v["status"], "optimal", "{v}");
    assert!(v["pipeline"]["tf_attempts"].as_u64().unwrap() >= 2, "{v}");
    assert!(
        matches!(v["path"].as_str(), Some("repaired" | "fallback")),
        "{v}"
    );

    for (bad, field) in [
        (
            json!({ "tf_s": 30.0, "elapsed_s": 30.0 }),
            "previous_plan.elapsed_s",
        ),
        (
            json!({ "tf_s": 30.0, "elapsed_s": -1.0 }),
            "previous_plan.elapsed_s",
        ),
        (
            json!({ "tf_s": 0.0, "elapsed_s": 0.0 }),
            "previous_plan.tf_s",
        ),
    ] {
        let (code, v) = solve(json!({ "previous_plan": bad }));
        assert_eq!(code, 422, "{v}");
        assert_eq!(v["error"]["field"], field, "{v}");
    }
}

/// `/v1/model` says which models answer: the ones compiled into the binary by default, a
/// configured directory when one is set (the same files here, so the same manifest).
#[test]
fn model_info_names_the_models_in_use() {
    let s = TestServer::start(Config::default());
    let (c, t) = get(&s.url("/v1/model"));
    assert_eq!(c, 200);
    let embedded: Value = serde_json::from_str(&t).unwrap();
    assert_eq!(embedded["loaded"], true);
    assert_eq!(embedded["predictor"], "onnx");
    assert_eq!(embedded["source"], "embedded");
    assert!(
        embedded["manifest"]["layout_fingerprint"].is_string(),
        "{t}"
    );
    drop(s);

    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models");
    let mut cfg = Config::default();
    cfg.models.dir = dir.clone();
    let s = TestServer::start(cfg);
    let (_, t) = get(&s.url("/v1/model"));
    let from_dir: Value = serde_json::from_str(&t).unwrap();
    assert_eq!(from_dir["source"], dir.display().to_string());
    assert_eq!(from_dir["manifest"], embedded["manifest"]);
}

/// The service holds any `StrategyPredictor`: over the oracle, T-PDG requests are answered on
/// the reduced path with the oracle's strategy, and `/v1/model` names it.
#[test]
fn the_service_serves_an_injected_predictor() {
    use std::sync::Arc;
    use tpdg::predict::OraclePredictor;
    let state =
        AppState::with_predictor(Config::default(), Some(Arc::new(OraclePredictor)), None).unwrap();
    let s = TestServer::start_state(state);
    let (c, v) = post_json(&s.url("/solve"), &json!({ "theta": nominal_json() }));
    assert_eq!(c, 200);
    assert_eq!(v["pipeline"]["predictor"], "oracle");
    assert_eq!(v["path"], "reduced", "{v}");
    assert_verified(&v);
    let (_, t) = get(&s.url("/v1/model"));
    let info: Value = serde_json::from_str(&t).unwrap();
    assert_eq!(info["predictor"], "oracle");
    assert_eq!(info["loaded"], true);
}
