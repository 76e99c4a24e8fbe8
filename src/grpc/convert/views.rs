//! Answers: the use cases' types into prost messages.

use std::collections::BTreeMap;

use crate::app::views::{
    BatchObservations, BatchView, CreatedMatch, EpisodeView, JointActions, MatchView, MoveView,
    Observation, OutcomeView, PairingEvent, PolicyView, PresetView, ReplayView, Score, SeatView,
    SolutionView, StepResult, TournamentView, TrainingView,
};
use crate::app::{
    BatchEntry, EpisodeOutcome, MatchStatus, RecordMode, SeatKind, TournamentStatus, TrainingStatus,
};
use crate::game::{Action, Cell, OutcomeKind, Role};
use crate::learn::{CurvePoint, LearnerSpec};

use super::super::pb;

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

pub(super) fn act(a: Action) -> i32 {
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

fn record_mode(m: RecordMode) -> pb::RecordMode {
    match m {
        RecordMode::Full => pb::RecordMode::Full,
        RecordMode::Summary => pb::RecordMode::Summary,
        RecordMode::None => pb::RecordMode::None,
    }
}

impl From<BatchView> for pb::Batch {
    fn from(b: BatchView) -> Self {
        let actions = |a: &[crate::game::Action]| {
            a.iter()
                .map(|&a| pb::Action::from(a).into())
                .collect::<Vec<i32>>()
        };
        pb::Batch {
            id: b.id,
            role: pb::Role::from(b.role).into(),
            game_name: b.game_name,
            game_json: b.game.to_string(),
            match_ids: b.match_ids,
            opponents: b.opponents,
            record: record_mode(b.record).into(),
            seed: b.seed,
            actions: actions(&b.actions),
            opponent_actions: actions(&b.opponent_actions),
            open_matches: b.open_matches,
            steps: b.steps,
            created_at_ms: b.created_at_ms,
            reproducible: b.reproducible,
        }
    }
}

impl From<BatchObservations> for pb::BatchObservations {
    fn from(o: BatchObservations) -> Self {
        let entry = |e: &BatchEntry| -> i32 {
            match e {
                BatchEntry::Moved => pb::BatchEntry::Moved,
                BatchEntry::Reset => pb::BatchEntry::Reset,
                BatchEntry::Over => pb::BatchEntry::Over,
            }
            .into()
        };
        pb::BatchObservations {
            entry: o.entry.iter().map(entry).collect(),
            state_id: o.state_id,
            episode: o.episode,
            step: o.step,
            reward: o.reward,
            terminated: o.terminated,
            truncated: o.truncated,
            outcome: o
                .outcome
                .iter()
                .map(|k| {
                    k.map_or(pb::OutcomeKind::Unspecified, pb::OutcomeKind::from)
                        .into()
                })
                .collect(),
            distance: o.distance,
            opponent_action: o.opponent_action,
            errors: o
                .errors
                .into_iter()
                .map(|e| pb::BatchMatchError {
                    index: e.index,
                    code: e.code,
                    message: e.message,
                })
                .collect(),
        }
    }
}

// The status words are kept beside `status_enum` for clients older than it.
#[allow(deprecated)]
impl From<TournamentView> for pb::Tournament {
    fn from(v: TournamentView) -> Self {
        let row = |s: crate::tournament::Standing| pb::StandingRow {
            name: s.name,
            episodes: s.episodes,
            mean_distance: s.mean_distance,
            ci95_low: s.ci95.map(|c| c[0]),
            ci95_high: s.ci95.map(|c| c[1]),
            capture_rate: s.capture_rate,
            invasion_rate: s.invasion_rate,
            truncation_rate: s.truncation_rate,
            timeouts: s.timeouts,
            forfeits: s.forfeits,
            rating: s.rating,
            rating_se: s.rating_se,
            exploitability: s.exploitability,
        };
        let names = v.pairwise.entrants.clone();
        pb::Tournament {
            id: v.id,
            status: v.status.name().into(),
            status_enum: tournament_status(v.status),
            failed: v.progress.failed,
            game_name: v.game_name,
            game_json: v.game.to_string(),
            episodes: v.episodes,
            seed: v.seed,
            move_deadline_ms: v.move_deadline_ms,
            grace_ms: v.grace_ms,
            done: v.progress.done,
            total: v.progress.total,
            nash_distance: v.nash_distance,
            entrants: v
                .entrants
                .into_iter()
                .map(|e| pb::EntrantInfo {
                    name: e.name,
                    kind: e.kind.name().into(),
                    defender_policy: e.defender,
                    invader_policy: e.invader,
                    connected: e.connected,
                    defender_exploitability: e.exploitability.defender,
                    invader_exploitability: e.exploitability.invader,
                })
                .collect(),
            defender_standings: v.standings.defender.into_iter().map(row).collect(),
            invader_standings: v.standings.invader.into_iter().map(row).collect(),
            pairwise: v
                .pairwise
                .mean_distance
                .into_iter()
                .zip(names)
                .map(|(cells, defender)| pb::PairwiseRow {
                    defender,
                    mean_distance: cells
                        .into_iter()
                        .map(|value| pb::OptionalDouble { value })
                        .collect(),
                })
                .collect(),
            error: v.error,
            created_at_ms: v.created_at_ms,
            updated_at_ms: v.updated_at_ms,
        }
    }
}

impl From<PairingEvent> for pb::PairingEvent {
    fn from(p: PairingEvent) -> Self {
        let r = p.result.unwrap_or_default();
        pb::PairingEvent {
            tournament_id: p.tournament_id,
            pairing: p.pairing,
            defender: p.defender,
            invader: p.invader,
            match_id: p.match_id,
            episodes: r.episodes,
            mean_distance: r.mean_distance(),
            forfeited_by: r.forfeited_by.map_or(0, role),
            error: r.error,
        }
    }
}
