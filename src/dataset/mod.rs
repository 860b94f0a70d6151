//! Training data: drawing theta around the nominal case (and, with the sampler issue,
//! labelling them with full solves and storing them).

pub mod sampler;

pub use sampler::{BoxWidths, ThetaSampler};
