//! The solver against the values known by hand (GAME.md) and against its own definitions.

use super::*;
use crate::game::{Action, Cell, Game, GameSpec, Role, preset};
use crate::policy::PolicyTable;
use crate::rng::{below, sample, seeded};
use proptest::prelude::*;

const TOL: f64 = 1e-10;

fn game(name: &str) -> Game {
    Game::new(preset(name).unwrap())
}

/// The paper's fixed invader: right 0.8 / down 0.2 in s1; `everywhere` keeps that mix in
/// every state, otherwise it steps onto the territory when it can.
fn fixed_invader(g: &Game, everywhere: bool) -> PolicyTable {
    let right = g.action_index(Role::Invader, Action::Right).unwrap();
    let down = g.action_index(Role::Invader, Action::Down).unwrap();
    PolicyTable::from_fn(g, Role::Invader, |s, p| {
        p.fill(0.0);
        let (inv, _) = g.position(s);
        let t = g.spec().territory();
        let onto = |a: Action| a.apply(inv, 2, 2) == t;
        if !everywhere && onto(Action::Right) {
            p[right] = 1.0;
        } else if !everywhere && onto(Action::Down) {
            p[down] = 1.0;
        } else {
            p[right] = 0.8;
            p[down] = 0.2;
        }
    })
}

#[test]
fn two_by_two_values_and_policies_match_the_rule_book() {
    let g = game("paper-2x2");
    let nash = shapley(&g, TOL, 10_000);
    let s1 = g.start_state().unwrap();
    assert!(
        (nash.value(s1) + 4.0).abs() < 1e-9,
        "V(s1) = {}",
        nash.value(s1)
    );
    assert!((nash.start_value(&g) + 4.0).abs() < 1e-9);
    for p in nash.defender.probs(s1).iter().chain(nash.invader.probs(s1)) {
        assert!((p - 0.5).abs() < 1e-9);
    }
    // s2 and s3: the invader is one step from the territory and the defender cannot stop it.
    for (i, d) in [((1, 0), (0, 1)), ((0, 1), (1, 0))] {
        let s = g.state_id(Cell::new(i.0, i.1), Cell::new(d.0, d.1));
        assert!((nash.value(s) + 10.0).abs() < 1e-9);
    }
    // Q_D at s1 (rows: defender up, left; columns: invader down, right).
    let mut q = [0.0; 4];
    nash.model.matrix(
        nash.model.ordinal[s1 as usize] as usize,
        &nash.values,
        &mut q,
    );
    for (got, want) in q.iter().zip([-9.0, 1.0, 1.0, -9.0]) {
        assert!((got - want).abs() < 1e-9, "{q:?}");
    }
    // V_I(s1) = 4: the invader's value is the negation.
    assert!((-nash.value(s1) - 4.0).abs() < 1e-9);
}

#[test]
fn six_by_six_value_is_capture_at_two_after_six_moves() {
    let g = game("paper-6x6");
    let nash = shapley(&g, 1e-9, 10_000);
    let want = 2.0 * 0.9f64.powi(5);
    assert!(
        (nash.start_value(&g) - want).abs() < 1e-9,
        "{} vs {want}",
        nash.start_value(&g)
    );
    // Nash play from the start captures at distance 2 (the paper's worst-case distance).
    let eval = evaluate_exact(&g, &nash.defender, &nash.invader);
    assert!((eval.mean_distance - 2.0).abs() < 1e-6, "{eval:?}");
    assert!((eval.defender_return - want).abs() < 1e-6);
    assert!(eval.invasion_rate < 1e-9);
}

#[test]
fn best_response_to_the_fixed_invader_is_up() {
    let g = game("paper-2x2");
    let model = Model::new(&g);
    let s1 = g.start_state().unwrap();
    let up = g.action_index(Role::Defender, Action::Up).unwrap();
    for (everywhere, v_up, v_left) in [(false, -1.0, -7.0), (true, -0.96, -4.94)] {
        let fixed = fixed_invader(&g, everywhere);
        let br = best_response(&g, &model, &fixed, TOL);
        assert_eq!(br.role, Role::Defender);
        assert_eq!(br.policy.probs(s1)[up], 1.0);
        let tol = if everywhere { 0.01 } else { 1e-9 };
        assert!((br.start_value - v_up).abs() < tol, "{}", br.start_value);
        // Left at s1, best play after: the value GAME.md gives.
        let left_first = PolicyTable::from_fn(&g, Role::Defender, |s, p| {
            p.copy_from_slice(br.policy.probs(s));
            if s == s1 {
                p.fill(0.0);
                p[1 - up] = 1.0;
            }
        });
        let v = policy_values(&model, &left_first, &fixed, TOL);
        let v_s1 = v[model.ordinal[s1 as usize] as usize];
        assert!((v_s1 - v_left).abs() < tol, "{v_s1}");
    }
}

#[test]
fn nash_policies_are_unexploitable_and_others_are_not() {
    for name in ["paper-2x2", "paper-6x6"] {
        let g = game(name);
        let nash = shapley(&g, TOL, 10_000);
        for role in Role::BOTH {
            let e = exploitability(&g, &nash, nash.policy(role), TOL);
            assert!(e.abs() < 1e-8, "{name} {role}: {e}");
            let pure = PolicyTable::from_fn(&g, role, |_, p| {
                p.fill(0.0);
                p[0] = 1.0;
            });
            let e = exploitability(&g, &nash, &pure, TOL);
            assert!(e > 0.1, "{name} {role} always-first-action: {e}");
        }
    }
}

#[test]
fn six_by_six_best_response_to_a_random_invader_scores_about_six_point_six() {
    let g = game("paper-6x6");
    let model = Model::new(&g);
    let random = PolicyTable::uniform(&g, Role::Invader);
    let br = best_response(&g, &model, &random, TOL);
    let eval = evaluate_exact(&g, &br.policy, &random);
    // GAME.md: about 6.59 for the discounted best response.
    assert!((eval.mean_distance - 6.59).abs() < 0.02, "{eval:?}");
    assert!(eval.truncation_rate < 1e-6);
}

/// Monte Carlo play of a policy pair from the start, capped at max_steps.
fn simulate(g: &Game, d: &PolicyTable, i: &PolicyTable, episodes: usize, seed: u64) -> f64 {
    let mut rng = seeded(seed);
    let mut total = 0.0;
    for _ in 0..episodes {
        let mut s = g.sample_start(&mut rng);
        for step in 1.. {
            let (a_i, a_d) = (sample(&mut rng, i.probs(s)), sample(&mut rng, d.probs(s)));
            let st = g.step_capped(s, a_i, a_d, step);
            if st.outcome.kind.is_done() {
                total += st.outcome.distance as f64;
                break;
            }
            s = st.state;
        }
    }
    total / episodes as f64
}

#[test]
fn exact_evaluation_agrees_with_simulation() {
    let spec = preset("paper-6x6").unwrap().with_max_steps(30).unwrap();
    let g = Game::new(spec);
    let mut rng = seeded(3);
    let mut random_table = |role| {
        PolicyTable::from_fn(&g, role, |_, p| {
            let w: Vec<f64> = p
                .iter()
                .map(|_| 0.05 + below(&mut rng, 100) as f64)
                .collect();
            let sum: f64 = w.iter().sum();
            for (x, y) in p.iter_mut().zip(w) {
                *x = y / sum;
            }
        })
    };
    let (d, i) = (random_table(Role::Defender), random_table(Role::Invader));
    let exact = evaluate_exact(&g, &d, &i);
    let total = exact.capture_rate + exact.invasion_rate + exact.truncation_rate;
    assert!((total - 1.0).abs() < 1e-9, "{exact:?}");
    let mc = simulate(&g, &d, &i, 200_000, 11);
    // Distances are at most 10: the standard error of 200k episodes is below 0.01.
    assert!(
        (mc - exact.mean_distance).abs() < 0.04,
        "mc {mc} exact {exact:?}"
    );
}

fn arb_spec() -> impl Strategy<Value = GameSpec> {
    crate::game::testing::arb_spec(5)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// V* is a fixed point of the Shapley operator, the policies are distributions, and
    /// neither Nash policy can be exploited.
    #[test]
    fn shapley_solution_is_a_fixed_point(spec in arb_spec()) {
        let g = Game::new(spec);
        let nash = shapley(&g, 1e-10, 100_000);
        let m = &nash.model;
        let mut q = vec![0.0; m.rows * m.cols];
        for k in 0..m.len() {
            m.matrix(k, &nash.values, &mut q);
            let lp = matrix::solve_lp(&q, m.rows, m.cols).unwrap();
            prop_assert!((lp.value - nash.values[k]).abs() < 1e-6, "state {k}: {} vs {}", lp.value, nash.values[k]);
            let s = m.states[k];
            for table in [&nash.defender, &nash.invader] {
                let p = table.probs(s);
                prop_assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-9);
                prop_assert!(p.iter().all(|&x| x >= 0.0));
            }
        }
        for role in Role::BOTH {
            let e = exploitability(&g, &nash, nash.policy(role), 1e-10);
            prop_assert!(e.abs() < 1e-6, "{role}: {e}");
        }
    }
}
