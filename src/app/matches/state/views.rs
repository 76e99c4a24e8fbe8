//! What a match shows: its view, its watchers' view with the trail, its stored record and
//! the step result each seat reads. Reads of the state only; the rules are in [`super`].

use std::collections::BTreeMap;

use super::{MatchState, Moved, ROLES, Resolved, SeatKind, slot, timed_out};
use crate::app::error::{AppError, ErrorCode};
use crate::app::views::{
    JointActions, LiveMatchView, MatchView, MoveView, Observation, OutcomeView, SeatView,
    StepResult, TrailPoint,
};
use crate::game::{Role, StateId};
use crate::states::SeatKind as SeatKindName;
use crate::store::MatchRecord;

impl MatchState {
    /// The result of move `target` for `role`, from the recent moves.
    pub fn result_of(&self, target: u64, role: Role) -> Result<StepResult, AppError> {
        match self.recent.iter().find(|r| r.seq == target) {
            Some(r) => Ok(self.step_result(r, role)),
            None if !self.status.is_open() => Err(AppError::precondition(
                ErrorCode::MatchOver,
                format!("the match is {}", self.status),
            )),
            None => Err(AppError::internal(
                "resolved move fell out of the recent window",
            )),
        }
    }

    /// The match as anyone may see it.
    pub fn view(&self, unix_ms: i64) -> MatchView {
        let seats = ROLES
            .iter()
            .map(|&r| {
                let s = &self.seats[slot(r)];
                let (kind, policy, policy_id) = match &s.kind {
                    SeatKind::Remote { .. } => (SeatKindName::Remote, None, None),
                    SeatKind::Policy(p) => (
                        SeatKindName::Policy,
                        Some(p.view.name.clone()),
                        Some(p.view.id.clone()),
                    ),
                };
                let view = SeatView {
                    kind,
                    policy,
                    policy_id,
                    timeouts: s.timeouts,
                    consecutive_timeouts: s.consecutive,
                    forfeited: self.forfeited_by == Some(r),
                };
                (r, view)
            })
            .collect::<BTreeMap<_, _>>();
        let (invader, defender) = self.game.position(self.state);
        MatchView {
            id: self.id.clone(),
            status: self.status,
            game_name: self.game_name.clone(),
            game: self.game.spec().to_json(),
            seats,
            seed: self.seed,
            reproducible: self.draws.reproducible(),
            draw_secret: self.shown_secret(),
            move_deadline_ms: self.deadline.as_millis() as u64,
            episode: self.episode,
            step: self.step,
            invader,
            defender,
            done: self.done,
            score: self.score.clone(),
            forfeited_by: self.forfeited_by,
            created_at_ms: self.created_at_ms,
            updated_at_ms: unix_ms,
        }
    }

    /// The match as a watcher sees it after a move.
    pub fn live_view(&self, unix_ms: i64) -> LiveMatchView {
        let spec = self.game.spec();
        let mut state = self.start;
        let point = |s: StateId| {
            let (invader, defender) = self.game.position(s);
            TrailPoint { invader, defender }
        };
        let mut trail = Vec::with_capacity(self.moves.len() + 1);
        trail.push(point(state));
        for (k, m) in self.moves.iter().enumerate() {
            state = self
                .game
                .step_capped(state, m.a[0] as usize, m.a[1] as usize, k as u32 + 1)
                .state;
            trail.push(point(state));
        }
        let last_move = self.moves.last().map(|m| MoveView {
            invader: spec.actions(Role::Invader)[m.a[0] as usize],
            defender: spec.actions(Role::Defender)[m.a[1] as usize],
            timeouts: timed_out(m.t),
        });
        LiveMatchView {
            info: self.view(unix_ms),
            trail,
            last_move,
        }
    }

    /// The match's record for the store.
    pub fn record(&self, unix_ms: i64) -> MatchRecord {
        let view = self.view(unix_ms);
        MatchRecord {
            id: self.id.clone(),
            status: self.status.name().into(),
            spec: serde_json::json!({
                "game": view.game, "seed": self.seed, "move_deadline_ms": view.move_deadline_ms,
                "draw_secret": self.stored_secret(), "reproducible": view.reproducible,
            })
            .to_string(),
            summary: serde_json::to_string(&view).expect("a view serialises"),
            created_at_ms: self.created_at_ms,
            updated_at_ms: view.updated_at_ms,
            // The registry's writer names the replica that holds the match.
            owner: None,
        }
    }

    fn step_result(&self, r: &Resolved, role: Role) -> StepResult {
        let (invader, defender) = self.game.position(r.state);
        let done = r.kind.is_done();
        let reward = r.reward(role);
        StepResult {
            observation: Observation {
                role,
                episode: r.episode,
                step: r.step,
                invader,
                defender,
                territory: self.game.spec().territory(),
                state_id: r.state,
                legal_actions: self.game.legal_actions(role).to_vec(),
                done,
            },
            reward,
            done,
            outcome: done.then_some(OutcomeView {
                kind: r.kind,
                distance: r.distance,
            }),
            actions: JointActions {
                invader: self.game.action(Role::Invader, r.actions[0]),
                defender: self.game.action(Role::Defender, r.actions[1]),
            },
            timeouts: timed_out(r.timeouts),
            match_status: r.status,
        }
    }

    /// The step result of a resolved move for `role`.
    pub fn result_for(&self, moved: &Moved, role: Role) -> StepResult {
        self.step_result(&moved.resolved, role)
    }
}
