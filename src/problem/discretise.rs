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
        m.fixed_view_mut::<3, 3>(0, 3).copy_from(&Matrix3::identity());
        m.fixed_view_mut::<3, 3>(3, 0).copy_from(&(-(w * w)));
        m.fixed_view_mut::<3, 3>(3, 3).copy_from(&(-2.0 * w));
        m.fixed_view_mut::<3, 3>(3, 6).copy_from(&Matrix3::identity());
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
