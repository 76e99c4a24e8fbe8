use std::collections::BTreeSet;

use super::ratings::{self, PRIOR_SD};
use super::*;
use crate::game::preset;
use crate::rng::{seeded, unit_f64};
use crate::solve::{SHAPLEY_MAX_SWEEPS, SHAPLEY_TOLERANCE, evaluate_exact, shapley};

#[test]
fn the_round_robin_has_every_ordered_pair_once() {
    for n in 0..7 {
        let rr = round_robin(n);
        assert_eq!(rr.len(), n * n.saturating_sub(1));
        let pairs: BTreeSet<(usize, usize)> = rr.iter().map(|p| (p.defender, p.invader)).collect();
        assert_eq!(pairs.len(), rr.len(), "no pairing twice");
        assert!(
            rr.iter()
                .all(|p| p.defender != p.invader && p.defender < n && p.invader < n)
        );
        assert!(rr.iter().enumerate().all(|(k, p)| p.index as usize == k));
    }
}

#[test]
fn pairing_seeds_differ() {
    let seeds: BTreeSet<u64> = (0..1000).map(|k| pairing_seed(7, k)).collect();
    assert_eq!(seeds.len(), 1000);
    assert_ne!(pairing_seed(7, 0), pairing_seed(8, 0));
}

#[test]
fn simulated_nash_play_agrees_with_the_exact_evaluation() {
    let game = Game::new(preset("paper-6x6").unwrap());
    let nash = shapley(&game, SHAPLEY_TOLERANCE, SHAPLEY_MAX_SWEEPS);
    // Against a random invader the terminal distance varies (Nash against Nash always
    // ends at distance 2 on this board).
    let random = PolicyTable::uniform(&game, Role::Invader);
    let (d, i) = (nash.policy(Role::Defender), &random);
    let exact = evaluate_exact(&game, d, i);
    let r = play_pairing(&game, d, i, 20_000, 3, None);
    assert_eq!(r.episodes, 20_000);
    assert_eq!(r.captures + r.invasions + r.truncations, r.episodes);
    assert_eq!(r.distances.iter().sum::<u64>(), 20_000);
    let infos = [
        EntrantInfo {
            name: "a".into(),
            exploitability: [None, None],
        },
        EntrantInfo {
            name: "b".into(),
            exploitability: [None, None],
        },
    ];
    let p = Pairing {
        index: 0,
        defender: 0,
        invader: 1,
    };
    let s = standings(&infos, &[(p, r.clone())], exact.mean_distance);
    let row = &s.defender[0];
    let [lo, hi] = row.ci95.unwrap();
    // The exact mean lies inside a 99.99% interval of the simulation.
    let half = (hi - lo) / 2.0 * (3.9 / 1.96);
    let mean = r.mean_distance().unwrap();
    assert!(
        (mean - exact.mean_distance).abs() < half,
        "{mean} vs {}",
        exact.mean_distance
    );
    assert!((r.captures as f64 / 20_000.0 - exact.capture_rate).abs() < 0.02);
    // Same seed, same episodes.
    assert_eq!(
        play_pairing(&game, d, i, 500, 9, None),
        play_pairing(&game, d, i, 500, 9, None)
    );
}

#[test]
fn logged_episodes_replay_to_their_recorded_outcome() {
    let game = Game::new(preset("paper-6x6").unwrap());
    let d = PolicyTable::uniform(&game, Role::Defender);
    let i = PolicyTable::uniform(&game, Role::Invader);
    let mut logs = Vec::new();
    let r = play_pairing(&game, &d, &i, 200, 5, Some(&mut |e| logs.push(e)));
    assert_eq!(logs.len(), 200);
    let mut again = PairingResult::default();
    for e in &logs {
        let mut s = e.start;
        for (n, m) in e.moves.iter().enumerate() {
            let st = game.step_capped(s, m[0] as usize, m[1] as usize, n as u32 + 1);
            s = st.state;
            if n + 1 == e.moves.len() {
                assert_eq!(st.outcome.kind, e.kind);
                assert_eq!(st.outcome.distance, e.distance);
                again.add(st.outcome.kind, st.outcome.distance);
            } else {
                assert_eq!(st.outcome.kind, OutcomeKind::Ongoing);
            }
        }
    }
    assert_eq!(again, r);
    // Logging does not change the draws.
    assert_eq!(play_pairing(&game, &d, &i, 200, 5, None), r);
}

fn result(distances: &[u32]) -> PairingResult {
    let mut r = PairingResult::default();
    for &d in distances {
        r.add(
            if d == 0 {
                OutcomeKind::Invasion
            } else {
                OutcomeKind::Capture
            },
            d,
        );
    }
    r
}

#[test]
fn standings_by_hand() {
    let infos: Vec<EntrantInfo> = ["a", "b", "c"]
        .iter()
        .enumerate()
        .map(|(k, n)| EntrantInfo {
            name: n.to_string(),
            exploitability: [Some(k as f64), None],
        })
        .collect();
    let rr = round_robin(3);
    // a defends: 1 and 3 against b, 5 against c.
    let dist = |p: &Pairing| -> Vec<u32> {
        match (p.defender, p.invader) {
            (0, 1) => vec![1, 3],
            (0, 2) => vec![5],
            (1, 0) => vec![0, 0],
            (1, 2) => vec![2, 2],
            (2, 0) => vec![4, 0],
            (2, 1) => vec![],
            _ => unreachable!(),
        }
    };
    let results: Vec<(Pairing, PairingResult)> =
        rr.iter().map(|p| (*p, result(&dist(p)))).collect();
    let s = standings(&infos, &results, 2.0);
    let a = s.defender.iter().find(|x| x.name == "a").unwrap();
    assert_eq!(a.episodes, 3);
    assert!((a.mean_distance.unwrap() - 3.0).abs() < 1e-12);
    // Sample sd of 1, 3, 5 is 2: the interval is 3 -+ 1.96 * 2 / sqrt(3).
    let [lo, hi] = a.ci95.unwrap();
    assert!(
        (hi - 3.0 - 1.96 * 2.0 / 3f64.sqrt()).abs() < 1e-12
            && (3.0 - lo - (hi - 3.0)).abs() < 1e-12
    );
    assert_eq!(a.exploitability, Some(0.0));
    assert!((a.invasion_rate.unwrap() - 0.0).abs() < 1e-12);
    // b defends 0, 0, 2, 2: mean 1, half its episodes invaded.
    let b = s.defender.iter().find(|x| x.name == "b").unwrap();
    assert!((b.mean_distance.unwrap() - 1.0).abs() < 1e-12);
    assert!((b.invasion_rate.unwrap() - 0.5).abs() < 1e-12);
    // Order: defenders by mean distance, highest first; invaders lowest first.
    let names = |v: &[Standing]| v.iter().map(|x| x.name.clone()).collect::<Vec<_>>();
    // c defends 4, 0: mean 2.
    assert_eq!(names(&s.defender), ["a", "c", "b"]);
    // Invader a faced 0, 0, 4, 0 (mean 1); b faced 1, 3 (2); c faced 5, 2, 2 (3).
    assert_eq!(names(&s.invader), ["a", "b", "c"]);
    assert_eq!(s.pairwise.mean_distance[0][1], Some(2.0));
    assert_eq!(s.pairwise.mean_distance[2][1], None);
    assert_eq!(s.pairwise.mean_distance[1][1], None);
    // Ratings: higher mean distance as defender goes with a higher defender rating here.
    let rating = |v: &[Standing], n: &str| v.iter().find(|x| x.name == n).unwrap().rating.unwrap();
    assert!(rating(&s.defender, "a") > rating(&s.defender, "b"));
    assert!(rating(&s.invader, "a") > rating(&s.invader, "c"));
}

#[test]
fn ties_count_half_and_forfeits_count_as_lost_episodes() {
    let mut r = result(&[1, 2, 2, 3]);
    assert_eq!(r.defender_wins(2.0), (2.0, 4.0));
    assert_eq!(r.defender_wins(1.5), (3.0, 4.0));
    r.forfeited_by = Some(Role::Invader);
    r.unplayed = 6;
    assert_eq!(r.defender_wins(2.0), (8.0, 10.0));
    r.forfeited_by = Some(Role::Defender);
    assert_eq!(r.defender_wins(2.0), (2.0, 10.0));
}

/// The one-pairing posterior: d = -v by symmetry of the prior, and
/// w - t sigmoid(2d) = d / PRIOR_SD^2, solved here by bisection.
#[test]
fn one_pairing_ratings_solve_their_first_order_condition() {
    for (w, t) in [
        (7.0, 10.0),
        (10.0, 10.0),
        (0.0, 50.0),
        (25.0, 50.0),
        (990.0, 1000.0),
    ] {
        let fit = ratings::fit(
            1,
            &[ratings::Game {
                defender: 0,
                invader: 0,
                defender_wins: w,
                total: t,
            }],
        )
        .unwrap();
        let f = |d: f64| w - t / (1.0 + (-2.0 * d).exp()) - d / (PRIOR_SD * PRIOR_SD);
        let (mut lo, mut hi) = (-50.0, 50.0);
        for _ in 0..200 {
            let mid = (lo + hi) / 2.0;
            if f(mid) > 0.0 { lo = mid } else { hi = mid }
        }
        assert!(
            (fit.defender[0] - lo).abs() < 1e-8,
            "{w}/{t}: {} vs {lo}",
            fit.defender[0]
        );
        assert!((fit.invader[0] + lo).abs() < 1e-8);
        // Laplace standard error in the sum-zero gauge: the negative Hessian is
        // [[h + p, -h], [-h, h + p]] with h = t s (1 - s) and p the prior precision; the
        // contrast x = d - v has variance 2 / (2h + p) and d = x / 2.
        let s = 1.0 / (1.0 + (-2.0 * lo).exp());
        let (h, p) = (t * s * (1.0 - s), 1.0 / (PRIOR_SD * PRIOR_SD));
        let var = 1.0 / (2.0 * (2.0 * h + p));
        assert!((fit.defender_se[0] - var.sqrt()).abs() < 1e-8);
    }
}

#[test]
fn ratings_recover_the_strengths_that_generated_the_results() {
    let n = 5;
    let d_true: [f64; 5] = [1.0, 0.5, 0.0, -0.5, -1.0];
    let v_true: [f64; 5] = [-0.8, 0.2, 0.0, 0.6, 1.2];
    let mut rng = seeded(11);
    let mut games = Vec::new();
    for (a, &da) in d_true.iter().enumerate() {
        for (b, &vb) in v_true.iter().enumerate() {
            if a == b {
                continue;
            }
            let p = 1.0 / (1.0 + (vb - da).exp());
            let t = 4000;
            let w = (0..t).filter(|_| unit_f64(&mut rng) < p).count();
            games.push(ratings::Game {
                defender: a,
                invader: b,
                defender_wins: w as f64,
                total: t as f64,
            });
        }
    }
    let fit = ratings::fit(n, &games).unwrap();
    // Only differences d_a - v_b are identified by the data: compare those.
    for (a, &da) in d_true.iter().enumerate() {
        for (b, &vb) in v_true.iter().enumerate() {
            let est = fit.defender[a] - fit.invader[b];
            let truth = da - vb;
            // The two are not independent; twice the larger error bounds the contrast's.
            let se = 2.0 * fit.defender_se[a].max(fit.invader_se[b]);
            assert!(
                (est - truth).abs() < 4.0 * se + 0.02,
                "{a} {b}: {est} vs {truth} (se {se})"
            );
        }
    }
    assert!(
        fit.defender.windows(2).all(|w| w[0] > w[1]),
        "{:?}",
        fit.defender
    );
}

#[test]
fn no_games_no_ratings() {
    assert!(ratings::fit(3, &[]).is_none());
    assert!(ratings::fit(0, &[]).is_none());
}

/// The standings are a function of the set of results, not of the order they arrive in:
/// a live event (results in the order pairings finish) and a stored read (results in
/// schedule order) show the same numbers to the last bit.
#[test]
fn standings_do_not_depend_on_the_order_of_the_results() {
    let n = 5;
    let infos: Vec<EntrantInfo> = (0..n)
        .map(|k| EntrantInfo {
            name: format!("e{k}"),
            exploitability: [None, None],
        })
        .collect();
    let mut rng = seeded(11);
    let results: Vec<(Pairing, PairingResult)> = round_robin(n)
        .into_iter()
        .map(|p| {
            let d: Vec<u32> = (0..40).map(|_| (unit_f64(&mut rng) * 6.0) as u32).collect();
            (p, result(&d))
        })
        .collect();
    let in_order = standings(&infos, &results, 2.0);
    for shift in 1..results.len() {
        let mut other = results.clone();
        other.rotate_left(shift);
        if shift % 2 == 1 {
            other.reverse();
        }
        assert_eq!(
            standings(&infos, &other, 2.0),
            in_order,
            "rotated by {shift}"
        );
    }
}
