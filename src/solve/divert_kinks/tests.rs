//! Unit tests of the kink search's placement rules, on contacts taken from `miss_curve`.

use super::{Contact, basin_of, kink_of, neighbour_dips, window_end_kink, window_walls};

/// A contact at `tf` of 20 nodes and the dry mass (index 20) whose slacks `slacks` (index,
/// slack) are as given, every other one at 0.01, binding where the slack is under 1e-6.
fn contact(tf: f64, slacks: &[(usize, f64)]) -> Contact {
    let mut gs = vec![0.01; 21];
    for &(k, s) in slacks {
        gs[k] = s;
    }
    let mut c = Contact {
        tf,
        miss: 0.0,
        gs,
        set: Vec::new(),
    };
    c.set = c.movable().filter(|&k| c.gs[k] <= 1e-6).collect();
    c
}

#[test]
fn a_join_is_placed_where_the_joining_nodes_slack_line_reaches_zero() {
    // Draw 638 of seed 20261224 (`miss_curve`): node 7's slack 6.31e-4 at 104 s and
    // 1.53e-4 at 105 s while node 8 binds; node 7 binds at 105.75 s. The dense grid's
    // bottom is at 105.31 s.
    let before = contact(104.0, &[(7, 6.31e-4), (8, 0.0)]);
    let a = contact(105.0, &[(7, 1.53e-4), (8, 0.0)]);
    let b = contact(105.75, &[(7, 0.0), (8, 1.58e-5)]);
    let (x, placed) = kink_of(Some(&before), &a, &b, None).expect("a kink");
    assert!(placed && (x - 105.32).abs() < 0.02, "{x}");
    // Without the probe before: interpolated inside the bracket, not placed.
    let (x, placed) = kink_of(None, &a, &b, None).expect("a kink");
    assert!(!placed && x > 105.0 && x < 105.75, "{x}");
    // The same sets: no kink.
    assert!(kink_of(None, &a, &before, None).is_none());
}

#[test]
fn the_dips_beside_a_bottom_lie_where_the_next_nodes_reach_its_contact() {
    // Draw 136 of seed 20261233 (`miss_curve`, 50 nodes): nodes 16 and 17 bind at the
    // bottom at 57.02 s; the dense grid's neighbouring bottoms are at 53.75 s (nodes 17 and
    // 18) and 60.75 s (15 and 16).
    let mut c = contact(57.02, &[]);
    c.gs = vec![0.01; 51];
    c.gs[16] = 0.0;
    c.gs[17] = 0.0;
    c.gs[49] = 0.0;
    c.set = vec![16, 17];
    let dips = neighbour_dips(&c);
    assert_eq!(dips.len(), 2);
    assert!((dips[0] - 57.02 * 16.0 / 17.0).abs() < 1e-9 && (dips[0] - 53.75).abs() < 0.1);
    assert!((dips[1] - 57.02 * 16.0 / 15.0).abs() < 1e-9 && (dips[1] - 60.75).abs() < 0.1);
    // One interior node, or two apart, or a node with the dry mass: no bottom, no walk.
    c.set = vec![17];
    assert!(neighbour_dips(&c).is_empty());
    c.set = vec![15, 17];
    assert!(neighbour_dips(&c).is_empty());
    c.set = vec![48, 50];
    assert!(neighbour_dips(&c).is_empty());
    // Node 1 with node 2: only the shorter side (node 0 is the start, never a contact).
    c.set = vec![1, 2];
    assert_eq!(neighbour_dips(&c), vec![57.02 * 0.5]);
}

#[test]
fn a_valley_inside_one_piece_is_probed_at_its_parabolas_vertex() {
    // Draw 157 of seed 20261229 (`divert_probes`, `miss_curve`): nodes 6 and 7 bind at both
    // 107.632 and 108.867 s (205.698 and 205.695 m), the probes beside them are higher
    // (209.694 m at 106.051 s, 207.722 m at 109.658 s), and the dense grid's bottom is
    // 204.39 m near 108.3 s.
    let at = |tf: f64, miss: f64, slacks: &[(usize, f64)]| {
        let mut c = contact(tf, slacks);
        c.miss = miss;
        c
    };
    let p = at(106.051, 209.694, &[(7, 0.0)]);
    let a = at(107.632, 205.698, &[(6, 0.0), (7, 0.0)]);
    let b = at(108.867, 205.695, &[(6, 0.0), (7, 0.0)]);
    let q = at(109.658, 207.722, &[(6, 0.0)]);
    assert!(
        kink_of(Some(&p), &a, &b, Some(&q)).is_none(),
        "no kink inside"
    );
    let (x, placed) = basin_of(Some(&p), &a, &b, Some(&q)).expect("a valley");
    // The parabola through 107.632, 108.867 and 109.658 s (the lower side) has its vertex at
    // 108.25 s.
    assert!(!placed && (x - 108.25).abs() < 0.01, "{x}");
    // A side that does not fall into the bracket, a missing side, or a kink: none.
    let flat = at(109.658, 205.0, &[(6, 0.0)]);
    assert!(basin_of(Some(&p), &a, &b, Some(&flat)).is_none());
    assert!(basin_of(None, &a, &b, Some(&q)).is_none());
    assert!(basin_of(Some(&p), &a, &q, None).is_none());
}

#[test]
fn a_drop_is_placed_where_the_leaving_nodes_slack_line_leaves_zero() {
    // Nodes 5 and 6 bind at 108 s; from about 109.2 s node 6 lifts off, its slack growing
    // by 1e-4 a second.
    let a = contact(108.0, &[(5, 0.0), (6, 0.0)]);
    let b = contact(110.0, &[(5, 0.0), (6, 0.8e-4)]);
    let after = contact(111.0, &[(5, 0.0), (6, 1.8e-4)]);
    let (x, placed) = kink_of(None, &a, &b, Some(&after)).expect("a kink");
    assert!(placed && (x - 109.2).abs() < 1e-9, "{x}");
    // A line that would place it outside the bracket: the middle instead.
    let far = contact(111.0, &[(5, 0.0), (6, 0.85e-4)]);
    let (x, placed) = kink_of(None, &a, &b, Some(&far)).expect("a kink");
    assert!(!placed && (x - 109.0).abs() < 1e-9, "{x}");
}

#[test]
fn a_windows_end_is_probed_where_a_falling_slack_reaches_zero() {
    // Draw 446 of seed 20261227: node 6's slack 2.85e-3 at 108 s and 1.65e-3 at 111 s
    // while node 7 binds; no landing at 120.5 s. The line reaches zero at 115.125 s.
    let p = contact(108.0, &[(6, 2.85e-3), (7, 0.0), (8, 0.02)]);
    let a = contact(111.0, &[(6, 1.65e-3), (7, 0.0), (8, 0.03)]);
    let x = window_end_kink(&[&p, &a], 120.5, true, 0.01).expect("a kink");
    assert!((x - 115.125).abs() < 1e-9, "{x}");
    // Beyond the first no-landing probe: nothing to probe.
    assert!(window_end_kink(&[&p, &a], 114.0, true, 0.01).is_none());
    // The lower end, mirrored: slacks falling as tf decreases toward no landing at 90 s.
    let a = contact(100.0, &[(6, 1.65e-3), (7, 0.0)]);
    let q = contact(103.0, &[(6, 2.85e-3), (7, 0.0)]);
    let x = window_end_kink(&[&a, &q], 90.0, false, 0.01).expect("a kink");
    assert!((x - 95.875).abs() < 1e-9, "{x}");
    // The propellant (index 20) running out counts as a node joining.
    let p = contact(119.5, &[(20, 0.016)]);
    let a = contact(124.5, &[(20, 0.007)]);
    let x = window_end_kink(&[&p, &a], 138.9, true, 0.01).expect("a kink");
    assert!((x - 128.389).abs() < 1e-3, "{x}");
    // Every free slack rising toward the end: none.
    let p = contact(108.0, &[(6, 1.0e-3), (20, 0.005)]);
    let a = contact(111.0, &[(6, 2.0e-3), (20, 0.006)]);
    assert!(window_end_kink(&[&p, &a], 120.5, true, 0.01).is_none());
}

#[test]
fn the_runs_down_from_the_windows_ends_are_walls_unless_they_reach_the_best() {
    // Draw 250 of seed 20261235 (`divert_probes`): the landing error falls from 1606.6 m at
    // 24.3 s to 176.6 m at 53.2 s, varies 2 to 4 m/s between 175 and 185 m up to 110.5 s (the
    // best, 170.4 m), and rises from there to 191.9 m at 119.8 s, the window's last landing.
    let at = |tf: f64, miss: f64| {
        let mut c = contact(tf, &[]);
        c.miss = miss;
        c
    };
    let probes = [
        at(24.336, 1606.576),
        at(34.102, 834.632),
        at(43.646, 194.758),
        at(44.480, 182.852),
        at(53.191, 176.581),
        at(54.989, 180.952),
        at(72.279, 176.953),
        at(91.368, 180.457),
        at(110.456, 170.403),
        at(114.032, 179.115),
        at(119.772, 191.856),
    ];
    let c: Vec<&Contact> = probes.iter().collect();
    // The left run (pairs 0 to 3, down to 53.2 s, not the best) is a wall; the right run from
    // the best (pairs 8 and 9) is the best's own basin.
    let walls = window_walls(&c, 110.456);
    assert_eq!(
        walls,
        [
            true, true, true, true, false, false, false, false, false, false
        ]
    );
    // With the best at 53.2 s instead, the left run is its basin and the right one, rising from
    // 110.5 s, a wall.
    let walls = window_walls(&c, 53.191);
    assert_eq!(
        walls,
        [
            false, false, false, false, false, false, false, false, true, true
        ]
    );
    // One contact: no pair, no wall.
    assert!(window_walls(&c[..1], 24.336).is_empty());
}
