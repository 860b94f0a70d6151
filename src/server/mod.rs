//! `tpdg serve`: the guidance service over HTTP/JSON (tokio + axum) and gRPC (tonic).
//!
//! Routes: `POST /solve`, `POST /solve/batch`, `GET /livez`, `GET /readyz`, `GET /v1/model`,
//! `GET /v1/vehicle`, `GET /openapi.json`, `GET /metrics` (on the main port unless
//! `server.admin_listen` is set), and the playground page `GET /` with `GET /assets/{name}`.
//! Solves run on the bounded [`pool::Pool`], never on the async workers; each request carries
//! a deadline that the pipeline and its fallback honour. [`serve_all`] takes the listeners and a
//! shutdown future (injected, as in mini-redis), so tests start the real server on 127.0.0.1:0 and stop it when they like;
//! on shutdown the server stops accepting, finishes in-flight requests and returns.
//! Connections are served by [`listen`] (connection limit, header and TLS handshake timeouts);
//! bearer tokens ([`auth`]) and TLS ([`tls`]) are optional and apply to HTTP and gRPC alike.

pub mod auth;
pub mod error;
pub mod extract;
pub mod grpc;
pub mod http;
pub mod listen;
pub mod metrics;
pub mod playground;
pub mod pool;
pub mod service;
pub mod state;
pub mod tls;

use std::future::Future;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use tokio::net::TcpListener;

pub use self::http::{admin_router, openapi, router};
pub use self::state::{AppState, ServeError};
pub use crate::api::Mode;

/// Serves HTTP on `listener` (and `/metrics` on `admin` when given) and gRPC (`Guidance` and
/// the standard health service) on `grpc` when given, until `shutdown` resolves; then drains:
/// stops accepting, finishes in-flight requests (health turns NOT_SERVING) and returns.
pub async fn serve_all(
    state: Arc<AppState>,
    listener: TcpListener,
    admin: Option<TcpListener>,
    grpc: Option<TcpListener>,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    let (tx, rx) = tokio::sync::watch::channel(false);
    let st = state.clone();
    let delay = Duration::from_millis(state.config.server.drain_delay_ms);
    tokio::spawn(async move {
        shutdown.await;
        st.draining.store(true, Ordering::SeqCst);
        if !delay.is_zero() {
            tracing::info!(
                ms = delay.as_millis() as u64,
                "draining: not ready, still accepting"
            );
            tokio::time::sleep(delay).await;
        }
        let _ = tx.send(true);
    });
    let wait = |mut rx: tokio::sync::watch::Receiver<bool>| async move {
        let _ = rx.wait_for(|v| *v).await;
    };
    let grace = Duration::from_millis(state.config.server.deadline_ms) + Duration::from_secs(1);
    let sv = &state.config.server;
    let limits = listen::ConnLimits {
        header_read_timeout: Duration::from_millis(sv.header_read_timeout_ms),
        max_connections: sv.max_connections,
        tls: state.tls.as_ref().map(|t| t.acceptor.clone()),
        drain_grace: grace,
    };
    let main = listen::serve_http(
        listener,
        router(state.clone(), admin.is_none()),
        limits.clone(),
        state.clone(),
        wait(rx.clone()),
    );
    let adm = async {
        match admin {
            // The admin listener is for the cluster's scraper: plain HTTP, same limits.
            Some(a) => {
                let limits = listen::ConnLimits {
                    tls: None,
                    ..limits.clone()
                };
                listen::serve_http(
                    a,
                    admin_router(state.clone()),
                    limits,
                    state.clone(),
                    wait(rx.clone()),
                )
                .await
            }
            None => Ok(()),
        }
    };
    let rpc = async {
        let Some(l) = grpc else { return Ok(()) };
        let (reporter, health) = tonic_health::server::health_reporter();
        reporter
            .set_serving::<grpc::proto::guidance_server::GuidanceServer<grpc::GuidanceService>>()
            .await;
        let mut rx2 = rx.clone();
        let stop = async move {
            let _ = rx2.wait_for(|v| *v).await;
            reporter
                .set_not_serving::<grpc::proto::guidance_server::GuidanceServer<grpc::GuidanceService>>()
                .await;
        };
        // Our own listener, so tonic's tcp_nodelay setting does not reach it: without
        // TCP_NODELAY a small answer waits for the client's delayed ACK (~40 ms).
        use tokio_stream::StreamExt;
        let incoming = tokio_stream::wrappers::TcpListenerStream::new(l).map(|conn| {
            conn.and_then(|c| {
                c.set_nodelay(true)?;
                Ok(c)
            })
        });
        let mut builder = tonic::transport::Server::builder()
            .max_concurrent_streams(sv.grpc_max_concurrent_streams)
            .http2_keepalive_interval(Some(Duration::from_secs(30)))
            .http2_keepalive_timeout(Some(Duration::from_secs(10)));
        if let Some(t) = &state.tls {
            let identity = tonic::transport::Identity::from_pem(&t.cert_pem, &t.key_pem);
            builder = builder
                .tls_config(tonic::transport::ServerTlsConfig::new().identity(identity))
                .map_err(std::io::Error::other)?;
        }
        let server = builder
            .add_service(health)
            .add_service(grpc::GuidanceService::server(state.clone()))
            .serve_with_incoming_shutdown(incoming, stop);
        // HTTP/2 graceful shutdown waits for every client to acknowledge; a client that never
        // does (hung, or simply idle on a stalled runtime) must not hold the process. In-flight
        // calls end by their deadline, so deadline + 1 s is enough for them.
        let mut rx3 = rx.clone();
        tokio::select! {
            r = server => r.map_err(std::io::Error::other),
            _ = async move {
                let _ = rx3.wait_for(|v| *v).await;
                tokio::time::sleep(grace).await;
            } => {
                tracing::warn!("gRPC drain took longer than the deadline; closing its connections");
                Ok(())
            }
        }
    };
    let (m, a, g) = tokio::join!(main, adm, rpc);
    m.and(a).and(g)
}

/// Resolves on SIGTERM or SIGINT.
pub async fn shutdown_signal() {
    use tokio::signal::unix::{SignalKind, signal};
    let mut term = signal(SignalKind::terminate()).expect("SIGTERM handler");
    let mut int = signal(SignalKind::interrupt()).expect("SIGINT handler");
    tokio::select! {
        _ = term.recv() => {}
        _ = int.recv() => {}
    }
    tracing::info!("shutdown signal: draining in-flight requests");
}
