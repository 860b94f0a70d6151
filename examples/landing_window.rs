//! Whether the final times with a safe landing form one interval, the assumption the divert
//! search's grid uses to skip final times beyond its no-landing probes
//! (`landing_window` in `solve/divert_search.rs`): `cargo run --release --example
//! landing_window -- paper|box|flight SEED COUNT [STEP_S]`. For every draw the certificate
//! does not rule out, the minimum-landing-error problem is solved on a grid of final times
//! (spacing STEP_S, default 1 s, over [tf_min, tf_max]); a draw whose landings have a
//! no-landing final time between them is printed with its pattern (`.` no landing, `L` a
//! landing off the target, `0` the target reached, `?` a failed solve), and the exit status is 1.

mod common;

use rayon::prelude::*;
use tpdg::Config;
use tpdg::dataset::Drawer;
use tpdg::problem::assemble::Landing;
use tpdg::solve::divert::{no_landing_certificate, solve_landing};

fn main() {
    let (dist, seed, count, step) =
        common::grid_check_args("usage: landing_window paper|box|flight SEED COUNT [STEP_S]");
    let cfg = Config::default();
    let drawer = Drawer::new(dist, seed, &cfg);
    let rows: Vec<(u64, String)> = (0..count)
        .into_par_iter()
        .filter_map(|i| {
            let p = drawer.draw(i).problem(&cfg)?;
            if no_landing_certificate(&p).is_some() {
                return None;
            }
            let (lo, hi) = p.tf_bounds();
            let steps = ((hi - lo) / step).floor() as usize;
            let pattern = (0..=steps)
                .map(
                    |k| match solve_landing(&p, lo + k as f64 * step, Landing::Nearest, 10.0) {
                        Ok(Some((l, _))) if (l - p.target).norm() < 0.01 => '0',
                        Ok(Some(_)) => 'L',
                        Ok(None) => '.',
                        Err(_) => '?',
                    },
                )
                .collect();
            Some((i, pattern))
        })
        .collect();
    let (mut landed, mut gaps) = (0, 0);
    for (i, pattern) in &rows {
        let inner = pattern.trim_matches(|c| c == '.' || c == '?');
        landed += usize::from(!inner.is_empty());
        if inner.contains('.') {
            gaps += 1;
            println!("GAP draw {i}: {pattern}");
        }
    }
    println!(
        "{} seed {seed}: {} draws solved on the {step} s grid, {landed} with a landing, {gaps} \
         with a no-landing final time between two landings",
        dist.as_str(),
        rows.len()
    );
    std::process::exit(i32::from(gaps > 0));
}
