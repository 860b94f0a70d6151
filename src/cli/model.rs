//! `tpdg model check`: load the models and compare them with the training script's outputs.

use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Subcommand;
use tpdg::predict::{ModelSource, OnnxPredictor};

use super::{ConfigArgs, print_json};

/// The `tpdg model` subcommands.
#[derive(Subcommand)]
pub enum Command {
    /// Load the models (fingerprint, ONNX graphs, self-check) and compare their outputs with
    /// the training script's `fixture.json` when present; prints a JSON report.
    Check {
        /// Model directory (default: `models.dir` of the config, and when that is empty the
        /// models compiled into the binary).
        #[arg(long)]
        models: Option<std::path::PathBuf>,
        #[command(flatten)]
        config: ConfigArgs,
    },
}

/// The training script's reference outputs on fixed theta rows.
#[derive(serde::Deserialize)]
struct Fixture {
    theta: Vec<Vec<f32>>,
    tight_prob: Vec<Vec<f32>>,
    tf_s: Vec<f32>,
}

/// Largest tract-vs-PyTorch difference accepted, in probability and in seconds: both run the
/// same float32 graph, so they differ by accumulation order only (observed ~1e-6).
const TOLERANCE: f32 = 1e-4;

/// Exit 0 when the models load and match PyTorch, 1 when they load but do not match.
pub fn run(cmd: &Command) -> Result<ExitCode> {
    let Command::Check { models, config } = cmd;
    let config = config.load()?;
    let source = ModelSource::choose(models.as_deref(), &config.models.dir);
    let p = OnnxPredictor::from_source(&source, &config)?;
    let mut report = serde_json::json!({
        "models": source.describe(),
        "loaded": true,
        "threshold": p.threshold(),
    });
    let mut ok = true;
    if source.has("fixture.json") {
        let bytes = source.read("fixture.json")?;
        let f: Fixture = serde_json::from_slice(&bytes)
            .with_context(|| format!("reading {}", source.location("fixture.json")))?;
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
        ok = dp <= TOLERANCE && dt <= TOLERANCE;
        report["fixture_rows"] = f.theta.len().into();
        report["max_abs_diff_prob"] = f64::from(dp).into();
        report["max_abs_diff_tf_s"] = f64::from(dt).into();
    }
    report["matches_pytorch"] = ok.into();
    print_json(&report)?;
    Ok(if ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
