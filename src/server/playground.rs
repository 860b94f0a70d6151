//! `GET /`: the playground page, and `GET /assets/{name}`: its script, style and the vendored
//! plotting library (uPlot, `web/vendor/uplot/`), all compiled into the binary so the page
//! works on a network with no internet and from any working directory.
//!
//! The page talks to the service only through its public API (`POST /solve`,
//! `GET /v1/vehicle`). Every file carries an ETag (a hash of its bytes) and
//! `Cache-Control: no-cache`: the browser keeps its copy and revalidates it, and an unchanged
//! file costs a 304 with no body.

use std::sync::OnceLock;

use axum::extract::Path;
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use sha2::{Digest, Sha256};

use super::error::ApiError;

/// One embedded file of the page.
struct Asset {
    /// Name under `/assets/` (`index.html` is served at `/`).
    name: &'static str,
    /// Content type.
    mime: &'static str,
    /// The bytes.
    bytes: &'static [u8],
}

macro_rules! web {
    ($path:literal) => {
        include_bytes!(concat!(env!("CARGO_MANIFEST_DIR"), "/web/", $path))
    };
}

const ASSETS: [Asset; 5] = [
    Asset {
        name: "index.html",
        mime: "text/html; charset=utf-8",
        bytes: web!("index.html"),
    },
    Asset {
        name: "app.js",
        mime: "text/javascript; charset=utf-8",
        bytes: web!("app.js"),
    },
    Asset {
        name: "app.css",
        mime: "text/css; charset=utf-8",
        bytes: web!("app.css"),
    },
    Asset {
        name: "uPlot.iife.min.js",
        mime: "text/javascript; charset=utf-8",
        bytes: web!("vendor/uplot/uPlot.iife.min.js"),
    },
    Asset {
        name: "uPlot.min.css",
        mime: "text/css; charset=utf-8",
        bytes: web!("vendor/uplot/uPlot.min.css"),
    },
];

/// The ETag of every asset, in [`ASSETS`] order: the first 16 hex digits of its SHA-256.
fn etags() -> &'static [String] {
    static TAGS: OnceLock<Vec<String>> = OnceLock::new();
    TAGS.get_or_init(|| {
        ASSETS
            .iter()
            .map(|a| {
                let d = Sha256::digest(a.bytes);
                let hex: String = d.iter().take(8).map(|b| format!("{b:02x}")).collect();
                format!("\"{hex}\"")
            })
            .collect()
    })
}

/// Total size of the page and its assets, bytes.
pub fn total_bytes() -> usize {
    ASSETS.iter().map(|a| a.bytes.len()).sum()
}

fn serve(i: usize, headers: &HeaderMap) -> Response {
    let (asset, tag) = (&ASSETS[i], &etags()[i]);
    let fresh = headers
        .get(header::IF_NONE_MATCH)
        .and_then(|v| v.to_str().ok())
        // Weak comparison (RFC 9110): a proxy that compressed the body sends the tag back as
        // `W/"..."`.
        .is_some_and(|v| {
            v.split(',')
                .map(str::trim)
                .any(|t| t == "*" || t.strip_prefix("W/").unwrap_or(t) == tag)
        });
    let etag = HeaderValue::from_str(tag).expect("hex etag is a header value");
    let cache = HeaderValue::from_static("no-cache");
    if fresh {
        return (
            StatusCode::NOT_MODIFIED,
            [(header::ETAG, etag), (header::CACHE_CONTROL, cache)],
        )
            .into_response();
    }
    (
        [
            (header::CONTENT_TYPE, HeaderValue::from_static(asset.mime)),
            (header::ETAG, etag),
            (header::CACHE_CONTROL, cache),
        ],
        asset.bytes,
    )
        .into_response()
}

/// `GET /`: the page.
pub async fn index(headers: HeaderMap) -> Response {
    serve(0, &headers)
}

/// `GET /assets/{name}`: a script, style sheet or the vendored library.
pub async fn asset(Path(name): Path<String>, headers: HeaderMap) -> Response {
    match ASSETS.iter().skip(1).position(|a| a.name == name) {
        Some(i) => serve(i + 1, &headers),
        None => ApiError::new(StatusCode::NOT_FOUND, "not_found", "no such asset").into_response(),
    }
}
