//! Exact zero-order-hold discretisation of the rotating-frame translational dynamics.
//!
//! Continuous dynamics: r' = v, v' = g + u - omega x (omega x r) - 2 omega x v, z' = -alpha xi.
//! With u held constant on each interval, the (r, v) part is linear time-invariant with a
//! constant input g, so one matrix exponential of the augmented system
//! `[[A, B, g_col], [0, 0, 0]] * dt` gives A_d, B_d and the gravity term p_d exactly.
//! The log-mass row is decoupled and integrates exactly to z_{k+1} = z_k - alpha dt xi_k.

use nalgebra::{Matrix3, Matrix6, Matrix6x3, SMatrix, Vector3, Vector6};

use super::Problem;

/// Discrete-time dynamics over one interval of length `dt`:
/// `(r, v)_{k+1} = ad (r, v)_k + bd u_k + pd` and `z_{k+1} = z_k - alpha_dt xi_k`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Discretisation {
    /// Interval length, s.
    pub dt: f64,
    /// State transition of (r, v).
    pub ad: Matrix6<f64>,
    /// Input matrix of the acceleration u.
    pub bd: Matrix6x3<f64>,
    /// Constant (gravity) term.
    pub pd: Vector6<f64>,
    /// alpha * dt: log-mass decrease per unit xi over one interval.
    pub alpha_dt: f64,
}

fn skew(w: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -w.z, w.y, w.z, 0.0, -w.x, -w.y, w.x, 0.0)
}

impl Discretisation {
    /// Discretises `problem`'s dynamics for intervals of `dt` seconds.
    pub fn new(problem: &Problem, dt: f64) -> Self {
        let w = skew(&problem.omega);
        // Augmented state (r, v, u, 1): 10 x 10.
        let mut m = SMatrix::<f64, 10, 10>::zeros();
        m.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&Matrix3::identity());
        m.fixed_view_mut::<3, 3>(3, 0).copy_from(&(-(w * w)));
        m.fixed_view_mut::<3, 3>(3, 3).copy_from(&(-2.0 * w));
        m.fixed_view_mut::<3, 3>(3, 6)
            .copy_from(&Matrix3::identity());
        m.fixed_view_mut::<3, 1>(3, 9).copy_from(&problem.gravity);
        let e = (m * dt).exp();
        Discretisation {
            dt,
            ad: e.fixed_view::<6, 6>(0, 0).into_owned(),
            bd: e.fixed_view::<6, 3>(0, 6).into_owned(),
            pd: e.fixed_view::<6, 1>(0, 9).into_owned(),
            alpha_dt: problem.alpha * dt,
        }
    }

    /// Propagates (r, v) over one interval under acceleration `u`.
    pub fn step(&self, rv: &Vector6<f64>, u: &Vector3<f64>) -> Vector6<f64> {
        self.ad * rv + self.bd * u + self.pd
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::problem::Theta;

    fn problem(cfg: &Config) -> Problem {
        Problem::new(cfg, &Theta::nominal().validate(&cfg.limits).unwrap())
    }

    #[test]
    fn no_rotation_gives_the_double_integrator() {
        let mut cfg = Config::default();
        cfg.planet.rotation_period_s = f64::INFINITY; // omega = 0
        let p = problem(&cfg);
        let dt = 0.9;
        let d = Discretisation::new(&p, dt);
        let g = p.gravity;
        for i in 0..3 {
            for j in 0..6 {
                let a_rr = if j == i {
                    1.0
                } else if j == i + 3 {
                    dt
                } else {
                    0.0
                };
                let a_vv = if j == i + 3 { 1.0 } else { 0.0 };
                assert!((d.ad[(i, j)] - a_rr).abs() < 1e-14);
                assert!((d.ad[(i + 3, j)] - a_vv).abs() < 1e-14);
            }
            assert!((d.bd[(i, i)] - 0.5 * dt * dt).abs() < 1e-14);
            assert!((d.bd[(i + 3, i)] - dt).abs() < 1e-14);
            assert!((d.pd[i] - 0.5 * dt * dt * g[i]).abs() < 1e-14);
            assert!((d.pd[i + 3] - dt * g[i]).abs() < 1e-14);
        }
    }

    #[test]
    fn matches_fine_rk4_integration_with_rotation() {
        // Exaggerate omega so Coriolis and centrifugal terms are visible over one step.
        let mut cfg = Config::default();
        cfg.planet.rotation_period_s = 600.0;
        let p = problem(&cfg);
        let dt = 2.0;
        let d = Discretisation::new(&p, dt);
        let x0 = Vector6::new(100.0, -50.0, 800.0, 10.0, 3.0, -20.0);
        let u = Vector3::new(0.5, -0.2, 4.0);
        let f = |x: &Vector6<f64>| {
            let r = Vector3::new(x[0], x[1], x[2]);
            let v = Vector3::new(x[3], x[4], x[5]);
            let w = p.omega;
            let a = p.gravity + u - w.cross(&w.cross(&r)) - 2.0 * w.cross(&v);
            Vector6::new(v.x, v.y, v.z, a.x, a.y, a.z)
        };
        let steps = 2000;
        let h = dt / steps as f64;
        let mut x = x0;
        for _ in 0..steps {
            let k1 = f(&x);
            let k2 = f(&(x + k1 * (h / 2.0)));
            let k3 = f(&(x + k2 * (h / 2.0)));
            let k4 = f(&(x + k3 * h));
            x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        }
        let exact = d.step(&x0, &u);
        assert!((exact - x).norm() < 1e-9, "ZOH {exact} vs RK4 {x}");
        assert!((d.alpha_dt - p.alpha * dt).abs() < 1e-18);
    }
}
