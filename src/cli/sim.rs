//! `tpdg sim`: fly a simulated lander on the guidance of a running service.

use std::process::ExitCode;

use anyhow::Result;
use tpdg::Theta;
use tpdg::api::Mode;
use tpdg::client::Client;
use tpdg::sim::{BatchSettings, CLIENT_TIMEOUT, SimSettings, fly, fly_batch};

use super::{ConfigArgs, TokenArgs, print_report, read_theta};

/// Arguments of `tpdg sim`.
#[derive(clap::Args)]
pub struct Args {
    /// Service base URL.
    #[arg(long, default_value = "http://127.0.0.1:8080")]
    url: String,
    /// Theta JSON file (default: the paper's nominal case); `-` reads stdin.
    #[arg(long)]
    theta: Option<String>,
    /// Re-plan period, s (0: fly the first plan open loop).
    #[arg(long, default_value_t = 5.0)]
    replan_every: f64,
    /// Largest integration step, s.
    #[arg(long, default_value_t = 0.01)]
    step: f64,
    /// No re-plan in the last this many seconds of the plan (3 s: the shortest time to go of
    /// the models' flight-envelope training data).
    #[arg(long, default_value_t = 3.0)]
    final_hold: f64,
    /// Constant unmodelled acceleration "x,y,z" in m/s^2 (e.g. 0.02,0,-0.01).
    #[arg(long, value_parser = parse_vec3, default_value = "0,0,0")]
    disturbance: [f64; 3],
    /// Algorithm to ask for.
    #[arg(long, value_enum, default_value_t = Mode::Tpdg)]
    mode: Mode,
    /// The vehicle model is built from this configuration: it must be the service's (the same
    /// file and TPDG__ environment).
    #[command(flatten)]
    config: ConfigArgs,
    /// Use the gRPC transport at this HOST:PORT instead of HTTP at --url.
    #[arg(long, value_name = "HOST:PORT")]
    grpc: Option<String>,
    #[command(flatten)]
    token: TokenArgs,
    /// Batch mode: fly this many fresh draws of the paper's sampler (with --seed), each with a
    /// random constant disturbance up to --max-disturbance, and report re-plan paths,
    /// latencies and touchdown errors as a table.
    #[arg(long = "n", value_name = "COUNT", requires = "seed", conflicts_with_all = ["theta", "disturbance"])]
    n: Option<u64>,
    /// Seed of the batch's draws and disturbances.
    #[arg(long, requires = "n")]
    seed: Option<u64>,
    /// Batch mode: largest constant unmodelled acceleration, m/s^2.
    #[arg(long, default_value_t = 0.05)]
    max_disturbance: f64,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

fn parse_vec3(s: &str) -> Result<[f64; 3], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| format!("expected three comma-separated numbers: {e}"))?;
    <[f64; 3]>::try_from(v).map_err(|v| format!("expected three numbers, got {}", v.len()))
}

/// Flies and prints the touchdown report.
pub fn run(args: &Args) -> Result<ExitCode> {
    let config = args.config.load()?;
    let theta = match args.theta.as_deref() {
        None => Theta::nominal(),
        Some(src) => read_theta(src)?,
    };
    let settings = SimSettings {
        replan_every_s: args.replan_every,
        step_s: args.step,
        final_hold_s: args.final_hold,
        disturbance_mps2: args.disturbance,
        mode: args.mode,
    };
    let token = args.token.token()?;
    let rt = tokio::runtime::Runtime::new()?;
    if let (Some(n), Some(seed)) = (args.n, args.seed) {
        let batch = BatchSettings {
            n,
            seed,
            max_disturbance_mps2: args.max_disturbance,
            position_tolerance_m: 1.0,
            velocity_tolerance_mps: 0.3,
        };
        let report = rt.block_on(async {
            let client = Client::new(&args.url, args.grpc.as_deref(), CLIENT_TIMEOUT)?
                .with_token(token.as_deref())?;
            anyhow::Ok(fly_batch(&client, &config, &settings, &batch).await?)
        })?;
        return print_report(&report, args.json);
    }
    // Inside the runtime: the gRPC channel spawns its worker on creation.
    let report = rt.block_on(async {
        let client = Client::new(&args.url, args.grpc.as_deref(), CLIENT_TIMEOUT)?
            .with_token(token.as_deref())?;
        anyhow::Ok(fly(&client, &config, &theta, &settings).await?)
    })?;
    print_report(&report, args.json)
}
