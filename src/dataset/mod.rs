//! Training data: drawing theta around the nominal case ([`sampler`]), labelling each draw
//! with the full search in parallel, sharded and resumable runs ([`run`]), the `.npz` +
//! manifest format numpy and PyTorch read directly ([`store`]), and summaries ([`stats`]).

pub mod run;
pub mod sampler;
pub mod stats;
pub mod store;

pub use run::{SampleOptions, config_hash, merge, sample};
pub use sampler::{BoxWidths, SamplerKind, ThetaSampler};
pub use store::{Counts, Manifest, Samples, Shard, StoreError};
