//! Criterion benchmarks of the T-PDG pipeline with a correct (oracle) strategy, next to one
//! reduced solve, one full fixed-tf solve and the full search, all on the nominal theta and in
//! the same run. The oracle strategy is computed once beforehand and replayed
//! ([`FixedPredictor`]), so `tpdg_pipeline_oracle` measures the online cost only.

use criterion::{Criterion, criterion_group, criterion_main};
use tpdg::predict::{FixedPredictor, OraclePredictor};
use tpdg::solve::pipeline::keep_mask;
use tpdg::solve::{Path, solve_fixed_tf, solve_fixed_tf_kept, solve_free_tf, solve_tpdg};
use tpdg::{Config, Problem, Theta};

fn benches(c: &mut Criterion) {
    let cfg = Config::default();
    let p = Problem::new(
        &cfg,
        &Theta::nominal().validate(&cfg.limits).expect("nominal"),
    );
    let strategy = OraclePredictor::strategy(&p).expect("nominal is feasible");
    let keep = keep_mask(&p.catalogue(), &strategy, 0);
    let tf = strategy.tf_s;
    let oracle = FixedPredictor(strategy);
    assert_eq!(solve_tpdg(&p, &oracle, None).path, Path::Reduced);

    c.bench_function("reduced_solve_nominal", |b| {
        let solver = cfg.reduced_solver();
        b.iter(|| solve_fixed_tf_kept(&p, tf, Some(&keep), &solver, 1.0))
    });
    c.bench_function("full_fixed_tf_solve_nominal", |b| {
        b.iter(|| solve_fixed_tf(&p, tf, 1.0))
    });
    c.bench_function("tpdg_pipeline_oracle_nominal", |b| {
        b.iter(|| solve_tpdg(&p, &oracle, None))
    });
    let mut g = c.benchmark_group("search");
    g.sample_size(20);
    g.bench_function("full_search_nominal", |b| {
        b.iter(|| solve_free_tf(&p, None))
    });
    g.finish();
}

criterion_group!(pipeline, benches);
criterion_main!(pipeline);
