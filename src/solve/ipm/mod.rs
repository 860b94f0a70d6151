//! A primal-dual interior-point method for the landing problem's SOCPs that uses their stage
//! structure: one band factorisation of the Newton system per iteration (see the `kkt`
//! module) instead of a general sparse LDL'.
//!
//! Why: a reduced T-PDG solve with Clarabel costs about 15 iterations of about 0.2 ms on this
//! machine (`examples/structured_ipm.rs`), in the general machinery (KKT assembly over the
//! expanded cone blocks, sparse factorisation, cone bookkeeping) of a problem whose Newton
//! system is banded once ordered node by node. Issue 19 asks for the answer in about a
//! millisecond. Measured, a cold solve is a little faster than Clarabel's and one warm-started
//! from a nearby final time's solution about half as long (BENCHMARKS.md, "A structured
//! interior-point method", "A cheaper structured iteration"): both are bound by per-row work
//! more than by the factorisation, so the kernels here are written for the problem's sizes (a
//! band 6 wide, a border of 6 rows, most cones single rows).
//!
//! What it is not: a replacement for Clarabel. It runs the infeasible-start Mehrotra
//! predictor-corrector method of CVXOPT's `coneqp` (Vandenberghe 2010) with Nesterov-Todd
//! scaling, without a homogeneous embedding. An infeasible problem's duals grow along a ray,
//! and an iterate whose duals prove infeasibility ([`INFEASIBLE_RATIO`]) ends the solve as
//! [`IpmStatus::Infeasible`]; any other end short of a solution (the iteration limit, a stall)
//! makes the caller ([`crate::solve::fixed`]) hand the problem to Clarabel, whose verdict
//! stands. Every answer it gives is still checked against the full problem like any other.
//! The tests cross-check its optima and verdicts against Clarabel's on the reduced problems of
//! the shipped fixtures, and its certificate from its duals alone.

// Dense and banded linear algebra reads as the formulas do when it indexes.
#![allow(clippy::needless_range_loop)]

mod band;
mod cones;
mod kkt;
mod landing;
mod settings;
mod split;
mod start;

pub use landing::{solve_socp, solve_socp_from, stages_of};
pub use settings::IpmSettings;

use clarabel::algebra::CscMatrix;
use clarabel::solver::SupportedConeT;

use self::cones::{Cone, Scaling, jordan, jordan_solve, max_step};
use self::kkt::{Kkt, Work};
use self::split::{Rows, Split};

/// Iterative refinement rounds of the predictor's and of the corrector's Newton solves. The
/// predictor only sets the centring, so it needs none: without its round the same problems take
/// the same iterations, about 10 % sooner, with the same statuses but one (Solved to
/// AlmostSolved) of 297 (`examples/structured_ipm.rs`, BENCHMARKS.md "Warm starts"). Without the
/// corrector's round the iterates stall near the optimum (275 of those 297 stalled).
const AFFINE_REFINE: usize = 0;
const COMBINED_REFINE: usize = 1;

/// Residuals (relative) of an [`IpmStatus::AlmostSolved`] point.
pub const ALMOST_FEAS: f64 = 1e-7;
/// Relative duality gap of an [`IpmStatus::AlmostSolved`] point (fuel to a millionth).
pub const ALMOST_GAP_REL: f64 = 1e-6;

/// The largest `|A'y + G'z|_inf / -(b'y + h'z)` of an iterate that [`solve`] takes as a
/// certificate of primal infeasibility ([`IpmStatus::Infeasible`]).
///
/// Why it is one: for any feasible x (A x = b, h - G x in the cone) and any iterate's duals
/// (z strictly inside the dual cone), 0 <= z'(h - G x) = h'z + b'y - x'(A'y + G'z), so
/// -(b'y + h'z) <= |x|_1 |A'y + G'z|_inf: an iterate with a ratio r proves that every feasible
/// point has |x|_1 >= 1 / r. The assembled problems' unknowns are scaled to O(1), a few hundred
/// columns, and every point feasible for the full problem (of which a reduced one is a
/// relaxation) is bounded by its thrust, mass and boundary rows far below 1e6: at 1e-6 the
/// full problem has no feasible point at that final time, which is what a reduced verdict is
/// used for. On an infeasible problem the infeasible-start iterates' duals grow along such a ray:
/// on 142 infeasible flight reduced problems the ratio fell below 1e-6 within 8 to 18
/// iterations for 137 and at 34 for one (four end at the limit or a stall, and Clarabel
/// decides); on 128 feasible ones it stayed above 1 / |x*|_1, at least 0.02 (BENCHMARKS.md,
/// "The structured method's certificate"). It is the kind of certificate behind Clarabel's
/// `PrimalInfeasible`, found without its homogeneous embedding.
pub const INFEASIBLE_RATIO: f64 = 1e-6;

/// How [`solve`] ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IpmStatus {
    /// Converged to the tolerances.
    Solved,
    /// Stopped short (the Newton system lost accuracy) at a point within the reduced
    /// tolerances ([`ALMOST_FEAS`], [`ALMOST_GAP_REL`]); callers accept it only when the
    /// full-problem checker passes, as they do Clarabel's `AlmostSolved`.
    AlmostSolved,
    /// Primal infeasible: an iterate's duals are a certificate ([`INFEASIBLE_RATIO`]).
    Infeasible,
    /// The iteration limit was reached.
    MaxIterations,
    /// The step collapsed or the iterates left the cones (numerics or infeasibility).
    Stalled,
    /// The problem has no usable stage structure (too wide a band or border), or a cone this
    /// solver does not handle.
    Unstructured,
}

/// The answer of [`solve`].
#[derive(Debug, Clone)]
pub struct IpmSolution {
    /// How it ended; the vectors are meaningful only when [`IpmStatus::Solved`] or
    /// [`IpmStatus::AlmostSolved`].
    pub status: IpmStatus,
    /// Primal solution.
    pub x: Vec<f64>,
    /// Dual solution over every row (Clarabel's convention: `q + A' z = 0`).
    pub z: Vec<f64>,
    /// Primal slacks over every row (zero on equality rows).
    pub s: Vec<f64>,
    /// Iterations run.
    pub iterations: u32,
}

/// The problem in Clarabel's form, `min q'x s.t. A x + s = b, s in K`, with the stage of each
/// column (columns of one stage are coupled by local rows; see the `kkt` module). Stages
/// must be below the number of columns (else the problem is [`IpmStatus::Unstructured`]).
#[derive(Debug, Clone, Copy)]
pub struct ConeProgram<'a> {
    /// Constraint matrix.
    pub a: &'a CscMatrix<f64>,
    /// Right-hand side.
    pub b: &'a [f64],
    /// Linear cost.
    pub q: &'a [f64],
    /// Cones in row order (zero, nonnegative and second-order cones of dimension <= 4).
    pub cones: &'a [SupportedConeT<f64>],
    /// Stage of every column.
    pub stage: &'a [usize],
}

fn unstructured(n: usize, m: usize) -> IpmSolution {
    IpmSolution {
        status: IpmStatus::Unstructured,
        x: vec![0.0; n],
        z: vec![0.0; m],
        s: vec![0.0; m],
        iterations: 0,
    }
}

fn norm_inf(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |m, x| m.max(x.abs()))
}

/// Solves `prog` (see the module documentation for what a status other than `Solved` means).
pub fn solve(prog: &ConeProgram, settings: &IpmSettings) -> IpmSolution {
    solve_from(prog, settings, None, None)
}

/// Fraction by which a warm start's slacks and duals are pushed inside their cones (each
/// cone's smallest eigenvalue raised to at least this).
pub const WARM_SHIFT: f64 = 1e-2;

/// A caller's test of a primal point, asked once per solve at the first iterate within the
/// almost-solved tolerances ([`ALMOST_FEAS`], [`ALMOST_GAP_REL`]): `true` ends the solve
/// there as [`IpmStatus::AlmostSolved`]. The pipeline's test is the full-problem checker, so a
/// point it verifies is answered two iterations before the full tolerances would end the solve
/// (the fuel within a millionth of the optimum), and one it rejects costs one check.
pub type Accept<'a> = &'a mut dyn FnMut(&[f64]) -> bool;

/// [`solve`] starting from an earlier solution of a problem of the same shape (a nearby
/// final time), its slacks and duals pushed [`WARM_SHIFT`] inside the cones, instead of the
/// least-squares starting point (`warm`), and with the caller's [`Accept`] test of the first
/// almost-solved iterate (`accept`); either may be absent.
pub fn solve_from(
    prog: &ConeProgram,
    settings: &IpmSettings,
    warm: Option<&IpmSolution>,
    accept: Option<Accept<'_>>,
) -> IpmSolution {
    let (n, m) = (prog.a.n, prog.a.m);
    // Rows by kind; cones over the inequality rows.
    let (mut eq_rows, mut ineq_rows, mut cones) = (Vec::new(), Vec::new(), Vec::new());
    let mut row = 0;
    for c in prog.cones {
        match *c {
            SupportedConeT::ZeroConeT(k) => {
                eq_rows.extend(row..row + k);
                row += k;
            }
            SupportedConeT::NonnegativeConeT(k) => {
                for r in row..row + k {
                    cones.push(Cone {
                        start: ineq_rows.len(),
                        dim: 1,
                        soc: false,
                    });
                    ineq_rows.push(r);
                }
                row += k;
            }
            SupportedConeT::SecondOrderConeT(k) if (2..=cones::MAX_SOC).contains(&k) => {
                cones.push(Cone {
                    start: ineq_rows.len(),
                    dim: k,
                    soc: true,
                });
                ineq_rows.extend(row..row + k);
                row += k;
            }
            _ => return unstructured(n, m),
        }
    }
    if row != m
        || prog.stage.len() != n
        || prog.stage.iter().any(|&s| s >= n)
        || prog.q.len() != n
        || prog.b.len() != m
    {
        return unstructured(n, m);
    }
    let split = Split {
        rows: Rows::from_csc(prog.a),
        be: eq_rows.iter().map(|&r| prog.b[r]).collect(),
        h: ineq_rows.iter().map(|&r| prog.b[r]).collect(),
        eq_rows,
        ineq_rows,
        cones,
        q: prog.q,
    };
    let Some(mut kkt) = Kkt::new(&split, prog.stage) else {
        return unstructured(n, m);
    };
    let warm = warm.filter(|w| w.x.len() == n && w.z.len() == m && w.s.len() == m);
    Ipm::new(&split).run(&mut kkt, settings, warm, accept)
}

/// The iterates over the problem's split data.
struct Ipm<'a> {
    p: &'a Split<'a>,
    /// The leading cones that are nonnegative rays (one row each, cone i on row i): their
    /// arithmetic runs as flat loops, without the per-cone dispatch.
    rays: usize,
    x: Vec<f64>,
    y: Vec<f64>,
    z: Vec<f64>,
    s: Vec<f64>,
}

impl<'a> Ipm<'a> {
    fn new(p: &'a Split<'a>) -> Ipm<'a> {
        let (me, mi) = (p.eq_rows.len(), p.ineq_rows.len());
        let rays = p
            .cones
            .iter()
            .enumerate()
            .take_while(|(i, c)| !c.soc && c.start == *i)
            .count();
        Ipm {
            p,
            rays,
            x: vec![0.0; p.q.len()],
            y: vec![0.0; me],
            z: vec![0.0; mi],
            s: vec![0.0; mi],
        }
    }

    fn step_to_boundary(&self, s: &[f64], ds: &[f64], z: &[f64], dz: &[f64]) -> f64 {
        let mut a = 1.0f64;
        let nr = self.rays;
        for (((s, ds), z), dz) in s[..nr].iter().zip(&ds[..nr]).zip(&z[..nr]).zip(&dz[..nr]) {
            if *ds < 0.0 {
                a = a.min(-s / ds);
            }
            if *dz < 0.0 {
                a = a.min(-z / dz);
            }
        }
        for c in &self.p.cones[nr..] {
            let r = c.rows();
            a = max_step(c, &s[r.clone()], &ds[r.clone()], a);
            a = max_step(c, &z[r.clone()], &dz[r], a);
        }
        a
    }

    fn run(
        &mut self,
        kkt: &mut Kkt,
        st: &IpmSettings,
        warm: Option<&IpmSolution>,
        mut accept: Option<Accept<'_>>,
    ) -> IpmSolution {
        let p = self.p;
        let (cones, q, be, h) = (&p.cones, p.q, &p.be, &p.h);
        let (n, me, mi) = (self.x.len(), self.y.len(), self.z.len());
        let mut work = Work::new(n, me, mi);
        let mut w: Vec<Scaling> = vec![Scaling::identity(); cones.len()];
        let (mut dx, mut dy, mut dz) = (vec![0.0; n], vec![0.0; me], vec![0.0; mi]);
        match warm {
            Some(ws) => self.warm_start(ws),
            None => self.cold_start(kkt, &w, &mut work, &mut dx, &mut dy, &mut dz),
        }

        let degree = cones.len() as f64;
        let (nq, nb) = (norm_inf(q), norm_inf(be).max(norm_inf(h)));
        let (mut rx, mut ry, mut rz) = (vec![0.0; n], vec![0.0; me], vec![0.0; mi]);
        let (mut lambda, mut ds, mut dsa) = (vec![0.0; mi], vec![0.0; mi], vec![0.0; mi]);
        let mut rhs_x = vec![0.0; n];
        let (mut rhs_y, mut rhs_z) = (vec![0.0; me], vec![0.0; mi]);
        let mut t1 = vec![0.0; mi];
        let mut t2 = vec![0.0; mi];
        let nr = self.rays;
        let mut iter = 0;
        let mut last_almost: Option<IpmSolution> = None;
        loop {
            // A speculative solve no longer wanted stops here (its answer is thrown away).
            if crate::solve::reuse::called_off() {
                return self.stop(last_almost, IpmStatus::Stalled, iter);
            }
            // Residuals and the stopping test.
            rx.iter_mut().for_each(|r| *r = 0.0);
            p.add_times_t(1.0, &self.y, &self.z, &mut rx);
            rx.iter_mut().zip(q).for_each(|(r, q)| *r += q);
            p.times(&p.eq_rows, &self.x, &mut ry);
            ry.iter_mut().zip(be).for_each(|(r, b)| *r -= b);
            p.times(&p.ineq_rows, &self.x, &mut rz);
            for i in 0..mi {
                rz[i] += self.s[i] - h[i];
            }
            let pcost: f64 = q.iter().zip(&self.x).map(|(a, b)| a * b).sum();
            let dcost: f64 = -be.iter().zip(&self.y).map(|(a, b)| a * b).sum::<f64>()
                - h.iter().zip(&self.z).map(|(a, b)| a * b).sum::<f64>();
            let gap: f64 = self.s.iter().zip(&self.z).map(|(a, b)| a * b).sum();
            // A certificate of primal infeasibility: see [`INFEASIBLE_RATIO`]. The dual cost
            // -(b'y + h'z) is `dcost`, and A'y + G'z is the dual residual without q.
            if dcost > 0.0 {
                let farkas = rx
                    .iter()
                    .zip(q)
                    .fold(0.0f64, |m, (r, q)| m.max((r - q).abs()));
                if farkas <= INFEASIBLE_RATIO * dcost {
                    return self.answer(IpmStatus::Infeasible, iter);
                }
            }
            let pres = norm_inf(&ry).max(norm_inf(&rz)) / (1.0 + nb);
            let dres = norm_inf(&rx) / (1.0 + nq);
            let gap_ok = gap <= st.tol_gap_abs
                || (pcost - dcost).abs()
                    <= st.tol_gap_rel * pcost.abs().min(dcost.abs()).max(1e-12)
                || gap <= st.tol_gap_rel * pcost.abs().min(dcost.abs());
            if pres <= st.tol_feas && dres <= st.tol_feas && gap_ok && gap >= 0.0 {
                return self.answer(IpmStatus::Solved, iter);
            }
            let almost = pres <= ALMOST_FEAS
                && dres <= ALMOST_FEAS
                && gap >= 0.0
                && (pcost - dcost).abs() <= ALMOST_GAP_REL * pcost.abs().min(dcost.abs());
            // The last point within the almost-solved tolerances: what a stall or the
            // iteration limit answers when the iterates lost accuracy after it (the Newton
            // system's rounding near the optimum can push the residuals back up).
            if almost {
                // The caller's test, once: the first almost-solved iterate it accepts ends here.
                if let Some(test) = accept.take()
                    && test(&self.x)
                {
                    return self.answer(IpmStatus::AlmostSolved, iter);
                }
                last_almost = Some(self.answer(IpmStatus::AlmostSolved, iter));
            }
            if iter == st.max_iter {
                return self.stop(last_almost, IpmStatus::MaxIterations, iter);
            }
            let mu = gap / degree;
            // Scaling at the current point.
            for i in 0..nr {
                let (s, z) = (self.s[i], self.z[i]);
                if !(s > 0.0 && z > 0.0) {
                    return self.stop(last_almost, IpmStatus::Stalled, iter);
                }
                let eta = (s / z).sqrt();
                w[i].eta = eta;
                lambda[i] = eta * z;
            }
            for (ci, c) in cones.iter().enumerate().skip(nr) {
                let r = c.rows();
                let Some(sc) = Scaling::new(c, &self.s[r.clone()], &self.z[r.clone()]) else {
                    return self.stop(last_almost, IpmStatus::Stalled, iter);
                };
                w[ci] = sc;
                sc.apply(c, &self.z[r.clone()], &mut lambda[r], false);
            }
            kkt.factor(cones, &w);

            // Affine (predictor) step: d_s = -lambda o lambda, so W (lambda \ d_s) = -s.
            for i in 0..n {
                rhs_x[i] = -rx[i];
            }
            for i in 0..me {
                rhs_y[i] = -ry[i];
            }
            for i in 0..mi {
                rhs_z[i] = -rz[i] + self.s[i];
            }
            kkt.solve(
                p,
                &w,
                (&rhs_x, &rhs_y, &rhs_z),
                &mut dx,
                &mut dy,
                &mut dz,
                &mut work,
                AFFINE_REFINE,
            );
            // ds = -s - W^2 dz.
            for i in 0..nr {
                let e = w[i].eta;
                dsa[i] = -self.s[i] - e * e * dz[i];
            }
            for (ci, c) in cones.iter().enumerate().skip(nr) {
                let r = c.rows();
                w[ci].apply2(c, &dz[r.clone()], &mut dsa[r.clone()], false);
                for i in r {
                    dsa[i] = -self.s[i] - dsa[i];
                }
            }
            let alpha_aff = self.step_to_boundary(&self.s, &dsa, &self.z, &dz);
            let sigma = (1.0 - alpha_aff).powi(3);

            // Combined step: d_s = -lambda o lambda - (W^-1 ds_a) o (W dz_a) + sigma mu e,
            // with W^-1 ds_a = -lambda - W dz_a.
            for i in 0..nr {
                let (e, l) = (w[i].eta, lambda[i]);
                let wdz = e * dz[i];
                let dsv = -l * l - (-l - wdz) * wdz + sigma * mu;
                let u = dsv / l;
                t1[i] = u;
                rhs_z[i] = -(1.0 - sigma) * rz[i] - e * u;
            }
            for (ci, c) in cones.iter().enumerate().skip(nr) {
                let r = c.rows();
                // t1 = W dz_a; t2 = W^-1 ds_a.
                w[ci].apply(c, &dz[r.clone()], &mut t1[r.clone()], false);
                for i in r.clone() {
                    t2[i] = -lambda[i] - t1[i];
                }
                let mut ll = [0.0; cones::MAX_SOC];
                let mut cc = [0.0; cones::MAX_SOC];
                jordan(c, &lambda[r.clone()], &lambda[r.clone()], &mut ll[..c.dim]);
                jordan(c, &t2[r.clone()], &t1[r.clone()], &mut cc[..c.dim]);
                let mut dsv = [0.0; cones::MAX_SOC];
                for a in 0..c.dim {
                    dsv[a] = -ll[a] - cc[a];
                }
                dsv[0] += sigma * mu;
                // ds_scaled = lambda \ d_s, kept in t1 for the primal step.
                let mut u = [0.0; cones::MAX_SOC];
                jordan_solve(c, &lambda[r.clone()], &dsv[..c.dim], &mut u[..c.dim]);
                t1[r.clone()].copy_from_slice(&u[..c.dim]);
                // rhs_z = -(1 - sigma) r_z - W (lambda \ d_s).
                let mut wu = [0.0; cones::MAX_SOC];
                w[ci].apply(c, &u[..c.dim], &mut wu[..c.dim], false);
                for (a, i) in r.enumerate() {
                    rhs_z[i] = -(1.0 - sigma) * rz[i] - wu[a];
                }
            }
            for i in 0..n {
                rhs_x[i] = -(1.0 - sigma) * rx[i];
            }
            for i in 0..me {
                rhs_y[i] = -(1.0 - sigma) * ry[i];
            }
            kkt.solve(
                p,
                &w,
                (&rhs_x, &rhs_y, &rhs_z),
                &mut dx,
                &mut dy,
                &mut dz,
                &mut work,
                COMBINED_REFINE,
            );
            // ds = W (lambda \ d_s) - W^2 dz.
            for i in 0..nr {
                let e = w[i].eta;
                ds[i] = e * t1[i] - e * e * dz[i];
            }
            for (ci, c) in cones.iter().enumerate().skip(nr) {
                let r = c.rows();
                let mut a1 = [0.0; cones::MAX_SOC];
                let mut a2 = [0.0; cones::MAX_SOC];
                w[ci].apply(c, &t1[r.clone()], &mut a1[..c.dim], false);
                w[ci].apply2(c, &dz[r.clone()], &mut a2[..c.dim], false);
                for (a, i) in r.enumerate() {
                    ds[i] = a1[a] - a2[a];
                }
            }
            let alpha = (0.99 * self.step_to_boundary(&self.s, &ds, &self.z, &dz)).min(1.0);
            let finite = dx
                .iter()
                .chain(&dy)
                .chain(&dz)
                .chain(&ds)
                .all(|v| v.is_finite());
            if !alpha.is_finite() || alpha <= 1e-10 || !finite {
                return self.stop(last_almost, IpmStatus::Stalled, iter);
            }
            for i in 0..n {
                self.x[i] += alpha * dx[i];
            }
            for i in 0..me {
                self.y[i] += alpha * dy[i];
            }
            for i in 0..mi {
                self.s[i] += alpha * ds[i];
                self.z[i] += alpha * dz[i];
            }
            iter += 1;
        }
    }

    /// The answer of a solve that cannot go on (`status`: a stall or the iteration limit): the
    /// last almost-solved point when there was one, else the current point.
    fn stop(&self, last_almost: Option<IpmSolution>, status: IpmStatus, iter: u32) -> IpmSolution {
        last_almost.unwrap_or_else(|| self.answer(status, iter))
    }

    fn answer(&self, status: IpmStatus, iterations: u32) -> IpmSolution {
        let p = self.p;
        let m = p.eq_rows.len() + p.ineq_rows.len();
        let mut z = vec![0.0; m];
        for (&r, &v) in p.eq_rows.iter().zip(&self.y) {
            z[r] = v;
        }
        let mut s = vec![0.0; m];
        for ((&r, &v), &sv) in p.ineq_rows.iter().zip(&self.z).zip(&self.s) {
            z[r] = v;
            s[r] = sv;
        }
        IpmSolution {
            status,
            x: self.x.clone(),
            z,
            s,
            iterations,
        }
    }
}

#[cfg(test)]
mod tests;
