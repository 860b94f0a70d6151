//! `tpdg dataset stats`: what a dataset holds. Sample count, feasible fraction, a histogram of
//! tf*, and how often each constraint family is tight, node by node (the paper reports thrust
//! bounds and the LCvx cone most often tight, then mass and pointing near the ends).

use serde::Serialize;

use super::store::{Manifest, Samples};
use crate::problem::{Catalogue, Family};

/// Summary of a dataset.
#[derive(Debug, Clone, Serialize)]
pub struct Stats {
    /// Feasible samples stored.
    pub samples: usize,
    /// Draws, feasible, infeasible, failed.
    pub counts: super::store::Counts,
    /// Feasible fraction of the draws.
    pub feasible_fraction: f64,
    /// tf* range and mean, s.
    pub tf_min_s: f64,
    /// Largest tf*, s.
    pub tf_max_s: f64,
    /// Mean tf*, s.
    pub tf_mean_s: f64,
    /// Histogram of tf*: (bin start s, count), 5 s bins.
    pub tf_histogram: Vec<(f64, usize)>,
    /// Per family: fraction of samples where each node's entry is tight.
    pub tight_fraction: Vec<FamilyStats>,
}

/// Tightness frequencies of one family.
#[derive(Debug, Clone, Serialize)]
pub struct FamilyStats {
    /// Family name.
    pub family: &'static str,
    /// Mean over nodes of the tight fraction.
    pub mean: f64,
    /// Tight fraction at each node.
    pub by_node: Vec<f64>,
}

/// Computes the statistics of a loaded dataset.
pub fn stats(m: &Manifest, s: &Samples) -> Stats {
    let n = s.len();
    let cat = Catalogue::new(m.nodes);
    let (mut lo, mut hi, mut sum) = (f64::INFINITY, f64::NEG_INFINITY, 0.0);
    for &t in &s.tf_s {
        lo = lo.min(t);
        hi = hi.max(t);
        sum += t;
    }
    let bin = 5.0;
    let mut hist: Vec<(f64, usize)> = Vec::new();
    if n > 0 {
        let first = (lo / bin).floor() * bin;
        let bins = (((hi - first) / bin).floor() as usize) + 1;
        hist = (0..bins).map(|b| (first + b as f64 * bin, 0)).collect();
        for &t in &s.tf_s {
            hist[((t - first) / bin).floor() as usize].1 += 1;
        }
    }
    let tight_fraction = Family::ORDER
        .iter()
        .map(|&f| {
            let by_node: Vec<f64> = (0..f.count(m.nodes))
                .map(|k| {
                    let idx = cat.index(f, if f == Family::DryMass { m.nodes - 1 } else { k });
                    let tight = (0..n).filter(|&i| s.strategy_row(i)[idx] != 0).count();
                    tight as f64 / n.max(1) as f64
                })
                .collect();
            let mean = by_node.iter().sum::<f64>() / by_node.len() as f64;
            FamilyStats {
                family: f.name(),
                mean,
                by_node,
            }
        })
        .collect();
    Stats {
        samples: n,
        counts: m.counts,
        feasible_fraction: m.counts.feasible as f64 / m.counts.drawn.max(1) as f64,
        tf_min_s: lo,
        tf_max_s: hi,
        tf_mean_s: sum / n.max(1) as f64,
        tf_histogram: hist,
        tight_fraction,
    }
}

impl std::fmt::Display for Stats {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let c = &self.counts;
        writeln!(
            f,
            "samples {} (draws {}, feasible {:.1} %, infeasible {}, failed {})",
            self.samples,
            c.drawn,
            100.0 * self.feasible_fraction,
            c.infeasible,
            c.failed
        )?;
        writeln!(
            f,
            "tf* {:.2} .. {:.2} s, mean {:.2} s",
            self.tf_min_s, self.tf_max_s, self.tf_mean_s
        )?;
        let peak = self
            .tf_histogram
            .iter()
            .map(|b| b.1)
            .max()
            .unwrap_or(1)
            .max(1);
        for (start, count) in &self.tf_histogram {
            let bar = "#".repeat((40 * count).div_ceil(peak));
            writeln!(f, "  {start:6.1} s {count:7} {bar}")?;
        }
        writeln!(f, "tight fraction per family (mean; then per node, %):")?;
        for fam in &self.tight_fraction {
            let nodes: Vec<String> = fam
                .by_node
                .iter()
                .map(|x| format!("{:.0}", 100.0 * x))
                .collect();
            writeln!(
                f,
                "  {:13} {:5.1} %  [{}]",
                fam.family,
                100.0 * fam.mean,
                nodes.join(" ")
            )?;
        }
        Ok(())
    }
}
