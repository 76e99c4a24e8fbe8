//! `dm_env_rpc.v1.Environment/Process`: DeepMind's environment protocol on our gRPC port,
//! so that dm_env agents (the stock `dm_env_adaptor`, Acme) play our policies and each
//! other. One stream is one connection; every request gets exactly one response, in
//! order; a refused request is answered with the response's `error` (a `google.rpc.Status`
//! whose message starts with our stable error code) and the stream goes on.
//!
//! Worlds are matches ([`crate::app`]'s worlds use cases): this module keeps what the
//! protocol adds per connection (the seat it joined, whether the next step starts an
//! episode, the `ResetWorld`s it has seen); tensors convert one module a direction
//! ([`settings`]: what a client sends, [`observations`]: what the server answers). The first
//! step of an episode ignores its actions and answers RUNNING; a capture or an invasion
//! answers TERMINATED, a truncation INTERRUPTED. A step without the action plays action 0.
//!
//! As with `Play`, one spawned task per stream reads a request, answers it and feeds an mpsc
//! channel; a step runs detached, and the session stops waiting for it when the client
//! goes away or the server shuts down. A stream that ends leaves its world.

pub(super) mod observations;
pub(super) mod settings;

use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Code, Request, Response, Status, Streaming};

use crate::app::{App, AppError, Caller, ConnectionId, ErrorCode, JoinedWorld, Permit};
use crate::game::{Action, OutcomeKind};

use super::dm_pb::{
    self as dm, environment_request::Payload as Req, environment_response::Payload as Res,
    environment_server::Environment,
};
use super::error::{
    OWNER_GRPC_KEY, OWNER_HTTP_KEY, OWNER_KEY, caller, shutting_down, status, unreadable,
};
use super::{Stopping, detached};

/// Responses that may wait for a slow reader before the session stops reading requests.
const BUFFER: usize = 32;

type Tx = mpsc::Sender<Result<dm::EnvironmentResponse, Status>>;

/// The Environment service over the use cases.
pub(crate) struct EnvironmentService {
    /// The use cases.
    app: App,
    /// Ends open streams when the server shuts down.
    stopping: Stopping,
}

impl EnvironmentService {
    pub(crate) fn new(app: App, stopping: Stopping) -> Self {
        EnvironmentService { app, stopping }
    }
}

#[tonic::async_trait]
impl Environment for EnvironmentService {
    type ProcessStream = ReceiverStream<Result<dm::EnvironmentResponse, Status>>;

    async fn process(
        &self,
        request: Request<Streaming<dm::EnvironmentRequest>>,
    ) -> Result<Response<Self::ProcessStream>, Status> {
        let caller = caller(&self.app, &request);
        let permit = self
            .app
            .hold_stream(&caller, None)
            .map_err(|e| status(&e))?;
        let (tx, rx) = mpsc::channel(BUFFER);
        let mut session = Session {
            conn: self.app.open_world_connection(),
            app: self.app.clone(),
            stopping: self.stopping.clone(),
            caller,
            inbound: request.into_inner(),
            tx,
            joined: None,
            _permit: permit,
        };
        tokio::spawn(async move {
            let code = session.run().await;
            session.leave();
            // The worlds it created and nobody joined go with it.
            session.app.connection_ended(session.conn).await;
            tracing::debug!(?code, "dm_env_rpc Process: the stream ended");
        });
        Ok(Response::new(ReceiverStream::new(rx)))
    }
}

/// One Process stream.
struct Session {
    /// The use cases.
    app: App,
    /// Ends the session when the server shuts down.
    stopping: Stopping,
    /// Who holds the stream (for the match limits).
    caller: Caller,
    /// This connection, as the worlds know it.
    conn: ConnectionId,
    /// The client's requests.
    inbound: Streaming<dm::EnvironmentRequest>,
    /// The responses, drained by tonic.
    tx: Tx,
    /// The seat this connection sits in.
    joined: Option<Joined>,
    /// The stream's share of the stream limits.
    _permit: Permit,
}

/// A joined seat and where its agent stands in the protocol.
struct Joined {
    /// The world and seat.
    seat: JoinedWorld,
    /// The seat's actions, in the order of the action's values.
    actions: Vec<Action>,
    /// The specs sent at join (and again at reset).
    specs: dm::ActionObservationSpecs,
    /// Whether the next step starts an episode (and ignores its actions).
    first: bool,
    /// The step of the episode the agent last saw (a step answers it).
    step: u32,
    /// The world's `ResetWorld`s this agent has been told of.
    resets: u64,
}

impl Session {
    /// Answers requests until the stream ends; returns the code the call ended with.
    async fn run(&mut self) -> Code {
        loop {
            let request = tokio::select! {
                m = self.inbound.message() => match m {
                    Ok(Some(r)) => r,
                    Ok(None) => return Code::Ok,
                    Err(s) => {
                        tracing::debug!(error = %s, "Process: the client's stream failed");
                        let Some(e) = unreadable(&s, "dm_env_rpc.v1.EnvironmentRequest") else {
                            return s.code();
                        };
                        let s = status(&e);
                        let code = s.code();
                        let _ = self.tx.send(Err(s)).await;
                        return code;
                    }
                },
                _ = self.stopping.wait() => {
                    let s = status(&shutting_down());
                    let code = s.code();
                    let _ = self.tx.send(Err(s)).await;
                    return code;
                }
            };
            let payload = match self.answer(request.payload).await {
                Ok(p) => p,
                Err(e) => Res::Error(rpc_status(&e)),
            };
            let response = dm::EnvironmentResponse {
                payload: Some(payload),
            };
            if self.tx.send(Ok(response)).await.is_err() {
                return Code::Cancelled;
            }
        }
    }

    /// Frees the seat this connection holds, if any.
    fn leave(&mut self) {
        if let Some(j) = self.joined.take() {
            self.app.leave_world(&j.seat.world, self.conn);
        }
    }

    fn joined(&mut self) -> Result<&mut Joined, AppError> {
        self.joined.as_mut().ok_or_else(|| {
            AppError::precondition(
                ErrorCode::NotJoined,
                "this connection has joined no world; send JoinWorld first",
            )
        })
    }

    /// The answer to one request.
    async fn answer(&mut self, payload: Option<Req>) -> Result<Res, AppError> {
        match payload {
            None => Err(AppError::invalid(
                ErrorCode::EmptyRequest,
                "an EnvironmentRequest must set one of its payloads",
            )),
            Some(Req::Extension(_)) => Err(AppError::invalid(
                ErrorCode::InvalidRequest,
                "this server has no extensions",
            )),
            Some(Req::CreateWorld(r)) => {
                let req = settings::create_settings(&r.settings)?;
                let (app, conn, caller) = (self.app.clone(), self.conn, self.caller.clone());
                let world_name =
                    detached(async move { app.create_world(req, conn, &caller).await }).await?;
                Ok(Res::CreateWorld(dm::CreateWorldResponse { world_name }))
            }
            Some(Req::JoinWorld(r)) => self.join(r).await,
            Some(Req::Step(r)) => self.step(r).await.map(Res::Step),
            Some(Req::Reset(r)) => {
                settings::no_settings("Reset", &r.settings)?;
                let app = self.app.clone();
                let j = self.joined()?;
                app.reset(&j.seat.match_id, Some(&j.seat.token)).await?;
                j.first = true;
                Ok(Res::Reset(dm::ResetResponse {
                    specs: Some(j.specs.clone()),
                }))
            }
            Some(Req::ResetWorld(r)) => {
                settings::no_settings("ResetWorld", &r.settings)?;
                let resets = self.app.reset_world(&r.world_name, self.conn).await?;
                if let Some(j) = self
                    .joined
                    .as_mut()
                    .filter(|j| j.seat.world == r.world_name)
                {
                    // This agent asked for it: its next step simply starts the episode.
                    j.resets = resets;
                    j.first = true;
                }
                Ok(Res::ResetWorld(dm::ResetWorldResponse {}))
            }
            Some(Req::LeaveWorld(_)) => {
                self.leave();
                Ok(Res::LeaveWorld(dm::LeaveWorldResponse {}))
            }
            Some(Req::DestroyWorld(r)) => {
                self.app.destroy_world(&r.world_name, self.conn).await?;
                Ok(Res::DestroyWorld(dm::DestroyWorldResponse {}))
            }
        }
    }

    async fn join(&mut self, r: dm::JoinWorldRequest) -> Result<Res, AppError> {
        if self.joined.is_some() {
            return Err(AppError::precondition(
                ErrorCode::AlreadyJoined,
                "this connection is joined to a world; leave it first, or open another connection",
            ));
        }
        let role = settings::join_settings(&r.settings)?;
        let (seat, resets) = self.app.join_world(&r.world_name, role, self.conn).await?;
        // A world whose match is over (expired, say) cannot be played.
        if let Err(e) = self.app.observe(&seat.match_id, Some(&seat.token)).await {
            self.app.leave_world(&seat.world, self.conn);
            return Err(e);
        }
        let specs = observations::specs(&seat.spec, seat.role);
        let actions = seat.spec.actions(seat.role).to_vec();
        tracing::debug!(match_id = %seat.match_id, role = %seat.role, "Process: joined a world");
        self.joined = Some(Joined {
            seat,
            actions,
            specs: specs.clone(),
            first: true,
            step: 0,
            resets,
        });
        Ok(Res::JoinWorld(dm::JoinWorldResponse { specs: Some(specs) }))
    }

    async fn step(&mut self, r: dm::StepRequest) -> Result<dm::StepResponse, AppError> {
        settings::check_requested(&r.requested_observations)?;
        let app = self.app.clone();
        let resets = {
            let j = self.joined()?;
            app.world_resets(&j.seat.world)
        };
        let j = self.joined()?;
        let (id, token) = (j.seat.match_id.clone(), j.seat.token.clone());
        let reply = |j: &Joined, state, o, reward, discount| {
            let seen = observations::Seen {
                observation: o,
                reward,
                discount,
            };
            dm::StepResponse {
                state: state as i32,
                observations: observations::observations(
                    &r.requested_observations,
                    &seen,
                    &j.actions,
                ),
            }
        };
        if j.resets < resets {
            // Another connection reset the world: this agent's episode ended without an end.
            j.resets = resets;
            j.first = true;
            let o = app.observe(&id, Some(&token)).await?;
            return Ok(reply(
                j,
                dm::EnvironmentStateType::Interrupted,
                &o,
                0.0,
                1.0,
            ));
        }
        if j.first {
            let mut o = app.observe(&id, Some(&token)).await?;
            if o.done {
                o = match app.reset(&id, Some(&token)).await {
                    Ok(o) => o,
                    // The other seat started the episode and acted already.
                    Err(e) if e.code == ErrorCode::MovePending => {
                        app.observe(&id, Some(&token)).await?
                    }
                    Err(e) => return Err(e),
                };
            }
            j.first = false;
            j.step = o.step;
            return Ok(reply(j, dm::EnvironmentStateType::Running, &o, 0.0, 1.0));
        }
        let index = settings::action_index(&r.actions, j.actions.len())?.unwrap_or(0);
        let (action, expected) = (j.actions[index], j.step);
        let work = async move { app.step(&id, Some(&token), action, Some(expected)).await };
        let result = tokio::select! {
            r = detached(work) => r?,
            _ = self.stopping.wait() => return Err(shutting_down()),
            _ = self.tx.closed() => return Err(AppError::invalid(ErrorCode::Interrupted, "the client went away")),
        };
        let j = self.joined()?;
        let state = match result.outcome {
            Some(o) if o.kind == OutcomeKind::Truncated => dm::EnvironmentStateType::Interrupted,
            Some(_) => dm::EnvironmentStateType::Terminated,
            None if result.match_status.is_open() => dm::EnvironmentStateType::Running,
            // The match ended without the episode ending (a forfeit by timeouts).
            None => dm::EnvironmentStateType::Interrupted,
        };
        let discount = if state == dm::EnvironmentStateType::Terminated {
            0.0
        } else {
            1.0
        };
        j.first = state != dm::EnvironmentStateType::Running;
        j.step = result.observation.step;
        Ok(reply(
            j,
            state,
            &result.observation,
            result.reward,
            discount,
        ))
    }
}

/// A refused request, as the protocol carries it: the gRPC code of the unary call it
/// would have been, and our stable code at the start of the message. A world another
/// replica holds adds a `google.rpc.ErrorInfo` (reason `ELSEWHERE`) whose metadata name
/// the owner, under the keys of the gRPC metadata elsewhere.
fn rpc_status(e: &AppError) -> dm::google::rpc::Status {
    let s = status(e);
    let details = e
        .owner
        .as_deref()
        .map(|owner| {
            let metadata = [
                (OWNER_KEY, Some(&owner.replica)),
                (OWNER_HTTP_KEY, owner.http.as_ref()),
                (OWNER_GRPC_KEY, owner.grpc.as_ref()),
            ]
            .into_iter()
            .filter_map(|(k, v)| v.map(|v| (k.to_string(), v.clone())))
            .collect();
            let info = ErrorInfo {
                reason: "ELSEWHERE".into(),
                domain: "territory".into(),
                metadata,
            };
            prost_types::Any {
                type_url: "type.googleapis.com/google.rpc.ErrorInfo".into(),
                value: prost::Message::encode_to_vec(&info),
            }
        })
        .into_iter()
        .collect();
    dm::google::rpc::Status {
        code: s.code() as i32,
        message: s.message().to_string(),
        details,
    }
}

/// `google.rpc.ErrorInfo` (google/rpc/error_details.proto), the one detail we send.
#[derive(Clone, PartialEq, prost::Message)]
pub struct ErrorInfo {
    #[prost(string, tag = "1")]
    pub reason: String,
    #[prost(string, tag = "2")]
    pub domain: String,
    #[prost(map = "string, string", tag = "3")]
    pub metadata: std::collections::HashMap<String, String>,
}
