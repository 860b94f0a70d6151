//! How many solves (T-PDG answers and full searches) this process runs at this moment, and
//! whether it has lately run two at once.
//!
//! Why: an answer on an otherwise idle machine may spend a second core on itself (the two
//! strategy models side by side, `models.parallel`), which takes a tenth of a millisecond off
//! its latency; on a busy service that core belongs to another request's solve (or to the
//! client's own process on a shared machine), and taking it costs throughput. A count of the
//! solves running now is not enough to tell: under a closed loop of two connections one
//! request is often between round trips while the other solves. So a solve counts as alone
//! only when no two solves overlapped for [`QUIET`]: a service answering one client (a
//! simulator re-planning, an engineer with curl) is; one under load is not.

use std::sync::OnceLock;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// How long after two solves last overlapped the process counts as busy.
pub const QUIET: Duration = Duration::from_millis(200);

static RUNNING: AtomicUsize = AtomicUsize::new(0);
/// Microseconds since [`epoch`] when a solve last started beside another; `u64::MAX`: never.
static LAST_OVERLAP_US: AtomicU64 = AtomicU64::new(u64::MAX);

fn epoch() -> Instant {
    static EPOCH: OnceLock<Instant> = OnceLock::new();
    *EPOCH.get_or_init(Instant::now)
}

fn now_us() -> u64 {
    u64::try_from(epoch().elapsed().as_micros()).unwrap_or(u64::MAX - 1)
}

/// Counts one solve for as long as it lives (held by `solve_tpdg` and `solve_full`).
#[derive(Debug)]
pub struct Running(());

impl Running {
    /// Counts a solve that starts now.
    pub fn start() -> Self {
        if RUNNING.fetch_add(1, Ordering::Relaxed) >= 1 {
            LAST_OVERLAP_US.store(now_us(), Ordering::Relaxed);
        }
        Running(())
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        RUNNING.fetch_sub(1, Ordering::Relaxed);
    }
}

/// Solves running in this process now (the caller's own included when it holds a [`Running`]).
pub fn running() -> usize {
    RUNNING.load(Ordering::Relaxed)
}

/// The cores this process may use (`std::thread::available_parallelism`, 1 when unknown).
pub fn cores() -> usize {
    static CORES: OnceLock<usize> = OnceLock::new();
    *CORES.get_or_init(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

/// Whether two solves ran at once within the last [`QUIET`].
pub fn busy_lately() -> bool {
    let last = LAST_OVERLAP_US.load(Ordering::Relaxed);
    last != u64::MAX && now_us().saturating_sub(last) < QUIET.as_micros() as u64
}

/// Whether a core is idle for a second thread of the calling solve: the process has more
/// cores than solves running, and no two solves overlapped within the last [`QUIET`].
pub fn spare_core() -> bool {
    running() < cores() && !busy_lately()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_solve_counts_while_its_guard_lives() {
        // Other tests of this binary may run solves at the same time, so the count is only
        // known from below: each live guard adds one.
        let a = Running::start();
        assert!(running() >= 1);
        {
            let _b = Running::start();
            assert!(running() >= 2);
        }
        // Two guards at once: an overlap, so no core counts as spare for a while.
        assert!(busy_lately());
        assert!(!spare_core());
        drop(a);
        assert!(cores() >= 1);
    }
}
