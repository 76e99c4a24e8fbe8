//! The learners of the paper, learners from the later literature on zero-sum stochastic
//! games, a model-based baseline and fixed players, behind one [`Learner`] trait; their
//! named parameter sets ([`constants`]); and the training loop. Pure: randomness comes in
//! as a seeded [`TerritoryRng`], progress goes out through a callback, and nothing here
//! reads a clock or a file.

pub mod constants;
mod fixed;
mod minimax_q;
mod model_based;
mod nash_q;
mod phc;
mod q_learning;
pub mod references;
mod smooth_fp;
mod spec;
mod train;

pub use fixed::{Fixed, fixed_right_08, random_policy};
pub use minimax_q::{MinimaxQ, MinimaxQParams, Schedule};
pub use model_based::{ModelBased, ModelBasedParams};
pub use nash_q::{NashQ, NashQParams};
pub use phc::{Clock, Phc, PhcParams};
pub use q_learning::{QLearning, QLearningParams};
pub use smooth_fp::{SmoothFp, SmoothFpParams};
pub use spec::{ALGORITHMS, Algorithm, LearnError, LearnerSpec, build_learner};
pub use train::{
    CurvePoint, TrainConfig, TrainRun, log_grid, simulate, train, train_until, trained_policy,
};

use crate::game::{Game, Role, StateId};
use crate::policy::{Policy, PolicyMeta, PolicyTable};
use crate::rng::TerritoryRng;
use crate::solve::matrix::{MAX_ACTIONS, SmallSolution};

/// One joint move as one player saw it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transition {
    /// The state the player acted in.
    pub state: StateId,
    /// The player's own action index.
    pub action: usize,
    /// The opponent's action index.
    pub opponent: usize,
    /// The player's reward for the move.
    pub reward: f64,
    /// The state after the move (meaningless when `done`).
    pub next: StateId,
    /// Whether the move ended the game (capture or invasion).
    pub done: bool,
}

/// A player of either role that acts, learns from joint transitions and shows its
/// current policy.
pub trait Learner {
    /// The role it plays.
    fn role(&self) -> Role;
    /// The algorithm's name (`minimax-q`, `wolf-phc`, ...).
    fn algorithm(&self) -> &str;
    /// The parameters it runs with, in full.
    fn parameters(&self) -> serde_json::Value;
    /// Chooses an action index in the live state `s`, exploring as the algorithm does.
    fn act(&mut self, s: StateId, rng: &mut TerritoryRng) -> usize;
    /// Learns from a joint transition out of a state it acted in.
    fn observe(&mut self, t: &Transition);
    /// Writes its current policy at `s` (without exploration) into `out`.
    fn policy_probs(&self, s: StateId, out: &mut [f64]);
    /// Number of updates so far.
    fn updates(&self) -> u64;

    /// The current policy as a table over every live state of `game`.
    fn policy_table(&self, game: &Game) -> PolicyTable {
        PolicyTable::from_fn(game, self.role(), |s, out| self.policy_probs(s, out))
    }

    /// The current policy with its provenance.
    fn to_policy(&self, game: &Game, iterations: u64, seed: u64) -> Policy {
        Policy {
            game: game.spec().clone(),
            meta: PolicyMeta {
                algorithm: self.algorithm().to_string(),
                parameters: self.parameters(),
                iterations,
                seed,
            },
            table: self.policy_table(game),
        }
    }
}

/// Any learner, dispatched statically (the training loop is hot).
#[derive(Clone, Debug)]
pub enum AnyLearner {
    /// Minimax-Q.
    MinimaxQ(MinimaxQ),
    /// WoLF-PHC or plain PHC.
    Phc(Phc),
    /// Independent Q-learning.
    QLearning(QLearning),
    /// A fixed policy (table, random, nash).
    Fixed(Fixed),
    /// Optimistic Nash Q-learning.
    NashQ(NashQ),
    /// Smooth fictitious play over per-state matrix games.
    SmoothFp(SmoothFp),
    /// The model-based baseline.
    ModelBased(ModelBased),
}

macro_rules! dispatch {
    ($self:expr, $l:ident => $e:expr) => {
        match $self {
            AnyLearner::MinimaxQ($l) => $e,
            AnyLearner::Phc($l) => $e,
            AnyLearner::QLearning($l) => $e,
            AnyLearner::Fixed($l) => $e,
            AnyLearner::NashQ($l) => $e,
            AnyLearner::SmoothFp($l) => $e,
            AnyLearner::ModelBased($l) => $e,
        }
    };
}

impl Learner for AnyLearner {
    fn role(&self) -> Role {
        dispatch!(self, l => l.role())
    }
    fn algorithm(&self) -> &str {
        dispatch!(self, l => l.algorithm())
    }
    fn parameters(&self) -> serde_json::Value {
        dispatch!(self, l => l.parameters())
    }
    #[inline]
    fn act(&mut self, s: StateId, rng: &mut TerritoryRng) -> usize {
        dispatch!(self, l => l.act(s, rng))
    }
    #[inline]
    fn observe(&mut self, t: &Transition) {
        dispatch!(self, l => l.observe(t))
    }
    fn policy_probs(&self, s: StateId, out: &mut [f64]) {
        dispatch!(self, l => l.policy_probs(s, out))
    }
    fn updates(&self) -> u64 {
        dispatch!(self, l => l.updates())
    }
}

/// Exploration as a mixture: with probability `exploration` a uniform action, else a
/// draw from the policy; kept as the two weights so that acting needs no division.
#[derive(Clone, Copy, Debug)]
struct Mix {
    /// `exploration / n`.
    uniform: f64,
    /// `1 - exploration`.
    keep: f64,
}

impl Mix {
    fn new(exploration: f64, actions: usize) -> Mix {
        Mix {
            uniform: exploration / actions as f64,
            keep: 1.0 - exploration,
        }
    }
}

/// One draw from the mixture `mix.uniform + mix.keep * probs`.
#[inline]
fn explore_or_sample(rng: &mut TerritoryRng, mix: Mix, probs: &[f64]) -> usize {
    let u = crate::rng::unit_f64(rng);
    let last = probs.len() - 1;
    let mut acc = 0.0;
    for (i, p) in probs[..last].iter().enumerate() {
        acc += mix.uniform + mix.keep * p;
        if u < acc {
            return i;
        }
    }
    last
}

/// Writes the greedy distribution of `q` into `out`: ties share the mass equally.
#[inline]
fn greedy(q: &[f64], out: &mut [f64]) {
    let best = q.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let ties = q.iter().filter(|&&v| v == best).count() as f64;
    for (o, &v) in out.iter_mut().zip(q) {
        *o = if v == best { 1.0 / ties } else { 0.0 };
    }
}

/// The solution a state's matrix game starts from before its first update: the value
/// `value` and both players' uniform strategies.
fn initial_solution(value: f64, own: usize, opp: usize) -> SmallSolution {
    let mut row = [0.0; MAX_ACTIONS];
    let mut col = [0.0; MAX_ACTIONS];
    row[..own].fill(1.0 / own as f64);
    col[..opp].fill(1.0 / opp as f64);
    SmallSolution { value, row, col }
}

/// The horizon `H` of the per-visit rates `(H + 1) / (H + n)`: `horizon` when it is
/// positive, else the game's effective horizon `1 / (1 - gamma)` (capped at 10^4 for a
/// discount of 1).
fn effective_horizon(horizon: f64, gamma: f64) -> f64 {
    if horizon > 0.0 {
        horizon
    } else {
        1.0 / (1.0 - gamma).max(1e-4)
    }
}

/// The step size of the `n`-th visit (`n >= 1`) under the rate `(H + 1) / (H + n)`
/// (Jin et al. 2018; Bai & Jin 2020): 1 at the first visit, then about `H / n`, which
/// satisfies the usual conditions (the sum diverges, the sum of squares converges) and
/// forgets early, badly bootstrapped targets faster than `1 / n`.
#[inline]
fn visit_rate(h: f64, n: u32) -> f64 {
    (h + 1.0) / (h + n as f64)
}

/// The range of `role`'s discounted return in `game`: rewards come once, at the end, so
/// every value lies between the role's worst and best terminal reward (and 0, the value
/// of a game that never ends).
fn value_bounds(game: &Game, role: Role) -> (f64, f64) {
    let spec = game.spec();
    let far = spec
        .cells()
        .map(|c| c.manhattan(spec.territory()) as f64)
        .fold(0.0, f64::max);
    let (lo, hi) = (-spec.invasion_reward(), far);
    let (lo, hi) = match role {
        Role::Defender => (lo, hi),
        Role::Invader => (-hi, -lo),
    };
    (lo.min(0.0), hi.max(0.0))
}

#[cfg(test)]
mod tests;
