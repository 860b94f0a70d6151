//! Shared by the diagnostic examples (`first_try`, `tf_gap`): the feasible draws of a
//! distribution, each with its full-search optimum and the shipped models' prediction, so each
//! example says only what it does with them.

// Each example reads the fields it needs, not all of them.
#![allow(dead_code)]

use tpdg::dataset::{Draw, Drawer};
use tpdg::predict::OnnxPredictor;
use tpdg::solve::{SearchOutcome, Solution, Strategy, StrategyPredictor, solve_free_tf};
use tpdg::{Config, Problem};

/// One feasible draw: its number, the draw, its problem, the full search's optimum, the
/// prediction.
pub struct Case {
    /// Draw number within the drawer's seed.
    pub index: u64,
    /// The draw (theta, current mass, previous plan).
    pub draw: Draw,
    /// Its problem under the config.
    pub problem: Problem,
    /// The full search's optimum (tf*, fuel).
    pub solution: Box<Solution>,
    /// The shipped models' strategy and tf.
    pub predicted: Strategy,
}

/// The feasible draws among `indices` whose prediction the models give.
pub fn feasible_cases<'a>(
    drawer: &'a Drawer,
    cfg: &'a Config,
    onnx: &'a OnnxPredictor,
    indices: impl Iterator<Item = u64> + 'a,
) -> impl Iterator<Item = Case> + 'a {
    indices.filter_map(move |index| {
        let draw = drawer.draw(index);
        let problem = draw.problem(cfg)?;
        let SearchOutcome::Optimal { solution, .. } = solve_free_tf(&problem, None).outcome else {
            return None;
        };
        let predicted = onnx.predict(&problem).ok()??;
        Some(Case {
            index,
            draw,
            problem,
            solution,
            predicted,
        })
    })
}
