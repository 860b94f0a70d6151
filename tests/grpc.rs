//! The gRPC transport over a real connection on 127.0.0.1:0: a nominal solve that passes the
//! checker and matches the HTTP answer, every error code (INVALID_ARGUMENT naming the field,
//! RESOURCE_EXHAUSTED, DEADLINE_EXCEEDED), batch, model info, health; and the schema test that
//! fails when the JSON and protobuf messages drift apart.

mod common;

use std::collections::BTreeSet;
use std::time::Duration;

use common::TestServer;
use serde_json::{Value, json};
use tonic::Code;
use tpdg::server::grpc::proto::{self, guidance_client::GuidanceClient};
use tpdg::solve::{Trajectory, check};
use tpdg::{Config, Problem, Theta};

fn rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap()
}

async fn client(s: &TestServer) -> GuidanceClient<tonic::transport::Channel> {
    GuidanceClient::connect(format!("http://{}", s.grpc_addr.unwrap()))
        .await
        .unwrap()
}

fn theta_proto(t: &Theta) -> proto::Theta {
    proto::Theta {
        engine_angle_deg: t.engine_angle_deg,
        glideslope_deg: t.glideslope_deg,
        pointing_deg: t.pointing_deg,
        r0: t.r0.clone(),
        v0: t.v0.clone(),
    }
}

fn solve_req(t: &Theta, mode: proto::Mode) -> proto::SolveRequest {
    proto::SolveRequest {
        theta: Some(theta_proto(t)),
        mode: mode as i32,
        include_trajectory: Some(true),
        m0_kg: None,
        previous_plan: None,
        on_infeasible: 0,
    }
}

fn http_solve(s: &TestServer, body: &Value) -> Value {
    let mut r = ureq::post(&s.url("/solve"))
        .header("Content-Type", "application/json")
        .send(body.to_string().as_bytes())
        .unwrap();
    serde_json::from_str(&r.body_mut().read_to_string().unwrap()).unwrap()
}

#[test]
fn nominal_solve_passes_the_checker_and_matches_http() {
    let s = TestServer::start_with_grpc(Config::default());
    let rt = rt();
    let resp = rt
        .block_on(async {
            client(&s)
                .await
                .solve(solve_req(&Theta::nominal(), proto::Mode::Tpdg))
                .await
        })
        .unwrap()
        .into_inner();
    assert_eq!(resp.status, proto::Status::Optimal as i32);
    assert_eq!(resp.path, proto::Path::Reduced as i32);
    let tr = resp.trajectory.as_ref().unwrap();
    let xyz = |v: &[proto::Vec3]| v.iter().map(|p| [p.x, p.y, p.z]).collect::<Vec<_>>();
    let traj = Trajectory {
        t_s: tr.t_s.clone(),
        r_m: xyz(&tr.r_m),
        v_mps: xyz(&tr.v_mps),
        mass_kg: tr.mass_kg.clone(),
        thrust_n: xyz(&tr.thrust_n),
    };
    let cfg = Config::default();
    let p = Problem::new(&cfg, &Theta::nominal().validate(&cfg.limits).unwrap());
    assert!(check(&p, &traj).unwrap().passed);
    assert!(resp.guard.as_ref().unwrap().passed);

    // The same theta over HTTP: the pipeline is deterministic, so the same numbers.
    let h = http_solve(&s, &json!({ "theta": Theta::nominal() }));
    assert_eq!(h["path"], "reduced");
    assert_eq!(h["tf_s"].as_f64().unwrap(), resp.tf_s);
    assert_eq!(h["fuel_kg"].as_f64().unwrap(), resp.fuel_kg);
    assert_eq!(
        h["trajectory"]["t_s"].as_array().unwrap().len(),
        tr.t_s.len()
    );
    let tight: Vec<u32> = serde_json::from_value(h["strategy"]["tight"].clone()).unwrap();
    assert_eq!(tight, resp.strategy.as_ref().unwrap().tight);
}

#[test]
fn invalid_theta_is_invalid_argument_naming_the_field() {
    let s = TestServer::start_with_grpc(Config::default());
    let rt = rt();
    let mut bad = Theta::nominal();
    bad.r0 = vec![1.0, 2.0];
    let err = rt
        .block_on(async {
            client(&s)
                .await
                .solve(solve_req(&bad, proto::Mode::Tpdg))
                .await
        })
        .unwrap_err();
    assert_eq!(err.code(), Code::InvalidArgument);
    assert_eq!(
        err.metadata().get("tpdg-field").unwrap().to_str().unwrap(),
        "theta.r0"
    );
    assert!(err.message().contains("3 components"), "{}", err.message());

    // No theta at all, and an impossible mass.
    let err = rt
        .block_on(async { client(&s).await.solve(proto::SolveRequest::default()).await })
        .unwrap_err();
    assert_eq!(err.code(), Code::InvalidArgument);
    let mut req = solve_req(&Theta::nominal(), proto::Mode::Tpdg);
    req.m0_kg = Some(1000.0);
    let err = rt
        .block_on(async { client(&s).await.solve(req).await })
        .unwrap_err();
    assert_eq!(err.code(), Code::InvalidArgument);
    assert_eq!(err.metadata().get("tpdg-field").unwrap(), "m0_kg");

    // A previous plan that has already ended, then one that has not: accepted and answered.
    let mut req = solve_req(&Theta::nominal(), proto::Mode::Tpdg);
    req.m0_kg = Some(1850.0);
    req.previous_plan = Some(proto::PreviousPlan {
        tf_s: 40.0,
        elapsed_s: 41.0,
    });
    let err = rt
        .block_on(async { client(&s).await.solve(req.clone()).await })
        .unwrap_err();
    assert_eq!(err.code(), Code::InvalidArgument);
    assert_eq!(
        err.metadata().get("tpdg-field").unwrap(),
        "previous_plan.elapsed_s"
    );
    req.previous_plan = Some(proto::PreviousPlan {
        tf_s: 48.0,
        elapsed_s: 2.0,
    });
    let ok = rt
        .block_on(async { client(&s).await.solve(req).await })
        .unwrap()
        .into_inner();
    assert_eq!(ok.status, proto::Status::Optimal as i32);
}

#[test]
fn overload_is_resource_exhausted_and_the_server_survives() {
    let mut cfg = Config::default();
    cfg.server.workers = 1;
    cfg.server.queue = 1;
    let s = TestServer::start_with_grpc(cfg);
    let rt = rt();
    let codes: Vec<Code> = rt.block_on(async {
        let c = client(&s).await;
        let calls = (0..8).map(|_| {
            let mut c = c.clone();
            async move {
                c.solve(solve_req(&Theta::nominal(), proto::Mode::Full))
                    .await
                    .map_or_else(|e| e.code(), |_| Code::Ok)
            }
        });
        let handles: Vec<_> = calls.map(tokio::spawn).collect();
        let mut out = Vec::new();
        for h in handles {
            out.push(h.await.unwrap());
        }
        out
    });
    assert!(codes.contains(&Code::Ok), "{codes:?}");
    assert!(codes.contains(&Code::ResourceExhausted), "{codes:?}");
    assert!(
        codes
            .iter()
            .all(|c| matches!(c, Code::Ok | Code::ResourceExhausted)),
        "{codes:?}"
    );
    let after = rt
        .block_on(async {
            client(&s)
                .await
                .solve(solve_req(&Theta::nominal(), proto::Mode::Tpdg))
                .await
        })
        .unwrap();
    assert_eq!(after.into_inner().status, proto::Status::Optimal as i32);
}

/// Deadlines no full search can meet, the server's (3 ms) or the client's (`grpc-timeout`
/// 2 ms under a generous server deadline), are refused at admission: RESOURCE_EXHAUSTED with
/// a `retry-after`, not a worker spent on a late answer. tonic's own layer may answer the
/// client deadline first (CANCELLED "Timeout expired"); both end the call on time.
#[test]
fn deadlines_no_search_can_meet_are_refused_at_admission() {
    let mut cfg = Config::default();
    cfg.server.deadline_ms = 3;
    let s = TestServer::start_with_grpc(cfg);
    let rt = rt();
    let err = rt
        .block_on(async {
            client(&s)
                .await
                .solve(solve_req(&Theta::nominal(), proto::Mode::Full))
                .await
        })
        .unwrap_err();
    assert_eq!(err.code(), Code::ResourceExhausted, "{err}");
    assert!(err.message().starts_with("overloaded"), "{}", err.message());
    assert!(err.metadata().get("retry-after").is_some());

    let s = TestServer::start_with_grpc(Config::default());
    let err = rt
        .block_on(async {
            let mut req = tonic::Request::new(solve_req(&Theta::nominal(), proto::Mode::Full));
            req.metadata_mut()
                .insert("grpc-timeout", "2m".parse().unwrap());
            client(&s).await.solve(req).await
        })
        .unwrap_err();
    assert!(
        matches!(err.code(), Code::ResourceExhausted | Code::Cancelled),
        "{err}"
    );
}

#[test]
fn grpc_timeout_header_parses() {
    use tpdg::server::grpc::parse_grpc_timeout;
    assert_eq!(parse_grpc_timeout("5m"), Some(Duration::from_millis(5)));
    assert_eq!(parse_grpc_timeout("2S"), Some(Duration::from_secs(2)));
    assert_eq!(parse_grpc_timeout("100u"), Some(Duration::from_micros(100)));
    assert_eq!(parse_grpc_timeout("1H"), Some(Duration::from_secs(3600)));
    assert_eq!(parse_grpc_timeout("x"), None);
    assert_eq!(parse_grpc_timeout(""), None);
    assert_eq!(parse_grpc_timeout("5d"), None);
}

#[test]
fn batch_model_info_and_health() {
    let s = TestServer::start_with_grpc(Config::default());
    let rt = rt();
    let mut bad = Theta::nominal();
    bad.engine_angle_deg = 95.0;
    let batch = rt
        .block_on(async {
            client(&s)
                .await
                .solve_batch(proto::BatchRequest {
                    thetas: vec![theta_proto(&Theta::nominal()), theta_proto(&bad)],
                    mode: proto::Mode::Tpdg as i32,
                    include_trajectory: Some(false),
                    on_infeasible: 0,
                })
                .await
        })
        .unwrap()
        .into_inner();
    assert_eq!(batch.results.len(), 2);
    match &batch.results[0].entry {
        Some(proto::batch_entry::Entry::Result(r)) => {
            assert_eq!(r.status, proto::Status::Optimal as i32);
            assert!(r.trajectory.is_none(), "include_trajectory false");
        }
        other => panic!("{other:?}"),
    }
    match &batch.results[1].entry {
        Some(proto::batch_entry::Entry::Error(e)) => {
            assert_eq!(e.code, Code::InvalidArgument as i32);
            assert_eq!(e.field, "thetas[1].engine_angle_deg");
            assert_eq!(e.reason, "invalid_theta");
        }
        other => panic!("{other:?}"),
    }
    let empty = rt
        .block_on(async {
            client(&s)
                .await
                .solve_batch(proto::BatchRequest::default())
                .await
        })
        .unwrap_err();
    assert_eq!(empty.code(), Code::InvalidArgument);

    let info = rt
        .block_on(async {
            client(&s)
                .await
                .model_info(proto::ModelInfoRequest {})
                .await
        })
        .unwrap()
        .into_inner();
    assert!(!info.degraded);
    let m: Value = serde_json::from_str(&info.manifest_json).unwrap();
    assert!(m["layout_fingerprint"].is_string(), "{m}");

    use tonic_health::pb::health_check_response::ServingStatus;
    use tonic_health::pb::{HealthCheckRequest, health_client::HealthClient};
    for service in ["", "tpdg.v1.Guidance"] {
        let st = rt
            .block_on(async {
                let ch = tonic::transport::Channel::from_shared(format!(
                    "http://{}",
                    s.grpc_addr.unwrap()
                ))
                .unwrap()
                .connect()
                .await
                .unwrap();
                HealthClient::new(ch)
                    .check(HealthCheckRequest {
                        service: service.into(),
                    })
                    .await
            })
            .unwrap()
            .into_inner();
        assert_eq!(st.status, ServingStatus::Serving as i32, "{service:?}");
    }
}

/// Field paths of a protobuf message, recursively (`trajectory.r_m`, `guard.max_violation.tilt_deg`).
/// `Vec3` is a leaf: JSON writes it as a 3-element array.
fn proto_paths(fds: &prost_types::FileDescriptorSet, msg: &str) -> BTreeSet<String> {
    use prost_types::field_descriptor_proto::Type;
    fn walk(
        file: &prost_types::FileDescriptorProto,
        name: &str,
        prefix: &str,
        out: &mut BTreeSet<String>,
    ) {
        let m = file
            .message_type
            .iter()
            .find(|m| m.name() == name)
            .unwrap_or_else(|| panic!("no message {name}"));
        for f in &m.field {
            let path = format!("{prefix}{}", f.name());
            let t = f.type_name().rsplit('.').next().unwrap_or("");
            if f.r#type() == Type::Message && t != "Vec3" {
                walk(file, t, &format!("{path}."), out);
            } else {
                out.insert(path);
            }
        }
    }
    let mut out = BTreeSet::new();
    walk(&fds.file[0], msg, "", &mut out);
    out
}

/// Key paths of JSON values (objects recursively; arrays through their first object element).
fn json_paths(v: &Value, prefix: &str, out: &mut BTreeSet<String>) {
    if let Value::Object(m) = v {
        for (k, v) in m {
            let path = format!("{prefix}{k}");
            let inner = match v {
                Value::Array(a) => a.first().filter(|x| x.is_object()),
                Value::Object(_) => Some(v),
                _ => None,
            };
            match inner {
                Some(o) => json_paths(o, &format!("{path}."), out),
                None => {
                    out.insert(path);
                }
            }
        }
    }
}

/// One source of truth: every field of the JSON response (over answers that between them
/// carry every optional field) exists in the protobuf SolveResponse and vice versa; the same
/// for the request messages against the OpenAPI schema. Fails when either side gains a field.
#[test]
fn json_and_protobuf_messages_do_not_drift() {
    let fds = protox::compile(["tpdg/v1/guidance.proto"], ["proto"]).unwrap();
    let s = TestServer::start(Config::default());
    let mut json_resp = BTreeSet::new();
    let far = Theta {
        r0: vec![0.0, 0.0, 500.0],
        v0: vec![0.0, 0.0, -300.0],
        ..Theta::nominal()
    };
    // An unreachable target with a safe landing beside it: the answer carries a divert.
    let divert = Theta {
        r0: vec![5000.0, 0.0, 500.0],
        v0: vec![0.0, 0.0, 0.0],
        ..Theta::nominal()
    };
    for body in [
        json!({ "theta": Theta::nominal() }),
        json!({ "theta": Theta::nominal(), "mode": "full" }),
        // `divert: null` (no safe landing) is the same field as the object below.
        json!({ "theta": far, "mode": "full", "on_infeasible": "report" }),
        json!({ "theta": divert, "mode": "full" }),
        json!({ "theta": Theta::nominal(), "m0_kg": 1850.0 }),
    ] {
        json_paths(&http_solve(&s, &body), "", &mut json_resp);
    }
    let proto_resp = proto_paths(&fds, "SolveResponse");
    assert_eq!(json_resp, proto_resp, "SolveResponse: JSON vs protobuf");

    // Requests: the OpenAPI schema of the JSON types against the protobuf messages.
    let api: Value =
        serde_json::from_str(&std::fs::read_to_string("tests/data/openapi.json").unwrap()).unwrap();
    for (schema, msg) in [
        ("SolveRequest", "SolveRequest"),
        ("BatchRequest", "BatchRequest"),
        ("Theta", "Theta"),
    ] {
        let props: BTreeSet<String> = api["components"]["schemas"][schema]["properties"]
            .as_object()
            .unwrap()
            .keys()
            .cloned()
            .collect();
        let file = &fds.file[0];
        let fields: BTreeSet<String> = file
            .message_type
            .iter()
            .find(|m| m.name() == msg)
            .unwrap()
            .field
            .iter()
            .map(|f| f.name().to_string())
            .collect();
        assert_eq!(props, fields, "{schema}: JSON vs protobuf");
    }
}

/// `tpdg sim --grpc` lands the nominal case through the gRPC transport, like over HTTP.
#[test]
fn sim_over_grpc_lands_the_nominal_case() {
    let s = TestServer::start_with_grpc(Config::default());
    let target = s.grpc_addr.unwrap().to_string();
    let report = rt()
        .block_on(async {
            // Inside the runtime: the channel spawns its worker on creation.
            let client =
                tpdg::client::Client::new("http://unused", Some(&target), Duration::from_secs(20))
                    .unwrap();
            tpdg::sim::fly(
                &client,
                &Config::default(),
                &Theta::nominal(),
                &tpdg::sim::SimSettings::default(),
            )
            .await
        })
        .unwrap();
    assert!(report.position_error_m < 1.0 && report.velocity_error_mps < 0.1);
    assert!(report.replans >= 5 && report.replan_failures == 0);
}

/// `tpdg loadgen --grpc` over an overloaded server: only OK and RESOURCE_EXHAUSTED.
#[test]
fn loadgen_over_grpc_overload_is_only_ok_and_resource_exhausted() {
    let mut cfg = Config::default();
    cfg.server.workers = 1;
    cfg.server.queue = 1;
    // Refusal is tested, not the deadline (a slow CI machine may prove a draw infeasible late).
    cfg.server.deadline_ms = 10_000;
    let s = TestServer::start_with_grpc(cfg);
    let settings = tpdg::loadgen::LoadSettings {
        load: tpdg::loadgen::Load::Rate(400.0),
        duration: Duration::from_millis(1500),
        max_requests: 10_000,
        seed: 3,
        mode: tpdg::server::Mode::Tpdg,
        include_trajectory: false,
        allow_remote: false,
        grpc: Some(s.grpc_addr.unwrap().to_string()),
        nominal: false,
        feasible: 0,
        burst: None,
        interval_s: 0.0,
        token: None,
    };
    let r = rt()
        .block_on(tpdg::loadgen::run(
            "http://unused",
            &settings,
            Duration::from_secs(20),
        ))
        .unwrap();
    let ok = r.by_status.get("OK").copied().unwrap_or(0);
    let refused = r.by_status.get("RESOURCE_EXHAUSTED").copied().unwrap_or(0);
    assert!(ok > 0 && refused > 0, "{:?}", r.by_status);
    assert_eq!(ok + refused, r.sent, "{:?}", r.by_status);
    assert_eq!(r.latency_refused_ms.count as u64, refused);
}
