//! The problem's constraint data as the structured method reads it: the rows in row-major
//! form, split into equalities and cone rows, with the products the iteration and the Newton
//! system's refinement take of them.
//!
//! Why its own module: the iteration ([`super::Ipm`]) and the Newton system ([`super::kkt`])
//! both read it, and neither owns it.

use super::cones::Cone;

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
        let (a, b) = (self.ptr[r], self.ptr[r + 1]);
        self.col[a..b]
            .iter()
            .copied()
            .zip(self.val[a..b].iter().copied())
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
