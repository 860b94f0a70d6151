//! Divert guidance: a target out of reach gets the closest safe landing, verified by the
//! full-problem checker with the landing point as the target; a case with no safe landing says
//! so; `on_infeasible: "report"` gives the verdict alone; feasible answers never divert. In the
//! library, over HTTP (single and batch, with the `divert` path label) and over gRPC, and flown
//! by the simulator.

mod common;

use common::TestServer;
use nalgebra::Vector3;
use serde_json::{Value, json};
use tpdg::dataset::{Distribution, Drawer};
use tpdg::problem::Family;
use tpdg::problem::OnInfeasible;
use tpdg::problem::assemble::Landing;
use tpdg::solve::divert::{
    REACHED_M, landing_keep, no_landing_certificate, solve_landing, solve_landing_kept,
};
use tpdg::solve::{
    Divert, Optimality, Path, ScanStart, SearchOutcome, SearchResult, SolveResponse, Status, check,
    reference_min_miss, solve_free_tf, solve_free_tf_from, solve_full,
};
use tpdg::{Config, Problem, Theta};

/// Hovering 500 m up, 5 km to one side of the target: the glideslope pyramid of the target
/// (half-angle 80 deg, z >= |x| / tan 80 = 0.176 |x|) needs 880 m of altitude there, so no
/// trajectory reaches it; one with its pyramid's apex within 0.176 |x - L_x| <= 500 m (2.8 km)
/// of the start can land.
fn unreachable() -> Theta {
    Theta {
        r0: vec![5000.0, 0.0, 500.0],
        v0: vec![0.0, 0.0, 0.0],
        ..Theta::nominal()
    }
}

/// 500 m up, falling at 130 m/s: stopping takes 130^2 / (2 x 3.98 m/s^2) = 2.1 km at full
/// thrust, so there is no safe landing anywhere.
fn hopeless() -> Theta {
    Theta {
        r0: vec![0.0, 0.0, 500.0],
        v0: vec![0.0, 0.0, -130.0],
        ..Theta::nominal()
    }
}

fn problem(theta: &Theta, on_infeasible: OnInfeasible) -> Problem {
    let cfg = Config::default();
    let mut p = Problem::new(&cfg, &theta.validate(&cfg.limits).unwrap());
    p.on_infeasible = on_infeasible;
    p
}

/// The divert's trajectory passes the checker against the full problem with the landing point
/// as the target (so it lands there at rest, inside the glideslope whose apex is there).
fn assert_verified_divert(p: &Problem, d: &Divert) {
    let mut at = p.clone();
    at.target = Vector3::from(d.landing_m);
    let report = check(&at, &d.trajectory).unwrap();
    assert!(report.passed, "{report:?}");
    assert!(d.guard.passed);
    assert_eq!(d.landing_m[2], 0.0, "on the ground plane");
    assert!((Vector3::from(d.landing_m).norm() - d.miss_m).abs() < 1e-9);
    // The fuel minimisation may use the stated slack beyond the minimum landing error only.
    let q = &p.config.divert;
    let slack = q.miss_tol_m + q.miss_tol_rel * d.min_miss_m;
    assert!(d.miss_m <= d.min_miss_m + slack + 1e-6, "{d:?}");
    let last = d.trajectory.r_m.last().unwrap();
    assert!((Vector3::from(*last) - at.target).norm() < 1e-3);
}

fn divert_of(r: &SolveResponse) -> &Divert {
    assert_eq!(r.status, Status::Infeasible, "{:?}", r.reason);
    assert_eq!(r.path, Path::Divert);
    r.divert
        .as_ref()
        .and_then(|d| d.as_deref())
        .expect("a divert")
}

#[test]
fn an_unreachable_target_diverts_toward_it_on_the_near_side() {
    let p = problem(&unreachable(), OnInfeasible::Divert);
    let r = solve_full(&p, None);
    let d = divert_of(&r);
    assert_verified_divert(&p, d);
    assert!(r.solution.is_none(), "no trajectory to the target itself");
    assert_eq!(r.optimality, Some(Optimality::Converged), "{:?}", r.reason);
    // Between the start's ground point and the target: the pyramid's facets allow at most
    // 500 m x tan 80 deg = 2835.6 m from the start along x, so the nearest point is
    // (2164.4, 0, 0); the fuel minimisation may use the slack (5.66 m) on the disk about the
    // target, which reaches sqrt(2170.0^2 - 2164.4^2) = 157 m to either side.
    let l = d.landing_m;
    let tan = 80f64.to_radians().tan();
    let nearest = 5000.0 - 500.0 * tan;
    assert!((d.min_miss_m - nearest).abs() < 0.01, "{d:?}");
    assert!(
        l[0] >= nearest - 0.01 && l[0] < 5000.0 && l[1].abs() < 160.0,
        "{l:?}"
    );
    // The search's landing error is that of a dense grid of final times, within 1 % or 1 m.
    let (_, reference) = reference_min_miss(&p, 0.5).expect("a landing on the grid");
    assert!(
        d.min_miss_m - reference <= (0.01 * reference).max(1.0),
        "search {} m, grid {reference} m",
        d.min_miss_m
    );
    assert!(
        d.min_miss_m >= reference - 1.0,
        "no better than the grid's minimum by far"
    );
}

/// Small landing errors held off by the glideslope have their minimum at a kink of the landing
/// error (where the glideslope's binding set changes) or in a smooth basin beside them, often
/// far from the grid's best probe. Draws of the paper's sampler that Brent alone got wrong (seed
/// 20261224): 308 (deepest dip at the window's end: 94.2 against the dense grid's 89.6 m), 638
/// (a dip between two coarse probes: 59.3 against 58.2 m), and 653, where the kinks are
/// shallower than a smooth minimum at the propellant's end of the window (201.4 m); and one the
/// kink search got wrong while it knew the glideslope only (seed 20261227): 156, whose minimum
/// (46.2 m at 128.5 s) is where the propellant starts to bind, 4 s past the probe the search
/// stopped at (48.4 m). And three the walk along the dips and the arms' slope near the bottoms
/// brought within the bound: draw 136 of seed 20261233 (the deepest dip, 146.1 m at 53.75 s,
/// one dip beside the search's 147.6 m, behind a bracket at the landing window's wall), 620 of
/// the same seed (483 m: dip bottoms falling a metre each toward 115 s, where Brent from the
/// grid's minima never looked) and 78 of seed 20261232 (a smooth valley at 159.96 m the budget
/// never reached); two the fuel minimisation's smaller reserve gave the room for the deepest
/// dip, 699 of seed 20261225 (2.76 m at 109.5 s) and 142 of 20261229 (100.28 m at 106.3 s,
/// among dips within 1.5 % of it); and 426 of seed 20261234, a narrow basin whose neighbouring
/// probes are all far above its best (154.3 m between 232.6 and 220.6 m); and 250 of seed
/// 20261235, whose flat landing error (175 to 185 m over 44 to 120 s) put the landing window's
/// wall (14 m/s) inside the slope's region, so that the budget went to wide brackets far from
/// the best (171.1 against 168.7 m) until the walls' pairs stopped counting; and 346 of seed
/// 20261236, deep V dips (bottoms of 12.6 to 25 m between bumps of 40 to 90 m) where the budget
/// stopped the search one bracket short of the deepest (13.79 against 11.36 m) until a search
/// closing in on deeper dips was granted `divert.extend_solves` more. The divert (within
/// its stated slack of the search's minimum) must be within 1 % or 1 m of the dense grid, the
/// acceptance's check, and the search within `search.max_solves` and `divert.extend_solves`
/// but for its last batch: the budget is checked before each batch (at most
/// two points at once, each solved again in full when a relaxation's dropped rows fail), so a
/// search under the cap by one may end up to three past it (draw 136: 66 of 64).
#[test]
fn a_small_landing_error_finds_the_kinks_and_the_smooth_basin() {
    for (seed, draw) in [
        (20261224, 308),
        (20261224, 638),
        (20261224, 653),
        (20261227, 156),
        (20261233, 136),
        (20261233, 620),
        (20261232, 78),
        (20261225, 699),
        (20261229, 142),
        (20261234, 426),
        (20261235, 250),
        (20261236, 346),
    ] {
        let sampler = tpdg::dataset::ThetaSampler::paper(seed);
        let p = problem(&sampler.draw(draw), OnInfeasible::Divert);
        let r = solve_full(&p, None);
        let d = divert_of(&r);
        assert_verified_divert(&p, d);
        let (_, reference) = reference_min_miss(&p, 0.5).expect("a landing on the grid");
        assert!(
            d.miss_m - reference <= (0.01 * reference).max(1.0),
            "draw {draw}: divert {} m (closest {} m), grid {reference} m",
            d.miss_m,
            d.min_miss_m
        );
        let cap = p.config.search.max_solves + p.config.divert.extend_solves;
        assert!(r.solves <= cap + 3, "{}", r.solves);
    }
}

/// `divert.extend_solves` bounds what a divert's kink search may spend past `search.max_solves`:
/// on draw 346 of seed 20261236 (deep V dips, the search closing in on them when the budget
/// binds) the shipped 16 let it reach the deepest dip, within 1 % or 1 m of the dense grid's
/// 11.36 m, and with 0 the search stops within `search.max_solves` (but for its last batch,
/// up to three past) at a shallower one, more than a metre over the grid: the key is the whole
/// of the extra cost. A divert cut at the extended cap says so in its reason.
#[test]
fn extend_solves_bounds_a_divert_past_max_solves() {
    let sampler = tpdg::dataset::ThetaSampler::paper(20261236);
    let mut p = problem(&sampler.draw(346), OnInfeasible::Divert);
    let (_, reference) = reference_min_miss(&p, 0.5).expect("a landing on the grid");
    let max = p.config.search.max_solves;
    let r = solve_full(&p, None);
    let d = divert_of(&r);
    assert_verified_divert(&p, d);
    assert!(
        d.miss_m - reference <= 1.0,
        "{} m, grid {reference} m",
        d.miss_m
    );
    assert!(
        r.solves > max && r.solves <= max + p.config.divert.extend_solves + 3,
        "{}",
        r.solves
    );
    // A divert that the extended cap cuts says which cap (draw 393 of seed 20261228: a kink
    // search granted all 16, then cut in its fuel minimisation).
    let q = problem(
        &tpdg::dataset::ThetaSampler::paper(20261228).draw(393),
        OnInfeasible::Divert,
    );
    let cut = solve_full(&q, None);
    assert_verified_divert(&q, divert_of(&cut));
    let why = cut.reason.as_deref().unwrap_or_default();
    assert!(
        why.contains("search.max_solves and 16 of divert.extend_solves"),
        "{why}"
    );
    p.config.divert.extend_solves = 0;
    let r = solve_full(&p, None);
    let d = divert_of(&r);
    assert_verified_divert(&p, d);
    assert!(
        d.miss_m - reference > 1.0,
        "{} m, grid {reference} m",
        d.miss_m
    );
    assert!(r.solves <= max + 3, "{}", r.solves);
}

/// A target reachable only in a window about 0.3 s wide is found: draw 446 of the paper's
/// sampler (seed 20261227) has its landing error 75.2 m at 111.1 s and no landing at 120.5 s,
/// and reaches zero between 114.75 and 115.0 s, where glideslope node 6 joins the binding set
/// (`miss_curve -- 20261227 446 108 121 0.25`). The search answered "infeasible" with a 14 m
/// divert until the end of the landing window was probed where a node's slack line reaches
/// zero. The answer is the fuel optimum there, verified, with no divert.
#[test]
fn a_target_reachable_where_a_node_joins_near_the_windows_end_is_found() {
    let sampler = tpdg::dataset::ThetaSampler::paper(20261227);
    let p = problem(&sampler.draw(446), OnInfeasible::Divert);
    let r = solve_full(&p, None);
    assert_eq!(r.status, Status::Optimal, "{:?}", r.reason);
    assert!(r.divert.is_none());
    let sol = r.solution.expect("a solution");
    assert!(sol.guard.passed, "{:?}", sol.guard.failed);
    // Inside the window the dense grid shows (miss 0 at 114.75 and 115.0 s, 5.1 m either side a
    // quarter second out).
    assert!((114.5..115.25).contains(&sol.tf_s), "{}", sol.tf_s);
}

/// A closest landing whose own trajectory fails the checker, with every fuel solve within the
/// divert's radius of it (the relaxation not lossless at that V bottom of the landing error:
/// thrust under its lower bound; draw 103 of the box distribution, seed 20261214, 242.5 m), still
/// gets a divert, where the search once answered `divert: null`: then the closest landing whose
/// trajectory passed, stated as the minimum (commit 0da95f0). Since the kink search also probes
/// the valleys inside one piece (commit 2fdcfc1) it finds a closer V bottom on this draw,
/// 242.18 m at 59.37 s, with a verified fuel solve within its radius, so the draw no longer
/// takes that fallback (nor did any of 3,300 paper and box draws scanned for it). The test holds
/// what both answers share: a verified divert, within the divert's radius of its stated minimum.
#[test]
fn an_unverified_v_bottom_still_gets_a_verified_divert() {
    let cfg = Config::default();
    let draw = Drawer::new(Distribution::Box, 20261214, &cfg).draw(103);
    let mut p = draw.problem(&cfg).expect("a valid draw");
    p.on_infeasible = OnInfeasible::Divert;
    let r = solve_full(&p, None);
    let d = divert_of(&r);
    assert_verified_divert(&p, d);
    let q = &cfg.divert;
    let radius = d.min_miss_m * (1.0 + q.miss_tol_rel) + q.miss_tol_m;
    assert!(d.miss_m <= radius + 1e-6, "{} beyond {radius}", d.miss_m);
}

/// A search's probes, in order: final time, outcome, landing error and fuel.
fn probe_list(r: &SearchResult) -> Vec<(f64, &'static str, Option<f64>, Option<f64>)> {
    r.probes
        .iter()
        .map(|q| (q.tf_s, q.outcome, q.miss_m, q.fuel_kg))
        .collect()
}

/// A divert search's answer: landing point, fuel and final time (panics on anything else).
fn divert_key(r: &SearchResult) -> ([f64; 3], f64, f64) {
    match &r.outcome {
        SearchOutcome::Infeasible {
            divert: Some(Ok(d)),
            ..
        } => (d.landing_m, d.fuel_kg, d.tf_s),
        o => panic!("not a divert: {o:?}"),
    }
}

#[test]
fn parallel_probes_change_the_time_only() {
    // The grid levels, the lockstep Brent steps and the landing areas' fuel solves, solved at
    // once or one after another: the same probes in the same order, the same divert.
    let mut p = problem(&unreachable(), OnInfeasible::Divert);
    p.config.divert.parallel_probes = true;
    let par = solve_free_tf(&p, None);
    p.config.divert.parallel_probes = false;
    let seq = solve_free_tf(&p, None);
    assert_eq!(probe_list(&par), probe_list(&seq));
    assert_eq!(divert_key(&par), divert_key(&seq));
}

/// The closest-landing problems solved in full at `divert.solver_tol` (1e-6, the default) and
/// at the `[solver]` tolerances (1e-9) give the same divert, verified either way: the same
/// minimum landing error to 1e-4 of it (a gap tolerance of 1e-6 on a normalised objective moves
/// it by about 1e-6; 0.006 % was the worst of 78 diverts of the paper's sampler,
/// `examples/divert_list`), and the same fuel to 0.05 %, the fuel minimisation's own flat
/// tolerance (its solves keep 1e-9; only its radius, 0.25 % over the minimum, moves).
#[test]
fn loose_closest_landing_probes_give_the_same_divert() {
    let p = problem(&unreachable(), OnInfeasible::Divert);
    assert_eq!(p.config.divert.solver_tol, 1e-6);
    let mut tight = p.clone();
    tight.config.divert.solver_tol = tight.config.solver.tol_gap_rel;
    let divert = |p: &Problem| match solve_free_tf(p, None).outcome {
        SearchOutcome::Infeasible {
            divert: Some(Ok(d)),
            ..
        } => d,
        o => panic!("not a divert: {o:?}"),
    };
    let (loose, tight) = (divert(&p), divert(&tight));
    assert!(loose.guard.passed && tight.guard.passed);
    let rel = (loose.min_miss_m - tight.min_miss_m).abs() / tight.min_miss_m;
    assert!(rel < 1e-4, "{} {}", loose.min_miss_m, tight.min_miss_m);
    let rel = (loose.fuel_kg - tight.fuel_kg).abs() / tight.fuel_kg;
    assert!(rel < 5e-4, "{} {}", loose.fuel_kg, tight.fuel_kg);
}

/// At `divert.solver_tol` a reachable target still reads as reached: the closest landing at
/// the nominal theta's tf* (and 1 s either side, where the target is also reachable) is within
/// a tenth of `REACHED_M` of it (2.9e-5 m was the worst of 105 such solves), so the looser
/// tolerance never turns a reachable final time into a certified miss.
#[test]
fn loose_closest_landing_probes_still_reach_a_reachable_target() {
    let p = problem(&Theta::nominal(), OnInfeasible::Divert);
    let SearchOutcome::Optimal { solution, .. } = solve_free_tf(&p, None).outcome else {
        panic!("the nominal target is reachable");
    };
    for dt in [-1.0, 0.0, 1.0] {
        let (l, _) = solve_landing(&p, solution.tf_s + dt, Landing::Nearest, 10.0)
            .unwrap()
            .expect("a landing");
        let miss = (l - p.target).norm();
        assert!(miss < 0.1 * REACHED_M, "tf* {dt:+}: {miss} m");
    }
}

/// A landing problem solved as the relaxation that keeps a nearby final time's tight state
/// constraints and every control constraint gives the full problem's answer: the same closest
/// landing (to 1e-3 m; the full problem is solved at `divert.solver_tol`, whose objective is
/// accurate to about 1e-6 of the landing error, 5 mm here at most) and the same least fuel within a
/// radius (to 1e-6 of it; 1.7e-8 measured), in one solve when its own answer verifies. Without
/// the glideslope, which is what keeps this start from the target, the relaxation lands too
/// close, a dropped entry breaks, and the full problem is solved (two solves, its answer). The
/// whole search with the relaxations off finds the same divert.
#[test]
fn relaxed_landing_solves_give_the_full_problems_answers() {
    let p = problem(&unreachable(), OnInfeasible::Divert);
    let r = solve_free_tf(&p, None);
    let (landing_m, _, tf) = divert_key(&r);
    let miss = Vector3::from(landing_m).norm();
    let (l_near, near) = solve_landing(&p, tf, Landing::Nearest, 10.0)
        .unwrap()
        .expect("a landing at the divert's tf");
    let keep = landing_keep(&p, &near, p.config.tpdg.dilate_nodes);
    let mut at_once = 0;
    for dt in [-2.0, -0.5, 0.5, 2.0] {
        for landing in [Landing::Nearest, Landing::Within(miss + 5.0)] {
            let (lf, full) = solve_landing(&p, tf + dt, landing, 10.0).unwrap().unwrap();
            let (relaxed, solves) = solve_landing_kept(&p, tf + dt, landing, 10.0, &keep);
            let (lr, relaxed) = relaxed.unwrap().unwrap();
            assert!(relaxed.guard.passed);
            match landing {
                Landing::Nearest => assert!((lf - lr).norm() < 1e-3, "{lf} {lr}"),
                _ => assert!(
                    (full.fuel_kg - relaxed.fuel_kg).abs() < 1e-6 * full.fuel_kg,
                    "{} {}",
                    full.fuel_kg,
                    relaxed.fuel_kg
                ),
            }
            at_once += usize::from(solves == 1);
        }
    }
    assert!(at_once >= 4, "{at_once} of 8 verified at once");
    let cat = p.catalogue();
    let bare: Vec<bool> = keep
        .iter()
        .zip(cat.entries())
        .map(|(&k, e)| k && !matches!(e.family, Family::Glideslope | Family::Velocity))
        .collect();
    let (relaxed, solves) = solve_landing_kept(&p, tf, Landing::Nearest, 10.0, &bare);
    let (lr, _) = relaxed.unwrap().unwrap();
    assert_eq!(solves, 2);
    assert!((l_near - lr).norm() < 1e-3, "{l_near} {lr}");
    let mut off = p.clone();
    off.config.divert.reduced_landing_solves = false;
    let (l_off, fuel_off, _) = divert_key(&solve_free_tf(&off, None));
    let (_, fuel, _) = divert_key(&r);
    assert!((Vector3::from(l_off).norm() - miss).abs() < 0.01 * miss.max(100.0));
    assert!((fuel_off - fuel).abs() < 0.01 * fuel, "{fuel_off} {fuel}");
}

/// The start the T-PDG pipeline's fallback uses once its reduced problems were certified
/// infeasible at every final time it tried: the landing-error grid at once. On an unreachable
/// draw whose search begins with the two golden-section fuel probes (draw 78 of the paper's
/// sampler, seed 20261216; its grid is not cut by `search.max_scan_solves`, which counts the
/// fuel probes), it makes the same probes less those two and the same divert; a
/// reachable target still gets the fuel optimum, found from the first landing probe that
/// reaches it (a different bracket, so tf* agrees to the search's tolerance, and the fuel,
/// flat there, to 1e-6 of itself). The draw's kink search (a 601 m landing) fills the shipped
/// `search.max_solves`, where the grid start spends the two solves it saved on two more
/// landing probes; the budget is raised so that the two searches are compared, not the cut.
#[test]
fn a_landing_grid_start_skips_only_the_fuel_probes() {
    let mut cfg = Config::default();
    cfg.search.max_solves = 200;
    let theta = tpdg::dataset::ThetaSampler::paper(20261216)
        .draw(78)
        .validate(&cfg.limits)
        .expect("valid draw");
    let mut p = Problem::new(&cfg, &theta);
    p.on_infeasible = OnInfeasible::Divert;
    let fuel = solve_free_tf(&p, None);
    let grid = solve_free_tf_from(&p, None, ScanStart::LandingGrid);
    let (all, skipped) = (probe_list(&fuel), probe_list(&grid));
    assert!(all[..2].iter().all(|q| q.1 == "infeasible"), "{all:?}");
    assert_eq!(all[2..], skipped[..]);
    assert_eq!(divert_key(&fuel), divert_key(&grid));
    assert_eq!(grid.solves + 2, fuel.solves);

    let p = problem(&Theta::nominal(), OnInfeasible::Divert);
    let optimum = |r: SearchResult| match r.outcome {
        SearchOutcome::Optimal { solution, .. } => (solution.tf_s, solution.fuel_kg),
        o => panic!("not optimal: {o:?}"),
    };
    let (tf_a, fuel_a) = optimum(solve_free_tf(&p, None));
    let (tf_b, fuel_b) = optimum(solve_free_tf_from(&p, None, ScanStart::LandingGrid));
    let tol = 2.0 * cfg.search.tf_tol_s;
    assert!((tf_a - tf_b).abs() <= tol, "tf* {tf_a} against {tf_b}");
    assert!(
        (fuel_a - fuel_b).abs() <= 1e-6 * fuel_a,
        "{fuel_a} against {fuel_b} kg"
    );
}

/// A search cut before its landing-error grid is complete has certified nothing: no verdict
/// and no divert. Cut after it, the answer is the verdict with the closest landing found so
/// far, marked as not known to be the closest.
#[test]
fn a_cut_divert_search_is_never_a_certified_minimum() {
    // The start is outside the target's glideslope, so the search goes straight to the
    // landing-error grid (15 probes).
    let mut p = problem(&unreachable(), OnInfeasible::Divert);
    p.config.search.max_solves = 8;
    let r = solve_full(&p, None);
    assert_eq!(r.status, Status::Failed, "{:?}", r.reason);
    assert!(
        r.reason.as_ref().unwrap().contains("not certified"),
        "{:?}",
        r.reason
    );
    assert!(r.divert.is_none() && r.solution.is_none());
    // Cut in the fuel minimisation, after the grid and the landing-error minimisation (one
    // fuel solve to the landing area allowed): the verdict stands, and the divert is the
    // least-fuel verified landing found so far.
    p.config.search.max_solves = Config::default().search.max_solves;
    let whole = solve_free_tf(&p, None);
    let before_fuel = whole
        .probes
        .iter()
        .position(|q| q.outcome == "divert")
        .expect("a fuel minimisation");
    assert!(
        before_fuel >= 15 && whole.solves > before_fuel + 1,
        "grid and landing-error minimisation: {before_fuel} solves of {}",
        whole.solves
    );
    p.config.search.max_solves = before_fuel + 1;
    let r = solve_full(&p, None);
    let d = divert_of(&r);
    assert_verified_divert(&p, d);
    assert_eq!(r.optimality, Some(Optimality::MaxSolves));
    assert_eq!(r.solves, before_fuel + 1);
    let reason = r.reason.as_ref().unwrap();
    assert!(reason.contains("not known to be the closest"), "{reason}");
}

#[test]
fn no_safe_landing_anywhere_says_so() {
    // Certified from the start (the stopping bound of `no_landing_certificate`), no solve.
    let p = problem(&hopeless(), OnInfeasible::Divert);
    let r = solve_full(&p, None);
    assert_eq!(r.status, Status::Infeasible);
    assert_eq!(r.divert, Some(None), "divert: null");
    assert_ne!(r.path, Path::Divert);
    assert_eq!(r.solves, 0);
    let reason = r.reason.unwrap();
    assert!(
        reason.contains("no safe landing") && reason.contains("cannot stop"),
        "{reason}"
    );
    // The certificate agrees with the solver: no final time has a landing.
    assert_eq!(reference_min_miss(&p, 2.0), None);
    // Too fast from the start: the speed limit at node 0.
    let fast = Theta {
        v0: vec![-120.0, -80.0, -10.0],
        ..Theta::nominal()
    };
    let r = solve_full(&problem(&fast, OnInfeasible::Divert), None);
    assert_eq!(
        (r.status, r.solves, r.divert),
        (Status::Infeasible, 0, Some(None))
    );
    assert!(r.reason.unwrap().contains("speed limit"));
    // A slower fall from the same height (stopping takes about 300 m): the bound does not
    // apply, and the target straight below is reachable, the ordinary answer.
    let slow = Theta {
        v0: vec![0.0, 0.0, -60.0],
        ..hopeless()
    };
    let r = solve_full(&problem(&slow, OnInfeasible::Divert), None);
    assert_eq!(r.status, Status::Optimal, "{:?}", r.reason);
    assert!(r.divert.is_none());
}

#[test]
fn the_stopping_bound_counts_the_mass_the_burn_has_not_yet_spent() {
    // 900 m up, falling at 95 m/s. At the dry mass full thrust gives 6.03 m/s^2 upward and
    // stopping would take 750 m; the vehicle starts at its wet mass (3.98 m/s^2) and can shed
    // at most 6.6 kg/s, so it needs about 1 km: no safe landing, certified without a solve.
    let falling = Theta {
        r0: vec![0.0, 0.0, 900.0],
        v0: vec![0.0, 0.0, -95.0],
        ..Theta::nominal()
    };
    let p = problem(&falling, OnInfeasible::Divert);
    let (t1, t2) = tpdg::solve::divert::stopping_bound(&p).expect("below the ground");
    assert!(t2 - t1 > 158.2 / 49.0, "{t1} {t2}");
    let r = solve_full(&p, None);
    assert_eq!(
        (r.status, r.solves, r.divert),
        (Status::Infeasible, 0, Some(None))
    );
    assert!(r.reason.unwrap().contains("cannot stop"));
    // The solver agrees: no final time on a 1 s grid has a landing.
    assert_eq!(reference_min_miss(&p, 1.0), None);
}

#[test]
fn the_certificate_rules_out_only_draws_without_a_landing() {
    // Sampled draws of the paper's sampler and of the uniform box: every one the start
    // certifies has no landing on a 2 s grid of final times (then 0.2 s around its best).
    // `examples/certificate_check` runs the same check on larger samples.
    let cfg = Config::default();
    let mut certified = 0;
    for (dist, count) in [(Distribution::Paper, 150), (Distribution::Box, 60)] {
        let drawer = Drawer::new(dist, 90_210, &cfg);
        for i in 0..count {
            let Some(p) = drawer.draw(i).problem(&cfg) else {
                continue;
            };
            if no_landing_certificate(&p).is_some() {
                certified += 1;
                assert_eq!(reference_min_miss(&p, 2.0), None, "{dist:?} draw {i}");
            }
        }
    }
    assert!(
        certified >= 10,
        "the sample exercises the certificate: {certified}"
    );
}

#[test]
fn report_gives_the_verdict_alone_and_feasible_answers_never_divert() {
    let r = solve_full(&problem(&unreachable(), OnInfeasible::Report), None);
    assert_eq!((r.status, r.path), (Status::Infeasible, Path::Full));
    assert!(r.divert.is_none());
    let v = serde_json::to_value(&r).unwrap();
    assert!(v.get("divert").is_none(), "{v}");
    let r = solve_full(&problem(&Theta::nominal(), OnInfeasible::Divert), None);
    assert_eq!(r.status, Status::Optimal);
    assert!(r.divert.is_none());
}

/// Paper draw 138 of seed 1 reaches its target only for final times from about 100.38 to
/// 100.72 s (BENCHMARKS.md, "The verdict of `on_infeasible = report` from the landing error"):
/// a window 0.34 s wide, which the fuel probes of a dyadic scan (6.5 s apart at 24 probes) step
/// over. The landing error is zero on the window and grows away from it, so its minimisation
/// finds the window in both modes: the verdict-only mode answers the optimum, verified, as the
/// divert mode does, where it used to say infeasible.
#[test]
fn report_finds_a_narrow_window_of_final_times_as_the_divert_search_does() {
    let cfg = Config::default();
    let drawn = Drawer::new(Distribution::Paper, 1, &cfg).draw(138);
    let base = drawn.problem(&cfg).expect("a valid draw");
    let mut tfs = Vec::new();
    for mode in [OnInfeasible::Report, OnInfeasible::Divert] {
        let mut p = base.clone();
        p.on_infeasible = mode;
        let r = solve_full(&p, None);
        assert_eq!(r.status, Status::Optimal, "{mode:?}: {:?}", r.reason);
        let sol = r.solution.expect("an optimum");
        assert!(check(&p, &sol.trajectory).unwrap().passed, "{mode:?}");
        assert!(
            (100.3..100.8).contains(&sol.tf_s),
            "{mode:?}: tf {}",
            sol.tf_s
        );
        tfs.push(sol.tf_s);
    }
    assert_eq!(tfs[0], tfs[1], "the same search in both modes");
}

fn post(s: &TestServer, path: &str, body: &Value) -> Value {
    let mut r = ureq::Agent::config_builder()
        .http_status_as_error(false)
        .build()
        .new_agent()
        .post(&s.url(path))
        .header("Content-Type", "application/json")
        .send(body.to_string().as_bytes())
        .unwrap();
    assert_eq!(r.status().as_u16(), 200);
    serde_json::from_str(&r.body_mut().read_to_string().unwrap()).unwrap()
}

#[test]
fn the_service_diverts_over_http_and_grpc_and_labels_the_path() {
    let s = TestServer::start_with_grpc(Config::default());
    let p = problem(&unreachable(), OnInfeasible::Divert);
    // Default: divert, in both modes (T-PDG falls back to the full search).
    for mode in ["tpdg", "full"] {
        let v = post(
            &s,
            "/solve",
            &json!({ "theta": unreachable(), "mode": mode }),
        );
        assert_eq!(
            (&v["status"], &v["path"]),
            (&json!("infeasible"), &json!("divert"))
        );
        let d: Divert = serde_json::from_value(v["divert"].clone()).unwrap();
        assert_verified_divert(&p, &d);
    }
    // No trajectory when asked without; report; no safe landing: null.
    let v = post(
        &s,
        "/solve",
        &json!({ "theta": unreachable(), "include_trajectory": false }),
    );
    assert!(v["divert"]["miss_m"].is_f64() && v["divert"].get("trajectory").is_none());
    let v = post(
        &s,
        "/solve",
        &json!({ "theta": unreachable(), "on_infeasible": "report" }),
    );
    assert!(v.get("divert").is_none() && v["path"] != "divert", "{v}");
    let v = post(&s, "/solve", &json!({ "theta": hopeless() }));
    assert!(v["divert"].is_null() && v.get("divert").is_some(), "{v}");
    // Batch: per entry.
    let v = post(
        &s,
        "/solve/batch",
        &json!({ "thetas": [Theta::nominal(), unreachable()], "include_trajectory": false }),
    );
    assert!(v["results"][0].get("divert").is_none());
    assert_eq!(v["results"][1]["path"], "divert");
    // The Prometheus path label.
    let m = s.metrics();
    assert!(
        m.lines().any(|l| l.starts_with("tpdg_requests_total")
            && l.contains("path=\"divert\"")
            && l.contains("status=\"infeasible\"")),
        "{m}"
    );

    // gRPC: the same divert, and REPORT leaves it out.
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let addr = format!("http://{}", s.grpc_addr.unwrap());
    let (divert, report) = rt.block_on(async {
        use tpdg::server::grpc::proto::{self, guidance_client::GuidanceClient};
        let mut c = GuidanceClient::connect(addr).await.unwrap();
        let req = |on_infeasible: proto::OnInfeasible| proto::SolveRequest {
            theta: Some(tpdg::api::convert::theta_to_proto(&unreachable())),
            mode: proto::Mode::Full as i32,
            include_trajectory: Some(true),
            m0_kg: None,
            previous_plan: None,
            on_infeasible: on_infeasible as i32,
        };
        let a = c.solve(req(proto::OnInfeasible::Unspecified)).await;
        let b = c.solve(req(proto::OnInfeasible::Report)).await;
        (a.unwrap().into_inner(), b.unwrap().into_inner())
    });
    assert_eq!(divert.path, tpdg::server::grpc::proto::Path::Divert as i32);
    let d = divert.divert.expect("divert");
    assert!(d.guard.unwrap().passed && d.miss_m > 2000.0);
    assert_eq!(d.trajectory.unwrap().r_m.len(), 50);
    assert!(report.divert.is_none());
}

#[test]
fn the_simulator_lands_at_the_divert_point() {
    let s = TestServer::start(Config::default());
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let report = rt
        .block_on(async {
            let client =
                tpdg::client::Client::new(&s.url(""), None, std::time::Duration::from_secs(20))
                    .unwrap();
            let settings = tpdg::sim::SimSettings {
                replan_every_s: 5.0,
                disturbance_mps2: [0.01, -0.01, 0.0],
                ..Default::default()
            };
            tpdg::sim::fly(&client, &Config::default(), &unreachable(), &settings).await
        })
        .unwrap();
    assert!(report.diverts >= 1, "{report}");
    assert!(report.miss_m > 2000.0 && report.miss_m < 3000.0, "{report}");
    // At rest at the divert point (re-plans aim there), inside its glideslope.
    assert!(report.position_error_m < 1.0, "{report}");
    assert!(report.velocity_error_mps < 0.3, "{report}");
    assert!(report.min_glideslope_margin_m > -0.5, "{report}");
    assert!(report.replans >= 3, "{report}");
}
