//! Strategy prediction: what the online pipeline asks before it solves anything.
//!
//! A [`Strategy`] is the set of tight inequality constraints (bits over the catalogue, tagged
//! with its layout fingerprint) and a final time. The pipeline only sees the
//! [`StrategyPredictor`] trait, so it runs and is tested before the neural networks exist:
//! [`OraclePredictor`] reads the strategy off a full solve (tests, evaluation),
//! [`FixedPredictor`] replays a stored strategy (benchmarks: an oracle whose cost was paid
//! beforehand), [`PerturbPredictor`] corrupts another predictor's answer (robustness), and
//! [`NoPredictor`] always declines, which sends every request to the full search, and
//! [`OnnxPredictor`] runs the trained transformer models (`models/`).

use rand::SeedableRng;
pub mod onnx;

pub use onnx::{ModelError, OnnxPredictor};

use rand::seq::index::sample;
use serde::{Deserialize, Serialize};

use crate::problem::Problem;
use crate::solve::{SearchOutcome, solve_free_tf};

/// A predicted strategy: tight constraints and final time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Strategy {
    /// Layout fingerprint of the catalogue the bits refer to.
    pub fingerprint: String,
    /// One bit per catalogue entry, true = predicted tight.
    pub tight: Vec<bool>,
    /// Predicted optimal final time, s.
    pub tf_s: f64,
    /// Per-entry probability of being tight, when the predictor has one.
    pub probabilities: Option<Vec<f32>>,
}

impl Strategy {
    /// The strategy a solution realises: its tight set and its final time.
    pub fn of_solution(problem: &Problem, solution: &crate::solve::Solution) -> Self {
        Strategy {
            fingerprint: problem.catalogue().fingerprint(&problem.config),
            tight: solution.tight_bits(),
            tf_s: solution.tf_s,
            probabilities: None,
        }
    }

    /// Indices of the predicted-tight entries.
    pub fn tight_indices(&self) -> Vec<usize> {
        self.tight
            .iter()
            .enumerate()
            .filter(|(_, t)| **t)
            .map(|(i, _)| i)
            .collect()
    }
}

/// Why a predictor could not answer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PredictError {
    /// The strategy was made for another catalogue layout.
    #[error("strategy layout {got} does not match the problem's catalogue {expected}")]
    Layout {
        /// Fingerprint of the problem's catalogue.
        expected: String,
        /// Fingerprint the predictor produced.
        got: String,
    },
    /// The predictor itself failed (model error, no full solution for the oracle, ...).
    #[error("predictor failed: {0}")]
    Failed(String),
    /// The problem lies outside what the predictor was trained on (e.g. an in-flight
    /// re-planning state far from the training box); its guess would only cost repairs.
    #[error("outside the models' domain: {0}")]
    OutOfDomain(String),
}

/// Anything that proposes a strategy for a problem.
pub trait StrategyPredictor: Send + Sync {
    /// Short name reported in results (`oracle`, `none`, ...).
    fn name(&self) -> &str;

    /// A strategy for `problem`, or `Ok(None)` to decline (the pipeline then runs the full
    /// search).
    fn predict(&self, problem: &Problem) -> Result<Option<Strategy>, PredictError>;
}

/// Reads the strategy off the full free-final-time search (costly: a whole search).
#[derive(Debug, Clone, Copy, Default)]
pub struct OraclePredictor;

impl OraclePredictor {
    /// The oracle strategy of `problem`, or `None` when the full search finds no optimum.
    pub fn strategy(problem: &Problem) -> Option<Strategy> {
        match solve_free_tf(problem, None).outcome {
            SearchOutcome::Optimal { solution, .. } => {
                Some(Strategy::of_solution(problem, &solution))
            }
            _ => None,
        }
    }
}

impl StrategyPredictor for OraclePredictor {
    fn name(&self) -> &str {
        "oracle"
    }

    fn predict(&self, problem: &Problem) -> Result<Option<Strategy>, PredictError> {
        // No optimum means nothing to read off: decline, and the full search reports it.
        Ok(Self::strategy(problem))
    }
}

/// Replays one stored strategy for every problem.
#[derive(Debug, Clone)]
pub struct FixedPredictor(pub Strategy);

impl StrategyPredictor for FixedPredictor {
    fn name(&self) -> &str {
        "fixed"
    }

    fn predict(&self, _problem: &Problem) -> Result<Option<Strategy>, PredictError> {
        Ok(Some(self.0.clone()))
    }
}

/// Always declines: every request takes the full search.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoPredictor;

impl StrategyPredictor for NoPredictor {
    fn name(&self) -> &str {
        "none"
    }

    fn predict(&self, _problem: &Problem) -> Result<Option<Strategy>, PredictError> {
        Ok(None)
    }
}

/// Corrupts another predictor's strategy: flips `flips` distinct random bits and scales tf
/// by `1 + tf_shift_rel`. Deterministic for a given seed.
pub struct PerturbPredictor<P> {
    /// The predictor whose answers are corrupted.
    pub inner: P,
    /// Number of distinct bits to flip.
    pub flips: usize,
    /// Relative tf shift.
    pub tf_shift_rel: f64,
    /// Seed of the bit choice.
    pub seed: u64,
}

impl<P: StrategyPredictor> StrategyPredictor for PerturbPredictor<P> {
    fn name(&self) -> &str {
        "perturbed"
    }

    fn predict(&self, problem: &Problem) -> Result<Option<Strategy>, PredictError> {
        let Some(mut s) = self.inner.predict(problem)? else {
            return Ok(None);
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(self.seed);
        let n = s.tight.len();
        for i in sample(&mut rng, n, self.flips.min(n)) {
            s.tight[i] = !s.tight[i];
        }
        s.tf_s *= 1.0 + self.tf_shift_rel;
        Ok(Some(s))
    }
}

impl StrategyPredictor for Box<dyn StrategyPredictor> {
    fn name(&self) -> &str {
        self.as_ref().name()
    }

    fn predict(&self, problem: &Problem) -> Result<Option<Strategy>, PredictError> {
        self.as_ref().predict(problem)
    }
}
