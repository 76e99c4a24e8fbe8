//! Tournaments between fixed policies (pure: no I/O, no clock).
//!
//! A tournament is a round robin in both roles: for entrants `a` and `b`, one pairing
//! has `a` defend against `b`, another has `b` defend against `a`. Each pairing plays a
//! number of episodes from the game's start. This module schedules the pairings, plays the
//! pairings of two fixed policy tables (fast: the game's step and the tables, nothing
//! else), and turns pairing results into standings: per role, the mean terminal distance
//! with its 95% interval, outcome rates, timeouts and forfeits, a pairwise matrix, and
//! Bradley-Terry ratings ([`ratings`]).
//!
//! Pairings against remote agents are played by the server (see the `territory` crate's
//! `app`); they give the same [`PairingResult`].

pub mod prepare;
pub mod ratings;

use serde::{Deserialize, Serialize};

use crate::game::{Game, OutcomeKind, Role, StateId};
use crate::learn::{
    AnyLearner, Fixed, Learner, LearnerSpec, TrainConfig, build_learner, train_until,
};
use crate::policy::{Policy, PolicyTable};
use crate::rng::{sample, seeded};
use crate::solve::NashSolution;

/// One scheduled pairing: entrant `defender` (an index) defends against entrant `invader`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Pairing {
    /// Position in the schedule, from 0.
    pub index: u32,
    /// The defending entrant.
    pub defender: usize,
    /// The invading entrant.
    pub invader: usize,
}

/// The round robin of `n` entrants in both roles: `n (n - 1)` pairings, each unordered
/// pair's two pairings next to each other.
pub fn round_robin(n: usize) -> Vec<Pairing> {
    let mut out = Vec::with_capacity(n * n.saturating_sub(1));
    for a in 0..n {
        for b in a + 1..n {
            for (defender, invader) in [(a, b), (b, a)] {
                out.push(Pairing {
                    index: out.len() as u32,
                    defender,
                    invader,
                });
            }
        }
    }
    out
}

/// The seed of one pairing's draws, from the tournament's seed (a SplitMix64 step, so
/// neighbouring pairings get unrelated streams).
pub fn pairing_seed(seed: u64, index: u32) -> u64 {
    let mut z = seed ^ (u64::from(index) + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// What a pairing produced.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct PairingResult {
    /// Episodes played to their end (capture, invasion or the step cap).
    pub episodes: u32,
    /// How many episodes ended at each terminal distance (index = distance).
    pub distances: Vec<u64>,
    /// Episodes ended by a capture.
    pub captures: u32,
    /// Episodes ended by an invasion.
    pub invasions: u32,
    /// Episodes ended by the step cap.
    pub truncations: u32,
    /// Moves where the defender's action was missing at the deadline.
    pub defender_timeouts: u32,
    /// Moves where the invader's action was missing at the deadline.
    pub invader_timeouts: u32,
    /// The role that forfeited the pairing (timeouts, a disconnect, never connecting).
    pub forfeited_by: Option<Role>,
    /// Episodes not played because of the forfeit.
    pub unplayed: u32,
    /// The match that recorded the pairing's episodes, when one did.
    pub match_id: Option<String>,
    /// Why the pairing failed, when a fault of the server (not of an entrant) stopped it:
    /// it counts for no one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

impl PairingResult {
    /// Counts one finished episode.
    pub fn add(&mut self, kind: OutcomeKind, distance: u32) {
        self.episodes += 1;
        let d = distance as usize;
        if self.distances.len() <= d {
            self.distances.resize(d + 1, 0);
        }
        self.distances[d] += 1;
        match kind {
            OutcomeKind::Capture => self.captures += 1,
            OutcomeKind::Invasion => self.invasions += 1,
            _ => self.truncations += 1,
        }
    }

    /// Sum of terminal distances and of their squares.
    fn moments(&self) -> (f64, f64) {
        self.distances
            .iter()
            .enumerate()
            .fold((0.0, 0.0), |(s, q), (d, &n)| {
                let (d, n) = (d as f64, n as f64);
                (s + n * d, q + n * d * d)
            })
    }

    /// The mean terminal distance, when an episode was played.
    pub fn mean_distance(&self) -> Option<f64> {
        (self.episodes > 0).then(|| self.moments().0 / f64::from(self.episodes))
    }

    /// The defender's score against `threshold` in Bradley-Terry terms: wins (terminal
    /// distance above it) plus half the ties, out of the episodes played and unplayed
    /// (an unplayed episode is lost by the side that forfeited).
    pub fn defender_wins(&self, threshold: f64) -> (f64, f64) {
        let mut wins = 0.0;
        for (d, &n) in self.distances.iter().enumerate() {
            let d = d as f64;
            if (d - threshold).abs() < 1e-9 {
                wins += 0.5 * n as f64;
            } else if d > threshold {
                wins += n as f64;
            }
        }
        if self.forfeited_by == Some(Role::Invader) {
            wins += f64::from(self.unplayed);
        }
        (wins, f64::from(self.episodes + self.unplayed))
    }
}

/// One recorded episode of a pairing, for storage and replay.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeLog {
    /// The start position.
    pub start: StateId,
    /// Joint moves, action indices invader then defender.
    pub moves: Vec<[u8; 2]>,
    /// How it ended.
    pub kind: OutcomeKind,
    /// Terminal distance.
    pub distance: u32,
}

/// Plays `episodes` episodes of two fixed policies from the game's start (capped at the
/// game's `max_steps`) with the pairing's own seed. `log`, when given, receives every
/// episode with its moves.
pub fn play_pairing(
    game: &Game,
    defender: &PolicyTable,
    invader: &PolicyTable,
    episodes: u32,
    seed: u64,
    mut log: Option<&mut dyn FnMut(EpisodeLog)>,
) -> PairingResult {
    let mut rng = seeded(seed);
    let mut out = PairingResult::default();
    let mut moves = Vec::new();
    for _ in 0..episodes {
        let start = game.sample_start(&mut rng);
        let mut s = start;
        moves.clear();
        for n in 1.. {
            let a_i = sample(&mut rng, invader.probs(s));
            let a_d = sample(&mut rng, defender.probs(s));
            let st = game.step_capped(s, a_i, a_d, n);
            if log.is_some() {
                moves.push([a_i as u8, a_d as u8]);
            }
            if st.outcome.kind == OutcomeKind::Ongoing {
                s = st.state;
                continue;
            }
            out.add(st.outcome.kind, st.outcome.distance);
            if let Some(log) = log.as_mut() {
                log(EpisodeLog {
                    start,
                    moves: std::mem::take(&mut moves),
                    kind: st.outcome.kind,
                    distance: st.outcome.distance,
                });
            }
            break;
        }
    }
    out
}

/// Trains a learner entrant in both roles: in self-play (`opponents` is `None`: its
/// defender and invader learn against each other), or each role against a fixed policy of
/// the other (`opponents` = `[defender, invader]`; the entrant's defender learns against
/// the fixed invader and its invader against the fixed defender). Returns the entrant's
/// `[defender, invader]` policies, or `None` when `cancelled` said to stop (it is asked
/// every 65,536 iterations).
pub fn train_entrant(
    game: &Game,
    spec: &LearnerSpec,
    iterations: u64,
    seed: u64,
    opponents: Option<[&PolicyTable; 2]>,
    nash: Option<&NashSolution>,
    cancelled: &dyn Fn() -> bool,
) -> Result<Option<[Policy; 2]>, String> {
    let config = TrainConfig {
        iterations,
        seed,
        eval_episodes: 0,
        ..TrainConfig::default()
    };
    let build = |role| build_learner(game, role, spec, nash).map_err(|e| e.to_string());
    let fixed = |t: &PolicyTable| AnyLearner::Fixed(Fixed::new("opponent", t.clone()));
    let (d, i) = match opponents {
        None => {
            let (mut d, mut i) = (build(Role::Defender)?, build(Role::Invader)?);
            if train_until(game, &mut d, &mut i, &config, &mut |_, _| {}, cancelled).is_none() {
                return Ok(None);
            }
            (d, i)
        }
        Some([opp_d, opp_i]) => {
            let (mut d, mut i) = (build(Role::Defender)?, build(Role::Invader)?);
            let quiet = &mut |_: u64, _: &[_]| {};
            if train_until(game, &mut d, &mut fixed(opp_i), &config, quiet, cancelled).is_none()
                || train_until(game, &mut fixed(opp_d), &mut i, &config, quiet, cancelled).is_none()
            {
                return Ok(None);
            }
            (d, i)
        }
    };
    Ok(Some([
        d.to_policy(game, iterations, seed),
        i.to_policy(game, iterations, seed),
    ]))
}

/// An entrant as the standings see it.
#[derive(Clone, Debug, PartialEq)]
pub struct EntrantInfo {
    /// Its name.
    pub name: String,
    /// Its exploitability as defender and as invader, where the server knows its policy.
    pub exploitability: [Option<f64>; 2],
}

fn role_slot(role: Role) -> usize {
    match role {
        Role::Defender => 0,
        Role::Invader => 1,
    }
}

impl EntrantInfo {
    /// Exploitability in one role.
    pub fn exploitability(&self, role: Role) -> Option<f64> {
        self.exploitability[role_slot(role)]
    }
}

/// One row of a role's standings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Standing {
    /// The entrant.
    pub name: String,
    /// Episodes played in this role.
    pub episodes: u32,
    /// Mean terminal distance over them.
    pub mean_distance: Option<f64>,
    /// Its 95% confidence interval (normal approximation, cut at 0; two episodes at least).
    pub ci95: Option<[f64; 2]>,
    /// Share of episodes ended by a capture.
    pub capture_rate: Option<f64>,
    /// Share of episodes ended by an invasion.
    pub invasion_rate: Option<f64>,
    /// Share of episodes ended by the step cap.
    pub truncation_rate: Option<f64>,
    /// Moves this entrant missed in this role.
    pub timeouts: u32,
    /// Pairings this entrant forfeited in this role.
    pub forfeits: u32,
    /// Its Bradley-Terry rating in this role (logits; see [`ratings`]).
    pub rating: Option<f64>,
    /// The rating's standard error.
    pub rating_se: Option<f64>,
    /// Its exploitability in this role (the server's exact computation), when known.
    pub exploitability: Option<f64>,
}

/// Mean terminal distances by pairing: row = the defending entrant, column = the invader.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Pairwise {
    /// Entrant names, in entry order (rows and columns).
    pub entrants: Vec<String>,
    /// `mean_distance[d][i]`: the mean distance when `d` defends against `i`.
    pub mean_distance: Vec<Vec<Option<f64>>>,
}

/// The standings of a tournament so far.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Standings {
    /// Defenders, best (highest mean distance) first.
    pub defender: Vec<Standing>,
    /// Invaders, best (lowest mean distance) first.
    pub invader: Vec<Standing>,
    /// The pairwise matrix.
    pub pairwise: Pairwise,
}

/// Standings from the pairings played so far. `threshold` is the mean terminal distance
/// of exact Nash play from the start: a defender wins an episode that ends farther out.
pub fn standings(
    entrants: &[EntrantInfo],
    results: &[(Pairing, PairingResult)],
    threshold: f64,
) -> Standings {
    let n = entrants.len();
    // Floating sums depend on their order: read the results in schedule order, so that
    // every reader of the same results (a live event, a stored view) gets the same bits.
    let mut results: Vec<&(Pairing, PairingResult)> = results.iter().collect();
    results.sort_by_key(|(p, _)| (p.index, p.defender, p.invader));
    let mut matrix = vec![vec![None; n]; n];
    // Per role and entrant: the results it took part in.
    let mut sums = vec![[Totals::default(), Totals::default()]; n];
    for (p, r) in results.iter().copied() {
        matrix[p.defender][p.invader] = r.mean_distance();
        sums[p.defender][0].add(r, Role::Defender);
        sums[p.invader][1].add(r, Role::Invader);
    }
    let games: Vec<ratings::Game> = results
        .iter()
        .map(|(p, r)| {
            let (wins, total) = r.defender_wins(threshold);
            ratings::Game {
                defender: p.defender,
                invader: p.invader,
                defender_wins: wins,
                total,
            }
        })
        .collect();
    let fit = ratings::fit(n, &games);
    let row = |k: usize, role: Role| {
        let t = &sums[k][role_slot(role)];
        let (rating, rating_se) = match (&fit, role) {
            (Some(f), Role::Defender) if t.rated => (Some(f.defender[k]), Some(f.defender_se[k])),
            (Some(f), Role::Invader) if t.rated => (Some(f.invader[k]), Some(f.invader_se[k])),
            _ => (None, None),
        };
        t.standing(&entrants[k], role, rating, rating_se)
    };
    let mut defender: Vec<Standing> = (0..n).map(|k| row(k, Role::Defender)).collect();
    let mut invader: Vec<Standing> = (0..n).map(|k| row(k, Role::Invader)).collect();
    // Nothing played sorts last in both roles.
    let key = |s: &Standing, sign: f64| s.mean_distance.map_or(f64::INFINITY, |m| sign * m);
    defender.sort_by(|a, b| {
        key(a, -1.0)
            .total_cmp(&key(b, -1.0))
            .then_with(|| a.name.cmp(&b.name))
    });
    invader.sort_by(|a, b| {
        key(a, 1.0)
            .total_cmp(&key(b, 1.0))
            .then_with(|| a.name.cmp(&b.name))
    });
    Standings {
        defender,
        invader,
        pairwise: Pairwise {
            entrants: entrants.iter().map(|e| e.name.clone()).collect(),
            mean_distance: matrix,
        },
    }
}

#[derive(Clone, Default)]
struct Totals {
    episodes: u64,
    sum: f64,
    sum_sq: f64,
    captures: u64,
    invasions: u64,
    truncations: u64,
    timeouts: u32,
    forfeits: u32,
    /// Whether any result (played or forfeited) involved it.
    rated: bool,
}

impl Totals {
    fn add(&mut self, r: &PairingResult, role: Role) {
        let (s, q) = r.moments();
        self.episodes += u64::from(r.episodes);
        self.sum += s;
        self.sum_sq += q;
        self.captures += u64::from(r.captures);
        self.invasions += u64::from(r.invasions);
        self.truncations += u64::from(r.truncations);
        self.timeouts += match role {
            Role::Defender => r.defender_timeouts,
            Role::Invader => r.invader_timeouts,
        };
        if r.forfeited_by == Some(role) {
            self.forfeits += 1;
        }
        self.rated |= r.episodes + r.unplayed > 0;
    }

    fn standing(
        &self,
        e: &EntrantInfo,
        role: Role,
        rating: Option<f64>,
        rating_se: Option<f64>,
    ) -> Standing {
        let n = self.episodes as f64;
        let played = self.episodes > 0;
        let mean = played.then(|| self.sum / n);
        let ci95 = (self.episodes > 1).then(|| {
            let m = self.sum / n;
            let var = ((self.sum_sq - n * m * m) / (n - 1.0)).max(0.0);
            let half = 1.96 * (var / n).sqrt();
            // Distances are never negative: neither is the interval.
            [(m - half).max(0.0), m + half]
        });
        let rate = |k: u64| played.then(|| k as f64 / n);
        Standing {
            name: e.name.clone(),
            episodes: self.episodes as u32,
            mean_distance: mean,
            ci95,
            capture_rate: rate(self.captures),
            invasion_rate: rate(self.invasions),
            truncation_rate: rate(self.truncations),
            timeouts: self.timeouts,
            forfeits: self.forfeits,
            rating,
            rating_se,
            exploitability: e.exploitability(role),
        }
    }
}

#[cfg(test)]
mod tests;
