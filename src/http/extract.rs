//! Extractors whose rejections are [`ApiError`]s (so a malformed body, query or path gets
//! the JSON error body like every other failure), and the two credentials a request may
//! carry: a seat token and an admin token.

use std::net::SocketAddr;

use axum::extract::{ConnectInfo, FromRequest, FromRequestParts, Request};
use axum::http::request::Parts;
use axum::http::{HeaderMap, header};
use serde::de::DeserializeOwned;

use super::error::ApiError;
use crate::app::{App, Caller};

/// A JSON body; rejections are 400 `malformed_json` / `invalid_request`, 413 `body_too_large`.
pub struct Json<T>(pub T);

impl<T, S> FromRequest<S> for Json<T>
where
    T: DeserializeOwned,
    S: Send + Sync,
{
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, ApiError> {
        let axum::Json(value) = axum::Json::<T>::from_request(req, state).await?;
        Ok(Json(value))
    }
}

/// A query string; a rejection is 400 `invalid_request`.
pub struct Query<T>(pub T);

impl<T, S> FromRequestParts<S> for Query<T>
where
    T: DeserializeOwned,
    S: Send + Sync,
{
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, ApiError> {
        let axum::extract::Query(value) =
            axum::extract::Query::<T>::from_request_parts(parts, state).await?;
        Ok(Query(value))
    }
}

/// Path parameters (percent-decoded); a rejection is 400 `invalid_request`.
pub struct Path<T>(pub T);

impl<T, S> FromRequestParts<S> for Path<T>
where
    T: DeserializeOwned + Send,
    S: Send + Sync,
{
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, ApiError> {
        let axum::extract::Path(value) =
            axum::extract::Path::<T>::from_request_parts(parts, state).await?;
        Ok(Path(value))
    }
}

/// The seat token of `Authorization: Bearer <token>`, if the request has one. A missing
/// or non-Bearer header is `None`: the use case answers 401 `missing_token`.
pub struct SeatToken(pub Option<String>);

impl<S: Send + Sync> FromRequestParts<S> for SeatToken {
    type Rejection = std::convert::Infallible;

    async fn from_request_parts(parts: &mut Parts, _: &S) -> Result<Self, Self::Rejection> {
        Ok(SeatToken(bearer(&parts.headers)))
    }
}

/// The header that carries the admin token.
pub const ADMIN_HEADER: &str = "x-admin-token";

/// The `x-admin-token` header, if the request has one.
pub struct AdminToken(pub Option<String>);

impl<S: Send + Sync> FromRequestParts<S> for AdminToken {
    type Rejection = std::convert::Infallible;

    async fn from_request_parts(parts: &mut Parts, _: &S) -> Result<Self, Self::Rejection> {
        let token = parts
            .headers
            .get(ADMIN_HEADER)
            .and_then(|v| v.to_str().ok())
            .map(|v| v.trim().to_string());
        Ok(AdminToken(token))
    }
}

/// Who sends the request, for the per-address limits: the peer's address, or, when the
/// peer is a trusted proxy, the address it forwarded in `X-Forwarded-For` (see
/// [`Caller::behind`]).
pub struct ClientCaller(pub Caller);

impl FromRequestParts<App> for ClientCaller {
    type Rejection = std::convert::Infallible;

    async fn from_request_parts(parts: &mut Parts, app: &App) -> Result<Self, Self::Rejection> {
        let Some(ConnectInfo(peer)) = parts.extensions.get::<ConnectInfo<SocketAddr>>() else {
            return Ok(ClientCaller(Caller::default()));
        };
        let forwarded = parts
            .headers
            .get_all("x-forwarded-for")
            .iter()
            .filter_map(|v| v.to_str().ok());
        Ok(ClientCaller(Caller::behind(
            peer.ip(),
            forwarded,
            &app.config().trusted_proxies,
        )))
    }
}

/// The token of an `Authorization: Bearer <token>` header (the scheme is case-insensitive).
fn bearer(headers: &HeaderMap) -> Option<String> {
    let value = headers.get(header::AUTHORIZATION)?.to_str().ok()?;
    let (scheme, token) = value.trim().split_once(' ')?;
    let token = token.trim();
    (scheme.eq_ignore_ascii_case("bearer") && !token.is_empty()).then(|| token.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::http::HeaderValue;

    fn auth(v: &str) -> Option<String> {
        let mut h = HeaderMap::new();
        h.insert(header::AUTHORIZATION, HeaderValue::from_str(v).unwrap());
        bearer(&h)
    }

    #[test]
    fn bearer_tokens_are_read_and_other_schemes_are_not() {
        assert_eq!(auth("Bearer abc"), Some("abc".into()));
        assert_eq!(auth("bearer  abc "), Some("abc".into()));
        assert_eq!(auth("Basic abc"), None);
        assert_eq!(auth("Bearer"), None);
        assert_eq!(auth("Bearer "), None);
        assert_eq!(bearer(&HeaderMap::new()), None);
    }
}
