//! The evaluation's results: the paper's Table 3 row by row ([`EvalReport`], printed by its
//! `Display`), and the per-theta records the plots are drawn from ([`Case`]).

use std::collections::BTreeMap;

use serde::Serialize;

use crate::problem::Theta;
use crate::solve::{Path as SolvePath, Trajectory};
use crate::summary::Summary;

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
    /// Fresh requests of a named distribution (`paper`, `box`, `flight`).
    Drawn {
        /// The distribution.
        distribution: String,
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
    /// What the answers for unreachable targets carried (diverts).
    pub divert: super::DivertReport,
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

impl std::fmt::Display for EvalReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let a = &self.accuracy;
        let src = match &self.source {
            Source::TestSplit { data } => format!("test split of {data}"),
            Source::Fresh { n, seed } => {
                format!("{n} fresh draws of the paper's sampler, seed {seed}")
            }
            Source::Drawn {
                distribution,
                n,
                seed,
            } => format!("{n} fresh requests of the {distribution} distribution, seed {seed}"),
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
                "T-PDG on infeasible theta (verdict + divert)",
                &self.infeasible_total_ms,
                "",
            )?;
            row(
                f,
                "full search on infeasible theta (verdict only)",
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
        self.divert.rows(f)?;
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
