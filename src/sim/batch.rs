//! `tpdg sim --n`: a batch of descents, each with its own random disturbance, flown on the
//! service's guidance and summarised as one table (re-plan paths, latencies, touchdowns).

use serde::Serialize;

use super::{SimError, SimSettings, fly};
use crate::client::Client;
use crate::config::Config;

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
    /// Draws the service had no first plan for (no safe landing anywhere), skipped.
    pub no_plan: usize,
    /// Descents that diverted (the target out of reach; touchdown errors are then against the
    /// divert point).
    pub diverted: usize,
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
    /// Propellant each descent used, kg: what the closed loop costs, to compare variants of the
    /// service (the same draws and disturbances fly in every run of a seed).
    pub fuel_used_kg: crate::summary::Summary,
    /// Propellant used over the first plan's expectation, per cent of it: what the disturbances
    /// and the re-plans' answers cost on top of the plan the descent started with.
    pub fuel_over_first_plan_pct: crate::summary::Summary,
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
    let (mut fuel, mut over) = (Vec::new(), Vec::new());
    let mut min_margin = f64::INFINITY;
    let (mut truncated, mut diverted) = (0usize, 0usize);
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
        diverted += usize::from(r.diverts > 0);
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
        fuel.push(r.fuel_used_kg);
        over.push(100.0 * (r.fuel_used_kg / r.first_plan_fuel_kg - 1.0));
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
        diverted,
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
        fuel_used_kg: Summary::of(&fuel),
        fuel_over_first_plan_pct: Summary::of(&over),
        within_tolerance: within,
        min_glideslope_margin_m: min_margin,
    })
}

impl std::fmt::Display for BatchReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{} descents flown ({} draws of the paper's sampler, seed {}; {} diverted; {} without a first plan), re-planning every {} s, disturbances up to {} m/s^2",
            self.flown,
            self.batch.n,
            self.batch.seed,
            self.diverted,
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
            ("propellant used, kg", &self.fuel_used_kg),
            (
                "propellant over the first plan, %",
                &self.fuel_over_first_plan_pct,
            ),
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
