//! `tpdg dataset merge|relabel|stats`: combine the shards of a run, re-solve the labels an
//! older search got wrong, summarise a dataset.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Result;
use clap::Subcommand;

use super::{ConfigArgs, invocation, print_json, print_report};

/// The `tpdg dataset` subcommands.
#[derive(Subcommand)]
pub enum Command {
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
        /// The configuration the dataset was made with.
        #[command(flatten)]
        config: ConfigArgs,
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

/// Runs the subcommand.
pub fn run(cmd: &Command) -> Result<ExitCode> {
    match cmd {
        Command::Merge { out, shards } => {
            let inputs: Vec<&Path> = shards.iter().map(PathBuf::as_path).collect();
            let m = tpdg::dataset::merge(&inputs, out, &invocation())?;
            print_json(&m)?;
        }
        Command::Relabel {
            dir,
            threads,
            config,
        } => {
            let config = config.load()?;
            let r = tpdg::dataset::run::relabel(&config, dir, *threads, true)?;
            print_json(&r)?;
        }
        Command::Stats { dir, json } => {
            let (m, s) = tpdg::dataset::store::load(dir)?;
            let st = tpdg::dataset::stats::stats(&m, &s);
            return print_report(&st, *json);
        }
    }
    Ok(ExitCode::SUCCESS)
}
