//! The feature row of theta: the order and units in which datasets store theta and the models
//! read it.
//!
//! It lives with the problem, not with the dataset or the models, because both sides must agree
//! on it: the sampler writes rows in this order, the training script standardises them, and the
//! predictor feeds the same row to the ONNX graphs (whose manifest names these columns).

use super::Theta;

/// Column order and units of a theta row (the request's units).
pub const THETA_COLUMNS: [&str; 9] = [
    "engine_angle_deg",
    "glideslope_deg",
    "pointing_deg",
    "r0_x_m",
    "r0_y_m",
    "r0_z_m",
    "v0_x_mps",
    "v0_y_mps",
    "v0_z_mps",
];

/// theta as a row in [`THETA_COLUMNS`] order.
pub fn theta_row(t: &Theta) -> [f64; 9] {
    [
        t.engine_angle_deg,
        t.glideslope_deg,
        t.pointing_deg,
        t.r0[0],
        t.r0[1],
        t.r0[2],
        t.v0[0],
        t.v0[1],
        t.v0[2],
    ]
}
