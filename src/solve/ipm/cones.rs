//! The cone algebra of the interior-point method: Nesterov-Todd scaling, the Jordan (arrow)
//! product and its inverse, and the largest step that stays inside a cone, for the two cones
//! the landing problem's inequalities use (nonnegative rays and second-order cones).
//!
//! Conventions follow Vandenberghe's CVXOPT notes and ECOS (Domahidi, Chu, Boyd 2013): for a
//! primal slack `s` and dual `z` inside a cone, the scaling `W` (symmetric) satisfies
//! `W z = W^-1 s = lambda`; for a second-order cone `W = eta * Wbar` with `Wbar` the hyperbolic
//! rotation built from the scaling point `wbar` (`wbar' J wbar = 1`).

/// One inequality cone: a nonnegative ray (dimension 1) or a second-order cone
/// `{(t, x): |x| <= t}` of dimension `dim`, over rows `start..start + dim` of the inequality
/// block.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Cone {
    /// First row within the inequality block.
    pub start: usize,
    /// Rows (1 for a nonnegative ray).
    pub dim: usize,
    /// Second-order cone (else nonnegative ray).
    pub soc: bool,
}

impl Cone {
    /// The cone's rows.
    pub fn rows(&self) -> std::ops::Range<usize> {
        self.start..self.start + self.dim
    }
}

/// The Nesterov-Todd scaling of one cone at the current `(s, z)`.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Scaling {
    /// Ray: W = eta. Second-order cone: W = eta * Wbar.
    pub eta: f64,
    /// The scaling point wbar (second-order cones; at most 4 entries here).
    pub w: [f64; MAX_SOC],
}

/// Largest second-order cone the assembler writes (thrust norm and velocity: 4 rows).
pub(super) const MAX_SOC: usize = 4;

/// `x0^2 - |x1|^2`.
fn jnorm2(x: &[f64]) -> f64 {
    x[0] * x[0] - x[1..].iter().map(|v| v * v).sum::<f64>()
}

impl Scaling {
    /// W = I (the starting point's least-squares problems), for either kind of cone.
    pub fn identity() -> Scaling {
        let mut w = [0.0; MAX_SOC];
        w[0] = 1.0;
        Scaling { eta: 1.0, w }
    }

    /// The sign of `w1` in `W^2` (`inverse`: `J w`) and the factor `eta^2` (or `eta^-2`).
    fn sign_scale(&self, inverse: bool) -> (f64, f64) {
        let e2 = self.eta * self.eta;
        if inverse { (-1.0, 1.0 / e2) } else { (1.0, e2) }
    }

    /// The scaling of a cone at `(s, z)`, both strictly inside it; `None` when they are not.
    pub fn new(cone: &Cone, s: &[f64], z: &[f64]) -> Option<Scaling> {
        if !cone.soc {
            let (s, z) = (s[0], z[0]);
            return (s > 0.0 && z > 0.0).then(|| Scaling {
                eta: (s / z).sqrt(),
                w: [0.0; MAX_SOC],
            });
        }
        let (ss, zz) = (jnorm2(s), jnorm2(z));
        if !(ss > 0.0 && zz > 0.0 && s[0] > 0.0 && z[0] > 0.0) {
            return None;
        }
        let (sn, zn) = (ss.sqrt(), zz.sqrt());
        let dot: f64 = s.iter().zip(z).map(|(a, b)| a * b).sum::<f64>() / (sn * zn);
        let gamma = ((1.0 + dot) / 2.0).sqrt();
        let mut w = [0.0; MAX_SOC];
        w[0] = (s[0] / sn + z[0] / zn) / (2.0 * gamma);
        for i in 1..cone.dim {
            w[i] = (s[i] / sn - z[i] / zn) / (2.0 * gamma);
        }
        Some(Scaling {
            eta: (ss / zz).sqrt().sqrt(),
            w,
        })
    }

    /// `out = W v` (`inverse`: `W^-1 v`).
    pub fn apply(&self, cone: &Cone, v: &[f64], out: &mut [f64], inverse: bool) {
        if !cone.soc {
            out[0] = if inverse {
                v[0] / self.eta
            } else {
                v[0] * self.eta
            };
            return;
        }
        let p = cone.dim;
        let w = &self.w;
        let w1v1: f64 = (1..p).map(|i| w[i] * v[i]).sum();
        let (sign, scale) = if inverse {
            (-1.0, 1.0 / self.eta)
        } else {
            (1.0, self.eta)
        };
        let c = sign * v[0] + w1v1 / (1.0 + w[0]);
        out[0] = scale * (w[0] * v[0] + sign * w1v1);
        for i in 1..p {
            out[i] = scale * (v[i] + c * w[i]);
        }
    }

    /// `out = W^2 v` (`inverse`: `W^-2 v`), in closed form: `W^2 = eta^2 (2 w w' - J)` and
    /// `W^-2 = eta^-2 (2 (J w)(J w)' - J)`.
    #[inline]
    pub fn apply2(&self, cone: &Cone, v: &[f64], out: &mut [f64], inverse: bool) {
        if !cone.soc {
            let e2 = self.eta * self.eta;
            out[0] = if inverse { v[0] / e2 } else { v[0] * e2 };
            return;
        }
        let (sign, scale) = self.sign_scale(inverse);
        let (w, p) = (&self.w, cone.dim);
        // (J w)' v = w0 v0 - w1' v1 (inverse) or w' v.
        let mut wv = w[0] * v[0];
        for i in 1..p {
            wv += sign * w[i] * v[i];
        }
        out[0] = scale * (2.0 * w[0] * wv - v[0]);
        for i in 1..p {
            out[i] = scale * (2.0 * sign * w[i] * wv + v[i]);
        }
    }

    /// The dense `W^2` (`inverse`: `W^-2`) of the cone, row-major `dim x dim`.
    pub fn square(&self, cone: &Cone, inverse: bool) -> [[f64; MAX_SOC]; MAX_SOC] {
        let mut m = [[0.0; MAX_SOC]; MAX_SOC];
        let (sign, scale) = self.sign_scale(inverse);
        if !cone.soc {
            m[0][0] = scale;
            return m;
        }
        let (w, p) = (&self.w, cone.dim);
        let jw = |i: usize| if i == 0 { w[0] } else { sign * w[i] };
        for i in 0..p {
            for j in 0..p {
                let jij = if i != j {
                    0.0
                } else if i == 0 {
                    1.0
                } else {
                    -1.0
                };
                m[i][j] = scale * (2.0 * jw(i) * jw(j) - jij);
            }
        }
        m
    }
}

/// The Jordan product `u o v` (rays: the product; second-order cones: `(u'v, u0 v1 + v0 u1)`).
pub(super) fn jordan(cone: &Cone, u: &[f64], v: &[f64], out: &mut [f64]) {
    if !cone.soc {
        out[0] = u[0] * v[0];
        return;
    }
    out[0] = u.iter().zip(v).map(|(a, b)| a * b).sum();
    for i in 1..cone.dim {
        out[i] = u[0] * v[i] + v[0] * u[i];
    }
}

/// Solves `lambda o u = d` for `u` (`lambda` strictly inside the cone).
pub(super) fn jordan_solve(cone: &Cone, lambda: &[f64], d: &[f64], out: &mut [f64]) {
    if !cone.soc {
        out[0] = d[0] / lambda[0];
        return;
    }
    let l0 = lambda[0];
    let l1d1: f64 = (1..cone.dim).map(|i| lambda[i] * d[i]).sum();
    let u0 = (l0 * d[0] - l1d1) / jnorm2(lambda);
    out[0] = u0;
    for i in 1..cone.dim {
        out[i] = (d[i] - lambda[i] * u0) / l0;
    }
}

/// The largest `alpha` in `(0, cap]` with `x + alpha d` in the cone (`x` inside it).
pub(super) fn max_step(cone: &Cone, x: &[f64], d: &[f64], cap: f64) -> f64 {
    if !cone.soc {
        return if d[0] < 0.0 {
            cap.min(-x[0] / d[0])
        } else {
            cap
        };
    }
    // x + alpha d leaves the cone where (x0 + a d0)^2 - |x1 + a d1|^2 = 0: a quadratic
    // a t^2 + b t + c with c > 0; its smallest positive root (a continuous path from inside
    // the cone cannot reach the negative cone without crossing it).
    let a = jnorm2(d);
    let b = 2.0 * (x[0] * d[0] - (1..cone.dim).map(|i| x[i] * d[i]).sum::<f64>());
    let c = jnorm2(x).max(0.0);
    let disc = b * b - 4.0 * a * c;
    if (a > 0.0 && b > 0.0) || disc < 0.0 {
        return cap;
    }
    let t = if b >= 0.0 {
        -b - disc.sqrt()
    } else {
        -b + disc.sqrt()
    };
    let r1 = if t != 0.0 { 2.0 * c / t } else { f64::INFINITY };
    let r2 = if a != 0.0 {
        t / (2.0 * a)
    } else {
        f64::INFINITY
    };
    let pos = |r: f64| if r > 0.0 { r } else { f64::INFINITY };
    cap.min(pos(r1)).min(pos(r2))
}

/// The smallest eigenvalue of `x` in its cone (ray: `x`; second-order cone: `x0 - |x1|`),
/// negative when `x` lies outside.
pub(super) fn min_eig(cone: &Cone, x: &[f64]) -> f64 {
    if !cone.soc {
        return x[0];
    }
    x[0] - x[1..].iter().map(|v| v * v).sum::<f64>().sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    const SOC: Cone = Cone {
        start: 0,
        dim: 4,
        soc: true,
    };

    #[test]
    fn nt_scaling_maps_z_and_s_to_the_same_point() {
        let s = [3.0, 1.0, -0.5, 2.0];
        let z = [2.0, -0.3, 0.8, 1.1];
        let w = Scaling::new(&SOC, &s, &z).unwrap();
        let (mut wz, mut wis) = ([0.0; 4], [0.0; 4]);
        w.apply(&SOC, &z, &mut wz, false);
        w.apply(&SOC, &s, &mut wis, true);
        for i in 0..4 {
            assert!((wz[i] - wis[i]).abs() < 1e-12, "{wz:?} vs {wis:?}");
        }
        // W^-1 undoes W.
        let mut back = [0.0; 4];
        w.apply(&SOC, &wz, &mut back, true);
        for i in 0..4 {
            assert!((back[i] - z[i]).abs() < 1e-12);
        }
        // W^2 z = s.
        let mut w2z = [0.0; 4];
        w.apply2(&SOC, &z, &mut w2z, false);
        for i in 0..4 {
            assert!((w2z[i] - s[i]).abs() < 1e-12);
        }
    }

    #[test]
    fn closed_form_squares_match_applying_twice() {
        let s = [3.0, 1.0, -0.5, 2.0];
        let z = [2.0, -0.3, 0.8, 1.1];
        let w = Scaling::new(&SOC, &s, &z).unwrap();
        let v = [0.7, -1.2, 0.4, 2.5];
        for inverse in [false, true] {
            let (mut t, mut twice, mut once) = ([0.0; 4], [0.0; 4], [0.0; 4]);
            w.apply(&SOC, &v, &mut t, inverse);
            w.apply(&SOC, &t, &mut twice, inverse);
            w.apply2(&SOC, &v, &mut once, inverse);
            let m = w.square(&SOC, inverse);
            for i in 0..4 {
                let mv: f64 = (0..4).map(|j| m[i][j] * v[j]).sum();
                assert!((twice[i] - once[i]).abs() < 1e-12 * (1.0 + twice[i].abs()));
                assert!((twice[i] - mv).abs() < 1e-12 * (1.0 + twice[i].abs()));
            }
        }
    }

    #[test]
    fn jordan_solve_inverts_the_product() {
        let l = [2.0, 0.5, -0.7, 1.0];
        let u = [0.3, -1.0, 2.0, 0.1];
        let mut d = [0.0; 4];
        jordan(&SOC, &l, &u, &mut d);
        let mut back = [0.0; 4];
        jordan_solve(&SOC, &l, &d, &mut back);
        for i in 0..4 {
            assert!((back[i] - u[i]).abs() < 1e-12);
        }
    }

    #[test]
    fn max_step_stops_on_the_cone_boundary() {
        let x = [2.0, 0.5, 0.0, 0.0];
        let d = [-1.0, 1.0, 0.3, 0.0];
        let a = max_step(&SOC, &x, &d, 10.0);
        let y: Vec<f64> = x.iter().zip(&d).map(|(x, d)| x + a * d).collect();
        assert!(min_eig(&SOC, &y).abs() < 1e-12, "{y:?}");
        let inside: Vec<f64> = x.iter().zip(&d).map(|(x, d)| x + 0.99 * a * d).collect();
        assert!(min_eig(&SOC, &inside) > 0.0);
        // A direction into the cone is capped.
        assert_eq!(max_step(&SOC, &x, &[1.0, 0.0, 0.0, 0.0], 1.0), 1.0);
    }
}
