//! No Docker engine runs here, so the Dockerfile is checked statically: every path it
//! copies from the build context exists, and the runtime stage is the service, non-root,
//! with a health check on /livez.

use std::path::Path;

#[test]
fn dockerfile_copies_existing_files_and_runs_the_service() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("Dockerfile")).unwrap();
    let mut copies = 0;
    for line in text
        .lines()
        .map(str::trim)
        .filter(|l| l.starts_with("COPY ") && !l.contains("--from="))
    {
        let parts: Vec<&str> = line.split_whitespace().collect();
        for src in &parts[1..parts.len() - 1] {
            assert!(root.join(src).exists(), "Dockerfile copies missing {src}");
            copies += 1;
        }
    }
    assert!(copies >= 6);
    for f in [
        "models/manifest.json",
        "models/constraints.onnx",
        "models/tf.onnx",
        "config/default.toml",
    ] {
        assert!(root.join(f).is_file(), "{f} must ship in the image");
    }
    // The build stage has every input of `cargo build`: the build script compiles proto/.
    for input in ["build.rs", "proto", "src", "Cargo.lock"] {
        assert!(
            text.lines().any(|l| l.trim().starts_with("COPY ")
                && l.split_whitespace()
                    .any(|w| w == input || w == format!("{input}/"))),
            "the build stage must copy {input}"
        );
    }
    assert!(text.contains("GRPC_LISTEN=0.0.0.0:50051"));
    assert!(text.contains("ENTRYPOINT [\"tpdg\", \"serve\"]"));
    assert!(text.contains("HEALTHCHECK") && text.contains("/livez"));
    assert!(
        text.lines()
            .any(|l| l.trim().starts_with("USER ") && !l.contains("root"))
    );
}

/// The compose file runs the service and the simulator against it by service name, the
/// simulator only once the service reports healthy.
#[test]
fn compose_runs_the_simulator_against_the_service() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("docker-compose.yml")).unwrap();
    for needle in [
        "  tpdg:",
        "  sim:",
        "build: .",
        "condition: service_healthy",
        "\"tpdg\", \"sim\", \"--url\", \"http://tpdg:8080\"",
    ] {
        assert!(text.contains(needle), "docker-compose.yml lacks {needle}");
    }
}

/// Every `TPDG__SECTION__KEY` the compose file sets (the production profile's tokens, TLS and
/// admin listener) is a real configuration key, so the setting shown is one the service reads.
#[test]
fn compose_environment_names_real_config_keys() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("docker-compose.yml")).unwrap();
    let config: toml::Value = tpdg::config::DEFAULT_TOML.parse().unwrap();
    let mut seen = 0;
    for line in text.lines().map(str::trim) {
        let Some(rest) = line.strip_prefix("TPDG__") else {
            continue;
        };
        let key = rest.split(':').next().unwrap();
        let (section, name) = key.split_once("__").unwrap();
        let (section, name) = (section.to_ascii_lowercase(), name.to_ascii_lowercase());
        assert!(
            config.get(&section).and_then(|s| s.get(&name)).is_some(),
            "docker-compose.yml sets {line}, which is not a key of config/default.toml"
        );
        seen += 1;
    }
    assert!(
        seen >= 4,
        "the production profile sets its keys ({seen} seen)"
    );
    assert!(text.contains("profiles: [\"production\"]"));
}
