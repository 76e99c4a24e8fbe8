//! Extractors whose rejections are [`ApiError`]s (so a malformed body, query or path gets
//! the JSON error body like every other failure), and the two credentials a request may
//! carry: a seat token and an admin token.

use std::net::SocketAddr;

use axum::extract::{ConnectInfo, FromRequest, FromRequestParts, Request};
use axum::http::request::Parts;
use axum::http::{HeaderMap, StatusCode, header};
use serde::de::DeserializeOwned;
use serde_json::Value;

use super::error::ApiError;
use crate::app::{App, Caller, ErrorCode};

/// A request body the server holds to its documented schema.
pub trait Contract {
    /// The name of the component that describes it in `/openapi.json`.
    const SCHEMA: &'static str;

    /// The error code of a violation of `keyword` at `path` (a JSON pointer such as
    /// `/game/width`); `invalid_request` unless the body type says otherwise.
    fn code_at(path: &str, keyword: &str) -> ErrorCode {
        let _ = (path, keyword);
        ErrorCode::InvalidRequest
    }
}

/// A JSON body: parsed (400 `malformed_json`; 413 `body_too_large`), its numbers with no
/// fractional part read as integers (JSON Schema counts `2.0` as one), and turned into `T`
/// (400 `invalid_request` naming the field). [`Json::convert`] then turns it into what the
/// use case takes and holds the body to its schema in the OpenAPI document, so that the
/// server takes exactly what the document describes.
pub struct Json<T> {
    body: T,
    value: Value,
}

impl<T: Contract> Json<T> {
    /// The body as `R`: `R`'s own checks first (their messages say the most), then the
    /// body's schema (400, with the code of the place at fault: [`Contract::code_at`]).
    pub fn convert<R>(self) -> Result<R, ApiError>
    where
        R: TryFrom<T, Error = ApiError>,
    {
        let converted = R::try_from(self.body)?;
        if let Some(v) = super::contract::violation(T::SCHEMA, &self.value) {
            let at = if v.path.is_empty() {
                "the body".into()
            } else {
                format!("`{}`", v.path)
            };
            return Err(ApiError::new(
                StatusCode::BAD_REQUEST,
                T::code_at(&v.path, &v.keyword),
                format!("{at}: {}", v.message),
            ));
        }
        Ok(converted)
    }
}

impl<T, S> FromRequest<S> for Json<T>
where
    T: DeserializeOwned + Contract,
    S: Send + Sync,
{
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, ApiError> {
        let axum::Json(mut value) = axum::Json::<Value>::from_request(req, state).await?;
        integral_numbers(&mut value);
        // A field of the wrong type gets the code of its place, as a schema violation
        // there does: the same mistake has one code however it is caught.
        let body: T = serde_path_to_error::deserialize(&value).map_err(|e| {
            let at = e.path().to_string();
            let code = T::code_at(&pointer(e.path()), "type");
            let e = e.into_inner();
            let message = if at == "." {
                format!("the body: {e}")
            } else {
                format!("`{at}`: {e}")
            };
            ApiError::new(StatusCode::BAD_REQUEST, code, message)
        })?;
        Ok(Json { body, value })
    }
}

/// A deserializer's path as a JSON pointer (`/entrants/0/name`), as [`Contract::code_at`]
/// reads places.
fn pointer(path: &serde_path_to_error::Path) -> String {
    use serde_path_to_error::Segment;
    path.iter()
        .filter_map(|s| match s {
            Segment::Seq { index } => Some(format!("/{index}")),
            Segment::Map { key } => Some(format!("/{key}")),
            Segment::Enum { variant } => Some(format!("/{variant}")),
            Segment::Unknown => None,
        })
        .collect()
}

/// Numbers with no fractional part become integers, where one holds them exactly: JSON
/// Schema counts `2.0` as an integer, and so does this server.
fn integral_numbers(v: &mut Value) {
    match v {
        Value::Number(n) if !n.is_i64() && !n.is_u64() => {
            if let Some(f) = n.as_f64()
                && f.fract() == 0.0
            {
                if f >= 0.0 && f <= u64::MAX as f64 && f < 18_446_744_073_709_551_616.0 {
                    *v = Value::from(f as u64);
                } else if f < 0.0 && f >= i64::MIN as f64 {
                    *v = Value::from(f as i64);
                }
            }
        }
        Value::Array(a) => a.iter_mut().for_each(integral_numbers),
        Value::Object(o) => o.values_mut().for_each(integral_numbers),
        _ => {}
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
/// header is `None` (the use case answers 401 `missing_token`); any other `Authorization`
/// is refused with 401 `bad_authorization`.
pub struct SeatToken(pub Option<String>);

impl<S: Send + Sync> FromRequestParts<S> for SeatToken {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, _: &S) -> Result<Self, ApiError> {
        bearer(&parts.headers).map(SeatToken)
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

/// The admin token of a guarded operation (an upload, a training, a tournament), checked
/// before the body is read (401 `admin_token_required`, 403 `bad_admin_token`), so that
/// a stranger's request, well-formed or not, is refused for the token, as over gRPC.
pub struct Operator(pub Option<String>);

impl FromRequestParts<App> for Operator {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, app: &App) -> Result<Self, ApiError> {
        let Ok(AdminToken(token)) = AdminToken::from_request_parts(parts, app).await;
        app.check_admin(token.as_deref())?;
        Ok(Operator(token))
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

/// The token of an `Authorization: Bearer <token>` header (the scheme is case-insensitive);
/// `None` without the header, 401 `bad_authorization` for any other value.
fn bearer(headers: &HeaderMap) -> Result<Option<String>, ApiError> {
    let Some(value) = headers.get(header::AUTHORIZATION) else {
        return Ok(None);
    };
    // `Bearer` with no token is no token (401 `missing_token`, as over gRPC).
    if value
        .to_str()
        .is_ok_and(|v| v.trim().eq_ignore_ascii_case("bearer"))
    {
        return Ok(None);
    }
    value
        .to_str()
        .ok()
        .and_then(|v| v.trim().split_once(' '))
        .filter(|(scheme, _)| scheme.eq_ignore_ascii_case("bearer"))
        .map(|(_, token)| token.trim())
        .filter(|token| !token.is_empty())
        .map(|token| Some(token.to_string()))
        .ok_or_else(|| {
            ApiError::new(
                StatusCode::UNAUTHORIZED,
                ErrorCode::BadAuthorization,
                "the Authorization header must be `Bearer <token>` (the token this server \
                 issued for the match, batch or tournament)",
            )
        })
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::http::HeaderValue;

    fn auth(v: &str) -> Result<Option<String>, (StatusCode, ErrorCode)> {
        let mut h = HeaderMap::new();
        h.insert(header::AUTHORIZATION, HeaderValue::from_str(v).unwrap());
        bearer(&h).map_err(|e| (e.status(), e.code()))
    }

    #[test]
    fn integral_numbers_become_integers_and_others_stay() {
        let mut v = serde_json::json!({"a": 2.0, "b": [3.5, -4.0, 1e300], "c": 7, "d": "8.0"});
        integral_numbers(&mut v);
        assert_eq!(
            v,
            serde_json::json!({"a": 2, "b": [3.5, -4, 1e300], "c": 7, "d": "8.0"})
        );
        assert!(v["a"].is_u64() && v["b"][1].is_i64());
    }

    #[test]
    fn bearer_tokens_are_read_and_anything_else_is_bad_authorization() {
        assert_eq!(auth("Bearer abc"), Ok(Some("abc".into())));
        assert_eq!(auth(" bearer  abc "), Ok(Some("abc".into())));
        assert_eq!(auth("Bearer"), Ok(None));
        assert_eq!(auth("Bearer "), Ok(None));
        for bad in ["Basic abc", "abc", ""] {
            assert_eq!(
                auth(bad),
                Err((StatusCode::UNAUTHORIZED, ErrorCode::BadAuthorization)),
                "{bad:?}"
            );
        }
        assert!(matches!(bearer(&HeaderMap::new()), Ok(None)));
    }
}
