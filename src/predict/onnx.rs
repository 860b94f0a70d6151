//! The trained strategy models (ONNX, run with tract): the predictor the service ships with.
//!
//! A model set ([`ModelSource`]: embedded in the binary, or a directory) holds `manifest.json` (written by `scripts/train.py`), `constraints.onnx`
//! (inputs [B, C] -> per-entry tight probability [B, 8N-3]) and `tf.onnx` (inputs [B, C] ->
//! tf* in seconds [B, 1]). The C input columns are the manifest's `inputs.columns`: theta raw,
//! in the dataset's column order and units (`problem::features::THETA_COLUMNS`), then, for
//! models trained over the flight envelope, the current mass [`MASS_COLUMN`] (a re-planning
//! vehicle is lighter than at its first plan). The standardisation and any derived features
//! are inside the graphs.
//!
//! Loading refuses, with the reason, a manifest of another format, a model trained for another
//! constraint layout (fingerprint), a file that is not a loadable ONNX graph, and a graph whose
//! outputs do not have the promised shape. Each graph is optimised twice: once with the batch
//! fixed to 1 (the online path) and once with a symbolic batch (batch prediction).

use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

use serde::Deserialize;
use tract_onnx::prelude::*;

use super::source::ModelSource;
use crate::config::Config;
use crate::problem::features::{THETA_COLUMNS, theta_row};
use crate::problem::{Catalogue, Problem, Theta};
use crate::solve::strategy::{PredictError, Strategy, StrategyPredictor};

/// Format tag of a model manifest.
pub const MODEL_FORMAT: &str = "tpdg-models-v1";

/// Name of the current-mass input column (kg): the problem's initial mass, which is below the
/// wet mass for every in-flight re-plan.
pub const MASS_COLUMN: &str = "m0_kg";

/// Why a model set could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// The manifest is missing, unreadable or malformed.
    #[error("model manifest {path}: {message}")]
    Manifest {
        /// Path of the manifest.
        path: String,
        /// What is wrong.
        message: String,
    },
    /// The models were trained for another constraint layout.
    #[error(
        "models ({dir}) were trained for constraint layout {model}, but this problem's catalogue is {expected} \
         (different nodes or vehicle constants): retrain them for this configuration"
    )]
    Fingerprint {
        /// Model source (directory or `embedded`).
        dir: String,
        /// Fingerprint in the manifest.
        model: String,
        /// Fingerprint of the configured problem.
        expected: String,
    },
    /// An ONNX file could not be loaded or optimised (missing, corrupt, unsupported).
    #[error("model file {path}: {message}")]
    Onnx {
        /// Path of the ONNX file.
        path: String,
        /// tract's error.
        message: String,
    },
    /// Inference failed or produced outputs of the wrong shape.
    #[error("model inference: {0}")]
    Inference(String),
}

/// What the service needs from `manifest.json` (the file holds more: training details and
/// metrics, kept verbatim in [`OnnxPredictor::manifest_json`]).
#[derive(Debug, Clone, Deserialize)]
pub struct ModelManifest {
    /// Always [`MODEL_FORMAT`].
    pub format: String,
    /// Catalogue fingerprint the models were trained for.
    pub layout_fingerprint: String,
    /// Number of strategy entries.
    pub strategy_len: usize,
    /// Input description.
    pub inputs: InputSpec,
    /// Constraint model.
    pub constraints: ConstraintSpec,
    /// Final-time model.
    pub tf: FileSpec,
}

/// The input tensor.
#[derive(Debug, Clone, Deserialize)]
pub struct InputSpec {
    /// Column names, which carry the units.
    pub columns: Vec<String>,
    /// The models' domain: theta outside it are answered with the full search. Absent in
    /// manifests written before the field existed (then every theta is accepted).
    #[serde(default)]
    pub range: Option<InputRange>,
}

/// Per-column bounds of the inputs the models were trained on (widened by a margin).
#[derive(Debug, Clone, Deserialize)]
pub struct InputRange {
    /// Lower bound per column.
    pub min: Vec<f64>,
    /// Upper bound per column.
    pub max: Vec<f64>,
}

/// The constraint model's file and decision threshold.
#[derive(Debug, Clone, Deserialize)]
pub struct ConstraintSpec {
    /// ONNX file name in the model directory.
    pub file: String,
    /// Probability at or above which an entry is predicted tight.
    pub threshold: f32,
}

/// A model file.
#[derive(Debug, Clone, Deserialize)]
pub struct FileSpec {
    /// ONNX file name in the model directory.
    pub file: String,
}

struct Graph {
    single: Arc<TypedRunnableModel>,
    batch: Arc<TypedRunnableModel>,
    /// Idle batch-1 run states, reused across calls. `TypedRunnableModel::run` opens a new
    /// tract session per call, and every session allocates its matmul scratch space and
    /// registers itself globally; reusing states made both models 6 % faster at batch 1
    /// (`taskset -c 0 cargo bench --bench inference`, 320 -> 298 us).
    /// A worker takes a state, runs, and puts it back; at most one per concurrent caller.
    idle: std::sync::Mutex<Vec<TypedSimpleState>>,
}

impl Graph {
    fn load(source: &ModelSource, file: &str) -> Result<Self, ModelError> {
        let path = source.location(file);
        let err = |e: TractError| ModelError::Onnx {
            path: path.clone(),
            message: format!("{e:#}"),
        };
        let bytes = source.read(file).map_err(|e| ModelError::Onnx {
            path: path.clone(),
            message: e.to_string(),
        })?;
        let typed = tract_onnx::onnx()
            .model_for_read(&mut &bytes[..])
            .map_err(err)?
            .into_typed()
            .map_err(err)?;
        let sym = typed.sym("batch");
        let single = typed
            .set_symbols(&HashMap::from([(sym, TDim::from(1))]))
            .and_then(|m| m.into_optimized())
            .and_then(|m| m.into_runnable())
            .map_err(err)?;
        let batch = typed.into_optimized().and_then(|m| m.into_runnable());
        // Optimising folds constants through the same kernels a run uses.
        super::vector_state::clear_upper_state();
        let batch = batch.map_err(err)?;
        Ok(Graph {
            single,
            batch,
            idle: std::sync::Mutex::new(Vec::new()),
        })
    }

    /// Runs input rows [B, C] and returns the output as rows of `width` values.
    fn run<R: AsRef<[f32]>>(
        &self,
        rows: &[R],
        columns: usize,
        width: usize,
    ) -> Result<Vec<Vec<f32>>, ModelError> {
        let b = rows.len();
        let mut flat = Vec::with_capacity(b * columns);
        for r in rows {
            let r = r.as_ref();
            if r.len() != columns {
                return Err(ModelError::Inference(format!(
                    "input row has {} values, the models read {columns}",
                    r.len()
                )));
            }
            flat.extend_from_slice(r);
        }
        let input = tract_ndarray::Array2::from_shape_vec((b, columns), flat)
            .map_err(|e| ModelError::Inference(e.to_string()))?;
        let inputs = tvec!(Tensor::from(input).into());
        let out = if b == 1 {
            let idle = self.idle.lock().ok().and_then(|mut v| v.pop());
            let mut state = match idle {
                Some(s) => s,
                None => self
                    .single
                    .spawn()
                    .map_err(|e| ModelError::Inference(format!("{e:#}")))?,
            };
            let out = state.run(inputs);
            super::vector_state::clear_upper_state();
            let out = out.map_err(|e| ModelError::Inference(format!("{e:#}")))?;
            if let Ok(mut v) = self.idle.lock() {
                v.push(state);
            }
            out
        } else {
            let out = self.batch.run(inputs);
            super::vector_state::clear_upper_state();
            out.map_err(|e| ModelError::Inference(format!("{e:#}")))?
        };
        let view = out[0]
            .to_plain_array_view::<f32>()
            .map_err(|e| ModelError::Inference(format!("{e:#}")))?;
        if view.shape() != [b, width] {
            return Err(ModelError::Inference(format!(
                "output shape {:?}, expected [{b}, {width}]",
                view.shape()
            )));
        }
        Ok(view
            .outer_iter()
            .map(|r| r.iter().copied().collect())
            .collect())
    }
}

/// Predictions of both models for one theta.
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    /// Tight probability per catalogue entry.
    pub tight_prob: Vec<f32>,
    /// Predicted tf*, s.
    pub tf_s: f32,
}

/// Where an input column's value comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Column {
    /// theta, at this index of [`THETA_COLUMNS`].
    Theta(usize),
    /// The problem's initial (current) mass, kg.
    Mass,
}

/// The trained predictor: both ONNX graphs and their manifest.
pub struct OnnxPredictor {
    source: ModelSource,
    manifest: ModelManifest,
    columns: Vec<Column>,
    manifest_json: serde_json::Value,
    fingerprint: String,
    constraints: Graph,
    tf: Graph,
}

impl std::fmt::Debug for OnnxPredictor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OnnxPredictor")
            .field("source", &self.source)
            .field("manifest", &self.manifest)
            .finish()
    }
}

impl OnnxPredictor {
    /// Loads and checks the models in `dir` for the problem layout of `config`.
    pub fn load(dir: &Path, config: &Config) -> Result<Self, ModelError> {
        Self::from_source(&ModelSource::Dir(dir.to_path_buf()), config)
    }

    /// Loads and checks the models compiled into the binary (the shipped `models/`).
    pub fn embedded(config: &Config) -> Result<Self, ModelError> {
        Self::from_source(&ModelSource::Embedded, config)
    }

    /// Loads and checks the models of `source` for the problem layout of `config`.
    pub fn from_source(source: &ModelSource, config: &Config) -> Result<Self, ModelError> {
        let bad = |message: String| ModelError::Manifest {
            path: source.location("manifest.json"),
            message,
        };
        let bytes = source
            .read("manifest.json")
            .map_err(|e| bad(e.to_string()))?;
        let manifest_json: serde_json::Value =
            serde_json::from_slice(&bytes).map_err(|e| bad(e.to_string()))?;
        let manifest: ModelManifest =
            serde_json::from_value(manifest_json.clone()).map_err(|e| bad(e.to_string()))?;
        if manifest.format != MODEL_FORMAT {
            return Err(bad(format!(
                "format {} is not {MODEL_FORMAT}",
                manifest.format
            )));
        }
        let n = config.discretisation.nodes;
        let expected = Catalogue::new(n).fingerprint(config);
        if manifest.layout_fingerprint != expected {
            return Err(ModelError::Fingerprint {
                dir: source.describe(),
                model: manifest.layout_fingerprint.clone(),
                expected,
            });
        }
        if manifest.strategy_len != 8 * n - 3 {
            return Err(bad(format!(
                "strategy_len {} is not 8N-3 = {}",
                manifest.strategy_len,
                8 * n - 3
            )));
        }
        let cols = &manifest.inputs.columns;
        let columns: Vec<Column> = if cols[..] == THETA_COLUMNS {
            (0..9).map(Column::Theta).collect()
        } else if cols.len() == 10 && cols[..9] == THETA_COLUMNS && cols[9] == MASS_COLUMN {
            (0..9)
                .map(Column::Theta)
                .chain(std::iter::once(Column::Mass))
                .collect()
        } else {
            return Err(bad(format!(
                "input columns {cols:?} are neither {THETA_COLUMNS:?} nor those and {MASS_COLUMN:?}"
            )));
        };
        if let Some(r) = &manifest.inputs.range {
            let c = columns.len();
            if r.min.len() != c
                || r.max.len() != c
                || r.min
                    .iter()
                    .zip(&r.max)
                    .any(|(a, b)| a.partial_cmp(b).is_none_or(|o| o.is_gt()))
            {
                return Err(bad(format!(
                    "inputs.range needs {c} min and {c} max values (one per input column) with min <= max"
                )));
            }
        }
        if !(manifest.constraints.threshold > 0.0 && manifest.constraints.threshold < 1.0) {
            return Err(bad(format!(
                "threshold {} is not in (0, 1)",
                manifest.constraints.threshold
            )));
        }
        let constraints = Graph::load(source, &manifest.constraints.file)?;
        let tf = Graph::load(source, &manifest.tf.file)?;
        let p = OnnxPredictor {
            source: source.clone(),
            manifest,
            columns,
            manifest_json,
            fingerprint: expected,
            constraints,
            tf,
        };
        // Self-check on the nominal theta: shapes and finiteness, at batch 1 and 2.
        let row = p.input_row(&Theta::nominal(), config.vehicle.wet_mass_kg);
        for got in [
            p.predict_rows(std::slice::from_ref(&row))?,
            p.predict_rows(&[row.clone(), row])?,
        ] {
            if got
                .iter()
                .any(|q| !q.tf_s.is_finite() || q.tight_prob.iter().any(|x| !x.is_finite()))
            {
                return Err(ModelError::Inference(
                    "non-finite output on the nominal theta".into(),
                ));
            }
        }
        Ok(p)
    }

    /// Where the models were loaded from (`/v1/model` reports it).
    pub fn source(&self) -> &ModelSource {
        &self.source
    }

    /// The manifest as written by the training script (served by `/v1/model`).
    pub fn manifest_json(&self) -> &serde_json::Value {
        &self.manifest_json
    }

    /// The decision threshold.
    pub fn threshold(&self) -> f32 {
        self.manifest.constraints.threshold
    }

    /// Whether the current mass is a model input (models trained over the flight envelope).
    pub fn reads_mass(&self) -> bool {
        self.columns.contains(&Column::Mass)
    }

    /// The input columns' values (f64) for theta and the current mass, in manifest order.
    fn input_values(&self, theta: &Theta, m0_kg: f64) -> Vec<f64> {
        let t = theta_row(theta);
        self.columns
            .iter()
            .map(|c| match c {
                Column::Theta(i) => t[*i],
                Column::Mass => m0_kg,
            })
            .collect()
    }

    /// The model input row for theta (request units) and the current mass `m0_kg`.
    pub fn input_row(&self, theta: &Theta, m0_kg: f64) -> Vec<f32> {
        self.input_values(theta, m0_kg)
            .into_iter()
            .map(|x| x as f32)
            .collect()
    }

    /// Runs both models on input rows (raw units, the manifest's column order; see
    /// [`Self::input_row`]).
    pub fn predict_rows<R: AsRef<[f32]>>(&self, rows: &[R]) -> Result<Vec<Prediction>, ModelError> {
        if rows.is_empty() {
            return Ok(Vec::new());
        }
        let c = self.columns.len();
        let probs = self.constraints.run(rows, c, self.manifest.strategy_len)?;
        let tfs = self.tf.run(rows, c, 1)?;
        Ok(probs
            .into_iter()
            .zip(tfs)
            .map(|(tight_prob, tf)| Prediction {
                tight_prob,
                tf_s: tf[0],
            })
            .collect())
    }

    /// Strategy from a prediction.
    pub fn strategy(&self, p: Prediction) -> Strategy {
        let thr = self.threshold();
        Strategy {
            fingerprint: self.fingerprint.clone(),
            tight: p.tight_prob.iter().map(|&x| x >= thr).collect(),
            tf_s: f64::from(p.tf_s),
            probabilities: Some(p.tight_prob),
        }
    }
}

impl OnnxPredictor {
    /// Refuses a problem the models were not trained for: an input column (theta, or the
    /// current mass where it is an input) outside `inputs.range`, or, for models without the
    /// mass input (every label of theirs starts full), an initial mass other than the wet mass.
    pub fn check_domain(&self, problem: &Problem, theta: &Theta) -> Result<(), PredictError> {
        self.check_values(problem, &self.input_values(theta, problem.m_wet))
    }

    /// [`Self::check_domain`] on the input values already built for `problem`.
    fn check_values(&self, problem: &Problem, values: &[f64]) -> Result<(), PredictError> {
        let wet = problem.config.vehicle.wet_mass_kg;
        if !self.reads_mass() && (problem.m_wet - wet).abs() > 1e-9 * wet {
            return Err(PredictError::OutOfDomain(format!(
                "initial mass {:.3} kg is not the wet mass {wet} kg the models were trained at",
                problem.m_wet
            )));
        }
        if let Some(r) = &self.manifest.inputs.range {
            for (i, x) in values.iter().enumerate() {
                if !(r.min[i]..=r.max[i]).contains(x) {
                    return Err(PredictError::OutOfDomain(format!(
                        "{} = {x:.3} is outside the models' training range [{:.3}, {:.3}]",
                        self.manifest.inputs.columns[i], r.min[i], r.max[i]
                    )));
                }
            }
        }
        Ok(())
    }
}

impl StrategyPredictor for OnnxPredictor {
    fn name(&self) -> &str {
        "onnx"
    }

    fn predict(&self, problem: &Problem) -> Result<Option<Strategy>, PredictError> {
        let theta = Theta::from_si(&problem.theta);
        let values = self.input_values(&theta, problem.m_wet);
        self.check_values(problem, &values)?;
        let row: Vec<f32> = values.into_iter().map(|x| x as f32).collect();
        let mut p = self
            .predict_rows(&[row])
            .map_err(|e| PredictError::Failed(e.to_string()))?;
        Ok(p.pop().map(|p| self.strategy(p)))
    }

    fn info(&self) -> serde_json::Map<String, serde_json::Value> {
        let mut m = serde_json::Map::new();
        m.insert("source".into(), self.source.describe().into());
        m.insert("manifest".into(), self.manifest_json.clone());
        m
    }
}
