//! Final-time steps after a reduced answer is accepted: the slope-driven correction toward the
//! fuel optimum (on by default) and the optional golden-section refinement. A child of the
//! pipeline because both drive its private run state (deadline, timings, the reduced solve
//! with its guard); kept apart because choosing a final time is its own concern, measured on
//! its own (`examples/tf_gap.rs`).

use std::time::Instant;

use super::{Reduced, Run, keep_configured_families, ms};
use crate::problem::assemble::Formulation;
use crate::problem::{Catalogue, Family, Problem};
use crate::solve::solution::Solution;

/// A bracket end replaced by a point whose slope is above this fraction of its own is on a
/// straight piece of the fuel curve (below it, the piece curves).
const STRAIGHT_SLOPE_RATIO: f64 = 0.9;

/// A bracket whose one end's slope is this many times steeper than the other's holds the
/// feasible edge's wall.
const STEEP_RATIO: f64 = 5.0;

/// Where a step inside a steep bracket goes, from the tangents' meeting point (0) to the cubic's
/// minimum (1). Of the 126 first brackets of `tf_gap -- 31337 300`, 49 are steep: the cubic's
/// minimum lies past tf* on 36 of them and the meeting point short of it on 47; 0.7 lies past it
/// on 18, at a mean error of 0.13 of the bracket (the cubic 0.13, the meeting point 0.30).
const STEEP_CUBIC_WEIGHT: f64 = 0.7;

/// How far past `tpdg.tf_correction_max_step_rel` growing steps may reach, as a multiple of that
/// cap: those below a long re-plan's verified time to go (`tpdg.probe_step_growth`) and those
/// the curvature asks to go further than the cap (doubled after each): they follow a fuel curve
/// whose slope the steps so far have measured.
const GROWN_CAP: f64 = 4.0;

/// A verified point of the fuel curve: tf, fuel, slope.
#[derive(Clone, Copy)]
struct Point {
    tf: f64,
    fuel: f64,
    slope: f64,
}

/// Where the cubic through `l` and `r` with their slopes has its minimum, and its value there
/// (Hermite interpolation; a slope below zero at `l` and above at `r` puts the minimum inside,
/// and `None` is the answer otherwise): Nocedal and Wright, Numerical Optimization, eq. 3.59.
fn hermite_min(l: Point, r: Point) -> Option<(f64, f64)> {
    let d1 = l.slope + r.slope - 3.0 * (l.fuel - r.fuel) / (l.tf - r.tf);
    let d2 = (d1 * d1 - l.slope * r.slope).sqrt();
    let x = r.tf - (r.tf - l.tf) * (r.slope + d2 - d1) / (r.slope - l.slope + 2.0 * d2);
    if !(x.is_finite() && x > l.tf && x < r.tf) {
        return None;
    }
    // The cubic's value there (Hermite basis on [l, r]).
    let (h, t) = (r.tf - l.tf, (x - l.tf) / (r.tf - l.tf));
    let (t2, t3) = (t * t, t * t * t);
    let value = (2.0 * t3 - 3.0 * t2 + 1.0) * l.fuel
        + (t3 - 2.0 * t2 + t) * h * l.slope
        + (3.0 * t2 - 2.0 * t3) * r.fuel
        + (t3 - t2) * h * r.slope;
    Some((x, value))
}

impl Run<'_> {
    /// The final-time correction: from the accepted solution's fuel slope g (duals, no solve),
    /// the saving a step would bring is about g^2 / (2 k) with the curvature prior
    /// k = `tf_curvature` fuel / tf^2; only while that exceeds `tf_correction_min_gain_rel` of
    /// the fuel, up to `tf_correction_max_solves` reduced solves: a Newton step tf - g / k, then
    /// secant steps with the curvature the last two slopes measure, each capped at
    /// max(`tf_correction_max_step_rel` tf, `tf_correction_max_step_s`), a cap that doubles (up
    /// to [`GROWN_CAP`] times) after each capped step that verified with the slope's sign
    /// unchanged (a first tf far off tf*). Once slopes of both
    /// signs have been seen, tf* is bracketed. Where the bracket end just replaced had about
    /// the new point's slope, that side is straight and tf* a kink (a thrust arc switching at a
    /// node: the slope jumps there instead of passing zero, which Newton and secant steps never
    /// find), and the next tf is where the two sides' tangents meet. Otherwise it is the
    /// minimum of the cubic through the ends with their slopes (moved toward the tangents'
    /// meeting point when one end is five times steeper, the feasible edge's wall): stepping to
    /// the meeting point crept up that wall, a few hundredths of a per cent of fuel a solve.
    /// It stops when the tangents' lower bound on the fuel leaves less than the minimum gain,
    /// or, once a side is seen to curve, when the cubic's minimum does. Violated dropped
    /// constraints are added and the same tf re-solved (up to `tpdg.max_repair_rounds` times a
    /// step; those re-solves are not steps); a tf where nothing verified was found
    /// (a failed candidate of the pipeline's, `failed`, or a failed step) is never reached
    /// again, the next step goes halfway toward it. `probe` (the previous plan's time to go, when a re-plan
    /// reported one) is the first step when the slope points toward it: a re-plan near
    /// touchdown is first tried a few per cent above its time to go (`tpdg.near_touchdown_tf_rel`),
    /// and the time to go is the best guess of the feasible edge below (when it fails, it is the
    /// floor the next steps bisect toward); once it verified (stepped to, or the accepted tf
    /// itself: a re-plan answered at its time to go), the steps below it are at most
    /// `tpdg.probe_step_rel` of tf (tf* is then most often a fraction of a per cent below, at
    /// the foot of the feasible edge's steep fuel wall, and a Newton step from the prior
    /// curvature lands past it and costs a bisection back: `examples/tf_gap.rs`, flight draws
    /// 11 and 43 of seed 31337). Below a point whose fuel falls as tf shortens, no final time
    /// under [`edge_bound`] (full thrust all the way against the tangent there) is feasible:
    /// that bound is a floor too, so a step past the edge on a straight fuel line goes halfway
    /// toward it instead, and the correction stops once the fuel the floor leaves is below the
    /// minimum gain (1.4 to 1.9 % fewer solves a flight answer, the same or a lower gap p99:
    /// BENCHMARKS.md, "A floor from full thrust and candidates between failed final times").
    /// On a re-plan `tpdg.short_replan_s` or longer, the cap below a verified probe grows by
    /// `tpdg.probe_step_growth` after each verified step (up to [`GROWN_CAP`] times the step
    /// cap): no feasible edge is near, and a time to go several per cent long (a plan flown
    /// after a divert) took every solve in fixed steps. A young plan's time to go
    /// (`tpdg.probe_floor_max_age_s`) that found no answer is the floor of the steps toward it
    /// at `tpdg.probe_floor_frac` of the way, with `tpdg.probe_floor_min_gain_rel` as their
    /// minimum gain: the edge is most often just above it.
    /// A re-plan's steps keep the glideslope and speed entries of `keep` near those that bind
    /// at the accepted answer ([`follow_up_keep`], `tpdg.follow_up_keep`) when that takes them
    /// from the sparse form to the condensed one. Keeps the best verified solution.
    ///
    /// Why: the first tf is off tf* by the model's (or the previous plan's) error; the fuel is
    /// flat near a smooth tf* (the loss is quadratic in the error), so most answers gain nothing
    /// and pay nothing (one assembly for the slope), and the few far enough off to matter get a
    /// few solves.
    pub(super) fn correct_tf(
        &mut self,
        mut best: Box<Solution>,
        keep: &[bool],
        failed: &[f64],
        mut probe: Option<f64>,
    ) -> Box<Solution> {
        let cfg = &self.problem.config.tpdg;
        let (lo, hi) = self.problem.tf_bounds();
        let t = Instant::now();
        let (repair_before, guard_before) = (self.timings.repair, self.timings.guard);
        let min_gain = cfg.tf_correction_min_gain_rel * best.fuel_kg;
        let probe_floor_gain = cfg.probe_floor_min_gain_rel * best.fuel_kg;
        let (mut tf_a, mut g_a) = (best.tf_s, best.fuel_slope_kg_per_s);
        let mut k = cfg.tf_curvature * best.fuel_kg / (tf_a * tf_a);
        let cap = (cfg.tf_correction_max_step_rel * best.tf_s).max(cfg.tf_correction_max_step_s);
        // The bracket the slopes show: the longest point with a negative slope (tf* lies above
        // it) and the shortest with a positive one (tf* lies below).
        let (mut left, mut right) = (None::<Point>, None::<Point>);
        let mut fuel_a = best.fuel_kg;
        // A step whose solution violates dropped constraints is repaired like the first solve
        // (they are added and the same tf re-solved); one that found no verified solution
        // (typically past the shortest feasible tf) becomes the floor or ceiling below.
        let mut keep = keep.to_vec();
        // Narrowed only for a re-plan, and only where that takes the steps from the sparse form
        // to the condensed one: elsewhere it saves little and risks repairs, and a first plan's
        // correction travels far enough (paper draw 113: 78 to 51 s) that entries slack at its
        // first answer bind on the way (three repairs on that draw, one more solve).
        if cfg.follow_up_keep
            && self.problem.is_replan()
            && Formulation::for_keep(self.problem.n, Some(&keep)) == Formulation::Sparse
        {
            let narrow = follow_up_keep(self.problem, &best, &keep, cfg.follow_up_keep_slack);
            if Formulation::for_keep(self.problem.n, Some(&narrow)) == Formulation::Condensed {
                keep = narrow;
            }
        }
        let mut retry: Option<f64> = None;
        // Steps taken (re-solves of a step with violated entries added are not steps), and the
        // re-solves of the current one (at most `tpdg.max_repair_rounds`).
        let (mut steps, mut step_repairs) = (0, 0);
        // The probe once it verified (the steps below it are capped by `tpdg.probe_step_rel`):
        // the accepted tf itself when that is the probe (a re-plan answered at its time to go),
        // else once stepped to.
        let mut probed: Option<f64> = probe.filter(|&p| (p - tf_a).abs() <= 1e-9 * tf_a);
        // The cap below a verified probe, relative to tf: it grows by `tpdg.probe_step_growth`
        // after each verified step below the probe of a re-plan `tpdg.short_replan_s` or longer.
        let mut probe_cap_rel = cfg.probe_step_rel;
        let grow = best.tf_s >= cfg.short_replan_s;
        // The cap of a step the curvature would take further (its Newton or secant step is
        // longer than the cap), as a multiple of `cap`: doubled after each such step that
        // verified with the slope's sign unchanged, up to [`GROWN_CAP`]. A first tf far off tf*
        // (paper draw 113 of seed 20261213: the model's tf 55 % long) took every correction
        // solve in 3 % steps and stopped 27 % long, 7.4 % over the optimum's fuel.
        let mut free_growth = 1.0_f64;
        let mut free_capped = false;
        // The time to go when it was found infeasible (a failed candidate of the pipeline's, or
        // the probe step below): while it is the floor, a step toward it goes
        // `tpdg.probe_floor_frac` of the way (the feasible edge is most often just above it).
        let same = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(1.0);
        // Only for a young plan: an older one's time to go may be short of the edge by more.
        let young = self
            .problem
            .plan_age_s
            .is_some_and(|age| age < cfg.probe_floor_max_age_s);
        let mut failed_probe: Option<f64> =
            probe.filter(|&p| young && p < tf_a && failed.iter().any(|&f| same(f, p)));
        // The nearest final times on either side where no verified answer was found (the
        // pipeline's failed candidates, then this loop's): a step never reaches one, it goes
        // halfway instead (bisection toward the shortest feasible tf, where tf* of a re-plan
        // near touchdown sits). The floor also rises to each point's `edge_bound`.
        let mut floor = failed
            .iter()
            .copied()
            .filter(|&f| f < tf_a)
            .reduce(f64::max);
        // Fuel flow at full thrust (kg/s): no landing burns more, which puts a floor under the
        // feasible final times below a point whose fuel falls as tf shortens (`edge_bound`).
        let burn = self.problem.alpha * self.problem.rho_max;
        let mut ceil = failed
            .iter()
            .copied()
            .filter(|&f| f > tf_a)
            .reduce(f64::min);
        loop {
            if retry.is_none() {
                if steps == cfg.tf_correction_max_solves {
                    break;
                }
                (steps, step_repairs) = (steps + 1, 0);
            }
            let Some(g) = g_a else { break };
            if let Some(lb) = edge_bound(burn, tf_a, fuel_a, g) {
                floor = Some(floor.map_or(lb, |f| f.max(lb)));
            }
            let here = Point {
                tf: tf_a,
                fuel: fuel_a,
                slope: g,
            };
            // This point's side of the bracket, and whether it is nearer tf* than that side's end.
            let end = if g < 0.0 { &mut left } else { &mut right };
            let nearer = |e: &Point| if g < 0.0 { tf_a > e.tf } else { tf_a < e.tf };
            // Whether the end this point replaces had about its slope (`Some(true)`: that side is
            // a straight piece, so tf* is a kink where the tangents meet, not a smooth minimum);
            // `None` when the side had no end yet.
            let side_straight = end
                .filter(nearer)
                .map(|e| g / e.slope > STRAIGHT_SLOPE_RATIO);
            if end.is_none_or(|e| nearer(&e)) {
                *end = Some(here);
            }
            if self.expired() {
                break;
            }
            // The floor when it is the failed young time to go (`tpdg.probe_floor_frac`).
            let probe_floor = floor.filter(|&f| failed_probe.is_some_and(|p| same(p, f)));
            let probe_here = probe
                .take()
                .filter(|&p| g > 0.0 && p < tf_a && floor.is_none_or(|f| p > f))
                .filter(|&p| g * (tf_a - p) > min_gain);
            if probe_here.is_some() {
                probed = probe_here;
            }
            let tf = if let Some(tf) = retry.take() {
                tf
            } else if let Some(p) = probe_here {
                p
            } else if let (Some(l), Some(r)) = (left, right) {
                // Where the tangents meet, and the fuel they bound there from below.
                let meet =
                    (r.fuel - l.fuel + l.slope * l.tf - r.slope * r.tf) / (l.slope - r.slope);
                let bound = l.fuel + l.slope * (meet - l.tf);
                if !(meet.is_finite() && best.fuel_kg - bound > min_gain) {
                    break;
                }
                // The cubic through the two ends with their slopes: where a smooth curve has its
                // minimum, and how much fuel it leaves there (the tangents' bound is loose on the
                // steep convex wall at the feasible edge, and stepping to where they meet creeps
                // up it).
                // A straight side: tf* is a kink, where the tangents meet (no cubic).
                let cubic = if side_straight == Some(true) {
                    None
                } else {
                    hermite_min(l, r)
                };
                if side_straight == Some(false)
                    && cubic.is_some_and(|(_, v)| best.fuel_kg - v <= min_gain)
                {
                    break;
                }
                let margin = 0.02 * (r.tf - l.tf);
                let next = match cubic {
                    // One side much steeper than the other (the feasible edge's wall): the
                    // cubic lands past the foot of the wall more often than not, the tangents
                    // short of it; a point between, nearer the cubic's.
                    Some((x, _))
                        if -l.slope > STEEP_RATIO * r.slope || r.slope > -STEEP_RATIO * l.slope =>
                    {
                        meet + STEEP_CUBIC_WEIGHT * (x - meet)
                    }
                    Some((x, _)) => x,
                    None => meet,
                };
                next.clamp(l.tf + margin, r.tf - margin)
            } else if let Some(f) = probe_floor.filter(|_| g > 0.0) {
                // Toward a failed time to go, whatever the curvature prior says: the fuel falls
                // straight to the feasible edge near touchdown, and the edge is most often just
                // above the time to go (the floor rule below places the step).
                f
            } else {
                if g * g / (2.0 * k) <= min_gain {
                    break;
                }
                // At or below a time to go that verified, the feasible edge (tf*) is close:
                // small steps.
                let step_cap = match probed {
                    Some(p) if tf_a <= p => {
                        (probe_cap_rel * tf_a).min(if grow { GROWN_CAP * cap } else { cap })
                    }
                    _ => {
                        free_capped = (g / k).abs() > free_growth * cap;
                        free_growth * cap
                    }
                };
                tf_a - (g / k).clamp(-step_cap, step_cap)
            };
            let mut tf = tf.clamp(lo, hi);
            // Toward a failed tf, the fuel can fall by at most slope x distance (convexity).
            if let Some(f) = floor.filter(|&f| tf <= f) {
                let (gain, frac) = if probe_floor == Some(f) {
                    (probe_floor_gain, cfg.probe_floor_frac)
                } else {
                    (min_gain, 0.5)
                };
                if g * (tf_a - f) <= gain {
                    break;
                }
                tf = f + frac * (tf_a - f);
            }
            if let Some(c) = ceil.filter(|&c| tf >= c) {
                if -g * (c - tf_a) <= min_gain {
                    break;
                }
                tf = 0.5 * (c + tf_a);
            }
            if (tf - tf_a).abs() < 1e-9 * tf_a {
                break;
            }
            // The step a failure here calls for next, started ahead on an idle core (`spec`):
            // halfway back toward tf_a (`tpdg.probe_floor_frac` of the way from a failed young
            // time to go), as the floor and ceiling rules above place it.
            let frac = if young && probed.is_some_and(|p| same(p, tf)) {
                cfg.probe_floor_frac
            } else {
                0.5
            };
            let next = if tf < tf_a {
                tf + frac * (tf_a - tf)
            } else {
                0.5 * (tf + tf_a)
            };
            self.speculate(next, &keep, true, tf);
            let sol = match self.step(tf, &keep) {
                Reduced::Passed(sol) | Reduced::MadeLossless(sol) => sol,
                Reduced::Violated(v) if !v.is_empty() && step_repairs < cfg.max_repair_rounds => {
                    step_repairs += 1;
                    for i in v {
                        keep[i] = true;
                    }
                    retry = Some(tf);
                    continue;
                }
                _ => {
                    // Past the feasible edge, most often: no more grown steps.
                    (free_growth, free_capped) = (1.0, false);
                    if young && probed.is_some_and(|p| same(p, tf)) {
                        failed_probe = Some(tf);
                    }
                    if tf < tf_a {
                        floor = Some(floor.map_or(tf, |f| f.max(tf)));
                    } else {
                        ceil = Some(ceil.map_or(tf, |c| c.min(tf)));
                    }
                    continue;
                }
            };
            // The curvature the two slopes measure, when it is a convex one.
            if let Some(g_new) = sol.fuel_slope_kg_per_s {
                let measured = (g_new - g) / (tf - tf_a);
                if measured.is_finite() && measured > 0.0 {
                    k = measured;
                }
            }
            if grow && probed.is_some_and(|p| tf < tf_a && tf_a <= p) {
                probe_cap_rel *= cfg.probe_step_growth;
            }
            let same_sign = sol.fuel_slope_kg_per_s.is_some_and(|g_new| g_new * g > 0.0);
            free_growth = if std::mem::take(&mut free_capped) && same_sign {
                (2.0 * free_growth).min(GROWN_CAP)
            } else {
                1.0
            };
            (tf_a, g_a, fuel_a) = (sol.tf_s, sol.fuel_slope_kg_per_s, sol.fuel_kg);
            if sol.fuel_kg < best.fuel_kg {
                best = sol;
            }
        }
        // Correction solves and their guards are accounted as refine only.
        self.timings.repair = repair_before;
        self.timings.guard = guard_before;
        self.timings.refine += ms(t);
        best
    }

    /// Golden-section refinement of tf around `sol` with reduced solves; keeps the best
    /// verified solution.
    pub(super) fn refine(&mut self, mut best: Box<Solution>, keep: &[bool]) -> Box<Solution> {
        const INV_PHI: f64 = 0.618_033_988_749_894_8;
        let cfg = &self.problem.config.tpdg;
        let (lo, hi) = self.problem.tf_bounds();
        let tf0 = best.tf_s;
        let (mut a, mut b) = (
            (tf0 * (1.0 - cfg.refine_width_rel)).max(lo),
            (tf0 * (1.0 + cfg.refine_width_rel)).min(hi),
        );
        let budget = cfg.refine_max_solves;
        let t = Instant::now();
        let eval = |run: &mut Self, tf: f64, best: &mut Box<Solution>| -> f64 {
            match run.reduced(tf, keep, false) {
                Reduced::Passed(sol) | Reduced::MadeLossless(sol) => {
                    let f = sol.fuel_kg;
                    if f < best.fuel_kg {
                        *best = sol;
                    }
                    f
                }
                _ => f64::INFINITY,
            }
        };
        let (repair_before, guard_before) = (self.timings.repair, self.timings.guard);
        let mut c = b - INV_PHI * (b - a);
        let mut d = a + INV_PHI * (b - a);
        let mut fc = eval(self, c, &mut best);
        let mut fd = eval(self, d, &mut best);
        let mut used = 2;
        while used < budget && !self.expired() {
            if fc < fd {
                b = d;
                (d, fd) = (c, fc);
                c = b - INV_PHI * (b - a);
                fc = eval(self, c, &mut best);
            } else {
                a = c;
                (c, fc) = (d, fd);
                d = a + INV_PHI * (b - a);
                fd = eval(self, d, &mut best);
            }
            used += 1;
        }
        // Refinement solves and their guards are accounted as refine only.
        self.timings.repair = repair_before;
        self.timings.guard = guard_before;
        self.timings.refine += ms(t);
        best
    }
}

/// `keep` without the glideslope and speed entries that are slack at `sol`: an entry stays only
/// when it, or a neighbour of its family within `tpdg.dilate_nodes` nodes, has a normalised
/// slack of at most `slack_max` there. Families the configuration keeps whole stay whole, and
/// nothing is added (a step's violated entries are, by its repair).
///
/// Why: the correction's steps move tf by a few per cent at most, so the state constraints that
/// bind at the last verified point are the ones that can bind at the next; the strategy's mask
/// was the model's guess before any solve, and near touchdown it keeps 20 to 30 glideslope
/// entries of which two bind, which puts every step in the sparse form (three times the
/// condensed one's cost: [`crate::problem::assemble::CONDENSE_MAX_STATE_ENTRIES`]).
pub(super) fn follow_up_keep(
    problem: &Problem,
    sol: &Solution,
    keep: &[bool],
    slack_max: f64,
) -> Vec<bool> {
    let cat = Catalogue::new(problem.n);
    let mut whole = vec![false; keep.len()];
    keep_configured_families(problem, &cat, sol.tf_s, &mut whole);
    let dilate = problem.config.tpdg.dilate_nodes;
    let mut out = keep.to_vec();
    for family in [Family::Glideslope, Family::Velocity] {
        let (off, count) = (cat.offset(family), family.count(cat.nodes()));
        for k in (0..count).filter(|&k| keep[off + k] && !whole[off + k]) {
            let nodes = k.saturating_sub(dilate)..(k + dilate + 1).min(count);
            out[off + k] = nodes.into_iter().any(|j| sol.slacks[off + j] <= slack_max);
        }
    }
    out
}

/// The shortest final time that can be feasible, given a verified point `(tf, fuel)` whose
/// fuel slope `g` is positive (fuel falls as the final time shortens): no landing burns more
/// than full thrust all the way (`burn` kg/s, so `fuel(t) <= burn t`), and the fuel curve,
/// convex, lies above its tangent there (`fuel(t) >= fuel + g (t - tf)`). Below where the two
/// lines cross no final time is feasible. `None` when the slope is not positive or not below
/// `burn`.
fn edge_bound(burn: f64, tf: f64, fuel: f64, g: f64) -> Option<f64> {
    (g > 0.0 && g < burn).then(|| tf - (burn * tf - fuel).max(0.0) / (burn - g))
}

#[cfg(test)]
mod tests {
    use super::{Point, edge_bound, follow_up_keep, hermite_min};
    use crate::Config;
    use crate::problem::{Catalogue, Family, Problem, Theta};
    use crate::solve::search::solve_free_tf;
    use crate::solve::{SearchOutcome, Solution};

    /// The nominal first plan's optimum.
    fn nominal_optimum() -> (Problem, Solution) {
        let cfg = Config::default();
        let theta = Theta::nominal().validate(&cfg.limits).expect("nominal");
        let p = Problem::new(&cfg, &theta);
        let SearchOutcome::Optimal { solution, .. } = solve_free_tf(&p, None).outcome else {
            panic!("nominal is feasible");
        };
        (p, *solution)
    }

    /// From a mask that keeps every entry, the follow-up mask keeps exactly the glideslope and
    /// speed entries within `dilate_nodes` of one whose slack is at most the threshold, every
    /// other family's entries as they were, and a family the configuration keeps whole whole.
    #[test]
    fn the_follow_up_mask_keeps_the_state_entries_near_binding_ones() {
        let (mut p, sol) = nominal_optimum();
        let cat = Catalogue::new(p.n);
        let all = vec![true; cat.len()];
        let (slack_max, dilate) = (1e-4, p.config.tpdg.dilate_nodes);
        let kept = follow_up_keep(&p, &sol, &all, slack_max);
        let mut dropped = 0;
        for family in Family::ORDER {
            let (off, count) = (cat.offset(family), family.count(cat.nodes()));
            for k in 0..count {
                let i = off + k;
                let expected = !matches!(family, Family::Glideslope | Family::Velocity)
                    || (k.saturating_sub(dilate)..(k + dilate + 1).min(count))
                        .any(|j| sol.slacks[off + j] <= slack_max);
                assert_eq!(
                    kept[i], expected,
                    "{family:?} node {k}, slack {}",
                    sol.slacks[i]
                );
                dropped += usize::from(!kept[i]);
            }
        }
        // The nominal optimum keeps off its glideslope and speed limit at most nodes.
        assert!(dropped > 50, "{dropped} entries dropped");
        // Nothing is added to a mask that dropped an entry.
        let none = vec![false; cat.len()];
        assert_eq!(follow_up_keep(&p, &sol, &none, 1.0), none);
        // A family configured whole stays whole.
        p.config.tpdg.keep.glideslope = true;
        let kept = follow_up_keep(&p, &sol, &all, slack_max);
        assert!(cat.family_entries(Family::Glideslope).all(|(i, _)| kept[i]));
        assert!(cat.family_entries(Family::Velocity).any(|(i, _)| !kept[i]));
    }

    /// The cubic through two points with their slopes is exact on a cubic: its minimum and
    /// value are the curve's (f(t) = (t - 1)^2 (t + 2) on [0, 2], minimum f(1) = 0), up to
    /// rounding.
    #[test]
    fn the_hermite_step_finds_a_cubics_minimum() {
        let f = |t: f64| (t - 1.0).powi(2) * (t + 2.0);
        let g = |t: f64| 2.0 * (t - 1.0) * (t + 2.0) + (t - 1.0).powi(2);
        let at = |t: f64| Point {
            tf: t,
            fuel: f(t),
            slope: g(t),
        };
        let (x, v) = hermite_min(at(0.0), at(2.0)).expect("a minimum inside");
        assert!((x - 1.0).abs() < 1e-12, "{x}");
        assert!(v.abs() < 1e-12, "{v}");
        // Off-centre ends: the same minimum.
        let (x, _) = hermite_min(at(0.5), at(1.3)).expect("a minimum inside");
        assert!((x - 1.0).abs() < 1e-12, "{x}");
        // Slopes that do not bracket a minimum give none.
        assert!(hermite_min(at(1.2), at(2.0)).is_none());
    }

    /// The edge bound on a convex fuel curve that is straight (slope g) down to a feasible edge
    /// at 10 s, where the landing burns `residual` kg less than full thrust all the way: exact
    /// when nothing is left unburnt there, below the edge otherwise, and none without a
    /// positive slope under the full-thrust flow.
    #[test]
    fn the_edge_bound_never_lies_above_the_shortest_feasible_final_time() {
        let (burn, g, edge) = (6.7434, 1.9, 10.0);
        for residual in [0.0, 0.05, 0.5] {
            let fuel = |t: f64| burn * edge - residual + g * (t - edge);
            for tf in [10.01, 10.5, 12.0] {
                let lb = edge_bound(burn, tf, fuel(tf), g).expect("a positive slope");
                assert!(lb <= edge + 1e-12, "residual {residual}, tf {tf}: {lb}");
                let expected = edge - residual / (burn - g);
                assert!((lb - expected).abs() < 1e-9, "{lb} vs {expected}");
            }
        }
        assert!(edge_bound(burn, 11.0, 60.0, -0.5).is_none());
        assert!(edge_bound(burn, 11.0, 60.0, burn).is_none());
    }
}
