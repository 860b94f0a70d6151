//! TLS from PEM files for the HTTP and gRPC listeners (rustls with the ring provider).
//!
//! Loaded once at start, so a wrong path or a key that does not match its certificate stops
//! `tpdg serve` with the file named, not the first client's handshake.

use std::sync::Arc;

use tokio_rustls::TlsAcceptor;
use tokio_rustls::rustls;
use tokio_rustls::rustls::pki_types::pem::PemObject;
use tokio_rustls::rustls::pki_types::{CertificateDer, PrivateKeyDer};

use crate::config::ServerConfig;

/// Why TLS could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum TlsError {
    /// A file could not be read.
    #[error("cannot read {key} {path}: {source}")]
    Read {
        /// The config key.
        key: &'static str,
        /// The file.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The PEM holds no certificate or key, or they do not fit together.
    #[error("{key} {path}: {rule}")]
    Invalid {
        /// The config key.
        key: &'static str,
        /// The file.
        path: String,
        /// What is wrong.
        rule: String,
    },
}

/// The certificate and key, as PEM (for tonic) and as a rustls acceptor (for HTTP).
#[derive(Clone)]
pub struct TlsSetup {
    /// Certificate chain, PEM.
    pub cert_pem: Vec<u8>,
    /// Private key, PEM.
    pub key_pem: Vec<u8>,
    /// The HTTP listener's acceptor (ALPN `http/1.1`).
    pub acceptor: TlsAcceptor,
}

impl std::fmt::Debug for TlsSetup {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("TlsSetup { .. }")
    }
}

fn read(key: &'static str, path: &str) -> Result<Vec<u8>, TlsError> {
    std::fs::read(path).map_err(|source| TlsError::Read {
        key,
        path: path.to_string(),
        source,
    })
}

impl TlsSetup {
    /// TLS from `server.tls_cert_file` and `server.tls_key_file`; `None` when they are empty.
    pub fn load(cfg: &ServerConfig) -> Result<Option<TlsSetup>, TlsError> {
        if cfg.tls_cert_file.is_empty() {
            return Ok(None);
        }
        let (cert_key, key_key) = ("server.tls_cert_file", "server.tls_key_file");
        let cert_pem = read(cert_key, &cfg.tls_cert_file)?;
        let key_pem = read(key_key, &cfg.tls_key_file)?;
        let invalid = |key, path: &str, rule: String| TlsError::Invalid {
            key,
            path: path.to_string(),
            rule,
        };
        let certs = CertificateDer::pem_slice_iter(&cert_pem)
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| invalid(cert_key, &cfg.tls_cert_file, e.to_string()))?;
        if certs.is_empty() {
            return Err(invalid(
                cert_key,
                &cfg.tls_cert_file,
                "holds no PEM certificate".into(),
            ));
        }
        let key = PrivateKeyDer::from_pem_slice(&key_pem)
            .map_err(|e| invalid(key_key, &cfg.tls_key_file, e.to_string()))?;
        // ring, as tonic's `tls-ring` on the gRPC side: pure Rust and assembly, no C toolchain
        // (aws-lc-rs, rustls's post-quantum provider, needs cmake and minutes of cold build).
        // rustls 0.23.48 deprecates it for lacking post-quantum key exchange; X25519 / ECDHE
        // with TLS 1.2 and 1.3 suites remain its offer.
        #[allow(deprecated)]
        let provider = Arc::new(rustls::crypto::ring::default_provider());
        let mut server = rustls::ServerConfig::builder_with_provider(provider)
            .with_safe_default_protocol_versions()
            .map_err(|e| invalid(cert_key, &cfg.tls_cert_file, e.to_string()))?
            .with_no_client_auth()
            .with_single_cert(certs, key)
            .map_err(|e| invalid(key_key, &cfg.tls_key_file, e.to_string()))?;
        server.alpn_protocols = vec![b"http/1.1".to_vec()];
        Ok(Some(TlsSetup {
            cert_pem,
            key_pem,
            acceptor: TlsAcceptor::from(Arc::new(server)),
        }))
    }
}
