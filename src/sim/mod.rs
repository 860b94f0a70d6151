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
    /// Path taken (`reduced`, `repaired`, `fallback`, `full`), when answered.
    pub path: Option<String>,
    /// How far the plan is known to be optimal (`converged`, `predicted_tf`, or `deadline` /
    /// `max_solves` for a search cut short), when answered with a plan.
    pub optimality: Option<String>,
    /// Planned remaining flight time, s.
    pub tf_s: Option<f64>,
    /// Planned remaining fuel, kg.
    pub fuel_kg: Option<f64>,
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
    /// Lowest altitude above the glideslope pyramid along the flight, m (negative = violated):
    /// z - max(|x|, |y|) / tan(glideslope), the constraint's four facets.
    pub min_glideslope_margin_m: f64,
    /// Every request made.
    pub plans: Vec<PlanLog>,
}

/// The plan of an answer's trajectory.
fn plan_of(body: &serde_json::Value, start_s: f64) -> Option<Plan> {
    let tr = body.get("trajectory")?;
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
        optimality: get_str("optimality"),
        tf_s: get_f("tf_s"),
        fuel_kg: get_f("fuel_kg"),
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
    // The constraint's pyramid (facets h . r <= 0 on +-x and +-y), not its inscribed cone.
    let margin = |r: &Vector3<f64>| r.z - r.x.abs().max(r.y.abs()) / tan_gs;

    let mut state = VehicleState {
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
    let mut plan = match (first.status, plan_of(&first.body, 0.0)) {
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
        let (s, sat) = plan.fly_interval(&vehicle, state, k, settings.step_s, |s| {
            min_margin = min_margin.min(margin(&s.r));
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
                .and_then(|a| plan_of(&a.body, t))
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

/// Settings of a batch of descents (`tpdg sim --n`).
#[derive(Debug, Clone, Serialize)]
pub struct BatchSettings {
    /// Descents to fly: draws 0..n of the paper's sampler.
    pub n: u64,
    /// Seed of the draws and of the disturbances.
    pub seed: u64,
    /// Largest constant unmodelled acceleration, m/s^2: each descent gets one of uniform random
    /// direction and magnitude up to this.
    pub max_disturbance_mps2: f64,
    /// Touchdown tolerance counted in the report: position error, m.
    pub position_tolerance_m: f64,
    /// Touchdown tolerance counted in the report: velocity error, m/s.
    pub velocity_tolerance_mps: f64,
}

/// What a batch of descents measured.
#[derive(Debug, Clone, Serialize)]
pub struct BatchReport {
    /// The batch settings.
    pub batch: BatchSettings,
    /// The settings of every descent (its disturbance aside).
    pub settings: SimSettings,
    /// Descents flown (the service planned their first plan).
    pub flown: usize,
    /// Draws the service had no first plan for (infeasible targets), skipped.
    pub no_plan: usize,
    /// Re-plan requests by outcome: `optimal/reduced`, `optimal/fallback`, ..., errors by code.
    pub replans_by_path: std::collections::BTreeMap<String, usize>,
    /// Re-plans answered on the fast path (reduced or repaired), of all re-plan requests.
    pub replan_fast_path_fraction: f64,
    /// Plans (first plans and re-plans) from a search cut short (`optimality` `deadline` or
    /// `max_solves`): verified, flown, not known to be optimal.
    pub truncated_plans: usize,
    /// Re-plan round trips, ms.
    pub replan_latency_ms: crate::summary::Summary,
    /// The service's own time for the re-plans (`timings_ms.total`), ms.
    pub replan_server_ms: crate::summary::Summary,
    /// First-plan service time, ms.
    pub first_plan_server_ms: crate::summary::Summary,
    /// Touchdown position errors, m.
    pub position_error_m: crate::summary::Summary,
    /// Touchdown velocity errors, m/s.
    pub velocity_error_mps: crate::summary::Summary,
    /// Descents that touched down within both tolerances.
    pub within_tolerance: usize,
    /// Lowest glideslope margin over all descents, m (negative: violated).
    pub min_glideslope_margin_m: f64,
}

/// Flies `batch.n` draws of the paper's sampler, each with its own random disturbance, on the
/// guidance of the service behind `client`; every descent as [`fly`] does.
pub async fn fly_batch(
    client: &Client,
    config: &Config,
    settings: &SimSettings,
    batch: &BatchSettings,
) -> Result<BatchReport, SimError> {
    use rand::{Rng, SeedableRng};
    if !(batch.max_disturbance_mps2.is_finite() && batch.max_disturbance_mps2 >= 0.0) {
        return Err(SimError::Setting {
            field: "max_disturbance",
            rule: "must be finite and >= 0 m/s^2".into(),
        });
    }
    let sampler = crate::dataset::ThetaSampler::paper(batch.seed);
    let mut by_path = std::collections::BTreeMap::<String, usize>::new();
    let (mut flown, mut no_plan, mut within) = (0usize, 0usize, 0usize);
    let (mut latency, mut server, mut first, mut pos, mut vel) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut min_margin = f64::INFINITY;
    let mut truncated = 0usize;
    for i in 0..batch.n {
        let theta = sampler.draw(i);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(batch.seed ^ 0x0073_696d);
        rng.set_stream(i);
        let z: f64 = 2.0 * rng.random::<f64>() - 1.0;
        let phi = 2.0 * std::f64::consts::PI * rng.random::<f64>();
        let s = (1.0 - z * z).max(0.0).sqrt();
        let mag = batch.max_disturbance_mps2 * rng.random::<f64>();
        let one = SimSettings {
            disturbance_mps2: [mag * s * phi.cos(), mag * s * phi.sin(), mag * z],
            ..settings.clone()
        };
        let r = match fly(client, config, &theta, &one).await {
            Ok(r) => r,
            Err(SimError::NoPlan(_)) => {
                no_plan += 1;
                continue;
            }
            Err(e) => return Err(e),
        };
        flown += 1;
        truncated += r
            .plans
            .iter()
            .filter(|p| matches!(p.optimality.as_deref(), Some("deadline" | "max_solves")))
            .count();
        first.extend(r.plans[0].server_ms);
        for p in &r.plans[1..] {
            let key = match &p.path {
                Some(path) => format!("{}/{path}", p.status),
                None => p.status.clone(),
            };
            *by_path.entry(key).or_default() += 1;
            latency.push(p.latency_ms);
            server.extend(p.server_ms);
        }
        pos.push(r.position_error_m);
        vel.push(r.velocity_error_mps);
        within += usize::from(
            r.position_error_m <= batch.position_tolerance_m
                && r.velocity_error_mps <= batch.velocity_tolerance_mps,
        );
        min_margin = min_margin.min(r.min_glideslope_margin_m);
    }
    let total: usize = by_path.values().sum();
    let fast: usize = by_path
        .iter()
        .filter(|(k, _)| k.ends_with("/reduced") || k.ends_with("/repaired"))
        .map(|(_, v)| v)
        .sum();
    use crate::summary::Summary;
    Ok(BatchReport {
        batch: batch.clone(),
        settings: settings.clone(),
        flown,
        no_plan,
        replans_by_path: by_path,
        truncated_plans: truncated,
        replan_fast_path_fraction: if total > 0 {
            fast as f64 / total as f64
        } else {
            0.0
        },
        replan_latency_ms: Summary::of(&latency),
        replan_server_ms: Summary::of(&server),
        first_plan_server_ms: Summary::of(&first),
        position_error_m: Summary::of(&pos),
        velocity_error_mps: Summary::of(&vel),
        within_tolerance: within,
        min_glideslope_margin_m: min_margin,
    })
}

impl std::fmt::Display for BatchReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{} descents flown ({} draws of the paper's sampler, seed {}; {} without a first plan), re-planning every {} s, disturbances up to {} m/s^2",
            self.flown,
            self.batch.n,
            self.batch.seed,
            self.no_plan,
            self.settings.replan_every_s,
            self.batch.max_disturbance_mps2
        )?;
        writeln!(
            f,
            "re-plans: {:?}; fast path (reduced or repaired) {:.1} %; plans from a search cut short: {}",
            self.replans_by_path,
            100.0 * self.replan_fast_path_fraction,
            self.truncated_plans
        )?;
        writeln!(f, "| | count | p50 | p90 | p99 | max |")?;
        writeln!(f, "|---|---|---|---|---|---|")?;
        for (name, s) in [
            ("re-plan round trip, ms", &self.replan_latency_ms),
            ("re-plan at the service, ms", &self.replan_server_ms),
            ("first plan at the service, ms", &self.first_plan_server_ms),
            ("touchdown position error, m", &self.position_error_m),
            ("touchdown velocity error, m/s", &self.velocity_error_mps),
        ] {
            writeln!(
                f,
                "| {name} | {} | {:.3} | {:.3} | {:.3} | {:.3} |",
                s.count, s.p50, s.p90, s.p99, s.max
            )?;
        }
        writeln!(
            f,
            "touchdowns within {} m and {} m/s: {} of {}; lowest glideslope margin {:.2} m",
            self.batch.position_tolerance_m,
            self.batch.velocity_tolerance_mps,
            self.within_tolerance,
            self.flown,
            self.min_glideslope_margin_m
        )
    }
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
