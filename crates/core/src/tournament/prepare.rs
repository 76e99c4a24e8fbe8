//! The preparation of a tournament, before any pairing is played: learner entrants are
//! trained (each on a seed of its own, derived from the tournament's seed), the exact
//! exploitability of every server-side entrant is computed in both roles, and so is the
//! Nash threshold of the ratings. The command-line tournament and the hosted one both
//! prepare through [`prepare`], so that the same entrants and seed give the same
//! policies, figures and standings in both.

use crate::game::{Game, Role};
use crate::learn::LearnerSpec;
use crate::policy::{Policy, PolicyTable};
use crate::solve::{NashSolution, SHAPLEY_TOLERANCE, evaluate_exact, exploitability};

use super::{pairing_seed, train_entrant};

/// What one entrant brings to the tournament.
#[derive(Clone, Debug)]
pub enum Plan {
    /// Fixed tables, `[defender, invader]`.
    Fixed([PolicyTable; 2]),
    /// A learner to train in both roles: in self-play, or each role against a fixed
    /// opponent table of the other role (`[defender, invader]`).
    Learner {
        /// Algorithm and parameters.
        learner: LearnerSpec,
        /// Training iterations (per role against an opponent).
        iterations: u64,
        /// Opponent tables; `None`: self-play.
        opponent: Option<[PolicyTable; 2]>,
    },
    /// An agent that plays over the network: nothing to prepare.
    Remote,
}

/// What preparation made of one entrant.
#[derive(Clone, Debug)]
pub struct PreparedEntrant {
    /// The policies a learner entrant trained, `[defender, invader]` (`None` for fixed
    /// and remote entrants).
    pub trained: Option<[Policy; 2]>,
    /// Exact exploitability as `[defender, invader]` (`None` for remote entrants).
    pub exploitability: Option<[f64; 2]>,
}

/// Why preparation stopped.
#[derive(Clone, Debug, PartialEq)]
pub enum PrepareError {
    /// `cancelled` returned true between two entrants.
    Cancelled,
    /// A learner entrant could not be built (its name and why).
    Learner(usize, String),
}

/// The seed a learner entrant (the `k`-th) trains with.
pub fn entrant_seed(tournament_seed: u64, k: usize) -> u64 {
    pairing_seed(tournament_seed, u32::MAX - k as u32)
}

/// The exact exploitability of a `[defender, invader]` pair of tables.
pub fn exploitability_of(game: &Game, nash: &NashSolution, tables: [&PolicyTable; 2]) -> [f64; 2] {
    tables.map(|t| exploitability(game, nash, t, SHAPLEY_TOLERANCE))
}

/// The mean terminal distance of exact Nash play from the start: the line a defender's
/// episode must pass to count as a win in the ratings.
pub fn nash_threshold(game: &Game, nash: &NashSolution) -> f64 {
    evaluate_exact(
        game,
        nash.policy(Role::Defender),
        nash.policy(Role::Invader),
    )
    .mean_distance
}

/// Prepares entrant `k` of a tournament seeded `seed`: trains it if it learns (asking
/// `cancelled` as it trains), and computes its exploitability.
pub fn prepare_entrant(
    game: &Game,
    nash: &NashSolution,
    k: usize,
    plan: &Plan,
    seed: u64,
    cancelled: &dyn Fn() -> bool,
) -> Result<PreparedEntrant, PrepareError> {
    match plan {
        Plan::Remote => Ok(PreparedEntrant {
            trained: None,
            exploitability: None,
        }),
        Plan::Fixed([d, i]) => Ok(PreparedEntrant {
            trained: None,
            exploitability: Some(exploitability_of(game, nash, [d, i])),
        }),
        Plan::Learner {
            learner,
            iterations,
            opponent,
        } => {
            let opponents = opponent.as_ref().map(|[d, i]| [d, i]);
            let [d, i] = train_entrant(
                game,
                learner,
                *iterations,
                entrant_seed(seed, k),
                opponents,
                Some(nash),
                cancelled,
            )
            .map_err(|e| PrepareError::Learner(k, e))?
            .ok_or(PrepareError::Cancelled)?;
            let exploitability = exploitability_of(game, nash, [&d.table, &i.table]);
            Ok(PreparedEntrant {
                trained: Some([d, i]),
                exploitability: Some(exploitability),
            })
        }
    }
}

/// Prepares every entrant in order (see [`prepare_entrant`]), asking `cancelled` before
/// each one and while one trains.
pub fn prepare(
    game: &Game,
    nash: &NashSolution,
    plans: &[Plan],
    seed: u64,
    cancelled: &dyn Fn() -> bool,
) -> Result<Vec<PreparedEntrant>, PrepareError> {
    plans
        .iter()
        .enumerate()
        .map(|(k, plan)| {
            if cancelled() {
                return Err(PrepareError::Cancelled);
            }
            prepare_entrant(game, nash, k, plan, seed, cancelled)
        })
        .collect()
}
