//! SOCP assembly straight into Clarabel's CSC form.
//!
//! Clarabel solves `min q'x s.t. A x + s = b, s in K`. Rows are grouped by cone type (one
//! zero cone for dynamics and boundary conditions, one nonnegative cone for all linear
//! inequalities, then the small second-order cones) and written as triplets, so nothing
//! denser than the 6 x 6 transition matrix is ever formed.
//!
//! **Scaling.** Variables are solved in physical units divided by a characteristic size
//! (|r0| for position, max(|v0|, |r0|/tf) for velocity, rho_max/m_wet for acceleration,
//! ln(m_wet/m_dry) for log-mass), and log-mass is shifted by the LCvx reference
//! z0_k = ln(m_wet - alpha rho_max t_k), so every unknown is O(1) across the parameter box.
//! Every row is divided by its own physical scale as well; Clarabel's Ruiz equilibration then
//! only has to correct small residual imbalances.

use clarabel::algebra::CscMatrix;
use clarabel::solver::SupportedConeT;
use nalgebra::Vector3;

use super::{Catalogue, Discretisation, Family, Problem};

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

/// An assembled fixed-final-time SOCP, ready for Clarabel.
#[derive(Debug, Clone)]
pub struct Socp {
    /// Quadratic cost (zero: the objective is linear).
    pub p: CscMatrix<f64>,
    /// Linear cost.
    pub q: Vec<f64>,
    /// Constraint matrix.
    pub a: CscMatrix<f64>,
    /// Constraint right-hand side.
    pub b: Vec<f64>,
    /// Cones, in row order.
    pub cones: Vec<SupportedConeT<f64>>,
    /// Variable layout and scales.
    pub layout: VarLayout,
    /// Final time, s.
    pub tf: f64,
    /// Discretisation used.
    pub disc: Discretisation,
    /// z0_k, the log-mass reference at every node.
    pub z0: Vec<f64>,
    /// Which catalogue entries are included (all for the full problem).
    pub kept: Vec<bool>,
}

impl Socp {
    /// Number of constraint rows.
    pub fn rows(&self) -> usize {
        self.b.len()
    }

    /// Number of cones (a zero or nonnegative block counts once per row it holds, so that
    /// reduced and full problems compare like for like).
    pub fn cone_count(&self) -> usize {
        self.cones
            .iter()
            .map(|c| match c {
                SupportedConeT::ZeroConeT(k) | SupportedConeT::NonnegativeConeT(k) => *k,
                _ => 1,
            })
            .sum()
    }
}

/// Rows and cones of an assembled problem.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, utoipa::ToSchema)]
pub struct ProblemSize {
    /// Constraint rows.
    pub rows: usize,
    /// Cones (each zero/nonnegative row counts as one).
    pub cones: usize,
}

/// Size of the fixed-tf problem for N nodes with `keep` (all entries when `None`), counted
/// from the catalogue without assembling anything (sizes do not depend on tf or theta).
pub fn problem_size(n: usize, keep: Option<&[bool]>) -> ProblemSize {
    let eq = equality_rows(n);
    let (mut rows, mut cones) = (eq, eq);
    for (i, e) in Catalogue::new(n).entries().enumerate() {
        if keep.is_none_or(|k| k[i]) {
            let (r, c) = rows_and_cones(e.family);
            rows += r;
            cones += c;
        }
    }
    ProblemSize { rows, cones }
}

/// Equality rows for N nodes: 7 per interval (dynamics) and 13 boundary conditions.
pub fn equality_rows(n: usize) -> usize {
    7 * (n - 1) + 13
}

/// Rows and cones one catalogue entry of `family` adds (a nonnegative row counts as a cone).
pub fn rows_and_cones(family: Family) -> (usize, usize) {
    match family {
        Family::Velocity | Family::ThrustNorm => (4, 1),
        Family::ThrustLower => (3, 1),
        Family::Glideslope => (4, 4),
        Family::ThrustUpper
        | Family::MassLower
        | Family::MassUpper
        | Family::Pointing
        | Family::DryMass => (1, 1),
    }
}

/// Triplet rows of one cone group.
#[derive(Default)]
struct Rows {
    i: Vec<usize>,
    j: Vec<usize>,
    v: Vec<f64>,
    b: Vec<f64>,
}

impl Rows {
    fn push(&mut self, entries: &[(usize, f64)], rhs: f64) {
        let row = self.b.len();
        for &(col, val) in entries {
            if val != 0.0 {
                self.i.push(row);
                self.j.push(col);
                self.v.push(val);
            }
        }
        self.b.push(rhs);
    }
}

/// Assembles the fixed-tf LCvx SOCP of `problem` at final time `tf`.
///
/// `keep` selects catalogue entries (strategy order); `None` keeps all of them (the full
/// problem). Dynamics and boundary conditions are always included.
pub fn assemble(problem: &Problem, tf: f64, keep: Option<&[bool]>) -> Socp {
    let n = problem.n;
    let cat = Catalogue::new(n);
    let kept: Vec<bool> = match keep {
        Some(k) => {
            assert_eq!(k.len(), cat.len(), "keep mask must cover the catalogue");
            k.to_vec()
        }
        None => vec![true; cat.len()],
    };
    let has = |f: Family, k: usize| kept[cat.index(f, k)];

    let dt = tf / (n - 1) as f64;
    let disc = Discretisation::new(problem, dt);
    let times = problem.node_times(tf);
    let z0: Vec<f64> = times.iter().map(|&t| problem.z0(t)).collect();
    let r0 = Vector3::from(problem.theta.r0);
    let v0 = Vector3::from(problem.theta.v0);
    let r_s = r0.norm().max(1.0);
    let lay = VarLayout {
        n,
        r_s,
        v_s: v0.norm().max(r_s / tf).max(1.0),
        z_s: (problem.m_wet / problem.m_dry).ln(),
        a_s: problem.rho_max / problem.m_wet,
    };
    let (r_s, v_s, z_s, a_s) = (lay.r_s, lay.v_s, lay.z_s, lay.a_s);
    let state_scale = |i: usize| if i < 3 { r_s } else { v_s };
    let state_col = |k: usize, j: usize| if j < 3 { lay.r(k, j) } else { lay.v(k, j - 3) };

    // Zero cone: dynamics and boundary conditions.
    let mut eq = Rows::default();
    let mut entries: Vec<(usize, f64)> = Vec::with_capacity(10);
    for k in 0..n - 1 {
        for i in 0..6 {
            let si = state_scale(i);
            entries.clear();
            entries.push((state_col(k + 1, i), 1.0));
            for j in 0..6 {
                entries.push((state_col(k, j), -disc.ad[(i, j)] * state_scale(j) / si));
            }
            for l in 0..3 {
                entries.push((lay.u(k, l), -disc.bd[(i, l)] * a_s / si));
            }
            eq.push(&entries, disc.pd[i] / si);
        }
        eq.push(
            &[
                (lay.dz(k + 1), 1.0),
                (lay.dz(k), -1.0),
                (lay.xi(k), disc.alpha_dt * a_s / z_s),
            ],
            (z0[k] - z0[k + 1]) / z_s,
        );
    }
    for i in 0..3 {
        eq.push(&[(lay.r(0, i), 1.0)], r0[i] / r_s);
        eq.push(&[(lay.v(0, i), 1.0)], v0[i] / v_s);
        eq.push(&[(lay.r(n - 1, i), 1.0)], 0.0);
        eq.push(&[(lay.v(n - 1, i), 1.0)], 0.0);
    }
    eq.push(&[(lay.dz(0), 1.0)], (problem.m_wet.ln() - z0[0]) / z_s);

    // Nonnegative cone: A x <= b.
    let mut nn = Rows::default();
    for k in 0..n {
        if has(Family::Glideslope, k) {
            for h in &problem.glideslope_facets {
                nn.push(
                    &[(lay.r(k, 0), h.x), (lay.r(k, 1), h.y), (lay.r(k, 2), h.z)],
                    0.0,
                );
            }
        }
    }
    for (k, z0k) in z0.iter().enumerate().take(n - 1) {
        if has(Family::ThrustUpper, k) {
            let mu_max = problem.rho_max * (-z0k).exp();
            nn.push(&[(lay.xi(k), a_s / mu_max), (lay.dz(k), z_s)], 1.0);
        }
    }
    for k in 0..n {
        if has(Family::MassLower, k) {
            nn.push(&[(lay.dz(k), -1.0)], 0.0);
        }
    }
    for (k, &t) in times.iter().enumerate() {
        if has(Family::MassUpper, k) {
            nn.push(&[(lay.dz(k), 1.0)], (problem.z_upper(t) - z0[k]) / z_s);
        }
    }
    for k in 0..n - 1 {
        if has(Family::Pointing, k) {
            nn.push(
                &[(lay.xi(k), problem.cos_pointing), (lay.u(k, 2), -1.0)],
                0.0,
            );
        }
    }
    if has(Family::DryMass, n - 1) {
        nn.push(
            &[(lay.dz(n - 1), -1.0)],
            (z0[n - 1] - problem.m_dry.ln()) / z_s,
        );
    }

    // Second-order cones: s = b - A x in SOC.
    let mut soc = Rows::default();
    let mut soc_dims: Vec<usize> = Vec::new();
    for k in 0..n {
        if has(Family::Velocity, k) {
            soc.push(&[], problem.v_max / v_s);
            for i in 0..3 {
                soc.push(&[(lay.v(k, i), -1.0)], 0.0);
            }
            soc_dims.push(4);
        }
    }
    for (k, z0k) in z0.iter().enumerate().take(n - 1) {
        if has(Family::ThrustLower, k) {
            // mu_min (1 - dz + dz^2/2) <= xi  <=>  dz^2 <= 2 sigma with
            // sigma = xi / mu_min - 1 + dz  <=>  ||(dz, sigma - 1/2)|| <= sigma + 1/2.
            let c = a_s / (problem.rho_min * (-z0k).exp());
            let lin = [(lay.xi(k), -c), (lay.dz(k), -z_s)];
            soc.push(&lin, -0.5);
            soc.push(&[(lay.dz(k), -z_s)], 0.0);
            soc.push(&lin, -1.5);
            soc_dims.push(3);
        }
    }
    for k in 0..n - 1 {
        if has(Family::ThrustNorm, k) {
            soc.push(&[(lay.xi(k), -1.0)], 0.0);
            for i in 0..3 {
                soc.push(&[(lay.u(k, i), -1.0)], 0.0);
            }
            soc_dims.push(4);
        }
    }

    let (m_eq, m_nn) = (eq.b.len(), nn.b.len());
    let m = m_eq + m_nn + soc.b.len();
    let mut ii = eq.i;
    ii.extend(nn.i.iter().map(|r| r + m_eq));
    ii.extend(soc.i.iter().map(|r| r + m_eq + m_nn));
    let mut jj = eq.j;
    jj.extend(nn.j);
    jj.extend(soc.j);
    let mut vv = eq.v;
    vv.extend(nn.v);
    vv.extend(soc.v);
    let mut b = eq.b;
    b.extend(nn.b);
    b.extend(soc.b);

    let nv = lay.len();
    let a = CscMatrix::new_from_triplets(m, nv, ii, jj, vv);
    let mut cones = vec![SupportedConeT::ZeroConeT(m_eq)];
    if m_nn > 0 {
        cones.push(SupportedConeT::NonnegativeConeT(m_nn));
    }
    cones.extend(soc_dims.into_iter().map(SupportedConeT::SecondOrderConeT));

    // Objective: dt * sum xi, normalised to the mean xi in units of a_s.
    let mut q = vec![0.0; nv];
    for k in 0..n - 1 {
        q[lay.xi(k)] = 1.0 / (n - 1) as f64;
    }

    Socp {
        p: CscMatrix::zeros((nv, nv)),
        q,
        a,
        b,
        cones,
        layout: lay,
        tf,
        disc,
        z0,
        kept,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::problem::Theta;

    #[test]
    fn counted_sizes_match_assembly() {
        let cfg = Config::default();
        let p = Problem::new(&cfg, &Theta::nominal().validate(&cfg.limits).unwrap());
        let every_third: Vec<bool> = (0..p.catalogue().len()).map(|i| i % 3 == 0).collect();
        for keep in [None, Some(every_third.as_slice())] {
            let s = assemble(&p, 50.0, keep);
            let size = problem_size(p.n, keep);
            assert_eq!(s.rows(), size.rows);
            assert_eq!(s.cone_count(), size.cones);
            assert_eq!(s.a.m, size.rows);
            assert_eq!(s.a.n, s.layout.len());
        }
    }
}
