//! The gRPC edge of errors and credentials: [`AppError`] to [`Status`] (the one mapping of
//! [`ErrorKind`] to a gRPC code), the seat and admin tokens from metadata, and the request
//! request counter's names of the gRPC codes.

use tonic::metadata::{MetadataMap, MetadataValue};
use tonic::{Code, Response, Status};

use crate::app::{App, AppError, Caller, ErrorCode, ErrorKind};

/// The metadata key that carries the stable error code of a failed call.
pub(crate) const ERROR_CODE_KEY: &str = "x-error-code";

/// The metadata keys that name, for `elsewhere`, the replica holding the resource: its id,
/// its REST base URL and its gRPC address (`host:port`).
pub(crate) const OWNER_KEY: &str = "x-territory-owner";
pub(crate) const OWNER_HTTP_KEY: &str = "x-territory-owner-http";
pub(crate) const OWNER_GRPC_KEY: &str = "x-territory-owner-grpc";

/// The metadata key that says, for a limit that is reached, after how many seconds to retry.
pub(crate) const RETRY_AFTER_KEY: &str = "retry-after";

/// The gRPC code of an error class.
pub(crate) fn code_of(kind: ErrorKind) -> Code {
    match kind {
        ErrorKind::InvalidArgument => Code::InvalidArgument,
        ErrorKind::Unauthenticated => Code::Unauthenticated,
        ErrorKind::PermissionDenied => Code::PermissionDenied,
        ErrorKind::NotFound => Code::NotFound,
        ErrorKind::Conflict => Code::AlreadyExists,
        ErrorKind::FailedPrecondition => Code::FailedPrecondition,
        ErrorKind::ResourceExhausted => Code::ResourceExhausted,
        ErrorKind::TooLarge => Code::InvalidArgument,
        ErrorKind::Unprocessable => Code::InvalidArgument,
        ErrorKind::Unavailable => Code::Unavailable,
        ErrorKind::Internal => Code::Internal,
        ErrorKind::Elsewhere => Code::Unavailable,
    }
}

/// The client's view of an error: logged when internal, never with the detail sent; cut
/// by [`AppError::cut_echo`] (see [`AppError::public_message`]).
fn public(e: &AppError) -> String {
    if e.kind == ErrorKind::Internal {
        tracing::error!(code = e.code.name(), detail = %e.message, "internal error");
    }
    e.public_message()
}

/// The status of a failed call: `code: message`, with the code in `x-error-code` as well.
pub(crate) fn status(e: &AppError) -> Status {
    let mut s = Status::new(code_of(e.kind), format!("{}: {}", e.code, public(e)));
    if let Ok(v) = MetadataValue::try_from(e.code.name()) {
        s.metadata_mut().insert(ERROR_CODE_KEY, v);
    }
    if let Some(after) = e.retry_after {
        // Whole seconds, as REST's Retry-After.
        let seconds = after.as_secs_f64().ceil().max(1.0) as u64;
        s.metadata_mut()
            .insert(RETRY_AFTER_KEY, MetadataValue::from(seconds));
    }
    if let Some(owner) = &e.owner {
        for (key, value) in [
            (OWNER_KEY, Some(&owner.replica)),
            (OWNER_HTTP_KEY, owner.http.as_ref()),
            (OWNER_GRPC_KEY, owner.grpc.as_ref()),
        ] {
            if let Some(v) = value.and_then(|v| MetadataValue::try_from(v.as_str()).ok()) {
                s.metadata_mut().insert(key, v);
            }
        }
    }
    s
}

/// A per-request error on a Play stream, with the code the unary call would have had.
pub(crate) fn play_error(e: &AppError) -> super::pb::PlayError {
    super::pb::PlayError {
        status_code: code_of(e.kind) as i32,
        code: e.code.name().to_string(),
        message: public(e),
    }
}

/// Why a request stream's next message could not be read, when the fault is the message
/// itself: bytes that do not decode as `expected` (the protobuf type the stream carries,
/// e.g. `territory.v1.PlayRequest`) are 400 `invalid_request`, a message over the size
/// limit 413 `body_too_large` (both INVALID_ARGUMENT). `None` when the transport failed
/// (the client went away), with nobody left to tell.
pub(crate) fn unreadable(s: &Status, expected: &str) -> Option<AppError> {
    // tonic-prost reports a message that does not decode as INTERNAL with the text of
    // prost's `DecodeError`; tonic reports one over the size limit as OUT_OF_RANGE.
    match s.code() {
        Code::Internal if s.message().starts_with("failed to decode Protobuf message") => {
            Some(AppError::invalid(
                ErrorCode::InvalidRequest,
                format!(
                    "a message on this stream could not be decoded as a {expected} ({}); \
                     the call ends",
                    s.message()
                ),
            ))
        }
        Code::OutOfRange => Some(AppError::new(
            ErrorKind::TooLarge,
            ErrorCode::BodyTooLarge,
            format!(
                "a message on this stream is larger than the server takes ({}); the call ends",
                s.message()
            ),
        )),
        _ => None,
    }
}

/// What a stream gets when the server starts to shut down.
pub(crate) fn shutting_down() -> AppError {
    AppError::new(
        ErrorKind::Unavailable,
        ErrorCode::ShuttingDown,
        "the server is stopping; reconnect to another instance or retry later",
    )
}

/// The canonical name of a gRPC code, as the metrics label it.
pub(crate) fn code_name(code: Code) -> &'static str {
    match code {
        Code::Ok => "OK",
        Code::Cancelled => "CANCELLED",
        Code::Unknown => "UNKNOWN",
        Code::InvalidArgument => "INVALID_ARGUMENT",
        Code::DeadlineExceeded => "DEADLINE_EXCEEDED",
        Code::NotFound => "NOT_FOUND",
        Code::AlreadyExists => "ALREADY_EXISTS",
        Code::PermissionDenied => "PERMISSION_DENIED",
        Code::ResourceExhausted => "RESOURCE_EXHAUSTED",
        Code::FailedPrecondition => "FAILED_PRECONDITION",
        Code::Aborted => "ABORTED",
        Code::OutOfRange => "OUT_OF_RANGE",
        Code::Unimplemented => "UNIMPLEMENTED",
        Code::Internal => "INTERNAL",
        Code::Unavailable => "UNAVAILABLE",
        Code::DataLoss => "DATA_LOSS",
        Code::Unauthenticated => "UNAUTHENTICATED",
    }
}

/// A unary call's result as tonic's (the call is counted by [`super::count`]).
pub(crate) fn reply<T>(result: Result<T, AppError>) -> Result<Response<T>, Status> {
    result.map(Response::new).map_err(|e| status(&e))
}

/// Who sends a call, for the per-address limits: the peer, or behind a trusted proxy the
/// address of its `x-forwarded-for` metadata (see [`Caller::behind`]).
pub(crate) fn caller<T>(app: &App, request: &tonic::Request<T>) -> Caller {
    let Some(peer) = request.remote_addr() else {
        return Caller::default();
    };
    let forwarded = request
        .metadata()
        .get_all("x-forwarded-for")
        .iter()
        .filter_map(|v| v.to_str().ok());
    Caller::behind(peer.ip(), forwarded, &app.config().trusted_proxies)
}

/// The seat token of `authorization: Bearer <token>`, when the metadata has one; any other
/// `authorization` is UNAUTHENTICATED `bad_authorization`, as over REST.
pub(crate) fn seat_token(metadata: &MetadataMap) -> Result<Option<String>, AppError> {
    let Some(value) = metadata.get("authorization") else {
        return Ok(None);
    };
    let malformed = || {
        AppError::new(
            ErrorKind::Unauthenticated,
            ErrorCode::BadAuthorization,
            "the authorization metadata must be `Bearer <token>`",
        )
    };
    let value = value.to_str().map_err(|_| malformed())?;
    // `Bearer` with no token is no token (`missing_token`, as over REST).
    if value.trim().eq_ignore_ascii_case("bearer") {
        return Ok(None);
    }
    let (scheme, token) = value.trim().split_once(' ').ok_or_else(malformed)?;
    let token = token.trim();
    if !scheme.eq_ignore_ascii_case("bearer") || token.is_empty() {
        return Err(malformed());
    }
    Ok(Some(token.to_string()))
}

/// The admin token of `x-admin-token`, when the metadata has one.
pub(crate) fn admin_token(metadata: &MetadataMap) -> Result<Option<String>, AppError> {
    match metadata.get("x-admin-token") {
        None => Ok(None),
        Some(v) => v.to_str().map(|s| Some(s.trim().to_string())).map_err(|_| {
            AppError::new(
                ErrorKind::Unauthenticated,
                ErrorCode::BadAdminToken,
                "the x-admin-token metadata must be printable ASCII",
            )
        }),
    }
}

/// The admin token of a guarded operation (an upload, a training, a tournament), checked
/// before the rest of the request is read, as over REST ([`App::check_admin`]).
pub(crate) fn operator(app: &App, metadata: &MetadataMap) -> Result<Option<String>, AppError> {
    let token = admin_token(metadata)?;
    app.check_admin(token.as_deref())?;
    Ok(token)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn metadata(key: &'static str, value: &'static str) -> MetadataMap {
        let mut m = MetadataMap::new();
        m.insert(key, MetadataValue::from_static(value));
        m
    }

    #[test]
    fn every_kind_maps_to_its_code_and_keeps_the_error_code() {
        let cases = [
            (ErrorKind::InvalidArgument, Code::InvalidArgument),
            (ErrorKind::Unauthenticated, Code::Unauthenticated),
            (ErrorKind::PermissionDenied, Code::PermissionDenied),
            (ErrorKind::NotFound, Code::NotFound),
            (ErrorKind::Conflict, Code::AlreadyExists),
            (ErrorKind::FailedPrecondition, Code::FailedPrecondition),
            (ErrorKind::ResourceExhausted, Code::ResourceExhausted),
            (ErrorKind::TooLarge, Code::InvalidArgument),
            (ErrorKind::Unavailable, Code::Unavailable),
        ];
        for (kind, code) in cases {
            let s = status(&AppError::new(
                kind,
                ErrorCode::IllegalAction,
                "what to fix",
            ));
            assert_eq!(s.code(), code, "{kind:?}");
            assert_eq!(s.message(), "illegal_action: what to fix");
            assert_eq!(s.metadata().get(ERROR_CODE_KEY).unwrap(), "illegal_action");
        }
    }

    #[test]
    fn a_limit_says_when_to_retry() {
        let e = AppError::exhausted(
            ErrorCode::TooManyStreams,
            "full",
            std::time::Duration::from_millis(1500),
        );
        let s = status(&e);
        assert_eq!(s.code(), Code::ResourceExhausted);
        assert_eq!(s.metadata().get(RETRY_AFTER_KEY).unwrap(), "2");
    }

    #[test]
    fn a_long_message_is_cut() {
        let mut e = AppError::not_found(ErrorCode::PolicyNotFound, "no policy");
        e.message = format!(
            "no policy {:?} (GET /v1/policies lists them)",
            "x".repeat(60_000)
        );
        let s = status(&e);
        assert!(s.message().len() < 1024, "{} bytes", s.message().len());
        assert!(s.message().ends_with("lists them)"), "{}", s.message());
        assert!(play_error(&e).message.len() < 1024);
    }

    #[test]
    fn internal_detail_is_not_sent() {
        let s = status(&AppError::internal("disk on fire at /var/db"));
        assert_eq!(s.code(), Code::Internal);
        assert!(!s.message().contains("disk"), "{}", s.message());
        assert!(s.message().starts_with("internal: "));
    }

    #[test]
    fn a_message_that_does_not_decode_is_the_clients_fault_and_a_broken_transport_is_not() {
        let decode = prost::Message::decode(&[0xff_u8; 32][..])
            .map(|_: super::super::pb::PlayRequest| ())
            .unwrap_err();
        // As tonic-prost reports it.
        let e = unreadable(
            &Status::internal(decode.to_string()),
            "territory.v1.PlayRequest",
        )
        .expect("the client's fault");
        assert_eq!(
            (e.kind, e.code),
            (ErrorKind::InvalidArgument, ErrorCode::InvalidRequest)
        );
        assert!(
            e.message.contains("territory.v1.PlayRequest"),
            "{}",
            e.message
        );
        let e = unreadable(&Status::out_of_range("found 5000000 bytes"), "x").expect("too large");
        assert_eq!(status(&e).code(), Code::InvalidArgument);
        assert_eq!(e.code, ErrorCode::BodyTooLarge);
        for gone in [
            Status::internal("h2 protocol error: http2 error"),
            Status::cancelled("the client went away"),
            Status::unknown("connection reset"),
        ] {
            assert_eq!(unreadable(&gone, "x"), None, "{gone:?}");
        }
    }

    #[test]
    fn bearer_tokens() {
        assert_eq!(seat_token(&MetadataMap::new()), Ok(None));
        assert_eq!(
            seat_token(&metadata("authorization", "Bearer abc")),
            Ok(Some("abc".into()))
        );
        assert_eq!(
            seat_token(&metadata("authorization", "bearer abc")),
            Ok(Some("abc".into()))
        );
        assert_eq!(
            seat_token(&metadata("authorization", " bearer  abc ")),
            Ok(Some("abc".into()))
        );
        // `Bearer` with no token is no token: the use case answers `missing_token`.
        for none in ["Bearer", "Bearer  "] {
            assert_eq!(seat_token(&metadata("authorization", none)), Ok(None));
        }
        for bad in ["abc", "Basic abc", "Token abc"] {
            let e = seat_token(&metadata("authorization", bad)).unwrap_err();
            assert_eq!(
                (e.kind, e.code),
                (ErrorKind::Unauthenticated, ErrorCode::BadAuthorization)
            );
        }
    }
}
