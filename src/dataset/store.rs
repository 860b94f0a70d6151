//! On-disk dataset format: `.npz` arrays that numpy and PyTorch read directly, plus a JSON
//! manifest that says what they are and where they came from.
//!
//! A dataset directory holds `manifest.json`, `dataset.npz` (all finished samples, in draw
//! order) and `chunks/chunk-NNNNNN.npz` (the unit of work and of resumption; each is written to
//! a temporary name and renamed, so a chunk file is either complete or absent).
//!
//! Arrays (n = feasible samples): `index` u64 `[n]` (draw number), `theta` f64 `[n, 9]` in the
//! order and units of [`THETA_COLUMNS`], `strategy` u8 `[n, 8N-3]` (1 = tight, catalogue order),
//! `tf_s` f64 `[n]`, `fuel_kg` f64 `[n]`, `fuel_bound_kg` f64 `[n]` (the relaxation's best fuel;
//! equal to `fuel_kg` unless the relaxation was not lossless at tf*), `solves` u32 `[n]` and
//! `solve_time_ms` f64 `[n]` (of the full search), and `counts` u64 `[4]`: draws, feasible,
//! infeasible, failed. Runs of the `flight` distribution add `m0_kg` f64 `[n]`, the initial mass
//! of each draw (NaN: the configured wet mass, a first plan); files without it hold first plans
//! only.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use ndarray::{Array1, Array2};
use ndarray_npy::{NpzReader, NpzWriter};
use serde::{Deserialize, Serialize};

use super::distribution::{Distribution, Draw};
use super::sampler::ThetaSampler;
use crate::problem::Theta;
pub use crate::problem::features::{THETA_COLUMNS, theta_row};

/// Format tag of the manifest.
pub const FORMAT: &str = "tpdg-dataset-v1";

/// Dataset I/O and consistency errors.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// File system error.
    #[error("{path}: {source}")]
    Io {
        /// Path involved.
        path: String,
        /// Underlying error.
        source: std::io::Error,
    },
    /// An `.npz` file could not be written or read.
    #[error("{path}: {message}")]
    Npz {
        /// Path involved.
        path: String,
        /// What went wrong.
        message: String,
    },
    /// The manifest is missing or malformed.
    #[error("{path}: invalid manifest: {message}")]
    Manifest {
        /// Path involved.
        path: String,
        /// What went wrong.
        message: String,
    },
    /// Datasets (or a dataset and a run) that do not belong together.
    #[error("{0}")]
    Mismatch(String),
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> StoreError + '_ {
    move |source| StoreError::Io {
        path: path.display().to_string(),
        source,
    }
}

fn npz_err(path: &Path, e: impl std::fmt::Display) -> StoreError {
    StoreError::Npz {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// Outcome counts of a set of draws.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Counts {
    /// Draws attempted.
    pub drawn: u64,
    /// Draws with an optimal, verified solution (stored).
    pub feasible: u64,
    /// Draws certified infeasible.
    pub infeasible: u64,
    /// Draws where the search could not decide.
    pub failed: u64,
}

impl Counts {
    /// Adds another set of counts.
    pub fn add(&mut self, o: &Counts) {
        self.drawn += o.drawn;
        self.feasible += o.feasible;
        self.infeasible += o.infeasible;
        self.failed += o.failed;
    }
}

/// Which part of a logical run a dataset holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// This shard, 0-based.
    pub index: u64,
    /// Number of shards of the run.
    pub count: u64,
}

impl Shard {
    /// The whole run.
    pub const WHOLE: Shard = Shard { index: 0, count: 1 };

    /// Whether chunk `id` belongs to this shard (chunks are dealt round-robin).
    pub fn owns(&self, id: u64) -> bool {
        id % self.count == self.index
    }
}

impl std::str::FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (i, k) = s
            .split_once('/')
            .ok_or_else(|| format!("shard must be I/K (got {s})"))?;
        let index: u64 = i
            .trim()
            .parse()
            .map_err(|_| format!("shard index is not a number: {i}"))?;
        let count: u64 = k
            .trim()
            .parse()
            .map_err(|_| format!("shard count is not a number: {k}"))?;
        if count == 0 || index >= count {
            return Err(format!(
                "shard must satisfy 0 <= I < K (got {index}/{count})"
            ));
        }
        Ok(Shard { index, count })
    }
}

/// What a dataset is and where it came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// Always [`FORMAT`].
    pub format: String,
    /// tpdg version that wrote it.
    pub tool_version: String,
    /// Layout fingerprint of the constraint catalogue (strategy meaning).
    pub layout_fingerprint: String,
    /// Hash of the whole configuration used for the solves.
    pub config_hash: String,
    /// Nodes N.
    pub nodes: usize,
    /// Strategy length 8N - 3.
    pub strategy_len: usize,
    /// Column order and units of `theta`.
    pub theta_columns: Vec<String>,
    /// The sampler (kind, centre, boxes, seed).
    pub sampler: ThetaSampler,
    /// The request distribution drawn instead of the sampler's boxes (same seed), when the run
    /// named one (`tpdg sample --distribution`); absent: the sampler.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distribution: Option<Distribution>,
    /// Draws in the whole logical run.
    pub count: u64,
    /// Draws per chunk.
    pub chunk_size: u64,
    /// Which shard this dataset holds.
    pub shard: Shard,
    /// Chunks this dataset should hold when complete.
    pub chunks_expected: u64,
    /// Chunks it holds.
    pub chunks_done: u64,
    /// Whether every expected chunk is present.
    pub complete: bool,
    /// Outcome counts over the chunks held.
    pub counts: Counts,
    /// The command that made it (informational).
    pub command: String,
}

impl Manifest {
    /// Reads `DIR/manifest.json`.
    pub fn load(dir: &Path) -> Result<Self, StoreError> {
        let path = dir.join("manifest.json");
        let text = std::fs::read_to_string(&path).map_err(io(&path))?;
        let m: Manifest = serde_json::from_str(&text).map_err(|e| StoreError::Manifest {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        if m.format != FORMAT {
            return Err(StoreError::Manifest {
                path: path.display().to_string(),
                message: format!("format {} is not {FORMAT}", m.format),
            });
        }
        Ok(m)
    }

    /// Writes `DIR/manifest.json` atomically.
    pub fn save(&self, dir: &Path) -> Result<(), StoreError> {
        let path = dir.join("manifest.json");
        let text = serde_json::to_string_pretty(self).expect("manifest serialises");
        write_atomic(&path, text.as_bytes())
    }

    /// Checks that `other` comes from the same logical run (same problem, sampler, seed,
    /// count and chunking); shards may differ. The error names the first difference.
    pub fn same_run(&self, other: &Manifest) -> Result<(), StoreError> {
        let diff = |what: &str, a: String, b: String| {
            Err(StoreError::Mismatch(format!("{what} differs: {a} vs {b}")))
        };
        if self.layout_fingerprint != other.layout_fingerprint {
            return diff(
                "layout fingerprint",
                self.layout_fingerprint.clone(),
                other.layout_fingerprint.clone(),
            );
        }
        if self.config_hash != other.config_hash {
            return diff(
                "config hash",
                self.config_hash.clone(),
                other.config_hash.clone(),
            );
        }
        if self.sampler.seed != other.sampler.seed {
            return diff(
                "seed",
                self.sampler.seed.to_string(),
                other.sampler.seed.to_string(),
            );
        }
        if self.distribution != other.distribution {
            return diff(
                "distribution",
                format!("{:?}", self.distribution),
                format!("{:?}", other.distribution),
            );
        }
        if self.sampler != other.sampler {
            return diff(
                "sampler",
                format!("{:?}", self.sampler),
                format!("{:?}", other.sampler),
            );
        }
        if self.count != other.count {
            return diff(
                "draw count",
                self.count.to_string(),
                other.count.to_string(),
            );
        }
        if self.chunk_size != other.chunk_size {
            return diff(
                "chunk size",
                self.chunk_size.to_string(),
                other.chunk_size.to_string(),
            );
        }
        if self.shard.count != other.shard.count {
            return diff(
                "shard count",
                self.shard.count.to_string(),
                other.shard.count.to_string(),
            );
        }
        Ok(())
    }
}

/// Writes `bytes` to `path` via a temporary file and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), StoreError> {
    let tmp = tmp_path(path);
    std::fs::write(&tmp, bytes).map_err(io(&tmp))?;
    std::fs::rename(&tmp, path).map_err(io(path))
}

fn tmp_path(path: &Path) -> PathBuf {
    let mut name = path.file_name().expect("file path").to_os_string();
    name.push(".tmp");
    path.with_file_name(name)
}

/// Feasible samples, column by column.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Samples {
    /// Draw numbers.
    pub index: Vec<u64>,
    /// theta rows in [`THETA_COLUMNS`] order.
    pub theta: Vec<[f64; 9]>,
    /// Strategy bits, `strategy_len` per sample, row-major.
    pub strategy: Vec<u8>,
    /// Strategy length.
    pub strategy_len: usize,
    /// Optimal final times, s.
    pub tf_s: Vec<f64>,
    /// Fuel at tf*, kg.
    pub fuel_kg: Vec<f64>,
    /// The relaxation's best fuel, kg.
    pub fuel_bound_kg: Vec<f64>,
    /// Fixed-tf solves of the search.
    pub solves: Vec<u32>,
    /// Wall time of the search, ms (the only non-deterministic column).
    pub solve_time_ms: Vec<f64>,
    /// Initial mass of each draw, kg (NaN: the configured wet mass). Empty when every sample is
    /// a first plan (files written without the column).
    pub m0_kg: Vec<f64>,
}

impl Samples {
    /// Empty columns for strategies of length `strategy_len`.
    pub fn new(strategy_len: usize) -> Self {
        Samples {
            strategy_len,
            ..Default::default()
        }
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.index.len()
    }

    /// True when there are none.
    pub fn is_empty(&self) -> bool {
        self.index.is_empty()
    }

    /// Appends all samples of `other`.
    pub fn extend(&mut self, other: &Samples) {
        self.index.extend(&other.index);
        self.theta.extend(&other.theta);
        self.strategy.extend(&other.strategy);
        self.tf_s.extend(&other.tf_s);
        self.fuel_kg.extend(&other.fuel_kg);
        self.fuel_bound_kg.extend(&other.fuel_bound_kg);
        self.solves.extend(&other.solves);
        self.solve_time_ms.extend(&other.solve_time_ms);
        let start = self.len() - other.len();
        for r in 0..other.len() {
            self.set_m0(start + r, other.m0(r));
        }
    }

    /// Records the initial mass of sample `i`, the next one to append (NaN: the wet mass). The
    /// column stays empty while every sample is a first plan, so such files keep their layout.
    pub fn set_m0(&mut self, i: usize, m0: f64) {
        if !m0.is_nan() || !self.m0_kg.is_empty() {
            self.m0_kg.resize(i, f64::NAN);
            self.m0_kg.push(m0);
        }
    }

    /// Appends sample `r` of `other`.
    pub fn push_from(&mut self, other: &Samples, r: usize) {
        self.set_m0(self.len(), other.m0(r));
        self.index.push(other.index[r]);
        self.theta.push(other.theta[r]);
        self.strategy.extend(other.strategy_row(r));
        self.tf_s.push(other.tf_s[r]);
        self.fuel_kg.push(other.fuel_kg[r]);
        self.fuel_bound_kg.push(other.fuel_bound_kg[r]);
        self.solves.push(other.solves[r]);
        self.solve_time_ms.push(other.solve_time_ms[r]);
    }

    /// Strategy bits of sample `i`.
    pub fn strategy_row(&self, i: usize) -> &[u8] {
        &self.strategy[i * self.strategy_len..(i + 1) * self.strategy_len]
    }

    /// Initial mass of sample `i`, kg (NaN: the configured wet mass).
    pub fn m0(&self, i: usize) -> f64 {
        self.m0_kg.get(i).copied().unwrap_or(f64::NAN)
    }

    /// Sample `i` as the request it was: theta and, for a re-plan, its initial mass.
    pub fn draw_of(&self, i: usize) -> Draw {
        let m = self.m0(i);
        Draw {
            theta: self.theta_of(i),
            m0_kg: (!m.is_nan()).then_some(m),
            // Datasets store the request's state, not the plan it was flying.
            previous: None,
        }
    }

    /// theta of sample `i`.
    pub fn theta_of(&self, i: usize) -> Theta {
        let t = self.theta[i];
        Theta {
            engine_angle_deg: t[0],
            glideslope_deg: t[1],
            pointing_deg: t[2],
            r0: t[3..6].to_vec(),
            v0: t[6..9].to_vec(),
        }
    }
}

/// Writes samples and counts to an `.npz` file atomically.
pub fn write_npz(path: &Path, s: &Samples, counts: &Counts) -> Result<(), StoreError> {
    let tmp = tmp_path(path);
    let file = File::create(&tmp).map_err(io(&tmp))?;
    let mut w = NpzWriter::new_compressed(BufWriter::new(file));
    let n = s.len();
    let theta =
        Array2::from_shape_vec((n, 9), s.theta.iter().flatten().copied().collect()).expect("n x 9");
    let strategy =
        Array2::from_shape_vec((n, s.strategy_len), s.strategy.clone()).expect("n x strategy_len");
    let c = Array1::from(vec![
        counts.drawn,
        counts.feasible,
        counts.infeasible,
        counts.failed,
    ]);
    (|| -> Result<(), ndarray_npy::WriteNpzError> {
        w.add_array("index", &Array1::from(s.index.clone()))?;
        w.add_array("theta", &theta)?;
        w.add_array("strategy", &strategy)?;
        w.add_array("tf_s", &Array1::from(s.tf_s.clone()))?;
        w.add_array("fuel_kg", &Array1::from(s.fuel_kg.clone()))?;
        w.add_array("fuel_bound_kg", &Array1::from(s.fuel_bound_kg.clone()))?;
        w.add_array("solves", &Array1::from(s.solves.clone()))?;
        w.add_array("solve_time_ms", &Array1::from(s.solve_time_ms.clone()))?;
        if !s.m0_kg.is_empty() {
            let m0: Vec<f64> = (0..n).map(|r| s.m0(r)).collect();
            w.add_array("m0_kg", &Array1::from(m0))?;
        }
        w.add_array("counts", &c)?;
        w.finish()?;
        Ok(())
    })()
    .map_err(|e| npz_err(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(io(path))
}

/// Reads samples and counts from an `.npz` file written by [`write_npz`].
pub fn read_npz(path: &Path) -> Result<(Samples, Counts), StoreError> {
    let file = File::open(path).map_err(io(path))?;
    let mut r = NpzReader::new(file).map_err(|e| npz_err(path, e))?;
    let e = |e| npz_err(path, e);
    let index: Array1<u64> = r.by_name("index").map_err(e)?;
    let theta: Array2<f64> = r.by_name("theta").map_err(e)?;
    let strategy: Array2<u8> = r.by_name("strategy").map_err(e)?;
    let tf_s: Array1<f64> = r.by_name("tf_s").map_err(e)?;
    let fuel_kg: Array1<f64> = r.by_name("fuel_kg").map_err(e)?;
    let fuel_bound_kg: Array1<f64> = r.by_name("fuel_bound_kg").map_err(e)?;
    let solves: Array1<u32> = r.by_name("solves").map_err(e)?;
    let solve_time_ms: Array1<f64> = r.by_name("solve_time_ms").map_err(e)?;
    let c: Array1<u64> = r.by_name("counts").map_err(e)?;
    let has_m0 = r
        .names()
        .map_err(e)?
        .iter()
        .any(|n| n == "m0_kg" || n == "m0_kg.npy");
    let m0_kg: Vec<f64> = if has_m0 {
        let a: Array1<f64> = r.by_name("m0_kg").map_err(e)?;
        a.to_vec()
    } else {
        Vec::new()
    };
    if theta.ncols() != 9
        || c.len() != 4
        || strategy.nrows() != index.len()
        || theta.nrows() != index.len()
        || !(m0_kg.is_empty() || m0_kg.len() == index.len())
    {
        return Err(npz_err(path, "inconsistent array shapes"));
    }
    let samples = Samples {
        index: index.to_vec(),
        theta: theta
            .rows()
            .into_iter()
            .map(|r| std::array::from_fn(|k| r[k]))
            .collect(),
        strategy_len: strategy.ncols(),
        strategy: strategy.iter().copied().collect(),
        tf_s: tf_s.to_vec(),
        fuel_kg: fuel_kg.to_vec(),
        fuel_bound_kg: fuel_bound_kg.to_vec(),
        solves: solves.to_vec(),
        solve_time_ms: solve_time_ms.to_vec(),
        m0_kg,
    };
    let counts = Counts {
        drawn: c[0],
        feasible: c[1],
        infeasible: c[2],
        failed: c[3],
    };
    Ok((samples, counts))
}

/// Path of chunk `id` in dataset `dir`.
pub fn chunk_path(dir: &Path, id: u64) -> PathBuf {
    dir.join("chunks").join(format!("chunk-{id:06}.npz"))
}

/// Ids of the finished chunks present in `dir`, ascending.
pub fn chunk_ids(dir: &Path) -> Result<Vec<u64>, StoreError> {
    let cdir = dir.join("chunks");
    if !cdir.exists() {
        return Ok(Vec::new());
    }
    let mut ids = Vec::new();
    for entry in std::fs::read_dir(&cdir).map_err(io(&cdir))? {
        let name = entry.map_err(io(&cdir))?.file_name();
        let name = name.to_string_lossy();
        if let Some(id) = name
            .strip_prefix("chunk-")
            .and_then(|s| s.strip_suffix(".npz"))
        {
            if let Ok(id) = id.parse() {
                ids.push(id);
            }
        }
    }
    ids.sort_unstable();
    Ok(ids)
}

/// Concatenates the finished chunks of `dir` (in draw order) into `dir/dataset.npz` and
/// returns the samples and counts.
pub fn consolidate(dir: &Path, strategy_len: usize) -> Result<(Samples, Counts), StoreError> {
    let mut all = Samples::new(strategy_len);
    let mut counts = Counts::default();
    for id in chunk_ids(dir)? {
        let (s, c) = read_npz(&chunk_path(dir, id))?;
        if s.strategy_len != strategy_len && !s.is_empty() {
            return Err(StoreError::Mismatch(format!(
                "chunk {id} has strategies of length {}, expected {strategy_len}",
                s.strategy_len
            )));
        }
        all.extend(&s);
        counts.add(&c);
    }
    write_npz(&dir.join("dataset.npz"), &all, &counts)?;
    Ok((all, counts))
}

/// Reads a dataset directory: its manifest and all samples.
pub fn load(dir: &Path) -> Result<(Manifest, Samples), StoreError> {
    let m = Manifest::load(dir)?;
    let (s, _) = read_npz(&dir.join("dataset.npz"))?;
    Ok((m, s))
}
