//! The structured method on the landing problem's assembled SOCPs: which columns form a
//! stage, and the entry points the fixed-tf solve uses ([`solve_socp_from`], cold or warm,
//! through [`crate::solve::warm`]).

use super::{Accept, ConeProgram, IpmSettings, IpmSolution, solve_from, unstructured};
use crate::problem::assemble::Socp;

/// The stage of every column of a condensed landing problem: node k's log-mass, thrust and
/// slack form stage k. `None` for the sparse formulation: there the states of nodes without a
/// kept state constraint have no curvature at all, their pivots are the regularisation alone,
/// and without pivoting the band factorisation loses its accuracy near the optimum (measured
/// on the nominal reduced problem); Clarabel solves those.
pub fn stages_of(socp: &Socp) -> Option<Vec<usize>> {
    use crate::problem::assemble::Formulation;
    let n = socp.layout.n;
    if socp.formulation != Formulation::Condensed {
        return None;
    }
    Some(
        (0..socp.columns())
            .map(|c| if c < n { c } else { (c - n) / 4 })
            .collect(),
    )
}

/// Runs [`super::solve`] on an assembled landing problem (see [`stages_of`]).
pub fn solve_socp(socp: &Socp, settings: &IpmSettings) -> IpmSolution {
    solve_socp_from(socp, settings, None, None)
}

/// [`solve_socp`] from a warm start and with the caller's test of the first almost-solved
/// iterate, either optional ([`solve_from`]).
pub fn solve_socp_from(
    socp: &Socp,
    settings: &IpmSettings,
    warm: Option<&IpmSolution>,
    accept: Option<Accept<'_>>,
) -> IpmSolution {
    let Some(stage) = stages_of(socp) else {
        return unstructured(socp.columns(), socp.rows());
    };
    solve_from(
        &ConeProgram {
            a: &socp.a,
            b: &socp.b,
            q: &socp.q,
            cones: &socp.cones,
            stage: &stage,
        },
        settings,
        warm,
        accept,
    )
}
