//! Inference cost of the shipped models in Rust (tract): both models at batch 1 (the online
//! path) and at batch 64. Run pinned to one core for the acceptance figure:
//! `taskset -c 0 cargo bench --bench inference`. `TPDG_BENCH_MODELS=DIR` times another model set
//! (e.g. one written by `scripts/reexport.py`) in place of the shipped `models/`.

use criterion::{Criterion, criterion_group, criterion_main};
use tpdg::predict::OnnxPredictor;
use tpdg::{Config, Theta};

fn benches(c: &mut Criterion) {
    let dir = std::env::var_os("TPDG_BENCH_MODELS").map_or_else(
        || std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models"),
        std::path::PathBuf::from,
    );
    let cfg = Config::default();
    let p = OnnxPredictor::load(&dir, &cfg).expect("shipped models");
    let row = p.input_row(&Theta::nominal(), cfg.vehicle.wet_mass_kg);
    c.bench_function("models_both_batch1", |b| {
        b.iter(|| p.predict_rows(std::slice::from_ref(&row)).expect("predict"))
    });
    let rows = vec![row; 64];
    c.bench_function("models_both_batch64", |b| {
        b.iter(|| p.predict_rows(&rows).expect("predict"))
    });
}

criterion_group!(inference, benches);
criterion_main!(inference);
