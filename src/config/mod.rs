//! Mission configuration: planet, vehicle, discretisation, solver, search, tightness and
//! checker settings, and the request limits.
//!
//! Configuration is TOML with `deny_unknown_fields` everywhere, so a typo in a key is an error
//! rather than a silently ignored setting. The shipped `config/default.toml` is compiled into
//! the binary and *is* [`Config::default`], which keeps the file and the code from drifting.
//! [`Config::validate`] runs at every load and names the offending key with the rule it broke.

use std::path::Path;

use serde::{Deserialize, Serialize};

mod env;
mod server;
mod tpdg;
pub use server::{GRPC_PORT_OFFSET, ServerConfig};
pub use tpdg::{FamilySet, LOSSLESS_MAX_ROUNDS, TpdgConfig};

/// The shipped default configuration, reproducing `shared/reference/problem.md`.
pub const DEFAULT_TOML: &str = include_str!("../../config/default.toml");

/// A configuration that could not be loaded or is invalid.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config {path}: {source}")]
    Io {
        /// Path that was read.
        path: String,
        /// Underlying error.
        source: std::io::Error,
    },
    /// The TOML did not parse or did not match the schema (unknown key, wrong type, missing key).
    #[error("invalid config: {0}")]
    Parse(String),
    /// A key has a value outside its allowed range.
    #[error("invalid config: `{key}` {rule}")]
    Invalid {
        /// Dotted key, e.g. `vehicle.throttle_min`.
        key: &'static str,
        /// The rule the value broke.
        rule: String,
    },
}

/// Whole tpdg configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Planet and landing frame.
    pub planet: PlanetConfig,
    /// Lander vehicle.
    pub vehicle: VehicleConfig,
    /// Time discretisation.
    pub discretisation: DiscretisationConfig,
    /// Clarabel settings for one fixed-tf solve.
    pub solver: SolverConfig,
    /// Free-final-time search.
    pub search: SearchConfig,
    /// The divert search.
    pub divert: DivertConfig,
    /// The HTTP service.
    pub server: ServerConfig,
    /// The trained strategy models.
    pub models: ModelsConfig,
    /// The online T-PDG pipeline.
    pub tpdg: TpdgConfig,
    /// Tight-constraint extraction.
    pub tightness: TightnessConfig,
    /// Full-problem checker tolerances.
    pub checker: CheckerConfig,
    /// Limits on request parameters.
    pub limits: LimitsConfig,
}

/// Planet and landing frame (origin at the target, z up).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanetConfig {
    /// Human-readable name, reported only.
    pub name: String,
    /// Gravity vector in the landing frame, m/s^2.
    pub gravity_mps2: [f64; 3],
    /// Sidereal rotation period, s.
    pub rotation_period_s: f64,
    /// Latitude of the landing site, degrees.
    pub latitude_deg: f64,
}

/// Lander vehicle constants.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleConfig {
    /// Dry mass, kg.
    pub dry_mass_kg: f64,
    /// Wet (initial) mass, kg.
    pub wet_mass_kg: f64,
    /// Specific impulse, s.
    pub isp_s: f64,
    /// Standard gravity used with Isp, m/s^2.
    pub g0_mps2: f64,
    /// Number of engines.
    pub engines: u32,
    /// Maximum thrust of one engine, N.
    pub thrust_per_engine_n: f64,
    /// Minimum throttle fraction.
    pub throttle_min: f64,
    /// Maximum throttle fraction.
    pub throttle_max: f64,
    /// Maximum speed, m/s.
    pub v_max_mps: f64,
}

/// Time discretisation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DiscretisationConfig {
    /// Number of nodes N (N - 1 intervals).
    pub nodes: usize,
}

/// Clarabel settings for one fixed-final-time SOCP.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverConfig {
    /// Wall-clock limit of one solve, s.
    pub time_limit_s: f64,
    /// Interior-point iteration limit.
    pub max_iter: u32,
    /// Absolute duality-gap tolerance.
    pub tol_gap_abs: f64,
    /// Relative duality-gap tolerance.
    pub tol_gap_rel: f64,
    /// Primal/dual feasibility tolerance.
    pub tol_feas: f64,
    /// Clarabel's Ruiz equilibration (on top of our physical variable scaling).
    pub equilibrate: bool,
    /// Clarabel's iterative refinement of each KKT solve.
    pub iterative_refinement: bool,
    /// Solve a condensed problem with the structured interior-point method first
    /// ([`crate::solve::ipm`]), Clarabel only when it does not converge. Not a key of the
    /// `[solver]` section (the full search always uses Clarabel): set for reduced solves from
    /// `tpdg.reduced_structured` by [`Config::reduced_solver`].
    #[serde(skip)]
    pub structured: bool,
    /// Start a reduced solve whose pattern was solved earlier in the same request, at a final
    /// time within 10 %, with the structured method from that solution
    /// ([`crate::solve::warm`]; Clarabel when it does not converge). Not a `[solver]` key: set
    /// for reduced solves from `tpdg.reduced_warm_start` by [`Config::reduced_solver`].
    #[serde(skip)]
    pub warm_start: bool,
    /// The caller treats a final time without a verified answer alike whether it is infeasible
    /// or not (the final-time correction's steps): a structured solve (warm or cold) that
    /// neither converges nor certifies infeasibility then ends as `FixedOutcome::Failed`
    /// instead of going to Clarabel for a verdict ([`crate::solve::warm`]). Not a `[solver]`
    /// key: set by the pipeline for its correction steps.
    #[serde(skip)]
    pub warm_verdict_optional: bool,
    /// The structured method's first iterate within its almost-solved tolerances is answered
    /// when the full-problem checker passes on it ([`crate::solve::ipm::Accept`]). Not a
    /// `[solver]` key: set for reduced solves from `tpdg.reduced_accept_verified` by
    /// [`Config::reduced_solver`].
    #[serde(skip)]
    pub accept_verified: bool,
}

impl SolverConfig {
    /// These settings with the gap (absolute and relative) and feasibility tolerances all set
    /// to `tol`: how the reduced and the divert solves loosen the `[solver]` section.
    pub fn with_tol(&self, tol: f64) -> SolverConfig {
        SolverConfig {
            tol_gap_abs: tol,
            tol_gap_rel: tol,
            tol_feas: tol,
            ..self.clone()
        }
    }
}

/// Free-final-time search settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SearchConfig {
    /// Tolerance on the optimal final time, s.
    pub tf_tol_s: f64,
    /// Probes spent looking for a first feasible final time: the two golden-section fuel
    /// probes and the landing error's grid (Brent on the landing error may add more).
    pub max_scan_solves: usize,
    /// Cap on fixed-tf solves in one search; a divert's kink search may be granted
    /// `divert.extend_solves` more.
    pub max_solves: usize,
}

/// The divert search (an unreachable target, `on_infeasible = divert`). Its own section, so
/// that the dataset's config hash (labels come from searches that never divert) ignores it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DivertConfig {
    /// Tolerance on the final time of the minimum landing error and of the fuel minimisation
    /// to its landing point, s (both are flat at their minimum, so coarser than the search's).
    pub tf_tol_s: f64,
    /// A divert may land this much further from the target than the minimum landing error,
    /// m, plus `miss_tol_rel` of it: the slack that the fuel minimisation trades (at exactly
    /// the minimum the closest point is reachable at one final time only).
    pub miss_tol_m: f64,
    /// Relative part of that slack.
    pub miss_tol_rel: f64,
    /// Solve the divert search's independent probes at once on rayon's thread pool (each
    /// level of the landing-error grid, the lockstep steps of its Brent starts, the landing
    /// areas' first fuel solves, the fuel minimisation's two points a round): a lower latency
    /// for an unreachable answer where cores are idle, no more throughput. The probes and the
    /// answer are the same either way.
    pub parallel_probes: bool,
    /// Solve a landing problem within 3 s of one already solved as the relaxation that keeps
    /// that one's tight state constraints and every control constraint (condensed, about half
    /// the time), the full problem only when the relaxation's answer does not verify
    /// ([`crate::solve::divert::solve_landing_kept`]). The answers are the full problem's.
    pub reduced_landing_solves: bool,
    /// Weight of the fuel term in the closest-landing problem's objective (the landing error's
    /// weight is 1, both normalised): a tie-break among equally close trajectories, so that the
    /// relaxations of `reduced_landing_solves` keep to its optimum. 0 = the landing error alone.
    pub miss_fuel_weight: f64,
    /// Clarabel's gap and feasibility tolerances for the closest-landing problems solved in
    /// full (the landing-error grid, the minimiser's steps away from a solved landing). Looser
    /// than the `[solver]` ones (1e-9): those probes give a landing error, wanted to well
    /// inside the divert's 0.25 % slack, and a keep mask; each factor of 10 saves about one
    /// interior-point iteration of 20. The relaxations and the fuel to a landing area, whose
    /// trajectories must pass the checker (1 g on the mass dynamics), keep the `[solver]` ones.
    pub solver_tol: f64,
    /// Clarabel's Ruiz equilibration in every divert solve (the closest landings, their
    /// relaxations, the fuel to a landing area), where the `[solver]` section's `equilibrate`
    /// holds for the full search. Off, a landing problem at a final time within 10 % of one
    /// solved earlier in the same search is solved by that solver with its data overwritten,
    /// bit for bit a new solver's answer (`solve::reuse`), on every thread of the parallel
    /// probes: about a fifth of a closest-landing solve's time here (`cargo run --release
    /// --example landing_reuse`). Labels never divert, so the datasets do not depend on it.
    pub equilibrate: bool,
    /// Solves beyond `search.max_solves` that a divert's kink search may be granted, 8 at a
    /// time, while it is closing in on V dips deeper than where it began and wants more probes
    /// than the room left (`solve::divert_kinks`); 0 keeps `search.max_solves` the cap of a
    /// divert too. Why: on a landing error of deep dips the budget stops the search one bracket
    /// short of the deepest (draw 346 of seed 20261236), and such curves are rare (4 of 114
    /// diverts), so the tail pays and the median does not.
    pub extend_solves: usize,
}

impl Config {
    /// Solver settings of the divert's closest-landing solves in full: the `[solver]` section
    /// with `divert.solver_tol` and `divert.equilibrate`.
    pub fn divert_solver(&self) -> SolverConfig {
        self.divert_fuel_solver().with_tol(self.divert.solver_tol)
    }

    /// Solver settings of the divert's other solves (the relaxed closest landings, the fuel
    /// to a landing area), whose trajectories must pass the checker: the `[solver]` section's
    /// tolerances with `divert.equilibrate`.
    pub fn divert_fuel_solver(&self) -> SolverConfig {
        SolverConfig {
            equilibrate: self.divert.equilibrate,
            ..self.solver.clone()
        }
    }
}

/// Which trained strategy models to load.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelsConfig {
    /// Model directory (manifest.json, constraints.onnx, tf.onnx); empty (the default) means
    /// the shipped models compiled into the binary.
    pub dir: std::path::PathBuf,
}

/// Tight-constraint extraction settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TightnessConfig {
    /// Normalised slack at or below which a constraint counts as tight.
    pub slack_tol: f64,
}

/// Worst violations the full-problem checker accepts, physical units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CheckerConfig {
    /// Thrust magnitude bounds, relative to the bound.
    pub thrust_rel: f64,
    /// Thrust tilt from vertical beyond the pointing angle, degrees.
    pub tilt_deg: f64,
    /// Glideslope facet violation, m.
    pub glideslope_m: f64,
    /// Speed over v_max, m/s.
    pub velocity_mps: f64,
    /// Final mass below dry mass, kg.
    pub dry_mass_kg: f64,
    /// Boundary position error, m.
    pub boundary_position_m: f64,
    /// Boundary velocity error, m/s.
    pub boundary_velocity_mps: f64,
    /// Initial mass error, kg.
    pub boundary_mass_kg: f64,
    /// Discrete dynamics residual in position, m.
    pub dynamics_position_m: f64,
    /// Discrete dynamics residual in velocity, m/s.
    pub dynamics_velocity_mps: f64,
    /// Discrete dynamics residual in mass, kg.
    pub dynamics_mass_kg: f64,
}

/// Limits on request parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LimitsConfig {
    /// Largest accepted |r0|, m.
    pub r0_max_m: f64,
    /// Largest accepted |v0|, m/s.
    pub v0_max_mps: f64,
}

impl Default for Config {
    fn default() -> Self {
        Config::from_toml_str(DEFAULT_TOML).expect("shipped config/default.toml is valid")
    }
}

pub(crate) fn positive(key: &'static str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ConfigError::Invalid {
            key,
            rule: format!("must be finite and > 0 (got {v})"),
        })
    }
}

fn finite(key: &'static str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(ConfigError::Invalid {
            key,
            rule: format!("must be finite (got {v})"),
        })
    }
}

impl Config {
    /// Parses and validates a TOML document.
    pub fn from_toml_str(text: &str) -> Result<Self, ConfigError> {
        let cfg: Config =
            toml::from_str(text).map_err(|e| ConfigError::Parse(one_line(text, &e)))?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Layers the shipped defaults, an optional TOML file and `TPDG__SECTION__KEY` environment
    /// variables (figment), then validates. A key in the file or environment that the schema
    /// does not know is an error naming it.
    pub fn load_layered(path: Option<&Path>) -> Result<Self, ConfigError> {
        use figment::providers::{Format, Toml};
        use figment::{Figment, Provider};
        let defaults = Toml::string(DEFAULT_TOML);
        let shipped = defaults
            .data()
            .map_err(|e| ConfigError::Parse(e.to_string().replace('\n', " ")))?
            .remove(&figment::Profile::Default)
            .unwrap_or_default();
        let mut fig = Figment::from(defaults);
        if let Some(p) = path {
            if !p.exists() {
                return Err(ConfigError::Io {
                    path: p.display().to_string(),
                    source: std::io::Error::from(std::io::ErrorKind::NotFound),
                });
            }
            fig = fig.merge(Toml::file(p));
        }
        // Numbers in exponent notation read as numbers ([`env::NumericEnv`]).
        let fig = fig.merge(env::NumericEnv::new(shipped));
        let cfg: Config = fig
            .extract()
            .map_err(|e| ConfigError::Parse(e.to_string().replace('\n', " ")))?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Reads, parses and validates a TOML file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml_str(&text)
    }

    /// Checks every value against its rule; the error names the key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let p = &self.planet;
        for g in p.gravity_mps2 {
            finite("planet.gravity_mps2", g)?;
        }
        positive("planet.rotation_period_s", p.rotation_period_s)?;
        finite("planet.latitude_deg", p.latitude_deg)?;
        if p.latitude_deg.abs() > 90.0 {
            return Err(ConfigError::Invalid {
                key: "planet.latitude_deg",
                rule: format!("must be within [-90, 90] (got {})", p.latitude_deg),
            });
        }

        let v = &self.vehicle;
        positive("vehicle.dry_mass_kg", v.dry_mass_kg)?;
        positive("vehicle.wet_mass_kg", v.wet_mass_kg)?;
        if v.wet_mass_kg <= v.dry_mass_kg {
            return Err(ConfigError::Invalid {
                key: "vehicle.wet_mass_kg",
                rule: format!("must exceed vehicle.dry_mass_kg ({})", v.dry_mass_kg),
            });
        }
        positive("vehicle.isp_s", v.isp_s)?;
        positive("vehicle.g0_mps2", v.g0_mps2)?;
        if v.engines == 0 {
            return Err(ConfigError::Invalid {
                key: "vehicle.engines",
                rule: "must be >= 1".into(),
            });
        }
        positive("vehicle.thrust_per_engine_n", v.thrust_per_engine_n)?;
        positive("vehicle.throttle_min", v.throttle_min)?;
        if !(v.throttle_max.is_finite() && v.throttle_max > v.throttle_min && v.throttle_max <= 1.0)
        {
            return Err(ConfigError::Invalid {
                key: "vehicle.throttle_max",
                rule: format!(
                    "must satisfy throttle_min < throttle_max <= 1 (got {} with throttle_min {})",
                    v.throttle_max, v.throttle_min
                ),
            });
        }
        // The LCvx mass linearisation z0(t) = ln(m_wet - alpha rho_max t) must exist up to
        // tf_max = (m_wet - m_dry) / (alpha rho_min), i.e. (rho_max / rho_min)(m_wet - m_dry) < m_wet.
        if v.throttle_max / v.throttle_min * (v.wet_mass_kg - v.dry_mass_kg) >= v.wet_mass_kg {
            return Err(ConfigError::Invalid {
                key: "vehicle.throttle_max",
                rule:
                    "must keep (throttle_max / throttle_min) * (wet - dry) < wet mass, or the LCvx \
                       mass linearisation ln(m_wet - alpha rho_max t) is undefined before tf_max"
                        .into(),
            });
        }
        positive("vehicle.v_max_mps", v.v_max_mps)?;

        let n = self.discretisation.nodes;
        if !(3..=1000).contains(&n) {
            return Err(ConfigError::Invalid {
                key: "discretisation.nodes",
                rule: format!("must be within [3, 1000] (got {n})"),
            });
        }

        let s = &self.solver;
        positive("solver.time_limit_s", s.time_limit_s)?;
        if s.max_iter == 0 {
            return Err(ConfigError::Invalid {
                key: "solver.max_iter",
                rule: "must be >= 1".into(),
            });
        }
        positive("solver.tol_gap_abs", s.tol_gap_abs)?;
        positive("solver.tol_gap_rel", s.tol_gap_rel)?;
        positive("solver.tol_feas", s.tol_feas)?;

        let q = &self.search;
        positive("search.tf_tol_s", q.tf_tol_s)?;
        if q.max_scan_solves < 2 {
            return Err(ConfigError::Invalid {
                key: "search.max_scan_solves",
                rule: "must be >= 2".into(),
            });
        }
        let d = &self.divert;
        positive("divert.tf_tol_s", d.tf_tol_s)?;
        positive("divert.miss_tol_m", d.miss_tol_m)?;
        if !(d.miss_tol_rel.is_finite() && (0.0..0.1).contains(&d.miss_tol_rel)) {
            return Err(ConfigError::Invalid {
                key: "divert.miss_tol_rel",
                rule: "must be in [0, 0.1)".into(),
            });
        }
        if !(d.solver_tol.is_finite() && d.solver_tol > 0.0 && d.solver_tol <= 1e-4) {
            return Err(ConfigError::Invalid {
                key: "divert.solver_tol",
                rule: "must be in (0, 1e-4]".into(),
            });
        }
        if !(d.miss_fuel_weight.is_finite() && (0.0..0.01).contains(&d.miss_fuel_weight)) {
            return Err(ConfigError::Invalid {
                key: "divert.miss_fuel_weight",
                rule: "must be in [0, 0.01) (a tie-break, not a trade of landing error for fuel)"
                    .into(),
            });
        }
        if q.max_solves < q.max_scan_solves {
            return Err(ConfigError::Invalid {
                key: "search.max_solves",
                rule: format!("must be >= search.max_scan_solves ({})", q.max_scan_solves),
            });
        }

        self.tpdg.validate()?;

        positive("tightness.slack_tol", self.tightness.slack_tol)?;

        let c = &self.checker;
        for (key, val) in [
            ("checker.thrust_rel", c.thrust_rel),
            ("checker.tilt_deg", c.tilt_deg),
            ("checker.glideslope_m", c.glideslope_m),
            ("checker.velocity_mps", c.velocity_mps),
            ("checker.dry_mass_kg", c.dry_mass_kg),
            ("checker.boundary_position_m", c.boundary_position_m),
            ("checker.boundary_velocity_mps", c.boundary_velocity_mps),
            ("checker.boundary_mass_kg", c.boundary_mass_kg),
            ("checker.dynamics_position_m", c.dynamics_position_m),
            ("checker.dynamics_velocity_mps", c.dynamics_velocity_mps),
            ("checker.dynamics_mass_kg", c.dynamics_mass_kg),
        ] {
            positive(key, val)?;
        }

        self.server.validate()?;

        positive("limits.r0_max_m", self.limits.r0_max_m)?;
        positive("limits.v0_max_mps", self.limits.v0_max_mps)?;
        Ok(())
    }
}

/// TOML errors are multi-line (they quote the source); the CLI wants one line.
fn one_line(text: &str, e: &toml::de::Error) -> String {
    let msg = e.message().trim().replace('\n', " ");
    match e.span() {
        Some(span) => {
            let line = text[..span.start.min(text.len())].matches('\n').count() + 1;
            format!("line {line}: {msg}")
        }
        None => msg,
    }
}
