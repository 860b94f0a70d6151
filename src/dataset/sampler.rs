//! Drawing theta around the nominal case, as the paper's data was made.
//!
//! Each component is drawn uniformly and independently in a box centred on the nominal theta;
//! the paper mixed three box widths (problem.md), so each draw first picks one of them.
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

/// Draws theta uniformly in boxes around a centre.
#[derive(Debug, Clone, PartialEq)]
pub struct ThetaSampler {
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
        let mut around = |c: f64, w: f64| c + w * (rng.random::<f64>() - 0.5);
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
