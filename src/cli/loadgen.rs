//! `tpdg loadgen`: open- or closed-loop load against a running service.

use std::process::ExitCode;
use std::time::Duration;

use anyhow::Result;
use tpdg::api::Mode;
use tpdg::loadgen::{Burst, Load, LoadSettings};

use super::{TokenArgs, print_report};

/// Arguments of `tpdg loadgen`.
#[derive(clap::Args)]
#[command(group(clap::ArgGroup::new("load").required(true).args(["rate", "concurrency"])))]
pub struct Args {
    /// Service base URL.
    #[arg(long, default_value = "http://127.0.0.1:8080")]
    url: String,
    /// Open loop: requests per second, sent on schedule whatever the answers do.
    #[arg(long)]
    rate: Option<f64>,
    /// Closed loop: clients, each with one request in flight.
    #[arg(long)]
    concurrency: Option<usize>,
    /// Seconds to send for.
    #[arg(long, default_value_t = 10.0)]
    duration: f64,
    /// At most this many requests.
    #[arg(long, default_value_t = 100_000)]
    max_requests: u64,
    /// Seed of the theta draws.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Algorithm to ask for.
    #[arg(long, value_enum, default_value_t = Mode::Tpdg)]
    mode: Mode,
    /// Leave trajectories out of the answers.
    #[arg(long)]
    no_trajectory: bool,
    /// Per-request client timeout, s.
    #[arg(long, default_value_t = 10.0)]
    timeout: f64,
    /// Allow a target that is not a loopback address.
    #[arg(long)]
    allow_remote: bool,
    /// Use the gRPC transport at this HOST:PORT instead of HTTP at --url.
    #[arg(long, value_name = "HOST:PORT")]
    grpc: Option<String>,
    /// Send the nominal theta with every request (a feasible T-PDG probe) instead of sampler
    /// draws.
    #[arg(long)]
    nominal: bool,
    /// A feasible mix: an untimed first pass keeps the first N sampler draws the service
    /// answers `optimal` (a trajectory to the target), and the run cycles over them.
    #[arg(
        long,
        value_name = "N",
        default_value_t = 0,
        conflicts_with = "nominal"
    )]
    feasible: usize,
    /// Open loop: a burst every this many seconds (at the middle of each period).
    #[arg(long, requires_all = ["burst_rate", "burst_seconds", "rate"])]
    burst_every: Option<f64>,
    /// Requests per second during a burst.
    #[arg(long, requires = "burst_every")]
    burst_rate: Option<f64>,
    /// Length of a burst, s.
    #[arg(long, requires = "burst_every")]
    burst_seconds: Option<f64>,
    /// Also report status counts and the 200 latency per interval of this many seconds.
    #[arg(long, default_value_t = 0.0)]
    interval: f64,
    #[command(flatten)]
    token: TokenArgs,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

/// Runs the load and prints the report.
pub fn run(args: &Args) -> Result<ExitCode> {
    let load = match (args.rate, args.concurrency) {
        (Some(r), _) => Load::Rate(r),
        (None, Some(c)) => Load::Concurrency(c),
        _ => anyhow::bail!("give --rate R or --concurrency C"),
    };
    anyhow::ensure!(
        args.duration.is_finite() && args.duration > 0.0,
        "--duration must be > 0 s"
    );
    anyhow::ensure!(
        args.timeout.is_finite() && args.timeout > 0.0,
        "--timeout must be > 0 s"
    );
    let settings = LoadSettings {
        load,
        duration: Duration::from_secs_f64(args.duration),
        max_requests: args.max_requests,
        seed: args.seed,
        mode: args.mode,
        include_trajectory: !args.no_trajectory,
        allow_remote: args.allow_remote,
        grpc: args.grpc.clone(),
        nominal: args.nominal,
        feasible: args.feasible,
        burst: match (args.burst_every, args.burst_rate, args.burst_seconds) {
            (Some(every_s), Some(rate), Some(seconds)) => Some(Burst {
                every_s,
                rate,
                seconds,
            }),
            _ => None,
        },
        interval_s: args.interval,
        token: args.token.token()?,
    };
    let rt = tokio::runtime::Runtime::new()?;
    let report = rt.block_on(tpdg::loadgen::run(
        &args.url,
        &settings,
        Duration::from_secs_f64(args.timeout),
    ))?;
    print_report(&report, args.json)
}
