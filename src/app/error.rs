//! The one error type of the use-case layer. Each front end maps [`ErrorKind`] to its own
//! status (HTTP status code, gRPC code); `code` is the stable machine-readable name and
//! `message` says what to fix.

use std::fmt;

use crate::store::StoreError;

/// The class of a failure, which decides the transport status.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ErrorKind {
    /// The request is malformed or names something invalid (400 / INVALID_ARGUMENT).
    InvalidArgument,
    /// No seat token (401 / UNAUTHENTICATED).
    Unauthenticated,
    /// A token that is not this seat's (403 / PERMISSION_DENIED).
    PermissionDenied,
    /// No such resource (404 / NOT_FOUND).
    NotFound,
    /// The resource exists already (409 / ALREADY_EXISTS).
    Conflict,
    /// The request does not fit the resource's state (409 / FAILED_PRECONDITION).
    FailedPrecondition,
    /// A limit is reached (503 / RESOURCE_EXHAUSTED).
    ResourceExhausted,
    /// The request is larger than allowed (413 / INVALID_ARGUMENT).
    TooLarge,
    /// The server is starting or stopping (503 / UNAVAILABLE).
    Unavailable,
    /// A fault of the server (500 / INTERNAL); the detail is logged, not sent.
    Internal,
}

/// A failed use case.
#[derive(Clone, Debug, PartialEq)]
pub struct AppError {
    /// The class.
    pub kind: ErrorKind,
    /// Stable name, e.g. `illegal_action`.
    pub code: &'static str,
    /// What went wrong and what to do about it.
    pub message: String,
}

impl AppError {
    /// An error of `kind` with `code` and `message`.
    pub fn new(kind: ErrorKind, code: &'static str, message: impl Into<String>) -> AppError {
        AppError {
            kind,
            code,
            message: message.into(),
        }
    }
    /// 400 `code`.
    pub fn invalid(code: &'static str, message: impl Into<String>) -> AppError {
        AppError::new(ErrorKind::InvalidArgument, code, message)
    }
    /// 404 `code`.
    pub fn not_found(code: &'static str, message: impl Into<String>) -> AppError {
        AppError::new(ErrorKind::NotFound, code, message)
    }
    /// 409 `code` (state).
    pub fn precondition(code: &'static str, message: impl Into<String>) -> AppError {
        AppError::new(ErrorKind::FailedPrecondition, code, message)
    }
    /// 500 `internal`, with the detail kept for the log.
    pub fn internal(detail: impl Into<String>) -> AppError {
        AppError::new(ErrorKind::Internal, "internal", detail)
    }
    /// The message a client may see (internal detail is replaced).
    pub fn public_message(&self) -> String {
        match self.kind {
            ErrorKind::Internal => "internal server error; the server log has the detail".into(),
            _ => self.message.clone(),
        }
    }
}

impl fmt::Display for AppError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.code, self.message)
    }
}

impl std::error::Error for AppError {}

impl From<StoreError> for AppError {
    fn from(e: StoreError) -> Self {
        match e {
            StoreError::NotFound(what) => {
                AppError::not_found("not_found", format!("{what} does not exist"))
            }
            StoreError::Conflict(what) => AppError::new(
                ErrorKind::Conflict,
                "already_exists",
                format!("{what} already exists"),
            ),
            StoreError::Database(detail) => AppError::internal(format!("storage: {detail}")),
        }
    }
}
