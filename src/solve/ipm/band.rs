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
    /// Inverse pivots (set by [`Band::factor`]).
    dinv: Vec<f64>,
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
            dinv: vec![0.0; n],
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
    ///
    /// Row by row: `L[i][j] = (A[i][j] - sum_k L[i][k] D[k] L[j][k]) / D[j]`, with the row's
    /// `L[i][k] D[k]` kept in `tmp` and each pivot's inverse in `dinv` (one division a row
    /// instead of one an entry).
    pub fn factor(&mut self) {
        let (n, bw, w) = (self.n, self.bw, self.bw + 1);
        for i in 0..n {
            let j0 = i.saturating_sub(bw);
            let width = i - j0;
            let (head, row) = self.data.split_at_mut(i * w);
            let row = &mut row[..w];
            let tmp = &mut self.tmp[..width];
            for t in 0..width {
                let j = j0 + t;
                // Row j's stored band: L[j][k] at j - k, for k = j0 .. j.
                let rj = &head[j * w..j * w + w];
                let mut acc = row[i - j];
                for (u, tk) in tmp[..t].iter().enumerate() {
                    acc -= tk * rj[t - u];
                }
                tmp[t] = acc;
                row[i - j] = acc * self.dinv[j];
            }
            let mut d = row[0];
            for (t, tk) in tmp.iter().enumerate() {
                d -= tk * row[width - t];
            }
            if self.sign[i] * d < DYN_EPS {
                d = self.sign[i] * DYN_DELTA;
            }
            row[0] = d;
            self.dinv[i] = 1.0 / d;
        }
    }

    /// Solves (L D L') x = b in place (after [`Band::factor`]).
    pub fn solve(&self, x: &mut [f64]) {
        let (n, bw, w) = (self.n, self.bw, self.bw + 1);
        let x = &mut x[..n];
        for i in 0..n {
            let j0 = i.saturating_sub(bw);
            let row = &self.data[i * w..i * w + w];
            let mut acc = x[i];
            for (xj, l) in x[j0..i].iter().zip(row[1..=i - j0].iter().rev()) {
                acc -= l * xj;
            }
            x[i] = acc;
        }
        for (xi, d) in x.iter_mut().zip(&self.dinv) {
            *xi *= d;
        }
        for i in (0..n).rev() {
            let xi = x[i];
            let j0 = i.saturating_sub(bw);
            let row = &self.data[i * w..i * w + w];
            for (xj, l) in x[j0..i].iter_mut().zip(row[1..=i - j0].iter().rev()) {
                *xj -= l * xi;
            }
        }
    }
}

/// Runs `$body` with the const `$k` set to `$width` when that is one of the border's widths
/// with fixed-width kernels (the multiples of 8 up to 64, the largest border), else
/// `$other`: one dispatch for every kernel that takes its width as a const parameter.
macro_rules! by_width {
    ($width:expr, $k:ident => $body:expr, _ => $other:expr) => {
        by_width!(@arms $width, $k, $body, $other; 8 16 24 32 40 48 56 64)
    };
    (@arms $width:expr, $k:ident, $body:expr, $other:expr; $($w:literal)*) => {
        match $width {
            $($w => {
                const $k: usize = $w;
                $body
            })*
            _ => $other,
        }
    };
}
pub(super) use by_width;

impl Band {
    /// Solves (L D L') X = B in place for `k` right-hand sides stored row-major
    /// (`x[i * k + c]`): the columns advance together, so the inner loop has no dependency
    /// chain (the border's `K^-1 C'`, one call instead of `k`).
    pub fn solve_many(&self, x: &mut [f64], k: usize) {
        by_width!(k, K => self.solve_many_fixed::<K>(x), _ => self.solve_many_any(x, k))
    }

    /// [`Band::solve_many`] for a width known at compile time: the columns' loops unroll into
    /// vector operations (the border, padded to a multiple of 8 columns: [`by_width`]).
    fn solve_many_fixed<const K: usize>(&self, x: &mut [f64]) {
        let (n, bw, w) = (self.n, self.bw, self.bw + 1);
        let x = &mut x[..n * K];
        let block = |x: &[f64], i: usize| -> [f64; K] {
            x[i * K..(i + 1) * K].try_into().expect("K columns")
        };
        // Forward, L y = b: row i gathers the rows above it, in registers.
        for i in 0..n {
            let j0 = i.saturating_sub(bw);
            let row = &self.data[i * w..i * w + w];
            let mut acc = block(x, i);
            for j in j0..i {
                let (l, xj) = (row[i - j], block(x, j));
                for c in 0..K {
                    acc[c] -= l * xj[c];
                }
            }
            x[i * K..(i + 1) * K].copy_from_slice(&acc);
        }
        for i in 0..n {
            let d = self.dinv[i];
            x[i * K..(i + 1) * K].iter_mut().for_each(|v| *v *= d);
        }
        // Backward, L' x = y: row j gathers the rows below it (L[i][j], i = j + 1 .. j + bw).
        for j in (0..n).rev() {
            let mut acc = block(x, j);
            for i in j + 1..n.min(j + bw + 1) {
                let (l, xi) = (self.data[i * w + (i - j)], block(x, i));
                for c in 0..K {
                    acc[c] -= l * xi[c];
                }
            }
            x[j * K..(j + 1) * K].copy_from_slice(&acc);
        }
    }

    /// [`Band::solve_many`] for any width.
    fn solve_many_any(&self, x: &mut [f64], k: usize) {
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
            let d = self.dinv[i];
            x[i * k..(i + 1) * k].iter_mut().for_each(|v| *v *= d);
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

    /// The border's widths (multiples of 8 up to the largest border, each with its own
    /// fixed-width kernel) give the generic kernel's columns, and those are single solves'.
    #[test]
    fn every_border_width_solves_its_columns_like_single_solves() {
        let (n, bw) = (30, 6);
        let sign: Vec<f64> = (0..n)
            .map(|i| if i % 3 == 2 { -1.0 } else { 1.0 })
            .collect();
        let mut band = Band::new(sign.clone(), bw);
        for i in 0..n {
            band.add(i, i, sign[i] * (4.0 + 0.05 * i as f64));
            for j in i.saturating_sub(bw)..i {
                band.add(i, j, 0.2 * ((i * 5 + j * 11) % 7) as f64 - 0.6);
            }
        }
        band.factor();
        for k in (8..=64).step_by(8) {
            let x0: Vec<f64> = (0..n * k).map(|v| ((v * 37 % 101) as f64).sin()).collect();
            let (mut fixed, mut any) = (x0.clone(), x0.clone());
            band.solve_many(&mut fixed, k);
            band.solve_many_any(&mut any, k);
            // The backward pass gathers in one and scatters in the other: equal to rounding.
            for (i, (f, a)) in fixed.iter().zip(&any).enumerate() {
                assert!((f - a).abs() <= 1e-14, "width {k} entry {i}: {f} vs {a}");
            }
            let mut col: Vec<f64> = (0..n).map(|i| x0[i * k + k - 1]).collect();
            band.solve(&mut col);
            for i in 0..n {
                assert!(
                    (col[i] - fixed[i * k + k - 1]).abs() <= 1e-13,
                    "width {k} row {i}"
                );
            }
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
