//! `tpdg eval`: the paper's results table (Table 3), measured on held-out theta.
//!
//! Two sources of held-out theta:
//! - `--data DIR`: the test split of the training dataset (the draw numbers
//!   `scripts/train.py` wrote to `test_split.json` beside the models, never seen in training or
//!   model selection). The dataset's labels (tf*, fuel, tight set from the full search) are the
//!   reference; the full search is re-timed on a subset in the same run.
//! - `--n COUNT --seed S`: fresh draws from the sampler's distribution (a seed other than the
//!   training run's). Every draw is solved by the full search in this run: that gives both the
//!   reference and the baseline timing. Infeasible draws must come back infeasible from T-PDG
//!   too.
//!
//! For every theta it runs the T-PDG pipeline with the trained models (one theta at a time, as
//! the service does per request) and records the path taken, the phase timings, whether the
//! first reduced solve passed the guard, and the fuel gap to the reference. Every returned
//! trajectory is re-checked by the full-problem checker, independently of the pipeline's own
//! guard. It also scores the models on the same set: tight bits at the manifest threshold
//! (overall and per family), tf error. [`plots`] draws the figures.

pub mod plots;

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

use serde::Serialize;

use crate::config::Config;
use crate::dataset::ThetaSampler;
use crate::dataset::store::{self, Samples};
use crate::predict::onnx::theta_row_f32;
use crate::predict::{OnnxPredictor, Strategy};
use crate::problem::{Catalogue, Family, Problem, Theta};
use crate::solve::{
    Path as SolvePath, SearchOutcome, Status, Trajectory, check, solve_free_tf, solve_tpdg,
};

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
    /// Fresh draws were asked for with the training run's seed (they would be training theta).
    #[error(
        "--seed {0} is the seed of the models' training dataset: those theta were trained on; \
         pick another seed"
    )]
    TrainingSeed(u64),
    /// The output directory cannot be written.
    #[error("cannot write {path}: {message}")]
    Output {
        /// File or directory.
        path: String,
        /// The error.
        message: String,
    },
}

/// Mean, percentiles and standard deviation of a sample of durations, ms (eval and loadgen).
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct Summary {
    /// Mean.
    pub mean: f64,
    /// Standard deviation.
    pub sd: f64,
    /// Median.
    pub p50: f64,
    /// 90th percentile.
    pub p90: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest.
    pub max: f64,
    /// Number of samples.
    pub count: usize,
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
            p90: percentile(&v, 0.9),
            p99: percentile(&v, 0.99),
            max: v[v.len() - 1],
            count: v.len(),
        }
    }
}

/// Model accuracy on the evaluated set.
#[derive(Debug, Clone, Serialize)]
pub struct Accuracy {
    /// Decision threshold used.
    pub threshold: f32,
    /// Theta scored (feasible ones with a reference).
    pub samples: usize,
    /// Fraction of correctly predicted bits.
    pub element_accuracy: f64,
    /// Fraction of tight bits predicted tight.
    pub recall_tight: f64,
    /// Fraction of samples with every bit right.
    pub exact_match: f64,
    /// tf RMSE, s.
    pub tf_rmse_s: f64,
    /// tf mean absolute error, s.
    pub tf_mae_s: f64,
    /// Largest tf error, s.
    pub tf_max_abs_error_s: f64,
    /// Accuracy and recall per constraint family.
    pub per_family: Vec<FamilyAccuracy>,
    /// Per catalogue entry: fraction of theta where it is right.
    pub per_bit_accuracy: Vec<f64>,
    /// Per catalogue entry: fraction of its tight cases predicted tight (NaN-free: 1 when it
    /// is never tight).
    pub per_bit_recall: Vec<f64>,
    /// Per catalogue entry: fraction of theta where it is tight (reference).
    pub per_bit_tight_rate: Vec<f64>,
}

/// Bit accuracy of one constraint family.
#[derive(Debug, Clone, Serialize)]
pub struct FamilyAccuracy {
    /// Family name.
    pub family: String,
    /// Catalogue index of its first entry.
    pub offset: usize,
    /// Catalogue entries of the family.
    pub entries: usize,
    /// Fraction of its bits predicted right.
    pub accuracy: f64,
    /// Fraction of its tight bits predicted tight (1 when none is tight).
    pub recall: f64,
    /// Fraction of its bits that are tight.
    pub tight_rate: f64,
}

/// Where the evaluated theta came from.
#[derive(Debug, Clone, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Source {
    /// The test split of a dataset.
    TestSplit {
        /// Dataset directory.
        data: String,
    },
    /// Fresh draws of the sampler.
    Fresh {
        /// Draws.
        n: u64,
        /// Seed.
        seed: u64,
    },
}

/// The evaluation table.
#[derive(Debug, Clone, Serialize)]
pub struct EvalReport {
    /// Where the theta came from.
    pub source: Source,
    /// T-PDG and the full search alternated in blocks of this many theta (1: back to back on
    /// each theta).
    pub interleave_block: usize,
    /// Theta evaluated.
    pub samples: usize,
    /// Of which the reference (full search) found feasible.
    pub feasible: usize,
    /// Reference infeasible theta that T-PDG also reported infeasible.
    pub infeasible_agreed: usize,
    /// Theta where the two disagree on feasibility, with what T-PDG said.
    pub disagreements: Vec<String>,
    /// Reference-infeasible theta for which T-PDG returned a verified trajectory (the full
    /// search's scan missed the feasible window).
    pub found_where_search_failed: usize,
    /// How often each path was taken.
    pub paths: BTreeMap<String, usize>,
    /// Fraction of feasible theta where the first reduced solve at the predicted tf passed.
    pub first_try_pass: f64,
    /// Fraction that passed after repair rounds or at another tf of the schedule.
    pub repaired: f64,
    /// Fraction answered by the full-search fallback.
    pub fallback: f64,
    /// Fraction of feasible theta answered optimal with a trajectory that passes an
    /// independent re-check.
    pub verified: f64,
    /// Every trajectory T-PDG returned passes the independent re-check, and every feasible
    /// theta got one.
    pub all_verified: bool,
    /// Feasible theta not answered optimal (should be 0).
    pub not_optimal: usize,
    /// Relative fuel gap to the reference optimum, percent: median.
    pub fuel_gap_pct_median: f64,
    /// 99th percentile of the fuel gap, percent.
    pub fuel_gap_pct_p99: f64,
    /// Worst fuel gap, percent.
    pub fuel_gap_pct_max: f64,
    /// |tf of the answer - reference tf*|, s: mean.
    pub answer_tf_error_mean_s: f64,
    /// Pipeline phase timings, ms (feasible theta; the paper's table).
    pub predict_ms: Summary,
    /// First reduced solve(s).
    pub reduced_solve_ms: Summary,
    /// Guard.
    pub guard_ms: Summary,
    /// Repair rounds (theta that needed them).
    pub repair_ms: Summary,
    /// Full-search fallback (theta that needed it).
    pub fallback_ms: Summary,
    /// Whole pipeline.
    pub total_ms: Summary,
    /// Full LCvx search, same run.
    pub full_search_ms: Summary,
    /// T-PDG on reference-infeasible theta (it has to fall back to prove it).
    pub infeasible_total_ms: Summary,
    /// Full search on reference-infeasible theta.
    pub infeasible_full_search_ms: Summary,
    /// Full-search solves per theta (mean).
    pub full_search_solves_mean: f64,
    /// Median speed-up on feasible theta, full search p50 / pipeline p50 (same run).
    pub speedup_p50: f64,
    /// Speed-up of the means on feasible theta (the paper's figure).
    pub speedup_mean: f64,
    /// Model accuracy on the same set.
    pub accuracy: Accuracy,
}

/// The full search's answer for a feasible theta: the reference T-PDG is scored against.
#[derive(Debug, Clone, PartialEq)]
pub struct Label {
    /// Optimal final time tf*, s.
    pub tf_s: f64,
    /// Optimal fuel, kg.
    pub fuel_kg: f64,
    /// Tight bits at the optimum, catalogue order.
    pub tight: Vec<bool>,
}

/// One evaluated theta (what the plots need).
#[derive(Debug, Clone)]
pub struct Case {
    /// The theta.
    pub theta: Theta,
    /// Reference (None: infeasible).
    pub reference: Option<Label>,
    /// T-PDG total time, ms.
    pub tpdg_ms: f64,
    /// Full search time, ms, when timed.
    pub full_ms: Option<f64>,
    /// T-PDG path.
    pub path: SolvePath,
    /// T-PDG answer: trajectory and tight set, when optimal.
    pub answer: Option<(Trajectory, Vec<usize>)>,
    /// Thrust bounds rho_min, rho_max of this theta, N.
    pub rho: (f64, f64),
}

/// Nearest-rank percentile of an ascending slice (NaN when empty).
pub fn percentile(sorted: &[f64], p: f64) -> f64 {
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

/// The seed of the dataset the models were trained on, when its manifest can be found (the
/// models' manifest names the dataset directory; its manifest is also committed under
/// `datasets/NAME/`).
fn training_seed(models_dir: &Path) -> Option<u64> {
    let text = std::fs::read_to_string(models_dir.join("manifest.json")).ok()?;
    let m: serde_json::Value = serde_json::from_str(&text).ok()?;
    let data = std::path::PathBuf::from(m.pointer("/dataset/path")?.as_str()?);
    let name = data.file_name()?.to_owned();
    [
        data.join("manifest.json"),
        Path::new("datasets").join(name).join("manifest.json"),
    ]
    .iter()
    .find_map(|p| {
        let t = std::fs::read_to_string(p).ok()?;
        let v: serde_json::Value = serde_json::from_str(&t).ok()?;
        v.pointer("/sampler/seed")?.as_u64()
    })
}

/// What to evaluate on.
#[derive(Debug, Clone)]
pub enum EvalInput<'a> {
    /// The test split of this dataset; the full search is re-timed on at most
    /// `full_search_samples` of them.
    TestSplit {
        /// Dataset directory.
        data: &'a Path,
        /// Use at most this many test theta.
        limit: Option<usize>,
        /// Full-search timings on this many.
        full_search_samples: usize,
    },
    /// `n` fresh draws of the paper's sampler with `seed`.
    Fresh {
        /// Draws.
        n: u64,
        /// Seed.
        seed: u64,
    },
}

struct Reference {
    theta: Theta,
    /// None when infeasible.
    label: Option<Label>,
    full_ms: Option<f64>,
    full_solves: Option<usize>,
}

/// Runs the evaluation.
///
/// `block`: T-PDG and the full search alternate in blocks of this many theta (see the loop;
/// 1 = back to back on each theta).
pub fn evaluate(
    config: &Config,
    models_dir: &Path,
    input: &EvalInput<'_>,
    block: usize,
) -> Result<(EvalReport, Vec<Case>), EvalError> {
    let predictor = OnnxPredictor::load(models_dir, config)?;
    // What to run: theta, the dataset's label if any, whether to time the full search.
    let (source, pending): (Source, Vec<(Theta, Option<Label>, bool)>) = match *input {
        EvalInput::TestSplit {
            data,
            limit,
            full_search_samples,
        } => {
            let (_, samples) = store::load(data)?;
            let mut rows = test_rows(&samples, models_dir)?;
            if let Some(l) = limit {
                rows.truncate(l);
            }
            let refs = rows
                .iter()
                .enumerate()
                .map(|(i, &r)| {
                    let label = Label {
                        tf_s: samples.tf_s[r],
                        fuel_kg: samples.fuel_kg[r],
                        tight: samples.strategy_row(r).iter().map(|&b| b != 0).collect(),
                    };
                    (samples.theta_of(r), Some(label), i < full_search_samples)
                })
                .collect();
            (
                Source::TestSplit {
                    data: data.display().to_string(),
                },
                refs,
            )
        }
        EvalInput::Fresh { n, seed } => {
            if training_seed(models_dir) == Some(seed) {
                return Err(EvalError::TrainingSeed(seed));
            }
            let sampler = ThetaSampler::paper(seed);
            let refs = (0..n).map(|i| (sampler.draw(i), None, true)).collect();
            (Source::Fresh { n, seed }, refs)
        }
    };

    // The online pipeline, one theta at a time (what the service does per request).
    let mut paths = BTreeMap::<String, usize>::new();
    let (mut first_pass, mut repaired, mut fallback) = (0usize, 0usize, 0usize);
    let (mut not_optimal, mut verified, mut infeasible_agreed) = (0usize, 0usize, 0usize);
    let mut all_verified = true;
    let mut found_missed = 0usize;
    let mut gaps = Vec::new();
    let mut tf_err = Vec::new();
    let (mut t_pred, mut t_red, mut t_guard, mut t_rep, mut t_fb, mut t_total) = (
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
    );
    let mut cases = Vec::with_capacity(pending.len());
    let (mut t_inf, mut t_inf_full, mut disagreements) = (Vec::new(), Vec::new(), Vec::new());
    let mut refs: Vec<Reference> = Vec::with_capacity(pending.len());
    // T-PDG and the full search in alternating blocks of `block` theta (T-PDG on the block,
    // then the full search on the same block; the next block the other way round), so
    // drifting machine state (clock, thermal, allocator) hits both alike. With block = 1 they
    // run back to back on each theta, and every T-PDG answer then starts with caches the full
    // search has just evicted.
    let block = block.max(1);
    let mut runs = Vec::with_capacity(pending.len());
    for (b, chunk) in pending.chunks(block).enumerate() {
        let time_block = || -> Vec<Option<(f64, usize, Option<Label>)>> {
            chunk
                .iter()
                .map(|(theta, _, timed)| timed.then(|| time_full(config, theta)))
                .collect()
        };
        let full_first = b % 2 == 1;
        let before = full_first.then(time_block);
        let resps: Vec<_> = chunk
            .iter()
            .map(|(theta, _, _)| solve_tpdg(&problem_of(config, theta), &predictor, None))
            .collect();
        let fulls = before.unwrap_or_else(time_block);
        runs.extend(resps.into_iter().zip(fulls));
    }
    for (i, ((theta, label, _), (resp, full))) in pending.into_iter().zip(runs).enumerate() {
        let problem = problem_of(config, &theta);
        let (full_ms, full_solves, full_label) = match full {
            Some((ms, solves, l)) => (Some(ms), Some(solves), l),
            None => (None, None, None),
        };
        // A dataset label is the reference; fresh draws take the full search's answer.
        let label = if label.is_some() { label } else { full_label };
        refs.push(Reference {
            theta,
            label,
            full_ms,
            full_solves,
        });
        let rf = &refs[i];
        *paths.entry(resp.path.as_str().to_string()).or_default() += 1;
        let tm = &resp.timings_ms;
        if rf.label.is_some() {
            t_pred.push(tm.predict);
            t_red.push(tm.reduced_solve);
            t_guard.push(tm.guard);
            if tm.repair > 0.0 {
                t_rep.push(tm.repair);
            }
            if tm.fallback > 0.0 {
                t_fb.push(tm.fallback);
            }
            t_total.push(tm.total);
        } else {
            t_inf.push(tm.total);
            t_inf_full.extend(rf.full_ms);
        }
        let mut answer = None;
        match &rf.label {
            Some(Label {
                tf_s: tf,
                fuel_kg: fuel,
                ..
            }) => {
                match resp.path {
                    SolvePath::Reduced => first_pass += 1,
                    SolvePath::Repaired => repaired += 1,
                    SolvePath::Fallback | SolvePath::Full => fallback += 1,
                }
                match (&resp.status, &resp.solution) {
                    (Status::Optimal, Some(sol)) => {
                        let ok = check(&problem, &sol.trajectory).is_ok_and(|c| c.passed);
                        all_verified &= ok;
                        verified += usize::from(ok);
                        gaps.push(100.0 * (sol.fuel_kg - fuel) / fuel);
                        tf_err.push((sol.tf_s - tf).abs());
                        answer = Some((sol.trajectory.clone(), sol.strategy.tight.clone()));
                    }
                    _ => {
                        not_optimal += 1;
                        all_verified = false;
                        disagreements.push(format!(
                            "theta {i}: feasible (tf* {tf:.3} s), T-PDG said {}: {}",
                            resp.status.as_str(),
                            resp.reason.as_deref().unwrap_or("")
                        ));
                    }
                }
            }
            None => {
                if resp.status == Status::Infeasible {
                    infeasible_agreed += 1;
                } else {
                    let verified = resp
                        .solution
                        .as_ref()
                        .is_some_and(|s| check(&problem, &s.trajectory).is_ok_and(|c| c.passed));
                    // A verified trajectory where the search found none is the search's miss,
                    // not an unsafe answer; anything else is.
                    all_verified &= verified;
                    found_missed += usize::from(verified);
                    disagreements.push(format!(
                        "theta {i}: the full search found no feasible tf, T-PDG said {}{}: {}",
                        resp.status.as_str(),
                        if verified { " (verified)" } else { "" },
                        resp.reason.as_deref().unwrap_or("")
                    ));
                }
            }
        }
        cases.push(Case {
            theta: rf.theta.clone(),
            reference: rf.label.clone(),
            tpdg_ms: tm.total,
            full_ms: rf.full_ms,
            path: resp.path,
            answer,
            rho: (problem.rho_min, problem.rho_max),
        });
    }
    gaps.sort_by(f64::total_cmp);
    let cat = Catalogue::new(config.discretisation.nodes);
    let accuracy = score(&predictor, &cat, &refs)?;
    let feasible = refs.iter().filter(|r| r.label.is_some()).count();
    let nf = feasible.max(1) as f64;
    let t_full: Vec<f64> = refs
        .iter()
        .filter(|r| r.label.is_some())
        .filter_map(|r| r.full_ms)
        .collect();
    let solves: Vec<f64> = refs
        .iter()
        .filter_map(|r| r.full_solves.map(|s| s as f64))
        .collect();
    let (total_ms, full_search_ms) = (Summary::of(&t_total), Summary::of(&t_full));
    Ok((
        EvalReport {
            source,
            interleave_block: block,
            samples: refs.len(),
            feasible,
            infeasible_agreed,
            disagreements,
            paths,
            first_try_pass: first_pass as f64 / nf,
            repaired: repaired as f64 / nf,
            fallback: fallback as f64 / nf,
            verified: verified as f64 / nf,
            all_verified,
            found_where_search_failed: found_missed,
            not_optimal,
            fuel_gap_pct_median: percentile(&gaps, 0.5),
            fuel_gap_pct_p99: percentile(&gaps, 0.99),
            fuel_gap_pct_max: gaps.last().copied().unwrap_or(f64::NAN),
            answer_tf_error_mean_s: tf_err.iter().sum::<f64>() / tf_err.len().max(1) as f64,
            predict_ms: Summary::of(&t_pred),
            reduced_solve_ms: Summary::of(&t_red),
            guard_ms: Summary::of(&t_guard),
            repair_ms: Summary::of(&t_rep),
            fallback_ms: Summary::of(&t_fb),
            total_ms,
            full_search_ms,
            infeasible_total_ms: Summary::of(&t_inf),
            infeasible_full_search_ms: Summary::of(&t_inf_full),
            full_search_solves_mean: solves.iter().sum::<f64>() / solves.len().max(1) as f64,
            speedup_p50: full_search_ms.p50 / total_ms.p50,
            speedup_mean: full_search_ms.mean / total_ms.mean,
            accuracy,
        },
        cases,
    ))
}

/// Times the full search on `theta`: (ms, solves, reference label when feasible).
fn time_full(config: &Config, theta: &Theta) -> (f64, usize, Option<Label>) {
    let problem = problem_of(config, theta);
    let t = Instant::now();
    let res = solve_free_tf(&problem, None);
    let ms = t.elapsed().as_secs_f64() * 1e3;
    let label = match &res.outcome {
        SearchOutcome::Optimal { solution, .. } => {
            let s = Strategy::of_solution(&problem, solution);
            Some(Label {
                tf_s: solution.tf_s,
                fuel_kg: solution.fuel_kg,
                tight: s.tight,
            })
        }
        _ => None,
    };
    (ms, res.solves, label)
}

/// Scores the models (batch inference) against the references.
fn score(
    predictor: &OnnxPredictor,
    cat: &Catalogue,
    refs: &[Reference],
) -> Result<Accuracy, EvalError> {
    let labelled: Vec<(&Theta, &Label)> = refs
        .iter()
        .filter_map(|r| r.label.as_ref().map(|l| (&r.theta, l)))
        .collect();
    let rows: Vec<[f32; 9]> = labelled.iter().map(|(t, _)| theta_row_f32(t)).collect();
    let preds = predictor.predict_rows(&rows)?;
    let thr = predictor.threshold();
    let nbits = cat.len();
    let (mut right, mut tp, mut pos) = (
        vec![0usize; nbits],
        vec![0usize; nbits],
        vec![0usize; nbits],
    );
    let mut exact = 0usize;
    let (mut se, mut ae, mut max_err) = (0.0f64, 0.0f64, 0.0f64);
    for (p, (_, label)) in preds.iter().zip(&labelled) {
        let (tf, truth) = (&label.tf_s, &label.tight);
        let mut all = true;
        for (i, (&prob, &t)) in p.tight_prob.iter().zip(truth).enumerate() {
            let pred = prob >= thr;
            right[i] += usize::from(pred == t);
            all &= pred == t;
            pos[i] += usize::from(t);
            tp[i] += usize::from(pred && t);
        }
        exact += usize::from(all);
        let e = f64::from(p.tf_s) - tf;
        se += e * e;
        ae += e.abs();
        max_err = max_err.max(e.abs());
    }
    let n = labelled.len().max(1) as f64;
    let ratio = |a: usize, b: usize| if b == 0 { 1.0 } else { a as f64 / b as f64 };
    let per_family = Family::ORDER
        .iter()
        .map(|&f| {
            let idx: Vec<usize> = (0..f.count(cat.nodes()))
                .map(|k| cat.offset(f) + k)
                .collect();
            let sum = |v: &[usize]| idx.iter().map(|&i| v[i]).sum::<usize>();
            FamilyAccuracy {
                family: f.name().to_string(),
                offset: cat.offset(f),
                entries: idx.len(),
                accuracy: sum(&right) as f64 / (idx.len() as f64 * n),
                recall: ratio(sum(&tp), sum(&pos)),
                tight_rate: sum(&pos) as f64 / (idx.len() as f64 * n),
            }
        })
        .collect();
    Ok(Accuracy {
        threshold: thr,
        samples: labelled.len(),
        element_accuracy: right.iter().sum::<usize>() as f64 / (nbits as f64 * n),
        recall_tight: ratio(tp.iter().sum(), pos.iter().sum()),
        exact_match: exact as f64 / n,
        tf_rmse_s: (se / n).sqrt(),
        tf_mae_s: ae / n,
        tf_max_abs_error_s: max_err,
        per_family,
        per_bit_accuracy: right.iter().map(|&r| r as f64 / n).collect(),
        per_bit_recall: tp.iter().zip(&pos).map(|(&a, &b)| ratio(a, b)).collect(),
        per_bit_tight_rate: pos.iter().map(|&p| p as f64 / n).collect(),
    })
}

/// Writes `results.json`, `table.md` and the plots into `dir`.
pub fn write_outputs(report: &EvalReport, cases: &[Case], dir: &Path) -> Result<(), EvalError> {
    let out = |path: &Path, e: &dyn std::fmt::Display| EvalError::Output {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    std::fs::create_dir_all(dir).map_err(|e| out(dir, &e))?;
    let json = dir.join("results.json");
    let text = serde_json::to_string_pretty(report).map_err(|e| out(&json, &e))? + "\n";
    std::fs::write(&json, text).map_err(|e| out(&json, &e))?;
    let md = dir.join("table.md");
    std::fs::write(&md, report.to_string()).map_err(|e| out(&md, &e))?;
    plots::draw_all(report, cases, dir).map_err(|e| out(dir, &e))?;
    Ok(())
}

fn problem_of(config: &Config, theta: &Theta) -> Problem {
    let si = theta
        .validate(&config.limits)
        .expect("dataset and sampler theta are valid");
    Problem::new(config, &si)
}

impl std::fmt::Display for EvalReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let a = &self.accuracy;
        let src = match &self.source {
            Source::TestSplit { data } => format!("test split of {data}"),
            Source::Fresh { n, seed } => {
                format!("{n} fresh draws of the paper's sampler, seed {seed}")
            }
        };
        writeln!(
            f,
            "Held-out theta: {} ({src}); {} feasible, {} infeasible (T-PDG agreed on {}). Paths: {:?}.",
            self.samples,
            self.feasible,
            self.samples - self.feasible,
            self.infeasible_agreed,
            self.paths
        )?;
        writeln!(
            f,
            "T-PDG and the full search alternated {}, one theta at a time each.",
            if self.interleave_block == 1 {
                "back to back on every theta".to_string()
            } else {
                format!("in blocks of {} theta", self.interleave_block)
            }
        )?;
        writeln!(f)?;
        writeln!(
            f,
            "| phase, ms | mean | sd | p50 | p99 | n | paper mean (sd) |"
        )?;
        writeln!(f, "|---|---|---|---|---|---|---|")?;
        let row = |f: &mut std::fmt::Formatter<'_>, name: &str, s: &Summary, paper: &str| {
            writeln!(
                f,
                "| {name} | {:.3} | {:.3} | {:.3} | {:.3} | {} | {paper} |",
                s.mean, s.sd, s.p50, s.p99, s.count
            )
        };
        row(f, "NN prediction (both models)", &self.predict_ms, "6.3")?;
        row(f, "reduced solve", &self.reduced_solve_ms, "33.3")?;
        row(f, "guard (feasibility check)", &self.guard_ms, "333.7")?;
        row(f, "repair rounds (when needed)", &self.repair_ms, "")?;
        row(
            f,
            "fallback full search (when needed)",
            &self.fallback_ms,
            "",
        )?;
        row(f, "**T-PDG total**", &self.total_ms, "373.3 (635.4)")?;
        row(
            f,
            "**full LCvx search**",
            &self.full_search_ms,
            "1673.3 (352.2)",
        )?;
        if self.samples > self.feasible {
            row(
                f,
                "T-PDG on infeasible theta",
                &self.infeasible_total_ms,
                "",
            )?;
            row(
                f,
                "full search on infeasible theta",
                &self.infeasible_full_search_ms,
                "",
            )?;
        }
        writeln!(f)?;
        writeln!(
            f,
            "Phase rows are over the feasible theta (each phase over the theta that ran it); \
             the infeasible ones are timed separately."
        )?;
        writeln!(f)?;
        writeln!(f, "| outcome | tpdg | paper |")?;
        writeln!(f, "|---|---|---|")?;
        writeln!(
            f,
            "| speed-up on feasible theta, p50 / p50 (mean / mean) | {:.1} x ({:.1} x) | 4.5 x (means) |",
            self.speedup_p50, self.speedup_mean
        )?;
        writeln!(
            f,
            "| full search solves per theta, mean | {:.1} | ~28 |",
            self.full_search_solves_mean
        )?;
        writeln!(
            f,
            "| guard passed first try | {:.2} % | 83.74 % |",
            100.0 * self.first_try_pass
        )?;
        writeln!(
            f,
            "| passed after repair / tf schedule | {:.2} % | |",
            100.0 * self.repaired
        )?;
        writeln!(
            f,
            "| fell back to the full search | {:.2} % | |",
            100.0 * self.fallback
        )?;
        writeln!(
            f,
            "| verified feasible (independent re-check) | {:.2} %{} | |",
            100.0 * self.verified,
            if self.all_verified { "" } else { " (NOT ALL)" }
        )?;
        if self.found_where_search_failed > 0 {
            writeln!(
                f,
                "| theta the full search called infeasible, T-PDG solved (verified) | {} | |",
                self.found_where_search_failed
            )?;
        }
        writeln!(
            f,
            "| fuel gap to the full search, median / p99 / max | {:.4} / {:.4} / {:.4} % | |",
            self.fuel_gap_pct_median, self.fuel_gap_pct_p99, self.fuel_gap_pct_max
        )?;
        writeln!(
            f,
            "| tf of the answer vs tf*, mean abs error | {:.3} s | |",
            self.answer_tf_error_mean_s
        )?;
        writeln!(
            f,
            "| tf* prediction RMSE / MAE / max (MSE) | {:.3} / {:.3} / {:.2} s ({:.3} s^2) | 10.2 s (104 s^2) |",
            a.tf_rmse_s,
            a.tf_mae_s,
            a.tf_max_abs_error_s,
            a.tf_rmse_s.powi(2)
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
        writeln!(f)?;
        for d in &self.disagreements {
            writeln!(f, "Disagreement: {d}")?;
        }
        if !self.disagreements.is_empty() {
            writeln!(f)?;
        }
        writeln!(
            f,
            "| family | entries | tight rate | bit accuracy | recall of tight |"
        )?;
        writeln!(f, "|---|---|---|---|---|")?;
        for fa in &a.per_family {
            writeln!(
                f,
                "| {} | {} | {:.2} % | {:.3} % | {:.3} % |",
                fa.family,
                fa.entries,
                100.0 * fa.tight_rate,
                100.0 * fa.accuracy,
                100.0 * fa.recall
            )?;
        }
        Ok(())
    }
}
