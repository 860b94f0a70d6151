//! Conversions between the API's Rust types and their protobuf form, for both ends of the gRPC
//! transport: the server ([`to_proto`], [`theta_from_proto`]) and the client
//! ([`theta_to_proto`], [`proto_json`]).
//!
//! Every response field is mapped by destructuring the Rust types, so a field added on one side
//! and not the other fails to compile here, and `tests/grpc.rs` compares the two schemas field
//! by field. The status-code tables ([`grpc_code`], [`http_status`], [`code_name`]) are the one
//! place where an HTTP status and a gRPC code are said to mean the same outcome.

use std::time::Duration;

use super::proto;
use super::{Mode, OnInfeasible};
use crate::problem::assemble::ProblemSize;
use crate::problem::{PreviousPlan, Theta};
use crate::solve::{self, SolveResponse};

/// Metadata key naming the request field of an INVALID_ARGUMENT.
pub const FIELD_METADATA: &str = "tpdg-field";

/// The protobuf theta as the API's theta (field for field).
pub fn theta_from_proto(t: proto::Theta) -> Theta {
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

/// The API's theta as protobuf (field for field).
pub fn theta_to_proto(t: &Theta) -> proto::Theta {
    let Theta {
        engine_angle_deg,
        glideslope_deg,
        pointing_deg,
        r0,
        v0,
    } = t;
    proto::Theta {
        engine_angle_deg: *engine_angle_deg,
        glideslope_deg: *glideslope_deg,
        pointing_deg: *pointing_deg,
        r0: r0.clone(),
        v0: v0.clone(),
    }
}

/// The protobuf previous plan as the API's (field for field).
pub fn previous_plan_from_proto(p: proto::PreviousPlan) -> PreviousPlan {
    let proto::PreviousPlan { tf_s, elapsed_s } = p;
    PreviousPlan { tf_s, elapsed_s }
}

/// The API's previous plan as protobuf (field for field).
pub fn previous_plan_to_proto(p: &PreviousPlan) -> proto::PreviousPlan {
    let PreviousPlan { tf_s, elapsed_s } = *p;
    proto::PreviousPlan { tf_s, elapsed_s }
}

/// The protobuf mode (unspecified means the default, T-PDG), or `None` for an unknown value.
pub fn mode_from_proto(m: i32) -> Option<Mode> {
    match proto::Mode::try_from(m) {
        Ok(proto::Mode::Unspecified | proto::Mode::Tpdg) => Some(Mode::Tpdg),
        Ok(proto::Mode::Full) => Some(Mode::Full),
        Err(_) => None,
    }
}

/// The API's `on_infeasible` from protobuf (UNSPECIFIED is the default, divert); None for an
/// unknown value.
pub fn on_infeasible_from_proto(m: i32) -> Option<OnInfeasible> {
    match proto::OnInfeasible::try_from(m) {
        Ok(proto::OnInfeasible::Unspecified | proto::OnInfeasible::Divert) => {
            Some(OnInfeasible::Divert)
        }
        Ok(proto::OnInfeasible::Report) => Some(OnInfeasible::Report),
        Err(_) => None,
    }
}

/// The API's `on_infeasible` as protobuf.
pub fn on_infeasible_to_proto(m: OnInfeasible) -> proto::OnInfeasible {
    match m {
        OnInfeasible::Divert => proto::OnInfeasible::Divert,
        OnInfeasible::Report => proto::OnInfeasible::Report,
    }
}

/// The API's mode as protobuf.
pub fn mode_to_proto(m: Mode) -> proto::Mode {
    match m {
        Mode::Tpdg => proto::Mode::Tpdg,
        Mode::Full => proto::Mode::Full,
    }
}

/// The gRPC code of an outcome the HTTP API answers with `status`.
pub fn grpc_code(status: u16) -> tonic::Code {
    match status {
        200 => tonic::Code::Ok,
        400 | 422 => tonic::Code::InvalidArgument,
        401 => tonic::Code::Unauthenticated,
        503 => tonic::Code::ResourceExhausted,
        504 => tonic::Code::DeadlineExceeded,
        _ => tonic::Code::Internal,
    }
}

/// The HTTP status of the outcome a gRPC `code` reports (the inverse of [`grpc_code`]; anything
/// else is 500).
pub fn http_status(code: tonic::Code) -> u16 {
    match code {
        tonic::Code::Ok => 200,
        tonic::Code::InvalidArgument => 422,
        tonic::Code::Unauthenticated => 401,
        tonic::Code::ResourceExhausted => 503,
        tonic::Code::DeadlineExceeded => 504,
        _ => 500,
    }
}

/// The canonical name of a gRPC code, as the gRPC specification spells it
/// (`RESOURCE_EXHAUSTED`).
pub fn code_name(code: tonic::Code) -> &'static str {
    use tonic::Code as C;
    match code {
        C::Ok => "OK",
        C::Cancelled => "CANCELLED",
        C::Unknown => "UNKNOWN",
        C::InvalidArgument => "INVALID_ARGUMENT",
        C::DeadlineExceeded => "DEADLINE_EXCEEDED",
        C::NotFound => "NOT_FOUND",
        C::AlreadyExists => "ALREADY_EXISTS",
        C::PermissionDenied => "PERMISSION_DENIED",
        C::ResourceExhausted => "RESOURCE_EXHAUSTED",
        C::FailedPrecondition => "FAILED_PRECONDITION",
        C::Aborted => "ABORTED",
        C::OutOfRange => "OUT_OF_RANGE",
        C::Unimplemented => "UNIMPLEMENTED",
        C::Internal => "INTERNAL",
        C::Unavailable => "UNAVAILABLE",
        C::DataLoss => "DATA_LOSS",
        C::Unauthenticated => "UNAUTHENTICATED",
    }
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

fn size(s: ProblemSize) -> proto::ProblemSize {
    let ProblemSize { rows, cones } = s;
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
        optimality,
        reason,
        solves,
        fuel_bound_kg,
        solution,
        divert,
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
            solve::Path::Divert => proto::Path::Divert,
        } as i32,
        optimality: match optimality {
            None => proto::Optimality::Unspecified,
            Some(solve::Optimality::Converged) => proto::Optimality::Converged,
            Some(solve::Optimality::Deadline) => proto::Optimality::Deadline,
            Some(solve::Optimality::MaxSolves) => proto::Optimality::MaxSolves,
            Some(solve::Optimality::PredictedTf) => proto::Optimality::PredictedTf,
            Some(solve::Optimality::FixedTf) => proto::Optimality::FixedTf,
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
        divert: divert
            .iter()
            .flatten()
            .map(|d| {
                let solve::Divert {
                    landing_m,
                    miss_m,
                    min_miss_m,
                    tf_s,
                    fuel_kg,
                    final_mass_kg,
                    trajectory,
                    guard,
                } = d.as_ref();
                proto::Divert {
                    landing_m: Some(v3(landing_m)),
                    miss_m: *miss_m,
                    min_miss_m: *min_miss_m,
                    tf_s: *tf_s,
                    fuel_kg: *fuel_kg,
                    final_mass_kg: *final_mass_kg,
                    trajectory: include_trajectory.then(|| trajectory_proto(trajectory)),
                    guard: Some(guard_proto(guard)),
                }
            })
            .next(),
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
            fuel_slope_kg_per_s: _,
        } = sol.as_ref();
        out.solver_status = match solver_status {
            solve::SolverStatus::Solved => proto::SolverStatus::Solved,
            solve::SolverStatus::AlmostSolved => proto::SolverStatus::AlmostSolved,
        } as i32;
        out.tf_s = *tf_s;
        out.fuel_kg = *fuel_kg;
        out.final_mass_kg = *final_mass_kg;
        if include_trajectory {
            out.trajectory = Some(trajectory_proto(trajectory));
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
        out.guard = Some(guard_proto(guard));
    }
    out
}

/// A trajectory as protobuf.
fn trajectory_proto(t: &solve::Trajectory) -> proto::Trajectory {
    let solve::Trajectory {
        t_s,
        r_m,
        v_mps,
        mass_kg,
        thrust_n,
    } = t;
    proto::Trajectory {
        t_s: t_s.clone(),
        r_m: r_m.iter().map(v3).collect(),
        v_mps: v_mps.iter().map(v3).collect(),
        mass_kg: mass_kg.clone(),
        thrust_n: thrust_n.iter().map(v3).collect(),
    }
}

/// A full-problem check report as protobuf.
fn guard_proto(guard: &solve::CheckReport) -> proto::CheckReport {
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
    proto::CheckReport {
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
    }
}

/// The JSON shape of the HTTP API for a protobuf answer (the fields a client reads:
/// verdict, path, reason, final time, fuel, timings, trajectory).
pub fn proto_json(p: &proto::SolveResponse) -> serde_json::Value {
    let status = match proto::Status::try_from(p.status) {
        Ok(proto::Status::Optimal) => "optimal",
        Ok(proto::Status::Infeasible) => "infeasible",
        Ok(proto::Status::Failed) => "failed",
        Ok(proto::Status::DeadlineExceeded) => "deadline_exceeded",
        _ => "unspecified",
    };
    let path = match proto::Path::try_from(p.path) {
        Ok(proto::Path::Reduced) => "reduced",
        Ok(proto::Path::Repaired) => "repaired",
        Ok(proto::Path::Fallback) => "fallback",
        Ok(proto::Path::Full) => "full",
        Ok(proto::Path::Divert) => "divert",
        _ => "unspecified",
    };
    let mut v = serde_json::json!({
        "status": status,
        "path": path,
        "reason": p.reason,
        "solves": p.solves,
    });
    if status == "optimal" {
        v["tf_s"] = p.tf_s.into();
        v["fuel_kg"] = p.fuel_kg.into();
        v["final_mass_kg"] = p.final_mass_kg.into();
        v["optimality"] = match proto::Optimality::try_from(p.optimality) {
            Ok(proto::Optimality::Converged) => "converged",
            Ok(proto::Optimality::Deadline) => "deadline",
            Ok(proto::Optimality::MaxSolves) => "max_solves",
            Ok(proto::Optimality::PredictedTf) => "predicted_tf",
            Ok(proto::Optimality::FixedTf) => "fixed_tf",
            _ => "unspecified",
        }
        .into();
    }
    if let Some(t) = &p.timings_ms {
        v["timings_ms"] = serde_json::json!({
            "predict": t.predict,
            "reduced_solve": t.reduced_solve,
            "guard": t.guard,
            "repair": t.repair,
            "refine": t.refine,
            "fallback": t.fallback,
            "total": t.total,
        });
    }
    if let Some(t) = &p.trajectory {
        v["trajectory"] = trajectory_json(t);
    }
    if let Some(d) = &p.divert {
        let l = d.landing_m.unwrap_or_default();
        let mut dj = serde_json::json!({
            "landing_m": [l.x, l.y, l.z],
            "miss_m": d.miss_m,
            "min_miss_m": d.min_miss_m,
            "tf_s": d.tf_s,
            "fuel_kg": d.fuel_kg,
            "final_mass_kg": d.final_mass_kg,
            "guard": { "passed": d.guard.as_ref().is_some_and(|g| g.passed) },
        });
        if let Some(t) = &d.trajectory {
            dj["trajectory"] = trajectory_json(t);
        }
        v["divert"] = dj;
    } else if status == "infeasible" {
        // Protobuf cannot tell "no safe landing" from "not asked"; JSON says null for both.
        v["divert"] = serde_json::Value::Null;
    }
    v
}

/// A protobuf trajectory in the JSON shape.
fn trajectory_json(t: &proto::Trajectory) -> serde_json::Value {
    let xyz = |a: &[proto::Vec3]| a.iter().map(|q| [q.x, q.y, q.z]).collect::<Vec<_>>();
    serde_json::json!({
        "t_s": t.t_s,
        "r_m": xyz(&t.r_m),
        "v_mps": xyz(&t.v_mps),
        "mass_kg": t.mass_kg,
        "thrust_n": xyz(&t.thrust_n),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn status_tables_agree_and_names_are_canonical() {
        for status in [200, 401, 422, 503, 504, 500] {
            assert_eq!(http_status(grpc_code(status)), status);
        }
        assert_eq!(
            code_name(tonic::Code::ResourceExhausted),
            "RESOURCE_EXHAUSTED"
        );
        assert_eq!(code_name(tonic::Code::Ok), "OK");
    }

    #[test]
    fn theta_round_trips_through_protobuf() {
        let t = Theta::nominal();
        assert_eq!(theta_from_proto(theta_to_proto(&t)), t);
    }
}
