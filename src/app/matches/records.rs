//! How matches and episodes are stored: the records the store keeps, the compact form of
//! an episode's moves, and the replay views read back from them.

use serde::Deserialize;

use super::state::{ROLES, slot, timed_out};
use crate::app::error::AppError;
use crate::app::views::{EpisodeView, MatchView, MoveView, Score, SeatView};
use crate::app::{StoredPolicy, game_name};
use crate::game::{Cell, Game, GameSpec, Role};
use crate::states::{EpisodeOutcome, MatchStatus, SeatKind};
use crate::store::{EpisodeRecord, MatchRecord};

/// One joint move as recorded.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct MoveRec {
    /// Action indices, invader then defender.
    pub a: [u8; 2],
    /// Which seats timed out.
    pub t: [bool; 2],
}

/// An episode's record: `outcome` is `None` for an episode still being played (only a
/// replay shows those; they are never stored).
pub(super) fn episode_record(
    match_id: &str,
    number: u32,
    outcome: Option<EpisodeOutcome>,
    distance: u32,
    starts: [Cell; 2],
    moves: &[MoveRec],
    unix_ms: i64,
) -> EpisodeRecord {
    let body = serde_json::json!({
        "invader_start": starts[0], "defender_start": starts[1],
        "moves": compact_moves::encode(moves),
    });
    EpisodeRecord {
        match_id: match_id.into(),
        number,
        outcome: outcome.map_or("", EpisodeOutcome::name).into(),
        distance,
        steps: moves.len() as u32,
        moves: body.to_string(),
        created_at_ms: unix_ms,
    }
}

#[derive(Deserialize)]
struct StoredMoves {
    invader_start: Cell,
    defender_start: Cell,
    #[serde(deserialize_with = "compact_moves::deserialize")]
    moves: Vec<MoveRec>,
}

/// Stored moves as one string, two characters a move (invader, defender): the action
/// index as a digit, or as a letter (`a` = 0, ...) when that seat timed out. A 6x6 episode
/// takes a few bytes instead of a JSON array of objects.
mod compact_moves {
    use super::MoveRec;
    use serde::{Deserialize, Deserializer};

    pub fn encode(moves: &[MoveRec]) -> String {
        let mut out = String::with_capacity(moves.len() * 2);
        for m in moves {
            for k in 0..2 {
                let base = if m.t[k] { b'a' } else { b'0' };
                out.push((base + m.a[k]) as char);
            }
        }
        out
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<MoveRec>, D::Error> {
        let text = String::deserialize(d)?;
        let bytes = text.as_bytes();
        if bytes.len() % 2 != 0 {
            return Err(serde::de::Error::custom("moves must come in pairs"));
        }
        let one = |b: u8| match b {
            b'0'..=b'9' => Ok((b - b'0', false)),
            b'a'..=b'j' => Ok((b - b'a', true)),
            _ => Err(serde::de::Error::custom(format!(
                "bad move character {:?}",
                b as char
            ))),
        };
        bytes
            .chunks(2)
            .map(|p| {
                let (i, ti) = one(p[0])?;
                let (d, td) = one(p[1])?;
                Ok(MoveRec {
                    a: [i, d],
                    t: [ti, td],
                })
            })
            .collect()
    }
}

/// An episode record as a replay shows it.
pub(super) fn episode_view(spec: &GameSpec, r: &EpisodeRecord) -> Result<EpisodeView, AppError> {
    let m: StoredMoves = serde_json::from_str(&r.moves)
        .map_err(|e| AppError::internal(format!("stored episode unreadable: {e}")))?;
    let act = |role: Role, k: u8| {
        spec.actions(role)
            .get(k as usize)
            .copied()
            .ok_or_else(|| AppError::internal("stored action out of range"))
    };
    let moves = m
        .moves
        .iter()
        .map(|mv| {
            Ok(MoveView {
                invader: act(Role::Invader, mv.a[0])?,
                defender: act(Role::Defender, mv.a[1])?,
                timeouts: timed_out(mv.t),
            })
        })
        .collect::<Result<Vec<_>, AppError>>()?;
    let outcome = match r.outcome.as_str() {
        "" => None,
        word => Some(
            word.parse::<EpisodeOutcome>()
                .map_err(|e| AppError::internal(format!("stored episode: {e}")))?,
        ),
    };
    Ok(EpisodeView {
        number: r.number,
        invader_start: m.invader_start,
        defender_start: m.defender_start,
        moves,
        outcome,
        distance: outcome.map(|_| r.distance),
    })
}

/// A stored match's view (its status column wins: it is updated on its own, e.g.
/// `interrupted` after a crash).
pub(super) fn stored_view(rec: &MatchRecord) -> Result<MatchView, AppError> {
    let mut view: MatchView = serde_json::from_str(&rec.summary)
        .map_err(|e| AppError::internal(format!("stored match {} unreadable: {e}", rec.id)))?;
    view.status = rec
        .status
        .parse::<MatchStatus>()
        .map_err(|e| AppError::internal(format!("stored match {}: {e}", rec.id)))?;
    // A match that ended without a final summary (interrupted by a crash) shows its key too.
    if !view.status.is_open() && view.draw_secret.is_none() {
        let spec: serde_json::Value = serde_json::from_str(&rec.spec)
            .map_err(|e| AppError::internal(format!("stored match {} unreadable: {e}", rec.id)))?;
        view.draw_secret = spec["draw_secret"].as_str().map(String::from);
    }
    Ok(view)
}

/// The records of a match played in process between two server policies (a tournament
/// pairing): the match, finished, and its episodes, in the form live matches store them.
pub(crate) fn played_match_records(
    id: &str,
    game: &Game,
    seed: u64,
    seats: [&StoredPolicy; 2],
    result: &crate::tournament::PairingResult,
    logs: &[crate::tournament::EpisodeLog],
    unix_ms: i64,
) -> (MatchRecord, Vec<EpisodeRecord>) {
    let spec = game.spec();
    let seat_views = ROLES
        .iter()
        .map(|&r| {
            let p = seats[slot(r)];
            let view = SeatView {
                kind: SeatKind::Policy,
                policy: Some(p.view.name.clone()),
                policy_id: Some(p.view.id.clone()),
                timeouts: 0,
                consecutive_timeouts: 0,
                forfeited: false,
            };
            (r, view)
        })
        .collect();
    let total_distance: u64 = result
        .distances
        .iter()
        .enumerate()
        .map(|(d, n)| d as u64 * n)
        .sum();
    let (invader, defender) = logs
        .last()
        .map(|l| game.position(l.start))
        .unwrap_or_else(|| game.position(game.start_states()[0]));
    let view = MatchView {
        id: id.into(),
        status: MatchStatus::Finished,
        game_name: game_name(spec),
        game: spec.to_json(),
        seats: seat_views,
        seed,
        // Two server policies, played in one go from the pairing's seed: nobody plays
        // against these draws, so the seed reproduces the whole match.
        reproducible: true,
        draw_secret: None,
        move_deadline_ms: 0,
        episode: result.episodes,
        step: 0,
        invader,
        defender,
        done: true,
        score: Score {
            episodes: result.episodes,
            captures: result.captures,
            invasions: result.invasions,
            truncations: result.truncations,
            abandoned: 0,
            total_distance,
            mean_distance: result.mean_distance(),
        },
        forfeited_by: None,
        created_at_ms: unix_ms,
        updated_at_ms: unix_ms,
    };
    let record = MatchRecord {
        id: id.into(),
        status: MatchStatus::Finished.name().into(),
        spec: serde_json::json!({ "game": view.game, "seed": seed, "move_deadline_ms": 0 })
            .to_string(),
        summary: serde_json::to_string(&view).expect("a view serialises"),
        created_at_ms: unix_ms,
        updated_at_ms: unix_ms,
        // Played to its end in one go: nobody holds it.
        owner: None,
    };
    let episodes = logs
        .iter()
        .enumerate()
        .map(|(k, l)| {
            let (i, d) = game.position(l.start);
            let moves: Vec<MoveRec> = l
                .moves
                .iter()
                .map(|m| MoveRec {
                    a: *m,
                    t: [false, false],
                })
                .collect();
            episode_record(
                id,
                k as u32 + 1,
                EpisodeOutcome::of(l.kind),
                l.distance,
                [i, d],
                &moves,
                unix_ms,
            )
        })
        .collect();
    (record, episodes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moves_round_trip_through_their_compact_form() {
        let moves = vec![
            MoveRec {
                a: [0, 4],
                t: [false, true],
            },
            MoveRec {
                a: [3, 1],
                t: [true, false],
            },
        ];
        let text = compact_moves::encode(&moves);
        assert_eq!(text, "0ed1");
        let json =
            serde_json::json!({"invader_start": [0, 0], "defender_start": [1, 1], "moves": text});
        let back: StoredMoves = serde_json::from_value(json).unwrap();
        assert_eq!(back.moves, moves);
        for bad in ["0", "0z", "!!"] {
            let json = serde_json::json!({"invader_start": [0, 0], "defender_start": [1, 1], "moves": bad});
            assert!(
                serde_json::from_value::<StoredMoves>(json).is_err(),
                "{bad}"
            );
        }
    }
}
