//! The divert's kink search: the landing error's minimum where the glideslope's binding set
//! changes, for closest landings close enough that its dips matter against 1 %.
//!
//! Why: the glideslope is enforced at the nodes only, so a closest landing whose trajectory
//! touches the cone early in the descent can cut it a little between two nodes. As tf grows the
//! nodes slide past the contact and the set of binding interior nodes changes, node by node.
//! Between two changes the landing error is a smooth bump (a tent whose arms fall 2 to 15 m/s
//! toward the change); at a change it has a sharp V-shaped dip. The bottoms differ by metres
//! over tens of seconds of tf and the deepest is often far from the grid's best probe
//! (`cargo run --release --example miss_curve -- 20261224 308 20 150 0.5`: bottoms 96.2, 95.2,
//! 94.6, 93.9, 92.4 and 89.6 m at 51, 55, 66.7, 84.4, 97.3 and 115.3 s between bumps up to 104 m),
//! so Brent, which assumes a smooth basin, stops in whichever V it started near: on a landing
//! error under a few hundred metres, where 1 % is a metre or two, that missed the dense grid's
//! minimum on 3 of 50 diverts of seed 20261224.
//!
//! The method: every pair of neighbouring landing probes (in tf) whose binding sets differ
//! brackets a change (a kink). A node that joins the set has a slack that falls linearly to
//! zero toward the kink, so two probes before it on that side place it within about 0.02 s; a
//! node that leaves (a drop) has one that rises linearly from zero after it, placed from two
//! probes after it the same way. Where a side has one probe only, the kink is interpolated in
//! the bracket. A bracket of width w whose ends have landing errors L_a and L_b can hold a dip
//! no deeper than (L_a + L_b - s w) / 2 when the arms are no steeper than s (the V of slope s
//! through both ends): each round probes, all at once, the kinks of the brackets whose bound is
//! below the best landing error (the first round also every bracket near the best, and takes s =
//! 6 m/s; later rounds take s from the slopes the probes show), so the brackets narrow around
//! the dips that may be deepest until their bounds reach the best; the bottom is the landing
//! error of the probe at the kink. Before those, each round probes the two dips beside the best
//! landing's own where the contact's geometry puts them ([`neighbour_dips`]): the bottoms lie
//! on a slowly varying envelope, so the walk goes down it dip by dip, where the bound of a wide
//! bracket beside the landing window's wall did not call for a probe (draw 136 of seed
//! 20261233: 147.6 m at 57.0 s, the grid's 146.1 m at 53.75 s, one dip away). A bracket with
//! one binding set at both ends that the probes fall into from both sides is a smooth valley of
//! one piece, probed at its parabola's vertex ([`basin_of`]). The dry mass counts as a node: the
//! propellant running out changes the piece as a joining node does. The ends of the landing
//! window (the last landing before a probe without one) are no brackets, so before all this each
//! gets one probe where a free node's slack line reaches zero inside it ([`window_end_kink`];
//! this runs on every divert search, a target reachable there changing the verdict). Where the
//! minimum is no kink but a smooth basin (the propellant's end of the window, draw 653 of seed
//! 20261224), Brent refines the best such basin afterwards ([`Searcher::smooth_start`]).

use super::divert::{landing_slack_tol, landing_window};
use super::search::Searcher;
use super::solution::Solution;
use crate::problem::{Family, Problem};

/// Closest landings up to this far from the target get the kink search instead of Brent, m:
/// the dips' depths (1 to 17 m on the paper's sampler) matter most against the 1 % accuracy
/// below a few hundred metres. Up to 700 m the dips' bottoms can still fall a metre or more
/// each across tens of seconds toward a minimum no grid probe is near, which Brent from the
/// grid's minima never reaches (draw 620 of seed 20261233: bottoms 483.9, 483.2, 482.3 and
/// 479.9 m at 74, 84, 97 and 115 s, Brent stopping at 483.3 m; draw 138 of seed 20261232,
/// 500 m; draw 501 of seed 20261225, 661 m). It costs those diverts about 15 solves more
/// (`examples/divert_list`, seed 20261228: four between 400 and 700 m, 32 to 43 solves before,
/// 49 to 64 after). Above it, where about half of all diverts land, 1 % is 7 m or more, and
/// Brent stays.
pub(super) const KINK_MISS_M: f64 = 700.0;

/// The first round probes the kink of every bracket with an end within this fraction of the
/// best landing error (plus [`REGION_M`]), and of every other whose V bound (below) with
/// [`SLOPE`] is below the best: the bumps between the dips rise 10 % (draw 308 of seed
/// 20261224) to 60 % (draw 531 of seed 20261226: 29 to 47 m) above the bottoms.
const REGION_REL: f64 = 0.6;

/// See [`REGION_REL`], m.
const REGION_M: f64 = 2.0;

/// Later rounds take the arms' slope from neighbouring probes whose landing errors are both
/// within this fraction of the best (plus [`REGION_M`]): the dips' arms near the bottoms (8 to
/// 10 m/s on draw 136 of seed 20261233). The first round's wider region also holds the landing
/// window's walls, 20 to 40 m/s where the landing error climbs toward the window's ends; taken
/// as arms they made every wide bracket far from the best look as if it could hold a deeper dip,
/// and its probes took the budget before the bracket that held it (draws 136 of seed 20261233
/// and 78 of seed 20261232: slopes of 28 and 30 m/s, 64 and 61 solves, both over the bound).
/// Where no two neighbouring probes are that close to the best, the wider region's pairs give
/// the slope (draw 426 of seed 20261234: a narrow basin, 159.4 m between 232.6 and 220.6 m
/// probes 3 to 6 s away; from no pair at all the slope would be [`SLOPE_MIN`] and no bracket
/// beside the best would be searched, a divert 3.7 % over the dense grid's 154.3 m). Pairs on
/// a wall of the window ([`window_walls`]) count only where no other pair does: on a flat landing
/// error the 15 % region reaches the walls too.
const SLOPE_REGION_REL: f64 = 0.15;

/// The arm slope of the first round's V bound, m/s: a bracket of width w whose ends have
/// landing errors L_a and L_b can hold a dip no deeper than (L_a + L_b - slope w) / 2, the V of
/// this slope through both. Later rounds take [`SLOPE_SAFETY`] times the steepest slope between
/// neighbouring probes near the best ([`SLOPE_REGION_REL`]; the first round's probes sit near
/// kinks, so those are the arms' slopes), within [[`SLOPE_MIN`], [`SLOPE_MAX`]]: 2 to 15 m/s on
/// the draws `miss_curve` showed (1.5 m/s on the flat landing error of draw 314 of seed
/// 20261224, 12 to 15 m/s on draw 531 of seed 20261226), or [`SLOPE_SAFETY`] times the slope of
/// an arm falling into the bracket from its neighbour on the same piece (the same binding set)
/// when that is steeper (up to [`SLOPE_MAX`]): the V beside the window's end on draw 446 of
/// seed 20261227 falls 25 m/s a side, between two probes only a metre apart, 8.8 and 10.0 m,
/// with none steeper in the region yet. An arm from another piece is no slope of this one: draw
/// 69 of seed 20261228 took 60 solves instead of 40 with those counted.
const SLOPE: f64 = 6.0;

/// See [`SLOPE`].
const SLOPE_SAFETY: f64 = 1.5;

/// See [`SLOPE`], m/s.
const SLOPE_MIN: f64 = 1.0;

/// See [`SLOPE`], m/s.
const SLOPE_MAX: f64 = 30.0;

/// A bracket is searched while that bound is below the best landing error by more than this
/// fraction of the accuracy the divert is held to (max(1 %, 1 m) of the dense grid's minimum,
/// issue 15): a dip that might beat the best by less is not worth its solves.
const MARGIN_FRAC: f64 = 0.3;

/// Rounds of kink probes (each probes every open bracket's kink at once, lowest bound first, as
/// many as the solves left before [`FUEL_RESERVE`] allow). Capping the rounds at 6, 4 and 4
/// probes, the lowest bounds first, lost the deepest dip on 3 of 150 diverts (draws 308 and 638
/// of seed 20261224, 457 of 20261216): the bound ranks wide brackets first. Four rounds ended
/// before the bracket holding the deepest dip was split on draws 217 of seed 20261229 and 699
/// of seed 20261225 (`examples/divert_reference`); six cost 0.16 solves a divert more on seed
/// 20261228 (`examples/divert_list`, 43 diverts).
const KINK_ROUNDS: usize = 6;

/// Solves granted beyond `search.max_solves` at a kink round that wants more probes than the
/// room left, once the rounds have found a landing closer than the one they began from by more
/// than the accuracy the divert is held to (max(1 %, 1 m), issue 15), up to
/// `divert.extend_solves` in all: a landing error with V dips that deep has more of them, and
/// the search is closing in on them. The fuel minimisation after it keeps its reserve
/// ([`FUEL_RESERVE`]) within the extended budget. Draw 346 of seed 20261236 (bottoms of 12.6 to
/// 25 m between bumps of 40 to 90 m, the arms' slope at its cap from the third round on):
/// 25.59 m when the rounds began, 13.50 m in 60 solves where the budget stopped them, 11.29 m
/// with 16 more (the dense grid's 11.36 m; the divert 11.57 m in 76 solves). On the 114
/// diverts of `examples/divert_list` on seeds 20261228, 20261233 and 20261236 (400 draws each)
/// it fires on four: draw 346, and three that find no landing closer by more than 0.03 m (0.36
/// to 1.0 solves more a divert on each seed).
const KINK_EXTEND: usize = 8;

/// Solves kept for the fuel minimisation that follows (its first fuel solves and a few
/// two-point Brent rounds). It takes 5 to 7 on the diverts `examples/divert_probes` lists
/// (draws 136 and 620 of seed 20261233, 699 of 20261225); with 12 kept, the last kink round
/// of draws 699 of seed 20261225 and 142 of 20261229 had no room for the probe at the deepest
/// dip. With 8 the fuel minimisation is cut by `search.max_solves` a little more often: on
/// the 43 diverts of `divert_list -- 20261228 400`, 0.33 solves more on average and fuels
/// higher by at most 0.21 kg.
const FUEL_RESERVE: usize = 8;

/// A kink placed from two probes on one side is done once a probe lies this close to it, s (the
/// slack lines place it within about 0.02 s; on a 5 m/s arm that is 0.1 m).
const PLACED_S: f64 = 0.03;

/// A neighbouring dip ([`neighbour_dips`]) counts as explored once a miss probe lies within
/// this of its predicted final time, s. The prediction keeps the contact's time fixed while tf
/// moves; on draw 136 of seed 20261233 it falls 0.1 s (53.67 against 53.75 s) and 0.6 s (50.69
/// against 51.25 s) from the dense grid's bottoms.
const WALK_NEAR_S: f64 = 0.5;

/// Where the V dips beside a dip bottom `c` lie: at a bottom two neighbouring interior nodes k
/// and k + 1 bind, the trajectory's contact with the cone lying between them, at about
/// k tf / (N - 1) into the descent. That contact moves little with tf, so the next dip toward
/// a shorter tf is where node k + 1 reaches it, at tf k / (k + 1), and the next toward a longer
/// one where node k - 1 does, at tf k / (k - 1) (draw 136 of seed 20261233, `miss_curve`:
/// bottoms at 51.25, 53.75, 57.0 and 60.75 s, nodes 18 to 15 with 19 to 16, against 50.69,
/// 53.67 and 60.82 s predicted from 57.02 s). Empty when no two neighbouring interior nodes
/// bind.
fn neighbour_dips(c: &Contact) -> Vec<f64> {
    let n = c.gs.len() - 1;
    let Some(k) = c
        .set
        .windows(2)
        .find(|w| w[1] == w[0] + 1 && w[1] + 1 < n)
        .map(|w| w[0] as f64)
    else {
        return Vec::new();
    };
    let mut out = vec![c.tf * k / (k + 1.0)];
    if k > 1.0 {
        out.push(c.tf * k / (k - 1.0));
    }
    out
}

/// The interior glideslope contact of a closest landing (see the module doc).
#[derive(Debug, Clone)]
pub(super) struct Contact {
    /// Final time, s.
    tf: f64,
    /// Landing error, m.
    miss: f64,
    /// The normalised glideslope slack of every node (0 to N - 1), then the dry-mass slack
    /// (ln of the final over the dry mass) at index N: the propellant running out changes the
    /// landing error's piece as a joining node does (draw 156 of seed 20261227: the least
    /// landing error, 46.3 m at 128.5 s, is where the propellant starts to bind).
    gs: Vec<f64>,
    /// The binding set: the interior nodes (1 to N - 2; node N - 1 is the apex) and the dry
    /// mass (N) whose slack is within the keep masks' tolerance.
    set: Vec<usize>,
}

impl Contact {
    /// The indices of [`Self::gs`] that can join or leave the binding set: the interior nodes
    /// and the dry mass.
    fn movable(&self) -> impl Iterator<Item = usize> {
        let n = self.gs.len() - 1;
        (1..n.saturating_sub(1)).chain(std::iter::once(n))
    }

    /// Whether an interior glideslope node binds (the dry mass aside).
    fn touches_glideslope(&self) -> bool {
        self.set.iter().any(|&k| k + 1 < self.gs.len())
    }
}

/// The glideslope and propellant contact of a closest landing at `tf` with error `miss` (None
/// when the solution has no slacks).
pub(super) fn contact_of(problem: &Problem, tf: f64, miss: f64, sol: &Solution) -> Option<Contact> {
    let cat = problem.catalogue();
    let off = cat.offset(Family::Glideslope);
    let tol = landing_slack_tol(problem);
    let mut gs = sol.slacks.get(off..off + problem.n)?.to_vec();
    gs.push(*sol.slacks.get(cat.offset(Family::DryMass))?);
    let mut c = Contact {
        tf,
        miss,
        gs,
        set: Vec::new(),
    };
    c.set = c.movable().filter(|&k| c.gs[k] <= tol).collect();
    Some(c)
}

/// The indices of the local minima of `grid` (tf and landing error in tf order, +infinity
/// without a landing): finite, and no larger than either neighbour (a missing one counts as
/// +infinity).
pub(super) fn local_minima(grid: &[(f64, f64)]) -> impl Iterator<Item = usize> + '_ {
    let at = |i: Option<usize>| i.and_then(|i| grid.get(i)).map_or(f64::INFINITY, |g| g.1);
    (0..grid.len()).filter(move |&i| {
        let m = grid[i].1;
        m.is_finite() && m <= at(i.checked_sub(1)) && m <= at(Some(i + 1))
    })
}

/// Where the kink between neighbouring probes `a` and `b` (in tf order, binding sets
/// differing) lies, with `before` the probe before `a` and `after` the one after `b`: the zero
/// of a joining node's slack line through `before` and `a`, or of a leaving node's through `b`
/// and `after`, when it falls inside the bracket (true: placed); else interpolated in the
/// bracket (false). None when the sets are the same.
fn kink_of(
    before: Option<&Contact>,
    a: &Contact,
    b: &Contact,
    after: Option<&Contact>,
) -> Option<(f64, bool)> {
    // The nodes of `x`'s set that `y`'s lacks.
    let beyond = |x: &Contact, y: &Contact| -> Vec<usize> {
        x.set
            .iter()
            .copied()
            .filter(|k| !y.set.contains(k))
            .collect()
    };
    let (joins, leaves) = (beyond(b, a), beyond(a, b));
    let inside = |x: f64| x > a.tf && x < b.tf;
    // The zero of the line through (t0, s0) and (t1, s1).
    let zero = |t0: f64, s0: f64, t1: f64, s1: f64| t1 - s1 * (t1 - t0) / (s1 - s0);
    let w = b.tf - a.tf;
    if let Some(&j) = joins.iter().min_by(|&&x, &&y| a.gs[x].total_cmp(&a.gs[y])) {
        if let Some(p) = before.filter(|p| !p.set.contains(&j) && p.gs[j] > a.gs[j]) {
            let x = zero(p.tf, p.gs[j], a.tf, a.gs[j]);
            if inside(x) {
                return Some((x, true));
            }
        }
        // One side: the difference of the joining node's slack and a leaving one's, linear
        // in the bracket (the leaving node's slack grows slowly after the kink, so the zero is
        // kept at most three quarters of the way).
        let h_a = a.gs[j] - leaves.first().map_or(0.0, |&l| a.gs[l]);
        let h_b = b.gs[j] - leaves.first().map_or(0.0, |&l| b.gs[l]);
        let frac = if h_b < 0.0 && h_a > 0.0 {
            h_a / (h_a - h_b)
        } else {
            0.5
        };
        return Some((a.tf + frac.clamp(0.25, 0.75) * w, false));
    }
    let &l = leaves
        .iter()
        .min_by(|&&x, &&y| b.gs[x].total_cmp(&b.gs[y]))?;
    if let Some(q) = after.filter(|q| !q.set.contains(&l) && q.gs[l] > b.gs[l]) {
        let x = zero(q.tf, q.gs[l], b.tf, b.gs[l]);
        if inside(x) {
            return Some((x, true));
        }
    }
    Some((b.tf - 0.5 * w, false))
}

/// Where to probe a bracket whose ends share their binding set (no kink between them, so
/// [`kink_of`] has none) but which the probes fall into from both sides (`before` above `a`,
/// `after` above `b`, each on either piece): the landing error of one piece can be a smooth
/// valley as well as a bump, its bottom between the two (draw 157 of seed 20261229: nodes 6 and
/// 7 both binding from 107.6 to 108.9 s, 205.70 m at both ends, 204.39 m at 108.3 s, the dense
/// grid's minimum, which no kink bracket reaches). The vertex of the parabola through the
/// three lowest of the four, kept within the middle half of the bracket; never placed (a probe
/// there is done once it lies within half the tf tolerance). None unless both sides fall in.
fn basin_of(
    before: Option<&Contact>,
    a: &Contact,
    b: &Contact,
    after: Option<&Contact>,
) -> Option<(f64, bool)> {
    let (p, q) = (before?, after?);
    if a.set != b.set || p.miss <= a.miss || q.miss <= b.miss {
        return None;
    }
    // Of the outer two, the lower one with the bracket's ends.
    let o = if p.miss <= q.miss { p } else { q };
    let (x0, x1, x2) = if o.tf < a.tf {
        ((o.tf, o.miss), (a.tf, a.miss), (b.tf, b.miss))
    } else {
        ((a.tf, a.miss), (b.tf, b.miss), (o.tf, o.miss))
    };
    let (d1, d2) = (x1.0 - x0.0, x2.0 - x1.0);
    let (s1, s2) = ((x1.1 - x0.1) / d1, (x2.1 - x1.1) / d2);
    let curvature = (s2 - s1) / (d1 + d2);
    let w = b.tf - a.tf;
    let mid = 0.5 * (a.tf + b.tf);
    let x = if curvature > 0.0 {
        // The vertex: where the slope, s1 at the middle of [x0, x1] rising by 2 curvature a
        // second, is zero.
        0.5 * (x0.0 + x1.0) - s1 / (2.0 * curvature)
    } else {
        mid
    };
    let x = if x.is_finite() { x } else { mid };
    Some((x.clamp(a.tf + 0.25 * w, b.tf - 0.25 * w), false))
}

/// A local minimum of the landing error among the probes counts as a smooth basin (one Brent
/// may refine after the kink search) when it is within this fraction of the best: on draw 653
/// of seed 20261224 the last landing probe, 206.0 m against the best kink's 203.1 m, sat above
/// a smooth minimum of 201.4 m where the propellant limit ends the landing window.
const SMOOTH_REL: f64 = 0.05;

/// Local minima this close to a probe of the kink search are its, not a smooth basin's, s.
const KINK_NEAR_S: f64 = 1.0;

/// Where the slack of a free interior glideslope node or of the dry mass, falling toward an end
/// of the landing window, reaches zero before the window ends: for the contacts `c` (in tf
/// order) and the end's certified no-landing probe `beyond` (above the last contact when
/// `upper`, below the first otherwise), the zero of the line through the slacks of the two
/// contacts nearest that end, nearest the end's contact and more than `tol` inside the bracket.
/// None when no node's slack falls toward the end or its zero lies outside.
///
/// Why: the window's end is no local minimum of the probes, so neither Brent nor the kink
/// brackets (two landings) look between its last landing and the first probe without one, yet
/// a glideslope node joining there can pull the landing error down to a dip as deep as any,
/// even to the target (draw 446 of seed 20261227: landing errors 75.2 m at 111.1 s and none at
/// 120.5 s, node 6's slack falling to zero at 114.9 s, where the target is reachable).
fn window_end_kink(c: &[&Contact], beyond: f64, upper: bool, tol: f64) -> Option<f64> {
    let (a, p) = match (upper, c) {
        (true, [.., p, a]) | (false, [a, p, ..]) => (*a, *p),
        _ => return None,
    };
    let (lo, hi) = if upper {
        (a.tf + tol, beyond - tol)
    } else {
        (beyond + tol, a.tf - tol)
    };
    a.movable()
        .filter(|k| !a.set.contains(k) && p.gs[*k] > a.gs[*k])
        .map(|k| a.tf - a.gs[k] * (p.tf - a.tf) / (p.gs[k] - a.gs[k]))
        .filter(|&x| x > lo && x < hi)
        .min_by(|x, y| (x - a.tf).abs().total_cmp(&(y - a.tf).abs()))
}

/// Which pairs of neighbouring contacts `c` (in tf order; pair i is c[i], c[i + 1]) lie on a
/// wall of the landing window: the landing error falling all the way from the window's first
/// landing, or rising all the way to its last, to a low that is not the best landing's (at
/// `best_tf`; a run down to the best is the best's own basin, its arms the slope that counts).
/// A wall climbs steeper than the dips' arms near the best (14 to 40 m/s on the draws here and at
/// [`SLOPE_REGION_REL`]); taken as an arm it makes every wide bracket look as if it could hold a
/// deeper dip (draw 250 of seed 20261235: 14.3 m/s between 43.6 and 44.5 s, 194.8 and 182.9 m,
/// within 15 % of the best 170.4 m, on a landing error that varies 2 to 4 m/s across 44 to 120
/// s). A bracket on a wall still gets its own arm's slope (the V bound's local term).
fn window_walls(c: &[&Contact], best_tf: f64) -> Vec<bool> {
    let pairs = c.len().saturating_sub(1);
    let mut wall = vec![false; pairs];
    // The left run: c[0] down to c[j].
    let j = (0..pairs)
        .find(|&i| c[i + 1].miss >= c[i].miss)
        .unwrap_or(pairs);
    if c.get(j).is_some_and(|x| x.tf != best_tf) {
        wall[..j].iter_mut().for_each(|w| *w = true);
    }
    // The right run: c[k] up to the last.
    let k = (0..pairs)
        .rev()
        .find(|&i| c[i].miss >= c[i + 1].miss)
        .map_or(0, |i| i + 1);
    if c.get(k).is_some_and(|x| x.tf != best_tf) {
        wall[k..].iter_mut().for_each(|w| *w = true);
    }
    wall
}

impl Searcher<'_> {
    /// Whether the closest landing so far calls for the kink search (see the module doc): under
    /// [`KINK_MISS_M`], with an interior glideslope node binding.
    pub(super) fn kinks_apply(&self) -> bool {
        let Some(closest) = self.divert.closest.as_ref() else {
            return false;
        };
        closest.miss_m <= KINK_MISS_M
            && self
                .divert
                .contacts
                .iter()
                .any(|c| c.tf == closest.tf && c.touches_glideslope())
    }

    /// The glideslope and propellant contacts so far, in tf order.
    fn contacts_by_tf(&self) -> Vec<&Contact> {
        let mut c: Vec<&Contact> = self.divert.contacts.iter().collect();
        c.sort_by(|x, y| x.tf.total_cmp(&y.tf));
        c
    }

    /// Probes, at once, the [`window_end_kink`] of each end of the landing window that a
    /// certified no-landing probe bounds (every divert search, before Brent or the kink
    /// search: a target reachable there changes the verdict). True when one found the target
    /// reachable.
    pub(super) fn probe_window_ends(&mut self) -> bool {
        let tol = self.problem.config.divert.tf_tol_s;
        let (below, above) = landing_window(&self.divert.misses, &self.divert.no_landing_at);
        let c = self.contacts_by_tf();
        let tfs: Vec<f64> = [(above, true), (below, false)]
            .into_iter()
            .filter(|e| e.0.is_finite())
            .filter_map(|(beyond, upper)| window_end_kink(&c, beyond, upper, tol))
            .filter(|&x| !self.miss_probed_near(x, 0.5 * tol))
            .take(self.solves_left())
            .collect();
        if tfs.is_empty() || self.out_of_budget() {
            return false;
        }
        self.eval_misses(&tfs, usize::MAX);
        self.divert.reachable_at.is_some()
    }

    /// The kink search (see the module doc), in place of Brent on the landing error: its probes
    /// are recorded as miss probes, so the closest landing and the landing areas of the fuel
    /// minimisation take them in. True when a probe found the target reachable (the fuel search
    /// takes over). The final times it probed are appended to `probed`.
    pub(super) fn divert_kinks(&mut self, probed: &mut Vec<f64>) -> bool {
        let tol = self.problem.config.divert.tf_tol_s;
        // The best landing error when the kink search began.
        let start = self.divert.closest.as_ref().map(|c| c.miss_m);
        for round in 0..KINK_ROUNDS {
            let Some((best, best_tf)) = self.divert.closest.as_ref().map(|c| (c.miss_m, c.tf))
            else {
                return false;
            };
            // The accuracy the divert is held to (max(1 %, 1 m) of the landing error, issue 15).
            let accuracy = (0.01 * best).max(1.0);
            let limit = best - MARGIN_FRAC * accuracy;
            let region = best * (1.0 + REGION_REL) + REGION_M;
            let slope_region = best * (1.0 + SLOPE_REGION_REL) + REGION_M;
            let c = self.contacts_by_tf();
            let slope = if round == 0 {
                SLOPE
            } else {
                let walls = window_walls(&c, best_tf);
                // The steepest pair within `within` of the landing error (the walls' pairs only
                // with `walls`), None without one.
                let steepest = |within: f64, with_walls: bool| {
                    c.windows(2)
                        .zip(&walls)
                        .filter(|(_, wall)| with_walls || !**wall)
                        .map(|(w, _)| w)
                        .filter(|w| w[1].tf - w[0].tf >= tol)
                        .filter(|w| w[0].miss.max(w[1].miss) <= within)
                        .map(|w| (w[1].miss - w[0].miss).abs() / (w[1].tf - w[0].tf))
                        .reduce(f64::max)
                };
                let steepest = steepest(slope_region, false)
                    .or_else(|| steepest(region, false))
                    .or_else(|| steepest(slope_region, true))
                    .or_else(|| steepest(region, true));
                (SLOPE_SAFETY * steepest.unwrap_or(0.0)).clamp(SLOPE_MIN, SLOPE_MAX)
            };
            // The slope of the arm falling from `x` into the bracket end `y` on the same piece
            // (0 when it does not).
            let arm = |x: Option<&Contact>, y: &Contact| {
                x.filter(|x| x.set == y.set && x.miss > y.miss && (x.tf - y.tf).abs() >= tol)
                    .map_or(0.0, |x| (x.miss - y.miss) / (x.tf - y.tf).abs())
            };
            let mut wanted: Vec<(f64, f64)> = (0..c.len().saturating_sub(1))
                .filter_map(|i| {
                    let (a, b) = (c[i], c[i + 1]);
                    let before = i.checked_sub(1).map(|k| c[k]);
                    let after = c.get(i + 2).copied();
                    let slope = if round == 0 {
                        slope
                    } else {
                        let local = SLOPE_SAFETY * arm(before, a).max(arm(after, b));
                        slope.max(local.min(SLOPE_MAX))
                    };
                    let key = 0.5 * (a.miss + b.miss - slope * (b.tf - a.tf));
                    let near = round == 0 && a.miss.min(b.miss) <= region;
                    if b.tf - a.tf < tol || (key > limit && !near) {
                        return None;
                    }
                    let (x, placed) =
                        kink_of(before, a, b, after).or_else(|| basin_of(before, a, b, after))?;
                    let near = if placed { PLACED_S } else { 0.5 * tol };
                    (!self.miss_probed_near(x, near)).then_some((key, x))
                })
                .collect();
            wanted.sort_by(|x, y| x.0.total_cmp(&y.0));
            // The walk along the dips: the unexplored neighbours of the best landing's dip first
            // (see [`neighbour_dips`]), inside the landing probes' span.
            let (lo, hi) = (
                c.first().map_or(0.0, |x| x.tf),
                c.last().map_or(0.0, |x| x.tf),
            );
            let walk: Vec<f64> = c
                .iter()
                .find(|x| x.tf == best_tf)
                .into_iter()
                .flat_map(|x| neighbour_dips(x))
                .filter(|&x| x > lo && x < hi && !self.miss_probed_near(x, WALK_NEAR_S))
                .collect();
            wanted.retain(|w| walk.iter().all(|x| (x - w.1).abs() >= tol));
            // A search that has closed in on a dip deeper than its start's by more than the
            // accuracy held to, with more brackets wanted than room: more solves (`KINK_EXTEND`).
            let mut room = self.solves_left().saturating_sub(FUEL_RESERVE);
            if start.is_some_and(|s| s - best > accuracy) && walk.len() + wanted.len() > room {
                let max = self.problem.config.divert.extend_solves;
                self.granted = (self.granted + KINK_EXTEND).min(max);
                room = self.solves_left().saturating_sub(FUEL_RESERVE);
            }
            let tfs: Vec<f64> = walk
                .iter()
                .copied()
                .chain(wanted.iter().map(|w| w.1))
                .take(room)
                .collect();
            if tfs.is_empty() || self.out_of_budget() {
                return false;
            }
            self.eval_misses(&tfs, usize::MAX);
            probed.extend(&tfs);
            if self.divert.reachable_at.is_some() {
                return true;
            }
        }
        false
    }

    /// After the kink search: the best local minimum of the miss probes (tf and landing error)
    /// whose landing neighbours have its binding set (a neighbour without a landing, the window's
    /// end, counts as one), within [`SMOOTH_REL`] of the best landing error and not within
    /// [`KINK_NEAR_S`] of the kink search's probes `kinks`: a basin with no kink in it, which
    /// Brent refines. None when there is none.
    pub(super) fn smooth_start(&self, kinks: &[f64]) -> Option<(f64, f64)> {
        let best = self.divert.closest.as_ref()?.miss_m;
        let grid = self.misses_by_tf();
        let set_at = |t: f64| {
            self.divert
                .contacts
                .iter()
                .find(|c| c.tf == t)
                .map(|c| c.set.as_slice())
        };
        local_minima(&grid)
            .filter(|&i| {
                let (t, m) = grid[i];
                let smooth_beside = |n: Option<&(f64, f64)>| {
                    n.is_none_or(|&(tn, v)| !v.is_finite() || set_at(tn) == set_at(t))
                };
                m <= best * (1.0 + SMOOTH_REL)
                    && kinks.iter().all(|k| (k - t).abs() > KINK_NEAR_S)
                    && smooth_beside(i.checked_sub(1).map(|k| &grid[k]))
                    && smooth_beside(grid.get(i + 1))
            })
            .map(|i| grid[i])
            .min_by(|a, b| a.1.total_cmp(&b.1))
    }
}

#[cfg(test)]
mod tests;
