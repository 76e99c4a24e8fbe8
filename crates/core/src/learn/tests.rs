//! The paper's claims on reduced budgets, checked against the exact answers, and the
//! learners' invariants.

use super::*;
use crate::game::{Action, GameSpec, Start, preset};
use crate::learn::constants::wolf_reproduction as wolf_spec;
use crate::solve::evaluate_exact;
use proptest::prelude::*;

fn game(name: &str) -> Game {
    Game::new(preset(name).unwrap())
}

fn spec(s: &str) -> LearnerSpec {
    s.parse().unwrap()
}

/// Trains both players and returns them with the run.
fn run(
    g: &Game,
    d: &LearnerSpec,
    i: &LearnerSpec,
    iterations: u64,
    seed: u64,
) -> (AnyLearner, AnyLearner, TrainRun) {
    let mut dl = build_learner(g, Role::Defender, d, None).unwrap();
    let mut il = build_learner(g, Role::Invader, i, None).unwrap();
    let config = TrainConfig {
        iterations,
        seed,
        eval_every: iterations / 4,
        eval_episodes: 200,
        ..TrainConfig::default()
    };
    let r = train(g, &mut dl, &mut il, &config, &mut |_, _| {});
    (dl, il, r)
}

fn start_probs(g: &Game, l: &AnyLearner) -> Vec<f64> {
    let mut p = vec![0.0; g.num_actions(l.role())];
    l.policy_probs(g.start_state().unwrap(), &mut p);
    p
}

#[test]
fn two_by_two_self_play_ends_near_the_nash_policy() {
    let g = game("paper-2x2");
    for (name, s) in [
        ("minimax-q", spec("minimax-q")),
        ("wolf-phc", wolf_spec()),
        ("wolf-phc defaults", spec("wolf-phc")),
    ] {
        for seed in [1, 2, 3] {
            let (d, i, _) = run(&g, &s, &s, 200_000, seed);
            for p in start_probs(&g, &d).into_iter().chain(start_probs(&g, &i)) {
                assert!((p - 0.5).abs() <= 0.05, "{name} seed {seed}: {p}");
            }
        }
    }
}

#[test]
fn against_the_fixed_invader_wolf_finds_the_best_response_and_minimax_q_does_not() {
    let g = game("paper-2x2");
    let up = g.action_index(Role::Defender, Action::Up).unwrap();
    let fixed = spec("fixed-0.8-right");
    for seed in [1, 2, 3] {
        let (wolf, _, _) = run(&g, &wolf_spec(), &fixed, 100_000, seed);
        assert!(
            start_probs(&g, &wolf)[up] > 0.95,
            "seed {seed}: {:?}",
            start_probs(&g, &wolf)
        );
        let (wolf_defaults, _, _) = run(&g, &spec("wolf-phc"), &fixed, 100_000, seed);
        assert!(start_probs(&g, &wolf_defaults)[up] > 0.95);
        let (mq, _, _) = run(&g, &spec("minimax-q"), &fixed, 100_000, seed);
        assert!(
            (start_probs(&g, &mq)[up] - 0.5).abs() < 0.1,
            "seed {seed}: {:?}",
            start_probs(&g, &mq)
        );
    }
}

#[test]
fn six_by_six_self_play_ends_near_distance_two() {
    let g = game("paper-6x6");
    for (s, iterations) in [(spec("minimax-q"), 1_000_000), (wolf_spec(), 5_000_000)] {
        for seed in [1, 2] {
            let (d, i, r) = run(&g, &s, &s, iterations, seed);
            let exact = evaluate_exact(&g, &d.policy_table(&g), &i.policy_table(&g));
            assert!(
                (exact.mean_distance - 2.0).abs() <= 0.3,
                "{} seed {seed}: {exact:?}",
                s.algorithm
            );
            let last = r.curve.last().unwrap();
            assert_eq!(last.iteration, iterations);
            assert!(
                (last.mean_distance - 2.0).abs() <= 0.3,
                "{} seed {seed}: last test {last:?}",
                s.algorithm
            );
        }
    }
}

#[test]
fn same_seed_same_numbers() {
    let g = game("paper-6x6");
    for s in [
        "minimax-q",
        "wolf-phc",
        "phc",
        "q-learning",
        "nash-q",
        "smooth-fp",
        "model-based",
    ] {
        let (d1, i1, r1) = run(&g, &spec(s), &spec("random"), 30_000, 7);
        let (d2, i2, r2) = run(&g, &spec(s), &spec("random"), 30_000, 7);
        assert_eq!(r1, r2, "{s}");
        assert_eq!(d1.policy_table(&g), d2.policy_table(&g));
        assert_eq!(i1.policy_table(&g), i2.policy_table(&g));
        let (d3, _, _) = run(&g, &spec(s), &spec("random"), 30_000, 8);
        assert_ne!(
            d1.policy_table(&g),
            d3.policy_table(&g),
            "{s}: another seed gave the same policy"
        );
    }
}

#[test]
fn minimax_q_learning_rate_follows_the_paper() {
    let named = constants::named(Algorithm::MinimaxQ, "paper").unwrap();
    let p: MinimaxQParams = serde_json::from_value(serde_json::Value::Object(named)).unwrap();
    assert_eq!(p.schedule, Schedule::Global);
    assert!((p.decay() - 0.9999954).abs() < 1e-7, "{}", p.decay());
    let g = game("paper-2x2");
    let mut l = MinimaxQ::new(&g, Role::Defender, p);
    let s = g.start_state().unwrap();
    for _ in 0..1_000_000 {
        l.observe(&Transition {
            state: s,
            action: 0,
            opponent: 1,
            reward: 1.0,
            next: s,
            done: true,
        });
    }
    assert!((l.alpha() - 0.01).abs() < 1e-6, "{}", l.alpha());
    assert_eq!(l.updates(), 1_000_000);
}

#[test]
fn q_learning_and_phc_learn_the_best_response_to_the_fixed_invader() {
    let g = game("paper-2x2");
    let up = g.action_index(Role::Defender, Action::Up).unwrap();
    for s in ["q-learning", "phc"] {
        let (d, _, _) = run(&g, &spec(s), &spec("fixed-0.8-right"), 100_000, 1);
        assert!(
            start_probs(&g, &d)[up] > 0.95,
            "{s}: {:?}",
            start_probs(&g, &d)
        );
    }
}

#[test]
fn learner_specs_parse_and_reject_clearly() {
    let g = game("paper-6x6");
    let s = spec("wolf-phc:exploration=0.1,delta_win_c=30000");
    let l = build_learner(&g, Role::Defender, &s, None).unwrap();
    assert_eq!(l.parameters()["exploration"], 0.1);
    assert_eq!(l.parameters()["delta_win_c"], 30000.0);
    let err = |text: &str, role| match text.parse::<LearnerSpec>() {
        Err(e) => e.to_string(),
        Ok(s) => build_learner(&g, role, &s, None).unwrap_err().to_string(),
    };
    assert!(err("sarsa", Role::Defender).contains("unknown algorithm \"sarsa\""));
    assert!(err("minimax-q:speed=3", Role::Defender).contains("unknown field `speed`"));
    assert!(
        err("minimax-q:exploration=2", Role::Defender).contains("exploration must be in [0, 1]")
    );
    assert!(err("wolf-phc:delta_lose_c=30000", Role::Defender).contains("delta_lose > delta_win"));
    assert!(err("fixed-0.8-right", Role::Defender).contains("invader policy"));
    assert!(err("random:x=1", Role::Invader).contains("takes no parameters"));
    assert!(err("minimax-q:alpha", Role::Invader).contains("key=value"));
    // The fixed invader needs right and down.
    let up_only = Game::new(
        GameSpec::builder(
            3,
            3,
            [2, 2],
            Start::Fixed(Cell::new(0, 0)),
            Start::Fixed(Cell::new(2, 0)),
        )
        .invader_actions(&[Action::Up, Action::Left])
        .build()
        .unwrap(),
    );
    let e = build_learner(&up_only, Role::Invader, &spec("fixed-0.8-right"), None).unwrap_err();
    assert!(e.to_string().contains("right and down"), "{e}");
}

use crate::game::Cell;

fn arb_spec() -> impl Strategy<Value = GameSpec> {
    crate::game::testing::arb_spec(5)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Whatever the game, every learner's policy stays a distribution in every live state.
    #[test]
    fn policies_stay_distributions(spec in arb_spec(), seed in any::<u64>()) {
        let g = Game::new(spec);
        for algo in ["minimax-q", "wolf-phc", "phc", "q-learning", "nash-q", "smooth-fp", "model-based", "random", "nash"] {
            let s: LearnerSpec = algo.parse().unwrap();
            let mut d = build_learner(&g, Role::Defender, &s, None).unwrap();
            let mut i = build_learner(&g, Role::Invader, &s, None).unwrap();
            let config = TrainConfig { iterations: 3_000, seed, eval_episodes: 5, ..TrainConfig::default() };
            let r = train(&g, &mut d, &mut i, &config, &mut |_, _| {});
            for p in &r.curve {
                prop_assert!((p.capture_rate + p.invasion_rate + p.truncation_rate - 1.0).abs() < 1e-9);
            }
            for l in [&d, &i] {
                let t = l.policy_table(&g);
                for st in g.live_states() {
                    let p = t.probs(st);
                    prop_assert!(p.iter().all(|&x| (-1e-12..=1.0 + 1e-12).contains(&x)), "{algo}: {p:?}");
                    prop_assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-9, "{algo}: {p:?}");
                }
            }
        }
    }
}

mod newer;
