//! The evaluation's divert rows: what the service answers for a target out of reach.
//!
//! Over the reference-infeasible theta (the full search found no final time), every T-PDG
//! answer must be `infeasible` with a divert whose trajectory passes an independent re-check
//! against the full problem with its landing point as the target, or `divert: null` with a
//! reason; over the feasible ones no answer may carry a divert. With `--divert-reference K`, the
//! first K diverts' landing errors are compared with a dense tf-grid minimum
//! ([`crate::solve::reference_min_miss`]): the search must be within 1 % (or 1 m) of it.

use rayon::prelude::*;
use serde::Serialize;

use crate::problem::Problem;
use crate::solve::{SolveResponse, Status, check, reference_min_miss};
use crate::summary::Summary;

/// Spacing of the reference grid over [tf_min, tf_max], s (then 10x finer around its best).
pub const REFERENCE_STEP_S: f64 = 0.5;

/// Divert outcomes of one evaluation.
#[derive(Debug, Clone, Serialize)]
pub struct DivertReport {
    /// Reference-infeasible theta.
    pub infeasible: usize,
    /// Of those, answered `infeasible` with a divert attached.
    pub diverted: usize,
    /// Answered `infeasible` with `divert: null` (no safe landing anywhere).
    pub no_safe_landing: usize,
    /// Answered otherwise (should be 0; `disagreements` lists them).
    pub other: usize,
    /// Diverts whose trajectory passed the independent re-check (landing point as target, on
    /// the ground plane, `miss_m` its distance to the target).
    pub verified: usize,
    /// Feasible theta whose answer carried a divert (must be 0).
    pub on_feasible: usize,
    /// Landing error of the diverts, m.
    pub miss_m: Summary,
    /// The dense-grid comparison, when asked for.
    pub reference: Option<ReferenceCheck>,
}

/// The divert search's landing error against a dense tf grid.
#[derive(Debug, Clone, Serialize)]
pub struct ReferenceCheck {
    /// Diverts compared.
    pub checked: usize,
    /// Of those, `min_miss_m` and `miss_m` within max(1 %, 1 m) of the grid's minimum.
    pub within: usize,
    /// Largest `miss_m` - grid minimum, m.
    pub worst_excess_m: f64,
    /// Largest (`miss_m` - grid minimum) / grid minimum.
    pub worst_excess_rel: f64,
    /// Grid spacing, s.
    pub step_s: f64,
}

/// Collects divert outcomes while the evaluation runs.
#[derive(Default)]
pub(super) struct DivertTally {
    infeasible: usize,
    diverted: usize,
    no_safe_landing: usize,
    other: usize,
    verified: usize,
    on_feasible: usize,
    miss: Vec<f64>,
    /// Problems of the diverts with their (min_miss_m, miss_m), for the reference.
    cases: Vec<(Problem, f64, f64)>,
}

impl DivertTally {
    /// A feasible theta's answer: it must not divert.
    pub(super) fn feasible(&mut self, resp: &SolveResponse) {
        self.on_feasible += usize::from(resp.divert.is_some());
    }

    /// A reference-infeasible theta's answer; true when it is a verified divert or a
    /// `divert: null` (what the service promises).
    pub(super) fn infeasible(&mut self, problem: &Problem, resp: &SolveResponse) -> bool {
        self.infeasible += 1;
        match (&resp.status, &resp.divert) {
            (Status::Infeasible, Some(Some(d))) => {
                self.diverted += 1;
                let mut at = problem.clone();
                at.target = nalgebra::Vector3::from(d.landing_m);
                let on_ground = d.landing_m[2] == problem.target.z;
                let miss_ok = ((at.target - problem.target).norm() - d.miss_m).abs() < 1e-9;
                let ok = on_ground && miss_ok && check(&at, &d.trajectory).is_ok_and(|c| c.passed);
                self.verified += usize::from(ok);
                self.miss.push(d.miss_m);
                self.cases.push((problem.clone(), d.min_miss_m, d.miss_m));
                ok
            }
            (Status::Infeasible, Some(None)) => {
                self.no_safe_landing += 1;
                true
            }
            _ => {
                self.other += 1;
                false
            }
        }
    }

    /// The report, comparing the first `reference` diverts with the dense grid (in parallel).
    pub(super) fn finish(self, reference: usize) -> DivertReport {
        let mut miss = self.miss;
        miss.sort_by(f64::total_cmp);
        let reference = (reference > 0).then(|| {
            let rows: Vec<Option<(f64, f64, f64)>> = self
                .cases
                .par_iter()
                .take(reference)
                .map(|(p, min_miss, miss)| {
                    reference_min_miss(p, REFERENCE_STEP_S).map(|(_, r)| (*min_miss, *miss, r))
                })
                .collect();
            let (mut within, mut worst_m, mut worst_rel) = (0, 0.0f64, 0.0f64);
            for &(min_miss, miss, r) in rows.iter().flatten() {
                let allowed = (0.01 * r).max(1.0);
                within += usize::from(miss - r <= allowed && min_miss - r <= allowed);
                worst_m = worst_m.max(miss - r);
                worst_rel = worst_rel.max((miss - r) / r.max(f64::MIN_POSITIVE));
            }
            ReferenceCheck {
                checked: rows.len(),
                within,
                worst_excess_m: worst_m,
                worst_excess_rel: worst_rel,
                step_s: REFERENCE_STEP_S,
            }
        });
        DivertReport {
            infeasible: self.infeasible,
            diverted: self.diverted,
            no_safe_landing: self.no_safe_landing,
            other: self.other,
            verified: self.verified,
            on_feasible: self.on_feasible,
            miss_m: Summary::of(&miss),
            reference,
        }
    }
}

impl DivertReport {
    /// The table rows (markdown) of the divert outcomes.
    pub fn rows(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "| unreachable targets: divert / no safe landing / other | {} / {} / {} of {} | |",
            self.diverted, self.no_safe_landing, self.other, self.infeasible
        )?;
        writeln!(
            f,
            "| diverts verified (independent re-check, landing point as target) | {} of {} | |",
            self.verified, self.diverted
        )?;
        writeln!(
            f,
            "| divert landing error p50 / p99 / max | {:.1} / {:.1} / {:.1} m | |",
            self.miss_m.p50, self.miss_m.p99, self.miss_m.max
        )?;
        if let Some(r) = &self.reference {
            writeln!(
                f,
                "| divert miss within max(1 %, 1 m) of a dense tf grid ({} s) | {} of {} (largest excess +{:.3} m; largest relative, maybe another draw, +{:.3} %) | |",
                r.step_s,
                r.within,
                r.checked,
                r.worst_excess_m,
                100.0 * r.worst_excess_rel
            )?;
        }
        writeln!(
            f,
            "| feasible theta answered with a divert | {} | |",
            self.on_feasible
        )
    }
}
