//! The constraint catalogue: every inequality of the LCvx problem as a (family, node) entry,
//! in the strategy order of problem.md.
//!
//! One type owns this order so that SOCP assembly, tightness extraction, reduced builds,
//! datasets and models all agree on what bit i of a strategy means. The order is
//! velocity (N), glideslope (N), thrust lower (N-1), thrust upper (N-1), thrust norm (N-1),
//! mass lower (N), mass upper (N), pointing (N-1), dry mass (1): 8N - 3 entries.
//! [`Catalogue::fingerprint`] hashes that layout together with the configuration constants
//! that give the entries their meaning, so data or a model made for another layout is refused.

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::config::{Config, FamilySet};

/// A family of inequality constraints.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Family {
    /// ||v_k|| <= v_max, every node.
    Velocity,
    /// The four glideslope facets h . r_k <= 0 (one entry per node covers all four).
    Glideslope,
    /// mu_min_k (1 - dz_k + dz_k^2 / 2) <= xi_k, every interval.
    ThrustLower,
    /// xi_k <= mu_max_k (1 - dz_k), every interval.
    ThrustUpper,
    /// The LCvx cone ||u_k|| <= xi_k, every interval.
    ThrustNorm,
    /// z0_k <= z_k, every node.
    MassLower,
    /// z_k <= ln(m_wet - alpha rho_min t_k), every node.
    MassUpper,
    /// u_k,z >= xi_k cos(gamma_p), every interval.
    Pointing,
    /// z_{N-1} >= ln m_dry, once.
    DryMass,
}

impl Family {
    /// Whether the configured set names this family (the thrust-norm cones are never in one:
    /// every reduced problem keeps them).
    pub fn in_set(self, set: &FamilySet) -> bool {
        match self {
            Family::Velocity => set.velocity,
            Family::Glideslope => set.glideslope,
            Family::ThrustLower => set.thrust_lower,
            Family::ThrustUpper => set.thrust_upper,
            Family::ThrustNorm => false,
            Family::MassLower => set.mass_lower,
            Family::MassUpper => set.mass_upper,
            Family::Pointing => set.pointing,
            Family::DryMass => set.dry_mass,
        }
    }

    /// All families in strategy order.
    pub const ORDER: [Family; 9] = [
        Family::Velocity,
        Family::Glideslope,
        Family::ThrustLower,
        Family::ThrustUpper,
        Family::ThrustNorm,
        Family::MassLower,
        Family::MassUpper,
        Family::Pointing,
        Family::DryMass,
    ];

    /// Number of entries of this family for N nodes.
    pub fn count(self, n: usize) -> usize {
        match self {
            Family::Velocity | Family::Glideslope | Family::MassLower | Family::MassUpper => n,
            Family::ThrustLower | Family::ThrustUpper | Family::ThrustNorm | Family::Pointing => {
                n - 1
            }
            Family::DryMass => 1,
        }
    }

    /// snake_case name used in JSON and reports.
    pub fn name(self) -> &'static str {
        match self {
            Family::Velocity => "velocity",
            Family::Glideslope => "glideslope",
            Family::ThrustLower => "thrust_lower",
            Family::ThrustUpper => "thrust_upper",
            Family::ThrustNorm => "thrust_norm",
            Family::MassLower => "mass_lower",
            Family::MassUpper => "mass_upper",
            Family::Pointing => "pointing",
            Family::DryMass => "dry_mass",
        }
    }
}

/// One catalogue entry: a family and the node (or interval) it constrains.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Entry {
    /// Constraint family.
    pub family: Family,
    /// Node index k (interval k for per-interval families; N - 1 for dry mass).
    pub node: usize,
}

/// The ordered list of all inequality constraints for N nodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Catalogue {
    n: usize,
}

impl Catalogue {
    /// Catalogue for N nodes.
    pub fn new(n: usize) -> Self {
        Catalogue { n }
    }

    /// Number of nodes N.
    pub fn nodes(&self) -> usize {
        self.n
    }

    /// Total number of entries, 8N - 3.
    pub fn len(&self) -> usize {
        Family::ORDER.iter().map(|f| f.count(self.n)).sum()
    }

    /// Always false: a catalogue has at least the dry-mass entry.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Index of the first entry of `family`.
    pub fn offset(&self, family: Family) -> usize {
        Family::ORDER
            .iter()
            .take_while(|&&f| f != family)
            .map(|f| f.count(self.n))
            .sum()
    }

    /// Strategy index of (family, node). Panics if `node` is outside the family: callers
    /// iterate over `0..family.count(n)`, so that would be a programming error.
    pub fn index(&self, family: Family, node: usize) -> usize {
        let node_in_family = if family == Family::DryMass { 0 } else { node };
        assert!(
            node_in_family < family.count(self.n),
            "{family:?} has no node {node}"
        );
        self.offset(family) + node_in_family
    }

    /// The entry at strategy index `i`, or `None` past the end.
    pub fn entry(&self, i: usize) -> Option<Entry> {
        let mut start = 0;
        for family in Family::ORDER {
            let c = family.count(self.n);
            if i < start + c {
                let node = if family == Family::DryMass {
                    self.n - 1
                } else {
                    i - start
                };
                return Some(Entry { family, node });
            }
            start += c;
        }
        None
    }

    /// The entries of `family` as (strategy index, node), in order: one family's block of the
    /// strategy without a search per entry (what assembly walks).
    pub fn family_entries(&self, family: Family) -> impl Iterator<Item = (usize, usize)> {
        let (offset, n) = (self.offset(family), self.n);
        (0..family.count(n)).map(move |j| {
            let node = if family == Family::DryMass { n - 1 } else { j };
            (offset + j, node)
        })
    }

    /// All entries in strategy order.
    pub fn entries(&self) -> impl Iterator<Item = Entry> + '_ {
        (0..self.len()).map(|i| self.entry(i).expect("index below len"))
    }

    /// Layout fingerprint: SHA-256 (first 16 hex digits) of the catalogue layout and the
    /// configuration constants that define what each entry means. Datasets and models carry
    /// it; a mismatch means they were made for a different problem and must be refused.
    pub fn fingerprint(&self, config: &Config) -> String {
        let mut h = Sha256::new();
        h.update(b"tpdg-catalogue-v1\n");
        h.update(format!("nodes={}\n", self.n));
        for f in Family::ORDER {
            h.update(format!("{}={}\n", f.name(), f.count(self.n)));
        }
        // Constants that change which constraints bind for a given theta.
        let v = &config.vehicle;
        let p = &config.planet;
        let consts = [
            p.gravity_mps2[0],
            p.gravity_mps2[1],
            p.gravity_mps2[2],
            p.rotation_period_s,
            p.latitude_deg,
            v.dry_mass_kg,
            v.wet_mass_kg,
            v.isp_s,
            v.g0_mps2,
            f64::from(v.engines),
            v.thrust_per_engine_n,
            v.throttle_min,
            v.throttle_max,
            v.v_max_mps,
        ];
        for c in consts {
            h.update(c.to_le_bytes());
        }
        let digest = h.finalize();
        digest.iter().take(8).map(|b| format!("{b:02x}")).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_matches_problem_md() {
        let c = Catalogue::new(50);
        assert_eq!(c.len(), 397);
        assert_eq!(c.offset(Family::Velocity), 0);
        assert_eq!(c.offset(Family::Glideslope), 50);
        assert_eq!(c.offset(Family::ThrustLower), 100);
        assert_eq!(c.offset(Family::ThrustUpper), 149);
        assert_eq!(c.offset(Family::ThrustNorm), 198);
        assert_eq!(c.offset(Family::MassLower), 247);
        assert_eq!(c.offset(Family::MassUpper), 297);
        assert_eq!(c.offset(Family::Pointing), 347);
        assert_eq!(c.offset(Family::DryMass), 396);
        assert_eq!(
            c.entry(396),
            Some(Entry {
                family: Family::DryMass,
                node: 49
            })
        );
        assert_eq!(c.entry(397), None);
    }

    #[test]
    fn index_and_entry_round_trip() {
        for n in [3, 10, 50] {
            let c = Catalogue::new(n);
            assert_eq!(c.len(), 8 * n - 3);
            for (i, e) in c.entries().enumerate() {
                assert_eq!(c.index(e.family, e.node), i);
            }
            let walked: Vec<(usize, usize)> = Family::ORDER
                .iter()
                .flat_map(|&f| c.family_entries(f))
                .collect();
            let listed: Vec<(usize, usize)> =
                c.entries().enumerate().map(|(i, e)| (i, e.node)).collect();
            assert_eq!(walked, listed);
        }
    }

    #[test]
    fn fingerprint_tracks_layout_and_constants() {
        let cfg = Config::default();
        let base = Catalogue::new(50).fingerprint(&cfg);
        assert_eq!(base.len(), 16);
        assert_eq!(base, Catalogue::new(50).fingerprint(&cfg), "deterministic");
        assert_ne!(base, Catalogue::new(40).fingerprint(&cfg));
        let mut other = cfg.clone();
        other.vehicle.throttle_min = 0.25;
        assert_ne!(base, Catalogue::new(50).fingerprint(&other));
        // Solver settings do not change what a strategy bit means.
        let mut solver = cfg.clone();
        solver.solver.max_iter = 7;
        assert_eq!(base, Catalogue::new(50).fingerprint(&solver));
    }
}
