//! The `tpdg` commands: one file per command with its arguments and its `run`, as in
//! mini-redis. `main.rs` only parses and dispatches here.
//!
//! Every command that needs the mission or service configuration takes the same flattened
//! [`ConfigArgs`] and reads the same layered configuration (shipped defaults < `--config` file <
//! `TPDG__SECTION__KEY` environment), so `tpdg sim` and `tpdg eval` see what `tpdg serve` sees.

mod dataset;
mod eval;
mod loadgen;
mod model;
mod sample;
mod serve;
mod sim;
mod solve;

use std::io::Read;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use tpdg::{Config, Theta};

/// The command line.
#[derive(Parser)]
#[command(
    name = "tpdg",
    version,
    about = "Powered descent guidance: LCvx solves with transformer-predicted strategies"
)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Solve one landing problem and print the result as JSON on stdout.
    Solve(solve::Args),
    /// Build training data: draw theta, label each with the full search, store .npz chunks.
    Sample(sample::Args),
    /// Inspect, relabel or combine datasets.
    #[command(subcommand)]
    Dataset(dataset::Command),
    /// Inspect the trained models.
    #[command(subcommand)]
    Model(model::Command),
    /// Run the guidance service (HTTP/JSON and gRPC): POST /solve, /solve/batch, /metrics, ...
    Serve(serve::Args),
    /// The paper's results table (Table 3) on held-out theta: T-PDG with the shipped models
    /// against the full LCvx search, in the same run.
    Eval(eval::Args),
    /// Load a running service: open loop at a fixed arrival rate (--rate) or closed loop at a
    /// fixed concurrency (--concurrency); prints throughput, latency percentiles and answers
    /// by status.
    Loadgen(loadgen::Args),
    /// Fly a simulated lander (3-DoF, variable mass, planet rotation, RK4) on the guidance of
    /// a running service, re-planning from its current state; prints touchdown errors.
    Sim(sim::Args),
}

impl Cli {
    /// Runs the command. Exit codes: 0 done, 1 the solve failed (`solve`) or the models do not
    /// match PyTorch (`model check`), 2 invalid input or configuration (one line on stderr),
    /// 130 interrupted (`sample`).
    pub fn run(self) -> ExitCode {
        let result = match self.command {
            Command::Solve(a) => solve::run(&a),
            Command::Sample(a) => sample::run(&a),
            Command::Dataset(c) => dataset::run(&c),
            Command::Model(c) => model::run(&c),
            Command::Serve(a) => serve::run(a),
            Command::Eval(a) => eval::run(&a),
            Command::Loadgen(a) => loadgen::run(&a),
            Command::Sim(a) => sim::run(&a),
        };
        result.unwrap_or_else(|e| {
            eprintln!("error: {}", format!("{e:#}").replace('\n', " "));
            ExitCode::from(2)
        })
    }
}

/// The configuration argument every command that needs the configuration flattens in.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct ConfigArgs {
    /// Configuration file (TOML) layered over the shipped defaults, then under
    /// TPDG__SECTION__KEY environment variables.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
}

/// The bearer token of a client (`tpdg sim`, `tpdg loadgen`) of a service with authentication.
#[derive(clap::Args)]
pub struct TokenArgs {
    /// File whose first line is the bearer token to send (a service with
    /// server.auth_tokens_file or TPDG_AUTH_TOKENS); the token itself is never printed.
    #[arg(long, value_name = "FILE")]
    pub token_file: Option<PathBuf>,
}

impl TokenArgs {
    /// The token, when a file was given.
    pub fn token(&self) -> Result<Option<String>> {
        let Some(path) = &self.token_file else {
            return Ok(None);
        };
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading --token-file {}", path.display()))?;
        let token = text.lines().next().unwrap_or("").trim().to_string();
        anyhow::ensure!(
            !token.is_empty(),
            "--token-file {}: the first line is empty",
            path.display()
        );
        Ok(Some(token))
    }
}

impl ConfigArgs {
    /// Defaults < file < environment, validated.
    pub fn load(&self) -> Result<Config> {
        Ok(Config::load_layered(self.config.as_deref())?)
    }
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

/// Prints a value as pretty JSON.
fn print_json<T: serde::Serialize>(v: &T) -> Result<()> {
    emit(&(serde_json::to_string_pretty(v)? + "\n"))
}

/// Writes to stdout; a closed pipe (`tpdg ... | head`) is not an error.
fn emit(text: &str) -> Result<()> {
    use std::io::Write;
    match std::io::stdout().lock().write_all(text.as_bytes()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e.into()),
        _ => Ok(()),
    }
}

/// The invocation, recorded in dataset manifests.
fn invocation() -> String {
    std::env::args().collect::<Vec<_>>().join(" ")
}
