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
//! T-PDG reduced solves, `tpdg.reduced_equilibrate = false`; the divert search's solves,
//! `divert.equilibrate = false`), so that nothing numerical carries over (the KKT pattern, its
//! ordering and symbolic factorisation belong to the pattern) and a reused solve is bit for bit
//! a new solver's. With equilibration on (the full search) the scaling computed from the first
//! problem's data would carry over and move the optima by ~1e-10 relative, enough to move a
//! search's tf* in the seventh digit and break the datasets' bit-for-bit labels
//! (`tests/dataset.rs`), so those solves always get a new solver. The final times must also be
//! within [`REUSE_TF_REL`] of each other. Reuse is scoped ([`scoped`]): the cache starts empty
//! when the outermost scope of a thread is entered and is dropped when it is left. Work that a
//! scope hands to other threads (the divert search's parallel probes on rayon's pool) carries
//! the scope's cache with it ([`handle`], [`within`]): a solver is taken out of the cache while
//! it solves, so two threads never share one. The scope also keeps each pattern's last solved
//! point for the structured method's warm starts ([`warm_point`], [`keep_warm`]; used only with
//! `tpdg.reduced_warm_start`, see [`crate::solve::warm`]).

use std::cell::RefCell;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SupportedConeT};

use super::ipm::{IpmSolution, IpmStatus};
use crate::problem::assemble::Socp;

/// Largest relative distance between the final time a cached solver was built at and one it
/// is reused for (the correction's steps are a few per cent; the bound keeps a cache slot per
/// region of a wide scan).
pub const REUSE_TF_REL: f64 = 0.1;

/// Cached solvers per scope (a repair adds kept entries, a new pattern, and later final times
/// may be solved with either; the divert search's parallel probes hold one each while they
/// solve, in the full and the condensed form).
const SLOTS: usize = 6;

/// The sparsity pattern and cones of a problem: what a cached solver or a warm point belongs
/// to (the constraint rows depend on the keep mask only, not on the final time).
#[derive(Clone)]
struct Pattern {
    p_colptr: Vec<usize>,
    p_rowval: Vec<usize>,
    a_colptr: Vec<usize>,
    a_rowval: Vec<usize>,
    cones: Vec<SupportedConeT<f64>>,
}

impl Pattern {
    fn of(socp: &Socp) -> Pattern {
        Pattern {
            p_colptr: socp.p.colptr.clone(),
            p_rowval: socp.p.rowval.clone(),
            a_colptr: socp.a.colptr.clone(),
            a_rowval: socp.a.rowval.clone(),
            cones: socp.cones.clone(),
        }
    }

    fn is_of(&self, socp: &Socp) -> bool {
        self.a_colptr == socp.a.colptr
            && self.a_rowval == socp.a.rowval
            && self.p_colptr == socp.p.colptr
            && self.p_rowval == socp.p.rowval
            && self.cones == socp.cones
    }
}

/// Whether final time `tf` is within [`REUSE_TF_REL`] of `near`.
fn near(near: f64, tf: f64) -> bool {
    (tf - near).abs() <= REUSE_TF_REL * near
}

/// A cached solver with the pattern and final time it was built for.
struct Slot {
    pattern: Pattern,
    tf: f64,
    solver: DefaultSolver<f64>,
}

/// One scope's cache, shared with the threads its work runs on.
#[derive(Default)]
struct Pool {
    /// Solvers not in use.
    slots: Vec<Slot>,
    /// Solves answered by a cached solver in this scope.
    reused: usize,
    /// The last solved point of each pattern, for warm starts ([`warm_point`]).
    warm: Vec<Warm>,
    /// Warm points kept so far ([`keep_warm`] calls): a [`Fork`] is current while this has
    /// not moved since it was made.
    warm_writes: u64,
}

impl Pool {
    /// Caches `slot` in place of the oldest when the cache is full.
    fn cache(&mut self, slot: Slot) {
        if self.slots.len() == SLOTS {
            self.slots.remove(0);
        }
        self.slots.push(slot);
    }
}

/// A solved problem's primal-dual point (Clarabel's convention: `q + A' z = 0`, `A x + s = b`),
/// with the pattern and final time it belongs to.
#[derive(Clone)]
struct Warm {
    pattern: Pattern,
    tf: f64,
    point: IpmSolution,
}

/// The primal-dual point last kept ([`keep_warm`]) in this thread's scope for a problem with
/// `socp`'s pattern, at a final time within [`REUSE_TF_REL`] of `socp`'s; `None` outside a
/// scope or when there is none.
pub fn warm_point(socp: &Socp) -> Option<IpmSolution> {
    let pool = handle().0?;
    let pool = pool.lock().ok()?;
    pool.warm
        .iter()
        .find(|w| w.pattern.is_of(socp) && near(w.tf, socp.tf))
        .map(|w| w.point.clone())
}

/// Keeps a solution `(x, z, s)` of `socp` as its pattern's warm point in this thread's scope,
/// in place of the pattern's earlier one (nothing outside a scope).
pub fn keep_warm(socp: &Socp, x: &[f64], z: &[f64], s: &[f64]) {
    let Some(pool) = handle().0 else {
        return;
    };
    let Ok(mut pool) = pool.lock() else {
        return;
    };
    pool.warm_writes += 1;
    pool.warm.retain(|w| !w.pattern.is_of(socp));
    if pool.warm.len() == SLOTS {
        pool.warm.remove(0);
    }
    pool.warm.push(Warm {
        pattern: Pattern::of(socp),
        tf: socp.tf,
        point: IpmSolution {
            status: IpmStatus::Solved,
            x: x.to_vec(),
            z: z.to_vec(),
            s: s.to_vec(),
            iterations: 0,
        },
    });
}

/// A scope's cache, to hand to work on another thread ([`within`]).
pub struct Handle(Option<Arc<Mutex<Pool>>>);

/// A copy of this thread's scope for one solve that may or may not count: a speculative solve
/// on another core (`solve::pipeline`'s speculation) runs [`within`] its [`Fork::handle`], from
/// the warm points the scope had when the fork was made, and keeps its own into the copy. The
/// solve counts only while the fork is [`current`](Fork::current) (no warm point was kept in the
/// scope since), and then [`Fork::adopt`] makes the scope what the same solve run in it would
/// have left: its warm points the copy's. So a speculative answer is bit for bit the one the
/// scope would have given (the copy's solvers are new ones, which answer as reused ones do).
pub struct Fork {
    /// The scope forked (none outside a scope) and its warm writes then.
    parent: Option<(Arc<Mutex<Pool>>, u64)>,
    /// The copy the speculative solve runs in.
    child: Arc<Mutex<Pool>>,
}

/// A [`Fork`] of this thread's scope (of an empty one outside a scope, where nothing is warm).
pub fn fork() -> Fork {
    let parent = handle().0;
    let (warm, at) = parent
        .as_ref()
        .and_then(|p| p.lock().ok())
        .map(|p| (p.warm.clone(), p.warm_writes))
        .unwrap_or_default();
    Fork {
        parent: parent.map(|p| (p, at)),
        child: Arc::new(Mutex::new(Pool {
            warm,
            ..Pool::default()
        })),
    }
}

impl Fork {
    /// The copy, to run the speculative solve [`within`].
    pub fn handle(&self) -> Handle {
        Handle(Some(self.child.clone()))
    }

    /// Whether the scope kept no warm point since the fork: a solve run in the copy now would
    /// have started from the same points in the scope.
    pub fn current(&self) -> bool {
        self.parent
            .as_ref()
            .is_none_or(|(p, at)| p.lock().is_ok_and(|p| p.warm_writes == *at))
    }

    /// Takes the copy's warm points (and its solvers) into the scope, as if the solve had run
    /// there; call it only while [`current`](Fork::current).
    pub fn adopt(self) {
        let Some((parent, _)) = self.parent else {
            return;
        };
        let (Ok(mut parent), Ok(mut child)) = (parent.lock(), self.child.lock()) else {
            return;
        };
        if child.warm_writes > 0 {
            parent.warm = std::mem::take(&mut child.warm);
            parent.warm_writes += child.warm_writes;
        }
        for slot in std::mem::take(&mut child.slots) {
            parent.cache(slot);
        }
    }
}

/// This thread's scope: its depth and cache.
#[derive(Default)]
struct Reuse {
    depth: usize,
    pool: Option<Arc<Mutex<Pool>>>,
}

thread_local! {
    static REUSE: RefCell<Reuse> = RefCell::new(Reuse::default());
    /// Set while this thread solves for a caller that may call the solve off ([`with_call_off`]).
    static CALL_OFF: RefCell<Option<Arc<AtomicBool>>> = const { RefCell::new(None) };
}

/// Runs `f` with `flag` as its call-off switch: once it is set, the solvers `f` runs on this
/// thread stop at their next iteration (Clarabel's termination callback, the structured
/// method's loop), and their answers are worth nothing. For a speculative solve that is no
/// longer wanted (`solve::pipeline`'s speculation): the core is free again at once.
pub fn with_call_off<R>(flag: Arc<AtomicBool>, f: impl FnOnce() -> R) -> R {
    let saved = CALL_OFF.with(|c| c.replace(Some(flag)));
    /// Restores the thread's switch when dropped (also on unwinding).
    struct Restore(Option<Arc<AtomicBool>>);
    impl Drop for Restore {
        fn drop(&mut self) {
            CALL_OFF.with(|c| *c.borrow_mut() = self.0.take());
        }
    }
    let _restore = Restore(saved);
    f()
}

/// Whether the solve running on this thread was called off ([`with_call_off`]).
pub fn called_off() -> bool {
    CALL_OFF.with(|c| {
        c.borrow()
            .as_ref()
            .is_some_and(|f| f.load(Ordering::Relaxed))
    })
}

/// Solves with `solver`, stopping when the thread's solve is called off ([`with_call_off`]).
fn solve_with_call_off(solver: &mut DefaultSolver<f64>) {
    let flag = CALL_OFF.with(|c| c.borrow().clone());
    if let Some(flag) = flag {
        solver.set_termination_callback(move |_| flag.load(Ordering::Relaxed));
        solver.solve();
        solver.unset_termination_callback();
    } else {
        solver.solve();
    }
}

/// Leaves a scope when dropped (also on unwinding).
struct Scope;

impl Drop for Scope {
    fn drop(&mut self) {
        REUSE.with(|r| {
            let mut r = r.borrow_mut();
            r.depth -= 1;
            if r.depth == 0 {
                r.pool = None;
            }
        });
    }
}

/// Runs `f` with solver reuse on for this thread (see the module docs); nested scopes share
/// the outermost one's cache.
pub fn scoped<R>(f: impl FnOnce() -> R) -> R {
    REUSE.with(|r| {
        let mut r = r.borrow_mut();
        r.depth += 1;
        if r.pool.is_none() {
            r.pool = Some(Arc::default());
        }
    });
    let _scope = Scope;
    f()
}

/// The cache of this thread's scope (none outside a scope), for [`within`].
pub fn handle() -> Handle {
    Handle(REUSE.with(|r| r.borrow().pool.clone()))
}

/// Runs `f` on this thread inside the scope `h` came from, this thread's own scope restored
/// afterwards; as [`scoped`] when `h` is none (it came from outside any scope).
pub fn within<R>(h: &Handle, f: impl FnOnce() -> R) -> R {
    let Some(pool) = &h.0 else {
        return scoped(f);
    };
    let saved = REUSE.with(|r| {
        std::mem::replace(
            &mut *r.borrow_mut(),
            Reuse {
                depth: 1,
                pool: Some(pool.clone()),
            },
        )
    });
    /// Restores the thread's own scope when dropped (also on unwinding).
    struct Restore(Reuse);
    impl Drop for Restore {
        fn drop(&mut self) {
            REUSE.with(|r| *r.borrow_mut() = std::mem::take(&mut self.0));
        }
    }
    let _restore = Restore(saved);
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
    let pool = handle().0.filter(|_| !settings.equilibrate_enable);
    // A poisoned cache (a panic while it was locked) is only a lost cache: solve without it.
    let take = |pool: &Mutex<Pool>| {
        let mut pool = pool.lock().ok()?;
        let i = pool
            .slots
            .iter()
            .enumerate()
            .filter(|(_, s)| s.pattern.is_of(socp) && near(s.tf, tf))
            .min_by(|(_, x), (_, y)| (x.tf - tf).abs().total_cmp(&(y.tf - tf).abs()))
            .map(|(i, _)| i)?;
        Some(pool.slots.remove(i))
    };
    let put = |pool: &Mutex<Pool>, slot: Slot, reused: bool| {
        if let Ok(mut pool) = pool.lock() {
            pool.cache(slot);
            pool.reused += usize::from(reused);
        }
    };
    if let Some(pool) = &pool
        && let Some(mut slot) = take(pool)
    {
        let s = &mut slot.solver;
        let updated = s.update_P(&p.nzval).is_ok()
            && s.update_A(&a.nzval).is_ok()
            && s.update_q(&socp.q).is_ok()
            && s.update_b(&socp.b).is_ok()
            && s.update_settings(settings.clone()).is_ok();
        if updated {
            solve_with_call_off(s);
            let out = read(s);
            put(pool, slot, true);
            return Ok(out);
        }
    }
    let mut solver =
        DefaultSolver::new(p, &socp.q, a, &socp.b, cones, settings).map_err(|e| e.to_string())?;
    solve_with_call_off(&mut solver);
    let out = read(&solver);
    if let Some(pool) = &pool {
        let slot = Slot {
            pattern: Pattern::of(socp),
            tf,
            solver,
        };
        put(pool, slot, false);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Config;
    use crate::problem::{Problem, Theta};
    use crate::solve::{FixedOutcome, solve_fixed_tf_kept};

    /// `count` of this thread's cache (0 outside a scope).
    fn of_pool(count: impl Fn(&Pool) -> usize) -> usize {
        REUSE.with(|r| {
            r.borrow()
                .pool
                .as_ref()
                .map_or(0, |p| p.lock().map_or(0, |p| count(&p)))
        })
    }

    /// Solvers in this thread's cache.
    fn cached() -> usize {
        of_pool(|p| p.slots.len())
    }

    /// Solves answered by a cached solver so far in this thread's scope.
    fn reused() -> usize {
        of_pool(|p| p.reused)
    }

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
                (a, (cached(), reused()))
            });
            if reuses {
                assert_eq!(counts, (1, 1), "the second solve reused the first's solver");
            } else {
                assert_eq!(counts, (0, 0), "nothing cached with equilibration on");
            }
            assert_eq!(reused, new);
        }
    }

    /// Work handed to another thread with the scope's [`handle`] caches into, and reuses from,
    /// the scope's cache: the nominal problem solved at 50 s on a second thread, then at 49.5 s
    /// on this one, is one new solver and one reuse, the answer bit for bit a new solver's; the
    /// other thread's own scope is none after [`within`].
    #[test]
    fn work_on_another_thread_shares_the_scopes_cache() {
        let cfg = Config::default();
        let theta = Theta::nominal().validate(&cfg.limits).expect("valid");
        let p = Problem::new(&cfg, &theta);
        let sc = cfg.divert_solver();
        assert!(
            !sc.equilibrate,
            "the divert's solves are the ones handed to other threads"
        );
        let fuel = |tf: f64| match solve_fixed_tf_kept(&p, tf, None, &sc, 10.0) {
            FixedOutcome::Optimal(s) => s.fuel_kg,
            other => panic!("optimal expected, got {other:?}"),
        };
        let new = fuel(49.5);
        let (reused_fuel, counts) = scoped(|| {
            let h = handle();
            std::thread::scope(|t| {
                t.spawn(|| {
                    within(&h, || fuel(50.0));
                    assert_eq!(
                        REUSE.with(|r| r.borrow().depth),
                        0,
                        "the thread's own scope back"
                    );
                });
            });
            (fuel(49.5), (cached(), reused()))
        });
        assert_eq!(
            counts,
            (1, 1),
            "the second solve reused the other thread's solver"
        );
        assert_eq!(reused_fuel, new);
    }

    /// A fork counts while its scope keeps nothing warm, and adopting it gives the scope the
    /// warm point its solve kept in the copy: what that solve would have left in the scope.
    #[test]
    fn a_fork_counts_only_while_its_scope_keeps_nothing_warm() {
        let cfg = Config::default();
        let theta = Theta::nominal().validate(&cfg.limits).expect("valid");
        let p = Problem::new(&cfg, &theta);
        let socp = crate::problem::assemble::assemble(&p, 50.0, None);
        let (n, m) = (socp.q.len(), socp.b.len());
        let (x, z, s) = (vec![1.0; n], vec![2.0; m], vec![3.0; m]);
        scoped(|| {
            let f = fork();
            assert!(f.current());
            within(&f.handle(), || keep_warm(&socp, &x, &z, &s));
            assert!(f.current(), "the copy's warm point is not the scope's");
            assert!(
                warm_point(&socp).is_none(),
                "nothing warm in the scope before adopting"
            );
            f.adopt();
            let adopted = warm_point(&socp).expect("adopted");
            assert_eq!(
                (adopted.x, adopted.z, adopted.s),
                (x.clone(), z.clone(), s.clone())
            );
            let g = fork();
            keep_warm(&socp, &x, &z, &s);
            assert!(!g.current(), "the scope kept a warm point after the fork");
        });
    }

    /// Reuse is off outside a scope, on inside, and the cache is gone after the scope.
    #[test]
    fn the_cache_lives_only_inside_the_outermost_scope() {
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
