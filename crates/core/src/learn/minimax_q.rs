//! Minimax-Q (Littman 1994): Q(s, a, o) over joint actions, V(s) and pi(s) from the
//! matrix game of each state, re-solved after every update.
//!
//! The step size is, by default, per visited (state, action, opponent action): the
//! `n`-th update of an entry moves it by `(H + 1) / (H + n)` (see `visit_rate`), so that
//! entries visited rarely keep learning while frequent ones settle. The paper's schedule,
//! one learning rate for all entries decaying geometrically after every update, is
//! `schedule = "global"` (the named constants `paper`).

use serde::{Deserialize, Serialize};

use super::{
    Learner, Mix, Transition, effective_horizon, explore_or_sample, initial_solution, visit_rate,
};
use crate::game::{Game, Role, StateId};
use crate::rng::TerritoryRng;
use crate::solve::matrix::SmallSolution;
use crate::solve::warm::resolve_entry;

/// How Minimax-Q's learning rate changes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Schedule {
    /// Per entry: the `n`-th update of Q(s, a, o) has rate `(H + 1) / (H + n)`.
    Visits,
    /// One rate for every entry, from `alpha` to `alpha_final` geometrically over
    /// `decay_updates` updates (the paper's, after Littman).
    Global,
}

/// Minimax-Q's parameters. Defaults: exploration 0.2 (the paper's), per-visit rates with
/// the game's effective horizon `H = 1 / (1 - gamma)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MinimaxQParams {
    /// Probability of a uniformly random action instead of a draw from pi.
    pub exploration: f64,
    /// How the learning rate changes.
    pub schedule: Schedule,
    /// `H` of the per-visit rate (0: the game's `1 / (1 - gamma)`).
    pub horizon: f64,
    /// The first learning rate (`global` schedule).
    pub alpha: f64,
    /// The learning rate reached after `decay_updates` updates (`global` schedule).
    pub alpha_final: f64,
    /// Updates over which alpha decays from `alpha` to `alpha_final` (`global` schedule).
    pub decay_updates: u64,
    /// Initial Q(s, a, o) and V(s).
    pub initial_q: f64,
}

impl Default for MinimaxQParams {
    fn default() -> Self {
        MinimaxQParams {
            exploration: 0.2,
            schedule: Schedule::Visits,
            horizon: 0.0,
            alpha: 1.0,
            alpha_final: 0.01,
            decay_updates: 1_000_000,
            initial_q: 0.0,
        }
    }
}

impl MinimaxQParams {
    /// The per-update multiplier of alpha under the `global` schedule:
    /// `(alpha_final / alpha)^(1 / decay_updates)` (0.9999954 for the paper's constants).
    pub fn decay(&self) -> f64 {
        (self.alpha_final / self.alpha).powf(1.0 / self.decay_updates as f64)
    }

    pub(crate) fn validate(&self) -> Result<(), String> {
        if !(0.0..=1.0).contains(&self.exploration) {
            return Err(format!(
                "exploration must be in [0, 1], got {}",
                self.exploration
            ));
        }
        if !(self.horizon >= 0.0 && self.horizon.is_finite()) {
            return Err(format!(
                "horizon must be >= 0 (0: the game's 1/(1-gamma)), got {}",
                self.horizon
            ));
        }
        if !(self.alpha > 0.0 && self.alpha <= 1.0) {
            return Err(format!("alpha must be in (0, 1], got {}", self.alpha));
        }
        if !(self.alpha_final > 0.0 && self.alpha_final <= self.alpha) {
            return Err(format!(
                "alpha_final must be in (0, alpha], got {}",
                self.alpha_final
            ));
        }
        if self.decay_updates == 0 {
            return Err("decay_updates must be at least 1".into());
        }
        if !self.initial_q.is_finite() {
            return Err("initial_q must be finite".into());
        }
        Ok(())
    }
}

/// A Minimax-Q player.
#[derive(Clone, Debug)]
pub struct MinimaxQ {
    role: Role,
    params: MinimaxQParams,
    mix: Mix,
    gamma: f64,
    own: usize,
    opp: usize,
    /// `q[(s * own + a) * opp + o]`: the matrix game of state s, row-major.
    q: Vec<f64>,
    /// The solution of each state's matrix game: V(s), pi(s) (its row strategy) and the
    /// opponent's strategy, kept to warm-start the next solve.
    sol: Vec<SmallSolution>,
    /// Updates of each entry of `q` (per-visit schedule only; empty otherwise).
    visits: Vec<u32>,
    /// `H` of the per-visit rate.
    horizon: f64,
    alpha: f64,
    decay: f64,
    updates: u64,
}

impl MinimaxQ {
    /// A fresh learner for `role` in `game`.
    pub fn new(game: &Game, role: Role, params: MinimaxQParams) -> MinimaxQ {
        let own = game.num_actions(role);
        let opp = game.num_actions(role.other());
        let n = game.num_states();
        let gamma = game.spec().discount();
        MinimaxQ {
            role,
            mix: Mix::new(params.exploration, own),
            gamma,
            own,
            opp,
            q: vec![params.initial_q; n * own * opp],
            sol: vec![initial_solution(params.initial_q, own, opp); n],
            visits: match params.schedule {
                Schedule::Visits => vec![0; n * own * opp],
                Schedule::Global => Vec::new(),
            },
            horizon: effective_horizon(params.horizon, gamma),
            alpha: params.alpha,
            decay: params.decay(),
            updates: 0,
            params,
        }
    }

    /// V(s) as learned.
    pub fn value(&self, s: StateId) -> f64 {
        self.sol[s as usize].value
    }

    /// The learning rate of the `global` schedule now (unused by the per-visit one).
    pub fn alpha(&self) -> f64 {
        self.alpha
    }
}

impl Learner for MinimaxQ {
    fn role(&self) -> Role {
        self.role
    }
    fn algorithm(&self) -> &str {
        "minimax-q"
    }
    fn parameters(&self) -> serde_json::Value {
        let mut v = serde_json::to_value(&self.params).expect("params serialise");
        match self.params.schedule {
            Schedule::Global => v["decay"] = self.decay.into(),
            Schedule::Visits => v["horizon"] = self.horizon.into(),
        }
        v
    }
    #[inline]
    fn act(&mut self, s: StateId, rng: &mut TerritoryRng) -> usize {
        explore_or_sample(rng, self.mix, &self.sol[s as usize].row[..self.own])
    }
    #[inline]
    fn observe(&mut self, t: &Transition) {
        let (own, opp) = (self.own, self.opp);
        let s = t.state as usize;
        let target = t.reward
            + if t.done {
                0.0
            } else {
                self.gamma * self.sol[t.next as usize].value
            };
        let entry = t.action * opp + t.opponent;
        let alpha = match self.params.schedule {
            Schedule::Visits => {
                let n = &mut self.visits[s * own * opp + entry];
                *n = n.saturating_add(1);
                visit_rate(self.horizon, *n)
            }
            Schedule::Global => {
                let a = self.alpha;
                self.alpha *= self.decay;
                a
            }
        };
        let block = &mut self.q[s * own * opp..(s + 1) * own * opp];
        let delta = alpha * (target - block[entry]);
        block[entry] += delta;
        let at = (t.action, t.opponent);
        self.sol[s] = resolve_entry(block, own, opp, at, delta, &self.sol[s]);
        self.updates += 1;
    }
    fn policy_probs(&self, s: StateId, out: &mut [f64]) {
        out.copy_from_slice(&self.sol[s as usize].row[..self.own]);
    }
    fn updates(&self) -> u64 {
        self.updates
    }
}
