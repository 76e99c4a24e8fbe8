//! The training loop of the paper: both players act, the game steps, both learn; every
//! `eval_every` iterations the current policies are frozen and tested from the start.

use serde::{Deserialize, Serialize};

use super::{Learner, Transition};
use crate::game::{Game, OutcomeKind, Role, Start, StateId};
use crate::policy::{Policy, PolicyTable};
use crate::rng::{TerritoryRng, sample, seeded};
use crate::solve::{
    Evaluation, NashSolution, SHAPLEY_MAX_SWEEPS, SHAPLEY_TOLERANCE, all_starts, pair_gaps_at,
    shapley,
};

/// How a training run goes.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TrainConfig {
    /// Iterations: joint moves, each followed by both players' updates.
    pub iterations: u64,
    /// Seed of the run (training and test play use separate streams derived from it).
    pub seed: u64,
    /// Whether learning episodes start at random valid positions instead of the game's start.
    pub random_starts: bool,
    /// Test every this many iterations (0: only at the start and the end).
    pub eval_every: u64,
    /// Further iterations to test at, besides every `eval_every` (for example a
    /// logarithmic grid that resolves the early part of a long run).
    pub eval_at: Vec<u64>,
    /// Test episodes per test, played from the game's start with frozen policies and
    /// capped at the game's `max_steps` (0: no tests, the curve stays empty).
    pub eval_episodes: u32,
    /// Cap on learning episodes (restart after this many moves); `None`: learning
    /// ignores the cap, as in the paper.
    pub learn_max_steps: Option<u32>,
    /// Whether every test also computes both policies' exploitability exactly (best
    /// responses against the solver's value), from the start and over every start.
    pub exact: bool,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            iterations: 100_000,
            seed: 1,
            random_starts: false,
            eval_every: 0,
            eval_at: Vec::new(),
            eval_episodes: 100,
            learn_max_steps: None,
            exact: false,
        }
    }
}

/// One test during learning.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct CurvePoint {
    /// Iterations done when the test ran.
    pub iteration: u64,
    /// Mean terminal distance over the test episodes.
    pub mean_distance: f64,
    /// Fraction of test episodes ending in a capture.
    pub capture_rate: f64,
    /// Fraction ending in an invasion.
    pub invasion_rate: f64,
    /// Fraction reaching the step cap.
    pub truncation_rate: f64,
    /// The defender's policy at the start state (empty when the start is random).
    pub defender_start: Vec<f64>,
    /// The invader's policy at the start state (empty when the start is random).
    pub invader_start: Vec<f64>,
    /// NashConv of the frozen pair from the game's start: the sum of both policies'
    /// exploitability in discounted defender reward, computed exactly (absent when the
    /// run did not ask for exact tests).
    #[serde(default)]
    pub nash_conv: Option<f64>,
    /// NashConv averaged over every valid start of the grid (the distribution random
    /// starts draw from), computed exactly (absent when the run did not ask for it).
    #[serde(default)]
    pub nash_conv_all_starts: Option<f64>,
}

/// What a training run produced besides the trained players.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TrainRun {
    /// The tests, in order (the first at iteration 0, the last at the end; none when
    /// `eval_episodes` is 0).
    pub curve: Vec<CurvePoint>,
    /// Learning episodes finished (captures and invasions).
    pub episodes: u64,
}

/// The policy of a trained player with its provenance: the learner's parameters and,
/// under their key `training`, what it learned from: `starts` (`random`: every valid
/// start, each equally likely; `game`: the game's own starts), `iterations` and `seed`.
/// A player that did not learn (a fixed policy) keeps its own provenance.
pub fn trained_policy(learner: &dyn Learner, game: &Game, config: &TrainConfig) -> Policy {
    let mut policy = learner.to_policy(game, config.iterations, config.seed);
    if learner.updates() > 0
        && let serde_json::Value::Object(map) = &mut policy.meta.parameters
    {
        map.insert(
            "training".into(),
            serde_json::json!({
                "starts": if config.random_starts { "random" } else { "game" },
                "iterations": config.iterations,
                "seed": config.seed,
            }),
        );
    }
    policy
}

/// A logarithmic grid of test iterations: `per_decade` points in every factor of ten,
/// from `from` up to (not including) `iterations`, rounded to whole iterations.
pub fn log_grid(from: u64, iterations: u64, per_decade: u32) -> Vec<u64> {
    let mut out = Vec::new();
    if from == 0 || per_decade == 0 {
        return out;
    }
    let step = 10f64.powf(1.0 / per_decade as f64);
    let mut x = from as f64;
    while x < iterations as f64 {
        let t = x.round() as u64;
        if out.last() != Some(&t) {
            out.push(t);
        }
        x *= step;
    }
    out
}

/// Iterations between two progress reports.
const PROGRESS_CHUNK: u64 = 1 << 16;

/// Seed of the test-play stream of a run with seed `seed`.
fn eval_seed(seed: u64) -> u64 {
    seed ^ 0x9E37_79B9_7F4A_7C15
}

/// What exact tests need, prepared once per run.
struct Exact {
    nash: NashSolution,
    starts: Vec<StateId>,
    every: Vec<StateId>,
}

impl Exact {
    fn new(game: &Game) -> Exact {
        Exact {
            nash: shapley(game, SHAPLEY_TOLERANCE, SHAPLEY_MAX_SWEEPS),
            starts: game.start_states(),
            every: all_starts(game),
        }
    }
}

/// Trains `defender` and `invader` against each other on `game`. `progress` is called
/// now and then with the iterations done so far and the curve so far.
pub fn train<D: Learner, I: Learner>(
    game: &Game,
    defender: &mut D,
    invader: &mut I,
    config: &TrainConfig,
    progress: &mut dyn FnMut(u64, &[CurvePoint]),
) -> TrainRun {
    train_until(game, defender, invader, config, progress, &|| false)
        .expect("a run that is never stopped finishes")
}

/// [`train`], asking `stop` between two chunks of iterations (at most 65,536 joint moves
/// apart, and before every test): `None` when it said to stop, the players left as they
/// were then.
pub fn train_until<D: Learner, I: Learner>(
    game: &Game,
    defender: &mut D,
    invader: &mut I,
    config: &TrainConfig,
    progress: &mut dyn FnMut(u64, &[CurvePoint]),
    stop: &dyn Fn() -> bool,
) -> Option<TrainRun> {
    assert_eq!(
        defender.role(),
        Role::Defender,
        "defender plays the defender"
    );
    assert_eq!(invader.role(), Role::Invader, "invader plays the invader");
    let mut rng = seeded(config.seed);
    let mut eval_rng = seeded(eval_seed(config.seed));
    let starts = if config.random_starts {
        Game::new(
            game.spec()
                .clone()
                .with_starts(Start::Random, Start::Random)
                .expect("a valid game has a valid random start"),
        )
    } else {
        game.clone()
    };
    let testing = config.eval_episodes > 0;
    let exact = (testing && config.exact).then(|| Exact::new(game));
    let exact = exact.as_ref();
    let mut curve = Vec::new();
    if testing {
        curve.push(test(
            game,
            defender,
            invader,
            config,
            0,
            &mut eval_rng,
            exact,
        ));
    }
    let mut extra: Vec<u64> = config
        .eval_at
        .iter()
        .copied()
        .filter(|&t| t > 0 && t < config.iterations)
        .collect();
    extra.sort_unstable();
    extra.dedup();
    let mut extra = extra.into_iter().peekable();
    let mut state = starts.sample_start(&mut rng);
    let mut steps = 0u32;
    let mut episodes = 0u64;
    let mut done = 0u64;
    while done < config.iterations {
        if stop() {
            return None;
        }
        let mut until = (done + PROGRESS_CHUNK).min(config.iterations);
        if let Some(tests) = done.checked_div(config.eval_every) {
            until = until.min((tests + 1) * config.eval_every);
        }
        while extra.next_if(|&t| t <= done).is_some() {}
        if let Some(&t) = extra.peek() {
            until = until.min(t);
        }
        for _ in done..until {
            let a_d = defender.act(state, &mut rng);
            let a_i = invader.act(state, &mut rng);
            let step = game.step(state, a_i, a_d);
            let over = step.outcome.kind.is_done();
            defender.observe(&Transition {
                state,
                action: a_d,
                opponent: a_i,
                reward: step.outcome.defender_reward,
                next: step.state,
                done: over,
            });
            invader.observe(&Transition {
                state,
                action: a_i,
                opponent: a_d,
                reward: step.outcome.invader_reward,
                next: step.state,
                done: over,
            });
            steps += 1;
            if over || config.learn_max_steps.is_some_and(|cap| steps >= cap) {
                episodes += over as u64;
                state = starts.sample_start(&mut rng);
                steps = 0;
            } else {
                state = step.state;
            }
        }
        done = until;
        let at_eval = (config.eval_every > 0 && done.is_multiple_of(config.eval_every))
            || extra.peek() == Some(&done);
        if testing && (at_eval || done == config.iterations) {
            if stop() {
                return None;
            }
            curve.push(test(
                game,
                defender,
                invader,
                config,
                done,
                &mut eval_rng,
                exact,
            ));
        }
        progress(done, &curve);
    }
    Some(TrainRun { curve, episodes })
}

fn test<D: Learner, I: Learner>(
    game: &Game,
    defender: &D,
    invader: &I,
    config: &TrainConfig,
    iteration: u64,
    rng: &mut TerritoryRng,
    exact: Option<&Exact>,
) -> CurvePoint {
    let (d, i) = (defender.policy_table(game), invader.policy_table(game));
    let eval = simulate(game, &d, &i, config.eval_episodes, rng);
    let gaps = exact.map(|x| {
        pair_gaps_at(
            game,
            &x.nash,
            &d,
            &i,
            &x.starts,
            &x.every,
            SHAPLEY_TOLERANCE,
        )
    });
    let at_start = |t: &PolicyTable| {
        game.start_state()
            .map(|s| t.probs(s).to_vec())
            .unwrap_or_default()
    };
    CurvePoint {
        iteration,
        mean_distance: eval.mean_distance,
        capture_rate: eval.capture_rate,
        invasion_rate: eval.invasion_rate,
        truncation_rate: eval.truncation_rate,
        defender_start: at_start(&d),
        invader_start: at_start(&i),
        nash_conv: gaps.map(|g| g.from_start.nash_conv()),
        nash_conv_all_starts: gaps.map(|g| g.all_starts.nash_conv()),
    }
}

/// Plays `episodes` episodes of two fixed policies from the game's start, capped at
/// `max_steps`, and averages them (the Monte Carlo counterpart of
/// [`crate::solve::evaluate_exact`]).
pub fn simulate(
    game: &Game,
    defender: &PolicyTable,
    invader: &PolicyTable,
    episodes: u32,
    rng: &mut TerritoryRng,
) -> Evaluation {
    let mut out = Evaluation {
        mean_distance: 0.0,
        capture_rate: 0.0,
        invasion_rate: 0.0,
        truncation_rate: 0.0,
        mean_steps: 0.0,
        defender_return: 0.0,
    };
    if episodes == 0 {
        return out;
    }
    let gamma = game.spec().discount();
    for _ in 0..episodes {
        let mut s = game.sample_start(rng);
        let mut discount = 1.0;
        for n in 1.. {
            let a_d = sample(rng, defender.probs(s));
            let a_i = sample(rng, invader.probs(s));
            let st = game.step_capped(s, a_i, a_d, n);
            match st.outcome.kind {
                OutcomeKind::Ongoing => {
                    s = st.state;
                    discount *= gamma;
                    continue;
                }
                OutcomeKind::Capture => out.capture_rate += 1.0,
                OutcomeKind::Invasion => out.invasion_rate += 1.0,
                OutcomeKind::Truncated => out.truncation_rate += 1.0,
            }
            out.mean_distance += st.outcome.distance as f64;
            out.mean_steps += n as f64;
            out.defender_return += discount * st.outcome.defender_reward;
            break;
        }
    }
    let k = episodes as f64;
    for x in [
        &mut out.mean_distance,
        &mut out.capture_rate,
        &mut out.invasion_rate,
        &mut out.truncation_rate,
        &mut out.mean_steps,
        &mut out.defender_return,
    ] {
        *x /= k;
    }
    out
}
