//! The per-visit schedules, the learners from the later literature, the named constants,
//! and convergence in self-play with random starts, measured exactly (NashConv over every
//! start, from best responses against the solver's values).

use super::super::*;
use crate::game::{Capture, Cell, GameSpec, Start, preset};
use crate::solve::{NashSolution, pair_gaps, shapley};

fn game(name: &str) -> Game {
    Game::new(preset(name).unwrap())
}

fn spec(s: &str) -> LearnerSpec {
    s.parse().unwrap()
}

/// Self-play of `learner` with random starts; returns both players.
fn self_play(g: &Game, learner: &str, iterations: u64, seed: u64) -> (AnyLearner, AnyLearner) {
    let s = spec(learner);
    let mut d = build_learner(g, Role::Defender, &s, None).unwrap();
    let mut i = build_learner(g, Role::Invader, &s, None).unwrap();
    let config = TrainConfig {
        iterations,
        seed,
        random_starts: true,
        eval_episodes: 0,
        ..TrainConfig::default()
    };
    train(g, &mut d, &mut i, &config, &mut |_, _| {});
    (d, i)
}

/// NashConv over every start of the pair, exactly.
fn nash_conv_all(g: &Game, nash: &NashSolution, d: &AnyLearner, i: &AnyLearner) -> f64 {
    pair_gaps(g, nash, &d.policy_table(g), &i.policy_table(g), 1e-10)
        .all_starts
        .nash_conv()
}

/// Two grids of the family besides the presets: a 4x4 with same-cell capture, and a
/// 5x5 whose defender may stay put.
fn family() -> Vec<Game> {
    let four = GameSpec::builder(
        4,
        4,
        [3, 3],
        Start::Fixed(Cell::new(0, 0)),
        Start::Fixed(Cell::new(3, 0)),
    )
    .capture(Capture::SameCell)
    .build()
    .unwrap();
    let five = GameSpec::from_json(
        r#"{"width": 5, "height": 5, "territory": [2, 4], "invader_start": [0, 0],
            "defender_start": [4, 0], "defender_actions": ["up", "down", "left", "right", "stay"]}"#,
    )
    .unwrap();
    vec![Game::new(four), Game::new(five)]
}

#[test]
fn per_visit_rates_are_one_then_about_h_over_n() {
    assert_eq!(visit_rate(10.0, 1), 1.0);
    assert!((visit_rate(10.0, 2) - 11.0 / 12.0).abs() < 1e-15);
    // The usual conditions: the partial sums grow like H log n, the squares stay bounded.
    let (mut sum, mut squares) = (0.0, 0.0);
    for n in 1..=1_000_000 {
        let a = visit_rate(10.0, n);
        sum += a;
        squares += a * a;
    }
    assert!(sum > 100.0, "{sum}");
    assert!(
        squares < 11.0 * 11.0 * std::f64::consts::PI.powi(2) / 6.0,
        "{squares}"
    );
    assert!((effective_horizon(0.0, 0.9) - 10.0).abs() < 1e-12);
    assert_eq!(effective_horizon(3.0, 0.9), 3.0);
}

#[test]
fn minimax_q_counts_each_joint_action_apart() {
    let g = game("paper-2x2");
    let s = g.start_state().unwrap();
    let mut l = MinimaxQ::new(&g, Role::Defender, MinimaxQParams::default());
    let t = |action, opponent, reward| Transition {
        state: s,
        action,
        opponent,
        reward,
        next: s,
        done: true,
    };
    // Entry (0, 0) sees the target 1 four times, then (1, 1) sees 7 once: its first
    // update has rate 1, whatever the other entries went through.
    for _ in 0..4 {
        l.observe(&t(0, 0, 1.0));
    }
    l.observe(&t(1, 1, 7.0));
    l.observe(&t(0, 0, 3.0));
    // Q(0, 0): 1 after the first update, then targets 1, 1, 1, and 3 with rate 11/15.
    let h = 10.0;
    let q00 = 1.0 + (h + 1.0) / (h + 5.0) * (3.0 - 1.0);
    // The matrix is [[q00, 0], [0, 7]]: a 2x2 game without a saddle point.
    let v = q00 * 7.0 / (q00 + 7.0);
    assert!((l.value(s) - v).abs() < 1e-12, "{} vs {v}", l.value(s));
    assert_eq!(l.updates(), 6);
}

#[test]
fn named_constants_start_a_learner_and_single_keys_override_them() {
    let g = game("paper-6x6");
    let l = build_learner(
        &g,
        Role::Defender,
        &spec("wolf-phc:constants=openspiel"),
        None,
    )
    .unwrap();
    assert_eq!(l.parameters()["delta_win_c"], 20000.0);
    assert_eq!(l.parameters()["exploration"], 0.2);
    let l = build_learner(
        &g,
        Role::Defender,
        &spec("wolf-phc:constants=openspiel,exploration=0.1"),
        None,
    )
    .unwrap();
    assert_eq!(l.parameters()["exploration"], 0.1);
    let l = build_learner(&g, Role::Defender, &constants::wolf_reproduction(), None).unwrap();
    assert_eq!(l.parameters()["delta_win_c"], 500.0);
    assert_eq!(l.parameters()["delta_lose_c"], 125.0);
    assert_eq!(l.parameters()["exploration"], 0.05);
    let l = build_learner(&g, Role::Defender, &constants::minimax_q_paper(), None).unwrap();
    assert_eq!(l.parameters()["schedule"], "global");
    let err = |text: &str| {
        build_learner(&g, Role::Defender, &spec(text), None)
            .unwrap_err()
            .to_string()
    };
    assert!(err("wolf-phc:constants=nope").contains("known: openspiel, reproduction"));
    assert!(err("nash-q:constants=paper").contains("has no named constants"));
    assert!(err("nash-q:bonus=-1").contains("bonus must be >= 0"));
    assert!(err("smooth-fp:temperature=0").contains("temperature must be > 0"));
    assert!(err("model-based:replan=1").contains("replan must be > 1"));
    // Every named set builds its learner.
    for c in constants::NAMED {
        let s = LearnerSpec::new(c.algorithm).with("constants", c.name);
        build_learner(&g, Role::Invader, &s, None).unwrap();
    }
}

/// The issue's claim on the new schedule: 10M self-play iterations with random starts
/// reach NashConv <= 0.02 over every start (it is exactly 0 there, for every seed tried).
#[test]
fn minimax_q_with_per_visit_rates_converges_over_every_start() {
    let g = game("paper-6x6");
    let nash = shapley(&g, 1e-10, 100_000);
    for seed in [1, 4] {
        let (d, i) = self_play(&g, "minimax-q", 10_000_000, seed);
        let x = nash_conv_all(&g, &nash, &d, &i);
        assert!(x <= 0.02, "seed {seed}: NashConv {x}");
    }
}

/// A model-free learner at NashConv <= 0.05 over every start after 1M iterations, and
/// the model-based baseline there too, on the 6x6 preset.
#[test]
fn nash_q_and_the_model_based_baseline_converge_within_a_million() {
    let g = game("paper-6x6");
    let nash = shapley(&g, 1e-10, 100_000);
    for learner in ["nash-q", "model-based"] {
        for seed in [1, 2] {
            let (d, i) = self_play(&g, learner, 1_000_000, seed);
            let x = nash_conv_all(&g, &nash, &d, &i);
            assert!(x <= 0.05, "{learner} seed {seed}: NashConv {x}");
        }
    }
}

/// Defaults that are not tuned to the presets alone: on two other grids of the family
/// every learner that can reach equilibrium gets close within a few million iterations.
#[test]
fn default_parameters_converge_on_other_grids_of_the_family() {
    for g in family() {
        let nash = shapley(&g, 1e-10, 100_000);
        for (learner, iterations, bound) in [
            ("minimax-q", 4_000_000, 0.05),
            ("nash-q", 2_000_000, 0.05),
            ("model-based", 1_000_000, 0.01),
            ("smooth-fp", 4_000_000, 0.1),
        ] {
            let (d, i) = self_play(&g, learner, iterations, 1);
            let x = nash_conv_all(&g, &nash, &d, &i);
            let grid = format!("{}x{}", g.spec().width(), g.spec().height());
            assert!(x <= bound, "{learner} on {grid}: NashConv {x}");
        }
    }
}

/// Optimistic Nash Q-learning's two tables bracket the game: in a deterministic game
/// every target of the upper table is at least the true one when its successor's value
/// is, and so by induction V_low <= V* <= V_up in every state, whatever was visited.
#[test]
fn nash_q_bounds_bracket_the_value_of_every_state() {
    let g = game("paper-6x6");
    let nash = shapley(&g, 1e-12, 100_000);
    let (d, i) = self_play(&g, "nash-q", 300_000, 3);
    for (l, sign) in [(&d, 1.0), (&i, -1.0)] {
        let AnyLearner::NashQ(l) = l else {
            panic!("a nash-q learner")
        };
        for s in g.live_states() {
            let v = sign * nash.value(s);
            let (lo, hi) = l.bounds(s);
            assert!(lo <= v + 1e-9 && v <= hi + 1e-9, "{s}: {lo} <= {v} <= {hi}");
        }
    }
}

/// The model-based baseline solves what it has seen: on the 2x2 preset, a short run
/// with random starts sees every joint action, and its values are the game's.
#[test]
fn model_based_values_are_the_games_once_every_joint_action_is_seen() {
    let g = game("paper-2x2");
    let nash = shapley(&g, 1e-12, 100_000);
    let (d, i) = self_play(&g, "model-based", 50_000, 1);
    let x = nash_conv_all(&g, &nash, &d, &i);
    assert!(x < 1e-6, "NashConv {x}");
}

#[test]
fn smooth_fp_beliefs_and_average_play_stay_distributions() {
    let g = game("paper-6x6");
    let (d, _) = self_play(&g, "smooth-fp", 200_000, 2);
    let AnyLearner::SmoothFp(d) = d else {
        panic!("a smooth-fp learner")
    };
    for s in g.live_states() {
        let b = d.belief(s);
        assert!((b.iter().sum::<f64>() - 1.0).abs() < 1e-9, "{b:?}");
        assert!(b.iter().all(|&x| (0.0..=1.0 + 1e-12).contains(&x)));
    }
}

/// Training curves carry NashConv, exactly: at iteration 0 both players are uniform,
/// and the figure is what the solver gives for the uniform pair.
#[test]
fn curves_carry_nash_conv_from_the_start_and_over_every_start() {
    let g = game("paper-6x6");
    let nash = shapley(&g, 1e-10, 100_000);
    let s = spec("nash-q");
    let mut d = build_learner(&g, Role::Defender, &s, None).unwrap();
    let mut i = build_learner(&g, Role::Invader, &s, None).unwrap();
    let config = TrainConfig {
        iterations: 200_000,
        random_starts: true,
        eval_every: 100_000,
        eval_at: vec![1_000, 10_000, 10_000, 250_000],
        eval_episodes: 10,
        exact: true,
        ..TrainConfig::default()
    };
    let run = train(&g, &mut d, &mut i, &config, &mut |_, _| {});
    let at: Vec<u64> = run.curve.iter().map(|p| p.iteration).collect();
    assert_eq!(at, [0, 1_000, 10_000, 100_000, 200_000]);
    let uniform = |r| crate::policy::PolicyTable::uniform(&g, r);
    let gaps = pair_gaps(
        &g,
        &nash,
        &uniform(Role::Defender),
        &uniform(Role::Invader),
        1e-10,
    );
    assert!((run.curve[0].nash_conv.unwrap() - gaps.from_start.nash_conv()).abs() < 1e-9);
    assert!(
        (run.curve[0].nash_conv_all_starts.unwrap() - gaps.all_starts.nash_conv()).abs() < 1e-9
    );
    let last = run.curve.last().unwrap();
    let end = pair_gaps(&g, &nash, &d.policy_table(&g), &i.policy_table(&g), 1e-10);
    assert!((last.nash_conv_all_starts.unwrap() - end.all_starts.nash_conv()).abs() < 1e-12);
    assert!(last.nash_conv_all_starts.unwrap() < 0.05, "{last:?}");
}

#[test]
fn trained_policies_record_their_starts_budget_and_seed() {
    let g = game("paper-2x2");
    let s = spec("minimax-q");
    let mut d = build_learner(&g, Role::Defender, &s, None).unwrap();
    let mut i = build_learner(&g, Role::Invader, &spec("random"), None).unwrap();
    let config = TrainConfig {
        iterations: 1_000,
        seed: 9,
        random_starts: true,
        eval_episodes: 0,
        ..TrainConfig::default()
    };
    train(&g, &mut d, &mut i, &config, &mut |_, _| {});
    let p = trained_policy(&d, &g, &config);
    assert_eq!(
        p.meta.parameters["training"],
        serde_json::json!({"starts": "random", "iterations": 1000, "seed": 9})
    );
    assert_eq!((p.meta.iterations, p.meta.seed), (1_000, 9));
    // A player that did not learn keeps its own provenance.
    let q = trained_policy(&i, &g, &config);
    assert!(q.meta.parameters.get("training").is_none());
}

#[test]
fn log_grids_are_increasing_and_below_the_end() {
    let g = log_grid(1_000, 1_000_000, 10);
    assert_eq!(g.first(), Some(&1_000));
    assert!(g.windows(2).all(|w| w[0] < w[1]));
    assert!(*g.last().unwrap() < 1_000_000);
    assert_eq!(g.len(), 30);
    assert!(log_grid(0, 10, 10).is_empty());
}
