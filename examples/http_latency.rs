//! Latency of `POST /solve` over HTTP on loopback, one request at a time:
//! `cargo run --release --example http_latency -- URL COUNT SEED [MODE]` against a running
//! `tpdg serve`. theta are draws of the paper's sampler; prints p50/p99/max of the round trip
//! and the server-side total, and the status counts.

use std::collections::BTreeMap;
use std::time::Instant;

use tpdg::dataset::ThetaSampler;

fn main() {
    let mut args = std::env::args().skip(1);
    let url = args
        .next()
        .unwrap_or_else(|| "http://127.0.0.1:8080".into());
    let count: u64 = args.next().map_or(500, |s| s.parse().expect("COUNT"));
    let seed: u64 = args.next().map_or(123, |s| s.parse().expect("SEED"));
    let mode = args.next().unwrap_or_else(|| "tpdg".into());
    let agent: ureq::Agent = ureq::Agent::config_builder()
        .http_status_as_error(false)
        .build()
        .into();
    let sampler = ThetaSampler::paper(seed);
    let (mut rtt, mut server) = (Vec::new(), Vec::new());
    let mut statuses = BTreeMap::<String, usize>::new();
    for i in 0..count {
        let body = serde_json::json!({ "theta": sampler.draw(i), "mode": mode, "include_trajectory": true });
        let t = Instant::now();
        let mut r = agent
            .post(format!("{url}/solve"))
            .header("Content-Type", "application/json")
            .send(body.to_string())
            .expect("request");
        let text = r.body_mut().read_to_string().expect("body");
        rtt.push(t.elapsed().as_secs_f64() * 1e3);
        let v: serde_json::Value = serde_json::from_str(&text).expect("JSON");
        let key = format!(
            "{} {}",
            r.status().as_u16(),
            v["status"]
                .as_str()
                .or(v["error"]["code"].as_str())
                .unwrap_or("?")
        );
        *statuses.entry(key).or_default() += 1;
        if let Some(ms) = v["timings_ms"]["total"].as_f64() {
            server.push(ms);
        }
    }
    let pct = |v: &mut Vec<f64>, p: f64| {
        v.sort_by(f64::total_cmp);
        v[((p * (v.len() - 1) as f64).round() as usize).min(v.len() - 1)]
    };
    println!("{count} requests, mode {mode}: {statuses:?}");
    println!(
        "round trip ms: p50 {:.2}  p99 {:.2}  max {:.2}",
        pct(&mut rtt, 0.5),
        pct(&mut rtt, 0.99),
        pct(&mut rtt, 1.0)
    );
    println!(
        "server total ms: p50 {:.2}  p99 {:.2}  max {:.2}",
        pct(&mut server, 0.5),
        pct(&mut server, 0.99),
        pct(&mut server, 1.0)
    );
}
