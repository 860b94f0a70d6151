//! The one error shape of the API: `{"error": {"code", "message", "field"}}`.
//!
//! Bad input is always a 4xx naming the rule (and the field when there is one); a 5xx only
//! means the service itself could not answer (overload, deadline, an internal fault).

use axum::Json;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};

use super::pool::{Refused, retry_after_secs};
pub use crate::api::{ErrorBody, ErrorDetail};

/// An API error: HTTP status plus the body.
#[derive(Debug, Clone)]
pub struct ApiError {
    /// HTTP status.
    pub status: StatusCode,
    /// Body.
    pub detail: ErrorDetail,
    /// Seconds for `Retry-After` (overload only).
    pub retry_after_s: Option<u32>,
}

impl ApiError {
    /// An error without a field.
    pub fn new(status: StatusCode, code: &'static str, message: impl Into<String>) -> Self {
        ApiError {
            status,
            detail: ErrorDetail {
                code,
                message: message.into(),
                field: None,
            },
            retry_after_s: None,
        }
    }

    /// 422 `invalid_request` naming the request field at fault (its rule in the message).
    pub fn invalid_request(field: &str, message: impl Into<String>) -> Self {
        ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, "invalid_request", message).field(field)
    }

    /// The same error, naming a field.
    pub fn field(mut self, field: impl Into<String>) -> Self {
        self.detail.field = Some(field.into());
        self
    }

    /// 503 with `Retry-After` from the queue: the request was not admitted, because its lane's
    /// queue is full or its expected completion would pass its deadline.
    pub fn overloaded(r: &Refused) -> Self {
        let why = if r.queue_full {
            "the solver queue is full".to_string()
        } else {
            format!(
                "the work queued ahead would not finish before the deadline (expected {:.0} ms)",
                r.expected_s * 1e3
            )
        };
        let mut e = ApiError::new(
            StatusCode::SERVICE_UNAVAILABLE,
            "overloaded",
            format!("{why}; retry after the Retry-After seconds"),
        );
        e.retry_after_s = Some(retry_after_secs(r));
        e
    }
}

/// Marks an error response with its code, so the HTTP layer counts every error answer in one
/// place (`tpdg_http_errors_total{code}`), whichever handler or extractor produced it.
#[derive(Debug, Clone, Copy)]
pub struct ErrorCode(pub &'static str);

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let code = ErrorCode(self.detail.code);
        let mut r = (self.status, Json(ErrorBody { error: self.detail })).into_response();
        r.extensions_mut().insert(code);
        if let Some(s) = self.retry_after_s {
            r.headers_mut()
                .insert(header::RETRY_AFTER, HeaderValue::from(s));
        }
        if self.status == StatusCode::REQUEST_TIMEOUT {
            // The rest of the body may still be on its way: the connection cannot be reused.
            r.headers_mut()
                .insert(header::CONNECTION, HeaderValue::from_static("close"));
        }
        r
    }
}
