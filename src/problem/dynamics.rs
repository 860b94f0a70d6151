//! The vehicle as it flies: 3-DoF translational dynamics with variable mass, planet rotation
//! (Coriolis and centrifugal terms) and an optional unmodelled acceleration, integrated with
//! RK4, and a plan's acceleration commands held constant over each interval (the zero-order
//! hold the LCvx discretisation assumes).
//!
//! Shared by the closed-loop simulator (`tpdg sim`) and the flight-envelope draws that make
//! the states a re-planning vehicle sends, so both fly the same physics.

use nalgebra::{Matrix3, Vector3};

use super::Problem;

/// Position, velocity and mass of the vehicle (landing frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleState {
    /// Position, m.
    pub r: Vector3<f64>,
    /// Velocity, m/s.
    pub v: Vector3<f64>,
    /// Mass, kg.
    pub m: f64,
}

/// The vehicle model: the problem's constants plus what the guidance does not model.
#[derive(Debug, Clone, PartialEq)]
pub struct Vehicle {
    /// Gravity, m/s^2.
    pub g: Vector3<f64>,
    /// Planet angular velocity, rad/s.
    pub w: Vector3<f64>,
    /// Mass-flow coefficient, s/m.
    pub alpha: f64,
    /// Engine thrust range, N.
    pub rho_min: f64,
    /// Engine thrust range, N.
    pub rho_max: f64,
    /// Constant unmodelled acceleration, m/s^2.
    pub disturbance: Vector3<f64>,
    /// Thrust execution: the thrust produced is this matrix times the (clipped) thrust
    /// commanded; the identity for a perfect engine, a scaled rotation for magnitude and
    /// pointing errors.
    pub execution: Matrix3<f64>,
}

impl Vehicle {
    /// The vehicle of `problem`, perfect engine, with a constant disturbance.
    pub fn of(problem: &Problem, disturbance: Vector3<f64>) -> Self {
        Vehicle {
            g: problem.gravity,
            w: problem.omega,
            alpha: problem.alpha,
            rho_min: problem.rho_min,
            rho_max: problem.rho_max,
            disturbance,
            execution: Matrix3::identity(),
        }
    }

    /// Engine thrust for commanded acceleration `u` at mass `m`, clipped to the engine range;
    /// whether it was clipped.
    pub fn thrust(&self, u: &Vector3<f64>, m: f64) -> (Vector3<f64>, bool) {
        let t = u * m;
        let n = t.norm();
        // Relative slack: the plan sits on the bounds to solver accuracy.
        let tol = 1e-6 * self.rho_max;
        let (t, clipped) = if n > self.rho_max + tol {
            (t * (self.rho_max / n), true)
        } else if n < self.rho_min - tol {
            if n > 0.0 {
                (t * (self.rho_min / n), true)
            } else {
                (Vector3::new(0.0, 0.0, self.rho_min), true)
            }
        } else {
            (t, false)
        };
        (self.execution * t, clipped)
    }

    fn deriv(&self, s: &VehicleState, thrust: &Vector3<f64>) -> VehicleState {
        let w = &self.w;
        VehicleState {
            r: s.v,
            v: thrust / s.m + self.g - 2.0 * w.cross(&s.v) - w.cross(&w.cross(&s.r))
                + self.disturbance,
            m: -self.alpha * thrust.norm(),
        }
    }

    /// One RK4 step of length h with acceleration command `u` (thrust re-derived from the
    /// current mass at every stage, as an acceleration-commanding autopilot does); whether the
    /// command was clipped.
    pub fn step(&self, s: &VehicleState, u: &Vector3<f64>, h: f64) -> (VehicleState, bool) {
        let add = |a: &VehicleState, k: &VehicleState, c: f64| VehicleState {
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
            VehicleState {
                r: s.r + (k1.r + 2.0 * k2.r + 2.0 * k3.r + k4.r) * (h / 6.0),
                v: s.v + (k1.v + 2.0 * k2.v + 2.0 * k3.v + k4.v) * (h / 6.0),
                m: s.m + (k1.m + 2.0 * k2.m + 2.0 * k3.m + k4.m) * (h / 6.0),
            },
            sat,
        )
    }
}

/// A plan's commands: node times from its start and the acceleration held on each interval.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// Simulation time the plan starts at, s.
    pub start_s: f64,
    /// Node times from the start, s (N).
    pub t: Vec<f64>,
    /// Commanded acceleration on each interval, `thrust_n[k] / mass_kg[k]`, m/s^2 (N - 1).
    pub accel: Vec<Vector3<f64>>,
}

impl Plan {
    /// The commands of a trajectory's nodes (`t_s`, `thrust_n`, `mass_kg` as the API returns
    /// them), or `None` when their lengths do not fit together.
    pub fn from_nodes(
        start_s: f64,
        t_s: &[f64],
        thrust_n: &[[f64; 3]],
        mass_kg: &[f64],
    ) -> Option<Plan> {
        if t_s.len() < 2 || thrust_n.len() + 1 != t_s.len() || mass_kg.len() != t_s.len() {
            return None;
        }
        let accel = thrust_n
            .iter()
            .zip(mass_kg)
            .map(|(f, &m)| Vector3::from(*f) / m)
            .collect();
        Some(Plan {
            start_s,
            t: t_s.to_vec(),
            accel,
        })
    }

    /// Simulation time the plan ends at, s.
    pub fn end_s(&self) -> f64 {
        self.start_s + self.t[self.t.len() - 1]
    }

    /// Flies the plan from plan time `from` to `to` (within its span; across intervals, each
    /// interval's command held) in steps of at most `max_step` s.
    pub fn fly_span(
        &self,
        vehicle: &Vehicle,
        mut state: VehicleState,
        from: f64,
        to: f64,
        max_step: f64,
    ) -> VehicleState {
        for k in 0..self.accel.len() {
            let (a, b) = (self.t[k].max(from), self.t[k + 1].min(to));
            if b > a {
                state = fly_command(vehicle, state, &self.accel[k], b - a, max_step, |_| {}).0;
            }
        }
        state
    }

    /// Flies interval `k` of the plan from `state` in steps of at most `max_step` s; returns
    /// the state at its end and how many steps were clipped. `each` sees every state reached.
    pub fn fly_interval(
        &self,
        vehicle: &Vehicle,
        state: VehicleState,
        k: usize,
        max_step: f64,
        each: impl FnMut(&VehicleState),
    ) -> (VehicleState, usize) {
        let duration = self.t[k + 1] - self.t[k];
        fly_command(vehicle, state, &self.accel[k], duration, max_step, each)
    }
}

/// Holds command `u` for `duration` s from `state`, in equal RK4 steps of at most `max_step`;
/// the state at the end and how many steps were clipped.
fn fly_command(
    vehicle: &Vehicle,
    state: VehicleState,
    u: &Vector3<f64>,
    duration: f64,
    max_step: f64,
    mut each: impl FnMut(&VehicleState),
) -> (VehicleState, usize) {
    let steps = (duration / max_step).ceil().max(1.0) as usize;
    let h = duration / steps as f64;
    let (mut s, mut clipped) = (state, 0);
    for _ in 0..steps {
        let (next, sat) = vehicle.step(&s, u, h);
        s = next;
        clipped += usize::from(sat);
        each(&s);
    }
    (s, clipped)
}
