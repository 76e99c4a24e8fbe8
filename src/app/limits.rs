//! Capacity per caller: how many matches, trainings and tournaments one client address may
//! hold at once, and how many streams and long-polls one token or one address may hold
//! open. A caller over a limit is answered 429 (`RESOURCE_EXHAUSTED` over gRPC) with a
//! `Retry-After`, and everyone else is served as before.
//!
//! Per-address limits are on by default, each a share of the server's global limit
//! ([`Limits::shares`]), so that a server started with the README's first command can be
//! exposed: one stranger cannot take every match, training or tournament slot. The
//! project's load tool, tests and demo, which run many agents from 127.0.0.1, turn them
//! off explicitly ([`Limits::off`]). Every limit is per server (per replica, on a shared
//! database). A held resource is a [`Permit`]: it is counted while the permit lives and
//! released when it drops, however its holder ends; the server's global limit of open
//! matches is a count of the same permits, so it is exact under any concurrency.

use std::collections::HashMap;
use std::net::IpAddr;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use super::connections::CONNECTIONS_PER_ADDRESS;
use super::error::{AppError, ErrorCode};
use super::solutions::SOLVES_PER_ADDRESS;

/// The limits per caller. `None` is no limit.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Limits {
    /// Open matches one client address may have created.
    pub matches_per_address: Option<usize>,
    /// Training jobs one client address may have queued or running.
    pub trainings_per_address: Option<usize>,
    /// Tournaments one client address may have running.
    pub tournaments_per_address: Option<usize>,
    /// Streams (`Play`, `Compete`, SSE) and long-polls one client address may hold open.
    pub streams_per_address: Option<usize>,
    /// Streams and long-polls one seat or entrant token may hold open.
    pub streams_per_token: Option<usize>,
    /// Connections one client address may hold, both ports together (a trusted proxy's
    /// count only against the server's limit).
    pub connections_per_address: Option<usize>,
    /// New exact solutions (games not solved before) one client address may ask for in a
    /// minute: `POST /v1/solutions`, and `nash` or `random` on a custom game.
    pub solves_per_address: Option<usize>,
}

/// Streams and long-polls one client address may hold open by default.
pub const STREAMS_PER_ADDRESS: usize = 1024;

/// Streams and long-polls one token may hold open by default: an agent needs one; a
/// reconnect may overlap the old stream for a moment.
pub const STREAMS_PER_TOKEN: usize = 4;

impl Limits {
    /// The per-address shares of a server's global limits: an eighth of its open
    /// matches, a third of its training slots (workers and queue), a quarter of its
    /// running tournaments (each at least 1), [`STREAMS_PER_ADDRESS`] streams,
    /// [`CONNECTIONS_PER_ADDRESS`] connections and [`SOLVES_PER_ADDRESS`] solves a minute.
    pub fn shares(
        max_open_matches: usize,
        training_slots: usize,
        max_tournaments: usize,
    ) -> Limits {
        Limits {
            matches_per_address: Some((max_open_matches / 8).max(1)),
            trainings_per_address: Some((training_slots / 3).max(1)),
            tournaments_per_address: Some((max_tournaments / 4).max(1)),
            streams_per_address: Some(STREAMS_PER_ADDRESS),
            streams_per_token: Some(STREAMS_PER_TOKEN),
            connections_per_address: Some(CONNECTIONS_PER_ADDRESS),
            solves_per_address: Some(SOLVES_PER_ADDRESS),
        }
    }

    /// No per-address limit (the per-token stream limit stays): for a load tool or a test
    /// that runs many agents from one address.
    pub fn off() -> Limits {
        Limits {
            matches_per_address: None,
            trainings_per_address: None,
            tournaments_per_address: None,
            streams_per_address: None,
            streams_per_token: Some(STREAMS_PER_TOKEN),
            connections_per_address: None,
            solves_per_address: None,
        }
    }
}

impl Default for Limits {
    /// The shares of the default global limits ([`super::AppConfig::default`]).
    fn default() -> Self {
        Limits::shares(10_000, 1 + 8, 8)
    }
}

/// Who sends a request, as far as limits care.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Caller {
    /// The client's address (behind a trusted proxy, the one it forwarded).
    pub address: Option<IpAddr>,
}

impl Caller {
    /// A caller at `address`.
    pub fn at(address: IpAddr) -> Caller {
        Caller {
            address: Some(address),
        }
    }

    /// The caller behind a connection from `peer`: `peer` itself unless it is one of the
    /// `trusted` proxies, else the rightmost address of the `X-Forwarded-For` values
    /// (`forwarded`, in order) that is not itself a trusted proxy.
    pub fn behind<'a>(
        peer: IpAddr,
        forwarded: impl Iterator<Item = &'a str>,
        trusted: &[IpAddr],
    ) -> Caller {
        if !trusted.contains(&peer) {
            return Caller::at(peer);
        }
        let addresses: Vec<IpAddr> = forwarded
            .flat_map(|v| v.split(','))
            .filter_map(|a| a.trim().parse().ok())
            .collect();
        let client = addresses
            .into_iter()
            .rev()
            .find(|a| !trusted.contains(a))
            .unwrap_or(peer);
        Caller::at(client)
    }
}

impl super::App {
    /// Holds a stream (or a long-poll) open for `caller`, with `token` when it carries one:
    /// counted against the per-address and per-token stream limits while the permit lives.
    pub fn hold_stream(&self, caller: &Caller, token: Option<&str>) -> Result<Permit, AppError> {
        let limits = &self.inner.config.limits;
        let hash = token.map(super::tokens::hash);
        self.inner.limiter.acquire(
            Held::Stream,
            caller,
            limits.streams_per_address,
            hash.as_ref().map(|h| (h, limits.streams_per_token)),
        )
    }
}

/// What a permit counts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(crate) enum Held {
    Match,
    Training,
    Tournament,
    Stream,
}

impl Held {
    fn refusal(self, whose: &str, held: usize, limit: usize, asked: usize) -> AppError {
        let (code, what, after) = match self {
            Held::Match => (ErrorCode::TooManyMatches, "open matches", 1),
            Held::Training => (ErrorCode::TooManyTrainings, "trainings", 5),
            Held::Tournament => (ErrorCode::TooManyTournaments, "running tournaments", 10),
            Held::Stream => (ErrorCode::TooManyStreams, "open streams and long-polls", 1),
        };
        let more = if asked > 1 {
            format!("; {asked} more do not fit: ask for fewer, end some, or retry later")
        } else {
            "; end one or retry later".into()
        };
        AppError::exhausted(
            code,
            format!("{whose} holds {held} {what} and this server's limit is {limit}{more}"),
            Duration::from_secs(after),
        )
    }
}

/// Who a count belongs to.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
enum Key {
    /// Everyone: the server's global limit.
    Server,
    Address(IpAddr),
    /// A token, by hash.
    Token([u8; 32]),
}

/// The counts of every held resource.
#[derive(Default)]
pub(crate) struct Limiter {
    counts: Arc<Mutex<HashMap<(Held, Key), usize>>>,
}

/// A held resource, counted until it drops.
#[derive(Debug)]
pub struct Permit {
    counts: Arc<Mutex<HashMap<(Held, Key), usize>>>,
    keys: Vec<(Held, Key)>,
}

impl Drop for Permit {
    fn drop(&mut self) {
        let mut counts = self.counts.lock().expect("lock");
        for k in self.keys.drain(..) {
            if let Some(n) = counts.get_mut(&k) {
                *n -= 1;
                if *n == 0 {
                    counts.remove(&k);
                }
            }
        }
    }
}

impl Limiter {
    /// Counts one `held` for the caller's address (under `per_address`) and, when given,
    /// for a token (under `per_token`); refuses without counting anything when either is
    /// full.
    pub(crate) fn acquire(
        &self,
        held: Held,
        caller: &Caller,
        per_address: Option<usize>,
        token: Option<(&[u8; 32], Option<usize>)>,
    ) -> Result<Permit, AppError> {
        let mut permits = self.acquire_many(held, caller, per_address, None, token, 1)?;
        Ok(permits.pop().expect("one permit"))
    }

    /// Counts `n` of `held` at once, each its own permit: for the caller's address (under
    /// `per_address`), for the whole server (under `global`) and, when given, for a token
    /// (under `per_token`). All `n` or none: a refusal counts nothing. Every check and
    /// count happens under one lock, so concurrent callers never pass a limit together.
    pub(crate) fn acquire_many(
        &self,
        held: Held,
        caller: &Caller,
        per_address: Option<usize>,
        global: Option<usize>,
        token: Option<(&[u8; 32], Option<usize>)>,
        n: usize,
    ) -> Result<Vec<Permit>, AppError> {
        let mut wanted: Vec<((Held, Key), usize, &str)> = Vec::new();
        if let Some(max) = global {
            wanted.push(((held, Key::Server), max, "this server"));
        }
        if let (Some(addr), Some(max)) = (caller.address, per_address) {
            wanted.push(((held, Key::Address(addr)), max, "this client address"));
        }
        if let Some((hash, Some(max))) = token {
            wanted.push(((held, Key::Token(*hash)), max, "this token"));
        }
        let mut counts = self.counts.lock().expect("lock");
        for (key, max, whose) in &wanted {
            let now = counts.get(key).copied().unwrap_or(0);
            if now + n > *max {
                return Err(held.refusal(whose, now, *max, n));
            }
        }
        for (key, _, _) in &wanted {
            *counts.entry(key.clone()).or_insert(0) += n;
        }
        let keys: Vec<(Held, Key)> = wanted.into_iter().map(|(k, _, _)| k).collect();
        Ok((0..n)
            .map(|_| Permit {
                counts: self.counts.clone(),
                keys: keys.clone(),
            })
            .collect())
    }

    /// How many `held` the caller's address holds now.
    #[cfg(test)]
    fn held(&self, held: Held, caller: &Caller) -> usize {
        let counts = self.counts.lock().expect("lock");
        caller
            .address
            .and_then(|a| counts.get(&(held, Key::Address(a))).copied())
            .unwrap_or(0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_client_is_the_peer_unless_the_peer_is_a_trusted_proxy() {
        let ip = |s: &str| s.parse::<IpAddr>().unwrap();
        let headers = ["6.6.6.6, 1.2.3.4", "10.0.0.2"];
        let proxies = [ip("10.0.0.1"), ip("10.0.0.2")];
        let behind = |peer: &str, h: &[&str]| Caller::behind(ip(peer), h.iter().copied(), &proxies);
        // An untrusted peer cannot name another client.
        assert_eq!(behind("9.9.9.9", &headers), Caller::at(ip("9.9.9.9")));
        // Behind two trusted proxies: the address the first one saw.
        assert_eq!(behind("10.0.0.1", &headers), Caller::at(ip("1.2.3.4")));
        // No header: the proxy itself.
        assert_eq!(behind("10.0.0.1", &[]), Caller::at(ip("10.0.0.1")));
    }

    #[test]
    fn per_address_limits_are_on_by_default_as_shares_of_the_global_ones() {
        let config = crate::app::AppConfig::default();
        let l = &config.limits;
        assert_eq!(l.matches_per_address, Some(config.max_open_matches / 8));
        assert_eq!(
            l.trainings_per_address,
            Some((config.training_workers + config.training_queue) / 3)
        );
        assert_eq!(
            l.tournaments_per_address,
            Some(config.max_running_tournaments / 4)
        );
        assert_eq!(l.streams_per_address, Some(STREAMS_PER_ADDRESS));
        assert_eq!(Limits::off().matches_per_address, None);
    }

    #[test]
    fn many_permits_are_taken_all_or_none_under_the_global_limit() {
        let limiter = Limiter::default();
        let me = Caller::at("10.0.0.1".parse().unwrap());
        let other = Caller::at("10.0.0.2".parse().unwrap());
        let mine = limiter
            .acquire_many(Held::Match, &me, None, Some(10), None, 8)
            .unwrap();
        assert_eq!(mine.len(), 8);
        // Three more do not fit, whoever asks: nothing is counted.
        let e = limiter
            .acquire_many(Held::Match, &other, None, Some(10), None, 3)
            .unwrap_err();
        assert_eq!(e.code, ErrorCode::TooManyMatches);
        let two = limiter
            .acquire_many(Held::Match, &other, None, Some(10), None, 2)
            .unwrap();
        drop(mine);
        assert_eq!(two.len(), 2);
        limiter
            .acquire_many(Held::Match, &me, None, Some(10), None, 8)
            .unwrap();
    }

    #[test]
    fn a_full_limit_refuses_with_429_until_a_permit_drops() {
        let limiter = Limiter::default();
        let me = Caller::at("10.0.0.1".parse().unwrap());
        let other = Caller::at("10.0.0.2".parse().unwrap());
        let a = limiter.acquire(Held::Match, &me, Some(2), None).unwrap();
        let _b = limiter.acquire(Held::Match, &me, Some(2), None).unwrap();
        let e = limiter
            .acquire(Held::Match, &me, Some(2), None)
            .unwrap_err();
        assert_eq!(e.code, ErrorCode::TooManyMatches);
        assert_eq!(e.kind, crate::app::ErrorKind::ResourceExhausted);
        assert!(e.retry_after.is_some());
        // Another address, another kind and an unlimited caller are not affected.
        limiter.acquire(Held::Match, &other, Some(2), None).unwrap();
        limiter.acquire(Held::Stream, &me, Some(2), None).unwrap();
        limiter.acquire(Held::Match, &me, None, None).unwrap();
        drop(a);
        assert_eq!(limiter.held(Held::Match, &me), 1);
        limiter.acquire(Held::Match, &me, Some(2), None).unwrap();
    }

    #[test]
    fn a_token_limit_counts_across_addresses_and_a_refusal_counts_nothing() {
        let limiter = Limiter::default();
        let token = [7u8; 32];
        let one = Caller::at("10.0.0.1".parse().unwrap());
        let two = Caller::at("10.0.0.2".parse().unwrap());
        let _p = limiter
            .acquire(Held::Stream, &one, Some(5), Some((&token, Some(1))))
            .unwrap();
        let e = limiter
            .acquire(Held::Stream, &two, Some(5), Some((&token, Some(1))))
            .unwrap_err();
        assert_eq!(e.code, ErrorCode::TooManyStreams);
        assert_eq!(limiter.held(Held::Stream, &two), 0);
    }
}
