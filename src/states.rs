//! The states and kinds the use cases speak of, as enums: the REST JSON carries their
//! serde names, the store their [`name`](MatchStatus::name)s (its statements are built
//! from them: no status word is written in its SQL), and gRPC converts them with
//! exhaustive matches, so that a new state does not compile until both front ends and the
//! store handle it. They sit beside the store, below the use cases, so that both see them.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

macro_rules! named_enum {
    ($(#[$meta:meta])* $name:ident { $($(#[$doc:meta])* $variant:ident = $word:literal,)* }) => {
        $(#[$meta])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, ToSchema)]
        #[serde(rename_all = "snake_case")]
        pub enum $name {
            $($(#[$doc])* $variant,)*
        }

        impl $name {
            /// Every value, in declaration order.
            pub const ALL: &'static [$name] = &[$($name::$variant,)*];

            /// Its name, as JSON and the store write it.
            pub fn name(self) -> &'static str {
                match self {
                    $($name::$variant => $word,)*
                }
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(self.name())
            }
        }

        impl FromStr for $name {
            type Err = String;

            fn from_str(s: &str) -> Result<Self, String> {
                match s {
                    $($word => Ok($name::$variant),)*
                    other => Err(format!(
                        concat!("{:?} is not a ", stringify!($name), " ({})"),
                        other,
                        [$($word),*].join(", ")
                    )),
                }
            }
        }
    };
}

named_enum! {
    /// Where a match stands.
    MatchStatus {
        /// Being played.
        Open = "open",
        /// A tournament match that played all its episodes.
        Finished = "finished",
        /// Closed by a seat (or by the server, for a cancelled tournament).
        Closed = "closed",
        /// Closed by the server after no request for the match's time to live.
        Abandoned = "abandoned",
        /// Cut by a server stop or crash.
        Interrupted = "interrupted",
        /// Lost by a seat: three missed deadlines in a row, or a tournament seat that
        /// closed its match.
        Forfeited = "forfeited",
    }
}

impl MatchStatus {
    /// Whether moves are still played.
    pub fn is_open(self) -> bool {
        self == MatchStatus::Open
    }
}

named_enum! {
    /// Where a tournament stands.
    TournamentStatus {
        /// Preparing: training learners, computing exploitability.
        Pending = "pending",
        /// Playing its pairings.
        Running = "running",
        /// Every pairing is stored.
        Finished = "finished",
        /// Cancelled by its owner or an operator; stored pairings stay.
        Cancelled = "cancelled",
        /// Its preparation failed (see its error).
        Failed = "failed",
        /// Cancelled; its work (training learner entrants, open matches) is stopping,
        /// then it is `cancelled`.
        Cancelling = "cancelling",
    }
}

impl TournamentStatus {
    /// The statuses that still change: a replica claims a tournament in one of them that
    /// nobody holds.
    pub const CLAIMABLE: [TournamentStatus; 3] = [
        TournamentStatus::Pending,
        TournamentStatus::Running,
        TournamentStatus::Cancelling,
    ];

    /// Whether it no longer changes.
    pub fn is_final(self) -> bool {
        !TournamentStatus::CLAIMABLE.contains(&self)
    }
}

named_enum! {
    /// Where a training job stands.
    TrainingStatus {
        /// Waiting for a worker.
        Queued = "queued",
        /// Training.
        Running = "running",
        /// Done; its policies are stored.
        Finished = "finished",
        /// Stopped by an error (see its error).
        Failed = "failed",
        /// Cut by a server stop or crash.
        Interrupted = "interrupted",
        /// Cancelled; its worker is stopping, then it is `cancelled`.
        Cancelling = "cancelling",
        /// Cancelled by its owner or an operator before it finished; no policy is stored.
        Cancelled = "cancelled",
    }
}

impl TrainingStatus {
    /// The statuses that still change: a replica claims a training in one of them that
    /// nobody holds.
    pub const CLAIMABLE: [TrainingStatus; 3] = [
        TrainingStatus::Queued,
        TrainingStatus::Running,
        TrainingStatus::Cancelling,
    ];

    /// The statuses the store's `interrupt_trainings` marks interrupted.
    pub const CUT_BY_A_STOP: [TrainingStatus; 2] =
        [TrainingStatus::Queued, TrainingStatus::Running];

    /// Whether it no longer changes.
    pub fn is_final(self) -> bool {
        !TrainingStatus::CLAIMABLE.contains(&self)
    }
}

named_enum! {
    /// How a recorded episode ended.
    EpisodeOutcome {
        /// The defender caught the invader.
        Capture = "capture",
        /// The invader reached the territory.
        Invasion = "invasion",
        /// The step cap was reached.
        Truncated = "truncated",
        /// Left unfinished (reset, close, expiry, server stop).
        Abandoned = "abandoned",
    }
}

impl EpisodeOutcome {
    /// The outcome of a finished game episode (`None` while it goes on).
    pub fn of(kind: crate::game::OutcomeKind) -> Option<EpisodeOutcome> {
        match kind {
            crate::game::OutcomeKind::Ongoing => None,
            crate::game::OutcomeKind::Capture => Some(EpisodeOutcome::Capture),
            crate::game::OutcomeKind::Invasion => Some(EpisodeOutcome::Invasion),
            crate::game::OutcomeKind::Truncated => Some(EpisodeOutcome::Truncated),
        }
    }

    /// The game's outcome, for an episode that was played to its end.
    pub fn played(self) -> Option<crate::game::OutcomeKind> {
        match self {
            EpisodeOutcome::Capture => Some(crate::game::OutcomeKind::Capture),
            EpisodeOutcome::Invasion => Some(crate::game::OutcomeKind::Invasion),
            EpisodeOutcome::Truncated => Some(crate::game::OutcomeKind::Truncated),
            EpisodeOutcome::Abandoned => None,
        }
    }
}

named_enum! {
    /// Who sits in a match seat.
    SeatKind {
        /// A remote agent with the seat's token.
        Remote = "remote",
        /// A server policy.
        Policy = "policy",
    }
}

named_enum! {
    /// What a tournament entrant is.
    EntrantKindName {
        /// Stored policies, one per role.
        Policy = "policy",
        /// A learner trained before play.
        Learner = "learner",
        /// An agent playing over the network.
        Remote = "remote",
    }
}

named_enum! {
    /// What a batch keeps of each finished episode of its matches ([`RecordMode::Summary`]
    /// by default: the outcome of every episode, at a fraction of the cost of its moves).
    #[derive(Default)]
    RecordMode {
        /// Every move: a replay shows the episode move by move.
        Full = "full",
        /// The outcome, the terminal distance, the number of moves and the starts.
        #[default]
        Summary = "summary",
        /// No episode rows; the match's score still counts them.
        None = "none",
    }
}

named_enum! {
    /// What happened to one match of a batch in one reply.
    BatchEntry {
        /// Its action was played.
        Moved = "moved",
        /// A new episode began (the last one had ended, or the batch was reset or just
        /// opened); its action, if any, was ignored.
        Reset = "reset",
        /// The match is no longer open (closed elsewhere, expired): nothing moved.
        Over = "over",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn round_trips<T>(all: &[T])
    where
        T: Copy + fmt::Debug + PartialEq + Serialize + FromStr<Err = String> + fmt::Display,
    {
        for &v in all {
            let json = serde_json::to_value(v).unwrap();
            assert_eq!(json, v.to_string());
            assert_eq!(v.to_string().parse::<T>(), Ok(v));
        }
        assert!("nonsense".parse::<T>().is_err());
    }

    #[test]
    fn every_state_has_one_name_in_json_and_in_the_store() {
        round_trips(MatchStatus::ALL);
        round_trips(TournamentStatus::ALL);
        round_trips(TrainingStatus::ALL);
        round_trips(EpisodeOutcome::ALL);
        round_trips(SeatKind::ALL);
        round_trips(EntrantKindName::ALL);
    }

    #[test]
    fn final_states() {
        let finals: Vec<_> = TournamentStatus::ALL
            .iter()
            .filter(|s| s.is_final())
            .collect();
        assert_eq!(finals.len(), 3);
        assert!(!TrainingStatus::Running.is_final());
        assert!(TrainingStatus::Interrupted.is_final());
        for k in [
            crate::game::OutcomeKind::Capture,
            crate::game::OutcomeKind::Invasion,
            crate::game::OutcomeKind::Truncated,
        ] {
            assert_eq!(EpisodeOutcome::of(k).unwrap().played(), Some(k));
        }
        assert_eq!(EpisodeOutcome::of(crate::game::OutcomeKind::Ongoing), None);
    }
}
