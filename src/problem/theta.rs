//! theta: the request parameters of one landing problem, as they arrive on the wire.
//!
//! The JSON shape is a contract shared with every client:
//! `{"engine_angle_deg": 10, "glideslope_deg": 80, "pointing_deg": 60, "r0": [2000, 2000, 1000], "v0": [-15, -15, -30]}`.
//! Arrays are kept as `Vec` at this edge so that a wrong length is reported by
//! [`Theta::validate`] with the field named, instead of an anonymous serde message.

use serde::{Deserialize, Serialize};

use crate::config::LimitsConfig;

/// Request parameters, in the units of the field names (degrees, metres, m/s).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Theta {
    /// Engine cant angle phi, degrees; thrust bounds and mass flow scale with cos(phi).
    pub engine_angle_deg: f64,
    /// Glideslope half-angle from the vertical, degrees.
    pub glideslope_deg: f64,
    /// Thrust pointing limit from the vertical, degrees.
    pub pointing_deg: f64,
    /// Initial position in the landing frame (origin at the target, z up), m.
    pub r0: Vec<f64>,
    /// Initial velocity in the landing frame, m/s.
    pub v0: Vec<f64>,
}

/// An invalid theta: which field, and which rule it broke.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("invalid theta: `{field}` {rule}")]
pub struct ThetaError {
    /// JSON field name, e.g. `r0` or `glideslope_deg`.
    pub field: &'static str,
    /// Human-readable rule, e.g. `must be in (0, 90] degrees (got 95)`.
    pub rule: String,
}

/// A validated theta in SI units and radians, as the problem builder uses it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThetaSi {
    /// Engine cant angle, rad.
    pub engine_angle: f64,
    /// Glideslope half-angle, rad.
    pub glideslope: f64,
    /// Pointing limit, rad.
    pub pointing: f64,
    /// Initial position, m.
    pub r0: [f64; 3],
    /// Initial velocity, m/s.
    pub v0: [f64; 3],
}

impl Theta {
    /// The paper's nominal case (problem.md).
    pub fn nominal() -> Self {
        Theta {
            engine_angle_deg: 10.0,
            glideslope_deg: 80.0,
            pointing_deg: 60.0,
            r0: vec![2000.0, 2000.0, 1000.0],
            v0: vec![-15.0, -15.0, -30.0],
        }
    }

    /// Builds a wire theta from SI values in radians (datasets, tests).
    pub fn from_si(t: &ThetaSi) -> Self {
        Theta {
            engine_angle_deg: t.engine_angle.to_degrees(),
            glideslope_deg: t.glideslope.to_degrees(),
            pointing_deg: t.pointing.to_degrees(),
            r0: t.r0.to_vec(),
            v0: t.v0.to_vec(),
        }
    }

    /// Checks every field against its rule and converts to SI/radians.
    pub fn validate(&self, limits: &LimitsConfig) -> Result<ThetaSi, ThetaError> {
        let angle = |field: &'static str, v: f64, lo_open: bool, hi_open: bool| {
            let lo_ok = if lo_open { v > 0.0 } else { v >= 0.0 };
            let hi_ok = if hi_open { v < 90.0 } else { v <= 90.0 };
            if !v.is_finite() {
                return Err(ThetaError {
                    field,
                    rule: format!("must be finite (got {v})"),
                });
            }
            if lo_ok && hi_ok {
                Ok(v.to_radians())
            } else {
                let (l, h) = (
                    if lo_open { "(" } else { "[" },
                    if hi_open { ")" } else { "]" },
                );
                Err(ThetaError {
                    field,
                    rule: format!("must be in {l}0, 90{h} degrees (got {v})"),
                })
            }
        };
        let engine_angle = angle("engine_angle_deg", self.engine_angle_deg, false, true)?;
        let glideslope = angle("glideslope_deg", self.glideslope_deg, true, false)?;
        let pointing = angle("pointing_deg", self.pointing_deg, true, false)?;
        let vec3 = |field: &'static str, v: &[f64], max: f64, unit: &str| {
            if v.len() != 3 {
                return Err(ThetaError {
                    field,
                    rule: format!("must have exactly 3 components (got {})", v.len()),
                });
            }
            if let Some(bad) = v.iter().find(|x| !x.is_finite()) {
                return Err(ThetaError {
                    field,
                    rule: format!("must be finite (got {bad})"),
                });
            }
            let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            if norm > max {
                return Err(ThetaError {
                    field,
                    rule: format!("magnitude must be <= {max} {unit} (got {norm:.3})"),
                });
            }
            Ok([v[0], v[1], v[2]])
        };
        let r0 = vec3("r0", &self.r0, limits.r0_max_m, "m")?;
        let v0 = vec3("v0", &self.v0, limits.v0_max_mps, "m/s")?;
        Ok(ThetaSi {
            engine_angle,
            glideslope,
            pointing,
            r0,
            v0,
        })
    }
}
