//! A tournament as it is stored and shown: the stored request, what preparation produced,
//! the stored pairings, and the view built from them (the same for a live tournament and a
//! stored one).

use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::schedule::Presence;
use crate::app::error::AppError;
use crate::app::views::{EntrantView, PerRole, Progress, TournamentView};
use crate::learn::LearnerSpec;
use crate::states::{EntrantKindName, TournamentStatus};
use crate::store::{PairingRecord, TournamentRecord};
use crate::tournament::{EntrantInfo, Pairing, PairingResult, round_robin, standings};

/// Who an entrant is.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum EntrantKind {
    /// A stored policy for each role (names or ids; a bare label such as `nash` means the
    /// preset's reference policy `{preset}/{role}/nash`).
    Policies {
        /// The defender's policy.
        defender: String,
        /// The invader's policy.
        invader: String,
    },
    /// A learner trained in both roles before play: in self-play, or each role against a
    /// fixed opponent policy of the other role.
    Learner {
        /// Algorithm and parameters.
        learner: LearnerSpec,
        /// Training iterations (per role when it trains against an opponent).
        iterations: u64,
        /// Opponent policies (names, ids or labels); `None`: self-play.
        opponent: Option<PerRole<String>>,
    },
    /// An agent that plays over the network with a token.
    Remote,
}

impl EntrantKind {
    /// A learner entrant; `iterations` absent: [`ENTRANT_ITERATIONS`](crate::app::defaults::ENTRANT_ITERATIONS).
    pub fn learner(
        learner: LearnerSpec,
        iterations: Option<u64>,
        opponent: Option<PerRole<String>>,
    ) -> EntrantKind {
        EntrantKind::Learner {
            learner,
            iterations: iterations.unwrap_or(crate::app::defaults::ENTRANT_ITERATIONS),
            opponent,
        }
    }

    /// Its kind's name.
    pub fn name(&self) -> EntrantKindName {
        match self {
            EntrantKind::Policies { .. } => EntrantKindName::Policy,
            EntrantKind::Learner { .. } => EntrantKindName::Learner,
            EntrantKind::Remote => EntrantKindName::Remote,
        }
    }
}

/// An entrant as stored.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(super) struct StoredEntrant {
    pub name: String,
    #[serde(flatten)]
    pub kind: EntrantKind,
    /// Hex SHA-256 of a remote entrant's token (the token itself is never stored).
    pub token_hash: Option<String>,
}

/// The stored form of a tournament's request.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(super) struct Spec {
    pub game: serde_json::Value,
    pub game_name: String,
    pub episodes: u32,
    pub seed: u64,
    pub move_deadline_ms: u64,
    pub grace_ms: u64,
    pub entrants: Vec<StoredEntrant>,
    /// The hex SHA-256 of the owner token its creation returned (absent in tournaments
    /// stored before owner tokens: only the operator cancels those).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub owner_token_hash: Option<String>,
}

impl Spec {
    /// Which entrants are remote.
    pub fn remote(&self) -> Vec<bool> {
        self.entrants
            .iter()
            .map(|e| e.token_hash.is_some())
            .collect()
    }

    /// Pairings in the whole schedule.
    pub fn pairings(&self) -> usize {
        let n = self.entrants.len();
        n * n.saturating_sub(1)
    }
}

/// What preparation produced (stored, so a resumed tournament does not redo it).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(super) struct Prepared {
    /// Policy ids per server-side entrant.
    pub policies: Vec<Option<PerRole<String>>>,
    pub exploitability: Vec<PerRole<Option<f64>>>,
    pub nash_distance: f64,
}

/// What a view is built from.
pub(super) struct ViewParts<'a> {
    pub id: &'a str,
    pub spec: &'a Spec,
    pub created_at_ms: i64,
    pub status: TournamentStatus,
    pub prepared: Option<&'a Prepared>,
    pub results: &'a [(Pairing, PairingResult)],
    pub error: Option<&'a str>,
    pub updated_at_ms: i64,
    /// Live presence (a stored tournament shows remote entrants as disconnected).
    pub presence: Option<(&'a Presence, Instant)>,
}

/// The view of a tournament: standings recomputed from its results.
pub(super) fn build_view(v: ViewParts<'_>) -> TournamentView {
    let spec = v.spec;
    let infos: Vec<EntrantInfo> = spec
        .entrants
        .iter()
        .enumerate()
        .map(|(k, e)| {
            let ex = v.prepared.map(|p| p.exploitability[k]).unwrap_or_default();
            EntrantInfo {
                name: e.name.clone(),
                exploitability: [ex.defender, ex.invader],
            }
        })
        .collect();
    let threshold = v.prepared.map(|p| p.nash_distance);
    let table = standings(&infos, v.results, threshold.unwrap_or(0.0));
    let entrants = spec
        .entrants
        .iter()
        .enumerate()
        .map(|(k, e)| {
            let ids = v.prepared.and_then(|p| p.policies[k].clone());
            let connected = match v.presence {
                Some((presence, now)) => presence.connected(k, now),
                None => e.token_hash.as_ref().map(|_| false),
            };
            EntrantView {
                name: e.name.clone(),
                kind: e.kind.name(),
                defender: ids.as_ref().map(|p| p.defender.clone()),
                invader: ids.as_ref().map(|p| p.invader.clone()),
                learner: match &e.kind {
                    EntrantKind::Learner { learner, .. } => Some(learner.clone()),
                    _ => None,
                },
                connected,
                exploitability: PerRole {
                    defender: infos[k].exploitability[0],
                    invader: infos[k].exploitability[1],
                },
            }
        })
        .collect();
    TournamentView {
        id: v.id.into(),
        status: v.status,
        game_name: spec.game_name.clone(),
        game: spec.game.clone(),
        episodes: spec.episodes,
        seed: spec.seed,
        move_deadline_ms: spec.move_deadline_ms,
        grace_ms: spec.grace_ms,
        progress: Progress {
            done: v.results.len() as u32,
            total: spec.pairings() as u32,
            failed: v.results.iter().filter(|(_, r)| r.error.is_some()).count() as u32,
        },
        nash_distance: threshold,
        entrants,
        standings: PerRole {
            defender: table.defender,
            invader: table.invader,
        },
        pairwise: table.pairwise,
        error: v.error.map(str::to_string),
        created_at_ms: v.created_at_ms,
        updated_at_ms: v.updated_at_ms,
    }
}

/// A stored tournament, read back.
pub(super) struct Stored {
    pub spec: Spec,
    pub status: TournamentStatus,
    pub prepared: Option<Prepared>,
    pub results: Vec<(Pairing, PairingResult)>,
}

impl Stored {
    /// Reads a tournament's record and its stored pairings.
    pub fn read(rec: &TournamentRecord, pairings: &[PairingRecord]) -> Result<Stored, AppError> {
        let unreadable =
            |e: String| AppError::internal(format!("stored tournament {} unreadable: {e}", rec.id));
        let spec: Spec = serde_json::from_str(&rec.spec).map_err(|e| unreadable(e.to_string()))?;
        let status = rec.status.parse().map_err(unreadable)?;
        let prepared: Option<Prepared> = rec
            .state
            .as_deref()
            .map(serde_json::from_str)
            .transpose()
            .map_err(|e| unreadable(e.to_string()))?;
        let results = read_pairings(&rec.id, &spec, pairings)?;
        Ok(Stored {
            spec,
            status,
            prepared,
            results,
        })
    }

    /// Its view.
    pub fn view(&self, rec: &TournamentRecord) -> TournamentView {
        build_view(ViewParts {
            id: &rec.id,
            spec: &self.spec,
            created_at_ms: rec.created_at_ms,
            status: self.status,
            prepared: self.prepared.as_ref(),
            results: &self.results,
            error: rec.error.as_deref(),
            updated_at_ms: rec.updated_at_ms,
            presence: None,
        })
    }
}

/// Stored pairings of tournament `id` (of `spec`) as its schedule's pairings and results.
pub(super) fn read_pairings(
    id: &str,
    spec: &Spec,
    pairings: &[PairingRecord],
) -> Result<Vec<(Pairing, PairingResult)>, AppError> {
    let unreadable =
        |e: String| AppError::internal(format!("stored tournament {id} unreadable: {e}"));
    let schedule = round_robin(spec.entrants.len());
    pairings
        .iter()
        .map(|p| {
            let pairing = schedule.get(p.number as usize).copied().ok_or_else(|| {
                unreadable(format!("pairing {} is not in its schedule", p.number))
            })?;
            let r: PairingResult = serde_json::from_str(&p.result)
                .map_err(|e| unreadable(format!("pairing {}: {e}", p.number)))?;
            Ok((pairing, r))
        })
        .collect()
}
