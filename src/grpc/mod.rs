//! The gRPC front end (tonic): the `territory.v1` services of `proto/territory/v1`,
//! DeepMind's `dm_env_rpc.v1.Environment` ([`dm_env`]), `grpc.health.v1` and server
//! reflection. A thin adapter over [`crate::app`]: each method
//! converts its prost message to the use case's types ([`convert`]), calls the same
//! [`App`] method the REST front end calls, and converts the answer back; errors map to a
//! `Status` in one place ([`error`]). No game logic lives here.
//!
//! Streams (`WatchTraining`, `Play`, `PlayBatch`, `WatchTournament`, `Compete`) are answered by a spawned task feeding an mpsc
//! channel, so a client that goes away is noticed when a send fails; every such task also
//! ends when the server starts to shut down, so graceful shutdown never waits on an
//! agent that keeps its stream open.

mod batches;
mod convert;
mod count;
mod dm_env;
pub use dm_env::ErrorInfo;
mod error;
mod games;
mod health_only;
mod matches;
mod play;
mod policies;
mod tournaments;
mod trainings;

use std::future::Future;
use std::time::Duration;

use tokio::net::TcpListener;
use tokio::sync::watch;
use tonic::transport::Server;

use crate::app::App;
pub(crate) use crate::app::detached;

/// The generated messages, clients and servers of `territory.v1`.
#[allow(missing_docs, clippy::all, clippy::pedantic)]
pub mod pb {
    tonic::include_proto!("territory.v1");

    /// The encoded descriptor set of `territory.v1`, as server reflection serves it.
    pub const FILE_DESCRIPTOR_SET: &[u8] =
        tonic::include_file_descriptor_set!("territory_descriptor");
}

/// What the server reads from the bytes of one request message of a stream (`Play`,
/// `Compete`, `PlayBatch`, dm_env_rpc's `Process`): the protobuf decoding the streams do
/// and the reading the handlers do, with the same functions (the conversion of an action,
/// of a batch's `create`, of dm_env_rpc's settings and tensors). The fuzz targets in
/// `fuzz/` drive these.
#[doc(hidden)]
pub mod inbound {
    use prost::Message as _;

    use super::convert;
    use super::dm_env::settings;
    use super::dm_pb::{self, environment_request::Payload as Req};
    use super::pb::{self, compete_request, play_batch_request, play_request};
    use crate::app::CreateBatch;
    use crate::game::Action;

    /// One `Play` request: its action when it is an `act`.
    pub fn play(bytes: &[u8]) -> Result<Option<Action>, String> {
        let request = pb::PlayRequest::decode(bytes).map_err(|e| e.to_string())?;
        match request.request {
            Some(play_request::Request::Act(act)) => convert::action(act.action)
                .map(Some)
                .map_err(|e| e.to_string()),
            _ => Ok(None),
        }
    }

    /// One `Compete` request: its action when it is a `move`.
    pub fn compete(bytes: &[u8]) -> Result<Option<Action>, String> {
        let request = pb::CompeteRequest::decode(bytes).map_err(|e| e.to_string())?;
        match request.kind {
            Some(compete_request::Kind::Move(m)) => convert::action(m.action)
                .map(Some)
                .map_err(|e| e.to_string()),
            _ => Ok(None),
        }
    }

    /// One `PlayBatch` request: a `create` read into the use case's request as the
    /// session reads it (its game spec included). The other requests carry only what the
    /// use case checks against the open batch.
    pub fn play_batch(bytes: &[u8]) -> Result<(), String> {
        let request = pb::PlayBatchRequest::decode(bytes).map_err(|e| e.to_string())?;
        match request.request {
            Some(play_batch_request::Request::Create(c)) => CreateBatch::try_from(c)
                .map(|_| ())
                .map_err(|e| e.to_string()),
            _ => Ok(()),
        }
    }

    /// One dm_env_rpc `EnvironmentRequest`: its settings, requested observations and
    /// action read as the session reads them (the action for a seat of five actions, then
    /// of fewer, down to the first that refuses it).
    pub fn dm_env(bytes: &[u8]) -> Result<(), String> {
        let request = dm_pb::EnvironmentRequest::decode(bytes).map_err(|e| e.to_string())?;
        let read = match request.payload {
            Some(Req::CreateWorld(r)) => settings::create_settings(&r.settings).map(|_| ()),
            Some(Req::JoinWorld(r)) => settings::join_settings(&r.settings).map(|_| ()),
            Some(Req::Step(r)) => {
                settings::check_requested(&r.requested_observations).and_then(|()| {
                    (1..=Action::ALL.len())
                        .rev()
                        .try_for_each(|n| settings::action_index(&r.actions, n).map(|_| ()))
                })
            }
            Some(Req::Reset(r)) => settings::no_settings("Reset", &r.settings),
            Some(Req::ResetWorld(r)) => settings::no_settings("ResetWorld", &r.settings),
            _ => Ok(()),
        };
        read.map_err(|e| e.to_string())
    }

    #[cfg(test)]
    mod tests {
        use std::collections::HashMap;

        use super::*;
        use crate::grpc::dm_env::observations;
        use crate::grpc::dm_pb::tensor::{Int32Array, Payload};

        #[test]
        fn a_batch_create_is_read_with_its_game() {
            let create = |game_json: &str| {
                pb::PlayBatchRequest {
                    seq: None,
                    request: Some(play_batch_request::Request::Create(
                        pb::CreateBatchRequest {
                            game: Some(pb::GameSelector {
                                game: Some(pb::game_selector::Game::GameJson(game_json.into())),
                            }),
                            role: pb::Role::Invader.into(),
                            ..Default::default()
                        },
                    )),
                }
                .encode_to_vec()
            };
            let spec = r#"{"width":3,"height":3,"territory":[2,2],"invader_start":[0,0],"defender_start":"random"}"#;
            assert_eq!(play_batch(&create(spec)), Ok(()));
            let refused = play_batch(&create("{\"width\": 0}")).expect_err("refused");
            assert!(refused.starts_with("invalid_spec"), "{refused}");
        }

        #[test]
        fn a_dm_env_action_is_read_with_its_shape() {
            let step = |shape: Vec<i32>| {
                let action = dm_pb::Tensor {
                    payload: Some(Payload::Int32s(Int32Array { array: vec![1] })),
                    shape,
                };
                dm_pb::EnvironmentRequest {
                    payload: Some(Req::Step(dm_pb::StepRequest {
                        actions: HashMap::from([(observations::ACTION, action)]),
                        requested_observations: vec![1],
                    })),
                }
                .encode_to_vec()
            };
            assert_eq!(
                dm_env(&step(vec![])),
                Err("invalid_tensor: `action` must be between 0 and 0, got 1".into())
            );
            let refused = dm_env(&step(vec![3])).expect_err("refused");
            assert!(refused.contains("shape [3]"), "{refused}");
        }
    }
}

/// The generated messages and server of DeepMind's `dm_env_rpc.v1` (vendored from its
/// release 1.1.6) and the `google.rpc.Status` it carries errors in.
#[allow(missing_docs, clippy::all, clippy::pedantic)]
pub mod dm_pb {
    /// `dm_env_rpc.v1`.
    pub mod dm_env_rpc {
        /// `dm_env_rpc.v1`.
        pub mod v1 {
            tonic::include_proto!("dm_env_rpc.v1");
        }
    }
    /// `google.rpc`.
    pub mod google {
        /// `google.rpc`.
        pub mod rpc {
            tonic::include_proto!("google.rpc");
        }
    }
    pub use dm_env_rpc::v1::*;

    /// The encoded descriptor set of `dm_env_rpc.v1`, as server reflection serves it.
    pub const FILE_DESCRIPTOR_SET: &[u8] =
        tonic::include_file_descriptor_set!("dm_env_rpc_descriptor");
}

/// How long a long-lived stream (`Play`, `PlayBatch`, `Compete`) may stay open before its
/// first message (`join`, `create`): a stream that never joins is ended with
/// `INVALID_ARGUMENT` (`join_first`), so idle streams cannot pile up.
pub const JOIN_TIMEOUT: Duration = Duration::from_secs(10);

/// Streams one HTTP/2 connection may have open at once (`SETTINGS_MAX_CONCURRENT_STREAMS`);
/// a client past it waits for a slot, as HTTP/2 says.
pub const MAX_STREAMS_PER_CONNECTION: u32 = 256;

/// The refusal of a stream whose first message (`what`) did not come within
/// [`JOIN_TIMEOUT`].
pub(crate) fn no_join_in_time(what: &str) -> crate::app::AppError {
    crate::app::AppError::invalid(
        crate::app::ErrorCode::JoinFirst,
        format!(
            "no `{what}` within {} s of the stream's start; send it first",
            JOIN_TIMEOUT.as_secs()
        ),
    )
}

use dm_pb::environment_server::EnvironmentServer;
use pb::batches_server::BatchesServer;
use pb::games_server::GamesServer;
use pb::matches_server::MatchesServer;
use pb::policies_server::PoliciesServer;
use pb::tournaments_server::TournamentsServer;
use pb::trainings_server::TrainingsServer;

/// The largest request the Policies service accepts (an uploaded policy document of a
/// large game runs to tens of megabytes); the other services keep tonic's 4 MiB.
const MAX_POLICY_REQUEST_BYTES: usize = 64 << 20;

/// A signal that resolves once the server starts to shut down (or stopped altogether).
#[derive(Clone)]
pub(crate) struct Stopping(watch::Receiver<bool>);

impl Stopping {
    /// Resolves when shutdown has begun.
    pub(crate) async fn wait(&mut self) {
        // An error means the sender is gone, which only happens once serving has ended.
        let _ = self.0.wait_for(|stopping| *stopping).await;
    }
}

/// Serves every `territory.v1` service, health and reflection on `listener` until
/// `shutdown` resolves; then refuses new calls, ends open streams with UNAVAILABLE and
/// waits for in-flight unary calls to finish.
pub async fn serve(
    listener: TcpListener,
    app: App,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), tonic::transport::Error> {
    let (health, health_service) = tonic_health::server::health_reporter();
    let names = [
        <GamesServer<games::GamesService> as tonic::server::NamedService>::NAME,
        <PoliciesServer<policies::PoliciesService> as tonic::server::NamedService>::NAME,
        <TrainingsServer<trainings::TrainingsService> as tonic::server::NamedService>::NAME,
        <MatchesServer<matches::MatchesService> as tonic::server::NamedService>::NAME,
        <BatchesServer<batches::BatchesService> as tonic::server::NamedService>::NAME,
        <TournamentsServer<tournaments::TournamentsService> as tonic::server::NamedService>::NAME,
        <EnvironmentServer<dm_env::EnvironmentService> as tonic::server::NamedService>::NAME,
    ];
    for name in names {
        health
            .set_service_status(name, tonic_health::ServingStatus::Serving)
            .await;
    }
    let reflection = || {
        tonic_reflection::server::Builder::configure()
            .register_encoded_file_descriptor_set(pb::FILE_DESCRIPTOR_SET)
            .register_encoded_file_descriptor_set(dm_pb::FILE_DESCRIPTOR_SET)
            .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
    };
    // The descriptor sets are compiled into the binary; a failure here is a build bug.
    let reflection_v1 = reflection()
        .build_v1()
        .expect("the compiled descriptor sets are valid");
    let reflection_v1alpha = reflection()
        .build_v1alpha()
        .expect("the compiled descriptor sets are valid");

    let (stop_tx, stop_rx) = watch::channel(false);
    let stopping = Stopping(stop_rx);
    let signal = async move {
        shutdown.await;
        for name in names.into_iter().chain([""]) {
            health
                .set_service_status(name, tonic_health::ServingStatus::NotServing)
                .await;
        }
        let _ = stop_tx.send(true);
        tracing::info!("gRPC: shutting down, ending open streams");
    };

    // Every connection counted, with Nagle's algorithm off (agents exchange small frames
    // in lock step), which tonic's own `tcp_nodelay` cannot do for a listener we hand it.
    let incoming = crate::net::Incoming::new(listener, app.connections().clone());

    Server::builder()
        .layer(count::CountLayer::new(app.clone(), served_methods()))
        .layer(health_only::HealthOnlyLayer::new(app.connections().clone()))
        // Notice agents whose connection died without a reset.
        .http2_keepalive_interval(Some(Duration::from_secs(30)))
        .http2_keepalive_timeout(Some(Duration::from_secs(10)))
        .max_concurrent_streams(Some(MAX_STREAMS_PER_CONNECTION))
        .add_service(health_service)
        .add_service(reflection_v1)
        .add_service(reflection_v1alpha)
        .add_service(GamesServer::new(games::GamesService::new(app.clone())))
        .add_service(
            PoliciesServer::new(policies::PoliciesService::new(app.clone()))
                .max_decoding_message_size(MAX_POLICY_REQUEST_BYTES),
        )
        .add_service(TrainingsServer::new(trainings::TrainingsService::new(
            app.clone(),
            stopping.clone(),
        )))
        .add_service(TournamentsServer::new(
            tournaments::TournamentsService::new(app.clone(), stopping.clone()),
        ))
        .add_service(EnvironmentServer::new(dm_env::EnvironmentService::new(
            app.clone(),
            stopping.clone(),
        )))
        .add_service(BatchesServer::new(batches::BatchesService::new(
            app.clone(),
            stopping.clone(),
        )))
        .add_service(MatchesServer::new(matches::MatchesService::new(
            app, stopping,
        )))
        .serve_with_incoming_shutdown(incoming, signal)
        .await
}

/// Every `/package.Service/Method` path this server answers: the methods of the compiled
/// descriptor sets (ours, health, reflection).
fn served_methods() -> Vec<String> {
    use prost::Message as _;
    [
        pb::FILE_DESCRIPTOR_SET,
        dm_pb::FILE_DESCRIPTOR_SET,
        tonic_health::pb::FILE_DESCRIPTOR_SET,
        tonic_reflection::pb::v1::FILE_DESCRIPTOR_SET,
        tonic_reflection::pb::v1alpha::FILE_DESCRIPTOR_SET,
    ]
    .into_iter()
    .flat_map(|bytes| {
        prost_types::FileDescriptorSet::decode(bytes)
            .expect("the compiled descriptor sets decode")
            .file
    })
    .flat_map(|file| {
        let package = file.package().to_string();
        file.service.into_iter().flat_map(move |service| {
            let prefix = format!("/{package}.{}/", service.name());
            service
                .method
                .into_iter()
                .map(move |m| format!("{prefix}{}", m.name()))
        })
    })
    .collect()
}
