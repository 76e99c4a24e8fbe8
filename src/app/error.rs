//! The one error type of the use-case layer. Each front end maps [`ErrorKind`] to its own
//! status (HTTP status code, gRPC code); [`ErrorCode`] is the stable machine-readable name
//! (one enum, so that the OpenAPI document lists every code the server can send) and
//! `message` says what to fix.

use std::fmt;
use std::time::Duration;

use serde::{Deserialize, Serialize};

use crate::store::StoreError;

/// The class of a failure, which decides the transport status.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ErrorKind {
    /// The request is malformed or names something invalid (400 / INVALID_ARGUMENT).
    InvalidArgument,
    /// No credential, or one the server never issued (401 / UNAUTHENTICATED).
    Unauthenticated,
    /// A credential the server issued for something else (403 / PERMISSION_DENIED).
    PermissionDenied,
    /// No such resource (404 / NOT_FOUND).
    NotFound,
    /// The resource exists already (409 / ALREADY_EXISTS).
    Conflict,
    /// The request does not fit the resource's state (409 / FAILED_PRECONDITION).
    FailedPrecondition,
    /// A limit is reached; retry later (429 with `Retry-After` / RESOURCE_EXHAUSTED).
    ResourceExhausted,
    /// The request is larger than allowed (413 / INVALID_ARGUMENT).
    TooLarge,
    /// The request has the documented shape but breaks a rule between its fields or with
    /// the server's state that a schema cannot state (422 / INVALID_ARGUMENT): a cell off
    /// the grid, a policy made for another game, two entrants of one name.
    Unprocessable,
    /// The server is starting or stopping (503 / UNAVAILABLE).
    Unavailable,
    /// Another replica holds the resource in memory ([`AppError::owner`] names it): REST
    /// answers `307` to the same path there, gRPC `UNAVAILABLE` with the owner in metadata.
    Elsewhere,
    /// A fault of the server (500 / INTERNAL); the detail is logged, not sent.
    Internal,
}

macro_rules! error_codes {
    ($($(#[$doc:meta])* $variant:ident = $name:literal,)*) => {
        /// The stable name of a failure, sent as `error.code` (REST), as the prefix of the
        /// status message and the `x-error-code` metadata (gRPC).
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, utoipa::ToSchema)]
        #[serde(rename_all = "snake_case")]
        pub enum ErrorCode {
            $($(#[$doc])* $variant,)*
        }

        impl ErrorCode {
            /// Every code, in declaration order.
            pub const ALL: &'static [ErrorCode] = &[$(ErrorCode::$variant,)*];

            /// The code's name, e.g. `illegal_action`.
            pub fn name(self) -> &'static str {
                match self {
                    $(ErrorCode::$variant => $name,)*
                }
            }
        }
    };
}

error_codes! {
    /// A seat's action for the current move is already in.
    ActionPending = "action_pending",
    /// The server requires the admin token for this.
    AdminTokenRequired = "admin_token_required",
    /// The resource exists already.
    AlreadyExists = "already_exists",
    /// A stream that holds a seat asked to join again.
    AlreadyJoined = "already_joined",
    /// The admin token is wrong or malformed.
    BadAdminToken = "bad_admin_token",
    /// The authorization header or metadata is not `Bearer <token>`.
    BadAuthorization = "bad_authorization",
    /// No open batch has this id.
    BatchNotFound = "batch_not_found",
    /// A batch step's actions are not one per match.
    BatchSizeMismatch = "batch_size_mismatch",
    /// The request body is larger than the route takes.
    BodyTooLarge = "body_too_large",
    /// The tournament was cancelled.
    Cancelled = "cancelled",
    /// Two tournament entrants have the same name.
    DuplicateEntrant = "duplicate_entrant",
    /// A stream request set none of its fields.
    EmptyRequest = "empty_request",
    /// The episode is over; reset for the next one.
    EpisodeOver = "episode_over",
    /// The game is larger than this server plays or solves.
    GameTooLarge = "game_too_large",
    /// The seat cannot play this action in this game.
    IllegalAction = "illegal_action",
    /// A fault of the server.
    Internal = "internal",
    /// The server stopped while the request ran.
    Interrupted = "interrupted",
    /// A batch's number of matches out of range.
    InvalidBatchSize = "invalid_batch_size",
    /// A move deadline out of range.
    InvalidDeadline = "invalid_deadline",
    /// A tournament entrant is malformed.
    InvalidEntrant = "invalid_entrant",
    /// Episodes per pairing out of range.
    InvalidEpisodes = "invalid_episodes",
    /// Test episodes of a training out of range.
    InvalidEvalEpisodes = "invalid_eval_episodes",
    /// The test interval of a training out of range.
    InvalidEvalEvery = "invalid_eval_every",
    /// A grace period out of range.
    InvalidGrace = "invalid_grace",
    /// Training iterations out of range.
    InvalidIterations = "invalid_iterations",
    /// A learner name or its parameters are wrong.
    InvalidLearner = "invalid_learner",
    /// A policy name is malformed.
    InvalidName = "invalid_name",
    /// A batch names neither one opponent nor one per match.
    InvalidOpponents = "invalid_opponents",
    /// A policy document is malformed or its hash does not match.
    InvalidPolicy = "invalid_policy",
    /// The request does not have the shape the route takes.
    InvalidRequest = "invalid_request",
    /// A dm_env_rpc setting is unknown or its value is wrong.
    InvalidSetting = "invalid_setting",
    /// A dm_env_rpc tensor (an action, a requested observation) does not fit its spec.
    InvalidTensor = "invalid_tensor",
    /// A game spec is invalid; the message names the field.
    InvalidSpec = "invalid_spec",
    /// A token this server never issued (RFC 6750 `invalid_token`).
    InvalidToken = "invalid_token",
    /// The first request of a stream must join.
    JoinFirst = "join_first",
    /// The request body is not JSON.
    MalformedJson = "malformed_json",
    /// The match was closed while a step waited.
    MatchClosed = "match_closed",
    /// No match has this id.
    MatchNotFound = "match_not_found",
    /// The match is over.
    MatchOver = "match_over",
    /// The path does not take this method.
    MethodNotAllowed = "method_not_allowed",
    /// No credential was sent.
    MissingToken = "missing_token",
    /// A seat's action waits for this move; step instead of resetting.
    MovePending = "move_pending",
    /// A match needs at least one remote seat.
    NoRemoteSeat = "no_remote_seat",
    /// No route has this path, or a stored record is gone.
    NotFound = "not_found",
    /// The server is starting or stopping.
    NotReady = "not_ready",
    /// A policy of this name exists.
    PolicyExists = "policy_exists",
    /// A policy does not fit the game or role it is used for.
    PolicyMismatch = "policy_mismatch",
    /// No policy has this id or name.
    PolicyNotFound = "policy_not_found",
    /// No reply within the server's request time limit.
    RequestTimeout = "request_timeout",
    /// The seat a dm_env_rpc join asked for is taken, or is a server policy's.
    SeatTaken = "seat_taken",
    /// The server is stopping.
    ShuttingDown = "shutting_down",
    /// Another replica of this deployment holds the match, batch or tournament: ask it.
    Elsewhere = "elsewhere",
    /// The tournament's coordinator is gone and another replica is taking it over: retry.
    TournamentResuming = "tournament_resuming",
    /// The action answers an earlier step.
    StaleStep = "stale_step",
    /// A dm_env_rpc connection asked for something that needs a joined world.
    NotJoined = "not_joined",
    /// Only the connection that created a dm_env_rpc world, or one joined to it, may do this.
    NotWorldMember = "not_world_member",
    /// A tournament needs at least two entrants.
    TooFewEntrants = "too_few_entrants",
    /// More tournament entrants than this server takes.
    TooManyEntrants = "too_many_entrants",
    /// The connection limit (of the server, or of this client address) is reached, or
    /// this connection serves health checks only.
    TooManyConnections = "too_many_connections",
    /// The open-match limit (of the server, or of this client address) is reached.
    TooManyMatches = "too_many_matches",
    /// The limit of streams and long-polls held at once (per token or client address).
    TooManyStreams = "too_many_streams",
    /// This client address asked for its new exact solutions of the minute.
    TooManySolves = "too_many_solves",
    /// The running-tournament limit (of the server, or of this client address).
    TooManyTournaments = "too_many_tournaments",
    /// The running-training limit of this client address is reached.
    TooManyTrainings = "too_many_trainings",
    /// No tournament has this id.
    TournamentNotFound = "tournament_not_found",
    /// The tournament is over.
    TournamentOver = "tournament_over",
    /// Pairings times episodes exceed what this server plays in one tournament.
    TournamentTooLarge = "tournament_too_large",
    /// No training has this id.
    TrainingNotFound = "training_not_found",
    /// The training queue is full.
    TrainingQueueFull = "training_queue_full",
    /// Not an action of the game.
    UnknownAction = "unknown_action",
    /// No preset has this name.
    UnknownPreset = "unknown_preset",
    /// A dm_env_rpc world is in use (a connection is joined to it).
    WorldInUse = "world_in_use",
    /// No dm_env_rpc world has this name.
    WorldNotFound = "world_not_found",
    /// A token this server issued, for another match, seat or tournament.
    WrongToken = "wrong_token",
}

impl fmt::Display for ErrorCode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The longest message [`AppError::cut_echo`] keeps whole, in bytes.
const MESSAGE_LIMIT: usize = 512;

/// How much of a longer message's start [`AppError::cut_echo`] keeps, in bytes.
const KEEP_START: usize = 240;

/// How much of a longer message's end [`AppError::cut_echo`] keeps, in bytes.
const KEEP_END: usize = 200;

/// A failed use case.
#[derive(Clone, Debug, PartialEq)]
pub struct AppError {
    /// The class.
    pub kind: ErrorKind,
    /// Stable name, e.g. `illegal_action`.
    pub code: ErrorCode,
    /// What went wrong and what to do about it.
    pub message: String,
    /// For a limit that is reached: when to try again.
    pub retry_after: Option<Duration>,
    /// For [`ErrorKind::Elsewhere`]: the replica to ask.
    pub owner: Option<Box<Owner>>,
}

/// A replica of the deployment, as it advertises itself.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Owner {
    /// Its id.
    pub replica: String,
    /// Its REST base URL (`http://host:port`).
    pub http: Option<String>,
    /// Its gRPC address (`host:port`).
    pub grpc: Option<String>,
}

impl AppError {
    /// `message` as a client is sent it: whole up to 512 bytes; a longer one (it echoes a
    /// long input) keeps its first 240 and last 200 bytes, cut on character boundaries and
    /// joined by `… (N bytes cut) …`, so that the advice that usually ends a message
    /// survives. Every error message goes through it: [`AppError::new`],
    /// [`AppError::public_message`] and the REST front end's own errors.
    pub fn cut_echo(message: impl Into<String>) -> String {
        let message = message.into();
        if message.len() <= MESSAGE_LIMIT {
            return message;
        }
        let head = message.floor_char_boundary(KEEP_START);
        let tail = message.ceil_char_boundary(message.len() - KEEP_END);
        format!(
            "{}… ({} bytes cut) …{}",
            &message[..head],
            tail - head,
            &message[tail..]
        )
    }

    /// An error of `kind` with `code` and `message` (cut by [`AppError::cut_echo`]).
    pub fn new(kind: ErrorKind, code: ErrorCode, message: impl Into<String>) -> AppError {
        AppError {
            kind,
            code,
            message: AppError::cut_echo(message),
            retry_after: None,
            owner: None,
        }
    }
    /// `elsewhere`: `what` is held by replica `owner`.
    pub fn elsewhere(what: &str, owner: Owner) -> AppError {
        let at = owner
            .http
            .as_deref()
            .or(owner.grpc.as_deref())
            .unwrap_or("an address it does not advertise");
        AppError {
            owner: Some(Box::new(owner.clone())),
            ..AppError::new(
                ErrorKind::Elsewhere,
                ErrorCode::Elsewhere,
                format!(
                    "{what} is served by replica {} at {at}; ask it",
                    owner.replica
                ),
            )
        }
    }
    /// 400 `code`.
    pub fn invalid(code: ErrorCode, message: impl Into<String>) -> AppError {
        AppError::new(ErrorKind::InvalidArgument, code, message)
    }
    /// 404 `code`.
    pub fn not_found(code: ErrorCode, message: impl Into<String>) -> AppError {
        AppError::new(ErrorKind::NotFound, code, message)
    }
    /// 422 `code`: well-formed, but against a rule between fields (see
    /// [`ErrorKind::Unprocessable`]).
    pub fn unprocessable(code: ErrorCode, message: impl Into<String>) -> AppError {
        AppError::new(ErrorKind::Unprocessable, code, message)
    }
    /// 409 `code` (state).
    pub fn precondition(code: ErrorCode, message: impl Into<String>) -> AppError {
        AppError::new(ErrorKind::FailedPrecondition, code, message)
    }
    /// 429 `code`: a limit is reached; retry after `after`.
    pub fn exhausted(code: ErrorCode, message: impl Into<String>, after: Duration) -> AppError {
        AppError {
            retry_after: Some(after),
            ..AppError::new(ErrorKind::ResourceExhausted, code, message)
        }
    }
    /// 503 `not_ready`: the server is starting or stopping.
    pub fn not_ready() -> AppError {
        AppError::new(
            ErrorKind::Unavailable,
            ErrorCode::NotReady,
            "the server is starting or stopping",
        )
    }
    /// 500 `internal`, with the detail kept for the log.
    pub fn internal(detail: impl Into<String>) -> AppError {
        AppError::new(ErrorKind::Internal, ErrorCode::Internal, detail)
    }
    /// The message a client may see (internal detail is replaced), cut by
    /// [`AppError::cut_echo`].
    pub fn public_message(&self) -> String {
        match self.kind {
            ErrorKind::Internal => "internal server error; the server log has the detail".into(),
            _ => AppError::cut_echo(self.message.as_str()),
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
                AppError::not_found(ErrorCode::NotFound, format!("{what} does not exist"))
            }
            StoreError::Conflict(what) => AppError::new(
                ErrorKind::Conflict,
                ErrorCode::AlreadyExists,
                format!("{what} already exists"),
            ),
            StoreError::Busy(message) => {
                AppError::new(ErrorKind::Unavailable, ErrorCode::NotReady, message)
            }
            StoreError::Database(detail) => AppError::internal(format!("storage: {detail}")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_short_message_is_kept_whole() {
        for m in ["", "what to fix", &"x".repeat(MESSAGE_LIMIT)] {
            assert_eq!(AppError::cut_echo(m), m);
        }
    }

    #[test]
    fn a_long_message_keeps_its_start_and_its_end() {
        let input = "y".repeat(60_000);
        let m = format!("no policy with id or name {input:?} (GET /v1/policies lists them)");
        let cut = AppError::cut_echo(m.as_str());
        assert!(cut.len() <= MESSAGE_LIMIT, "{} bytes", cut.len());
        assert!(cut.starts_with(&m[..KEEP_START]), "{cut}");
        assert!(cut.ends_with(&m[m.len() - KEEP_END..]), "{cut}");
        let gone = m.len() - KEEP_START - KEEP_END;
        assert!(cut.contains(&format!("… ({gone} bytes cut) …")), "{cut}");
    }

    #[test]
    fn a_cut_falls_on_character_boundaries() {
        // Two, three and four bytes a character, so that 240 and the end's 200 fall inside
        // one for some of them: the cut keeps whole characters, up to 3 bytes fewer.
        for c in ['é', '€', '🦀'] {
            let m: String = std::iter::repeat_n(c, 1000).collect();
            let cut = AppError::cut_echo(m.as_str());
            assert!(cut.len() <= MESSAGE_LIMIT, "{c}: {} bytes", cut.len());
            let (head, tail) = cut.split_once('…').expect("the mark");
            assert!(
                head.chars().all(|h| h == c) && (KEEP_START - 3..=KEEP_START).contains(&head.len()),
                "{c}: {head}"
            );
            let tail = tail.rsplit_once('…').expect("the mark").1;
            assert!(
                tail.chars().all(|t| t == c) && (KEEP_END - 3..=KEEP_END).contains(&tail.len()),
                "{c}: {tail}"
            );
        }
    }

    #[test]
    fn every_constructor_cuts_its_message() {
        let long = "z".repeat(10_000);
        for e in [
            AppError::new(ErrorKind::Conflict, ErrorCode::PolicyExists, long.as_str()),
            AppError::invalid(ErrorCode::InvalidName, long.as_str()),
            AppError::not_found(ErrorCode::PolicyNotFound, long.as_str()),
            AppError::unprocessable(ErrorCode::PolicyMismatch, long.as_str()),
            AppError::precondition(ErrorCode::MatchOver, long.as_str()),
            AppError::exhausted(ErrorCode::TooManyMatches, long.as_str(), Duration::ZERO),
            AppError::internal(long.as_str()),
            AppError::from(StoreError::NotFound(long.clone())),
        ] {
            assert!(
                e.message.len() <= MESSAGE_LIMIT,
                "{:?}: {} bytes",
                e.code,
                e.message.len()
            );
        }
        let mut e = AppError::invalid(ErrorCode::InvalidName, "short");
        e.message = long;
        assert!(e.public_message().len() <= MESSAGE_LIMIT);
    }

    #[test]
    fn every_code_serialises_as_its_name() {
        for &code in ErrorCode::ALL {
            assert_eq!(serde_json::to_value(code).unwrap(), code.name());
            let back: ErrorCode = serde_json::from_value(code.name().into()).unwrap();
            assert_eq!(back, code);
        }
    }
}
