//! Shared by the integration tests that talk to a real server: the service on 127.0.0.1:0
//! in its own thread and runtime, stopped (gracefully) on drop.

#![allow(dead_code)]

use std::net::SocketAddr;
use std::sync::Arc;

use tpdg::Config;
use tpdg::server::{AppState, serve_all};

/// `tpdg serve --listen 127.0.0.1:0` as a process (the binary, as an operator runs it), with
/// extra environment; returns it and the address of its first banner line.
pub fn spawn_serve(envs: &[(&str, &str)]) -> (std::process::Child, String) {
    use std::io::BufRead;
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_tpdg"))
        .args(["serve", "--listen", "127.0.0.1:0"])
        .envs(envs.iter().copied())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let mut line = String::new();
    std::io::BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let addr = line.trim().rsplit("http://").next().unwrap().to_string();
    (child, addr)
}

/// A running service.
pub struct TestServer {
    pub addr: SocketAddr,
    /// gRPC address, when started with [`TestServer::start_with_grpc`].
    pub grpc_addr: Option<SocketAddr>,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
    pub state: Arc<AppState>,
}

impl TestServer {
    /// Starts the service with `cfg` on a free loopback port (HTTP only).
    pub fn start(cfg: Config) -> Self {
        Self::launch(cfg, false)
    }

    /// Starts HTTP and gRPC, each on a free loopback port.
    pub fn start_with_grpc(cfg: Config) -> Self {
        Self::launch(cfg, true)
    }

    /// Starts HTTP over a state built by the test (e.g. with another predictor).
    pub fn start_state(state: Arc<AppState>) -> Self {
        Self::launch_state(state, false)
    }

    fn launch(cfg: Config, with_grpc: bool) -> Self {
        Self::launch_state(AppState::new(cfg).expect("server state"), with_grpc)
    }

    fn launch_state(state: Arc<AppState>, with_grpc: bool) -> Self {
        let (stop, rx) = tokio::sync::oneshot::channel::<()>();
        let (atx, arx) = std::sync::mpsc::channel();
        let st = state.clone();
        let thread = std::thread::spawn(move || {
            let rt = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(2)
                .enable_all()
                .build()
                .unwrap();
            rt.block_on(async move {
                let l = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
                let g = if with_grpc {
                    Some(tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap())
                } else {
                    None
                };
                atx.send((
                    l.local_addr().unwrap(),
                    g.as_ref().map(|g| g.local_addr().unwrap()),
                ))
                .unwrap();
                serve_all(st, l, None, g, async move {
                    let _ = rx.await;
                })
                .await
                .unwrap();
            });
        });
        let (addr, grpc_addr) = arx.recv().unwrap();
        TestServer {
            addr,
            grpc_addr,
            stop: Some(stop),
            thread: Some(thread),
            state,
        }
    }

    /// URL of `path` on it.
    pub fn url(&self, path: &str) -> String {
        format!("http://{}{path}", self.addr)
    }

    /// Its `GET /metrics` text.
    pub fn metrics(&self) -> String {
        ureq::get(self.url("/metrics"))
            .call()
            .unwrap()
            .into_body()
            .read_to_string()
            .unwrap()
    }
}

impl Drop for TestServer {
    fn drop(&mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
