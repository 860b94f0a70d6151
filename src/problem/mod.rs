//! The LCvx Mars landing problem: parameters, exact discretisation, the constraint catalogue
//! and SOCP assembly.
//!
//! [`Problem`] is everything a fixed-final-time solve needs that does not depend on tf: the
//! vehicle and planet constants from the configuration combined with one validated theta.
//! The per-tf pieces ([`Discretisation`], the assembled [`Socp`]) are built from it.

pub mod assemble;
pub mod catalogue;
pub mod discretise;
pub mod dynamics;
pub mod features;
pub mod theta;

pub use assemble::{Socp, VarLayout};
pub use catalogue::{Catalogue, Family};
pub use discretise::Discretisation;
pub use theta::{Theta, ThetaError, ThetaSi};

use nalgebra::Vector3;

use crate::config::Config;

/// One landing problem: configuration constants combined with a validated theta.
#[derive(Debug, Clone)]
pub struct Problem {
    /// The configuration it was built from (solver, checker and search settings live there).
    pub config: Config,
    /// The request parameters, SI and radians.
    pub theta: ThetaSi,
    /// Number of nodes N.
    pub n: usize,
    /// Gravity in the landing frame, m/s^2.
    pub gravity: Vector3<f64>,
    /// Planet angular velocity in the landing frame, rad/s.
    pub omega: Vector3<f64>,
    /// Initial mass, kg: the configured wet mass, or the current mass of a re-planning vehicle.
    pub m_wet: f64,
    /// Dry mass, kg.
    pub m_dry: f64,
    /// Mass-flow coefficient alpha = 1 / (Isp g0 cos phi), s/m.
    pub alpha: f64,
    /// Lower thrust bound rho_min = engines * throttle_min * T_max * cos phi, N.
    pub rho_min: f64,
    /// Upper thrust bound rho_max = engines * throttle_max * T_max * cos phi, N.
    pub rho_max: f64,
    /// Speed limit, m/s.
    pub v_max: f64,
    /// The four glideslope facet normals h with the constraint h . r <= 0.
    pub glideslope_facets: [Vector3<f64>; 4],
    /// cos of the pointing limit.
    pub cos_pointing: f64,
    /// The landing point r(tf), m (landing frame): the origin for every request; a divert's
    /// trajectory is checked with its own landing point here (apex of the glideslope too).
    pub target: Vector3<f64>,
    /// What the free-final-time search does when no final time reaches the target.
    pub on_infeasible: OnInfeasible,
    /// Time to go of the plan the vehicle flew last, s ([`PreviousPlan::time_to_go`]), when
    /// the request reported it: the T-PDG pipeline's first final time. The full search ignores it.
    pub tf_hint_s: Option<f64>,
    /// Time flown on that plan, s ([`PreviousPlan::elapsed_s`]), when the request reported it:
    /// how long the vehicle has had to drift off it. The pipeline skips its coarse check of the
    /// first final time for plans younger than `tpdg.coarse_edge_min_elapsed_s`, and steps
    /// toward a failed time to go from just above it for plans younger than
    /// `tpdg.probe_floor_max_age_s`.
    pub plan_age_s: Option<f64>,
}

/// The plan a re-planning vehicle flew last, as its request reports it (the service keeps no
/// state between requests). A re-plan one period after that plan usually needs a final time
/// within a fraction of a per cent of the plan's remaining time, closer than the model predicts
/// it (`examples/first_try.rs`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PreviousPlan {
    /// That plan's final time, s from its start.
    pub tf_s: f64,
    /// Time flown on it since its start, s.
    pub elapsed_s: f64,
}

impl PreviousPlan {
    /// The plan's remaining time, s; or the field at fault and the rule it breaks.
    pub fn time_to_go(&self) -> Result<f64, (&'static str, String)> {
        if !(self.tf_s.is_finite() && self.tf_s > 0.0) {
            return Err((
                "tf_s",
                format!("must be a positive time (got {})", self.tf_s),
            ));
        }
        if !(self.elapsed_s.is_finite() && self.elapsed_s >= 0.0) {
            let got = self.elapsed_s;
            return Err(("elapsed_s", format!("must be finite and >= 0 (got {got})")));
        }
        if self.elapsed_s >= self.tf_s {
            return Err((
                "elapsed_s",
                format!(
                    "must be below tf_s {} (got {}: that plan has ended)",
                    self.tf_s, self.elapsed_s
                ),
            ));
        }
        Ok(self.tf_s - self.elapsed_s)
    }
}

/// What a free-final-time search answers when the target cannot be reached.
#[derive(
    Debug,
    Clone,
    Copy,
    Default,
    PartialEq,
    Eq,
    serde::Serialize,
    serde::Deserialize,
    utoipa::ToSchema,
    clap::ValueEnum,
)]
#[serde(rename_all = "snake_case")]
pub enum OnInfeasible {
    /// Search the closest safe landing on the ground plane and attach its verified trajectory
    /// (minimum landing error, then minimum fuel to it): what the API does by default.
    Divert,
    /// Report the verdict only: the same probes and verdict as `Divert`, without the fuel solves
    /// toward the closest landing. What the sampler and the training labels use (a divert costs
    /// solves nobody reads there), hence the library default.
    #[default]
    Report,
}

impl Problem {
    /// Combines a (validated) configuration with a validated theta.
    pub fn new(config: &Config, theta: &ThetaSi) -> Self {
        let p = &config.planet;
        let v = &config.vehicle;
        let lat = p.latitude_deg.to_radians();
        let w = 2.0 * std::f64::consts::PI / p.rotation_period_s;
        let cos_phi = theta.engine_angle.cos();
        let t_max = f64::from(v.engines) * v.thrust_per_engine_n;
        let (cg, sg) = (theta.glideslope.cos(), theta.glideslope.sin());
        Problem {
            config: config.clone(),
            theta: *theta,
            n: config.discretisation.nodes,
            gravity: Vector3::from(p.gravity_mps2),
            omega: Vector3::new(w * lat.cos(), 0.0, w * lat.sin()),
            m_wet: v.wet_mass_kg,
            m_dry: v.dry_mass_kg,
            alpha: 1.0 / (v.isp_s * v.g0_mps2 * cos_phi),
            rho_min: v.throttle_min * t_max * cos_phi,
            rho_max: v.throttle_max * t_max * cos_phi,
            v_max: v.v_max_mps,
            glideslope_facets: [
                Vector3::new(cg, 0.0, -sg),
                Vector3::new(-cg, 0.0, -sg),
                Vector3::new(0.0, cg, -sg),
                Vector3::new(0.0, -cg, -sg),
            ],
            cos_pointing: theta.pointing.cos(),
            target: Vector3::zeros(),
            on_infeasible: OnInfeasible::Report,
            tf_hint_s: None,
            plan_age_s: None,
        }
    }

    /// The problem of a vehicle that starts this descent with mass `m0_kg` instead of the
    /// configured wet mass (in-flight re-planning). Refuses a mass that is not finite or not
    /// in (dry mass, wet mass], with the rule in words.
    pub fn with_initial_mass(config: &Config, theta: &ThetaSi, m0_kg: f64) -> Result<Self, String> {
        let v = &config.vehicle;
        if !(m0_kg.is_finite() && m0_kg > v.dry_mass_kg && m0_kg <= v.wet_mass_kg) {
            return Err(format!(
                "must be in ({}, {}] kg (dry mass, wet mass; got {m0_kg})",
                v.dry_mass_kg, v.wet_mass_kg
            ));
        }
        let mut p = Problem::new(config, theta);
        p.m_wet = m0_kg;
        Ok(p)
    }

    /// Takes in the plan a re-planning vehicle flew last: its time to go becomes
    /// [`Self::tf_hint_s`] and its age [`Self::plan_age_s`]. Refuses a plan that has no time to
    /// go, with the field at fault and the rule it breaks ([`PreviousPlan::time_to_go`]).
    pub fn set_previous_plan(&mut self, plan: &PreviousPlan) -> Result<(), (&'static str, String)> {
        self.tf_hint_s = Some(plan.time_to_go()?);
        self.plan_age_s = Some(plan.elapsed_s);
        Ok(())
    }

    /// Whether this is an in-flight re-plan (initial mass below the configured wet mass) rather
    /// than a first plan: the pipeline keeps more families whole for re-plans and tries their
    /// whole tf schedule.
    pub fn is_replan(&self) -> bool {
        self.m_wet < self.config.vehicle.wet_mass_kg
    }

    /// The constraint catalogue of this problem's discretisation.
    pub fn catalogue(&self) -> Catalogue {
        Catalogue::new(self.n)
    }

    /// Final-time search bracket of problem.md:
    /// tf_min = m_dry |v0| / rho_max, tf_max = (m_wet - m_dry) / (alpha rho_min).
    ///
    /// tf_max is rigorous (burning at least rho_min for longer exhausts the propellant);
    /// tf_min is the reference's heuristic lower end and is only used as a search bound.
    pub fn tf_bounds(&self) -> (f64, f64) {
        let v0 = Vector3::from(self.theta.v0).norm();
        let lo = self.m_dry * v0 / self.rho_max;
        let hi = (self.m_wet - self.m_dry) / (self.alpha * self.rho_min);
        (lo, hi)
    }

    /// Node times t_k = k tf / (N - 1), s.
    pub fn node_times(&self, tf: f64) -> Vec<f64> {
        let dt = tf / (self.n - 1) as f64;
        (0..self.n).map(|k| k as f64 * dt).collect()
    }

    /// LCvx mass reference z0(t) = ln(m_wet - alpha rho_max t) (the lowest reachable log-mass).
    pub fn z0(&self, t: f64) -> f64 {
        (self.m_wet - self.alpha * self.rho_max * t).ln()
    }

    /// Upper log-mass bound ln(m_wet - alpha rho_min t) (the highest reachable log-mass).
    pub fn z_upper(&self, t: f64) -> f64 {
        (self.m_wet - self.alpha * self.rho_min * t).ln()
    }
}
