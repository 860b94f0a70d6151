//! The solver pool: a fixed set of OS threads fed by two bounded queues (lanes), with
//! admission by deadline.
//!
//! Solves and inference never run on the async workers. A request is admitted only when its
//! expected completion (the work queued ahead of it in its lane, from recent service times,
//! plus its own) fits its deadline; otherwise it is refused at once (503 with a `Retry-After`
//! from the queue), so the service never spends its cores on answers nobody will wait for.
//!
//! The **fast** lane carries T-PDG requests (milliseconds, a full search only on fallback),
//! the **full** lane full searches (hundreds of milliseconds). Full work may occupy at most
//! `full_workers` threads, and every thread takes waiting fast work first, so a flood of full
//! searches cannot make a T-PDG answer wait behind them (with one worker in all, it waits for
//! at most the search that is running). A panicking job is caught on its worker, reported to
//! its caller as an error, and the worker lives on.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicI64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use crossbeam_channel::{Receiver, Sender, TrySendError, bounded, select};
use tokio::sync::oneshot;

type Job = Box<dyn FnOnce() + Send + 'static>;

/// Which queue a job waits in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Lane {
    /// T-PDG requests (the fast path, with its fallback).
    Fast,
    /// Full searches asked for directly.
    Full,
}

impl Lane {
    /// The metric label (`fast`, `full`).
    pub fn as_str(self) -> &'static str {
        match self {
            Lane::Fast => "fast",
            Lane::Full => "full",
        }
    }

    fn index(self) -> usize {
        match self {
            Lane::Fast => 0,
            Lane::Full => 1,
        }
    }
}

/// Why a job was not admitted: the caller answers 503 with `Retry-After`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Refused {
    /// Expected time until the lane could take the job, s (for `Retry-After`).
    pub retry_after_s: f64,
    /// The completion time the estimate expected, s from now.
    pub expected_s: f64,
    /// True when the lane's queue was simply full (otherwise: the deadline would pass).
    pub queue_full: bool,
}

impl Refused {
    /// Why, as a metric label: `queue_full` or `deadline`.
    pub fn reason(&self) -> &'static str {
        if self.queue_full {
            "queue_full"
        } else {
            "deadline"
        }
    }
}

/// A job panicked; the message is logged, not sent to clients.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct JobPanicked(pub String);

/// Recent service times of one lane: exponentially weighted mean and mean absolute deviation.
/// The estimate is `mean + deviation`: above the mean, so a lane of uniform jobs (a flood of
/// one full search) is not over-admitted, but not at the tail of a mixed lane, so a T-PDG
/// request (a few ms) is not refused for the lane's occasional fallback (a hundred ms or more).
#[derive(Debug, Clone, Copy)]
struct ServiceTime {
    mean_s: f64,
    dev_s: f64,
}

/// Weight of the newest observation.
const EWMA_WEIGHT: f64 = 0.1;

impl ServiceTime {
    fn observe(&mut self, s: f64) {
        let err = s - self.mean_s;
        self.mean_s += EWMA_WEIGHT * err;
        self.dev_s += EWMA_WEIGHT * (err.abs() - self.dev_s);
    }

    fn estimate_s(&self) -> f64 {
        self.mean_s + self.dev_s
    }
}

/// Counters of one lane, shared with the workers.
struct LaneState {
    queued: AtomicI64,
    running: AtomicI64,
    service: Mutex<ServiceTime>,
}

impl LaneState {
    fn new(prior_s: f64) -> Self {
        LaneState {
            queued: AtomicI64::new(0),
            running: AtomicI64::new(0),
            service: Mutex::new(ServiceTime {
                mean_s: prior_s,
                dev_s: 0.5 * prior_s,
            }),
        }
    }

    fn estimate_s(&self) -> f64 {
        self.service.lock().map_or(0.0, |s| s.estimate_s())
    }
}

/// A snapshot of one lane, for metrics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LaneSnapshot {
    /// Jobs waiting.
    pub queued: i64,
    /// Jobs running.
    pub running: i64,
    /// The service-time estimate admission uses, s.
    pub service_estimate_s: f64,
    /// Expected completion of a job admitted now, s.
    pub expected_s: f64,
}

/// How the pool is sized.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoolSettings {
    /// Worker threads (0 = one per core).
    pub workers: usize,
    /// Threads that may run full searches at once (0 = all but one, at least one).
    pub full_workers: usize,
    /// Jobs each lane may hold waiting.
    pub queue: usize,
    /// Service-time estimates before any job has run, s: fast lane, full lane.
    pub prior_s: [f64; 2],
}

/// Bounded two-lane worker pool.
pub struct Pool {
    tx: Option<[Sender<Job>; 2]>,
    workers: Vec<std::thread::JoinHandle<()>>,
    lanes: Arc<[LaneState; 2]>,
    size: usize,
    full_workers: usize,
}

/// Runs fast work first: waiting fast jobs, else whichever lane has work.
fn general_worker(fast: Receiver<Job>, full: Receiver<Job>) {
    loop {
        if let Ok(job) = fast.try_recv() {
            job();
            continue;
        }
        let job = select! {
            recv(fast) -> j => j,
            recv(full) -> j => j,
        };
        match job {
            Ok(job) => job(),
            // A closed lane ends the worker once the other is closed too (shutdown).
            Err(_) => match fast.recv() {
                Ok(job) => job(),
                Err(_) => {
                    while let Ok(job) = full.recv() {
                        job();
                    }
                    return;
                }
            },
        }
    }
}

impl Pool {
    /// Starts the workers: `full_workers` of them take both lanes (fast first), the others
    /// the fast lane only.
    pub fn new(s: PoolSettings) -> Self {
        let size = if s.workers == 0 {
            std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1)
        } else {
            s.workers
        };
        let full_workers = match s.full_workers {
            0 => size.saturating_sub(1).max(1),
            n => n.min(size),
        };
        let (fast_tx, fast_rx) = bounded::<Job>(s.queue);
        let (full_tx, full_rx) = bounded::<Job>(s.queue);
        let lanes = Arc::new([LaneState::new(s.prior_s[0]), LaneState::new(s.prior_s[1])]);
        let workers = (0..size)
            .map(|i| {
                let (fast, full) = (fast_rx.clone(), full_rx.clone());
                let general = i < full_workers;
                std::thread::Builder::new()
                    .name(format!("tpdg-solver-{i}"))
                    .spawn(move || {
                        if general {
                            general_worker(fast, full);
                        } else {
                            while let Ok(job) = fast.recv() {
                                job();
                            }
                        }
                    })
                    .expect("spawn solver thread")
            })
            .collect();
        Pool {
            tx: Some([fast_tx, full_tx]),
            workers,
            lanes,
            size,
            full_workers,
        }
    }

    /// Number of worker threads.
    pub fn size(&self) -> usize {
        self.size
    }

    /// Threads that may run full searches at once.
    pub fn full_workers(&self) -> usize {
        self.full_workers
    }

    /// Jobs waiting for a worker, both lanes.
    pub fn queued(&self) -> i64 {
        self.lanes
            .iter()
            .map(|l| l.queued.load(Ordering::SeqCst))
            .sum()
    }

    /// Expected time from now until a job admitted to `lane` now would finish, and until it
    /// would start, s. Servers of the full lane: `full_workers`; of the fast lane: every
    /// worker not running a full search (all of them take fast work first). A job waits when
    /// every server is taken, for about (jobs ahead + 1) service times over the servers.
    fn expected(&self, lane: Lane) -> (f64, f64) {
        let me = &self.lanes[lane.index()];
        let service = me.estimate_s();
        let queued = me.queued.load(Ordering::SeqCst).max(0) as f64;
        let running = me.running.load(Ordering::SeqCst).max(0) as f64;
        let (servers, extra) = match lane {
            Lane::Full => (self.full_workers as f64, 0.0),
            Lane::Fast => {
                let full = &self.lanes[Lane::Full.index()];
                let busy = full.running.load(Ordering::SeqCst).max(0) as usize;
                let free = self.size.saturating_sub(busy);
                if free == 0 {
                    // One worker, running a full search: about half of one is left.
                    (1.0, 0.5 * full.estimate_s())
                } else {
                    (free as f64, 0.0)
                }
            }
        };
        let wait = if queued + running < servers {
            extra
        } else {
            extra + (queued + 1.0) * service / servers
        };
        (wait + service, wait)
    }

    /// Per-lane queue, running jobs and estimates, for metrics.
    pub fn snapshot(&self, lane: Lane) -> LaneSnapshot {
        let l = &self.lanes[lane.index()];
        LaneSnapshot {
            queued: l.queued.load(Ordering::SeqCst),
            running: l.running.load(Ordering::SeqCst),
            service_estimate_s: l.estimate_s(),
            expected_s: self.expected(lane).0,
        }
    }

    /// Whether a job for `lane` would be admitted now with `deadline`: the expected completion
    /// and wait, s, or the refusal. Cheap, so a handler can refuse before it builds the problem
    /// (under a flood most requests are refused; [`Pool::submit`] checks again).
    pub fn admit(&self, lane: Lane, deadline: Instant) -> Result<(f64, f64), Refused> {
        let (expected_s, wait_s) = self.expected(lane);
        let budget_s = deadline
            .saturating_duration_since(Instant::now())
            .as_secs_f64();
        if expected_s > budget_s {
            return Err(Refused {
                retry_after_s: wait_s,
                expected_s,
                queue_full: false,
            });
        }
        Ok((expected_s, wait_s))
    }

    /// Queues `f` on `lane` if its expected completion fits `deadline` (and the lane's queue
    /// has room); the receiver yields its result (or the panic) when a worker has run it.
    pub fn submit<T, F>(
        &self,
        lane: Lane,
        deadline: Instant,
        f: F,
    ) -> Result<oneshot::Receiver<Result<T, JobPanicked>>, Refused>
    where
        T: Send + 'static,
        F: FnOnce() -> T + Send + 'static,
    {
        let (expected_s, wait_s) = self.admit(lane, deadline)?;
        let lanes = self.lanes.clone();
        let (reply, rx) = oneshot::channel();
        let job: Job = Box::new(move || {
            let l = &lanes[lane.index()];
            l.queued.fetch_sub(1, Ordering::SeqCst);
            l.running.fetch_add(1, Ordering::SeqCst);
            let t = Instant::now();
            let out = catch_unwind(AssertUnwindSafe(f)).map_err(|p| {
                let msg = p
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| p.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "panic".into());
                JobPanicked(msg)
            });
            if let Ok(mut s) = l.service.lock() {
                s.observe(t.elapsed().as_secs_f64());
            }
            l.running.fetch_sub(1, Ordering::SeqCst);
            let _ = reply.send(out);
        });
        let l = &self.lanes[lane.index()];
        l.queued.fetch_add(1, Ordering::SeqCst);
        let tx = &self.tx.as_ref().expect("pool is running")[lane.index()];
        match tx.try_send(job) {
            Ok(()) => Ok(rx),
            Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                l.queued.fetch_sub(1, Ordering::SeqCst);
                Err(Refused {
                    retry_after_s: wait_s,
                    expected_s,
                    queue_full: true,
                })
            }
        }
    }
}

impl Drop for Pool {
    /// Closes the queues and waits for the workers to finish what they hold.
    fn drop(&mut self) {
        self.tx.take();
        for w in self.workers.drain(..) {
            let _ = w.join();
        }
    }
}

/// `Retry-After` in whole seconds for a refusal: the expected wait rounded up, at least 1.
pub fn retry_after_secs(r: &Refused) -> u32 {
    r.retry_after_s.ceil().clamp(1.0, 60.0) as u32
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    /// A deadline far enough away that admission never refuses for time.
    fn no_deadline() -> Instant {
        Instant::now() + Duration::from_secs(3600)
    }

    fn settings(workers: usize, full_workers: usize, queue: usize) -> PoolSettings {
        PoolSettings {
            workers,
            full_workers,
            queue,
            prior_s: [0.001, 0.001],
        }
    }

    #[test]
    fn refuses_beyond_workers_plus_queue_and_survives_panics() {
        let pool = Pool::new(settings(1, 1, 1));
        let (gate_tx, gate_rx) = crossbeam_channel::bounded::<()>(0);
        let busy = pool
            .submit(Lane::Fast, no_deadline(), move || gate_rx.recv().is_ok())
            .unwrap();
        // Wait until the worker holds the first job, so the queue slot is free.
        while pool.queued() > 0 {
            std::thread::yield_now();
        }
        let waiting = pool.submit(Lane::Fast, no_deadline(), || 2).unwrap();
        let full = pool.submit(Lane::Fast, no_deadline(), || 3).unwrap_err();
        assert!(full.queue_full);
        gate_tx.send(()).unwrap();
        assert_eq!(busy.blocking_recv().unwrap(), Ok(true));
        assert_eq!(waiting.blocking_recv().unwrap(), Ok(2));
        let boom = pool
            .submit(Lane::Full, no_deadline(), || -> i32 {
                panic!("solver bug")
            })
            .unwrap();
        assert_eq!(
            boom.blocking_recv().unwrap(),
            Err(JobPanicked("solver bug".into()))
        );
        let four = pool.submit(Lane::Full, no_deadline(), || 4).unwrap();
        assert_eq!(four.blocking_recv().unwrap(), Ok(4));
    }

    /// Two workers, one for full work: while full jobs hold it and queue, fast jobs still run
    /// at once on the other.
    #[test]
    fn fast_work_does_not_wait_behind_full_work() {
        let pool = Pool::new(settings(2, 1, 8));
        assert_eq!(pool.full_workers(), 1);
        let (gate_tx, gate_rx) = crossbeam_channel::bounded::<()>(0);
        let blocked = pool
            .submit(Lane::Full, no_deadline(), move || gate_rx.recv().is_ok())
            .unwrap();
        let queued_full = pool.submit(Lane::Full, no_deadline(), || 1).unwrap();
        for i in 0..5 {
            let fast = pool.submit(Lane::Fast, no_deadline(), move || i).unwrap();
            assert_eq!(fast.blocking_recv().unwrap(), Ok(i));
        }
        gate_tx.send(()).unwrap();
        assert_eq!(blocked.blocking_recv().unwrap(), Ok(true));
        assert_eq!(queued_full.blocking_recv().unwrap(), Ok(1));
    }

    /// A lane whose recent jobs took 50 ms refuses a job whose deadline is 20 ms away, and
    /// says how long to wait when work is queued ahead.
    #[test]
    fn admission_refuses_what_cannot_finish_before_its_deadline() {
        let pool = Pool::new(settings(1, 1, 8));
        for _ in 0..30 {
            let rx = pool
                .submit(Lane::Full, no_deadline(), || {
                    std::thread::sleep(Duration::from_millis(50))
                })
                .unwrap();
            rx.blocking_recv().unwrap().unwrap();
        }
        let est = pool.snapshot(Lane::Full).service_estimate_s;
        assert!((0.045..0.2).contains(&est), "estimate {est}");
        let soon = Instant::now() + Duration::from_millis(20);
        let r = pool.submit(Lane::Full, soon, || ()).unwrap_err();
        assert!(!r.queue_full && r.expected_s >= 0.045, "{r:?}");
        let later = Instant::now() + Duration::from_secs(2);
        pool.submit(Lane::Full, later, || ()).unwrap();
    }
}
