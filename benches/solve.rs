//! Criterion benchmarks: one fixed-tf solve (N = 50, nominal theta at tf*) and one full
//! free-final-time search (nominal theta). Medians go into BENCHMARKS.md.

use criterion::{Criterion, criterion_group, criterion_main};
use tpdg::problem::assemble::assemble;
use tpdg::solve::{solve_fixed_tf, solve_free_tf};
use tpdg::{Config, Problem, Theta};

fn nominal() -> Problem {
    let cfg = Config::default();
    Problem::new(
        &cfg,
        &Theta::nominal()
            .validate(&cfg.limits)
            .expect("nominal is valid"),
    )
}

fn benches(c: &mut Criterion) {
    let p = nominal();
    c.bench_function("assemble_n50", |b| b.iter(|| assemble(&p, 46.585, None)));
    c.bench_function("fixed_tf_solve_n50_nominal", |b| {
        b.iter(|| {
            let out = solve_fixed_tf(&p, 46.585, 1.0);
            assert!(out.solution().is_some());
        })
    });
    let mut g = c.benchmark_group("search");
    g.sample_size(20);
    g.bench_function("free_tf_search_nominal", |b| {
        b.iter(|| solve_free_tf(&p, None))
    });
    g.finish();
}

criterion_group!(solve, benches);
criterion_main!(solve);
