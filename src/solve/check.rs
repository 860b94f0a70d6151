//! The full-problem checker: evaluates every constraint of the original, non-convex landing
//! problem on a trajectory given in physical units, independent of how it was computed.
//!
//! This is the guard the online algorithm relies on, so it deliberately does not look at the
//! convex relaxation's slack xi: mass flow is recomputed from the thrust itself
//! (m' = -alpha |T|), thrust bounds and tilt are evaluated on T = m u, and the discrete
//! dynamics are re-propagated with the exact ZOH matrices. Constraints are evaluated at the
//! nodes (thrust at the start of each interval), the same points the discretised problem
//! constrains. Each family reports its worst violation (0 when satisfied) in physical units.

use nalgebra::{Vector3, Vector6};
use serde::{Deserialize, Serialize};

use super::trajectory::Trajectory;
use crate::config::CheckerConfig;
use crate::problem::{Discretisation, Problem};

/// Worst violation per constraint family, physical units (0 = satisfied).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct MaxViolation {
    /// rho_min - |T_k|, N.
    pub thrust_lower_n: f64,
    /// |T_k| - rho_max, N.
    pub thrust_upper_n: f64,
    /// Angle of T_k from the vertical beyond the pointing limit, degrees.
    pub tilt_deg: f64,
    /// Largest h . (r_k - target) over the four facets, m.
    pub glideslope_m: f64,
    /// |v_k| - v_max, m/s.
    pub velocity_mps: f64,
    /// m_dry - m_{N-1}, kg.
    pub dry_mass_kg: f64,
    /// Largest |r_0 - r0| or |r_{N-1} - target|, m.
    pub boundary_position_m: f64,
    /// Largest |v_0 - v0| or |v_{N-1}|, m/s.
    pub boundary_velocity_mps: f64,
    /// |m_0 - m_wet|, kg.
    pub boundary_mass_kg: f64,
    /// Largest position residual of the discrete dynamics, m.
    pub dynamics_position_m: f64,
    /// Largest velocity residual of the discrete dynamics, m/s.
    pub dynamics_velocity_mps: f64,
    /// Largest mass residual of m_{k+1} = m_k exp(-alpha dt |u_k|), kg.
    pub dynamics_mass_kg: f64,
}

/// Outcome of checking one trajectory.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct CheckReport {
    /// Worst violation per family.
    pub max_violation: MaxViolation,
    /// True when every family is within its configured tolerance.
    pub passed: bool,
    /// Families over tolerance, e.g. `["tilt_deg"]`.
    pub failed: Vec<String>,
}

/// A trajectory whose shape does not fit the problem.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("trajectory shape: {0}")]
pub struct ShapeError(pub String);

impl MaxViolation {
    /// (name, violation, allowed) for every family.
    pub fn against(
        &self,
        problem: &Problem,
        tol: &CheckerConfig,
    ) -> [(&'static str, f64, f64); 12] {
        [
            (
                "thrust_lower_n",
                self.thrust_lower_n,
                tol.thrust_rel * problem.rho_min,
            ),
            (
                "thrust_upper_n",
                self.thrust_upper_n,
                tol.thrust_rel * problem.rho_max,
            ),
            ("tilt_deg", self.tilt_deg, tol.tilt_deg),
            ("glideslope_m", self.glideslope_m, tol.glideslope_m),
            ("velocity_mps", self.velocity_mps, tol.velocity_mps),
            ("dry_mass_kg", self.dry_mass_kg, tol.dry_mass_kg),
            (
                "boundary_position_m",
                self.boundary_position_m,
                tol.boundary_position_m,
            ),
            (
                "boundary_velocity_mps",
                self.boundary_velocity_mps,
                tol.boundary_velocity_mps,
            ),
            (
                "boundary_mass_kg",
                self.boundary_mass_kg,
                tol.boundary_mass_kg,
            ),
            (
                "dynamics_position_m",
                self.dynamics_position_m,
                tol.dynamics_position_m,
            ),
            (
                "dynamics_velocity_mps",
                self.dynamics_velocity_mps,
                tol.dynamics_velocity_mps,
            ),
            (
                "dynamics_mass_kg",
                self.dynamics_mass_kg,
                tol.dynamics_mass_kg,
            ),
        ]
    }
}

fn v3(a: &[f64; 3]) -> Vector3<f64> {
    Vector3::new(a[0], a[1], a[2])
}

/// Checks `traj` against every constraint of the original problem, with the tolerances of
/// `problem.config.checker`.
pub fn check(problem: &Problem, traj: &Trajectory) -> Result<CheckReport, ShapeError> {
    let n = problem.n;
    let lens = [
        traj.t_s.len(),
        traj.r_m.len(),
        traj.v_mps.len(),
        traj.mass_kg.len(),
    ];
    if lens.iter().any(|&l| l != n) || traj.thrust_n.len() != n - 1 {
        return Err(ShapeError(format!(
            "expected {n} nodes and {} thrust intervals, got t {}, r {}, v {}, mass {}, thrust {}",
            n - 1,
            lens[0],
            lens[1],
            lens[2],
            lens[3],
            traj.thrust_n.len()
        )));
    }
    let tf = traj.t_s[n - 1] - traj.t_s[0];
    let dt = tf / (n - 1) as f64;
    if !(dt > 0.0 && dt.is_finite()) {
        return Err(ShapeError(format!("node times must increase (tf = {tf})")));
    }
    for (k, t) in traj.t_s.iter().enumerate() {
        let expect = traj.t_s[0] + k as f64 * dt;
        if (t - expect).abs() > 1e-9 * tf.max(1.0) {
            return Err(ShapeError(format!(
                "node times must be uniform (t[{k}] = {t}, expected {expect})"
            )));
        }
    }
    let disc = Discretisation::new(problem, dt);
    let mut mv = MaxViolation::default();
    let up = |slot: &mut f64, v: f64| {
        // NaN counts as an infinite violation: a trajectory with NaN is never accepted.
        let v = if v.is_nan() { f64::INFINITY } else { v };
        if v > *slot {
            *slot = v;
        }
    };
    for k in 0..n - 1 {
        let t = v3(&traj.thrust_n[k]);
        let tn = t.norm();
        up(&mut mv.thrust_lower_n, problem.rho_min - tn);
        up(&mut mv.thrust_upper_n, tn - problem.rho_max);
        let tilt = if tn > 0.0 {
            (t.z / tn).clamp(-1.0, 1.0).acos()
        } else {
            0.0
        };
        up(
            &mut mv.tilt_deg,
            (tilt - problem.theta.pointing).to_degrees(),
        );

        let m = traj.mass_kg[k];
        let u = t / m;
        let rv = Vector6::new(
            traj.r_m[k][0],
            traj.r_m[k][1],
            traj.r_m[k][2],
            traj.v_mps[k][0],
            traj.v_mps[k][1],
            traj.v_mps[k][2],
        );
        let next = disc.step(&rv, &u);
        let r_res = (next.fixed_rows::<3>(0) - v3(&traj.r_m[k + 1])).norm();
        let v_res = (next.fixed_rows::<3>(3) - v3(&traj.v_mps[k + 1])).norm();
        up(&mut mv.dynamics_position_m, r_res);
        up(&mut mv.dynamics_velocity_mps, v_res);
        let m_next = m * (-disc.alpha_dt * u.norm()).exp();
        up(
            &mut mv.dynamics_mass_kg,
            (m_next - traj.mass_kg[k + 1]).abs(),
        );
    }
    for k in 0..n {
        // The glideslope's apex is the landing point.
        let r = v3(&traj.r_m[k]) - problem.target;
        for h in &problem.glideslope_facets {
            up(&mut mv.glideslope_m, h.dot(&r));
        }
        up(
            &mut mv.velocity_mps,
            v3(&traj.v_mps[k]).norm() - problem.v_max,
        );
    }
    up(&mut mv.dry_mass_kg, problem.m_dry - traj.mass_kg[n - 1]);
    let (r0, v0) = (
        Vector3::from(problem.theta.r0),
        Vector3::from(problem.theta.v0),
    );
    up(&mut mv.boundary_position_m, (v3(&traj.r_m[0]) - r0).norm());
    up(
        &mut mv.boundary_position_m,
        (v3(&traj.r_m[n - 1]) - problem.target).norm(),
    );
    up(
        &mut mv.boundary_velocity_mps,
        (v3(&traj.v_mps[0]) - v0).norm(),
    );
    up(&mut mv.boundary_velocity_mps, v3(&traj.v_mps[n - 1]).norm());
    up(
        &mut mv.boundary_mass_kg,
        (traj.mass_kg[0] - problem.m_wet).abs(),
    );

    let failed: Vec<String> = mv
        .against(problem, &problem.config.checker)
        .iter()
        .filter(|(_, v, allowed)| v.partial_cmp(allowed).is_none_or(|o| o.is_gt()))
        .map(|(name, _, _)| (*name).to_string())
        .collect();
    Ok(CheckReport {
        max_violation: mv,
        passed: failed.is_empty(),
        failed,
    })
}
