//! What every request of the service shares: configuration, the strategy predictor, the
//! solver pool and the metrics.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use super::auth::{AuthError, TOKENS_ENV, Tokens};
use super::metrics::Metrics;
use super::pool::{Pool, PoolSettings};
use super::tls::{TlsError, TlsSetup};
use crate::config::Config;
use crate::predict::{ModelError, ModelSource, OnnxPredictor};
use crate::solve::StrategyPredictor;

/// Why the service cannot start.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// Models missing or corrupt and degraded mode not allowed.
    #[error(
        "cannot load the strategy models: {0} (set server.degraded_ok = true to serve the full search only)"
    )]
    Models(#[from] ModelError),
    /// The bearer tokens could not be loaded.
    #[error("{0}")]
    Auth(#[from] AuthError),
    /// The TLS certificate or key could not be loaded.
    #[error("{0}")]
    Tls(#[from] TlsError),
    /// Socket error.
    #[error("{0}")]
    Io(#[from] std::io::Error),
}

/// Service-time estimates admission starts from, s (fast lane, full lane): about a T-PDG answer
/// with the odd fallback, and a full search, on one core. Recent jobs replace them within a few
/// dozen requests.
pub const SERVICE_TIME_PRIOR_S: [f64; 2] = [0.02, 0.3];

/// Shared state of the service.
pub struct AppState {
    /// Configuration.
    pub config: Arc<Config>,
    /// The strategy predictor T-PDG requests consult (None: degraded, full search only).
    pub predictor: Option<Arc<dyn StrategyPredictor>>,
    /// Why degraded.
    pub degraded_reason: Option<String>,
    /// The solver pool.
    pub pool: Pool,
    /// Metrics.
    pub metrics: Metrics,
    /// Accepted bearer tokens (None: authentication off).
    pub auth: Option<Tokens>,
    /// TLS of the HTTP and gRPC listeners (None: plain TCP).
    pub tls: Option<TlsSetup>,
    /// Set at shutdown: `/readyz` answers 503.
    pub draining: AtomicBool,
    next_id: AtomicU64,
}

impl AppState {
    /// Loads the models `models.dir` names (the embedded ones when it is empty), or degrades
    /// when that fails and `server.degraded_ok` allows it, and starts the pool.
    pub fn new(config: Config) -> Result<Arc<Self>, ServeError> {
        let source = ModelSource::from_dir_setting(&config.models.dir);
        match OnnxPredictor::from_source(&source, &config) {
            Ok(p) => Self::with_predictor(config, Some(Arc::new(p)), None),
            Err(e) if config.server.degraded_ok => {
                Self::with_predictor(config, None, Some(e.to_string()))
            }
            Err(e) => Err(ServeError::Models(e)),
        }
    }

    /// The state over a given predictor (`None`: degraded, with `degraded_reason`), e.g. an
    /// oracle or a predictor under test; loads the bearer tokens (the file and
    /// `TPDG_AUTH_TOKENS`) and the TLS files the configuration names.
    pub fn with_predictor(
        config: Config,
        predictor: Option<Arc<dyn StrategyPredictor>>,
        degraded_reason: Option<String>,
    ) -> Result<Arc<Self>, ServeError> {
        let env = std::env::var(TOKENS_ENV).ok();
        let auth = Tokens::load(&config.server, env.as_deref())?;
        let tls = TlsSetup::load(&config.server)?;
        let metrics = Metrics::new();
        metrics.degraded.set(i64::from(predictor.is_none()));
        let pool = Pool::new(PoolSettings {
            workers: config.server.workers,
            full_workers: config.server.full_workers,
            queue: config.server.queue,
            prior_s: SERVICE_TIME_PRIOR_S,
        });
        Ok(Arc::new(AppState {
            config: Arc::new(config),
            predictor,
            degraded_reason,
            pool,
            metrics,
            auth,
            tls,
            draining: AtomicBool::new(false),
            next_id: AtomicU64::new(1),
        }))
    }

    /// A fresh request id, for the logs.
    pub fn next_id(&self) -> u64 {
        self.next_id.fetch_add(1, Ordering::Relaxed)
    }

    /// Counts one error answer by its code (`tpdg_http_errors_total`).
    pub fn count_error(&self, code: &str) {
        self.metrics.errors.with_label_values(&[code]).inc();
    }

    /// What `/v1/model` and gRPC `ModelInfo` report: the predictor, its source and manifest,
    /// or the degraded reason.
    pub fn model_info(&self) -> serde_json::Value {
        match &self.predictor {
            Some(p) => {
                let mut v = serde_json::json!({
                    "loaded": true,
                    "degraded": false,
                    "predictor": p.name(),
                });
                if let Some(o) = v.as_object_mut() {
                    o.extend(p.info());
                }
                v
            }
            None => {
                serde_json::json!({ "loaded": false, "degraded": true, "reason": self.degraded_reason })
            }
        }
    }
}
