//! The trained strategy models (ONNX, run with tract): the predictor the service ships with.
//!
//! A model set ([`ModelSource`]: embedded in the binary, or a directory) holds `manifest.json` (written by `scripts/train.py`), `constraints.onnx`
//! (theta [B, 9] -> per-entry tight probability [B, 8N-3]) and `tf.onnx` (theta [B, 9] ->
//! tf* in seconds [B, 1]). theta is fed raw, in the dataset's column order and units
//! (`problem::features::THETA_COLUMNS`): the standardisation is inside the graphs.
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
pub use crate::problem::features::theta_row_f32;
use crate::problem::features::{THETA_COLUMNS, theta_row};
use crate::problem::{Catalogue, Problem, Theta};
use crate::solve::strategy::{PredictError, Strategy, StrategyPredictor};

/// Format tag of a model manifest.
pub const MODEL_FORMAT: &str = "tpdg-models-v1";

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
        let batch = typed
            .into_optimized()
            .and_then(|m| m.into_runnable())
            .map_err(err)?;
        Ok(Graph {
            single,
            batch,
            idle: std::sync::Mutex::new(Vec::new()),
        })
    }

    /// Runs theta rows [B, 9] and returns the output as rows of `width` values.
    fn run(&self, rows: &[[f32; 9]], width: usize) -> Result<Vec<Vec<f32>>, ModelError> {
        let b = rows.len();
        let input =
            tract_ndarray::Array2::from_shape_vec((b, 9), rows.iter().flatten().copied().collect())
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
            let out = state
                .run(inputs)
                .map_err(|e| ModelError::Inference(format!("{e:#}")))?;
            if let Ok(mut v) = self.idle.lock() {
                v.push(state);
            }
            out
        } else {
            self.batch
                .run(inputs)
                .map_err(|e| ModelError::Inference(format!("{e:#}")))?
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

/// The trained predictor: both ONNX graphs and their manifest.
pub struct OnnxPredictor {
    source: ModelSource,
    manifest: ModelManifest,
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
        if manifest.inputs.columns != THETA_COLUMNS {
            return Err(bad(format!(
                "input columns {:?} are not {THETA_COLUMNS:?}",
                manifest.inputs.columns
            )));
        }
        if let Some(r) = &manifest.inputs.range {
            if r.min.len() != 9
                || r.max.len() != 9
                || r.min
                    .iter()
                    .zip(&r.max)
                    .any(|(a, b)| a.partial_cmp(b).is_none_or(|o| o.is_gt()))
            {
                return Err(bad(
                    "inputs.range needs 9 min and 9 max values with min <= max".into(),
                ));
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
            manifest_json,
            fingerprint: expected,
            constraints,
            tf,
        };
        // Self-check on the nominal theta: shapes and finiteness, at batch 1 and 2.
        let row = theta_row_f32(&Theta::nominal());
        for got in [p.predict_rows(&[row])?, p.predict_rows(&[row, row])?] {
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

    /// Runs both models on theta rows (raw units, [`THETA_COLUMNS`] order).
    pub fn predict_rows(&self, rows: &[[f32; 9]]) -> Result<Vec<Prediction>, ModelError> {
        if rows.is_empty() {
            return Ok(Vec::new());
        }
        let probs = self.constraints.run(rows, self.manifest.strategy_len)?;
        let tfs = self.tf.run(rows, 1)?;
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
    /// Refuses a problem the models were not trained for: a theta column outside
    /// `inputs.range`, or an initial mass other than the configured wet mass (the mass is not
    /// a model input; every training label starts full).
    pub fn check_domain(&self, problem: &Problem, theta: &Theta) -> Result<(), PredictError> {
        let wet = problem.config.vehicle.wet_mass_kg;
        if (problem.m_wet - wet).abs() > 1e-9 * wet {
            return Err(PredictError::OutOfDomain(format!(
                "initial mass {:.3} kg is not the wet mass {wet} kg the models were trained at",
                problem.m_wet
            )));
        }
        if let Some(r) = &self.manifest.inputs.range {
            for (i, x) in theta_row(theta).iter().enumerate() {
                if !(r.min[i]..=r.max[i]).contains(x) {
                    return Err(PredictError::OutOfDomain(format!(
                        "{} = {x:.3} is outside the models' training range [{:.3}, {:.3}]",
                        THETA_COLUMNS[i], r.min[i], r.max[i]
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
        self.check_domain(problem, &theta)?;
        let row = theta_row_f32(&theta);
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
