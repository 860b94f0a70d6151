//! `tpdg sample`: build training data, parallel, sharded and resumable (Ctrl-C keeps the
//! finished chunks).

use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, Result};
use clap::ValueEnum;
use tpdg::dataset::{BoxWidths, Distribution, SampleOptions, SamplerKind, Shard, ThetaSampler};

use super::{ConfigArgs, invocation, print_json};

/// Arguments of `tpdg sample`.
#[derive(clap::Args)]
pub struct Args {
    /// Draws in the whole logical run (feasible ones are kept).
    #[arg(long = "n", value_name = "COUNT")]
    count: u64,
    /// Seed of the run.
    #[arg(long)]
    seed: u64,
    /// Output dataset directory (created; an existing one of the same run is resumed).
    #[arg(long)]
    out: std::path::PathBuf,
    /// Sampling region around the nominal theta.
    #[arg(long, value_enum, default_value = "box")]
    sampler: SamplerArg,
    /// Draw this request distribution instead of the sampler's boxes (same --seed): `flight`
    /// labels in-flight re-planning states at their current mass (and a fifth of first plans
    /// over the box), `box` first plans over the bounding box of the paper's boxes.
    #[arg(long, value_enum, conflicts_with = "widths")]
    distribution: Option<Distribution>,
    /// Box full widths ANGLE_DEG/POSITION_M/VELOCITY_MPS, repeatable (each draw picks one);
    /// default: the paper's 20/500/200, 20/1000/100 and 10/100/10.
    #[arg(long, value_name = "A/P/V")]
    widths: Vec<String>,
    /// Compute only shard I of K (chunks are dealt round-robin); join with `dataset merge`.
    #[arg(long, value_name = "I/K", default_value = "0/1")]
    shard: Shard,
    /// Worker threads (0 = all cores).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Draws per chunk (the unit of resumption).
    #[arg(long, default_value_t = 500)]
    chunk_size: u64,
    #[command(flatten)]
    config: ConfigArgs,
}

#[derive(Clone, Copy, ValueEnum)]
enum SamplerArg {
    /// Uniform in the box.
    Box,
    /// Uniform in the ellipsoid inscribed in the box (the paper's Algorithm 2).
    Sphere,
}

fn parse_widths(w: &str) -> Result<BoxWidths> {
    let parts: Vec<f64> = w
        .split('/')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .with_context(|| {
            format!("invalid --widths {w}: expected ANGLE_DEG/POSITION_M/VELOCITY_MPS")
        })?;
    match parts[..] {
        [a, p, v] if [a, p, v].iter().all(|x| x.is_finite() && *x >= 0.0) => Ok(BoxWidths {
            angle_deg: a,
            position_m: p,
            velocity_mps: v,
        }),
        _ => {
            anyhow::bail!("invalid --widths {w}: expected three finite non-negative numbers A/P/V")
        }
    }
}

/// Samples; exit 130 when interrupted before the run completed.
pub fn run(args: &Args) -> Result<ExitCode> {
    let config = args.config.load()?;
    let mut sampler = ThetaSampler::paper(args.seed);
    sampler.kind = match args.sampler {
        SamplerArg::Box => SamplerKind::Box,
        SamplerArg::Sphere => SamplerKind::Sphere,
    };
    if !args.widths.is_empty() {
        sampler.boxes = args
            .widths
            .iter()
            .map(|w| parse_widths(w))
            .collect::<Result<_>>()?;
    }
    let opts = SampleOptions {
        count: args.count,
        sampler,
        distribution: args.distribution,
        chunk_size: args.chunk_size,
        shard: args.shard,
        threads: args.threads,
        progress: true,
        command: invocation(),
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
    print_json(&m)?;
    Ok(if m.complete {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(130)
    })
}
