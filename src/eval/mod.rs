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

pub mod divert;
pub mod plots;
pub mod report;

pub use divert::{DivertReport, ReferenceCheck};
pub use report::{Accuracy, Case, EvalReport, FamilyAccuracy, Label, Source};

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

use rayon::prelude::*;

use crate::config::Config;
use crate::dataset::store::{self, Samples};
use crate::dataset::{Distribution, Draw, Drawer};
use crate::predict::{ModelSource, OnnxPredictor, Strategy};
use crate::problem::{Catalogue, Family, OnInfeasible, Problem};
use crate::solve::{Path as SolvePath, SearchOutcome, Status, check, solve_free_tf, solve_tpdg};
pub use crate::summary::{Summary, percentile};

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

/// Rows of `samples` whose draw numbers are listed in the models' `test_split.json`: the list
/// of the training dataset whose manifest hash is `manifest_sha256_16` (models trained on
/// several datasets list each under `datasets`), else the first dataset's `index`.
pub fn test_rows(
    samples: &Samples,
    models: impl Into<ModelSource>,
    manifest_sha256_16: Option<&str>,
) -> Result<Vec<usize>, EvalError> {
    let models = models.into();
    let text = models
        .read("test_split.json")
        .map_err(|e| EvalError::Split(format!("{}: {e}", models.location("test_split.json"))))?;
    #[derive(serde::Deserialize)]
    struct Part {
        manifest_sha256_16: String,
        index: Vec<u64>,
    }
    #[derive(serde::Deserialize)]
    struct Split {
        index: Vec<u64>,
        #[serde(default)]
        datasets: Vec<Part>,
    }
    let mut split: Split =
        serde_json::from_slice(&text).map_err(|e| EvalError::Split(e.to_string()))?;
    if let Some(part) = manifest_sha256_16.and_then(|h| {
        split
            .datasets
            .iter_mut()
            .find(|p| p.manifest_sha256_16 == h)
    }) {
        split.index = std::mem::take(&mut part.index);
    }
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

/// The first 16 hex digits of the SHA-256 of a dataset's `manifest.json` (how the training
/// script names the datasets it split).
pub fn manifest_hash(data: &Path) -> Option<String> {
    use sha2::Digest;
    let bytes = std::fs::read(data.join("manifest.json")).ok()?;
    let d = sha2::Sha256::digest(&bytes);
    Some(d.iter().take(8).map(|b| format!("{b:02x}")).collect())
}

/// The seeds of the datasets the models were trained on: `dataset.parts[].seed` in the models'
/// manifest, or for older manifests the seed in the named dataset's manifest when it can be
/// found (also committed under `datasets/NAME/`).
fn training_seeds(models: &ModelSource) -> Vec<u64> {
    let Some(m) = models
        .read("manifest.json")
        .ok()
        .and_then(|t| serde_json::from_slice::<serde_json::Value>(&t).ok())
    else {
        return Vec::new();
    };
    if let Some(parts) = m.pointer("/dataset/parts").and_then(|p| p.as_array()) {
        return parts
            .iter()
            .filter_map(|p| p.get("seed").and_then(|s| s.as_u64()))
            .collect();
    }
    training_seed(&m).into_iter().collect()
}

fn training_seed(m: &serde_json::Value) -> Option<u64> {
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
    /// `n` fresh requests of a [`Distribution`] (`paper`, `box`, `flight`) with `seed`.
    Drawn {
        /// Which requests.
        distribution: Distribution,
        /// Draws.
        n: u64,
        /// Seed.
        seed: u64,
    },
}

struct Reference {
    draw: Draw,
    /// None when infeasible.
    label: Option<Label>,
    full_ms: Option<f64>,
    full_solves: Option<usize>,
}

/// Runs the evaluation.
///
/// `block`: T-PDG and the full search alternate in blocks of this many theta (see the loop;
/// 1 = back to back on each theta). T-PDG answers divert when the target is out of reach (the
/// API's default); the full search, the baseline, reports the verdict alone (as before
/// diverts existed). `divert_reference`: compare this many diverts with a dense tf grid.
pub fn evaluate(
    config: &Config,
    models: impl Into<ModelSource>,
    input: &EvalInput<'_>,
    block: usize,
    divert_reference: usize,
) -> Result<(EvalReport, Vec<Case>), EvalError> {
    let models = models.into();
    let predictor = OnnxPredictor::from_source(&models, config)?;
    // What to run: theta, the dataset's label if any, whether to time the full search.
    let (source, pending): (Source, Vec<(Draw, Option<Label>, bool)>) = match *input {
        EvalInput::TestSplit {
            data,
            limit,
            full_search_samples,
        } => {
            let (_, samples) = store::load(data)?;
            let mut rows = test_rows(&samples, models.clone(), manifest_hash(data).as_deref())?;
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
                    (samples.draw_of(r), Some(label), i < full_search_samples)
                })
                .collect();
            (
                Source::TestSplit {
                    data: data.display().to_string(),
                },
                refs,
            )
        }
        EvalInput::Fresh { n, seed } | EvalInput::Drawn { n, seed, .. } => {
            if training_seeds(&models).contains(&seed) {
                return Err(EvalError::TrainingSeed(seed));
            }
            let (distribution, source) = match *input {
                EvalInput::Drawn { distribution, .. } => (
                    distribution,
                    Source::Drawn {
                        distribution: distribution.as_str().to_string(),
                        n,
                        seed,
                    },
                ),
                _ => (Distribution::Paper, Source::Fresh { n, seed }),
            };
            // Flight draws fly a planned descent each (a full search): made in parallel, and
            // before any timing.
            let drawer = Drawer::new(distribution, seed, config);
            let draws: Vec<Draw> = (0..n).into_par_iter().map(|i| drawer.draw(i)).collect();
            let refs = draws.into_iter().map(|d| (d, None, true)).collect();
            (source, refs)
        }
    };

    // The online pipeline, one theta at a time (what the service does per request).
    let mut paths = BTreeMap::<String, usize>::new();
    let (mut first_pass, mut repaired, mut fallback) = (0usize, 0usize, 0usize);
    let (mut not_optimal, mut verified, mut infeasible_agreed) = (0usize, 0usize, 0usize);
    let mut all_verified = true;
    let mut found_missed = 0usize;
    let mut diverts = divert::DivertTally::default();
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
                .map(|(draw, _, timed)| timed.then(|| time_full(config, draw)))
                .collect()
        };
        let full_first = b % 2 == 1;
        let before = full_first.then(time_block);
        let resps: Vec<_> = chunk
            .iter()
            .map(|(draw, _, _)| {
                let mut p = problem_of(config, draw);
                p.on_infeasible = OnInfeasible::Divert;
                solve_tpdg(&p, &predictor, None)
            })
            .collect();
        let fulls = before.unwrap_or_else(time_block);
        runs.extend(resps.into_iter().zip(fulls));
    }
    for (i, ((draw, label, _), (resp, full))) in pending.into_iter().zip(runs).enumerate() {
        let problem = problem_of(config, &draw);
        let (full_ms, full_solves, full_label) = match full {
            Some((ms, solves, l)) => (Some(ms), Some(solves), l),
            None => (None, None, None),
        };
        // A dataset label is the reference; fresh draws take the full search's answer.
        let label = if label.is_some() { label } else { full_label };
        refs.push(Reference {
            draw,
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
                diverts.feasible(&resp);
                match resp.path {
                    SolvePath::Reduced => first_pass += 1,
                    SolvePath::Repaired => repaired += 1,
                    SolvePath::Fallback | SolvePath::Full | SolvePath::Divert => fallback += 1,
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
                    if !diverts.infeasible(&problem, &resp) {
                        all_verified = false;
                        disagreements.push(format!(
                            "theta {i}: infeasible without a verified divert or a null one"
                        ));
                    }
                } else {
                    diverts.infeasible(&problem, &resp);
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
            theta: rf.draw.theta.clone(),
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
    let accuracy = score(&predictor, &cat, &refs, config.vehicle.wet_mass_kg)?;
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
            divert: diverts.finish(divert_reference),
        },
        cases,
    ))
}

/// Times the full search on a request: (ms, solves, reference label when feasible).
fn time_full(config: &Config, draw: &Draw) -> (f64, usize, Option<Label>) {
    let problem = problem_of(config, draw);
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
    wet_kg: f64,
) -> Result<Accuracy, EvalError> {
    let labelled: Vec<(&Draw, &Label)> = refs
        .iter()
        .filter_map(|r| r.label.as_ref().map(|l| (&r.draw, l)))
        .collect();
    let rows: Vec<Vec<f32>> = labelled
        .iter()
        .map(|(d, _)| predictor.input_row(&d.theta, d.m0_kg.unwrap_or(wet_kg)))
        .collect();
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

fn problem_of(config: &Config, draw: &Draw) -> Problem {
    draw.problem(config)
        .expect("dataset, sampler and drawer requests are valid")
}
