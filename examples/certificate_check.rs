//! Soundness of the no-safe-landing certificate on a distribution: `cargo run --release
//! --example certificate_check -- paper|box|flight SEED COUNT [STEP_S]`. For every draw the
//! certificate rules out from the start (`solve::divert::no_landing_certificate`), the
//! minimum-landing-error problem is solved on a grid of final times (spacing STEP_S, default
//! 1 s, over [tf_min, tf_max], then 10x finer around its best): any landing found is a
//! counterexample, printed, and the exit status is 1. Prints how many draws were certified.

mod common;

use tpdg::Config;
use tpdg::dataset::Drawer;
use tpdg::solve::divert::no_landing_certificate;
use tpdg::solve::reference_min_miss;

fn main() {
    let (dist, seed, count, step) =
        common::grid_check_args("usage: certificate_check paper|box|flight SEED COUNT [STEP_S]");
    let cfg = Config::default();
    let drawer = Drawer::new(dist, seed, &cfg);
    let (mut valid, mut certified, mut wrong) = (0, 0, 0);
    for i in 0..count {
        let Some(p) = drawer.draw(i).problem(&cfg) else {
            continue;
        };
        valid += 1;
        let Some(why) = no_landing_certificate(&p) else {
            continue;
        };
        certified += 1;
        if let Some((tf, miss)) = reference_min_miss(&p, step) {
            wrong += 1;
            println!(
                "COUNTEREXAMPLE draw {i}: a landing {miss:.2} m from the target at tf {tf:.3} s; certificate: {why}"
            );
        }
    }
    println!(
        "{} seed {seed}: {valid} valid draws, {certified} certified without a landing, {wrong} with a landing on the {step} s grid",
        dist.as_str()
    );
    std::process::exit(i32::from(wrong > 0));
}
