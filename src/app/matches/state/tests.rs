//! The match rules, with time passed in: no runtime, no clock.

use super::*;
use crate::game::preset;

const TOKENS: [&str; 2] = ["invader-token", "defender-token"];

fn now0() -> Now {
    Now {
        at: Instant::now(),
        unix_ms: 1_000,
    }
}

fn later(now: Now, ms: u64) -> Now {
    Now {
        at: now.at + Duration::from_millis(ms),
        unix_ms: now.unix_ms + ms as i64,
    }
}

/// A paper-6x6 match (four moves each, no `stay`) with two remote seats and a 100 ms
/// deadline.
fn two_remote(paced: Option<Paced>, now: Now) -> MatchState {
    let game = Arc::new(Game::new(preset("paper-6x6").unwrap()));
    let remote = |t: &str| {
        Seat::new(SeatKind::Remote {
            token_hash: tokens::hash(t),
        })
    };
    MatchState::new(
        MatchInit {
            id: "m_test".into(),
            game_name: "paper-6x6".into(),
            game,
            seats: [remote(TOKENS[0]), remote(TOKENS[1])],
            seed: 1,
            deadline: Duration::from_millis(100),
            draws: Draws::of_seed(1),
            paced,
            batch: None,
        },
        now,
    )
}

fn moved(s: Submitted) -> Box<Moved> {
    match s {
        Submitted::Moved(m) => m,
        other => panic!("expected a resolved move, got {other:?}"),
    }
}

#[test]
fn tokens_open_their_own_seat_only() {
    let st = two_remote(None, now0());
    assert_eq!(st.authenticate(Some(TOKENS[0])), Ok(Role::Invader));
    assert_eq!(st.authenticate(Some(TOKENS[1])), Ok(Role::Defender));
    assert_eq!(st.authenticate(None), Err(Refused::Missing));
    assert_eq!(st.authenticate(Some("")), Err(Refused::Missing));
    assert_eq!(
        st.authenticate(Some("other")),
        Err(Refused::NotHere(tokens::hash("other")))
    );
}

#[test]
fn a_move_resolves_when_both_seats_acted() {
    let now = now0();
    let mut st = two_remote(None, now);
    let Submitted::Wait { target, deadline } =
        st.act(Role::Invader, Action::Right, Some(0), now).unwrap()
    else {
        panic!("the invader waits for the defender");
    };
    assert_eq!((target, deadline), (1, now.at + Duration::from_millis(100)));
    let again = st.act(Role::Invader, Action::Down, None, now).unwrap_err();
    assert_eq!(again.code, ErrorCode::ActionPending);
    let m = moved(
        st.act(Role::Defender, Action::Up, Some(0), later(now, 10))
            .unwrap(),
    );
    assert_eq!(m.resolved.seq, 1);
    let r = st.result_of(1, Role::Invader).unwrap();
    assert_eq!(r.actions.invader, Action::Right);
    assert_eq!(r.actions.defender, Action::Up);
    assert!(r.timeouts.is_empty());
    // The next action must answer step 1.
    let stale = st
        .act(Role::Invader, Action::Right, Some(0), now)
        .unwrap_err();
    assert_eq!(stale.code, ErrorCode::StaleStep);
}

#[test]
fn an_illegal_action_is_refused_and_changes_nothing() {
    let now = now0();
    let mut st = two_remote(None, now);
    let e = st.act(Role::Invader, Action::Stay, None, now).unwrap_err();
    assert_eq!(e.code, ErrorCode::IllegalAction);
    assert!(e.message.contains("up, down, left, right"), "{}", e.message);
    // The seat may still act.
    assert!(matches!(
        st.act(Role::Invader, Action::Up, None, now).unwrap(),
        Submitted::Wait { .. }
    ));
}

#[test]
fn a_missed_deadline_plays_the_default_action_and_three_forfeit() {
    let mut now = now0();
    let mut st = two_remote(None, now);
    for missed in 1..=FORFEIT_AFTER {
        let Submitted::Wait { target, .. } = st.act(Role::Invader, Action::Up, None, now).unwrap()
        else {
            panic!("waits");
        };
        now = later(now, 150);
        let m = st
            .deadline_passed(Role::Invader, target, now)
            .unwrap()
            .unwrap();
        let r = st.result_for(&m, Role::Invader);
        assert_eq!(r.timeouts, vec![Role::Defender]);
        // paper-6x6's defender cannot stay: its first action is its default.
        assert_eq!(r.actions.defender, st.game().action(Role::Defender, 0));
        let view = st.view(0);
        assert_eq!(view.seats[&Role::Defender].timeouts, missed);
        if missed < FORFEIT_AFTER {
            assert_eq!(view.status, MatchStatus::Open);
            if r.done {
                st.reset(Role::Invader, now).unwrap();
            }
        } else {
            assert_eq!(view.status, MatchStatus::Forfeited);
            assert_eq!(view.forfeited_by, Some(Role::Defender));
            assert!(m.record.is_some(), "the end of a match is always recorded");
        }
    }
}

#[test]
fn the_pacer_plays_every_missing_seat_at_the_deadline_only() {
    let now = now0();
    let mut st = two_remote(Some(Paced { episodes: 2 }), now);
    let (armed, due) = st.pacer_wake().unwrap();
    assert!(matches!(st.pace(armed, later(now, 50)), Pace::NotDue));
    assert_eq!(due, now.at + Duration::from_millis(100));
    let Pace::Moved(m) = st.pace(armed, later(now, 100)) else {
        panic!("due at the deadline");
    };
    assert_eq!(st.result_for(&m, Role::Invader).timeouts, ROLES.to_vec());
    // Seen move 1: nothing until the next deadline.
    assert!(matches!(st.pace(armed, later(now, 100)), Pace::NotDue));
}

#[test]
fn a_paced_match_starts_its_episodes_and_finishes_after_the_last() {
    let mut now = now0();
    let mut st = two_remote(Some(Paced { episodes: 2 }), now);
    let mut episodes = 0;
    while st.status().is_open() {
        now = later(now, 1);
        let obs = st.observation(Role::Invader);
        assert!(!obs.done, "a paced match never waits for a reset");
        let _ = st.act(Role::Invader, Action::Right, None, now).unwrap();
        let m = moved(st.act(Role::Defender, Action::Left, None, now).unwrap());
        if m.episode.is_some() {
            episodes += 1;
        }
        if !st.status().is_open() {
            break;
        }
        // A reset only reads.
        let (o, commit) = st.reset(Role::Defender, now).unwrap();
        assert!(commit.is_none());
        assert_eq!(o.episode, st.observation(Role::Defender).episode);
    }
    assert_eq!(episodes, 2);
    assert_eq!(st.status(), MatchStatus::Finished);
}

#[test]
fn a_seat_that_closes_a_paced_match_forfeits_it() {
    let now = now0();
    let mut st = two_remote(Some(Paced { episodes: 3 }), now);
    let _ = st.act(Role::Invader, Action::Right, None, now).unwrap();
    let (view, record, episode) = st.end(MatchStatus::Closed, Some(Role::Invader), 5);
    assert_eq!(view.status, MatchStatus::Forfeited);
    assert_eq!(view.forfeited_by, Some(Role::Invader));
    assert_eq!(record.status, "forfeited");
    assert!(episode.is_none(), "no move was resolved");
    // Closing an unpaced match is just closing it.
    let mut st = two_remote(None, now);
    let (view, ..) = st.end(MatchStatus::Closed, Some(Role::Invader), 5);
    assert_eq!(view.status, MatchStatus::Closed);
    assert_eq!(view.forfeited_by, None);
}

#[test]
fn a_reset_mid_episode_records_it_as_abandoned() {
    let now = now0();
    let mut st = two_remote(None, now);
    let _ = st.act(Role::Invader, Action::Right, None, now).unwrap();
    let e = st.reset(Role::Defender, now).unwrap_err();
    assert_eq!(e.code, ErrorCode::MovePending);
    let _ = st.act(Role::Defender, Action::Up, None, now).unwrap();
    let (obs, commit) = st.reset(Role::Defender, now).unwrap();
    let (episode, _) = commit.expect("the abandoned episode is committed");
    assert_eq!(episode.outcome, "abandoned");
    assert_eq!((obs.episode, obs.step), (2, 0));
    assert_eq!(st.view(0).score.abandoned, 1);
    // A second reset before any move changes nothing.
    let (again, commit) = st.reset(Role::Invader, now).unwrap();
    assert!(commit.is_none());
    assert_eq!(again.episode, 2);
}

#[test]
fn an_idle_match_expires() {
    let now = now0();
    let st = two_remote(None, now);
    let ttl = Duration::from_secs(10);
    assert!(!st.expired(now.at + Duration::from_secs(9), ttl));
    assert!(st.expired(now.at + Duration::from_secs(10), ttl));
}

/// Between a match's end and the commit of its last episode, a replay reads that episode
/// from memory: it is in neither place otherwise.
#[test]
fn an_ended_match_keeps_its_abandoned_episode_for_readers_until_it_is_stored() {
    let now = now0();
    let mut st = two_remote(None, now);
    let _ = st.act(Role::Invader, Action::Right, Some(0), now).unwrap();
    let _ = st
        .act(Role::Defender, Action::Up, Some(0), later(now, 10))
        .unwrap();
    let open = st.current_episode().expect("the episode under way");
    let (_, _, episode) = st.end(MatchStatus::Abandoned, None, 5);
    let episode = episode.expect("one move: the episode is kept as abandoned");
    assert_eq!(episode.outcome, "abandoned");
    let read = st.current_episode().expect("still readable after the end");
    assert_eq!(read, episode);
    assert_eq!(read.number, open.number);
}

/// A seeded reset (a batch's) of an episode with no move starts it again under its own
/// number, so the replay skips no episode number; one with a move is abandoned and the
/// next number follows.
#[test]
fn a_seeded_reset_of_an_unplayed_episode_keeps_its_number() {
    let now = now0();
    let mut st = two_remote(None, now);
    assert!(st.reseed(5, now).unwrap().is_none());
    assert_eq!(st.view(0).episode, 1, "no move yet: still episode 1");
    let _ = st.act(Role::Invader, Action::Right, None, now).unwrap();
    let _ = st.act(Role::Defender, Action::Up, None, now).unwrap();
    let abandoned = st.reseed(6, now).unwrap().expect("one move: kept");
    assert_eq!(abandoned.number, 1);
    assert_eq!(st.view(0).episode, 2);
}

/// The key of the server seats' draws shows once the match is over, never while it is
/// open (a reproducible match shows it always: it derives from the seed).
#[test]
fn the_draw_secret_shows_only_once_the_match_is_over() {
    let now = now0();
    let mut secret = two_remote(None, now);
    secret.draws = Draws::secret([7; 32]);
    assert_eq!(secret.view(0).draw_secret, None);
    assert!(!secret.view(0).reproducible);
    let _ = secret.end(MatchStatus::Closed, None, 5);
    assert_eq!(secret.view(0).draw_secret, Some(hex::encode([7u8; 32])));
    let reproducible = two_remote(None, now);
    assert_eq!(
        reproducible.view(0).draw_secret,
        Some(hex::encode(crate::rng::seed_secret(1)))
    );
}
