//! The operator web UI: the files of `web/` (built by vite into `web/dist`), embedded in the
//! binary by `build.rs` and served at `/` and `/assets/…`.
//!
//! The files hold no data — everything the page shows comes from the API, with the bearer
//! token the operator types into its login prompt — so they are served without the token
//! (a browser cannot send one when it loads a page). The page loads nothing from outside the
//! daemon, and its Content-Security-Policy forbids it to.

use axum::Router;
use axum::extract::Path;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;

mod assets {
    include!(concat!(env!("OUT_DIR"), "/web_assets.rs"));
}

/// The page may load only from the daemon itself (scripts, styles, data, images).
const CSP: &str = "default-src 'self'; img-src 'self' data: blob:; style-src 'self' 'unsafe-inline'; connect-src 'self'; object-src 'none'; base-uri 'none'; frame-ancestors 'none'";

/// The embedded file at `path` (relative to `web/dist`).
pub fn asset(path: &str) -> Option<&'static [u8]> {
    assets::ASSETS
        .iter()
        .find(|(p, _)| *p == path)
        .map(|(_, b)| *b)
}

/// The content type of a file, by its extension.
pub fn content_type(path: &str) -> &'static str {
    match path.rsplit('.').next().unwrap_or_default() {
        "html" => "text/html; charset=utf-8",
        "js" | "mjs" => "text/javascript; charset=utf-8",
        "css" => "text/css; charset=utf-8",
        "svg" => "image/svg+xml",
        "png" => "image/png",
        "ico" => "image/x-icon",
        "json" | "map" => "application/json",
        "wasm" => "application/wasm",
        "txt" => "text/plain; charset=utf-8",
        _ => "application/octet-stream",
    }
}

fn serve(path: &str, immutable: bool) -> Response {
    let Some(bytes) = asset(path) else {
        return (
            StatusCode::NOT_FOUND,
            axum::Json(serde_json::json!({
                "error": "not-found",
                "message": format!("no file {path:?} in the web UI"),
            })),
        )
            .into_response();
    };
    let mut r = bytes.into_response();
    let h = r.headers_mut();
    h.insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static(content_type(path)),
    );
    h.insert(
        header::CACHE_CONTROL,
        HeaderValue::from_static(if immutable {
            // vite names assets by their content hash.
            "public, max-age=31536000, immutable"
        } else {
            "no-cache"
        }),
    );
    h.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(CSP),
    );
    h.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    r
}

/// `GET /` (the page) and `GET /assets/{file}` (its scripts and styles), without the token.
pub fn router<S: Clone + Send + Sync + 'static>() -> Router<S> {
    Router::new()
        .route("/", get(|| async { serve("index.html", false) }))
        .route(
            "/assets/{*file}",
            get(|Path(file): Path<String>| async move { serve(&format!("assets/{file}"), true) }),
        )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_page_and_its_scripts_are_embedded() {
        let index = std::str::from_utf8(asset("index.html").expect("index.html")).unwrap();
        assert!(index.contains("<div id=\"app\""), "{index}");
        // Every script and style the page names is embedded, and none is loaded from
        // outside the daemon.
        let parts = |attr: &'static str| index.split(attr).skip(1);
        for part in parts("src=\"").chain(parts("href=\"")) {
            let url = part.split('"').next().unwrap();
            // In-page references and inline data (the empty favicon) load nothing.
            if url.starts_with('#') || url.starts_with("data:") {
                continue;
            }
            assert!(
                url.starts_with("/assets/"),
                "{url} is not served by the daemon"
            );
            assert!(asset(&url[1..]).is_some(), "{url} is not embedded");
        }
    }

    #[test]
    fn content_types_follow_the_extension() {
        assert_eq!(
            content_type("assets/index-abc.js"),
            "text/javascript; charset=utf-8"
        );
        assert_eq!(content_type("index.html"), "text/html; charset=utf-8");
        assert_eq!(content_type("assets/x.css"), "text/css; charset=utf-8");
        assert_eq!(content_type("blob"), "application/octet-stream");
    }
}
