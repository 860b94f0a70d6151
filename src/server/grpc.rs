//! The gRPC transport (`proto/tpdg/v1/guidance.proto`, tonic), served by the same process as
//! HTTP on `server.grpc_listen`.
//!
//! It is a second front door to the same machinery: requests go through the same validation
//! ([`super::run_one`]), the same bounded pool and queue, the same deadline (the gRPC deadline
//! when the client sets one, capped by `server.deadline_ms`) and the same metrics. Only the
//! encoding differs; [`to_proto`] maps every field of the JSON response by destructuring the
//! Rust types, so a field added on one side and not the other fails to compile here, and
//! `tests/grpc.rs` compares the two schemas field by field.

use std::sync::Arc;
use std::time::{Duration, Instant};

use axum::http::StatusCode;
use tonic::{Request, Response, Status as GrpcStatus};

use super::error::ApiError;
use super::{AppState, Mode, run_one};
use crate::problem::Theta;
use crate::solve::{self, SolveResponse};

/// The generated protobuf types, server and client.
#[allow(missing_docs, clippy::all, clippy::pedantic)]
pub mod proto {
    tonic::include_proto!("tpdg.v1");
}

use proto::guidance_server::{Guidance, GuidanceServer};

/// Name of the service in the health service.
pub const SERVICE_NAME: &str = "tpdg.v1.Guidance";

/// Metadata key naming the request field of an INVALID_ARGUMENT.
pub const FIELD_METADATA: &str = "tpdg-field";

/// The `Guidance` service over the shared state.
#[derive(Clone)]
pub struct GuidanceService {
    state: Arc<AppState>,
}

impl GuidanceService {
    /// The service over `state`, wrapped for tonic; requests are limited to
    /// `server.max_body_bytes`, as over HTTP.
    pub fn server(state: Arc<AppState>) -> GuidanceServer<Self> {
        let limit = state.config.server.max_body_bytes;
        GuidanceServer::new(GuidanceService { state }).max_decoding_message_size(limit)
    }
}

/// gRPC code of an API error (the HTTP status tells the kind).
pub fn grpc_code(e: &ApiError) -> tonic::Code {
    match e.status {
        StatusCode::UNPROCESSABLE_ENTITY | StatusCode::BAD_REQUEST => tonic::Code::InvalidArgument,
        StatusCode::SERVICE_UNAVAILABLE => tonic::Code::ResourceExhausted,
        StatusCode::GATEWAY_TIMEOUT => tonic::Code::DeadlineExceeded,
        _ => tonic::Code::Internal,
    }
}

fn to_status(e: &ApiError) -> GrpcStatus {
    let msg = match &e.detail.field {
        Some(f) => format!("{}: {} ({})", e.detail.code, e.detail.message, f),
        None => format!("{}: {}", e.detail.code, e.detail.message),
    };
    let mut s = GrpcStatus::new(grpc_code(e), msg);
    if let Some(f) = &e.detail.field
        && let Ok(v) = f.parse()
    {
        s.metadata_mut().insert(FIELD_METADATA, v);
    }
    s
}

fn invalid(field: &str, message: String) -> ApiError {
    ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, "invalid_request", message).field(field)
}

fn theta_of(t: Option<proto::Theta>, field: &str) -> Result<Theta, ApiError> {
    t.map(theta_from_proto)
        .ok_or_else(|| invalid(field, format!("`{field}` is required")))
}

fn theta_from_proto(t: proto::Theta) -> Theta {
    let proto::Theta {
        engine_angle_deg,
        glideslope_deg,
        pointing_deg,
        r0,
        v0,
    } = t;
    Theta {
        engine_angle_deg,
        glideslope_deg,
        pointing_deg,
        r0,
        v0,
    }
}

fn mode_of(m: i32) -> Result<Mode, ApiError> {
    match proto::Mode::try_from(m) {
        Ok(proto::Mode::Unspecified | proto::Mode::Tpdg) => Ok(Mode::Tpdg),
        Ok(proto::Mode::Full) => Ok(Mode::Full),
        Err(_) => Err(invalid("mode", format!("unknown mode {m}"))),
    }
}

/// The request's deadline: the gRPC `grpc-timeout` when the client set one, never later than
/// `server.deadline_ms` from now.
fn deadline_of<T>(req: &Request<T>, st: &AppState) -> Instant {
    let cap = Duration::from_millis(st.config.server.deadline_ms);
    let client = req
        .metadata()
        .get("grpc-timeout")
        .and_then(|v| v.to_str().ok())
        .and_then(parse_grpc_timeout);
    Instant::now() + client.map_or(cap, |c| c.min(cap))
}

/// `grpc-timeout` header value: up to 8 digits and a unit (H, M, S, m, u, n).
pub fn parse_grpc_timeout(v: &str) -> Option<Duration> {
    let (digits, unit) = v.split_at(v.len().checked_sub(1)?);
    let n: u64 = digits.parse().ok()?;
    Some(match unit {
        "H" => Duration::from_secs(n * 3600),
        "M" => Duration::from_secs(n * 60),
        "S" => Duration::from_secs(n),
        "m" => Duration::from_millis(n),
        "u" => Duration::from_micros(n),
        "n" => Duration::from_nanos(n),
        _ => return None,
    })
}

fn v3(v: &[f64; 3]) -> proto::Vec3 {
    proto::Vec3 {
        x: v[0],
        y: v[1],
        z: v[2],
    }
}

fn size(s: crate::problem::assemble::ProblemSize) -> proto::ProblemSize {
    let crate::problem::assemble::ProblemSize { rows, cones } = s;
    proto::ProblemSize {
        rows: rows as u32,
        cones: cones as u32,
    }
}

/// The protobuf form of a response (the same fields as its JSON form).
pub fn to_proto(resp: &SolveResponse, include_trajectory: bool) -> proto::SolveResponse {
    let SolveResponse {
        status,
        path,
        reason,
        solves,
        fuel_bound_kg,
        solution,
        pipeline,
        timings_ms,
    } = resp;
    let solve::Timings {
        predict,
        reduced_solve,
        guard,
        repair,
        refine,
        fallback,
        total,
    } = *timings_ms;
    let mut out = proto::SolveResponse {
        status: match status {
            solve::Status::Optimal => proto::Status::Optimal,
            solve::Status::Infeasible => proto::Status::Infeasible,
            solve::Status::Failed => proto::Status::Failed,
            solve::Status::DeadlineExceeded => proto::Status::DeadlineExceeded,
        } as i32,
        path: match path {
            solve::Path::Reduced => proto::Path::Reduced,
            solve::Path::Repaired => proto::Path::Repaired,
            solve::Path::Fallback => proto::Path::Fallback,
            solve::Path::Full => proto::Path::Full,
        } as i32,
        reason: reason.clone(),
        solves: *solves as u32,
        fuel_bound_kg: *fuel_bound_kg,
        pipeline: pipeline.as_ref().map(|p| {
            let solve::PipelineReport {
                predictor,
                repair_rounds,
                tf_attempts,
                reduced_size,
                full_size,
            } = p;
            proto::PipelineReport {
                predictor: predictor.clone(),
                repair_rounds: *repair_rounds as u32,
                tf_attempts: *tf_attempts as u32,
                reduced_size: reduced_size.map(size),
                full_size: Some(size(*full_size)),
            }
        }),
        timings_ms: Some(proto::Timings {
            predict,
            reduced_solve,
            guard,
            repair,
            refine,
            fallback,
            total,
        }),
        ..Default::default()
    };
    if let Some(sol) = solution {
        let solve::Solution {
            solver_status,
            tf_s,
            fuel_kg,
            final_mass_kg,
            trajectory,
            strategy,
            relaxation_gap,
            iterations,
            solve_time_ms,
            guard,
            // Not serialised in JSON either.
            check_time_ms: _,
            slacks: _,
            xi_mps2: _,
        } = sol.as_ref();
        out.solver_status = match solver_status {
            solve::SolverStatus::Solved => proto::SolverStatus::Solved,
            solve::SolverStatus::AlmostSolved => proto::SolverStatus::AlmostSolved,
        } as i32;
        out.tf_s = *tf_s;
        out.fuel_kg = *fuel_kg;
        out.final_mass_kg = *final_mass_kg;
        if include_trajectory {
            let solve::Trajectory {
                t_s,
                r_m,
                v_mps,
                mass_kg,
                thrust_n,
            } = trajectory;
            out.trajectory = Some(proto::Trajectory {
                t_s: t_s.clone(),
                r_m: r_m.iter().map(v3).collect(),
                v_mps: v_mps.iter().map(v3).collect(),
                mass_kg: mass_kg.clone(),
                thrust_n: thrust_n.iter().map(v3).collect(),
            });
        }
        let solve::StrategyReport {
            tight,
            predicted_tight,
            predicted_tf_s,
        } = strategy;
        out.strategy = Some(proto::StrategyReport {
            tight: tight.iter().map(|&i| i as u32).collect(),
            predicted_tight: predicted_tight
                .iter()
                .flatten()
                .map(|&i| i as u32)
                .collect(),
            predicted_tf_s: *predicted_tf_s,
        });
        out.relaxation_gap = *relaxation_gap;
        out.iterations = *iterations;
        out.solve_time_ms = *solve_time_ms;
        let solve::CheckReport {
            max_violation,
            passed,
            failed,
        } = guard;
        let solve::MaxViolation {
            thrust_lower_n,
            thrust_upper_n,
            tilt_deg,
            glideslope_m,
            velocity_mps,
            dry_mass_kg,
            boundary_position_m,
            boundary_velocity_mps,
            boundary_mass_kg,
            dynamics_position_m,
            dynamics_velocity_mps,
            dynamics_mass_kg,
        } = *max_violation;
        out.guard = Some(proto::CheckReport {
            max_violation: Some(proto::MaxViolation {
                thrust_lower_n,
                thrust_upper_n,
                tilt_deg,
                glideslope_m,
                velocity_mps,
                dry_mass_kg,
                boundary_position_m,
                boundary_velocity_mps,
                boundary_mass_kg,
                dynamics_position_m,
                dynamics_velocity_mps,
                dynamics_mass_kg,
            }),
            passed: *passed,
            failed: failed.clone(),
        });
    }
    out
}

fn error_entry(e: &ApiError) -> proto::Error {
    proto::Error {
        code: grpc_code(e) as i32,
        reason: e.detail.code.to_string(),
        message: e.detail.message.clone(),
        field: e.detail.field.clone().unwrap_or_default(),
    }
}

impl GuidanceService {
    fn count(&self, e: &ApiError) {
        self.state
            .metrics
            .errors
            .with_label_values(&[e.detail.code])
            .inc();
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
            let mode = mode_of(r.mode)?;
            let resp = run_one(st, &theta, r.m0_kg, mode, deadline).await?;
            if resp.status == solve::Status::DeadlineExceeded {
                return Err(super::deadline_error(&resp));
            }
            Ok(to_proto(&resp, r.include_trajectory.unwrap_or(true)))
        }
        .await;
        match result {
            Ok(p) => Ok(Response::new(p)),
            Err(e) => {
                self.count(&e);
                Err(to_status(&e))
            }
        }
    }

    async fn solve_batch(
        &self,
        req: Request<proto::BatchRequest>,
    ) -> Result<Response<proto::BatchResponse>, GrpcStatus> {
        let st = self.state.clone();
        let r = req.into_inner();
        let max = st.config.server.batch_max;
        if r.thetas.is_empty() || r.thetas.len() > max {
            let e = invalid(
                "thetas",
                format!(
                    "thetas must hold 1 to {max} entries (got {})",
                    r.thetas.len()
                ),
            );
            self.count(&e);
            return Err(to_status(&e));
        }
        let mode = mode_of(r.mode).map_err(|e| to_status(&e))?;
        let include = r.include_trajectory.unwrap_or(true);
        let thetas = r.thetas.into_iter().map(theta_from_proto).collect();
        let outs = match super::run_batch(&st, thetas, mode).await {
            Ok(o) => o,
            Err(e) => {
                self.count(&e);
                return Err(to_status(&e));
            }
        };
        let results = outs
            .into_iter()
            .map(|o| proto::BatchEntry {
                entry: Some(match o {
                    Ok(resp) => proto::batch_entry::Entry::Result(to_proto(&resp, include)),
                    Err(e) => {
                        self.count(&e);
                        proto::batch_entry::Entry::Error(error_entry(&e))
                    }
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
        Ok(Response::new(match &st.predictor {
            Some(p) => proto::ModelInfoResponse {
                manifest_json: p.manifest_json().to_string(),
                degraded: false,
                degraded_reason: String::new(),
            },
            None => proto::ModelInfoResponse {
                manifest_json: String::new(),
                degraded: true,
                degraded_reason: st.degraded_reason.clone().unwrap_or_default(),
            },
        }))
    }
}
