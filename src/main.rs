//! `tpdg` command line: a thin front end over the library.

use std::io::Read;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand, ValueEnum};
use tpdg::solve::{SolveResponse, Status, solve_fixed_tf, solve_free_tf};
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

#[derive(Clone, Copy, ValueEnum)]
enum Mode {
    /// The full LCvx free-final-time search (or one fixed-tf solve with --tf).
    Full,
}

#[derive(clap::Args)]
struct SolveArgs {
    /// Mission configuration (TOML); defaults to the shipped config/default.toml.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Algorithm.
    #[arg(long, value_enum, default_value = "full")]
    mode: Mode,
    /// Solve at this fixed final time instead of searching it, s.
    #[arg(long, value_name = "SECONDS")]
    tf: Option<f64>,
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
    if let Some(tf) = args.tf {
        if !(tf.is_finite() && tf > 0.0) {
            return Err(InputError(anyhow::anyhow!(
                "invalid --tf: must be finite and > 0 s (got {tf})"
            )));
        }
    }
    let problem = Problem::new(&config, &theta_si);
    let ms = || start.elapsed().as_secs_f64() * 1e3;
    Ok(match (args.mode, args.tf) {
        (Mode::Full, Some(tf)) => {
            let out = solve_fixed_tf(&problem, tf, config.solver.time_limit_s);
            SolveResponse::from_fixed(out, ms())
        }
        (Mode::Full, None) => SolveResponse::from_search(solve_free_tf(&problem, None), ms()),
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
