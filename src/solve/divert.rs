//! Divert guidance: when no final time reaches the target, the closest safe landing.
//!
//! Blackmore, Acikmese and Scharf (JGCD 2010) split minimum-landing-error guidance in two convex
//! problems per final time: (1) the landing point L free on the ground plane, the glideslope's
//! apex at L, minimising |L - target|; (2) minimum fuel with |L - target| no larger than the
//! landing error found. Both keep every constraint of the landing problem, so (2)'s trajectory
//! is checked by the same full-problem checker, with L as the target.
//!
//! **One search for the verdict and the divert.** A miss probe (problem (1) at one tf) is also
//! the feasibility verdict at that tf: a landing error of zero means the target is reachable
//! there, a positive one certifies it is not, and an infeasible (1) means no safe landing at
//! all at that tf. So after the full search's two golden-section fuel probes fail (or at once,
//! when the start is outside the target's glideslope, or for a caller that asks with
//! `ScanStart::LandingGrid`: the T-PDG fallback after its reduced problems were certified
//! infeasible), the scan probes (1) instead of the fuel problem: on the dyadic grid of
//! [tf_min, tf_max] to its fourth level (15 probes, the landing error is not unimodal in tf;
//! deeper while no tf has a landing; none beyond a no-landing probe outside every landing
//! found, as the final times with a landing form one interval), then Brent's minimisation of
//! the landing error from the grid's best local minima, each in the bracket of its grid
//! neighbours, to `divert.tf_tol_s`, all in lockstep (the last one left two points a round).
//! A closest landing under 400 m held off by an interior glideslope node gets the kink search
//! instead ([`super::divert_kinks`]): its landing error has sharp dips where the glideslope's
//! binding set changes, which Brent does not find; then Brent from one smooth basin at most.
//! Before either, each end of the landing window gets one probe where a free node's slack line
//! reaches zero there, the one place neither looks (a target reachable only there is found).
//! With `divert.parallel_probes` each grid
//! level, each lockstep round, each round of kink probes, the landing areas' first fuel solves
//! and each two-point round of the fuel minimisation are solved at once (the probes and the
//! answer do not change, only the time).
//!
//! The landing error guides the scan toward a feasible window, where a dyadic fuel scan would
//! only sample; a zero anywhere sends the search back to the fuel problem at that tf (the
//! ordinary answer). The scan is the same with `on_infeasible = report` (the verdict alone):
//! its probes are the verdict there too, and only the fuel solves toward the closest landing
//! below are skipped.
//! Otherwise (2) is minimised over tf by Brent (two points a round: its proposal and the one it
//! would make next were that one infeasible) over the window of probes within its radius
//! d* + `divert.miss_tol_m` + `divert.miss_tol_rel` d* (at exactly d* the closest point is
//! reachable at a single tf only, so the fuel minimisation needs that slack). Where the start
//! alone proves there is no safe landing ([`no_landing_certificate`]) nothing is solved: on
//! the paper's sampler that is most unreachable draws, which otherwise cost 24 infeasible
//! probes each.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::check::CheckReport;
use super::fixed::{build_solution, extract, run_clarabel};
use super::solution::{Solution, Trajectory};
use super::strategy::keep_mask_of;
use crate::problem::assemble::{Landing, assemble_landing, assemble_landing_kept};
use crate::problem::{Family, Problem};

/// A landing error at or below this, m, counts as reaching the target (the checker accepts
/// 1e-3 m on the terminal position). At `divert.solver_tol` = 1e-6 a reachable target's
/// closest landing came out at most 2.9e-5 m from it (105 solves at, and 1 s either side of,
/// tf* of the nominal theta and 39 paper draws; under 1e-6 m at 1e-9).
pub const REACHED_M: f64 = 1e-3;

/// The closest safe landing when the target cannot be reached: a verified trajectory to it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Divert {
    /// Where the trajectory lands, m (landing frame, on the ground plane z = 0).
    pub landing_m: [f64; 3],
    /// Distance of the landing point to the target, m.
    pub miss_m: f64,
    /// The smallest landing error the search found, m (`miss_m` is within
    /// `divert.miss_tol_m` + `divert.miss_tol_rel` of it); where no trajectory that close
    /// passed the checker, the smallest whose own trajectory did.
    pub min_miss_m: f64,
    /// Final time, s.
    pub tf_s: f64,
    /// Propellant used, kg.
    pub fuel_kg: f64,
    /// Mass at touchdown, kg.
    pub final_mass_kg: f64,
    /// The trajectory (left out of the answer when the request leaves trajectories out).
    pub trajectory: Trajectory,
    /// Full-problem check with the landing point as the target (glideslope apex included).
    pub guard: CheckReport,
}

impl Divert {
    pub(super) fn new(
        sol: &Solution,
        landing: Vector3<f64>,
        min_miss_m: f64,
        target: Vector3<f64>,
    ) -> Self {
        Divert {
            landing_m: [landing.x, landing.y, landing.z],
            miss_m: (landing - target).norm(),
            min_miss_m,
            tf_s: sol.tf_s,
            fuel_kg: sol.fuel_kg,
            final_mass_kg: sol.final_mass_kg,
            trajectory: sol.trajectory.clone(),
            guard: sol.guard.clone(),
        }
    }
}

/// A landing found by a probe: the landing point, its error, and the trajectory checked with
/// that point as the target.
#[derive(Debug, Clone)]
pub(super) struct Landed {
    pub(super) tf: f64,
    pub(super) miss_m: f64,
    pub(super) landing: Vector3<f64>,
    pub(super) solution: Box<Solution>,
}

/// What the divert phases have found so far (part of the search state).
#[derive(Debug, Default)]
pub(super) struct DivertState {
    /// A final time at which a miss probe found the target reachable and the fuel problem
    /// there was feasible: the ordinary search takes over from it.
    pub(super) reachable_at: Option<f64>,
    /// Final time and landing error (+infinity: none) of every miss probe.
    pub(super) misses: Vec<(f64, f64)>,
    /// Final times whose miss probe certified that no safe landing exists there (not those
    /// that failed numerically).
    pub(super) no_landing_at: Vec<f64>,
    /// The smallest landing error so far.
    pub(super) closest: Option<Landed>,
    /// The smallest landing error so far whose own trajectory passed the full-problem checker:
    /// the divert when no trajectory within the divert's radius of [`Self::closest`] verifies
    /// (the relaxation is not lossless at some V bottoms of the landing error: draw 103 of the
    /// box distribution, seed 20261214, until the kink search's valley probes found a closer
    /// bottom whose radius holds a verified trajectory).
    pub(super) closest_verified: Option<Landed>,
    /// The least-fuel verified trajectory of the fuel minimisation (problem (2)).
    pub(super) cheapest: Option<Landed>,
    /// Miss probes that failed numerically (those that found no safe landing are
    /// [`Self::no_landing_at`]).
    pub(super) failed: usize,
    /// The glideslope contacts of the closest-landing probes that found one (for the kink
    /// search, [`super::divert_kinks`]).
    pub(super) contacts: Vec<super::divert_kinks::Contact>,
    /// The keep masks ([`landing_keep`]) of the landing solves so far, with their final times:
    /// a landing problem near one of them is solved as the relaxation with the nearest one's.
    pub(super) masks: Vec<(f64, Vec<bool>)>,
    /// The landing-error grid ran to its end (not cut by the deadline or `search.max_solves`):
    /// only then does a positive landing error everywhere certify the target unreachable.
    pub(super) grid_done: bool,
}

/// A landing point and the solution that lands there (checked with it as the target).
pub type LandingAt = (Vector3<f64>, Box<Solution>);

/// Solves `problem` at `tf` with a free landing point, and rebuilds the solution with that
/// point as the target (so the checker judges it against it). None: no landing (certified),
/// Err: the solver failed. Public for the examples that plot the landing error against tf.
pub fn solve_landing(
    problem: &Problem,
    tf: f64,
    landing: Landing,
    limit: f64,
) -> Result<Option<LandingAt>, String> {
    if !landing_tf_in_range(problem, tf) {
        return Ok(None);
    }
    let start = std::time::Instant::now();
    let socp = assemble_landing(problem, tf, landing);
    // The closest landing in full at `divert.solver_tol`; the fuel to a landing area, whose
    // trajectory is the answer, at the `[solver]` tolerances.
    let sc = match landing {
        Landing::Nearest => problem.config.divert_solver(),
        _ => problem.config.divert_fuel_solver(),
    };
    solve_landing_socp(problem, &socp, landing, &sc, limit, start)
}

/// Which entries a landing solve at a final time near `near`'s keeps, for
/// [`solve_landing_kept`]: every control constraint (thrust, pointing, mass), and of the state
/// constraints (glideslope, speed) `near`'s tight entries, each widened to `dilate` neighbouring
/// nodes ([`keep_mask_of`], the T-PDG pipeline's rule), so that few dense rows make it condensed.
///
/// Why the controls whole: `near` is often a closest-landing solve, whose optimum is a whole
/// face (any thrust profile that lands there): the interior-point method returns its centre,
/// where many control constraints are slack that bind once fuel is minimised.
/// `BASE=own MASK=tight cargo run --release --example landing_reduced -- 20261222 150` (84
/// problems of each kind near a divert's tf, each masked by its own kind's solve at the
/// divert's tf): with `near`'s tight set alone 9 closest landings and 60 least-fuel problems
/// verify at once, with the controls whole (`BASE=own`) 64 and 77.
pub fn landing_keep(problem: &Problem, near: &Solution, dilate: usize) -> Vec<bool> {
    let cat = problem.catalogue();
    let tol = landing_slack_tol(problem);
    let tight: Vec<bool> = near.slacks.iter().map(|&s| s <= tol).collect();
    let mut keep = keep_mask_of(&cat, &tight, dilate);
    for (i, e) in cat.entries().enumerate() {
        if !matches!(e.family, Family::Glideslope | Family::Velocity) {
            keep[i] = true;
        }
    }
    keep
}

/// [`solve_landing`] on the relaxation that keeps only the entries `keep` flags (typically a
/// nearby final time's tight set, [`landing_keep`]), in the condensed formulation when few
/// state constraints are kept: about half the time of the full problem.
///
/// Sound either way, as the pipeline's reduced solves are: a relaxation without a landing
/// certifies that the full problem has none at `tf`; a relaxed optimum whose dropped entries
/// hold (normalised slacks above `-tpdg.guard_slack_tol`) and whose trajectory passes the
/// full-problem checker is feasible for the full problem, so it is its optimum. Anything else
/// (a dropped entry violated, the checker failing, no verdict) solves the full problem: the
/// second element counts the solves (1 or 2).
pub fn solve_landing_kept(
    problem: &Problem,
    tf: f64,
    landing: Landing,
    limit: f64,
    keep: &[bool],
) -> (Result<Option<LandingAt>, String>, usize) {
    if !landing_tf_in_range(problem, tf) {
        return (Ok(None), 0);
    }
    let start = std::time::Instant::now();
    let socp = assemble_landing_kept(problem, tf, landing, keep);
    let tol = problem.config.tpdg.guard_slack_tol;
    match solve_landing_socp(
        problem,
        &socp,
        landing,
        &problem.config.divert_fuel_solver(),
        limit,
        start,
    ) {
        Ok(None) => return (Ok(None), 1),
        Ok(Some((point, sol)))
            if sol.guard.passed && sol.violated_dropped(keep, tol).is_empty() =>
        {
            return (Ok(Some((point, sol))), 1);
        }
        _ => {}
    }
    let left = limit - start.elapsed().as_secs_f64();
    (solve_landing(problem, tf, landing, left.max(1e-3)), 2)
}

/// The normalised slack within which a landing solve's constraint counts as tight for the keep
/// masks ([`landing_keep`]): `tightness.slack_tol`, but at least 10 `divert.solver_tol`, the
/// tolerance of the closest-landing solves in full, because an interior-point answer to that
/// tolerance sits about that far inside the constraints that bind.
pub(super) fn landing_slack_tol(problem: &Problem) -> f64 {
    let c = &problem.config;
    c.tightness.slack_tol.max(10.0 * c.divert.solver_tol)
}

/// A final time a landing problem is posed at: finite, positive, at most tf_max (beyond it the
/// propellant runs out at minimum throttle, so there is no landing).
fn landing_tf_in_range(problem: &Problem, tf: f64) -> bool {
    tf.is_finite() && tf > 0.0 && tf <= problem.tf_bounds().1
}

/// Solves an assembled landing problem with the solver settings `sc`: [`solve_landing`] after
/// the assembly.
fn solve_landing_socp(
    problem: &Problem,
    socp: &crate::problem::Socp,
    landing: Landing,
    sc: &crate::config::SolverConfig,
    limit: f64,
    start: std::time::Instant,
) -> Result<Option<LandingAt>, String> {
    let raw = match run_clarabel(socp, sc, limit) {
        Ok(raw) => raw,
        Err(super::fixed::FixedOutcome::Infeasible { .. }) => return Ok(None),
        Err(super::fixed::FixedOutcome::Failed { reason }) => return Err(reason),
        Err(super::fixed::FixedOutcome::Optimal(_)) => unreachable!("run_clarabel never"),
    };
    let cols = socp.landing_cols(landing);
    let r_s = socp.layout.r_s;
    let point = Vector3::new(
        raw.x[cols.start] * r_s,
        raw.x[cols.start + 1] * r_s,
        problem.target.z,
    );
    let mut at = problem.clone();
    at.target = point;
    let mut sol = build_solution(&at, &extract(socp, &raw.x), raw.status);
    sol.iterations = raw.iterations;
    sol.solve_time_ms = start.elapsed().as_secs_f64() * 1e3;
    Ok(Some((point, Box::new(sol))))
}

/// A proof, from the initial state alone, that no safe landing exists anywhere (so neither the
/// target nor a divert is reachable): the words of the reason, or None.
///
/// Two certificates, each a constraint every landing problem shares whatever its landing point:
/// - the speed limit at node 0: |v0| above `v_max` (by more than the checker's tolerance);
/// - falling too fast to stop above the ground ([`stopping_bound`]): the altitude no trajectory
///   can rise above is below the ground on an interval longer than the longest node spacing
///   tf_max / (N - 1), so a node falls inside it and breaks the glideslope (z_k >= 0 at every
///   node, whatever the apex), or below it from some time to tf_max (no final time in range
///   lands).
///
/// Why: most of the sampler's unreachable draws have no safe landing, and without a
/// certificate the search proves it with a grid of landing-error probes that find no landing.
pub fn no_landing_certificate(problem: &Problem) -> Option<String> {
    let v0 = Vector3::from(problem.theta.v0);
    let tol = &problem.config.checker;
    if v0.norm() - problem.v_max > tol.velocity_mps {
        return Some(format!(
            "no safe landing: the initial speed {:.2} m/s exceeds the speed limit {:.2} m/s",
            v0.norm(),
            problem.v_max
        ));
    }
    let (_, tf_max) = problem.tf_bounds();
    let spacing = tf_max / (problem.n - 1) as f64;
    let below = stopping_bound(problem)?;
    // Below the ground up to tf_max: no final time in range lands at all.
    let to_the_end = below.1 >= tf_max;
    (to_the_end || below.1 - below.0 > spacing).then(|| {
        let why = if to_the_end {
            "to the longest final time".to_string()
        } else {
            format!("longer than a node spacing ({spacing:.2} s)")
        };
        format!(
            "no safe landing: falling at {:.1} m/s from {:.1} m, the vehicle cannot stop above \
             the ground: even at full upward thrust it is below it from {:.1} to {:.1} s, {why}",
            -v0.z,
            problem.theta.r0[2] - problem.target.z,
            below.0,
            below.1
        )
    })
}

/// Steps of [`stopping_bound`]'s integration over [0, tf_max].
const STOPPING_STEPS: usize = 4000;

/// An interval [t1, t2], s, on which every trajectory of every landing problem is below the
/// ground (None when there is none before tf_max; t2 = tf_max when it lasts to the end).
///
/// The upward acceleration is at most A(t) = rho_max / m(t) - |g_z| + c, where m(t) >=
/// max(m_dry, m0 - alpha rho_max t) is the lightest the vehicle can be at t (the mass-lower and
/// dry-mass rows, with z falling), the thrust-upper row gives xi_k <= rho_max exp(-z_k) (its
/// linearisation is a tangent below the convex exp(-z)), and c bounds the Coriolis and
/// centrifugal terms, 2 |w| 2 v_max + |w|^2 (|r0| + 2 v_max tf_max). A(t) only grows, and at
/// node k the bound holds for the whole zero-order-hold interval after it. So the altitude and
/// vertical speed are at most Z(t), V(t), Z'' = A, from the initial ones; each step of the
/// integration uses A at its end (an upper bound over the step) exactly, and a step counts as
/// below only when the bound's largest value over it is.
///
/// Why a landing at tf (z = 0, v_z = 0) is then past t2: with A(tf) >= 0, A stays >= 0 after
/// tf and V(tf) >= 0, so Z cannot fall below Z(tf) >= 0 afterwards (tf is not before t1) and
/// Z(tf) >= 0 (tf is not inside); with A(tf) < 0 the vehicle accelerates downward throughout
/// [0, tf], and from above the ground it cannot arrive at rest.
pub fn stopping_bound(problem: &Problem) -> Option<(f64, f64)> {
    let r0 = Vector3::from(problem.theta.r0);
    let (_, tf_max) = problem.tf_bounds();
    let w = problem.omega.norm();
    let c = 4.0 * w * problem.v_max + w * w * (r0.norm() + 2.0 * problem.v_max * tf_max);
    let accel = |t: f64| {
        let m = (problem.m_wet - problem.alpha * problem.rho_max * t).max(problem.m_dry);
        problem.rho_max / m + problem.gravity.z + c
    };
    let h = tf_max / STOPPING_STEPS as f64;
    let (mut z, mut vz) = (r0.z - problem.target.z, problem.theta.v0[2]);
    let mut first_below = None;
    for i in 0..STOPPING_STEPS {
        let t = i as f64 * h;
        let a = accel(t + h);
        // The bound over the step, z + vz s + a s^2 / 2 for s in [0, h], and its largest value.
        let end = z + h * vz + 0.5 * h * h * a;
        let peak = if a < 0.0 && vz > 0.0 && -vz / a < h {
            z - vz * vz / (2.0 * a)
        } else {
            z.max(end)
        };
        match first_below {
            None if peak < 0.0 => first_below = Some(t),
            Some(t1) if peak >= 0.0 => return Some((t1, t)),
            _ => {}
        }
        z = end;
        vz += h * a;
    }
    first_below.map(|t1| (t1, tf_max))
}

/// True when the start is outside the target's glideslope pyramid (by more than the checker's
/// tolerance): node 0 breaks a constraint of every fuel problem, so the target is certainly
/// unreachable and the search goes straight to the landing error.
pub fn starts_outside_glideslope(problem: &Problem) -> bool {
    let r = Vector3::from(problem.theta.r0) - problem.target;
    problem
        .glideslope_facets
        .iter()
        .any(|h| h.dot(&r) > problem.config.checker.glideslope_m)
}

/// The smallest landing error over a dense grid of final times (spacing `step_s` over
/// [tf_min, tf_max], then a grid 10x finer around the best point), with its tf: the reference
/// the divert search is measured against (`tpdg eval --divert-reference`, the tests). None when
/// no grid point has a landing. The landing error alone is minimised (no fuel tie-break,
/// `divert.miss_fuel_weight` = 0), at the fuel search's solver tolerances (not the looser
/// `divert.solver_tol`), so the reference is the true minimum.
pub fn reference_min_miss(problem: &Problem, step_s: f64) -> Option<(f64, f64)> {
    let (lo, hi) = problem.tf_bounds();
    let limit = problem.config.solver.time_limit_s;
    let mut pure = problem.clone();
    pure.config.divert.miss_fuel_weight = 0.0;
    pure.config.divert.solver_tol = problem.config.solver.tol_gap_rel;
    pure.config.divert.equilibrate = problem.config.solver.equilibrate;
    let miss_at = |tf: f64| match solve_landing(&pure, tf, Landing::Nearest, limit) {
        Ok(Some((l, _))) => Some((tf, (l - problem.target).norm())),
        _ => None,
    };
    let grid = |a: f64, b: f64, h: f64| {
        let steps = ((b - a) / h).ceil().max(1.0) as usize;
        (0..=steps)
            .filter_map(|i| miss_at(a + (b - a) * i as f64 / steps as f64))
            .min_by(|x, y| x.1.total_cmp(&y.1))
    };
    let coarse = grid(lo, hi, step_s)?;
    let fine = grid(
        (coarse.0 - step_s).max(lo),
        (coarse.0 + step_s).min(hi),
        step_s / 10.0,
    );
    Some(fine.map_or(coarse, |f| if f.1 < coarse.1 { f } else { coarse }))
}

/// The final times outside which no landing is expected, from the miss probes `misses` (tf and
/// landing error, +infinity without a landing or after a numerical failure) and the final times
/// `no_landing` whose probe certified there is none: the certified no-landing probes nearest
/// below the first landing and above the last (-/+infinity where there is none, and both
/// before any landing; a failed probe bounds nothing).
///
/// Why: the final times with a safe landing form one interval, too short and the vehicle
/// cannot stop, too long and its propellant runs out at minimum throttle. That held on every
/// draw checked on a 1 s grid (`examples/landing_window`: 389 paper, box and flight draws with a
/// landing), so probes beyond these bounds would all find none.
pub(super) fn landing_window(misses: &[(f64, f64)], no_landing: &[f64]) -> (f64, f64) {
    let landed = misses.iter().filter(|m| m.1.is_finite());
    let first = landed.clone().map(|m| m.0).fold(f64::INFINITY, f64::min);
    let last = landed.map(|m| m.0).fold(f64::NEG_INFINITY, f64::max);
    if first > last {
        return (f64::NEG_INFINITY, f64::INFINITY);
    }
    let none = no_landing.iter().copied();
    let below = none
        .clone()
        .filter(|&t| t < first)
        .fold(f64::NEG_INFINITY, f64::max);
    let above = none.filter(|&t| t > last).fold(f64::INFINITY, f64::min);
    (below, above)
}

#[cfg(test)]
mod tests {
    use super::landing_window;

    const INF: f64 = f64::INFINITY;

    #[test]
    fn the_landing_window_is_bounded_by_certified_no_landing_probes_only() {
        // Before any landing: no bound, whatever was certified.
        assert_eq!(landing_window(&[(30.0, INF)], &[30.0]), (-INF, INF));
        // Landings at 50 and 80; certified none at 20, 40 and 120; one at 65 between the
        // landings is ignored; a failed probe (infinite, not certified) at 100 bounds nothing.
        let misses = [
            (20.0, INF),
            (40.0, INF),
            (50.0, 600.0),
            (65.0, INF),
            (80.0, 610.0),
            (100.0, INF),
            (120.0, INF),
        ];
        assert_eq!(
            landing_window(&misses, &[20.0, 40.0, 65.0, 120.0]),
            (40.0, 120.0)
        );
        // Nothing certified on one side: that side stays open.
        assert_eq!(landing_window(&misses, &[20.0, 40.0]), (40.0, INF));
    }
}
