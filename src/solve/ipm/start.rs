//! The interior-point method's starting points: CVXOPT's least-squares point for a cold
//! start, and an earlier solution of the same shape pushed inside the cones for a warm one.
//! Apart from the iteration ([`super::Ipm::run`]) because they run once per solve.

use super::cones::{Cone, Scaling, min_eig};
use super::kkt::{Kkt, Work};
use super::{Ipm, IpmSolution, WARM_SHIFT, norm_inf};

impl Ipm<'_> {
    /// Shifts `v` into the interior of the cones (CVXOPT's starting point rule).
    fn shift_inside(cones: &[Cone], v: &mut [f64]) {
        let worst = cones
            .iter()
            .map(|c| -min_eig(c, &v[c.rows()]))
            .fold(f64::NEG_INFINITY, f64::max);
        let norm = norm_inf(v).max(1.0);
        if worst >= -1e-8 * norm {
            let t = 1.0 + worst.max(0.0);
            for c in cones {
                v[c.start] += t;
            }
        }
    }

    /// CVXOPT's starting point: the least-squares primal and dual at W = I, shifted inside the
    /// cones (`w` holds the identity scalings; `d*` are scratch).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn cold_start(
        &mut self,
        kkt: &mut Kkt,
        w: &[Scaling],
        work: &mut Work,
        dx: &mut [f64],
        dy: &mut [f64],
        dz: &mut [f64],
    ) {
        let p = self.p;
        kkt.factor(&p.cones, w);
        let zero_n = vec![0.0; p.q.len()];
        kkt.solve(p, w, (&zero_n, &p.be, &p.h), dx, dy, dz, work, 2);
        self.x.copy_from_slice(dx);
        self.s.iter_mut().zip(dz.iter()).for_each(|(s, z)| *s = -z);
        let mq: Vec<f64> = p.q.iter().map(|v| -v).collect();
        let (zero_e, zero_i) = (vec![0.0; p.be.len()], vec![0.0; p.h.len()]);
        kkt.solve(p, w, (&mq, &zero_e, &zero_i), dx, dy, dz, work, 2);
        self.y.copy_from_slice(dy);
        self.z.copy_from_slice(dz);
        Self::shift_inside(&p.cones, &mut self.s);
        Self::shift_inside(&p.cones, &mut self.z);
    }

    /// An earlier solution of the same shape, its slacks and duals pushed [`WARM_SHIFT`]
    /// inside the cones.
    pub(super) fn warm_start(&mut self, ws: &IpmSolution) {
        let p = self.p;
        self.x.copy_from_slice(&ws.x);
        for (e, &r) in p.eq_rows.iter().enumerate() {
            self.y[e] = ws.z[r];
        }
        for (i, &r) in p.ineq_rows.iter().enumerate() {
            self.z[i] = ws.z[r];
            self.s[i] = ws.s[r];
        }
        for c in &p.cones {
            for v in [&mut self.s, &mut self.z] {
                let e = min_eig(c, &v[c.rows()]);
                if e < WARM_SHIFT {
                    v[c.start] += WARM_SHIFT - e;
                }
            }
        }
    }
}
