//! What a request's absent fields mean, for every front end: REST maps a missing field,
//! gRPC a field at its zero value where zero is not a valid value, to these, and neither
//! names a default of its own.

use std::time::Duration;

use super::error::{AppError, ErrorCode};
use super::tournaments::MAX_POLL_WAIT;

/// The game of a request that names none.
pub const PRESET: &str = "paper-6x6";

/// Episodes a tournament pairing plays.
pub const TOURNAMENT_EPISODES: u32 = 100;

/// Training iterations of a tournament's learner entrant.
pub const ENTRANT_ITERATIONS: u64 = 200_000;

/// Episodes of each test during a training.
pub const EVAL_EPISODES: u32 = 200;

/// Iterations between a training's tests: about ten tests in the run.
pub fn eval_every(iterations: u64) -> u64 {
    (iterations / 10).max(1)
}

/// How long a poll for an entrant's next match waits (at most [`MAX_POLL_WAIT`]).
pub const POLL_WAIT: Duration = Duration::from_secs(30);

/// How many items a list answers: by default, and at most.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ListLimit {
    /// Without a `limit`.
    pub default: u32,
    /// The largest `limit`.
    pub max: u32,
}

/// `GET /v1/matches`, `Matches.ListMatches`: open ones first.
pub const MATCH_LIST: ListLimit = ListLimit {
    default: 100,
    max: 1000,
};

/// `GET /v1/tournaments`, `Tournaments.ListTournaments`: newest first.
pub const TOURNAMENT_LIST: ListLimit = ListLimit {
    default: 50,
    max: 500,
};

impl ListLimit {
    /// The limit of a list request (`None`: the default); 400 `invalid_request` out of
    /// range.
    pub fn take(self, given: Option<u32>) -> Result<u32, AppError> {
        match given {
            None => Ok(self.default),
            Some(n) if (1..=self.max).contains(&n) => Ok(n),
            Some(n) => Err(AppError::invalid(
                ErrorCode::InvalidRequest,
                format!(
                    "limit must be between 1 and {} (absent: {}), got {n}",
                    self.max, self.default
                ),
            )),
        }
    }
}

/// The wait of a poll for the next match (`None`: [`POLL_WAIT`]); 400 `invalid_request`
/// over [`MAX_POLL_WAIT`].
pub fn poll_wait(given_ms: Option<u64>) -> Result<Duration, AppError> {
    let max = MAX_POLL_WAIT.as_millis() as u64;
    match given_ms {
        None => Ok(POLL_WAIT),
        Some(ms) if ms <= max => Ok(Duration::from_millis(ms)),
        Some(ms) => Err(AppError::invalid(
            ErrorCode::InvalidRequest,
            format!("wait_ms must be at most {max}, got {ms}"),
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_list_limit_is_its_default_when_absent_and_refused_out_of_range() {
        assert_eq!(MATCH_LIST.take(None).unwrap(), 100);
        assert_eq!(TOURNAMENT_LIST.take(Some(500)).unwrap(), 500);
        for bad in [0, 501] {
            let e = TOURNAMENT_LIST.take(Some(bad)).unwrap_err();
            assert_eq!(e.code, ErrorCode::InvalidRequest);
            assert!(e.message.contains("between 1 and 500"), "{}", e.message);
        }
        assert_eq!(poll_wait(None).unwrap(), POLL_WAIT);
        assert!(POLL_WAIT <= MAX_POLL_WAIT);
        assert!(poll_wait(Some(MAX_POLL_WAIT.as_millis() as u64 + 1)).is_err());
    }
}
