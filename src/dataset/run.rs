//! `tpdg sample` and `tpdg dataset merge`: labelled data from full solves, in parallel,
//! sharded and resumable.
//!
//! A logical run is (config, sampler, seed, count, chunk size). Draw `i` is a pure function of
//! the seed and `i` ([`ThetaSampler::draw`]), so results do not depend on threads. Draws are
//! grouped in chunks of `chunk_size`; chunk `j` belongs to shard `j mod K`. A chunk is solved
//! in parallel (rayon), then written atomically; a run that is stopped (Ctrl-C sets the stop
//! flag, the current chunk is abandoned) or killed leaves its finished chunks and a manifest,
//! and the same command continues with the chunks still missing.

use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use sha2::{Digest, Sha256};

use super::distribution::{Distribution, Draw, Drawer};
use super::sampler::ThetaSampler;
use super::store::{
    self, Counts, FORMAT, Manifest, Samples, Shard, StoreError, THETA_COLUMNS, chunk_ids,
    chunk_path, theta_row,
};
use crate::config::Config;
use crate::solve::{SearchOutcome, solve_free_tf};

/// Parameters of one sampling run.
#[derive(Debug, Clone)]
pub struct SampleOptions {
    /// Draws in the whole logical run.
    pub count: u64,
    /// The sampler (kind, centre, boxes, seed).
    pub sampler: ThetaSampler,
    /// Draw this request distribution (with the sampler's seed) instead of the sampler's
    /// boxes: `flight` for in-flight re-planning states.
    pub distribution: Option<Distribution>,
    /// Draws per chunk.
    pub chunk_size: u64,
    /// Which shard to compute.
    pub shard: Shard,
    /// Worker threads (0 = all cores).
    pub threads: usize,
    /// Show a progress bar on stderr.
    pub progress: bool,
    /// The command line, recorded in the manifest.
    pub command: String,
}

/// Hash of the configuration sections that decide the labels: planet, vehicle,
/// discretisation, solver, search, tightness and checker (which verified probe is returned).
/// Service-only settings (pipeline, limits, and later server sections) are left out, so
/// changing them neither invalidates a dataset nor blocks resuming a run.
pub fn config_hash(config: &Config) -> String {
    let labels = (
        &config.planet,
        &config.vehicle,
        &config.discretisation,
        &config.solver,
        &config.search,
        &config.tightness,
        &config.checker,
    );
    let json = serde_json::to_string(&labels).expect("config serialises");
    let d = Sha256::digest(json.as_bytes());
    d.iter().take(8).map(|b| format!("{b:02x}")).collect()
}

/// One labelled draw.
enum Labelled {
    Feasible {
        theta: [f64; 9],
        bits: Vec<u8>,
        tf: f64,
        fuel: f64,
        bound: f64,
        solves: u32,
        ms: f64,
        /// Initial mass, kg (NaN: the configured wet mass).
        m0: f64,
    },
    Infeasible,
    Failed,
}

impl Labelled {
    /// Appends a feasible label to `s` as draw `index` (other outcomes are not stored).
    fn push_into(&self, s: &mut Samples, index: u64) {
        let Labelled::Feasible {
            theta,
            bits,
            tf,
            fuel,
            bound,
            solves,
            ms,
            m0,
        } = self
        else {
            return;
        };
        s.set_m0(s.len(), *m0);
        s.index.push(index);
        s.theta.push(*theta);
        s.strategy.extend(bits);
        s.tf_s.push(*tf);
        s.fuel_kg.push(*fuel);
        s.fuel_bound_kg.push(*bound);
        s.solves.push(*solves);
        s.solve_time_ms.push(*ms);
    }
}

/// Where a run's draws come from: the sampler's boxes, or a named distribution with the
/// sampler's seed.
enum DrawSource {
    Sampler(ThetaSampler),
    Distribution(Box<Drawer>),
}

impl DrawSource {
    fn new(config: &Config, sampler: &ThetaSampler, distribution: Option<Distribution>) -> Self {
        match distribution {
            None => DrawSource::Sampler(sampler.clone()),
            Some(d) => DrawSource::Distribution(Box::new(Drawer::new(d, sampler.seed, config))),
        }
    }

    fn draw(&self, index: u64) -> Draw {
        match self {
            DrawSource::Sampler(s) => Draw {
                theta: s.draw(index),
                m0_kg: None,
                previous: None,
            },
            DrawSource::Distribution(d) => d.draw(index),
        }
    }
}

fn label(config: &Config, source: &DrawSource, index: u64) -> Labelled {
    let draw = source.draw(index);
    let theta = draw.theta.clone();
    let Some(problem) = draw.problem(config) else {
        return Labelled::Failed;
    };
    let t = Instant::now();
    let res = solve_free_tf(&problem, None);
    let ms = t.elapsed().as_secs_f64() * 1e3;
    match res.outcome {
        SearchOutcome::Optimal {
            solution,
            fuel_bound_kg,
            ..
        } => Labelled::Feasible {
            theta: theta_row(&theta),
            bits: solution.tight_bits().into_iter().map(u8::from).collect(),
            tf: solution.tf_s,
            fuel: solution.fuel_kg,
            bound: fuel_bound_kg,
            solves: res.solves as u32,
            ms,
            m0: draw.m0_kg.unwrap_or(f64::NAN),
        },
        SearchOutcome::Infeasible { .. } => Labelled::Infeasible,
        SearchOutcome::Failed { .. } | SearchOutcome::Deadline { .. } => Labelled::Failed,
    }
}

fn manifest_for(config: &Config, opts: &SampleOptions) -> Manifest {
    let n = config.discretisation.nodes;
    let chunks_total = opts.count.div_ceil(opts.chunk_size);
    Manifest {
        format: FORMAT.to_string(),
        tool_version: env!("CARGO_PKG_VERSION").to_string(),
        layout_fingerprint: crate::problem::Catalogue::new(n).fingerprint(config),
        config_hash: config_hash(config),
        nodes: n,
        strategy_len: 8 * n - 3,
        theta_columns: THETA_COLUMNS.iter().map(|s| s.to_string()).collect(),
        sampler: opts.sampler.clone(),
        distribution: opts.distribution,
        count: opts.count,
        chunk_size: opts.chunk_size,
        shard: opts.shard,
        chunks_expected: (0..chunks_total).filter(|&j| opts.shard.owns(j)).count() as u64,
        chunks_done: 0,
        complete: false,
        counts: Counts::default(),
        command: opts.command.clone(),
    }
}

/// Runs (or resumes) a sampling run into `dir`. Stops early, keeping finished chunks, when
/// `stop` becomes true. Returns the final manifest.
pub fn sample(
    config: &Config,
    opts: &SampleOptions,
    dir: &Path,
    stop: &AtomicBool,
) -> Result<Manifest, StoreError> {
    if opts.count == 0 || opts.chunk_size == 0 {
        return Err(StoreError::Mismatch(
            "count and chunk size must be >= 1".into(),
        ));
    }
    let manifest = manifest_for(config, opts);
    std::fs::create_dir_all(dir.join("chunks")).map_err(|source| StoreError::Io {
        path: dir.display().to_string(),
        source,
    })?;
    if dir.join("manifest.json").exists() {
        let old = Manifest::load(dir)?;
        // Growing a finished run: a larger --n keeps every chunk of the old one when its last
        // chunk was full (draws are per-index, so the old chunks are a prefix of the new run).
        let mut same = old.clone();
        if manifest.count > old.count && old.count % old.chunk_size == 0 {
            same.count = manifest.count;
        }
        same.same_run(&manifest).map_err(|e| {
            StoreError::Mismatch(format!(
                "{} holds a different run ({e}); choose another --out",
                dir.display()
            ))
        })?;
        if old.shard != manifest.shard {
            return Err(StoreError::Mismatch(format!(
                "{} holds shard {}/{}, not {}/{}",
                dir.display(),
                old.shard.index,
                old.shard.count,
                opts.shard.index,
                opts.shard.count
            )));
        }
    }
    manifest.save(dir)?;

    let done: std::collections::BTreeSet<u64> = chunk_ids(dir)?.into_iter().collect();
    let chunks_total = opts.count.div_ceil(opts.chunk_size);
    let pending: Vec<u64> = (0..chunks_total)
        .filter(|&j| opts.shard.owns(j) && !done.contains(&j))
        .collect();
    let pending_draws: u64 = pending
        .iter()
        .map(|&j| (opts.count - j * opts.chunk_size).min(opts.chunk_size))
        .sum();

    let bar = if opts.progress {
        ProgressBar::new(pending_draws)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:30}] {pos}/{len} draws  {per_sec}  ETA {eta}  {msg}",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.threads)
        .build()
        .map_err(|e| StoreError::Mismatch(format!("thread pool: {e}")))?;
    let (feasible_seen, drawn_seen) = (AtomicU64::new(0), AtomicU64::new(0));
    let source = DrawSource::new(config, &opts.sampler, opts.distribution);
    let strategy_len = manifest.strategy_len;

    for &j in &pending {
        if stop.load(Ordering::SeqCst) {
            break;
        }
        let start = j * opts.chunk_size;
        let end = (start + opts.chunk_size).min(opts.count);
        let results: Vec<Option<Labelled>> = pool.install(|| {
            (start..end)
                .into_par_iter()
                .map(|i| {
                    if stop.load(Ordering::SeqCst) {
                        return None;
                    }
                    let l = label(config, &source, i);
                    if matches!(l, Labelled::Feasible { .. }) {
                        feasible_seen.fetch_add(1, Ordering::Relaxed);
                    }
                    let d = drawn_seen.fetch_add(1, Ordering::Relaxed) + 1;
                    let f = feasible_seen.load(Ordering::Relaxed);
                    bar.inc(1);
                    bar.set_message(format!("feasible {:.1} %", 100.0 * f as f64 / d as f64));
                    Some(l)
                })
                .collect()
        });
        if results.iter().any(Option::is_none) {
            break; // stopped mid-chunk: abandon it, it is redone on resume
        }
        let mut s = Samples::new(strategy_len);
        let mut c = Counts {
            drawn: end - start,
            ..Counts::default()
        };
        for (i, l) in (start..end).zip(results.into_iter().flatten()) {
            match l {
                Labelled::Feasible { .. } => {
                    l.push_into(&mut s, i);
                    c.feasible += 1;
                }
                Labelled::Infeasible => c.infeasible += 1,
                Labelled::Failed => c.failed += 1,
            }
        }
        store::write_npz(&chunk_path(dir, j), &s, &c)?;
    }
    bar.finish_and_clear();
    finalise(dir, manifest)
}

/// Consolidates the chunks present and writes the manifest with counts and completeness.
fn finalise(dir: &Path, mut manifest: Manifest) -> Result<Manifest, StoreError> {
    let ids: Vec<u64> = chunk_ids(dir)?
        .into_iter()
        .filter(|&j| manifest.shard.owns(j))
        .collect();
    let (_, counts) = store::consolidate(dir, manifest.strategy_len)?;
    manifest.counts = counts;
    manifest.chunks_done = ids.len() as u64;
    manifest.complete = manifest.chunks_done == manifest.chunks_expected;
    manifest.save(dir)?;
    Ok(manifest)
}

/// Joins the shards in `inputs` into one dataset at `out`. They must come from the same
/// logical run, be complete, and together hold every shard exactly once.
pub fn merge(inputs: &[&Path], out: &Path, command: &str) -> Result<Manifest, StoreError> {
    let manifests: Vec<Manifest> = inputs
        .iter()
        .map(|d| Manifest::load(d))
        .collect::<Result<_, _>>()?;
    let first = manifests
        .first()
        .ok_or_else(|| StoreError::Mismatch("nothing to merge".into()))?;
    let mut seen = vec![false; first.shard.count as usize];
    for (m, dir) in manifests.iter().zip(inputs) {
        first.same_run(m).map_err(|e| {
            StoreError::Mismatch(format!(
                "{} does not belong with {}: {e}",
                dir.display(),
                inputs[0].display()
            ))
        })?;
        if !m.complete {
            return Err(StoreError::Mismatch(format!(
                "{} is incomplete ({} of {} chunks); finish it with the same sample command first",
                dir.display(),
                m.chunks_done,
                m.chunks_expected
            )));
        }
        let slot = &mut seen[m.shard.index as usize];
        if *slot {
            return Err(StoreError::Mismatch(format!(
                "shard {}/{} given twice",
                m.shard.index, m.shard.count
            )));
        }
        *slot = true;
    }
    if let Some(missing) = seen.iter().position(|s| !s) {
        return Err(StoreError::Mismatch(format!(
            "shard {missing}/{} is missing",
            first.shard.count
        )));
    }
    std::fs::create_dir_all(out.join("chunks")).map_err(|source| StoreError::Io {
        path: out.display().to_string(),
        source,
    })?;
    if !chunk_ids(out)?.is_empty() || out.join("manifest.json").exists() {
        return Err(StoreError::Mismatch(format!(
            "{} is not empty",
            out.display()
        )));
    }
    for (m, dir) in manifests.iter().zip(inputs) {
        for id in chunk_ids(dir)?.into_iter().filter(|&j| m.shard.owns(j)) {
            let (from, to) = (chunk_path(dir, id), chunk_path(out, id));
            std::fs::copy(&from, &to).map_err(|source| StoreError::Io {
                path: from.display().to_string(),
                source,
            })?;
        }
    }
    let mut merged = first.clone();
    merged.shard = Shard::WHOLE;
    merged.chunks_expected = first.count.div_ceil(first.chunk_size);
    merged.command = command.to_string();
    finalise(out, merged)
}

/// What [`relabel`] did.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct RelabelReport {
    /// Chunks rewritten.
    pub chunks_rewritten: u64,
    /// Draws solved again.
    pub draws_resolved: u64,
    /// Of those, draws whose tf* label moved by more than 1 ms.
    pub tf_changed: u64,
    /// Draws the old search could not decide that are now feasible.
    pub failed_now_feasible: u64,
    /// Sum over re-solved feasible draws of (old fuel - new fuel), kg.
    pub fuel_saved_kg: f64,
    /// Largest single fuel saving, kg.
    pub max_fuel_saved_kg: f64,
    /// The dataset's counts after relabelling.
    pub counts: Counts,
}

/// Re-solves, with the current search, the draws of the dataset in `dir` whose labels depend
/// on how the search treats a relaxation that is not lossless at its optimum, and rewrites
/// their chunks: stored draws with `fuel_bound_kg != fuel_kg` (the old search returned its best
/// verified probe, not the optimum), and every unstored draw of a chunk that counted a failed
/// draw (a failed search may now succeed; infeasible and failed draws are not stored
/// individually). Every other draw's search never reaches the lossless phase
/// (`crate::solve::search`), so its label is what a fresh run of the same `tpdg sample`
/// command gives, and so is the relabelled dataset.
///
/// Refuses a dataset made with another label configuration.
pub fn relabel(
    config: &Config,
    dir: &Path,
    threads: usize,
    progress: bool,
) -> Result<RelabelReport, StoreError> {
    let manifest = Manifest::load(dir)?;
    if let Some(d) = manifest.distribution {
        // A flight draw's request is itself made with the full search (its descent's plan), so
        // a search change changes the requests, not only their labels.
        return Err(StoreError::Mismatch(format!(
            "{} is a run of the {} distribution, whose draws depend on the search: run the same \
             `tpdg sample` command into a new directory instead of relabelling",
            dir.display(),
            d.as_str()
        )));
    }
    let want = config_hash(config);
    if manifest.config_hash != want {
        return Err(StoreError::Mismatch(format!(
            "{} was labelled with config {} but this configuration is {want}; relabel with the \
             run's configuration",
            dir.display(),
            manifest.config_hash
        )));
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| StoreError::Mismatch(format!("thread pool: {e}")))?;
    let mut report = RelabelReport::default();
    let source = DrawSource::new(config, &manifest.sampler, manifest.distribution);
    let mut work: Vec<(u64, Samples, Counts, Vec<u64>)> = Vec::new();
    for id in chunk_ids(dir)?
        .into_iter()
        .filter(|&j| manifest.shard.owns(j))
    {
        let (s, c) = store::read_npz(&chunk_path(dir, id))?;
        let start = id * manifest.chunk_size;
        let end = (start + manifest.chunk_size).min(manifest.count);
        let stored: std::collections::HashSet<u64> = s.index.iter().copied().collect();
        let mut redo: Vec<u64> = (0..s.len())
            .filter(|&i| s.fuel_bound_kg[i] != s.fuel_kg[i])
            .map(|i| s.index[i])
            .collect();
        if c.failed > 0 {
            redo.extend((start..end).filter(|i| !stored.contains(i)));
        }
        redo.sort_unstable();
        if !redo.is_empty() {
            work.push((id, s, c, redo));
        }
    }
    let total: u64 = work.iter().map(|w| w.3.len() as u64).sum();
    let bar = if progress {
        ProgressBar::new(total)
    } else {
        ProgressBar::hidden()
    };
    for (id, old, old_counts, redo) in work {
        let fresh: Vec<(u64, Labelled)> = pool.install(|| {
            redo.par_iter()
                .map(|&i| {
                    let l = label(config, &source, i);
                    bar.inc(1);
                    (i, l)
                })
                .collect()
        });
        let fresh: std::collections::HashMap<u64, Labelled> = fresh.into_iter().collect();
        let start = id * manifest.chunk_size;
        let end = (start + manifest.chunk_size).min(manifest.count);
        let row_of: std::collections::HashMap<u64, usize> =
            old.index.iter().enumerate().map(|(r, &i)| (i, r)).collect();
        let mut s = Samples::new(old.strategy_len);
        let mut c = Counts {
            drawn: end - start,
            ..Counts::default()
        };
        for i in start..end {
            let old_row = row_of.get(&i).copied();
            match (fresh.get(&i), old_row) {
                (Some(l @ Labelled::Feasible { tf, fuel, .. }), _) => {
                    match old_row {
                        Some(r) => {
                            let saved = old.fuel_kg[r] - fuel;
                            report.fuel_saved_kg += saved;
                            report.max_fuel_saved_kg = report.max_fuel_saved_kg.max(saved);
                            if (old.tf_s[r] - tf).abs() > 1e-3 {
                                report.tf_changed += 1;
                            }
                        }
                        None => report.failed_now_feasible += 1,
                    }
                    c.feasible += 1;
                    l.push_into(&mut s, i);
                }
                (Some(Labelled::Infeasible), _) => c.infeasible += 1,
                (Some(Labelled::Failed), _) => c.failed += 1,
                (None, Some(r)) => {
                    c.feasible += 1;
                    s.push_from(&old, r);
                }
                // Not stored and not re-solved: the chunk had no failed draw, so it was
                // certified infeasible.
                (None, None) => c.infeasible += 1,
            }
        }
        if old_counts.failed == 0 && c.infeasible != old_counts.infeasible {
            return Err(StoreError::Mismatch(format!(
                "chunk {id}: {} infeasible draws after relabelling, {} before, with no failed draw",
                c.infeasible, old_counts.infeasible
            )));
        }
        report.draws_resolved += redo.len() as u64;
        report.chunks_rewritten += 1;
        store::write_npz(&chunk_path(dir, id), &s, &c)?;
    }
    bar.finish_and_clear();
    report.counts = finalise(dir, manifest)?.counts;
    Ok(report)
}
