//! The figures of `tpdg eval --out DIR` (SVG, plotters): what a person looks at before
//! trusting the table.
//!
//! - `latency.svg`: histograms of T-PDG and full-search time per theta, same run, log scale.
//! - `trajectories.svg`: a few T-PDG trajectories as ground track and altitude over time.
//! - `thrust.svg`: thrust magnitude over time against each theta's rho_min / rho_max.
//! - `tight.svg`: how often each constraint is tight, by node and family (reference labels).

use std::path::Path;

use plotters::prelude::*;

use super::report::{Case, EvalReport};
use crate::problem::Family;

type PlotResult = Result<(), Box<dyn std::error::Error>>;

const COLOURS: [RGBColor; 4] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
];

/// Draws every figure into `dir`.
pub fn draw_all(report: &EvalReport, cases: &[Case], dir: &Path) -> PlotResult {
    latency(cases, &dir.join("latency.svg"))?;
    let flown: Vec<&Case> = pick(cases, 4);
    trajectories(&flown, &dir.join("trajectories.svg"))?;
    thrust(&flown[..flown.len().min(3)], &dir.join("thrust.svg"))?;
    tight(report, &dir.join("tight.svg"))?;
    Ok(())
}

/// Up to `k` answered cases spread over the set.
fn pick(cases: &[Case], k: usize) -> Vec<&Case> {
    let answered: Vec<&Case> = cases.iter().filter(|c| c.answer.is_some()).collect();
    if answered.len() <= k {
        return answered;
    }
    (0..k).map(|i| answered[i * answered.len() / k]).collect()
}

fn latency(cases: &[Case], path: &Path) -> PlotResult {
    let tpdg: Vec<f64> = cases.iter().map(|c| c.tpdg_ms).collect();
    let full: Vec<f64> = cases.iter().filter_map(|c| c.full_ms).collect();
    let all = tpdg.iter().chain(&full).copied().filter(|x| *x > 0.0);
    let (lo, hi) = all.fold((f64::INFINITY, 0.0f64), |(a, b), x| (a.min(x), b.max(x)));
    let (lo, hi) = if lo.is_finite() && hi > lo {
        (lo * 0.9, hi * 1.1)
    } else {
        (0.1, 1000.0)
    };
    let bins = 60usize;
    let (l0, l1) = (lo.log10(), hi.log10());
    let edge = |i: usize| 10f64.powf(l0 + (l1 - l0) * i as f64 / bins as f64);
    let hist = |xs: &[f64]| {
        let mut h = vec![0usize; bins];
        for &x in xs.iter().filter(|x| **x > 0.0) {
            let b = (((x.log10() - l0) / (l1 - l0)) * bins as f64) as usize;
            h[b.min(bins - 1)] += 1;
        }
        let n = xs.len().max(1) as f64;
        h.into_iter()
            .map(move |c| c as f64 / n)
            .collect::<Vec<f64>>()
    };
    let (ht, hf) = (hist(&tpdg), hist(&full));
    let top = ht.iter().chain(&hf).copied().fold(0.0, f64::max) * 1.1;

    let root = SVGBackend::new(path, (900, 480)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Time per theta: T-PDG vs the full LCvx search (same run)",
            ("sans-serif", 20),
        )
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d((lo..hi).log_scale(), 0.0..top.max(1e-3))?;
    chart
        .configure_mesh()
        .x_desc("ms per theta (log scale)")
        .y_desc("fraction of theta")
        .draw()?;
    for (h, colour, name, n) in [
        (
            &ht,
            COLOURS[0],
            "T-PDG (predict + reduced solve + guard)",
            tpdg.len(),
        ),
        (&hf, COLOURS[1], "full free-tf search", full.len()),
    ] {
        chart
            .draw_series(
                h.iter()
                    .enumerate()
                    .filter(|(_, c)| **c > 0.0)
                    .map(|(i, &c)| {
                        Rectangle::new([(edge(i), 0.0), (edge(i + 1), c)], colour.mix(0.6).filled())
                    }),
            )?
            .label(format!("{name}, {n} theta"))
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 15, y + 5)], colour.filled()));
    }
    chart
        .configure_series_labels()
        .border_style(BLACK)
        .background_style(WHITE.mix(0.9))
        .draw()?;
    root.present()?;
    Ok(())
}

fn trajectories(cases: &[&Case], path: &Path) -> PlotResult {
    let root = SVGBackend::new(path, (1100, 480)).into_drawing_area();
    root.fill(&WHITE)?;
    let (left, right) = root.split_horizontally(520);
    let trajs: Vec<&crate::solve::Trajectory> = cases
        .iter()
        .filter_map(|c| c.answer.as_ref().map(|a| &a.0))
        .collect();
    let ext = |f: &dyn Fn(&crate::solve::Trajectory) -> Vec<f64>| {
        trajs
            .iter()
            .flat_map(|t| f(t))
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                (a.min(x), b.max(x))
            })
    };
    let pad = |(a, b): (f64, f64)| {
        let d = (b - a).abs().max(1.0) * 0.05;
        (a - d)..(b + d)
    };
    let xs = ext(&|t| t.r_m.iter().map(|r| r[0]).collect());
    let ys = ext(&|t| t.r_m.iter().map(|r| r[1]).collect());
    let zs = ext(&|t| t.r_m.iter().map(|r| r[2]).collect());
    let ts = ext(&|t| t.t_s.clone());

    let mut ground = ChartBuilder::on(&left)
        .caption("Ground track (target at the origin)", ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(pad(xs), pad(ys))?;
    ground
        .configure_mesh()
        .x_desc("x, m")
        .y_desc("y, m")
        .draw()?;
    let mut alt = ChartBuilder::on(&right)
        .caption("Altitude", ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(pad(ts), pad((0.0f64.min(zs.0), zs.1)))?;
    alt.configure_mesh().x_desc("t, s").y_desc("z, m").draw()?;
    for (i, (c, t)) in cases.iter().zip(&trajs).enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        let label = format!(
            "r0 = ({:.0}, {:.0}, {:.0}) m, {}",
            c.theta.r0[0],
            c.theta.r0[1],
            c.theta.r0[2],
            c.path.as_str()
        );
        ground
            .draw_series(LineSeries::new(
                t.r_m.iter().map(|r| (r[0], r[1])),
                colour.stroke_width(2),
            ))?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 15, y)], colour));
        ground.draw_series(std::iter::once(Circle::new(
            (t.r_m[0][0], t.r_m[0][1]),
            4,
            colour.filled(),
        )))?;
        alt.draw_series(LineSeries::new(
            t.t_s.iter().zip(&t.r_m).map(|(&s, r)| (s, r[2])),
            colour.stroke_width(2),
        ))?;
    }
    ground
        .configure_series_labels()
        .border_style(BLACK)
        .background_style(WHITE.mix(0.9))
        .draw()?;
    root.present()?;
    Ok(())
}

fn thrust(cases: &[&Case], path: &Path) -> PlotResult {
    let rows = cases.len().max(1);
    let root = SVGBackend::new(path, (900, 260 * rows as u32)).into_drawing_area();
    root.fill(&WHITE)?;
    let panels = root.split_evenly((rows, 1));
    for (i, (c, panel)) in cases.iter().zip(&panels).enumerate() {
        let Some((t, _)) = &c.answer else { continue };
        let colour = COLOURS[i % COLOURS.len()];
        let (rho_min, rho_max) = c.rho;
        let mag: Vec<(f64, f64)> = t
            .thrust_n
            .iter()
            .enumerate()
            .flat_map(|(k, f)| {
                let m = (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt();
                // Zero-order hold: constant over [t_k, t_k+1).
                [(t.t_s[k], m), (t.t_s[k + 1], m)]
            })
            .collect();
        let tf = t.t_s[t.t_s.len() - 1];
        let mut chart = ChartBuilder::on(panel)
            .caption(
                format!(
                    "|T(t)|, theta r0 = ({:.0}, {:.0}, {:.0}) m, engine cant {:.1} deg, path {}",
                    c.theta.r0[0],
                    c.theta.r0[1],
                    c.theta.r0[2],
                    c.theta.engine_angle_deg,
                    c.path.as_str()
                ),
                ("sans-serif", 15),
            )
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..tf, (rho_min * 0.8)..(rho_max * 1.1))?;
        chart
            .configure_mesh()
            .x_desc("t, s")
            .y_desc("thrust, N")
            .draw()?;
        chart
            .draw_series(LineSeries::new(mag, colour.stroke_width(2)))?
            .label("|T|")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 15, y)], colour));
        for (rho, name) in [(rho_min, "rho_min"), (rho_max, "rho_max")] {
            chart
                .draw_series(DashedLineSeries::new(
                    [(0.0, rho), (tf, rho)],
                    6,
                    4,
                    BLACK.stroke_width(1),
                ))?
                .label(name)
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 15, y)], BLACK));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .border_style(BLACK)
            .background_style(WHITE.mix(0.9))
            .draw()?;
    }
    root.present()?;
    Ok(())
}

fn tight(report: &EvalReport, path: &Path) -> PlotResult {
    let a = &report.accuracy;
    let fams = Family::ORDER;
    let nodes = a
        .per_family
        .iter()
        .map(|f| f.entries)
        .max()
        .unwrap_or(1)
        .max(1);
    let root = SVGBackend::new(path, (1000, 420)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!(
                "How often each constraint is tight at the optimum ({} theta; darker = more often)",
                a.samples
            ),
            ("sans-serif", 17),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(110)
        .build_cartesian_2d(0.0..nodes as f64, 0.0..fams.len() as f64)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("node k")
        .y_labels(fams.len() * 2 + 1)
        .y_label_formatter(&|y| {
            // Label the middle of each row with its family.
            let f = y.floor() as usize;
            if (y - y.floor() - 0.5).abs() < 1e-6 && f < fams.len() {
                fams[f].name().to_string()
            } else {
                String::new()
            }
        })
        .draw()?;
    for (fi, fam) in a.per_family.iter().enumerate() {
        let rates = &a.per_bit_tight_rate[fam.offset..fam.offset + fam.entries];
        chart.draw_series(rates.iter().enumerate().map(|(k, &r)| {
            let shade = (255.0 * (1.0 - r)).round() as u8;
            let colour = RGBColor(shade, shade, 255);
            Rectangle::new(
                [
                    (k as f64, fi as f64 + 0.05),
                    (k as f64 + 1.0, fi as f64 + 0.95),
                ],
                colour.filled(),
            )
        }))?;
    }
    root.present()?;
    Ok(())
}
