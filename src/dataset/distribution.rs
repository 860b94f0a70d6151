//! The request distributions the service is judged on: what a client sends, not only the first
//! plan.
//!
//! - `paper`: the paper's sampler (three boxes around the nominal theta, mixed), first plans at
//!   the wet mass: what the shipped models were trained on.
//! - `box`: first plans uniform over the bounding box of the paper's three boxes (angles
//!   +-10 deg, positions +-500 m, velocities +-100 m/s around nominal).
//! - `flight`: the states a guidance computer re-plans from. A descent starts from a paper or
//!   box draw and takes the full search's plan. A re-planning vehicle is on its last plan when
//!   it re-plans, off it by what one re-plan period of unmodelled forces did: so the vehicle
//!   flies the plan to a random time t_p, then one period (1 to 10 s, or all of a plan that
//!   short, to no later than 3 s before the planned touchdown) in the dynamics ([`crate::problem::dynamics`]) with a
//!   random constant unmodelled acceleration (up to 0.1 m/s^2) and a random thrust execution
//!   error (magnitude within 2 %, pointing within 1 deg); its position, velocity and current
//!   mass then become the request (same angles). A fifth of the draws are first plans uniform
//!   over the box.
//!
//! Every draw `i` of seed `s` has its own ChaCha8 stream, so draws are deterministic and
//! independent of order and threads, like the sampler's. A flight draw costs one full search
//! (its descent's plan).

use nalgebra::{Rotation3, Unit, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::sampler::{BoxWidths, SamplerKind, ThetaSampler};
use crate::config::Config;
use crate::problem::dynamics::{Plan, Vehicle, VehicleState};
use crate::problem::{PreviousPlan, Problem, Theta};
use crate::solve::{SearchOutcome, solve_free_tf};

/// Which requests to draw.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Distribution {
    /// The paper's sampler: first plans, the three boxes mixed.
    #[default]
    Paper,
    /// First plans uniform over the bounding box of the paper's boxes.
    Box,
    /// In-flight re-planning states (and a fifth of first plans over the box).
    Flight,
}

impl Distribution {
    /// The name, as on the command line and in reports.
    pub fn as_str(self) -> &'static str {
        match self {
            Distribution::Paper => "paper",
            Distribution::Box => "box",
            Distribution::Flight => "flight",
        }
    }
}

/// One request: a theta and, for a vehicle in flight, its current mass.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Draw {
    /// The landing problem from the current state.
    pub theta: Theta,
    /// Current mass, kg (`None`: the configured wet mass, a first plan).
    pub m0_kg: Option<f64>,
    /// The plan a re-plan was flying (its full-search plan from the descent's start and the
    /// time flown on it), as a re-planning client reports it; `None` for first plans.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub previous: Option<PreviousPlan>,
}

impl Draw {
    /// The problem this request poses (the mass is checked against the vehicle).
    pub fn problem(&self, config: &Config) -> Option<Problem> {
        let si = self.theta.validate(&config.limits).ok()?;
        let mut p = match self.m0_kg {
            None => Problem::new(config, &si),
            Some(m) => Problem::with_initial_mass(config, &si, m).ok()?,
        };
        // A plan without a time to go (never drawn) leaves the problem without a hint.
        if let Some(plan) = &self.previous {
            p.set_previous_plan(plan).ok();
        }
        Some(p)
    }
}

/// Largest unmodelled acceleration of a flight draw, m/s^2.
pub const MAX_DISTURBANCE_MPS2: f64 = 0.1;
/// Largest relative thrust magnitude error of a flight draw.
pub const MAX_THRUST_SCALE_ERROR: f64 = 0.02;
/// Largest thrust pointing error of a flight draw, deg.
pub const MAX_THRUST_POINTING_ERROR_DEG: f64 = 1.0;
/// The latest re-plan of a flight draw, s before the planned touchdown.
pub const LAST_REPLAN_BEFORE_TOUCHDOWN_S: f64 = 3.0;
/// The re-plan periods of flight draws: the time disturbances act off the plan, s.
pub const REPLAN_PERIOD_S: (f64, f64) = (1.0, 10.0);
/// Fraction of flight draws that are first plans over the box.
pub const FLIGHT_FIRST_PLAN_FRACTION: f64 = 0.2;

/// Draws requests of one distribution.
#[derive(Debug, Clone)]
pub struct Drawer {
    distribution: Distribution,
    seed: u64,
    config: Config,
    paper: ThetaSampler,
    uniform: ThetaSampler,
    /// The flight draws' descent starts: seeds of their own, so a start never repeats another
    /// draw's first plan.
    paper_starts: ThetaSampler,
    uniform_starts: ThetaSampler,
}

impl Drawer {
    /// The drawer of `distribution` with `seed`, for the vehicle of `config`.
    pub fn new(distribution: Distribution, seed: u64, config: &Config) -> Self {
        let uniform = ThetaSampler {
            kind: SamplerKind::Box,
            centre: Theta::nominal(),
            boxes: vec![BoxWidths {
                angle_deg: 20.0,
                position_m: 1000.0,
                velocity_mps: 200.0,
            }],
            seed,
        };
        let starts = seed ^ 0x7374_6172_7473;
        Drawer {
            distribution,
            seed,
            config: config.clone(),
            paper: ThetaSampler::paper(seed),
            paper_starts: ThetaSampler::paper(starts),
            uniform_starts: ThetaSampler {
                seed: starts,
                ..uniform.clone()
            },
            uniform,
        }
    }

    /// The distribution drawn.
    pub fn distribution(&self) -> Distribution {
        self.distribution
    }

    /// Draw number `index` (independent of every other draw).
    pub fn draw(&self, index: u64) -> Draw {
        let first = |theta| Draw {
            theta,
            m0_kg: None,
            previous: None,
        };
        match self.distribution {
            Distribution::Paper => first(self.paper.draw(index)),
            Distribution::Box => first(self.uniform.draw(index)),
            Distribution::Flight => self.flight(index),
        }
    }

    fn flight(&self, index: u64) -> Draw {
        // Its own stream, apart from the samplers' (which use `stream = index` of `seed`).
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed ^ 0x666c_6967_6874);
        rng.set_stream(index);
        let box_draw = Draw {
            theta: self.uniform.draw(index),
            m0_kg: None,
            previous: None,
        };
        if rng.random::<f64>() < FLIGHT_FIRST_PLAN_FRACTION {
            return box_draw;
        }
        // A descent that has a plan: a few tries (a fifth of the starts are infeasible).
        for attempt in 0..8u64 {
            let sub = index.wrapping_mul(8).wrapping_add(attempt);
            let start = if rng.random::<bool>() {
                self.paper_starts.draw(sub)
            } else {
                self.uniform_starts.draw(sub)
            };
            if let Some(d) = self.fly(&start, &mut rng) {
                return d;
            }
        }
        box_draw
    }

    /// Flies the full search's plan of `start` with random disturbances to a random re-plan
    /// time; the state there as a request, or `None` when `start` has no plan or the state is
    /// not a valid request.
    fn fly(&self, start: &Theta, rng: &mut ChaCha8Rng) -> Option<Draw> {
        let problem = Draw {
            theta: start.clone(),
            m0_kg: None,
            previous: None,
        }
        .problem(&self.config)?;
        let SearchOutcome::Optimal { solution, .. } = solve_free_tf(&problem, None).outcome else {
            return None;
        };
        let tr = &solution.trajectory;
        let plan = Plan::from_nodes(0.0, &tr.t_s, &tr.thrust_n, &tr.mass_kg)?;
        let perfect = Vehicle::of(&problem, Vector3::zeros());
        let mut vehicle = Vehicle::of(
            &problem,
            unit_vector(rng) * MAX_DISTURBANCE_MPS2 * rng.random::<f64>(),
        );
        let scale = 1.0 + MAX_THRUST_SCALE_ERROR * (2.0 * rng.random::<f64>() - 1.0);
        let tilt = MAX_THRUST_POINTING_ERROR_DEG.to_radians() * rng.random::<f64>();
        let axis = Unit::new_normalize(unit_vector(rng));
        vehicle.execution = Rotation3::from_axis_angle(&axis, tilt).into_inner() * scale;
        // The period first, then the re-plan time: the vehicle is off its plan for the whole
        // period unless the plan is shorter than it (then for all of the plan up to `latest`).
        let latest = (plan.end_s() - LAST_REPLAN_BEFORE_TOUCHDOWN_S).max(0.0);
        let (lo, hi) = REPLAN_PERIOD_S;
        let period = (lo + (hi - lo) * rng.random::<f64>()).min(latest);
        let t_replan = period + (latest - period) * rng.random::<f64>();
        let t_plan = t_replan - period;
        let start_state = VehicleState {
            r: Vector3::from(problem.theta.r0),
            v: Vector3::from(problem.theta.v0),
            m: problem.m_wet,
        };
        let on_plan = plan.fly_span(&perfect, start_state, 0.0, t_plan, 0.01);
        let state = plan.fly_span(&vehicle, on_plan, t_plan, t_replan, 0.01);
        let d = Draw {
            theta: Theta {
                r0: state.r.iter().copied().collect(),
                v0: state.v.iter().copied().collect(),
                ..start.clone()
            },
            m0_kg: Some(state.m),
            previous: Some(PreviousPlan {
                tf_s: plan.end_s(),
                elapsed_s: t_replan,
            }),
        };
        d.problem(&self.config).map(|_| d)
    }
}

/// A random unit vector (uniform on the sphere).
fn unit_vector(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    let z = 2.0 * rng.random::<f64>() - 1.0;
    let phi = 2.0 * std::f64::consts::PI * rng.random::<f64>();
    let s = (1.0 - z * z).max(0.0).sqrt();
    Vector3::new(s * phi.cos(), s * phi.sin(), z)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_are_deterministic_and_valid_requests() {
        let cfg = Config::default();
        for dist in [Distribution::Paper, Distribution::Box, Distribution::Flight] {
            let a = Drawer::new(dist, 5, &cfg);
            let b = Drawer::new(dist, 5, &cfg);
            for i in [0u64, 3, 7] {
                let d = a.draw(i);
                assert_eq!(d, b.draw(i), "{dist:?} draw {i}");
                assert!(d.problem(&cfg).is_some(), "{dist:?} draw {i}: {d:?}");
            }
        }
    }

    /// Box draws stay in the bounding box of the paper's boxes; flight draws are mostly
    /// re-plans, lighter than the wet mass and closer to the ground than their start could be.
    #[test]
    fn box_and_flight_draws_have_their_shape() {
        let cfg = Config::default();
        let nominal = Theta::nominal();
        let b = Drawer::new(Distribution::Box, 9, &cfg);
        for i in 0..50 {
            let t = b.draw(i).theta;
            for k in 0..3 {
                assert!((t.r0[k] - nominal.r0[k]).abs() <= 500.0 + 1e-9);
                assert!((t.v0[k] - nominal.v0[k]).abs() <= 100.0 + 1e-9);
            }
            assert!((t.glideslope_deg - nominal.glideslope_deg).abs() <= 10.0 + 1e-9);
        }
        let f = Drawer::new(Distribution::Flight, 9, &cfg);
        let draws: Vec<Draw> = (0..12).map(|i| f.draw(i)).collect();
        let replans: Vec<&Draw> = draws.iter().filter(|d| d.m0_kg.is_some()).collect();
        assert!(replans.len() >= 6, "{} re-plans of 12", replans.len());
        for d in replans {
            let m = d.m0_kg.unwrap();
            assert!(
                m < cfg.vehicle.wet_mass_kg && m > cfg.vehicle.dry_mass_kg,
                "{m}"
            );
            assert!(d.theta.r0[2] > 0.0, "{d:?}");
        }
    }
}
