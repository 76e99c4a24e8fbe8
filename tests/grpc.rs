//! The gRPC front end over the wire: the real server (`server::run`, REST and gRPC on
//! `127.0.0.1:0`, started by `support`) over a copy of the template SQLite database per
//! test, driven through the generated stubs.

mod support;

use std::time::Duration;

use tokio::sync::mpsc;
use tokio_stream::StreamExt as _;
use tokio_stream::wrappers::ReceiverStream;
use tonic::transport::Channel;
use tonic::{Code, Request, Status, Streaming};

use territory::app::{App, AppConfig, CreateMatch, GameInput, SeatRequest};
use territory::grpc::pb::{
    self, compete_request, compete_response, matches_client::MatchesClient, play_request,
    play_response, tournaments_client::TournamentsClient,
};

use support::{DEFENDER, Server, action_name, invader_move, sensible, spawn_server_with};

// ----- the server -----

/// A server with the default configuration, the per-address limits included.
async fn spawn_server() -> Server {
    support::spawn_server_with(AppConfig::default()).await
}

// ----- helpers -----

fn authed<T>(message: T, token: &str) -> Request<T> {
    let mut r = Request::new(message);
    r.metadata_mut().insert(
        "authorization",
        format!("Bearer {token}").parse().expect("ascii"),
    );
    r
}

/// Checks a failed call's code and its stable error code (message prefix and metadata).
#[track_caller]
fn check_error(s: &Status, code: Code, error_code: &str) {
    assert_eq!(s.code(), code, "{s:?}");
    assert!(
        s.message().starts_with(&format!("{error_code}: ")),
        "message {:?} should start with {error_code}",
        s.message()
    );
    assert_eq!(
        s.metadata()
            .get("x-error-code")
            .map(|v| v.to_str().unwrap()),
        Some(error_code),
        "{s:?}"
    );
}

fn preset(name: &str) -> Option<pb::GameSelector> {
    Some(pb::GameSelector {
        game: Some(pb::game_selector::Game::Preset(name.into())),
    })
}

fn remote() -> Option<pb::Seat> {
    Some(pb::Seat {
        kind: Some(pb::seat::Kind::Remote(pb::seat::Remote {})),
    })
}

fn policy_seat(name: &str) -> Option<pb::Seat> {
    Some(pb::Seat {
        kind: Some(pb::seat::Kind::Policy(name.into())),
    })
}

/// A remote invader against the minimax-Q defender of paper-6x6.
fn against_minimax_q(seed: u64) -> pb::CreateMatchRequest {
    pb::CreateMatchRequest {
        game: preset("paper-6x6"),
        invader: remote(),
        defender: policy_seat(DEFENDER),
        seed: Some(seed),
        move_deadline_ms: None,
        reproducible: false,
    }
}

/// Creates a match; returns its id and the first remote seat's token and observation.
async fn create(
    client: &mut MatchesClient<Channel>,
    req: pb::CreateMatchRequest,
) -> (String, String, pb::Observation) {
    let created = client.create_match(req).await.expect("create").into_inner();
    let token = created.seats[0].token.clone();
    (created.id, token, created.observation.expect("observation"))
}

/// One joint move as seen by the invader: (invader, defender, outcome kind, distance).
type Move = (i32, i32, Option<(i32, u32)>);

fn move_of(r: &pb::StepResult) -> Move {
    let a = r.actions.unwrap();
    (
        a.invader,
        a.defender,
        r.outcome.map(|o| (o.kind, o.distance)),
    )
}

/// Plays one episode with unary Step calls; returns its moves.
async fn play_episode_unary(
    client: &mut MatchesClient<Channel>,
    id: &str,
    token: &str,
    mut obs: pb::Observation,
) -> Vec<Move> {
    let mut moves = Vec::new();
    loop {
        let step = obs.step;
        let req = pb::StepRequest {
            match_id: id.into(),
            action: invader_move(&obs) as i32,
            expected_step: Some(step),
        };
        let r = client
            .step(authed(req, token))
            .await
            .expect("step")
            .into_inner()
            .result
            .expect("result");
        moves.push(move_of(&r));
        obs = r.observation.expect("observation");
        assert_eq!(obs.step, step + 1);
        if r.done {
            assert!(r.outcome.is_some(), "a finished episode says how it ended");
            return moves;
        }
        assert!(moves.len() < 300, "the episode ends");
    }
}

/// Plays one episode through the use-case layer directly; returns its moves.
async fn play_episode_in_process(app: &App, id: &str, token: &str) -> Vec<Move> {
    let mut obs = pb::Observation::from(app.observe(id, Some(token)).await.expect("observe"));
    let mut moves = Vec::new();
    loop {
        let action: territory::game::Action =
            action_name(invader_move(&obs) as i32).parse().unwrap();
        let r = pb::StepResult::from(
            app.step(id, Some(token), action, Some(obs.step))
                .await
                .expect("in-process step"),
        );
        moves.push(move_of(&r));
        obs = r.observation.unwrap();
        if r.done {
            return moves;
        }
    }
}

/// A Play stream as a client holds it.
struct Play {
    tx: mpsc::Sender<pb::PlayRequest>,
    rx: Streaming<pb::PlayResponse>,
}

impl Play {
    /// Opens a Play call, with the token in the `authorization` metadata when given.
    async fn open(server: &Server, metadata_token: Option<&str>) -> Play {
        let (tx, outbound) = mpsc::channel(64);
        let mut req = Request::new(ReceiverStream::new(outbound));
        if let Some(t) = metadata_token {
            req.metadata_mut()
                .insert("authorization", format!("Bearer {t}").parse().unwrap());
        }
        let rx = server
            .matches()
            .await
            .play(req)
            .await
            .expect("play")
            .into_inner();
        Play { tx, rx }
    }

    async fn send(&self, seq: u64, request: play_request::Request) {
        self.tx
            .send(pb::PlayRequest {
                seq: Some(seq),
                request: Some(request),
            })
            .await
            .expect("the stream is open");
    }

    async fn recv(&mut self) -> Result<Option<pb::PlayResponse>, Status> {
        tokio::time::timeout(Duration::from_secs(10), self.rx.message())
            .await
            .expect("a response within 10 s")
    }

    /// Sends one request and reads its answer, which must echo `seq`.
    async fn call(&mut self, seq: u64, request: play_request::Request) -> play_response::Response {
        self.send(seq, request).await;
        let r = self.recv().await.expect("ok").expect("a response");
        assert_eq!(r.seq, Some(seq), "responses come in order");
        r.response.expect("a response body")
    }

    async fn join(&mut self, match_id: &str, token: &str) -> play_response::Joined {
        let join = play_request::Request::Join(play_request::Join {
            match_id: match_id.into(),
            token: token.into(),
        });
        match self.call(0, join).await {
            play_response::Response::Joined(j) => j,
            other => panic!("expected joined, got {other:?}"),
        }
    }
}

fn act(action: pb::Action) -> play_request::Request {
    play_request::Request::Act(play_request::Act {
        action: action as i32,
        expected_step: None,
    })
}

/// Plays one episode over a joined Play stream; returns its moves.
async fn play_episode_stream(
    play: &mut Play,
    mut obs: pb::Observation,
    seq: &mut u64,
) -> Vec<Move> {
    let mut moves = Vec::new();
    loop {
        *seq += 1;
        let r = match play.call(*seq, act(invader_move(&obs))).await {
            play_response::Response::Step(r) => r,
            other => panic!("expected a step result, got {other:?}"),
        };
        moves.push(move_of(&r));
        obs = r.observation.unwrap();
        if r.done {
            return moves;
        }
    }
}

fn replay_moves(episode: &pb::Episode) -> Vec<(i32, i32)> {
    episode
        .moves
        .iter()
        .map(|m| (m.invader, m.defender))
        .collect()
}

fn joint(moves: &[Move]) -> Vec<(i32, i32)> {
    moves.iter().map(|m| (m.0, m.1)).collect()
}

// ----- tests -----

#[tokio::test]
async fn presets_and_solutions_round_trip() {
    let server = spawn_server().await;
    let mut games = server.games().await;

    let presets = games
        .list_presets(pb::ListPresetsRequest {})
        .await
        .unwrap()
        .into_inner()
        .presets;
    let names: Vec<&str> = presets.iter().map(|p| p.name.as_str()).collect();
    assert_eq!(names, ["paper-2x2", "paper-6x6"]);
    for p in &presets {
        let spec: serde_json::Value = serde_json::from_str(&p.game_json).unwrap();
        assert!(spec["width"].is_u64(), "{spec}");
        let got = games
            .get_preset(pb::GetPresetRequest {
                name: p.name.clone(),
            })
            .await
            .unwrap()
            .into_inner()
            .preset
            .unwrap();
        assert_eq!(&got, p);
    }
    let e = games
        .get_preset(pb::GetPresetRequest {
            name: "nope".into(),
        })
        .await
        .unwrap_err();
    check_error(&e, Code::NotFound, "unknown_preset");

    let solution = games
        .get_solution(pb::GetSolutionRequest {
            game: preset("paper-2x2"),
        })
        .await
        .unwrap()
        .into_inner()
        .solution
        .unwrap();
    assert_eq!(solution.game_name, "paper-2x2");
    assert!(solution.value.is_finite());
    assert_eq!(solution.invader_value, -solution.value);
    let start = solution
        .defender_policy
        .expect("a fixed start has a start policy");
    let total: f64 = start.actions.iter().map(|a| a.probability).sum();
    assert!((total - 1.0).abs() < 1e-9, "{start:?}");
    assert!(
        start
            .actions
            .iter()
            .all(|a| [pb::Action::Up as i32, pb::Action::Left as i32].contains(&a.action))
    );

    // A spec as JSON text.
    let custom = games
        .get_solution(pb::GetSolutionRequest {
            game: Some(pb::GameSelector {
                game: Some(pb::game_selector::Game::GameJson(
                    r#"{"width":3,"height":3,"territory":[2,2],"invader_start":[0,0],"defender_start":[2,0]}"#.into(),
                )),
            }),
        })
        .await
        .unwrap()
        .into_inner()
        .solution
        .unwrap();
    assert_eq!(custom.game_name, "custom");
    assert!(custom.states > 0);

    let e = games
        .get_solution(pb::GetSolutionRequest {
            game: preset("nope"),
        })
        .await
        .unwrap_err();
    check_error(&e, Code::InvalidArgument, "unknown_preset");
    // No game is the default preset's, as `POST /v1/solutions` with `{}` is.
    let solution = games
        .get_solution(pb::GetSolutionRequest { game: None })
        .await
        .unwrap()
        .into_inner()
        .solution
        .unwrap();
    assert_eq!(solution.game_name, territory::app::defaults::PRESET);
    server.stop().await;
}

#[tokio::test]
async fn policies_round_trip() {
    let server = spawn_server().await;
    let mut policies = server.policies().await;

    let list = policies
        .list_policies(pb::ListPoliciesRequest {})
        .await
        .unwrap()
        .into_inner()
        .policies;
    let reference = list
        .iter()
        .find(|p| p.name == DEFENDER)
        .expect("the reference minimax-Q defender");
    assert_eq!(reference.role, pb::Role::Defender as i32);
    assert_eq!(reference.game, "paper-6x6");
    assert_eq!(reference.algorithm, "minimax-q");
    assert!(reference.reference);
    assert!(reference.exploitability.is_some_and(|e| e >= -1e-9));
    assert!(
        serde_json::from_str::<serde_json::Value>(&reference.params_json)
            .unwrap()
            .is_object()
    );

    for key in [reference.name.clone(), reference.id.clone()] {
        let got = policies
            .get_policy(pb::GetPolicyRequest { policy: key })
            .await
            .unwrap()
            .into_inner();
        assert_eq!(got.policy.as_ref(), Some(reference));
        let doc: serde_json::Value = serde_json::from_str(&got.document_json).unwrap();
        assert!(doc.is_object());
    }
    let e = policies
        .get_policy(pb::GetPolicyRequest {
            policy: "no/such/policy".into(),
        })
        .await
        .unwrap_err();
    check_error(&e, Code::NotFound, "policy_not_found");

    // Upload the reference document under a new name.
    let document = policies
        .get_policy(pb::GetPolicyRequest {
            policy: DEFENDER.into(),
        })
        .await
        .unwrap()
        .into_inner()
        .document_json;
    let upload = pb::UploadPolicyRequest {
        name: "mine/defender".into(),
        document_json: document.clone(),
    };
    let uploaded = policies
        .upload_policy(upload.clone())
        .await
        .unwrap()
        .into_inner()
        .policy
        .unwrap();
    assert_eq!(uploaded.name, "mine/defender");
    assert!(!uploaded.reference);
    assert_eq!(uploaded.hash, reference.hash);
    let e = policies.upload_policy(upload).await.unwrap_err();
    check_error(&e, Code::AlreadyExists, "policy_exists");
    let e = policies
        .upload_policy(pb::UploadPolicyRequest {
            name: "broken".into(),
            document_json: "{".into(),
        })
        .await
        .unwrap_err();
    check_error(&e, Code::InvalidArgument, "invalid_policy");
    let list = policies
        .list_policies(pb::ListPoliciesRequest {})
        .await
        .unwrap()
        .into_inner()
        .policies;
    assert!(list.iter().any(|p| p.id == uploaded.id));
    server.stop().await;
}

#[tokio::test]
async fn an_admin_token_guards_uploads_and_trainings() {
    let server = spawn_server_with(AppConfig {
        admin_token: Some("s3cret".into()),
        ..AppConfig::default()
    })
    .await;
    let mut policies = server.policies().await;
    let document = policies
        .get_policy(pb::GetPolicyRequest {
            policy: "paper-2x2/defender/nash".into(),
        })
        .await
        .unwrap()
        .into_inner()
        .document_json;
    let upload = |admin: Option<&str>| {
        let mut r = Request::new(pb::UploadPolicyRequest {
            name: "guarded".into(),
            document_json: document.clone(),
        });
        if let Some(a) = admin {
            r.metadata_mut().insert("x-admin-token", a.parse().unwrap());
        }
        r
    };
    let e = policies.upload_policy(upload(None)).await.unwrap_err();
    check_error(&e, Code::Unauthenticated, "admin_token_required");
    let e = policies
        .upload_policy(upload(Some("guess")))
        .await
        .unwrap_err();
    check_error(&e, Code::PermissionDenied, "bad_admin_token");
    policies
        .upload_policy(upload(Some("s3cret")))
        .await
        .unwrap();

    let e = server
        .trainings()
        .await
        .start_training(training_request(20_000))
        .await
        .unwrap_err();
    check_error(&e, Code::Unauthenticated, "admin_token_required");
    // The token comes first: a stranger's malformed request is refused for the token,
    // as over REST.
    let mut bad = training_request(20_000);
    bad.defender = None;
    let e = server
        .trainings()
        .await
        .start_training(bad)
        .await
        .unwrap_err();
    check_error(&e, Code::Unauthenticated, "admin_token_required");
    let channel = server.channel().await;
    let e = TournamentsClient::new(channel)
        .create_tournament(pb::CreateTournamentRequest::default())
        .await
        .unwrap_err();
    check_error(&e, Code::Unauthenticated, "admin_token_required");
    let e = policies
        .upload_policy(pb::UploadPolicyRequest {
            name: String::new(),
            document_json: "{".into(),
        })
        .await
        .unwrap_err();
    check_error(&e, Code::Unauthenticated, "admin_token_required");
    server.stop().await;
}

fn training_request(iterations: u64) -> pb::StartTrainingRequest {
    let learner = |p: &str| {
        Some(pb::Learner {
            algorithm: "minimax-q".into(),
            params_json: p.into(),
        })
    };
    pb::StartTrainingRequest {
        game: preset("paper-2x2"),
        defender: learner(""),
        invader: learner(r#"{"exploration":0.3}"#),
        iterations,
        seed: Some(7),
        eval_every: None,
        eval_episodes: Some(50),
    }
}

#[tokio::test]
async fn trainings_round_trip_and_watch_until_finished() {
    let server = spawn_server().await;
    let mut trainings = server.trainings().await;

    let started = trainings
        .start_training(training_request(20_000))
        .await
        .unwrap()
        .into_inner()
        .training
        .unwrap();
    assert_eq!(started.iterations, 20_000);
    assert_eq!(started.game, "paper-2x2");
    assert_eq!(started.defender.as_ref().unwrap().algorithm, "minimax-q");

    let mut stream = trainings
        .watch_training(pb::WatchTrainingRequest {
            id: started.id.clone(),
        })
        .await
        .unwrap()
        .into_inner();
    let mut seen = Vec::new();
    while let Some(m) = tokio::time::timeout(Duration::from_secs(30), stream.message())
        .await
        .expect("progress within 30 s")
        .expect("the watch does not fail")
    {
        seen.push(m.training.unwrap());
    }
    let last = seen.last().expect("at least one message").clone();
    assert_eq!(last.status, pb::TrainingStatus::Finished as i32, "{last:?}");
    assert_eq!(last.done, 20_000);
    assert_eq!(last.curve.last().unwrap().iteration, 20_000);
    assert!(last.defender_policy.is_some() && last.invader_policy.is_some());
    assert!(
        seen.windows(2).all(|w| w[0].done <= w[1].done),
        "progress only grows"
    );
    assert!(
        seen[..seen.len() - 1]
            .iter()
            .all(|t| t.status != pb::TrainingStatus::Finished as i32),
        "the stream ends with the first finished message"
    );

    let got = trainings
        .get_training(pb::GetTrainingRequest {
            id: started.id.clone(),
        })
        .await
        .unwrap()
        .into_inner()
        .training
        .unwrap();
    assert_eq!(got.status, last.status);
    assert_eq!(got.curve, last.curve);
    let list = trainings
        .list_trainings(pb::ListTrainingsRequest {})
        .await
        .unwrap()
        .into_inner()
        .trainings;
    assert!(list.iter().any(|t| t.id == started.id));
    // The trained policy can be fetched.
    server
        .policies()
        .await
        .get_policy(pb::GetPolicyRequest {
            policy: last.defender_policy.unwrap(),
        })
        .await
        .unwrap();
    // Watching a finished job sends its final state and ends.
    let mut again = trainings
        .watch_training(pb::WatchTrainingRequest { id: started.id })
        .await
        .unwrap()
        .into_inner();
    let m = again.message().await.unwrap().unwrap().training.unwrap();
    assert_eq!(m.status, pb::TrainingStatus::Finished as i32);
    assert!(again.message().await.unwrap().is_none());

    // Bad requests.
    let mut bad = training_request(20_000);
    bad.defender.as_mut().unwrap().params_json = "[1]".into();
    let e = trainings.start_training(bad).await.unwrap_err();
    check_error(&e, Code::InvalidArgument, "invalid_learner");
    assert!(
        e.message().contains("defender.params_json"),
        "{}",
        e.message()
    );
    let e = trainings
        .start_training(training_request(0))
        .await
        .unwrap_err();
    check_error(&e, Code::InvalidArgument, "invalid_iterations");
    let e = trainings
        .get_training(pb::GetTrainingRequest {
            id: "t_nope".into(),
        })
        .await
        .unwrap_err();
    check_error(&e, Code::NotFound, "training_not_found");
    let e = trainings
        .watch_training(pb::WatchTrainingRequest {
            id: "t_nope".into(),
        })
        .await
        .unwrap_err();
    check_error(&e, Code::NotFound, "training_not_found");
    server.stop().await;
}

#[tokio::test]
async fn a_seeded_match_against_minimax_q_over_unary_calls() {
    let server = spawn_server().await;
    let mut matches = server.matches().await;
    let created = matches
        .create_match(against_minimax_q(42))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(created.seats.len(), 1);
    assert_eq!(created.seats[0].role, pb::Role::Invader as i32);
    assert_eq!(created.observations.len(), 1);
    let (id, token) = (created.id.clone(), created.seats[0].token.clone());
    let obs = created.observation.unwrap();
    assert_eq!((obs.episode, obs.step, obs.done), (1, 0, false));
    assert_eq!(obs.invader, Some(pb::Cell { x: 0, y: 0 }));
    assert_eq!(obs.defender, Some(pb::Cell { x: 0, y: 5 }));
    assert_eq!(obs.territory, Some(pb::Cell { x: 4, y: 4 }));
    assert_eq!(obs.legal_actions.len(), 4, "paper-6x6 has no stay");

    let moves = play_episode_unary(&mut matches, &id, &token, obs).await;
    let (kind, distance) = moves.last().unwrap().2.unwrap();
    assert_ne!(kind, pb::OutcomeKind::Unspecified as i32);

    let m = matches
        .get_match(pb::GetMatchRequest { id: id.clone() })
        .await
        .unwrap()
        .into_inner()
        .r#match
        .unwrap();
    assert_eq!(m.status, pb::MatchStatus::Open as i32);
    assert_eq!(m.seed, 42);
    assert!(m.done);
    assert_eq!(m.seats.len(), 2);
    assert_eq!(m.seats[1].policy.as_deref(), Some(DEFENDER));
    let score = m.score.unwrap();
    assert_eq!(score.episodes, 1);
    assert_eq!(score.total_distance, distance as u64);

    let replay = matches
        .replay(pb::ReplayRequest { id: id.clone() })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(replay.episodes.len(), 1);
    assert_eq!(replay_moves(&replay.episodes[0]), joint(&moves));
    assert_eq!(replay.episodes[0].outcome, kind);
    assert_eq!(replay.episodes[0].distance, Some(distance));

    let next = matches
        .reset(authed(
            pb::ResetRequest {
                match_id: id.clone(),
            },
            &token,
        ))
        .await
        .unwrap()
        .into_inner()
        .observation
        .unwrap();
    assert_eq!((next.episode, next.step, next.done), (2, 0, false));
    play_episode_unary(&mut matches, &id, &token, next).await;

    let listed = matches
        .list_matches(pb::ListMatchesRequest { limit: 0 })
        .await
        .unwrap()
        .into_inner()
        .matches;
    assert!(listed.iter().any(|m| m.id == id));

    let closed = matches
        .close_match(authed(pb::CloseMatchRequest { id: id.clone() }, &token))
        .await
        .unwrap()
        .into_inner()
        .r#match
        .unwrap();
    assert_eq!(closed.status, pb::MatchStatus::Closed as i32);
    assert_eq!(closed.score.unwrap().episodes, 2);
    let e = matches
        .step(authed(
            pb::StepRequest {
                match_id: id.clone(),
                action: pb::Action::Right as i32,
                expected_step: None,
            },
            &token,
        ))
        .await
        .unwrap_err();
    check_error(&e, Code::FailedPrecondition, "match_over");
    // A closed match is still readable from the store.
    let m = matches
        .get_match(pb::GetMatchRequest { id: id.clone() })
        .await
        .unwrap()
        .into_inner()
        .r#match
        .unwrap();
    assert_eq!(m.status, pb::MatchStatus::Closed as i32);
    assert_eq!(
        matches
            .replay(pb::ReplayRequest { id })
            .await
            .unwrap()
            .into_inner()
            .episodes
            .len(),
        2
    );
    server.stop().await;
}

#[tokio::test]
async fn the_same_match_over_the_play_stream() {
    let server = spawn_server().await;
    let mut matches = server.matches().await;
    // Two matches with one seed: one played over unary calls, one over Play.
    let (unary_id, unary_token, unary_obs) = create(&mut matches, against_minimax_q(7)).await;
    let unary = play_episode_unary(&mut matches, &unary_id, &unary_token, unary_obs).await;

    let (id, token, _) = create(&mut matches, against_minimax_q(7)).await;
    let mut play = Play::open(&server, Some(&token)).await;
    // The token travels in the metadata; the join message leaves it empty.
    let joined = play.join(&id, "").await;
    assert_eq!(joined.role, pb::Role::Invader as i32);
    let m = joined.r#match.unwrap();
    assert_eq!((m.id.as_str(), m.seed), (id.as_str(), 7));
    assert!(serde_json::from_str::<serde_json::Value>(&m.game_json).is_ok());
    let obs = joined.observation.unwrap();
    assert_eq!((obs.episode, obs.step), (1, 0));

    let mut seq = 0;
    let streamed = play_episode_stream(&mut play, obs, &mut seq).await;
    assert_eq!(
        streamed, unary,
        "the stream plays the same episode as unary calls"
    );

    // Pipelined: several requests in flight, answered in order.
    seq += 1;
    let reset_seq = seq;
    play.send(
        reset_seq,
        play_request::Request::Reset(play_request::Reset {}),
    )
    .await;
    play.send(reset_seq + 1, act(pb::Action::Right)).await;
    play.send(reset_seq + 2, act(pb::Action::Right)).await;
    for (k, want_step) in [(0, 0), (1, 1), (2, 2)] {
        let r = play.recv().await.unwrap().unwrap();
        assert_eq!(r.seq, Some(reset_seq + k));
        let step = match r.response.unwrap() {
            play_response::Response::Observation(o) => o.step,
            play_response::Response::Step(s) => s.observation.unwrap().step,
            other => panic!("unexpected {other:?}"),
        };
        assert_eq!(step, want_step);
    }

    // Close: answered with `end`, then the stream finishes.
    let end = match play
        .call(99, play_request::Request::Close(play_request::Close {}))
        .await
    {
        play_response::Response::End(e) => e,
        other => panic!("expected end, got {other:?}"),
    };
    assert_eq!(end.status, pb::MatchStatus::Closed as i32);
    assert_eq!(end.r#match.unwrap().score.unwrap().episodes, 1);
    assert!(
        play.recv().await.unwrap().is_none(),
        "the stream ends after `end`"
    );
    server.stop().await;
}

#[tokio::test]
async fn grpc_plays_the_same_episodes_as_the_use_case_layer() {
    let server = spawn_server().await;
    let mut matches = server.matches().await;
    // Reproducible: the policy seat's moves draw from the seed, on both sides.
    let request = pb::CreateMatchRequest {
        reproducible: true,
        ..against_minimax_q(1234)
    };
    let (id, token, mut obs) = create(&mut matches, request).await;
    let local = server
        .app
        .create_match(
            CreateMatch {
                game: GameInput::Preset("paper-6x6".into()),
                invader: SeatRequest::Remote,
                defender: SeatRequest::Policy(DEFENDER.into()),
                seed: Some(1234),
                reproducible: true,
                move_deadline_ms: None,
                paced: None,
            },
            &territory::app::Caller::default(),
        )
        .await
        .unwrap();
    let local_token = &local.seats.values().next().unwrap().token;
    for episode in 1..=3 {
        let over_grpc = play_episode_unary(&mut matches, &id, &token, obs).await;
        let in_process = play_episode_in_process(&server.app, &local.id, local_token).await;
        assert_eq!(over_grpc, in_process, "episode {episode}");
        obs = matches
            .reset(authed(
                pb::ResetRequest {
                    match_id: id.clone(),
                },
                &token,
            ))
            .await
            .unwrap()
            .into_inner()
            .observation
            .unwrap();
        server
            .app
            .reset(&local.id, Some(local_token))
            .await
            .unwrap();
    }
    // The replays agree move for move, outcome for outcome.
    let remote = matches
        .replay(pb::ReplayRequest { id })
        .await
        .unwrap()
        .into_inner();
    let direct = pb::ReplayResponse::from(server.app.replay(&local.id).await.unwrap());
    assert_eq!(remote.episodes.len(), 3);
    assert_eq!(remote.episodes, direct.episodes);
    server.stop().await;
}

#[tokio::test]
async fn bad_requests_get_the_right_codes_and_the_server_goes_on() {
    let server = spawn_server().await;
    let mut matches = server.matches().await;
    let on_2x2 = || pb::CreateMatchRequest {
        game: preset("paper-2x2"),
        invader: remote(),
        defender: policy_seat("paper-2x2/defender/nash"),
        seed: Some(3),
        move_deadline_ms: None,
        reproducible: false,
    };

    // Unknown preset, then a good one.
    let mut req = on_2x2();
    req.game = preset("paper-9x9");
    let e = matches.create_match(req).await.unwrap_err();
    check_error(&e, Code::InvalidArgument, "unknown_preset");
    assert!(
        e.message().contains("paper-2x2"),
        "lists the presets: {}",
        e.message()
    );
    // A spec that names a bad field.
    let mut req = on_2x2();
    req.game = Some(pb::GameSelector {
        game: Some(pb::game_selector::Game::GameJson(
            r#"{"width":3,"height":3,"territory":[7,1],"invader_start":[0,0],"defender_start":[2,2]}"#.into(),
        )),
    });
    let e = matches.create_match(req).await.unwrap_err();
    check_error(&e, Code::InvalidArgument, "invalid_spec");
    assert!(
        e.message().contains("territory"),
        "names the field: {}",
        e.message()
    );
    let mut req = on_2x2();
    req.game = Some(pb::GameSelector {
        game: Some(pb::game_selector::Game::GameJson("{not json".into())),
    });
    check_error(
        &matches.create_match(req).await.unwrap_err(),
        Code::InvalidArgument,
        "invalid_spec",
    );
    let mut req = on_2x2();
    req.defender = None;
    check_error(
        &matches.create_match(req).await.unwrap_err(),
        Code::InvalidArgument,
        "invalid_request",
    );
    let mut req = on_2x2();
    req.defender = policy_seat(DEFENDER);
    check_error(
        &matches.create_match(req).await.unwrap_err(),
        Code::InvalidArgument,
        "policy_mismatch",
    );
    let (id, token, _) = create(&mut matches, on_2x2()).await;

    let step = |action: pb::Action| pb::StepRequest {
        match_id: id.clone(),
        action: action as i32,
        expected_step: None,
    };
    // Illegal action (the 2x2 invader moves only down or right).
    let e = matches
        .step(authed(step(pb::Action::Up), &token))
        .await
        .unwrap_err();
    check_error(&e, Code::InvalidArgument, "illegal_action");
    let e = matches
        .step(authed(step(pb::Action::Unspecified), &token))
        .await
        .unwrap_err();
    check_error(&e, Code::InvalidArgument, "unknown_action");
    // No token, a malformed one, a wrong one.
    let e = matches.step(step(pb::Action::Right)).await.unwrap_err();
    check_error(&e, Code::Unauthenticated, "missing_token");
    let mut r = Request::new(step(pb::Action::Right));
    r.metadata_mut()
        .insert("authorization", "Token abc".parse().unwrap());
    check_error(
        &matches.step(r).await.unwrap_err(),
        Code::Unauthenticated,
        "bad_authorization",
    );
    let e = matches
        .step(authed(step(pb::Action::Right), "not-the-token"))
        .await
        .unwrap_err();
    check_error(&e, Code::Unauthenticated, "invalid_token");
    // A token this server issued, for another match.
    let (_, other_token, _) = create(&mut matches, against_minimax_q(99)).await;
    let e = matches
        .step(authed(step(pb::Action::Right), &other_token))
        .await
        .unwrap_err();
    check_error(&e, Code::PermissionDenied, "wrong_token");
    // A stale step.
    let mut stale = step(pb::Action::Right);
    stale.expected_step = Some(5);
    let e = matches.step(authed(stale, &token)).await.unwrap_err();
    check_error(&e, Code::FailedPrecondition, "stale_step");
    // Unknown match.
    let mut unknown = step(pb::Action::Right);
    unknown.match_id = "m_nope".into();
    let e = matches.step(authed(unknown, &token)).await.unwrap_err();
    check_error(&e, Code::NotFound, "match_not_found");
    let e = matches
        .get_match(pb::GetMatchRequest {
            id: "m_nope".into(),
        })
        .await
        .unwrap_err();
    check_error(&e, Code::NotFound, "match_not_found");
    let e = matches
        .list_matches(pb::ListMatchesRequest { limit: 5000 })
        .await
        .unwrap_err();
    check_error(&e, Code::InvalidArgument, "invalid_request");

    // After all that the match still plays: right, then down onto the territory, unless
    // the defender captures first; either way the episode ends within two moves...
    let r = matches
        .step(authed(step(pb::Action::Right), &token))
        .await
        .unwrap()
        .into_inner()
        .result
        .unwrap();
    if !r.done {
        let r = matches
            .step(authed(step(pb::Action::Down), &token))
            .await
            .unwrap()
            .into_inner()
            .result
            .unwrap();
        assert!(r.done, "{r:?}");
    }
    // ...where a step is refused...
    let e = matches
        .step(authed(step(pb::Action::Right), &token))
        .await
        .unwrap_err();
    check_error(&e, Code::FailedPrecondition, "episode_over");
    // ...until a reset.
    matches
        .reset(authed(
            pb::ResetRequest {
                match_id: id.clone(),
            },
            &token,
        ))
        .await
        .unwrap();
    matches
        .step(authed(step(pb::Action::Right), &token))
        .await
        .unwrap();

    // A method no service has is counted under one label, whatever its path.
    for path in ["/territory.v1.Matches/NoSuchMethod", "/made.up.Service/X"] {
        let channel = Channel::from_shared(server.grpc.clone())
            .expect("uri")
            .connect()
            .await
            .expect("connect");
        let mut grpc = tonic::client::Grpc::new(channel);
        grpc.ready().await.expect("ready");
        let path = tonic::codegen::http::uri::PathAndQuery::from_static(path);
        let e = grpc
            .unary(
                Request::new(pb::ListPresetsRequest {}),
                path,
                tonic_prost::ProstCodec::<pb::ListPresetsRequest, pb::ListPresetsResponse>::default(
                ),
            )
            .await
            .unwrap_err();
        assert_eq!(e.code(), Code::Unimplemented);
    }

    // Every call was counted by its method and code.
    let metrics = server.app.metrics().render(0, 0, 0);
    assert!(
        metrics.contains(
            r#"territory_requests_total{transport="grpc",route="unknown",status="UNIMPLEMENTED"} 2"#
        ),
        "{metrics}"
    );
    assert!(
        !metrics.contains("NoSuchMethod") && !metrics.contains("made.up"),
        "{metrics}"
    );
    for line in [
        r#"route="/territory.v1.Matches/Step",status="OK""#,
        r#"route="/territory.v1.Matches/Step",status="INVALID_ARGUMENT""#,
        r#"route="/territory.v1.Matches/Step",status="UNAUTHENTICATED""#,
        r#"route="/territory.v1.Matches/Step",status="PERMISSION_DENIED""#,
        r#"route="/territory.v1.Matches/Step",status="NOT_FOUND""#,
        r#"route="/territory.v1.Matches/Step",status="FAILED_PRECONDITION""#,
        r#"route="/territory.v1.Matches/CreateMatch",status="INVALID_ARGUMENT""#,
    ] {
        assert!(
            metrics.contains(&format!(
                r#"territory_requests_total{{transport="grpc",{line}}}"#
            )),
            "{line} in\n{metrics}"
        );
    }
    server.stop().await;
}

#[tokio::test]
async fn a_faulty_play_request_gets_an_error_and_the_stream_goes_on() {
    let server = spawn_server().await;
    let mut matches = server.matches().await;
    let (id, token, _) = create(&mut matches, against_minimax_q(5)).await;
    // The token in the join message this time.
    let mut play = Play::open(&server, None).await;
    play.join(&id, &token).await;

    let error = |r: play_response::Response| match r {
        play_response::Response::Error(e) => e,
        other => panic!("expected an error, got {other:?}"),
    };
    let e = error(play.call(1, act(pb::Action::Stay)).await);
    assert_eq!(
        (e.status_code, e.code.as_str()),
        (Code::InvalidArgument as i32, "illegal_action")
    );
    assert!(e.message.contains("up, down, left, right"), "{}", e.message);
    let e = error(play.call(2, act(pb::Action::Unspecified)).await);
    assert_eq!(e.code, "unknown_action");
    let e = error(
        play.call(
            3,
            play_request::Request::Join(play_request::Join {
                match_id: id.clone(),
                token: token.clone(),
            }),
        )
        .await,
    );
    assert_eq!(e.code, "already_joined");
    play.tx
        .send(pb::PlayRequest {
            seq: Some(4),
            request: None,
        })
        .await
        .unwrap();
    let r = play.recv().await.unwrap().unwrap();
    assert_eq!(r.seq, Some(4));
    assert_eq!(error(r.response.unwrap()).code, "empty_request");
    let stale = play_request::Request::Act(play_request::Act {
        action: pb::Action::Right as i32,
        expected_step: Some(3),
    });
    let e = error(play.call(5, stale).await);
    assert_eq!(
        (e.status_code, e.code.as_str()),
        (Code::FailedPrecondition as i32, "stale_step")
    );

    // The stream goes on: a legal action is played.
    match play.call(6, act(pb::Action::Right)).await {
        play_response::Response::Step(r) => {
            assert_eq!(r.observation.unwrap().step, 1);
            assert_eq!(r.actions.unwrap().invader, pb::Action::Right as i32);
        }
        other => panic!("expected a step, got {other:?}"),
    }
    server.stop().await;
}

#[tokio::test]
async fn a_failed_join_ends_the_play_call_with_its_code() {
    let server = spawn_server().await;
    let mut matches = server.matches().await;
    let (id, token, _) = create(&mut matches, against_minimax_q(5)).await;
    let join = |match_id: &str, token: &str| {
        play_request::Request::Join(play_request::Join {
            match_id: match_id.into(),
            token: token.into(),
        })
    };
    for (request, code, error_code) in [
        (join(&id, ""), Code::Unauthenticated, "missing_token"),
        (join(&id, "wrong"), Code::Unauthenticated, "invalid_token"),
        (join("m_nope", &token), Code::NotFound, "match_not_found"),
        (act(pb::Action::Right), Code::InvalidArgument, "join_first"),
    ] {
        let mut play = Play::open(&server, None).await;
        play.send(1, request).await;
        let e = play.recv().await.unwrap_err();
        check_error(&e, code, error_code);
    }
    // The seat still joins.
    Play::open(&server, None).await.join(&id, &token).await;
    server.stop().await;
}

#[tokio::test]
async fn the_play_stream_ends_when_the_opponent_forfeits() {
    let server = spawn_server().await;
    let mut matches = server.matches().await;
    // Both seats remote; the defender never moves, so each move waits out a short
    // deadline and plays the defender's default action, until it forfeits.
    let created = matches
        .create_match(pb::CreateMatchRequest {
            game: preset("paper-6x6"),
            invader: remote(),
            defender: remote(),
            seed: Some(9),
            move_deadline_ms: Some(30),
            reproducible: false,
        })
        .await
        .unwrap()
        .into_inner();
    let invader = created
        .seats
        .iter()
        .find(|s| s.role == pb::Role::Invader as i32)
        .unwrap();
    let mut play = Play::open(&server, Some(&invader.token)).await;
    play.join(&created.id, "").await;
    let mut last = None;
    for seq in 1..=3 {
        match play.call(seq, act(pb::Action::Right)).await {
            play_response::Response::Step(r) => {
                assert_eq!(r.timeouts, [pb::Role::Defender as i32]);
                last = Some(r);
            }
            other => panic!("expected a step, got {other:?}"),
        }
    }
    assert_eq!(
        last.unwrap().match_status,
        pb::MatchStatus::Forfeited as i32
    );
    let r = play.recv().await.unwrap().unwrap();
    assert_eq!(r.seq, None, "`end` answers no request");
    let end = match r.response.unwrap() {
        play_response::Response::End(e) => e,
        other => panic!("expected end, got {other:?}"),
    };
    assert_eq!(end.status, pb::MatchStatus::Forfeited as i32);
    assert_eq!(
        end.r#match.unwrap().forfeited_by,
        Some(pb::Role::Defender as i32)
    );
    assert!(play.recv().await.unwrap().is_none());
    server.stop().await;
}

#[tokio::test]
async fn a_client_that_drops_its_play_stream_does_not_break_the_server() {
    let server = spawn_server().await;
    let mut matches = server.matches().await;
    let (id, token, _) = create(&mut matches, against_minimax_q(11)).await;

    // Join, play one move, then leave with more moves in flight and unread.
    let mut play = Play::open(&server, Some(&token)).await;
    play.join(&id, "").await;
    play.call(1, act(pb::Action::Right)).await;
    play.send(2, act(pb::Action::Right)).await;
    play.send(3, act(pb::Action::Right)).await;
    drop(play);

    // The server still answers, and the seat can join again and go on where the match is.
    let m = matches
        .get_match(pb::GetMatchRequest { id: id.clone() })
        .await
        .unwrap()
        .into_inner()
        .r#match
        .unwrap();
    assert_eq!(m.status, pb::MatchStatus::Open as i32);
    let mut again = Play::open(&server, Some(&token)).await;
    let obs = again.join(&id, "").await.observation.unwrap();
    assert!((1..=3).contains(&obs.step), "step {}", obs.step);
    let mut seq = 10;
    let moves = play_episode_stream(&mut again, obs, &mut seq).await;
    assert!(!moves.is_empty());
    server.stop().await;
}

#[tokio::test]
async fn shutdown_ends_open_streams() {
    let server = spawn_server().await;
    let mut matches = server.matches().await;
    let (id, token, _) = create(&mut matches, against_minimax_q(13)).await;
    let mut play = Play::open(&server, Some(&token)).await;
    play.join(&id, "").await;
    let served = tokio::spawn(server.stop());
    let e = play.recv().await.unwrap_err();
    check_error(&e, Code::Unavailable, "shutting_down");
    served.await.expect("serve returns cleanly");
}

#[tokio::test]
async fn health_reports_serving() {
    use tonic_health::pb::{
        HealthCheckRequest, health_check_response::ServingStatus, health_client::HealthClient,
    };
    let server = spawn_server().await;
    let mut health = HealthClient::new(server.channel().await);
    for service in [
        "",
        "territory.v1.Matches",
        "territory.v1.Games",
        "territory.v1.Policies",
        "territory.v1.Trainings",
    ] {
        let r = health
            .check(HealthCheckRequest {
                service: service.into(),
            })
            .await
            .unwrap()
            .into_inner();
        assert_eq!(r.status, ServingStatus::Serving as i32, "{service:?}");
    }
    let e = health
        .check(HealthCheckRequest {
            service: "territory.v1.Nope".into(),
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::NotFound);
    server.stop().await;
}

#[tokio::test]
async fn reflection_lists_the_services() {
    use tonic_reflection::pb::v1::{
        ServerReflectionRequest, server_reflection_client::ServerReflectionClient,
        server_reflection_request::MessageRequest, server_reflection_response::MessageResponse,
    };
    let server = spawn_server().await;
    let mut client = ServerReflectionClient::new(server.channel().await);
    let requests = [
        MessageRequest::ListServices(String::new()),
        MessageRequest::FileContainingSymbol("territory.v1.Matches".into()),
    ]
    .map(|m| ServerReflectionRequest {
        host: String::new(),
        message_request: Some(m),
    });
    let mut responses = client
        .server_reflection_info(tokio_stream::iter(requests))
        .await
        .unwrap()
        .into_inner();
    let listed = match responses
        .next()
        .await
        .unwrap()
        .unwrap()
        .message_response
        .unwrap()
    {
        MessageResponse::ListServicesResponse(l) => {
            l.service.into_iter().map(|s| s.name).collect::<Vec<_>>()
        }
        other => panic!("expected a service list, got {other:?}"),
    };
    for name in [
        "territory.v1.Games",
        "territory.v1.Policies",
        "territory.v1.Trainings",
        "territory.v1.Matches",
        "grpc.health.v1.Health",
    ] {
        assert!(listed.iter().any(|s| s == name), "{name} in {listed:?}");
    }
    match responses
        .next()
        .await
        .unwrap()
        .unwrap()
        .message_response
        .unwrap()
    {
        MessageResponse::FileDescriptorResponse(f) => assert!(!f.file_descriptor_proto.is_empty()),
        other => panic!("expected a file descriptor, got {other:?}"),
    }
    server.stop().await;
}

/// A joint move by action names: (invader, defender, outcome kind and distance).
type NamedMove = (String, String, Option<(String, u32)>);

#[tokio::test]
async fn the_same_seeded_match_over_rest_and_over_grpc_gives_the_same_episodes() {
    let server = spawn_server().await;
    let mut client = server.matches().await;
    let rest = reqwest::Client::new();
    let base = server.base.clone();
    for seed in [3u64, 11] {
        // gRPC: two episodes.
        let (id, token, obs) = create(&mut client, against_minimax_q(seed)).await;
        let mut over_grpc = vec![play_episode_unary(&mut client, &id, &token, obs).await];
        let obs = client
            .reset(authed(
                pb::ResetRequest {
                    match_id: id.clone(),
                },
                &token,
            ))
            .await
            .expect("reset")
            .into_inner()
            .observation
            .expect("observation");
        over_grpc.push(play_episode_unary(&mut client, &id, &token, obs).await);

        // REST: the same seed and the same scripted invader.
        let created: serde_json::Value = rest
            .post(format!("{base}/v1/matches"))
            .json(&serde_json::json!({"preset": "paper-6x6", "invader": {"remote": true},
                                      "defender": {"policy": "paper-6x6/defender/minimax-q"}, "seed": seed}))
            .send().await.expect("create").json().await.expect("json");
        let rid = created["id"].as_str().expect("id").to_string();
        let rtoken = created["seats"]["invader"]["token"]
            .as_str()
            .expect("token")
            .to_string();
        let mut over_rest = Vec::new();
        let mut obs_json = created["observation"].clone();
        for episode in 0..2 {
            let mut moves = Vec::new();
            loop {
                // The same script, fed the REST observation.
                let action = support::invader_action(&obs_json);
                let r: serde_json::Value = rest
                    .post(format!("{base}/v1/matches/{rid}/step"))
                    .bearer_auth(&rtoken)
                    .json(&serde_json::json!({"action": action}))
                    .send()
                    .await
                    .expect("step")
                    .json()
                    .await
                    .expect("json");
                let outcome = r["outcome"].as_object().map(|o| {
                    (
                        o["kind"].as_str().unwrap().to_string(),
                        o["distance"].as_u64().unwrap() as u32,
                    )
                });
                moves.push((
                    r["actions"]["invader"].as_str().unwrap().to_string(),
                    r["actions"]["defender"].as_str().unwrap().to_string(),
                    outcome,
                ));
                obs_json = r["observation"].clone();
                if r["done"] == true {
                    break;
                }
                assert!(moves.len() < 300);
            }
            over_rest.push(moves);
            if episode == 0 {
                let r: serde_json::Value = rest
                    .post(format!("{base}/v1/matches/{rid}/reset"))
                    .bearer_auth(&rtoken)
                    .send()
                    .await
                    .expect("reset")
                    .json()
                    .await
                    .expect("json");
                obs_json = r["observation"].clone();
            }
        }
        let kind_name = |k: i32| match pb::OutcomeKind::try_from(k).expect("a kind") {
            pb::OutcomeKind::Capture => "capture",
            pb::OutcomeKind::Invasion => "invasion",
            pb::OutcomeKind::Truncated => "truncated",
            _ => "other",
        };
        let as_names: Vec<Vec<NamedMove>> = over_grpc
            .iter()
            .map(|ep| {
                ep.iter()
                    .map(|(i, d, o)| {
                        (
                            action_name(*i).to_string(),
                            action_name(*d).to_string(),
                            o.map(|(k, dist)| (kind_name(k).to_string(), dist)),
                        )
                    })
                    .collect()
            })
            .collect();
        assert_eq!(
            as_names, over_rest,
            "seed {seed}: REST and gRPC episodes differ"
        );
        assert!(over_rest.iter().all(|ep| ep.last().unwrap().2.is_some()));
    }
    server.stop().await;
}

// ----- tournaments -----

/// What a Compete session saw.
#[derive(Default, Debug)]
struct Competed {
    entrant: String,
    matches: Vec<String>,
    ended: Vec<pb::CompeteMatchEnded>,
    refused: usize,
    final_status: i32,
}

/// Plays a whole tournament over `Compete`. With `illegal_first`, the first answer is an
/// action the seat does not have (the invader's `stay` on paper-6x6).
async fn compete(server: &Server, tid: &str, token: &str, illegal_first: bool) -> Competed {
    let mut client = TournamentsClient::new(server.channel().await);
    let (tx, rx) = mpsc::channel(16);
    tx.send(pb::CompeteRequest {
        kind: Some(compete_request::Kind::Join(pb::CompeteJoin {
            tournament_id: tid.into(),
            token: token.into(),
        })),
    })
    .await
    .unwrap();
    let mut inbound = client
        .compete(ReceiverStream::new(rx))
        .await
        .expect("joined")
        .into_inner();
    let mut seen = Competed::default();
    let mut illegal = illegal_first;
    while let Some(m) = inbound.message().await.expect("the stream reads") {
        match m.kind.expect("a kind") {
            compete_response::Kind::Joined(j) => seen.entrant = j.entrant,
            compete_response::Kind::MatchStarted(s) => seen.matches.push(s.match_id),
            compete_response::Kind::Turn(t) => {
                if t.error.is_some() {
                    seen.refused += 1;
                }
                let obs = t.observation.expect("an observation");
                let action = if illegal && obs.role == pb::Role::Invader as i32 {
                    illegal = false;
                    pb::Action::Stay as i32
                } else {
                    sensible(&obs)
                };
                tx.send(pb::CompeteRequest {
                    kind: Some(compete_request::Kind::Move(pb::CompeteMove {
                        match_id: t.match_id,
                        turn: t.turn,
                        action,
                    })),
                })
                .await
                .unwrap();
            }
            compete_response::Kind::MatchEnded(e) => seen.ended.push(e),
            compete_response::Kind::TournamentEnded(e) => seen.final_status = e.status_enum,
        }
    }
    seen
}

#[tokio::test]
async fn a_remote_entrant_competes_over_a_stream_and_watchers_see_every_pairing() {
    let server = spawn_server().await;
    let mut t = TournamentsClient::new(server.channel().await);
    let entrant = |name: &str, kind: pb::tournament_entrant::Kind| pb::TournamentEntrant {
        name: name.into(),
        kind: Some(kind),
    };
    let episodes = 4;
    let created = t
        .create_tournament(pb::CreateTournamentRequest {
            game: Some(pb::GameSelector {
                game: Some(pb::game_selector::Game::Preset("paper-6x6".into())),
            }),
            episodes,
            seed: Some(5),
            move_deadline_ms: Some(5000),
            grace_ms: Some(30_000),
            entrants: vec![
                entrant("nash", pb::tournament_entrant::Kind::Policy("nash".into())),
                entrant(
                    "mixed",
                    pb::tournament_entrant::Kind::Policies(pb::PolicyPair {
                        defender: "minimax-q".into(),
                        invader: "random".into(),
                    }),
                ),
                entrant(
                    "agent",
                    pb::tournament_entrant::Kind::Remote(pb::RemoteEntrant {}),
                ),
            ],
        })
        .await
        .expect("created")
        .into_inner();
    let token = created.entrants[2]
        .token
        .clone()
        .expect("a remote entrant's token");
    assert!(created.entrants[0].token.is_none());
    let watch = t
        .watch_tournament(pb::WatchTournamentRequest {
            id: created.id.clone(),
        })
        .await
        .expect("watching")
        .into_inner();
    let watched = tokio::spawn(async move {
        let mut watch = watch;
        let mut events = Vec::new();
        while let Some(e) = watch.message().await.expect("the watch reads") {
            events.push(e.event.expect("an event"));
        }
        events
    });

    // A wrong token, and a stream that does not join first, are refused.
    let mut c = TournamentsClient::new(server.channel().await);
    let (bad_tx, bad_rx) = mpsc::channel(1);
    bad_tx
        .send(pb::CompeteRequest {
            kind: Some(compete_request::Kind::Join(pb::CompeteJoin {
                tournament_id: created.id.clone(),
                token: "nope".into(),
            })),
        })
        .await
        .unwrap();
    let refused = c.compete(ReceiverStream::new(bad_rx)).await.unwrap_err();
    assert_eq!(refused.code(), Code::Unauthenticated);
    assert!(
        refused.message().starts_with("invalid_token"),
        "{refused:?}"
    );
    let (bad_tx, bad_rx) = mpsc::channel(1);
    bad_tx
        .send(pb::CompeteRequest {
            kind: Some(compete_request::Kind::Move(pb::CompeteMove::default())),
        })
        .await
        .unwrap();
    let refused = c.compete(ReceiverStream::new(bad_rx)).await.unwrap_err();
    assert_eq!(refused.code(), Code::InvalidArgument);

    let seen = compete(&server, &created.id, &token, true).await;
    assert_eq!(seen.entrant, "agent");
    assert_eq!(seen.final_status, pb::TournamentStatus::Finished as i32);
    assert_eq!(seen.matches.len(), 4, "two opponents, both roles: {seen:?}");
    assert_eq!(
        seen.refused, 1,
        "the illegal action was refused once: {seen:?}"
    );
    for e in &seen.ended {
        assert_eq!(e.status, pb::MatchStatus::Finished as i32, "{e:?}");
        assert_eq!(e.episodes, episodes);
    }

    let view = t
        .get_tournament(pb::GetTournamentRequest {
            id: created.id.clone(),
        })
        .await
        .unwrap()
        .into_inner()
        .tournament
        .unwrap();
    assert_eq!(view.status_enum, pb::TournamentStatus::Finished as i32);
    assert_eq!((view.done, view.total), (6, 6));
    for rows in [&view.defender_standings, &view.invader_standings] {
        assert_eq!(rows.len(), 3);
        for r in rows {
            assert_eq!(r.episodes, 2 * episodes, "{r:?}");
        }
    }
    let agent = view.entrants.iter().find(|e| e.name == "agent").unwrap();
    assert_eq!(agent.kind, "remote");
    assert!(agent.defender_exploitability.is_none());
    // The same standings over REST.
    let rest: serde_json::Value =
        reqwest::get(format!("{}/v1/tournaments/{}", server.base, created.id))
            .await
            .unwrap()
            .json()
            .await
            .unwrap();
    for (k, r) in view.defender_standings.iter().enumerate() {
        let other = &rest["standings"]["defender"][k];
        assert_eq!(other["name"], r.name.as_str());
        assert_eq!(other["mean_distance"].as_f64(), r.mean_distance);
        assert_eq!(other["rating"].as_f64(), r.rating);
    }
    assert_eq!(view.pairwise.len(), 3);
    assert!(view.pairwise[0].mean_distance[0].value.is_none());

    let events = watched.await.unwrap();
    use pb::watch_tournament_response::Event;
    assert!(matches!(events.first(), Some(Event::Tournament(_))));
    match events.last() {
        Some(Event::Tournament(v)) => {
            assert_eq!(v.status_enum, pb::TournamentStatus::Finished as i32)
        }
        other => panic!("the last event is the final state: {other:?}"),
    }
    let finished = events
        .iter()
        .filter(|e| matches!(e, Event::MatchFinished(_)))
        .count();
    assert_eq!(finished, 6);
    let started: Vec<&pb::PairingEvent> = events
        .iter()
        .filter_map(|e| match e {
            Event::MatchStarted(p) => Some(p),
            _ => None,
        })
        .collect();
    assert_eq!(started.len(), 4, "one per match with the remote entrant");
    assert!(
        started
            .iter()
            .all(|p| seen.matches.contains(p.match_id.as_ref().unwrap()))
    );

    // Bad requests are refused with the code in the status message.
    let one = t
        .create_tournament(pb::CreateTournamentRequest {
            game: Some(pb::GameSelector {
                game: Some(pb::game_selector::Game::Preset("paper-6x6".into())),
            }),
            entrants: vec![entrant(
                "nash",
                pb::tournament_entrant::Kind::Policy("nash".into()),
            )],
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_eq!(one.code(), Code::InvalidArgument);
    assert!(one.message().starts_with("too_few_entrants"), "{one:?}");
    let missing = t
        .get_tournament(pb::GetTournamentRequest {
            id: "tr_nope".into(),
        })
        .await
        .unwrap_err();
    assert_eq!(missing.code(), Code::NotFound);
    server.stop().await;
}

#[tokio::test]
async fn a_waiting_play_stream_is_told_at_once_when_the_other_seat_closes_the_match() {
    let server = spawn_server().await;
    let mut matches = server.matches().await;
    let created = matches
        .create_match(pb::CreateMatchRequest {
            game: preset("paper-6x6"),
            invader: remote(),
            defender: remote(),
            seed: Some(3),
            move_deadline_ms: Some(60_000),
            reproducible: false,
        })
        .await
        .unwrap()
        .into_inner();
    let token = |role: pb::Role| {
        created
            .seats
            .iter()
            .find(|s| s.role == role as i32)
            .unwrap()
            .token
            .clone()
    };
    // The defender joins and then sends nothing.
    let mut defender = Play::open(&server, Some(&token(pb::Role::Defender))).await;
    defender.join(&created.id, "").await;
    matches
        .close_match(authed(
            pb::CloseMatchRequest {
                id: created.id.clone(),
            },
            &token(pb::Role::Invader),
        ))
        .await
        .unwrap();
    let r = tokio::time::timeout(Duration::from_secs(10), defender.recv())
        .await
        .expect("told within 10 s, not at its next request")
        .unwrap()
        .unwrap();
    match r.response.unwrap() {
        play_response::Response::End(e) => assert_eq!(e.status, pb::MatchStatus::Closed as i32),
        other => panic!("expected end, got {other:?}"),
    }
    assert!(
        defender.recv().await.unwrap().is_none(),
        "the call finishes"
    );
    server.stop().await;
}
