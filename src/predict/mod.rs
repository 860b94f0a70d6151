//! Strategy prediction: what the online pipeline asks before it solves anything.
//!
//! The [`Strategy`] type and the [`StrategyPredictor`] trait live in the solver layer
//! (`crate::solve::strategy`, re-exported here); this layer holds the predictors that need
//! more than the solver: [`OnnxPredictor`] runs the trained transformer models (embedded in
//! the binary, or from a directory: [`ModelSource`]), [`OraclePredictor`] reads the strategy
//! off a full solve (tests, evaluation) and [`PerturbPredictor`] corrupts another predictor's
//! answer (robustness). [`FixedPredictor`] replays a stored strategy (benchmarks: an oracle
//! whose cost was paid beforehand) and [`NoPredictor`] always declines, which sends every
//! request to the full search.

pub mod onnx;
pub mod source;
mod vector_state;

pub use onnx::{ModelError, OnnxPredictor};
pub use source::ModelSource;

pub use crate::solve::strategy::{
    FixedPredictor, NoPredictor, PredictError, Strategy, StrategyPredictor,
};

use rand::SeedableRng;
use rand::seq::index::sample;

use crate::problem::Problem;
use crate::solve::{SearchOutcome, solve_free_tf};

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
