//! The JSON body extractor of every handler: the API's one error shape for every way a body
//! can be wrong, without parsing by hand in each handler.
//!
//! 415 without a JSON content type, 413 over `server.max_body_bytes`, 408 (and the connection
//! closed) when the body does not arrive within `server.body_read_timeout_ms` of its headers,
//! 400 when the body is not JSON, 422 when it is JSON of the wrong shape, naming the field
//! (`theta.r0[1]`, `m0_kg`) where serde knows it.

use std::sync::Arc;
use std::time::Duration;

use axum::body::Bytes;
use axum::extract::{FromRequest, Request};
use axum::http::{StatusCode, header};
use serde::de::DeserializeOwned;

use super::error::ApiError;
use super::state::AppState;

/// A JSON body of type `T`, or an [`ApiError`] saying what is wrong with it.
#[derive(Debug, Clone)]
pub struct ApiJson<T>(pub T);

impl<T> FromRequest<Arc<AppState>> for ApiJson<T>
where
    T: DeserializeOwned,
{
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &Arc<AppState>) -> Result<Self, Self::Rejection> {
        let ct = req
            .headers()
            .get(header::CONTENT_TYPE)
            .and_then(|v| v.to_str().ok())
            .unwrap_or("")
            .to_string();
        let mime = ct
            .split(';')
            .next()
            .unwrap_or("")
            .trim()
            .to_ascii_lowercase();
        if mime != "application/json" {
            return Err(ApiError::new(
                StatusCode::UNSUPPORTED_MEDIA_TYPE,
                "unsupported_media_type",
                format!("content-type must be application/json (got {ct:?})"),
            ));
        }
        let limit = Duration::from_millis(state.config.server.body_read_timeout_ms);
        let read = tokio::time::timeout(limit, Bytes::from_request(req, state))
            .await
            .map_err(|_| {
                ApiError::new(
                    StatusCode::REQUEST_TIMEOUT,
                    "request_timeout",
                    format!(
                        "the request body did not arrive within server.body_read_timeout_ms = {} ms",
                        limit.as_millis()
                    ),
                )
            })?;
        let body = read.map_err(|e| {
            if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
                ApiError::new(
                    StatusCode::PAYLOAD_TOO_LARGE,
                    "payload_too_large",
                    "request body exceeds server.max_body_bytes",
                )
            } else {
                ApiError::new(StatusCode::BAD_REQUEST, "bad_body", e.body_text())
            }
        })?;
        parse(&body).map(ApiJson)
    }
}

/// Deserialises `body`: 400 when it is not JSON, 422 naming the field when it has the wrong
/// shape.
fn parse<T: DeserializeOwned>(body: &[u8]) -> Result<T, ApiError> {
    // serde_path_to_error knows where in the body a type error sits (`m0_kg`,
    // `theta.r0[1]`); serde_json's own message only names missing or unknown fields.
    let de = &mut serde_json::Deserializer::from_slice(body);
    serde_path_to_error::deserialize(de).map_err(|pe| {
        use serde_json::error::Category;
        let path = pe.path().to_string();
        let e = pe.into_inner();
        match e.classify() {
            Category::Data => {
                let msg = e.to_string();
                let err = ApiError::new(
                    StatusCode::UNPROCESSABLE_ENTITY,
                    "invalid_request",
                    msg.clone(),
                );
                // A missing field is named in the message and the path is its parent; for
                // anything else (wrong type, unknown field) the path is the field itself.
                let named = msg.split('`').nth(1).map(|f| match path.as_str() {
                    "." | "" => f.to_string(),
                    p => format!("{p}.{f}"),
                });
                let field = if msg.contains("missing field") || matches!(path.as_str(), "." | "") {
                    named
                } else {
                    Some(path)
                };
                // No field to name (the body is `null`, a number, an array; an unknown key that
                // is the empty string): the body itself, or the object holding the empty key.
                let field = field
                    .map(|f| f.trim_end_matches('.').to_string())
                    .filter(|f| !f.is_empty())
                    .unwrap_or_else(|| "body".into());
                err.field(field)
            }
            _ => ApiError::new(
                StatusCode::BAD_REQUEST,
                "malformed_json",
                format!("body is not valid JSON: {e}"),
            ),
        }
    })
}
