//! The `[tpdg]` section: the online pipeline's knobs (reduced solves, repair, the final times it
//! tries, the families it keeps whole, the final-time correction). Apart from the vehicle and
//! solver sections because it is the part tuned against measurements (`examples/first_try.rs`,
//! `examples/tf_gap.rs`), each default's reason in `config/default.toml`.

use serde::{Deserialize, Serialize};

use super::{Config, ConfigError, SolverConfig, positive};

/// A set of inequality-constraint families, by the names of the strategy layout (the
/// thrust-norm cones are not here: every reduced problem keeps them). A table of flags rather
/// than a list of names so that a misspelt family is refused when the configuration loads.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FamilySet {
    /// Speed bound, every node.
    pub velocity: bool,
    /// Glideslope facets, every node.
    pub glideslope: bool,
    /// Thrust lower bound, every interval.
    pub thrust_lower: bool,
    /// Thrust upper bound, every interval.
    pub thrust_upper: bool,
    /// Log-mass lower bound, every node.
    pub mass_lower: bool,
    /// Log-mass upper bound, every node.
    pub mass_upper: bool,
    /// Thrust pointing limit, every interval.
    pub pointing: bool,
    /// Dry-mass bound at touchdown.
    pub dry_mass: bool,
}

/// Most successive-convexification (lossless) rounds a solve gets: the full search's, and the
/// bound of `tpdg.reduced_lossless_rounds`; the rounds verify within two on every case
/// measured, so more only spends solves.
pub const LOSSLESS_MAX_ROUNDS: usize = 4;

/// The online T-PDG pipeline: reduced solve, guard, repair, tf schedule, refinement.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TpdgConfig {
    /// Repair rounds after the first reduced solve.
    pub max_repair_rounds: usize,
    /// Also keep this many neighbouring nodes of every predicted-tight entry (same family).
    pub dilate_nodes: usize,
    /// Normalised slack below `-guard_slack_tol` marks a dropped constraint as violated.
    pub guard_slack_tol: f64,
    /// A reduced solution that fails the checker only because the relaxation is not lossless
    /// at its tf (thrust below rho_min, nothing dropped violated) gets up to this many of the
    /// full search's successive-convexification rounds on the same reduced problem (0: none,
    /// the tf counts as failed).
    pub reduced_lossless_rounds: usize,
    /// Relative tf offsets tried, in order, when the reduced problem is infeasible.
    pub tf_schedule_rel: Vec<f64>,
    /// A first plan (initial mass the wet mass) stops trying final times once this many reduced
    /// problems, from the first, were all certified infeasible (0: tries every one): its target
    /// is then most likely out of reach, and the full search's verdict (and divert) follows at
    /// once. Re-plans try them all: near touchdown the first few fall below the shortest
    /// feasible final time.
    pub first_plan_max_infeasible_tfs: usize,
    /// Try the previous plan's time to go (a re-plan's `previous_plan`) as the first final time.
    pub use_previous_plan: bool,
    /// Relative offsets of the previous plan's time to go tried, in order, before the model's
    /// tf: near touchdown tf* sits at the shortest feasible tf, so a time to go a fraction short
    /// is infeasible and the next tries belong just above it, not at the model's tf.
    pub previous_plan_tf_rel: Vec<f64>,
    /// A previous plan's time to go below this, s, is tried at `near_touchdown_tf_rel` instead:
    /// so close to touchdown tf* is most often the feasible edge itself, and a first try a few
    /// per cent above the time to go lands on its feasible side.
    pub near_touchdown_s: f64,
    /// Relative offsets of a time to go below `near_touchdown_s`, tried in order.
    pub near_touchdown_tf_rel: Vec<f64>,
    /// A re-plan whose every final time tried (the longest included) found no answer is far off
    /// its plan, with tf* above them all: these offsets of the longest are tried, in order,
    /// before the full search.
    pub replan_expand_rel: Vec<f64>,
    /// Nodes of the coarse grid a short re-plan's first final time is checked on (0: off):
    /// where that grid is infeasible at the first final time, the pipeline steps up on it and
    /// tries the full grid first where it turned feasible (`solve/pipeline/coarse.rs`).
    pub coarse_edge_nodes: usize,
    /// Re-plans whose time to go is below this, s, get the coarse check.
    pub coarse_edge_below_s: f64,
    /// ... unless their previous plan is younger than this, s (its `elapsed_s`): a vehicle
    /// that flew its plan only that long is still near it, and a closed loop re-planning that
    /// often pays more coarse solves than the first tries the check wins (0: check every age).
    pub coarse_edge_min_elapsed_s: f64,
    /// The coarse grid is checked this fraction above the first final time: its feasible
    /// final times start above the full grid's, so just past its edge the full grid is most
    /// often feasible already.
    pub coarse_edge_margin_rel: f64,
    /// The coarse steps up, relative to the final time.
    pub coarse_edge_step_rel: f64,
    /// Most coarse steps up before the check gives up (the first candidate stays).
    pub coarse_edge_max_steps: usize,
    /// Halvings of the last coarse step once it turned feasible.
    pub coarse_edge_bisections: usize,
    /// Constraint families kept whole in every reduced problem, whatever the strategy says.
    pub keep: FamilySet,
    /// Families also kept whole for in-flight re-plans (initial mass below the wet mass), whose
    /// predicted tf is off by more and whose strategy at that tf is less certain
    /// (`examples/first_try.rs`).
    pub replan_keep: FamilySet,
    /// Re-plans whose time to go (the previous plan's, else the model's tf) is below this, s,
    /// also keep `short_replan_keep` whole: the shorter the time to go, the larger the tf error.
    pub short_replan_s: f64,
    /// Families kept whole for re-plans shorter than `short_replan_s`.
    pub short_replan_keep: FamilySet,
    /// Move tf toward the fuel optimum when the accepted answer's fuel slope says it pays
    /// (see `config/default.toml`).
    pub tf_correction: bool,
    /// Smallest predicted fuel saving, relative to the fuel, that triggers the correction.
    pub tf_correction_min_gain_rel: f64,
    /// Dimensionless curvature prior c of the fuel over tf: d2(fuel)/d(tf)2 ~ c fuel / tf^2.
    pub tf_curvature: f64,
    /// Reduced solves the correction may spend.
    pub tf_correction_max_solves: usize,
    /// Largest correction step, relative to tf ...
    pub tf_correction_max_step_rel: f64,
    /// ... or this many seconds, whichever is larger (short re-plans near touchdown).
    pub tf_correction_max_step_s: f64,
    /// Largest correction step below a re-plan's time to go once that verified (stepped to by a
    /// re-plan near touchdown tried above it first, or the first try itself), relative to tf:
    /// tf* is most often the feasible edge there, within about 1 % below.
    pub probe_step_rel: f64,
    /// Factor on that cap after each verified step below the time to go of a re-plan at least
    /// `short_replan_s` long (1: fixed steps): there tf* is no feasible edge, and a fuel curve
    /// still falling after a capped step lies several such steps further.
    pub probe_step_growth: f64,
    /// Where a correction step that would pass a failed time to go lands instead, as a fraction
    /// of the way from the verified point to it (0.5: bisection). A time to go found infeasible
    /// is most often a hair short of the feasible edge that tf* sits on.
    pub probe_floor_frac: f64,
    /// The smallest fuel saving, relative to the fuel, that a step toward a failed time to go
    /// must be able to bring (slope x distance), in place of `tf_correction_min_gain_rel`.
    pub probe_floor_min_gain_rel: f64,
    /// The two keys above apply to re-plans whose previous plan is younger than this, s
    /// (`elapsed_s`): an older plan's time to go may fall short of the edge by more.
    pub probe_floor_max_age_s: f64,
    /// A re-plan's correction steps keep a glideslope or speed entry of the first solve's keep
    /// mask only where it, or a neighbour within `dilate_nodes`, has a normalised slack of at
    /// most `follow_up_keep_slack` at the accepted answer, when that puts the steps in the
    /// condensed form and the first solve's mask did not (`false`: that mask throughout). A
    /// strategy that keeps more than eight such entries is solved in the sparse form, three
    /// times the condensed one's cost, and near touchdown most of them are slack.
    pub follow_up_keep: bool,
    /// The slack below which [`Self::follow_up_keep`] keeps an entry (normalised as
    /// `tightness.slack_tol`).
    pub follow_up_keep_slack: f64,
    /// Refine tf around the accepted one with a few reduced solves.
    pub refine: bool,
    /// Half-width of the refinement bracket, relative to tf.
    pub refine_width_rel: f64,
    /// Reduced solves the refinement may spend.
    pub refine_max_solves: usize,
    /// Clarabel's gap and feasibility tolerances for reduced solves. Looser than the full
    /// search's: a reduced answer is only a candidate (the guard re-checks it against the full
    /// problem), while the search compares fuels of nearby final times and needs them exact.
    pub reduced_tol: f64,
    /// Clarabel's Ruiz equilibration for reduced solves.
    pub reduced_equilibrate: bool,
    /// Reduced solves in the condensed formulation go to the structured interior-point method
    /// ([`crate::solve::ipm`]) first; its certified infeasibility is a verdict, and Clarabel
    /// solves what it neither converges on nor certifies.
    pub reduced_structured: bool,
    /// A reduced solve whose pattern this request solved earlier at a nearby final time starts
    /// the structured method from that solution ([`crate::solve::warm`]; Clarabel when it does
    /// not converge).
    pub reduced_warm_start: bool,
    /// The structured method's first almost-solved iterate of a reduced solve (residuals
    /// within 1e-7, fuel within a millionth of its dual bound) is the answer when it passes the
    /// full-problem checker, instead of iterating on to `reduced_tol`.
    pub reduced_accept_verified: bool,
    /// While a core is idle, the reduced solve a failure would call for next runs on it at once
    /// with the one it follows (`solve::pipeline::spec`): the same answers, sooner.
    pub speculate: bool,
}

impl Config {
    /// Solver settings of a reduced T-PDG solve: the `[solver]` section with the `[tpdg]`
    /// reduced-solve overrides.
    pub fn reduced_solver(&self) -> SolverConfig {
        SolverConfig {
            equilibrate: self.tpdg.reduced_equilibrate,
            structured: self.tpdg.reduced_structured,
            warm_start: self.tpdg.reduced_warm_start,
            accept_verified: self.tpdg.reduced_accept_verified,
            ..self.solver.with_tol(self.tpdg.reduced_tol)
        }
    }
}

impl TpdgConfig {
    /// Checks each key's rule, naming the key of the first that fails.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let t = self;
        if t.max_repair_rounds > 50 {
            return Err(ConfigError::Invalid {
                key: "tpdg.max_repair_rounds",
                rule: format!("must be <= 50 (got {})", t.max_repair_rounds),
            });
        }
        positive("tpdg.guard_slack_tol", t.guard_slack_tol)?;
        let most = LOSSLESS_MAX_ROUNDS;
        if t.reduced_lossless_rounds > most {
            return Err(ConfigError::Invalid {
                key: "tpdg.reduced_lossless_rounds",
                rule: format!("must be <= {most} (got {})", t.reduced_lossless_rounds),
            });
        }
        if let Some(bad) = t
            .tf_schedule_rel
            .iter()
            .find(|x| !(x.is_finite() && x.abs() < 1.0))
        {
            return Err(ConfigError::Invalid {
                key: "tpdg.tf_schedule_rel",
                rule: format!("entries must be finite and within (-1, 1) (got {bad})"),
            });
        }
        for (key, rels) in [
            ("tpdg.previous_plan_tf_rel", &t.previous_plan_tf_rel),
            ("tpdg.near_touchdown_tf_rel", &t.near_touchdown_tf_rel),
        ] {
            if let Some(bad) = rels
                .iter()
                .find(|x| !(x.is_finite() && **x > -1.0 && **x <= 1.0))
            {
                return Err(ConfigError::Invalid {
                    key,
                    rule: format!("entries must be finite and within (-1, 1] (got {bad})"),
                });
            }
        }
        if let Some(bad) = t
            .replan_expand_rel
            .iter()
            .find(|x| !(x.is_finite() && **x > 0.0 && **x <= 4.0))
        {
            return Err(ConfigError::Invalid {
                key: "tpdg.replan_expand_rel",
                rule: format!("entries must be finite and within (0, 4] (got {bad})"),
            });
        }
        for (key, v) in [
            ("tpdg.near_touchdown_s", t.near_touchdown_s),
            ("tpdg.short_replan_s", t.short_replan_s),
            ("tpdg.coarse_edge_below_s", t.coarse_edge_below_s),
            (
                "tpdg.coarse_edge_min_elapsed_s",
                t.coarse_edge_min_elapsed_s,
            ),
            ("tpdg.probe_floor_min_gain_rel", t.probe_floor_min_gain_rel),
            ("tpdg.probe_floor_max_age_s", t.probe_floor_max_age_s),
            ("tpdg.follow_up_keep_slack", t.follow_up_keep_slack),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ConfigError::Invalid {
                    key,
                    rule: format!("must be finite and >= 0 (got {v})"),
                });
            }
        }
        if !(t.refine_width_rel.is_finite() && t.refine_width_rel > 0.0 && t.refine_width_rel < 1.0)
        {
            return Err(ConfigError::Invalid {
                key: "tpdg.refine_width_rel",
                rule: format!("must be within (0, 1) (got {})", t.refine_width_rel),
            });
        }
        positive("tpdg.reduced_tol", t.reduced_tol)?;
        positive(
            "tpdg.tf_correction_min_gain_rel",
            t.tf_correction_min_gain_rel,
        )?;
        positive("tpdg.tf_curvature", t.tf_curvature)?;
        positive("tpdg.tf_correction_max_step_s", t.tf_correction_max_step_s)?;
        if !(t.tf_correction_max_step_rel.is_finite()
            && t.tf_correction_max_step_rel > 0.0
            && t.tf_correction_max_step_rel < 1.0)
        {
            return Err(ConfigError::Invalid {
                key: "tpdg.tf_correction_max_step_rel",
                rule: format!(
                    "must be within (0, 1) (got {})",
                    t.tf_correction_max_step_rel
                ),
            });
        }
        if t.coarse_edge_nodes != 0 && !(3..=1000).contains(&t.coarse_edge_nodes) {
            return Err(ConfigError::Invalid {
                key: "tpdg.coarse_edge_nodes",
                rule: format!(
                    "must be 0 (off) or within [3, 1000] (got {})",
                    t.coarse_edge_nodes
                ),
            });
        }
        if !(t.coarse_edge_margin_rel.is_finite() && (0.0..1.0).contains(&t.coarse_edge_margin_rel))
        {
            return Err(ConfigError::Invalid {
                key: "tpdg.coarse_edge_margin_rel",
                rule: format!("must be within [0, 1) (got {})", t.coarse_edge_margin_rel),
            });
        }
        if !(t.coarse_edge_step_rel.is_finite()
            && t.coarse_edge_step_rel > 0.0
            && t.coarse_edge_step_rel <= 1.0)
        {
            return Err(ConfigError::Invalid {
                key: "tpdg.coarse_edge_step_rel",
                rule: format!("must be within (0, 1] (got {})", t.coarse_edge_step_rel),
            });
        }
        if !(t.probe_step_rel.is_finite() && t.probe_step_rel > 0.0 && t.probe_step_rel < 1.0) {
            return Err(ConfigError::Invalid {
                key: "tpdg.probe_step_rel",
                rule: format!("must be within (0, 1) (got {})", t.probe_step_rel),
            });
        }
        if !(t.probe_step_growth.is_finite() && t.probe_step_growth >= 1.0) {
            return Err(ConfigError::Invalid {
                key: "tpdg.probe_step_growth",
                rule: format!("must be at least 1 (got {})", t.probe_step_growth),
            });
        }
        if !(t.probe_floor_frac.is_finite()
            && t.probe_floor_frac > 0.0
            && t.probe_floor_frac <= 0.5)
        {
            return Err(ConfigError::Invalid {
                key: "tpdg.probe_floor_frac",
                rule: format!("must be within (0, 0.5] (got {})", t.probe_floor_frac),
            });
        }
        if t.refine && t.refine_max_solves < 2 {
            return Err(ConfigError::Invalid {
                key: "tpdg.refine_max_solves",
                rule: "must be >= 2 when tpdg.refine is on".into(),
            });
        }
        Ok(())
    }
}
