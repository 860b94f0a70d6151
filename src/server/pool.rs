//! The solver pool: a fixed set of OS threads fed by a bounded queue.
//!
//! Solves and inference never run on the async workers. A request takes a queue slot or is
//! refused at once (the handler answers 503 with `Retry-After`), so overload never builds an
//! unbounded backlog. A panicking job is caught on its worker, reported to its caller as an
//! error, and the worker lives on.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::Arc;
use std::sync::atomic::{AtomicI64, Ordering};

use crossbeam_channel::{Sender, TrySendError, bounded};
use tokio::sync::oneshot;

type Job = Box<dyn FnOnce() + Send + 'static>;

/// The queue was full: the caller should answer 503.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct QueueFull;

/// A job panicked; the message is logged, not sent to clients.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct JobPanicked(pub String);

/// Bounded worker pool.
pub struct Pool {
    tx: Option<Sender<Job>>,
    workers: Vec<std::thread::JoinHandle<()>>,
    queued: Arc<AtomicI64>,
    size: usize,
}

impl Pool {
    /// Starts `workers` threads (0 = one per core) sharing a queue of `queue` slots.
    pub fn new(workers: usize, queue: usize) -> Self {
        let size = if workers == 0 {
            std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1)
        } else {
            workers
        };
        let (tx, rx) = bounded::<Job>(queue);
        let queued = Arc::new(AtomicI64::new(0));
        let workers = (0..size)
            .map(|i| {
                let rx = rx.clone();
                let queued = queued.clone();
                std::thread::Builder::new()
                    .name(format!("tpdg-solver-{i}"))
                    .spawn(move || {
                        while let Ok(job) = rx.recv() {
                            queued.fetch_sub(1, Ordering::SeqCst);
                            job();
                        }
                    })
                    .expect("spawn solver thread")
            })
            .collect();
        Pool {
            tx: Some(tx),
            workers,
            queued,
            size,
        }
    }

    /// Number of worker threads.
    pub fn size(&self) -> usize {
        self.size
    }

    /// Jobs waiting for a worker.
    pub fn queued(&self) -> i64 {
        self.queued.load(Ordering::SeqCst)
    }

    /// Queues `f`; the receiver yields its result (or the panic) when a worker has run it.
    pub fn submit<T, F>(&self, f: F) -> Result<oneshot::Receiver<Result<T, JobPanicked>>, QueueFull>
    where
        T: Send + 'static,
        F: FnOnce() -> T + Send + 'static,
    {
        let (reply, rx) = oneshot::channel();
        let job: Job = Box::new(move || {
            let out = catch_unwind(AssertUnwindSafe(f)).map_err(|p| {
                let msg = p
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| p.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "panic".into());
                JobPanicked(msg)
            });
            let _ = reply.send(out);
        });
        self.queued.fetch_add(1, Ordering::SeqCst);
        let tx = self.tx.as_ref().expect("pool is running");
        match tx.try_send(job) {
            Ok(()) => Ok(rx),
            Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                self.queued.fetch_sub(1, Ordering::SeqCst);
                Err(QueueFull)
            }
        }
    }
}

impl Drop for Pool {
    /// Closes the queue and waits for the workers to finish what they hold.
    fn drop(&mut self) {
        self.tx.take();
        for w in self.workers.drain(..) {
            let _ = w.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refuses_beyond_workers_plus_queue_and_survives_panics() {
        let pool = Pool::new(1, 1);
        let (gate_tx, gate_rx) = crossbeam_channel::bounded::<()>(0);
        let busy = pool.submit(move || gate_rx.recv().is_ok()).unwrap();
        // Wait until the worker holds the first job, so the queue slot is free.
        while pool.queued() > 0 {
            std::thread::yield_now();
        }
        let waiting = pool.submit(|| 2).unwrap();
        assert_eq!(pool.submit(|| 3).unwrap_err(), QueueFull);
        gate_tx.send(()).unwrap();
        assert_eq!(busy.blocking_recv().unwrap(), Ok(true));
        assert_eq!(waiting.blocking_recv().unwrap(), Ok(2));
        let boom = pool.submit(|| -> i32 { panic!("solver bug") }).unwrap();
        assert_eq!(
            boom.blocking_recv().unwrap(),
            Err(JobPanicked("solver bug".into()))
        );
        assert_eq!(pool.submit(|| 4).unwrap().blocking_recv().unwrap(), Ok(4));
    }
}
