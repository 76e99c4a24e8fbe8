//! What a hostile or broken client sends, over the wire, and how the server refuses it:
//! each with its code and a short message that says what to fix, while what the client
//! had going on (a match, a world) goes on.

mod support;

use std::collections::HashMap;
use std::time::Duration;

use reqwest::Method;
use serde_json::json;
use tonic::codegen::http::uri::PathAndQuery;
use tonic::transport::Channel;
use tonic::{Code, Status};

use territory::grpc::dm_pb::{
    self as dm, environment_request::Payload as Req, environment_response::Payload as Res,
    tensor::Payload,
};
use territory::grpc::pb::{
    self, matches_client::MatchesClient, play_batch_request, play_request,
    policies_client::PoliciesClient,
};

use support::dm_env::Conn;
use support::*;

/// Bytes that no protobuf message decodes from (a varint of more than ten bytes).
fn not_protobuf() -> Vec<u8> {
    vec![0xff; 32]
}

async fn channel(server: &Server) -> Channel {
    Channel::from_shared(server.grpc.clone())
        .expect("uri")
        .connect()
        .await
        .expect("connect")
}

/// Sends `frames` as the raw messages of the stream call at `path`; returns how many
/// messages the server answered and the status the call ended with (OK when it ended
/// without one).
async fn raw_stream(server: &Server, path: &'static str, frames: Vec<Vec<u8>>) -> (usize, Status) {
    let mut grpc = tonic::client::Grpc::new(channel(server).await);
    grpc.ready().await.expect("ready");
    let request = tonic::Request::new(tokio_stream::iter(frames));
    let path = PathAndQuery::from_static(path);
    let mut stream = match grpc.streaming(request, path, RawCodec).await {
        Ok(response) => response.into_inner(),
        Err(s) => return (0, s),
    };
    let mut answered = 0;
    loop {
        let item = tokio::time::timeout(Duration::from_secs(10), stream.message())
            .await
            .expect("the call ends within 10 s");
        match item {
            Ok(Some(_)) => answered += 1,
            Ok(None) => return (answered, Status::new(Code::Ok, "")),
            Err(s) => return (answered, s),
        }
    }
}

/// A tournament with a remote entrant; returns its id and the entrant's token.
async fn tournament(server: &Server) -> (String, String) {
    let created = server
        .post(
            "/v1/tournaments",
            json!({
                "preset": "paper-6x6", "episodes": 1, "seed": 5,
                "move_deadline_ms": 1000, "grace_ms": 10_000,
                "entrants": [
                    {"name": "nash", "policy": "nash"},
                    {"name": "agent", "remote": true}
                ]
            }),
        )
        .await
        .ok(201);
    let token = created["entrants"]
        .as_array()
        .expect("entrants")
        .iter()
        .find(|e| e["name"] == "agent")
        .expect("the remote entrant")["token"]
        .as_str()
        .expect("a token")
        .to_string();
    (created["id"].as_str().expect("an id").to_string(), token)
}

/// A message that does not decode ends each of the four request
/// streams with INVALID_ARGUMENT and a message naming the type it should have been, as
/// the first message and after a good one.
#[tokio::test]
async fn a_message_that_is_not_protobuf_ends_every_stream_with_invalid_argument() {
    let server = spawn_server().await;
    let created = server.create(against_minimax_q(1)).await;
    let play_join = prost::Message::encode_to_vec(&pb::PlayRequest {
        seq: Some(1),
        request: Some(play_request::Request::Join(play_request::Join {
            match_id: created["id"].as_str().expect("an id").into(),
            token: token(&created, "invader"),
        })),
    });
    let batch_create = prost::Message::encode_to_vec(&pb::PlayBatchRequest {
        seq: Some(1),
        request: Some(play_batch_request::Request::Create(
            pb::CreateBatchRequest {
                role: pb::Role::Invader.into(),
                opponents: vec![DEFENDER.into()],
                num_matches: 2,
                ..Default::default()
            },
        )),
    });
    let (tid, entrant) = tournament(&server).await;
    let compete_join = prost::Message::encode_to_vec(&pb::CompeteRequest {
        kind: Some(pb::compete_request::Kind::Join(pb::CompeteJoin {
            tournament_id: tid,
            token: entrant,
        })),
    });
    let create_world = prost::Message::encode_to_vec(&dm::EnvironmentRequest {
        payload: Some(Req::CreateWorld(dm::CreateWorldRequest {
            settings: HashMap::new(),
        })),
    });
    let streams: [(&'static str, &str, Vec<u8>); 4] = [
        ("/territory.v1.Matches/Play", "PlayRequest", play_join),
        (
            "/territory.v1.Batches/PlayBatch",
            "PlayBatchRequest",
            batch_create,
        ),
        (
            "/territory.v1.Tournaments/Compete",
            "CompeteRequest",
            compete_join,
        ),
        (
            "/dm_env_rpc.v1.Environment/Process",
            "EnvironmentRequest",
            create_world,
        ),
    ];
    for (path, expected, good) in streams {
        for frames in [vec![not_protobuf()], vec![good.clone(), not_protobuf()]] {
            let after_good = frames.len() > 1;
            let (answered, s) = raw_stream(&server, path, frames).await;
            assert_eq!(
                s.code(),
                Code::InvalidArgument,
                "{path} (after a good message: {after_good}): {s:?}"
            );
            assert!(
                s.message().contains("could not be decoded") && s.message().contains(expected),
                "{path}: {s:?}"
            );
            assert_eq!(
                s.metadata()
                    .get("x-error-code")
                    .map(|v| v.to_str().unwrap()),
                Some("invalid_request"),
                "{path}: {s:?}"
            );
            assert!(
                !after_good || answered >= 1,
                "{path}: the good message is answered"
            );
        }
    }
    // The match the Play stream joined goes on.
    let id = created["id"].as_str().expect("an id");
    server.step(id, &token(&created, "invader"), "right").await;
    server.stop().await;
}

/// An error about a 60 KB input echoes a few hundred bytes of it,
/// keeps the advice that ends the message, and has the status and code it always had.
#[tokio::test]
async fn an_error_echoes_a_few_hundred_bytes_of_a_long_input() {
    let server = spawn_server().await;
    let long = "x".repeat(60_000);
    let short = |m: &str| {
        assert!(m.len() < 1024, "{} bytes: {m:.300}", m.len());
        assert!(m.contains("bytes cut"), "{m}");
    };
    let mut wrong_type = against_minimax_q(1);
    wrong_type["seed"] = json!(long);
    let m = server
        .post("/v1/matches", wrong_type)
        .await
        .error(400, "invalid_request");
    short(&m);
    let mut unknown = against_minimax_q(1);
    unknown["preset"] = json!(long);
    short(
        &server
            .post("/v1/matches", unknown)
            .await
            .error(400, "unknown_preset"),
    );
    let m = server
        .get(&format!("/v1/policies/{long}"))
        .await
        .error(404, "policy_not_found");
    short(&m);
    assert!(m.ends_with("lists them)"), "the advice survives: {m}");

    let mut policies = PoliciesClient::new(channel(&server).await);
    let s = policies
        .get_policy(pb::GetPolicyRequest {
            policy: long.clone(),
        })
        .await
        .expect_err("no such policy");
    assert_eq!(s.code(), Code::NotFound, "{s:?}");
    assert_eq!(
        s.metadata().get("x-error-code").unwrap(),
        "policy_not_found"
    );
    short(s.message());
    let mut matches = MatchesClient::new(channel(&server).await);
    let s = matches
        .create_match(pb::CreateMatchRequest {
            game: Some(pb::GameSelector {
                game: Some(pb::game_selector::Game::Preset("paper-6x6".into())),
            }),
            invader: Some(pb::Seat {
                kind: Some(pb::seat::Kind::Remote(pb::seat::Remote {})),
            }),
            defender: Some(pb::Seat {
                kind: Some(pb::seat::Kind::Policy(long.clone())),
            }),
            seed: Some(1),
            ..Default::default()
        })
        .await
        .expect_err("no such policy");
    assert_eq!(s.code(), Code::NotFound, "{s:?}");
    assert_eq!(
        s.metadata().get("x-error-code").unwrap(),
        "policy_not_found"
    );
    short(s.message());
    server.stop().await;
}

/// What this file asks of a dm_env_rpc connection ([`support::dm_env::Conn`]).
impl Conn {
    /// The error of a refused request: its stable code and its message.
    async fn refused(&mut self, payload: Req) -> (String, String) {
        match self.send(payload).await {
            Res::Error(s) => {
                assert_eq!(s.code, Code::InvalidArgument as i32, "{s:?}");
                let code = s.message.split(':').next().unwrap_or_default().to_string();
                (code, s.message)
            }
            other => panic!("expected an error, got {other:?}"),
        }
    }

    async fn step(&mut self, action: dm::Tensor) -> Res {
        self.send(Req::Step(dm::StepRequest {
            actions: HashMap::from([(1, action)]),
            requested_observations: vec![4],
        }))
        .await
    }
}

fn tensor(payload: Payload, shape: Vec<i32>) -> dm::Tensor {
    dm::Tensor {
        payload: Some(payload),
        shape,
    }
}

fn int32s(v: Vec<i32>) -> Payload {
    Payload::Int32s(dm::tensor::Int32Array { array: v })
}

/// An action whose shape disagrees with its payload, or is not the
/// scalar the spec says, is refused with a message naming the shape and the payload's
/// length, and the world goes on; so is a setting that is not one value.
#[tokio::test]
async fn a_dm_env_tensor_whose_shape_disagrees_with_its_payload_is_refused() {
    let server = spawn_server().await;
    let mut conn = Conn::open(&server).await;
    let broadcast_seed = HashMap::from([(
        "seed".to_string(),
        tensor(
            Payload::Int64s(dm::tensor::Int64Array { array: vec![7] }),
            vec![3],
        ),
    )]);
    let (code, message) = conn
        .refused(Req::CreateWorld(dm::CreateWorldRequest {
            settings: broadcast_seed,
        }))
        .await;
    assert_eq!(code, "invalid_setting");
    assert!(
        message.contains("[3]") && message.contains("1 value"),
        "{message}"
    );
    let world = match conn
        .send(Req::CreateWorld(dm::CreateWorldRequest {
            settings: HashMap::new(),
        }))
        .await
    {
        Res::CreateWorld(r) => r.world_name,
        other => panic!("CreateWorld: {other:?}"),
    };
    match conn
        .send(Req::JoinWorld(dm::JoinWorldRequest {
            world_name: world,
            settings: HashMap::new(),
        }))
        .await
    {
        Res::JoinWorld(_) => {}
        other => panic!("JoinWorld: {other:?}"),
    }
    // The first step of an episode ignores its action.
    assert!(matches!(
        conn.step(tensor(int32s(vec![0]), vec![])).await,
        Res::Step(_)
    ));
    for (action, shape, values) in [
        (tensor(int32s(vec![3]), vec![3]), "[3]", "1 value"),
        (tensor(int32s(vec![3, 3]), vec![]), "[]", "2 values"),
        (
            tensor(int32s(vec![3, 3, 3]), vec![2, 2]),
            "[2, 2]",
            "3 values",
        ),
        (
            tensor(int32s(vec![3, 3]), vec![-1, -1]),
            "[-1, -1]",
            "2 values",
        ),
    ] {
        let (code, message) = conn
            .refused(Req::Step(dm::StepRequest {
                actions: HashMap::from([(1, action)]),
                requested_observations: vec![],
            }))
            .await;
        assert_eq!(code, "invalid_tensor", "{message}");
        assert!(
            message.contains(shape) && message.contains(values),
            "names {shape} and {values}: {message}"
        );
    }
    match conn.step(tensor(int32s(vec![3]), vec![])).await {
        Res::Step(r) => assert_ne!(
            r.state,
            dm::EnvironmentStateType::InvalidEnvironmentState as i32
        ),
        other => panic!("a good step after the refused ones: {other:?}"),
    }
    server.stop().await;
}

/// An `Authorization` header (REST) or metadata (gRPC) that is not
/// `Bearer <token>` is 401 / UNAUTHENTICATED `bad_authorization`; none, or `Bearer` with
/// no token, is `missing_token`.
#[tokio::test]
async fn an_authorization_that_is_not_bearer_is_bad_authorization_on_both_transports() {
    let server = spawn_server().await;
    let created = server.create(against_minimax_q(1)).await;
    let id = created["id"].as_str().expect("an id").to_string();
    let reset = format!("{}/v1/matches/{id}/reset", server.base);
    for header in ["Basic dXNlcjpwYXNz", "Token abc", "abc"] {
        let r = exchange(
            server
                .client
                .post(&reset)
                .header(reqwest::header::AUTHORIZATION, header),
        )
        .await;
        let m = r.error(401, "bad_authorization");
        assert!(m.contains("Bearer <token>"), "{header:?}: {m}");
    }
    server
        .send(
            Method::POST,
            &format!("/v1/matches/{id}/reset"),
            None,
            Body::None,
        )
        .await
        .error(401, "missing_token");

    let mut matches = MatchesClient::new(channel(&server).await);
    for header in ["Basic dXNlcjpwYXNz", "Token abc", "abc"] {
        let mut request = tonic::Request::new(pb::ResetRequest {
            match_id: id.clone(),
        });
        request
            .metadata_mut()
            .insert("authorization", header.parse().expect("metadata"));
        let s = matches.reset(request).await.expect_err("refused");
        assert_eq!(s.code(), Code::Unauthenticated, "{header:?}: {s:?}");
        assert_eq!(
            s.metadata().get("x-error-code").unwrap(),
            "bad_authorization",
            "{header:?}: {s:?}"
        );
        assert!(s.message().contains("Bearer <token>"), "{s:?}");
    }
    let s = matches
        .reset(pb::ResetRequest {
            match_id: id.clone(),
        })
        .await
        .expect_err("refused");
    assert_eq!(s.metadata().get("x-error-code").unwrap(), "missing_token");
    // The match is unharmed.
    server.step(&id, &token(&created, "invader"), "right").await;
    server.stop().await;
}
