//! `territory.v1.Tournaments`: create, get, list, cancel, `WatchTournament`, and
//! `Compete`, the remote entrant's stream.
//!
//! `Compete` is an adapter over the same use cases as REST: it waits for the entrant's next
//! match ([`crate::app::EntrantSession::next`], as the REST long-poll does), then plays it
//! for the agent with [`App::observe`] and [`App::step`], sending a turn for every move
//! and the agent's answers back as steps. A move the pacer played at the deadline (the
//! agent was late) shows as a new turn for the next position.

use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Code, Request, Response, Status, Streaming};

use crate::app::views::{Assignment, PairingEvent, TournamentView};
use crate::app::{
    App, AppError, EntrantKind, ErrorKind, FINAL_STATUSES, MAX_POLL_WAIT, TournamentEvent,
    TournamentRequest,
};
use crate::learn::LearnerSpec;

use super::convert::{action, game, learner, match_status, role};
use super::error::{admin_token, record, reply, shutting_down, status};
use super::pb::{self, compete_request, compete_response, tournaments_server::Tournaments};
use super::{Stopping, detached};

const WATCH: &str = "/territory.v1.Tournaments/WatchTournament";
const COMPETE: &str = "/territory.v1.Tournaments/Compete";

type CompeteTx = mpsc::Sender<Result<pb::CompeteResponse, Status>>;

/// The Tournaments service over the use cases.
pub(crate) struct TournamentsService {
    app: App,
    stopping: Stopping,
}

impl TournamentsService {
    pub(crate) fn new(app: App, stopping: Stopping) -> Self {
        TournamentsService { app, stopping }
    }
}

impl TryFrom<pb::CreateTournamentRequest> for TournamentRequest {
    type Error = AppError;
    fn try_from(r: pb::CreateTournamentRequest) -> Result<Self, AppError> {
        let entrants = r
            .entrants
            .into_iter()
            .map(|e| {
                let bad = |m: &str| {
                    AppError::invalid("invalid_entrant", format!("entrant {:?}: {m}", e.name))
                };
                let kind = match e.kind {
                    Some(pb::tournament_entrant::Kind::Policy(p)) => EntrantKind::Policies {
                        defender: p.clone(),
                        invader: p,
                    },
                    Some(pb::tournament_entrant::Kind::Policies(p)) => EntrantKind::Policies {
                        defender: p.defender,
                        invader: p.invader,
                    },
                    Some(pb::tournament_entrant::Kind::Learner(l)) => {
                        let learner: LearnerSpec =
                            learner(l.learner, &format!("entrants.{}.learner", e.name))?;
                        EntrantKind::Learner {
                            learner,
                            iterations: if l.iterations == 0 {
                                200_000
                            } else {
                                l.iterations
                            },
                            opponent: l.opponent.map(|o| crate::app::views::PerRole {
                                defender: o.defender,
                                invader: o.invader,
                            }),
                        }
                    }
                    Some(pb::tournament_entrant::Kind::Remote(_)) => EntrantKind::Remote,
                    None => return Err(bad("give one of policy, policies, learner, remote")),
                };
                Ok((e.name, kind))
            })
            .collect::<Result<Vec<_>, AppError>>()?;
        Ok(TournamentRequest {
            game: game(r.game)?,
            episodes: if r.episodes == 0 { 100 } else { r.episodes },
            seed: r.seed,
            move_deadline_ms: r.move_deadline_ms,
            grace_ms: r.grace_ms,
            entrants,
        })
    }
}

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
            status: v.status,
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
                    kind: e.kind,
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
        }
    }
}

#[tonic::async_trait]
impl Tournaments for TournamentsService {
    async fn create_tournament(
        &self,
        request: Request<pb::CreateTournamentRequest>,
    ) -> Result<Response<pb::CreateTournamentResponse>, Status> {
        let result = async {
            let admin = admin_token(request.metadata())?;
            let req = TournamentRequest::try_from(request.into_inner())?;
            let app = self.app.clone();
            let created =
                detached(async move { app.create_tournament(req, admin.as_deref()).await }).await?;
            Ok::<_, AppError>(pb::CreateTournamentResponse {
                id: created.id,
                status: created.status,
                entrants: created
                    .entrants
                    .into_iter()
                    .map(|e| pb::CreatedEntrant {
                        name: e.name,
                        kind: e.kind,
                        token: e.token,
                    })
                    .collect(),
            })
        }
        .await;
        reply(
            &self.app,
            "/territory.v1.Tournaments/CreateTournament",
            result,
        )
    }

    async fn get_tournament(
        &self,
        request: Request<pb::GetTournamentRequest>,
    ) -> Result<Response<pb::GetTournamentResponse>, Status> {
        let result = self
            .app
            .get_tournament(&request.into_inner().id)
            .await
            .map(|v| pb::GetTournamentResponse {
                tournament: Some(v.into()),
            });
        reply(&self.app, "/territory.v1.Tournaments/GetTournament", result)
    }

    async fn list_tournaments(
        &self,
        request: Request<pb::ListTournamentsRequest>,
    ) -> Result<Response<pb::ListTournamentsResponse>, Status> {
        let limit = request.into_inner().limit;
        let result = async {
            let limit = match limit {
                0 => 50,
                n @ 1..=500 => n,
                n => {
                    return Err(AppError::invalid(
                        "invalid_request",
                        format!("limit must be between 1 and 500, got {n}"),
                    ));
                }
            };
            let list = self.app.list_tournaments(limit).await?;
            Ok(pb::ListTournamentsResponse {
                tournaments: list.into_iter().map(Into::into).collect(),
            })
        }
        .await;
        reply(
            &self.app,
            "/territory.v1.Tournaments/ListTournaments",
            result,
        )
    }

    async fn cancel_tournament(
        &self,
        request: Request<pb::CancelTournamentRequest>,
    ) -> Result<Response<pb::CancelTournamentResponse>, Status> {
        let result = async {
            let admin = admin_token(request.metadata())?;
            let id = request.into_inner().id;
            let app = self.app.clone();
            let v =
                detached(async move { app.cancel_tournament(&id, admin.as_deref()).await }).await?;
            Ok::<_, AppError>(pb::CancelTournamentResponse {
                tournament: Some(v.into()),
            })
        }
        .await;
        reply(
            &self.app,
            "/territory.v1.Tournaments/CancelTournament",
            result,
        )
    }

    type WatchTournamentStream = ReceiverStream<Result<pb::WatchTournamentResponse, Status>>;

    async fn watch_tournament(
        &self,
        request: Request<pb::WatchTournamentRequest>,
    ) -> Result<Response<Self::WatchTournamentStream>, Status> {
        let mut follower = match self.app.follow_tournament(&request.into_inner().id).await {
            Ok(f) => f,
            Err(e) => {
                let s = status(&e);
                record(&self.app, WATCH, s.code());
                return Err(s);
            }
        };
        let (tx, rx) = mpsc::channel(64);
        let (app, mut stopping) = (self.app.clone(), self.stopping.clone());
        tokio::spawn(async move {
            let code = loop {
                let event = tokio::select! {
                    e = follower.next() => e,
                    _ = tx.closed() => break Code::Cancelled,
                    _ = stopping.wait() => {
                        let _ = tx.send(Err(status(&shutting_down()))).await;
                        break Code::Unavailable;
                    }
                };
                let Some(event) = event else { break Code::Ok };
                let event = match event {
                    TournamentEvent::Updated(v) => {
                        pb::watch_tournament_response::Event::Tournament((*v).into())
                    }
                    TournamentEvent::MatchStarted(p) => {
                        pb::watch_tournament_response::Event::MatchStarted(p.into())
                    }
                    TournamentEvent::MatchFinished(p) => {
                        pb::watch_tournament_response::Event::MatchFinished(p.into())
                    }
                };
                let message = pb::WatchTournamentResponse { event: Some(event) };
                if tx.send(Ok(message)).await.is_err() {
                    break Code::Cancelled;
                }
            };
            record(&app, WATCH, code);
        });
        Ok(Response::new(ReceiverStream::new(rx)))
    }

    type CompeteStream = ReceiverStream<Result<pb::CompeteResponse, Status>>;

    async fn compete(
        &self,
        request: Request<Streaming<pb::CompeteRequest>>,
    ) -> Result<Response<Self::CompeteStream>, Status> {
        let mut inbound = request.into_inner();
        let fail = |app: &App, e: AppError| {
            let s = status(&e);
            record(app, COMPETE, s.code());
            s
        };
        let join = match inbound.message().await {
            Ok(Some(pb::CompeteRequest {
                kind: Some(compete_request::Kind::Join(j)),
            })) => j,
            Ok(_) => {
                return Err(fail(
                    &self.app,
                    AppError::invalid(
                        "join_first",
                        "the first request of a Compete stream is `join` (tournament id and token)",
                    ),
                ));
            }
            Err(s) => return Err(s),
        };
        let session = self
            .app
            .join_tournament(&join.tournament_id, Some(&join.token))
            .await
            .map_err(|e| fail(&self.app, e))?;
        let (tx, rx) = mpsc::channel(32);
        let (app, stopping) = (self.app.clone(), self.stopping.clone());
        tokio::spawn(async move {
            let mut c = Competitor {
                app: app.clone(),
                inbound,
                tx,
                stopping,
            };
            let code = c.run(session).await;
            record(&app, COMPETE, code);
        });
        Ok(Response::new(ReceiverStream::new(rx)))
    }
}

/// One Compete call.
struct Competitor {
    app: App,
    inbound: Streaming<pb::CompeteRequest>,
    tx: CompeteTx,
    stopping: Stopping,
}

/// Why a Compete session stopped early.
enum Stop {
    /// The client went away (or broke the protocol at the transport level).
    Gone,
    /// The server is shutting down.
    Shutdown,
}

impl Competitor {
    async fn send(&self, kind: compete_response::Kind) -> Result<(), Stop> {
        self.tx
            .send(Ok(pb::CompeteResponse { kind: Some(kind) }))
            .await
            .map_err(|_| Stop::Gone)
    }

    async fn run(&mut self, session: crate::app::EntrantSession) -> Code {
        match self.play(&session).await {
            Ok(()) => Code::Ok,
            Err(Stop::Gone) => Code::Cancelled,
            Err(Stop::Shutdown) => {
                let _ = self.tx.send(Err(status(&shutting_down()))).await;
                Code::Unavailable
            }
        }
    }

    async fn play(&mut self, session: &crate::app::EntrantSession) -> Result<(), Stop> {
        self.send(compete_response::Kind::Joined(pb::CompeteJoined {
            tournament_id: session.tournament_id().into(),
            entrant: session.entrant().into(),
        }))
        .await?;
        let mut after: Option<String> = None;
        loop {
            let mut stopping = self.stopping.clone();
            let next = tokio::select! {
                n = session.next(MAX_POLL_WAIT, after.as_deref()) => n,
                _ = stopping.wait() => return Err(Stop::Shutdown),
                _ = self.tx.closed() => return Err(Stop::Gone),
            };
            match next.assignment {
                Some(a) => {
                    self.play_match(&a).await?;
                    after = Some(a.match_id);
                }
                None if FINAL_STATUSES.contains(&next.status.as_str()) => {
                    self.send(compete_response::Kind::TournamentEnded(
                        pb::CompeteTournamentEnded {
                            tournament_id: session.tournament_id().into(),
                            status: next.status,
                        },
                    ))
                    .await?;
                    return Ok(());
                }
                None => {}
            }
        }
    }

    /// Plays one match for the agent: a turn per move until the match is over.
    async fn play_match(&mut self, a: &Assignment) -> Result<(), Stop> {
        self.send(compete_response::Kind::MatchStarted(
            pb::CompeteMatchStarted {
                match_id: a.match_id.clone(),
                role: role(a.role),
                opponent: a.opponent.clone(),
                episodes: a.episodes,
                move_deadline_ms: a.move_deadline_ms,
                pairing: a.pairing,
            },
        ))
        .await?;
        let mut follower = self.app.follow_match(&a.match_id).await.ok();
        let mut turn = 0u64;
        let mut last = None;
        let mut error: Option<String> = None;
        'turns: loop {
            let obs = match self.app.observe(&a.match_id, Some(&a.token)).await {
                Ok(o) => o,
                Err(_) => break,
            };
            turn += 1;
            self.send(compete_response::Kind::Turn(pb::CompeteTurn {
                match_id: a.match_id.clone(),
                turn,
                observation: Some(obs.clone().into()),
                last: last.take(),
                error: error.take(),
            }))
            .await?;
            // The agent's answer, unless the match moves on without it (its deadline).
            let mv = 'answer: loop {
                let answer = loop {
                    let mut stopping = self.stopping.clone();
                    tokio::select! {
                        m = self.inbound.message() => break m,
                        _ = stopping.wait() => return Err(Stop::Shutdown),
                        view = async {
                            match follower.as_mut() {
                                Some(f) => f.next().await,
                                None => std::future::pending().await,
                            }
                        } => {
                            match view {
                                None => break 'turns,
                                Some(v) if v.info.status != "open" => break 'turns,
                                Some(v) if v.info.episode != obs.episode || v.info.step != obs.step => {
                                    error = Some("the deadline passed: the default action was played".into());
                                    continue 'turns;
                                }
                                Some(_) => {}
                            }
                        }
                    }
                };
                let mv = match answer {
                    Ok(Some(pb::CompeteRequest {
                        kind: Some(compete_request::Kind::Move(m)),
                    })) => m,
                    Ok(Some(_)) => {
                        error = Some("expected a `move` answering the turn".into());
                        continue 'turns;
                    }
                    Ok(None) | Err(_) => return Err(Stop::Gone),
                };
                if mv.match_id == a.match_id && mv.turn < turn {
                    // A late answer to an earlier turn (the deadline played it): drop it and
                    // wait for the answer to this one.
                    continue 'answer;
                }
                if mv.match_id != a.match_id || mv.turn != turn {
                    error = Some(format!(
                        "the move answers turn {} of match {:?}; this is turn {turn} of {:?}",
                        mv.turn, mv.match_id, a.match_id
                    ));
                    continue 'turns;
                }
                break mv;
            };
            let step = async {
                let act = action(mv.action)?;
                let (app, id, token) = (self.app.clone(), a.match_id.clone(), a.token.clone());
                detached(async move {
                    app.step(&id, Some(&token), act.name(), Some(obs.step))
                        .await
                })
                .await
            }
            .await;
            match step {
                Ok(r) => {
                    let open = r.match_status == "open";
                    last = Some(r.into());
                    if !open {
                        break;
                    }
                }
                Err(e) if e.code == "match_over" || e.kind == ErrorKind::NotFound => break,
                Err(e) => error = Some(format!("{}: {}", e.code, e.public_message())),
            }
        }
        let view = self.app.get_match(&a.match_id).await;
        let (status_word, episodes, mean) = match &view {
            Ok(v) => (v.status.as_str(), v.score.episodes, v.score.mean_distance),
            Err(_) => ("closed", 0, None),
        };
        self.send(compete_response::Kind::MatchEnded(pb::CompeteMatchEnded {
            match_id: a.match_id.clone(),
            status: match_status(status_word),
            episodes,
            mean_distance: mean,
            last: last.take(),
        }))
        .await?;
        Ok(())
    }
}
