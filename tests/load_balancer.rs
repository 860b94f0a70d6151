//! Replicas behind a real load balancer (Debian's haproxy; `.ci/run` and `scripts/test` install
//! it): `scripts/lb-drain` runs two `tpdg serve` instances behind HAProxy, `tpdg loadgen`
//! through it, and SIGTERM to one instance mid-run. No admitted request may be lost.
//!
//! The load is the nominal theta (a T-PDG answer of a few milliseconds) at 25 requests/s: the
//! sampler mix's infeasible draws take the whole search, which on a slow or shared CI machine
//! (10x slower solves were seen) overloads two replicas on two cores, and overload (refusals,
//! a rare 504 within issue 16's bound) is tested in `tests/hardening.rs`, not here.

use std::process::Command;

#[test]
fn draining_one_replica_loses_no_admitted_request() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = Command::new(root.join("scripts/lb-drain"))
        .args(["25", "10"])
        .env("TPDG_BIN", env!("CARGO_BIN_EXE_tpdg"))
        .env("TPDG_LB_LOAD", "--nominal")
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
