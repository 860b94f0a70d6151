//! The wire types of the API: what a client sends and what it gets back, over HTTP/JSON and
//! (through [`convert`]) gRPC.
//!
//! One module for the server, the gRPC conversion and the client, so the three cannot drift:
//! the server deserialises [`SolveRequest`] and the client serialises the same type; the solve
//! result itself is [`crate::solve::SolveResponse`], re-exported here. The generated protobuf
//! types are [`proto`]. Transport details (axum extractors, status codes, tonic services) live
//! in `crate::server`, a layer above.

pub mod convert;
pub mod proto;

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::config::VehicleConfig;
pub use crate::problem::{OnInfeasible, PreviousPlan, Theta};
pub use crate::solve::{SolveResponse, Status};

/// Which algorithm a request asks for.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, ToSchema, clap::ValueEnum,
)]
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

fn divert() -> OnInfeasible {
    OnInfeasible::Divert
}

/// Body of `POST /solve`.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
// The server deserialises it, the client (`crate::client`) serialises the same type.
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
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub m0_kg: Option<f64>,
    /// The plan this vehicle was flying when it re-plans: that plan's final time `tf_s` and the
    /// time `elapsed_s` flown on it. The T-PDG pipeline tries its time to go
    /// (`tf_s - elapsed_s`) as the first final time, before the model's (`tpdg.use_previous_plan`),
    /// and checks a short time to go on a coarse grid only when `elapsed_s` is at least
    /// `tpdg.coarse_edge_min_elapsed_s`, and approaches a failed time to go from just above it
    /// when `elapsed_s` is under `tpdg.probe_floor_max_age_s`; the service keeps no state
    /// between requests.
    /// `elapsed_s` must lie in [0, tf_s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub previous_plan: Option<PreviousPlan>,
    /// When no final time reaches the target: `divert` (default) attaches the closest safe
    /// landing (`divert` in the answer), `report` gives the verdict alone (the same verdict,
    /// from the same probes, without the divert's fuel solves).
    #[serde(default = "divert")]
    #[schema(default = "divert")]
    pub on_infeasible: OnInfeasible,
}

/// Body of `POST /solve/batch`.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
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
    /// What every entry does when its target is out of reach (default `divert`).
    #[serde(default = "divert")]
    #[schema(default = "divert")]
    pub on_infeasible: OnInfeasible,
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

/// Error body.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct ErrorBody {
    /// The error.
    pub error: ErrorDetail,
}

/// Error details.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct ErrorDetail {
    /// Machine-readable code, e.g. `invalid_theta`, `malformed_json`, `overloaded`.
    pub code: &'static str,
    /// Human-readable message with the rule that was broken.
    pub message: String,
    /// The request field at fault, when there is one (e.g. `theta.r0`).
    pub field: Option<String>,
}

/// Body of `GET /v1/vehicle`: the vehicle every answer is computed for (the service's
/// configuration), so a client can draw the limits a trajectory must respect.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct VehicleInfo {
    /// Dry mass, kg.
    pub dry_mass_kg: f64,
    /// Wet (initial) mass, kg.
    pub wet_mass_kg: f64,
    /// Number of engines.
    pub engines: u32,
    /// Thrust of one engine at full throttle, N.
    pub thrust_per_engine_n: f64,
    /// Lowest throttle setting (fraction of full thrust).
    pub throttle_min: f64,
    /// Highest throttle setting.
    pub throttle_max: f64,
    /// Specific impulse, s.
    pub isp_s: f64,
    /// Speed limit, m/s.
    pub v_max_mps: f64,
}

impl From<&VehicleConfig> for VehicleInfo {
    fn from(v: &VehicleConfig) -> Self {
        VehicleInfo {
            dry_mass_kg: v.dry_mass_kg,
            wet_mass_kg: v.wet_mass_kg,
            engines: v.engines,
            thrust_per_engine_n: v.thrust_per_engine_n,
            throttle_min: v.throttle_min,
            throttle_max: v.throttle_max,
            isp_s: v.isp_s,
            v_max_mps: v.v_max_mps,
        }
    }
}
