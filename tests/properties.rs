//! Property tests of the request edge: arbitrary bytes, arbitrary JSON, and requests with
//! arbitrary numbers never panic and never give a 5xx; every 422 names its field; theta
//! validation accepts or names the field for any numbers at all (NaN and infinities included).
//! Requests go through the real router in-process (`tower::ServiceExt::oneshot`).

use std::sync::{Arc, OnceLock};

use axum::body::Body;
use axum::http::{Request, StatusCode};
use proptest::prelude::*;
use serde_json::{Value, json};
use tower::ServiceExt;
use tpdg::server::{AppState, router};
use tpdg::{Config, Theta};

struct Harness {
    rt: tokio::runtime::Runtime,
    state: Arc<AppState>,
}

fn harness() -> &'static Harness {
    static H: OnceLock<Harness> = OnceLock::new();
    H.get_or_init(|| Harness {
        rt: tokio::runtime::Runtime::new().unwrap(),
        state: AppState::new(Config::default()).unwrap(),
    })
}

/// POSTs `body` to `path` and returns the status and the parsed body.
fn post(path: &str, body: Vec<u8>) -> (StatusCode, Value) {
    let h = harness();
    h.rt.block_on(async {
        let req = Request::post(path)
            .header("content-type", "application/json")
            .body(Body::from(body))
            .unwrap();
        let resp = router(h.state.clone(), true).oneshot(req).await.unwrap();
        let status = resp.status();
        let bytes = axum::body::to_bytes(resp.into_body(), usize::MAX)
            .await
            .unwrap();
        (
            status,
            serde_json::from_slice(&bytes).unwrap_or(Value::Null),
        )
    })
}

/// The invariants of every answer: no 5xx, the error shape on 4xx, a field on 422.
fn check(status: StatusCode, body: &Value) -> Result<(), TestCaseError> {
    prop_assert!(!status.is_server_error(), "{status}: {body}");
    if status.is_client_error() {
        let e = &body["error"];
        prop_assert!(e["code"].is_string(), "{status}: {body}");
        prop_assert!(
            e["message"].as_str().is_some_and(|m| !m.is_empty()),
            "{body}"
        );
        if status == StatusCode::UNPROCESSABLE_ENTITY {
            prop_assert!(
                e["field"].as_str().is_some_and(|f| !f.is_empty()),
                "422 without a field: {body}"
            );
        }
    } else {
        prop_assert_eq!(status, StatusCode::OK);
    }
    Ok(())
}

/// Any JSON value, a few levels deep, with keys that sometimes are the API's own.
fn json_value() -> impl Strategy<Value = Value> {
    let key = prop_oneof![
        Just("theta".to_string()),
        Just("mode".to_string()),
        Just("m0_kg".to_string()),
        Just("r0".to_string()),
        Just("include_trajectory".to_string()),
        "[a-z_]{0,12}",
    ];
    let leaf = prop_oneof![
        Just(Value::Null),
        any::<bool>().prop_map(Value::from),
        any::<i64>().prop_map(Value::from),
        any::<f64>()
            .prop_filter("JSON numbers are finite", |x| x.is_finite())
            .prop_map(Value::from),
        "\\PC{0,16}".prop_map(Value::from),
    ];
    leaf.prop_recursive(3, 24, 6, move |inner| {
        prop_oneof![
            prop::collection::vec(inner.clone(), 0..6).prop_map(Value::from),
            prop::collection::btree_map(key.clone(), inner, 0..6)
                .prop_map(|m| Value::Object(m.into_iter().collect())),
        ]
    })
}

/// Numbers a client could send: ordinary, huge, tiny, negative, zero.
fn number() -> impl Strategy<Value = f64> {
    prop_oneof![
        -1e6..1e6f64,
        -200.0..200.0f64,
        Just(0.0),
        Just(-0.0),
        Just(1e308),
        Just(-1e308),
        Just(5e-324),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_bytes_never_give_a_server_error(body in prop::collection::vec(any::<u8>(), 0..512)) {
        for path in ["/solve", "/solve/batch"] {
            let (status, v) = post(path, body.clone());
            check(status, &v)?;
        }
    }

    #[test]
    fn arbitrary_json_never_gives_a_server_error(v in json_value()) {
        let body = serde_json::to_vec(&v).unwrap();
        for path in ["/solve", "/solve/batch"] {
            let (status, out) = post(path, body.clone());
            check(status, &out)?;
        }
    }

    #[test]
    fn theta_validation_names_the_field_for_any_numbers(
        a in any::<f64>(), b in any::<f64>(), c in any::<f64>(),
        r in prop::collection::vec(any::<f64>(), 0..5),
        v in prop::collection::vec(any::<f64>(), 0..5),
    ) {
        let t = Theta { engine_angle_deg: a, glideslope_deg: b, pointing_deg: c, r0: r, v0: v };
        if let Err(e) = t.validate(&Config::default().limits) {
            prop_assert!(
                ["engine_angle_deg", "glideslope_deg", "pointing_deg", "r0", "v0"].contains(&e.field),
                "{e}"
            );
            prop_assert!(!e.rule.is_empty());
        }
    }
}

proptest! {
    // These may run real solves (a valid theta): fewer cases.
    #![proptest_config(ProptestConfig { cases: 40, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn requests_with_arbitrary_numbers_are_answered_or_refused_by_field(
        angles in prop::array::uniform3(number()),
        r0 in prop::collection::vec(number(), 2..5),
        v0 in prop::collection::vec(number(), 2..5),
        m0 in prop::option::of(number()),
        full in any::<bool>(),
    ) {
        let mut body = json!({
            "theta": {
                "engine_angle_deg": angles[0], "glideslope_deg": angles[1],
                "pointing_deg": angles[2], "r0": r0, "v0": v0,
            },
            "mode": if full { "full" } else { "tpdg" },
            "include_trajectory": false,
        });
        if let Some(m) = m0 {
            body["m0_kg"] = m.into();
        }
        let (status, out) = post("/solve", serde_json::to_vec(&body).unwrap());
        check(status, &out)?;
        if status == StatusCode::UNPROCESSABLE_ENTITY {
            let f = out["error"]["field"].as_str().unwrap();
            prop_assert!(f.starts_with("theta.") || f == "m0_kg", "{out}");
        }
    }
}
