//! `tpdg serve`: the guidance service over HTTP/JSON (tokio + axum).
//!
//! Routes: `POST /solve`, `POST /solve/batch`, `GET /livez`, `GET /readyz`, `GET /v1/model`,
//! `GET /openapi.json`, `GET /metrics` (on the main port unless `server.admin_listen` is set).
//! Solves run on the bounded [`pool::Pool`], never on the async workers; each request carries
//! a deadline that the pipeline and its fallback honour. [`serve`] takes the listeners and a
//! shutdown future, so tests start the real server on 127.0.0.1:0 and stop it when they like;
//! on shutdown the server stops accepting, finishes in-flight requests and returns.

pub mod error;
pub mod grpc;
pub mod metrics;
pub mod pool;

use std::future::Future;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use axum::Router;
use axum::body::Bytes;
use axum::extract::State;
use axum::extract::rejection::BytesRejection;
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use serde::{Deserialize, Serialize};
use tokio::net::TcpListener;
use utoipa::{OpenApi, ToSchema};

use self::error::{ApiError, ErrorBody};
use self::metrics::Metrics;
use self::pool::Pool;
use crate::config::Config;
use crate::predict::{NoPredictor, OnnxPredictor, StrategyPredictor};
use crate::problem::{Problem, Theta};
use crate::solve::{SolveResponse, Status, solve_full, solve_tpdg};

/// Which algorithm a request asks for.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// The T-PDG pipeline (the full search when the service is degraded).
    #[default]
    Tpdg,
    /// The full LCvx search.
    Full,
}

fn yes() -> bool {
    true
}

/// Body of `POST /solve`.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SolveRequest {
    /// The landing problem.
    pub theta: Theta,
    /// Algorithm (default `tpdg`).
    #[serde(default)]
    pub mode: Mode,
    /// Include the trajectory in the answer (default true).
    #[serde(default = "yes")]
    pub include_trajectory: bool,
    /// Mass at the start of this descent, kg (default `vehicle.wet_mass_kg`): a vehicle that
    /// re-plans in flight sends its current mass. Must lie in (dry mass, wet mass].
    #[serde(default)]
    pub m0_kg: Option<f64>,
}

/// Body of `POST /solve/batch`.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct BatchRequest {
    /// The landing problems, answered in order (at most `server.batch_max`).
    pub thetas: Vec<Theta>,
    /// Algorithm for all of them (default `tpdg`).
    #[serde(default)]
    pub mode: Mode,
    /// Include trajectories (default true).
    #[serde(default = "yes")]
    pub include_trajectory: bool,
}

/// Body of a `POST /solve/batch` answer: one entry per theta, in order; an entry is either a
/// solve result or an error (e.g. that theta was invalid).
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct BatchResponse {
    /// Results in request order.
    #[schema(value_type = Vec<Object>)]
    pub results: Vec<serde_json::Value>,
}

/// Body of `GET /readyz` and `GET /livez`.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct Health {
    /// `ok`, `ready`, `degraded` or `draining`.
    pub status: &'static str,
    /// Whether the strategy models are loaded.
    pub models_loaded: bool,
    /// Why the service is degraded, when it is.
    pub degraded_reason: Option<String>,
}

/// Why the service cannot start.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// Models missing or corrupt and degraded mode not allowed.
    #[error(
        "cannot load the strategy models: {0} (set server.degraded_ok = true to serve the full search only)"
    )]
    Models(#[from] crate::predict::ModelError),
    /// Socket error.
    #[error("{0}")]
    Io(#[from] std::io::Error),
}

/// Shared state of the service.
pub struct AppState {
    /// Configuration.
    pub config: Arc<Config>,
    /// The trained predictor (None: degraded).
    pub predictor: Option<Arc<OnnxPredictor>>,
    /// Why degraded.
    pub degraded_reason: Option<String>,
    /// The solver pool.
    pub pool: Pool,
    /// Metrics.
    pub metrics: Metrics,
    /// Set at shutdown: `/readyz` answers 503.
    pub draining: AtomicBool,
    next_id: AtomicU64,
}

impl AppState {
    /// Loads the models (or degrades, if allowed) and starts the pool.
    pub fn new(config: Config) -> Result<Arc<Self>, ServeError> {
        let (predictor, degraded_reason) = match OnnxPredictor::load(&config.models.dir, &config) {
            Ok(p) => (Some(Arc::new(p)), None),
            Err(e) if config.server.degraded_ok => (None, Some(e.to_string())),
            Err(e) => return Err(ServeError::Models(e)),
        };
        let metrics = Metrics::new();
        metrics.degraded.set(i64::from(predictor.is_none()));
        let pool = Pool::new(config.server.workers, config.server.queue);
        Ok(Arc::new(AppState {
            config: Arc::new(config),
            predictor,
            degraded_reason,
            pool,
            metrics,
            draining: AtomicBool::new(false),
            next_id: AtomicU64::new(1),
        }))
    }

    fn fail(&self, e: ApiError) -> ApiError {
        self.metrics
            .errors
            .with_label_values(&[e.detail.code])
            .inc();
        e
    }
}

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
        SolveResponse
    ))
)]
struct ApiDoc;

/// The OpenAPI 3 document of every route, generated from the types.
pub fn openapi() -> utoipa::openapi::OpenApi {
    ApiDoc::openapi()
}

/// The API router.
pub fn router(state: Arc<AppState>, with_metrics: bool) -> Router {
    let mut r = Router::new()
        .route("/solve", post(solve))
        .route("/solve/batch", post(solve_batch))
        .route("/livez", get(livez))
        .route("/readyz", get(readyz))
        .route("/v1/model", get(model_info))
        .route("/openapi.json", get(openapi_json));
    if with_metrics {
        r = r.route("/metrics", get(metrics_text));
    }
    finish(r, state)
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
        .with_state(state)
}

async fn not_found(State(st): State<Arc<AppState>>) -> ApiError {
    st.fail(ApiError::new(
        StatusCode::NOT_FOUND,
        "not_found",
        "no such route",
    ))
}

async fn method_not_allowed(State(st): State<Arc<AppState>>) -> ApiError {
    st.fail(ApiError::new(
        StatusCode::METHOD_NOT_ALLOWED,
        "method_not_allowed",
        "method not allowed on this route",
    ))
}

/// Parses a JSON body: 415 without a JSON content type, 413 over the size limit, 400 when it
/// is not JSON, 422 when it is JSON of the wrong shape (naming the field when serde does).
fn parse<T: serde::de::DeserializeOwned>(
    headers: &HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> Result<T, ApiError> {
    let ct = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("");
    let mime = ct
        .split(';')
        .next()
        .unwrap_or("")
        .trim()
        .to_ascii_lowercase();
    if mime != "application/json" {
        return Err(ApiError::new(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "unsupported_media_type",
            format!("content-type must be application/json (got {ct:?})"),
        ));
    }
    let body = body.map_err(|e| {
        if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
            ApiError::new(
                StatusCode::PAYLOAD_TOO_LARGE,
                "payload_too_large",
                "request body exceeds server.max_body_bytes",
            )
        } else {
            ApiError::new(StatusCode::BAD_REQUEST, "bad_body", e.body_text())
        }
    })?;
    // serde_path_to_error knows where in the body a type error sits (`m0_kg`,
    // `theta.r0[1]`); serde_json's own message only names missing or unknown fields.
    let de = &mut serde_json::Deserializer::from_slice(&body);
    serde_path_to_error::deserialize(de).map_err(|pe| {
        use serde_json::error::Category;
        let path = pe.path().to_string();
        let e = pe.into_inner();
        match e.classify() {
            Category::Data => {
                let msg = e.to_string();
                let mut err = ApiError::new(
                    StatusCode::UNPROCESSABLE_ENTITY,
                    "invalid_request",
                    msg.clone(),
                );
                // A missing field is named in the message and the path is its parent; for
                // anything else (wrong type, unknown field) the path is the field itself.
                let named = msg.split('`').nth(1).map(|f| match path.as_str() {
                    "." | "" => f.to_string(),
                    p => format!("{p}.{f}"),
                });
                let field = if msg.contains("missing field") || matches!(path.as_str(), "." | "") {
                    named
                } else {
                    Some(path)
                };
                if let Some(f) = field {
                    err = err.field(f);
                }
                err
            }
            _ => ApiError::new(
                StatusCode::BAD_REQUEST,
                "malformed_json",
                format!("body is not valid JSON: {e}"),
            ),
        }
    })
}

/// Solves one validated theta on the pool within the deadline.
async fn run_one(
    st: &Arc<AppState>,
    theta: &Theta,
    m0_kg: Option<f64>,
    mode: Mode,
    deadline: Instant,
) -> Result<SolveResponse, ApiError> {
    let si = theta.validate(&st.config.limits).map_err(|e| {
        ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_theta",
            e.to_string(),
        )
        .field(format!("theta.{}", e.field))
    })?;
    let problem = match m0_kg {
        None => Problem::new(&st.config, &si),
        Some(m0) => Problem::with_initial_mass(&st.config, &si, m0).map_err(|rule| {
            ApiError::new(
                StatusCode::UNPROCESSABLE_ENTITY,
                "invalid_request",
                format!("`m0_kg` {rule}"),
            )
            .field("m0_kg")
        })?,
    };
    let predictor: Option<Arc<OnnxPredictor>> = if mode == Mode::Tpdg {
        st.predictor.clone()
    } else {
        None
    };
    let rx = st
        .pool
        .submit(move || match (mode, predictor) {
            (Mode::Full, _) => solve_full(&problem, Some(deadline)),
            (Mode::Tpdg, Some(p)) => solve_tpdg(&problem, p.as_ref(), Some(deadline)),
            // Degraded: no models, the pipeline falls through to the full search.
            (Mode::Tpdg, None) => solve_tpdg(
                &problem,
                &NoPredictor as &dyn StrategyPredictor,
                Some(deadline),
            ),
        })
        .map_err(|_| ApiError::overloaded())?;
    st.metrics.queue_depth.set(st.pool.queued());
    let out = rx.await.map_err(|_| {
        ApiError::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            "internal",
            "worker vanished",
        )
    })?;
    st.metrics.queue_depth.set(st.pool.queued());
    let resp = out.map_err(|p| {
        tracing::error!(panic = %p.0, "solver job panicked");
        ApiError::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            "internal",
            "the solver failed on this request",
        )
    })?;
    st.metrics.record(
        resp.path.as_str(),
        resp.status.as_str(),
        &resp.timings_ms,
        st.config.server.budget_ms,
    );
    Ok(resp)
}

fn render(resp: &SolveResponse, include_trajectory: bool) -> serde_json::Value {
    let mut v = serde_json::to_value(resp).expect("response serialises");
    if !include_trajectory {
        if let Some(o) = v.as_object_mut() {
            o.remove("trajectory");
        }
    }
    v
}

fn deadline_error(resp: &SolveResponse) -> ApiError {
    ApiError::new(
        StatusCode::GATEWAY_TIMEOUT,
        "deadline_exceeded",
        resp.reason
            .clone()
            .unwrap_or_else(|| "the request deadline passed".into()),
    )
}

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
        (status = 422, description = "Invalid theta or request field", body = ErrorBody),
        (status = 503, description = "Overloaded; see Retry-After", body = ErrorBody),
        (status = 504, description = "Deadline passed", body = ErrorBody)))]
async fn solve(
    State(st): State<Arc<AppState>>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> Response {
    let start = Instant::now();
    let _guard = InFlight::enter(&st.metrics);
    let id = st.next_id.fetch_add(1, Ordering::Relaxed);
    let deadline = start + Duration::from_millis(st.config.server.deadline_ms);
    let result = async {
        let req: SolveRequest = parse(&headers, body)?;
        let resp = run_one(&st, &req.theta, req.m0_kg, req.mode, deadline).await?;
        if resp.status == Status::DeadlineExceeded {
            return Err(deadline_error(&resp));
        }
        tracing::info!(id, route = "/solve", path = ?resp.path, status = ?resp.status, solves = resp.solves,
            total_ms = resp.timings_ms.total, predict_ms = resp.timings_ms.predict,
            reduced_ms = resp.timings_ms.reduced_solve, fallback_ms = resp.timings_ms.fallback, "solved");
        Ok(axum::Json(render(&resp, req.include_trajectory)))
    }
    .await;
    match result {
        Ok(json) => json.into_response(),
        Err(e) => {
            tracing::info!(
                id,
                route = "/solve",
                code = e.detail.code,
                ms = start.elapsed().as_secs_f64() * 1e3,
                "rejected"
            );
            st.fail(e).into_response()
        }
    }
}

/// Solve several landing problems, answered in order.
#[utoipa::path(post, path = "/solve/batch", request_body = BatchRequest,
    responses(
        (status = 200, description = "One result or error per theta, in order", body = BatchResponse),
        (status = 400, description = "Malformed JSON", body = ErrorBody),
        (status = 413, description = "Body too large", body = ErrorBody),
        (status = 415, description = "Not application/json", body = ErrorBody),
        (status = 422, description = "Too many theta or a malformed field", body = ErrorBody),
        (status = 503, description = "Overloaded; see Retry-After", body = ErrorBody)))]
async fn solve_batch(
    State(st): State<Arc<AppState>>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> Response {
    let start = Instant::now();
    let _guard = InFlight::enter(&st.metrics);
    let id = st.next_id.fetch_add(1, Ordering::Relaxed);
    let result = async {
        let req: BatchRequest = parse(&headers, body)?;
        let max = st.config.server.batch_max;
        if req.thetas.len() > max || req.thetas.is_empty() {
            return Err(ApiError::new(
                StatusCode::UNPROCESSABLE_ENTITY,
                "invalid_request",
                format!(
                    "thetas must hold 1 to {max} entries (got {})",
                    req.thetas.len()
                ),
            )
            .field("thetas"));
        }
        let include = req.include_trajectory;
        let results = run_batch(&st, req.thetas.clone(), req.mode)
            .await?
            .into_iter()
            .map(|o| match o {
                Ok(resp) => render(&resp, include),
                Err(e) => {
                    st.metrics.errors.with_label_values(&[e.detail.code]).inc();
                    serde_json::to_value(ErrorBody { error: e.detail }).expect("serialises")
                }
            })
            .collect();
        tracing::info!(
            id,
            route = "/solve/batch",
            n = req.thetas.len(),
            ms = start.elapsed().as_secs_f64() * 1e3,
            "solved"
        );
        Ok(axum::Json(BatchResponse { results }))
    }
    .await;
    match result {
        Ok(json) => json.into_response(),
        Err(e) => st.fail(e).into_response(),
    }
}

/// Runs futures concurrently and collects their outputs in order.
/// Solves every theta of a batch on the pool, in order. Each entry gets the full deadline
/// from when it is submitted; entries run in parallel on the pool, so a batch takes about
/// ceil(n / workers) solve times. An entry's error names it (`thetas[1].r0`); if any entry
/// was refused for overload, the whole batch is (the caller retries it as one).
async fn run_batch(
    st: &Arc<AppState>,
    thetas: Vec<Theta>,
    mode: Mode,
) -> Result<Vec<Result<SolveResponse, ApiError>>, ApiError> {
    let futs = thetas.into_iter().enumerate().map(|(i, theta)| {
        let st = st.clone();
        async move {
            let deadline = Instant::now() + Duration::from_millis(st.config.server.deadline_ms);
            match run_one(&st, &theta, None, mode, deadline).await {
                Ok(resp) if resp.status == Status::DeadlineExceeded => Err(deadline_error(&resp)),
                Ok(resp) => Ok(resp),
                Err(mut e) => {
                    if let Some(f) = e.detail.field.take() {
                        e.detail.field =
                            Some(format!("thetas[{i}].{}", f.trim_start_matches("theta.")));
                    }
                    Err(e)
                }
            }
        }
    });
    let outs = futures_join_all(futs).await;
    if outs
        .iter()
        .any(|o| matches!(o, Err(e) if e.detail.code == "overloaded"))
    {
        return Err(ApiError::overloaded());
    }
    Ok(outs)
}

async fn futures_join_all<F>(futs: impl Iterator<Item = F>) -> Vec<F::Output>
where
    F: Future + Send + 'static,
    F::Output: Send + 'static,
{
    let handles: Vec<_> = futs.map(tokio::spawn).collect();
    let mut out = Vec::with_capacity(handles.len());
    for h in handles {
        out.push(h.await.expect("batch entry task"));
    }
    out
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
#[utoipa::path(get, path = "/v1/model", responses((status = 200, description = "Model manifest", body = Object)))]
async fn model_info(State(st): State<Arc<AppState>>) -> axum::Json<serde_json::Value> {
    axum::Json(match &st.predictor {
        Some(p) => {
            serde_json::json!({ "loaded": true, "degraded": false, "manifest": p.manifest_json() })
        }
        None => {
            serde_json::json!({ "loaded": false, "degraded": true, "reason": st.degraded_reason })
        }
    })
}

/// This document.
#[utoipa::path(get, path = "/openapi.json", responses((status = 200, description = "OpenAPI 3 document", body = Object)))]
async fn openapi_json() -> axum::Json<utoipa::openapi::OpenApi> {
    axum::Json(openapi())
}

/// Prometheus metrics, text format.
#[utoipa::path(get, path = "/metrics", responses((status = 200, description = "Prometheus text format", body = String)))]
async fn metrics_text(State(st): State<Arc<AppState>>) -> Response {
    st.metrics.queue_depth.set(st.pool.queued());
    (
        [(header::CONTENT_TYPE, "text/plain; version=0.0.4")],
        st.metrics.render(),
    )
        .into_response()
}

/// Serves HTTP until `shutdown` resolves, then drains: stops accepting, finishes in-flight
/// requests and returns. [`serve_all`] adds the gRPC transport.
pub async fn serve(
    state: Arc<AppState>,
    listener: TcpListener,
    admin: Option<TcpListener>,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    serve_all(state, listener, admin, None, shutdown).await
}

/// [`serve`], plus gRPC (`Guidance` and the standard health service) on `grpc` when given,
/// drained on the same signal: health turns NOT_SERVING, in-flight calls finish.
pub async fn serve_all(
    state: Arc<AppState>,
    listener: TcpListener,
    admin: Option<TcpListener>,
    grpc: Option<TcpListener>,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    let (tx, rx) = tokio::sync::watch::channel(false);
    let st = state.clone();
    tokio::spawn(async move {
        shutdown.await;
        st.draining.store(true, Ordering::SeqCst);
        let _ = tx.send(true);
    });
    let wait = |mut rx: tokio::sync::watch::Receiver<bool>| async move {
        let _ = rx.wait_for(|v| *v).await;
    };
    let app = router(state.clone(), admin.is_none());
    let main = axum::serve(listener, app).with_graceful_shutdown(wait(rx.clone()));
    let adm = async {
        match admin {
            Some(a) => {
                axum::serve(a, admin_router(state.clone()))
                    .with_graceful_shutdown(wait(rx.clone()))
                    .await
            }
            None => Ok(()),
        }
    };
    let rpc = async {
        let Some(l) = grpc else { return Ok(()) };
        let (reporter, health) = tonic_health::server::health_reporter();
        reporter
            .set_serving::<grpc::proto::guidance_server::GuidanceServer<grpc::GuidanceService>>()
            .await;
        let mut rx2 = rx.clone();
        let stop = async move {
            let _ = rx2.wait_for(|v| *v).await;
            reporter
                .set_not_serving::<grpc::proto::guidance_server::GuidanceServer<grpc::GuidanceService>>()
                .await;
        };
        // Our own listener, so tonic's tcp_nodelay setting does not reach it: without
        // TCP_NODELAY a small answer waits for the client's delayed ACK (~40 ms).
        use tokio_stream::StreamExt;
        let incoming = tokio_stream::wrappers::TcpListenerStream::new(l).map(|conn| {
            conn.and_then(|c| {
                c.set_nodelay(true)?;
                Ok(c)
            })
        });
        let server = tonic::transport::Server::builder()
            .add_service(health)
            .add_service(grpc::GuidanceService::server(state.clone()))
            .serve_with_incoming_shutdown(incoming, stop);
        // HTTP/2 graceful shutdown waits for every client to acknowledge; a client that never
        // does (hung, or simply idle on a stalled runtime) must not hold the process. In-flight
        // calls end by their deadline, so deadline + 1 s is enough for them.
        let grace = Duration::from_millis(state.config.server.deadline_ms) + Duration::from_secs(1);
        let mut rx3 = rx.clone();
        tokio::select! {
            r = server => r.map_err(std::io::Error::other),
            _ = async move {
                let _ = rx3.wait_for(|v| *v).await;
                tokio::time::sleep(grace).await;
            } => {
                tracing::warn!("gRPC drain took longer than the deadline; closing its connections");
                Ok(())
            }
        }
    };
    let (m, a, g) = tokio::join!(main, adm, rpc);
    m.and(a).and(g)
}

/// Resolves on SIGTERM or SIGINT.
pub async fn shutdown_signal() {
    use tokio::signal::unix::{SignalKind, signal};
    let mut term = signal(SignalKind::terminate()).expect("SIGTERM handler");
    let mut int = signal(SignalKind::interrupt()).expect("SIGINT handler");
    tokio::select! {
        _ = term.recv() => {}
        _ = int.recv() => {}
    }
    tracing::info!("shutdown signal: draining in-flight requests");
}
