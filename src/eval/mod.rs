//! `tpdg eval`: the paper's results table, measured on the held-out test split.
//!
//! For every test theta (the draw numbers `scripts/train.py` wrote to `test_split.json` beside
//! the models, never seen in training or model selection) it runs the T-PDG pipeline with the
//! trained models and records the path taken, phase timings, whether the first reduced solve
//! passed the guard, and the fuel gap to the full search's optimum stored in the dataset. Every
//! returned trajectory is re-checked independently. The full LCvx search is re-timed on a
//! subset in the same run, so the speed-up compares like with like. It also recomputes the
//! models' accuracy (tight bits at the manifest threshold, tf error) on the same split.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

use serde::Serialize;

use crate::config::Config;
use crate::dataset::store::{self, Samples};
use crate::predict::OnnxPredictor;
use crate::predict::onnx::theta_row_f32;
use crate::problem::Problem;
use crate::solve::{Path as SolvePath, Status, check, solve_free_tf, solve_tpdg};

/// Errors of an evaluation run.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// Dataset problem.
    #[error(transparent)]
    Store(#[from] store::StoreError),
    /// Model problem.
    #[error(transparent)]
    Model(#[from] crate::predict::ModelError),
    /// The split file is missing or does not match the dataset.
    #[error("test split: {0}")]
    Split(String),
}

/// Mean, percentiles and standard deviation of a sample of durations, ms.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct Summary {
    /// Mean.
    pub mean: f64,
    /// Standard deviation.
    pub sd: f64,
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest.
    pub max: f64,
}

impl Summary {
    /// Summary of `xs` (empty: all zero).
    pub fn of(xs: &[f64]) -> Self {
        if xs.is_empty() {
            return Summary::default();
        }
        let mut v = xs.to_vec();
        v.sort_by(f64::total_cmp);
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
        Summary {
            mean,
            sd,
            p50: percentile(&v, 0.5),
            p99: percentile(&v, 0.99),
            max: v[v.len() - 1],
        }
    }
}

/// Model accuracy on the split.
#[derive(Debug, Clone, Serialize)]
pub struct Accuracy {
    /// Decision threshold used.
    pub threshold: f32,
    /// Fraction of correctly predicted bits.
    pub element_accuracy: f64,
    /// Fraction of tight bits predicted tight.
    pub recall_tight: f64,
    /// Fraction of samples with every bit right.
    pub exact_match: f64,
    /// tf RMSE, s.
    pub tf_rmse_s: f64,
    /// Largest tf error, s.
    pub tf_max_abs_error_s: f64,
}

/// The evaluation table.
#[derive(Debug, Clone, Serialize)]
pub struct EvalReport {
    /// Test theta evaluated.
    pub samples: usize,
    /// How often each path was taken.
    pub paths: BTreeMap<String, usize>,
    /// Fraction where the first reduced solve at the predicted tf passed the guard.
    pub first_try_pass: f64,
    /// Every answer optimal and passing an independent re-check.
    pub all_verified: bool,
    /// Answers that were not optimal (should be 0: every test theta is feasible).
    pub not_optimal: usize,
    /// Relative fuel gap to the dataset's full-search optimum, percent.
    pub fuel_gap_pct_median: f64,
    /// 95th percentile of the fuel gap, percent.
    pub fuel_gap_pct_p95: f64,
    /// Worst fuel gap, percent.
    pub fuel_gap_pct_max: f64,
    /// Pipeline phase timings, ms.
    pub predict_ms: Summary,
    /// First reduced solve(s).
    pub reduced_solve_ms: Summary,
    /// Guard.
    pub guard_ms: Summary,
    /// Whole pipeline.
    pub total_ms: Summary,
    /// Full LCvx search on the first `full_search_samples` test theta, same run.
    pub full_search_ms: Summary,
    /// How many theta the full search was timed on.
    pub full_search_samples: usize,
    /// Median speed-up, full search p50 / pipeline p50 (same run).
    pub speedup_p50: f64,
    /// Model accuracy on the same split.
    pub accuracy: Accuracy,
}

/// Nearest-rank percentile of an ascending slice (NaN when empty).
fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((p * (sorted.len() - 1) as f64).round() as usize).min(sorted.len() - 1)]
}

/// Rows of `samples` whose draw numbers are listed in `models_dir/test_split.json`.
pub fn test_rows(samples: &Samples, models_dir: &Path) -> Result<Vec<usize>, EvalError> {
    let path = models_dir.join("test_split.json");
    let text = std::fs::read_to_string(&path)
        .map_err(|e| EvalError::Split(format!("{}: {e}", path.display())))?;
    #[derive(serde::Deserialize)]
    struct Split {
        index: Vec<u64>,
    }
    let split: Split = serde_json::from_str(&text).map_err(|e| EvalError::Split(e.to_string()))?;
    let by_index: std::collections::HashMap<u64, usize> = samples
        .index
        .iter()
        .enumerate()
        .map(|(row, &i)| (i, row))
        .collect();
    split
        .index
        .iter()
        .map(|i| {
            by_index
                .get(i)
                .copied()
                .ok_or_else(|| EvalError::Split(format!("draw {i} is not in the dataset")))
        })
        .collect()
}

/// Runs the evaluation on at most `limit` test theta, timing the full search on
/// `full_search_samples` of them.
pub fn evaluate(
    config: &Config,
    data_dir: &Path,
    models_dir: &Path,
    limit: Option<usize>,
    full_search_samples: usize,
) -> Result<EvalReport, EvalError> {
    let (_, samples) = store::load(data_dir)?;
    let predictor = OnnxPredictor::load(models_dir, config)?;
    let mut rows = test_rows(&samples, models_dir)?;
    if let Some(l) = limit {
        rows.truncate(l);
    }

    // Accuracy of the models on the split (batch inference).
    let thetas: Vec<[f32; 9]> = rows
        .iter()
        .map(|&r| theta_row_f32(&samples.theta_of(r)))
        .collect();
    let preds = predictor.predict_rows(&thetas)?;
    let thr = predictor.threshold();
    let (mut right, mut total, mut tp, mut pos, mut exact) =
        (0usize, 0usize, 0usize, 0usize, 0usize);
    let (mut se, mut max_err) = (0.0f64, 0.0f64);
    for (p, &r) in preds.iter().zip(&rows) {
        let truth = samples.strategy_row(r);
        let mut all = true;
        for (&prob, &t) in p.tight_prob.iter().zip(truth) {
            let (pred, t) = (prob >= thr, t != 0);
            right += usize::from(pred == t);
            all &= pred == t;
            pos += usize::from(t);
            tp += usize::from(pred && t);
        }
        total += truth.len();
        exact += usize::from(all);
        let e = f64::from(p.tf_s) - samples.tf_s[r];
        se += e * e;
        max_err = max_err.max(e.abs());
    }
    let n = rows.len().max(1) as f64;
    let accuracy = Accuracy {
        threshold: thr,
        element_accuracy: right as f64 / total.max(1) as f64,
        recall_tight: tp as f64 / pos.max(1) as f64,
        exact_match: exact as f64 / n,
        tf_rmse_s: (se / n).sqrt(),
        tf_max_abs_error_s: max_err,
    };

    // The online pipeline, one theta at a time (what the service does per request).
    let mut paths = BTreeMap::<String, usize>::new();
    let (mut first_pass, mut not_optimal, mut all_verified) = (0usize, 0usize, true);
    let mut gaps = Vec::new();
    let (mut t_pred, mut t_red, mut t_guard, mut t_total) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for &r in &rows {
        let problem = problem_of(config, &samples, r);
        let resp = solve_tpdg(&problem, &predictor, None);
        *paths.entry(resp.path.as_str().to_string()).or_default() += 1;
        first_pass += usize::from(resp.path == SolvePath::Reduced);
        t_pred.push(resp.timings_ms.predict);
        t_red.push(resp.timings_ms.reduced_solve);
        t_guard.push(resp.timings_ms.guard);
        t_total.push(resp.timings_ms.total);
        match (&resp.status, &resp.solution) {
            (Status::Optimal, Some(sol)) => {
                let ok = check(&problem, &sol.trajectory).is_ok_and(|c| c.passed);
                all_verified &= ok;
                let full = samples.fuel_kg[r];
                gaps.push(100.0 * (sol.fuel_kg - full) / full);
            }
            _ => {
                not_optimal += 1;
                all_verified = false;
            }
        }
    }
    gaps.sort_by(f64::total_cmp);

    // The baseline in the same run.
    let k = full_search_samples.min(rows.len());
    let t_full: Vec<f64> = rows[..k]
        .iter()
        .map(|&r| {
            let problem = problem_of(config, &samples, r);
            let t = Instant::now();
            let _ = solve_free_tf(&problem, None);
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    let (total_ms, full_search_ms) = (Summary::of(&t_total), Summary::of(&t_full));
    Ok(EvalReport {
        samples: rows.len(),
        paths,
        first_try_pass: first_pass as f64 / n,
        all_verified,
        not_optimal,
        fuel_gap_pct_median: percentile(&gaps, 0.5),
        fuel_gap_pct_p95: percentile(&gaps, 0.95),
        fuel_gap_pct_max: gaps.last().copied().unwrap_or(f64::NAN),
        predict_ms: Summary::of(&t_pred),
        reduced_solve_ms: Summary::of(&t_red),
        guard_ms: Summary::of(&t_guard),
        total_ms,
        full_search_ms,
        full_search_samples: k,
        speedup_p50: full_search_ms.p50 / total_ms.p50,
        accuracy,
    })
}

fn problem_of(config: &Config, samples: &Samples, row: usize) -> Problem {
    let theta = samples.theta_of(row);
    let si = theta
        .validate(&config.limits)
        .expect("dataset theta are valid");
    Problem::new(config, &si)
}

impl std::fmt::Display for EvalReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let a = &self.accuracy;
        writeln!(f, "test theta: {}   paths: {:?}", self.samples, self.paths)?;
        writeln!(f, "| metric | tpdg | paper (Table 3) |")?;
        writeln!(f, "|---|---|---|")?;
        writeln!(
            f,
            "| NN prediction, mean ms | {:.3} | 6.3 |",
            self.predict_ms.mean
        )?;
        writeln!(
            f,
            "| reduced solve, mean ms | {:.2} | 33.3 |",
            self.reduced_solve_ms.mean
        )?;
        writeln!(
            f,
            "| feasibility check (guard), mean ms | {:.4} | 333.7 |",
            self.guard_ms.mean
        )?;
        writeln!(
            f,
            "| first try passed | {:.2} % | 83.74 % |",
            100.0 * self.first_try_pass
        )?;
        writeln!(
            f,
            "| total, mean (sd) ms | {:.2} ({:.2}) | 373.3 (635.4) |",
            self.total_ms.mean, self.total_ms.sd
        )?;
        writeln!(
            f,
            "| total p50 / p99 ms | {:.2} / {:.2} | |",
            self.total_ms.p50, self.total_ms.p99
        )?;
        writeln!(
            f,
            "| full LCvx search, mean (sd) ms, {} theta | {:.1} ({:.1}) | 1673.3 (352.2) |",
            self.full_search_samples, self.full_search_ms.mean, self.full_search_ms.sd
        )?;
        writeln!(
            f,
            "| speed-up (p50 / p50) | {:.1} x | 4.5 x (means) |",
            self.speedup_p50
        )?;
        writeln!(
            f,
            "| feasible answers verified | {} | 100 % |",
            if self.all_verified { "100 %" } else { "NO" }
        )?;
        writeln!(
            f,
            "| fuel gap median / p95 / max | {:.4} / {:.4} / {:.4} % | |",
            self.fuel_gap_pct_median, self.fuel_gap_pct_p95, self.fuel_gap_pct_max
        )?;
        writeln!(
            f,
            "| constraint bits: element accuracy | {:.3} % | 94.01 % |",
            100.0 * a.element_accuracy
        )?;
        writeln!(
            f,
            "| constraint bits: recall of tight | {:.3} % | |",
            100.0 * a.recall_tight
        )?;
        writeln!(
            f,
            "| constraint bits: exact match | {:.2} % | |",
            100.0 * a.exact_match
        )?;
        writeln!(
            f,
            "| tf RMSE s (MSE s^2) | {:.3} ({:.3}) | 10.2 (104) |",
            a.tf_rmse_s,
            a.tf_rmse_s.powi(2)
        )?;
        Ok(())
    }
}
