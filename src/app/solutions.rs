//! Exact solutions in memory: a bounded cache of solved games (the least recently used
//! goes first), and how many new solves one client address may ask for in a minute, so
//! that varying one number of a spec cannot make the server solve without end.

use std::collections::{HashMap, VecDeque};
use std::net::IpAddr;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use super::error::{AppError, ErrorCode};
use super::limits::Caller;
use crate::solve::NashSolution;

/// Solved games kept in memory at most.
pub const SOLUTION_CACHE: usize = 64;

/// New solves (games not in the cache) one client address may ask for in a minute.
pub const SOLVES_PER_ADDRESS: usize = 30;

/// The window of [`SOLVES_PER_ADDRESS`].
const WINDOW: Duration = Duration::from_secs(60);

/// The cache and the per-address count of solves.
pub(crate) struct Solutions {
    capacity: usize,
    per_address: Option<usize>,
    state: Mutex<State>,
}

#[derive(Default)]
struct State {
    /// Solution and the tick of its last use, by the spec's JSON text.
    cached: HashMap<String, (Arc<NashSolution>, u64)>,
    tick: u64,
    /// When each address's solves in the window began, oldest first.
    recent: HashMap<IpAddr, VecDeque<Instant>>,
}

impl Solutions {
    /// A cache of `capacity` solutions; `per_address` new solves a minute (`None`: no
    /// limit).
    pub fn new(capacity: usize, per_address: Option<usize>) -> Solutions {
        Solutions {
            capacity: capacity.max(1),
            per_address,
            state: Mutex::default(),
        }
    }

    /// The cached solution of `key`, now the most recently used.
    pub fn get(&self, key: &str) -> Option<Arc<NashSolution>> {
        let mut st = self.state.lock().expect("lock");
        st.tick += 1;
        let tick = st.tick;
        st.cached.get_mut(key).map(|(s, used)| {
            *used = tick;
            s.clone()
        })
    }

    /// Keeps `solution` under `key`, dropping the least recently used past the capacity.
    pub fn insert(&self, key: String, solution: Arc<NashSolution>) {
        let mut st = self.state.lock().expect("lock");
        st.tick += 1;
        let tick = st.tick;
        st.cached.insert(key, (solution, tick));
        while st.cached.len() > self.capacity {
            let oldest = st
                .cached
                .iter()
                .min_by_key(|(_, (_, used))| *used)
                .map(|(k, _)| k.clone())
                .expect("not empty");
            st.cached.remove(&oldest);
        }
    }

    /// Solutions held now.
    #[cfg(test)]
    pub fn len(&self) -> usize {
        self.state.lock().expect("lock").cached.len()
    }

    /// Counts one new solve against `caller`'s address, or refuses it (429
    /// `too_many_solves`, retry when the oldest solve of the window leaves it). A caller
    /// with no address (the server's own work) is not counted.
    pub fn admit(&self, caller: &Caller, now: Instant) -> Result<(), AppError> {
        let (Some(limit), Some(address)) = (self.per_address, caller.address) else {
            return Ok(());
        };
        let mut st = self.state.lock().expect("lock");
        st.recent.retain(|_, times| {
            while times
                .front()
                .is_some_and(|t| now.duration_since(*t) >= WINDOW)
            {
                times.pop_front();
            }
            !times.is_empty()
        });
        let times = st.recent.entry(address).or_default();
        if times.len() >= limit {
            let after = WINDOW.saturating_sub(now.duration_since(times[0]));
            return Err(AppError::exhausted(
                ErrorCode::TooManySolves,
                format!(
                    "this address asked for {limit} new exact solutions in the last minute, \
                     the server's limit (--max-solves-per-address); a game solved before is \
                     answered from memory, and new ones again in {}s",
                    after.as_secs().max(1)
                ),
                after.max(Duration::from_secs(1)),
            ));
        }
        times.push_back(now);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::game::{Game, preset};
    use crate::solve::{SHAPLEY_MAX_SWEEPS, SHAPLEY_TOLERANCE, shapley};

    fn solved() -> Arc<NashSolution> {
        let game = Game::new(preset("paper-2x2").unwrap());
        Arc::new(shapley(&game, SHAPLEY_TOLERANCE, SHAPLEY_MAX_SWEEPS))
    }

    #[test]
    fn the_cache_keeps_its_capacity_and_drops_the_least_recently_used() {
        let cache = Solutions::new(3, None);
        let s = solved();
        for k in ["a", "b", "c"] {
            cache.insert(k.into(), s.clone());
        }
        assert!(cache.get("a").is_some(), "a is now the most recent");
        cache.insert("d".into(), s.clone());
        assert_eq!(cache.len(), 3);
        assert!(cache.get("b").is_none(), "b was the least recently used");
        assert!(cache.get("a").is_some() && cache.get("c").is_some() && cache.get("d").is_some());
    }

    #[test]
    fn an_address_gets_its_solves_a_minute_and_no_more() {
        let cache = Solutions::new(3, Some(2));
        let (a, b) = (
            Caller::at("10.0.0.1".parse().unwrap()),
            Caller::at("10.0.0.2".parse().unwrap()),
        );
        let t0 = Instant::now();
        cache.admit(&a, t0).unwrap();
        cache.admit(&a, t0 + Duration::from_secs(10)).unwrap();
        let e = cache.admit(&a, t0 + Duration::from_secs(20)).unwrap_err();
        assert_eq!(e.code, ErrorCode::TooManySolves);
        assert!(
            e.message.contains("--max-solves-per-address"),
            "{}",
            e.message
        );
        assert_eq!(e.retry_after, Some(Duration::from_secs(40)));
        // Another address is not held back, nor is the server's own work.
        cache.admit(&b, t0 + Duration::from_secs(20)).unwrap();
        cache.admit(&Caller::default(), t0).unwrap();
        // The window moves on.
        cache.admit(&a, t0 + Duration::from_secs(61)).unwrap();
    }
}
