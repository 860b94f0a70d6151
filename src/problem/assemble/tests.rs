//! Assembly checks: counted sizes against assembled ones, and the condensed rows against the
//! sparse ones on trajectories that satisfy the dynamics.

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
        let columns = match s.formulation {
            Formulation::Sparse => s.layout.len(),
            Formulation::Condensed => p.n + 4 * (p.n - 1),
        };
        assert_eq!(s.columns(), columns);
    }
}

/// The condensed rows are the sparse rows with the dynamics substituted: any decision
/// vector that satisfies the dynamics gives the same residual b - A x in both forms, row
/// for row, apart from the eliminated equality rows; and the same objective. For the fuel
/// problem and for both landing problems with a free landing point (its columns last in both).
#[test]
fn condensed_rows_equal_sparse_rows_on_dynamic_trajectories() {
    for landing in [Landing::Target, Landing::Nearest, Landing::Within(300.0)] {
        condensed_rows_equal_sparse_rows(landing);
    }
}

fn condensed_rows_equal_sparse_rows(landing: Landing) {
    let cfg = Config::default();
    let p = Problem::new(&cfg, &Theta::nominal().validate(&cfg.limits).unwrap());
    let keep: Vec<bool> = (0..p.catalogue().len()).map(|i| i % 2 == 0).collect();
    let sparse = assemble_inner(&p, 48.0, Some(&keep), Formulation::Sparse, &[], landing);
    let cond = assemble_inner(&p, 48.0, Some(&keep), Formulation::Condensed, &[], landing);
    assert_eq!(cond.formulation, Formulation::Condensed);
    let extra = landing_columns(&sparse.layout, landing).len();
    assert_eq!(cond.landing_cols(landing).len(), extra);
    assert_eq!(
        sparse.landing_cols(landing),
        landing_columns(&sparse.layout, landing)
    );
    // An arbitrary condensed decision vector, and its full-layout image (the landing point's
    // columns copied after it).
    let xc: Vec<f64> = (0..cond.columns())
        .map(|i| ((i * 37 % 11) as f64 - 5.0) * 0.05)
        .collect();
    let mut xf = cond.full_x(&xc).into_owned();
    xf.extend_from_slice(&xc[cond.landing_cols(landing)]);
    assert_eq!(xf.len(), sparse.columns());
    let objective = |s: &Socp, x: &[f64]| s.q.iter().zip(x).map(|(q, x)| q * x).sum::<f64>();
    assert!((objective(&sparse, &xf) - objective(&cond, &xc)).abs() < 1e-12);
    let resid = |s: &Socp, x: &[f64]| {
        let mut r = s.b.clone();
        for (col, &xc) in x.iter().enumerate().take(s.a.n) {
            for idx in s.a.colptr[col]..s.a.colptr[col + 1] {
                r[s.a.rowval[idx]] -= s.a.nzval[idx] * xc;
            }
        }
        r
    };
    let (rs, rc) = (resid(&sparse, &xf), resid(&cond, &xc));
    let (eq_s, eq_c) = (
        equality_rows(p.n, Formulation::Sparse),
        equality_rows(p.n, Formulation::Condensed),
    );
    // Sparse equality rows: the (r, v) dynamics and initial state hold exactly.
    let max_dyn = (0..p.n - 1)
        .flat_map(|k| (0..6).map(move |i| 7 * k + i))
        .map(|row| rs[row].abs())
        .fold(0.0, f64::max);
    assert!(
        max_dyn < 1e-12,
        "rebuilt states violate the dynamics by {max_dyn}"
    );
    // Log-mass dynamics rows: every 7th sparse row, the first N - 1 condensed ones.
    for k in 0..p.n - 1 {
        assert!((rs[7 * k + 6] - rc[k]).abs() < 1e-12);
    }
    // Terminal r, v (sparse boundary rows come as r0_i, v0_i, rN_i, vN_i), initial
    // log-mass, then every inequality and cone row in the same order.
    let (bs, bc) = (7 * (p.n - 1), p.n - 1);
    let mut pairs: Vec<(usize, usize)> = (0..3)
        .flat_map(|i| {
            [
                (bs + 4 * i + 2, bc + 2 * i),
                (bs + 4 * i + 3, bc + 2 * i + 1),
            ]
        })
        .collect();
    pairs.push((eq_s - 1, eq_c - 1));
    assert_eq!(rs.len() - eq_s, rc.len() - eq_c);
    pairs.extend((0..rs.len() - eq_s).map(|r| (eq_s + r, eq_c + r)));
    let worst = pairs
        .iter()
        .map(|&(a, b)| (rs[a] - rc[b]).abs() / (1.0 + rs[a].abs()))
        .fold(0.0, f64::max);
    assert!(worst < 1e-10, "condensed rows differ by {worst}");
}
