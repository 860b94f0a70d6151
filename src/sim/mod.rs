//! `tpdg sim`: a closed-loop 3-DoF simulator that flies the service's guidance.
//!
//! The vehicle is a point mass with variable mass in the rotating landing frame:
//! r' = v, v' = T/m + g - 2 w x v - w x (w x r) + d, m' = -alpha |T|, where `d` is an optional
//! constant unmodelled acceleration (a stand-in for wind, thrust misalignment or a gravity
//! model error) that the planner does not know about. It is integrated with classical RK4 on
//! a fine step, with the step boundaries aligned to the plan's nodes so the piecewise-constant
//! command never switches inside a step.
//!
//! Guidance: the service returns a trajectory whose control is an acceleration held over each
//! interval (`thrust_n[k] / mass_kg[k]`); the simulator commands that acceleration, so its
//! engine thrust is u m(t), clipped to what the engines can give ([rho_min, rho_max]). Every
//! `replan_every_s` it sends its *current* position, velocity and mass to `POST /solve` and
//! flies the new plan; it stops re-planning in the last seconds (where there is nothing left to
//! correct and the problem degenerates) and flies the last plan to its final time. Touchdown
//! errors are measured against the landing point it aims at (zero velocity) at that time.
//!
//! **Diverts.** When the service answers that the target is out of reach with a divert to the
//! closest safe landing, the simulator flies the divert and aims at its landing point from
//! then on: a re-plan sends its state relative to that point (the service's target is the
//! origin of the frame it is given), and the report gives the touchdown error against the
//! divert point and that point's distance to the original target. The shifted frame changes the
//! centrifugal term w x (w x r) by w x (w x L), 5e-6 m/s^2 per km of divert on Mars, which the
//! closed loop absorbs like any disturbance (10^4 times smaller than the ones it is tested with).

mod batch;

pub use batch::{BatchReport, BatchSettings, fly_batch};

use std::time::{Duration, Instant};

use nalgebra::Vector3;
use serde::Serialize;

use crate::api::{Mode, OnInfeasible, PreviousPlan, SolveRequest};
use crate::client::{Client, ClientError};
use crate::config::Config;
use crate::problem::dynamics::{Plan, Vehicle, VehicleState};
use crate::problem::{Problem, Theta};

/// Why a simulation could not run.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The theta file is invalid.
    #[error(transparent)]
    Theta(#[from] crate::problem::ThetaError),
    /// A setting is out of range.
    #[error("invalid simulator setting `{field}`: {rule}")]
    Setting {
        /// Flag / field name.
        field: &'static str,
        /// The rule it broke.
        rule: String,
    },
    /// The service could not be reached.
    #[error(transparent)]
    Client(#[from] ClientError),
    /// The first plan was refused or not optimal: there is nothing to fly.
    #[error("the service gave no initial plan: {0}")]
    NoPlan(String),
}

/// Simulator settings.
#[derive(Debug, Clone, Serialize)]
pub struct SimSettings {
    /// Re-plan period, s (0 = fly the first plan open loop).
    pub replan_every_s: f64,
    /// Largest RK4 step, s.
    pub step_s: f64,
    /// No re-plan when less than this much of the plan remains, s. The default, 3 s, is the
    /// shortest time to go the flight-envelope training data holds (`dataset::distribution`):
    /// closer to touchdown a re-plan would leave the models' domain and take the full search.
    pub final_hold_s: f64,
    /// Constant unmodelled acceleration, m/s^2, landing frame.
    pub disturbance_mps2: [f64; 3],
    /// Algorithm asked of the service.
    pub mode: Mode,
}

impl Default for SimSettings {
    fn default() -> Self {
        SimSettings {
            replan_every_s: 5.0,
            step_s: 0.01,
            final_hold_s: crate::dataset::distribution::LAST_REPLAN_BEFORE_TOUCHDOWN_S,
            disturbance_mps2: [0.0; 3],
            mode: Mode::Tpdg,
        }
    }
}

impl SimSettings {
    fn validate(&self) -> Result<(), SimError> {
        let bad = |field, rule: &str| {
            Err(SimError::Setting {
                field,
                rule: rule.to_string(),
            })
        };
        if !(self.replan_every_s.is_finite() && self.replan_every_s >= 0.0) {
            return bad("replan_every_s", "must be >= 0 s");
        }
        if !(self.step_s.is_finite() && self.step_s > 0.0 && self.step_s <= 1.0) {
            return bad("step_s", "must be in (0, 1] s");
        }
        if !(self.final_hold_s.is_finite() && self.final_hold_s >= 0.0) {
            return bad("final_hold_s", "must be >= 0 s");
        }
        if self.disturbance_mps2.iter().any(|x| !x.is_finite()) {
            return bad("disturbance_mps2", "must be finite");
        }
        Ok(())
    }
}

/// One request the simulator made.
#[derive(Debug, Clone, Serialize)]
pub struct PlanLog {
    /// Simulation time of the request, s.
    pub t_s: f64,
    /// HTTP status.
    pub http_status: u16,
    /// Service verdict (`optimal`, `infeasible`, ...) or the error code.
    pub status: String,
    /// Path taken (`reduced`, `repaired`, `fallback`, `full`, `divert`), when answered.
    pub path: Option<String>,
    /// How far the plan is known to be optimal (`converged`, `predicted_tf`, or `deadline` /
    /// `max_solves` for a search cut short), when answered with a plan.
    pub optimality: Option<String>,
    /// Planned remaining flight time, s (of the divert, for a divert).
    pub tf_s: Option<f64>,
    /// Planned remaining fuel, kg (of the divert, for a divert).
    pub fuel_kg: Option<f64>,
    /// A divert's landing point, m, in the original target's frame.
    pub divert_landing_m: Option<[f64; 3]>,
    /// Round trip, ms.
    pub latency_ms: f64,
    /// The service's own time for it (`timings_ms.total`), ms, when answered.
    pub server_ms: Option<f64>,
    /// Whether the simulator switched to this plan.
    pub accepted: bool,
}

/// Outcome of one simulated descent.
#[derive(Debug, Clone, Serialize)]
pub struct SimReport {
    /// Position at the end of the flight, m (the target is the origin).
    pub touchdown_position_m: [f64; 3],
    /// Where the vehicle aimed at the end, m: the target, or the last divert's landing point.
    pub aim_m: [f64; 3],
    /// Distance of that point to the target, m (0 without a divert).
    pub miss_m: f64,
    /// Plans that were diverts.
    pub diverts: usize,
    /// Velocity at the end of the flight, m/s (target: zero).
    pub touchdown_velocity_mps: [f64; 3],
    /// |position - aim point| at touchdown, m.
    pub position_error_m: f64,
    /// |velocity error|, m/s.
    pub velocity_error_mps: f64,
    /// Flight time, s.
    pub flight_time_s: f64,
    /// Propellant used, kg.
    pub fuel_used_kg: f64,
    /// Propellant the first plan expected to use, kg.
    pub first_plan_fuel_kg: f64,
    /// Final mass, kg.
    pub final_mass_kg: f64,
    /// Accepted re-plans (not counting the first plan).
    pub replans: usize,
    /// Re-plan requests that were refused or not optimal (the old plan was kept).
    pub replan_failures: usize,
    /// Integration steps where the commanded thrust was outside [rho_min, rho_max] and clipped.
    pub saturated_steps: usize,
    /// Lowest altitude above the glideslope pyramid along the flight, m (negative = violated):
    /// z - max(|x|, |y|) / tan(glideslope), the constraint's four facets.
    pub min_glideslope_margin_m: f64,
    /// Every request made.
    pub plans: Vec<PlanLog>,
}

/// The plan an answer gives: its trajectory when `optimal`, else its divert's (with the divert's
/// landing point, in the frame of the request) when `infeasible` with one attached.
fn plan_of(body: &serde_json::Value, start_s: f64) -> Option<(Plan, Option<Vector3<f64>>)> {
    match body.get("status")?.as_str()? {
        "optimal" => Some((trajectory_plan(body, start_s)?, None)),
        "infeasible" => {
            let d = body.get("divert")?;
            let l: [f64; 3] = serde_json::from_value(d.get("landing_m")?.clone()).ok()?;
            Some((trajectory_plan(d, start_s)?, Some(Vector3::from(l))))
        }
        _ => None,
    }
}

/// The plan of the `trajectory` under `holder`.
fn trajectory_plan(holder: &serde_json::Value, start_s: f64) -> Option<Plan> {
    let tr = holder.get("trajectory")?;
    let t: Vec<f64> = serde_json::from_value(tr.get("t_s")?.clone()).ok()?;
    let mass: Vec<f64> = serde_json::from_value(tr.get("mass_kg")?.clone()).ok()?;
    let thrust: Vec<[f64; 3]> = serde_json::from_value(tr.get("thrust_n")?.clone()).ok()?;
    Plan::from_nodes(start_s, &t, &thrust, &mass)
}

fn log_of(t_s: f64, answer: Option<&crate::client::Answer>, latency_ms: f64) -> PlanLog {
    let body = answer.map(|a| &a.body);
    let get_str = |k: &str| {
        body.and_then(|b| b.get(k))
            .and_then(|v| v.as_str())
            .map(str::to_string)
    };
    let divert = body.and_then(|b| b.get("divert")).filter(|d| d.is_object());
    let get_f = |k: &str| {
        divert
            .or(body)
            .and_then(|b| b.get(k))
            .and_then(|v| v.as_f64())
    };
    let status = get_str("status")
        .or_else(|| {
            body.and_then(|b| b.pointer("/error/code"))
                .and_then(|v| v.as_str())
                .map(str::to_string)
        })
        .unwrap_or_else(|| "no_answer".into());
    PlanLog {
        t_s,
        http_status: answer.map_or(0, |a| a.status),
        status,
        path: get_str("path"),
        optimality: get_str("optimality"),
        tf_s: get_f("tf_s"),
        fuel_kg: get_f("fuel_kg"),
        divert_landing_m: None,
        latency_ms,
        server_ms: body
            .and_then(|b| b.pointer("/timings_ms/total"))
            .and_then(|v| v.as_f64()),
        accepted: false,
    }
}

/// Flies `theta` (starting at the configured wet mass) on the guidance of the service behind
/// `client`.
pub async fn fly(
    client: &Client,
    config: &Config,
    theta: &Theta,
    settings: &SimSettings,
) -> Result<SimReport, SimError> {
    settings.validate()?;
    let si = theta.validate(&config.limits)?;
    let problem = Problem::new(config, &si);
    let vehicle = Vehicle::of(&problem, Vector3::from(settings.disturbance_mps2));
    let tan_gs = si.glideslope.tan();
    // The constraint's pyramid (facets h . (r - aim) <= 0 on +-x and +-y), not its inscribed
    // cone, with its apex at the point aimed at.
    let margin = |r: &Vector3<f64>, aim: &Vector3<f64>| {
        let d = r - aim;
        d.z - d.x.abs().max(d.y.abs()) / tan_gs
    };
    let mut aim = Vector3::zeros();
    let mut diverts = 0usize;

    let mut state = VehicleState {
        r: Vector3::from(si.r0),
        v: Vector3::from(si.v0),
        m: problem.m_wet,
    };
    let m_start = state.m;
    let mut logs = Vec::new();

    let request = |theta: Theta, m0: Option<f64>, previous_plan: Option<PreviousPlan>| {
        let client = client.clone();
        let mode = settings.mode;
        async move {
            let body = SolveRequest {
                theta,
                mode,
                include_trajectory: true,
                m0_kg: m0,
                previous_plan,
                on_infeasible: OnInfeasible::Divert,
            };
            let t = Instant::now();
            let out = client.solve(&body).await;
            (out, t.elapsed().as_secs_f64() * 1e3)
        }
    };

    // The first plan.
    let (first, ms) = request(theta.clone(), None, None).await;
    let first = first?;
    let mut log = log_of(0.0, Some(&first), ms);
    let mut plan = match (first.status, plan_of(&first.body, 0.0)) {
        (200, Some((p, landing))) => {
            if let Some(l) = landing {
                aim = l;
                diverts += 1;
                log.divert_landing_m = Some(aim.into());
            }
            p
        }
        _ => {
            return Err(SimError::NoPlan(format!(
                "HTTP {}, {}",
                first.status,
                first
                    .body
                    .pointer("/reason")
                    .or_else(|| first.body.pointer("/error/message"))
                    .and_then(|v| v.as_str())
                    .unwrap_or(&log.status)
            )));
        }
    };
    let first_plan_fuel_kg = log.fuel_kg.unwrap_or(f64::NAN);
    log.accepted = true;
    logs.push(log);

    let (mut t, mut replans, mut failures, mut saturated) = (0.0f64, 0usize, 0usize, 0usize);
    let mut min_margin = margin(&state.r, &aim);
    let mut next_replan = settings.replan_every_s;
    let mut k = 0usize;
    loop {
        let n_int = plan.accel.len();
        if k >= n_int {
            break;
        }
        // Fly interval k of the current plan.
        let (s, sat) = plan.fly_interval(&vehicle, state, k, settings.step_s, |s| {
            min_margin = min_margin.min(margin(&s.r, &aim));
        });
        state = s;
        saturated += sat;
        t = plan.start_s + plan.t[k + 1];
        k += 1;

        let remaining = plan.end_s() - t;
        if settings.replan_every_s > 0.0
            && t + 1e-9 >= next_replan
            && remaining > settings.final_hold_s
        {
            next_replan = t + settings.replan_every_s;
            // Relative to the point aimed at: the service lands at its frame's origin.
            let current = Theta {
                r0: (state.r - aim).iter().copied().collect(),
                v0: state.v.iter().copied().collect(),
                ..theta.clone()
            };
            // The plan being flown, so the service can start from its time to go.
            let previous = PreviousPlan {
                tf_s: plan.end_s() - plan.start_s,
                elapsed_s: t - plan.start_s,
            };
            let (ans, ms) = request(current, Some(state.m), Some(previous)).await;
            let mut log = log_of(t, ans.as_ref().ok(), ms);
            match ans
                .ok()
                .filter(|a| a.status == 200)
                .and_then(|a| plan_of(&a.body, t))
            {
                Some((p, landing)) => {
                    if let Some(l) = landing {
                        aim += l;
                        diverts += 1;
                        log.divert_landing_m = Some(aim.into());
                    }
                    plan = p;
                    k = 0;
                    replans += 1;
                    log.accepted = true;
                }
                None => failures += 1,
            }
            logs.push(log);
        }
    }

    Ok(SimReport {
        touchdown_position_m: [state.r.x, state.r.y, state.r.z],
        aim_m: aim.into(),
        miss_m: aim.norm(),
        diverts,
        touchdown_velocity_mps: [state.v.x, state.v.y, state.v.z],
        position_error_m: (state.r - aim).norm(),
        velocity_error_mps: state.v.norm(),
        flight_time_s: t,
        fuel_used_kg: m_start - state.m,
        first_plan_fuel_kg,
        final_mass_kg: state.m,
        replans,
        replan_failures: failures,
        saturated_steps: saturated,
        min_glideslope_margin_m: min_margin,
        plans: logs,
    })
}

impl std::fmt::Display for SimReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "touchdown after {:.2} s: position error {:.4} m, velocity error {:.4} m/s",
            self.flight_time_s, self.position_error_m, self.velocity_error_mps
        )?;
        if self.diverts > 0 {
            writeln!(
                f,
                "target out of reach: diverted ({} divert plans) to ({:.1}, {:.1}, {:.1}) m, {:.2} m from the target",
                self.diverts, self.aim_m[0], self.aim_m[1], self.aim_m[2], self.miss_m
            )?;
        }
        writeln!(
            f,
            "fuel used {:.2} kg (first plan {:.2} kg), final mass {:.2} kg",
            self.fuel_used_kg, self.first_plan_fuel_kg, self.final_mass_kg
        )?;
        writeln!(
            f,
            "re-plans {} accepted, {} failed; clipped thrust on {} steps; lowest glideslope margin {:.2} m",
            self.replans, self.replan_failures, self.saturated_steps, self.min_glideslope_margin_m
        )?;
        writeln!(
            f,
            "| t s | HTTP | status | path | optimality | tf s | fuel kg | ms | flown |"
        )?;
        writeln!(f, "|---|---|---|---|---|---|---|---|---|")?;
        for p in &self.plans {
            writeln!(
                f,
                "| {:.2} | {} | {} | {} | {} | {} | {} | {:.2} | {} |",
                p.t_s,
                p.http_status,
                p.status,
                p.path.as_deref().unwrap_or("-"),
                p.optimality.as_deref().unwrap_or("-"),
                p.tf_s.map_or("-".into(), |x| format!("{x:.2}")),
                p.fuel_kg.map_or("-".into(), |x| format!("{x:.2}")),
                p.latency_ms,
                if p.accepted { "yes" } else { "no" }
            )?;
        }
        Ok(())
    }
}

/// Default request timeout of the simulator's client.
pub const CLIENT_TIMEOUT: Duration = Duration::from_secs(10);
