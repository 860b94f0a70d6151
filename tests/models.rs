//! The shipped models: tract reproduces PyTorch on the training script's fixture inputs, batch
//! and single predictions agree, and the loader refuses a wrong fingerprint, another format
//! and corrupt files with clear errors.

use std::path::{Path, PathBuf};

use tpdg::predict::{ModelError, OnnxPredictor, StrategyPredictor};
use tpdg::solve::{Path as SolvePath, Status, solve_tpdg};
use tpdg::{Config, Problem, Theta};

fn shipped() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("models")
}

/// A copy of the shipped model directory, to damage.
fn copy_models(name: &str) -> PathBuf {
    let dst = std::env::temp_dir().join(format!("tpdg-models-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dst);
    std::fs::create_dir_all(&dst).unwrap();
    for f in ["manifest.json", "constraints.onnx", "tf.onnx"] {
        std::fs::copy(shipped().join(f), dst.join(f)).unwrap();
    }
    dst
}

#[derive(serde::Deserialize)]
struct Fixture {
    theta: Vec<Vec<f32>>,
    tight_prob: Vec<Vec<f32>>,
    tf_s: Vec<f32>,
}

#[test]
fn tract_matches_pytorch_on_fixture_inputs() {
    let p = OnnxPredictor::load(&shipped(), &Config::default()).expect("shipped models load");
    let f: Fixture =
        serde_json::from_str(&std::fs::read_to_string(shipped().join("fixture.json")).unwrap())
            .unwrap();
    assert!(f.theta.len() >= 4);
    let batch = p.predict_rows(&f.theta).unwrap();
    for (i, row) in f.theta.iter().enumerate() {
        let single = p.predict_rows(std::slice::from_ref(row)).unwrap().remove(0);
        for got in [&batch[i], &single] {
            assert_eq!(got.tight_prob.len(), 397);
            for (a, b) in got.tight_prob.iter().zip(&f.tight_prob[i]) {
                assert!((a - b).abs() <= 1e-4, "row {i}: prob {a} vs PyTorch {b}");
            }
            assert!(
                (got.tf_s - f.tf_s[i]).abs() <= 1e-4,
                "row {i}: tf {} vs {}",
                got.tf_s,
                f.tf_s[i]
            );
        }
    }
}

#[test]
fn models_predict_and_drive_the_pipeline_on_nominal() {
    let cfg = Config::default();
    let p = OnnxPredictor::load(&shipped(), &cfg).unwrap();
    let problem = Problem::new(&cfg, &Theta::nominal().validate(&cfg.limits).unwrap());
    let s = p.predict(&problem).unwrap().expect("a strategy");
    assert_eq!(s.fingerprint, problem.catalogue().fingerprint(&cfg));
    // tf* = 46.585 s for the nominal theta (problem.md); the model is trained to < 0.5 s RMSE.
    assert!((s.tf_s - 46.585).abs() < 1.0, "predicted tf {}", s.tf_s);
    let r = solve_tpdg(&problem, &p, None);
    assert_eq!(r.status, Status::Optimal);
    assert_ne!(r.path, SolvePath::Fallback);
    assert!(r.solution.unwrap().guard.passed);
    let row = p.input_row(&Theta::nominal(), cfg.vehicle.wet_mass_kg);
    assert_eq!(p.predict_rows(&[row]).unwrap().len(), 1);
}

#[test]
fn loader_refuses_wrong_fingerprint() {
    let dir = copy_models("fingerprint");
    let path = dir.join("manifest.json");
    let mut m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    m["layout_fingerprint"] = "00000000deadbeef".into();
    std::fs::write(&path, m.to_string()).unwrap();
    let e = OnnxPredictor::load(&dir, &Config::default()).unwrap_err();
    assert!(matches!(e, ModelError::Fingerprint { .. }), "{e}");
    assert!(
        e.to_string().contains("00000000deadbeef") && e.to_string().contains("retrain"),
        "{e}"
    );
    // The same models under another layout (N = 40) are refused too.
    let mut cfg = Config::default();
    cfg.discretisation.nodes = 40;
    let e = OnnxPredictor::load(&shipped(), &cfg).unwrap_err();
    assert!(matches!(e, ModelError::Fingerprint { .. }), "{e}");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn loader_refuses_corrupt_files() {
    let dir = copy_models("corrupt");
    std::fs::write(dir.join("constraints.onnx"), b"this is not an onnx graph").unwrap();
    let e = OnnxPredictor::load(&dir, &Config::default()).unwrap_err();
    assert!(matches!(e, ModelError::Onnx { .. }), "{e}");
    assert!(e.to_string().contains("constraints.onnx"), "{e}");

    let dir2 = copy_models("truncated");
    let bytes = std::fs::read(dir2.join("tf.onnx")).unwrap();
    std::fs::write(dir2.join("tf.onnx"), &bytes[..bytes.len() / 2]).unwrap();
    let e = OnnxPredictor::load(&dir2, &Config::default()).unwrap_err();
    assert!(matches!(e, ModelError::Onnx { .. }), "{e}");

    std::fs::write(dir2.join("manifest.json"), b"{ not json").unwrap();
    let e = OnnxPredictor::load(&dir2, &Config::default()).unwrap_err();
    assert!(matches!(e, ModelError::Manifest { .. }), "{e}");

    std::fs::remove_file(dir2.join("manifest.json")).unwrap();
    let e = OnnxPredictor::load(&dir2, &Config::default()).unwrap_err();
    assert!(matches!(e, ModelError::Manifest { .. }), "{e}");
    for d in [dir, dir2] {
        let _ = std::fs::remove_dir_all(d);
    }
}

/// The models' domain (`inputs.range` in the manifest, over theta and the current mass): a
/// state outside it (here a mass below any the training descents reached) is not predicted but
/// answered by the full search, with the reason; a re-planning state inside it, at its current
/// mass, is predicted (whether the reduced solve then passes is the pipeline's business:
/// `tests/server.rs` and `tests/clients.rs` check re-plans take the fast path).
#[test]
fn out_of_domain_problems_fall_back_with_the_reason() {
    use tpdg::predict::PredictError;
    let cfg = Config::default();
    let p = OnnxPredictor::load(&shipped(), &cfg).unwrap();
    assert!(p.reads_mass(), "the shipped models read the current mass");
    let low = Theta {
        r0: vec![300.0, 200.0, 150.0],
        v0: vec![-5.0, -4.0, -10.0],
        ..Theta::nominal()
    };
    let low_si = low.validate(&cfg.limits).unwrap();
    // 1510 kg: 5 kg of propellant left, far below the lightest training state.
    let problem = Problem::with_initial_mass(&cfg, &low_si, 1510.0).unwrap();
    match p.predict(&problem) {
        Err(PredictError::OutOfDomain(m)) => assert!(m.contains("m0_kg"), "{m}"),
        other => panic!("expected out of domain, got {other:?}"),
    }
    // The full search answers it (5 kg of propellant cannot land it: a certified infeasible).
    let resp = solve_tpdg(&problem, &p, None);
    assert_eq!(resp.path, SolvePath::Fallback);
    assert_eq!(resp.status, Status::Infeasible, "{:?}", resp.reason);
    assert_eq!(resp.pipeline.as_ref().map(|p| p.tf_attempts), Some(0));

    let si = Theta::nominal().validate(&cfg.limits).unwrap();
    assert!(p.predict(&Problem::new(&cfg, &si)).unwrap().is_some());
    // A re-plan 300 m out at 1,850 kg (about 55 kg burnt): inside the envelope.
    let replan = Problem::with_initial_mass(&cfg, &low_si, 1850.0).unwrap();
    assert!(p.predict(&replan).unwrap().is_some());
    let r = solve_tpdg(&replan, &p, None);
    assert_eq!(r.status, Status::Optimal);
    assert!(r.solution.unwrap().guard.passed);
    // Masses outside (dry, wet] are refused with the rule.
    for bad in [1505.0, 1905.5, f64::NAN] {
        let e = Problem::with_initial_mass(&cfg, &si, bad).unwrap_err();
        assert!(e.contains("(1505, 1905]"), "{e}");
    }
}
