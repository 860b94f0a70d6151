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
//!
//! **Two formulations.** The full problem keeps positions and velocities as variables tied by
//! the dynamics rows: glideslope and speed constraints at every node then stay sparse. A
//! reduced T-PDG problem usually keeps no state constraint at all, and then the states are
//! pure bookkeeping: [`Formulation::Condensed`] eliminates them (r_k, v_k are affine in the
//! earlier u_j through the time-invariant transition, x_k = A^k x_0 + sum A^(k-1-j) (B u_j + p)),
//! leaving only log-mass, u and xi. That removes 6 (N - 1) + 6 equality rows and 6 N columns;
//! the terminal conditions and any kept state constraint become dense rows in u. The states
//! are rebuilt from u by the same recursion after the solve, so the trajectory satisfies the
//! discrete dynamics to rounding and the guard checks it against the full problem as always.

mod condense;
mod layout;
mod rows;

pub use condense::StateRecursion;
pub use layout::{CONDENSE_MAX_STATE_ENTRIES, Formulation, VarLayout};

use clarabel::algebra::CscMatrix;
use clarabel::solver::SupportedConeT;
use nalgebra::Vector3;

use self::condense::{Condenser, Sink, condensed_col};
use self::rows::{Rows, csc_from_row_ordered};
use crate::problem::{Catalogue, Discretisation, Family, Problem};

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
    /// How the states enter.
    pub formulation: Formulation,
    /// For a condensed problem, the recursion that rebuilds the eliminated states.
    pub states: Option<StateRecursion>,
    /// The thrust directions of [`assemble_with`]'s lossless rows (empty for the relaxation),
    /// so that a problem re-assembled at a nearby tf (the fuel slope's finite difference) has
    /// the same rows.
    pub lossless: Vec<NodeDirection>,
}

impl Socp {
    /// Number of decision variables Clarabel sees.
    pub fn columns(&self) -> usize {
        self.a.n
    }

    /// The decision vector in the full [`VarLayout`] (states rebuilt for a condensed
    /// problem), given Clarabel's `x`.
    pub fn full_x<'a>(&self, x: &'a [f64]) -> std::borrow::Cow<'a, [f64]> {
        let l = &self.layout;
        let Some(rec) = &self.states else {
            return std::borrow::Cow::Borrowed(x);
        };
        let n = l.n;
        let mut full = vec![0.0; l.len()];
        for k in 0..n {
            full[l.dz(k)] = x[condensed_col(n, l.dz(k))];
        }
        for k in 0..n - 1 {
            for i in 0..3 {
                full[l.u(k, i)] = x[condensed_col(n, l.u(k, i))];
            }
            full[l.xi(k)] = x[condensed_col(n, l.xi(k))];
        }
        let mut s = rec.x0;
        for k in 0..n {
            for i in 0..6 {
                full[7 * k + i] = s[i];
            }
            if k + 1 < n {
                let u = nalgebra::Vector3::new(full[l.u(k, 0)], full[l.u(k, 1)], full[l.u(k, 2)]);
                s = rec.a * s + rec.b * u + rec.p;
            }
        }
        std::borrow::Cow::Owned(full)
    }

    /// Where a free landing point's columns ([`landing_columns`]) sit in Clarabel's `x`: after
    /// every other column, in either formulation.
    pub fn landing_cols(&self, landing: Landing) -> std::ops::Range<usize> {
        let extra = landing_columns(&self.layout, landing).len();
        self.columns() - extra..self.columns()
    }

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

/// Size of the fixed-tf problem for N nodes with `keep` (all entries when `None`), in the
/// formulation [`assemble`] picks, counted from the catalogue without assembling anything
/// (sizes do not depend on tf or theta).
pub fn problem_size(n: usize, keep: Option<&[bool]>) -> ProblemSize {
    let eq = equality_rows(n, Formulation::for_keep(n, keep));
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

/// Equality rows for N nodes: sparse, 7 per interval (dynamics) and 13 boundary conditions;
/// condensed, the N - 1 log-mass dynamics rows, the initial log-mass and the 6 terminal
/// position and velocity conditions.
pub fn equality_rows(n: usize, formulation: Formulation) -> usize {
    match formulation {
        Formulation::Sparse => 7 * (n - 1) + 13,
        Formulation::Condensed => (n - 1) + 7,
    }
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

/// Assembles the fixed-tf LCvx SOCP of `problem` at final time `tf`.
///
/// `keep` selects catalogue entries (strategy order); `None` keeps all of them (the full
/// problem). Dynamics and boundary conditions are always included.
/// Uses [`Formulation::for_keep`]; [`assemble_as`] forces a formulation.
pub fn assemble(problem: &Problem, tf: f64, keep: Option<&[bool]>) -> Socp {
    assemble_as(problem, tf, keep, Formulation::for_keep(problem.n, keep))
}

/// [`assemble`] in the given formulation (both describe the same convex problem).
pub fn assemble_as(
    problem: &Problem,
    tf: f64,
    keep: Option<&[bool]>,
    formulation: Formulation,
) -> Socp {
    assemble_with(problem, tf, keep, formulation, &[])
}

/// A thrust direction imposed at one node by [`assemble_with`]: the node's index and a unit
/// vector (landing frame).
pub type NodeDirection = (usize, Vector3<f64>);

/// [`assemble_as`] plus, at each node `k` of `lossless`, the thrust lower bound written on the
/// thrust's component along the given unit direction `d_k` instead of on the slack `xi_k`:
/// `mu_min,k (1 - dz_k + dz_k^2 / 2) <= d_k . u_k`.
///
/// Why: where the LCvx relaxation is not lossless (|u_k| < xi_k), its trajectory thrusts below
/// rho_min and fails the full-problem check. `d_k . u_k <= |u_k| <= xi_k` makes the constraint
/// an inner convex approximation of the non-convex |u_k| >= rho_min e^(-z_k): every solution of
/// the restricted problem thrusts at least rho_min at those nodes, and minimising fuel then
/// drives xi_k down to |u_k| (lossless). It is one step of a successive convexification, so its
/// fuel is an upper bound on the discretised problem's optimum (the relaxation's fuel is the
/// lower bound). [`crate::solve::fixed::solve_fixed_tf_lossless`] iterates it.
pub fn assemble_with(
    problem: &Problem,
    tf: f64,
    keep: Option<&[bool]>,
    formulation: Formulation,
    lossless: &[NodeDirection],
) -> Socp {
    assemble_inner(problem, tf, keep, formulation, lossless, Landing::Target)
}

/// Where the trajectory may end: the problem's target, or a free point on its ground plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Landing {
    /// r(tf) = `problem.target` (every fuel-optimal solve).
    Target,
    /// r(tf) = L free on the plane z = target.z, the glideslope's apex at L, minimising
    /// |L - target| instead of fuel (minimum landing error, Blackmore et al. 2010), plus
    /// `divert.miss_fuel_weight` times the fuel term as a tie-break.
    Nearest,
    /// r(tf) = L free on that plane within this distance of the target, m, minimising fuel (the
    /// divert's trajectory to the closest safe landing).
    Within(f64),
}

/// Columns a free landing point adds after [`VarLayout::len`]: L_x, L_y (scaled by the position
/// scale), then for [`Landing::Nearest`] the miss distance s >= |L - target| (same scale).
pub fn landing_columns(layout: &VarLayout, landing: Landing) -> std::ops::Range<usize> {
    let extra = match landing {
        Landing::Target => 0,
        Landing::Within(_) => 2,
        Landing::Nearest => 3,
    };
    layout.len()..layout.len() + extra
}

/// The full fixed-tf problem at `tf` with a free landing point (sparse formulation, every
/// catalogue entry): see [`Landing`]. Its extra columns are [`landing_columns`].
pub fn assemble_landing(problem: &Problem, tf: f64, landing: Landing) -> Socp {
    assemble_inner(problem, tf, None, Formulation::Sparse, &[], landing)
}

/// [`assemble_landing`] keeping only the catalogue entries flagged in `keep`, in the
/// formulation [`Formulation::for_keep`] picks (condensed when few state constraints are kept):
/// a relaxation of the landing problem, as [`assemble`]'s reduced problems are of the fuel one.
/// Its extra columns are [`Socp::landing_cols`].
pub fn assemble_landing_kept(problem: &Problem, tf: f64, landing: Landing, keep: &[bool]) -> Socp {
    let formulation = Formulation::for_keep(problem.n, Some(keep));
    assemble_inner(problem, tf, Some(keep), formulation, &[], landing)
}

fn assemble_inner(
    problem: &Problem,
    tf: f64,
    keep: Option<&[bool]>,
    formulation: Formulation,
    lossless: &[NodeDirection],
    landing: Landing,
) -> Socp {
    let free = landing != Landing::Target;
    let n = problem.n;
    let cat = Catalogue::new(n);
    let kept: Vec<bool> = match keep {
        Some(k) => {
            assert_eq!(k.len(), cat.len(), "keep mask must cover the catalogue");
            k.to_vec()
        }
        None => vec![true; cat.len()],
    };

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
    let target = problem.target / r_s;
    let (lx, ly, miss) = (lay.len(), lay.len() + 1, lay.len() + 2);
    let state_scale = |i: usize| if i < 3 { r_s } else { v_s };
    let state_col = |k: usize, j: usize| if j < 3 { lay.r(k, j) } else { lay.v(k, j - 3) };
    let states = (formulation == Formulation::Condensed).then(|| {
        let mut rec = StateRecursion {
            a: nalgebra::Matrix6::zeros(),
            b: nalgebra::Matrix6x3::zeros(),
            p: nalgebra::Vector6::zeros(),
            x0: nalgebra::Vector6::zeros(),
        };
        for i in 0..6 {
            let si = state_scale(i);
            for j in 0..6 {
                rec.a[(i, j)] = disc.ad[(i, j)] * state_scale(j) / si;
            }
            for l in 0..3 {
                rec.b[(i, l)] = disc.bd[(i, l)] * a_s / si;
            }
            rec.p[i] = disc.pd[i] / si;
            rec.x0[i] = if i < 3 { r0[i] } else { v0[i - 3] } / si;
        }
        rec
    });
    let extra = landing_columns(&lay, landing).len();
    let mut condenser = states.as_ref().map(|rec| Condenser::new(n, rec, extra));
    let mut sink = Sink {
        condenser: condenser.as_mut(),
    };
    let condensed = states.is_some();

    // Zero cone: dynamics and boundary conditions.
    let mut eq = Rows::default();
    let mut entries: Vec<(usize, f64)> = Vec::with_capacity(10);
    for k in 0..n - 1 {
        // Condensed: the (r, v) dynamics hold by construction.
        for i in (0..6).filter(|_| !condensed) {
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
        sink.push(
            &mut eq,
            &[
                (lay.dz(k + 1), 1.0),
                (lay.dz(k), -1.0),
                (lay.xi(k), disc.alpha_dt * a_s / z_s),
            ],
            (z0[k] - z0[k + 1]) / z_s,
        );
    }
    for i in 0..3 {
        if !condensed {
            eq.push(&[(lay.r(0, i), 1.0)], r0[i] / r_s);
            eq.push(&[(lay.v(0, i), 1.0)], v0[i] / v_s);
        }
        if free && i < 2 {
            sink.push(&mut eq, &[(lay.r(n - 1, i), 1.0), (lx + i, -1.0)], 0.0);
        } else {
            sink.push(&mut eq, &[(lay.r(n - 1, i), 1.0)], target[i]);
        }
        sink.push(&mut eq, &[(lay.v(n - 1, i), 1.0)], 0.0);
    }
    sink.push(
        &mut eq,
        &[(lay.dz(0), 1.0)],
        (problem.m_wet.ln() - z0[0]) / z_s,
    );

    // Inequalities: every kept catalogue entry writes its rows through one exhaustive
    // `match`, so a family added to the catalogue does not compile until it is assembled.
    // Linear rows go to the nonnegative cone (A x <= b), the rest to second-order cones
    // (s = b - A x in SOC); both keep the catalogue's order.
    let mut nn = Rows::default();
    let mut soc = Rows::default();
    let mut soc_dims: Vec<usize> = Vec::new();
    // mu_min (1 - dz + dz^2/2) <= t  <=>  dz^2 <= 2 sigma with sigma = t / mu_min - 1 + dz
    // <=>  ||(dz, sigma - 1/2)|| <= sigma + 1/2, where t is xi_k (ThrustLower) or d . u_k
    // (the lossless rows); `t` lists t's columns and weights.
    let thrust_lower =
        |sink: &mut Sink, soc: &mut Rows, dims: &mut Vec<usize>, k: usize, t: &[(usize, f64)]| {
            let c = a_s / (problem.rho_min * (-z0[k]).exp());
            let mut lin: Vec<(usize, f64)> = t.iter().map(|&(col, w)| (col, -c * w)).collect();
            lin.push((lay.dz(k), -z_s));
            sink.push(soc, &lin, -0.5);
            sink.push(soc, &[(lay.dz(k), -z_s)], 0.0);
            sink.push(soc, &lin, -1.5);
            dims.push(3);
        };
    for family in Family::ORDER {
        for (_, k) in cat.family_entries(family).filter(|&(i, _)| kept[i]) {
            match family {
                Family::Velocity => {
                    sink.push(&mut soc, &[], problem.v_max / v_s);
                    for i in 0..3 {
                        sink.push(&mut soc, &[(lay.v(k, i), -1.0)], 0.0);
                    }
                    soc_dims.push(4);
                }
                // h . (r_k - apex) <= 0, the apex at the landing point.
                Family::Glideslope => {
                    for h in &problem.glideslope_facets {
                        let r = [(lay.r(k, 0), h.x), (lay.r(k, 1), h.y), (lay.r(k, 2), h.z)];
                        if free {
                            let apex = [(lx, -h.x), (ly, -h.y)];
                            let row: Vec<_> = r.into_iter().chain(apex).collect();
                            sink.push(&mut nn, &row, h.z * target.z);
                        } else {
                            sink.push(&mut nn, &r, h.dot(&target));
                        }
                    }
                }
                Family::ThrustLower => {
                    thrust_lower(&mut sink, &mut soc, &mut soc_dims, k, &[(lay.xi(k), 1.0)]);
                }
                Family::ThrustUpper => {
                    let mu_max = problem.rho_max * (-z0[k]).exp();
                    sink.push(&mut nn, &[(lay.xi(k), a_s / mu_max), (lay.dz(k), z_s)], 1.0);
                }
                Family::ThrustNorm => {
                    sink.push(&mut soc, &[(lay.xi(k), -1.0)], 0.0);
                    for i in 0..3 {
                        sink.push(&mut soc, &[(lay.u(k, i), -1.0)], 0.0);
                    }
                    soc_dims.push(4);
                }
                Family::MassLower => sink.push(&mut nn, &[(lay.dz(k), -1.0)], 0.0),
                Family::MassUpper => sink.push(
                    &mut nn,
                    &[(lay.dz(k), 1.0)],
                    (problem.z_upper(times[k]) - z0[k]) / z_s,
                ),
                Family::Pointing => sink.push(
                    &mut nn,
                    &[(lay.xi(k), problem.cos_pointing), (lay.u(k, 2), -1.0)],
                    0.0,
                ),
                Family::DryMass => sink.push(
                    &mut nn,
                    &[(lay.dz(k), -1.0)],
                    (z0[k] - problem.m_dry.ln()) / z_s,
                ),
            }
        }
    }
    for &(k, d) in lossless {
        assert!(k < n - 1, "lossless node {k} out of range");
        let t = [(lay.u(k, 0), d.x), (lay.u(k, 1), d.y), (lay.u(k, 2), d.z)];
        thrust_lower(&mut sink, &mut soc, &mut soc_dims, k, &t);
    }
    // |L - target| <= s (Nearest) or <= the given radius (Within), on the ground plane.
    match landing {
        Landing::Target => {}
        Landing::Nearest => {
            sink.push(&mut soc, &[(miss, -1.0)], 0.0);
            sink.push(&mut soc, &[(lx, -1.0)], -target.x);
            sink.push(&mut soc, &[(ly, -1.0)], -target.y);
            soc_dims.push(3);
        }
        Landing::Within(radius) => {
            sink.push(&mut soc, &[], radius / r_s);
            sink.push(&mut soc, &[(lx, -1.0)], -target.x);
            sink.push(&mut soc, &[(ly, -1.0)], -target.y);
            soc_dims.push(3);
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

    let nv = if condensed {
        n + 4 * (n - 1) + extra
    } else {
        landing_columns(&lay, landing).end
    };
    let a = csc_from_row_ordered(m, nv, ii, jj, vv);
    let mut cones = vec![SupportedConeT::ZeroConeT(m_eq)];
    if m_nn > 0 {
        cones.push(SupportedConeT::NonnegativeConeT(m_nn));
    }
    cones.extend(soc_dims.into_iter().map(SupportedConeT::SecondOrderConeT));

    // Objective: dt * sum xi, normalised to the mean xi in units of a_s.
    let mut q = vec![0.0; nv];
    let col = |full: usize| {
        if condensed {
            condensed_col(n, full)
        } else {
            full
        }
    };
    if landing == Landing::Nearest {
        q[col(miss)] = 1.0;
    }
    // The closest landing's tie-break: among trajectories equally close, the least fuel.
    let fuel_weight = if landing == Landing::Nearest {
        problem.config.divert.miss_fuel_weight
    } else {
        1.0
    };
    for k in (0..n - 1).filter(|_| fuel_weight > 0.0) {
        q[col(lay.xi(k))] = fuel_weight / (n - 1) as f64;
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
        formulation,
        states,
        lossless: lossless.to_vec(),
    }
}

#[cfg(test)]
mod tests;
