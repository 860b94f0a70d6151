//! The HTTP/JSON transport (axum): routes, handlers, the OpenAPI document, and the layers
//! every route shares (body limit, panic catcher, error counting).

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Instant;

use axum::Router;
use axum::extract::{Request, State};
use axum::http::{HeaderValue, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use utoipa::OpenApi;

use super::auth;
use super::error::{ApiError, ErrorBody, ErrorCode};
use super::extract::ApiJson;
use super::metrics::Metrics;
use super::playground;
use super::service;
use super::state::AppState;
use crate::api::{
    BatchRequest, BatchResponse, Health, Mode, OnInfeasible, SolveRequest, VehicleInfo,
};
use crate::solve::{Divert, SolveResponse};

#[derive(OpenApi)]
#[openapi(
    info(
        title = "tpdg",
        description = "Powered descent guidance: LCvx with transformer-predicted strategies"
    ),
    paths(
        solve,
        solve_batch,
        livez,
        readyz,
        model_info,
        vehicle,
        openapi_json,
        metrics_text
    ),
    components(schemas(
        SolveRequest,
        BatchRequest,
        BatchResponse,
        Health,
        ErrorBody,
        Mode,
        OnInfeasible,
        Divert,
        SolveResponse,
        VehicleInfo
    ))
)]
struct ApiDoc;

/// The OpenAPI 3 document of every route, generated from the types.
pub fn openapi() -> utoipa::openapi::OpenApi {
    ApiDoc::openapi()
}

/// The API router (with `/metrics` when `with_metrics`). With bearer tokens configured every
/// route but the probes (`/livez`, `/readyz`) and the playground page needs one.
pub fn router(state: Arc<AppState>, with_metrics: bool) -> Router {
    let mut api = Router::new()
        .route("/solve", post(solve))
        .route("/solve/batch", post(solve_batch))
        .route("/v1/model", get(model_info))
        .route("/v1/vehicle", get(vehicle))
        .route("/openapi.json", get(openapi_json));
    if with_metrics {
        api = api.route("/metrics", get(metrics_text));
    }
    let api = api.route_layer(axum::middleware::from_fn_with_state(
        state.clone(),
        require_token,
    ));
    let mut r = Router::new()
        .route("/livez", get(livez))
        .route("/readyz", get(readyz))
        .merge(api);
    if state.config.server.playground {
        r = r
            .route("/", get(playground::index))
            .route("/assets/{name}", get(playground::asset));
    }
    finish(r, state)
}

/// HTTP middleware: passes requests with an accepted token, answers 401 (with
/// `WWW-Authenticate: Bearer`) otherwise; a no-op when authentication is off.
pub async fn require_token(State(st): State<Arc<AppState>>, req: Request, next: Next) -> Response {
    if let Some(tokens) = &st.auth {
        let given = req
            .headers()
            .get(header::AUTHORIZATION)
            .map(HeaderValue::as_bytes);
        if !tokens.accepts(given) {
            let mut r = auth::unauthorized().into_response();
            r.headers_mut().insert(
                header::WWW_AUTHENTICATE,
                HeaderValue::from_static("Bearer realm=\"tpdg\""),
            );
            return r;
        }
    }
    next.run(req).await
}

/// The admin router (`/metrics` alone), for `server.admin_listen`.
pub fn admin_router(state: Arc<AppState>) -> Router {
    finish(Router::new().route("/metrics", get(metrics_text)), state)
}

fn finish(r: Router<Arc<AppState>>, state: Arc<AppState>) -> Router {
    let limit = state.config.server.max_body_bytes;
    r.fallback(not_found)
        .method_not_allowed_fallback(method_not_allowed)
        .layer(axum::extract::DefaultBodyLimit::max(limit))
        .layer(tower_http::catch_panic::CatchPanicLayer::custom(|_| {
            ApiError::new(
                StatusCode::INTERNAL_SERVER_ERROR,
                "internal",
                "the request handler failed",
            )
            .into_response()
        }))
        .layer(axum::middleware::map_response_with_state(
            state.clone(),
            count_errors,
        ))
        .with_state(state)
}

/// The one place HTTP error answers are counted: every [`ApiError`] response carries its
/// code ([`ErrorCode`]), whichever handler, extractor or fallback made it.
async fn count_errors(State(st): State<Arc<AppState>>, resp: Response) -> Response {
    if let Some(ErrorCode(code)) = resp.extensions().get::<ErrorCode>() {
        st.count_error(code);
    }
    resp
}

async fn not_found() -> ApiError {
    ApiError::new(StatusCode::NOT_FOUND, "not_found", "no such route")
}

async fn method_not_allowed() -> ApiError {
    ApiError::new(
        StatusCode::METHOD_NOT_ALLOWED,
        "method_not_allowed",
        "method not allowed on this route",
    )
}

/// A response's JSON, without the trajectory unless asked for.
fn render(resp: &SolveResponse, include_trajectory: bool) -> serde_json::Value {
    let mut v = serde_json::to_value(resp).expect("response serialises");
    if !include_trajectory && let Some(o) = v.as_object_mut() {
        o.remove("trajectory");
        if let Some(d) = o.get_mut("divert").and_then(|d| d.as_object_mut()) {
            d.remove("trajectory");
        }
    }
    v
}

/// Counts a request in `tpdg_in_flight` while it is handled.
struct InFlight<'a>(&'a Metrics);

impl<'a> InFlight<'a> {
    fn enter(m: &'a Metrics) -> Self {
        m.in_flight.inc();
        InFlight(m)
    }
}

impl Drop for InFlight<'_> {
    fn drop(&mut self) {
        self.0.in_flight.dec();
    }
}

/// Solve one landing problem.
#[utoipa::path(post, path = "/solve", request_body = SolveRequest,
    responses(
        (status = 200, description = "Verdict (optimal with a verified trajectory, infeasible or failed)", body = SolveResponse),
        (status = 400, description = "Malformed JSON", body = ErrorBody),
        (status = 413, description = "Body too large", body = ErrorBody),
        (status = 415, description = "Not application/json", body = ErrorBody),
        (status = 401, description = "Bearer token missing or wrong (when tokens are configured)", body = ErrorBody),
        (status = 408, description = "The body did not arrive within server.body_read_timeout_ms", body = ErrorBody),
        (status = 422, description = "Invalid theta or request field", body = ErrorBody),
        (status = 503, description = "Not admitted: queue full or its deadline would pass; see Retry-After", body = ErrorBody),
        (status = 504, description = "Deadline passed", body = ErrorBody)))]
async fn solve(
    State(st): State<Arc<AppState>>,
    body: Result<ApiJson<SolveRequest>, ApiError>,
) -> Result<axum::Json<serde_json::Value>, ApiError> {
    let start = Instant::now();
    let _guard = InFlight::enter(&st.metrics);
    let id = st.next_id();
    let deadline = service::deadline(&st, None);
    let result: Result<_, ApiError> = async {
        let ApiJson(req) = body?;
        let how = (req.mode, req.on_infeasible);
        let resp = service::solve_one(&st, &req.theta, (req.m0_kg, req.previous_plan), how, deadline).await?;
        tracing::info!(id, route = "/solve", path = ?resp.path, status = ?resp.status, solves = resp.solves,
            total_ms = resp.timings_ms.total, predict_ms = resp.timings_ms.predict,
            reduced_ms = resp.timings_ms.reduced_solve, fallback_ms = resp.timings_ms.fallback, "solved");
        Ok(axum::Json(render(&resp, req.include_trajectory)))
    }
    .await;
    if let Err(e) = &result {
        // Refusals under overload are counted in the metrics and logged only at debug level: a
        // flood would otherwise write thousands of lines a second.
        if e.detail.code == "overloaded" {
            tracing::debug!(id, route = "/solve", code = e.detail.code, "rejected");
        } else {
            tracing::info!(
                id,
                route = "/solve",
                code = e.detail.code,
                ms = start.elapsed().as_secs_f64() * 1e3,
                "rejected"
            );
        }
    }
    result
}

/// Solve several landing problems, answered in order.
#[utoipa::path(post, path = "/solve/batch", request_body = BatchRequest,
    responses(
        (status = 200, description = "One result or error per theta, in order", body = BatchResponse),
        (status = 400, description = "Malformed JSON", body = ErrorBody),
        (status = 413, description = "Body too large", body = ErrorBody),
        (status = 415, description = "Not application/json", body = ErrorBody),
        (status = 401, description = "Bearer token missing or wrong (when tokens are configured)", body = ErrorBody),
        (status = 408, description = "The body did not arrive within server.body_read_timeout_ms", body = ErrorBody),
        (status = 422, description = "Too many theta or a malformed field", body = ErrorBody),
        (status = 503, description = "Not admitted: queue full or its deadline would pass; see Retry-After", body = ErrorBody)))]
async fn solve_batch(
    State(st): State<Arc<AppState>>,
    body: Result<ApiJson<BatchRequest>, ApiError>,
) -> Result<axum::Json<BatchResponse>, ApiError> {
    let start = Instant::now();
    let _guard = InFlight::enter(&st.metrics);
    let id = st.next_id();
    let ApiJson(req) = body?;
    let n = req.thetas.len();
    let include = req.include_trajectory;
    let how = (req.mode, req.on_infeasible);
    let results = service::solve_batch(&st, req.thetas, how, None)
        .await?
        .into_iter()
        .map(|o| match o {
            Ok(resp) => render(&resp, include),
            Err(e) => serde_json::to_value(ErrorBody { error: e.detail }).expect("serialises"),
        })
        .collect();
    tracing::info!(
        id,
        route = "/solve/batch",
        n,
        ms = start.elapsed().as_secs_f64() * 1e3,
        "solved"
    );
    Ok(axum::Json(BatchResponse { results }))
}

/// Liveness: the process answers.
#[utoipa::path(get, path = "/livez", responses((status = 200, body = Health)))]
async fn livez(State(st): State<Arc<AppState>>) -> axum::Json<Health> {
    axum::Json(Health {
        status: "ok",
        models_loaded: st.predictor.is_some(),
        degraded_reason: st.degraded_reason.clone(),
    })
}

/// Readiness: 200 `ready` with models, 200 `degraded` when serving the full search only by
/// configuration, 503 `draining` during shutdown.
#[utoipa::path(get, path = "/readyz", responses((status = 200, body = Health), (status = 503, body = Health)))]
async fn readyz(State(st): State<Arc<AppState>>) -> Response {
    let models_loaded = st.predictor.is_some();
    let (code, status) = if st.draining.load(Ordering::SeqCst) {
        (StatusCode::SERVICE_UNAVAILABLE, "draining")
    } else if models_loaded {
        (StatusCode::OK, "ready")
    } else {
        (StatusCode::OK, "degraded")
    };
    (
        code,
        axum::Json(Health {
            status,
            models_loaded,
            degraded_reason: st.degraded_reason.clone(),
        }),
    )
        .into_response()
}

/// The model manifest (training data, architecture, metrics), or the degraded reason.
///
/// With models: `predictor` (its name), `source` (`embedded`: compiled into the binary, or the
/// model directory) and `manifest`.
#[utoipa::path(get, path = "/v1/model", responses((status = 200, description = "Model manifest", body = Object)))]
async fn model_info(State(st): State<Arc<AppState>>) -> axum::Json<serde_json::Value> {
    axum::Json(st.model_info())
}

/// The vehicle the service plans for (masses, engines, throttle range, speed limit).
#[utoipa::path(get, path = "/v1/vehicle", responses((status = 200, body = VehicleInfo)))]
async fn vehicle(State(st): State<Arc<AppState>>) -> axum::Json<VehicleInfo> {
    axum::Json(VehicleInfo::from(&st.config.vehicle))
}

/// This document.
#[utoipa::path(get, path = "/openapi.json", responses((status = 200, description = "OpenAPI 3 document", body = Object)))]
async fn openapi_json() -> axum::Json<utoipa::openapi::OpenApi> {
    axum::Json(openapi())
}

/// Prometheus metrics, text format.
#[utoipa::path(get, path = "/metrics", responses((status = 200, description = "Prometheus text format", body = String)))]
async fn metrics_text(State(st): State<Arc<AppState>>) -> Response {
    st.metrics.observe_pool(&st.pool);
    (
        [(header::CONTENT_TYPE, "text/plain; version=0.0.4")],
        st.metrics.render(),
    )
        .into_response()
}
