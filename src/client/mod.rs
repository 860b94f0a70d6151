//! A small async client of the service's HTTP/JSON API, shared by `tpdg sim` and
//! `tpdg loadgen` (and by anyone embedding tpdg as a library).
//!
//! It speaks the documented wire format only (`POST /solve` with a `SolveRequest` body), so
//! what it sees is exactly what any other client sees.

use std::time::Duration;

use serde::Serialize;

use crate::problem::Theta;
use crate::server::Mode;

/// Transport-level failure: no HTTP answer at all (connection refused, timeout, bad body).
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    /// The URL is not an absolute http:// URL.
    #[error("`{url}` is not a usable service URL: {rule}")]
    Url {
        /// The URL given.
        url: String,
        /// What is wrong with it.
        rule: String,
    },
    /// Connecting, sending or receiving failed.
    #[error("request to {url} failed: {message}")]
    Transport {
        /// The URL requested.
        url: String,
        /// The underlying error, in words.
        message: String,
    },
}

/// An answer of the service: HTTP status and the JSON body (the error shape for non-200s).
#[derive(Debug, Clone)]
pub struct Answer {
    /// HTTP status code.
    pub status: u16,
    /// Parsed body (`null` when the body was not JSON).
    pub body: serde_json::Value,
}

/// Body of `POST /solve`, as a client sends it.
#[derive(Debug, Clone, Serialize)]
pub struct SolveBody<'a> {
    /// The landing problem.
    pub theta: &'a Theta,
    /// Algorithm.
    pub mode: Mode,
    /// Ask for the trajectory.
    pub include_trajectory: bool,
    /// Current mass, kg (re-planning), or the configured wet mass when absent.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub m0_kg: Option<f64>,
}

/// HTTP client of one service instance.
#[derive(Debug, Clone)]
pub struct HttpClient {
    client: reqwest::Client,
    base: String,
}

impl HttpClient {
    /// Client of the service at `base` (e.g. `http://127.0.0.1:8080`), with a per-request
    /// timeout. Keeps connections alive between requests, like a simulator would.
    pub fn new(base: &str, timeout: Duration) -> Result<Self, ClientError> {
        let url = reqwest::Url::parse(base).map_err(|e| ClientError::Url {
            url: base.to_string(),
            rule: e.to_string(),
        })?;
        if url.scheme() != "http" || url.host_str().is_none() {
            return Err(ClientError::Url {
                url: base.to_string(),
                rule: "must be http://HOST[:PORT]".into(),
            });
        }
        let client = reqwest::Client::builder()
            .timeout(timeout)
            .build()
            .map_err(|e| ClientError::Transport {
                url: base.to_string(),
                message: e.to_string(),
            })?;
        Ok(HttpClient {
            client,
            base: base.trim_end_matches('/').to_string(),
        })
    }

    /// The base URL.
    pub fn base(&self) -> &str {
        &self.base
    }

    /// Host part of the base URL.
    pub fn host(&self) -> String {
        reqwest::Url::parse(&self.base)
            .ok()
            .and_then(|u| u.host_str().map(str::to_string))
            .unwrap_or_default()
    }

    /// `POST /solve` with `body`.
    pub async fn solve(&self, body: &SolveBody<'_>) -> Result<Answer, ClientError> {
        let url = format!("{}/solve", self.base);
        let transport = |e: reqwest::Error| ClientError::Transport {
            url: url.clone(),
            message: e.to_string(),
        };
        let resp = self
            .client
            .post(&url)
            .json(body)
            .send()
            .await
            .map_err(transport)?;
        let status = resp.status().as_u16();
        let bytes = resp.bytes().await.map_err(transport)?;
        Ok(Answer {
            status,
            body: serde_json::from_slice(&bytes).unwrap_or(serde_json::Value::Null),
        })
    }
}
