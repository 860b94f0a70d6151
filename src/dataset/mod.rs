//! Training data: drawing theta around the nominal case ([`sampler`]), the request
//! distributions the service is judged on, in-flight re-planning states included
//! ([`distribution`]), labelling each draw
//! with the full search in parallel, sharded and resumable runs ([`run`]), the `.npz` +
//! manifest format numpy and PyTorch read directly ([`store`]), and summaries ([`stats`]).

pub mod distribution;
pub mod run;
pub mod sampler;
pub mod stats;
pub mod store;

pub use distribution::{Distribution, Draw, Drawer};
pub use run::{SampleOptions, config_hash, merge, sample};
pub use sampler::{BoxWidths, SamplerKind, ThetaSampler};
pub use store::{Counts, Manifest, Samples, Shard, StoreError};
