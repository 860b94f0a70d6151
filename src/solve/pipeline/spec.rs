//! Speculative reduced solves on an idle core (`tpdg.speculate`).
//!
//! The pipeline's slow answers are chains of reduced solves where each waits for the one before:
//! a candidate final time found infeasible, then the next; the coarse check's steps up to the
//! feasible edge; the final-time correction's steps toward a final time without an answer.
//! Where a solve fails, the next one is known before it is solved: it is what the chain asks
//! for after a failure. While a core is idle, that next solve starts on it at once ([`Ahead`]),
//! so a failure costs the longer of the two solves instead of their sum.
//!
//! **The same answers.** A speculative solve runs from a [`reuse::fork`] of the request's scope
//! (its warm points when the speculation started), and counts only when the pipeline then asks
//! for exactly that solve (the same final time, mask and settings) while the fork is still
//! current (no warm point was kept in the scope since: the solve it ran beside left nothing
//! warm, as a failure does); its warm point is then adopted. So its outcome is bit for bit the
//! one the pipeline would have computed itself, and the answer, its solves and its path are
//! the same with or without speculation (`tests/pipeline.rs`,
//! `speculation_changes_the_time_only`). A speculation that is not asked for is dropped, and a
//! solve of it already running is called off at its next iteration ([`reuse::with_call_off`]).
//!
//! **Only on idle cores.** A process-wide count of threads busy with T-PDG answers and of
//! wanted speculations ([`Busy`]; one called off counts no more) gates each start: under load
//! (the service's workers on every core) nothing is speculated, and throughput is what it was.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, OnceLock};

use super::Run;
use crate::config::SolverConfig;
use crate::problem::Problem;
use crate::solve::fixed::{FixedOutcome, solve_fixed_tf_kept, solve_fixed_tf_reduced};
use crate::solve::reuse::{self, Fork};

/// Threads busy with a T-PDG answer or a speculative solve.
static BUSY: AtomicUsize = AtomicUsize::new(0);

/// Counts its thread in [`BUSY`] while it lives (a T-PDG answer, a speculative solve).
pub(crate) struct Busy;

impl Busy {
    /// Counts this thread busy until the guard drops.
    pub(crate) fn enter() -> Busy {
        BUSY.fetch_add(1, Ordering::SeqCst);
        Busy
    }
}

impl Drop for Busy {
    fn drop(&mut self) {
        BUSY.fetch_sub(1, Ordering::SeqCst);
    }
}

/// Cores this process may use (what the OS reports, at least one).
fn cores() -> usize {
    static CORES: OnceLock<usize> = OnceLock::new();
    *CORES.get_or_init(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

/// Whether a core is idle: fewer busy threads than cores, counting `waiting` busy threads as
/// idle (a caller about to wait for a speculation already running).
fn idle_core(waiting: usize) -> bool {
    BUSY.load(Ordering::SeqCst).saturating_sub(waiting) < cores()
}

/// Runs `job` on the speculation thread (started at the first call): one thread that sleeps on
/// its queue, not rayon's pool, whose idle workers spin for a while after each job and take
/// the core from the solve beside it.
fn spawn(job: impl FnOnce() + Send + 'static) {
    type Task = Box<dyn FnOnce() + Send>;
    static QUEUE: OnceLock<Mutex<std::sync::mpsc::Sender<Task>>> = OnceLock::new();
    let queue = QUEUE.get_or_init(|| {
        let (tx, rx) = std::sync::mpsc::channel::<Task>();
        std::thread::Builder::new()
            .name("tpdg-speculate".into())
            .spawn(move || {
                for task in rx {
                    task();
                }
            })
            .expect("the speculation thread starts");
        Mutex::new(tx)
    });
    let sent = queue
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .send(Box::new(job));
    // The thread is gone only if a job panicked past its catch: the job then stays pending,
    // and the pipeline solves it itself.
    drop(sent);
}

/// What a solve is of: a speculative one stands for the one the pipeline asks for only when
/// they agree on all of it (the final time to the bit: both come from the same arithmetic).
#[derive(Clone, PartialEq)]
pub(super) struct Key {
    /// Final time, s.
    pub tf: f64,
    /// The reduced problem's mask (none: every entry, as the coarse check's problems).
    pub keep: Option<Vec<bool>>,
    /// Nodes of the problem (the coarse check's grid or the request's).
    pub nodes: usize,
    /// Whether the solve needs no verdict (`SolverConfig::warm_verdict_optional`).
    pub verdict_optional: bool,
}

impl Key {
    /// Whether this is the key of a solve of `tf` with `keep` on `nodes` nodes.
    fn is(&self, tf: f64, keep: Option<&[bool]>, nodes: usize, verdict_optional: bool) -> bool {
        self.tf.to_bits() == tf.to_bits()
            && self.keep.as_deref() == keep
            && self.nodes == nodes
            && self.verdict_optional == verdict_optional
    }
}

/// A speculative solve's job, run once by whichever thread takes it.
type Job = Box<dyn FnOnce() -> FixedOutcome + Send>;

/// Where a speculative solve stands.
enum State {
    /// Not taken up by a core yet.
    Pending(Job),
    /// Being solved.
    Running,
    /// Solved.
    Done(FixedOutcome),
    /// Its solve panicked: the pipeline solves it itself (and meets the panic there).
    Panicked,
    /// Not wanted: a core that takes it up skips it, a result is thrown away.
    Dropped,
}

/// A speculative solve and its result, shared with the core that solves it.
struct Cell {
    state: Mutex<State>,
    done: Condvar,
    /// Calls the solve off when the speculation is dropped ([`reuse::with_call_off`]).
    off: Arc<AtomicBool>,
}

impl Cell {
    fn lock(&self) -> MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// A reduced solve started ahead of the pipeline's asking, on the speculation thread.
pub(super) struct Ahead {
    key: Key,
    cell: Arc<Cell>,
    fork: Option<Fork>,
    /// A wanted speculation holds a core; one dropped is called off and holds none.
    _busy: Busy,
}

impl Ahead {
    /// Starts `solve` (the solve of `key`) on the speculation thread inside a fork of this
    /// thread's scope, when a core is idle (`waiting` busy threads counted as idle); `None`
    /// otherwise.
    pub(super) fn start(
        key: Key,
        waiting: usize,
        solve: impl FnOnce() -> FixedOutcome + Send + 'static,
    ) -> Option<Ahead> {
        if !idle_core(waiting) {
            return None;
        }
        let fork = reuse::fork();
        let scope = fork.handle();
        let off = Arc::new(AtomicBool::new(false));
        let flag = off.clone();
        let job: Job =
            Box::new(move || reuse::with_call_off(flag, || reuse::within(&scope, solve)));
        let cell = Arc::new(Cell {
            state: Mutex::new(State::Pending(job)),
            done: Condvar::new(),
            off,
        });
        let shared = cell.clone();
        spawn(move || {
            let job = {
                let mut state = shared.lock();
                match std::mem::replace(&mut *state, State::Running) {
                    State::Pending(job) => job,
                    other => {
                        *state = other;
                        return;
                    }
                }
            };
            let out = std::panic::catch_unwind(std::panic::AssertUnwindSafe(job));
            let mut state = shared.lock();
            if matches!(*state, State::Running) {
                *state = out.map_or(State::Panicked, State::Done);
                shared.done.notify_all();
            }
        });
        Some(Ahead {
            key,
            cell,
            fork: Some(fork),
            _busy: Busy::enter(),
        })
    }

    /// Whether this is the solve of `tf` with `keep` on `nodes` nodes, already running.
    pub(super) fn running_for(
        &self,
        tf: f64,
        keep: Option<&[bool]>,
        nodes: usize,
        verdict_optional: bool,
    ) -> bool {
        self.key.is(tf, keep, nodes, verdict_optional)
            && matches!(*self.cell.lock(), State::Running)
    }

    /// Its outcome, when it is the solve of `tf` with `keep` on `nodes` nodes and still
    /// current (waiting for it, or solving it here when no core took it up), with its warm
    /// points adopted; `None` (it is dropped) otherwise.
    pub(super) fn claim(
        mut self,
        tf: f64,
        keep: Option<&[bool]>,
        nodes: usize,
        verdict_optional: bool,
    ) -> Option<FixedOutcome> {
        let fork = self.fork.take()?;
        if !(self.key.is(tf, keep, nodes, verdict_optional) && fork.current()) {
            return None;
        }
        let mut state = self.cell.lock();
        let out = loop {
            match std::mem::replace(&mut *state, State::Running) {
                State::Pending(job) => {
                    drop(state);
                    break job();
                }
                State::Done(out) => break out,
                State::Running => {
                    state = self
                        .cell
                        .done
                        .wait(state)
                        .unwrap_or_else(|e| e.into_inner())
                }
                State::Panicked | State::Dropped => return None,
            }
        };
        fork.adopt();
        Some(out)
    }
}

impl Drop for Ahead {
    fn drop(&mut self) {
        // A claimed solve has finished: calling it off then changes nothing.
        self.cell.off.store(true, Ordering::Relaxed);
        *self.cell.lock() = State::Dropped;
    }
}

impl Run<'_> {
    /// Starts the reduced solve of `tf` with `keep` ahead on an idle core ([`spec`]), when
    /// `tpdg.speculate`: the solve a failure of the one the caller asks for next (`asked`, with
    /// the same mask and `verdict_optional`) would call for.
    pub(super) fn speculate(&mut self, tf: f64, keep: &[bool], verdict_optional: bool, asked: f64) {
        if !self.problem.config.tpdg.speculate || self.expired() {
            return;
        }
        let problem = self
            .shared
            .get_or_insert_with(|| Arc::new(self.problem.clone()))
            .clone();
        let solver = SolverConfig {
            warm_verdict_optional: verdict_optional,
            ..self.problem.config.reduced_solver()
        };
        let (n, limit, mask) = (self.problem.n, self.time_limit(), keep.to_vec());
        let key = Key {
            tf,
            keep: Some(mask.clone()),
            nodes: n,
            verdict_optional,
        };
        self.ahead.push(key, asked, move || {
            solve_reduced(&problem, tf, &mask, &solver, limit)
        });
    }

    /// The final time [`Run::try_candidates`] tries after `candidates[i]` when that one is
    /// certified infeasible at its first solve (`defers`: it defers candidates between two
    /// infeasible final times; `stop_after` and `attempts` as there): the solve to speculate on.
    pub(super) fn next_candidate(
        &self,
        candidates: &[f64],
        i: usize,
        defers: bool,
        stop_after: Option<usize>,
        attempts: usize,
    ) -> Option<f64> {
        let infeasible = self.infeasible_at.len() + 1;
        if stop_after.is_some_and(|most| infeasible >= most) && infeasible == attempts {
            return None;
        }
        let at = || self.infeasible_at.iter().copied().chain([candidates[i]]);
        let between = |c: f64| at().any(|f| f < c) && at().any(|f| f > c);
        candidates[i + 1..]
            .iter()
            .copied()
            .find(|&c| !(defers && between(c)))
    }
}

/// One reduced solve of `problem` at `tf` with `keep`, with the fuel slope when the final-time
/// correction is on (one assembly; only the correction uses it).
pub(super) fn solve_reduced(
    problem: &Problem,
    tf: f64,
    keep: &[bool],
    solver: &SolverConfig,
    time_limit_s: f64,
) -> FixedOutcome {
    if problem.config.tpdg.tf_correction {
        solve_fixed_tf_reduced(problem, tf, keep, solver, time_limit_s)
    } else {
        solve_fixed_tf_kept(problem, tf, Some(keep), solver, time_limit_s)
    }
}

/// A request's speculative solves, in the rounds of its chains: each round starts at most one
/// (the solve a failure of the round's own would call for next, [`Queue::push`]) and then asks
/// for the round's solve ([`Queue::take`]), which takes a speculation of it from an earlier
/// round when there is one. What a round did not ask for, other than its own speculation, is
/// dropped.
#[derive(Default)]
pub(super) struct Queue {
    /// Speculations with the round that started each.
    ahead: Vec<(u64, Ahead)>,
    /// The current round.
    round: u64,
}

impl Queue {
    /// Starts `solve`, the solve of `key`, ahead, when a core is idle (this round's asked-for
    /// solve, at `asked_tf` with `key`'s mask, grid and verdict, counted idle when a
    /// speculation of it is already running: the thread waits for it).
    pub(super) fn push(
        &mut self,
        key: Key,
        asked_tf: f64,
        solve: impl FnOnce() -> FixedOutcome + Send + 'static,
    ) {
        let waiting = self
            .ahead
            .iter()
            .filter(|(_, a)| {
                a.running_for(
                    asked_tf,
                    key.keep.as_deref(),
                    key.nodes,
                    key.verdict_optional,
                )
            })
            .count();
        if let Some(a) = Ahead::start(key, waiting, solve) {
            self.ahead.push((self.round, a));
        }
    }

    /// The outcome of the round's solve of `tf` with `keep` on `nodes` nodes when a
    /// speculation has it ([`Ahead::claim`]), else `None` (the caller solves it); ends the round.
    pub(super) fn take(
        &mut self,
        tf: f64,
        keep: Option<&[bool]>,
        nodes: usize,
        verdict_optional: bool,
    ) -> Option<FixedOutcome> {
        let round = self.round;
        self.round += 1;
        let at = self
            .ahead
            .iter()
            .position(|(_, a)| a.key.is(tf, keep, nodes, verdict_optional));
        let claimed = at.map(|i| self.ahead.remove(i).1);
        self.ahead.retain(|(r, _)| *r == round);
        claimed.and_then(|a| a.claim(tf, keep, nodes, verdict_optional))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn failed(why: &str) -> FixedOutcome {
        FixedOutcome::Failed { reason: why.into() }
    }

    fn key(tf: f64) -> Key {
        Key {
            tf,
            keep: None,
            nodes: 12,
            verdict_optional: false,
        }
    }

    /// The reason of a `Failed` outcome; `None` when there is no outcome.
    fn reason(out: Option<FixedOutcome>) -> Option<String> {
        out.map(|o| match o {
            FixedOutcome::Failed { reason } => reason,
            other => panic!("a failure expected, got {other:?}"),
        })
    }

    /// Started regardless of the process's other threads (`waiting` covers them all).
    fn ahead(key: Key, solve: impl FnOnce() -> FixedOutcome + Send + 'static) -> Ahead {
        Ahead::start(key, usize::MAX, solve).expect("started")
    }

    #[test]
    fn a_speculation_answers_only_the_solve_it_is_of() {
        let a = ahead(key(10.0), || failed("at 10 s"));
        assert_eq!(
            reason(a.claim(10.0, None, 12, false)).as_deref(),
            Some("at 10 s")
        );
        // Another final time (by one ulp), grid, verdict or mask: not this solve.
        let other = [
            (f64::from_bits(10.0f64.to_bits() + 1), None, 12, false),
            (10.0, None, 50, false),
            (10.0, None, 12, true),
            (10.0, Some(&[true, false][..]), 12, false),
        ];
        for (tf, keep, nodes, verdict_optional) in other {
            let a = ahead(key(10.0), || failed("at 10 s"));
            assert_eq!(reason(a.claim(tf, keep, nodes, verdict_optional)), None);
        }
    }

    #[test]
    fn a_speculation_that_panicked_leaves_the_solve_to_its_caller() {
        let a = ahead(key(1.0), || panic!("a solver bug"));
        // Wait until the speculation thread took the job (the caller runs a pending one itself,
        // and would meet the panic there, as without speculation).
        while matches!(*a.cell.lock(), State::Pending(_) | State::Running) {
            std::thread::yield_now();
        }
        assert!(a.claim(1.0, None, 12, false).is_none());
    }
}
