//! Where each physical quantity lives in the scaled decision vector, and which of the two
//! formulations (states kept or condensed away) a problem is assembled in.

use crate::problem::{Catalogue, Family};

/// Where each physical quantity lives in the scaled decision vector, and its scale.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VarLayout {
    /// Nodes N.
    pub n: usize,
    /// Position scale, m.
    pub r_s: f64,
    /// Velocity scale, m/s.
    pub v_s: f64,
    /// Log-mass deviation scale (dimensionless).
    pub z_s: f64,
    /// Acceleration scale (for u and xi), m/s^2.
    pub a_s: f64,
}

impl VarLayout {
    /// Column of position component `i` at node `k`.
    pub fn r(&self, k: usize, i: usize) -> usize {
        7 * k + i
    }
    /// Column of velocity component `i` at node `k`.
    pub fn v(&self, k: usize, i: usize) -> usize {
        7 * k + 3 + i
    }
    /// Column of the log-mass deviation dz_k = z_k - z0_k.
    pub fn dz(&self, k: usize) -> usize {
        7 * k + 6
    }
    /// Column of acceleration component `i` on interval `k`.
    pub fn u(&self, k: usize, i: usize) -> usize {
        7 * self.n + 4 * k + i
    }
    /// Column of the slack xi_k on interval `k`.
    pub fn xi(&self, k: usize) -> usize {
        7 * self.n + 4 * k + 3
    }
    /// Number of decision variables, 7N + 4(N - 1).
    pub fn len(&self) -> usize {
        7 * self.n + 4 * (self.n - 1)
    }
    /// Never empty (N >= 3).
    pub fn is_empty(&self) -> bool {
        false
    }
}

/// How the states enter the SOCP (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Formulation {
    /// Positions and velocities are variables, tied by sparse dynamics rows.
    Sparse,
    /// Positions and velocities are eliminated through the dynamics.
    Condensed,
}

/// Most kept state-constraint entries (glideslope, velocity) for which a reduced problem is
/// condensed: each is a dense row block in u after elimination, so a repair that re-adds many
/// of them is better served by the sparse form (the full problem has 2 N of them).
/// `cargo run --release --example reduced_profile` measures both forms.
pub const CONDENSE_MAX_STATE_ENTRIES: usize = 8;

impl Formulation {
    /// The formulation [`assemble`](super::assemble) uses for `keep`: sparse for the full
    /// problem, condensed for a reduced problem with at most [`CONDENSE_MAX_STATE_ENTRIES`]
    /// state constraints.
    pub fn for_keep(n: usize, keep: Option<&[bool]>) -> Self {
        let Some(keep) = keep else {
            return Formulation::Sparse;
        };
        let state_entries = Catalogue::new(n)
            .entries()
            .zip(keep)
            .filter(|(e, k)| **k && matches!(e.family, Family::Glideslope | Family::Velocity))
            .count();
        if state_entries <= CONDENSE_MAX_STATE_ENTRIES {
            Formulation::Condensed
        } else {
            Formulation::Sparse
        }
    }
}
