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

use super::band::{Band, cholesky, cholesky_solve};
use super::cones::{Cone, MAX_SOC, Scaling};

/// Static regularisation of the primal diagonal and of the equality multipliers.
const REG: f64 = 1e-8;
/// The residual (relative to the right-hand side) below which refinement stops.
const REFINE_TOL: f64 = 1e-11;

/// The constraint rows in row-major form and what the solver needs of them.
#[derive(Debug, Clone)]
pub(super) struct Rows {
    /// Row pointers into `col`/`val`.
    pub ptr: Vec<usize>,
    /// Column of each entry.
    pub col: Vec<usize>,
    /// Value of each entry.
    pub val: Vec<f64>,
}

impl Rows {
    /// Row-major copy of `a`.
    pub fn from_csc(a: &clarabel::algebra::CscMatrix<f64>) -> Rows {
        let mut count = vec![0usize; a.m + 1];
        for &r in &a.rowval {
            count[r + 1] += 1;
        }
        for r in 0..a.m {
            count[r + 1] += count[r];
        }
        let mut next = count.clone();
        let nnz = a.rowval.len();
        let (mut col, mut val) = (vec![0; nnz], vec![0.0; nnz]);
        for j in 0..a.n {
            for p in a.colptr[j]..a.colptr[j + 1] {
                let r = a.rowval[p];
                col[next[r]] = j;
                val[next[r]] = a.nzval[p];
                next[r] += 1;
            }
        }
        Rows {
            ptr: count,
            col,
            val,
        }
    }

    /// The entries of row `r`.
    #[inline]
    pub fn row(&self, r: usize) -> impl Iterator<Item = (usize, f64)> + '_ {
        (self.ptr[r]..self.ptr[r + 1]).map(|p| (self.col[p], self.val[p]))
    }
}

/// The problem's fixed data in the solver's split form, shared by the iteration and the
/// Newton system: the rows, which of them are equalities and which belong to cones.
#[derive(Debug, Clone)]
pub(super) struct Split<'a> {
    /// Constraint rows.
    pub rows: Rows,
    /// Global row of each equality.
    pub eq_rows: Vec<usize>,
    /// Global row of each cone row (the inequality block, in cone order).
    pub ineq_rows: Vec<usize>,
    /// Cones over the inequality block.
    pub cones: Vec<Cone>,
    /// Linear cost.
    pub q: &'a [f64],
    /// Right-hand side of the equalities.
    pub be: Vec<f64>,
    /// Right-hand side of the cone rows.
    pub h: Vec<f64>,
}

impl Split<'_> {
    /// `out = A_which x` for the given global rows.
    pub fn times(&self, which: &[usize], x: &[f64], out: &mut [f64]) {
        for (o, &r) in out.iter_mut().zip(which) {
            *o = self.rows.row(r).map(|(c, v)| v * x[c]).sum();
        }
    }

    /// `out += sign (Ae' y + G' z)`.
    pub fn add_times_t(&self, sign: f64, y: &[f64], z: &[f64], out: &mut [f64]) {
        for (&r, &yv) in self.eq_rows.iter().zip(y) {
            for (c, v) in self.rows.row(r) {
                out[c] += sign * v * yv;
            }
        }
        for (&r, &zv) in self.ineq_rows.iter().zip(z) {
            for (c, v) in self.rows.row(r) {
                out[c] += sign * v * zv;
            }
        }
    }
}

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
    /// The eliminated cones' contributions `G' W^-2 G`: stored entry, cone (index into
    /// `local`), entry of that cone's `W^-2` (a * 4 + b), coefficient; merged per triple.
    h_terms: Vec<(usize, usize, usize, f64)>,
    /// Scratch: each local cone's `W^-2`.
    m: Vec<[[f64; MAX_SOC]; MAX_SOC]>,
    /// `Y = K^-1 C'`, row-major over band positions (`y[p * d + r]`).
    y: Vec<f64>,
    s: Vec<f64>,
    /// Scratch.
    fb: Vec<f64>,
    g: Vec<f64>,
}

/// Largest half-bandwidth and border the structured solver accepts (beyond them a general
/// sparse factorisation is the better tool).
const MAX_BW: usize = 48;
const MAX_BORDER: usize = 64;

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
        let mut terms = std::collections::BTreeMap::new();
        for (li, &ci) in local.iter().enumerate() {
            let cone = &cones[ci];
            for (a, i) in cone.rows().enumerate() {
                for (b, j) in cone.rows().enumerate() {
                    for (ci_, vi) in rows.row(ineq_rows[i]) {
                        for (cj, vj) in rows.row(ineq_rows[j]) {
                            let (pi, pj) = (pos_col[ci_], pos_col[cj]);
                            if pi >= pj {
                                *terms
                                    .entry((band.index(pi, pj), li, a * MAX_SOC + b))
                                    .or_insert(0.0) += vi * vj;
                            }
                        }
                    }
                }
            }
        }
        let h_terms = terms
            .into_iter()
            .map(|((p, l, ab), v)| (p, l, ab, v))
            .collect();
        let m = vec![[[0.0; MAX_SOC]; MAX_SOC]; local.len()];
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
            y: vec![0.0; nb * d],
            s: vec![0.0; d * d],
            fb: vec![0.0; nb],
            g: vec![0.0; d],
        })
    }

    /// Forms and factorises the system at the cones' current scalings (`w`, one per cone).
    pub fn factor(&mut self, cones: &[Cone], w: &[Scaling]) {
        for (li, &ci) in self.local.iter().enumerate() {
            self.m[li] = w[ci].square(&cones[ci], true);
        }
        let band = &mut self.band;
        band.set_entries(&self.base);
        for &(p, li, ab, v) in &self.h_terms {
            band.add_at(p, v * self.m[li][ab / MAX_SOC][ab % MAX_SOC]);
        }
        band.factor();
        // The border's Schur complement S = Q + C K^-1 C'.
        let d = self.border_rows.len();
        if d == 0 {
            return;
        }
        // Y = K^-1 C', row-major (y[p * d + r]): all border rows in one solve.
        self.y.iter_mut().for_each(|v| *v = 0.0);
        for r in 0..d {
            for &(p, v) in &self.border_rows[r] {
                self.y[p * d + r] += v;
            }
        }
        band.solve_many(&mut self.y, d);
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
            for &(p, v) in &self.border_rows[r] {
                let y = &self.y[p * d..(p + 1) * d];
                for (sv, yv) in self.s[r * d..(r + 1) * d].iter_mut().zip(y) {
                    *sv += v * yv;
                }
            }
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
        let (rows, cones) = (&split.rows, &split.cones);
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
        for &ci in &self.local {
            let cone = &cones[ci];
            w[ci].apply2(cone, &rz[cone.rows()], &mut t[..cone.dim], true);
            for (a, i) in cone.rows().enumerate() {
                for (c, v) in rows.row(split.ineq_rows[i]) {
                    fb[self.pos_col[c]] += v * t[a];
                }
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
            for (p, u) in fb.iter_mut().enumerate() {
                let y = &self.y[p * d..(p + 1) * d];
                *u -= y.iter().zip(g.iter()).map(|(a, b)| a * b).sum::<f64>();
            }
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
        for &ci in &self.local {
            let cone = &cones[ci];
            for (a, i) in cone.rows().enumerate() {
                let v: f64 = rows.row(split.ineq_rows[i]).map(|(c, v)| v * dx[c]).sum();
                gx[a] = v - rz[i];
            }
            w[ci].apply2(cone, &gx[..cone.dim], &mut dz[cone.rows()], true);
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
