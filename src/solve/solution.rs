//! Result types of a fixed-final-time solve, shared by the full search and the reduced T-PDG
//! pipeline. Field names carry their units because they are the JSON API.

use serde::{Deserialize, Serialize};

use super::check::CheckReport;
pub use super::trajectory::Trajectory;

/// Clarabel's verdict on an accepted solution.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum SolverStatus {
    /// Converged to full accuracy.
    Solved,
    /// Converged to reduced accuracy; accepted only because the full-problem checker passed.
    AlmostSolved,
}

/// The strategy of a solution: which catalogue entries are tight.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct StrategyReport {
    /// Strategy indices (catalogue order) of the constraints tight at the returned solution.
    pub tight: Vec<usize>,
    /// Strategy indices the predictor flagged tight (T-PDG mode only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub predicted_tight: Option<Vec<usize>>,
    /// Final time a predictor proposed, s (null for the full search).
    pub predicted_tf_s: Option<f64>,
}

/// An accepted fixed-final-time solution.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Solution {
    /// Solver verdict.
    pub solver_status: SolverStatus,
    /// Final time, s.
    pub tf_s: f64,
    /// Propellant used, kg.
    pub fuel_kg: f64,
    /// Mass at touchdown, kg.
    pub final_mass_kg: f64,
    /// The trajectory.
    pub trajectory: Trajectory,
    /// Tight constraints at this solution.
    pub strategy: StrategyReport,
    /// Largest relative gap (xi_k - |u_k|) / xi_k of the LCvx relaxation (0 when lossless).
    pub relaxation_gap: f64,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Wall time of setup plus solve, ms.
    pub solve_time_ms: f64,
    /// Full-problem check of the trajectory (the guard every returned answer has passed).
    pub guard: CheckReport,
    /// Time the full-problem check took, ms (part of `solve_time_ms`); not serialised.
    #[serde(skip)]
    pub check_time_ms: f64,
    /// Normalised slack of every catalogue entry (see [`super::tightness`]); not serialised.
    #[serde(skip)]
    pub slacks: Vec<f64>,
    /// The LCvx slack xi_k on each interval, m/s^2; not serialised.
    #[serde(skip)]
    pub xi_mps2: Vec<f64>,
    /// d(fuel)/d(tf) at this final time, kg/s, from the solver's duals (reduced T-PDG solves
    /// only, see [`super::fixed::fuel_slope`]); not serialised.
    #[serde(skip)]
    pub fuel_slope_kg_per_s: Option<f64>,
}

impl Solution {
    /// The catalogue entries not flagged in `keep` (dropped from the relaxation this solves)
    /// whose normalised slack is below `-tol`: what the guard of a reduced answer rejects it
    /// for, besides the full-problem check.
    pub fn violated_dropped(&self, keep: &[bool], tol: f64) -> Vec<usize> {
        self.slacks
            .iter()
            .zip(keep)
            .enumerate()
            .filter(|&(_, (&s, &kept))| !kept && s < -tol)
            .map(|(i, _)| i)
            .collect()
    }

    /// Tight bits over the catalogue, 1 = tight.
    pub fn tight_bits(&self) -> Vec<bool> {
        let mut bits = vec![false; self.slacks.len()];
        for &i in &self.strategy.tight {
            bits[i] = true;
        }
        bits
    }
}
