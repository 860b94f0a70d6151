//! `tpdg` command line: a thin front end over the library.

use std::io::Read;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand, ValueEnum};
use tpdg::predict::{
    NoPredictor, OnnxPredictor, OraclePredictor, PerturbPredictor, StrategyPredictor,
};
use tpdg::solve::{SolveResponse, Status, solve_fixed_tf_lossless, solve_full, solve_tpdg};
use tpdg::{Config, Problem, Theta};

#[derive(Parser)]
#[command(
    name = "tpdg",
    version,
    about = "Powered descent guidance: LCvx solves with transformer-predicted strategies"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Solve one landing problem and print the result as JSON on stdout.
    Solve(SolveArgs),
    /// Build training data: draw theta, label each with the full search, store .npz chunks.
    Sample(SampleArgs),
    /// Inspect or combine datasets.
    #[command(subcommand)]
    Dataset(DatasetCommand),
    /// Inspect the trained models.
    #[command(subcommand)]
    Model(ModelCommand),
    /// Run the guidance service (HTTP/JSON): POST /solve, /solve/batch, /metrics, ...
    Serve {
        /// Configuration file layered over the shipped defaults (then TPDG__SECTION__KEY
        /// environment variables).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Listen address, overriding server.listen (e.g. 127.0.0.1:0 for any free port).
        #[arg(long)]
        listen: Option<String>,
    },
    /// The paper's results table (Table 3) on held-out theta: T-PDG with the shipped models
    /// against the full LCvx search, in the same run.
    #[command(group(clap::ArgGroup::new("source").required(true).args(["data", "n"])))]
    Eval {
        /// Dataset directory the models were trained on: evaluate on its test split.
        #[arg(long)]
        data: Option<PathBuf>,
        /// Evaluate on this many fresh draws of the paper's sampler instead (needs --seed).
        #[arg(long = "n", value_name = "COUNT", requires = "seed")]
        n: Option<u64>,
        /// Seed of the fresh draws (not the training run's).
        #[arg(long)]
        seed: Option<u64>,
        /// Write results.json, table.md and the plots (SVG) here.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Model directory (default: `models.dir` of the config).
        #[arg(long)]
        models: Option<PathBuf>,
        /// --data: evaluate at most this many test theta.
        #[arg(long)]
        limit: Option<usize>,
        /// --data: time the full LCvx search on this many of them (same run).
        #[arg(long, default_value_t = 300)]
        full_samples: usize,
        /// T-PDG and the full search alternate in blocks of this many theta (each block: one
        /// algorithm on every theta of it, then the other; the order flips every block), so each
        /// runs in its steady state and machine drift still hits both alike. 1 runs them back to
        /// back on each theta, so every T-PDG answer starts with the caches and branch history
        /// the full search has just evicted (the full search, 30 times longer, hardly notices).
        #[arg(long, default_value_t = 25)]
        block: usize,
        /// Print JSON instead of the table.
        #[arg(long)]
        json: bool,
        /// Mission configuration (TOML); defaults to the shipped config/default.toml.
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Load a running service: open loop at a fixed arrival rate (--rate) or closed loop at a
    /// fixed concurrency (--concurrency); prints throughput, latency percentiles and answers
    /// by status.
    #[command(group(clap::ArgGroup::new("load").required(true).args(["rate", "concurrency"])))]
    Loadgen {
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
        #[arg(long, value_enum, default_value_t = ModeArg::Tpdg)]
        mode: ModeArg,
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
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Fly a simulated lander (3-DoF, variable mass, planet rotation, RK4) on the guidance of
    /// a running service, re-planning from its current state; prints touchdown errors.
    Sim {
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
        /// No re-plan in the last this many seconds of the plan.
        #[arg(long, default_value_t = 5.0)]
        final_hold: f64,
        /// Constant unmodelled acceleration "x,y,z" in m/s^2 (e.g. 0.02,0,-0.01).
        #[arg(long, value_parser = parse_vec3, default_value = "0,0,0")]
        disturbance: [f64; 3],
        /// Algorithm to ask for.
        #[arg(long, value_enum, default_value_t = ModeArg::Tpdg)]
        mode: ModeArg,
        /// Mission configuration the vehicle model is built from (must match the service's).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Use the gRPC transport at this HOST:PORT instead of HTTP at --url.
        #[arg(long, value_name = "HOST:PORT")]
        grpc: Option<String>,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
}

/// Algorithm asked of the service.
#[derive(Clone, Copy, ValueEnum)]
enum ModeArg {
    /// The T-PDG pipeline.
    Tpdg,
    /// The full LCvx search.
    Full,
}

impl From<ModeArg> for tpdg::server::Mode {
    fn from(m: ModeArg) -> Self {
        match m {
            ModeArg::Tpdg => tpdg::server::Mode::Tpdg,
            ModeArg::Full => tpdg::server::Mode::Full,
        }
    }
}

fn parse_vec3(s: &str) -> std::result::Result<[f64; 3], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|e| format!("expected three comma-separated numbers: {e}"))?;
    <[f64; 3]>::try_from(v).map_err(|v| format!("expected three numbers, got {}", v.len()))
}

#[derive(Subcommand)]
enum ModelCommand {
    /// Load the models (fingerprint, ONNX graphs, self-check) and compare their outputs with
    /// the training script's `fixture.json` when present; prints a JSON report.
    Check {
        /// Model directory (default: `models.dir` of the config).
        #[arg(long)]
        models: Option<PathBuf>,
        /// Mission configuration (TOML); defaults to the shipped config/default.toml.
        #[arg(long)]
        config: Option<PathBuf>,
    },
}

#[derive(clap::Args)]
struct SampleArgs {
    /// Draws in the whole logical run (feasible ones are kept).
    #[arg(long = "n", value_name = "COUNT")]
    count: u64,
    /// Seed of the run.
    #[arg(long)]
    seed: u64,
    /// Output dataset directory (created; an existing one of the same run is resumed).
    #[arg(long)]
    out: PathBuf,
    /// Sampling region around the nominal theta.
    #[arg(long, value_enum, default_value = "box")]
    sampler: SamplerArg,
    /// Box full widths ANGLE_DEG/POSITION_M/VELOCITY_MPS, repeatable (each draw picks one);
    /// default: the paper's 20/500/200, 20/1000/100 and 10/100/10.
    #[arg(long, value_name = "A/P/V")]
    widths: Vec<String>,
    /// Compute only shard I of K (chunks are dealt round-robin); join with `dataset merge`.
    #[arg(long, value_name = "I/K", default_value = "0/1")]
    shard: tpdg::dataset::Shard,
    /// Worker threads (0 = all cores).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Draws per chunk (the unit of resumption).
    #[arg(long, default_value_t = 500)]
    chunk_size: u64,
    /// Mission configuration (TOML); defaults to the shipped config/default.toml.
    #[arg(long)]
    config: Option<PathBuf>,
}

#[derive(Clone, Copy, ValueEnum)]
enum SamplerArg {
    /// Uniform in the box.
    Box,
    /// Uniform in the ellipsoid inscribed in the box (the paper's Algorithm 2).
    Sphere,
}

#[derive(Subcommand)]
enum DatasetCommand {
    /// Join the shards of one run into one dataset (refuses shards of different runs).
    Merge {
        /// Output dataset directory (must be new or empty).
        #[arg(long)]
        out: PathBuf,
        /// Shard dataset directories.
        #[arg(required = true)]
        shards: Vec<PathBuf>,
    },
    /// Re-solve, with this version's search, the draws whose labels came from a relaxation that
    /// was not lossless at its optimum (fuel_bound_kg != fuel_kg) or from failed searches, and
    /// rewrite their chunks in place; prints what changed as JSON.
    Relabel {
        /// Dataset directory.
        dir: PathBuf,
        /// Worker threads (0 = all cores).
        #[arg(long, default_value_t = 0)]
        threads: usize,
        /// Mission configuration the dataset was made with (TOML); defaults to the shipped
        /// config/default.toml.
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Sample count, feasible fraction, tf histogram and tight frequency per family and node.
    Stats {
        /// Dataset directory.
        dir: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Mode {
    /// The full LCvx free-final-time search (or one fixed-tf solve with --tf).
    Full,
    /// The T-PDG pipeline: predicted strategy, reduced solve, guard, repair, fallback.
    Tpdg,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum PredictorKind {
    /// The trained models (`models.dir` of the config, or --models).
    Onnx,
    /// Strategy read off a full search (costs a full search; for tests and evaluation).
    Oracle,
    /// No prediction: always the full search.
    None,
}

#[derive(clap::Args)]
struct SolveArgs {
    /// Mission configuration (TOML); defaults to the shipped config/default.toml.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Algorithm; default `tpdg` (the shipped models), or `full` when --tf is given.
    #[arg(long, value_enum)]
    mode: Option<Mode>,
    /// Solve at this fixed final time instead of searching it, s (`--mode full` only).
    #[arg(long, value_name = "SECONDS")]
    tf: Option<f64>,
    /// Strategy predictor for `--mode tpdg` (the ONNX models will become the default).
    #[arg(long, value_enum, default_value = "onnx")]
    predictor: PredictorKind,
    /// Model directory for `--predictor onnx` (default: `models.dir` of the config).
    #[arg(long)]
    models: Option<PathBuf>,
    /// Corrupt the prediction: flip this many random strategy bits (robustness testing).
    #[arg(long, default_value_t = 0)]
    flip_bits: usize,
    /// Corrupt the prediction: scale the predicted tf by 1 + this (e.g. 0.05).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    tf_shift: f64,
    /// Seed of the bit flips.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// theta as JSON, or `-` for standard input.
    #[arg(value_name = "THETA_FILE", default_value = "-")]
    theta: String,
}

/// The configuration file if one is given, else the shipped defaults.
fn load_config(path: Option<&std::path::Path>) -> Result<Config> {
    Ok(match path {
        Some(p) => Config::load(p)?,
        None => Config::default(),
    })
}

/// Invalid input or configuration: exit code 2 with a one-line message.
struct InputError(anyhow::Error);

fn load_inputs(args: &SolveArgs) -> Result<(Config, Theta)> {
    let config = load_config(args.config.as_deref())?;
    Ok((config, read_theta(&args.theta)?))
}

/// Theta JSON from a file, or from stdin for `-`.
fn read_theta(src: &str) -> Result<Theta> {
    let text = if src == "-" {
        let mut s = String::new();
        std::io::stdin()
            .read_to_string(&mut s)
            .context("reading theta from stdin")?;
        s
    } else {
        std::fs::read_to_string(src).with_context(|| format!("reading theta file {src}"))?
    };
    serde_json::from_str(&text).context("invalid theta JSON")
}

/// Prints a report as pretty JSON (`json`) or as its text form.
fn print_report<T: serde::Serialize + std::fmt::Display>(r: &T, json: bool) -> Result<ExitCode> {
    let text = if json {
        serde_json::to_string_pretty(r)? + "\n"
    } else {
        r.to_string()
    };
    emit(&text)?;
    Ok(ExitCode::SUCCESS)
}

fn solve(args: &SolveArgs) -> Result<SolveResponse, InputError> {
    let start = Instant::now();
    let (config, theta) = load_inputs(args).map_err(InputError)?;
    let theta_si = theta
        .validate(&config.limits)
        .map_err(|e| InputError(e.into()))?;
    let bad = |msg: String| Err(InputError(anyhow::anyhow!(msg)));
    if let Some(tf) = args.tf {
        if !(tf.is_finite() && tf > 0.0) {
            return bad(format!("invalid --tf: must be finite and > 0 s (got {tf})"));
        }
        if args.mode == Some(Mode::Tpdg) {
            return bad("invalid --tf: a fixed final time applies to --mode full only".into());
        }
    }
    if !(args.tf_shift.is_finite() && args.tf_shift.abs() < 1.0) {
        return bad(format!(
            "invalid --tf-shift: must be within (-1, 1) (got {})",
            args.tf_shift
        ));
    }
    let problem = Problem::new(&config, &theta_si);
    let mode = args.mode.unwrap_or(if args.tf.is_some() {
        Mode::Full
    } else {
        Mode::Tpdg
    });
    Ok(match (mode, args.tf) {
        (Mode::Full, Some(tf)) => {
            let out = solve_fixed_tf_lossless(&problem, tf, config.solver.time_limit_s);
            SolveResponse::from_fixed(out).finish(start)
        }
        (Mode::Full, None) => solve_full(&problem, None),
        (Mode::Tpdg, _) => {
            let base: Box<dyn StrategyPredictor> = match args.predictor {
                PredictorKind::Onnx => {
                    let dir = args
                        .models
                        .clone()
                        .unwrap_or_else(|| config.models.dir.clone());
                    Box::new(OnnxPredictor::load(&dir, &config).map_err(|e| InputError(e.into()))?)
                }
                PredictorKind::Oracle => Box::new(OraclePredictor),
                PredictorKind::None => Box::new(NoPredictor),
            };
            let predictor: Box<dyn StrategyPredictor> =
                if args.flip_bits > 0 || args.tf_shift != 0.0 {
                    Box::new(PerturbPredictor {
                        inner: base,
                        flips: args.flip_bits,
                        tf_shift_rel: args.tf_shift,
                        seed: args.seed,
                    })
                } else {
                    base
                };
            solve_tpdg(&problem, predictor.as_ref(), None)
        }
    })
}

fn parse_widths(w: &str) -> Result<tpdg::dataset::BoxWidths> {
    let parts: Vec<f64> = w
        .split('/')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .with_context(|| {
            format!("invalid --widths {w}: expected ANGLE_DEG/POSITION_M/VELOCITY_MPS")
        })?;
    match parts[..] {
        [a, p, v] if [a, p, v].iter().all(|x| x.is_finite() && *x >= 0.0) => {
            Ok(tpdg::dataset::BoxWidths {
                angle_deg: a,
                position_m: p,
                velocity_mps: v,
            })
        }
        _ => {
            anyhow::bail!("invalid --widths {w}: expected three finite non-negative numbers A/P/V")
        }
    }
}

fn run_sample(args: &SampleArgs) -> Result<ExitCode> {
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};
    let config = load_config(args.config.as_deref())?;
    let mut sampler = tpdg::dataset::ThetaSampler::paper(args.seed);
    sampler.kind = match args.sampler {
        SamplerArg::Box => tpdg::dataset::SamplerKind::Box,
        SamplerArg::Sphere => tpdg::dataset::SamplerKind::Sphere,
    };
    if !args.widths.is_empty() {
        sampler.boxes = args
            .widths
            .iter()
            .map(|w| parse_widths(w))
            .collect::<Result<_>>()?;
    }
    let opts = tpdg::dataset::SampleOptions {
        count: args.count,
        sampler,
        chunk_size: args.chunk_size,
        shard: args.shard,
        threads: args.threads,
        progress: true,
        command: std::env::args().collect::<Vec<_>>().join(" "),
    };
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || {
        if flag.swap(true, Ordering::SeqCst) {
            std::process::exit(130);
        }
        eprintln!("\nstopping: finished chunks are kept; run the same command to resume (Ctrl-C again to quit now)");
    })
    .context("installing the Ctrl-C handler")?;
    let m = tpdg::dataset::sample(&config, &opts, &args.out, &stop)?;
    println!("{}", serde_json::to_string_pretty(&m)?);
    Ok(if m.complete {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(130)
    })
}

fn run_dataset(cmd: &DatasetCommand) -> Result<ExitCode> {
    match cmd {
        DatasetCommand::Merge { out, shards } => {
            let inputs: Vec<&std::path::Path> = shards.iter().map(|p| p.as_path()).collect();
            let command = std::env::args().collect::<Vec<_>>().join(" ");
            let m = tpdg::dataset::merge(&inputs, out, &command)?;
            println!("{}", serde_json::to_string_pretty(&m)?);
        }
        DatasetCommand::Relabel {
            dir,
            threads,
            config,
        } => {
            let config = load_config(config.as_deref())?;
            let r = tpdg::dataset::run::relabel(&config, dir, *threads, true)?;
            println!("{}", serde_json::to_string_pretty(&r)?);
        }
        DatasetCommand::Stats { dir, json } => {
            let (m, s) = tpdg::dataset::store::load(dir)?;
            let st = tpdg::dataset::stats::stats(&m, &s);
            return print_report(&st, *json);
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// Writes to stdout; a closed pipe (`tpdg ... | head`) is not an error.
fn emit(text: &str) -> Result<()> {
    use std::io::Write;
    match std::io::stdout().lock().write_all(text.as_bytes()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e.into()),
        _ => Ok(()),
    }
}

fn run_model(cmd: &ModelCommand) -> Result<ExitCode> {
    let ModelCommand::Check { models, config } = cmd;
    let config = load_config(config.as_deref())?;
    let dir = models.clone().unwrap_or_else(|| config.models.dir.clone());
    let p = OnnxPredictor::load(&dir, &config)?;
    let mut report =
        serde_json::json!({ "models": dir, "loaded": true, "threshold": p.threshold() });
    let fixture = dir.join("fixture.json");
    let mut ok = true;
    if fixture.exists() {
        #[derive(serde::Deserialize)]
        struct Fixture {
            theta: Vec<[f32; 9]>,
            tight_prob: Vec<Vec<f32>>,
            tf_s: Vec<f32>,
        }
        let f: Fixture = serde_json::from_str(&std::fs::read_to_string(&fixture)?)
            .with_context(|| format!("reading {}", fixture.display()))?;
        let (mut dp, mut dt) = (0.0f32, 0.0f32);
        // Batch B and batch 1 must both reproduce PyTorch.
        let batch = p.predict_rows(&f.theta)?;
        for (i, row) in f.theta.iter().enumerate() {
            let single = p.predict_rows(std::slice::from_ref(row))?.remove(0);
            for got in [&batch[i], &single] {
                for (a, b) in got.tight_prob.iter().zip(&f.tight_prob[i]) {
                    dp = dp.max((a - b).abs());
                }
                dt = dt.max((got.tf_s - f.tf_s[i]).abs());
            }
        }
        ok = dp <= 1e-4 && dt <= 1e-4;
        report["fixture_rows"] = f.theta.len().into();
        report["max_abs_diff_prob"] = f64::from(dp).into();
        report["max_abs_diff_tf_s"] = f64::from(dt).into();
    }
    report["matches_pytorch"] = ok.into();
    println!("{}", serde_json::to_string_pretty(&report)?);
    Ok(if ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

fn run_serve(config: Option<PathBuf>, listen: Option<String>) -> Result<ExitCode> {
    let mut config = Config::load_layered(config.as_deref())?;
    if let Some(l) = listen {
        config.server.listen = l;
        config.validate()?;
    }
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    // Colour only on a terminal: log collectors get plain text.
    let ansi = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let fmt = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(ansi);
    if config.server.log_format == "json" {
        fmt.json().init();
    } else {
        fmt.init();
    }
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    rt.block_on(async move {
        let state = tpdg::server::AppState::new(config.clone())?;
        let listener = tokio::net::TcpListener::bind(&config.server.listen)
            .await
            .with_context(|| format!("binding {}", config.server.listen))?;
        let admin = if config.server.admin_listen.is_empty() {
            None
        } else {
            Some(
                tokio::net::TcpListener::bind(&config.server.admin_listen)
                    .await
                    .with_context(|| format!("binding {}", config.server.admin_listen))?,
            )
        };
        let grpc = if config.server.grpc_listen.is_empty() {
            None
        } else {
            Some(
                tokio::net::TcpListener::bind(&config.server.grpc_listen)
                    .await
                    .with_context(|| format!("binding {}", config.server.grpc_listen))?,
            )
        };
        let addr = listener.local_addr()?;
        if let Some(reason) = &state.degraded_reason {
            tracing::warn!(%reason, "DEGRADED: serving the full search only");
        }
        tracing::info!(%addr, workers = state.pool.size(), queue = config.server.queue, "listening");
        // The addresses on stdout, for scripts and tests that read the first line(s). Write
        // errors are ignored: a reader that closed the pipe (`tpdg serve | head -1`) must not
        // take the service down (println! panics on EPIPE: the server died mid-request when
        // a test dropped its reader after the first line).
        let mut banner = format!("tpdg listening on http://{addr}\n");
        if let Some(a) = &admin {
            banner += &format!("tpdg metrics on http://{}/metrics\n", a.local_addr()?);
        }
        if let Some(g) = &grpc {
            banner += &format!("tpdg gRPC on {}\n", g.local_addr()?);
        }
        {
            use std::io::Write;
            let mut out = std::io::stdout().lock();
            let _ = out.write_all(banner.as_bytes()).and_then(|()| out.flush());
        }
        tpdg::server::serve_all(state, listener, admin, grpc, tpdg::server::shutdown_signal())
            .await?;
        tracing::info!("drained, exiting");
        Ok::<_, anyhow::Error>(())
    })?;
    Ok(ExitCode::SUCCESS)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let other = |r: Result<ExitCode>| {
        r.unwrap_or_else(|e| {
            eprintln!("error: {}", format!("{e:#}").replace('\n', " "));
            ExitCode::from(2)
        })
    };
    match cli.command {
        Command::Sample(args) => other(run_sample(&args)),
        Command::Dataset(cmd) => other(run_dataset(&cmd)),
        Command::Model(cmd) => other(run_model(&cmd)),
        Command::Serve { config, listen } => other(run_serve(config, listen)),
        Command::Eval {
            data,
            n,
            seed,
            out,
            models,
            limit,
            full_samples,
            block,
            json,
            config,
        } => other((|| {
            let config = load_config(config.as_deref())?;
            let dir = models.unwrap_or_else(|| config.models.dir.clone());
            let input = match (&data, n, seed) {
                (Some(d), _, _) => tpdg::eval::EvalInput::TestSplit {
                    data: d,
                    limit,
                    full_search_samples: full_samples,
                },
                (None, Some(n), Some(seed)) => tpdg::eval::EvalInput::Fresh { n, seed },
                _ => anyhow::bail!("give --data DIR or --n COUNT --seed S"),
            };
            let (r, cases) = tpdg::eval::evaluate(&config, &dir, &input, block)?;
            if let Some(out) = &out {
                tpdg::eval::write_outputs(&r, &cases, out)?;
            }
            print_report(&r, json)
        })()),
        Command::Loadgen {
            url,
            rate,
            concurrency,
            duration,
            max_requests,
            seed,
            mode,
            no_trajectory,
            timeout,
            allow_remote,
            grpc,
            json,
        } => other((|| {
            use tpdg::loadgen::{Load, LoadSettings};
            let load = match (rate, concurrency) {
                (Some(r), _) => Load::Rate(r),
                (None, Some(c)) => Load::Concurrency(c),
                _ => anyhow::bail!("give --rate R or --concurrency C"),
            };
            anyhow::ensure!(
                duration.is_finite() && duration > 0.0,
                "--duration must be > 0 s"
            );
            anyhow::ensure!(
                timeout.is_finite() && timeout > 0.0,
                "--timeout must be > 0 s"
            );
            let settings = LoadSettings {
                load,
                duration: std::time::Duration::from_secs_f64(duration),
                max_requests,
                seed,
                mode: mode.into(),
                include_trajectory: !no_trajectory,
                allow_remote,
                grpc,
            };
            let rt = tokio::runtime::Runtime::new()?;
            let report = rt.block_on(tpdg::loadgen::run(
                &url,
                &settings,
                std::time::Duration::from_secs_f64(timeout),
            ))?;
            print_report(&report, json)
        })()),
        Command::Sim {
            url,
            theta,
            replan_every,
            step,
            final_hold,
            disturbance,
            mode,
            config,
            grpc,
            json,
        } => other((|| {
            let config = load_config(config.as_deref())?;
            let theta = match theta.as_deref() {
                None => Theta::nominal(),
                Some(src) => read_theta(src)?,
            };
            let settings = tpdg::sim::SimSettings {
                replan_every_s: replan_every,
                step_s: step,
                final_hold_s: final_hold,
                disturbance_mps2: disturbance,
                mode: mode.into(),
            };
            let rt = tokio::runtime::Runtime::new()?;
            // Inside the runtime: the gRPC channel spawns its worker on creation.
            let report = rt.block_on(async {
                let client =
                    tpdg::client::Client::new(&url, grpc.as_deref(), tpdg::sim::CLIENT_TIMEOUT)?;
                anyhow::Ok(tpdg::sim::fly(&client, &config, &theta, &settings).await?)
            })?;
            print_report(&report, json)
        })()),
        Command::Solve(args) => match solve(&args) {
            Ok(resp) => {
                match serde_json::to_string_pretty(&resp) {
                    Ok(s) => println!("{s}"),
                    Err(e) => {
                        eprintln!("error: cannot serialise result: {e}");
                        return ExitCode::from(1);
                    }
                }
                if resp.status == Status::Failed {
                    ExitCode::from(1)
                } else {
                    ExitCode::SUCCESS
                }
            }
            Err(InputError(e)) => {
                eprintln!("error: {}", format!("{e:#}").replace('\n', " "));
                ExitCode::from(2)
            }
        },
    }
}
