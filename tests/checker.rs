//! The full-problem checker passes an optimal trajectory and catches an injected violation
//! of every family, one node at a time.

use tpdg::solve::{SearchOutcome, Solution, Trajectory, check, solve_free_tf};
use tpdg::{Config, Problem, Theta};

fn nominal() -> (Problem, Box<Solution>) {
    let cfg = Config::default();
    let p = Problem::new(&cfg, &Theta::nominal().validate(&cfg.limits).unwrap());
    let SearchOutcome::Optimal { solution, .. } = solve_free_tf(&p, None).outcome else {
        panic!("nominal is feasible")
    };
    (p, solution)
}

fn scale(v: [f64; 3], s: f64) -> [f64; 3] {
    [v[0] * s, v[1] * s, v[2] * s]
}

/// Applies `perturb` and asserts the checker fails with `family` among the failures.
fn assert_caught(p: &Problem, base: &Trajectory, family: &str, perturb: impl Fn(&mut Trajectory)) {
    let mut t = base.clone();
    perturb(&mut t);
    let rep = check(p, &t).expect("same shape");
    assert!(!rep.passed, "{family}: perturbation not caught");
    assert!(
        rep.failed.iter().any(|f| f == family),
        "{family} not among failures {:?}",
        rep.failed
    );
}

#[test]
fn optimal_trajectory_passes() {
    let (p, sol) = nominal();
    let rep = check(&p, &sol.trajectory).unwrap();
    assert!(rep.passed, "{rep:?}");
    assert!(rep.failed.is_empty());
}

#[test]
fn injected_violations_are_caught_per_family() {
    let (p, sol) = nominal();
    let base = &sol.trajectory;
    let k = 20; // an interior node
    assert_caught(&p, base, "thrust_lower_n", |t| {
        let mag = t.thrust_n[k].iter().map(|x| x * x).sum::<f64>().sqrt();
        t.thrust_n[k] = scale(t.thrust_n[k], 0.99 * p.rho_min / mag);
    });
    assert_caught(&p, base, "thrust_upper_n", |t| {
        let mag = t.thrust_n[k].iter().map(|x| x * x).sum::<f64>().sqrt();
        t.thrust_n[k] = scale(t.thrust_n[k], 1.01 * p.rho_max / mag);
    });
    assert_caught(&p, base, "tilt_deg", |t| {
        // Tilt the thrust 5 degrees past the pointing limit, same magnitude.
        let mag = t.thrust_n[k].iter().map(|x| x * x).sum::<f64>().sqrt();
        let a = p.theta.pointing + 5f64.to_radians();
        t.thrust_n[k] = [mag * a.sin(), 0.0, mag * a.cos()];
    });
    assert_caught(&p, base, "glideslope_m", |t| {
        // Push the node 1 m outside the +x facet.
        let h = p.glideslope_facets[0];
        let r = t.r_m[k];
        let d = 1.0 - (h.x * r[0] + h.y * r[1] + h.z * r[2]);
        t.r_m[k] = [r[0] + d * h.x, r[1] + d * h.y, r[2] + d * h.z];
    });
    assert_caught(&p, base, "velocity_mps", |t| {
        t.v_mps[k] = [p.v_max + 1.0, 0.0, 0.0];
    });
    assert_caught(&p, base, "dry_mass_kg", |t| {
        let n = t.mass_kg.len();
        t.mass_kg[n - 1] = p.m_dry - 1.0;
    });
    assert_caught(&p, base, "boundary_position_m", |t| {
        t.r_m[0][2] += 1.0;
    });
    assert_caught(&p, base, "boundary_position_m", |t| {
        let n = t.r_m.len();
        t.r_m[n - 1][0] = 0.5;
    });
    assert_caught(&p, base, "boundary_velocity_mps", |t| {
        t.v_mps[0][1] += 0.01;
    });
    assert_caught(&p, base, "boundary_mass_kg", |t| {
        t.mass_kg[0] += 0.1;
    });
    assert_caught(&p, base, "dynamics_position_m", |t| {
        t.r_m[k][0] += 0.05;
    });
    assert_caught(&p, base, "dynamics_velocity_mps", |t| {
        t.v_mps[k][2] += 0.01;
    });
    assert_caught(&p, base, "dynamics_mass_kg", |t| {
        t.mass_kg[k] += 0.05;
    });
}

#[test]
fn nan_is_never_accepted() {
    let (p, sol) = nominal();
    let mut t = sol.trajectory.clone();
    t.thrust_n[3][0] = f64::NAN;
    assert!(!check(&p, &t).unwrap().passed);
}

#[test]
fn wrong_shape_is_an_error_not_a_panic() {
    let (p, sol) = nominal();
    let mut t = sol.trajectory.clone();
    t.thrust_n.pop();
    assert!(check(&p, &t).is_err());
}
