//! Drawing theta around the nominal case, as the paper's data was made.
//!
//! Box sampler (default): each component is drawn uniformly and independently in a box
//! centred on the nominal theta; the paper mixed three box widths (problem.md), so each draw
//! first picks one of them. Sphere sampler (the paper's Algorithm 2): uniform in the ellipsoid
//! inscribed in the picked box, i.e. a uniform ball in coordinates scaled by the half-widths.
//! Every draw `i` of seed `s` has its own ChaCha8 stream (`seed = s`, `stream = i`), so a draw
//! does not depend on how many came before it, which thread made it, or how a run was split.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::problem::Theta;

/// Full widths of one sampling box around the nominal theta.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BoxWidths {
    /// Width of the three angles, degrees.
    pub angle_deg: f64,
    /// Width of each r0 component, m.
    pub position_m: f64,
    /// Width of each v0 component, m/s.
    pub velocity_mps: f64,
}

impl BoxWidths {
    /// The paper's three boxes (problem.md): 20 deg / 500 m / 200 m/s,
    /// 20 deg / 1000 m / 100 m/s and 10 deg / 100 m / 10 m/s.
    pub const PAPER: [BoxWidths; 3] = [
        BoxWidths {
            angle_deg: 20.0,
            position_m: 500.0,
            velocity_mps: 200.0,
        },
        BoxWidths {
            angle_deg: 20.0,
            position_m: 1000.0,
            velocity_mps: 100.0,
        },
        BoxWidths {
            angle_deg: 10.0,
            position_m: 100.0,
            velocity_mps: 10.0,
        },
    ];
}

/// Shape of the sampling region.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SamplerKind {
    /// Uniform in the box.
    Box,
    /// Uniform in the ellipsoid inscribed in the box (the paper's Algorithm 2).
    Sphere,
}

/// Draws theta uniformly in boxes (or their inscribed ellipsoids) around a centre.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ThetaSampler {
    /// Region shape.
    pub kind: SamplerKind,
    /// Box centre.
    pub centre: Theta,
    /// Boxes, one picked uniformly per draw.
    pub boxes: Vec<BoxWidths>,
    /// Seed of the run.
    pub seed: u64,
}

impl ThetaSampler {
    /// The paper's sampler: nominal centre, its three boxes mixed.
    pub fn paper(seed: u64) -> Self {
        ThetaSampler {
            kind: SamplerKind::Box,
            centre: Theta::nominal(),
            boxes: BoxWidths::PAPER.to_vec(),
            seed,
        }
    }

    /// Draw number `index` of this sampler (independent of every other draw).
    pub fn draw(&self, index: u64) -> Theta {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(index);
        let b = self.boxes[rng.random_range(0..self.boxes.len())];
        // Unit offsets in [-1/2, 1/2]^9 (box) or in the ball of radius 1/2 (sphere).
        let mut unit = [0.0f64; 9];
        match self.kind {
            SamplerKind::Box => unit.iter_mut().for_each(|x| *x = rng.random::<f64>() - 0.5),
            SamplerKind::Sphere => {
                // Gaussian direction (Box-Muller), radius U^(1/9): uniform in the 9-ball.
                for pair in unit.chunks_mut(2) {
                    let (u1, u2) = (1.0 - rng.random::<f64>(), rng.random::<f64>());
                    let rad = (-2.0 * u1.ln()).sqrt();
                    let ang = 2.0 * std::f64::consts::PI * u2;
                    pair[0] = rad * ang.cos();
                    if pair.len() > 1 {
                        pair[1] = rad * ang.sin();
                    }
                }
                let norm = unit
                    .iter()
                    .map(|x| x * x)
                    .sum::<f64>()
                    .sqrt()
                    .max(f64::MIN_POSITIVE);
                let radius = 0.5 * rng.random::<f64>().powf(1.0 / 9.0);
                unit.iter_mut().for_each(|x| *x *= radius / norm);
            }
        }
        let mut next = unit.into_iter();
        let mut around = |c: f64, w: f64| c + w * next.next().expect("nine components");
        let c = &self.centre;
        // Angles stay inside their valid ranges: cant in [0, 90), glideslope and pointing in (0, 90].
        let engine_angle_deg = around(c.engine_angle_deg, b.angle_deg).clamp(0.0, 89.999);
        let glideslope_deg = around(c.glideslope_deg, b.angle_deg).clamp(1e-3, 90.0);
        let pointing_deg = around(c.pointing_deg, b.angle_deg).clamp(1e-3, 90.0);
        let r0 = c.r0.iter().map(|&x| around(x, b.position_m)).collect();
        let v0 = c.v0.iter().map(|&x| around(x, b.velocity_mps)).collect();
        Theta {
            engine_angle_deg,
            glideslope_deg,
            pointing_deg,
            r0,
            v0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;

    #[test]
    fn draws_are_reproducible_and_independent_of_order() {
        let s = ThetaSampler::paper(11);
        let forward: Vec<Theta> = (0..20).map(|i| s.draw(i)).collect();
        let backward: Vec<Theta> = (0..20).rev().map(|i| s.draw(i)).collect();
        assert_eq!(forward, backward.into_iter().rev().collect::<Vec<_>>());
        assert_ne!(s.draw(0), s.draw(1));
        assert_ne!(s.draw(0), ThetaSampler::paper(12).draw(0));
    }

    #[test]
    fn sphere_draws_lie_in_the_inscribed_ellipsoid() {
        let s = ThetaSampler {
            kind: SamplerKind::Sphere,
            ..ThetaSampler::paper(5)
        };
        let c = Theta::nominal();
        let mut max_r: f64 = 0.0;
        for i in 0..2000 {
            let t = s.draw(i);
            // Radius in half-width units, for whichever box was picked: <= 1 for at least one.
            let r = BoxWidths::PAPER
                .iter()
                .map(|b| {
                    let a = [
                        t.engine_angle_deg - c.engine_angle_deg,
                        t.glideslope_deg - c.glideslope_deg,
                        t.pointing_deg - c.pointing_deg,
                    ];
                    let sq = a
                        .iter()
                        .map(|x| (x / (0.5 * b.angle_deg)).powi(2))
                        .sum::<f64>()
                        + (0..3)
                            .map(|k| ((t.r0[k] - c.r0[k]) / (0.5 * b.position_m)).powi(2))
                            .sum::<f64>()
                        + (0..3)
                            .map(|k| ((t.v0[k] - c.v0[k]) / (0.5 * b.velocity_mps)).powi(2))
                            .sum::<f64>();
                    sq.sqrt()
                })
                .fold(f64::INFINITY, f64::min);
            assert!(r <= 1.0 + 1e-9, "draw {i} at radius {r}");
            max_r = max_r.max(r);
        }
        // Uniform in a 9-ball puts most mass near the surface.
        assert!(max_r > 0.95);
    }

    #[test]
    fn draws_stay_in_the_paper_box_and_validate() {
        let cfg = Config::default();
        let s = ThetaSampler::paper(3);
        for i in 0..500 {
            let t = s.draw(i);
            assert!(t.validate(&cfg.limits).is_ok(), "{t:?}");
            assert!((0.0..=20.0).contains(&t.engine_angle_deg));
            assert!((70.0..=90.0).contains(&t.glideslope_deg));
            assert!((50.0..=70.0).contains(&t.pointing_deg));
            assert!((1500.0..=2500.0).contains(&t.r0[0]) && (500.0..=1500.0).contains(&t.r0[2]));
            assert!((-115.0..=85.0).contains(&t.v0[0]) && (-130.0..=70.0).contains(&t.v0[2]));
        }
    }
}
