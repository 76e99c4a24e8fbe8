//! The seed copy: what a private copy of a match's public-seed generator predicts of the
//! server seat's moves, and the exact reproduction of a finished match from the secret
//! its record reveals.

use serde_json::Value;

use super::Server;

/// What a copy of a match's public-seed generator predicts of its server seat, over the
/// replay of the match: on the old code a match drew its starts and its server seat's
/// moves from one `Pcg64Mcg` of its public seed, so an entrant that kept a private copy
/// one move ahead knew every server move before it sent its own. The prediction of move
/// `k` depends only on the copy and the position at move `k`, both of which the entrant
/// sees while it plays, so counting hits over the replay is the attack itself.
pub struct Attack {
    moves: usize,
    hits: usize,
    /// The chance rate summed over moves: a guess drawn from the same distribution as the
    /// server's draw matches it with probability `sum_a p_a^2`.
    chance: f64,
    /// The variance of the hit count under chance.
    variance: f64,
}

impl Attack {
    pub fn new() -> Attack {
        Attack {
            moves: 0,
            hits: 0,
            chance: 0.0,
            variance: 0.0,
        }
    }

    /// Adds the moves of one match, seeded `seed`, whose defender is `table`.
    pub fn add(
        &mut self,
        game: &territory::game::Game,
        seed: u64,
        table: &territory::policy::PolicyTable,
        replay: &Value,
    ) {
        use territory::game::Role;
        let mut copy = territory::rng::seeded(seed);
        let index = |role, v: &Value| action_index(game, role, v);
        for episode in replay["episodes"].as_array().unwrap() {
            let drawn = game.sample_start(&mut copy);
            let mut s = game.state_id(
                cell(&episode["invader_start"]),
                cell(&episode["defender_start"]),
            );
            assert_eq!(drawn, s, "the starts follow the public seed");
            for (k, m) in episode["moves"].as_array().unwrap().iter().enumerate() {
                let probs = table.probs(s);
                let predicted = territory::rng::sample(&mut copy, probs);
                let (i, d) = (
                    index(Role::Invader, &m["invader"]),
                    index(Role::Defender, &m["defender"]),
                );
                let c: f64 = probs.iter().map(|p| p * p).sum();
                self.moves += 1;
                self.hits += (predicted == d) as usize;
                self.chance += c;
                self.variance += c * (1.0 - c);
                s = game.step_capped(s, i, d, k as u32 + 1).state;
            }
        }
    }

    /// The hits stay within four standard deviations of the chance rate.
    #[track_caller]
    pub fn assert_chance(&self, what: &str) {
        assert!(self.moves >= 400, "{what}: {} moves", self.moves);
        let bound = self.chance + 4.0 * self.variance.sqrt() + 1.0;
        assert!(
            (self.hits as f64) <= bound,
            "{what}: a copy of the public seed predicted {} of {} server moves (chance {:.1}, bound {bound:.1})",
            self.hits,
            self.moves,
            self.chance
        );
    }
}

/// The defender table of a stored policy.
pub async fn table_of(server: &Server, name: &str) -> territory::policy::PolicyTable {
    let (_, body) = server.app.policy_document(name).await.unwrap();
    territory::policy::Policy::from_json(&body).unwrap().table
}

/// The draws of a finished match reproduce from its revealed record: its starts from the
/// public seed, its server seat's moves from `draw_secret` (ChaCha20, one draw a move).
pub fn reproduces(
    game: &territory::game::Game,
    view: &Value,
    table: &territory::policy::PolicyTable,
    replay: &Value,
) {
    use territory::game::Role;
    let secret: [u8; 32] = hex::decode(view["draw_secret"].as_str().expect("revealed"))
        .unwrap()
        .try_into()
        .unwrap();
    let mut starts = territory::rng::seeded(view["seed"].as_u64().unwrap());
    let mut draws = territory::rng::draws(&secret);
    let index = |role, v: &Value| action_index(game, role, v);
    let mut moves = 0;
    for episode in replay["episodes"].as_array().unwrap() {
        let mut s = game.state_id(
            cell(&episode["invader_start"]),
            cell(&episode["defender_start"]),
        );
        assert_eq!(game.sample_start(&mut starts), s);
        for (k, m) in episode["moves"].as_array().unwrap().iter().enumerate() {
            let d = territory::rng::sample(&mut draws, table.probs(s));
            assert_eq!(d, index(Role::Defender, &m["defender"]), "move {moves}");
            s = game
                .step_capped(s, index(Role::Invader, &m["invader"]), d, k as u32 + 1)
                .state;
            moves += 1;
        }
    }
    assert!(moves > 0);
}

/// A replay's cell, `[x, y]`.
fn cell(v: &Value) -> territory::game::Cell {
    territory::game::Cell {
        x: v[0].as_u64().unwrap() as u8,
        y: v[1].as_u64().unwrap() as u8,
    }
}

/// The index among `role`'s actions of a replay's action name.
fn action_index(game: &territory::game::Game, role: territory::game::Role, v: &Value) -> usize {
    let a: territory::game::Action = serde_json::from_value(v.clone()).unwrap();
    game.action_index(role, a).unwrap()
}
