//! The strategy a T-PDG solve is told, and the interface of whatever tells it.
//!
//! A [`Strategy`] is the set of tight inequality constraints (bits over the catalogue, tagged
//! with its layout fingerprint) and a final time. The pipeline ([`super::pipeline`]) only sees
//! the [`StrategyPredictor`] trait; the trained models and the other predictors live in
//! `crate::predict`, a layer above, so the solver never depends on how a strategy was made.
//! The two trivial predictors live here because the solver layer needs them itself:
//! [`NoPredictor`] (always declines: the full search) and [`FixedPredictor`] (replays one
//! stored strategy, for benchmarks).

use serde::{Deserialize, Serialize};

use super::solution::Solution;
use crate::problem::{Catalogue, Family, Problem};

/// The keep mask of a strategy: its tight bits, each widened to `dilate` neighbouring nodes of
/// the same family, plus the always-kept thrust-norm cones.
///
/// Widening is for final-time error: at a tf slightly off tf*, switching times (as fractions
/// of tf) land on a neighbouring node, so the constraints tight there are the neighbours of
/// the predicted ones. Keeping them costs a few rows; missing them costs a repair round.
///
/// **Never kept: the state constraints at the last node.** The terminal conditions
/// r_{N-1} = 0, v_{N-1} = 0 are equalities of every reduced problem, so there the glideslope
/// facets hold with equality and the speed bound trivially: always "tight", never binding.
/// Keeping them (and dilating them to node N-2) cost four dense rows each in a condensed
/// problem, a quarter of the reduced solve; the guard still checks them (slack exactly 0).
pub fn keep_mask(cat: &Catalogue, strategy: &Strategy, dilate: usize) -> Vec<bool> {
    keep_mask_of(cat, &strategy.tight, dilate)
}

/// [`keep_mask`] of the tight bits `tight` (a strategy's, or a solution's slacks within a
/// tolerance: the divert's `landing_keep`).
pub fn keep_mask_of(cat: &Catalogue, tight: &[bool], dilate: usize) -> Vec<bool> {
    let last = cat.nodes() - 1;
    let implied = [
        cat.index(Family::Glideslope, last),
        cat.index(Family::Velocity, last),
    ];
    let mut tight = tight.to_vec();
    for i in implied {
        tight[i] = false;
    }
    let mut keep = tight.clone();
    if dilate > 0 {
        for family in Family::ORDER {
            let (off, count) = (cat.offset(family), family.count(cat.nodes()));
            let bits = &tight[off..off + count];
            for (k, _) in bits.iter().enumerate().filter(|(_, b)| **b) {
                for j in k.saturating_sub(dilate)..(k + dilate + 1).min(count) {
                    keep[off + j] = true;
                }
            }
        }
    }
    for k in 0..Family::ThrustNorm.count(cat.nodes()) {
        keep[cat.index(Family::ThrustNorm, k)] = true;
    }
    keep
}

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
    pub fn of_solution(problem: &Problem, solution: &Solution) -> Self {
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

    /// What the service reports about this predictor beyond its name (`GET /v1/model`): for
    /// the trained models, where they came from and their manifest. Empty by default.
    fn info(&self) -> serde_json::Map<String, serde_json::Value> {
        serde_json::Map::new()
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

impl StrategyPredictor for Box<dyn StrategyPredictor> {
    fn name(&self) -> &str {
        self.as_ref().name()
    }

    fn predict(&self, problem: &Problem) -> Result<Option<Strategy>, PredictError> {
        self.as_ref().predict(problem)
    }

    fn info(&self) -> serde_json::Map<String, serde_json::Value> {
        self.as_ref().info()
    }
}
