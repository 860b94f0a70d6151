//! The trajectory a solve returns: states, mass and thrust at the nodes, in physical units.
//!
//! Its own module because both the solution types and the full-problem checker need it, and
//! the checker must not depend on the solution it judges.

use serde::{Deserialize, Serialize};

/// A trajectory at the N nodes, physical units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Trajectory {
    /// Node times, s (N).
    pub t_s: Vec<f64>,
    /// Positions in the landing frame, m (N x 3).
    pub r_m: Vec<[f64; 3]>,
    /// Velocities, m/s (N x 3).
    pub v_mps: Vec<[f64; 3]>,
    /// Masses, kg (N).
    pub mass_kg: Vec<f64>,
    /// Thrust vectors on each interval, `thrust_n[k] = mass_kg[k] * u_k`, N (N-1 x 3).
    pub thrust_n: Vec<[f64; 3]>,
}
