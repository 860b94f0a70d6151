//! A small async client of the service, over HTTP/JSON or gRPC, shared by `tpdg sim` and
//! `tpdg loadgen` (and by anyone embedding tpdg as a library).
//!
//! It speaks the documented wire formats only (`POST /solve` with a [`SolveRequest`]
//! body, or `Guidance/Solve`), using the API's own types ([`crate::api`]), so what it sees is
//! exactly what any other client sees. Answers come back in one transport-neutral shape
//! ([`Answer`]).

use std::time::Duration;

use crate::api::SolveRequest;
use crate::api::convert::{
    FIELD_METADATA, code_name, http_status, mode_to_proto, on_infeasible_to_proto,
    previous_plan_to_proto, proto_json, theta_to_proto,
};
use crate::api::proto::{self, guidance_client::GuidanceClient};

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

/// An answer of the service, transport-neutral: the HTTP status (for gRPC, the HTTP status
/// of the same outcome: OK 200, INVALID_ARGUMENT 422, RESOURCE_EXHAUSTED 503,
/// DEADLINE_EXCEEDED 504, anything else 500), the transport's own code, and the body in the
/// JSON shape of the HTTP API (the error shape for failures).
#[derive(Debug, Clone)]
pub struct Answer {
    /// HTTP status code, or its equivalent.
    pub status: u16,
    /// The transport's own code: `200`, `503`, ... over HTTP; `OK`, `RESOURCE_EXHAUSTED`,
    /// ... over gRPC.
    pub code: String,
    /// Parsed body (`null` when the body was not JSON).
    pub body: serde_json::Value,
}

/// HTTP client of one service instance.
#[derive(Debug, Clone)]
pub struct HttpClient {
    client: reqwest::Client,
    base: String,
    token: Option<Secret>,
}

/// A bearer token that `Debug` does not print.
#[derive(Clone)]
struct Secret(String);

impl std::fmt::Debug for Secret {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Secret(..)")
    }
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
            token: None,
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
    pub async fn solve(&self, body: &SolveRequest) -> Result<Answer, ClientError> {
        let url = format!("{}/solve", self.base);
        let transport = |e: reqwest::Error| ClientError::Transport {
            url: url.clone(),
            message: e.to_string(),
        };
        let mut req = self.client.post(&url).json(body);
        if let Some(Secret(t)) = &self.token {
            req = req.bearer_auth(t);
        }
        let resp = req.send().await.map_err(transport)?;
        let status = resp.status().as_u16();
        let bytes = resp.bytes().await.map_err(transport)?;
        Ok(Answer {
            status,
            code: status.to_string(),
            body: serde_json::from_slice(&bytes).unwrap_or(serde_json::Value::Null),
        })
    }
}

/// gRPC client of one service instance (`proto/tpdg/v1/guidance.proto`).
#[derive(Debug, Clone)]
pub struct GrpcClient {
    inner: GuidanceClient<tonic::transport::Channel>,
    target: String,
    timeout: Duration,
    /// `Bearer <token>`; tonic's `Debug` of a sensitive value prints `Sensitive`.
    authorization: Option<tonic::metadata::MetadataValue<tonic::metadata::Ascii>>,
}

impl GrpcClient {
    /// Client of the gRPC service at `target` (`HOST:PORT` or `http://HOST:PORT`). The
    /// connection is made lazily, on the first call; call this inside a tokio runtime (the
    /// channel spawns its worker task).
    pub fn new(target: &str, timeout: Duration) -> Result<Self, ClientError> {
        let uri = if target.contains("://") {
            target.to_string()
        } else {
            format!("http://{target}")
        };
        let endpoint = tonic::transport::Endpoint::from_shared(uri.clone())
            .map_err(|e| ClientError::Url {
                url: target.to_string(),
                rule: e.to_string(),
            })?
            .connect_timeout(timeout);
        Ok(GrpcClient {
            inner: GuidanceClient::new(endpoint.connect_lazy()),
            target: uri,
            timeout,
            authorization: None,
        })
    }

    /// Host part of the target.
    pub fn host(&self) -> String {
        reqwest::Url::parse(&self.target)
            .ok()
            .and_then(|u| u.host_str().map(str::to_string))
            .unwrap_or_default()
    }

    /// `Guidance/Solve` with `body`, the gRPC deadline set to the client timeout.
    pub async fn solve(&self, body: &SolveRequest) -> Result<Answer, ClientError> {
        let mut req = tonic::Request::new(proto::SolveRequest {
            theta: Some(theta_to_proto(&body.theta)),
            mode: mode_to_proto(body.mode) as i32,
            include_trajectory: Some(body.include_trajectory),
            m0_kg: body.m0_kg,
            previous_plan: body.previous_plan.as_ref().map(previous_plan_to_proto),
            on_infeasible: on_infeasible_to_proto(body.on_infeasible) as i32,
        });
        req.set_timeout(self.timeout);
        if let Some(a) = &self.authorization {
            req.metadata_mut().insert("authorization", a.clone());
        }
        match self.inner.clone().solve(req).await {
            Ok(r) => Ok(Answer {
                status: 200,
                code: "OK".into(),
                body: proto_json(&r.into_inner()),
            }),
            Err(s) if s.code() == tonic::Code::Unavailable => Err(ClientError::Transport {
                url: self.target.clone(),
                message: s.message().to_string(),
            }),
            Err(s) => {
                let status = http_status(s.code());
                // The server's message starts with the API error code (`overloaded: ...`).
                let api_code = s.message().split(':').next().unwrap_or("").to_string();
                let field = s
                    .metadata()
                    .get(FIELD_METADATA)
                    .and_then(|v| v.to_str().ok())
                    .map(str::to_string);
                Ok(Answer {
                    status,
                    code: code_name(s.code()).to_string(),
                    body: serde_json::json!({
                        "error": { "code": api_code, "message": s.message(), "field": field }
                    }),
                })
            }
        }
    }
}

/// Either transport, for the tools that offer both (`--grpc`).
#[derive(Debug, Clone)]
pub enum Client {
    /// HTTP/JSON.
    Http(HttpClient),
    /// gRPC.
    Grpc(GrpcClient),
}

impl Client {
    /// HTTP client of `url`, or (with `grpc`) gRPC client of `grpc_target`.
    pub fn new(url: &str, grpc: Option<&str>, timeout: Duration) -> Result<Self, ClientError> {
        Ok(match grpc {
            Some(target) => Client::Grpc(GrpcClient::new(target, timeout)?),
            None => Client::Http(HttpClient::new(url, timeout)?),
        })
    }

    /// The same client, sending `Authorization: Bearer <token>` with every request (a service
    /// with `server.auth_tokens_file` or `TPDG_AUTH_TOKENS`).
    pub fn with_token(self, token: Option<&str>) -> Result<Self, ClientError> {
        let Some(t) = token else { return Ok(self) };
        Ok(match self {
            Client::Http(mut c) => {
                c.token = Some(Secret(t.to_string()));
                Client::Http(c)
            }
            Client::Grpc(mut c) => {
                let mut v: tonic::metadata::MetadataValue<tonic::metadata::Ascii> =
                    format!("Bearer {t}")
                        .parse()
                        .map_err(|_| ClientError::Url {
                            url: c.target.clone(),
                            rule: "the bearer token must be printable ASCII".into(),
                        })?;
                v.set_sensitive(true);
                c.authorization = Some(v);
                Client::Grpc(c)
            }
        })
    }

    /// Solves one problem.
    pub async fn solve(&self, body: &SolveRequest) -> Result<Answer, ClientError> {
        match self {
            Client::Http(c) => c.solve(body).await,
            Client::Grpc(c) => c.solve(body).await,
        }
    }

    /// Host of the target.
    pub fn host(&self) -> String {
        match self {
            Client::Http(c) => c.host(),
            Client::Grpc(c) => c.host(),
        }
    }

    /// The target, for reports.
    pub fn target(&self) -> String {
        match self {
            Client::Http(c) => c.base().to_string(),
            Client::Grpc(c) => format!("grpc {}", c.target),
        }
    }
}
