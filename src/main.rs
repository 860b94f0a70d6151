//! `tpdg` command line: a thin front end over the library.

use std::io::Read;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand, ValueEnum};
use tpdg::predict::{NoPredictor, OraclePredictor, PerturbPredictor, StrategyPredictor};
use tpdg::solve::{SolveResponse, Status, solve_fixed_tf, solve_full, solve_tpdg};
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
    /// Algorithm.
    #[arg(long, value_enum, default_value = "full")]
    mode: Mode,
    /// Solve at this fixed final time instead of searching it, s (`--mode full` only).
    #[arg(long, value_name = "SECONDS")]
    tf: Option<f64>,
    /// Strategy predictor for `--mode tpdg` (the ONNX models will become the default).
    #[arg(long, value_enum, default_value = "oracle")]
    predictor: PredictorKind,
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

/// Invalid input or configuration: exit code 2 with a one-line message.
struct InputError(anyhow::Error);

fn load_inputs(args: &SolveArgs) -> Result<(Config, Theta)> {
    let config = match &args.config {
        Some(p) => Config::load(p)?,
        None => Config::default(),
    };
    let text = if args.theta == "-" {
        let mut s = String::new();
        std::io::stdin()
            .read_to_string(&mut s)
            .context("reading theta from stdin")?;
        s
    } else {
        std::fs::read_to_string(&args.theta)
            .with_context(|| format!("reading theta file {}", args.theta))?
    };
    let theta: Theta = serde_json::from_str(&text).context("invalid theta JSON")?;
    Ok((config, theta))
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
        if args.mode != Mode::Full {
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
    Ok(match (args.mode, args.tf) {
        (Mode::Full, Some(tf)) => {
            let out = solve_fixed_tf(&problem, tf, config.solver.time_limit_s);
            SolveResponse::from_fixed(out).finish(start)
        }
        (Mode::Full, None) => solve_full(&problem, None),
        (Mode::Tpdg, _) => {
            let base: Box<dyn StrategyPredictor> = match args.predictor {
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

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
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
