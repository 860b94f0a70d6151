//! The condensed formulation: positions and velocities eliminated through the dynamics.
//!
//! r_k, v_k are affine in the earlier u_j through the time-invariant transition, so every row
//! written in the full layout is rewritten here into one over log-mass, u and xi alone (the
//! constant part moves to the right-hand side).

use super::rows::Rows;

/// The scaled discrete dynamics x~_{k+1} = A~ x~_k + B~ u~_k + p~ of (r, v), kept by a
/// condensed problem to rebuild the eliminated states from the solved u.
#[derive(Debug, Clone)]
pub struct StateRecursion {
    /// Scaled transition A~.
    pub a: nalgebra::Matrix6<f64>,
    /// Scaled input matrix B~.
    pub b: nalgebra::Matrix6x3<f64>,
    /// Scaled constant term p~.
    pub p: nalgebra::Vector6<f64>,
    /// Scaled initial state x~_0.
    pub x0: nalgebra::Vector6<f64>,
}

/// Column of a non-state variable of the full layout in the condensed decision vector:
/// dz_0..dz_{N-1}, then (u_k, xi_k) per interval, then the columns after the layout (a free
/// landing point's) in their order.
pub(super) fn condensed_col(n: usize, full: usize) -> usize {
    if full < 7 * n {
        debug_assert_eq!(full % 7, 6, "states have no condensed column");
        full / 7
    } else {
        n + (full - 7 * n)
    }
}

/// Rewrites rows of the full layout into the condensed one: every state column becomes its
/// affine expression in the earlier u (the constant moves to the right-hand side).
pub(super) struct Condenser {
    n: usize,
    /// phi[m] = A~^m B~: the effect of u~_j on x~_{j+1+m}.
    phi: Vec<nalgebra::Matrix6x3<f64>>,
    /// c[k]: x~_k when every u is zero.
    c: Vec<nalgebra::Vector6<f64>>,
    /// Dense scratch row over the condensed columns, and the columns it touches.
    scratch: Vec<f64>,
    marked: Vec<bool>,
    touched: Vec<usize>,
}

impl Condenser {
    /// The condenser of `n` nodes with the recursion `rec`, and `extra` columns after the
    /// condensed layout's (a free landing point's, in the full layout's order).
    pub(super) fn new(n: usize, rec: &StateRecursion, extra: usize) -> Self {
        let mut phi = Vec::with_capacity(n - 1);
        let mut m = rec.b;
        for _ in 0..n - 1 {
            phi.push(m);
            m = rec.a * m;
        }
        let mut c = Vec::with_capacity(n);
        let mut s = rec.x0;
        for _ in 0..n {
            c.push(s);
            s = rec.a * s + rec.p;
        }
        let ncols = n + 4 * (n - 1) + extra;
        Condenser {
            n,
            phi,
            c,
            scratch: vec![0.0; ncols],
            marked: vec![false; ncols],
            touched: Vec::new(),
        }
    }

    fn add(&mut self, col: usize, val: f64) {
        if !self.marked[col] {
            self.marked[col] = true;
            self.touched.push(col);
        }
        self.scratch[col] += val;
    }

    /// Pushes the rewritten row onto `rows`.
    pub(super) fn push(&mut self, rows: &mut Rows, entries: &[(usize, f64)], rhs: f64) {
        let n = self.n;
        let mut rhs = rhs;
        for &(col, val) in entries {
            if col < 7 * n && col % 7 < 6 {
                let (k, i) = (col / 7, col % 7);
                rhs -= val * self.c[k][i];
                for j in 0..k {
                    let g = self.phi[k - 1 - j];
                    for l in 0..3 {
                        self.add(n + 4 * j + l, val * g[(i, l)]);
                    }
                }
            } else {
                self.add(condensed_col(n, col), val);
            }
        }
        self.touched.sort_unstable();
        let row: Vec<(usize, f64)> = self
            .touched
            .drain(..)
            .map(|c| {
                self.marked[c] = false;
                (c, std::mem::take(&mut self.scratch[c]))
            })
            .collect();
        rows.push(&row, rhs);
    }
}

/// Row sink of one assembly: straight into the full layout, or through the condenser.
pub(super) struct Sink<'a> {
    pub(super) condenser: Option<&'a mut Condenser>,
}

impl Sink<'_> {
    #[inline]
    pub(super) fn push(&mut self, rows: &mut Rows, entries: &[(usize, f64)], rhs: f64) {
        match self.condenser.as_deref_mut() {
            Some(c) => c.push(rows, entries, rhs),
            None => rows.push(entries, rhs),
        }
    }
}
