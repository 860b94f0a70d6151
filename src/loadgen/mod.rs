//! `tpdg loadgen`: throughput and latency of a running service under load.
//!
//! Two ways to load it:
//! - **open loop** (`--rate R`): request i is due at start + i / R whatever happened to the
//!   earlier ones, and its latency is measured from that due time, not from when it was
//!   actually sent. A slow server therefore cannot slow the generator down and hide its own
//!   queueing (no coordinated omission): the reported percentiles are what a client with
//!   that arrival rate would see.
//! - **closed loop** (`--concurrency C`): C clients each send their next request as soon as
//!   the previous one is answered; this finds the capacity.
//!
//! Theta come from the sampler's distribution (the paper's box around the nominal case), one
//! per request index and seed, so two runs with the same seed send the same bodies; or every
//! request is the nominal case (`--nominal`: a feasible T-PDG probe beside other load), or the
//! run cycles over the first N draws the service answers with a landing at the target
//! (`--feasible N`: a feasible mix, found by an untimed first pass, for the throughput of the
//! answers a descending vehicle needs, without the unreachable draws' full searches). Open
//! loop can add bursts (`--burst-every`, `--burst-rate`, `--burst-seconds`) and report per
//! interval (`--interval`: status counts and the accepted p99 per minute of a soak run). Every run
//! is bounded in time and in count, and by default only loopback targets are accepted (a load
//! generator pointed at a shared service by mistake is an outage).

use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use serde::Serialize;

use crate::api::Mode;
use crate::client::{Client, ClientError};
use crate::dataset::ThetaSampler;
use crate::summary::Summary;

mod source;

pub use source::{FEASIBLE_DRAWS_PER_KEPT, FEASIBLE_MAX};
use source::{Source, feasible_mix, request};

/// Why a load run could not start.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    /// A setting is out of range.
    #[error("invalid load setting `{field}`: {rule}")]
    Setting {
        /// Flag name.
        field: &'static str,
        /// The rule it broke.
        rule: String,
    },
    /// The client could not be built.
    #[error(transparent)]
    Client(#[from] ClientError),
}

/// Open or closed loop.
#[derive(Debug, Clone, Copy, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Load {
    /// Fixed arrival rate, requests per second.
    Rate(f64),
    /// Fixed number of clients, each with one request in flight.
    Concurrency(usize),
}

/// A load run.
#[derive(Debug, Clone, Serialize)]
pub struct LoadSettings {
    /// Open or closed loop.
    pub load: Load,
    /// How long to send for.
    pub duration: Duration,
    /// At most this many requests.
    pub max_requests: u64,
    /// Seed of the theta draws.
    pub seed: u64,
    /// Algorithm asked for.
    pub mode: Mode,
    /// Ask for trajectories (the realistic payload; off measures the solver more than JSON).
    pub include_trajectory: bool,
    /// Allow a target that is not a loopback address.
    pub allow_remote: bool,
    /// Load the gRPC transport at this `HOST:PORT` instead of HTTP at the URL.
    pub grpc: Option<String>,
    /// Send the nominal theta every time instead of sampler draws.
    pub nominal: bool,
    /// With N > 0 (and not `nominal`), only sampler draws the service answers `optimal` (a
    /// verified trajectory to the target): an untimed first pass sends draws 0, 1, 2, ... one
    /// at a time until N are, at most [`FEASIBLE_DRAWS_PER_KEPT`] N draws, and the run cycles
    /// over those N. 0: every draw, in order.
    pub feasible: usize,
    /// Open loop: bursts at `burst.rate` for `burst.seconds` in the middle of every
    /// `burst.every_s` seconds.
    pub burst: Option<Burst>,
    /// Report status counts and latency per interval of this length, s (0: no intervals).
    pub interval_s: f64,
    /// Bearer token to send (never serialised).
    #[serde(skip)]
    pub token: Option<String>,
}

/// Open-loop bursts: from `every_s / 2` into every period of `every_s` seconds, `seconds`
/// seconds at `rate` requests/s instead of the base rate.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Burst {
    /// Period, s.
    pub every_s: f64,
    /// Rate during a burst, requests/s.
    pub rate: f64,
    /// Length of a burst, s.
    pub seconds: f64,
}

impl Burst {
    fn active(&self, t_s: f64) -> bool {
        let phase = t_s % self.every_s;
        let start = 0.5 * self.every_s;
        phase >= start && phase < start + self.seconds
    }
}

/// One interval of a run (by due or send time).
#[derive(Debug, Clone, Serialize)]
pub struct IntervalReport {
    /// Start of the interval, s from the run's start.
    pub start_s: f64,
    /// Answers by the transport's code.
    pub by_status: BTreeMap<String, u64>,
    /// Latency of the 200 answers, ms.
    pub latency_ok_ms: Summary,
}

/// What a load run measured.
#[derive(Debug, Clone, Serialize)]
pub struct LoadReport {
    /// Target URL.
    pub url: String,
    /// The settings.
    pub settings: LoadSettings,
    /// Requests sent.
    pub sent: u64,
    /// Wall time from the first due time to the last answer, s.
    pub elapsed_s: f64,
    /// Answers with HTTP 200 per second of `elapsed_s`.
    pub throughput_ok_rps: f64,
    /// Answers of any kind per second.
    pub throughput_rps: f64,
    /// Answers by the transport's code (HTTP `200`, `503`, ...; gRPC `OK`,
    /// `RESOURCE_EXHAUSTED`, ...); `transport` counts requests with no answer.
    pub by_status: BTreeMap<String, u64>,
    /// 200 answers by verdict (`optimal`, `infeasible`, ...) and path.
    pub by_outcome: BTreeMap<String, u64>,
    /// 200 answers of a search cut short (`optimality` `deadline` or `max_solves`): verified
    /// trajectories not known to be optimal.
    pub truncated: u64,
    /// Latency of the 200 answers by verdict and path, ms.
    pub latency_by_outcome_ms: BTreeMap<String, Summary>,
    /// Per interval (`--interval`), in order.
    pub intervals: Vec<IntervalReport>,
    /// Error codes of non-200 answers (`overloaded`, `deadline_exceeded`, ...).
    pub error_codes: BTreeMap<String, u64>,
    /// Latency of every answered request, ms (open loop: from its due time).
    pub latency_ms: Summary,
    /// Latency of the 200 answers.
    pub latency_ok_ms: Summary,
    /// Latency of the refused answers (HTTP 503, gRPC RESOURCE_EXHAUSTED).
    pub latency_refused_ms: Summary,
    /// The service's own time for the 200 answers (`timings_ms.total` of each answer), ms:
    /// the gap to `latency_ok_ms` is transport, queueing and encoding.
    pub server_total_ms: Summary,
    /// Open loop: largest lag of a send behind its due time, ms (large = the generator itself
    /// could not keep up, and the run says more about this machine than the server).
    pub max_send_lag_ms: f64,
}

struct Sample {
    /// Due (open loop) or send (closed loop) time, s from the start.
    at_s: f64,
    truncated: bool,
    status: Option<u16>,
    code: String,
    outcome: Option<String>,
    api_code: Option<String>,
    latency_ms: f64,
    /// `timings_ms.total` of a 200 answer.
    server_ms: Option<f64>,
}

fn is_loopback(host: &str) -> bool {
    let h = host.trim_start_matches('[').trim_end_matches(']');
    h == "localhost"
        || h.parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback())
}

async fn one(client: &Client, source: &Source, s: &LoadSettings, i: u64) -> Sample {
    let body = request(source.theta(i), s.mode, s.include_trajectory);
    match client.solve(&body).await {
        Ok(a) => {
            let b = &a.body;
            let text = |p: &str| b.pointer(p).and_then(|v| v.as_str()).map(str::to_string);
            Sample {
                at_s: 0.0,
                truncated: matches!(
                    text("/optimality").as_deref(),
                    Some("deadline" | "max_solves")
                ),
                status: Some(a.status),
                code: a.code.clone(),
                outcome: (a.status == 200).then(|| {
                    format!(
                        "{}/{}",
                        text("/status").unwrap_or_default(),
                        text("/path").unwrap_or_default()
                    )
                }),
                api_code: text("/error/code"),
                latency_ms: 0.0,
                server_ms: b.pointer("/timings_ms/total").and_then(|v| v.as_f64()),
            }
        }
        Err(_) => Sample {
            at_s: 0.0,
            truncated: false,
            status: None,
            code: "transport".into(),
            outcome: None,
            api_code: None,
            latency_ms: 0.0,
            server_ms: None,
        },
    }
}

/// Runs the load against the service at `url`.
pub async fn run(
    url: &str,
    settings: &LoadSettings,
    timeout: Duration,
) -> Result<LoadReport, LoadError> {
    let bad = |field, rule: &str| LoadError::Setting {
        field,
        rule: rule.to_string(),
    };
    match settings.load {
        Load::Rate(r) if !(r.is_finite() && r > 0.0 && r <= 100_000.0) => {
            return Err(bad("rate", "must be in (0, 100000] requests/s"));
        }
        Load::Concurrency(c) if c == 0 || c > 10_000 => {
            return Err(bad("concurrency", "must be in [1, 10000]"));
        }
        _ => {}
    }
    if settings.duration.is_zero() || settings.duration > Duration::from_secs(3600) {
        return Err(bad("duration", "must be in (0, 3600] s"));
    }
    if settings.feasible > FEASIBLE_MAX {
        return Err(bad(
            "feasible",
            &format!("must be at most {FEASIBLE_MAX} theta"),
        ));
    }
    if settings.feasible > 0 && settings.nominal {
        return Err(bad(
            "feasible",
            "a feasible mix and --nominal exclude each other",
        ));
    }
    if settings.max_requests == 0 {
        return Err(bad("max_requests", "must be >= 1"));
    }
    if !(settings.interval_s.is_finite() && settings.interval_s >= 0.0) {
        return Err(bad("interval", "must be >= 0 s"));
    }
    if let Some(b) = settings.burst {
        if !matches!(settings.load, Load::Rate(_)) {
            return Err(bad("burst_every", "bursts need the open loop (--rate)"));
        }
        if !(b.every_s.is_finite() && b.every_s > 0.0) {
            return Err(bad("burst_every", "must be > 0 s"));
        }
        if !(b.rate.is_finite() && b.rate > 0.0 && b.rate <= 100_000.0) {
            return Err(bad("burst_rate", "must be in (0, 100000] requests/s"));
        }
        if !(b.seconds.is_finite() && b.seconds > 0.0 && b.seconds <= 0.5 * b.every_s) {
            return Err(bad("burst_seconds", "must be in (0, burst_every / 2] s"));
        }
    }
    let client = Client::new(url, settings.grpc.as_deref(), timeout)?
        .with_token(settings.token.as_deref())?;
    if !settings.allow_remote && !is_loopback(&client.host()) {
        return Err(bad(
            "url",
            &format!(
                "{} is not a loopback address; pass --allow-remote to load another host",
                client.host()
            ),
        ));
    }
    let draws = ThetaSampler::paper(settings.seed);
    let source = Arc::new(if settings.nominal {
        Source::Nominal
    } else if settings.feasible > 0 {
        let mix = feasible_mix(
            &client,
            &draws,
            settings.mode,
            settings.include_trajectory,
            settings.feasible,
        )
        .await
        .map_err(|rule| LoadError::Setting {
            field: "feasible",
            rule,
        })?;
        Source::Mix(mix)
    } else {
        Source::Draws(draws)
    });
    let settings_arc = Arc::new(settings.clone());
    let start = Instant::now();
    let end = start + settings.duration;
    let mut samples: Vec<Sample> = Vec::new();
    let mut max_lag = 0.0f64;
    let sent;
    match settings.load {
        Load::Rate(rate) => {
            let mut tasks = tokio::task::JoinSet::new();
            let mut i = 0u64;
            let mut t_s = 0.0f64;
            loop {
                let due = start + Duration::from_secs_f64(t_s);
                if due >= end || i >= settings.max_requests {
                    break;
                }
                let at_s = t_s;
                let r = match settings.burst {
                    Some(b) if b.active(t_s) => b.rate,
                    _ => rate,
                };
                t_s += 1.0 / r;
                tokio::time::sleep_until(due.into()).await;
                max_lag = max_lag.max(due.elapsed().as_secs_f64() * 1e3);
                let (c, src, st) = (client.clone(), source.clone(), settings_arc.clone());
                tasks.spawn(async move {
                    let mut s = one(&c, &src, &st, i).await;
                    s.latency_ms = due.elapsed().as_secs_f64() * 1e3;
                    s.at_s = at_s;
                    s
                });
                i += 1;
                // Collect finished ones as we go so memory stays bounded by what is in flight.
                while let Some(done) = tasks.try_join_next() {
                    if let Ok(s) = done {
                        samples.push(s);
                    }
                }
            }
            sent = i;
            while let Some(done) = tasks.join_next().await {
                if let Ok(s) = done {
                    samples.push(s);
                }
            }
        }
        Load::Concurrency(c) => {
            let next = Arc::new(AtomicU64::new(0));
            let mut tasks = tokio::task::JoinSet::new();
            for _ in 0..c {
                let (cl, src, st, next) = (
                    client.clone(),
                    source.clone(),
                    settings_arc.clone(),
                    next.clone(),
                );
                tasks.spawn(async move {
                    let mut out = Vec::new();
                    while Instant::now() < end {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        if i >= st.max_requests {
                            break;
                        }
                        let t = Instant::now();
                        let mut s = one(&cl, &src, &st, i).await;
                        s.latency_ms = t.elapsed().as_secs_f64() * 1e3;
                        s.at_s = (t - start).as_secs_f64();
                        out.push(s);
                    }
                    out
                });
            }
            while let Some(done) = tasks.join_next().await {
                if let Ok(v) = done {
                    samples.extend(v);
                }
            }
            sent = next.load(Ordering::Relaxed).min(settings.max_requests);
        }
    }
    let elapsed_s = start.elapsed().as_secs_f64();

    let mut by_status = BTreeMap::new();
    let mut by_outcome = BTreeMap::new();
    let mut error_codes = BTreeMap::new();
    let (mut all, mut ok, mut refused) = (Vec::new(), Vec::new(), Vec::new());
    let mut server = Vec::new();
    let mut by_outcome_lat: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    let mut truncated = 0u64;
    for s in &samples {
        if s.status == Some(200) {
            server.extend(s.server_ms);
            truncated += u64::from(s.truncated);
            if let Some(o) = &s.outcome {
                by_outcome_lat
                    .entry(o.clone())
                    .or_default()
                    .push(s.latency_ms);
            }
        }
        *by_status.entry(s.code.clone()).or_insert(0u64) += 1;
        if let Some(o) = &s.outcome {
            *by_outcome.entry(o.clone()).or_insert(0u64) += 1;
        }
        if let Some(c) = &s.api_code {
            *error_codes.entry(c.clone()).or_insert(0u64) += 1;
        }
        if s.status.is_some() {
            all.push(s.latency_ms);
        }
        match s.status {
            Some(200) => ok.push(s.latency_ms),
            Some(503) => refused.push(s.latency_ms),
            _ => {}
        }
    }
    let intervals = intervals(&samples, settings.interval_s, elapsed_s);
    Ok(LoadReport {
        url: client.target(),
        settings: settings.clone(),
        sent,
        elapsed_s,
        throughput_ok_rps: ok.len() as f64 / elapsed_s,
        throughput_rps: all.len() as f64 / elapsed_s,
        by_status,
        by_outcome,
        truncated,
        latency_by_outcome_ms: by_outcome_lat
            .into_iter()
            .map(|(k, v)| (k, Summary::of(&v)))
            .collect(),
        intervals,
        error_codes,
        latency_ms: Summary::of(&all),
        latency_ok_ms: Summary::of(&ok),
        latency_refused_ms: Summary::of(&refused),
        server_total_ms: Summary::of(&server),
        max_send_lag_ms: max_lag,
    })
}

/// Status counts and accepted latency per interval of `len_s` seconds (none when 0).
fn intervals(samples: &[Sample], len_s: f64, elapsed_s: f64) -> Vec<IntervalReport> {
    if len_s <= 0.0 {
        return Vec::new();
    }
    let n = (elapsed_s / len_s).ceil().max(1.0) as usize;
    let mut statuses = vec![BTreeMap::new(); n];
    let mut ok = vec![Vec::new(); n];
    for s in samples {
        let k = ((s.at_s / len_s) as usize).min(n - 1);
        *statuses[k].entry(s.code.clone()).or_insert(0u64) += 1;
        if s.status == Some(200) {
            ok[k].push(s.latency_ms);
        }
    }
    statuses
        .into_iter()
        .zip(ok)
        .enumerate()
        .map(|(k, (by_status, ok))| IntervalReport {
            start_s: k as f64 * len_s,
            by_status,
            latency_ok_ms: Summary::of(&ok),
        })
        .collect()
}

impl std::fmt::Display for LoadReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mut load = match self.settings.load {
            Load::Rate(r) => format!("open loop at {r} req/s"),
            Load::Concurrency(c) => format!("closed loop, concurrency {c}"),
        };
        if self.settings.nominal {
            load += ", the nominal theta";
        } else if self.settings.feasible > 0 {
            load += &format!(
                ", a feasible mix of {} sampler draws (seed {})",
                self.settings.feasible, self.settings.seed
            );
        }
        writeln!(
            f,
            "{} {load}: {} sent in {:.2} s; {:.1} answers/s, {:.1} ok/s",
            self.url, self.sent, self.elapsed_s, self.throughput_rps, self.throughput_ok_rps
        )?;
        writeln!(f, "by HTTP status: {:?}", self.by_status)?;
        writeln!(f, "200 answers: {:?}", self.by_outcome)?;
        writeln!(
            f,
            "truncated searches (optimality deadline/max_solves): {}",
            self.truncated
        )?;
        if !self.error_codes.is_empty() {
            writeln!(f, "error codes: {:?}", self.error_codes)?;
        }
        writeln!(f, "| latency ms | count | p50 | p90 | p99 | max |")?;
        writeln!(f, "|---|---|---|---|---|---|")?;
        for (name, l) in [
            ("all answers", &self.latency_ms),
            ("200", &self.latency_ok_ms),
            ("503", &self.latency_refused_ms),
            ("200, server's timings_ms.total", &self.server_total_ms),
        ] {
            writeln!(
                f,
                "| {name} | {} | {:.2} | {:.2} | {:.2} | {:.2} |",
                l.count, l.p50, l.p90, l.p99, l.max
            )?;
        }
        for (name, l) in &self.latency_by_outcome_ms {
            writeln!(
                f,
                "| 200 {name} | {} | {:.2} | {:.2} | {:.2} | {:.2} |",
                l.count, l.p50, l.p90, l.p99, l.max
            )?;
        }
        if matches!(self.settings.load, Load::Rate(_)) {
            writeln!(f, "largest send lag {:.2} ms", self.max_send_lag_ms)?;
        }
        if !self.intervals.is_empty() {
            writeln!(
                f,
                "| from s | answers by status | 200 p50 ms | 200 p99 ms |"
            )?;
            writeln!(f, "|---|---|---|---|")?;
            for i in &self.intervals {
                writeln!(
                    f,
                    "| {:.0} | {:?} | {:.2} | {:.2} |",
                    i.start_s, i.by_status, i.latency_ok_ms.p50, i.latency_ok_ms.p99
                )?;
            }
        }
        Ok(())
    }
}
