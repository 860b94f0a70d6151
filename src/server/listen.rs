//! Accepting HTTP connections with the limits a public listener needs: at most
//! `server.max_connections` open at once, a header read timeout from the moment a connection
//! opens or finishes an answer (hyper's, so it also bounds idle keep-alive), a bounded TLS
//! handshake when TLS is on, and a graceful drain at shutdown.
//!
//! axum's own `serve` exposes none of these, so connections are served here with hyper and
//! hyper-util as axum's `serve-with-hyper` and `low-level-rustls` examples do. HTTP/1.1 only:
//! hyper's header timer does not run while hyper-util's auto builder sniffs for HTTP/2, so a
//! peer that sends nothing would be held forever (gRPC, the HTTP/2 transport, has its own
//! listener).

use std::future::Future;
use std::sync::Arc;
use std::time::Duration;

use axum::Router;
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::server::graceful::GracefulShutdown;
use hyper_util::service::TowerToHyperService;
use tokio::net::TcpListener;
use tokio::sync::Semaphore;
use tokio_rustls::TlsAcceptor;

use super::state::AppState;

/// How one listener treats its connections.
#[derive(Clone)]
pub struct ConnLimits {
    /// Headers must arrive within this of opening or of the previous answer.
    pub header_read_timeout: Duration,
    /// Most open connections.
    pub max_connections: usize,
    /// TLS on this listener.
    pub tls: Option<TlsAcceptor>,
    /// Grace for in-flight answers at shutdown; connections still open then are closed.
    pub drain_grace: Duration,
}

/// Serves `app` on `listener` until `shutdown` resolves, then stops accepting, lets in-flight
/// requests finish (up to `drain_grace`) and returns.
pub async fn serve_http(
    listener: TcpListener,
    app: Router,
    limits: ConnLimits,
    state: Arc<AppState>,
    shutdown: impl Future<Output = ()> + Send,
) -> std::io::Result<()> {
    let slots = Arc::new(Semaphore::new(limits.max_connections));
    let graceful = GracefulShutdown::new();
    let mut http = hyper::server::conn::http1::Builder::new();
    http.timer(TokioTimer::new())
        .header_read_timeout(limits.header_read_timeout)
        .keep_alive(true);
    let service = TowerToHyperService::new(app);
    tokio::pin!(shutdown);
    loop {
        let stream = tokio::select! {
            r = listener.accept() => match r {
                Ok((s, _)) => s,
                Err(e) => {
                    // EMFILE and friends: back off instead of spinning; the listener lives.
                    tracing::warn!(error = %e, "accept failed");
                    tokio::time::sleep(Duration::from_millis(10)).await;
                    continue;
                }
            },
            () = &mut shutdown => break,
        };
        let Ok(permit) = slots.clone().try_acquire_owned() else {
            state.metrics.connections_refused.inc();
            drop(stream);
            continue;
        };
        let _ = stream.set_nodelay(true);
        state.metrics.connections.inc();
        let watcher = graceful.watcher();
        let (http, service, tls, state) = (
            http.clone(),
            service.clone(),
            limits.tls.clone(),
            state.clone(),
        );
        let handshake_limit = limits.header_read_timeout;
        tokio::spawn(async move {
            let _permit = permit;
            let served = match tls {
                None => {
                    let conn = http.serve_connection(TokioIo::new(stream), service);
                    watcher.watch(conn).await.map_err(|e| e.to_string())
                }
                Some(acceptor) => {
                    match tokio::time::timeout(handshake_limit, acceptor.accept(stream)).await {
                        Ok(Ok(tls_stream)) => {
                            let conn = http.serve_connection(TokioIo::new(tls_stream), service);
                            watcher.watch(conn).await.map_err(|e| e.to_string())
                        }
                        Ok(Err(e)) => Err(format!("TLS handshake: {e}")),
                        Err(_) => Err("TLS handshake timed out".into()),
                    }
                }
            };
            if let Err(e) = served {
                tracing::debug!(error = %e, "connection closed with an error");
            }
            state.metrics.connections.dec();
        });
    }
    drop(listener);
    tokio::select! {
        () = graceful.shutdown() => {}
        () = tokio::time::sleep(limits.drain_grace) => {
            tracing::warn!("HTTP drain took longer than the grace; closing its connections");
        }
    }
    Ok(())
}
