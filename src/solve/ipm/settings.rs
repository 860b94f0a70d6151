//! The structured method's stopping rules, and how they follow a `[solver]`-style section's
//! Clarabel settings (so a reduced solve stops where Clarabel's would).

/// Stopping rules of [`super::solve`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IpmSettings {
    /// Iterations at most.
    pub max_iter: u32,
    /// Primal and dual residuals, relative to 1 + the data's norm.
    pub tol_feas: f64,
    /// Duality gap, absolute.
    pub tol_gap_abs: f64,
    /// Duality gap, relative to the objective.
    pub tol_gap_rel: f64,
}

impl Default for IpmSettings {
    /// Clarabel's default tolerances (1e-8), 40 iterations: the reduced problems converge in
    /// 10 to 20.
    fn default() -> Self {
        IpmSettings {
            max_iter: 40,
            tol_feas: 1e-8,
            tol_gap_abs: 1e-8,
            tol_gap_rel: 1e-8,
        }
    }
}

impl IpmSettings {
    /// The tolerances of Clarabel settings `sc` (the reduced solves'), at most the default's
    /// iterations.
    pub fn for_solver(sc: &crate::config::SolverConfig) -> Self {
        IpmSettings {
            max_iter: sc.max_iter.min(IpmSettings::default().max_iter),
            tol_feas: sc.tol_feas,
            tol_gap_abs: sc.tol_gap_abs,
            tol_gap_rel: sc.tol_gap_rel,
        }
    }
}
