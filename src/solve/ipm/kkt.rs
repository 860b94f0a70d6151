//! The Newton (KKT) system of the interior-point method, solved through the problem's stage
//! structure.
//!
//! The system for a step `(dx, dy, dz)` is
//!
//! ```text
//! [ 0    Ae'  G'   ] [dx]   [rx]
//! [ Ae   0    0    ] [dy] = [ry]
//! [ G    0   -W^2  ] [dz]   [rz]
//! ```
//!
//! (`Ae` the equality rows, `G` the cone rows, `W` the cones' scaling). Every cone whose rows
//! touch one stage's columns only is eliminated (`dz = W^-2 (G dx - rz)`), which adds
//! `G' W^-2 G` inside that stage's diagonal block; the equality rows that link a stage to the
//! next stay as multipliers between the two stages. Ordered stage by stage, that part is a
//! band matrix ([`Band`]). Rows that reach further (the condensed problem's terminal
//! conditions, a kept glideslope or speed constraint) form a border of a few rows, solved by a
//! dense Schur complement: `[K C'; C -Q]` with `Q = W^2` (cones) or `delta` (equalities).
//! Iterative refinement against the unregularised system removes the regularisation error.

use super::band::{Band, by_width, cholesky, cholesky_solve};
use super::cones::{Cone, MAX_SOC, Scaling};
use super::split::Split;

/// Static regularisation of the primal diagonal and of the equality multipliers.
const REG: f64 = 1e-8;
/// The residual (relative to the right-hand side) below which refinement stops.
const REFINE_TOL: f64 = 1e-11;

/// Where the solver keeps each block of the system.
#[derive(Debug, Clone)]
pub(super) struct Kkt {
    /// Columns.
    n: usize,
    /// Band position of each column.
    pos_col: Vec<usize>,
    /// Band position of each local equality, or `usize::MAX` when it is in the border.
    pos_eq: Vec<usize>,
    /// Cones eliminated into the band.
    local: Vec<usize>,
    /// Border units: an equality (index) or a cone (index), with the border offset.
    border_eq: Vec<(usize, usize)>,
    border_cone: Vec<(usize, usize)>,
    /// Border rows (sparse over band positions).
    border_rows: Vec<Vec<(usize, f64)>>,
    /// The band, its factor, and the border's Schur complement.
    band: Band,
    /// The band's constant part (regularisation, equality rows), set before each factorisation.
    base: Vec<f64>,
    /// The eliminated cones' contributions `G' W^-2 G`: stored entry, entry of [`Kkt::m`]
    /// (local cone li's `W^-2` entry (a, b) at `li * 16 + a * 4 + b`), coefficient; merged per
    /// pair.
    h_terms: Vec<(usize, usize, f64)>,
    /// Scratch: each local cone's `W^-2`, flat (see `h_terms`).
    m: Vec<f64>,
    /// Each local cone's rows in band positions: entries `(row within the cone, band
    /// position, value)`, cone `li`'s at `g_ptr[li]..g_ptr[li + 1]` (the Newton solves'
    /// `G' W^-2 r` and `G dx` without a column-to-position lookup).
    g_local: Vec<(usize, usize, f64)>,
    g_ptr: Vec<usize>,
    /// `Y = K^-1 C'`, row-major over band positions (`y[p * dp + r]`, columns `d..dp` zero).
    y: Vec<f64>,
    /// `Y`'s row stride: the border's size rounded up to a multiple of 8 (each width up to
    /// [`MAX_BORDER`] has fixed-width kernels, `by_width`: [`Band::solve_many`], `add_rows`,
    /// `sub_products`, whose loops over the columns the compiler turns into vector
    /// operations).
    dp: usize,
    s: Vec<f64>,
    /// Scratch.
    fb: Vec<f64>,
    g: Vec<f64>,
}

/// Largest half-bandwidth and border the structured solver accepts (beyond them a general
/// sparse factorisation is the better tool).
const MAX_BW: usize = 48;
pub(super) const MAX_BORDER: usize = 64;
// The border's widths are rounded up to multiples of 8, each with its own kernels up to 64
// (`by_width`).
const _: () = assert!(MAX_BORDER % 8 == 0 && MAX_BORDER <= 64);

impl Kkt {
    /// Classifies rows and cones by the stages their columns belong to and lays out the band;
    /// `None` when the band or the border exceeds [`MAX_BW`] or [`MAX_BORDER`].
    pub fn new(split: &Split, stage: &[usize]) -> Option<Kkt> {
        let Split {
            rows,
            eq_rows,
            ineq_rows,
            cones,
            ..
        } = split;
        let n = stage.len();
        let stages = stage.iter().copied().max().map_or(0, |s| s + 1);
        let span = |r: usize| -> Option<(usize, usize)> {
            rows.row(r).fold(None, |acc, (c, _)| {
                let s = stage[c];
                Some(acc.map_or((s, s), |(lo, hi): (usize, usize)| (lo.min(s), hi.max(s))))
            })
        };
        // Equalities: local when they join at most two consecutive stages (owned by the first).
        let mut eq_owner = vec![usize::MAX; eq_rows.len()];
        for (e, &r) in eq_rows.iter().enumerate() {
            if let Some((lo, hi)) = span(r)
                && hi - lo <= 1
            {
                eq_owner[e] = lo;
            }
        }
        // Cones: local when every row's columns lie in one stage.
        let mut cone_stage = vec![usize::MAX; cones.len()];
        for (ci, cone) in cones.iter().enumerate() {
            let mut lohi: Option<(usize, usize)> = None;
            for i in cone.rows() {
                if let Some((lo, hi)) = span(ineq_rows[i]) {
                    lohi = Some(lohi.map_or((lo, hi), |(a, b)| (a.min(lo), b.max(hi))));
                }
            }
            if let Some((lo, hi)) = lohi
                && lo == hi
            {
                cone_stage[ci] = lo;
            }
        }
        // Band order: each stage's columns, then the equalities it owns.
        let mut by_stage: Vec<Vec<usize>> = vec![Vec::new(); stages];
        for (c, &s) in stage.iter().enumerate() {
            by_stage[s].push(c);
        }
        let mut owned: Vec<Vec<usize>> = vec![Vec::new(); stages];
        for (e, &s) in eq_owner.iter().enumerate() {
            if s != usize::MAX {
                owned[s].push(e);
            }
        }
        let (mut pos_col, mut pos_eq) = (vec![0; n], vec![usize::MAX; eq_rows.len()]);
        let mut sign = Vec::with_capacity(n + eq_rows.len());
        for s in 0..stages {
            for &c in &by_stage[s] {
                pos_col[c] = sign.len();
                sign.push(1.0);
            }
            for &e in &owned[s] {
                pos_eq[e] = sign.len();
                sign.push(-1.0);
            }
        }
        // Half-bandwidth over every entry the band will hold.
        let mut bw = 0usize;
        for (e, &r) in eq_rows.iter().enumerate() {
            if pos_eq[e] != usize::MAX {
                for (c, _) in rows.row(r) {
                    bw = bw.max(pos_eq[e].abs_diff(pos_col[c]));
                }
            }
        }
        let local: Vec<usize> = (0..cones.len())
            .filter(|&ci| cone_stage[ci] != usize::MAX)
            .collect();
        for &ci in &local {
            let (mut lo, mut hi) = (usize::MAX, 0);
            for i in cones[ci].rows() {
                for (c, _) in rows.row(ineq_rows[i]) {
                    lo = lo.min(pos_col[c]);
                    hi = hi.max(pos_col[c]);
                }
            }
            if hi >= lo {
                bw = bw.max(hi - lo);
            }
        }
        if bw > MAX_BW {
            return None;
        }
        // The border: far-reaching equalities, then far-reaching cones.
        let mut border_rows = Vec::new();
        let mut border_eq = Vec::new();
        for (e, &r) in eq_rows.iter().enumerate() {
            if pos_eq[e] == usize::MAX {
                border_eq.push((e, border_rows.len()));
                border_rows.push(rows.row(r).map(|(c, v)| (pos_col[c], v)).collect());
            }
        }
        let mut border_cone = Vec::new();
        for (ci, cone) in cones.iter().enumerate() {
            if cone_stage[ci] == usize::MAX {
                border_cone.push((ci, border_rows.len()));
                for i in cone.rows() {
                    border_rows.push(
                        rows.row(ineq_rows[i])
                            .map(|(c, v)| (pos_col[c], v))
                            .collect(),
                    );
                }
            }
        }
        let d = border_rows.len();
        if d > MAX_BORDER {
            return None;
        }
        let nb = sign.len();
        // At most MAX_BORDER (a multiple of 8), so every width has its fixed-width kernels.
        let dp = d.max(1).div_ceil(8) * 8;
        let mut band = Band::new(sign, bw);
        for c in 0..n {
            band.add(pos_col[c], pos_col[c], REG);
        }
        for (e, &p) in pos_eq.iter().enumerate() {
            if p != usize::MAX {
                band.add(p, p, -REG);
                for (c, v) in rows.row(eq_rows[e]) {
                    band.add(p, pos_col[c], v);
                }
            }
        }
        let base = band.entries().to_vec();
        // H += sum over ordered row pairs (a, b) of M_ab g_a g_b'; each mirrored pair of
        // entries lands on one stored (lower) entry, so only pi >= pj is recorded.
        // Collected, then merged per (stored entry, W^-2 entry): a stable sort keeps each
        // pair's products in the order they were generated.
        let mut terms: Vec<((usize, usize), f64)> = Vec::new();
        for (li, &ci) in local.iter().enumerate() {
            let cone = &cones[ci];
            for (a, i) in cone.rows().enumerate() {
                for (b, j) in cone.rows().enumerate() {
                    for (ci_, vi) in rows.row(ineq_rows[i]) {
                        for (cj, vj) in rows.row(ineq_rows[j]) {
                            let (pi, pj) = (pos_col[ci_], pos_col[cj]);
                            if pi >= pj {
                                let mi = li * MAX_SOC * MAX_SOC + a * MAX_SOC + b;
                                terms.push(((band.index(pi, pj), mi), vi * vj));
                            }
                        }
                    }
                }
            }
        }
        terms.sort_by_key(|&(key, _)| key);
        let mut h_terms: Vec<(usize, usize, f64)> = Vec::with_capacity(terms.len());
        for ((p, mi), v) in terms {
            match h_terms.last_mut() {
                Some(last) if (last.0, last.1) == (p, mi) => last.2 += v,
                _ => h_terms.push((p, mi, v)),
            }
        }
        let m = vec![0.0; local.len() * MAX_SOC * MAX_SOC];
        let (mut g_local, mut g_ptr) = (Vec::new(), vec![0]);
        for &ci in &local {
            for (a, i) in cones[ci].rows().enumerate() {
                g_local.extend(rows.row(ineq_rows[i]).map(|(c, v)| (a, pos_col[c], v)));
            }
            g_ptr.push(g_local.len());
        }
        Some(Kkt {
            n,
            pos_col,
            pos_eq,
            local,
            border_eq,
            border_cone,
            border_rows,
            band,
            base,
            h_terms,
            m,
            g_local,
            g_ptr,
            y: vec![0.0; nb * dp],
            dp,
            s: vec![0.0; d * d],
            fb: vec![0.0; nb],
            g: vec![0.0; d],
        })
    }

    /// Forms and factorises the system at the cones' current scalings (`w`, one per cone).
    pub fn factor(&mut self, cones: &[Cone], w: &[Scaling]) {
        for (li, &ci) in self.local.iter().enumerate() {
            let sq = w[ci].square(&cones[ci], true);
            let block = &mut self.m[li * MAX_SOC * MAX_SOC..(li + 1) * MAX_SOC * MAX_SOC];
            for (a, row) in sq.iter().enumerate() {
                block[a * MAX_SOC..(a + 1) * MAX_SOC].copy_from_slice(row);
            }
        }
        let band = &mut self.band;
        band.set_entries(&self.base);
        for &(p, mi, v) in &self.h_terms {
            band.add_at(p, v * self.m[mi]);
        }
        band.factor();
        // The border's Schur complement S = Q + C K^-1 C'.
        let d = self.border_rows.len();
        if d == 0 {
            return;
        }
        // Y = K^-1 C', row-major (y[p * dp + r]): all border rows in one solve.
        let dp = self.dp;
        self.y.iter_mut().for_each(|v| *v = 0.0);
        for r in 0..d {
            for &(p, v) in &self.border_rows[r] {
                self.y[p * dp + r] += v;
            }
        }
        band.solve_many(&mut self.y, dp);
        self.s.iter_mut().for_each(|v| *v = 0.0);
        for &(_, off) in &self.border_eq {
            self.s[off * d + off] = REG;
        }
        for &(ci, off) in &self.border_cone {
            let cone = &cones[ci];
            let m = w[ci].square(cone, false);
            for a in 0..cone.dim {
                for b in 0..cone.dim {
                    self.s[(off + a) * d + off + b] = m[a][b];
                }
            }
        }
        for r in 0..d {
            let srow = &mut self.s[r * d..(r + 1) * d];
            let row = &self.border_rows[r];
            by_width!(dp, K => add_rows::<K>(row, &self.y, srow), _ => {
                for &(p, v) in row {
                    let y = &self.y[p * dp..p * dp + d];
                    for (sv, yv) in srow.iter_mut().zip(y) {
                        *sv += v * yv;
                    }
                }
            });
        }
        cholesky(&mut self.s, d);
    }

    /// One solve with the regularised factors (no refinement).
    #[allow(clippy::too_many_arguments)]
    fn solve_once(
        &mut self,
        split: &Split,
        w: &[Scaling],
        (rx, ry, rz): (&[f64], &[f64], &[f64]),
        dx: &mut [f64],
        dy: &mut [f64],
        dz: &mut [f64],
    ) {
        let cones = &split.cones;
        let d = self.border_rows.len();
        let fb = &mut self.fb;
        for c in 0..self.n {
            fb[self.pos_col[c]] = rx[c];
        }
        for (e, &p) in self.pos_eq.iter().enumerate() {
            if p != usize::MAX {
                fb[p] = ry[e];
            }
        }
        let mut t = [0.0; MAX_SOC];
        for (li, &ci) in self.local.iter().enumerate() {
            let cone = &cones[ci];
            if cone.dim == 1 {
                // A ray's W^-2 is the scalar factor() stored.
                t[0] = self.m[li * MAX_SOC * MAX_SOC] * rz[cone.start];
            } else {
                w[ci].apply2(cone, &rz[cone.rows()], &mut t[..cone.dim], true);
            }
            for &(a, p, v) in &self.g_local[self.g_ptr[li]..self.g_ptr[li + 1]] {
                fb[p] += v * t[a];
            }
        }
        self.band.solve(fb);
        if d > 0 {
            let g = &mut self.g;
            for &(e, off) in &self.border_eq {
                g[off] = ry[e];
            }
            for &(ci, off) in &self.border_cone {
                for (a, i) in cones[ci].rows().enumerate() {
                    g[off + a] = rz[i];
                }
            }
            // w = S^-1 (C u1 - g); u = u1 - Y w.
            for r in 0..d {
                let cu: f64 = self.border_rows[r].iter().map(|&(p, v)| v * fb[p]).sum();
                g[r] = cu - g[r];
            }
            cholesky_solve(&self.s, d, g);
            let dp = self.dp;
            by_width!(dp, K => sub_products::<K>(&self.y, g, fb), _ => {
                for (p, u) in fb.iter_mut().enumerate() {
                    let y = &self.y[p * dp..p * dp + d];
                    *u -= y.iter().zip(g.iter()).map(|(a, b)| a * b).sum::<f64>();
                }
            });
            for &(e, off) in &self.border_eq {
                dy[e] = g[off];
            }
            for &(ci, off) in &self.border_cone {
                for (a, i) in cones[ci].rows().enumerate() {
                    dz[i] = g[off + a];
                }
            }
        }
        for c in 0..self.n {
            dx[c] = fb[self.pos_col[c]];
        }
        for (e, &p) in self.pos_eq.iter().enumerate() {
            if p != usize::MAX {
                dy[e] = fb[p];
            }
        }
        // The eliminated cones: dz = W^-2 (G dx - rz).
        let mut gx = [0.0; MAX_SOC];
        for (li, &ci) in self.local.iter().enumerate() {
            let cone = &cones[ci];
            gx[..cone.dim]
                .iter_mut()
                .zip(&rz[cone.rows()])
                .for_each(|(g, r)| *g = -r);
            for &(a, p, v) in &self.g_local[self.g_ptr[li]..self.g_ptr[li + 1]] {
                gx[a] += v * fb[p];
            }
            if cone.dim == 1 {
                dz[cone.start] = self.m[li * MAX_SOC * MAX_SOC] * gx[0];
            } else {
                w[ci].apply2(cone, &gx[..cone.dim], &mut dz[cone.rows()], true);
            }
        }
    }

    /// Solves the system for right-hand side `r = (rx, ry, rz)`, refining against the
    /// unregularised matrix at most `rounds` times; `work` is scratch of 2 (n + rows) entries.
    #[allow(clippy::too_many_arguments)]
    pub fn solve(
        &mut self,
        split: &Split,
        w: &[Scaling],
        r: (&[f64], &[f64], &[f64]),
        dx: &mut [f64],
        dy: &mut [f64],
        dz: &mut [f64],
        work: &mut Work,
        rounds: usize,
    ) {
        self.solve_once(split, w, r, dx, dy, dz);
        let (rx, ry, rz) = r;
        let scale = 1.0
            + rx.iter()
                .chain(ry)
                .chain(rz)
                .fold(0.0f64, |m, v| m.max(v.abs()));
        for _ in 0..rounds {
            // Residual of the true system at (dx, dy, dz).
            let (ex, ey, ez) = (&mut work.ex, &mut work.ey, &mut work.ez);
            ex.copy_from_slice(rx);
            split.add_times_t(-1.0, dy, dz, ex);
            split.times(&split.eq_rows, dx, ey);
            ey.iter_mut().zip(ry).for_each(|(e, r)| *e = r - *e);
            split.times(&split.ineq_rows, dx, ez);
            let mut t = [0.0; MAX_SOC];
            for (ci, cone) in split.cones.iter().enumerate() {
                w[ci].apply2(cone, &dz[cone.rows()], &mut t[..cone.dim], false);
                for (a, i) in cone.rows().enumerate() {
                    ez[i] = rz[i] - (ez[i] - t[a]);
                }
            }
            let err = ex
                .iter()
                .chain(ey.iter())
                .chain(ez.iter())
                .fold(0.0f64, |m, v| m.max(v.abs()));
            if err <= REFINE_TOL * scale {
                break;
            }
            let (cx, cy, cz) = (&mut work.cx, &mut work.cy, &mut work.cz);
            self.solve_once(split, w, (ex, ey, ez), cx, cy, cz);
            dx.iter_mut().zip(cx.iter()).for_each(|(a, b)| *a += b);
            dy.iter_mut().zip(cy.iter()).for_each(|(a, b)| *a += b);
            dz.iter_mut().zip(cz.iter()).for_each(|(a, b)| *a += b);
        }
    }
}

/// `out += sum over (p, v) of v Y[p]` for one border row, `Y` padded to `K` columns (the
/// Schur complement's row; `out` holds its first `out.len()` columns).
pub(super) fn add_rows<const K: usize>(row: &[(usize, f64)], y: &[f64], out: &mut [f64]) {
    let mut acc = [0.0; K];
    for &(p, v) in row {
        let yp: &[f64; K] = y[p * K..(p + 1) * K].try_into().expect("K columns");
        for c in 0..K {
            acc[c] += v * yp[c];
        }
    }
    for (o, a) in out.iter_mut().zip(acc) {
        *o += a;
    }
}

/// `u[p] -= Y[p] . g` for every band position, `Y` padded to `K` columns (zero beyond `g`).
pub(super) fn sub_products<const K: usize>(y: &[f64], g: &[f64], u: &mut [f64]) {
    let mut gk = [0.0; K];
    gk[..g.len()].copy_from_slice(g);
    for (p, u) in u.iter_mut().enumerate() {
        let yp: &[f64; K] = y[p * K..(p + 1) * K].try_into().expect("K columns");
        let mut dot = [0.0; K];
        for c in 0..K {
            dot[c] = yp[c] * gk[c];
        }
        *u -= dot.iter().sum::<f64>();
    }
}

/// Scratch vectors of the refinement.
#[derive(Debug, Clone)]
pub(super) struct Work {
    ex: Vec<f64>,
    ey: Vec<f64>,
    ez: Vec<f64>,
    cx: Vec<f64>,
    cy: Vec<f64>,
    cz: Vec<f64>,
}

impl Work {
    /// Scratch for `n` columns, `me` equalities and `mi` cone rows.
    pub fn new(n: usize, me: usize, mi: usize) -> Work {
        Work {
            ex: vec![0.0; n],
            ey: vec![0.0; me],
            ez: vec![0.0; mi],
            cx: vec![0.0; n],
            cy: vec![0.0; me],
            cz: vec![0.0; mi],
        }
    }
}
