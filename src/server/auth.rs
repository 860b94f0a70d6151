//! Optional bearer-token authentication of the HTTP and gRPC APIs.
//!
//! Tokens come from `server.auth_tokens_file` (one per line; blank lines and `#` comments
//! skipped) and the environment variable `TPDG_AUTH_TOKENS` (comma-separated), so a pod can
//! mount a secret either way; several tokens allow rotation. No token at all: authentication is
//! off (local use). A request is accepted when its `Authorization: Bearer T` matches one of them,
//! compared in constant time (`subtle`), every token checked, so the answer time does not say
//! how much of a guess was right. Tokens are never logged or echoed. The HTTP middleware is
//! [`super::http::require_token`], the gRPC interceptor [`super::grpc::TokenCheck`].

use axum::http::StatusCode;
use subtle::ConstantTimeEq;

use super::error::ApiError;
use crate::config::ServerConfig;

/// The environment variable of extra tokens (comma-separated).
pub const TOKENS_ENV: &str = "TPDG_AUTH_TOKENS";

/// Why the tokens could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum AuthError {
    /// The token file could not be read.
    #[error("cannot read server.auth_tokens_file {path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A token is too short to be a secret.
    #[error("{origin}: every bearer token must have at least {MIN_TOKEN_LEN} characters")]
    Short {
        /// The file or the environment variable.
        origin: String,
    },
}

/// Shortest accepted token: anything shorter is a configuration mistake, not a secret.
pub const MIN_TOKEN_LEN: usize = 16;

/// The accepted bearer tokens (never printed: `Debug` shows only their number).
pub struct Tokens(Vec<Vec<u8>>);

impl std::fmt::Debug for Tokens {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Tokens({} configured)", self.0.len())
    }
}

impl Tokens {
    /// The tokens of `server.auth_tokens_file` and of `env` (the value of
    /// [`TOKENS_ENV`]); `None` when there are none (authentication off).
    pub fn load(cfg: &ServerConfig, env: Option<&str>) -> Result<Option<Tokens>, AuthError> {
        let mut tokens = Vec::new();
        let mut add = |text: &str, sep: char, origin: &str| -> Result<(), AuthError> {
            for t in text.split(sep).map(str::trim) {
                if t.is_empty() || t.starts_with('#') {
                    continue;
                }
                if t.len() < MIN_TOKEN_LEN {
                    return Err(AuthError::Short {
                        origin: origin.to_string(),
                    });
                }
                tokens.push(t.as_bytes().to_vec());
            }
            Ok(())
        };
        if !cfg.auth_tokens_file.is_empty() {
            let text = std::fs::read_to_string(&cfg.auth_tokens_file).map_err(|source| {
                AuthError::Read {
                    path: cfg.auth_tokens_file.clone(),
                    source,
                }
            })?;
            add(&text, '\n', &cfg.auth_tokens_file)?;
        }
        if let Some(text) = env {
            add(text, ',', TOKENS_ENV)?;
        }
        Ok((!tokens.is_empty()).then_some(Tokens(tokens)))
    }

    /// True when `authorization` is `Bearer T` with T one of the tokens.
    pub fn accepts(&self, authorization: Option<&[u8]>) -> bool {
        let Some(given) = authorization.and_then(|h| {
            h.strip_prefix(b"Bearer ")
                .or_else(|| h.strip_prefix(b"bearer "))
        }) else {
            return false;
        };
        let mut ok = subtle::Choice::from(0u8);
        for t in &self.0 {
            ok |= t.as_slice().ct_eq(given);
        }
        ok.into()
    }
}

/// The 401 of both transports' error shape.
pub fn unauthorized() -> ApiError {
    ApiError::new(
        StatusCode::UNAUTHORIZED,
        "unauthorized",
        "a valid `Authorization: Bearer <token>` header is required",
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tokens(env: &str) -> Tokens {
        let cfg = crate::Config::default().server;
        Tokens::load(&cfg, Some(env)).unwrap().unwrap()
    }

    #[test]
    fn accepts_exactly_the_configured_tokens() {
        let t = tokens("0123456789abcdef, second-token-0123456789");
        assert!(t.accepts(Some(b"Bearer 0123456789abcdef")));
        assert!(t.accepts(Some(b"Bearer second-token-0123456789")));
        for bad in [
            &b"Bearer 0123456789abcdeF"[..],
            b"Bearer 0123456789abcde",
            b"Bearer 0123456789abcdef0",
            b"Basic 0123456789abcdef",
            b"0123456789abcdef",
            b"Bearer ",
        ] {
            assert!(!t.accepts(Some(bad)), "{}", String::from_utf8_lossy(bad));
        }
        assert!(!t.accepts(None));
        assert_eq!(format!("{t:?}"), "Tokens(2 configured)");
    }

    #[test]
    fn no_tokens_means_off_and_short_tokens_are_refused() {
        let cfg = crate::Config::default().server;
        assert!(Tokens::load(&cfg, None).unwrap().is_none());
        assert!(Tokens::load(&cfg, Some(" , ")).unwrap().is_none());
        let e = Tokens::load(&cfg, Some("short")).unwrap_err();
        assert!(e.to_string().contains("at least 16"), "{e}");
    }
}
