//! Prost messages to and from the use cases' types. Requests convert with `TryFrom` (or a
//! function returning `Result`) and are refused with an `invalid_argument` that names the
//! field, under the error codes REST uses for the same faults (`invalid_request`,
//! `invalid_spec`, `invalid_learner`); answers convert with `From`, which cannot fail.

use std::collections::BTreeMap;

use crate::app::defaults;
use crate::app::views::{
    CreatedMatch, EpisodeView, JointActions, MatchView, MoveView, Observation, OutcomeView,
    PolicyView, PresetView, ReplayView, Score, SeatView, SolutionView, StepResult, TrainingView,
};
use crate::app::{
    AppError, CreateMatch, EpisodeOutcome, ErrorCode, GameInput, MatchStatus, SeatKind,
    SeatRequest, TournamentStatus, TrainingRequest, TrainingStatus,
};
use crate::game::{Action, Cell, GameSpec, OutcomeKind, Role};
use crate::learn::{CurvePoint, LearnerSpec};

use super::pb;

// ----- requests -----

/// A required message field, or `invalid_request` naming it.
pub(crate) fn required<T>(value: Option<T>, field: &str) -> Result<T, AppError> {
    value.ok_or_else(|| {
        AppError::invalid(ErrorCode::InvalidRequest, format!("`{field}` is required"))
    })
}

impl TryFrom<pb::GameSelector> for GameInput {
    type Error = AppError;
    fn try_from(g: pb::GameSelector) -> Result<Self, AppError> {
        match g.game {
            Some(pb::game_selector::Game::Preset(name)) => Ok(GameInput::Preset(name)),
            Some(pb::game_selector::Game::GameJson(text)) => GameSpec::from_json(&text)
                .map(GameInput::Spec)
                .map_err(|e| {
                    AppError::invalid(ErrorCode::InvalidSpec, format!("`game_json`: {e}"))
                }),
            None => Err(AppError::invalid(
                ErrorCode::InvalidRequest,
                "`game` must name a `preset` or carry a `game_json` spec",
            )),
        }
    }
}

/// The game of a request's `game` field; absent, [`defaults::PRESET`] (as over REST).
pub(crate) fn game(g: Option<pb::GameSelector>) -> Result<GameInput, AppError> {
    match g {
        Some(g) => g.try_into(),
        None => Ok(GameInput::Preset(defaults::PRESET.into())),
    }
}

/// A seat of a `CreateMatchRequest` field.
fn seat(s: Option<pb::Seat>, field: &str) -> Result<SeatRequest, AppError> {
    match required(s, field)?.kind {
        Some(pb::seat::Kind::Remote(_)) => Ok(SeatRequest::Remote),
        Some(pb::seat::Kind::Policy(p)) => Ok(SeatRequest::Policy(p)),
        None => Err(AppError::invalid(
            ErrorCode::InvalidRequest,
            format!("`{field}` must be `remote` or name a `policy`"),
        )),
    }
}

impl TryFrom<pb::CreateMatchRequest> for CreateMatch {
    type Error = AppError;
    fn try_from(r: pb::CreateMatchRequest) -> Result<Self, AppError> {
        Ok(CreateMatch {
            game: game(r.game)?,
            invader: seat(r.invader, "invader")?,
            defender: seat(r.defender, "defender")?,
            seed: r.seed,
            reproducible: r.reproducible,
            move_deadline_ms: r.move_deadline_ms,
            paced: None,
        })
    }
}

/// A learner of a `StartTrainingRequest` field.
pub(crate) fn learner(l: Option<pb::Learner>, field: &str) -> Result<LearnerSpec, AppError> {
    let l = required(l, field)?;
    let algorithm = l.algorithm.parse().map_err(|e| {
        AppError::invalid(
            ErrorCode::InvalidLearner,
            format!("`{field}.algorithm`: {e}"),
        )
    })?;
    let params = if l.params_json.trim().is_empty() {
        Default::default()
    } else {
        serde_json::from_str(&l.params_json).map_err(|e| {
            AppError::invalid(
                ErrorCode::InvalidLearner,
                format!("`{field}.params_json` must be a JSON object: {e}"),
            )
        })?
    };
    Ok(LearnerSpec { algorithm, params })
}

impl TryFrom<pb::StartTrainingRequest> for TrainingRequest {
    type Error = AppError;
    fn try_from(r: pb::StartTrainingRequest) -> Result<Self, AppError> {
        Ok(TrainingRequest {
            game: game(r.game)?,
            defender: learner(r.defender, "defender")?,
            invader: learner(r.invader, "invader")?,
            iterations: r.iterations,
            seed: r.seed,
            eval_every: r.eval_every,
            eval_episodes: r.eval_episodes,
        })
    }
}

/// The action of a request's `action` field (an `Action` enum value).
pub(crate) fn action(value: i32) -> Result<Action, AppError> {
    match pb::Action::try_from(value) {
        Ok(pb::Action::Up) => Ok(Action::Up),
        Ok(pb::Action::Down) => Ok(Action::Down),
        Ok(pb::Action::Left) => Ok(Action::Left),
        Ok(pb::Action::Right) => Ok(Action::Right),
        Ok(pb::Action::Stay) => Ok(Action::Stay),
        Ok(pb::Action::Unspecified) => Err(AppError::invalid(
            ErrorCode::UnknownAction,
            "`action` is ACTION_UNSPECIFIED (0): send ACTION_UP (1), ACTION_DOWN (2), ACTION_LEFT (3), \
             ACTION_RIGHT (4) or ACTION_STAY (5); a client library may send 0 for a name it \
             does not know (the actions are up, down, left, right, stay)",
        )),
        Err(_) => Err(AppError::invalid(
            ErrorCode::UnknownAction,
            format!("`action` {value} is not an Action value (1 to 5)"),
        )),
    }
}

/// The `limit` of a list request: 0 is absent, the list's default.
pub(crate) fn limit(list: defaults::ListLimit, value: u32) -> Result<u32, AppError> {
    list.take((value != 0).then_some(value))
}

// ----- answers -----

impl From<Cell> for pb::Cell {
    fn from(c: Cell) -> Self {
        pb::Cell {
            x: c.x.into(),
            y: c.y.into(),
        }
    }
}

impl From<Role> for pb::Role {
    fn from(r: Role) -> Self {
        match r {
            Role::Invader => pb::Role::Invader,
            Role::Defender => pb::Role::Defender,
        }
    }
}

impl From<Action> for pb::Action {
    fn from(a: Action) -> Self {
        match a {
            Action::Up => pb::Action::Up,
            Action::Down => pb::Action::Down,
            Action::Left => pb::Action::Left,
            Action::Right => pb::Action::Right,
            Action::Stay => pb::Action::Stay,
        }
    }
}

impl From<OutcomeKind> for pb::OutcomeKind {
    fn from(k: OutcomeKind) -> Self {
        match k {
            OutcomeKind::Ongoing => pb::OutcomeKind::Unspecified,
            OutcomeKind::Capture => pb::OutcomeKind::Capture,
            OutcomeKind::Invasion => pb::OutcomeKind::Invasion,
            OutcomeKind::Truncated => pb::OutcomeKind::Truncated,
        }
    }
}

pub(crate) fn role(r: Role) -> i32 {
    pb::Role::from(r).into()
}

fn act(a: Action) -> i32 {
    pb::Action::from(a).into()
}

fn roles(rs: &[Role]) -> Vec<i32> {
    rs.iter().map(|&r| role(r)).collect()
}

impl From<MatchStatus> for pb::MatchStatus {
    fn from(s: MatchStatus) -> Self {
        match s {
            MatchStatus::Open => pb::MatchStatus::Open,
            MatchStatus::Finished => pb::MatchStatus::Finished,
            MatchStatus::Closed => pb::MatchStatus::Closed,
            MatchStatus::Abandoned => pb::MatchStatus::Abandoned,
            MatchStatus::Interrupted => pb::MatchStatus::Interrupted,
            MatchStatus::Forfeited => pb::MatchStatus::Forfeited,
        }
    }
}

/// A match status as the proto enum's value.
pub(crate) fn match_status(s: MatchStatus) -> i32 {
    pb::MatchStatus::from(s).into()
}

impl From<TrainingStatus> for pb::TrainingStatus {
    fn from(s: TrainingStatus) -> Self {
        match s {
            TrainingStatus::Queued => pb::TrainingStatus::Queued,
            TrainingStatus::Running => pb::TrainingStatus::Running,
            TrainingStatus::Finished => pb::TrainingStatus::Finished,
            TrainingStatus::Failed => pb::TrainingStatus::Failed,
            TrainingStatus::Interrupted => pb::TrainingStatus::Interrupted,
            TrainingStatus::Cancelling => pb::TrainingStatus::Cancelling,
            TrainingStatus::Cancelled => pb::TrainingStatus::Cancelled,
        }
    }
}

impl From<TournamentStatus> for pb::TournamentStatus {
    fn from(s: TournamentStatus) -> Self {
        match s {
            TournamentStatus::Pending => pb::TournamentStatus::Pending,
            TournamentStatus::Running => pb::TournamentStatus::Running,
            TournamentStatus::Finished => pb::TournamentStatus::Finished,
            TournamentStatus::Cancelled => pb::TournamentStatus::Cancelled,
            TournamentStatus::Failed => pb::TournamentStatus::Failed,
            TournamentStatus::Cancelling => pb::TournamentStatus::Cancelling,
        }
    }
}

/// A tournament status as the proto enum's value.
pub(crate) fn tournament_status(s: TournamentStatus) -> i32 {
    pb::TournamentStatus::from(s).into()
}

impl From<EpisodeOutcome> for pb::OutcomeKind {
    fn from(o: EpisodeOutcome) -> Self {
        match o {
            EpisodeOutcome::Capture => pb::OutcomeKind::Capture,
            EpisodeOutcome::Invasion => pb::OutcomeKind::Invasion,
            EpisodeOutcome::Truncated => pb::OutcomeKind::Truncated,
            EpisodeOutcome::Abandoned => pb::OutcomeKind::Abandoned,
        }
    }
}

impl From<SeatKind> for pb::seat_info::Kind {
    fn from(k: SeatKind) -> Self {
        match k {
            SeatKind::Remote => pb::seat_info::Kind::Remote,
            SeatKind::Policy => pb::seat_info::Kind::Policy,
        }
    }
}

impl From<PresetView> for pb::Preset {
    fn from(p: PresetView) -> Self {
        pb::Preset {
            name: p.name,
            game_json: p.game.to_string(),
        }
    }
}

fn start_policy(p: Option<BTreeMap<String, f64>>) -> Option<pb::StartPolicy> {
    p.map(|probs| pb::StartPolicy {
        actions: probs
            .into_iter()
            .filter_map(|(name, probability)| {
                let a: Action = name.parse().ok()?;
                Some(pb::ActionProbability {
                    action: act(a),
                    probability,
                })
            })
            .collect(),
    })
}

impl From<SolutionView> for pb::Solution {
    fn from(s: SolutionView) -> Self {
        pb::Solution {
            game_name: s.game_name,
            game_json: s.game.to_string(),
            value: s.value,
            invader_value: s.invader_value,
            defender_policy: start_policy(s.defender_policy),
            invader_policy: start_policy(s.invader_policy),
            states: s.states as u64,
            sweeps: s.sweeps as u64,
            tolerance: s.tolerance,
        }
    }
}

impl From<PolicyView> for pb::Policy {
    fn from(p: PolicyView) -> Self {
        pb::Policy {
            id: p.id,
            name: p.name,
            game: p.game,
            role: role(p.role),
            algorithm: p.algorithm,
            reference: p.reference,
            exploitability: p.exploitability,
            hash: p.hash,
            iterations: p.iterations,
            seed: p.seed,
            params_json: p.parameters.to_string(),
            created_at_ms: p.created_at_ms,
            exploitability_all_starts: p.exploitability_all_starts,
            starts: p.starts,
            reference_version: p.reference_version,
            note: p.note,
        }
    }
}

impl From<LearnerSpec> for pb::Learner {
    fn from(l: LearnerSpec) -> Self {
        pb::Learner {
            algorithm: l.algorithm.name().to_string(),
            params_json: serde_json::Value::Object(l.params).to_string(),
        }
    }
}

impl From<CurvePoint> for pb::CurvePoint {
    fn from(c: CurvePoint) -> Self {
        pb::CurvePoint {
            iteration: c.iteration,
            mean_distance: c.mean_distance,
            capture_rate: c.capture_rate,
            invasion_rate: c.invasion_rate,
            truncation_rate: c.truncation_rate,
            defender_start: c.defender_start,
            invader_start: c.invader_start,
            nash_conv: c.nash_conv,
            nash_conv_all_starts: c.nash_conv_all_starts,
        }
    }
}

impl From<TrainingView> for pb::Training {
    fn from(t: TrainingView) -> Self {
        pb::Training {
            id: t.id,
            status: pb::TrainingStatus::from(t.status).into(),
            game: t.game,
            defender: Some(t.defender.into()),
            invader: Some(t.invader.into()),
            iterations: t.iterations,
            seed: t.seed,
            done: t.done,
            curve: t.curve.into_iter().map(Into::into).collect(),
            defender_policy: t.defender_policy,
            invader_policy: t.invader_policy,
            error: t.error,
            created_at_ms: t.created_at_ms,
            updated_at_ms: t.updated_at_ms,
        }
    }
}

impl From<Observation> for pb::Observation {
    fn from(o: Observation) -> Self {
        pb::Observation {
            role: role(o.role),
            episode: o.episode,
            step: o.step,
            invader: Some(o.invader.into()),
            defender: Some(o.defender.into()),
            territory: Some(o.territory.into()),
            state_id: o.state_id,
            legal_actions: o.legal_actions.into_iter().map(act).collect(),
            done: o.done,
        }
    }
}

impl From<OutcomeView> for pb::Outcome {
    fn from(o: OutcomeView) -> Self {
        pb::Outcome {
            kind: pb::OutcomeKind::from(o.kind).into(),
            distance: o.distance,
        }
    }
}

impl From<JointActions> for pb::JointActions {
    fn from(j: JointActions) -> Self {
        pb::JointActions {
            invader: act(j.invader),
            defender: act(j.defender),
        }
    }
}

impl From<StepResult> for pb::StepResult {
    fn from(s: StepResult) -> Self {
        pb::StepResult {
            observation: Some(s.observation.into()),
            reward: s.reward,
            done: s.done,
            outcome: s.outcome.map(Into::into),
            actions: Some(s.actions.into()),
            timeouts: roles(&s.timeouts),
            match_status: match_status(s.match_status),
        }
    }
}

impl From<CreatedMatch> for pb::CreateMatchResponse {
    fn from(c: CreatedMatch) -> Self {
        pb::CreateMatchResponse {
            id: c.id,
            seats: c
                .seats
                .into_iter()
                .map(|(r, t)| pb::SeatToken {
                    role: role(r),
                    token: t.token,
                })
                .collect(),
            observation: Some(c.observation.into()),
            observations: c.observations.into_values().map(Into::into).collect(),
        }
    }
}

fn seat_info(r: Role, s: SeatView) -> pb::SeatInfo {
    pb::SeatInfo {
        role: role(r),
        kind: pb::seat_info::Kind::from(s.kind).into(),
        policy: s.policy,
        policy_id: s.policy_id,
        timeouts: s.timeouts,
        consecutive_timeouts: s.consecutive_timeouts,
        forfeited: s.forfeited,
    }
}

impl From<Score> for pb::Score {
    fn from(s: Score) -> Self {
        pb::Score {
            episodes: s.episodes,
            captures: s.captures,
            invasions: s.invasions,
            truncations: s.truncations,
            abandoned: s.abandoned,
            total_distance: s.total_distance,
            mean_distance: s.mean_distance,
        }
    }
}

impl From<MatchView> for pb::Match {
    fn from(m: MatchView) -> Self {
        // Invader first, whatever the map's order.
        let mut seats: Vec<(Role, SeatView)> = m.seats.into_iter().collect();
        seats.sort_by_key(|(r, _)| *r != Role::Invader);
        pb::Match {
            id: m.id,
            status: match_status(m.status),
            game_name: m.game_name,
            game_json: m.game.to_string(),
            seats: seats.into_iter().map(|(r, s)| seat_info(r, s)).collect(),
            seed: m.seed,
            move_deadline_ms: m.move_deadline_ms,
            episode: m.episode,
            step: m.step,
            invader: Some(m.invader.into()),
            defender: Some(m.defender.into()),
            done: m.done,
            score: Some(m.score.into()),
            forfeited_by: m.forfeited_by.map(role),
            created_at_ms: m.created_at_ms,
            updated_at_ms: m.updated_at_ms,
            reproducible: m.reproducible,
            draw_secret: m.draw_secret,
        }
    }
}

impl From<MoveView> for pb::Move {
    fn from(m: MoveView) -> Self {
        pb::Move {
            invader: act(m.invader),
            defender: act(m.defender),
            timeouts: roles(&m.timeouts),
        }
    }
}

impl From<EpisodeView> for pb::Episode {
    fn from(e: EpisodeView) -> Self {
        pb::Episode {
            number: e.number,
            invader_start: Some(e.invader_start.into()),
            defender_start: Some(e.defender_start.into()),
            moves: e.moves.into_iter().map(Into::into).collect(),
            outcome: e.outcome.map_or(0, |o| pb::OutcomeKind::from(o).into()),
            distance: e.distance,
        }
    }
}

impl From<ReplayView> for pb::ReplayResponse {
    fn from(r: ReplayView) -> Self {
        pb::ReplayResponse {
            id: r.id,
            game_json: r.game.to_string(),
            episodes: r.episodes.into_iter().map(Into::into).collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::app::ErrorKind;

    fn selector(game: pb::game_selector::Game) -> pb::GameSelector {
        pb::GameSelector { game: Some(game) }
    }

    #[test]
    fn a_bad_game_json_names_the_field() {
        let e = GameInput::try_from(selector(pb::game_selector::Game::GameJson(
            r#"{"width":0,"height":3,"territory":[1,1],"invader_start":[0,0],"defender_start":[2,2]}"#
                .into(),
        )))
        .unwrap_err();
        assert_eq!(
            (e.kind, e.code),
            (ErrorKind::InvalidArgument, ErrorCode::InvalidSpec)
        );
        assert!(e.message.contains("width"), "{}", e.message);
        let e = GameInput::try_from(pb::GameSelector { game: None }).unwrap_err();
        assert_eq!(e.code, ErrorCode::InvalidRequest);
    }

    #[test]
    fn actions_round_trip_and_unknown_values_are_refused() {
        for a in Action::ALL {
            assert_eq!(action(act(a)), Ok(a));
        }
        assert_eq!(action(0).unwrap_err().code, ErrorCode::UnknownAction);
        assert_eq!(action(99).unwrap_err().code, ErrorCode::UnknownAction);
    }

    #[test]
    fn every_state_has_its_own_enum_value() {
        let distinct = |values: Vec<i32>| {
            let mut sorted = values.clone();
            sorted.sort_unstable();
            sorted.dedup();
            assert_eq!(sorted.len(), values.len(), "{values:?}");
            assert!(!values.contains(&0), "{values:?}");
        };
        distinct(MatchStatus::ALL.iter().map(|&s| match_status(s)).collect());
        distinct(
            TrainingStatus::ALL
                .iter()
                .map(|&s| pb::TrainingStatus::from(s) as i32)
                .collect(),
        );
        distinct(
            TournamentStatus::ALL
                .iter()
                .map(|&s| tournament_status(s))
                .collect(),
        );
        distinct(
            EpisodeOutcome::ALL
                .iter()
                .map(|&o| pb::OutcomeKind::from(o) as i32)
                .collect(),
        );
        for k in [
            OutcomeKind::Capture,
            OutcomeKind::Invasion,
            OutcomeKind::Truncated,
        ] {
            let episode = EpisodeOutcome::of(k).unwrap();
            assert_eq!(pb::OutcomeKind::from(episode), pb::OutcomeKind::from(k));
        }
    }

    #[test]
    fn learner_params_must_be_an_object() {
        let l = |p: &str| {
            learner(
                Some(pb::Learner {
                    algorithm: "minimax-q".into(),
                    params_json: p.into(),
                }),
                "defender",
            )
        };
        assert!(l("").unwrap().params.is_empty());
        assert_eq!(l(r#"{"alpha":0.5}"#).unwrap().params["alpha"], 0.5);
        let e = l("[1]").unwrap_err();
        assert!(e.message.contains("defender.params_json"), "{}", e.message);
        let e = learner(
            Some(pb::Learner {
                algorithm: "nope".into(),
                params_json: String::new(),
            }),
            "invader",
        )
        .unwrap_err();
        assert!(e.message.contains("invader.algorithm"), "{}", e.message);
    }
}
