//! The gRPC transport (`proto/tpdg/v1/guidance.proto`, tonic), served by the same process as
//! HTTP on `server.grpc_listen`.
//!
//! It is a second front door to the same machinery ([`super::service`]): the same validation,
//! the same bounded pool and queue, the same deadline (the gRPC deadline when the client sets
//! one, capped by `server.deadline_ms`) and the same metrics. Only the encoding differs; the
//! conversions live in [`crate::api::convert`], beside the types they convert.

use std::sync::Arc;

use tonic::service::Interceptor;
use tonic::service::interceptor::InterceptedService;
use tonic::{Request, Response, Status as GrpcStatus};

use super::auth;
use super::error::ApiError;
use super::service;
use super::state::AppState;
pub use crate::api::convert::{FIELD_METADATA, parse_grpc_timeout, to_proto};
use crate::api::convert::{
    grpc_code, mode_from_proto, on_infeasible_from_proto, previous_plan_from_proto,
    theta_from_proto,
};
pub use crate::api::proto;
use crate::api::{Mode, OnInfeasible};
use crate::problem::Theta;

use proto::guidance_server::{Guidance, GuidanceServer};

/// The `Guidance` service over the shared state.
#[derive(Clone)]
pub struct GuidanceService {
    state: Arc<AppState>,
}

impl GuidanceService {
    /// The service over `state`, wrapped for tonic; requests are limited to
    /// `server.max_body_bytes`, as over HTTP, and need a bearer token when tokens are
    /// configured (UNAUTHENTICATED otherwise; the health service stays open to probes).
    pub fn server(state: Arc<AppState>) -> InterceptedService<GuidanceServer<Self>, TokenCheck> {
        let limit = state.config.server.max_body_bytes;
        let check = TokenCheck(state.clone());
        let inner = GuidanceServer::new(GuidanceService { state }).max_decoding_message_size(limit);
        InterceptedService::new(inner, check)
    }

    /// The one place gRPC error answers are counted and encoded: a status whose message
    /// starts with the API error code, the field in the `tpdg-field` metadata.
    fn reject(&self, e: &ApiError) -> GrpcStatus {
        self.state.count_error(e.detail.code);
        let msg = match &e.detail.field {
            Some(f) => format!("{}: {} ({})", e.detail.code, e.detail.message, f),
            None => format!("{}: {}", e.detail.code, e.detail.message),
        };
        let mut s = GrpcStatus::new(grpc_code(e.status.as_u16()), msg);
        if let Some(secs) = e.retry_after_s {
            s.metadata_mut().insert("retry-after", secs.into());
        }
        if let Some(f) = &e.detail.field
            && let Ok(v) = f.parse()
        {
            s.metadata_mut().insert(FIELD_METADATA, v);
        }
        s
    }
}

/// The gRPC side of [`super::auth`]: the `authorization` metadata must carry an accepted
/// bearer token when tokens are configured.
#[derive(Clone)]
pub struct TokenCheck(Arc<AppState>);

impl Interceptor for TokenCheck {
    fn call(&mut self, req: Request<()>) -> Result<Request<()>, GrpcStatus> {
        let Some(tokens) = &self.0.auth else {
            return Ok(req);
        };
        let given = req.metadata().get("authorization").map(|v| v.as_bytes());
        if tokens.accepts(given) {
            Ok(req)
        } else {
            let e = auth::unauthorized();
            self.0.count_error(e.detail.code);
            Err(GrpcStatus::unauthenticated(format!(
                "{}: {}",
                e.detail.code, e.detail.message
            )))
        }
    }
}

fn invalid(field: &str, message: String) -> ApiError {
    ApiError::invalid_request(field, message)
}

fn theta_of(t: Option<proto::Theta>, field: &str) -> Result<Theta, ApiError> {
    t.map(theta_from_proto)
        .ok_or_else(|| invalid(field, format!("`{field}` is required")))
}

fn mode_of(m: i32) -> Result<Mode, ApiError> {
    mode_from_proto(m).ok_or_else(|| invalid("mode", format!("unknown mode {m}")))
}

fn on_infeasible_of(m: i32) -> Result<OnInfeasible, ApiError> {
    on_infeasible_from_proto(m).ok_or_else(|| {
        invalid(
            "on_infeasible",
            format!("unknown on_infeasible {m} (0 or 1: divert, 2: report)"),
        )
    })
}

/// The client's `grpc-timeout`, when it set one.
fn client_timeout<T>(req: &Request<T>) -> Option<std::time::Duration> {
    req.metadata()
        .get("grpc-timeout")
        .and_then(|v| v.to_str().ok())
        .and_then(parse_grpc_timeout)
}

/// The request's deadline: the gRPC `grpc-timeout` when the client set one, never later than
/// `server.deadline_ms` from now.
fn deadline_of<T>(req: &Request<T>, st: &AppState) -> std::time::Instant {
    service::deadline(st, client_timeout(req))
}

fn error_entry(e: &ApiError) -> proto::Error {
    proto::Error {
        code: grpc_code(e.status.as_u16()) as i32,
        reason: e.detail.code.to_string(),
        message: e.detail.message.clone(),
        field: e.detail.field.clone().unwrap_or_default(),
    }
}

#[tonic::async_trait]
impl Guidance for GuidanceService {
    async fn solve(
        &self,
        req: Request<proto::SolveRequest>,
    ) -> Result<Response<proto::SolveResponse>, GrpcStatus> {
        let st = &self.state;
        let deadline = deadline_of(&req, st);
        let r = req.into_inner();
        let result = async {
            let theta = theta_of(r.theta, "theta")?;
            let how = (mode_of(r.mode)?, on_infeasible_of(r.on_infeasible)?);
            let start = (r.m0_kg, r.previous_plan.map(previous_plan_from_proto));
            let resp = service::solve_one(st, &theta, start, how, deadline).await?;
            Ok(to_proto(&resp, r.include_trajectory.unwrap_or(true)))
        }
        .await;
        result
            .map(Response::new)
            .map_err(|e: ApiError| self.reject(&e))
    }

    async fn solve_batch(
        &self,
        req: Request<proto::BatchRequest>,
    ) -> Result<Response<proto::BatchResponse>, GrpcStatus> {
        let client = client_timeout(&req);
        let r = req.into_inner();
        let include = r.include_trajectory.unwrap_or(true);
        let result = async {
            let how = (mode_of(r.mode)?, on_infeasible_of(r.on_infeasible)?);
            let thetas = r.thetas.into_iter().map(theta_from_proto).collect();
            service::solve_batch(&self.state, thetas, how, client).await
        }
        .await;
        let outs = result.map_err(|e| self.reject(&e))?;
        let results = outs
            .into_iter()
            .map(|o| proto::BatchEntry {
                entry: Some(match o {
                    Ok(resp) => proto::batch_entry::Entry::Result(to_proto(&resp, include)),
                    Err(e) => proto::batch_entry::Entry::Error(error_entry(&e)),
                }),
            })
            .collect();
        Ok(Response::new(proto::BatchResponse { results }))
    }

    async fn model_info(
        &self,
        _req: Request<proto::ModelInfoRequest>,
    ) -> Result<Response<proto::ModelInfoResponse>, GrpcStatus> {
        let st = &self.state;
        let info = st.model_info();
        let text = |key: &str| match info.get(key) {
            Some(serde_json::Value::String(s)) => s.clone(),
            Some(v) if !v.is_null() => v.to_string(),
            _ => String::new(),
        };
        Ok(Response::new(proto::ModelInfoResponse {
            manifest_json: text("manifest"),
            degraded: st.predictor.is_none(),
            degraded_reason: st.degraded_reason.clone().unwrap_or_default(),
            model_source: text("source"),
        }))
    }
}
