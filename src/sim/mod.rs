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
//! interval (thrust_n[k] / mass_kg[k]); the simulator commands that acceleration, so its
//! engine thrust is u m(t), clipped to what the engines can give ([rho_min, rho_max]). Every
//! `replan_every_s` it sends its *current* position, velocity and mass to `POST /solve` and
//! flies the new plan; it stops re-planning in the last seconds (where there is nothing left to
//! correct and the problem degenerates) and flies the last plan to its final time. Touchdown
//! errors are measured against the target (origin, zero velocity) at that time.

use std::time::{Duration, Instant};

use nalgebra::Vector3;
use serde::Serialize;

use crate::api::{Mode, SolveRequest};
use crate::client::{Client, ClientError};
use crate::config::Config;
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
    /// No re-plan when less than this much of the plan remains, s.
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
            final_hold_s: 5.0,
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
    /// Path taken (`reduced`, `repaired`, `fallback`, `full`), when answered.
    pub path: Option<String>,
    /// Planned remaining flight time, s.
    pub tf_s: Option<f64>,
    /// Planned remaining fuel, kg.
    pub fuel_kg: Option<f64>,
    /// Round trip, ms.
    pub latency_ms: f64,
    /// Whether the simulator switched to this plan.
    pub accepted: bool,
}

/// Outcome of one simulated descent.
#[derive(Debug, Clone, Serialize)]
pub struct SimReport {
    /// Position at the end of the flight, m (target: origin).
    pub touchdown_position_m: [f64; 3],
    /// Velocity at the end of the flight, m/s (target: zero).
    pub touchdown_velocity_mps: [f64; 3],
    /// |position error|, m.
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
    /// Lowest altitude above the glideslope cone along the flight, m (negative = violated);
    /// measured as z - |r_xy| / tan(glideslope).
    pub min_glideslope_margin_m: f64,
    /// Every request made.
    pub plans: Vec<PlanLog>,
}

/// A plan being flown: node times (from its start) and the acceleration per interval.
struct Plan {
    start_s: f64,
    t: Vec<f64>,
    accel: Vec<Vector3<f64>>,
}

impl Plan {
    fn from_answer(body: &serde_json::Value, start_s: f64) -> Option<Plan> {
        let tr = body.get("trajectory")?;
        let t: Vec<f64> = serde_json::from_value(tr.get("t_s")?.clone()).ok()?;
        let mass: Vec<f64> = serde_json::from_value(tr.get("mass_kg")?.clone()).ok()?;
        let thrust: Vec<[f64; 3]> = serde_json::from_value(tr.get("thrust_n")?.clone()).ok()?;
        if t.len() < 2 || thrust.len() + 1 != t.len() || mass.len() != t.len() {
            return None;
        }
        let accel = thrust
            .iter()
            .zip(&mass)
            .map(|(f, &m)| Vector3::from(*f) / m)
            .collect();
        Some(Plan { start_s, t, accel })
    }

    fn end_s(&self) -> f64 {
        self.start_s + self.t[self.t.len() - 1]
    }
}

/// State of the vehicle.
#[derive(Debug, Clone, Copy)]
struct State {
    r: Vector3<f64>,
    v: Vector3<f64>,
    m: f64,
}

/// The vehicle model: the problem's constants (gravity, rotation, engine limits, mass flow).
struct Vehicle {
    g: Vector3<f64>,
    w: Vector3<f64>,
    alpha: f64,
    rho_min: f64,
    rho_max: f64,
    d: Vector3<f64>,
}

impl Vehicle {
    /// Engine thrust for commanded acceleration `u` at mass `m`, clipped to the engine range;
    /// whether it was clipped.
    fn thrust(&self, u: &Vector3<f64>, m: f64) -> (Vector3<f64>, bool) {
        let t = u * m;
        let n = t.norm();
        // Relative slack: the plan sits on the bounds to solver accuracy.
        let tol = 1e-6 * self.rho_max;
        if n > self.rho_max + tol {
            (t * (self.rho_max / n), true)
        } else if n < self.rho_min - tol {
            if n > 0.0 {
                (t * (self.rho_min / n), true)
            } else {
                (Vector3::new(0.0, 0.0, self.rho_min), true)
            }
        } else {
            (t, false)
        }
    }

    fn deriv(&self, s: &State, thrust: &Vector3<f64>) -> State {
        let w = &self.w;
        State {
            r: s.v,
            v: thrust / s.m + self.g - 2.0 * w.cross(&s.v) - w.cross(&w.cross(&s.r)) + self.d,
            m: -self.alpha * thrust.norm(),
        }
    }

    /// One RK4 step of length h with acceleration command `u` (thrust re-derived from the
    /// current mass at every stage, as an acceleration-commanding autopilot does).
    fn step(&self, s: &State, u: &Vector3<f64>, h: f64) -> (State, bool) {
        let add = |a: &State, k: &State, c: f64| State {
            r: a.r + k.r * c,
            v: a.v + k.v * c,
            m: a.m + k.m * c,
        };
        let (t1, sat) = self.thrust(u, s.m);
        let k1 = self.deriv(s, &t1);
        let s2 = add(s, &k1, h / 2.0);
        let k2 = self.deriv(&s2, &self.thrust(u, s2.m).0);
        let s3 = add(s, &k2, h / 2.0);
        let k3 = self.deriv(&s3, &self.thrust(u, s3.m).0);
        let s4 = add(s, &k3, h);
        let k4 = self.deriv(&s4, &self.thrust(u, s4.m).0);
        (
            State {
                r: s.r + (k1.r + 2.0 * k2.r + 2.0 * k3.r + k4.r) * (h / 6.0),
                v: s.v + (k1.v + 2.0 * k2.v + 2.0 * k3.v + k4.v) * (h / 6.0),
                m: s.m + (k1.m + 2.0 * k2.m + 2.0 * k3.m + k4.m) * (h / 6.0),
            },
            sat,
        )
    }
}

fn log_of(t_s: f64, answer: Option<&crate::client::Answer>, latency_ms: f64) -> PlanLog {
    let body = answer.map(|a| &a.body);
    let get_str = |k: &str| {
        body.and_then(|b| b.get(k))
            .and_then(|v| v.as_str())
            .map(str::to_string)
    };
    let get_f = |k: &str| body.and_then(|b| b.get(k)).and_then(|v| v.as_f64());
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
        tf_s: get_f("tf_s"),
        fuel_kg: get_f("fuel_kg"),
        latency_ms,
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
    let vehicle = Vehicle {
        g: problem.gravity,
        w: problem.omega,
        alpha: problem.alpha,
        rho_min: problem.rho_min,
        rho_max: problem.rho_max,
        d: Vector3::from(settings.disturbance_mps2),
    };
    let tan_gs = si.glideslope.tan();
    let margin = |r: &Vector3<f64>| r.z - r.xy().norm() / tan_gs;

    let mut state = State {
        r: Vector3::from(si.r0),
        v: Vector3::from(si.v0),
        m: problem.m_wet,
    };
    let m_start = state.m;
    let mut logs = Vec::new();

    let request = |theta: Theta, m0: Option<f64>| {
        let client = client.clone();
        let mode = settings.mode;
        async move {
            let body = SolveRequest {
                theta,
                mode,
                include_trajectory: true,
                m0_kg: m0,
            };
            let t = Instant::now();
            let out = client.solve(&body).await;
            (out, t.elapsed().as_secs_f64() * 1e3)
        }
    };

    // The first plan.
    let (first, ms) = request(theta.clone(), None).await;
    let first = first?;
    let mut log = log_of(0.0, Some(&first), ms);
    let mut plan = match (first.status, Plan::from_answer(&first.body, 0.0)) {
        (200, Some(p)) if log.status == "optimal" => p,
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
    let mut min_margin = margin(&state.r);
    let mut next_replan = settings.replan_every_s;
    let mut k = 0usize;
    loop {
        let n_int = plan.accel.len();
        if k >= n_int {
            break;
        }
        // Fly interval k of the current plan.
        let (a, b) = (plan.start_s + plan.t[k], plan.start_s + plan.t[k + 1]);
        let steps = ((b - a) / settings.step_s).ceil().max(1.0) as usize;
        let h = (b - a) / steps as f64;
        for _ in 0..steps {
            let (s, sat) = vehicle.step(&state, &plan.accel[k], h);
            state = s;
            saturated += usize::from(sat);
            min_margin = min_margin.min(margin(&state.r));
        }
        t = b;
        k += 1;

        let remaining = plan.end_s() - t;
        if settings.replan_every_s > 0.0
            && t + 1e-9 >= next_replan
            && remaining > settings.final_hold_s
        {
            next_replan = t + settings.replan_every_s;
            let current = Theta {
                r0: state.r.iter().copied().collect(),
                v0: state.v.iter().copied().collect(),
                ..theta.clone()
            };
            let (ans, ms) = request(current, Some(state.m)).await;
            let mut log = log_of(t, ans.as_ref().ok(), ms);
            match ans
                .ok()
                .filter(|a| a.status == 200 && log.status == "optimal")
                .and_then(|a| Plan::from_answer(&a.body, t))
            {
                Some(p) => {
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
        touchdown_velocity_mps: [state.v.x, state.v.y, state.v.z],
        position_error_m: state.r.norm(),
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
            "| t s | HTTP | status | path | tf s | fuel kg | ms | flown |"
        )?;
        writeln!(f, "|---|---|---|---|---|---|---|---|")?;
        for p in &self.plans {
            writeln!(
                f,
                "| {:.2} | {} | {} | {} | {} | {} | {:.2} | {} |",
                p.t_s,
                p.http_status,
                p.status,
                p.path.as_deref().unwrap_or("-"),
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
