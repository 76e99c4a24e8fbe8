//! A tournament's schedule and its remote entrants' presence, as plain state: which
//! pairings to start now, which to forfeit, and when to look again. It does no I/O and
//! reads no clock (time is passed in), so the scheduling rules are unit-tested without a
//! runtime; the async shell ([`super::play`]) runs what it decides.
//!
//! Pairings of two server-side entrants are queued all at once, as work items that any
//! replica plays ([`super::work`]). A pairing with a remote entrant is a match, one at a time per remote entrant. A remote entrant is *ready* while it holds a
//! connection (a `Compete` stream or a long-poll) or was seen within the grace period (a
//! REST agent between two polls); one never seen *waits* for the grace period from the
//! start of play; one away for longer is *absent*, and the pairings it is scheduled for are
//! forfeited by it, unplayed.

use std::collections::HashSet;
use std::time::{Duration, Instant};

use crate::game::Role;
use crate::tournament::{Pairing, round_robin};

/// How long after its last connection ended an entrant still shows as connected.
const SHOWN_CONNECTED: Duration = Duration::from_secs(1);

/// Whether a remote entrant can play now.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Readiness {
    /// Connected, or seen within the grace period.
    Ready,
    /// Never connected yet, within the grace period: its pairings wait.
    Wait,
    /// Away for longer than the grace period: its pairings are forfeited.
    Absent,
}

#[derive(Clone, Copy, Debug, Default)]
struct Seen {
    /// Connections open now.
    connections: usize,
    /// When it was last present: the end of its last connection, or of a match it played
    /// to its end.
    last_seen: Option<Instant>,
}

/// The presence of every remote entrant (`None` for server-side entrants).
#[derive(Clone, Debug)]
pub(super) struct Presence {
    grace: Duration,
    entrants: Vec<Option<Seen>>,
    /// When play began (the grace period of entrants never seen counts from here).
    play_started: Option<Instant>,
}

impl Presence {
    /// Nobody seen yet; `remote[k]` tells whether entrant `k` is remote.
    pub fn new(remote: &[bool], grace: Duration) -> Presence {
        Presence {
            grace,
            entrants: remote.iter().map(|&r| r.then(Seen::default)).collect(),
            play_started: None,
        }
    }

    /// Play begins now.
    pub fn start_play(&mut self, now: Instant) {
        self.play_started = Some(now);
    }

    /// Entrant `k` opened a connection.
    pub fn connect(&mut self, k: usize) {
        if let Some(Some(s)) = self.entrants.get_mut(k) {
            s.connections += 1;
        }
    }

    /// One of entrant `k`'s connections ended.
    pub fn disconnect(&mut self, k: usize, now: Instant) {
        if let Some(Some(s)) = self.entrants.get_mut(k) {
            s.connections = s.connections.saturating_sub(1);
            s.last_seen = Some(now);
        }
    }

    /// Entrant `k` played a match to its end: that is being present (a REST agent polls
    /// only between matches).
    pub fn played(&mut self, k: usize, now: Instant) {
        if let Some(Some(s)) = self.entrants.get_mut(k) {
            s.last_seen = Some(now);
        }
    }

    /// Whether entrant `k` can be given a match now.
    pub fn readiness(&self, k: usize, now: Instant) -> Readiness {
        let Some(Some(s)) = self.entrants.get(k) else {
            return Readiness::Ready;
        };
        if s.connections > 0 {
            return Readiness::Ready;
        }
        match s.last_seen {
            Some(t) if now.saturating_duration_since(t) < self.grace => Readiness::Ready,
            Some(_) => Readiness::Absent,
            None => match self.play_started {
                Some(t) if now.saturating_duration_since(t) >= self.grace => Readiness::Absent,
                _ => Readiness::Wait,
            },
        }
    }

    /// For a remote entrant, whether an agent is connected now (or was a moment ago).
    pub fn connected(&self, k: usize, now: Instant) -> Option<bool> {
        let s = self.entrants.get(k).copied().flatten()?;
        Some(
            s.connections > 0
                || s.last_seen
                    .is_some_and(|t| now.saturating_duration_since(t) < SHOWN_CONNECTED),
        )
    }

    /// When entrant `k`'s readiness changes by the passing of time alone (grace running
    /// out), if it will.
    fn changes_at(&self, k: usize) -> Option<Instant> {
        let s = self.entrants.get(k).copied().flatten()?;
        if s.connections > 0 {
            return None;
        }
        match s.last_seen {
            Some(t) => Some(t + self.grace),
            None => self.play_started.map(|t| t + self.grace),
        }
    }
}

/// What to do now.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(super) enum Decision {
    /// Queue these server-side pairings (every one not stored yet) for the pairing workers.
    Queue(Vec<Pairing>),
    /// Open the match of this pairing with a remote entrant.
    Remote(Pairing),
    /// Store this pairing as forfeited, unplayed, by the absent entrant of this role.
    Forfeit(Pairing, Role),
}

/// The pairings not stored yet, and what is being played.
#[derive(Clone, Debug)]
pub(super) struct Schedule {
    remote_entrant: Vec<bool>,
    server_side: Vec<Pairing>,
    remote: Vec<Pairing>,
    /// Remote entrants in a match now.
    busy: HashSet<usize>,
    /// Whether the server-side pairings are queued and not all stored yet.
    queued: bool,
}

impl Schedule {
    /// The round robin of `remote_entrant.len()` entrants, less the pairings in `done`.
    pub fn new(remote_entrant: Vec<bool>, done: &HashSet<u32>) -> Schedule {
        let mut server_side = Vec::new();
        let mut remote = Vec::new();
        for p in round_robin(remote_entrant.len()) {
            if done.contains(&p.index) {
                continue;
            }
            if remote_entrant[p.defender] || remote_entrant[p.invader] {
                remote.push(p);
            } else {
                server_side.push(p);
            }
        }
        Schedule {
            remote_entrant,
            server_side,
            remote,
            busy: HashSet::new(),
            queued: false,
        }
    }

    /// Whether nothing is left to start (what was started may still be running).
    pub fn all_started(&self) -> bool {
        self.server_side.is_empty() && self.remote.is_empty()
    }

    /// What to start or forfeit now, given who is present.
    pub fn decide(&mut self, presence: &Presence, now: Instant) -> Vec<Decision> {
        let mut out = Vec::new();
        if !self.queued && !self.server_side.is_empty() {
            self.queued = true;
            out.push(Decision::Queue(std::mem::take(&mut self.server_side)));
        }
        let mut k = 0;
        while k < self.remote.len() {
            let p = self.remote[k];
            let remotes: Vec<usize> = [p.defender, p.invader]
                .into_iter()
                .filter(|&e| self.remote_entrant[e])
                .collect();
            // An entrant in a match is present; its other pairings wait for it.
            if remotes.iter().any(|e| self.busy.contains(e)) {
                k += 1;
                continue;
            }
            let readiness: Vec<Readiness> = remotes
                .iter()
                .map(|&e| presence.readiness(e, now))
                .collect();
            let absent = [p.defender, p.invader]
                .into_iter()
                .zip([Role::Defender, Role::Invader])
                .find(|(e, _)| {
                    self.remote_entrant[*e] && presence.readiness(*e, now) == Readiness::Absent
                });
            if absent.is_none() && readiness.contains(&Readiness::Wait) {
                k += 1;
                continue;
            }
            self.remote.remove(k);
            match absent {
                Some((_, role)) => out.push(Decision::Forfeit(p, role)),
                None => {
                    self.busy.extend(remotes);
                    out.push(Decision::Remote(p));
                }
            }
        }
        out
    }

    /// The pairings of a started decision ended (played, forfeited or failed).
    pub fn ended(&mut self, decision: &Decision) {
        match decision {
            Decision::Queue(_) => self.queued = false,
            Decision::Remote(p) => {
                self.busy.remove(&p.defender);
                self.busy.remove(&p.invader);
            }
            Decision::Forfeit(..) => {}
        }
    }

    /// When to decide again if nothing else happens: the earliest time a waiting remote
    /// pairing's entrant changes readiness by the grace period running out.
    pub fn wake_at(&self, presence: &Presence) -> Option<Instant> {
        self.remote
            .iter()
            .flat_map(|p| [p.defender, p.invader])
            .filter(|&e| self.remote_entrant[e] && !self.busy.contains(&e))
            .filter_map(|e| presence.changes_at(e))
            .min()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GRACE: Duration = Duration::from_secs(10);

    /// Entrants: 0 and 1 server-side, 2 and 3 remote.
    fn setup() -> (Schedule, Presence, Instant) {
        let remote = vec![false, false, true, true];
        let now = Instant::now();
        let mut presence = Presence::new(&remote, GRACE);
        presence.start_play(now);
        (Schedule::new(remote, &HashSet::new()), presence, now)
    }

    fn at(now: Instant, s: u64) -> Instant {
        now + Duration::from_secs(s)
    }

    #[test]
    fn server_side_pairings_are_queued_together_and_remote_ones_wait_for_their_entrants() {
        let (mut schedule, presence, now) = setup();
        let first = schedule.decide(&presence, now);
        assert_eq!(first.len(), 1, "{first:?}");
        let Decision::Queue(batch) = &first[0] else {
            panic!("the queue first: {first:?}");
        };
        assert_eq!(batch.len(), 2, "0 against 1 in both roles");
        // Nobody connected, within the grace period: the remote pairings wait.
        assert!(schedule.decide(&presence, at(now, 1)).is_empty());
        assert_eq!(schedule.wake_at(&presence), Some(at(now, 10)));
    }

    #[test]
    fn a_remote_entrant_plays_one_match_at_a_time() {
        let (mut schedule, mut presence, now) = setup();
        let _ = schedule.decide(&presence, now);
        presence.connect(2);
        let started = schedule.decide(&presence, now);
        // Entrant 3 never connected: only pairings of 2 with server-side entrants start,
        // and only one of them (2 plays one match at a time).
        assert_eq!(started.len(), 1, "{started:?}");
        let Decision::Remote(p) = started[0] else {
            panic!("{started:?}")
        };
        assert!([p.defender, p.invader].contains(&2));
        assert!(![p.defender, p.invader].contains(&3));
        assert!(schedule.decide(&presence, now).is_empty());
        schedule.ended(&started[0]);
        assert_eq!(schedule.decide(&presence, now).len(), 1);
    }

    #[test]
    fn an_entrant_never_seen_forfeits_everything_once_the_grace_runs_out() {
        let (mut schedule, presence, now) = setup();
        let _ = schedule.decide(&presence, now);
        let late = schedule.decide(&presence, at(now, 10));
        // Every remote pairing: 2 and 3 against 0 and 1 (8) and 2 against 3 (2).
        assert_eq!(late.len(), 10, "{late:?}");
        for d in &late {
            let Decision::Forfeit(p, role) = d else {
                panic!("{late:?}")
            };
            let absent = match role {
                Role::Defender => p.defender,
                Role::Invader => p.invader,
            };
            assert!(absent >= 2, "{d:?}");
        }
        assert!(schedule.all_started());
    }

    #[test]
    fn a_connection_keeps_an_entrant_ready_and_its_end_starts_the_grace_period() {
        let (_, mut presence, now) = setup();
        presence.connect(2);
        assert_eq!(presence.readiness(2, at(now, 100)), Readiness::Ready);
        assert_eq!(presence.connected(2, at(now, 100)), Some(true));
        presence.disconnect(2, at(now, 100));
        assert_eq!(presence.readiness(2, at(now, 105)), Readiness::Ready);
        assert_eq!(presence.connected(2, at(now, 105)), Some(false));
        assert_eq!(presence.readiness(2, at(now, 110)), Readiness::Absent);
        // Playing a match to its end is being present.
        presence.played(2, at(now, 110));
        assert_eq!(presence.readiness(2, at(now, 111)), Readiness::Ready);
        // Server-side entrants are always ready and never "connected".
        assert_eq!(presence.readiness(0, at(now, 1000)), Readiness::Ready);
        assert_eq!(presence.connected(0, now), None);
        // Two connections: one ending leaves it connected.
        presence.connect(3);
        presence.connect(3);
        presence.disconnect(3, now);
        assert_eq!(presence.connected(3, at(now, 50)), Some(true));
    }

    #[test]
    fn pairings_already_stored_are_not_scheduled_again() {
        let remote = vec![false, false, true];
        let all = round_robin(3).len();
        let done: HashSet<u32> = (0..all as u32).filter(|i| i % 2 == 0).collect();
        let schedule = Schedule::new(remote, &done);
        let left = schedule.server_side.len() + schedule.remote.len();
        assert_eq!(left, all - done.len());
        assert!(
            schedule
                .server_side
                .iter()
                .chain(&schedule.remote)
                .all(|p| !done.contains(&p.index))
        );
    }

    #[test]
    fn every_server_side_pairing_is_queued_at_once_and_only_once() {
        let remote = vec![false; 5];
        let mut schedule = Schedule::new(remote, &HashSet::new());
        let presence = Presence::new(&[false; 5], GRACE);
        let now = Instant::now();
        let d = schedule.decide(&presence, now);
        let [Decision::Queue(q)] = d.as_slice() else {
            panic!("{d:?}")
        };
        assert_eq!(q.len(), 20, "5 entrants, both roles");
        let numbers: HashSet<u32> = q.iter().map(|p| p.index).collect();
        assert_eq!(numbers.len(), 20);
        assert!(schedule.all_started());
        assert!(schedule.decide(&presence, now).is_empty(), "queued once");
        schedule.ended(&d[0]);
        assert!(schedule.decide(&presence, now).is_empty(), "nothing left");
    }
}
