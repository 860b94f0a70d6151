//! Normalised primal slacks of every catalogue entry, and the tight set.
//!
//! Each family's slack is divided by a physical scale so one tolerance
//! (`tightness.slack_tol`) means the same thing everywhere:
//!
//! | family | slack | scale |
//! |---|---|---|
//! | velocity | v_max - ‖v_k‖ | v_max |
//! | glideslope | min over facets of -h·r_k | max(‖r0‖, 1 m) |
//! | thrust lower | xi_k - mu_min_k (1 - dz + dz²/2) | mu_min_k |
//! | thrust upper | mu_max_k (1 - dz) - xi_k | mu_max_k |
//! | thrust norm | xi_k - ‖u_k‖ | mu_max_k |
//! | mass lower | z_k - z0_k | 1 (log-mass is already relative) |
//! | mass upper | ln(m_wet - alpha rho_min t_k) - z_k | 1 |
//! | pointing | u_k,z - xi_k cos(gamma_p) | mu_max_k |
//! | dry mass | z_{N-1} - ln m_dry | 1 |
//!
//! A negative slack is a violation of the convex constraint (used by the guard of the
//! reduced solve); a slack at or below the tolerance marks the constraint tight.

use nalgebra::Vector3;

use crate::problem::{Catalogue, Family, Problem};

/// Physical decision values of one fixed-tf solve (SI units, log-mass z).
#[derive(Debug, Clone)]
pub struct Primal {
    /// Final time, s.
    pub tf: f64,
    /// Positions, m (N).
    pub r: Vec<Vector3<f64>>,
    /// Velocities, m/s (N).
    pub v: Vec<Vector3<f64>>,
    /// Log-masses (N).
    pub z: Vec<f64>,
    /// Accelerations u, m/s^2 (N-1).
    pub u: Vec<Vector3<f64>>,
    /// LCvx slacks xi, m/s^2 (N-1).
    pub xi: Vec<f64>,
}

/// Normalised slack of every catalogue entry, in strategy order.
pub fn slacks(problem: &Problem, x: &Primal) -> Vec<f64> {
    let n = problem.n;
    let cat = Catalogue::new(n);
    let times = problem.node_times(x.tf);
    let z0: Vec<f64> = times.iter().map(|&t| problem.z0(t)).collect();
    let r_s = Vector3::from(problem.theta.r0).norm().max(1.0);
    let mut out = vec![0.0; cat.len()];
    for e in cat.entries() {
        let k = e.node;
        let mu_min = || problem.rho_min * (-z0[k]).exp();
        let mu_max = || problem.rho_max * (-z0[k]).exp();
        let s = match e.family {
            Family::Velocity => (problem.v_max - x.v[k].norm()) / problem.v_max,
            Family::Glideslope => {
                problem
                    .glideslope_facets
                    .iter()
                    .map(|h| -h.dot(&(x.r[k] - problem.target)))
                    .fold(f64::INFINITY, f64::min)
                    / r_s
            }
            Family::ThrustLower => {
                let dz = x.z[k] - z0[k];
                (x.xi[k] - mu_min() * (1.0 - dz + 0.5 * dz * dz)) / mu_min()
            }
            Family::ThrustUpper => {
                let dz = x.z[k] - z0[k];
                (mu_max() * (1.0 - dz) - x.xi[k]) / mu_max()
            }
            Family::ThrustNorm => (x.xi[k] - x.u[k].norm()) / mu_max(),
            Family::MassLower => x.z[k] - z0[k],
            Family::MassUpper => problem.z_upper(times[k]) - x.z[k],
            Family::Pointing => (x.u[k].z - x.xi[k] * problem.cos_pointing) / mu_max(),
            Family::DryMass => x.z[n - 1] - problem.m_dry.ln(),
        };
        out[cat.index(e.family, k)] = s;
    }
    out
}

/// Strategy indices whose slack is at most `tol`.
pub fn tight_indices(slacks: &[f64], tol: f64) -> Vec<usize> {
    slacks
        .iter()
        .enumerate()
        .filter(|(_, s)| **s <= tol)
        .map(|(i, _)| i)
        .collect()
}
