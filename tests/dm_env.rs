//! `dm_env_rpc.v1.Environment/Process` over the wire: the real server (see `support`)
//! driven by tonic's generated client, one stream per connection. Worlds are created,
//! joined, stepped, reset, left and destroyed; every refusal comes back in the reply's
//! `error` with our code, and the stream goes on; the match is an ordinary one over REST.

mod support;

use std::collections::HashMap;

use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;

use territory::grpc::dm_pb::environment_client::EnvironmentClient;
use territory::grpc::dm_pb::{
    self as dm, EnvironmentStateType as State, environment_request::Payload as Req,
    environment_response::Payload as Res, tensor::Payload,
};

use support::dm_env::Conn;
use support::*;

/// What this file asks of a dm_env_rpc connection ([`support::dm_env::Conn`]).
impl Conn {
    /// The error code of a refused request (the start of the status message).
    async fn refused(&mut self, payload: Req) -> String {
        match self.send(payload).await {
            Res::Error(s) => {
                assert_ne!(s.code, 0, "{s:?}");
                s.message.split(':').next().unwrap_or_default().to_string()
            }
            other => panic!("expected an error, got {other:?}"),
        }
    }

    async fn create(&mut self, settings: HashMap<String, dm::Tensor>) -> String {
        match self
            .send(Req::CreateWorld(dm::CreateWorldRequest { settings }))
            .await
        {
            Res::CreateWorld(r) => r.world_name,
            other => panic!("CreateWorld: {other:?}"),
        }
    }

    async fn join(&mut self, world: &str, role: Option<&str>) -> dm::ActionObservationSpecs {
        let settings = role
            .map(|r| HashMap::from([("role".to_string(), text(r))]))
            .unwrap_or_default();
        match self.send(join(world, settings)).await {
            Res::JoinWorld(r) => r.specs.expect("specs"),
            other => panic!("JoinWorld: {other:?}"),
        }
    }

    async fn step(&mut self, action: Option<i32>) -> dm::StepResponse {
        let actions = action
            .map(|a| HashMap::from([(1, int32(a))]))
            .unwrap_or_default();
        match self.send(step(actions)).await {
            Res::Step(r) => r,
            other => panic!("Step: {other:?}"),
        }
    }

    async fn leave(&mut self) {
        assert!(matches!(
            self.send(Req::LeaveWorld(dm::LeaveWorldRequest {})).await,
            Res::LeaveWorld(_)
        ));
    }

    async fn destroy(&mut self, world: &str) -> Res {
        self.send(Req::DestroyWorld(dm::DestroyWorldRequest {
            world_name: world.into(),
        }))
        .await
    }
}

fn text(s: &str) -> dm::Tensor {
    dm::Tensor {
        payload: Some(Payload::Strings(dm::tensor::StringArray {
            array: vec![s.into()],
        })),
        shape: vec![],
    }
}

fn int64(v: i64) -> dm::Tensor {
    dm::Tensor {
        payload: Some(Payload::Int64s(dm::tensor::Int64Array { array: vec![v] })),
        shape: vec![],
    }
}

fn int32(v: i32) -> dm::Tensor {
    dm::Tensor {
        payload: Some(Payload::Int32s(dm::tensor::Int32Array { array: vec![v] })),
        shape: vec![],
    }
}

fn settings(pairs: &[(&str, dm::Tensor)]) -> HashMap<String, dm::Tensor> {
    pairs
        .iter()
        .map(|(k, v)| (k.to_string(), v.clone()))
        .collect()
}

fn join(world: &str, settings: HashMap<String, dm::Tensor>) -> Req {
    Req::JoinWorld(dm::JoinWorldRequest {
        world_name: world.into(),
        settings,
    })
}

/// A step asking for every observation.
fn step(actions: HashMap<u64, dm::Tensor>) -> Req {
    Req::Step(dm::StepRequest {
        actions,
        requested_observations: (1..=7).collect(),
    })
}

fn double(t: &dm::Tensor) -> f64 {
    match &t.payload {
        Some(Payload::Doubles(a)) => a.array[0],
        other => panic!("not a double: {other:?}"),
    }
}

/// The open or stored match of `seed`, over REST.
async fn match_of_seed(server: &Server, seed: i64) -> serde_json::Value {
    let list = server.get("/v1/matches?limit=500").await.ok(200);
    let found: Vec<_> = list["matches"]
        .as_array()
        .expect("matches")
        .iter()
        .filter(|m| m["seed"] == seed)
        .cloned()
        .collect();
    assert_eq!(found.len(), 1, "{list}");
    found[0].clone()
}

/// Plays until `episodes` episodes ended; returns each episode's actions and last state.
async fn play(
    conn: &mut Conn,
    episodes: usize,
    action_of: impl Fn(usize) -> i32,
) -> Vec<(Vec<i32>, i32, f64)> {
    let mut out = Vec::new();
    let first = conn.step(Some(99)).await;
    assert_eq!(
        first.state,
        State::Running as i32,
        "the first step ignores its actions"
    );
    let mut actions = Vec::new();
    let mut k = 0;
    while out.len() < episodes {
        let a = action_of(k);
        k += 1;
        let r = conn.step(Some(a)).await;
        actions.push(a);
        if r.state != State::Running as i32 {
            out.push((
                std::mem::take(&mut actions),
                r.state,
                double(&r.observations[&6]),
            ));
            let again = conn.step(None).await;
            assert_eq!(again.state, State::Running as i32);
        }
    }
    out
}

const ACTIONS: [&str; 4] = ["up", "down", "left", "right"];

#[tokio::test]
async fn a_world_is_an_ordinary_match_against_the_reference_defender() {
    let server = spawn_server().await;
    let mut conn = Conn::open(&server).await;
    let world = conn.create(settings(&[("seed", int64(11))])).await;
    assert_eq!(world.len(), 32, "128 random bits, in hex");
    let specs = conn.join(&world, None).await;
    let action = &specs.actions[&1];
    assert_eq!(
        (action.name.as_str(), action.dtype),
        ("action", dm::DataType::Int32 as i32)
    );
    let names: Vec<_> = (1..=7)
        .map(|u| specs.observations[&u].name.clone())
        .collect();
    assert_eq!(
        names,
        [
            "invader",
            "defender",
            "territory",
            "state_id",
            "legal_actions",
            "reward",
            "discount"
        ]
    );
    // Steps without observations requested answer none.
    let r = match conn
        .send(Req::Step(dm::StepRequest {
            actions: HashMap::new(),
            requested_observations: vec![],
        }))
        .await
    {
        Res::Step(r) => r,
        other => panic!("{other:?}"),
    };
    assert!(r.observations.is_empty());
    // Reset answers the join's specs; the next step starts the episode.
    match conn
        .send(Req::Reset(dm::ResetRequest {
            settings: HashMap::new(),
        }))
        .await
    {
        Res::Reset(r) => assert_eq!(r.specs.as_ref(), Some(&specs)),
        other => panic!("{other:?}"),
    }
    let played = play(&mut conn, 2, |k| [3, 1][k % 2]).await;
    conn.leave().await;
    assert!(matches!(conn.destroy(&world).await, Res::DestroyWorld(_)));

    let m = match_of_seed(&server, 11).await;
    assert_eq!(m["status"], "closed");
    assert_eq!(m["seats"]["defender"]["policy"], DEFENDER);
    assert!(
        !m.to_string().contains(&world),
        "the world name is in no listing"
    );
    let id = m["id"].as_str().unwrap().to_string();
    let replay = server
        .get(&format!("/v1/matches/{id}/replay"))
        .await
        .ok(200);
    let finished: Vec<_> = replay["episodes"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["outcome"] != "abandoned" && !e["outcome"].is_null())
        .collect();
    assert_eq!(finished.len(), 2);
    for ((actions, state, reward), e) in played.iter().zip(finished) {
        let sent: Vec<_> = actions.iter().map(|&a| ACTIONS[a as usize]).collect();
        let moves: Vec<_> = e["moves"]
            .as_array()
            .unwrap()
            .iter()
            .map(|m| m["invader"].as_str().unwrap())
            .collect();
        assert_eq!(moves, sent);
        match e["outcome"].as_str().unwrap() {
            "capture" => {
                assert_eq!(*state, State::Terminated as i32);
                assert_eq!(*reward, -e["distance"].as_f64().unwrap());
            }
            "invasion" => {
                assert_eq!(*state, State::Terminated as i32);
                assert_eq!(*reward, 10.0);
            }
            _ => assert_eq!(*state, State::Interrupted as i32),
        }
    }
}

#[tokio::test]
async fn refusals_come_in_the_reply_and_the_stream_goes_on() {
    let server = spawn_server().await;
    let mut conn = Conn::open(&server).await;
    let mut stranger = Conn::open(&server).await;
    let bad = [
        settings(&[("board", text("chess"))]),
        settings(&[("seed", text("seven"))]),
        settings(&[("seed", int64(-1))]),
        settings(&[("preset", text("paper-9x9"))]),
        settings(&[("opponent", text("nobody/at/all"))]),
        settings(&[("move_deadline_ms", int64(0))]),
    ];
    let mut codes = Vec::new();
    for s in bad {
        codes.push(
            conn.refused(Req::CreateWorld(dm::CreateWorldRequest { settings: s }))
                .await,
        );
    }
    assert_eq!(
        codes,
        [
            "invalid_setting",
            "invalid_setting",
            "invalid_setting",
            "unknown_preset",
            "policy_not_found",
            "invalid_deadline"
        ]
    );
    assert_eq!(
        conn.refused(join("no-such-world", HashMap::new())).await,
        "world_not_found"
    );
    assert_eq!(conn.refused(step(HashMap::new())).await, "not_joined");
    let world = conn.create(HashMap::new()).await;
    assert_eq!(
        conn.refused(join(&world, settings(&[("role", text("defender"))])))
            .await,
        "seat_taken",
        "the defender's seat is the server policy's"
    );
    assert_eq!(
        conn.refused(join(&world, settings(&[("colour", text("red"))])))
            .await,
        "invalid_setting"
    );
    conn.join(&world, Some("invader")).await;
    assert_eq!(
        conn.refused(join(&world, HashMap::new())).await,
        "already_joined"
    );
    assert_eq!(conn.refused(conn_destroy(&world)).await, "world_in_use");
    assert_eq!(
        stranger
            .refused(Req::ResetWorld(dm::ResetWorldRequest {
                world_name: world.clone(),
                settings: HashMap::new(),
            }))
            .await,
        "not_world_member"
    );
    assert_eq!(
        stranger.refused(conn_destroy(&world)).await,
        "not_world_member"
    );
    // Bad actions, after the first step.
    conn.step(None).await;
    for (actions, code) in [
        (HashMap::from([(2, int32(0))]), "invalid_tensor"),
        (HashMap::from([(1, int32(4))]), "invalid_tensor"),
        (HashMap::from([(1, int64(0))]), "invalid_tensor"),
    ] {
        assert_eq!(conn.refused(step(actions)).await, code);
    }
    let asked_for_nothing = Req::Step(dm::StepRequest {
        actions: HashMap::new(),
        requested_observations: vec![8],
    });
    assert_eq!(conn.refused(asked_for_nothing).await, "invalid_tensor");
    // Still usable: a legal step, then leave and destroy.
    let r = conn.step(Some(3)).await;
    assert_ne!(r.state, State::InvalidEnvironmentState as i32);
    conn.leave().await;
    conn.leave().await; // a no-op when not joined
    assert!(matches!(conn.destroy(&world).await, Res::DestroyWorld(_)));
    assert_eq!(conn.refused(conn_destroy(&world)).await, "world_not_found");
}

fn conn_destroy(world: &str) -> Req {
    Req::DestroyWorld(dm::DestroyWorldRequest {
        world_name: world.into(),
    })
}

#[tokio::test]
async fn a_dropped_stream_leaves_and_reset_world_interrupts_the_others() {
    let server = spawn_server().await;
    let mut creator = Conn::open(&server).await;
    let world = creator
        .create(settings(&[("opponent", text("remote"))]))
        .await;
    {
        let mut a = Conn::open(&server).await;
        a.join(&world, Some("defender")).await;
        assert_eq!(creator.refused(conn_destroy(&world)).await, "world_in_use");
    }
    // The dropped stream left: its seat is free again (the server notices it by itself).
    let mut b = Conn::open(&server).await;
    let mut joined = false;
    for _ in 0..200 {
        match b
            .send(join(&world, settings(&[("role", text("defender"))])))
            .await
        {
            Res::JoinWorld(_) => {
                joined = true;
                break;
            }
            Res::Error(s) if s.message.starts_with("seat_taken") => {
                // Polls: the server frees the seat when it notices the drop, which a
                // client sees only by asking.
                tokio::time::sleep(std::time::Duration::from_millis(10)).await;
            }
            other => panic!("{other:?}"),
        }
    }
    assert!(joined, "the seat of a dropped stream is freed");
    assert_eq!(b.step(None).await.state, State::Running as i32);
    assert!(matches!(
        creator
            .send(Req::ResetWorld(dm::ResetWorldRequest {
                world_name: world.clone(),
                settings: HashMap::new(),
            }))
            .await,
        Res::ResetWorld(_)
    ));
    assert_eq!(b.step(Some(0)).await.state, State::Interrupted as i32);
    assert_eq!(b.step(Some(0)).await.state, State::Running as i32);
    b.leave().await;
    assert!(matches!(
        creator.destroy(&world).await,
        Res::DestroyWorld(_)
    ));
}

#[tokio::test]
async fn two_remote_agents_play_each_other_in_one_world() {
    let server = spawn_server().await;
    let mut creator = Conn::open(&server).await;
    let world = creator
        .create(settings(&[
            ("opponent", text("remote")),
            ("seed", int64(23)),
            ("move_deadline_ms", int64(60_000)),
        ]))
        .await;
    let agent = |role: &'static str, moves: [i32; 2]| {
        let (grpc, world) = (server.grpc.clone(), world.clone());
        async move {
            let mut client = EnvironmentClient::connect(grpc).await.expect("connect");
            let (tx, rx) = mpsc::channel(4);
            let rx = client
                .process(ReceiverStream::new(rx))
                .await
                .expect("Process")
                .into_inner();
            let mut conn = Conn { tx, rx };
            conn.join(&world, Some(role)).await;
            let played = play(&mut conn, 2, |k| moves[k % 2]).await;
            conn.leave().await;
            played
        }
    };
    let (inv, def) = tokio::join!(agent("invader", [1, 3]), agent("defender", [0, 3]));
    assert!(matches!(
        creator.destroy(&world).await,
        Res::DestroyWorld(_)
    ));
    for ((ia, is, ir), (da, ds, dr)) in inv.iter().zip(&def) {
        assert_eq!(ia.len(), da.len(), "both saw the same moves");
        assert_eq!(is, ds);
        if *is == State::Terminated as i32 {
            assert_eq!(*ir, -*dr);
        }
    }
    let m = match_of_seed(&server, 23).await;
    assert_eq!(m["seats"]["invader"]["kind"], "remote");
    assert_eq!(m["seats"]["defender"]["kind"], "remote");
    assert_eq!(m["seats"]["invader"]["timeouts"], 0);
    let id = m["id"].as_str().unwrap().to_string();
    let replay = server
        .get(&format!("/v1/matches/{id}/replay"))
        .await
        .ok(200);
    let finished: Vec<_> = replay["episodes"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["outcome"] != "abandoned" && !e["outcome"].is_null())
        .collect();
    assert_eq!(finished.len(), 2);
    for (k, e) in finished.iter().enumerate() {
        let seat = |role: &str| -> Vec<String> {
            e["moves"]
                .as_array()
                .unwrap()
                .iter()
                .map(|m| m[role].as_str().unwrap().to_string())
                .collect()
        };
        let names = |a: &Vec<i32>| -> Vec<String> {
            a.iter().map(|&x| ACTIONS[x as usize].to_string()).collect()
        };
        assert_eq!(seat("invader"), names(&inv[k].0));
        assert_eq!(seat("defender"), names(&def[k].0));
    }
}

#[tokio::test]
async fn reflection_and_health_list_the_environment_service() {
    let server = spawn_server().await;
    let channel = tonic::transport::Endpoint::from_shared(server.grpc.clone())
        .unwrap()
        .connect()
        .await
        .unwrap();
    let mut health = tonic_health::pb::health_client::HealthClient::new(channel);
    let r = health
        .check(tonic_health::pb::HealthCheckRequest {
            service: "dm_env_rpc.v1.Environment".into(),
        })
        .await
        .expect("health knows the service")
        .into_inner();
    assert_eq!(
        r.status,
        tonic_health::pb::health_check_response::ServingStatus::Serving as i32
    );
}

/// Worlds are bounded per connection (16) and go with their creator: a world nobody
/// joined is destroyed when its creator's stream ends (its match closed, its share of the
/// limits given back), and a world another connection sits in stays, and that connection
/// may destroy it.
#[tokio::test]
async fn worlds_are_bounded_per_connection_and_unjoined_ones_go_with_their_creator() {
    let server = spawn_server().await;
    let mut creator = Conn::open(&server).await;
    let mut names = Vec::new();
    for _ in 0..16 {
        names.push(creator.create(HashMap::new()).await);
    }
    let code = creator
        .refused(Req::CreateWorld(dm::CreateWorldRequest {
            settings: HashMap::new(),
        }))
        .await;
    assert_eq!(code, "too_many_matches");
    assert_eq!(server.app.open_matches(), 16);
    let mut player = Conn::open(&server).await;
    player.join(&names[0], None).await;
    drop(creator);
    eventually(
        std::time::Duration::from_secs(5),
        "the creator's matches closed after it left",
        || async { (server.app.open_matches() <= 1).then_some(()) },
    )
    .await;
    // The joined connection leaves, then destroys the world its creator left.
    player.leave().await;
    assert!(
        matches!(player.destroy(&names[0]).await, Res::DestroyWorld(_)),
        "a joined connection destroys a world whose creator left"
    );
    assert_eq!(server.app.open_matches(), 0);
    server.stop().await;
}

/// Row "the seed copy" of the fairness attacks, over dm_env_rpc: a world's seed is
/// public (the match list shows it), yet a private copy of its generator predicts the
/// world's defender no better than chance, against `random` and the learned mixed table;
/// the finished world's match reproduces exactly from the secret its record reveals.
#[tokio::test]
async fn a_copy_of_a_worlds_public_seed_predicts_its_defender_no_better_than_chance() {
    use support::seeds::{Attack, reproduces, table_of};
    let server = spawn_server().await;
    let game = territory::game::Game::new(territory::game::preset("paper-6x6").unwrap());
    for (seed, opponent) in [
        (41, "paper-6x6/defender/random"),
        (42, "paper-6x6/defender/minimax-q"),
    ] {
        let table = table_of(&server, opponent).await;
        let mut conn = Conn::open(&server).await;
        let world = conn
            .create(settings(&[
                ("seed", int64(seed)),
                ("opponent", text(opponent)),
            ]))
            .await;
        conn.join(&world, None).await;
        let mut moves = 0;
        let mut k = 0;
        conn.step(None).await;
        while moves < 400 {
            let r = conn.step(Some(k % 4)).await;
            k += 1;
            moves += 1;
            if r.state != State::Running as i32 {
                conn.step(None).await;
            }
        }
        let id = match_of_seed(&server, seed).await["id"]
            .as_str()
            .unwrap()
            .to_string();
        let open = server.get(&format!("/v1/matches/{id}")).await.ok(200);
        assert!(open["draw_secret"].is_null(), "hidden while open: {open}");
        conn.leave().await;
        assert!(matches!(conn.destroy(&world).await, Res::DestroyWorld(_)));
        let replay = server
            .get(&format!("/v1/matches/{id}/replay"))
            .await
            .ok(200);
        let mut attack = Attack::new();
        attack.add(&game, seed as u64, &table, &replay);
        attack.assert_chance(&format!("dm_env_rpc against {opponent}"));
        let view = server.get(&format!("/v1/matches/{id}")).await.ok(200);
        reproduces(&game, &view, &table, &replay);
    }
    server.stop().await;
}
