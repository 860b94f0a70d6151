//! A symmetric banded quasi-definite LDL' factorisation without pivoting, and a small dense one.
//!
//! Why banded: ordered stage by stage, the landing problem's Newton system couples each node
//! only with its neighbours, so its half-bandwidth is about the size of one stage (5 to 13)
//! whatever N is, and the factorisation costs O(n bw^2) with no fill outside the band and no
//! ordering or symbolic phase. Quasi-definite (positive on the primal block, negative on the
//! equality multipliers, both regularised) means LDL' exists for any symmetric ordering, so no
//! pivoting is needed; a pivot of the wrong sign or too small is replaced (dynamic
//! regularisation, as in Clarabel and OSQP) and iterative refinement removes the error.

/// A symmetric matrix of order `n` and half-bandwidth `bw`, lower band stored row by row, then
/// overwritten by its LDL' factors.
#[derive(Debug, Clone)]
pub(super) struct Band {
    n: usize,
    bw: usize,
    /// `data[i * (bw + 1) + (i - j)]` holds entry (i, j) for `i - bw <= j <= i`.
    data: Vec<f64>,
    /// Expected sign of each pivot (+1 primal, -1 multiplier).
    sign: Vec<f64>,
    /// Scratch row for the factorisation.
    tmp: Vec<f64>,
}

/// A pivot whose signed value falls below this is replaced by [`DYN_DELTA`] of its sign.
const DYN_EPS: f64 = 1e-13;
/// The replacement pivot.
const DYN_DELTA: f64 = 2e-7;

impl Band {
    /// A zero matrix; `sign` gives each pivot's expected sign.
    pub fn new(sign: Vec<f64>, bw: usize) -> Band {
        let n = sign.len();
        Band {
            n,
            bw,
            data: vec![0.0; n * (bw + 1)],
            sign,
            tmp: vec![0.0; bw + 1],
        }
    }

    /// Where entry (i, j) (either triangle) is stored, for [`Band::add_at`].
    pub fn index(&self, i: usize, j: usize) -> usize {
        let (i, j) = if i >= j { (i, j) } else { (j, i) };
        debug_assert!(i - j <= self.bw, "({i}, {j}) outside the band {}", self.bw);
        i * (self.bw + 1) + (i - j)
    }

    /// Adds `v` at a stored position of [`Band::index`].
    #[inline]
    pub fn add_at(&mut self, index: usize, v: f64) {
        self.data[index] += v;
    }

    /// The stored entries (to snapshot a matrix before factorising it).
    pub fn entries(&self) -> &[f64] {
        &self.data
    }

    /// Overwrites the stored entries with a snapshot of [`Band::entries`].
    pub fn set_entries(&mut self, entries: &[f64]) {
        self.data.copy_from_slice(entries);
    }

    /// Adds `v` at (i, j) (either triangle: the lower one is stored).
    #[inline]
    pub fn add(&mut self, i: usize, j: usize, v: f64) {
        let (i, j) = if i >= j { (i, j) } else { (j, i) };
        debug_assert!(i - j <= self.bw, "({i}, {j}) outside the band {}", self.bw);
        self.data[i * (self.bw + 1) + (i - j)] += v;
    }

    /// Factorises in place: L unit lower (strict lower band), D on the diagonal.
    pub fn factor(&mut self) {
        let (n, w) = (self.n, self.bw + 1);
        for i in 0..n {
            let j0 = i.saturating_sub(self.bw);
            // Row i of L times D, column by column: L[i][j] = (A[i][j] - sum_k L[i][k] D[k] L[j][k]) / D[j].
            for j in j0..i {
                let mut acc = self.data[i * w + (i - j)];
                let k0 = j0.max(j.saturating_sub(self.bw));
                for k in k0..j {
                    acc -= self.tmp[k - j0] * self.data[j * w + (j - k)];
                }
                // tmp holds L[i][k] D[k]; store L[i][j].
                let dj = self.data[j * w];
                self.tmp[j - j0] = acc;
                self.data[i * w + (i - j)] = acc / dj;
            }
            let mut d = self.data[i * w];
            for j in j0..i {
                d -= self.tmp[j - j0] * self.data[i * w + (i - j)];
            }
            if self.sign[i] * d < DYN_EPS {
                d = self.sign[i] * DYN_DELTA;
            }
            self.data[i * w] = d;
        }
    }

    /// Solves (L D L') x = b in place (after [`Band::factor`]).
    pub fn solve(&self, x: &mut [f64]) {
        let (n, w) = (self.n, self.bw + 1);
        for i in 0..n {
            let j0 = i.saturating_sub(self.bw);
            let mut acc = x[i];
            for j in j0..i {
                acc -= self.data[i * w + (i - j)] * x[j];
            }
            x[i] = acc;
        }
        for i in 0..n {
            x[i] /= self.data[i * w];
        }
        for i in (0..n).rev() {
            let xi = x[i];
            let j0 = i.saturating_sub(self.bw);
            for j in j0..i {
                x[j] -= self.data[i * w + (i - j)] * xi;
            }
        }
    }
}

impl Band {
    /// Solves (L D L') X = B in place for `k` right-hand sides stored row-major
    /// (`x[i * k + c]`): the columns advance together, so the inner loop has no dependency
    /// chain (the border's `K^-1 C'`, one call instead of `k`).
    pub fn solve_many(&self, x: &mut [f64], k: usize) {
        let (n, w) = (self.n, self.bw + 1);
        let mut acc = vec![0.0; k];
        for i in 0..n {
            let j0 = i.saturating_sub(self.bw);
            acc.copy_from_slice(&x[i * k..(i + 1) * k]);
            for j in j0..i {
                let l = self.data[i * w + (i - j)];
                for (a, xj) in acc.iter_mut().zip(&x[j * k..(j + 1) * k]) {
                    *a -= l * xj;
                }
            }
            x[i * k..(i + 1) * k].copy_from_slice(&acc);
        }
        for i in 0..n {
            let d = self.data[i * w];
            x[i * k..(i + 1) * k].iter_mut().for_each(|v| *v /= d);
        }
        for i in (0..n).rev() {
            acc.copy_from_slice(&x[i * k..(i + 1) * k]);
            let j0 = i.saturating_sub(self.bw);
            for j in j0..i {
                let l = self.data[i * w + (i - j)];
                for (xj, a) in x[j * k..(j + 1) * k].iter_mut().zip(&acc) {
                    *xj -= l * a;
                }
            }
        }
    }
}

/// Cholesky factorisation of a small dense symmetric positive definite matrix (row-major
/// `n x n`), in place; a pivot at or below zero is replaced by a tiny positive one.
pub(super) fn cholesky(a: &mut [f64], n: usize) {
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        let d = if d > 1e-300 { d.sqrt() } else { 1e-150 };
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut v = a[i * n + j];
            for k in 0..j {
                v -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = v / d;
        }
    }
}

/// Solves `L L' x = b` in place with [`cholesky`]'s factor.
pub(super) fn cholesky_solve(l: &[f64], n: usize, x: &mut [f64]) {
    for i in 0..n {
        let mut v = x[i];
        for k in 0..i {
            v -= l[i * n + k] * x[k];
        }
        x[i] = v / l[i * n + i];
    }
    for i in (0..n).rev() {
        let mut v = x[i];
        for k in i + 1..n {
            v -= l[k * n + i] * x[k];
        }
        x[i] = v / l[i * n + i];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn banded_quasi_definite_solve_matches_the_matrix() {
        // A tridiagonal-plus quasi-definite matrix: + on even, - on odd pivots.
        let n = 9;
        let bw = 2;
        let sign: Vec<f64> = (0..n)
            .map(|i| if i % 2 == 0 { 1.0 } else { -1.0 })
            .collect();
        let mut dense = vec![vec![0.0; n]; n];
        let mut band = Band::new(sign.clone(), bw);
        for i in 0..n {
            let d = sign[i] * (2.0 + i as f64 * 0.1);
            dense[i][i] = d;
            band.add(i, i, d);
            for j in i.saturating_sub(bw)..i {
                let v = 0.3 * ((i * 7 + j * 3) % 5) as f64 - 0.6;
                dense[i][j] = v;
                dense[j][i] = v;
                band.add(i, j, v);
            }
        }
        band.factor();
        let b: Vec<f64> = (0..n).map(|i| (i as f64).sin()).collect();
        let mut x = b.clone();
        band.solve(&mut x);
        for i in 0..n {
            let ax: f64 = (0..n).map(|j| dense[i][j] * x[j]).sum();
            assert!((ax - b[i]).abs() < 1e-12, "row {i}: {ax} vs {}", b[i]);
        }
        // Two right-hand sides at once: b and 2 b - 1.
        let mut xx: Vec<f64> = b.iter().flat_map(|v| [*v, 2.0 * v - 1.0]).collect();
        band.solve_many(&mut xx, 2);
        for i in 0..n {
            let ax: f64 = (0..n).map(|j| dense[i][j] * xx[2 * j + 1]).sum();
            assert!((xx[2 * i] - x[i]).abs() < 1e-14);
            assert!((ax - (2.0 * b[i] - 1.0)).abs() < 1e-12);
        }
    }

    #[test]
    fn cholesky_solves_a_dense_spd_system() {
        let n = 3;
        let mut a = vec![4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0];
        let orig = a.clone();
        cholesky(&mut a, n);
        let b = [1.0, -2.0, 0.5];
        let mut x = b;
        cholesky_solve(&a, n, &mut x);
        for i in 0..n {
            let ax: f64 = (0..n).map(|j| orig[i * n + j] * x[j]).sum();
            assert!((ax - b[i]).abs() < 1e-12);
        }
    }
}
