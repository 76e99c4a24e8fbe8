//! The REST error: an HTTP status and the JSON body `{"error": {"code", "message"}}`.
//! Use-case errors map here by [`ErrorKind`]; extractor rejections map here too, so that
//! every 4xx and 5xx the server sends has the same shape.

use std::time::Duration;

use axum::Json;
use axum::extract::rejection::{JsonRejection, PathRejection, QueryRejection};
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Serialize;
use utoipa::ToSchema;

use super::{BODY_LIMIT, POLICY_BODY_LIMIT};
use crate::app::{AppError, ErrorCode, ErrorKind};

/// A failed REST request.
#[derive(Debug)]
pub struct ApiError {
    /// The HTTP status.
    status: StatusCode,
    /// The stable machine-readable name, e.g. `illegal_action`.
    code: ErrorCode,
    /// What went wrong, for the client.
    message: String,
    /// Sent as `Retry-After` (whole seconds, at least 1).
    retry_after: Option<Duration>,
    /// For `elsewhere`: the replica that holds the resource (see [`redirect_elsewhere`]).
    owner: Option<Box<crate::app::Owner>>,
}

/// The response header naming the replica that holds a resource.
pub const OWNER_HEADER: &str = "x-territory-owner";
/// The response header with that replica's REST base URL.
pub const OWNER_HTTP_HEADER: &str = "x-territory-owner-http";
/// The response header with that replica's gRPC address.
pub const OWNER_GRPC_HEADER: &str = "x-territory-owner-grpc";

/// Middleware: an `elsewhere` answer (307, with the owner's base URL in a header) gets its
/// `Location`: the same path and query on the owner.
pub async fn redirect_elsewhere(
    request: axum::extract::Request,
    next: axum::middleware::Next,
) -> Response {
    let target = request
        .uri()
        .path_and_query()
        .map(|p| p.as_str().to_string())
        .unwrap_or_else(|| request.uri().path().to_string());
    let mut response = next.run(request).await;
    if response.status() == StatusCode::TEMPORARY_REDIRECT
        && let Some(base) = response.headers().get(OWNER_HTTP_HEADER).cloned()
        && let Ok(base) = base.to_str()
        && let Ok(location) =
            HeaderValue::try_from(format!("{}{target}", base.trim_end_matches('/')))
    {
        response.headers_mut().insert(header::LOCATION, location);
    }
    response
}

/// The body of every error response.
#[derive(Debug, Serialize, ToSchema)]
pub struct ErrorBody {
    /// The error.
    pub error: ErrorDetail,
}

/// What went wrong.
#[derive(Debug, Serialize, ToSchema)]
pub struct ErrorDetail {
    /// Stable machine-readable name, e.g. `illegal_action`, `not_found`.
    pub code: ErrorCode,
    /// What went wrong and what to do about it.
    pub message: String,
}

impl ApiError {
    /// An error with this status, code and message, cut by [`AppError::cut_echo`] (the
    /// messages of extractors' rejections and of serde echo what the client sent).
    pub fn new(status: StatusCode, code: ErrorCode, message: impl Into<String>) -> ApiError {
        ApiError {
            status,
            code,
            message: AppError::cut_echo(message),
            retry_after: None,
            owner: None,
        }
    }

    /// 400 `invalid_spec`: a game spec that its schema refuses.
    pub fn invalid_spec(message: impl Into<String>) -> ApiError {
        ApiError::new(StatusCode::BAD_REQUEST, ErrorCode::InvalidSpec, message)
    }

    /// A game spec refused: 400 `invalid_spec` when its schema refuses it too, 422 when
    /// only a rule between its fields does (a cell off the grid, no valid start).
    pub fn spec(e: crate::game::SpecJsonError) -> ApiError {
        match &e {
            crate::game::SpecJsonError::Spec(s) if s.across_fields => ApiError::new(
                StatusCode::UNPROCESSABLE_ENTITY,
                ErrorCode::InvalidSpec,
                e.to_string(),
            ),
            _ => ApiError::invalid_spec(e.to_string()),
        }
    }

    /// 400 `invalid_request`: the request does not have the shape the route takes.
    pub fn invalid_request(message: impl Into<String>) -> ApiError {
        ApiError::new(StatusCode::BAD_REQUEST, ErrorCode::InvalidRequest, message)
    }

    /// 404 `not_found`: no route has this path.
    pub fn no_route(path: &str) -> ApiError {
        ApiError::new(
            StatusCode::NOT_FOUND,
            ErrorCode::NotFound,
            format!("no route {path:?} (GET /openapi.json lists the routes)"),
        )
    }

    /// 405 `method_not_allowed`: the path exists but not with this method.
    pub fn method_not_allowed(method: &str, path: &str) -> ApiError {
        ApiError::new(
            StatusCode::METHOD_NOT_ALLOWED,
            ErrorCode::MethodNotAllowed,
            format!(
                "{path:?} does not take {method} (the Allow header lists the methods it takes)"
            ),
        )
    }

    /// The HTTP status.
    pub fn status(&self) -> StatusCode {
        self.status
    }

    /// The error code.
    pub fn code(&self) -> ErrorCode {
        self.code
    }
}

/// The HTTP status of a use-case error's kind.
pub fn status_of(kind: ErrorKind) -> StatusCode {
    match kind {
        ErrorKind::InvalidArgument => StatusCode::BAD_REQUEST,
        ErrorKind::Unauthenticated => StatusCode::UNAUTHORIZED,
        ErrorKind::PermissionDenied => StatusCode::FORBIDDEN,
        ErrorKind::NotFound => StatusCode::NOT_FOUND,
        ErrorKind::Conflict | ErrorKind::FailedPrecondition => StatusCode::CONFLICT,
        ErrorKind::ResourceExhausted => StatusCode::TOO_MANY_REQUESTS,
        ErrorKind::Unavailable => StatusCode::SERVICE_UNAVAILABLE,
        ErrorKind::TooLarge => StatusCode::PAYLOAD_TOO_LARGE,
        ErrorKind::Unprocessable => StatusCode::UNPROCESSABLE_ENTITY,
        ErrorKind::Internal => StatusCode::INTERNAL_SERVER_ERROR,
        ErrorKind::Elsewhere => StatusCode::TEMPORARY_REDIRECT,
    }
}

impl From<AppError> for ApiError {
    fn from(e: AppError) -> ApiError {
        if e.kind == ErrorKind::Internal {
            // The detail is for the operator; the client gets the public message.
            tracing::error!(code = e.code.name(), detail = %e.message, "internal error");
        }
        ApiError {
            retry_after: e.retry_after,
            owner: e.owner.clone(),
            ..ApiError::new(status_of(e.kind), e.code, e.public_message())
        }
    }
}

impl From<JsonRejection> for ApiError {
    fn from(r: JsonRejection) -> ApiError {
        match &r {
            JsonRejection::JsonSyntaxError(_) => ApiError::new(
                StatusCode::BAD_REQUEST,
                ErrorCode::MalformedJson,
                r.body_text(),
            ),
            JsonRejection::MissingJsonContentType(_) => ApiError::invalid_request(r.body_text()),
            _ if r.status() == StatusCode::PAYLOAD_TOO_LARGE => ApiError::new(
                StatusCode::PAYLOAD_TOO_LARGE,
                ErrorCode::BodyTooLarge,
                format!(
                    "the request body is too large: at most {BODY_LIMIT} bytes \
                     ({POLICY_BODY_LIMIT} for a policy upload)"
                ),
            ),
            // A missing or unknown field, a wrong type, a body that could not be read.
            _ => ApiError::invalid_request(r.body_text()),
        }
    }
}

impl From<QueryRejection> for ApiError {
    fn from(r: QueryRejection) -> ApiError {
        ApiError::invalid_request(r.body_text())
    }
}

impl From<PathRejection> for ApiError {
    fn from(r: PathRejection) -> ApiError {
        if r.status().is_server_error() {
            tracing::error!(detail = %r.body_text(), "path extraction failed");
            return ApiError::new(
                StatusCode::INTERNAL_SERVER_ERROR,
                ErrorCode::Internal,
                "internal server error; the server log has the detail",
            );
        }
        ApiError::invalid_request(r.body_text())
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let body = ErrorBody {
            error: ErrorDetail {
                code: self.code,
                message: self.message,
            },
        };
        let mut response = (self.status, Json(body)).into_response();
        if let Some(after) = self.retry_after {
            let seconds = after.as_secs_f64().ceil().max(1.0) as u64;
            response
                .headers_mut()
                .insert(header::RETRY_AFTER, HeaderValue::from(seconds));
        }
        if let Some(owner) = &self.owner {
            let headers = response.headers_mut();
            for (name, value) in [
                (OWNER_HEADER, Some(&owner.replica)),
                (OWNER_HTTP_HEADER, owner.http.as_ref()),
                (OWNER_GRPC_HEADER, owner.grpc.as_ref()),
            ] {
                if let Some(v) = value.and_then(|v| HeaderValue::try_from(v.as_str()).ok()) {
                    headers.insert(name, v);
                }
            }
        }
        response
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_kind_has_the_status_of_the_contract() {
        let table = [
            (ErrorKind::InvalidArgument, 400),
            (ErrorKind::Unauthenticated, 401),
            (ErrorKind::PermissionDenied, 403),
            (ErrorKind::NotFound, 404),
            (ErrorKind::Conflict, 409),
            (ErrorKind::FailedPrecondition, 409),
            (ErrorKind::ResourceExhausted, 429),
            (ErrorKind::TooLarge, 413),
            (ErrorKind::Unprocessable, 422),
            (ErrorKind::Unavailable, 503),
            (ErrorKind::Internal, 500),
            (ErrorKind::Elsewhere, 307),
        ];
        for (kind, status) in table {
            assert_eq!(status_of(kind).as_u16(), status, "{kind:?}");
        }
    }

    #[test]
    fn internal_detail_is_not_sent() {
        let e = ApiError::from(AppError::internal("disk /var/secret is full"));
        assert_eq!(e.status(), StatusCode::INTERNAL_SERVER_ERROR);
        assert_eq!(e.code(), ErrorCode::Internal);
        assert!(!e.message.contains("secret"), "{}", e.message);
    }
}
