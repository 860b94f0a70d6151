//! `tpdg eval`: the paper's results table on held-out theta, T-PDG and the full search timed
//! in the same run.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use tpdg::dataset::Distribution;
use tpdg::eval::{EvalInput, evaluate, write_outputs};
use tpdg::predict::ModelSource;

use super::{ConfigArgs, print_report};

/// Arguments of `tpdg eval`.
#[derive(clap::Args)]
#[command(group(clap::ArgGroup::new("source").required(true).args(["data", "n"])))]
pub struct Args {
    /// Dataset directory the models were trained on: evaluate on its test split.
    #[arg(long)]
    data: Option<PathBuf>,
    /// Evaluate on this many fresh draws of the paper's sampler instead (needs --seed).
    #[arg(long = "n", value_name = "COUNT", requires = "seed")]
    n: Option<u64>,
    /// Seed of the fresh draws (not the training run's).
    #[arg(long)]
    seed: Option<u64>,
    /// Which requests the fresh draws are: `paper` (the paper's sampler, first plans),
    /// `box` (first plans uniform over the bounding box of its boxes) or `flight` (in-flight
    /// re-planning states at their current mass, and a fifth of box first plans).
    #[arg(long, value_enum, default_value_t = Distribution::Paper, requires = "n")]
    distribution: Distribution,
    /// Write results.json, table.md and the plots (SVG) here.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Model directory (default: `models.dir` of the config, and when that is empty the models
    /// compiled into the binary).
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
    /// Compare the landing error of this many diverts (unreachable targets) with the minimum
    /// over a dense grid of final times (0.5 s, then 0.05 s around its best): costs about 300
    /// solves each.
    #[arg(long, default_value_t = 0)]
    divert_reference: usize,
    /// Print JSON instead of the table.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    config: ConfigArgs,
}

/// Evaluates and prints the table (and writes the outputs with --out).
pub fn run(args: &Args) -> Result<ExitCode> {
    let config = args.config.load()?;
    let models = ModelSource::choose(args.models.as_deref(), &config.models.dir);
    let input = match (&args.data, args.n, args.seed) {
        (Some(d), _, _) => EvalInput::TestSplit {
            data: d,
            limit: args.limit,
            full_search_samples: args.full_samples,
        },
        (None, Some(n), Some(seed)) => match args.distribution {
            Distribution::Paper => EvalInput::Fresh { n, seed },
            distribution => EvalInput::Drawn {
                distribution,
                n,
                seed,
            },
        },
        _ => anyhow::bail!("give --data DIR or --n COUNT --seed S"),
    };
    let (r, cases) = evaluate(&config, &models, &input, args.block, args.divert_reference)?;
    if let Some(out) = &args.out {
        write_outputs(&r, &cases, out)?;
    }
    print_report(&r, args.json)
}
