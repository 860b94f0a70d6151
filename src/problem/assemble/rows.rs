//! Triplet rows of one cone group, and the O(nnz) compressed-column build from them.

use clarabel::algebra::CscMatrix;

/// CSC from triplets, O(nnz) when their rows never decrease and no (row, column) repeats (how
/// [`assemble_with`] writes them): a stable counting sort by column. Otherwise (checked, two
/// passes) it falls back to `CscMatrix::new_from_triplets`, which sorts the triplets: 3 % of a
/// T-PDG answer in a profile of `tpdg eval`.
pub(super) fn csc_from_row_ordered(
    m: usize,
    n: usize,
    ii: Vec<usize>,
    jj: Vec<usize>,
    vv: Vec<f64>,
) -> CscMatrix<f64> {
    let fallback = |ii, jj, vv| CscMatrix::new_from_triplets(m, n, ii, jj, vv);
    if !ii.windows(2).all(|w| w[0] <= w[1]) {
        return fallback(ii, jj, vv);
    }
    let mut colptr = vec![0usize; n + 1];
    for &j in &jj {
        colptr[j + 1] += 1;
    }
    for j in 0..n {
        colptr[j + 1] += colptr[j];
    }
    let mut next = colptr.clone();
    let (mut rowval, mut nzval) = (vec![0usize; ii.len()], vec![0.0; ii.len()]);
    for ((&i, &j), &v) in ii.iter().zip(&jj).zip(&vv) {
        let at = next[j];
        rowval[at] = i;
        nzval[at] = v;
        next[j] += 1;
    }
    let unique = (0..n).all(|j| {
        rowval[colptr[j]..colptr[j + 1]]
            .windows(2)
            .all(|w| w[0] < w[1])
    });
    if !unique {
        return fallback(ii, jj, vv);
    }
    CscMatrix::new(m, n, colptr, rowval, nzval)
}

/// Triplet rows of one cone group.
#[derive(Default)]
pub(super) struct Rows {
    pub(super) i: Vec<usize>,
    pub(super) j: Vec<usize>,
    pub(super) v: Vec<f64>,
    pub(super) b: Vec<f64>,
}

impl Rows {
    #[inline]
    pub(super) fn push(&mut self, entries: &[(usize, f64)], rhs: f64) {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn direct_csc_equals_triplet_construction() {
        // Row-ordered triplets with columns in any order (the fast path), and triplets that
        // break its preconditions (rows out of order, a repeated entry: the fallback).
        let ii = vec![0, 0, 0, 1, 1, 2, 3, 3, 3];
        let jj = vec![4, 0, 2, 2, 1, 4, 3, 0, 1];
        let vv: Vec<f64> = (1..=9).map(f64::from).collect();
        let cases = [
            (ii.clone(), jj.clone(), vv.clone()),
            (vec![1, 0, 2], vec![0, 0, 1], vec![1.0, 2.0, 3.0]),
            (vec![0, 0, 1], vec![1, 1, 0], vec![1.0, 2.0, 3.0]),
        ];
        for (ii, jj, vv) in cases {
            let a = csc_from_row_ordered(4, 5, ii.clone(), jj.clone(), vv.clone());
            let b = CscMatrix::new_from_triplets(4, 5, ii, jj, vv);
            assert_eq!(
                (&a.colptr, &a.rowval, &a.nzval),
                (&b.colptr, &b.rowval, &b.nzval)
            );
        }
    }
}
