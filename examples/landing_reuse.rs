//! Clarabel solver reuse on the divert's closest-landing problems in full:
//! `cargo run --release --example landing_reuse -- SEED COUNT`. For every divert among the
//! first COUNT draws of the paper's sampler, problem (1) at the divert's tf and 1, 3 and 6 s
//! either side; each is solved by a new solver and by the divert-tf solver with its data
//! overwritten (`update_A`, `update_b`, `update_q`), with Clarabel's equilibration on (the
//! shipped divert settings: the first problem's scaling carries over) and off. Prints per way
//! the total time, the mean iterations, the statuses that differ from the new solver's and the
//! largest relative objective difference.

use std::time::Instant;

use clarabel::solver::{DefaultSolver, IPSolver};
use tpdg::Config;
use tpdg::problem::assemble::{Landing, assemble_landing};
use tpdg::solve::fixed::clarabel_settings;

mod common;

fn main() {
    let (seed, count) = common::seed_and_count("usage: landing_reuse SEED COUNT", (20261223, 120));
    let cfg = Config::default();
    let mut groups = Vec::new();
    for (_, p, d) in common::paper_diverts(&cfg, seed, count) {
        let base = assemble_landing(&p, d.tf_s, Landing::Nearest);
        let near: Vec<_> = [-6.0, -3.0, -1.0, 1.0, 3.0, 6.0]
            .iter()
            .map(|dt| assemble_landing(&p, d.tf_s + dt, Landing::Nearest))
            .filter(|s| s.a.colptr == base.a.colptr && s.a.rowval == base.a.rowval)
            .collect();
        groups.push((base, near));
    }
    let problems: usize = groups.iter().map(|g| g.1.len()).sum();
    println!(
        "{} divert tfs, {problems} nearby closest-landing problems",
        groups.len()
    );
    for equilibrate in [true, false] {
        let mut sc = cfg.divert_solver();
        sc.equilibrate = equilibrate;
        let settings = || clarabel_settings(&sc, 10.0);
        let (mut new_ms, mut reuse_ms, mut new_it, mut reuse_it) = (0.0, 0.0, 0u32, 0u32);
        let (mut differ, mut worst) = (0usize, 0.0f64);
        for (base, near) in &groups {
            let mut first =
                DefaultSolver::new(&base.p, &base.q, &base.a, &base.b, &base.cones, settings())
                    .expect("a well-formed problem");
            first.solve();
            for s in near {
                let t = Instant::now();
                let mut fresh = DefaultSolver::new(&s.p, &s.q, &s.a, &s.b, &s.cones, settings())
                    .expect("a well-formed problem");
                fresh.solve();
                new_ms += t.elapsed().as_secs_f64() * 1e3;
                let t = Instant::now();
                first.update_P(&s.p.nzval).expect("same pattern");
                first.update_A(&s.a.nzval).expect("same pattern");
                first.update_q(&s.q).expect("same length");
                first.update_b(&s.b).expect("same length");
                first.solve();
                reuse_ms += t.elapsed().as_secs_f64() * 1e3;
                new_it += fresh.solution.iterations;
                reuse_it += first.solution.iterations;
                if fresh.solution.status != first.solution.status {
                    differ += 1;
                } else if fresh.solution.obj_val.is_finite() {
                    let o = fresh.solution.obj_val;
                    worst = worst.max((first.solution.obj_val - o).abs() / o.abs().max(1e-12));
                }
            }
        }
        let n = problems as f64;
        println!(
            "equilibration {}: new {:.3} ms ({:.2} it), reused {:.3} ms ({:.2} it) per solve; \
             statuses differ {differ}, largest relative objective difference {worst:.1e}",
            if equilibrate { "on " } else { "off" },
            new_ms / n,
            new_it as f64 / n,
            reuse_ms / n,
            reuse_it as f64 / n,
        );
    }
}
