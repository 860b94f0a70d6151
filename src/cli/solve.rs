//! `tpdg solve`: one landing problem, answered as the service would, printed as JSON.

use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Result, anyhow};
use clap::ValueEnum;
use tpdg::Problem;
use tpdg::api::{Mode, OnInfeasible};
use tpdg::predict::{
    ModelSource, NoPredictor, OnnxPredictor, OraclePredictor, PerturbPredictor, StrategyPredictor,
};
use tpdg::solve::{SolveResponse, Status, solve_fixed_tf_lossless, solve_full, solve_tpdg};

use super::{ConfigArgs, emit, read_theta};

/// Arguments of `tpdg solve`.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    config: ConfigArgs,
    /// Algorithm; default `tpdg` (the shipped models), or `full` when --tf is given.
    #[arg(long, value_enum)]
    mode: Option<Mode>,
    /// Solve at this fixed final time instead of searching it, s (`--mode full` only).
    #[arg(long, value_name = "SECONDS")]
    tf: Option<f64>,
    /// Strategy predictor for `--mode tpdg`.
    #[arg(long, value_enum, default_value = "onnx")]
    predictor: PredictorKind,
    /// Model directory for `--predictor onnx` (default: `models.dir` of the config, and when
    /// that is empty the models compiled into the binary).
    #[arg(long)]
    models: Option<std::path::PathBuf>,
    /// Corrupt the prediction: flip this many random strategy bits (robustness testing).
    #[arg(long, default_value_t = 0)]
    flip_bits: usize,
    /// Corrupt the prediction: scale the predicted tf by 1 + this (e.g. 0.05).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    tf_shift: f64,
    /// Seed of the bit flips.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// When no final time reaches the target: `divert` attaches the closest safe landing,
    /// `report` gives the verdict alone (as the API's `on_infeasible`).
    #[arg(long, value_enum, default_value = "divert")]
    on_infeasible: OnInfeasible,
    /// theta as JSON, or `-` for standard input.
    #[arg(value_name = "THETA_FILE", default_value = "-")]
    theta: String,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum PredictorKind {
    /// The trained models (`models.dir` of the config, or --models; embedded by default).
    Onnx,
    /// Strategy read off a full search (costs a full search; for tests and evaluation).
    Oracle,
    /// No prediction: always the full search.
    None,
}

/// Prints the answer; exit 1 when the solve failed (no verdict), 0 for a verdict.
pub fn run(args: &Args) -> Result<ExitCode> {
    let resp = solve(args)?;
    emit(&(serde_json::to_string_pretty(&resp)? + "\n"))?;
    Ok(if resp.status == Status::Failed {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}

fn solve(args: &Args) -> Result<SolveResponse> {
    let start = Instant::now();
    let config = args.config.load()?;
    let theta = read_theta(&args.theta)?;
    let theta_si = theta.validate(&config.limits)?;
    if let Some(tf) = args.tf {
        if !(tf.is_finite() && tf > 0.0) {
            return Err(anyhow!("invalid --tf: must be finite and > 0 s (got {tf})"));
        }
        if args.mode == Some(Mode::Tpdg) {
            return Err(anyhow!(
                "invalid --tf: a fixed final time applies to --mode full only"
            ));
        }
    }
    if !(args.tf_shift.is_finite() && args.tf_shift.abs() < 1.0) {
        return Err(anyhow!(
            "invalid --tf-shift: must be within (-1, 1) (got {})",
            args.tf_shift
        ));
    }
    let mut problem = Problem::new(&config, &theta_si);
    problem.on_infeasible = args.on_infeasible;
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
                    let source = ModelSource::choose(args.models.as_deref(), &config.models.dir);
                    Box::new(OnnxPredictor::from_source(&source, &config)?)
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
