//! Serving under overload and attack, as an operator meets it: admission by deadline (fast
//! T-PDG work beside refused full searches), half-sent requests and idle connections closed
//! within the configured timeouts, the connection limit, bearer tokens over HTTP and gRPC,
//! TLS round trips with a certificate generated here (the `openssl` command line), and the
//! gRPC port following `--listen`.

mod common;

use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use common::TestServer;
use serde_json::{Value, json};
use tpdg::{Config, Theta};

fn rt() -> tokio::runtime::Runtime {
    tokio::runtime::Runtime::new().unwrap()
}

/// Reads until the peer closes (or `limit` passes); returns what arrived and when it closed.
fn read_until_closed(s: &mut TcpStream, limit: Duration) -> (String, Option<Duration>) {
    let start = Instant::now();
    s.set_read_timeout(Some(Duration::from_millis(50))).unwrap();
    let mut got = Vec::new();
    let mut buf = [0u8; 4096];
    while start.elapsed() < limit {
        match s.read(&mut buf) {
            Ok(0) => return (String::from_utf8_lossy(&got).into(), Some(start.elapsed())),
            Ok(n) => got.extend_from_slice(&buf[..n]),
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) => {}
            Err(_) => return (String::from_utf8_lossy(&got).into(), Some(start.elapsed())),
        }
    }
    (String::from_utf8_lossy(&got).into(), None)
}

fn timeouts(header_ms: u64, body_ms: u64) -> Config {
    let mut cfg = Config::default();
    cfg.server.header_read_timeout_ms = header_ms;
    cfg.server.body_read_timeout_ms = body_ms;
    cfg
}

/// Headers that never finish, a body that never arrives, and an idle keep-alive connection are
/// each closed within their timeout (plus scheduling slack), not held open.
#[test]
fn half_sent_requests_and_idle_connections_are_closed_within_the_timeouts() {
    let s = TestServer::start(timeouts(400, 600));
    // 1. Headers cut off (slowloris): closed without an answer.
    let mut c = TcpStream::connect(s.addr).unwrap();
    c.write_all(b"POST /solve HTTP/1.1\r\nHost: tpdg\r\nContent-Type: appl")
        .unwrap();
    let (_, closed) = read_until_closed(&mut c, Duration::from_secs(5));
    let closed = closed.expect("a connection with half-sent headers must be closed");
    assert!(
        closed >= Duration::from_millis(300) && closed < Duration::from_millis(1900),
        "closed after {closed:?} (header_read_timeout_ms = 400)"
    );

    // 2. Body cut off: 408 request_timeout, and the connection closed.
    let mut c = TcpStream::connect(s.addr).unwrap();
    c.write_all(
        b"POST /solve HTTP/1.1\r\nHost: tpdg\r\nContent-Type: application/json\r\nContent-Length: 1000\r\n\r\n{",
    )
    .unwrap();
    let (text, closed) = read_until_closed(&mut c, Duration::from_secs(5));
    let closed = closed.expect("a connection with a half-sent body must be closed");
    assert!(text.starts_with("HTTP/1.1 408"), "{text}");
    assert!(text.contains("\"request_timeout\""), "{text}");
    assert!(
        text.to_ascii_lowercase().contains("connection: close"),
        "{text}"
    );
    assert!(
        closed >= Duration::from_millis(500) && closed < Duration::from_millis(2100),
        "closed after {closed:?} (body_read_timeout_ms = 600)"
    );

    // 3. A finished exchange, then silence: the idle keep-alive connection is closed.
    let mut c = TcpStream::connect(s.addr).unwrap();
    c.write_all(b"GET /livez HTTP/1.1\r\nHost: tpdg\r\n\r\n")
        .unwrap();
    let (text, closed) = read_until_closed(&mut c, Duration::from_secs(5));
    assert!(text.starts_with("HTTP/1.1 200"), "{text}");
    let closed = closed.expect("an idle keep-alive connection must be closed");
    assert!(
        closed < Duration::from_millis(1900),
        "closed after {closed:?}"
    );
    // The gauge drops when the connection's task ends, just after its socket closes: the client
    // can see the close first, so allow the task a moment to finish.
    let t = Instant::now();
    while s.state.metrics.connections.get() != 0 && t.elapsed() < Duration::from_secs(1) {
        std::thread::sleep(Duration::from_millis(5));
    }
    assert_eq!(
        s.state.metrics.connections.get(),
        0,
        "every closed connection is uncounted within 1 s of its close"
    );
}

/// Beyond `server.max_connections` a new connection is closed at once and counted; the ones
/// held keep being served.
#[test]
fn connections_beyond_the_limit_are_closed_at_once() {
    let mut cfg = timeouts(5000, 5000);
    cfg.server.max_connections = 2;
    let s = TestServer::start(cfg);
    let mut held: Vec<TcpStream> = (0..2)
        .map(|_| TcpStream::connect(s.addr).unwrap())
        .collect();
    // The server has accepted both once they show up in its gauge.
    let t = Instant::now();
    while s.state.metrics.connections.get() < 2 && t.elapsed() < Duration::from_secs(5) {
        std::thread::sleep(Duration::from_millis(10));
    }
    let mut extra = TcpStream::connect(s.addr).unwrap();
    let _ = extra.write_all(b"GET /livez HTTP/1.1\r\nHost: tpdg\r\n\r\n");
    let (text, closed) = read_until_closed(&mut extra, Duration::from_secs(3));
    assert!(closed.is_some() && text.is_empty(), "got {text:?}");
    assert_eq!(s.state.metrics.connections_refused.get(), 1);
    held[0]
        .write_all(b"GET /livez HTTP/1.1\r\nHost: tpdg\r\nConnection: close\r\n\r\n")
        .unwrap();
    let (text, _) = read_until_closed(&mut held[0], Duration::from_secs(3));
    assert!(text.starts_with("HTTP/1.1 200"), "{text}");
    drop(held);
}

/// A full search that cannot finish before its deadline is refused instead of being started
/// (503 with Retry-After, counted by lane and reason, answered after
/// `server.full_refusal_delay_ms`, never sooner), while T-PDG requests are admitted and
/// answered.
#[test]
fn admission_refuses_full_searches_that_cannot_meet_the_deadline() {
    let mut cfg = Config::default();
    // A full search takes ~100-300 ms; the admission prior says 0.3 s + 0.15 s.
    cfg.server.deadline_ms = 150;
    cfg.server.full_refusal_delay_ms = 300;
    let s = TestServer::start(cfg);
    let body = json!({ "theta": Theta::nominal(), "mode": "full" });
    let sent = Instant::now();
    let r = ureq::post(s.url("/solve"))
        .config()
        .http_status_as_error(false)
        .build()
        .send_json(&body)
        .unwrap();
    assert_eq!(r.status(), 503);
    // A lower bound only: the delay is a sleep, so the answer is never earlier.
    assert!(
        sent.elapsed() >= Duration::from_millis(300),
        "{:?}",
        sent.elapsed()
    );
    let retry = r.headers().get("retry-after").unwrap().to_str().unwrap();
    assert!(retry.parse::<u32>().unwrap() >= 1);
    let v: Value = r.into_body().read_json().unwrap();
    assert_eq!(v["error"]["code"], "overloaded");
    assert!(
        v["error"]["message"].as_str().unwrap().contains("deadline"),
        "{v}"
    );
    let fast = ureq::post(s.url("/solve"))
        .send_json(json!({ "theta": Theta::nominal() }))
        .unwrap()
        .into_body()
        .read_json::<Value>()
        .unwrap();
    assert_eq!(fast["status"], "optimal");
    assert_eq!(fast["optimality"], "predicted_tf");
    let m = s.metrics();
    assert!(
        m.contains("tpdg_refused_total{lane=\"full\",reason=\"deadline\"} 1"),
        "{m}"
    );
    assert!(m.contains("tpdg_admission_expected_seconds{lane=\"fast\"}"));
}

fn token_file(dir: &Path, token: &str) -> PathBuf {
    let p = dir.join("tokens");
    std::fs::write(&p, format!("# rotation: old and new\n{token}\n")).unwrap();
    p
}

fn tempdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tpdg-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

const TOKEN: &str = "test-token-0123456789abcdef";

/// With tokens configured: 401 `unauthorized` (with `WWW-Authenticate`) without a token or
/// with a wrong one, 200 with it; probes stay open. Over gRPC: UNAUTHENTICATED, then OK.
#[test]
fn bearer_tokens_guard_http_and_grpc() {
    let dir = tempdir("auth");
    let mut cfg = Config::default();
    cfg.server.auth_tokens_file = token_file(&dir, TOKEN).display().to_string();
    let s = TestServer::start_with_grpc(cfg);
    let agent: ureq::Agent = ureq::Agent::config_builder()
        .http_status_as_error(false)
        .build()
        .into();
    let body = json!({ "theta": Theta::nominal(), "include_trajectory": false });
    for auth in [
        None,
        Some("Bearer wrong-token-0123456789abcdef"),
        Some(TOKEN),
    ] {
        let mut req = agent.post(s.url("/solve"));
        if let Some(a) = auth {
            req = req.header("authorization", a);
        }
        let r = req.send_json(&body).unwrap();
        assert_eq!(r.status(), 401, "{auth:?}");
        assert!(r.headers().get("www-authenticate").is_some());
        let v: Value = r.into_body().read_json().unwrap();
        assert_eq!(v["error"]["code"], "unauthorized");
    }
    let r = agent
        .post(s.url("/solve"))
        .header("authorization", format!("Bearer {TOKEN}"))
        .send_json(&body)
        .unwrap();
    assert_eq!(r.status(), 200);
    for open in ["/livez", "/readyz"] {
        assert_eq!(agent.get(s.url(open)).call().unwrap().status(), 200);
    }
    assert_eq!(agent.get(s.url("/v1/model")).call().unwrap().status(), 401);

    let target = s.grpc_addr.unwrap().to_string();
    let answers = rt().block_on(async {
        let mut out = Vec::new();
        for token in [None, Some("wrong-token-0123456789abcdef"), Some(TOKEN)] {
            let c =
                tpdg::client::Client::new("http://unused", Some(&target), Duration::from_secs(10))
                    .unwrap()
                    .with_token(token)
                    .unwrap();
            let a = c
                .solve(&tpdg::api::SolveRequest {
                    theta: Theta::nominal(),
                    mode: tpdg::api::Mode::Tpdg,
                    include_trajectory: false,
                    m0_kg: None,
                    previous_plan: None,
                    on_infeasible: tpdg::api::OnInfeasible::Divert,
                })
                .await
                .unwrap();
            out.push((a.code, a.body));
        }
        out
    });
    assert_eq!(answers[0].0, "UNAUTHENTICATED");
    assert_eq!(answers[1].0, "UNAUTHENTICATED");
    assert_eq!(answers[1].1["error"]["code"], "unauthorized");
    assert_eq!(answers[2].0, "OK");
    assert_eq!(answers[2].1["status"], "optimal");
    let _ = std::fs::remove_dir_all(dir);
}

/// A self-signed certificate for `localhost` from the `openssl` command line.
fn certificate(dir: &Path) -> (PathBuf, PathBuf) {
    let (cert, key) = (dir.join("cert.pem"), dir.join("key.pem"));
    let out = std::process::Command::new("openssl")
        .args([
            "req",
            "-x509",
            "-newkey",
            "ec",
            "-pkeyopt",
            "ec_paramgen_curve:prime256v1",
        ])
        .args(["-nodes", "-days", "1", "-subj", "/CN=localhost"])
        .args(["-addext", "subjectAltName=DNS:localhost"])
        // An end-entity certificate (openssl's default for -x509 is a CA, which webpki
        // refuses as a server's certificate).
        .args(["-addext", "basicConstraints=critical,CA:FALSE"])
        .args(["-addext", "extendedKeyUsage=serverAuth"])
        .arg("-keyout")
        .arg(&key)
        .arg("-out")
        .arg(&cert)
        .output()
        .expect("the openssl command line (apt-get install openssl)");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    (cert, key)
}

/// HTTP over TLS (rustls client trusting the generated certificate) and gRPC over TLS (tonic
/// with the same certificate as its root) both answer; plain HTTP on the TLS port does not.
#[test]
fn tls_round_trips_over_http_and_grpc() {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    use tokio_rustls::rustls;
    use tokio_rustls::rustls::pki_types::pem::PemObject;
    use tokio_rustls::rustls::pki_types::{CertificateDer, ServerName};

    let dir = tempdir("tls");
    let (cert, key) = certificate(&dir);
    let mut cfg = Config::default();
    cfg.server.tls_cert_file = cert.display().to_string();
    cfg.server.tls_key_file = key.display().to_string();
    let s = TestServer::start_with_grpc(cfg);
    let pem = std::fs::read(&cert).unwrap();

    let (http, grpc) = rt().block_on(async {
        let mut roots = rustls::RootCertStore::empty();
        for c in CertificateDer::pem_slice_iter(&pem) {
            roots.add(c.unwrap()).unwrap();
        }
        #[allow(deprecated)] // ring, as the server (src/server/tls.rs says why)
        let provider = std::sync::Arc::new(rustls::crypto::ring::default_provider());
        let client = rustls::ClientConfig::builder_with_provider(provider)
            .with_safe_default_protocol_versions()
            .unwrap()
            .with_root_certificates(roots)
            .with_no_client_auth();
        let connector = tokio_rustls::TlsConnector::from(std::sync::Arc::new(client));
        let tcp = tokio::net::TcpStream::connect(s.addr).await.unwrap();
        let name = ServerName::try_from("localhost").unwrap();
        let mut tls = connector.connect(name, tcp).await.unwrap();
        tls.write_all(b"GET /livez HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\r\n")
            .await
            .unwrap();
        let mut text = String::new();
        let _ = tls.read_to_string(&mut text).await;

        let ca = tonic::transport::Certificate::from_pem(&pem);
        let channel = tonic::transport::Channel::from_shared(format!(
            "https://localhost:{}",
            s.grpc_addr.unwrap().port()
        ))
        .unwrap()
        .tls_config(
            tonic::transport::ClientTlsConfig::new()
                .ca_certificate(ca)
                .domain_name("localhost"),
        )
        .unwrap()
        .connect()
        .await
        .unwrap();
        let mut g = tpdg::server::grpc::proto::guidance_client::GuidanceClient::new(channel);
        let info = g
            .model_info(tpdg::server::grpc::proto::ModelInfoRequest {})
            .await
            .unwrap()
            .into_inner();
        (text, info)
    });
    assert!(http.starts_with("HTTP/1.1 200"), "{http}");
    assert!(http.contains("\"ok\""), "{http}");
    assert!(!grpc.degraded && !grpc.manifest_json.is_empty());

    // Plain HTTP to the TLS listener gets no HTTP answer.
    let mut c = TcpStream::connect(s.addr).unwrap();
    c.write_all(b"GET /livez HTTP/1.1\r\nHost: tpdg\r\n\r\n")
        .unwrap();
    let (text, _) = read_until_closed(&mut c, Duration::from_secs(3));
    assert!(!text.starts_with("HTTP/1.1 200"), "{text}");
    let _ = std::fs::remove_dir_all(dir);
}

/// `tpdg serve --listen 127.0.0.1:0` twice on one host: both start, because gRPC follows the
/// HTTP port (0: any free port) instead of the fixed default 50051.
#[test]
fn two_instances_start_on_one_host_with_only_listen() {
    let (mut a, addr_a) = common::spawn_serve(&[]);
    let (mut b, addr_b) = common::spawn_serve(&[]);
    assert_ne!(addr_a, addr_b);
    std::thread::sleep(Duration::from_millis(300));
    assert!(a.try_wait().unwrap().is_none(), "first instance exited");
    assert!(b.try_wait().unwrap().is_none(), "second instance exited");
    for addr in [&addr_a, &addr_b] {
        let r = ureq::get(format!("http://{addr}/livez")).call().unwrap();
        assert_eq!(r.status(), 200);
    }
    let _ = a.kill();
    let _ = b.kill();
    let _ = a.wait();
    let _ = b.wait();
}
