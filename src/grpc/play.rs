//! `territory.v1.Matches/Play`: one ordered bidirectional stream per seat, in the manner of
//! dm_env_rpc. The first request joins a seat; after it, every request is answered by
//! exactly one response, in order, echoing the request's `seq`. A fault of one request
//! (an illegal action, a step after the episode ended, a stale step) is answered with a
//! `PlayError` and the stream goes on; a failed join, a server shutdown or a client that
//! breaks the protocol at the transport level end the call. When the match is no longer
//! open the server sends `End` and finishes with OK, also to a seat that is waiting
//! between requests.
//!
//! One spawned task per stream reads a request, calls the use case, and feeds the answer
//! to an mpsc channel that tonic drains into the response stream; a client that goes away
//! shows up as a failed send or a failed read, and the task ends. Requests are handled one
//! at a time, so answers keep the order of the requests. A step runs detached: when the
//! server shuts down the session stops waiting for it (a step may wait for a remote
//! opponent until the move deadline), but the step itself still runs to its end.

use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Code, Request, Status, Streaming};

use crate::app::{App, AppError, Caller, ErrorCode, Permit};

use super::convert::action;
use super::error::{caller, play_error, seat_token, shutting_down, status, unreadable};
use super::pb::{self, play_request, play_response};
use super::{Stopping, detached};

/// Responses that may wait for a slow reader before the session stops reading requests.
const PLAY_BUFFER: usize = 32;

type Tx = mpsc::Sender<Result<pb::PlayResponse, Status>>;

/// Starts the session of one Play call; returns its response stream. The call counts
/// against its address's stream limit from its start (refused with `RESOURCE_EXHAUSTED`
/// over it), and against its seat token's once joined.
pub(crate) fn start(
    app: App,
    stopping: Stopping,
    request: Request<Streaming<pb::PlayRequest>>,
) -> Result<ReceiverStream<Result<pb::PlayResponse, Status>>, Status> {
    let metadata_token = seat_token(request.metadata());
    let caller = caller(&app, &request);
    let opened = app.hold_stream(&caller, None).map_err(|e| status(&e))?;
    let (tx, rx) = mpsc::channel(PLAY_BUFFER);
    let mut session = Session {
        app,
        stopping,
        inbound: request.into_inner(),
        tx,
    };
    tokio::spawn(async move {
        let _opened = opened;
        let code = session.run(metadata_token).await;
        tracing::debug!(?code, "Play: the stream ended");
    });
    Ok(ReceiverStream::new(rx))
}

/// One Play call.
struct Session {
    /// The use cases.
    app: App,
    /// Ends the session when the server shuts down.
    stopping: Stopping,
    /// The client's requests.
    inbound: Streaming<pb::PlayRequest>,
    /// The responses, drained by tonic.
    tx: Tx,
}

/// The seat a session holds after `join`.
struct Seat {
    /// The match.
    match_id: String,
    /// The seat's token (from the join message or the call's metadata).
    token: String,
    /// The stream's share of the stream limits.
    _permit: Permit,
}

/// What the session does after sending an answer.
enum Then {
    /// Reads the next request.
    Continue,
    /// Sends `End` (the match is no longer open) and finishes.
    End,
    /// Finishes (the answer was the `End`).
    Finish,
}

impl Session {
    /// Runs the session to its end; returns the code the call ended with.
    async fn run(&mut self, metadata_token: Result<Option<String>, AppError>) -> Code {
        let seat = match self.join(metadata_token).await {
            Ok(seat) => seat,
            Err(code) => return code,
        };
        // Watches the match, so that a seat waiting between requests learns at once that
        // the match is over (closed by the other seat, expired, forfeited).
        let mut follower = self.app.follow_match(&seat.match_id).await.ok();
        loop {
            let request = tokio::select! {
                r = self.next() => match r {
                    Ok(r) => r,
                    Err(code) => return code,
                },
                _ = over(&mut follower) => return self.end(&seat).await,
            };
            let (answer, then) = match self.answer(&seat, request.request).await {
                Ok(a) => a,
                Err(code) => return code,
            };
            if !self.send(request.seq, answer).await {
                return Code::Cancelled;
            }
            match then {
                Then::Continue => {}
                Then::End => return self.end(&seat).await,
                Then::Finish => return Code::Ok,
            }
        }
    }

    /// The next request. `Err(OK)` when the client finished sending; another code when it
    /// went away, sent a message that does not decode or the server is stopping (then the
    /// client has been told).
    async fn next(&mut self) -> Result<pb::PlayRequest, Code> {
        tokio::select! {
            message = self.inbound.message() => match message {
                Ok(Some(r)) => Ok(r),
                Ok(None) => Err(Code::Ok),
                Err(s) => {
                    tracing::debug!(error = %s, "Play: the client's stream failed");
                    match unreadable(&s, "territory.v1.PlayRequest") {
                        Some(e) => Err(self.fail(e).await),
                        None => Err(s.code()),
                    }
                }
            },
            _ = self.stopping.wait() => Err(self.fail(shutting_down()).await),
        }
    }

    /// Ends the call with `e`'s status; returns its code.
    async fn fail(&self, e: AppError) -> Code {
        let s = status(&e);
        let code = s.code();
        let _ = self.tx.send(Err(s)).await;
        code
    }

    /// Sends one response; false when the client is gone.
    async fn send(&self, seq: Option<u64>, response: play_response::Response) -> bool {
        let message = pb::PlayResponse {
            seq,
            response: Some(response),
        };
        self.tx.send(Ok(message)).await.is_ok()
    }

    /// Reads the `join` request, checks the seat and answers `joined`.
    async fn join(
        &mut self,
        metadata_token: Result<Option<String>, AppError>,
    ) -> Result<Seat, Code> {
        let first = match tokio::time::timeout(super::JOIN_TIMEOUT, self.next()).await {
            Err(_) => return Err(self.fail(super::no_join_in_time("join")).await),
            Ok(Ok(r)) => r,
            Ok(Err(Code::Ok)) => {
                let e = AppError::invalid(ErrorCode::JoinFirst, "the stream ended before a `join`");
                return Err(self.fail(e).await);
            }
            Ok(Err(code)) => return Err(code),
        };
        let Some(play_request::Request::Join(join)) = first.request else {
            let e = AppError::invalid(
                ErrorCode::JoinFirst,
                "the first request on a Play stream must be `join`, with the match id and the \
                 seat token (there or in the `authorization` metadata)",
            );
            return Err(self.fail(e).await);
        };
        let play_request::Join { match_id, token } = join;
        let joined = async {
            let token = if token.is_empty() {
                metadata_token?
            } else {
                Some(token)
            };
            let observation = self.app.observe(&match_id, token.as_deref()).await?;
            // The address's share was taken when the call opened; the token's now.
            let permit = self.app.hold_stream(&Caller::default(), token.as_deref())?;
            let view = self.app.get_match(&match_id).await?;
            Ok::<_, AppError>((token.unwrap_or_default(), observation, view, permit))
        }
        .await;
        let (token, observation, view, permit) = match joined {
            Ok(j) => j,
            Err(e) => return Err(self.fail(e).await),
        };
        tracing::debug!(match_id = %match_id, role = %observation.role, "Play: seat joined");
        let answer = play_response::Response::Joined(play_response::Joined {
            role: pb::Role::from(observation.role).into(),
            observation: Some(observation.into()),
            r#match: Some(view.into()),
        });
        if !self.send(first.seq, answer).await {
            return Err(Code::Cancelled);
        }
        Ok(Seat {
            match_id,
            token,
            _permit: permit,
        })
    }

    /// The answer to one request after `join`. `Err` only when the server is stopping.
    async fn answer(
        &mut self,
        seat: &Seat,
        request: Option<play_request::Request>,
    ) -> Result<(play_response::Response, Then), Code> {
        let (id, token) = (seat.match_id.as_str(), Some(seat.token.as_str()));
        let refused = |e: AppError| {
            (
                play_response::Response::Error(play_error(&e)),
                Then::Continue,
            )
        };
        match request {
            None => Ok(refused(AppError::invalid(
                ErrorCode::EmptyRequest,
                "a Play request must set one of `join`, `act`, `reset` or `close`",
            ))),
            Some(play_request::Request::Join(_)) => Ok(refused(AppError::invalid(
                ErrorCode::AlreadyJoined,
                "this stream holds a seat already; open another stream for another seat",
            ))),
            Some(play_request::Request::Act(act)) => {
                let action = match action(act.action) {
                    Ok(a) => a,
                    Err(e) => return Ok(refused(e)),
                };
                let app = self.app.clone();
                let (id, token, expected) = (id.to_string(), seat.token.clone(), act.expected_step);
                let step = async move { app.step(&id, Some(&token), action, expected).await };
                let result = tokio::select! {
                    r = detached(step) => r,
                    _ = self.stopping.wait() => return Err(self.fail(shutting_down()).await),
                };
                match result {
                    Ok(r) => {
                        let then = if r.match_status.is_open() {
                            Then::Continue
                        } else {
                            Then::End
                        };
                        Ok((play_response::Response::Step(r.into()), then))
                    }
                    Err(e) => Ok(self.refused_or_over(seat, e).await),
                }
            }
            Some(play_request::Request::Reset(_)) => match self.app.reset(id, token).await {
                Ok(o) => Ok((
                    play_response::Response::Observation(o.into()),
                    Then::Continue,
                )),
                Err(e) => Ok(self.refused_or_over(seat, e).await),
            },
            Some(play_request::Request::Close(_)) => match self.app.close_match(id, token).await {
                Ok(view) => Ok((end_of(view), Then::Finish)),
                Err(e) => Ok(self.refused_or_over(seat, e).await),
            },
        }
    }

    /// The error answer to a request, followed by `End` when the match is no longer open.
    async fn refused_or_over(&self, seat: &Seat, e: AppError) -> (play_response::Response, Then) {
        let over = matches!(self.app.get_match(&seat.match_id).await, Ok(m) if !m.status.is_open());
        let then = if over { Then::End } else { Then::Continue };
        (play_response::Response::Error(play_error(&e)), then)
    }

    /// Sends `End` with the match as it is and finishes.
    async fn end(&self, seat: &Seat) -> Code {
        match self.app.get_match(&seat.match_id).await {
            Ok(view) => {
                tracing::debug!(match_id = %seat.match_id, status = %view.status, "Play: match over");
                if self.send(None, end_of(view)).await {
                    Code::Ok
                } else {
                    Code::Cancelled
                }
            }
            Err(e) => self.fail(e).await,
        }
    }
}

/// Resolves once the followed match is no longer open (never without a follower).
async fn over(follower: &mut Option<crate::app::MatchFollower>) {
    let Some(f) = follower.as_mut() else {
        return std::future::pending().await;
    };
    while let Some(view) = f.next().await {
        if !view.info.status.is_open() {
            return;
        }
    }
}

/// The `End` message of a match that is no longer open.
fn end_of(view: crate::app::views::MatchView) -> play_response::Response {
    let m = pb::Match::from(view);
    play_response::Response::End(play_response::End {
        status: m.status,
        r#match: Some(m),
    })
}
