//! Bad theta and bad configuration are refused with the field or key named, both through
//! the library and through the `tpdg solve` command (exit code 2, one line on stderr).

use std::io::Write;
use std::process::{Command, Stdio};

use tpdg::config::DEFAULT_TOML;
use tpdg::{Config, ConfigError, Theta};

fn limits() -> tpdg::config::LimitsConfig {
    Config::default().limits
}

fn field_of(theta: Theta) -> (&'static str, String) {
    let e = theta.validate(&limits()).expect_err("should be invalid");
    (e.field, e.rule)
}

#[test]
fn nominal_theta_is_valid() {
    let t = Theta::nominal().validate(&limits()).unwrap();
    assert!((t.engine_angle - 10f64.to_radians()).abs() < 1e-15);
}

#[test]
fn bad_theta_names_the_field() {
    let n = Theta::nominal;
    assert_eq!(
        field_of(Theta {
            engine_angle_deg: f64::NAN,
            ..n()
        })
        .0,
        "engine_angle_deg"
    );
    assert_eq!(
        field_of(Theta {
            engine_angle_deg: 90.0,
            ..n()
        })
        .0,
        "engine_angle_deg"
    );
    assert_eq!(
        field_of(Theta {
            engine_angle_deg: -1.0,
            ..n()
        })
        .0,
        "engine_angle_deg"
    );
    assert!(
        Theta {
            engine_angle_deg: 0.0,
            ..n()
        }
        .validate(&limits())
        .is_ok()
    );
    assert_eq!(
        field_of(Theta {
            glideslope_deg: 0.0,
            ..n()
        })
        .0,
        "glideslope_deg"
    );
    assert_eq!(
        field_of(Theta {
            glideslope_deg: 90.5,
            ..n()
        })
        .0,
        "glideslope_deg"
    );
    assert!(
        Theta {
            glideslope_deg: 90.0,
            ..n()
        }
        .validate(&limits())
        .is_ok()
    );
    assert_eq!(
        field_of(Theta {
            pointing_deg: 0.0,
            ..n()
        })
        .0,
        "pointing_deg"
    );
    assert_eq!(
        field_of(Theta {
            pointing_deg: f64::INFINITY,
            ..n()
        })
        .0,
        "pointing_deg"
    );
    let (f, rule) = field_of(Theta {
        r0: vec![1.0, 2.0],
        ..n()
    });
    assert_eq!(f, "r0");
    assert!(rule.contains("exactly 3"), "{rule}");
    assert_eq!(
        field_of(Theta {
            r0: vec![1.0, 2.0, 3.0, 4.0],
            ..n()
        })
        .0,
        "r0"
    );
    assert_eq!(
        field_of(Theta {
            r0: vec![1.0, f64::NAN, 3.0],
            ..n()
        })
        .0,
        "r0"
    );
    let (f, rule) = field_of(Theta {
        r0: vec![1e6, 0.0, 0.0],
        ..n()
    });
    assert_eq!(f, "r0");
    assert!(rule.contains("magnitude"), "{rule}");
    assert_eq!(field_of(Theta { v0: vec![], ..n() }).0, "v0");
    assert_eq!(
        field_of(Theta {
            v0: vec![0.0, 0.0, -1e4],
            ..n()
        })
        .0,
        "v0"
    );
}

#[test]
fn theta_json_refuses_unknown_and_missing_fields() {
    let ok = r#"{"engine_angle_deg": 10, "glideslope_deg": 80, "pointing_deg": 60, "r0": [2000, 2000, 1000], "v0": [-15, -15, -30]}"#;
    let t: Theta = serde_json::from_str(ok).unwrap();
    assert_eq!(t, Theta::nominal());
    let extra = ok.replace("\"v0\"", "\"speed\": 3, \"v0\"");
    let e = serde_json::from_str::<Theta>(&extra)
        .unwrap_err()
        .to_string();
    assert!(e.contains("unknown field `speed`"), "{e}");
    let missing = r#"{"engine_angle_deg": 10, "glideslope_deg": 80, "r0": [0,0,1], "v0": [0,0,0]}"#;
    let e = serde_json::from_str::<Theta>(missing)
        .unwrap_err()
        .to_string();
    assert!(e.contains("pointing_deg"), "{e}");
}

#[test]
fn default_config_is_problem_md() {
    let c = Config::default();
    assert_eq!(c.discretisation.nodes, 50);
    assert_eq!(c.planet.gravity_mps2, [0.0, 0.0, -3.7114]);
    assert_eq!(c.planet.rotation_period_s, 88642.44);
    assert_eq!(c.planet.latitude_deg, 30.0);
    assert_eq!(
        (c.vehicle.dry_mass_kg, c.vehicle.wet_mass_kg),
        (1505.0, 1905.0)
    );
    assert_eq!((c.vehicle.isp_s, c.vehicle.g0_mps2), (225.0, 9.807));
    assert_eq!(
        (c.vehicle.engines, c.vehicle.thrust_per_engine_n),
        (6, 3100.0)
    );
    assert_eq!((c.vehicle.throttle_min, c.vehicle.throttle_max), (0.3, 0.8));
    assert!((c.vehicle.v_max_mps - 500.0 / 3.6).abs() < 1e-9);
    let p = tpdg::Problem::new(&c, &Theta::nominal().validate(&c.limits).unwrap());
    let cos_phi = 10f64.to_radians().cos();
    assert!((p.rho_min - 6.0 * 0.3 * 3100.0 * cos_phi).abs() < 1e-9);
    assert!((p.rho_max - 6.0 * 0.8 * 3100.0 * cos_phi).abs() < 1e-9);
    assert!((p.alpha - 1.0 / (225.0 * 9.807 * cos_phi)).abs() < 1e-15);
    let w = 2.0 * std::f64::consts::PI / 88642.44;
    assert!((p.omega.x - w * 30f64.to_radians().cos()).abs() < 1e-18);
    assert!((p.omega.z - w * 30f64.to_radians().sin()).abs() < 1e-18);
    assert_eq!(p.omega.y, 0.0);
}

fn config_err(edit: impl Fn(&str) -> String) -> ConfigError {
    Config::from_toml_str(&edit(DEFAULT_TOML)).expect_err("should be refused")
}

#[test]
fn bad_config_names_the_key() {
    let e = config_err(|s| s.replace("nodes = 50", "nodes = 50\nnodez = 3")).to_string();
    assert!(e.contains("unknown field `nodez`"), "{e}");
    let e = config_err(|s| s.replace("[limits]", "[limits]\nextra = 1")).to_string();
    assert!(e.contains("unknown field `extra`"), "{e}");
    // A misspelt family in a keep set is refused, not silently kept nowhere.
    let e = config_err(|s| {
        s.replace(
            "[tpdg.replan_keep]",
            "[tpdg.replan_keep]\nthrust_low = true",
        )
    })
    .to_string();
    assert!(e.contains("unknown field `thrust_low`"), "{e}");
    // The [tpdg] keys' rules, each refusal naming its key.
    for (from, to, key) in [
        (
            "previous_plan_tf_rel = [0.0,",
            "previous_plan_tf_rel = [-1.0,",
            "tpdg.previous_plan_tf_rel",
        ),
        (
            "near_touchdown_tf_rel = [0.03,",
            "near_touchdown_tf_rel = [1.5,",
            "tpdg.near_touchdown_tf_rel",
        ),
        (
            "near_touchdown_s = 10.0",
            "near_touchdown_s = -1.0",
            "tpdg.near_touchdown_s",
        ),
        (
            "short_replan_s = 25.0",
            "short_replan_s = nan",
            "tpdg.short_replan_s",
        ),
        (
            "replan_expand_rel = [0.2,",
            "replan_expand_rel = [0.0,",
            "tpdg.replan_expand_rel",
        ),
        (
            "reduced_lossless_rounds = 1",
            "reduced_lossless_rounds = 5",
            "tpdg.reduced_lossless_rounds",
        ),
        (
            "coarse_edge_nodes = 12",
            "coarse_edge_nodes = 2",
            "tpdg.coarse_edge_nodes",
        ),
        (
            "coarse_edge_margin_rel = 0.005",
            "coarse_edge_margin_rel = -0.1",
            "tpdg.coarse_edge_margin_rel",
        ),
        (
            "coarse_edge_min_elapsed_s = 6.0",
            "coarse_edge_min_elapsed_s = -1.0",
            "tpdg.coarse_edge_min_elapsed_s",
        ),
        (
            "coarse_edge_step_rel = 0.08",
            "coarse_edge_step_rel = 0.0",
            "tpdg.coarse_edge_step_rel",
        ),
        (
            "probe_step_rel = 0.005",
            "probe_step_rel = 0.0",
            "tpdg.probe_step_rel",
        ),
        (
            "probe_step_growth = 2.0",
            "probe_step_growth = 0.5",
            "tpdg.probe_step_growth",
        ),
        (
            "probe_floor_frac = 0.15",
            "probe_floor_frac = 0.7",
            "tpdg.probe_floor_frac",
        ),
        (
            "probe_floor_min_gain_rel = 3e-4",
            "probe_floor_min_gain_rel = -1.0",
            "tpdg.probe_floor_min_gain_rel",
        ),
        (
            "probe_floor_max_age_s = 6.0",
            "probe_floor_max_age_s = nan",
            "tpdg.probe_floor_max_age_s",
        ),
        (
            "follow_up_keep_slack = 1e-4",
            "follow_up_keep_slack = -1e-4",
            "tpdg.follow_up_keep_slack",
        ),
        // Looser than 1e-4 is refused: landing errors must stay well inside the divert's own
        // slack (0.25 %).
        (
            "solver_tol = 1e-6",
            "solver_tol = 1e-3",
            "divert.solver_tol",
        ),
        ("solver_tol = 1e-6", "solver_tol = 0.0", "divert.solver_tol"),
    ] {
        let e = config_err(|s| s.replace(from, to)).to_string();
        assert!(e.contains(key), "{key}: {e}");
    }
    let e = config_err(|s| s.replace("throttle_min = 0.3", "throttle_min = nan")).to_string();
    assert!(e.contains("vehicle.throttle_min"), "{e}");
    let e = config_err(|s| s.replace("throttle_max = 0.8", "throttle_max = 0.2")).to_string();
    assert!(e.contains("vehicle.throttle_max"), "{e}");
    let e = config_err(|s| s.replace("wet_mass_kg = 1905.0", "wet_mass_kg = 1000.0")).to_string();
    assert!(e.contains("vehicle.wet_mass_kg"), "{e}");
    let e = config_err(|s| s.replace("nodes = 50", "nodes = 2")).to_string();
    assert!(e.contains("discretisation.nodes"), "{e}");
    let e = config_err(|s| s.replace("isp_s = 225.0", "isp_s = -1.0")).to_string();
    assert!(e.contains("vehicle.isp_s"), "{e}");
    let e = config_err(|s| s.replace("nodes = 50", "nodes = \"fifty\"")).to_string();
    assert!(e.contains("invalid type"), "{e}");
    let e = config_err(|s| s.replace("v0_max_mps = 500.0\n", "")).to_string();
    assert!(e.contains("missing field `v0_max_mps`"), "{e}");
}

fn tpdg(args: &[&str], stdin: &str) -> (i32, String, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_tpdg"))
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn tpdg");
    // The command may exit (invalid config or flags) before reading stdin: a broken pipe
    // here is expected then, and the exit code below is what the test checks.
    let _ = child.stdin.take().unwrap().write_all(stdin.as_bytes());
    let out = child.wait_with_output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn cli_solves_nominal_from_stdin() {
    let theta = serde_json::to_string(&Theta::nominal()).unwrap();
    let (code, out, _) = tpdg(&["solve", "--mode", "full", "-"], &theta);
    assert_eq!(code, 0);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["status"], "optimal");
    assert_eq!(v["path"], "full");
    assert!((v["tf_s"].as_f64().unwrap() - 46.585).abs() < 0.01);
    assert!(v["solves"].as_u64().unwrap() > 1);
    assert!(v["timings_ms"]["total"].as_f64().unwrap() > 0.0);
    assert_eq!(v["trajectory"]["t_s"].as_array().unwrap().len(), 50);
    assert_eq!(v["trajectory"]["thrust_n"].as_array().unwrap().len(), 49);
    // thrust_n[k] = mass_kg[k] * u_k: magnitude within the thrust bounds.
    let t0: Vec<f64> = v["trajectory"]["thrust_n"][0]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let mag = (t0[0] * t0[0] + t0[1] * t0[1] + t0[2] * t0[2]).sqrt();
    assert!(mag <= 6.0 * 0.8 * 3100.0 * 10f64.to_radians().cos() * (1.0 + 1e-6));
}

#[test]
fn cli_fixed_tf_infeasible_is_exit_0() {
    let theta = serde_json::to_string(&Theta::nominal()).unwrap();
    let (code, out, _) = tpdg(&["solve", "--tf", "20", "-"], &theta);
    assert_eq!(code, 0);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["status"], "infeasible");
    assert!(v["reason"].as_str().unwrap().contains("infeasible"));
    assert!(v.get("trajectory").is_none());
}

#[test]
fn cli_invalid_input_is_exit_2_one_line() {
    let bad = r#"{"engine_angle_deg": 95, "glideslope_deg": 80, "pointing_deg": 60, "r0": [2000, 2000, 1000], "v0": [-15, -15, -30]}"#;
    let (code, out, err) = tpdg(&["solve", "-"], bad);
    assert_eq!(code, 2);
    assert!(out.is_empty());
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("engine_angle_deg"), "{err}");

    let (code, _, err) = tpdg(&["solve", "-"], "{not json");
    assert_eq!(code, 2);
    assert_eq!(err.trim().lines().count(), 1, "{err}");

    let dir = std::env::temp_dir().join(format!("tpdg-cfg-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = dir.join("bad.toml");
    std::fs::write(
        &cfg,
        DEFAULT_TOML.replace("[solver]", "[solver]\nturbo = true"),
    )
    .unwrap();
    let theta = serde_json::to_string(&Theta::nominal()).unwrap();
    let (code, _, err) = tpdg(&["solve", "--config", cfg.to_str().unwrap(), "-"], &theta);
    assert_eq!(code, 2);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("turbo"), "{err}");

    let (code, _, err) = tpdg(&["solve", "--tf=-3", "-"], &theta);
    assert_eq!(code, 2);
    assert!(err.contains("--tf"), "{err}");
}

#[test]
fn cli_tpdg_mode_with_oracle() {
    let theta = serde_json::to_string(&Theta::nominal()).unwrap();
    let (code, out, _) = tpdg(
        &["solve", "--mode", "tpdg", "--predictor", "oracle", "-"],
        &theta,
    );
    assert_eq!(code, 0);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["status"], "optimal");
    assert_eq!(v["path"], "reduced");
    assert!((v["strategy"]["predicted_tf_s"].as_f64().unwrap() - 46.585).abs() < 0.01);
    assert!(!v["strategy"]["tight"].as_array().unwrap().is_empty());
    assert!(v["guard"]["max_violation"]["tilt_deg"].is_number());
    for phase in [
        "predict",
        "reduced_solve",
        "guard",
        "repair",
        "refine",
        "fallback",
        "total",
    ] {
        assert!(v["timings_ms"][phase].is_number(), "timings_ms.{phase}");
    }
    // A corrupted prediction is repaired, still verified.
    let (code, out, _) = tpdg(
        &[
            "solve",
            "--mode",
            "tpdg",
            "--flip-bits",
            "40",
            "--tf-shift",
            "-0.05",
            "-",
        ],
        &theta,
    );
    assert_eq!(code, 0);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["status"], "optimal");
    assert_ne!(v["path"], "reduced");
    assert_eq!(v["guard"]["passed"], true);
}

#[test]
fn cli_tpdg_mode_infeasible_is_exit_0() {
    let theta = r#"{"engine_angle_deg": 10, "glideslope_deg": 80, "pointing_deg": 60, "r0": [100, 100, 300], "v0": [0, 0, -130]}"#;
    let (code, out, _) = tpdg(&["solve", "--mode", "tpdg", "-"], theta);
    assert_eq!(code, 0);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["status"], "infeasible");
    // Falling at 130 m/s from 300 m: no safe landing anywhere, certified from the start.
    let reason = v["reason"].as_str().unwrap();
    assert!(reason.contains("no safe landing"), "{reason}");
    assert!(v["divert"].is_null() && v.get("divert").is_some(), "{v}");
    let (code, out, _) = tpdg(
        &["solve", "--mode", "tpdg", "--on-infeasible", "report", "-"],
        theta,
    );
    assert_eq!(code, 0);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    // The same verdict, certified from the start, without the divert.
    assert_eq!(v["status"], "infeasible");
    assert!(
        v["reason"].as_str().unwrap().contains("no safe landing"),
        "{v}"
    );
    assert!(v.get("divert").is_none(), "{v}");
    let (code, _, err) = tpdg(&["solve", "--mode", "tpdg", "--tf", "40", "-"], theta);
    assert_eq!(code, 2);
    assert!(err.contains("--mode full"), "{err}");
}

#[test]
fn serve_config_is_layered_with_environment_and_validated() {
    let run = |env: &[(&str, &str)]| {
        let out = Command::new(env!("CARGO_BIN_EXE_tpdg"))
            .args(["serve", "--listen", "127.0.0.1:0"])
            .envs(env.iter().copied())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .output()
            .unwrap();
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    let (code, err) = run(&[("TPDG__SERVER__LOG_FORMAT", "xml")]);
    assert_eq!(code, Some(2));
    assert!(err.contains("server.log_format"), "{err}");
    let (code, err) = run(&[("TPDG__SERVER__TURBO", "1")]);
    assert_eq!(code, Some(2));
    assert!(err.contains("turbo"), "{err}");
    let (code, err) = run(&[("TPDG__MODELS__DIR", "/nonexistent")]);
    assert_eq!(code, Some(2));
    assert!(err.contains("degraded_ok"), "{err}");
}

/// Numbers in `TPDG__SECTION__KEY` variables are read as a user writes them, exponents
/// included (figment alone reads `1e-9` as a string), and still checked against their rules.
#[test]
fn environment_numbers_may_use_exponents() {
    let theta = serde_json::to_string(&Theta::nominal()).unwrap();
    let run = |env: &[(&str, &str)]| {
        let mut child = Command::new(env!("CARGO_BIN_EXE_tpdg"))
            .args(["solve", "--mode", "full", "-"])
            .envs(env.iter().copied())
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        child
            .stdin
            .take()
            .unwrap()
            .write_all(theta.as_bytes())
            .unwrap();
        let out = child.wait_with_output().unwrap();
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    for ok in ["1e-9", "1E-6", "0.000001", "1.0e-5"] {
        let (code, err) = run(&[("TPDG__DIVERT__SOLVER_TOL", ok)]);
        assert_eq!(code, Some(0), "{ok}: {err}");
    }
    // Parsed as a number, so the rule (0, 1e-4] applies and names the field.
    let (code, err) = run(&[("TPDG__DIVERT__SOLVER_TOL", "1e-3")]);
    assert_eq!(code, Some(2));
    assert!(err.contains("divert.solver_tol"), "{err}");
    // Not a number at all: the key is named.
    let (code, err) = run(&[("TPDG__SEARCH__MAX_SOLVES", "many")]);
    assert_eq!(code, Some(2));
    assert!(
        err.contains("MAX_SOLVES") || err.contains("max_solves"),
        "{err}"
    );
}

#[test]
fn cli_default_mode_is_tpdg_with_the_shipped_models() {
    let theta = serde_json::to_string(&Theta::nominal()).unwrap();
    let (code, out, err) = tpdg(&["solve", "-"], &theta);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["status"], "optimal");
    assert_ne!(v["path"], "full");
    assert_eq!(v["pipeline"]["predictor"], "onnx");
    assert_eq!(v["guard"]["passed"], true);
}

/// The shipped models are compiled into the binary: `tpdg solve nominal.json` run from a fresh
/// directory (no `models/` beside it) answers on the reduced path with them, and a configured
/// model directory still overrides them (here one that does not exist: exit 2 naming it).
#[test]
fn cli_solve_from_any_directory_uses_the_embedded_models() {
    let dir = std::env::temp_dir().join(format!("tpdg-anywhere-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let theta = dir.join("nominal.json");
    std::fs::write(&theta, serde_json::to_string(&Theta::nominal()).unwrap()).unwrap();
    let run = |envs: &[(&str, &str)]| {
        let out = Command::new(env!("CARGO_BIN_EXE_tpdg"))
            .args(["solve", "nominal.json"])
            .current_dir(&dir)
            .env_remove("TPDG__MODELS__DIR")
            .envs(envs.iter().copied())
            .stdin(Stdio::null())
            .output()
            .unwrap();
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stdout).into_owned(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    let (code, out, err) = run(&[]);
    assert_eq!(code, Some(0), "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["status"], "optimal");
    assert_eq!(v["path"], "reduced", "{out}");
    assert_eq!(v["pipeline"]["predictor"], "onnx");
    assert_eq!(v["guard"]["passed"], true);

    let (code, _, err) = run(&[("TPDG__MODELS__DIR", "no-such-models")]);
    assert_eq!(code, Some(2));
    assert!(err.contains("no-such-models"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
