//! `territory.v1.Tournaments`: create, get, list, cancel, `WatchTournament`, and
//! `Compete`, the remote entrant's stream.
//!
//! `Compete` is a transport for [`App::compete`], the use case that plays a tournament
//! turn by turn: this module only turns its events into responses and the stream's
//! requests into the agent's messages ([`StreamAgent`]).

use std::future::Future;

use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Code, Request, Response, Status, Streaming};

use crate::app::{
    Agent, AgentMessage, App, AppError, CompeteEvent, ErrorCode, Stop, TournamentEvent,
    TournamentRequest,
};

use super::convert::{action, match_status, role, tournament_status};
use super::error::{
    admin_token, caller, operator, reply, seat_token, shutting_down, status, unreadable,
};
use super::pb::{self, compete_request, compete_response, tournaments_server::Tournaments};
use super::{Stopping, detached};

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

#[tonic::async_trait]
impl Tournaments for TournamentsService {
    async fn create_tournament(
        &self,
        request: Request<pb::CreateTournamentRequest>,
    ) -> Result<Response<pb::CreateTournamentResponse>, Status> {
        let caller = caller(&self.app, &request);
        let result = async {
            let admin = operator(&self.app, request.metadata())?;
            let req = TournamentRequest::try_from(request.into_inner())?;
            let app = self.app.clone();
            let created =
                detached(
                    async move { app.create_tournament(req, admin.as_deref(), &caller).await },
                )
                .await?;
            #[allow(deprecated)] // the status word, for clients older than `status_enum`
            Ok::<_, AppError>(pb::CreateTournamentResponse {
                id: created.id,
                status: created.status.name().into(),
                status_enum: tournament_status(created.status),
                entrants: created
                    .entrants
                    .into_iter()
                    .map(|e| pb::CreatedEntrant {
                        name: e.name,
                        kind: e.kind.name().into(),
                        token: e.token,
                    })
                    .collect(),
                owner_token: created.owner_token,
            })
        }
        .await;
        reply(result)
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
        reply(result)
    }

    async fn list_tournaments(
        &self,
        request: Request<pb::ListTournamentsRequest>,
    ) -> Result<Response<pb::ListTournamentsResponse>, Status> {
        let limit = request.into_inner().limit;
        let result = async {
            let limit = super::convert::limit(limit);
            let list = self.app.list_tournaments(limit).await?;
            Ok(pb::ListTournamentsResponse {
                tournaments: list.into_iter().map(Into::into).collect(),
            })
        }
        .await;
        reply(result)
    }

    async fn cancel_tournament(
        &self,
        request: Request<pb::CancelTournamentRequest>,
    ) -> Result<Response<pb::CancelTournamentResponse>, Status> {
        let result = async {
            let admin = admin_token(request.metadata())?;
            let owner = seat_token(request.metadata())?;
            let id = request.into_inner().id;
            let app = self.app.clone();
            let v = detached(async move {
                app.cancel_tournament(&id, admin.as_deref(), owner.as_deref())
                    .await
            })
            .await?;
            Ok::<_, AppError>(pb::CancelTournamentResponse {
                tournament: Some(v.into()),
            })
        }
        .await;
        reply(result)
    }

    type WatchTournamentStream = ReceiverStream<Result<pb::WatchTournamentResponse, Status>>;

    async fn watch_tournament(
        &self,
        request: Request<pb::WatchTournamentRequest>,
    ) -> Result<Response<Self::WatchTournamentStream>, Status> {
        let caller = caller(&self.app, &request);
        let opened = async {
            let follower = self.app.follow_tournament(&request.into_inner().id).await?;
            Ok::<_, AppError>((follower, self.app.hold_stream(&caller, None)?))
        };
        let (mut follower, permit) = match opened.await {
            Ok(f) => f,
            Err(e) => return Err(status(&e)),
        };
        let (tx, rx) = mpsc::channel(64);
        let mut stopping = self.stopping.clone();
        tokio::spawn(async move {
            let _permit = permit;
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
            tracing::debug!(?code, "WatchTournament: the stream ended");
        });
        Ok(Response::new(ReceiverStream::new(rx)))
    }

    type CompeteStream = ReceiverStream<Result<pb::CompeteResponse, Status>>;

    async fn compete(
        &self,
        request: Request<Streaming<pb::CompeteRequest>>,
    ) -> Result<Response<Self::CompeteStream>, Status> {
        let caller = caller(&self.app, &request);
        let mut inbound = request.into_inner();
        let first = tokio::time::timeout(super::JOIN_TIMEOUT, inbound.message())
            .await
            .map_err(|_| status(&super::no_join_in_time("join")))?;
        let join = match first {
            Ok(Some(pb::CompeteRequest {
                kind: Some(compete_request::Kind::Join(j)),
            })) => j,
            Ok(_) => {
                return Err(status(&AppError::invalid(
                    ErrorCode::JoinFirst,
                    "the first request of a Compete stream is `join` (tournament id and token)",
                )));
            }
            Err(s) => return Err(compete_unreadable(s)),
        };
        let session = self
            .app
            .join_tournament(&join.tournament_id, Some(&join.token), &caller)
            .await
            .map_err(|e| status(&e))?;
        let (tx, rx) = mpsc::channel(32);
        let (app, stopping) = (self.app.clone(), self.stopping.clone());
        tokio::spawn(async move {
            let mut agent = StreamAgent {
                inbound,
                tx,
                stopping,
            };
            let code = match app.compete(&session, &mut agent).await {
                Ok(()) => Code::Ok,
                Err(Stop::Gone) => Code::Cancelled,
                Err(Stop::Shutdown) => {
                    let _ = agent.tx.send(Err(status(&shutting_down()))).await;
                    Code::Unavailable
                }
            };
            tracing::debug!(?code, "Compete: the stream ended");
        });
        Ok(Response::new(ReceiverStream::new(rx)))
    }
}

/// A `Compete` stream as the use case's [`Agent`]: events go out as responses, moves
/// come in as requests, and the agent is gone when the stream closes or the server stops.
struct StreamAgent {
    inbound: Streaming<pb::CompeteRequest>,
    tx: CompeteTx,
    stopping: Stopping,
}

impl Agent for StreamAgent {
    fn send(&mut self, event: CompeteEvent) -> impl Future<Output = Result<(), Stop>> + Send {
        let message = pb::CompeteResponse {
            kind: Some(compete_kind(event)),
        };
        async move { self.tx.send(Ok(message)).await.map_err(|_| Stop::Gone) }
    }

    async fn recv(&mut self) -> Result<AgentMessage, Stop> {
        tokio::select! {
            m = self.inbound.message() => match m {
                Ok(Some(pb::CompeteRequest { kind: Some(compete_request::Kind::Move(m)) })) => {
                    Ok(AgentMessage::Move { match_id: m.match_id, turn: m.turn, action: action(m.action) })
                }
                Ok(Some(_)) => Ok(AgentMessage::Other),
                Ok(None) => Err(Stop::Gone),
                Err(s) => {
                    // A message that does not decode (not protobuf, over the size limit):
                    // the call ends with INVALID_ARGUMENT, the agent may reconnect.
                    tracing::debug!(error = %s, "Compete: a request did not decode");
                    let _ = self.tx.send(Err(compete_unreadable(s))).await;
                    Err(Stop::Gone)
                }
            },
            _ = self.stopping.wait() => Err(Stop::Shutdown),
        }
    }

    async fn gone(&mut self) -> Stop {
        tokio::select! {
            _ = self.stopping.wait() => Stop::Shutdown,
            _ = self.tx.closed() => Stop::Gone,
        }
    }
}

/// The status that ends a Compete call whose request could not be read: the client's
/// fault (see [`unreadable`]) or the transport's own.
fn compete_unreadable(s: Status) -> Status {
    unreadable(&s, "territory.v1.CompeteRequest").map_or(s, |e| status(&e))
}

/// An event of the use case as the stream's message.
#[allow(deprecated)] // the status words are kept for clients older than `status_enum`
fn compete_kind(event: CompeteEvent) -> compete_response::Kind {
    match event {
        CompeteEvent::Joined {
            tournament_id,
            entrant,
        } => compete_response::Kind::Joined(pb::CompeteJoined {
            tournament_id,
            entrant,
        }),
        CompeteEvent::MatchStarted(a) => {
            compete_response::Kind::MatchStarted(pb::CompeteMatchStarted {
                match_id: a.match_id,
                role: role(a.role),
                opponent: a.opponent,
                episodes: a.episodes,
                move_deadline_ms: a.move_deadline_ms,
                pairing: a.pairing,
            })
        }
        CompeteEvent::Turn(t) => compete_response::Kind::Turn(pb::CompeteTurn {
            match_id: t.match_id,
            turn: t.turn,
            observation: Some(t.observation.into()),
            last: t.last.map(|r| (*r).into()),
            error: t.error,
        }),
        CompeteEvent::MatchEnded {
            match_id,
            status,
            episodes,
            mean_distance,
            last,
        } => compete_response::Kind::MatchEnded(pb::CompeteMatchEnded {
            match_id,
            status: match_status(status),
            episodes,
            mean_distance,
            last: last.map(|r| (*r).into()),
        }),
        CompeteEvent::TournamentEnded {
            tournament_id,
            status,
        } => compete_response::Kind::TournamentEnded(pb::CompeteTournamentEnded {
            tournament_id,
            status: status.name().into(),
            status_enum: tournament_status(status),
        }),
    }
}
