//! Brent's bounded minimisation as a state machine (parabolic steps with golden-section
//! safeguards, as in `scipy.optimize.fminbound`): [`Brent::propose`] gives the next point to
//! evaluate, [`Brent::observe`] takes its value.
//!
//! Why a state machine and not a loop over a closure: the caller owns the evaluations. The
//! free-final-time search records every probe, checks its budget and deadline between them,
//! and the divert search runs several minimisations in lockstep (one from each basin of the
//! landing error), solving their proposals at once. Infeasible and failed probes are
//! +infinity; a parabolic step is only tried when the three points it interpolates are finite,
//! so such a probe costs a golden step, not the minimisation.

/// Golden-section fraction (3 - sqrt 5) / 2.
const CGOLD: f64 = 0.381_966_011_250_105_1;

/// One bounded minimisation in progress.
#[derive(Debug, Clone)]
pub struct Brent {
    /// The bracket.
    a: f64,
    b: f64,
    /// Best point, second best, previous second best, and their values.
    x: f64,
    w: f64,
    v: f64,
    fx: f64,
    fw: f64,
    fv: f64,
    /// Last step and the one before.
    d: f64,
    e: f64,
    /// Half the tolerance on the minimiser.
    tol1: f64,
}

impl Brent {
    /// A minimisation on (a, b) from the evaluated point x0 (value f0), to `tol` on x.
    pub fn new((a, b): (f64, f64), (x0, f0): (f64, f64), tol: f64) -> Self {
        Brent {
            a,
            b,
            x: x0,
            w: x0,
            v: x0,
            fx: f0,
            fw: f0,
            fv: f0,
            d: 0.0,
            e: 0.0,
            tol1: 0.5 * tol,
        }
    }

    /// The best point so far and its value.
    pub fn best(&self) -> (f64, f64) {
        (self.x, self.fx)
    }

    /// Whether `u` lies strictly inside the current bracket (an extra observation there keeps
    /// the bracket valid).
    pub fn inside(&self, u: f64) -> bool {
        self.a < u && u < self.b
    }

    /// The next point to evaluate, or None when converged: the bracket is within the
    /// tolerance of the best point, or the three best values agree within `ftol` (a negative
    /// `ftol` never stops it early). Each proposal is to be followed by [`Self::observe`].
    pub fn propose(&mut self, ftol: f64) -> Option<f64> {
        let (a, b, x, tol1) = (self.a, self.b, self.x, self.tol1);
        let xm = 0.5 * (a + b);
        let tol2 = 2.0 * tol1;
        let flat = (self.fx - self.fw).abs() <= ftol
            && (self.fx - self.fv).abs() <= ftol
            && self.x != self.w
            && self.w != self.v
            && self.x != self.v;
        if (x - xm).abs() <= tol2 - 0.5 * (b - a) || flat {
            return None;
        }
        let (mut d, mut e) = (self.d, self.e);
        let mut golden = true;
        if e.abs() > tol1 && self.fx.is_finite() && self.fw.is_finite() && self.fv.is_finite() {
            let r = (x - self.w) * (self.fx - self.fv);
            let mut q = (x - self.v) * (self.fx - self.fw);
            let mut p = (x - self.v) * q - (x - self.w) * r;
            q = 2.0 * (q - r);
            if q > 0.0 {
                p = -p;
            }
            q = q.abs();
            let etemp = e;
            if p.abs() < (0.5 * q * etemp).abs() && p > q * (a - x) && p < q * (b - x) {
                e = d;
                d = p / q;
                let u = x + d;
                if u - a < tol2 || b - u < tol2 {
                    d = tol1.copysign(xm - x);
                }
                golden = false;
            }
        }
        if golden {
            e = if x >= xm { a - x } else { b - x };
            d = CGOLD * e;
        }
        (self.d, self.e) = (d, e);
        Some(if d.abs() >= tol1 {
            x + d
        } else {
            x + tol1.copysign(d)
        })
    }

    /// The point it would propose after `u` (its last proposal) were `u` worse than every point
    /// so far (a golden step, mostly), or None when it would then stop: the divert phases solve
    /// it together with `u`, one round of two parallel solves, and hand both to
    /// [`Self::observe_with`].
    pub fn proposal_if_worse(&self, u: f64, ftol: f64) -> Option<f64> {
        let mut worse = self.clone();
        worse.observe(u, f64::INFINITY);
        worse.propose(ftol)
    }

    /// [`Self::observe`] of `fu` at the proposal `u`, then of `extra` (the point
    /// [`Self::proposal_if_worse`] gave and its value) only while it is still [`Self::inside`]
    /// the bracket: an extra observation there keeps the bracket valid, and the step history
    /// follows the proposals alone.
    pub fn observe_with(&mut self, (u, fu): (f64, f64), extra: Option<(f64, f64)>) {
        self.observe(u, fu);
        if let Some((v, fv)) = extra
            && self.inside(v)
        {
            self.observe(v, fv);
        }
    }

    /// The value `fu` at the point `u` the last [`Self::propose`] gave.
    pub fn observe(&mut self, u: f64, fu: f64) {
        let x = self.x;
        if fu <= self.fx {
            if u >= x {
                self.a = x;
            } else {
                self.b = x;
            }
            (self.v, self.fv, self.w, self.fw, self.x, self.fx) =
                (self.w, self.fw, self.x, self.fx, u, fu);
        } else {
            if u < x {
                self.a = u;
            } else {
                self.b = u;
            }
            if fu <= self.fw || self.w == x {
                (self.v, self.fv, self.w, self.fw) = (self.w, self.fw, u, fu);
            } else if fu <= self.fv || self.v == x || self.v == self.w {
                (self.v, self.fv) = (u, fu);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn minimise(f: impl Fn(f64) -> f64, bracket: (f64, f64), x0: f64, tol: f64) -> (f64, usize) {
        let mut m = Brent::new(bracket, (x0, f(x0)), tol);
        let mut evals = 0;
        while let Some(u) = m.propose(-1.0) {
            evals += 1;
            m.observe(u, f(u));
            assert!(evals < 200, "did not converge");
        }
        (m.best().0, evals)
    }

    #[test]
    fn finds_a_smooth_minimum_in_few_steps() {
        // (x - 2.3)^2 + 1 on (0, 10): parabolic steps land on it almost at once.
        let (x, evals) = minimise(|x| (x - 2.3).powi(2) + 1.0, (0.0, 10.0), 5.0, 1e-6);
        assert!((x - 2.3).abs() < 1e-5, "{x}");
        assert!(evals <= 12, "{evals}");
    }

    #[test]
    fn survives_infinite_values_with_golden_steps() {
        // Infinite right of 4 (infeasible tf), a kink at 3: golden steps still converge.
        let f = |x: f64| {
            if x > 4.0 {
                f64::INFINITY
            } else {
                (x - 3.0).abs()
            }
        };
        let (x, _) = minimise(f, (0.0, 10.0), 1.0, 1e-4);
        assert!((x - 3.0).abs() < 2e-4, "{x}");
    }

    #[test]
    fn a_flat_stretch_stops_it_early() {
        // Values within 1e-3 everywhere: three points agreeing ends it after a few probes.
        let f = |x: f64| 100.0 + 1e-5 * x;
        let mut m = Brent::new((0.0, 50.0), (25.0, f(25.0)), 1e-3);
        let mut evals = 0;
        while let Some(u) = m.propose(1e-3) {
            evals += 1;
            m.observe(u, f(u));
        }
        assert!(evals <= 3, "{evals}");
    }

    #[test]
    fn the_flat_rule_needs_three_distinct_points() {
        // Just worse left of the start (by less than the flat tolerance), a dip to the right.
        // The first probe (golden, leftward) agrees with the start; the start counted twice
        // must not make that three agreeing points (it did: draw 20 of seed 20261216 stopped
        // that way, 2.9 % above the dense grid's minimum).
        let f = |x: f64| {
            if x < 5.0 {
                100.05
            } else {
                100.0 - 25.0 * (x - 5.0)
            }
        };
        let mut m = Brent::new((0.0, 10.0), (5.0, f(5.0)), 1e-3);
        let mut evals = 0;
        while let Some(u) = m.propose(0.1) {
            evals += 1;
            m.observe(u, f(u));
            assert!(evals < 100);
        }
        assert!(m.best().1 < 60.0, "{:?} after {evals}", m.best());
    }
}
