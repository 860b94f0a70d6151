//! Clarabel solver reuse within one request: a fixed-tf problem whose sparsity pattern (and
//! cones) match a problem solved earlier in the same search or pipeline run, at a nearby final
//! time, is solved by the earlier solver with its data overwritten (`update_A`, `update_b`,
//! `update_q`) instead of a new one.
//!
//! Why: the constraint rows depend on the keep mask only, so the final-time correction's steps
//! of a T-PDG answer share the first reduced solve's pattern; a new solver re-does the KKT
//! assembly, the AMD ordering and the symbolic factorisation each time, 7 % of a reduced solve
//! here (`cargo run --release --example solver_reuse`, BENCHMARKS.md "reduced-solver reuse"). The
//! iterations are the same.
//!
//! Only where it is exact: a solver is reused only when Clarabel's equilibration is off (the
//! T-PDG reduced solves, `tpdg.reduced_equilibrate = false`), so that nothing numerical carries
//! over (the KKT pattern, its ordering and symbolic factorisation belong to the pattern) and a
//! reused solve is bit for bit a new solver's. With equilibration on (the full search, the
//! divert search) the scaling computed from the first problem's data would carry over and
//! move the optima by ~1e-10 relative, enough to move a search's tf* in the seventh digit and
//! break the datasets' bit-for-bit labels (`tests/dataset.rs`), so those solves always get a
//! new solver. The final times must also be within [`REUSE_TF_REL`] of each other. Reuse is
//! scoped ([`scoped`]): the cache starts empty when the outermost scope of a thread is entered
//! and is dropped when it is left.

use std::cell::RefCell;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SupportedConeT};

use crate::problem::assemble::Socp;

/// Largest relative distance between the final time a cached solver was built at and one it
/// is reused for (the correction's steps are a few per cent; the bound keeps a cache slot per
/// region of a wide scan).
pub const REUSE_TF_REL: f64 = 0.1;

/// Cached solvers per thread (a repair adds kept entries, a new pattern, and later final times
/// may be solved with either).
const SLOTS: usize = 4;

/// A cached solver with the pattern it was built for.
struct Slot {
    a_colptr: Vec<usize>,
    a_rowval: Vec<usize>,
    p_colptr: Vec<usize>,
    p_rowval: Vec<usize>,
    cones: Vec<SupportedConeT<f64>>,
    tf: f64,
    solver: DefaultSolver<f64>,
}

impl Slot {
    fn fits(
        &self,
        p: &CscMatrix<f64>,
        a: &CscMatrix<f64>,
        cones: &[SupportedConeT<f64>],
        tf: f64,
    ) -> bool {
        (tf - self.tf).abs() <= REUSE_TF_REL * self.tf
            && self.a_colptr == a.colptr
            && self.a_rowval == a.rowval
            && self.p_colptr == p.colptr
            && self.p_rowval == p.rowval
            && self.cones == cones
    }
}

#[derive(Default)]
struct Reuse {
    depth: usize,
    slots: Vec<Slot>,
    /// Solves answered by a cached solver in this scope.
    reused: usize,
}

thread_local! {
    static REUSE: RefCell<Reuse> = RefCell::new(Reuse::default());
}

/// Leaves a scope when dropped (also on unwinding).
struct Scope;

impl Drop for Scope {
    fn drop(&mut self) {
        REUSE.with(|r| {
            let mut r = r.borrow_mut();
            r.depth -= 1;
            if r.depth == 0 {
                r.slots.clear();
                r.reused = 0;
            }
        });
    }
}

/// Runs `f` with solver reuse on for this thread (see the module docs); nested scopes share
/// the outermost one's cache.
pub fn scoped<R>(f: impl FnOnce() -> R) -> R {
    REUSE.with(|r| r.borrow_mut().depth += 1);
    let _scope = Scope;
    f()
}

/// The fixed-tf problem `socp` solved with `settings`; `read` reads the answer off the solver.
/// Inside a [`scoped`] call, with equilibration off, a cached solver with the same pattern at a
/// nearby tf is reused; otherwise, or when Clarabel refuses the update, a new one is built (and
/// cached when it may be reused). `Err` is Clarabel's setup error.
pub fn solve<R>(
    socp: &Socp,
    settings: DefaultSettings<f64>,
    read: impl FnOnce(&DefaultSolver<f64>) -> R,
) -> Result<R, String> {
    let (p, a, cones, tf) = (&socp.p, &socp.a, &socp.cones, socp.tf);
    REUSE.with(|r| {
        let mut r = r.borrow_mut();
        let cache = r.depth > 0 && !settings.equilibrate_enable;
        if cache {
            let nearest = r
                .slots
                .iter()
                .enumerate()
                .filter(|(_, s)| s.fits(p, a, cones, tf))
                .min_by(|(_, x), (_, y)| (x.tf - tf).abs().total_cmp(&(y.tf - tf).abs()))
                .map(|(i, _)| i);
            if let Some(i) = nearest {
                let s = &mut r.slots[i].solver;
                let updated = s.update_P(&p.nzval).is_ok()
                    && s.update_A(&a.nzval).is_ok()
                    && s.update_q(&socp.q).is_ok()
                    && s.update_b(&socp.b).is_ok()
                    && s.update_settings(settings.clone()).is_ok();
                if updated {
                    s.solve();
                    let out = read(s);
                    r.reused += 1;
                    return Ok(out);
                }
                r.slots.remove(i);
            }
        }
        let mut solver = DefaultSolver::new(p, &socp.q, a, &socp.b, cones, settings)
            .map_err(|e| e.to_string())?;
        solver.solve();
        let out = read(&solver);
        if cache {
            if r.slots.len() == SLOTS {
                r.slots.remove(0);
            }
            r.slots.push(Slot {
                a_colptr: a.colptr.clone(),
                a_rowval: a.rowval.clone(),
                p_colptr: p.colptr.clone(),
                p_rowval: p.rowval.clone(),
                cones: cones.clone(),
                tf,
                solver,
            });
        }
        Ok(out)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Config;
    use crate::problem::{Problem, Theta};
    use crate::solve::{FixedOutcome, solve_fixed_tf_kept};

    /// The nominal problem at 0.99 x a first tf with the reduced solves' settings (equilibration
    /// off), solved with a new solver and with the first tf's solver reused: one solver cached
    /// and reused once, and the answer bit for bit the new solver's. With the full search's
    /// settings (equilibration on) nothing is reused.
    #[test]
    fn a_reused_solver_gives_a_new_ones_answer_bit_for_bit() {
        let cfg = Config::default();
        let theta = Theta::nominal().validate(&cfg.limits).expect("valid");
        let p = Problem::new(&cfg, &theta);
        let reduced = cfg.reduced_solver();
        assert!(!reduced.equilibrate && cfg.solver.equilibrate);
        let answer = |o: FixedOutcome| match o {
            FixedOutcome::Optimal(s) => (s.fuel_kg, s.tf_s, s.iterations),
            other => panic!("optimal expected, got {other:?}"),
        };
        let (tf, near) = (50.0, 49.5);
        for (sc, reuses) in [(&reduced, true), (&cfg.solver, false)] {
            let new = answer(solve_fixed_tf_kept(&p, near, None, sc, 10.0));
            let (reused, counts) = scoped(|| {
                answer(solve_fixed_tf_kept(&p, tf, None, sc, 10.0));
                let a = answer(solve_fixed_tf_kept(&p, near, None, sc, 10.0));
                (
                    a,
                    REUSE.with(|r| (r.borrow().slots.len(), r.borrow().reused)),
                )
            });
            if reuses {
                assert_eq!(counts, (1, 1), "the second solve reused the first's solver");
            } else {
                assert_eq!(counts, (0, 0), "nothing cached with equilibration on");
            }
            assert_eq!(reused, new);
        }
    }

    /// Reuse is off outside a scope, on inside, and the cache is gone after the scope.
    #[test]
    fn the_cache_lives_only_inside_the_outermost_scope() {
        let cached = || REUSE.with(|r| r.borrow().slots.len());
        let depth = || REUSE.with(|r| r.borrow().depth);
        assert_eq!(depth(), 0);
        scoped(|| {
            assert_eq!(depth(), 1);
            scoped(|| assert_eq!(depth(), 2));
            assert_eq!(depth(), 1);
        });
        assert_eq!((depth(), cached()), (0, 0));
    }
}
