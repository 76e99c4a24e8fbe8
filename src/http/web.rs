//! The web pages: static files from `web/app/`, embedded in the binary (a release build reads
//! them from the binary; a debug build reads them from the folder, so editing a page
//! needs no rebuild). `/` is the application; its files are under `/ui/`.
//!
//! These routes are not part of the REST API (and not in `/openapi.json`): the pages are
//! clients of that API like any other.

use axum::Router;
use axum::extract::Path;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use rust_embed::RustEmbed;

use super::ApiError;
use crate::app::{App, ErrorCode};

#[derive(RustEmbed)]
#[folder = "web/app/"]
struct Assets;

/// The page routes: `GET /` and `GET /ui/{*path}`.
pub fn router() -> Router<App> {
    Router::new()
        .route("/", get(index))
        .route("/ui/{*path}", get(asset))
}

async fn index() -> Response {
    serve("index.html")
}

async fn asset(Path(path): Path<String>) -> Response {
    serve(&path)
}

fn serve(path: &str) -> Response {
    match Assets::get(path) {
        Some(file) => {
            let mime = file.metadata.mimetype();
            let mut res = (StatusCode::OK, file.data.into_owned()).into_response();
            let headers = res.headers_mut();
            if let Ok(v) = HeaderValue::from_str(mime) {
                headers.insert(header::CONTENT_TYPE, v);
            }
            // Pages change with the server's version; always revalidate.
            headers.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
            if let Ok(v) =
                HeaderValue::from_str(&format!("\"{}\"", hex::encode(file.metadata.sha256_hash())))
            {
                headers.insert(header::ETAG, v);
            }
            res
        }
        None => ApiError::new(
            StatusCode::NOT_FOUND,
            ErrorCode::NotFound,
            format!("no page {path:?}"),
        )
        .into_response(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_application_page_is_embedded() {
        let index = Assets::get("index.html").expect("web/app/index.html");
        assert!(std::str::from_utf8(&index.data).unwrap().contains("<html"));
        assert_eq!(index.metadata.mimetype(), "text/html");
    }
}
