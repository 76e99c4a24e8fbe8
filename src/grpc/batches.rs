//! `territory.v1.Batches`: many matches a message. `PlayBatch` is one ordered stream per
//! batch: the first request creates a batch (closed when the stream ends) or joins one made
//! over REST (left open); after it every request is answered by exactly one response, in
//! order, echoing its `seq`. A refused request (the wrong number of actions, an action out
//! of range) is answered with a `PlayError` and nothing moved; a failed create or join, a
//! server shutdown or a broken client stream end the call.
//!
//! As for `Play`, one spawned task per stream reads a request, calls the use case and feeds
//! the answer to the channel tonic drains.

use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Code, Request, Response, Status, Streaming};

use crate::app::views::BatchObservations;
use crate::app::{App, AppError, Caller, CreateBatch, ErrorCode};

use super::error::{caller, play_error, reply, seat_token, shutting_down, status, unreadable};
use super::pb::{self, batches_server::Batches, play_batch_request, play_batch_response};
use super::{Stopping, detached};

/// Responses that may wait for a slow reader before the session stops reading requests.
const BUFFER: usize = 8;

type Tx = mpsc::Sender<Result<pb::PlayBatchResponse, Status>>;

/// The Batches service over the use cases.
pub(crate) struct BatchesService {
    app: App,
    /// Ends open PlayBatch streams when the server shuts down.
    stopping: Stopping,
}

impl BatchesService {
    pub(crate) fn new(app: App, stopping: Stopping) -> Self {
        BatchesService { app, stopping }
    }
}

#[tonic::async_trait]
impl Batches for BatchesService {
    type PlayBatchStream = ReceiverStream<Result<pb::PlayBatchResponse, Status>>;

    async fn play_batch(
        &self,
        request: Request<Streaming<pb::PlayBatchRequest>>,
    ) -> Result<Response<Self::PlayBatchStream>, Status> {
        let metadata_token = seat_token(request.metadata());
        let caller = caller(&self.app, &request);
        // The address's share of the stream limits from the call's start; the batch
        // token's once it is opened.
        let opened = self
            .app
            .hold_stream(&caller, None)
            .map_err(|e| status(&e))?;
        let (tx, rx) = mpsc::channel(BUFFER);
        let mut session = Session {
            app: self.app.clone(),
            stopping: self.stopping.clone(),
            caller,
            inbound: request.into_inner(),
            tx,
        };
        tokio::spawn(async move {
            let _opened = opened;
            let code = session.run(metadata_token).await;
            tracing::debug!(?code, "PlayBatch: the stream ended");
        });
        Ok(Response::new(ReceiverStream::new(rx)))
    }

    async fn get_batch(
        &self,
        request: Request<pb::GetBatchRequest>,
    ) -> Result<Response<pb::GetBatchResponse>, Status> {
        let result =
            self.app
                .get_batch(&request.into_inner().id)
                .await
                .map(|b| pb::GetBatchResponse {
                    batch: Some(b.into()),
                });
        reply(result)
    }

    async fn close_batch(
        &self,
        request: Request<pb::CloseBatchRequest>,
    ) -> Result<Response<pb::CloseBatchResponse>, Status> {
        let result = async {
            let token = seat_token(request.metadata())?;
            let id = request.into_inner().id;
            let app = self.app.clone();
            let view =
                detached(async move { app.close_batch(&id, token.as_deref()).await }).await?;
            Ok::<_, AppError>(pb::CloseBatchResponse {
                batch: Some(view.into()),
            })
        }
        .await;
        reply(result)
    }
}

/// One PlayBatch call.
struct Session {
    app: App,
    stopping: Stopping,
    caller: Caller,
    inbound: Streaming<pb::PlayBatchRequest>,
    tx: Tx,
}

/// The batch a session holds.
struct Held {
    id: String,
    token: String,
    /// Whether this stream created it (and closes it when it ends).
    owned: bool,
    /// The stream's share of the token's stream limit.
    _permit: Option<crate::app::Permit>,
}

impl Session {
    async fn run(&mut self, metadata_token: Result<Option<String>, AppError>) -> Code {
        let held = match self.open(metadata_token).await {
            Ok(h) => h,
            Err(code) => return code,
        };
        let code = self.serve(&held).await;
        // At a server stop (UNAVAILABLE) the batch's matches are marked interrupted with
        // every other open match; otherwise the stream that made the batch closes it.
        if held.owned && code != Code::Unavailable {
            let (app, id) = (self.app.clone(), held.id.clone());
            // Detached: a client that goes away mid-close cannot leave matches open.
            let _ = tokio::spawn(async move { app.drop_batch(&id).await }).await;
        }
        code
    }

    /// Answers requests after the batch is open, until the stream ends.
    async fn serve(&mut self, held: &Held) -> Code {
        loop {
            let request = match self.next().await {
                Ok(r) => r,
                Err(code) => return code,
            };
            let seq = request.seq;
            let app = self.app.clone();
            let (answer, finish) = match request.request {
                Some(play_batch_request::Request::Step(s)) => {
                    let id = held.id.clone();
                    let token = held.token.clone();
                    let r = detached(
                        async move { app.step_batch(&id, Some(&token), &s.actions).await },
                    )
                    .await;
                    (r.map(observations), false)
                }
                Some(play_batch_request::Request::Reset(r)) => {
                    let id = held.id.clone();
                    let token = held.token.clone();
                    let r =
                        detached(async move { app.reset_batch(&id, Some(&token), r.seed).await })
                            .await;
                    (r.map(observations), false)
                }
                Some(play_batch_request::Request::Close(_)) => {
                    let id = held.id.clone();
                    let token = held.token.clone();
                    let r = detached(async move { app.close_batch(&id, Some(&token)).await }).await;
                    let ok = r.is_ok();
                    let r = r.map(|b| {
                        play_batch_response::Response::Closed(play_batch_response::Closed {
                            batch: Some(b.into()),
                        })
                    });
                    (r, ok)
                }
                Some(
                    play_batch_request::Request::Create(_) | play_batch_request::Request::Join(_),
                ) => (
                    Err(AppError::invalid(
                        ErrorCode::AlreadyJoined,
                        "this stream holds a batch already; open another stream for another batch",
                    )),
                    false,
                ),
                None => (
                    Err(AppError::invalid(
                        ErrorCode::EmptyRequest,
                        "a PlayBatch request must set one of `create`, `join`, `step`, `reset` or `close`",
                    )),
                    false,
                ),
            };
            let response = match answer {
                Ok(r) => r,
                Err(e) if e.code == ErrorCode::BatchNotFound => {
                    // Closed elsewhere: the stream has nothing left to play.
                    return self.fail(e).await;
                }
                Err(e) => play_batch_response::Response::Error(play_error(&e)),
            };
            if !self.send(seq, response).await {
                return Code::Cancelled;
            }
            if finish {
                return Code::Ok;
            }
        }
    }

    /// The next request; `Err(OK)` when the client finished sending; another code when it
    /// went away, sent a message that does not decode or the server is stopping (then the
    /// client has been told).
    async fn next(&mut self) -> Result<pb::PlayBatchRequest, Code> {
        tokio::select! {
            message = self.inbound.message() => match message {
                Ok(Some(r)) => Ok(r),
                Ok(None) => Err(Code::Ok),
                Err(s) => {
                    tracing::debug!(error = %s, "PlayBatch: the client's stream failed");
                    match unreadable(&s, "territory.v1.PlayBatchRequest") {
                        Some(e) => Err(self.fail(e).await),
                        None => Err(s.code()),
                    }
                }
            },
            _ = self.stopping.wait() => Err(self.fail(shutting_down()).await),
        }
    }

    async fn fail(&self, e: AppError) -> Code {
        let s = status(&e);
        let code = s.code();
        let _ = self.tx.send(Err(s)).await;
        code
    }

    async fn send(&self, seq: Option<u64>, response: play_batch_response::Response) -> bool {
        let message = pb::PlayBatchResponse {
            seq,
            response: Some(response),
        };
        self.tx.send(Ok(message)).await.is_ok()
    }

    /// Reads `create` or `join` and answers `opened`.
    async fn open(
        &mut self,
        metadata_token: Result<Option<String>, AppError>,
    ) -> Result<Held, Code> {
        let first = match tokio::time::timeout(super::JOIN_TIMEOUT, self.next()).await {
            Err(_) => return Err(self.fail(super::no_join_in_time("create` or `join")).await),
            Ok(Ok(r)) => r,
            Ok(Err(Code::Ok)) => {
                let e = AppError::invalid(
                    ErrorCode::JoinFirst,
                    "the stream ended before a `create` or `join`",
                );
                return Err(self.fail(e).await);
            }
            Ok(Err(code)) => return Err(code),
        };
        let app = self.app.clone();
        let opened = match first.request {
            Some(play_batch_request::Request::Create(c)) => {
                let caller = self.caller.clone();
                let created = async move {
                    let req = CreateBatch::try_from(c)?;
                    detached(async move { app.create_batch(req, &caller).await }).await
                }
                .await;
                created.map(|c| {
                    let held = Held {
                        id: c.batch.id.clone(),
                        token: c.token.clone(),
                        owned: true,
                        _permit: None,
                    };
                    (held, c.batch, c.token, c.observations)
                })
            }
            Some(play_batch_request::Request::Join(j)) => {
                async {
                    let token = if j.token.is_empty() {
                        metadata_token?.unwrap_or_default()
                    } else {
                        j.token
                    };
                    let (batch, obs) = app.join_batch(&j.batch_id, Some(&token)).await?;
                    let held = Held {
                        id: j.batch_id,
                        token,
                        owned: false,
                        _permit: None,
                    };
                    Ok::<_, AppError>((held, batch, String::new(), obs))
                }
                .await
            }
            _ => Err(AppError::invalid(
                ErrorCode::JoinFirst,
                "the first request on a PlayBatch stream must be `create` (a new batch) or \
                 `join` (a batch id and its token)",
            )),
        };
        // A batch's token counts its streams like a seat token.
        let opened = opened
            .map_err(|e| (e, None))
            .and_then(|(held, batch, token, obs)| {
                let permit = self.app.hold_stream(&Caller::default(), Some(&held.token));
                match permit {
                    Ok(p) => Ok((
                        Held {
                            _permit: Some(p),
                            ..held
                        },
                        batch,
                        token,
                        obs,
                    )),
                    Err(e) => Err((e, held.owned.then_some(held.id))),
                }
            });
        let (held, batch, token, obs) = match opened {
            Ok(o) => o,
            Err((e, created)) => {
                if let Some(id) = created {
                    self.app.drop_batch(&id).await;
                }
                return Err(self.fail(e).await);
            }
        };
        let answer = play_batch_response::Response::Opened(play_batch_response::Opened {
            batch: Some(batch.into()),
            token,
            observations: Some(obs.into()),
        });
        if !self.send(first.seq, answer).await {
            if held.owned {
                self.app.drop_batch(&held.id).await;
            }
            return Err(Code::Cancelled);
        }
        Ok(held)
    }
}

fn observations(o: BatchObservations) -> play_batch_response::Response {
    play_batch_response::Response::Observations(o.into())
}
