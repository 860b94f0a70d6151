//! Replicas behind a real load balancer (Debian's haproxy; `.ci/run` and `scripts/test` install
//! it): `scripts/lb-drain` runs two `tpdg serve` instances behind HAProxy, `tpdg loadgen`
//! through it, and SIGTERM to one instance mid-run. No admitted request may be lost.

use std::process::Command;

#[test]
fn draining_one_replica_loses_no_admitted_request() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = Command::new(root.join("scripts/lb-drain"))
        .args(["40", "6"])
        .env("TPDG_BIN", env!("CARGO_BIN_EXE_tpdg"))
        .output()
        .expect("run scripts/lb-drain");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    let line = stdout
        .lines()
        .last()
        .unwrap_or_else(|| panic!("no summary: {stderr}"));
    let v: serde_json::Value =
        serde_json::from_str(line).unwrap_or_else(|e| panic!("{e}: {stdout} {stderr}"));
    assert!(out.status.success(), "{v} {stderr}");
    // Every request got an answer, and only 200 (solved) or 503 (refused before admission).
    assert_eq!(v["lost"], 0, "{v}");
    let answered: u64 = v["by_status"]
        .as_object()
        .unwrap()
        .values()
        .map(|n| n.as_u64().unwrap())
        .sum();
    assert_eq!(answered, v["sent"].as_u64().unwrap(), "{v}");
    assert!(v["sent"].as_u64().unwrap() >= 200, "{v}");
    assert_eq!(v["drained_exit_code"], 0, "{v}");
    // The balancer moved the traffic: the other replica answered after the drain.
    assert!(
        v["instance_b_answers_after_drain"].as_u64().unwrap() > 0,
        "{v}"
    );
}
