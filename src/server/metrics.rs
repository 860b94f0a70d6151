//! Prometheus metrics, all prefixed `tpdg_` and in base units (seconds).
//!
//! - `tpdg_phase_seconds{phase}`: histogram per pipeline phase (`predict`, `reduced_solve`,
//!   `guard`, `repair`, `refine`, `fallback`, `total`), buckets 20 us .. 2.5 s (sub-millisecond
//!   phases resolved, the 1 s budget bracketed).
//! - `tpdg_requests_total{path, status}`: answered solves by path taken and verdict.
//! - `tpdg_truncated_total{reason}`: verified answers of a search cut short (`deadline`,
//!   `max_solves`): safe trajectories not known to be optimal.
//! - `tpdg_over_budget_total`: answers whose total time exceeded `server.budget_ms`.
//! - `tpdg_http_errors_total{code}`: error responses by error code.
//! - `tpdg_in_flight`, `tpdg_queue_depth`: requests being handled, jobs waiting for a worker.
//! - `tpdg_lane_queue_depth{lane}`, `tpdg_lane_running{lane}`: per lane (`fast`: T-PDG,
//!   `full`: full searches); `tpdg_admission_service_seconds{lane}`: the service-time estimate
//!   admission uses; `tpdg_admission_expected_seconds{lane}`: expected completion of a request
//!   admitted now; `tpdg_refused_total{lane, reason}`: 503s (`deadline`, `queue_full`).
//! - `tpdg_connections`, `tpdg_connections_refused_total`: open HTTP connections, and those
//!   closed at once beyond `server.max_connections`.
//! - `tpdg_degraded`: 1 when serving without models (full search only).

use prometheus::{
    Encoder, GaugeVec, Histogram, HistogramOpts, HistogramVec, IntCounter, IntCounterVec, IntGauge,
    IntGaugeVec, Opts, Registry, TextEncoder,
};

use super::pool::{Lane, Pool};

use crate::solve::SolveResponse;

/// Histogram buckets, seconds: from 20 us, so that the sub-millisecond phases (the guard's tens
/// of microseconds, a prediction's fraction of a millisecond) have buckets of their own and the
/// quantiles Prometheus computes for them are not interpolation across [0, 0.5 ms], up to 2.5 s
/// around the 1 s budget.
pub const BUCKETS: [f64; 17] = [
    0.00002, 0.00005, 0.0001, 0.00025, 0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25,
    0.5, 1.0, 1.5, 2.5,
];

/// The service's metrics and their registry.
pub struct Metrics {
    registry: Registry,
    phase: HistogramVec,
    /// Answered solves by path and status.
    pub requests: IntCounterVec,
    /// Verified answers of a truncated search, by why it stopped.
    pub truncated: IntCounterVec,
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
    /// Per-lane gauges: queued, running, service estimate, expected completion.
    lane_queued: IntGaugeVec,
    lane_running: IntGaugeVec,
    lane_service: GaugeVec,
    lane_expected: GaugeVec,
    /// Requests not admitted, by lane and reason.
    pub refused: IntCounterVec,
    /// Open HTTP connections.
    pub connections: IntGauge,
    /// Connections closed at once beyond the limit.
    pub connections_refused: IntCounter,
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
        let truncated = IntCounterVec::new(
            Opts::new(
                "tpdg_truncated_total",
                "Verified answers of a search cut short (not known optimal), by reason",
            ),
            &["reason"],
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
        let lane_gauge = |name: &str, help: &str| {
            IntGaugeVec::new(Opts::new(name, help), &["lane"]).expect("valid gauge")
        };
        let lane_queued = lane_gauge("tpdg_lane_queue_depth", "Jobs waiting, by lane");
        let lane_running = lane_gauge("tpdg_lane_running", "Jobs running, by lane");
        let lane_fgauge = |name: &str, help: &str| {
            GaugeVec::new(Opts::new(name, help), &["lane"]).expect("valid gauge")
        };
        let lane_service = lane_fgauge(
            "tpdg_admission_service_seconds",
            "Service-time estimate admission uses (recent mean + 1 deviation), by lane",
        );
        let lane_expected = lane_fgauge(
            "tpdg_admission_expected_seconds",
            "Expected completion of a request admitted now, by lane",
        );
        let refused = IntCounterVec::new(
            Opts::new(
                "tpdg_refused_total",
                "Requests not admitted (503), by lane and reason",
            ),
            &["lane", "reason"],
        )
        .expect("valid counter");
        let connections =
            IntGauge::new("tpdg_connections", "Open HTTP connections").expect("valid");
        let connections_refused = IntCounter::new(
            "tpdg_connections_refused_total",
            "HTTP connections closed at once beyond server.max_connections",
        )
        .expect("valid");
        for c in [
            Box::new(phase.clone()) as Box<dyn prometheus::core::Collector>,
            Box::new(lane_queued.clone()),
            Box::new(lane_running.clone()),
            Box::new(lane_service.clone()),
            Box::new(lane_expected.clone()),
            Box::new(refused.clone()),
            Box::new(connections.clone()),
            Box::new(connections_refused.clone()),
            Box::new(requests.clone()),
            Box::new(truncated.clone()),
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
            truncated,
            over_budget,
            errors,
            in_flight,
            queue_depth,
            degraded,
            lane_queued,
            lane_running,
            lane_service,
            lane_expected,
            refused,
            connections,
            connections_refused,
        }
    }

    /// Sets the queue and admission gauges from the pool.
    pub fn observe_pool(&self, pool: &Pool) {
        self.queue_depth.set(pool.queued());
        for lane in [Lane::Fast, Lane::Full] {
            let s = pool.snapshot(lane);
            let l = [lane.as_str()];
            self.lane_queued.with_label_values(&l).set(s.queued);
            self.lane_running.with_label_values(&l).set(s.running);
            self.lane_service
                .with_label_values(&l)
                .set(s.service_estimate_s);
            self.lane_expected.with_label_values(&l).set(s.expected_s);
        }
    }

    fn phase(&self, name: &str) -> Histogram {
        self.phase.with_label_values(&[name])
    }

    /// Records one answered solve.
    pub fn record(&self, resp: &SolveResponse, budget_ms: u64) {
        let t = &resp.timings_ms;
        if let Some(o) = resp.optimality.filter(|o| o.truncated()) {
            self.truncated.with_label_values(&[o.as_str()]).inc();
        }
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
        self.requests
            .with_label_values(&[resp.path.as_str(), resp.status.as_str()])
            .inc();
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Sub-millisecond phases land in buckets of their own: a 40 us guard between the 20 and
    /// 50 us bounds, a 0.4 ms prediction between 0.25 and 0.5 ms.
    #[test]
    fn sub_millisecond_phases_are_resolved() {
        let m = Metrics::new();
        m.phase("guard").observe(40e-6);
        m.phase("predict").observe(400e-6);
        let text = m.render();
        let bucket = |phase: &str, le: &str| -> f64 {
            let key = format!("tpdg_phase_seconds_bucket{{phase=\"{phase}\",le=\"{le}\"}} ");
            let line = text.lines().find(|l| l.starts_with(&key));
            line.and_then(|l| l[key.len()..].trim().parse().ok())
                .unwrap_or_else(|| panic!("no bucket {key} in\n{text}"))
        };
        assert_eq!(bucket("guard", "0.00002"), 0.0);
        assert_eq!(bucket("guard", "0.00005"), 1.0);
        assert_eq!(bucket("predict", "0.00025"), 0.0);
        assert_eq!(bucket("predict", "0.0005"), 1.0);
    }
}
