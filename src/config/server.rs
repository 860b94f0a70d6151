//! The `[server]` section: listeners, the solver pool and its admission, connection limits,
//! and the optional bearer-token authentication and TLS (off by default, for local use).

use serde::{Deserialize, Serialize};

use super::ConfigError;

/// `tpdg serve` settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServerConfig {
    /// Listen address of the API.
    pub listen: String,
    /// Separate address for `/metrics` (empty: the main port).
    pub admin_listen: String,
    /// Address of the gRPC transport (empty: no gRPC).
    pub grpc_listen: String,
    /// Solver worker threads (0 = one per core).
    pub workers: usize,
    /// Workers that may run full searches at once (0 = all but one, at least one), so T-PDG
    /// answers never wait behind a flood of full searches.
    pub full_workers: usize,
    /// Requests each lane (fast, full) may hold waiting for a worker; beyond that, 503.
    pub queue: usize,
    /// A refused full search (503) is answered this long after it arrived, ms (0: at once).
    /// Clients that retry every 503 at once (a load tester's closed loop) otherwise turn a
    /// flood into a storm of refusals whose handling takes the cores the T-PDG answers need;
    /// the wait holds only the connection's task, no worker. T-PDG refusals are never delayed.
    pub full_refusal_delay_ms: u64,
    /// Per-request deadline, ms.
    pub deadline_ms: u64,
    /// Guidance budget for the over-budget counter, ms.
    pub budget_ms: u64,
    /// Largest accepted request body, bytes.
    pub max_body_bytes: usize,
    /// Most theta in one `/solve/batch` request.
    pub batch_max: usize,
    /// `text` or `json`.
    pub log_format: String,
    /// Start without usable models (full search only).
    pub degraded_ok: bool,
    /// Serve the playground page (`GET /` and `/assets/*`) on the main port.
    pub playground: bool,
    /// HTTP: a connection must deliver a request's headers within this long of opening or of
    /// its previous answer (so it is also the idle keep-alive limit); then it is closed, ms.
    pub header_read_timeout_ms: u64,
    /// HTTP: a request body must arrive within this long of its headers (408), ms.
    pub body_read_timeout_ms: u64,
    /// After the shutdown signal, keep accepting and answering for this long while `/readyz`
    /// answers 503 `draining`, ms, so that a load balancer's health checks take the instance out
    /// before its listener closes (a connection opened in between would be reset). Set it above
    /// the balancer's check interval x fall count; 0 closes at once (Kubernetes: the preStop
    /// sleep plays this part).
    pub drain_delay_ms: u64,
    /// Most open HTTP connections per listener; more are closed at once.
    pub max_connections: usize,
    /// gRPC: concurrent HTTP/2 streams per connection.
    pub grpc_max_concurrent_streams: u32,
    /// File of accepted bearer tokens, one per line (empty: no file). Tokens also come from the
    /// environment variable `TPDG_AUTH_TOKENS` (comma-separated). None at all: no
    /// authentication.
    pub auth_tokens_file: String,
    /// PEM certificate chain for TLS on HTTP and gRPC (empty with `tls_key_file`: plain TCP).
    pub tls_cert_file: String,
    /// PEM private key of `tls_cert_file`.
    pub tls_key_file: String,
}

impl ServerConfig {
    /// Checks every key, naming the first that breaks its rule.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let invalid = |key, rule: String| Err(ConfigError::Invalid { key, rule });
        for (key, addr) in [
            ("server.listen", &self.listen),
            ("server.admin_listen", &self.admin_listen),
            ("server.grpc_listen", &self.grpc_listen),
        ] {
            if !(addr.is_empty() && key != "server.listen")
                && addr.parse::<std::net::SocketAddr>().is_err()
            {
                return invalid(key, format!("must be an IP:port address (got {addr:?})"));
            }
        }
        for (key, v) in [
            ("server.deadline_ms", self.deadline_ms),
            ("server.budget_ms", self.budget_ms),
            ("server.header_read_timeout_ms", self.header_read_timeout_ms),
            ("server.body_read_timeout_ms", self.body_read_timeout_ms),
        ] {
            if v == 0 {
                return invalid(key, "must be >= 1".into());
            }
        }
        if self.max_body_bytes < 256 {
            return invalid("server.max_body_bytes", "must be >= 256".into());
        }
        for (key, v) in [
            ("server.batch_max", self.batch_max),
            ("server.queue", self.queue),
            ("server.max_connections", self.max_connections),
            (
                "server.grpc_max_concurrent_streams",
                self.grpc_max_concurrent_streams as usize,
            ),
        ] {
            if v == 0 {
                return invalid(key, "must be >= 1".into());
            }
        }
        if self.workers > 0 && self.full_workers > self.workers {
            return invalid(
                "server.full_workers",
                format!(
                    "must be at most server.workers = {} (got {})",
                    self.workers, self.full_workers
                ),
            );
        }
        if self.log_format != "text" && self.log_format != "json" {
            return invalid(
                "server.log_format",
                format!("must be \"text\" or \"json\" (got {:?})", self.log_format),
            );
        }
        if self.tls_cert_file.is_empty() != self.tls_key_file.is_empty() {
            return invalid(
                if self.tls_cert_file.is_empty() {
                    "server.tls_cert_file"
                } else {
                    "server.tls_key_file"
                },
                "must be set together with the other of tls_cert_file / tls_key_file".into(),
            );
        }
        Ok(())
    }

    /// The gRPC address when only the HTTP one is given (`tpdg serve --listen`): the same host,
    /// the HTTP port + 10000 (port 0, any free port, stays 0), so instances on different HTTP
    /// ports never collide on gRPC. None when gRPC is off (`grpc_listen` empty) or the port
    /// would not fit.
    pub fn grpc_following(&self, listen: &str) -> Option<String> {
        if self.grpc_listen.is_empty() {
            return None;
        }
        let addr: std::net::SocketAddr = listen.parse().ok()?;
        let port = match addr.port() {
            0 => 0,
            p => p.checked_add(GRPC_PORT_OFFSET)?,
        };
        Some(std::net::SocketAddr::new(addr.ip(), port).to_string())
    }
}

/// gRPC port = HTTP port + this, when only `--listen` is given.
pub const GRPC_PORT_OFFSET: u16 = 10000;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grpc_follows_the_http_port() {
        let cfg = crate::Config::default().server;
        let g = |l: &str| cfg.grpc_following(l);
        assert_eq!(g("127.0.0.1:8080").as_deref(), Some("127.0.0.1:18080"));
        assert_eq!(g("0.0.0.0:0").as_deref(), Some("0.0.0.0:0"));
        assert_eq!(g("127.0.0.1:60000"), None);
        let off = ServerConfig {
            grpc_listen: String::new(),
            ..cfg.clone()
        };
        assert_eq!(off.grpc_following("127.0.0.1:8080"), None);
    }
}
