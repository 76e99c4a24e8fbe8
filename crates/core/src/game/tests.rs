use super::*;
use crate::rng::seeded;
use proptest::prelude::*;

fn two_by_two() -> Game {
    Game::new(preset("paper-2x2").unwrap())
}

#[test]
fn presets_match_the_rule_book() {
    let g2 = preset("paper-2x2").unwrap();
    assert_eq!((g2.width(), g2.height()), (2, 2));
    assert_eq!(g2.territory(), Cell::new(1, 1));
    assert_eq!(g2.invader_start(), Start::Fixed(Cell::new(0, 0)));
    assert_eq!(g2.defender_start(), Start::Fixed(Cell::new(1, 1)));
    assert_eq!(g2.actions(Role::Invader), &[Action::Down, Action::Right]);
    assert_eq!(g2.actions(Role::Defender), &[Action::Up, Action::Left]);
    assert_eq!(g2.capture(), Capture::SameCell);
    let g6 = preset("paper-6x6").unwrap();
    assert_eq!((g6.width(), g6.height()), (6, 6));
    assert_eq!(g6.territory(), Cell::new(4, 4));
    assert_eq!(g6.invader_start(), Start::Fixed(Cell::new(0, 0)));
    assert_eq!(g6.defender_start(), Start::Fixed(Cell::new(0, 5)));
    assert_eq!(g6.actions(Role::Invader), &Action::MOVES);
    assert_eq!(g6.capture(), Capture::Neighbourhood);
    assert_eq!(
        (g6.invasion_reward(), g6.discount(), g6.max_steps()),
        (10.0, 0.9, 200)
    );
    assert!(preset("paper-3x3").is_none());
    assert!(
        preset_or_err("nope")
            .unwrap_err()
            .contains("paper-2x2, paper-6x6")
    );
}

#[test]
fn two_by_two_transitions_by_hand() {
    let g = two_by_two();
    let s1 = g.start_state().unwrap();
    let idx = |r, a| g.action_index(r, a).unwrap();
    let (right, down) = (
        idx(Role::Invader, Action::Right),
        idx(Role::Invader, Action::Down),
    );
    let (up, left) = (
        idx(Role::Defender, Action::Up),
        idx(Role::Defender, Action::Left),
    );
    // Same cell: capture at distance 1.
    for (i, d) in [(right, up), (down, left)] {
        let st = g.step(s1, i, d);
        assert_eq!(st.outcome.kind, OutcomeKind::Capture);
        assert_eq!(st.outcome.distance, 1);
        assert_eq!(
            (st.outcome.defender_reward, st.outcome.invader_reward),
            (1.0, -1.0)
        );
    }
    // Crossed: play goes on, and the invader walks in on the next move.
    let st = g.step(s1, right, left);
    assert_eq!(st.outcome.kind, OutcomeKind::Ongoing);
    assert_eq!(g.position(st.state), (Cell::new(1, 0), Cell::new(0, 1)));
    for d in [up, left] {
        let end = g.step(st.state, down, d);
        assert_eq!(end.outcome.kind, OutcomeKind::Invasion);
        assert_eq!(end.outcome.distance, 0);
        assert_eq!(
            (end.outcome.defender_reward, end.outcome.invader_reward),
            (-10.0, 10.0)
        );
    }
    // A move into the wall stays put.
    let after = g.step(st.state, right, left);
    assert_eq!(g.position(after.state), (Cell::new(1, 0), Cell::new(0, 1)));
}

#[test]
fn six_by_six_capture_region_is_three_by_three() {
    let g = Game::new(preset("paper-6x6").unwrap());
    let d = Cell::new(2, 2);
    for x in 0..6u8 {
        for y in 0..6u8 {
            let i = Cell::new(x, y);
            let s = g.state_id(i, d);
            let expect_capture = x.abs_diff(2) <= 1 && y.abs_diff(2) <= 1;
            match g.end_of(s) {
                Some((OutcomeKind::Invasion, 0)) => assert_eq!(i, Cell::new(4, 4)),
                Some((OutcomeKind::Capture, dist)) => {
                    assert!(expect_capture);
                    assert_eq!(dist, i.manhattan(Cell::new(4, 4)));
                }
                None => assert!(!expect_capture && i != Cell::new(4, 4)),
                other => panic!("unexpected {other:?}"),
            }
        }
    }
}

#[test]
fn step_capped_truncates_only_a_live_move_at_the_cap() {
    let spec = preset("paper-6x6").unwrap().with_max_steps(3).unwrap();
    let g = Game::new(spec);
    let s = g.start_state().unwrap();
    let up = g.action_index(Role::Invader, Action::Up).unwrap();
    let dup = g.action_index(Role::Defender, Action::Down).unwrap();
    assert_eq!(
        g.step_capped(s, up, dup, 2).outcome.kind,
        OutcomeKind::Ongoing
    );
    let t = g.step_capped(s, up, dup, 3).outcome;
    assert_eq!(t.kind, OutcomeKind::Truncated);
    assert_eq!(t.distance, 8);
    assert_eq!(t.defender_reward, 0.0);
}

#[test]
fn json_form_round_trips_and_defaults_apply() {
    let spec = GameSpec::from_json(
        r#"{"width": 5, "height": 4, "territory": [4, 3], "invader_start": [0, 0],
            "defender_start": "random"}"#,
    )
    .unwrap();
    assert_eq!(spec.capture(), Capture::Neighbourhood);
    assert_eq!(spec.actions(Role::Defender), &Action::MOVES);
    assert_eq!(spec.defender_start(), Start::Random);
    let text = spec.to_json().to_string();
    for field in [
        "width",
        "height",
        "territory",
        "invader_start",
        "defender_start",
        "capture",
        "invader_actions",
        "defender_actions",
        "invasion_reward",
        "discount",
        "max_steps",
    ] {
        assert!(
            text.contains(&format!("\"{field}\"")),
            "{field} missing in {text}"
        );
    }
    assert_eq!(GameSpec::from_json(&text).unwrap(), spec);
    let p = preset("paper-2x2").unwrap();
    assert_eq!(GameSpec::from_json(&p.to_json().to_string()).unwrap(), p);
}

#[test]
fn bad_specs_name_their_field() {
    let check = |json: &str, field: &str| match GameSpec::from_json(json) {
        Err(SpecJsonError::Spec(e)) => assert_eq!(e.field, field, "{json}: {e}"),
        Err(SpecJsonError::Json(e)) => assert!(e.to_string().contains(field), "{json}: {e}"),
        Ok(_) => panic!("accepted {json}"),
    };
    let base = |extra: &str| {
        format!(
            r#"{{"width": 3, "height": 3, "territory": [2, 2], "invader_start": [0, 0], "defender_start": [2, 0]{extra}}}"#
        )
    };
    check(&base("").replace("\"width\": 3", "\"width\": 0"), "width");
    check(
        &base("").replace("\"height\": 3", "\"height\": 65"),
        "height",
    );
    check(&base("").replace("[2, 2]", "[3, 2]"), "territory");
    check(&base("").replace("[0, 0]", "[2, 2]"), "invader_start");
    check(&base("").replace("[2, 0]", "[1, 1]"), "defender_start");
    check(
        &base("").replace("[2, 0]", "\"anywhere\""),
        "defender_start",
    );
    check(&base(r#", "invader_actions": []"#), "invader_actions");
    check(
        &base(r#", "defender_actions": ["up", "up"]"#),
        "defender_actions",
    );
    check(&base(r#", "defender_actions": ["jump"]"#), "jump");
    check(&base(r#", "capture": "ring""#), "ring");
    check(&base(r#", "discount": 1.0"#), "discount");
    check(&base(r#", "invasion_reward": -1"#), "invasion_reward");
    check(&base(r#", "max_steps": 0"#), "max_steps");
    check(&base(r#", "colour": "red""#), "colour");
    // A 1 x 1 grid has no valid start at all.
    check(
        r#"{"width": 1, "height": 1, "territory": [0, 0], "invader_start": "random", "defender_start": "random"}"#,
        "invader_start",
    );
    assert!(matches!(
        GameSpec::from_json("{"),
        Err(SpecJsonError::Json(_))
    ));
}

fn arb_spec() -> impl Strategy<Value = GameSpec> {
    crate::game::testing::arb_spec(7)
}

proptest! {
    #[test]
    fn random_play_keeps_players_on_the_grid_and_rewards_zero_sum(spec in arb_spec(), seed in any::<u64>()) {
        let g = Game::new(spec.clone());
        let mut rng = seeded(seed);
        let mut s = g.sample_start(&mut rng);
        prop_assert!(g.is_live(s));
        for _ in 0..200 {
            let ia = below(&mut rng, g.num_actions(Role::Invader));
            let da = below(&mut rng, g.num_actions(Role::Defender));
            let (pi, pd) = g.position(s);
            let st = g.step(s, ia, da);
            let (ni, nd) = g.position(st.state);
            prop_assert!(ni.x < spec.width() && ni.y < spec.height());
            prop_assert!(nd.x < spec.width() && nd.y < spec.height());
            prop_assert!(pi.manhattan(ni) <= 1 && pd.manhattan(nd) <= 1);
            prop_assert_eq!(ni, g.action(Role::Invader, ia).apply(pi, spec.width(), spec.height()));
            prop_assert_eq!(st.outcome.defender_reward, -st.outcome.invader_reward);
            prop_assert_eq!(st.outcome.distance, ni.manhattan(spec.territory()));
            prop_assert_eq!(g.end_of(st.state).map(|e| e.0).unwrap_or(OutcomeKind::Ongoing), st.outcome.kind);
            if st.outcome.kind.is_done() {
                s = g.sample_start(&mut rng);
            } else {
                s = st.state;
            }
        }
    }

    #[test]
    fn state_ids_are_dense_and_invertible(spec in arb_spec()) {
        let g = Game::new(spec.clone());
        let mut seen = vec![false; g.num_states()];
        for i in spec.cells() {
            for d in spec.cells() {
                let s = g.state_id(i, d);
                prop_assert!(!seen[s as usize]);
                seen[s as usize] = true;
                prop_assert_eq!(g.position(s), (i, d));
            }
        }
        prop_assert!(seen.iter().all(|&b| b));
        for s in g.start_states() {
            prop_assert!(g.is_live(s));
        }
    }
}

#[test]
fn state_ids_split_exactly_on_the_largest_grid() {
    let spec = GameSpec::builder(64, 64, [63, 63], Start::Random, Start::Random)
        .build()
        .unwrap();
    let g = Game::new(spec.clone());
    let mut rng = seeded(5);
    let corners = [
        Cell::new(0, 0),
        Cell::new(63, 63),
        Cell::new(0, 63),
        Cell::new(63, 0),
    ];
    for k in 0..100_000 {
        let (i, d) = if k < 16 {
            (corners[k % 4], corners[k / 4])
        } else {
            let mut c = || Cell::new(below(&mut rng, 64) as u8, below(&mut rng, 64) as u8);
            (c(), c())
        };
        assert_eq!(g.position(g.state_id(i, d)), (i, d));
    }
}
