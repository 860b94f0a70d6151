//! Prometheus metrics, all prefixed `tpdg_` and in base units (seconds).
//!
//! - `tpdg_phase_seconds{phase}`: histogram per pipeline phase (`predict`, `reduced_solve`,
//!   `guard`, `repair`, `refine`, `fallback`, `total`), buckets 0.5 ms .. 2.5 s around the 1 s
//!   budget.
//! - `tpdg_requests_total{path, status}`: answered solves by path taken and verdict.
//! - `tpdg_over_budget_total`: answers whose total time exceeded `server.budget_ms`.
//! - `tpdg_http_errors_total{code}`: error responses by error code.
//! - `tpdg_in_flight`, `tpdg_queue_depth`: requests being handled, jobs waiting for a worker.
//! - `tpdg_degraded`: 1 when serving without models (full search only).

use prometheus::{
    Encoder, Histogram, HistogramOpts, HistogramVec, IntCounter, IntCounterVec, IntGauge, Opts,
    Registry, TextEncoder,
};

use crate::solve::Timings;

/// Histogram buckets, seconds.
pub const BUCKETS: [f64; 13] = [
    0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 1.5, 2.5,
];

/// The service's metrics and their registry.
pub struct Metrics {
    registry: Registry,
    phase: HistogramVec,
    /// Answered solves by path and status.
    pub requests: IntCounterVec,
    /// Answers over the budget.
    pub over_budget: IntCounter,
    /// Error responses by code.
    pub errors: IntCounterVec,
    /// Requests being handled.
    pub in_flight: IntGauge,
    /// Jobs waiting for a worker.
    pub queue_depth: IntGauge,
    /// 1 when degraded.
    pub degraded: IntGauge,
}

impl Metrics {
    /// Creates and registers every metric.
    pub fn new() -> Self {
        let registry = Registry::new();
        let phase = HistogramVec::new(
            HistogramOpts::new("tpdg_phase_seconds", "Time per pipeline phase")
                .buckets(BUCKETS.to_vec()),
            &["phase"],
        )
        .expect("valid histogram");
        let requests = IntCounterVec::new(
            Opts::new("tpdg_requests_total", "Answered solves by path and status"),
            &["path", "status"],
        )
        .expect("valid counter");
        let over_budget = IntCounter::new(
            "tpdg_over_budget_total",
            "Answers slower than the guidance budget",
        )
        .expect("valid");
        let errors = IntCounterVec::new(
            Opts::new("tpdg_http_errors_total", "Error responses by code"),
            &["code"],
        )
        .expect("valid counter");
        let in_flight = IntGauge::new("tpdg_in_flight", "Requests being handled").expect("valid");
        let queue_depth =
            IntGauge::new("tpdg_queue_depth", "Jobs waiting for a solver worker").expect("valid");
        let degraded =
            IntGauge::new("tpdg_degraded", "1 when serving without models").expect("valid");
        for c in [
            Box::new(phase.clone()) as Box<dyn prometheus::core::Collector>,
            Box::new(requests.clone()),
            Box::new(over_budget.clone()),
            Box::new(errors.clone()),
            Box::new(in_flight.clone()),
            Box::new(queue_depth.clone()),
            Box::new(degraded.clone()),
        ] {
            registry.register(c).expect("unique metric names");
        }
        Metrics {
            registry,
            phase,
            requests,
            over_budget,
            errors,
            in_flight,
            queue_depth,
            degraded,
        }
    }

    fn phase(&self, name: &str) -> Histogram {
        self.phase.with_label_values(&[name])
    }

    /// Records one answered solve.
    pub fn record(&self, path: &str, status: &str, t: &Timings, budget_ms: u64) {
        for (name, ms) in [
            ("predict", t.predict),
            ("reduced_solve", t.reduced_solve),
            ("guard", t.guard),
            ("repair", t.repair),
            ("refine", t.refine),
            ("fallback", t.fallback),
        ] {
            if ms > 0.0 {
                self.phase(name).observe(ms / 1e3);
            }
        }
        self.phase("total").observe(t.total / 1e3);
        self.requests.with_label_values(&[path, status]).inc();
        if t.total > budget_ms as f64 {
            self.over_budget.inc();
        }
    }

    /// The text exposition format.
    pub fn render(&self) -> String {
        let mut buf = Vec::new();
        TextEncoder::new()
            .encode(&self.registry.gather(), &mut buf)
            .expect("encode metrics");
        String::from_utf8(buf).expect("utf-8 metrics")
    }
}

impl Default for Metrics {
    fn default() -> Self {
        Self::new()
    }
}
